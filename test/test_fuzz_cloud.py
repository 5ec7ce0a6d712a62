"""Property-based fuzzing of the cloud reader and the labeller (issue 14): over field layouts,
sizes and values, every ``PointCloud2`` either is rejected with a named kind
(``ScanRejected.kind``) or is labelled with every input byte of every point unchanged in the
output cloud and a finite confidence for every point.

Layouts: field names (the ones the node reads, ones it writes, unknown, empty, duplicated),
every PointField datatype and invalid codes, counts, offsets with padding and overlaps,
point_step and row_step (padded rows, too small, beyond numpy's limits), organised and
unorganised sizes from 0 points to a few thousand, huge declared sizes over short data, the
big-endian flag and is_dense. Values: real returns, missing returns, NaN, inf, FLT_MAX, 1e20,
negative and huge ring values. The same clouds also go through the node's CDR parser, whole,
truncated and with a corrupted header.

Bounded for CI: fixed example counts, derandomized, no example database, no deadline.
"""

from __future__ import annotations

import logging
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmvnet_core.runtime import parameters
from fmvnet_core.runtime.labeller import ScanLabeller
from fmvnet_core.runtime.offline import node_parameters
from fmvnet_core.runtime.scan_input import ScanRejected
from fmvnet_core.runtime.scan_io import labelled_layout
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.scan.cdr import CdrError
from fmvnet_ros.messages import parse_cloud

SHIPPED_MODEL = Path(__file__).resolve().parent.parent / parameters.SHIPPED_MODEL  # the node's default
FLT_MAX = float(np.finfo(np.float32).max)
SPECIAL_FLOATS = (np.nan, np.inf, -np.inf, FLT_MAX, -FLT_MAX, 1e20, -1e20, 0.0, -1.0, 1e-45)
ALL_DATATYPES = tuple(pc.DATATYPE_NAMES)
INVALID_DATATYPES = (0, 9, 255)
HUGE_STEPS = (0, 1, 2**31 - 1, 2**31, 2**32 + 16, 2**40)
MAX_POINTS = 3000
KIND = re.compile(r"^[a-z][a-z_]*$")


def make_labeller() -> ScanLabeller:
    """The labeller under test: the shipped 64x512 model, the node's defaults (the one place
    that knows how a ScanLabeller is built)."""
    params = node_parameters(None, {"model_path": str(SHIPPED_MODEL)})
    return ScanLabeller(params, logging.getLogger("fuzz"))


@pytest.fixture(scope="module")
def labeller() -> ScanLabeller:
    return make_labeller()


