"""Atomic writes: a file is either its old self or complete, never half-written.

Every file savmarl writes (results, reports, figures, checkpoints, scenario files) goes through
a temporary file beside its target and `os.replace`, which is atomic on POSIX and Windows. The
temporary file is flushed to disk before the rename and the folder after it, so a power cut
leaves the old file or the new one.

A whole folder (a scenario folder) is replaced the same way by `atomic_folder`: built beside its
target and swapped in by renames, so a failed write leaves the old folder as it was.

Temporary files are named ``.<target>.savmarl-<pid>-<random>.tmp``: a name no other program
makes, carrying the id of the process writing it, so that `remove_stale_temporaries` deletes
only what a dead savmarl process left and never a file another run is still writing.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import itertools
import json
import os
import re
import shutil
import tempfile
import uuid
from collections.abc import Collection, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from savmarl.errors import ConfigError, SavmarlError

LOCK = ".lock"
"""The lock file of a folder savmarl works in (see `locked_folder`)."""
TEMP_MARK = ".savmarl-"
"""What every savmarl temporary file's name holds, before the writer's process id."""
_TEMP_NAME = re.compile(r"^\..+\.savmarl-(\d+)-[^.]+\.tmp$")


def current_umask() -> int:
    """The process's umask (temporary files are private; the results should not be)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write to; on success it replaces ``path``, on failure it vanishes.

    For libraries that write to a path themselves (``torch.save``, PIL, matplotlib).
    """
    target = Path(path)
    try:
        make_folder(target.parent)
    except NotADirectoryError as error:  # name the file the caller meant to write
        raise NotADirectoryError(error.errno, error.strerror, str(target)) from None
    fd, name = tempfile.mkstemp(
        prefix=f".{target.name}{TEMP_MARK}{os.getpid()}-", suffix=".tmp", dir=target.parent
    )
    os.close(fd)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, 0o666 & ~current_umask())
        fsync_file(temporary)  # the library that wrote it may not have
        os.replace(temporary, target)
        fsync_folder(target.parent)  # make the rename itself durable
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_folder(
    path: str | os.PathLike,
    *,
    replaceable: Collection[str],
    keep: Sequence[str | os.PathLike] = (),
    what: str,
) -> Iterator[Path]:
    """A new empty folder to fill; on success it replaces the folder ``path`` whole, on failure
    it vanishes and ``path`` is as it was.

    Before anything is written, `check_replaceable` refuses a ``path`` that is a symlink, a
    file, or a folder holding anything but plain files named in ``replaceable`` (replacing it
    would delete them), and `check_not_inside` refuses one that holds a file of ``keep`` (the
    inputs the new content was built from, say). ``what`` names the content in those errors
    (``"scenario"``: "a folder to write the scenario into", "an empty or scenario-only folder").
    The new folder is built beside ``path`` (same file system, so the renames are atomic) with
    the permissions the umask gives, not `tempfile.mkdtemp`'s private ones.
    """
    target = Path(path)
    check_replaceable(target, replaceable, what)
    check_not_inside(target, keep)
    make_folder(target.parent)
    temporary = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    try:
        os.chmod(temporary, 0o777 & ~current_umask())
        yield temporary
        swap_in(temporary, target)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise


def check_not_inside(target: str | os.PathLike, keep: Sequence[str | os.PathLike]) -> None:
    """Refuse a ``target`` folder that holds (or is) one of the files in ``keep``.

    Paths are compared resolved and by file identity, so a symlink or a hard link to an
    input is caught as the input itself.
    """
    target = Path(target)
    if target.is_symlink():
        raise ConfigError("path", str(target), "a folder, not a symlink: saving replaces it")
    if not target.is_dir():
        return
    inside = {(p.stat().st_dev, p.stat().st_ino) for p in target.iterdir() if p.exists()}
    root = target.resolve()
    for path in map(Path, keep):
        if not path.exists():
            continue
        identity = (path.stat().st_dev, path.stat().st_ino)
        resolved = path.resolve()
        if identity in inside or resolved == root or root in resolved.parents:
            raise ConfigError(
                "path", str(target), f"a folder that does not hold the input {path}, which "
                "saving would delete",
            )  # fmt: skip


def check_replaceable(target: Path, replaceable: Collection[str], what: str) -> None:
    """Refuse a ``target`` that replacing would lose something by: a symlink, a file, or a
    folder holding anything but plain files named in ``replaceable``. An absent one is fine."""
    if target.is_symlink():
        raise ConfigError("path", str(target), "a folder, not a symlink: saving replaces it")
    if not target.exists():
        return
    if not target.is_dir():
        raise ConfigError(
            "path", str(target), f"a folder to write the {what} into (a file is there)"
        )
    # a folder or a link under one of the names would be deleted with the old folder
    foreign = sorted(
        p.name for p in target.iterdir()
        if p.name not in replaceable or p.is_symlink() or not p.is_file()
    )  # fmt: skip
    if foreign:
        raise ConfigError(
            "path",
            str(target),
            f"an empty or {what}-only folder; it holds {foreign[0]!r}, which saving would delete",
        )


def swap_in(folder: Path, target: Path) -> None:
    """Put ``folder`` where ``target`` is: a rename, or two where a ``target`` is there (the old
    one is moved aside first, then deleted)."""
    if not target.exists():
        os.replace(folder, target)
        return
    old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
    os.replace(target, old)
    os.replace(folder, target)
    shutil.rmtree(old, ignore_errors=True)


def make_folder(folder: str | os.PathLike) -> Path:
    """Create ``folder`` and its parents; a file in the way is ENOTDIR naming the folder (mkdir
    would report "File exists" about the file, which reads as if nothing were wrong)."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(folder)) from None
    return folder


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a file's contents to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_folder(path: str | os.PathLike) -> None:
    """Flush a folder's entries (a rename into it) to the disk, where the system allows it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - Windows cannot open folders
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse to sync a folder
        pass
    finally:
        os.close(fd)


def is_temporary(name: str) -> bool:
    """Whether ``name`` is the name of a savmarl temporary file."""
    return _TEMP_NAME.match(name) is not None


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Delete the temporary files in ``folder`` that a savmarl process now dead left behind.

    Only names `atomic_output` gives are considered, and only those whose writer's process no
    longer exists: another run's file in the middle of being written is never touched, nor a
    user's own ``.*.tmp`` file. Returns the files removed.
    """
    removed = []
    try:
        entries = list(os.scandir(folder))
    except FileNotFoundError:
        return removed
    for entry in entries:
        match = _TEMP_NAME.match(entry.name)
        if match is None or not entry.is_file(follow_symlinks=False):
            continue
        if process_alive(int(match.group(1))):
            continue
        try:
            os.remove(entry.path)
        except FileNotFoundError:  # another process cleared it first
            continue
        removed.append(Path(entry.path))
    return removed


