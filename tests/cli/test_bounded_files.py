"""Every file savmarl reads back is read bounded: a run folder's JSON and CSV records, a
study's trials, the TensorBoard week count, checkpoints and trip and zone files.

A FIFO is refused without blocking, a file or a line past its limit is refused as it is read,
a JSON value nested too deep is refused, and a foreign file's content is not echoed. The
memory bombs (a compressed checkpoint, gzip files that expand to 1.2 GB, a checkpoint declaring
a 12-million-unit layer) run in a subprocess under an address-space limit, and must end with
one line, exit 2 and a peak under 1 GB.
"""

from __future__ import annotations

import gzip
import os
import shutil
import struct
import time
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from savmarl.errors import SavmarlError
from savmarl.experiments.tune import read_trials_csv
from savmarl.io import MAX_LINE_BYTES, MAX_NESTING, MAX_TEXT_BYTES, nesting_depth, read_json
from savmarl.policies.eventlog import TrainingLog
from savmarl.policies.records import read_weeks_csv
from tests.cli.test_bounded_input import simulate_args
from tests.commands import in_process, one_line_error
from tests.memory_limit import assert_one_line_refusal, run_limited, unblock_later

TINY3 = Path(__file__).resolve().parents[2] / "examples" / "tiny3"
DEEP = "[" * 100_000 + "]" * 100_000
FOREIGN = "root:x:0:0:root:/root:/bin/bash\n"
GB_12 = 1200
"""1 MiB blocks in a 1.2 GB bomb."""


def make_fifo(path: Path) -> None:
    path.unlink(missing_ok=True)
    os.mkfifo(path)
    unblock_later(path)


# --- a run folder's records, read back by an experiment's rerun ------------------------------


def fleet_size_args(city: Path, out: Path) -> list[object]:
    return ["experiment", "fleet-size", "--scenario", city, "--policy", "stay", "--k", "2",
            "--quick", "--out", out, "--no-progress", "--no-tensorboard"]  # fmt: skip


@pytest.fixture(scope="module")
def experiment(tmp_path_factory) -> tuple[Path, Path]:
    """tiny3, and a quick fleet-size experiment of ``stay`` on it."""
    folder = tmp_path_factory.mktemp("experiment")
    city = Path(shutil.copytree(TINY3, folder / "tiny3"))
    assert in_process(*fleet_size_args(city, folder / "o")) == 0
    return city, folder / "o"


@pytest.fixture()
def rerun(experiment, tmp_path) -> tuple[Path, Path]:
    """The experiment's scenario (run ids name its path) and a copy of its output folder."""
    city, out = experiment
    return city, Path(shutil.copytree(out, tmp_path / "o"))


def run_file(out: Path, name: str) -> Path:
    return sorted((out / "runs").iterdir())[0] / name


def _oversize_json(path: Path) -> None:
    path.write_text("{" + " " * (MAX_TEXT_BYTES + 1) + "}")


def _deep(path: Path) -> None:
    path.write_text(DEEP)


def _long_line(path: Path) -> None:
    header = path.read_text().splitlines()[0]
    path.write_text(header + "\n" + "9" * (MAX_LINE_BYTES + 1) + "\n")


