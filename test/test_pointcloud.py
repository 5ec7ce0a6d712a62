"""PointCloud2 layout <-> numpy (fmvnet_core.scan.pointcloud) on real scans and on exact byte layouts."""

from __future__ import annotations

import array
import re
import struct

import numpy as np
import pytest

from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.readers import read_kitti_scan
from fmvnet_core.scan.rings import ring_indices

from helpers import structured_cloud

# A Velodyne-driver-like layout: x y z intensity (f32), ring (u16), padding to 32 bytes.
XYZIR = [
    pc.Field("x", 0, pc.FLOAT32),
    pc.Field("y", 4, pc.FLOAT32),
    pc.Field("z", 8, pc.FLOAT32),
    pc.Field("intensity", 16, pc.FLOAT32),
    pc.Field("ring", 20, pc.UINT16),
]


def _pack_xyzir(points: np.ndarray, ring: np.ndarray, point_step: int = 32) -> bytes:
    """Reference encoder written point by point with struct (the ground truth for the view)."""
    out = bytearray(point_step * len(points))
    for i, (p, r) in enumerate(zip(points, ring)):
        struct.pack_into("<fff", out, i * point_step, *p[:3])
        struct.pack_into("<fH", out, i * point_step + 16, p[3], r)
    return bytes(out)


def test_datatype_codes_match_sensor_msgs():
    from sensor_msgs.msg import PointField  # the "ros" extra, a test dependency: no skip

    for code, name in pc.DATATYPE_NAMES.items():
        assert getattr(PointField, name) == code