def process_alive(pid: int) -> bool:
    """Whether a process with id ``pid`` exists (ours counts)."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, under another user
        return True
    except OSError:  # pragma: no cover - Windows: os.kill(pid, 0) is not a probe
        return True
    return True


@contextlib.contextmanager
def locked_folder(
    folder: str | os.PathLike, *, wait: bool = True, what: str = "run"
) -> Iterator[None]:
    """Hold ``folder``'s lock file (``.lock``): one savmarl process at a time works in it.

    ``wait=False`` raises `SavmarlError` at once when another process holds it. The operating
    system releases the lock when its holder dies, so a killed run never leaves it held.
    Without fcntl (Windows) there is no lock.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    folder = Path(folder)
    with open(folder / LOCK, "a") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise SavmarlError(
                f"{folder}: another savmarl {what} is using this folder (it holds {folder / LOCK});"
                " wait for it to finish or choose another folder"
            ) from None
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def append_line(path: str | os.PathLike, line: str) -> None:
    """Add one line to the end of a text file, at once: an append-only log for people who
    follow a run (``tail -f``), where the atomic writes replace a file whole. A line is whole
    or absent in the file as long as it is under the system's pipe size (4 KiB)."""
    with open(path, "a", encoding="utf-8") as handle:
        handle.write(line.rstrip("\n") + "\n")  # closing flushes it to the system


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically."""
    with atomic_output(path) as temporary:
        with open(temporary, "wb") as handle:
            handle.write(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Text, written atomically."""
    return write_atomic(path, text)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Bytes (a PNG, say), written atomically."""
    return write_atomic(path, data)


def write_json_atomic(path: str | os.PathLike, data: Any) -> Path:
    """JSON, indented, written atomically."""
    return write_atomic(path, json.dumps(data, indent=2) + "\n")


def write_csv_atomic(
    path: str | os.PathLike, header: Sequence[str], rows: Iterable[Sequence[Any]]
) -> Path:
    """A CSV with a header row, written atomically."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return write_atomic(path, buffer.getvalue())


