"""fmvnet_node as its own process over real DDS: real scans in, labelled clouds out.

The node runs as the installed ``fmvnet_node`` executable with the shipped parameter file, a
random-init Fast FMVNet exported into tmp and reliable input QoS; this process publishes real
SemanticKITTI / nuScenes scans and compares what comes back with the offline pipeline
(``Pipeline`` + ``InferenceEngine`` on the same scan and model).
"""

from __future__ import annotations

import ast
import re
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.data.bags import cloud_from_message
from fmvnet_core.scan.readers import read_kitti_scan, read_nuscenes_scan
from fmvnet_core.scan.rings import ring_indices, top_first_rows
from fmvnet_ros.messages import array_message
from fmvnet_ros.parameters import LIVE_PARAMETERS, PARAMETERS

from helpers import structured_cloud
from ros_helpers import NODE_NAME, PARAM_FILE, REPO, THREADS, NodeProcess, Peer, export_random_model, wait_until
from ros_helpers import offline_engine as _engine
from ros_helpers import offline_labels as _offline

LABELS = f"/{NODE_NAME}/output/labels"
FILTERED = f"/{NODE_NAME}/output/filtered"
RANGE_IMAGE = f"/{NODE_NAME}/debug/range_image"
LABEL_IMAGE = f"/{NODE_NAME}/debug/label_image"
TOTAL_MS = f"/{NODE_NAME}/debug/processing_time/total_ms"
LATENCY_MS = f"/{NODE_NAME}/debug/pipeline_latency_ms"

# x y z intensity (f32), ring (u16): 18 bytes, padded to an odd 22 to exercise the byte copy.
KITTI_DTYPE = np.dtype({"names": ["x", "y", "z", "intensity", "ring"],
                        "formats": ["<f4", "<f4", "<f4", "<f4", "<u2"],
                        "offsets": [0, 4, 8, 12, 16], "itemsize": 22})


# --- files that need no middleware -----------------------------------------------------------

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
        assert node.find("remap").get("from") == "~/input/points"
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
    assert "fmvnet_node.yaml" in source and "~/input/points" in source
    assert {"managed", "autostart"} <= {ast.literal_eval(e.elts[0]) for n in ast.walk(tree) if isinstance(n, ast.Assign)
                                        and getattr(n.targets[0], "id", None) == "ARGUMENTS" for e in n.value.elts}


def test_runtime_path_never_imports_torch():
    for path in (REPO / "fmvnet_ros").rglob("*.py"):
        for line in path.read_text().splitlines():
            stripped = line.strip()
            assert not stripped.startswith(("import torch", "from torch")), f"{path}: {line}"


# --- the node over DDS -------------------------------------------------------------------------

@pytest.mark.parametrize("frame_id", ["", "a", "abc", "velodyne_top"])  # every string alignment
def test_serialized_cloud_is_read_without_copying_the_points(kitti_sequence, frame_id):
    from rclpy.serialization import serialize_message

    from fmvnet_core.scan.cdr import CdrError
    from fmvnet_ros.messages import parse_cloud

    points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")[:5000]
    cloud = _kitti_cloud(points, np.arange(len(points)) % 64)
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
    msg = cloud_message(Header(frame_id="lidar"), [pc.Field("x", 0, pc.FLOAT32)], 4, buffer, 6)
    assert msg.data is buffer
    assert (msg.width, msg.height, msg.point_step, msg.row_step, msg.header.frame_id) == (6, 1, 4, 24, "lidar")


