"""Per-class statistics of labelled scans, to hold simulated streets against real ones.

For every class of a class map: its share of the labelled points, the distribution of its
ranges, of its remissions and of its height above the ground. The ground of a scan is the
median z of its road points (of all its ground classes where it has no road): the sensor's
height above the road is what both a real car and the simulator fix, so heights compare
between a real sequence and the simulator whatever their frames.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Quantiles each distribution is summarised by.
QUANTILES = (0.1, 0.5, 0.9)
#: Levels of the remission deciles, the distribution the simulator draws from (config/simulator.yaml).
DECILES = tuple(np.linspace(0.0, 1.0, 11))
#: Bin edges of the remission histogram (remission in [0, 1]).
REMISSION_EDGES = np.linspace(0.0, 1.0, 11)
#: Bin edges of the range histogram, metres.
RANGE_EDGES = np.array([0.0, 5.0, 10.0, 20.0, 40.0, 80.0, 200.0])
#: Classes whose points are the ground, when a scan has no road to measure it by.
GROUND_CLASSES = ("road", "parking", "sidewalk", "other-ground", "terrain")


@dataclass(frozen=True)
class PointFeatures:
    """What the statistics need of labelled points, over any number of scans."""

    label: np.ndarray  # (N,) train id
    range_m: np.ndarray  # (N,) distance from the sensor
    height_m: np.ndarray  # (N,) z above the scan's ground
    remission: np.ndarray  # (N,)

    @classmethod
    def concatenate(cls, parts: Iterable[PointFeatures]) -> PointFeatures:
        parts = list(parts)
        return cls(*(np.concatenate([getattr(p, name) for p in parts])
                     for name in ("label", "range_m", "height_m", "remission")))


def scan_features(points: np.ndarray, train_labels: np.ndarray, names: tuple[str, ...]) -> PointFeatures:
    """The features of one scan's labelled points (train id > 0); ``names`` are the class names
    by train id (the ground is measured by its road points, else its other ground classes)."""
    labelled = train_labels > 0
    xyz = np.asarray(points[labelled, :3], dtype=np.float64)
    label = np.asarray(train_labels[labelled], dtype=np.int64)
    road = label == names.index("road")
    if not road.any():
        road = np.isin(label, [names.index(n) for n in GROUND_CLASSES])
    ground_z = float(np.median(xyz[road, 2])) if road.any() else float(np.min(xyz[:, 2], initial=0.0))
    return PointFeatures(label=label, range_m=np.linalg.norm(xyz, axis=1), height_m=xyz[:, 2] - ground_z,
                         remission=np.asarray(points[labelled, 3], dtype=np.float64))


def class_statistics(features: PointFeatures, names: tuple[str, ...]) -> dict[str, Any]:
    """Per class name (train id > 0): its point share (%), range, height and remission quantiles
    and histograms; a class without points gets only ``share: 0``."""
    total = max(len(features.label), 1)
    result: dict[str, Any] = {}
    for train_id, name in enumerate(names):
        if train_id == 0:
            continue
        mask = features.label == train_id
        count = int(mask.sum())
        entry: dict[str, Any] = {"points": count, "share": 100.0 * count / total}
        if count:
            remission = features.remission[mask]
            entry.update(
                range_quantiles=_quantiles(features.range_m[mask]),
                range_histogram=_shares(features.range_m[mask], RANGE_EDGES),
                height_quantiles=_quantiles(features.height_m[mask]),
                remission_mean=float(remission.mean()),
                remission_std=float(remission.std()),
                remission_quantiles=_quantiles(remission),
                remission_deciles=[round(float(q), 3) for q in np.quantile(remission, DECILES)],
                remission_histogram=_shares(remission, REMISSION_EDGES),
            )
        result[name] = entry
    return result


def gap(real: dict[str, Any], simulated: dict[str, Any]) -> dict[str, float]:
    """One number per kind of statistic for how far the simulated classes are from the real ones:
    the total variation distance of the class shares (%), and over the classes present in both,
    the mean absolute difference of median range (m), median height (m) and mean remission, and
    the mean total variation distance of the remission histograms (%)."""
    both = [n for n in real if real[n]["points"] and simulated.get(n, {}).get("points")]
    share_tv = 0.5 * sum(abs(real[n]["share"] - simulated.get(n, {}).get("share", 0.0)) for n in real)

    def mean_abs(key: str, index: int | None = None) -> float:
        values = [(real[n][key] if index is None else real[n][key][index])
                  - (simulated[n][key] if index is None else simulated[n][key][index]) for n in both]
        return float(np.mean(np.abs(values))) if values else float("nan")

    remission_tv = [0.5 * float(np.abs(np.subtract(real[n]["remission_histogram"],
                                                   simulated[n]["remission_histogram"])).sum()) for n in both]
    return {
        "classes_missing": float(sum(1 for n in real if real[n]["points"] and not simulated.get(n, {}).get("points"))),
        "share_tv_pct": share_tv,
        "median_range_m": mean_abs("range_quantiles", 1),
        "median_height_m": mean_abs("height_quantiles", 1),
        "remission_mean": mean_abs("remission_mean"),
        "remission_histogram_tv_pct": float(np.mean(remission_tv)) if remission_tv else float("nan"),
    }


def _quantiles(values: np.ndarray) -> list[float]:
    return [float(q) for q in np.quantile(values, QUANTILES)]


def _shares(values: np.ndarray, edges: np.ndarray) -> list[float]:
    """Percent of ``values`` in each bin of ``edges``, those beyond in the end bins."""
    counts, _ = np.histogram(np.clip(values, edges[0], edges[-1]), edges)
    return [100.0 * float(c) / max(len(values), 1) for c in counts]
