"""Start-up: ``savmarl --help`` and every command's ``--help`` load no heavy library.

Listing the commands and parsing their options must not wait for torch, the envs (numba's
kernels) or scipy: those load only when a command runs. The guard counts imports, not seconds,
so it holds on a loaded machine; ``make bench-startup`` prints the wall times
(docs/performance.md, "Start-up").
"""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = (
    "torch",
    "matplotlib",
    "scipy.stats",
    "pyarrow",
    "optuna",
    "savmarl.envs",
    "pettingzoo",
    "numba",
)
"""Modules no ``--help`` may import (a submodule of one counts as the module)."""

# One fresh interpreter asks for every help in turn: the modules loaded by the end are the
# union of what each one needed. The commands are read from the parser itself, so a command
# added later is checked too.
HELPS = """
import argparse, contextlib, io, json, sys
from savmarl.cli import build_parser, main

def paths(parser, prefix=()):
    yield prefix
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from paths(sub, (*prefix, name))

commands, failures = [], []
for path in list(paths(build_parser())):
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            main([*path, "--help"])
    except SystemExit as stop:
        if stop.code != 0 or "usage: savmarl" not in out.getvalue():
            failures.append([*path, str(stop.code)])
    else:
        failures.append([*path, "no exit"])
    commands.append(list(path))
heavy = json.loads(sys.argv[1])
loaded = sorted(m for m in sys.modules if any(m == h or m.startswith(h + ".") for h in heavy))
print(json.dumps({"commands": commands, "failures": failures, "loaded": loaded}))
"""


def test_no_help_imports_a_heavy_library():
    done = subprocess.run(
        [sys.executable, "-c", HELPS, json.dumps(HEAVY)],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    found = json.loads(done.stdout)
    commands = {tuple(path) for path in found["commands"]}
    # the walk reached the nested commands, so an empty list below means something
    assert {(), ("train",), ("scenario", "import"), ("experiment", "exp2")} <= commands
    assert ("experiment", "fleet-size") in commands and ("tune",) in commands
    assert found["failures"] == []
    assert found["loaded"] == [], f"--help imported {found['loaded']}"
