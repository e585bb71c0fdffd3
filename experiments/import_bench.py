"""``savmarl bench --import``: how fast `import_trips` reads trip records, and in how much memory.

Generates ``rows`` synthetic NYC-TLC-like records (7 columns, as the yellow-taxi files of
2018; about 1.7% of them set aside as in real files: TLC's unknown zones 264 and 265, zero
durations) as CSV and as Parquet, then imports each in a fresh Python process pinned to one
core (the least busy one, on a shared machine), and reports records per second and that
process's peak resident memory.

With Parquet among the forms it also times the whole ``savmarl scenario import`` command on
``rows`` generic-schema Parquet records (start-up and writing the scenario folder included)
against a bare baseline on the same file in the same run: a fresh Python process that reads
the columns the import needs with pyarrow and counts the trips per (hour of week, origin,
destination) cell with ``np.bincount``. Both run on the same core, one after the other; the
ratio of their wall times is the import's overhead over the least any import could do.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

FORMATS = ("csv", "parquet")
ZONES = 263
"""Zones of the generated zone table: TLC's 1-263 (264 and 265 are TLC's "unknown")."""
CHUNK = 1_000_000
REPEATS = 2
"""Runs of the command and of the bare baseline, alternately; the fastest of each is reported."""
TLC_HEADER = (
    "VendorID,tpep_pickup_datetime,tpep_dropoff_datetime,passenger_count,trip_distance,"
    "PULocationID,DOLocationID"
)


GENERIC_COLUMNS = ("departure_time", "origin_zone", "destination_zone", "duration_min",
                   "distance_km")  # fmt: skip


@dataclass(frozen=True)
class ImportTiming:
    """One import of one generated file."""

    format: str
    rows: int
    file_mb: float
    seconds: float
    """The whole `import_trips` call: zone table, checks, records and building the scenario."""
    records_per_s: float
    """Records / ``seconds``."""
    read_records_per_s: float
    """Records / the time until the last record was added (building the scenario left out)."""
    peak_mb: float
    """Peak resident memory of the importing process (Python, numpy and pyarrow included)."""
    baseline_mb: float
    """Resident memory of the same process after its imports, before reading a record."""
    used: int
    set_aside: int


@dataclass(frozen=True)
class CommandTiming:
    """``savmarl scenario import`` on a generic Parquet file, against the bare baseline."""

    rows: int
    file_mb: float
    seconds: float
    """Wall time of the whole command, start-up and writing the scenario folder included: the
    fastest of its `REPEATS` runs (the least disturbed by the machine's other work)."""
    peak_mb: float
    """The command's peak resident memory, the largest of its runs."""
    baseline_seconds: float
    """Wall time of the bare baseline (pyarrow read + np.bincount) on the same file, the
    fastest of its runs."""
    baseline_peak_mb: float
    runs: tuple[tuple[float, float], ...] = ()
    """(the command's, the baseline's) wall seconds of each run, in order."""

    @property
    def ratio(self) -> float:
        """The command's wall time over the baseline's."""
        return self.seconds / self.baseline_seconds


@dataclass(frozen=True)
class ImportBench:
    """What ``savmarl bench --import`` measured."""

    imports: list[ImportTiming]
    command: CommandTiming | None
    """None when Parquet was not among the forms."""


def write_zone_table(path: Path, seed: int = 0) -> Path:
    """A zone table of `ZONES` zones at random centroids in a 20 km square."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-10, 10, size=(ZONES, 2))
    lines = ["id,name,x_km,y_km"] + [
        f"{i + 1},zone {i + 1},{x:.4f},{y:.4f}" for i, (x, y) in enumerate(xy)
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _chunk(rng: np.random.Generator, n: int) -> pa.Table:
    """``n`` records of a year, TLC columns; 1% unknown zones, 0.2% zero durations."""
    start = np.datetime64("2018-01-01T00:00:00", "s")
    pickup = start + rng.integers(0, 365 * 86_400, n).astype("timedelta64[s]")
    minutes = np.maximum(rng.gamma(2.0, 7.0, n), 1.0)
    dropoff = pickup + (minutes * 60).astype("timedelta64[s]")
    zero = rng.random(n) < 0.002
    dropoff[zero] = pickup[zero]
    origin = rng.integers(1, 266, n)  # 264 and 265: TLC's unknown zones
    destination = rng.integers(1, 266, n)
    return pa.table(
        {
            "VendorID": pa.array(rng.integers(1, 3, n), pa.int64()),
            "tpep_pickup_datetime": pa.array(pickup),
            "tpep_dropoff_datetime": pa.array(dropoff),
            "passenger_count": pa.array(rng.integers(1, 5, n), pa.int64()),
            "trip_distance": pa.array(np.round(minutes * rng.uniform(0.1, 0.4, n), 2)),
            "PULocationID": pa.array(origin, pa.int64()),
            "DOLocationID": pa.array(destination, pa.int64()),
        }
    )


def _generic_chunk(rng: np.random.Generator, n: int) -> pa.Table:
    """``n`` generic-schema records of a year; 1% unknown zones, as in `_chunk`."""
    start = np.datetime64("2018-01-01T00:00:00", "s")
    departure = start + rng.integers(0, 365 * 86_400, n).astype("timedelta64[s]")
    minutes = np.maximum(rng.gamma(2.0, 7.0, n), 1.0)
    return pa.table(
        {
            "departure_time": pa.array(departure),
            "origin_zone": pa.array(rng.integers(1, 266, n), pa.int64()),
            "destination_zone": pa.array(rng.integers(1, 266, n), pa.int64()),
            "duration_min": pa.array(np.round(minutes, 2)),
            "distance_km": pa.array(np.round(minutes * rng.uniform(0.2, 0.6, n), 2)),
        }
    )


def write_generic_parquet(path: Path, rows: int, seed: int = 0) -> Path:
    """``rows`` generated generic-schema records as Parquet, written a million at a time."""
    rng = np.random.default_rng(seed)
    writer = None
    for done in range(0, rows, CHUNK):
        table = _generic_chunk(rng, min(CHUNK, rows - done))
        if writer is None:
            writer = pq.ParquetWriter(path, table.schema)
        writer.write_table(table)
    if writer is not None:
        writer.close()
    return path


def write_trips(path: Path, rows: int, fmt: str, seed: int = 0) -> Path:
    """``rows`` generated records as CSV or Parquet, written a million at a time."""
    rng = np.random.default_rng(seed)
    if fmt == "csv":
        with open(path, "wb") as f:
            f.write((TLC_HEADER + "\n").encode())
            for done in range(0, rows, CHUNK):
                table = _chunk(rng, min(CHUNK, rows - done))
                pa_csv.write_csv(table, f, pa_csv.WriteOptions(include_header=False))
    else:
        writer = None
        for done in range(0, rows, CHUNK):
            table = _chunk(rng, min(CHUNK, rows - done))
            if writer is None:
                writer = pq.ParquetWriter(path, table.schema)
            writer.write_table(table)
        if writer is not None:
            writer.close()
    return path


_PIN = """
import os, time
def idle():  # idle time of each CPU so far, where Linux says
    with open("/proc/stat") as f:
        rows = [line.split() for line in f if line[:3] == "cpu" and line[3].isdigit()]
    return {int(r[0][3:]): int(r[4]) for r in rows}
if hasattr(os, "sched_setaffinity"):  # one core: the one the machine's other work uses least
    cpus = os.sched_getaffinity(0)
    try:
        before = idle(); time.sleep(0.5); after = idle()
        cpu = max(cpus, key=lambda c: after.get(c, 0) - before.get(c, 0))
    except OSError:
        cpu = min(cpus)
    os.sched_setaffinity(0, {cpu})
"""

_CHILD = (
    _PIN
    + """
import json, resource, sys
import pyarrow as pa
pa.set_cpu_count(1)
pa.set_io_thread_count(1)
from savmarl.scenario.importer import import_trips
def rss():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")
baseline = rss()
last = []
start = time.perf_counter()
scenario, report = import_trips(sys.argv[1], sys.argv[2],
                                progress=lambda *_: last.append(time.perf_counter()))
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"seconds": seconds, "read_seconds": last[-1] - start,
                  "records": report.records, "used": report.used,
                  "bad": report.bad_total, "peak_mb": peak, "baseline_mb": baseline}))
