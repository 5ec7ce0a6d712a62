"""The import layering, read from the source: no command or benchmark imports a command,
fmvnet_core never imports fmvnet_ros, and no two sub-packages of fmvnet_core import each other."""

from __future__ import annotations

from fmvnet_core.tools.imports import import_graph, is_command, layering_violations


def subpackage_edges(graph: dict[str, set[str]]) -> dict[tuple[str, str], list[str]]:
    """(importing sub-package, imported sub-package) -> the module imports that make the edge.
    A sub-package is a folder of fmvnet_core (its ``__init__`` included, as ``from ..datasets
    import Scan`` reads); fmvnet_core's top-level module ``errors`` and fmvnet_ros are no
    sub-package: every layer may use the former."""
    packages = {module.split(".")[1] for module in graph if module.startswith("fmvnet_core.") and module.count(".") > 1}

    def subpackage(module: str) -> str | None:
        parts = module.split(".")
        return parts[1] if parts[0] == "fmvnet_core" and len(parts) > 1 and parts[1] in packages else None

    edges: dict[tuple[str, str], list[str]] = {}
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            source, sink = subpackage(module), subpackage(target)
            if source and sink and source != sink:
                edges.setdefault((source, sink), []).append(f"{module} -> {target}")
    return edges


def mutual_imports(graph: dict[str, set[str]]) -> list[str]:
    """``a <-> b: the imports both ways`` for every pair of sub-packages that import each other."""
    edges = subpackage_edges(graph)
    return [f"{a} <-> {b}: {edges[a, b] + edges[b, a]}" for a, b in sorted(edges) if a < b and (b, a) in edges]


def test_no_command_or_benchmark_imports_a_command():
    assert layering_violations(import_graph()) == []


def test_no_two_subpackages_of_fmvnet_core_import_each_other():
    assert mutual_imports(import_graph()) == []


def test_the_graph_sees_the_commands_and_their_libraries():
    graph = import_graph()
    assert is_command("fmvnet_ros.commands.replay") and not is_command("fmvnet_core.runtime.offline")
    assert {"fmvnet_core.runtime.offline", "fmvnet_ros.live"} <= graph["fmvnet_ros.commands.replay"]
    assert "fmvnet_ros.benchmarks.offline_stages" in graph["fmvnet_ros.commands.bench"]  # the command is glue over it
    assert "fmvnet_core.data.bag_scans" in graph["fmvnet_ros.commands.demo"]  # function-level and top-level imports alike


def test_the_subpackage_check_sees_a_mutual_import():
    graph = {"fmvnet_core.training.trainer": {"fmvnet_core.evaluation.metrics", "fmvnet_core.errors"},
             "fmvnet_core.evaluation.metrics": {"fmvnet_core.training"},  # `from ..training import x`
             "fmvnet_core.training": {"fmvnet_core.training.setting"},
             "fmvnet_core.errors": set(), "fmvnet_core.training.setting": set()}
    assert mutual_imports(graph) == ["evaluation <-> training: ['fmvnet_core.evaluation.metrics -> "
                                     "fmvnet_core.training', 'fmvnet_core.training.trainer -> "
                                     "fmvnet_core.evaluation.metrics']"]
    graph["fmvnet_core.evaluation.metrics"] = set()
    assert mutual_imports(graph) == []
