"""The runtime path stays light: importing the node (and what it runs per scan) loads neither torch
nor the plotting, imaging and progress-bar libraries of the commands. Checked in a fresh
interpreter, by looking at ``sys.modules``: the one test of the torch ban, on every module of
``fmvnet_ros`` but the commands and benchmarks (the node's entry points, the lifecycle node,
the live replay) and on every module of ``fmvnet_core.runtime`` (the labeller, the offline
replay, ...), with everything they import."""

from __future__ import annotations

import json
import subprocess
import sys

from fmvnet_core.tools.imports import module_files

HEAVY = ("torch", "matplotlib", "PIL", "tqdm")
#: fmvnet_ros's modules outside its commands, benchmarks and launch files, the per-scan runtime
#: (fmvnet_core.runtime) and the core the node runs.
RUNTIME_MODULES = tuple(name for name in module_files() if (name.startswith("fmvnet_ros.")
                        and name.split(".")[1] not in ("commands", "benchmarks", "launch"))
                        or name.startswith("fmvnet_core.runtime")) + (
    "fmvnet_core.projection.pipeline", "fmvnet_core.inference.engine")


def _loaded_after_importing(modules: tuple[str, ...]) -> list[str]:
    code = (
        "import importlib, json, sys\n"
        f"for name in {list(modules)!r}: importlib.import_module(name)\n"
        f"print(json.dumps(sorted(m for m in {list(HEAVY)!r} if m in sys.modules)))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_importing_the_node_loads_no_torch_and_no_command_libraries():
    assert {"fmvnet_ros.node", "fmvnet_ros.lifecycle_node", "fmvnet_core.runtime.labeller"} <= set(RUNTIME_MODULES)
    assert _loaded_after_importing(RUNTIME_MODULES) == []


def test_the_check_sees_a_heavy_import():
    assert "torch" in _loaded_after_importing(("fmvnet_core.models",))
