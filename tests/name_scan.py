"""Find the places that tell registered names apart by comparing them to strings.

The decisions (`savmarl.envs.decisions`) and the algorithms (`savmarl.policies.algorithms`)
are each described once, by an object the rest of savmarl asks; a comparison such as
``config.algorithm == "ppo"`` elsewhere is the branching those objects replace.
"""

from __future__ import annotations

import ast
from collections.abc import Collection
from pathlib import Path

SOURCES = ("savmarl", "policies", "experiments")
"""The package's source folders."""


def _literal_names(node: ast.AST, names: Collection[str], table: str) -> set[str]:
    """The ``names`` an operand spells out: a string, a tuple, list or set of them, or an
    index into the tuple ``table`` (``DECISIONS[0]``)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return {node.value} & set(names)
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return set().union(*(_literal_names(e, names, table) for e in node.elts))
    if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name):
        return set(names) if node.value.id == table else set()
    return set()


def name_comparisons(
    source: str, names: Collection[str], table: str
) -> list[tuple[int, list[str]]]:
    """(line, names) of every comparison (``==``, ``!=``, ``in``, ``match``) in ``source`` of
    a value against one of ``names`` written out."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            hit = set().union(*(_literal_names(o, names, table) for o in operands))
        elif isinstance(node, ast.MatchValue):
            hit = _literal_names(node.value, names, table)
        else:
            continue
        if hit:
            found.append((node.lineno, sorted(hit)))
    return found


def name_comparisons_under(
    root: Path, names: Collection[str], table: str, owner: str
) -> dict[str, list[tuple[int, list[str]]]]:
    """`name_comparisons` of every package source under ``root`` but ``owner``, the module
    that describes the names."""
    found = {}
    for folder in SOURCES:
        for path in sorted((root / folder).rglob("*.py")):
            name = path.relative_to(root).as_posix()
            hits = name_comparisons(path.read_text(encoding="utf-8"), names, table)
            if hits and name != owner:
                found[name] = hits
    return found
