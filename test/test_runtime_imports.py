"""The runtime path stays light: importing the node (and what it runs per scan) loads neither torch
nor the plotting, imaging and progress-bar libraries of the commands. Checked in a fresh
interpreter, by looking at ``sys.modules``."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "matplotlib", "PIL", "tqdm")
RUNTIME_MODULES = ("fmvnet_ros.node", "fmvnet_ros.lifecycle_node", "fmvnet_ros.bringup", "fmvnet_ros.labeller", "fmvnet_ros.scan_io", "fmvnet_ros.scan_input", "fmvnet_ros.messages",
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
    assert _loaded_after_importing(RUNTIME_MODULES) == []


def test_the_check_sees_a_heavy_import():
    assert "torch" in _loaded_after_importing(("fmvnet_core.models",))
