"""Atomic writes: durable (fsync of the file, then of its folder), temporary files named so that
only savmarl's own are ever removed, and folder locks."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from savmarl import io
from savmarl.errors import SavmarlError


def test_an_atomic_write_syncs_the_file_before_the_rename_and_the_folder_after(
    tmp_path, monkeypatch
):
    events: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        mode = os.fstat(fd).st_mode
        events.append(("fsync", "folder" if stat.S_ISDIR(mode) else "file"))
        real_fsync(fd)

    def replace(source, target) -> None:
        events.append(("replace", os.path.basename(target)))
        real_replace(source, target)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    io.write_text_atomic(tmp_path / "a.txt", "hello")
    assert events == [("fsync", "file"), ("replace", "a.txt"), ("fsync", "folder")]
    events.clear()
    with io.atomic_output(tmp_path / "b.bin") as temporary:  # a library writing the file itself
        temporary.write_bytes(b"data")
    assert events == [("fsync", "file"), ("replace", "b.bin"), ("fsync", "folder")]


def test_temporary_files_carry_a_savmarl_name_and_the_writers_process_id(tmp_path):
    with io.atomic_output(tmp_path / "report.md") as temporary:
        assert temporary.name.startswith(f".report.md.savmarl-{os.getpid()}-")
        assert io.is_temporary(temporary.name)
    assert not io.is_temporary(".report.md.tmp") and not io.is_temporary("notes.tmp")


def test_a_failed_write_leaves_no_temporary_file(tmp_path):
    with pytest.raises(RuntimeError), io.atomic_output(tmp_path / "x.csv") as temporary:
        temporary.write_text("half")
        raise RuntimeError("the writer failed")
    assert list(tmp_path.iterdir()) == []


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_only_a_dead_savmarl_processs_temporary_files_are_removed(tmp_path):
    dead = tmp_path / f".weeks.csv.savmarl-{_dead_pid()}-abc123.tmp"
    live = tmp_path / f".report.md.savmarl-{os.getppid()}-def456.tmp"  # our parent is alive
    mine = tmp_path / f".summary.json.savmarl-{os.getpid()}-0a1b2c.tmp"
    user = tmp_path / ".my-notes.tmp"  # a user's file that looks like a temporary file
    other = tmp_path / ".results.csv.Xy12ab.tmp"  # another program's, or an old savmarl's
    for path in (dead, live, mine, user, other):
        path.write_text("x")
    assert io.remove_stale_temporaries(tmp_path) == [dead]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.name for p in (live, mine, user, other)
    )
    assert io.remove_stale_temporaries(tmp_path / "missing") == []


def test_a_folder_lock_refuses_a_second_holder_at_once(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from savmarl.io import locked_folder\n"
         f"with locked_folder({str(tmp_path)!r}):\n"
         "    print('held', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(SavmarlError, match="another savmarl train is using this folder"):
            with io.locked_folder(tmp_path, wait=False, what="train"):
                pass
    finally:
        holder.stdin.close()
        holder.wait()
    with io.locked_folder(tmp_path, wait=False):  # released when its holder ends
        pass


def test_atomic_folder_replaces_a_folder_whole_or_not_at_all(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    (target / "a.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with io.atomic_folder(target, replaceable={"a.txt"}, what="scenario") as folder:
            (folder / "a.txt").write_text("new")
            raise RuntimeError("the write failed")
    assert (target / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary left
    with io.atomic_folder(target, replaceable={"a.txt"}, what="scenario") as folder:
        (folder / "b.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["b.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # the old folder is gone


def test_atomic_folder_refuses_a_folder_it_would_lose_a_file_of(tmp_path):
    target = tmp_path / "out"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    with pytest.raises(SavmarlError, match="notes.txt"):
        with io.atomic_folder(target, replaceable={"a.txt"}, what="scenario"):
            pass
    with pytest.raises(SavmarlError, match="does not hold the input"):
        inputs = [target / "notes.txt"]
        with io.atomic_folder(target, replaceable={"notes.txt"}, keep=inputs, what="notes"):
            pass
    assert (target / "notes.txt").read_text() == "mine"