# --- bounded reading: what savmarl opens is a plain file of checked size and depth -----------

MAX_TEXT_BYTES = 16 * 2**20
"""A TOML or JSON file savmarl reads (a config, a manifest, a study's record) at most: 16 MiB."""
MAX_NESTING = 64
"""Lists and tables inside one another in a TOML or JSON value at most."""


def check_regular_file(path: str | os.PathLike, what: str) -> os.stat_result:
    """``path``'s status where it is a plain file. A folder raises `IsADirectoryError`, a
    missing file `FileNotFoundError`; a FIFO, device or socket (which would block a read or
    never end) is a `SavmarlError` naming ``what`` and the path."""
    import stat

    status = os.stat(path)
    if stat.S_ISDIR(status.st_mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if not stat.S_ISREG(status.st_mode):
        raise SavmarlError(
            f"{what} {path}: not a regular file (a FIFO, device or socket); savmarl reads only "
            "plain files"
        )
    return status


def read_at_most(handle: Any, limit: int) -> bytes:
    """Up to ``limit + 1`` bytes of a stream (a decompressing one too), a megabyte at a time:
    ``read(limit + 1)`` would allocate all of ``limit`` up front."""
    chunks: list[bytes] = []
    total = 0
    while total <= limit:
        chunk = handle.read(min(1 << 20, limit + 1 - total))
        if not chunk:
            break
        chunks.append(chunk)
        total += len(chunk)
    return b"".join(chunks)


def read_bounded(path: str | os.PathLike, what: str, limit: int = MAX_TEXT_BYTES) -> bytes:
    """A plain file's bytes, refused (a `SavmarlError` naming ``what``) beyond ``limit``."""
    check_regular_file(path, what)
    with open(path, "rb") as handle:
        data = read_at_most(handle, limit)
    if len(data) > limit:
        raise SavmarlError(f"{what} {path}: larger than {limit} bytes, the limit for such a file")
    return data


def nesting_depth(value: Any, limit: int = MAX_NESTING) -> int:
    """How deep lists and dicts nest in ``value``, counted without recursion up to ``limit + 1``."""
    deepest = 0
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (list, tuple, dict)):
            depth += 1
            deepest = max(deepest, depth)
            if depth > limit:
                return depth
            stack.extend((v, depth) for v in (item.values() if isinstance(item, dict) else item))
    return deepest


def parse_toml(text: str, what: str) -> dict[str, Any]:
    """A TOML text's table, nested at most `MAX_NESTING` deep. A value nested too deep for the
    parser is a `SavmarlError` naming ``what``; `tomllib.TOMLDecodeError` passes through."""
    import tomllib

    try:
        table = tomllib.loads(text)
    except RecursionError:
        table = None
    if table is None or nesting_depth(table) > MAX_NESTING:
        raise SavmarlError(f"{what}: values nested more than {MAX_NESTING} deep")
    return table


