"""``config/fmvnet_node.yaml``, written from the parameter table (:data:`parameters.PARAMETERS`).

The file is the table's defaults, each under its description, range or choices and whether it
is live, so that it cannot drift from what the node declares; the sensor names come from
``config/sensors.yaml``. After changing the table, write it anew::

    python -m fmvnet_core.runtime.parameter_file > config/fmvnet_node.yaml

(a test checks that the committed file is what this writes).
"""

from __future__ import annotations

import json
import sys
import textwrap

from fmvnet_core.runtime.parameters import NODE_NAME, PARAMETERS, ParameterSpec, described, is_live, takes_effect

HEADER = f"""\
# Parameters of {NODE_NAME} (fmvnet_ros/node.py) and fmvnet_lifecycle_node, every one with its default.
# Use:  {NODE_NAME} --ros-args --params-file config/fmvnet_node.yaml -p model_path:=/path/model.onnx
# or the launch files fmvnet_ros/launch/fmvnet.launch.{{xml,py}}. They are read at start-up (at
# configure for fmvnet_lifecycle_node); an invalid value stops the node there (fails configure)
# with a message naming it. The ones marked "Live" can also be set while the node runs
# (ros2 param set /{NODE_NAME} NAME VALUE): checked the same way, refused with the reason if
# invalid, taken from the next scan. All others are read-only; `ros2 param describe` says why.
# Written from fmvnet_core/runtime/parameters.py by `python -m fmvnet_core.runtime.parameter_file`: change the
# table there and write this file anew rather than editing it.
"""
WIDTH = 100  # of a comment line, its indent included
NBSP = "\u00a0"


def _comment(spec: ParameterSpec, indent: str) -> list[str]:
    """The comment lines above a parameter: description, choices or range, sensors, liveness."""
    text = described(spec)
    if spec.choices is not None:
        text += f" One of: {', '.join(spec.choices)}."
    if spec.range is not None:  # one unbreakable phrase (NBSP while wrapping)
        text += f" Range:{NBSP}{spec.range[0]:g}{NBSP}..{NBSP}{spec.range[1]:g}."
    lines = [line.replace(NBSP, " ") for line in textwrap.wrap(text, WIDTH - len(indent) - 2, break_on_hyphens=False)]
    if is_live(spec.name):
        lines.append(f"Live: takes effect from {takes_effect(spec)}.")
    return [f"{indent}# {line}" for line in lines]


def parameter_file_text() -> str:
    """The text of ``config/fmvnet_node.yaml``: every parameter, nested by the dots of its name."""
    lines = [*HEADER.splitlines(), f"{NODE_NAME}:", "  ros__parameters:"]
    opened: list[str] | None = None  # the sections of the parameter before
    for spec in PARAMETERS:
        *sections, key = spec.name.split(".")
        if sections != opened:
            shared = 0
            while opened is not None and shared < min(len(opened), len(sections)) and opened[shared] == sections[shared]:
                shared += 1
            lines.append("")
            lines += [f"    {'  ' * depth}{sections[depth]}:" for depth in range(shared, len(sections))]
            opened = sections
        indent = "    " + "  " * len(sections)
        lines += _comment(spec, indent)
        lines.append(f"{indent}{key}: {json.dumps(spec.default)}")
    return "\n".join(lines) + "\n"


def main() -> int:
    sys.stdout.write(parameter_file_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