def _kitti_cloud(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    return structured_cloud(points, KITTI_DTYPE, ring=ring)


@pytest.fixture(scope="module")
def kitti_scans(kitti_sequence):
    scans = []
    for name in ("000000", "000001", "000002"):
        points = read_kitti_scan(kitti_sequence / "velodyne" / f"{name}.bin")
        scans.append((points, ring_indices(points).ring_index))
    return scans


@pytest.fixture(scope="module")
def kitti_model(tmp_path_factory, kitti_scans):
    path = tmp_path_factory.mktemp("models") / "kitti_64x512.onnx"
    return export_random_model(path, "semantickitti", 64, 512, [kitti_scans[0][0]], [kitti_scans[0][1]])


def _topics():
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Image, PointCloud2
    from std_msgs.msg import Float64

    return {LABELS: PointCloud2, FILTERED: PointCloud2, RANGE_IMAGE: Image, LABEL_IMAGE: Image,
            TOTAL_MS: Float64, LATENCY_MS: Float64, "/diagnostics": DiagnosticArray}


@pytest.fixture(scope="module")
def kitti_node(tmp_path_factory, kitti_model):
    log = tmp_path_factory.mktemp("node") / "fmvnet_node.log"
    # knni_window is not a parameter (a typo users make): warned, the node runs.
    node = NodeProcess(log, {"model_path": kitti_model, "threads": THREADS, "qos.input.reliability": "reliable",
                             "diagnostics.period_s": 0.5, "knni_window": 4})
    peer = Peer(_topics())
    try:
        connected = peer.wait_connected(LABELS, timeout=60)
        assert connected, f"node did not come up:\n{node.stderr_text()}"
        yield node, peer
    finally:
        peer.close()
        rc = node.stop(signal.SIGTERM)
        text = node.stderr_text()
        assert rc == 0 and "Traceback" not in text, f"exit code {rc}:\n{text}"


def _exchange(peer: Peer, msg, topic: str = LABELS, timeout: float = 60.0):
    before = len(peer.received[topic])
    peer.publisher.publish(msg)
    received = peer.wait_for(topic, before + 1, timeout)
    assert len(received) > before, f"no message on {topic} within {timeout} s"
    return received[before]


@pytest.mark.ros
def test_unknown_parameter_overrides_are_warned_at_startup(kitti_node):
    node, _peer = kitti_node
    assert ("knni_window: not parameter(s) of fmvnet_node (see config/fmvnet_node.yaml), ignored; "
            "strict_parameters:=true makes this an error") in node.stderr_text()


@pytest.mark.ros
def test_labelled_kitti_scans_match_the_offline_pipeline(kitti_node, kitti_model, kitti_scans):
    node, peer = kitti_node
    for index, (points, ring) in enumerate(kitti_scans):
        cloud = _kitti_cloud(points, ring)
        stamp_ns = 1_600_000_000_000_000_000 + index * 100_000_000
        out = _exchange(peer, array_message(cloud, stamp_ns, "velodyne"))
        assert (out.header.frame_id, out.header.stamp.sec, out.header.stamp.nanosec) == (
            "velodyne", *divmod(stamp_ns, 1_000_000_000))
        assert (out.height, out.width) == (1, len(points))
        result = cloud_from_message(out)
        for name in KITTI_DTYPE.names:  # every input field, same points, same order, same bytes
            assert result[name].tobytes() == cloud[name].tobytes(), name
        labels, confidence, colors = _offline(kitti_model, points, ring)
        np.testing.assert_array_equal(result["label"], labels)
        np.testing.assert_allclose(result["confidence"], confidence, rtol=0, atol=1e-5)
        np.testing.assert_array_equal(pc.unpack_rgb(result["rgb"]), colors[labels])
        rgb = next(f for f in out.fields if f.name == "rgb")
        assert rgb.datatype == pc.FLOAT32
    # The optional outputs came too, since this peer subscribes to them.
    filtered = peer.wait_for(FILTERED, 3, 10)[-1]
    kept = cloud_from_message(filtered)
    keep = labels != 0  # filtered_classes: [unlabeled]
    records = cloud.view(np.dtype((np.void, KITTI_DTYPE.itemsize)))  # padding bytes included
    assert kept.tobytes() == records[keep].tobytes()
    # The debug images of the last scan (found by its stamp) hold the offline pipeline's images.
    engine, pipeline = _engine(kitti_model)
    prepared = pipeline.preprocess(points, ring)
    label_pixels, _ = engine.run(prepared.tensor)
    stamp = divmod(stamp_ns, 1_000_000_000)
    for topic, encoding, expected in (
        (RANGE_IMAGE, "32FC1", prepared.range_image),
        (LABEL_IMAGE, "rgb8", colors[label_pixels]),
    ):
        image = next(m for m in peer.wait_for(topic, 3, 10) if (m.header.stamp.sec, m.header.stamp.nanosec) == stamp)
        assert (image.height, image.width, image.encoding, image.step) == (64, 512, encoding, expected.strides[0])
        assert bytes(image.data) == np.ascontiguousarray(expected).tobytes(), topic
    totals = [m.data for m in peer.wait_for(TOTAL_MS, 3, 10)]
    assert len(totals) >= 3 and all(t > 0 for t in totals)
    assert len(peer.wait_for(LATENCY_MS, 3, 10)) >= 3


@pytest.mark.ros
def test_organised_cloud_uses_rows_as_rings_and_labels_missing_returns_0(kitti_node, kitti_model, kitti_scans):
    node, peer = kitti_node
    points, ring = kitti_scans[1]
    # Organised 64 x W: row r holds ring r's points in order, the rest of the row missing returns
    # (zeros like Ouster in even rows, NaN in odd rows).
    per_ring = np.bincount(ring, minlength=64)
    width = int(per_ring.max()) + 16
    column = np.arange(len(points)) - np.repeat(np.cumsum(per_ring) - per_ring, per_ring)
    flat = ring * width + column
    dtype = np.dtype({"names": ["x", "y", "z", "intensity"], "formats": ["<f4"] * 4,
                      "offsets": [0, 4, 8, 16], "itemsize": 32})
    cloud = np.zeros(64 * width, dtype=dtype)
    odd_rows = (np.arange(64 * width) // width) % 2 == 1
    for name in ("x", "y", "z"):
        cloud[name][odd_rows] = np.nan
    for i, name in enumerate(dtype.names):
        cloud[name][flat] = points[:, i]
    out = _exchange(peer, array_message(cloud, 1_600_000_001_000_000_000, "os_lidar", height=64))
    assert (out.height, out.width) == (64, width)
    result = cloud_from_message(out)
    for name in dtype.names:
        assert result[name].tobytes() == cloud[name].tobytes(), name
    labels, confidence, _ = _offline(kitti_model, points, ring)
    np.testing.assert_array_equal(result["label"][flat], labels)
    missing = np.ones(len(cloud), dtype=bool)
    missing[flat] = False
    assert not result["label"][missing].any() and not result["confidence"][missing].any()


def _malformed_cases(points: np.ndarray, ring: np.ndarray):
    """(kind in the node's log, message) for each way a scan can be broken."""
    good = _kitti_cloud(points, ring)
    cases = []
    msg = array_message(good, 1, "velodyne")
    msg.data = bytes(msg.data)[: -KITTI_DTYPE.itemsize]
    cases.append(("[size] data has", msg))
    no_z = good[["x", "y", "intensity", "ring"]]
    cases.append(("[missing_xyz] no field z", array_message(no_z, 2, "velodyne")))
    msg = array_message(good, 3, "velodyne")
    msg.fields[4].datatype = 9
    cases.append(("[datatype] field 'ring' has unsupported datatype 9", msg))
    msg = array_message(good, 4, "velodyne")
    msg.is_bigendian = True
    cases.append(("[big_endian]", msg))
    broken = good.copy()
    broken["x"][100] = np.inf
    broken["y"][200] = np.nan
    cases.append(("[non_finite] 2 points", array_message(broken, 5, "velodyne")))
    broken = good.copy()
    broken["ring"][7] = 64
    cases.append(("[ring_range] 1 points have 'ring' outside 0..63", array_message(broken, 6, "velodyne")))
    cases.append(("[empty] the cloud has no points", array_message(good[:0], 7, "velodyne")))
    cases.append(("[too_many_points]", array_message(np.tile(good, 10), 8, "velodyne")))
    return cases


@pytest.mark.ros
def test_malformed_scans_are_logged_once_skipped_and_the_next_scan_comes_out(kitti_node, kitti_model, kitti_scans):
    node, peer = kitti_node
    points, ring = kitti_scans[2]
    for expected, msg in _malformed_cases(points, ring):
        before = len(peer.received[LABELS])
        peer.publisher.publish(msg)
        log = node.wait_for_log(expected, timeout=30)
        assert expected in log, f"no log line {expected!r}:\n{log}"
        assert len(peer.received[LABELS]) == before  # skipped: nothing published
    assert node.process.poll() is None
    out = _exchange(peer, array_message(_kitti_cloud(points, ring), 9, "velodyne"))
    assert out.width == len(points)
    # Repeats are counted, not logged again: once /diagnostics has counted the repeat, the node
    # has handled it (counting and logging happen together), and the log still holds one line.
    peer.publisher.publish(_malformed_cases(points, ring)[3][1])
    counted = wait_until(lambda: peer.diagnostic(NODE_NAME, "malformed: big_endian") == "2", timeout=10)
    assert counted, peer.diagnostic(NODE_NAME, "malformed: big_endian")
    assert peer.diagnostic(NODE_NAME, "malformed: size") == "1"
    assert node.stderr_text().count("[big_endian]") == 1
    # The node runs where and how an engine with the same (default) settings does, and says so.
    engine = _engine(kitti_model)[0]
    assert peer.diagnostic(NODE_NAME, "execution provider") == engine.provider
    assert peer.diagnostic(NODE_NAME, "inference precision") == engine.precision
    timed = peer.diagnostic(NODE_NAME, "runtimes timed at start-up")
    assert [t.split(" ms")[0].rsplit(" ", 1)[0] for t in timed.split("; ")] == [
        f"{t.provider} {t.precision}" for t in engine.timings]
    assert f"{engine.provider} {engine.precision} " in timed and timed.count("(chosen)") == 1
    assert f"on {engine.provider} in {engine.precision}" in node.stderr_text()


@pytest.mark.ros
def test_kitti_rings_renumbered_bottom_first_or_as_laser_ids_give_the_same_labels(kitti_node, kitti_model, kitti_scans):
    node, peer = kitti_node
    points, ring = kitti_scans[1]
    expected, _, _ = _offline(kitti_model, points, ring)
    shuffled = np.random.default_rng(7).permutation(64)  # laser ids in firing order, not by elevation
    for numbering, renumbered in (("bottom-first", 63 - ring), ("interleaved", shuffled[ring])):
        out = cloud_from_message(_exchange(peer, array_message(_kitti_cloud(points, renumbered), 12, "velodyne")))
        assert out["ring"].tobytes() == renumbered.astype(np.uint16).tobytes()  # the input as it came
        np.testing.assert_array_equal(out["label"], expected, err_msg=numbering)
        assert f"now ring order: {numbering}, 64 rings" in node.stderr_text()
    np.testing.assert_array_equal(cloud_from_message(_exchange(peer, array_message(
        _kitti_cloud(points, ring), 13, "velodyne")))["label"], expected)


@pytest.mark.ros
def test_a_32_beam_cloud_into_the_64_row_model_is_refused_on_its_first_scan(kitti_node, nuscenes_scan):
    node, peer = kitti_node
    points, ring = read_nuscenes_scan(nuscenes_scan)  # 32 rings in its 'ring' field; no sensor parameters
    cloud = structured_cloud(points, KITTI_DTYPE, ring=ring)
    before = len(peer.received[LABELS])
    peer.publisher.publish(array_message(cloud, 11, "lidar_top"))
    log = node.wait_for_log("[ring_count]", timeout=30)
    assert "[ring_count] the cloud has 32 rings ('ring' values 0..31) but " in log, log
    assert "fmvnet export --sensor " in log and "hdl32e" in log
    assert wait_until(lambda: peer.diagnostic(NODE_NAME, "malformed: ring_count") == "1", timeout=10)
    assert len(peer.received[LABELS]) == before


@pytest.fixture(scope="module")
def nuscenes_model(tmp_path_factory, nuscenes_scan):
    points, ring = read_nuscenes_scan(nuscenes_scan)
    path = tmp_path_factory.mktemp("models") / "nuscenes_32x512.onnx"
    return export_random_model(path, "nuscenes", 32, 512, [points], [ring])


@pytest.mark.ros
def test_32_beam_nuscenes_scan_with_channel_field(tmp_path, nuscenes_model, nuscenes_scan, kitti_node):
    points, ring = read_nuscenes_scan(nuscenes_scan)
    dtype = np.dtype({"names": ["x", "y", "z", "intensity", "channel"],
                      "formats": ["<f4", "<f4", "<f4", "<f4", "<u2"], "offsets": [0, 4, 8, 12, 16],
                      "itemsize": 18})
    cloud = structured_cloud(points, dtype, channel=ring)
    _, peer = kitti_node  # same domain; the second node gets its own name
    node = NodeProcess(tmp_path / "nuscenes.log", {
        "model_path": nuscenes_model, "threads": THREADS, "qos.input.reliability": "reliable",
        "ring_field": "channel", "sensor_profile": "hdl32e"}, remaps={"__node": "fmvnet_nuscenes"})
    from sensor_msgs.msg import PointCloud2

    labels_topic = "/fmvnet_nuscenes/output/labels"
    peer.subscribe(labels_topic, PointCloud2)
    pub = peer.node.create_publisher(PointCloud2, "/fmvnet_nuscenes/input/points", peer.qos)
    try:
        assert peer.wait_matched((pub,), (labels_topic,), timeout=60), f"node did not come up:\n{node.stderr_text()}"
        pub.publish(array_message(cloud, 1_532_402_927_647_951_000, "lidar_top"))
        received = peer.wait_for(labels_topic, 1, timeout=60)
        assert received, f"no labelled nuScenes cloud:\n{node.stderr_text()}"
        result = cloud_from_message(received[0])
        assert result["channel"].tobytes() == cloud["channel"].tobytes()
        # nuScenes numbers ring 0 as the bottom beam; the node puts the top beam in row 0.
        labels, _, _ = _offline(nuscenes_model, points, top_first_rows(points, ring.astype(np.int32), 32))
        np.testing.assert_array_equal(result["label"], labels)
        assert "ring order: bottom-first, 32 rings, elevations -30." in node.stderr_text()
    finally:
        peer.unsubscribe(labels_topic)
        peer.node.destroy_publisher(pub)
        assert node.stop() == 0


@pytest.mark.ros
@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ({"model_path": "/nonexistent/model.onnx"}, "parameter model_path: model file '/nonexistent/model.onnx' not found"),
        ({"missing_ring": "guess"}, "parameter missing_ring must be one of rig, sp, reject, got 'guess'"),
        ({"intensity_scale": -1.0}, "parameter intensity_scale"),
        ({"sensor_profile": "vlp16"}, "the model needs 64-row range images"),
        ({"filtered_classes": "[cars]"}, "parameter filtered_classes: unknown class(es) cars"),
        ({"filtered_crop_box": "[1.0,0.0,0.0,0.0,0.0,0.0]"}, "parameter filtered_crop_box: minimum"),
        ({"ring_field": "intensity"}, "parameters ring_field 'intensity' and intensity_field 'intensity' must name"),
        ({"providers": "[FooExecutionProvider]"}, "parameter providers: unknown execution provider 'FooExecutionProvider'"),
        ({"providers": "[cpu]", "precision": "bf16"},
         "could run it: CPUExecutionProvider: runs fp32 files in fp32 only, not bf16"),
        ({"precision": "fp8"}, "parameter precision must be one of auto, fp32, bf16, fp16, got 'fp8'"),
        ({"strict_parameters": "true", "knni_window": 4},
         "[fmvnet_node]: cannot start: knni_window: not parameter(s) of fmvnet_node"),
    ],
)
def test_invalid_parameters_fail_at_startup_naming_them(tmp_path, kitti_model, parameters, message):
    returncode, text = _start_that_fails(tmp_path, {"model_path": kitti_model, **parameters})
    assert returncode == 1, text
    assert message in text and "Traceback" not in text, text