"""
)


def time_import(trips: Path, zones: Path, fmt: str, rows: int) -> ImportTiming:
    """Import ``trips`` in a fresh process on one core: its time and peak memory."""
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(trips), str(zones)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"the import of {trips} failed: {done.stderr.strip()[-2000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    return ImportTiming(
        format=fmt,
        rows=rows,
        file_mb=trips.stat().st_size / 2**20,
        seconds=out["seconds"],
        records_per_s=out["records"] / out["seconds"],
        read_records_per_s=out["records"] / out["read_seconds"],
        peak_mb=out["peak_mb"],
        baseline_mb=out["baseline_mb"],
        used=out["used"],
        set_aside=out["bad"],
    )


_BARE = """
import sys
import numpy as np
import pyarrow.parquet as pq
table = pq.read_table(sys.argv[1], columns=sys.argv[2].split(","))
us = table.column("departure_time").to_numpy().astype("datetime64[us]").view(np.int64)
hour = us // 3_600_000_000
hour_of_week = ((hour // 24 + 3) % 7) * 24 + hour % 24  # 1970-01-01 was a Thursday
origin = table.column("origin_zone").to_numpy()
destination = table.column("destination_zone").to_numpy()
zones = int(max(origin.max(), destination.max())) + 1
counts = np.bincount((hour_of_week * zones + origin) * zones + destination)
print(int(counts.sum()))
"""


def _least_busy_cpu() -> int | None:
    """The core the machine's other work used least over half a second (None: no pinning)."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    cpus = os.sched_getaffinity(0)

    def idle() -> dict[int, int]:
        with open("/proc/stat") as f:
            rows = [line.split() for line in f if line[:3] == "cpu" and line[3].isdigit()]
        return {int(r[0][3:]): int(r[4]) for r in rows}

    try:
        before = idle()
        time.sleep(0.5)
        after = idle()
    except OSError:
        return min(cpus)
    return max(cpus, key=lambda c: after.get(c, 0) - before.get(c, 0))


def _run_timed(command: list[str], cpu: int | None, what: str) -> tuple[float, float]:
    """Run ``command`` on core ``cpu``: (wall seconds, peak resident MB) of that process."""
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    with tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err, preexec_fn=pin)
        _, status, usage = os.wait4(process.pid, 0)  # this child's own peak memory
        seconds = time.perf_counter() - start
        process.returncode = os.waitstatus_to_exitcode(status)
        if process.returncode != 0:
            err.seek(0)
            message = err.read().decode(errors="replace").strip()[-2000:]
            raise RuntimeError(f"{what} failed: {message}")
    return seconds, usage.ru_maxrss / 1024


def time_command(trips: Path, zones: Path, out: Path, rows: int) -> CommandTiming:
    """``savmarl scenario import`` of a generic Parquet file, then the bare baseline on the same
    file, both on the same core: their wall times and peak memory."""
    cpu = _least_busy_cpu()
    command = [sys.executable, "-m", "savmarl.cli", "scenario", "import", "--trips", str(trips),
               "--zones", str(zones), "--schema", "generic", "--out", str(out),
               "--quiet"]  # fmt: skip
    bare = [sys.executable, "-c", _BARE, str(trips), ",".join(GENERIC_COLUMNS)]
    runs, peaks = [], []
    for _ in range(REPEATS):  # interleaved, so that both see the same spells of other work
        shutil.rmtree(out, ignore_errors=True)  # each run writes a new folder
        seconds, peak = _run_timed(command, cpu, "savmarl scenario import")
        baseline, baseline_peak = _run_timed(bare, cpu, "the bare baseline")
        runs.append((seconds, baseline))
        peaks.append((peak, baseline_peak))
    return CommandTiming(
        rows=rows,
        file_mb=trips.stat().st_size / 2**20,
        seconds=min(run[0] for run in runs),
        peak_mb=max(peak[0] for peak in peaks),
        baseline_seconds=min(run[1] for run in runs),
        baseline_peak_mb=max(peak[1] for peak in peaks),
        runs=tuple(runs),
    )


def run_import_bench(
    rows: int, formats: tuple[str, ...] = FORMATS, folder: str | None = None
) -> ImportBench:
    """Generate ``rows`` records in each format (in ``folder``, or a temporary one that is
    removed afterwards) and time their import; with Parquet, time the command against the
    bare baseline too."""
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        zones = write_zone_table(Path(tmp) / "zones.csv")
        timings = []
        for fmt in formats:
            trips = write_trips(Path(tmp) / f"trips.{fmt}", rows, fmt)
            timings.append(time_import(trips, zones, fmt, rows))
            os.remove(trips)
        command = None
        if "parquet" in formats:
            trips = write_generic_parquet(Path(tmp) / "generic.parquet", rows)
            command = time_command(trips, zones, Path(tmp) / "city", rows)
        return ImportBench(timings, command)


def format_import_bench(bench: ImportBench) -> str:
    """A table of the timings."""
    lines = [
        f"import of generated TLC records, one core ({platform.processor() or platform.machine()})",
        f"{'format':<8} {'rows':>12} {'file MB':>9} {'seconds':>8} {'records/s':>12} "
        f"{'reading/s':>12} {'peak MB':>8} {'at start':>9}",
    ]
    for t in bench.imports:
        lines.append(
            f"{t.format:<8} {t.rows:>12,} {t.file_mb:>9,.0f} {t.seconds:>8.1f} "
            f"{t.records_per_s:>12,.0f} {t.read_records_per_s:>12,.0f} {t.peak_mb:>8,.0f} "
            f"{t.baseline_mb:>9,.0f}"
        )
    lines.append(
        "records/s: the whole import; reading/s: until the last record was added (without "
        "building the scenario); peak MB: the importing process's peak RSS; at start: its RSS "
        "before reading"
    )
    c = bench.command
    if c is not None:
        lines += [
            "",
            f"savmarl scenario import, {c.rows:,} generic Parquet rows ({c.file_mb:,.0f} MB), "
            "one core, start-up and writing the folder included:",
            f"  the command     {c.seconds:>7.2f} s  {c.peak_mb:>6,.0f} MB peak",
            f"  bare baseline   {c.baseline_seconds:>7.2f} s  {c.baseline_peak_mb:>6,.0f} MB peak "
            "(pyarrow read of the same columns + np.bincount of the cells)",
            f"  ratio           {c.ratio:>7.2f} x",
            f"  (the fastest of {len(c.runs)} runs of each, alternately: "
            + ", ".join(f"{a:.2f} s / {b:.2f} s" for a, b in c.runs)
            + ")",
        ]
    return "\n".join(lines)


def import_bench_dict(bench: ImportBench) -> dict:
    """JSON-ready."""
    command = None
    if bench.command is not None:
        command = {**asdict(bench.command), "ratio": bench.command.ratio}
    return {
        "machine": platform.platform(),
        "imports": [asdict(t) for t in bench.imports],
        "command": command,
    }


if __name__ == "__main__":  # pragma: no cover
    start = time.perf_counter()
    print(format_import_bench(run_import_bench(int(sys.argv[1]) if len(sys.argv) > 1 else 10**6)))
    print(f"{time.perf_counter() - start:.0f} s in all")