def test_view_of_real_scan_matches_struct_encoding(kitti_sequence):
    points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")[:3000]
    ring = ring_indices(read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")).ring_index[:3000]
    data = _pack_xyzir(points, ring)
    cloud = pc.cloud_to_array(pc.CloudBuffer(data, XYZIR, len(points), 1, 32, 32 * len(points)))
    assert cloud.shape == (len(points),)
    assert not cloud.flags.owndata  # a view of the buffer, not a copy
    np.testing.assert_array_equal(cloud["x"], points[:, 0])
    np.testing.assert_array_equal(cloud["z"], points[:, 2])
    np.testing.assert_array_equal(cloud["intensity"], points[:, 3])
    np.testing.assert_array_equal(cloud["ring"], ring)


def test_round_trip_keeps_bytes_and_declares_rgb_float32(kitti_sequence):
    points = read_kitti_scan(kitti_sequence / "velodyne" / "000001.bin")
    dtype = np.dtype({"names": ["x", "y", "z", "intensity", "rgb", "label"],
                      "formats": ["<f4", "<f4", "<f4", "<f4", "<u4", "<u2"],
                      "offsets": [0, 4, 8, 12, 16, 20], "itemsize": 24})
    colours = np.array([[245, 150, 100], [0, 0, 255]], dtype=np.uint8)
    cloud = structured_cloud(points, dtype, rgb=pc.pack_rgb(colours)[np.arange(len(points)) % 2],
                             label=np.arange(len(points)) % 20)
    fields, point_step, data = pc.array_to_cloud(cloud)
    assert point_step == 24 and len(data) == 24 * len(points)
    rgb = next(f for f in fields if f.name == "rgb")
    assert rgb.datatype == pc.FLOAT32 and rgb.offset == 16
    assert [f.datatype for f in fields if f.name == "label"] == [pc.UINT16]
    back = pc.cloud_to_array(pc.CloudBuffer(data, tuple(fields), len(points), 1, point_step, len(data)))
    assert back.tobytes() == cloud.tobytes()
    np.testing.assert_array_equal(pc.unpack_rgb(back["rgb"][:2]), colours)
    assert struct.unpack_from("<I", data, 16)[0] == 0xF59664


def test_cloud_buffer_is_rclpy_array_and_writable():
    dtype = pc.fields_to_dtype(XYZIR, 32)
    buffer, view = pc.writable_cloud(dtype, 10)
    assert isinstance(buffer, array.array) and buffer.typecode == "B" and len(buffer) == 320
    view["ring"] = np.arange(10)
    assert struct.unpack_from("<H", buffer, 9 * 32 + 20)[0] == 9


def test_organised_cloud_with_row_padding_is_compacted():
    width, height, point_step, row_step = 3, 2, 32, 100  # 4 padding bytes after each row
    data = bytearray(range(256)) * 2  # the bytes between fields are kept too (write_labelled copies them)
    del data[row_step * height:]
    for r in range(height):
        for c in range(width):
            struct.pack_into("<fff", data, r * row_step + c * point_step, r, c, r * 10 + c)
            struct.pack_into("<fH", data, r * row_step + c * point_step + 16, 0.5, r)
    cloud = pc.cloud_to_array(pc.CloudBuffer(bytes(data), XYZIR, width, height, point_step, row_step))
    assert cloud.shape == (6,)
    np.testing.assert_array_equal(cloud["z"], [0, 1, 2, 10, 11, 12])
    np.testing.assert_array_equal(cloud["ring"], [0, 0, 0, 1, 1, 1])
    points = [data[r * row_step + c * point_step:][:point_step] for r in range(height) for c in range(width)]
    assert cloud.tobytes() == b"".join(points)


def test_big_endian_buffer_is_read_with_big_endian_fields():
    data = struct.pack(">fffIfH10x", 1.5, -2.0, 3.25, 0, 0.75, 7)
    cloud = pc.cloud_to_array(pc.CloudBuffer(data, XYZIR, 1, 1, 32, 32, is_bigendian=True))
    assert cloud["x"][0] == 1.5 and cloud["z"][0] == 3.25 and cloud["ring"][0] == 7


def test_count_greater_than_one_is_a_subarray():
    fields = [pc.Field("xyz", 0, pc.FLOAT32, 3), pc.Field("t", 12, pc.FLOAT64)]
    cloud = pc.cloud_to_array(pc.CloudBuffer(struct.pack("<fffd", 1, 2, 3, 0.5), tuple(fields), 1, 1, 20, 20))
    np.testing.assert_array_equal(cloud["xyz"][0], [1, 2, 3])
    assert pc.dtype_to_fields(cloud.dtype) == fields


@pytest.mark.parametrize(
    ("fields", "point_step", "width", "row_step", "data_len", "message"),
    [
        (XYZIR, 32, 10, 320, 319, "data has 319 bytes but row_step * height = 320"),
        (XYZIR, 32, 10, 300, 300, "row_step 300 is smaller than width * point_step"),
        (XYZIR, 20, 1, 20, 20, "field 'ring' (UINT16 x1 at offset 20) does not fit inside point_step 20"),
        ([pc.Field("x", 0, 9)], 4, 1, 4, 4, "field 'x' has unsupported datatype 9"),
        ([pc.Field("x", 0, pc.FLOAT32), pc.Field("y", 2, pc.FLOAT32)], 8, 1, 8, 8,
         "fields 'x' and 'y' overlap"),
        ([pc.Field("x", 0, pc.FLOAT32), pc.Field("x", 4, pc.FLOAT32)], 8, 1, 8, 8,
         "field 'x' is declared twice"),
        ([pc.Field("x", 0, pc.FLOAT32, 0)], 4, 1, 4, 4, "field 'x' has count 0"),
        ([], 4, 1, 4, 4, "declares no fields"),
        (XYZIR, 0, 1, 0, 0, "point_step is 0"),
        # numpy keeps itemsize in a C int: "integer won't fit into a C int" before the bound.
        (XYZIR, 2**31, 0, 0, 0, "point_step is 2147483648; it must be in 1..2147483647"),
    ],
)
def test_malformed_layouts_are_named(fields, point_step, width, row_step, data_len, message):
    with pytest.raises(pc.CloudError, match=re.escape(message)):
        pc.cloud_to_array(pc.CloudBuffer(bytes(data_len), tuple(fields), width, 1, point_step, row_step))


def test_pack_rgb_rejects_wrong_shape():
    with pytest.raises(pc.CloudError, match=r"\(\.\.\., 3\) uint8"):
        pc.pack_rgb(np.zeros((4, 4), dtype=np.uint8))


@pytest.mark.parametrize(
    ("fields", "data_len", "kind"),
    [
        (XYZIR, 31, "size"),
        ([pc.Field("x", 0, 9)], 32, "datatype"),
        ([pc.Field("x", 30, pc.FLOAT32)], 32, "fields"),
    ],
)
def test_errors_carry_their_kind(fields, data_len, kind):
    with pytest.raises(pc.CloudError) as err:
        pc.cloud_to_array(pc.CloudBuffer(bytes(data_len), tuple(fields), 1, 1, 32, 32))
    assert err.value.kind == kind
