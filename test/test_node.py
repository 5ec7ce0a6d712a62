"""fmvnet_node as its own process over real DDS: real scans in, labelled clouds out.

The node runs as the installed ``fmvnet_node`` executable with the shipped parameter file, a
random-init Fast FMVNet exported into tmp and reliable input QoS; this process publishes real
SemanticKITTI / nuScenes scans and compares what comes back with the offline pipeline
(``Pipeline`` + ``InferenceEngine`` on the same scan and model). What needs no middleware (the
shipped files, the messages) is tested in test_node_files.py.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fmvnet_core.data.bags import cloud_from_message
from fmvnet_core.runtime import topics
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.readers import read_kitti_scan, read_nuscenes_scan
from fmvnet_core.scan.ring_order import top_first_rows
from fmvnet_core.scan.rings import ring_indices
from fmvnet_ros.messages import array_message

from helpers import structured_cloud
from ros_helpers import KITTI_DTYPE, NODE_NAME, REPO, THREADS, NodeProcess, Peer, export_random_model, kitti_cloud, wait_until
from ros_helpers import offline_engine as _engine
from ros_helpers import offline_labels as _offline

LABELS = topics.qualified(topics.LABELS)
FILTERED = topics.qualified(topics.FILTERED)
RANGE_IMAGE = topics.qualified(topics.RANGE_IMAGE)
LABEL_IMAGE = topics.qualified(topics.LABEL_IMAGE)
TOTAL_MS = topics.qualified(topics.stage_time("total"))
LATENCY_MS = topics.qualified(topics.PIPELINE_LATENCY)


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
            TOTAL_MS: Float64, LATENCY_MS: Float64, topics.DIAGNOSTICS: DiagnosticArray}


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
        cloud = kitti_cloud(points, ring)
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
    good = kitti_cloud(points, ring)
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
    out = _exchange(peer, array_message(kitti_cloud(points, ring), 9, "velodyne"))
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
        out = cloud_from_message(_exchange(peer, array_message(kitti_cloud(points, renumbered), 12, "velodyne")))
        assert out["ring"].tobytes() == renumbered.astype(np.uint16).tobytes()  # the input as it came
        np.testing.assert_array_equal(out["label"], expected, err_msg=numbering)
        assert f"now ring order: {numbering}, 64 rings" in node.stderr_text()
    np.testing.assert_array_equal(cloud_from_message(_exchange(peer, array_message(
        kitti_cloud(points, ring), 13, "velodyne")))["label"], expected)


@pytest.mark.ros
def test_a_32_beam_cloud_into_the_64_row_model_is_refused_on_its_first_scan(kitti_node, nuscenes_scan):
    node, peer = kitti_node
    points, ring = read_nuscenes_scan(nuscenes_scan)  # 32 rings in its 'ring' field; no sensor parameters
    cloud = kitti_cloud(points, ring)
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

    labels_topic = topics.qualified(topics.LABELS, "fmvnet_nuscenes")
    peer.subscribe(labels_topic, PointCloud2)
    pub = peer.node.create_publisher(PointCloud2, topics.qualified(topics.INPUT, "fmvnet_nuscenes"), peer.qos)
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
        msg = array_message(kitti_cloud(*kitti_scans[0]), 1, "velodyne")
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
    assert f"listening on {topics.INPUT_TOPIC}" in text, text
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
    labels_topic = topics.qualified(topics.LABELS, "fmvnet_skew")
    pub = peer.node.create_publisher(PointCloud2, topics.qualified(topics.INPUT, "fmvnet_skew"), peer.qos)
    odom_pub = peer.node.create_publisher(Odometry, "/odom", 10)
    subscribed = False
    cloud = kitti_cloud(points, ring)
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
