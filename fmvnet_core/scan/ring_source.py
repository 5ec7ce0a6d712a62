"""The rows of a cloud's points, decided in one place: which ring numbering a cloud has, whether
it fits the model, and how it maps to range-image rows, top beam in row 0 (what scan unfolding++
projects, Eq. (7)).

A cloud's rings come from its ring field, else from the row of an organised cloud, else per the
``missing_ring`` policy: RIG (the paper's Alg. 1, for clouds in sensor order), none (spherical
projection) or rejection. :func:`resolve_rings` says which (:class:`RingSource`), checks the
count against the model's rows and maps a driver's numbering through the sensor's
:class:`~fmvnet_core.scan.ring_order.RingOrder`; every reason to refuse the rings is a
:class:`RingRejected` whose ``kind`` the node logs and counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from functools import cache
from typing import Literal

import numpy as np

from ..config import driver_facts, sensor_profiles
from ..errors import DataError
from .ring_order import RingOrder, RingOrderMode, learn_ring_order
from .rings import checked_ring_indices


class RingSource(str, Enum):
    """Where a scan's rows came from. The values show in logs and diagnostics: they stay as they are."""

    FIELD = "field"  # the cloud's ring field, in the driver's numbering
    ROW = "row"  # the row of an organised cloud, in the driver's numbering
    RIG = "rig"  # Alg. 1 on a cloud in sensor order: top beam first by construction
    NONE = "none"  # no rings: the scan is projected spherically

    def __str__(self) -> str:  # the value, as the free strings this replaced printed, on every Python
        return self.value


#: What to do with an unorganised cloud without a ring field (the node's ``missing_ring``): RIG,
#: spherical projection, or skip it.
MissingRing = Literal["rig", "sp", "reject"]
#: The node's rejection kinds (``scan_input.Rejection``) that concern rings.
RingRejection = Literal["ring_range", "organised_rows", "missing_ring", "rig_failed", "ring_order", "ring_count"]


