"""Running ``savmarl`` in a subprocess under an address-space limit, and measuring its peak
memory, for the memory-bomb tests: a regression fails the test rather than the machine."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

_LIMITED = """
import atexit, resource, sys
limit, report = int(sys.argv[1]), sys.argv[2]
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

def peak():  # VmHWM is this program's own peak: ru_maxrss would carry the forked parent's
    with open("/proc/self/status") as status:
        kilobytes = next(line.split()[1] for line in status if line.startswith("VmHWM:"))
    with open(report, "w") as out:
        out.write(kilobytes)

atexit.register(peak)
from savmarl.cli import main
sys.exit(main(sys.argv[3:]))
"""


@dataclasses.dataclass(frozen=True)
class Limited:
    """How a limited ``savmarl`` run ended."""

    returncode: int
    stderr: str
    peak_bytes: int
    """The program's peak resident memory (its ``VmHWM`` at exit)."""


def run_limited(
    *args: object,
    address_space: int = 3_000_000_000,
    timeout: float = 120,
    env: dict[str, str] | None = None,
) -> Limited:
    """``savmarl ARGS`` in a subprocess that may map at most ``address_space`` bytes (torch's
    import alone maps about 1 GB), stopped after ``timeout`` seconds; ``env`` is added to the
    environment."""
    with tempfile.TemporaryDirectory() as folder:
        report = Path(folder) / "peak"
        command = [sys.executable, "-c", _LIMITED, str(address_space), str(report)]
        done = subprocess.run(
            [*command, *map(str, args)], capture_output=True, text=True, timeout=timeout,
            env={**os.environ, **(env or {})},
        )  # fmt: skip
        assert report.exists(), f"no peak reported (exit {done.returncode}): {done.stderr[-2000:]}"
        peak = int(report.read_text()) * 1024
    return Limited(done.returncode, done.stderr, peak)


def assert_one_line_refusal(result: Limited, *, peak_below: int = 10**9) -> str:
    """A refusal: exit 2, one line on stderr and no traceback, within ``peak_below`` bytes."""
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    assert result.peak_bytes < peak_below, f"peak {result.peak_bytes / 1e6:.0f} MB: {lines[0]}"
    return lines[0]


def unblock_later(fifo: Path) -> None:
    """Where a reader blocks on ``fifo``, end it after 3 s, so a regression fails quickly."""

    def unblock() -> None:
        time.sleep(3)
        try:
            os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:  # no reader: nothing blocks
            pass

    threading.Thread(target=unblock, daemon=True).start()