MAX_LINE_BYTES = 16 * 2**20
"""A line of a CSV savmarl reads back (a run's records, a study's trials) at most: 16 MiB."""


def records_limit() -> int:
    """The most bytes a CSV of records savmarl reads back may hold: a quarter of the memory
    budget (its text and the records parsed from it must fit)."""
    from savmarl.validation import memory_budget

    return memory_budget() // 4


def bounded_lines(
    path: str | os.PathLike,
    what: str,
    *,
    max_line: int = MAX_LINE_BYTES,
    limit: int | None = None,
) -> Iterator[str]:
    """A plain file's lines as text (UTF-8, a BOM dropped), each refused beyond ``max_line``
    bytes as it is read and the whole beyond ``limit`` bytes (default `records_limit`).

    For `csv.reader`, which would otherwise read a file with no line end into memory whole.
    Each error is a `SavmarlError` naming ``what``, the path and the line, never its text.
    """
    check_regular_file(path, what)
    with open(path, "rb") as handle:
        yield from lines_at_most(handle, f"{what} {path}", max_line=max_line, limit=limit)


def lines_at_most(
    handle: Any, what: str, *, max_line: int = MAX_LINE_BYTES, limit: int | None = None
) -> Iterator[str]:
    """The lines of an open binary stream (a decompressing one too) as text, as
    `bounded_lines` gives a file's: no line read past ``max_line`` bytes, nor the stream past
    ``limit``; ``what`` begins each error's message."""
    limit = records_limit() if limit is None else limit
    total = 0
    for number in itertools.count(1):
        line = handle.readline(max_line + 1)
        if not line:
            return
        if len(line) > max_line:
            raise SavmarlError(
                f"{what}: line {number} is longer than {max_line} bytes, the limit for a line"
            )
        total += len(line)
        if total > limit:
            raise SavmarlError(
                f"{what}: larger than {limit} bytes, the limit for such a file (a quarter of "
                f"the memory budget, {_budget_variable()})"
            )
        try:
            text = line.decode("utf-8-sig" if number == 1 else "utf-8")
        except UnicodeDecodeError as error:
            raise SavmarlError(
                f"{what}: line {number} is not UTF-8 text (byte {error.start + 1})"
            ) from None
        yield text


def _budget_variable() -> str:
    from savmarl.validation import MEMORY_BUDGET_VARIABLE

    return MEMORY_BUDGET_VARIABLE


def parse_json(text: str | bytes, what: str) -> Any:
    """A JSON text's value, nested at most `MAX_NESTING` deep. Malformed or too deep, it is a
    `SavmarlError` naming ``what`` and where the text breaks, not quoting it."""
    try:
        value = json.loads(text)
    except RecursionError:
        value = _TOO_DEEP
    except UnicodeDecodeError as error:
        raise SavmarlError(f"{what}: not UTF-8 text (byte {error.start + 1})") from None
    except json.JSONDecodeError as error:
        raise SavmarlError(
            f"{what}: not valid JSON ({error.msg} at line {error.lineno}, column {error.colno})"
        ) from None
    if value is _TOO_DEEP or nesting_depth(value) > MAX_NESTING:
        raise SavmarlError(f"{what}: values nested more than {MAX_NESTING} deep")
    return value


_TOO_DEEP = object()


def read_json(path: str | os.PathLike, what: str, limit: int = MAX_TEXT_BYTES) -> Any:
    """A plain JSON file's value: at most ``limit`` bytes (`read_bounded`), nested at most
    `MAX_NESTING` deep (`parse_json`); every problem a `SavmarlError` naming ``what`` and
    the path."""
    return parse_json(read_bounded(path, what, limit), f"{what} {path}")