def _start_that_fails(tmp_path, parameters: dict) -> tuple[int, str]:
    """(exit code, log) of a node started with ``parameters`` that is expected to stop by itself."""
    node = NodeProcess(tmp_path / "node.log", parameters)
    try:
        node.process.wait(60)
    finally:
        node.stop()
    return node.process.returncode, node.stderr_text()


@pytest.mark.ros
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_scan_finishes_it_and_exits_0_cleanly(tmp_path, kitti_model, kitti_scans, signum):
    node = NodeProcess(tmp_path / "node.log", {"model_path": kitti_model, "threads": THREADS,
                                               "qos.input.reliability": "reliable"})
    peer = Peer(_topics())
    try:
        assert peer.wait_connected(LABELS, timeout=60), node.stderr_text()
        msg = array_message(_kitti_cloud(*kitti_scans[0]), 1, "velodyne")
        _exchange(peer, msg)
        for _ in range(3):  # a scan takes longer than this, so the signal lands while one is in hand
            peer.publisher.publish(msg)
            time.sleep(0.05)
        rc = node.stop(signum)
    finally:
        peer.close()
        node.stop()
    text = node.stderr_text()
    assert rc == 0, text
    for trace in ("Traceback", "RCLError", "context is invalid", "Failed to publish"):
        assert trace not in text, text


