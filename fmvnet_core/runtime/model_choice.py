"""``model_path: auto``: the most accurate model of the shipped family that keeps the sensor's rate.

The family is ``config/models.yaml`` (:func:`fmvnet_core.config.model_family`, most accurate
first). Each candidate is opened and warmed up as the node's model would be, then every
candidate labels the same sensor-sized synthetic scan in turn (:func:`fmvnet_core.support.timing.interleaved_ms`: this kind of machine drifts from
minute to minute), through the whole per-scan path the caller gives (the node's includes building
the output message). The first whose median scan time leaves ``free_share`` of the period free is
kept; where none does, the fastest, and the choice says so. Nothing here imports rclpy or torch.
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from functools import partial

from fmvnet_core.config import model_family
from fmvnet_core.runtime.labeller import Log, ScanLabeller
from fmvnet_core.runtime.parameters import AUTO_MODEL, NodeSettings
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.support.timing import interleaved_ms

#: The per-scan work timed for each candidate: the labeller and one cloud in, anything out.
ScanWork = Callable[[ScanLabeller, pc.CloudBuffer], object]


@dataclass(frozen=True)
class Candidate:
    path: str
    architecture: str
    scan_ms: float  # median of the timed rounds

    def row(self, budget_ms: float) -> str:
        return f"{self.path} ({self.architecture}): {self.scan_ms:.1f} ms {'fits' if self.scan_ms <= budget_ms else 'too slow'}"


@dataclass(frozen=True)
class ModelChoice:
    """What ``model_path: auto`` timed and kept: the log's table and a ``/diagnostics`` value."""

    period_s: float
    free_share: float
    candidates: tuple[Candidate, ...]  # most accurate first
    chosen: int

    @property
    def budget_ms(self) -> float:
        return (1.0 - self.free_share) * self.period_s * 1e3

    @property
    def fits(self) -> bool:
        return self.candidates[self.chosen].scan_ms <= self.budget_ms

    def table(self) -> list[str]:
        """One line per candidate, most accurate first, the kept one marked."""
        return [("* " if i == self.chosen else "  ") + c.row(self.budget_ms) for i, c in enumerate(self.candidates)]

    def summary(self) -> str:
        kept = self.candidates[self.chosen]
        rest = "; ".join(f"{c.architecture} {c.scan_ms:.1f} ms" for c in self.candidates)
        verdict = "the most accurate that fits" if self.fits else "none fits: the fastest"
        return (f"{kept.architecture} ({verdict}; budget {self.budget_ms:.1f} ms = {1 - self.free_share:.0%} of "
                f"{self.period_s * 1e3:g} ms; timed {rest})")


def choose(candidates: list[Candidate], period_s: float, free_share: float) -> ModelChoice:
    """The first of ``candidates`` (most accurate first) whose scan time fits, else the fastest."""
    timed = ModelChoice(period_s, free_share, tuple(candidates), chosen=0)
    fitting = [i for i, c in enumerate(candidates) if c.scan_ms <= timed.budget_ms]
    chosen = fitting[0] if fitting else min(range(len(candidates)), key=lambda i: candidates[i].scan_ms)
    return dataclasses.replace(timed, chosen=chosen)


def label_and_write(labeller: ScanLabeller, cloud: pc.CloudBuffer) -> object:
    """The per-scan path without a middleware: label, then write the labelled cloud."""
    return labeller.labelled_cloud(labeller.label(cloud))


def open_labeller(settings: NodeSettings, log: Log, work: ScanWork = label_and_write) -> tuple[ScanLabeller, ModelChoice | None]:
    """The node's labeller, warmed up: the named model, or under ``model_path: auto`` the family's
    choice (None where a model was named). ``work`` is what one scan costs the caller."""
    if settings.model.path != AUTO_MODEL:
        labeller = ScanLabeller(settings, log)
        log.info(f"warmed up in {labeller.warm_up():.2f} s (compiled loops, first inference)")
        return labeller, None
    family = model_family()
    labellers = []
    for path in family.candidates:
        labeller = ScanLabeller(settings.with_model(path), log)
        log.info(f"{path}: warmed up in {labeller.warm_up():.2f} s")
        labellers.append(labeller)
    period_s = 1.0 / settings.model.scan_rate_hz if settings.model.scan_rate_hz else labellers[0].sensor.scan_period_s
    cloud = labellers[0].timing_cloud()
    with ExitStack() as synthetic:
        for labeller in labellers:
            synthetic.enter_context(labeller.synthetic_scans())
        times = interleaved_ms([partial(work, labeller) for labeller in labellers], [cloud], family.rounds,
                               warm_rounds=1)
    timed = [Candidate(path, lab.engine.metadata.architecture, statistics.median(ms))
             for path, lab, ms in zip(family.candidates, labellers, times, strict=True)]
    choice = choose(timed, period_s, family.free_share)
    log.info(f"model_path auto: {choice.summary()}")
    for line in choice.table():
        log.info(f"  {line}")
    if not choice.fits:
        log.warning(f"model_path auto: no model of the family keeps {1 / period_s:g} Hz with "
                    f"{family.free_share:.0%} of the period free here; expect dropped scans")
    return labellers[choice.chosen], choice
