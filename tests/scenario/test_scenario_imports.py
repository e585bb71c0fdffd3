"""The scenario modules import one another without a cycle, lazy imports included."""

from __future__ import annotations

from tests.test_layout import imports_of, module_files


def _scenario_graph() -> dict[str, set[str]]:
    modules = {m: p for m, p in module_files().items() if m.startswith("savmarl.scenario")}
    return {
        module: {name for name, _ in imports_of(path, module) if name in modules} - {module}
        for module, path in modules.items()
    }


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of the graph, as the modules along it, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        path.append(module)
        for other in sorted(graph[module]):
            if state.get(other) == 1:
                return [*path[path.index(other) :], other]
            if other not in state and (found := visit(other)):
                return found
        path.pop()
        state[module] = 2
        return None

    for module in sorted(graph):
        if module not in state and (found := visit(module)):
            return found
    return None


def test_no_import_cycle_among_the_scenario_modules():
    cycle = _cycle(_scenario_graph())
    assert cycle is None, " -> ".join(cycle or [])


def test_the_cycle_check_sees_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_model_knows_no_file_format():
    graph = _scenario_graph()
    assert not any(m.startswith("savmarl.scenario.folder") for m in graph["savmarl.scenario.model"])