FUZZ = settings(deadline=None, derandomize=True, database=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


def _rarely(draw, one_in: int) -> bool:
    """True once in ``one_in`` draws; shrinks towards False (the well-formed cloud)."""
    return draw(st.integers(1, one_in)) == one_in


# --- layouts ----------------------------------------------------------------------------------

_NORMAL_DATATYPE = {"x": pc.FLOAT32, "y": pc.FLOAT32, "z": pc.FLOAT32, "intensity": pc.FLOAT32,
                    "ring": pc.UINT16, "t": pc.UINT32, "label": pc.UINT32, "rgb": pc.FLOAT32}
_EXTRA_NAMES = ("t", "label", "rgb", "input_label", "ambient", "", "x", "ünïcode", "a" * 300)


@st.composite
def layouts(draw, mutate: bool = True) -> tuple[tuple[pc.Field, ...], int]:
    """(fields, point_step): x, y, z, intensity and extras in some order with padding; when
    ``mutate``, then some datatypes, counts, offsets and the point_step broken."""
    names = ["x", "y", "z", "intensity"] + ([] if mutate and _rarely(draw, 4) else ["ring"])
    names += draw(st.lists(st.sampled_from(_EXTRA_NAMES), max_size=3))
    if not mutate:
        names = list(dict.fromkeys(n for n in names if n and n != "a" * 300))
    order = draw(st.permutations(names))
    fields, offset = [], 0
    for name in order:
        datatype = _NORMAL_DATATYPE.get(name, pc.UINT8)
        count = 1
        if mutate and _rarely(draw, 10):
            datatype = draw(st.sampled_from(ALL_DATATYPES + INVALID_DATATYPES))
        if mutate and _rarely(draw, 15):
            count = draw(st.sampled_from((0, 2, 3, 2**31)))
        offset += draw(st.sampled_from((0, 0, 0, 1, 2, 4)))
        if mutate and fields and _rarely(draw, 15):
            offset = fields[-1].offset + 1  # overlaps the previous field
        fields.append(pc.Field(name, offset, datatype, count))
        size = pc.Field(name, 0, datatype).size if datatype in pc.DATATYPE_NAMES else 4
        offset += size * min(max(count, 1), 4)
    point_step = offset + draw(st.sampled_from((0, 0, 1, 3, 8)))
    if mutate and _rarely(draw, 10):
        point_step = draw(st.sampled_from(HUGE_STEPS + (max(offset - 1, 0),)))
    return tuple(fields), point_step


@st.composite
def clouds(draw, mutate: bool = True) -> pc.CloudBuffer:
    """A CloudBuffer of some layout and size whose points hold fuzzed values."""
    fields, point_step = draw(layouts(mutate))
    height = draw(st.sampled_from((1, 64, 1, 2)))
    width = draw(st.integers(200 // height, MAX_POINTS // height))
    if _rarely(draw, 10):  # fewer points than min_points, or none
        height, width = draw(st.sampled_from(((1, 0), (0, 5), (1, 1), (2, 7))))
    huge = mutate and _rarely(draw, 15)
    if huge:  # a size no buffer backs
        width = draw(st.sampled_from((2**20, 2**31, 2**40)))
    row_padding = draw(st.sampled_from((0, 0, 0, 4, 7)))
    row_step = width * point_step + row_padding
    if mutate and _rarely(draw, 15):
        row_step = max(width * point_step - 1, 0)
    length = 0 if huge else row_step * height
    if mutate and _rarely(draw, 10):
        length = max(length + draw(st.sampled_from((-1, -point_step, 1, 16))), 0)
    if length > 64 * 2**20:  # a huge point_step over a real size: short data says it all
        length = 1024
    seed = draw(st.integers(0, 2**32 - 1))
    data = bytearray(np.random.default_rng(seed).integers(0, 256, length, dtype=np.uint8).tobytes())
    try:
        dtype = pc.fields_to_dtype(fields, point_step)
    except pc.CloudError:
        dtype = None
    if dtype is not None and not huge and length == row_step * height and width * height > 0 and row_step >= width * point_step:
        rows = np.ndarray((height, width), dtype=dtype, buffer=data, strides=(row_step, point_step))
        _fill(rows, np.random.default_rng(seed), draw)
    is_bigendian = mutate and _rarely(draw, 20)
    return pc.CloudBuffer(bytes(data), fields, width, height, point_step, row_step, is_bigendian,
                          draw(st.booleans()))


def _fill(rows: np.ndarray, rng: np.random.Generator, draw) -> None:
    """Returns of a spinning LiDAR in x, y, z, intensity in [0, 1] and rings 0..63 in ``ring``
    (other fields keep the buffer's random bytes); then special values on some points of some
    fields."""
    height, width = rows.shape
    count = height * width
    distance = rng.uniform(2.0, 80.0, count)
    ring = np.repeat(np.arange(height) % 64, width) if height > 1 else rng.integers(0, 64, count)
    elevation = np.radians(3.0 - ring * 28.0 / 63)
    azimuth = rng.uniform(-np.pi, np.pi, count)
    values = {"x": distance * np.cos(elevation) * np.cos(azimuth), "y": distance * np.cos(elevation) * np.sin(azimuth),
              "z": distance * np.sin(elevation), "intensity": rng.uniform(0.0, 1.0, count), "ring": ring}
    missing = rng.random(count) < draw(st.sampled_from((0.0, 0.1, 1.0)))
    for axis in "xyz":
        values[axis] = np.where(missing, draw(st.sampled_from((np.nan, 0.0))), values[axis])
    names = rows.dtype.names or ()
    with np.errstate(invalid="ignore", over="ignore"):  # NaN or 80 m cast into integer fields
        for name in names:
            column = rows[name]
            if name in values and column.ndim == 2:
                column[...] = values[name].reshape(height, width).astype(column.dtype, casting="unsafe")
        for _ in range(draw(st.integers(0, 2))):
            column = rows[draw(st.sampled_from(names))]
            share = draw(st.sampled_from((1, 10, count)))  # every point, a tenth, one point
            chosen = np.unravel_index(rng.permutation(count)[: max(count // share, 1)], (height, width))
            if column.dtype.base.kind == "f":
                special = draw(st.sampled_from(SPECIAL_FLOATS))
            else:
                info = np.iinfo(column.dtype.base)
                special = draw(st.sampled_from((info.max, info.min, min(64, info.max))))
            column[chosen] = special


# --- the invariant ----------------------------------------------------------------------------

def _records(cloud: pc.CloudBuffer) -> np.ndarray:
    """(N, point_step) uint8: each input point's bytes, in buffer order, rows' padding left out."""
    buffer = np.frombuffer(cloud.data, dtype=np.uint8)
    rows = np.ndarray((cloud.height, cloud.width, cloud.point_step), dtype=np.uint8, buffer=buffer,
                      strides=(cloud.row_step, cloud.point_step, 1))
    return rows.reshape(-1, cloud.point_step)


def check_invariant(labeller: ScanLabeller, cloud: pc.CloudBuffer) -> str:
    """Label ``cloud``: rejected with a named kind, or every input byte kept and every
    confidence finite. Returns the kind, or "labelled"."""
    try:
        result = labeller.label(cloud)
        labelled = labeller.labelled_cloud(result)
    except ScanRejected as err:
        assert KIND.match(err.kind), f"kind {err.kind!r} is not a name ({err})"
        assert str(err), f"kind {err.kind} without a reason"
        return err.kind
    assert np.isfinite(result.confidence).all(), "non-finite confidence published as a label"
    layout = labelled_layout(cloud.fields, cloud.point_step)
    assert (labelled.fields, labelled.point_step) == (layout.fields, layout.point_step)
    assert (labelled.width, labelled.height, labelled.is_dense) == (cloud.width, cloud.height, cloud.is_dense)
    out = labelled.data
    inputs = {f.name: f for f in cloud.fields}
    for field in layout.fields[: len(cloud.fields)]:
        name = field.name[len("input_"):] if field.name[len("input_"):] in layout.renamed else field.name
        assert (field.offset, field.datatype, field.count) == (inputs[name].offset, inputs[name].datatype,
                                                               inputs[name].count)
    output = np.frombuffer(out, dtype=np.uint8).reshape(-1, layout.point_step)
    np.testing.assert_array_equal(output[:, : cloud.point_step], _records(cloud))
    confidence = np.frombuffer(out, dtype=layout.dtype)["confidence"]
    assert np.isfinite(confidence).all() and ((confidence >= 0) & (confidence <= 1)).all()
    return "labelled"


# --- the properties ---------------------------------------------------------------------------

@settings(FUZZ, max_examples=120)
@given(cloud=clouds())
def test_any_layout_size_and_value_is_rejected_by_name_or_labelled_intact(labeller, cloud):
    check_invariant(labeller, cloud)


@settings(FUZZ, max_examples=25)
@given(cloud=clouds(mutate=False))
def test_well_formed_layouts_with_extreme_values_are_labelled_or_rejected_by_name(labeller, cloud):
    check_invariant(labeller, cloud)


def _cdr(cloud: pc.CloudBuffer) -> bytes:
    """The serialized sensor_msgs/PointCloud2 of ``cloud`` (little-endian CDR), as DDS delivers it."""
    out = bytearray(b"\x00\x01\x00\x00")

    def align(size: int) -> None:
        out.extend(b"\x00" * (-(len(out) - 4) % size))

    def u32(value: int) -> None:
        align(4)
        out.extend(struct.pack("<I", value & 0xFFFFFFFF))

    def string(text: str) -> None:
        encoded = text.encode() + b"\x00"
        u32(len(encoded))
        out.extend(encoded)

    u32(1_700_000_000)
    u32(5)
    string("lidar")
    u32(cloud.height)
    u32(cloud.width)
    u32(len(cloud.fields))
    for field in cloud.fields:
        string(field.name)
        u32(field.offset)
        out.append(field.datatype & 0xFF)
        u32(field.count)
    out.append(int(cloud.is_bigendian))
    u32(cloud.point_step)
    u32(cloud.row_step)
    u32(len(cloud.data))
    out.extend(cloud.data)
    out.append(int(cloud.is_dense))
    return bytes(out)


@settings(FUZZ, max_examples=40)
@given(cloud=clouds(), cut=st.one_of(st.none(), st.integers(0, 400)), corrupt=st.lists(st.integers(0, 120), max_size=3),
       byte=st.integers(0, 255))
def test_serialized_clouds_whole_cut_or_corrupted_are_rejected_by_name_or_labelled(labeller, cloud, cut, corrupt,
                                                                                byte):
    raw = bytearray(_cdr(cloud))
    for position in corrupt:
        if position < len(raw):
            raw[position] = byte
    if cut is not None:
        raw = raw[: min(cut, len(raw))]
    try:
        parsed = parse_cloud(bytes(raw))
    except CdrError as err:
        assert str(err)
        return
    check_invariant(labeller, parsed.buffer)


def test_the_suite_reaches_labelled_scans_and_many_kinds(labeller):
    """The properties above would pass vacuously if every cloud were rejected: these fixed
    clouds show the labelled path and the layout errors the fuzzing is built to reach."""
    ok = np.zeros(2000, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2")])
    rng = np.random.default_rng(0)
    azimuth = rng.uniform(-np.pi, np.pi, ok.size)
    ok["ring"] = rng.integers(0, 64, ok.size)
    ok["x"], ok["y"], ok["z"] = 20 * np.cos(azimuth), 20 * np.sin(azimuth), -1.5
    ok["intensity"] = rng.uniform(0, 1, ok.size)
    good = pc.CloudBuffer.of_array(ok)
    assert check_invariant(labeller, good) == "labelled"
    extreme = ok.copy()
    extreme["intensity"][::10] = FLT_MAX
    assert check_invariant(labeller, pc.CloudBuffer.of_array(extreme)) == "labelled"
    far = ok.copy()
    far["x"], far["y"] = 1e20 * np.cos(azimuth), 1e20 * np.sin(azimuth)
    assert check_invariant(labeller, pc.CloudBuffer.of_array(far)) == "labelled"
    kinds = {
        check_invariant(labeller, pc.CloudBuffer(good.data, good.fields, good.width, 1, step, good.width * step))
        for step in (2**31, 2**32 + 16)
    }
    assert kinds == {"size"}
    fields = (pc.Field("x", 0, pc.FLOAT32), pc.Field("x", 4, pc.FLOAT32))
    assert check_invariant(labeller, pc.CloudBuffer(good.data, fields, good.width, 1, 18, good.width * 18)) == "fields"
