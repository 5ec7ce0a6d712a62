"""The quick tier, ``python -m pytest -m "not slow"``, still touches every module: each module of
fmvnet_core and fmvnet_ros (launch files aside) is imported, itself or by a module it imports,
by a test file with a test the tier runs. A test file's imports count, its helpers', the module
names it gives ``python -m`` or a subprocess, and the ``fmvnet`` subcommands it names (their
modules, which ``fmvnet_ros.cli`` imports by name); importing a module imports its packages."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from conftest import COLLECTED, SLOW, is_listed

from fmvnet_core.tools.imports import import_graph
from fmvnet_ros.cli import COMMANDS

TEST_DIR = Path(__file__).resolve().parent


def _names_in(path: Path, known: set[str], seen: set[Path]) -> set[str]:
    """Project modules a test file (and the test helpers it imports) imports or names as a string."""
    seen.add(path)
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in COMMANDS:
            names = [COMMANDS[node.value][0]]  # fmvnet(["export", ...])
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in known:
            names = [node.value]  # "-m", "fmvnet_ros.cli" and the like
        else:
            continue
        for name in names:
            helper = TEST_DIR / f"{name}.py"
            if "." not in name and helper.is_file() and helper not in seen:
                found |= _names_in(helper, known, seen)
            while name and name not in known:  # `from package import function` -> package
                name = name.rpartition(".")[0]
            if name:
                found.add(name)
    return found


def untouched_modules(test_files: set[Path]) -> list[str]:
    """The modules that none of ``test_files`` reaches through its imports."""
    graph = {module: targets for module, targets in import_graph().items() if ".launch." not in module}
    reached: set[str] = set()
    for path in test_files:
        reached |= _names_in(path, set(graph), set())
    todo = list(reached)
    while todo:
        module = todo.pop()
        packages = [module.rsplit(".", depth)[0] for depth in range(1, module.count(".") + 1)]
        for target in [*graph.get(module, ()), *(package for package in packages if package in graph)]:
            if target not in reached:
                reached.add(target)
                todo.append(target)
    return sorted(set(graph) - reached)


def test_the_quick_tier_touches_every_module(request: pytest.FixtureRequest):
    collected = request.config.stash.get(COLLECTED, [])
    if {item.path for item in collected} != set(TEST_DIR.glob("test_*.py")):
        pytest.skip("checks the quick tier only when the whole test folder is collected")
    quick = {item.path for item in collected if item.get_closest_marker("slow") is None}
    assert untouched_modules(quick) == []


def test_every_listed_slow_test_exists(request: pytest.FixtureRequest):
    collected = request.config.stash.get(COLLECTED, [])
    if {item.path for item in collected} != set(TEST_DIR.glob("test_*.py")):
        pytest.skip("checks the list only when the whole test folder is collected")
    assert [entry for entry in SLOW if not any(is_listed(item.nodeid, (entry,)) for item in collected)] == []


def test_the_check_sees_a_module_no_quick_test_imports(tmp_path: Path):
    test_file = tmp_path / "test_one.py"
    test_file.write_text("from fmvnet_core.scan import rings\n")
    untouched = untouched_modules({test_file})
    assert "fmvnet_core.inference.export" in untouched and "fmvnet_ros.cli" in untouched
    assert not {"fmvnet_core.scan.rings", "fmvnet_core.scan", "fmvnet_core"} & set(untouched)