def _oversize_csv(path: Path) -> None:
    # 1 MB of budget: records of at most a quarter of it
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], *[lines[1]] * (300_000 // len(lines[1]))]) + "\n")


def _foreign(path: Path) -> None:
    foreign = path.parent.parent.parent.parent / "secret.txt"
    foreign.write_text(FOREIGN)
    path.unlink()
    os.link(foreign, path)


BAD = {
    "fifo": (make_fifo, "not a regular file"),
    "oversize json": (_oversize_json, "larger than"),
    "deep json": (_deep, f"nested more than {MAX_NESTING} deep"),
    "long line": (_long_line, "longer than"),
    "oversize csv": (_oversize_csv, "larger than"),
    "foreign": (_foreign, ""),
}
CASES = [
    ("done.json", "fifo"), ("done.json", "oversize json"), ("done.json", "deep json"),
    ("done.json", "foreign"),
    ("weeks.csv", "fifo"), ("weeks.csv", "long line"), ("weeks.csv", "oversize csv"),
    ("weeks.csv", "foreign"),
    ("evaluation.csv", "fifo"), ("evaluation.csv", "long line"), ("evaluation.csv", "foreign"),
]  # fmt: skip


@pytest.mark.parametrize("name, bad", CASES, ids=[f"{n}-{b}" for n, b in CASES])
def test_a_bad_run_record_is_one_line_at_the_rerun(name, bad, rerun, capsys, monkeypatch):
    spoil, expected = BAD[bad]
    city, out = rerun
    path = run_file(out, name)
    spoil(path)
    if bad == "oversize csv":
        monkeypatch.setenv("SAVMARL_MEMORY_BUDGET", "1MB")
    assert in_process(*fleet_size_args(city, out)) == 2
    line = one_line_error(capsys, "experiment")
    assert path.name in line and expected in line
    assert "root:x" not in line and "bin/bash" not in line


def test_a_weeks_csv_whose_header_is_foreign_is_not_echoed(tmp_path):
    path = tmp_path / "weeks.csv"
    path.write_text(FOREIGN + "1,2\n")
    with pytest.raises(SavmarlError, match="unknown column") as caught:
        read_weeks_csv(path)
    assert "bin/bash" not in str(caught.value)


# --- a study's trials and the TensorBoard week count -----------------------------------------


def test_a_trials_csv_fifo_or_long_line_is_refused(tmp_path):
    path = tmp_path / "trials.csv"
    make_fifo(path)
    with pytest.raises(SavmarlError, match="not a regular file"):
        read_trials_csv(path)
    path.unlink()
    path.write_text("number,state\n" + "1," + "x" * (MAX_LINE_BYTES + 1) + "\n")
    with pytest.raises(SavmarlError, match="longer than"):
        read_trials_csv(path)


@pytest.mark.parametrize("spoil", [make_fifo, _deep, _oversize_json])
def test_a_bad_tensorboard_week_count_counts_no_week_without_blocking(spoil, tmp_path):
    spoil(tmp_path / "logged.json")
    assert TrainingLog(tmp_path).logged == 0


@pytest.mark.parametrize(
    "text, expected",
    [(DEEP, "nested more than"), ("[" * (MAX_NESTING + 1) + "]" * (MAX_NESTING + 1), "nested"),
     (FOREIGN, "not valid JSON")],
)  # fmt: skip
def test_read_json_refuses_deep_or_malformed_text_without_echoing_it(text, expected, tmp_path):
    path = tmp_path / "x.json"
    path.write_text(text)
    with pytest.raises(SavmarlError, match=expected) as caught:
        read_json(path, "record")
    assert "bin/bash" not in str(caught.value)


def test_read_json_takes_values_nested_to_the_limit(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("[" * MAX_NESTING + "]" * MAX_NESTING)
    assert nesting_depth(read_json(path, "record")) == MAX_NESTING


# --- checkpoints: a FIFO, a compression bomb, a huge declared layer --------------------------


def fleet_size_checkpoint_args(folder: Path, checkpoint: Path) -> list[object]:
    return ["experiment", "fleet-size", "--scenario", folder / "tiny3", "--policy", "dqn",
            "--checkpoint", checkpoint, "--k", "2", "--quick", "--out", folder / "fs",
            "--no-progress"]  # fmt: skip


COMMANDS: dict[str, Callable[[Path, Path], list[object]]] = {
    "simulate": simulate_args,
    "fleet-size": fleet_size_checkpoint_args,
}
PREFIX = {"simulate": "simulate", "fleet-size": "experiment"}
FIFO_REFUSAL = {"simulate": "not a regular file", "fleet-size": "an existing checkpoint file"}
"""What each command says of a FIFO: fleet-size checks its option before the checkpoint's reader."""


@pytest.mark.parametrize("command", COMMANDS)
def test_a_fifo_checkpoint_is_refused_without_blocking(command, trained, tmp_path, capsys):
    fifo = tmp_path / "ckpt.pt"
    make_fifo(fifo)
    assert in_process(*COMMANDS[command](trained, fifo)) == 2
    line = one_line_error(capsys, PREFIX[command])
    assert FIFO_REFUSAL[command] in line


def deflated_zeros(blocks: int) -> tuple[bytes, int]:
    """A raw deflate stream of ``blocks`` MiB of zeros and their CRC-32, made in milliseconds:
    one block compressed after a full flush (which resets the compressor) is the same bytes
    every time, so it is repeated rather than compressed again."""
    zeros = bytes(1 << 20)
    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    block = compressor.compress(zeros) + compressor.flush(zlib.Z_FULL_FLUSH)
    again = compressor.compress(zeros) + compressor.flush(zlib.Z_FULL_FLUSH)
    assert again == block
    stream = block * blocks + compressor.flush()
    crc = 0
    for _ in range(blocks):
        crc = zlib.crc32(zeros, crc)
    return stream, crc


def write_zip(path: Path, members: list[tuple[str, bytes]], bomb: str, blocks: int) -> None:
    """A zip of ``members`` stored, and a member ``bomb`` deflated that expands to ``blocks``
    MiB of zeros (below 4 GiB, so no zip64 records)."""
    stream, crc = deflated_zeros(blocks)
    entries = [(name, 0, zlib.crc32(data), data, len(data)) for name, data in members]
    entries.append((bomb, 8, crc, stream, blocks << 20))
    central, offset = b"", 0
    with open(path, "wb") as handle:
        for name, method, checksum, data, size in entries:
            encoded = name.encode()
            header = struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, method, 0, 0x21, checksum,
                                 len(data), size, len(encoded), 0)  # fmt: skip
            handle.write(header + encoded + data)
            central += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, method, 0,
                                   0x21, checksum, len(data), size, len(encoded), 0, 0, 0, 0,
                                   0, offset) + encoded  # fmt: skip
            offset += len(header) + len(encoded) + len(data)
        handle.write(central)
        handle.write(struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(entries), len(entries),
                                 len(central), offset, 0))  # fmt: skip


