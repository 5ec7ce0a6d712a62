"""The import layering, read from the source: no command or benchmark imports a command, and
fmvnet_core never imports fmvnet_ros."""

from __future__ import annotations

from fmvnet_core.tools.imports import import_graph, is_command, layering_violations


def test_no_command_or_benchmark_imports_a_command():
    assert layering_violations(import_graph()) == []


def test_the_graph_sees_the_commands_and_their_libraries():
    graph = import_graph()
    assert is_command("fmvnet_ros.commands.replay") and not is_command("fmvnet_ros.offline")
    assert {"fmvnet_ros.offline", "fmvnet_ros.live"} <= graph["fmvnet_ros.commands.replay"]
    assert "fmvnet_ros.benchmarks.offline_stages" in graph["fmvnet_ros.commands.bench"]  # the command is glue over it
    assert "fmvnet_core.data.bag_scans" in graph["fmvnet_ros.commands.demo"]  # function-level and top-level imports alike