@pytest.mark.ros
def test_unparsable_ros_arguments_exit_2_with_one_line(tmp_path):
    returncode, text = _start_that_fails(tmp_path, {"model_path": ""})  # "-p model_path:=", nothing after it
    assert returncode == 2, text
    assert "fmvnet_node: invalid ROS arguments: " in text and "'-p model_path:='" in text, text
    assert "Traceback" not in text, text


@pytest.mark.ros
@pytest.mark.slow
def test_colcon_build_installs_a_node_that_starts_and_stops(tmp_path, kitti_model):
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.is_file():
        pytest.skip(f"colcon is not installed beside {sys.executable} (pip install colcon-common-extensions)")
    package = tmp_path / "ws" / "src" / "fmvnet_ros"
    package.mkdir(parents=True)
    for item in ("setup.py", "setup.cfg", "package.xml", "fmvnet_core", "fmvnet_ros", "config"):
        source = REPO / item
        if source.is_dir():
            shutil.copytree(source, package / item, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(source, package / item)
    build = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=tmp_path / "ws",
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    install = tmp_path / "ws" / "install" / "fmvnet_ros"
    executable = install / "lib" / "fmvnet_ros" / "fmvnet_node"
    assert executable.is_file() and (install / "lib" / "fmvnet_ros" / "fmvnet_lifecycle_node").is_file()
    assert (install / "share" / "fmvnet_ros" / "config" / "fmvnet_node.yaml").is_file()
    assert (install / "share" / "fmvnet_ros" / "launch" / "fmvnet.launch.xml").is_file()
    site = next(install.glob("lib/python3*/site-packages"))
    node = NodeProcess(tmp_path / "colcon_node.log", {"model_path": kitti_model}, executable=executable,
                       param_file=install / "share" / "fmvnet_ros" / "config" / "fmvnet_node.yaml",
                       env={"PYTHONPATH": str(site), "AMENT_PREFIX_PATH": str(install)})
    text = node.wait_for_log("listening on", timeout=60)
    assert "listening on /fmvnet_node/input/points" in text, text
    assert node.stop(signal.SIGINT) == 0
    assert "Traceback" not in node.stderr_text()


@pytest.mark.ros
def test_idle_without_subscribers_then_odometry_twist_skews_scans_before_projection(tmp_path, kitti_model, kitti_scans, kitti_node):
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import PointCloud2

    from fmvnet_core.scan.skew import relative_time_from_azimuth, skew

    points, ring = kitti_scans[0]
    angular, linear = np.array([0.0, 0.0, 0.5]), np.array([10.0, 0.0, 0.0])
    _, peer = kitti_node
    node = NodeProcess(tmp_path / "skew.log", {
        "model_path": kitti_model, "threads": THREADS, "qos.input.reliability": "reliable",
        "skew.odometry_topic": "/odom"}, remaps={"__node": "fmvnet_skew"})
    labels_topic = "/fmvnet_skew/output/labels"
    pub = peer.node.create_publisher(PointCloud2, "/fmvnet_skew/input/points", peer.qos)
    odom_pub = peer.node.create_publisher(Odometry, "/odom", 10)
    subscribed = False
    cloud = _kitti_cloud(points, ring)
    try:
        assert peer.wait_matched((pub, odom_pub), timeout=60), f"node did not come up:\n{node.stderr_text()}"
        # Nobody subscribes to any output yet: the scan is counted as idle and not processed.
        pub.publish(array_message(cloud, 1_600_000_001_900_000_000, "velodyne"))
        idle = wait_until(lambda: peer.diagnostic("fmvnet_skew", "total idle") == "1", timeout=10)
        assert idle, f"total idle {peer.diagnostic('fmvnet_skew', 'total idle')}:\n{node.stderr_text()}"
        peer.subscribe(labels_topic, PointCloud2)
        subscribed = True
        assert peer.wait_matched(topics=(labels_topic,), timeout=30), node.stderr_text()
        odom = Odometry()
        odom.twist.twist.angular.z, odom.twist.twist.linear.x = angular[2], linear[0]
        for _ in range(5):  # the node shows no sign of having read it: give it a few copies and time
            odom_pub.publish(odom)
            time.sleep(0.1)
        pub.publish(array_message(cloud, 1_600_000_002_000_000_000, "velodyne"))
        received = peer.wait_for(labels_topic, 1, timeout=60)
        assert received, f"no labelled cloud:\n{node.stderr_text()}"
        result = cloud_from_message(received[0])
        assert result["x"].tobytes() == cloud["x"].tobytes()  # the output keeps the input points
        skewed = skew(points, relative_time_from_azimuth(points, 0.1), angular, linear)
        labels, _, _ = _offline(kitti_model, skewed, ring)
        np.testing.assert_array_equal(result["label"], labels)
        assert not np.array_equal(labels, _offline(kitti_model, points, ring)[0])
        assert "skewing deskewed input back with the twist of /odom" in node.stderr_text()
    finally:
        if subscribed:
            peer.unsubscribe(labels_topic)
        peer.node.destroy_publisher(pub)
        peer.node.destroy_publisher(odom_pub)
        assert node.stop() == 0
