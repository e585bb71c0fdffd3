"""The package layout: one installed name, and layers that import only downwards.

The layers, from the bottom up (README, "Layout"):

0. foundation: ``savmarl.errors``, ``io``, ``validation``, ``vocabulary``, ``csv_records``;
1. core: ``savmarl.sim`` and ``savmarl.scenario`` (numpy, numba, scipy; no RL library);
2. envs: ``savmarl.envs`` and ``savmarl.fleet_v0`` (gymnasium, pettingzoo; no torch);
3. ``savmarl.policies`` (torch only here and above);
4. ``savmarl.experiments``;
5. ``savmarl.cli``, the ``savmarl`` command.

Every import counts, including those inside functions: a lazy import upwards is still a cycle,
and so is a lazy import between two modules of one layer that import each other
(`test_no_import_cycles`).
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"savmarl": ROOT / "savmarl", "savmarl.policies": ROOT / "policies",
           "savmarl.experiments": ROOT / "experiments"}  # fmt: skip
LAYERS = (
    (
        "foundation",
        (
            "savmarl.errors",
            "savmarl.io",
            "savmarl.validation",
            "savmarl.vocabulary",
            "savmarl.csv_records",
        ),
    ),
    ("core", ("savmarl", "savmarl.sim", "savmarl.scenario")),
    ("envs", ("savmarl.envs", "savmarl.fleet_v0")),
    ("policies", ("savmarl.policies",)),
    ("experiments", ("savmarl.experiments",)),
    ("cli", ("savmarl.cli", "savmarl.__main__")),
)
FORBIDDEN_BELOW = {
    "core": ("gymnasium", "pettingzoo", "supersuit", "torch"),
    "envs": ("torch",),
}
"""Third-party packages a layer and every layer under it must not import."""
FRONT_DOOR = {"savmarl": ("gymnasium",)}
"""The one exception, by module: ``savmarl/__init__.py`` registers the Gymnasium planner id, so
that ``import savmarl`` is all ``gymnasium.make``, ``make_vec`` and ``register_envs(savmarl)``
need. Gymnasium 1.x dropped entry-point plugins, so the registration must run at import. It
imports gymnasium and nothing of the envs: the id's entry point is a string, and savmarl.envs,
PettingZoo and torch load only when an env is made (`test_import_savmarl_registers_only`)."""


def module_files() -> dict[str, Path]:
    """Every savmarl module, by its installed name."""
    modules = {}
    for package, folder in SOURCES.items():
        for path in folder.rglob("*.py"):
            if package == "savmarl" and path.relative_to(folder).parts[0] in (
                "policies",
                "experiments",
            ):
                continue
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join([package, *parts])] = path
    return modules


def layer_of(module: str) -> int:
    """The layer of a savmarl module: the longest matching prefix wins."""
    best, length = None, -1
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            matches = module == prefix or module.startswith(prefix + ".")
            if matches and len(prefix) > length:
                best, length = index, len(prefix)
    assert best is not None, f"{module} belongs to no layer: add it to LAYERS"
    return best


def imports_of(path: Path, module: str) -> list[tuple[str, int]]:
    """(imported module, line) for every import statement in the file, lazy ones included."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.append((base, node.lineno))
            # ``from savmarl import fleet_v0`` imports the module savmarl.fleet_v0
            found += [(f"{base}.{alias.name}", node.lineno) for alias in node.names]
    return found


def test_every_module_belongs_to_a_layer():
    for module in module_files():
        layer_of(module)


def test_no_module_imports_from_a_layer_above_its_own():
    modules = module_files()
    upward = []
    for module, path in modules.items():
        own = layer_of(module)
        for imported, line in imports_of(path, module):
            if imported not in modules:
                continue  # a name inside a module, or a third-party package
            if layer_of(imported) > own:
                upward.append(
                    f"{path.relative_to(ROOT)}:{line}: {LAYERS[own][0]} module {module} imports "
                    f"{imported} ({LAYERS[layer_of(imported)][0]})"
                )
    assert not upward, "\n".join(upward)