@pytest.fixture(scope="module")
def bomb_checkpoint(trained) -> Path:
    """The trained checkpoint with one more member, 1.2 MB deflated, 1.2 GB inflated."""
    with zipfile.ZipFile(trained / "o" / "checkpoint.pt") as source:
        members = [(m.filename, source.read(m)) for m in source.infolist()]
    path = trained / "bomb.pt"
    write_zip(path, members, f"{members[0][0].split('/')[0]}/data/bomb", GB_12)
    return path


def test_the_bomb_checkpoint_is_a_real_bomb(bomb_checkpoint, tmp_path):
    assert bomb_checkpoint.stat().st_size < 2 * 10**6
    with zipfile.ZipFile(bomb_checkpoint) as archive:
        member = archive.infolist()[-1]
        assert member.compress_type == zipfile.ZIP_DEFLATED and member.file_size == GB_12 << 20
        with archive.open(member) as handle:  # it inflates: its first MiBs, read back
            assert handle.read(3 << 20) == bytes(3 << 20)
    # the same construction, small: zipfile reads it whole and checks its CRC and size
    small = tmp_path / "small.zip"
    write_zip(small, [("a", b"stored")], "b", 3)
    with zipfile.ZipFile(small) as archive:
        assert archive.testzip() is None
        assert archive.read("a") == b"stored" and archive.read("b") == bytes(3 << 20)


@pytest.mark.parametrize("command", COMMANDS)
def test_a_compression_bomb_checkpoint_is_refused_in_bounded_memory(
    command, trained, bomb_checkpoint
):
    # a budget of 1 GB, which the bomb's 1.2 GB passes
    result = run_limited(
        *COMMANDS[command](trained, bomb_checkpoint), env={"SAVMARL_MEMORY_BUDGET": "1GB"}
    )
    line = assert_one_line_refusal(result)
    assert "compressed" in line and str(bomb_checkpoint) in line
    print(f"compressed checkpoint, {command}: peak {result.peak_bytes / 1e6:.0f} MB")


@pytest.mark.parametrize("command", COMMANDS)
def test_a_checkpoint_declaring_a_huge_layer_is_refused_before_allocating(
    command, trained, tmp_path
):
    saved = torch.load(trained / "o" / "checkpoint.pt", weights_only=False)
    saved["config"].update(hidden=[12_000_000])
    path = tmp_path / "huge.pt"
    torch.save(saved, path)
    assert path.stat().st_size < 2 * 10**6
    result = run_limited(*COMMANDS[command](trained, path))
    line = assert_one_line_refusal(result)
    assert "hidden" in line and str(path) in line
    print(f"12M-unit layer, {command}: peak {result.peak_bytes / 1e6:.0f} MB")


