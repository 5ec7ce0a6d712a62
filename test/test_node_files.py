"""What of fmvnet_node needs no middleware: its shipped parameter and launch files, the
runtime's imports, and its PointCloud2 messages built and parsed in this process.

The node over real DDS is tested in test_node.py.
"""

from __future__ import annotations

import ast
import re
import runpy
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from fmvnet_core.runtime import topics
from fmvnet_core.runtime.parameters import LIVE_PARAMETERS, PARAMETERS
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.readers import read_kitti_scan
from fmvnet_ros.messages import array_message

from ros_helpers import NODE_NAME, PARAM_FILE, REPO, kitti_cloud

# --- the shipped files ----------------------------------------------------------------------------

def _flatten(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _normalised(text: str) -> str:
    """Whitespace runs as one space; a word hyphenated across a line break joined again."""
    return " ".join(re.sub(r"(?<=\w-)\n\s*", "", text).split())


def _key_comments(text: str) -> dict[str, str]:
    """Dotted parameter name (below ros__parameters) -> the comment lines just above its key."""
    out, comments, stack = {}, [], []  # stack: (indent, key) of the enclosing mappings
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            comments.append(stripped[1:].strip())
            continue
        match = re.match(r"( *)([\w.]+):", line)
        if match:
            indent = len(match.group(1))
            while stack and stack[-1][0] >= indent:
                stack.pop()
            stack.append((indent, match.group(2)))
            names = [key for _, key in stack]
            if names[:2] == ["fmvnet_node", "ros__parameters"] and len(names) > 2:
                out[".".join(names[2:])] = _normalised("\n".join(comments))
        comments = []  # a comment block belongs to the very next line only
    return out


def test_parameter_file_documents_every_parameter_with_its_default():
    text = PARAM_FILE.read_text()
    shipped = _flatten(yaml.safe_load(text)["fmvnet_node"]["ros__parameters"])
    assert shipped == {spec.name: spec.default for spec in PARAMETERS}
    comments = _key_comments(text)
    for spec in PARAMETERS:  # each parameter is preceded by its whole description
        assert comments[spec.name].startswith(_normalised(spec.description)), (
            f"{spec.name}: the comment above it\n  {comments[spec.name]!r}\ndoes not begin with its "
            f"description\n  {_normalised(spec.description)!r}")
        assert ("Live: takes effect from the next" in comments[spec.name]) == (spec.name in LIVE_PARAMETERS), spec.name


def _launch_py() -> tuple[str, ast.Module]:
    source = (REPO / "fmvnet_ros" / "launch" / "fmvnet.launch.py").read_text()
    return source, ast.parse(source)


def _calls(tree: ast.Module, action: str) -> list[dict[str, ast.expr]]:
    """The keyword arguments of each call of ``action`` in the launch file."""
    return [{k.arg: k.value for k in n.keywords if k.arg} for n in ast.walk(tree)
            if isinstance(n, ast.Call) and getattr(n.func, "id", None) == action]


def _launch_arguments(tree: ast.Module) -> dict[str, ast.expr]:
    """The launch file's ARGUMENTS: name -> default."""
    return {ast.literal_eval(e.elts[0]): e.elts[1] for n in ast.walk(tree) if isinstance(n, ast.Assign)
            and getattr(n.targets[0], "id", None) == "ARGUMENTS" for e in n.value.elts}


def test_launch_files_start_the_node_with_the_parameter_file():
    root = ET.parse(REPO / "fmvnet_ros" / "launch" / "fmvnet.launch.xml").getroot()
    plain, managed = [n for n in root.findall("node") if n.get("pkg") == "fmvnet_ros"]
    assert (plain.get("pkg"), plain.get("exec"), plain.get("name")) == ("fmvnet_ros", "fmvnet_node", NODE_NAME)
    assert (managed.get("pkg"), managed.get("exec"), managed.get("name")) == ("fmvnet_ros", "fmvnet_lifecycle_node",
                                                                            NODE_NAME)
    assert (plain.get("unless"), managed.get("if")) == ("$(var managed)", "$(var managed)")  # one or the other
    for node in (plain, managed):
        assert node.find("param[@from]").get("from") == "$(var params_file)"
        assert node.find("remap").get("from") == topics.INPUT
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    assert args["params_file"].endswith("/config/fmvnet_node.yaml") and args["managed"] == "false"

    source, tree = _launch_py()
    functions = [n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]
    assert "generate_launch_description" in functions
    nodes = {ast.literal_eval(call["executable"]): call for call in _calls(tree, "Node") + _calls(tree, "LifecycleNode")}
    for executable in ("fmvnet_node", "fmvnet_lifecycle_node"):
        given = nodes[executable]
        assert ast.literal_eval(given["package"]) == "fmvnet_ros" and ast.literal_eval(given["name"]) == NODE_NAME
    assert ast.literal_eval(nodes["fmvnet_lifecycle_node"]["namespace"]) == ""
    # autostart: configure, then activate on the configuring -> inactive transition only.
    (handler,) = _calls(tree, "OnStateTransition")
    assert (ast.literal_eval(handler["start_state"]), ast.literal_eval(handler["goal_state"])) == ("configuring", "inactive")
    assert "TRANSITION_CONFIGURE" in source and "TRANSITION_ACTIVATE" in source
    assert "fmvnet_node.yaml" in source and topics.INPUT in source
    assert {"managed", "autostart"} <= set(_launch_arguments(tree))


RVIZ_FILE = REPO / "config" / "fmvnet.rviz"


def test_rviz_config_shows_the_labelled_cloud_in_its_class_colours_and_the_label_image():
    config = yaml.safe_load(RVIZ_FILE.read_text())
    displays = {d["Class"]: d for d in config["Visualization Manager"]["Displays"]}
    cloud = displays["rviz_default_plugins/PointCloud2"]
    assert cloud["Topic"]["Value"] == topics.OUTPUT_TOPIC == "/fmvnet_node/output/labels"
    assert cloud["Color Transformer"] == "RGB8" and cloud["Enabled"] is True
    image = displays["rviz_default_plugins/Image"]
    assert image["Topic"]["Value"] == topics.qualified(topics.LABEL_IMAGE)
    # Best effort hears the node whichever qos.output.reliability it publishes with.
    assert {cloud["Topic"]["Reliability Policy"], image["Topic"]["Reliability Policy"]} == {"Best Effort"}
    fixed_frame = config["Visualization Manager"]["Global Options"]["Fixed Frame"]
    assert fixed_frame == "velodyne"  # what kitti2bag writes, and the launch files' default
    root = ET.parse(REPO / "fmvnet_ros" / "launch" / "fmvnet.launch.xml").getroot()
    assert {a.get("name"): a.get("default") for a in root.findall("arg")}["fixed_frame"] == fixed_frame
    _, tree = _launch_py()
    assert ast.literal_eval(_launch_arguments(tree)["fixed_frame"]) == fixed_frame


def test_rviz_config_is_installed_with_the_package(monkeypatch):
    import setuptools

    given: dict = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kwargs: given.update(kwargs))  # setup.py's arguments, not a build
    monkeypatch.chdir(REPO)  # its globs are relative
    runpy.run_path(str(REPO / "setup.py"))
    installed = {f"{folder}/{Path(file).name}" for folder, files in given["data_files"] for file in files}
    assert {"share/fmvnet_ros/config/fmvnet.rviz", "share/fmvnet_ros/launch/fmvnet.launch.py",
            "share/fmvnet_ros/launch/fmvnet.launch.xml"} <= installed


