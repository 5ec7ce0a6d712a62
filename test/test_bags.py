"""kitti2bag and fmvnet_core.data.bags on the real SemanticKITTI / nuScenes scans."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from fmvnet_core.commands import kitti2bag
from fmvnet_core.data.bags import (
    DEFAULT_EPOCH_S,
    BagError,
    bag_topics,
    read_clouds,
    read_transforms,
    rotation_to_quaternion,
    stamp_to_ns,
    transform_to_matrix,
    typestore,
)
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.scan.lie import so3_exp
from fmvnet_core.scan.readers import read_nuscenes_scan
from fmvnet_core.scan.rings import ring_indices
from fmvnet_core.scan.skew import skew_sequence_scan, sweep_fraction
from fmvnet_ros.cli import main as fmvnet

SCAN_PERIOD_S = 0.1  # HDL-64E


def _convert(source: Path, out: Path, *extra: str) -> int:
    return fmvnet(["kitti2bag", str(source), str(out), *extra])


@pytest.fixture(scope="module")
def kitti_bag(kitti_sequence, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bags") / "seq00"
    assert _convert(kitti_sequence, out) == 0
    return out


def test_round_trip_is_bit_exact(kitti_bag, kitti_sequence):
    sequence = SemanticKittiSequence(kitti_sequence)
    clouds = list(read_clouds(kitti_bag))
    assert len(clouds) == len(sequence) == 6
    for index, read in enumerate(clouds):
        scan = sequence[index]
        cloud = read.cloud
        assert read.frame_id == "velodyne"
        assert read.stamp_ns == stamp_to_ns(DEFAULT_EPOCH_S + sequence.times[index])
        for column, name in enumerate(("x", "y", "z", "intensity")):
            assert cloud.dtype[name] == np.float32
            # Bit for bit: compare the raw 32-bit patterns, not float values.
            assert np.array_equal(cloud[name].view(np.uint32), scan.points[:, column].view(np.uint32)), name
        assert cloud.dtype["ring"] == np.uint16
        assert np.array_equal(cloud["ring"], ring_indices(scan.points).ring_index)
        assert cloud["ring"].max() == 63
        assert np.array_equal(cloud["time"], (sweep_fraction(scan.points) * SCAN_PERIOD_S).astype(np.float32))
        assert 0.0 <= cloud["time"].min() and cloud["time"].max() <= SCAN_PERIOD_S
        # KITTI sweeps start behind the car and fire clockwise: points ahead (+x) fire mid-sweep.
        ahead = (scan.points[:, 0] > 5) & (np.abs(scan.points[:, 1]) < 0.5)
        np.testing.assert_allclose(np.median(cloud["time"][ahead]), SCAN_PERIOD_S / 2, atol=0.002)
        if scan.labels is None:
            assert "label" not in cloud.dtype.names
        else:
            assert cloud.dtype["label"] == np.uint16
            assert np.array_equal(cloud["label"], (scan.labels & 0xFFFF).astype(np.uint16))
    assert sum(c.cloud.dtype.names.count("label") for c in clouds) == 3  # scans 0-2 are labelled


def test_mcap_reader_sees_the_same_bag(kitti_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    ours = list(read_clouds(kitti_bag))
    (mcap_file,) = kitti_bag.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        decoded = list(make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    theirs = [(s, m, msg) for s, c, m, msg in decoded if c.topic == "/velodyne_points"]
    assert len(theirs) == len(ours)
    for mine, (schema, record, msg) in zip(ours, theirs):
        assert schema.name == "sensor_msgs/msg/PointCloud2"
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == mine.stamp_ns
        assert record.log_time == mine.log_time_ns
        assert [f.name for f in msg.fields] == list(mine.cloud.dtype.names)
        assert msg.point_step == mine.cloud.dtype.itemsize and msg.width == len(mine.cloud)
        assert bytes(msg.data) == mine.cloud.tobytes()
    tf = [msg for _, c, _, msg in decoded if c.topic == "/tf"]
    assert [m.transforms[0].child_frame_id for m in tf] == ["velodyne"] * 6


def test_metadata_is_valid_rosbag2(kitti_bag):
    info = yaml.safe_load((kitti_bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for key in (
        "version",
        "storage_identifier",
        "relative_file_paths",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "files",
    ):
        assert key in info, key
    assert info["version"] == 8 and info["storage_identifier"] == "mcap"
    assert [(kitti_bag / p).is_file() for p in info["relative_file_paths"]] == [True]
    assert info["starting_time"]["nanoseconds_since_epoch"] == stamp_to_ns(DEFAULT_EPOCH_S)
    assert info["duration"]["nanoseconds"] > 0.4e9  # six scans ~0.1 s apart
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {name: t["message_count"] for name, t in topics.items()} == {
        "/velodyne_points": 6,
        "/tf": 6,
        "/tf_static": 1,
    }
    assert info["message_count"] == 13
    assert info["custom_data"] == {"fmvnet.writer": "fmvnet_core.bags"}  # a map, never null
    for name, topic in topics.items():
        meta = topic["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        (qos,) = yaml.safe_load(meta["offered_qos_profiles"])  # v8 stores the list as YAML text
        assert qos["reliability"] == 1  # reliable
        assert qos["durability"] == (1 if name == "/tf_static" else 2)  # transient local / volatile
    assert topics["/velodyne_points"]["topic_metadata"]["type"] == "sensor_msgs/msg/PointCloud2"
    assert topics["/tf"]["topic_metadata"]["type"] == "tf2_msgs/msg/TFMessage"


def test_transforms_carry_the_lidar_poses(kitti_bag, kitti_sequence):
    sequence = SemanticKittiSequence(kitti_sequence)
    transforms = read_transforms(kitti_bag)
    assert [(parent, child) for _, parent, child, _ in transforms] == [("world", "velodyne")] * 6
    for index, (stamp, _, _, pose) in enumerate(transforms):
        assert stamp == stamp_to_ns(DEFAULT_EPOCH_S + sequence.times[index])
        # poses.txt keeps ~9 digits, so its rotations are orthonormal only to ~1e-7; a unit
        # quaternion represents the nearest rotation.
        np.testing.assert_allclose(pose, sequence.poses_lidar[index], atol=1e-6)
    ((_, parent, child, camera),) = read_transforms(kitti_bag, static=True)
    assert (parent, child) == ("velodyne", "camera")
    np.testing.assert_allclose(camera, np.linalg.inv(sequence.calib["Tr"]), atol=1e-6)


def test_quaternions_at_every_angle():
    # Synthetic rotations: exact ground truth, including angles near 0 and near pi.
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(500, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 494), [0.0, 1e-9, np.pi - 1e-9, np.pi, 1e-5, 3.0]])
    rotations = so3_exp(axes * angles[:, None])
    q = rotation_to_quaternion(rotations)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert (q[:, 3] >= 0).all()
    types = typestore().types
    for rotation, (x, y, z, w) in zip(rotations, q):
        transform = types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            rotation=types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )
        np.testing.assert_allclose(transform_to_matrix(transform)[:3, :3], rotation, atol=1e-12)


def test_failed_conversion_leaves_no_bag(kitti_sequence, tmp_path, capsys):
    broken = tmp_path / "00"
    shutil.copytree(kitti_sequence, broken)
    (broken / "velodyne" / "000002.bin").write_bytes(b"\0" * 10)  # not a whole number of points
    out = tmp_path / "bag"
    assert _convert(broken, out) == 1
    assert "000002.bin" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [broken]  # neither bag/ nor bag.partial/
    with pytest.raises(BagError, match="no metadata.yaml"):
        bag_topics(out)


def test_interrupted_conversion_leaves_no_bag(kitti_sequence, tmp_path, monkeypatch, capsys):
    real_update = kitti2bag.Progress.update

    def interrupt(self, done):
        real_update(self, done)
        if done == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(kitti2bag.Progress, "update", interrupt)
    assert _convert(kitti_sequence, tmp_path / "bag") == 130
    assert capsys.readouterr().err == "fmvnet kitti2bag: interrupted (SIGINT)\n"
    assert list(tmp_path.iterdir()) == []


def test_refuses_to_overwrite(kitti_sequence, tmp_path, capsys):
    (tmp_path / "bag").mkdir()
    assert _convert(kitti_sequence, tmp_path / "bag", "--scans", "0-0") == 1
    assert "exists already" in capsys.readouterr().err


def test_sqlite3_storage_and_options(kitti_sequence, tmp_path):
    out = tmp_path / "bag"
    assert _convert(kitti_sequence, out, "--scans", "1-1", "--storage", "sqlite3", "--topic", "/points", "--frame", "lidar", "--time-offset", "0") == 0
    assert (out / "bag.db3").is_file()
    (cloud,) = read_clouds(out)
    assert (cloud.topic, cloud.frame_id) == ("/points", "lidar")
    assert cloud.stamp_ns == stamp_to_ns(SemanticKittiSequence(kitti_sequence).times[1])


def test_nuscenes_sweep_gets_top_first_rings(nuscenes_scan, tmp_path):
    out = tmp_path / "nusc"
    assert _convert(nuscenes_scan, out, "--nuscenes") == 0
    points, ring = read_nuscenes_scan(nuscenes_scan)
    (cloud,) = read_clouds(out)
    assert np.array_equal(cloud.cloud["x"].view(np.uint32), points[:, 0].view(np.uint32))
    assert np.array_equal(cloud.cloud["ring"], 31 - ring)  # nuScenes numbers its rings bottom-first
    assert "label" not in cloud.cloud.dtype.names
    # stamped from the file name's microseconds since the epoch
    assert cloud.stamp_ns == int(nuscenes_scan.name.split("__")[-1].split(".")[0]) * 1000


def test_skewed_scans(kitti_sequence, kitti_bag, tmp_path):
    out = tmp_path / "sk"
    assert _convert(kitti_sequence, out, "--skew", "--scans", "3-4") == 0
    sequence = SemanticKittiSequence(kitti_sequence)
    clouds = list(read_clouds(out))
    deskewed = list(read_clouds(kitti_bag))
    assert len(clouds) == 2
    for read, number in zip(clouds, (3, 4)):
        stored = sequence[number].points
        expected = skew_sequence_scan(stored, sequence.poses_lidar, sequence.times, number, SCAN_PERIOD_S)
        xyz = np.stack([read.cloud[c] for c in "xyz"], axis=1)
        assert np.array_equal(xyz, expected[:, :3])
        assert np.array_equal(read.cloud["intensity"], stored[:, 3])
        # the car moves ~1 m per sweep, so skewing moves points by centimetres to decimetres
        shift = np.linalg.norm(xyz - stored[:, :3], axis=1)
        assert 0.01 < np.median(shift) < 0.5
        # rings and times come from the stored order and azimuths, as for the deskewed bag
        assert np.array_equal(read.cloud["ring"], deskewed[number].cloud["ring"])
        assert np.array_equal(read.cloud["time"], deskewed[number].cloud["time"])
