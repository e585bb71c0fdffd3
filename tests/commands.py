"""Calling the ``savmarl`` command in process, and reading its one-line errors."""

from __future__ import annotations

from savmarl.cli import main


def in_process(*args: object) -> int:
    """``main``'s exit status for ``args`` (each made a string): its return value, or
    argparse's exit (help, usage errors). Faster than a subprocess, for checks that need no
    process of their own."""
    try:
        return main([str(a) for a in args])
    except SystemExit as stop:
        return stop.code


def one_line_error(capsys, command: str) -> str:
    """The error a command printed: exactly one line on stderr, naming the command, and no
    traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"savmarl {command}"), err
    return lines[0]
