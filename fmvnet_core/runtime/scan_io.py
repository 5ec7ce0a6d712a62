"""The output side of the node's per-scan work, in numpy only: the labelled and filtered clouds.

``write_labelled`` writes the output cloud in its ``LabelledLayout``: the input bytes of every
point unchanged, followed by ``rgb``, ``confidence`` and ``label``, as one ``CloudBuffer`` whose
buffer goes into the message (rclpy's or a bag's) as it is; ``write_filtered`` keeps the points
``~/output/filtered`` publishes. The input side (:func:`~fmvnet_core.runtime.scan_input.read_scan`) is
:mod:`fmvnet_core.runtime.scan_input`.

Nothing here imports ROS: the functions take the message's layout fields as plain values.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from fmvnet_core.runtime.scan_input import InputScan, ScanRejected
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.support.compiled import kernel

OUTPUT_FIELDS = ("rgb", "confidence", "label")


@dataclass(frozen=True)
class LabelledLayout:
    """Layout of the labelled output for one input layout: input bytes, then rgb/confidence/label."""

    fields: tuple[pc.Field, ...]
    point_step: int
    renamed: tuple[str, ...] = ()  # input fields published as input_<name> (e.g. a ground-truth label)

    @cached_property
    def dtype(self) -> np.dtype:
        return pc.fields_to_dtype(self.fields, self.point_step)


@lru_cache(maxsize=8)
def labelled_layout(fields: tuple[pc.Field, ...], input_step: int) -> LabelledLayout:
    """The input fields at their offsets, then FLOAT32 rgb, FLOAT32 confidence, UINT16 label.

    An input field that has one of those names (kitti2bag's ground-truth ``label``, a coloured
    cloud's ``rgb``) keeps its bytes and is declared as ``input_<name>``. The appended block
    starts 4-byte aligned; the point is padded to a multiple of 4 bytes.
    """
    renamed = tuple(f.name for f in fields if f.name in OUTPUT_FIELDS)
    fields = tuple(dataclasses.replace(f, name=f"input_{f.name}") if f.name in renamed else f for f in fields)
    names = [f.name for f in fields]
    if len(set(names)) != len(names):
        raise ScanRejected(
            "field_clash", f"renaming input field(s) {', '.join(renamed)} to input_<name> clashes with "
            f"fields already there ({', '.join(names)})"
        )
    base = -(-input_step // 4) * 4
    extra = (
        pc.Field("rgb", base, pc.FLOAT32),
        pc.Field("confidence", base + 4, pc.FLOAT32),
        pc.Field("label", base + 8, pc.UINT16),
    )
    return LabelledLayout(fields=fields + extra, point_step=base + 12, renamed=renamed)


def write_labelled(
    source: pc.CloudBuffer, scan: InputScan, labels: np.ndarray, confidence: np.ndarray, packed_colors: np.ndarray
) -> pc.CloudBuffer:
    """The labelled cloud of ``scan`` (read from ``source``) in :func:`labelled_layout`, in the
    input's point order and shape (``source``'s width, height and is_dense), its data one
    ``array.array`` that goes into the message as it is.

    ``labels``/``confidence`` are per pipeline point (the valid ones); the other points get
    label 0 and confidence 0. ``packed_colors`` is (num_classes,) uint32 0x00RRGGBB.
    """
    layout = labelled_layout(scan.fields, scan.point_step)
    num_points = scan.cloud.shape[0]
    buffer, out = pc.writable_cloud(layout.dtype, num_points)
    # Copy every input byte of each point at once as an opaque record: the fields stay exactly
    # as they came, padding included, and no per-field conversion happens.
    record = np.dtype((np.void, scan.point_step))
    raw = np.ndarray((num_points,), dtype=record, buffer=buffer, strides=(layout.point_step,))
    raw[...] = scan.cloud.view(record)
    valid = np.zeros(0, dtype=bool) if scan.valid is None else scan.valid
    _write_predictions(labels, confidence, valid, packed_colors, out["rgb"].view(np.uint32), out["confidence"],
                       out["label"])
    return pc.CloudBuffer(buffer, layout.fields, source.width, source.height, layout.point_step,
                          source.width * layout.point_step, is_dense=source.is_dense)


@kernel
def _write_predictions(
    labels: np.ndarray,
    confidence: np.ndarray,
    valid: np.ndarray,
    packed_colors: np.ndarray,
    rgb: np.ndarray,
    out_confidence: np.ndarray,
    out_label: np.ndarray,
) -> None:
    """The three new fields of every point in one pass over the interleaved output: ``labels``
    and ``confidence`` are of the pipeline's points, the valid ones (``valid``, or every point
    if it is empty); missing returns get label 0 and confidence 0."""
    every_point = valid.shape[0] == 0
    point = 0
    for i in range(rgb.shape[0]):
        if every_point or valid[i]:
            label, score = labels[point], confidence[point]
            point += 1
        else:
            label, score = 0, 0.0
        rgb[i] = packed_colors[label]
        out_confidence[i] = score
        out_label[i] = label


def filtered_mask(
    scan: InputScan, labels: np.ndarray, removed_classes: np.ndarray, crop_box: np.ndarray | None
) -> np.ndarray:
    """(N,) True for the points ``~/output/filtered`` keeps.

    Removed: points whose label is in ``removed_classes`` (missing returns have label 0) and,
    when ``crop_box`` = (x_min, y_min, z_min, x_max, y_max, z_max) is given, points inside it
    (the robot's own body, in the cloud's frame).
    """
    keep = ~np.isin(labels, removed_classes)
    if crop_box is not None:
        xyz = scan.points[:, :3]
        keep &= ~((xyz >= crop_box[:3]) & (xyz <= crop_box[3:])).all(axis=1)
    if scan.valid is None:
        return keep
    # Missing returns have label 0: kept unless class 0 is removed.
    every = np.full(scan.valid.shape, 0 not in removed_classes)
    every[scan.valid] = keep
    return every


def write_filtered(scan: InputScan, keep: np.ndarray) -> pc.CloudBuffer:
    """The input points where ``keep`` (N,) is true, in the input layout, as an unorganised cloud."""
    record = np.dtype((np.void, scan.point_step))
    count = int(np.count_nonzero(keep))
    buffer, out = pc.writable_cloud(record, count)
    np.compress(keep, scan.cloud.view(record), out=out)
    return pc.CloudBuffer(buffer, scan.fields, count, 1, scan.point_step, count * scan.point_step)