def test_launch_files_start_rviz_with_the_shipped_config_when_asked():
    root = ET.parse(REPO / "fmvnet_ros" / "launch" / "fmvnet.launch.xml").getroot()
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    assert args["rviz"] == "false" and args["rviz_config"] == "$(find-pkg-share fmvnet_ros)/config/fmvnet.rviz"
    (rviz,) = [n for n in root.findall("node") if n.get("exec") == "rviz2"]
    assert (rviz.get("pkg"), rviz.get("if")) == ("rviz2", "$(var rviz)")
    assert rviz.get("args") == "-d $(var rviz_config) -f $(var fixed_frame)"

    _, tree = _launch_py()
    arguments = _launch_arguments(tree)
    assert ast.literal_eval(arguments["rviz"]) == "false"
    assert [ast.literal_eval(part) for part in arguments["rviz_config"].args[0].elts[1:]] == ["config", "fmvnet.rviz"]
    (rviz_node,) = [call for call in _calls(tree, "Node") if ast.literal_eval(call["executable"]) == "rviz2"]
    assert [a.args[0].value if isinstance(a, ast.Call) else a.value for a in rviz_node["arguments"].elts] == [
        "-d", "rviz_config", "-f", "fixed_frame"]
    rviz_function = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "_rviz")
    assert "'rviz'" in ast.unparse(rviz_function.body[0].test)  # started only with rviz:=true


# --- the messages ---------------------------------------------------------------------------------

@pytest.mark.parametrize("frame_id", ["", "a", "abc", "velodyne_top"])  # every string alignment
def test_serialized_cloud_is_read_without_copying_the_points(kitti_sequence, frame_id):
    from rclpy.serialization import serialize_message

    from fmvnet_core.scan.cdr import CdrError
    from fmvnet_ros.messages import parse_cloud

    points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")[:5000]
    cloud = kitti_cloud(points, np.arange(len(points)) % 64)
    msg = array_message(cloud, 1_600_000_000_123_456_789, frame_id)
    msg.is_dense = True
    raw = serialize_message(msg)
    parsed = parse_cloud(raw)
    assert (parsed.header.frame_id, parsed.header.stamp.sec, parsed.header.stamp.nanosec) == (
        frame_id, 1_600_000_000, 123_456_789)
    cloud = parsed.buffer
    assert (cloud.height, cloud.width, cloud.point_step, cloud.row_step, cloud.is_bigendian,
            cloud.is_dense) == (1, len(points), 22, 22 * len(points), False, True)
    assert [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields] == [
        (f.name, f.offset, f.datatype, f.count) for f in msg.fields]
    assert cloud.data.obj is raw and bytes(cloud.data) == bytes(msg.data)
    with pytest.raises(CdrError, match="ends after"):
        parse_cloud(raw[:-100])


def test_cloud_message_keeps_the_buffer_it_is_given():
    import array

    from std_msgs.msg import Header

    from fmvnet_ros.messages import cloud_message

    # An unchecked message (rclpy's default) would copy the buffer into a new array.array.
    buffer = array.array("B", bytes(range(24)))
    msg = cloud_message(Header(frame_id="lidar"), pc.CloudBuffer(buffer, (pc.Field("x", 0, pc.FLOAT32),), 6, 1, 4, 24))
    assert msg.data is buffer
    assert (msg.width, msg.height, msg.point_step, msg.row_step, msg.header.frame_id) == (6, 1, 4, 24, "lidar")