class RingRejected(DataError):
    """A cloud's rings cannot give the model's rows; ``kind`` names the problem, the message why."""

    def __init__(self, kind: RingRejection, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind


@dataclass(frozen=True)
class RingRules:
    """What decides a cloud's rows: the node's ring parameters and the sensor's rings."""

    ring_field: str
    num_rings: int  # the sensor's, which SU++ gives one range-image row each (Sec. III-B)
    max_ring_points: int  # RIG validation rule (Alg. 1)
    missing_ring: MissingRing
    ring_order: RingOrderMode = "auto"
    model_name: str = "the model"  # the model the rows are for, named in the ring_count message


@dataclass(frozen=True)
class Rings:
    """One scan's rows and where they came from."""

    rows: np.ndarray | None  # (M,) int32 range-image row of each valid point, top beam in row 0; None for NONE
    source: RingSource
    azimuth: np.ndarray | None  # (M,) azimuth_deg of the points when RIG computed it, for SU++ to reuse
    order: RingOrder | None  # the ring order that mapped a FIELD or ROW numbering: the next scan's known_order


def resolve_rings(
    field_values: np.ndarray | None,
    height: int,
    width: int,
    valid: np.ndarray | None,
    valid_points: np.ndarray,
    field_names: tuple[str, ...],
    rules: RingRules,
    known_order: RingOrder | None = None,
) -> Rings:
    """The rows of the ``valid_points`` (M >= 1) of a ``height`` x ``width`` cloud, or a :class:`RingRejected`.

    ``field_values`` are the valid points' values of ``rules.ring_field`` (None: the cloud has
    no such field, whose ``field_names`` are given for the hint of a rejection); ``valid`` the
    (N,) mask of the points that are ``valid_points`` (None: all). ``known_order`` is the order
    of the previous scan's numbering (:attr:`Rings.order`): pinned orders keep it, ``auto``
    keeps it while the scan is consistent with it, ``by_elevation`` learns anew every scan.
    """
    rings = rules.num_rings
    if field_values is not None:
        values = _field_rings(field_values, rules)
        source = RingSource.FIELD
    elif height > 1:
        if height != rings:
            raise RingRejected(
                "organised_rows",
                f"organised cloud has {height} rows and no '{rules.ring_field}' field, but the "
                f"sensor profile has {rings} rings",
            )
        row = np.repeat(np.arange(height, dtype=np.int32), width)
        values, source = (row if valid is None else row[valid]), RingSource.ROW
    elif rules.missing_ring == "reject":
        raise RingRejected(
            "missing_ring",
            f"no ring field '{rules.ring_field}' (parameter ring_field) and missing_ring is reject"
            + _ring_field_hint(field_names),
        )
    elif rules.missing_ring == "sp":
        return Rings(None, RingSource.NONE, None, None)
    else:
        try:
            report = checked_ring_indices(valid_points, rings, rules.max_ring_points, "no ring field (missing_ring: rig)")
        except DataError as err:
            raise RingRejected("rig_failed", f"{err}{_ring_field_hint(field_names)}") from err
        _check_ring_count(report.ring_index, RingSource.RIG, height, rules)
        # RIG numbers the rings top-first by construction (Alg. 1 follows the storage order).
        return Rings(report.ring_index, RingSource.RIG, report.azimuth, None)
    _check_ring_count(values, source, height, rules)
    order = _ring_order(valid_points, values, source, rules, known_order)
    return Rings(order.rows(values), source, None, order)


def _field_rings(field_values: np.ndarray, rules: RingRules) -> np.ndarray:
    """(M,) int32 ring field values, each a ring of the sensor."""
    rings = rules.num_rings
    ring = field_values.astype(np.int32)
    if ring.min() < 0 or ring.max() >= rings:
        bad = (ring < 0) | (ring >= rings)
        first = int(np.flatnonzero(bad)[0])
        raise RingRejected(
            "ring_range",
            f"{int(bad.sum())} points have '{rules.ring_field}' outside 0..{rings - 1} "
            f"(first value {int(ring[first])}); the sensor profile has {rings} rings",
        )
    return ring


def _check_ring_count(values: np.ndarray, source: RingSource, height: int, rules: RingRules) -> None:
    """Refuse a cloud whose ring count disagrees with the model's rows, whatever the parameters
    say: one row per ring is SU++'s premise (Sec. III-B), and a 32-ring cloud in a 64-row image
    fills half of it."""
    rows = rules.num_rings
    rings = height if source is RingSource.ROW else int(values.max()) + 1
    if rings == rows:
        return
    # Beams into an open sky return nothing, so with the top beam numbered last the highest
    # ring value seen falls short of the sensor's; a quarter of them empty is allowed.
    if source is RingSource.FIELD and 4 * rings >= 3 * rows:
        return
    how = {RingSource.ROW: f"{height} rows", RingSource.RIG: "found by RIG"}.get(
        source, f"'{rules.ring_field}' values 0..{rings - 1}")
    matching = [name for name, profile in sensor_profiles().items() if profile.num_rings == rings]
    raise RingRejected(
        "ring_count",
        f"the cloud has {rings} rings ({how}) but {rules.model_name} needs {rows} (one range-image "
        f"row per ring): export a model for this sensor (fmvnet export --sensor "
        f"{'|'.join(matching) or 'NAME'} ...) and pass it as model_path",
    )


def _ring_order(
    points: np.ndarray, values: np.ndarray, source: RingSource, rules: RingRules, known: RingOrder | None
) -> RingOrder:
    """The order of a FIELD or ROW numbering (a driver's, not necessarily top-first): ``known``
    when pinned, or under ``auto`` while the scan is consistent with it; else learned on the scan."""
    pinned = rules.ring_order in ("top_first", "bottom_first")
    if known is not None and (pinned or (rules.ring_order == "auto" and known.consistent(points, values))):
        return known
    try:
        return learn_ring_order(points, values, rules.num_rings, rules.ring_order,
                                f"'{rules.ring_field}'" if source is RingSource.FIELD else "rows")
    except DataError as err:
        raise RingRejected("ring_order", str(err)) from err


@cache
def _driver_ring_fields() -> dict[str, tuple[str, ...]]:
    """Ring field name -> the drivers (config/drivers.yaml) that publish it; read once, since a
    stream of rejected scans asks for it on every scan."""
    fields: dict[str, tuple[str, ...]] = {}
    for name, facts in driver_facts().items():
        fields[facts.ring_field] = (*fields.get(facts.ring_field, ()), name)
    return fields


def _ring_field_hint(names: tuple[str, ...]) -> str:
    """'; the cloud has ... set ring_field:=channel' when a field of a known driver's ring name
    is there under another name than ring_field, else ''."""
    known = _driver_ring_fields()
    present = [field for field in known if field in names]
    if not present:
        return ""
    return (f"; the cloud has a field '{present[0]}', the ring field of {', '.join(known[present[0]])}: "
            f"set ring_field:={present[0]}")