# --- trip and zone files that expand to 1.2 GB ----------------------------------------------

TRIPS = (
    b"VendorID,tpep_pickup_datetime,tpep_dropoff_datetime,passenger_count,trip_distance,"
    b"PULocationID,DOLocationID\n1,2018-01-01 08:10:00,2018-01-01 08:22:00,1,1.5,1,2\n"
)
ZONES = b"id,name,x_km,y_km\n1,A,0,0\n2,B,0,2\n"


def gzip_bomb(path: Path, head: bytes, block: bytes, blocks: int = GB_12) -> Path:
    """``head`` then ``blocks`` copies of the 1 MiB ``block``, as a gzip file of one member
    per copy (RFC 1952 allows many; gzip and Python read them as one stream): the member is
    compressed once, so a 1.2 GB file takes milliseconds to write."""
    assert len(block) == 1 << 20
    member = gzip.compress(block, compresslevel=9)
    with open(path, "wb") as handle:
        handle.write(gzip.compress(head))
        for _ in range(blocks):
            handle.write(member)
    return path


def import_args(trips: Path, zones: Path, out: Path) -> list[object]:
    return ["scenario", "import", "--trips", trips, "--zones", zones, "--out", out]


BOMBS = {
    # a zone table: its header and rows, then 1.2 GB of comment lines
    "zone table": ("zones", ZONES, b"#" + b" " * ((1 << 20) - 2) + b"\n", "bytes"),
    # a trip file whose third line is 1.2 GB long
    "trip line": ("trips", TRIPS + b"1,2018-01-01 08:10:00,", b"9" * (1 << 20), "at most"),
    # a trip file whose header is one 1.2 GB line
    "trip header": ("trips", b"VendorID", b"V" * (1 << 20), "header"),
}


@pytest.mark.parametrize("bomb", BOMBS)
def test_a_gzip_bomb_of_1_2_gb_is_refused_in_bounded_memory(bomb, tmp_path):
    kind, head, block, expected = BOMBS[bomb]
    trips, zones = tmp_path / "t.csv", tmp_path / "z.csv"
    trips.write_bytes(TRIPS)
    zones.write_bytes(ZONES)
    path = gzip_bomb(tmp_path / f"{kind}.csv.gz", head, block)
    assert path.stat().st_size < 2 * 10**6
    if kind == "zones":
        zones = path
    else:
        trips = path
    started = time.perf_counter()
    result = run_limited(*import_args(trips, zones, tmp_path / "out"))
    line = assert_one_line_refusal(result)
    assert expected in line and path.name in line, line
    print(f"{bomb}: refused in {time.perf_counter() - started:.1f} s, "
          f"peak {result.peak_bytes / 1e6:.0f} MB")  # fmt: skip


def test_the_gzip_bomb_expands_to_1_2_gb(tmp_path):
    block = b"9" * (1 << 20)
    path = gzip_bomb(tmp_path / "b.gz", b"x", block, blocks=GB_12)
    head, member = gzip.compress(b"x"), gzip.compress(block, compresslevel=9)
    # the head, then 1,200 members of 1 MiB each (reading all 1.2 GB back takes 10 s)
    assert path.stat().st_size == len(head) + GB_12 * len(member)
    assert gzip.decompress(member) == block
    small = gzip_bomb(tmp_path / "small.gz", b"x", block, blocks=3)
    assert gzip.decompress(small.read_bytes()) == b"x" + block * 3


def test_the_closing_line_names_the_files_the_experiment_wrote(rerun, capsys):
    # fleet-size writes results.csv; rl4amod writes results.json: the line names what is there
    city, out = rerun
    assert in_process(*fleet_size_args(city, out)) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    written = sorted(p.name for p in out.iterdir() if p.is_file())
    assert "report.md" in written and "results.csv" in written
    for name in written:
        if not name.startswith("."):
            assert name in last, (name, last)