@pytest.mark.parametrize("layer", sorted(FORBIDDEN_BELOW))
def test_lower_layers_import_no_rl_library(layer):
    modules = module_files()
    top = next(i for i, (name, _) in enumerate(LAYERS) if name == layer)
    forbidden = FORBIDDEN_BELOW[layer]
    bad = [
        f"{path.relative_to(ROOT)}:{line}: {imported}"
        for module, path in modules.items()
        if layer_of(module) <= top
        for imported, line in imports_of(path, module)
        if imported.split(".")[0] in forbidden
        and imported.split(".")[0] not in FRONT_DOOR.get(module, ())
    ]
    assert not bad, "\n".join(bad)


def test_import_savmarl_registers_only():
    """``import savmarl`` registers the planner, and loads no env, PettingZoo nor torch."""
    code = (
        "import sys, savmarl, gymnasium\n"
        "assert 'savmarl/FleetPlanner-v0' in gymnasium.registry\n"
        "print(sorted(m for m in ('savmarl.envs', 'pettingzoo', 'torch', 'supersuit')"
        " if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


BARE = re.compile(r"^(policies|experiments)(\.\w+)*(:\w+)?$")
"""A bare top-level name, or an import path in a string ("policies.lp:LPPolicy")."""


def bare_imports(path: Path) -> list[str]:
    """The imports of ``policies`` or ``experiments`` without ``savmarl.`` in one file."""
    where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            # import paths in strings: registries, monkeypatch targets, entry points
            names = [node.value] if "." in node.value or ":" in node.value else []
        found += [f"{where}:{node.lineno}: {n}" for n in names if BARE.match(n)]
    return found


def test_no_bare_policies_or_experiments_import():
    """Everything uses the installed names savmarl.policies and savmarl.experiments."""
    folders = ("savmarl", "policies", "experiments", "tests", "examples")
    bare = [hit for folder in folders for path in ROOT.glob(f"{folder}/**/*.py")
            for hit in bare_imports(path)]  # fmt: skip
    assert not bare, "\n".join(bare)


def test_the_checks_see_an_upward_import(tmp_path):
    """The layer check reads the import graph: a planted upward import is found."""
    planted = tmp_path / "core.py"
    planted.write_text("def f():\n    from savmarl.policies import make_policy\n")
    imported = [name for name, _ in imports_of(planted, "savmarl.sim.core")]
    assert "savmarl.policies" in imported
    assert layer_of("savmarl.sim.core") < layer_of("savmarl.policies")
    planted.write_text('import policies\nTARGET = "experiments.runs:execute"\n')
    assert len(bare_imports(planted)) == 2


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """savmarl module -> the savmarl modules it imports, lazily or not.

    ``from package import submodule`` is an edge to the submodule alone: Python runs the
    package's ``__init__`` first, but the statement asks for the submodule.
    """
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                edges |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                for alias in node.names:
                    child = f"{base}.{alias.name}"
                    edges.add(child if child in modules else base)
        graph[module] = {name for name in edges if name in modules and name != module}
    return graph


def cycles_of(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for other in sorted(graph[node]):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            group = []
            while True:
                other = stack.pop()
                group.append(other)
                if other == node:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_no_import_cycles():
    """No two savmarl modules import each other, directly or round a loop, lazily or not."""
    graph = import_graph(module_files())
    loops = [
        " <-> ".join(group) + ": " + "; ".join(
            f"{a} imports {sorted(graph[a] & set(group))}" for a in group
        )
        for group in cycles_of(graph)
    ]  # fmt: skip
    assert not loops, "\n".join(loops)


def test_the_cycle_check_sees_a_lazy_cycle():
    """Two modules that import each other, one of them inside a function, are a cycle."""
    graph = {"savmarl.a": {"savmarl.b"}, "savmarl.b": {"savmarl.a"}, "savmarl.c": {"savmarl.a"}}
    assert cycles_of(graph) == [["savmarl.a", "savmarl.b"]]
    assert cycles_of({"savmarl.a": {"savmarl.b"}, "savmarl.b": set()}) == []
