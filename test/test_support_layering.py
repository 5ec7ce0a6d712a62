"""fmvnet_core.support is the bottom layer: it imports the error hierarchy and itself, no
pipeline stage (projection imports support; the reverse, even for a type, made a cycle)."""

from __future__ import annotations

from fmvnet_core.tools.imports import import_graph


def test_support_imports_no_pipeline_sub_package():
    graph = import_graph()
    support = {module for module in graph if module.split(".")[:2] == ["fmvnet_core", "support"]}
    assert "fmvnet_core.support.images" in support
    allowed = support | {"fmvnet_core.errors"}
    beyond = {module: sorted(imported for imported in graph[module] if imported.startswith("fmvnet") and imported not in allowed)
              for module in support}
    assert {module: imported for module, imported in beyond.items() if imported} == {}
