"""Simulated SemanticKITTI-like scans: :func:`fmvnet_core.simulation.simulator.simulate_sequence` as a dataset.

One adapter covers a range of simulator seeds, ``scans_per_seed`` consecutive sweeps of each
seed's street (scan ids ``"s<seed>_<i>"``). Labels are SemanticKITTI raw ids, so the adapter's
``dataset`` is ``"semantickitti"`` and its scans mix with real SemanticKITTI sequences under the
same class map and normalisation.

Skewing. Like a SemanticKITTI ``.bin``, :class:`Scan` ``.points`` is the *deskewed* sweep (the
simulator's exact deskewed twin). Unlike SemanticKITTI, the simulator also knows the true raw
sweep, so :meth:`SimulatedSequence.raw_points` returns it and the ``*_sk`` training settings
use it (``training/setting.py``) instead of re-skewing the deskewed points from poses under the
constant-velocity model of :mod:`fmvnet_core.scan.skew`. Rings are the simulator's own (exact), so
SU++ does not need RIG for these scans.

The demo (``fmvnet demo``) simulates seed 0 by default; training configs use seeds far from it
(:data:`DEMO_SEED`, :func:`check_seeds`), so a model is never scored on a street it saw.

There are no files: :meth:`source_files` is empty and :meth:`cache_identity` names what a scan
is made from instead (seed, scan, sweeps per seed, a hash of the simulator's source and of its
default sensor model, and the model of the ``sensor`` profile when one is simulated), which the
training cache keys on.
"""

from __future__ import annotations

import hashlib
import inspect
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..config import sensor_profile
from ..errors import DataError
from ..simulation.simulator import SensorModel, SimulatedScan, simulate_sequence
from . import Scan, parse_inclusive_range

#: The seed ``fmvnet demo`` simulates by default (``fmvnet_ros/commands/demo.py``).
DEMO_SEED = 0


def parse_seed_range(text: str | int, option: str = "seeds") -> list[int]:
    """``"A-B"`` (inclusive), ``"A"`` or an int -> the list of seeds."""
    lo, hi = parse_inclusive_range(text, option, "seeds")
    if lo < 0 or hi < lo:
        raise DataError(f"{option} {text!r}: expected 0 <= A <= B")
    return list(range(lo, hi + 1))


def check_seeds(seeds: list[int], forbidden: tuple[int, ...] = (DEMO_SEED,), option: str = "seeds") -> None:
    """Refuse seeds the demo uses: training on them would score the demo on its training data."""
    clash = sorted(set(seeds) & set(forbidden))
    if clash:
        raise DataError(f"{option}: seeds {clash} are the demo's; train on other seeds (e.g. 1000-)")


@lru_cache(maxsize=1)
def simulator_version() -> str:
    """Hash of the simulator's source (the sensor, the street, its solids and materials), of its
    default sensor model and of its measured facts (config/simulator.yaml): a cached image of a
    simulated scan is valid only while all are unchanged."""
    from ..simulation import materials, simulator, solids, street

    text = ("".join(inspect.getsource(module) for module in (simulator, street, solids, materials))
            + repr(simulator.SensorModel()) + repr(materials.simulator_facts()))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class SimulatedSequence:
    """``scans_per_seed`` sweeps of each seed's street, simulated on demand.

    Only the last street simulated is kept: a training run streams thousands of seeds (a street
    takes a fraction of a second to simulate, an HDL-64E sweep about 4 MB to keep).
    """

    dataset = "semantickitti"

    def __init__(
        self,
        seeds: list[int],
        scans_per_seed: int = 1,
        speed_mps: float = 8.0,
        yaw_rate: float = 0.0,
        allow_demo_seed: bool = False,
        option: str = "simulated",
        sensor: str | None = None,
    ):
        """``sensor``: a profile of config/sensors.yaml to simulate (its beams, columns and sweep
        period, :meth:`~fmvnet_core.simulation.simulator.SensorModel.from_profile`); None: the simulator's
        HDL-64E, as SemanticKITTI's."""
        if not seeds:
            raise DataError(f"{option}: no seeds")
        if scans_per_seed < 1:
            raise DataError(f"{option}: scans per seed must be >= 1, got {scans_per_seed}")
        if not allow_demo_seed:
            check_seeds(seeds, option=f"{option}.seeds")
        self.seeds = list(seeds)
        self.scans_per_seed = int(scans_per_seed)
        self.speed_mps, self.yaw_rate = float(speed_mps), float(yaw_rate)
        self.sensor = sensor
        if sensor is not None:
            sensor_profile(sensor)  # an unknown name fails here, naming the known ones
        self._scan_ids = [f"s{seed}_{i}" for seed in self.seeds for i in range(self.scans_per_seed)]
        self._street: tuple[int, list[SimulatedScan]] | None = None

    @property
    def description(self) -> str:
        """What ``training_data`` (trainer, ONNX metadata) names these scans by."""
        seeds = f"{self.seeds[0]}-{self.seeds[-1]}" if len(self.seeds) > 1 else str(self.seeds[0])
        sensor = f", sensor {self.sensor}" if self.sensor is not None else ""
        return (f"simulator seeds {seeds} x {self.scans_per_seed} sweeps (speed {self.speed_mps} m/s, "
                f"yaw rate {self.yaw_rate}{sensor})")

    @property
    def scan_ids(self) -> list[str]:
        return self._scan_ids

    def __len__(self) -> int:
        return len(self._scan_ids)

    def _locate(self, index: int) -> tuple[int, int]:
        if not 0 <= index < len(self._scan_ids):
            raise IndexError(index)
        return self.seeds[index // self.scans_per_seed], index % self.scans_per_seed

    def simulated(self, index: int) -> SimulatedScan:
        """The :class:`fmvnet_core.simulation.simulator.SimulatedScan` of scan ``index``."""
        seed, i = self._locate(index)
        if self._street is None or self._street[0] != seed:
            self._street = (seed, simulate_sequence(self.scans_per_seed, seed, self.speed_mps, self.yaw_rate, self._model()))
        return self._street[1][i]

    def _model(self) -> SensorModel | None:
        return None if self.sensor is None else SensorModel.from_profile(sensor_profile(self.sensor))

    def __getitem__(self, index: int) -> Scan:
        sim = self.simulated(index)
        return Scan(
            scan_id=self._scan_ids[index],
            points=sim.deskewed_points,
            ring_index=sim.ring_index,
            labels=sim.labels_raw,
            stamp=sim.stamp,
        )

    def raw_points(self, index: int) -> np.ndarray:
        """(N, 4) the true raw (skewed) sweep, in the order of ``self[index].points``."""
        return self.simulated(index).raw_points

    def source_files(self, index: int) -> list[Path]:
        """None: the scans are computed (see :meth:`cache_identity`)."""
        return []

    def cache_identity(self, index: int) -> dict[str, Any]:
        """What scan ``index`` is made from, for cache keys in place of file stats."""
        seed, i = self._locate(index)
        return {
            "simulator": simulator_version(),
            "seed": seed,
            "scan": i,
            "scans_per_seed": self.scans_per_seed,
            "speed_mps": self.speed_mps,
            "yaw_rate": self.yaw_rate,
            # the simulated beams and columns: a profile's values, not just its name
            "sensor": repr(self._model()) if self.sensor is not None else None,
        }
