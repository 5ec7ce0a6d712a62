"""What of fmvnet_node needs no middleware: its shipped parameter and launch files, the
runtime's imports, and its PointCloud2 messages built and parsed in this process.

The node over real DDS is tested in test_node.py.
"""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.readers import read_kitti_scan
from fmvnet_ros import topics
from fmvnet_ros.messages import array_message
from fmvnet_ros.parameters import LIVE_PARAMETERS, PARAMETERS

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


def test_launch_files_start_the_node_with_the_parameter_file():
    root = ET.parse(REPO / "fmvnet_ros" / "launch" / "fmvnet.launch.xml").getroot()
    plain, managed = root.findall("node")
    assert (plain.get("pkg"), plain.get("exec"), plain.get("name")) == ("fmvnet_ros", "fmvnet_node", NODE_NAME)
    assert (managed.get("pkg"), managed.get("exec"), managed.get("name")) == ("fmvnet_ros", "fmvnet_lifecycle_node",
                                                                            NODE_NAME)
    assert (plain.get("unless"), managed.get("if")) == ("$(var managed)", "$(var managed)")  # one or the other
    for node in (plain, managed):
        assert node.find("param[@from]").get("from") == "$(var params_file)"
        assert node.find("remap").get("from") == topics.INPUT
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    assert args["params_file"].endswith("/config/fmvnet_node.yaml") and args["managed"] == "false"

    source = (REPO / "fmvnet_ros" / "launch" / "fmvnet.launch.py").read_text()
    tree = ast.parse(source)
    functions = [n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]
    assert "generate_launch_description" in functions

    def keywords(action: str) -> dict:
        return {k.arg: k.value for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", None) == action for k in n.keywords}

    for action, executable in (("Node", "fmvnet_node"), ("LifecycleNode", "fmvnet_lifecycle_node")):
        given = keywords(action)
        assert ast.literal_eval(given["executable"]) == executable
        assert ast.literal_eval(given["package"]) == "fmvnet_ros" and ast.literal_eval(given["name"]) == NODE_NAME
    assert ast.literal_eval(keywords("LifecycleNode")["namespace"]) == ""
    # autostart: configure, then activate on the configuring -> inactive transition only.
    handler = keywords("OnStateTransition")
    assert (ast.literal_eval(handler["start_state"]), ast.literal_eval(handler["goal_state"])) == ("configuring", "inactive")
    assert "TRANSITION_CONFIGURE" in source and "TRANSITION_ACTIVATE" in source
    assert "fmvnet_node.yaml" in source and topics.INPUT in source
    assert {"managed", "autostart"} <= {ast.literal_eval(e.elts[0]) for n in ast.walk(tree) if isinstance(n, ast.Assign)
                                        and getattr(n.targets[0], "id", None) == "ARGUMENTS" for e in n.value.elts}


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
