"""nuScenes lidarseg: ``samples/LIDAR_TOP/*.pcd.bin`` sweeps (ring given, bottom beam first) with
uint8 labels; scans give the rings as rows, top beam first (:func:`fmvnet_core.scan.ring_order.top_first_rows`).

Two ways to open a nuScenes folder:

* with its tables (``<root>/<version>/{sample_data,sample,scene,lidarseg}.json``): the keyframe
  LIDAR_TOP sweeps of the chosen scenes, each with its ``lidarseg/<version>/<token>_lidarseg.bin``
  label file (one uint8 general-class id 0-31 per point; ``config/datasets/nuscenes.yaml`` maps
  them to the 16 challenge classes). A split name (``train``, ``val``) selects the scenes listed
  one per line in ``<root>/splits/<split>.txt`` (write those files once from nuscenes-devkit's
  ``nuscenes.utils.splits.create_splits_scenes()``; the scene lists are not repeated here).
* without tables: every ``*.pcd.bin`` under ``<root>/samples/LIDAR_TOP`` (or ``root`` itself), sorted
  by name, unlabelled.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..config import dataset_config
from ..errors import DataError
from ..scan.readers import read_nuscenes_scan
from ..scan.ring_order import top_first_rows
from . import Scan, parse_scan_range


def read_lidarseg_labels(path: str | Path, num_points: int) -> np.ndarray:
    """A lidarseg ``*_lidarseg.bin`` file: (N,) uint8 general-class ids, returned as uint32."""
    path = Path(path)
    try:
        labels = np.fromfile(path, dtype=np.uint8)
    except FileNotFoundError as err:
        raise DataError(f"{path}: no such lidarseg file") from err
    if labels.size != num_points:
        raise DataError(f"{path}: {labels.size} labels for a sweep of {num_points} points")
    return labels.astype(np.uint32)


def _load_table(path: Path) -> list[dict[str, Any]]:
    try:
        table: list[dict[str, Any]] = json.loads(path.read_text())  # JSON: untyped values
        return table
    except FileNotFoundError as err:
        raise DataError(f"{path}: missing nuScenes table") from err
    except json.JSONDecodeError as err:
        raise DataError(f"{path}: not valid JSON: {err}") from err


def read_split(root: Path, split: str) -> list[str]:
    path = root / "splits" / f"{split}.txt"
    if not path.is_file():
        raise DataError(f"{path}: no scene list for split {split!r} (one scene name per line)")
    return [line.strip() for line in path.read_text().splitlines() if line.strip()]


class Sweep(NamedTuple):
    path: Path  # the .pcd.bin file
    labels: Path | None  # its lidarseg file, where the tables list one
    stamp: float | None  # seconds since the scene's first keyframe, where the tables give it


class NuScenesSequence:
    """Keyframe LIDAR_TOP sweeps of a nuScenes folder, in time order (see the module docstring).

    Scan ids are the sweeps' positions in that order (``000000`` ...), which ``scans`` selects from.
    """

    dataset = "nuscenes"

    def __init__(
        self,
        root: str | Path,
        version: str = "v1.0-trainval",
        split: str | None = None,
        scans: str | None = None,
        option: str = "--scans",
    ):
        self.root = Path(root)
        tables = self.root / version
        if (tables / "sample_data.json").is_file():
            sweeps = self._from_tables(tables, split)
        else:
            if split is not None:
                raise DataError(f"{tables}: split {split!r} needs the nuScenes tables (sample_data.json ...)")
            folder = self.root / "samples" / "LIDAR_TOP"
            folder = folder if folder.is_dir() else self.root
            sweeps = [Sweep(path, None, None) for path in sorted(folder.glob("*.pcd.bin"))]
        if not sweeps:
            raise DataError(f"{self.root}: no LIDAR_TOP .pcd.bin sweeps found")
        chosen = parse_scan_range(scans, range(len(sweeps)), option)
        self._sweeps = [sweeps[i] for i in chosen]
        self._scan_ids = [f"{i:06d}" for i in chosen]

    def _from_tables(self, tables: Path, split: str | None) -> list[Sweep]:
        sample_data = _load_table(tables / "sample_data.json")
        samples = {s["token"]: s for s in _load_table(tables / "sample.json")}
        scenes = {s["token"]: s["name"] for s in _load_table(tables / "scene.json")}
        lidarseg_path = tables / "lidarseg.json"
        lidarseg = {e["sample_data_token"]: e["filename"] for e in _load_table(lidarseg_path)} if lidarseg_path.is_file() else {}
        wanted = set(read_split(self.root, split)) if split is not None else None
        rows = []
        for record in sample_data:
            name = record["filename"]
            if not (record.get("is_key_frame") and "LIDAR_TOP" in name):
                continue
            scene = scenes[samples[record["sample_token"]]["scene_token"]]
            if wanted is not None and scene not in wanted:
                continue
            label = lidarseg.get(record["token"])
            rows.append((scene, record["timestamp"], self.root / name, self.root / label if label else None))
        rows.sort(key=lambda r: (r[0], r[1]))
        start: dict[str, int] = {}
        for scene, stamp, _, _ in rows:
            start.setdefault(scene, stamp)
        return [Sweep(path, label, (stamp - start[scene]) * 1e-6) for scene, stamp, path, label in rows]

    @property
    def scan_ids(self) -> list[str]:
        return self._scan_ids

    def __len__(self) -> int:
        return len(self._sweeps)

    def __getitem__(self, index: int) -> Scan:
        sweep = self._sweeps[index]
        points, ring = read_nuscenes_scan(sweep.path)
        rows = top_first_rows(points, ring, dataset_config(self.dataset).sensor.num_rings, str(sweep.path))
        labels = read_lidarseg_labels(sweep.labels, len(points)) if sweep.labels is not None else None
        return Scan(self._scan_ids[index], points, rows, labels, sweep.stamp)

    def sweep_path(self, index: int) -> Path:
        return self._sweeps[index].path

    def source_files(self, index: int) -> list[Path]:
        """The sweep and its lidarseg label file, where present."""
        sweep = self._sweeps[index]
        return [f for f in (sweep.path, sweep.labels) if f is not None and f.is_file()]
