"""``config/fmvnet_node.yaml`` and the README's parameter table, written from the node's
parameters (:data:`parameters.PARAMETERS`, the fields of its settings tree).

The file is the parameters' defaults, each under its description, range or choices and whether
it is live; the table gives the same per parameter; so neither can drift from what the node
declares. The sensor names come from ``config/sensors.yaml``. After changing a parameter, write
both anew (``--write``; without it, the file goes to stdout)::

    python -m fmvnet_core.runtime.parameter_file --write

(a test checks that the committed files are what this writes).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
from pathlib import Path

import yaml

from fmvnet_core.errors import DataError
from fmvnet_core.runtime.parameters import NODE_NAME, PARAMETERS, ParameterSpec, described

HEADER = f"""\
# Parameters of {NODE_NAME} (fmvnet_ros/node.py) and fmvnet_lifecycle_node, every one with its default.
# Use:  {NODE_NAME} --ros-args --params-file config/fmvnet_node.yaml -p model_path:=/path/model.onnx
# or the launch files fmvnet_ros/launch/fmvnet.launch.{{xml,py}}. They are read at start-up (at
# configure for fmvnet_lifecycle_node); an invalid value stops the node there (fails configure)
# with a message naming it. The ones marked "Live" can also be set while the node runs
# (ros2 param set /{NODE_NAME} NAME VALUE): checked the same way, refused with the reason if
# invalid, taken from the next scan. All others are read-only; `ros2 param describe` says why.
# Written from fmvnet_core/runtime/parameters.py by `python -m fmvnet_core.runtime.parameter_file --write`:
# change the parameter there and write this file anew rather than editing it.
"""
WIDTH = 100  # of a comment line, its indent included
NBSP = "\u00a0"


#: The lines around the README's parameter table, which the table replaces between them.
TABLE_BEGIN = "<!-- parameters: written by `python -m fmvnet_core.runtime.parameter_file --write` -->"
TABLE_END = "<!-- end of parameters -->"
SOURCE_ROOT = Path(__file__).resolve().parents[2]


def _constraints(spec: ParameterSpec) -> str:
    """`` One of: ...`` and `` Range: low .. high.`` of a parameter, as the file and the table say them."""
    text = ""
    if spec.choices is not None:
        text += f" One of: {', '.join(spec.choices)}."
    if spec.range is not None:  # one unbreakable phrase (NBSP while wrapping)
        text += f" Range:{NBSP}{spec.range[0]:g}{NBSP}..{NBSP}{spec.range[1]:g}."
    return text


def _comment(spec: ParameterSpec, indent: str) -> list[str]:
    """The comment lines above a parameter: description, choices or range, sensors, liveness."""
    text = described(spec) + _constraints(spec)
    lines = [line.replace(NBSP, " ") for line in textwrap.wrap(text, WIDTH - len(indent) - 2, break_on_hyphens=False)]
    if spec.live:
        lines.append(f"Live: takes effect from {spec.takes_effect}.")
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


def readme_table() -> str:
    """The README's parameter table: one row per parameter, in the file's order, live ones marked."""
    rows = [TABLE_BEGIN, "| parameter | default | meaning |", "|---|---|---|"]
    for spec in PARAMETERS:
        default = yaml.safe_dump(spec.default, default_flow_style=True, width=1000).removesuffix("\n...\n").strip()
        meaning = (described(spec) + _constraints(spec)).replace(NBSP, " ").replace("|", "\\|")
        rows.append(f"| `{spec.name}`{' (live)' if spec.live else ''} | `{default}` | {meaning} |")
    return "\n".join([*rows, TABLE_END]) + "\n"


def readme_with_table(readme: str) -> str:
    """``readme`` with the text from :data:`TABLE_BEGIN` to :data:`TABLE_END` replaced by :func:`readme_table`."""
    begin, end = readme.find(TABLE_BEGIN), readme.find(TABLE_END)
    if begin < 0 or end < begin:
        raise DataError(f"the README has no parameter table between {TABLE_BEGIN!r} and {TABLE_END!r}")
    return readme[:begin] + readme_table() + readme[end + len(TABLE_END) + 1:]


def _replace(path: Path, text: str) -> None:
    """``path`` holds ``text``: written beside it, then renamed over it, so never half written."""
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text)
    os.replace(partial, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmvnet_core.runtime.parameter_file", description=__doc__.split("\n")[0])
    parser.add_argument("--write", action="store_true",
                        help="write config/fmvnet_node.yaml and the README's parameter table of the source tree")
    args = parser.parse_args(argv)
    if not args.write:
        sys.stdout.write(parameter_file_text())
        return 0
    readme = SOURCE_ROOT / "README.md"
    try:
        table = readme_with_table(readme.read_text())
    except (OSError, DataError) as err:
        print(f"error: {readme}: {err}", file=sys.stderr)
        return 1
    _replace(SOURCE_ROOT / "config" / "fmvnet_node.yaml", parameter_file_text())
    _replace(readme, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
