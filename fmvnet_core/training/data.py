"""Training samples: the paper's five input settings, built on demand from dataset adapters.

A setting names projection, skewing and KNNI (Sec. VII, Fig. 8):

============  ===========  ======================  =====
setting       projection   points                  KNNI
============  ===========  ======================  =====
sp_dsk        SP           deskewed, as stored     no
sp_sk         SP           skewed (skew.py)        no
su_dsk        SU++         deskewed, as stored     no
su_sk         SU++         skewed (skew.py)        no
su_sk_knni    SU++         skewed (skew.py)        yes (the config's variant, A by default)
============  ===========  ======================  =====

(``su_dsk_knni`` / ``sp_sk_knni`` parse too; datasets without poses, whose scans carry their
rings, train on ``su_dsk_knni``.) Skewing needs the sequence's LiDAR poses and times.

Per sample: read the scan, map labels to train ids, skew; when augmenting, find the rings for
SU++ (RIG, Alg. 1, on the points in sensor order, which augmentation breaks) and augment; project
through :class:`fmvnet_core.projection.pipeline.Pipeline` (which runs RIG itself on points not augmented),
then crop a random window of columns when training at a lower width. Samples without
augmentation can be cached as ``.npz``; the cache key hashes the setting, the pipeline config,
the crop-free sample identity and the size and mtime of every file the adapter reads the scan
from (``source_files``; for computed scans, the adapter's ``cache_identity``: the simulator's
seed, scan and code version), and is stored in the file and checked again on load, so a cache never
serves images made under other settings or from changed data.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from ..config import dataset_config
from ..datasets import ScanSequence
from ..errors import DataError
from ..projection.pipeline import Pipeline, PipelineConfig
from ..scan.rings import ring_indices
from .augment import AugmentConfig, LabelledPoints, augment
from .setting import parse_setting, scan_points, setting_pipeline_config

CACHE_FORMAT = 1
#: Scans of a computed sequence that :meth:`RangeImageDataset.label_counts` simulates.
COUNTED_SCANS = 64


def _file_stats(paths: list[Path]) -> list[tuple[str, int, int]]:
    out = []
    for path in paths:
        stat = os.stat(path)
        out.append((str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns))
    return out


class RangeImageDataset(Dataset[dict[str, Any]]):
    """Range images + label images of the scans of one or more sequences, for one setting.

    Items: ``{"input": (6, H, W') float32, "labels": (H, W') int64, "index": int}`` where W' is
    ``crop_width`` (a random window of columns) when given, else the full width.
    Augmentation draws from ``numpy.random.default_rng([seed, epoch, index])``: a sample is the
    same whatever the worker, the rank or a resumed run (call :meth:`set_epoch` each epoch).
    """

    def __init__(
        self,
        sequences: list[ScanSequence],
        setting: str,
        pipeline_config: PipelineConfig,
        augment_config: AugmentConfig | None = None,
        crop_width: int | None = None,
        cache_dir: str | Path | None = None,
        seed: int = 123,
        repeat: int = 1,
    ):
        if not sequences:
            raise DataError("RangeImageDataset: no sequences given")
        names = {s.dataset for s in sequences}
        if len(names) != 1:
            raise DataError(f"RangeImageDataset: sequences of several datasets {sorted(names)}")
        self.dataset = names.pop()
        self.classes = dataset_config(self.dataset).classes
        self.setting = parse_setting(setting)
        self.pipeline_config = setting_pipeline_config(pipeline_config, self.setting)
        self.pipeline = Pipeline(self.pipeline_config)
        self.augment_config = augment_config
        if crop_width is not None and not 0 < crop_width <= self.pipeline_config.width:
            raise ValueError(f"crop_width {crop_width} must lie in 1..{self.pipeline_config.width}")
        self.crop_width = crop_width
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.seed = seed
        self.epoch = 0
        self.sequences = sequences
        if repeat < 1:
            raise ValueError(f"repeat must be >= 1, got {repeat}")
        # repeat > 1 lists every scan that many times per epoch (each copy augmented apart),
        # for datasets of a handful of scans.
        self.scans = [(s, i) for s, seq in enumerate(sequences) for i in range(len(seq))]
        self.items = self.scans * repeat
        names_to_ids = {n: i for i, n in enumerate(self.classes.names)}
        classes = augment_config.polarmix_classes if augment_config is not None else ()
        unknown = [c for c in classes if c not in names_to_ids]
        if unknown:
            raise ValueError(f"augment.polarmix_classes: {unknown} are not classes of {self.dataset}")
        self.instance_classes = np.array([names_to_ids[c] for c in classes], dtype=np.uint16)

    def __len__(self) -> int:
        return len(self.items)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    # -- points ---------------------------------------------------------------------------
    def _scan_points(self, item: int) -> LabelledPoints:
        """The item's points (skewed as the setting says), train-id labels and stored rings, if any."""
        seq_index, index = self.items[item]
        scan, points = scan_points(self.sequences[seq_index], index, self.setting)
        if scan.labels is None:
            raise DataError(f"{self.dataset} scan {scan.scan_id}: no labels, cannot train on it")
        return LabelledPoints(points, self.classes.to_train(scan.labels), scan.ring_index)

    def labelled_points(self, item: int) -> LabelledPoints:
        """:meth:`_scan_points` with ring indices for SU++ from RIG where the scan stores none:
        RIG reads the rings off the sensor order, which augmentation breaks."""
        points = self._scan_points(item)
        if self.setting.projection != "su++" or points.ring_index is not None:
            return points
        rings = ring_indices(points.points, max_rings=self.pipeline_config.height).ring_index
        return LabelledPoints(points.points, points.labels, rings)

    # -- images ---------------------------------------------------------------------------
    def cache_key(self, item: int) -> dict[str, Any]:
        seq_index, index = self.items[item]
        sequence = self.sequences[seq_index]
        key = {
            "format": CACHE_FORMAT,
            "setting": self.setting.name,
            "pipeline": self.pipeline_config.to_dict(),
            "dataset": self.dataset,
            "scan": sequence.scan_ids[index],
        }
        # Computed scans (the simulator) have no files; they name what they are made from.
        identity = getattr(sequence, "cache_identity", None)
        key.update({"source": identity(index)} if identity is not None else {"files": _file_stats(sequence.source_files(index))})
        return key

    def _image(self, points: LabelledPoints) -> tuple[np.ndarray, np.ndarray]:
        # Without rings (SU++, points as read: not augmented) the pipeline runs RIG itself and
        # projects with RIG's azimuths.
        prepared = self.pipeline.preprocess(points.points, points.ring_index, points.labels)
        assert prepared.labels is not None  # labels were given
        return prepared.tensor, prepared.labels

    def _cached_image(self, item: int) -> tuple[np.ndarray, np.ndarray]:
        if self.cache_dir is None:
            return self._image(self._scan_points(item))
        key = self.cache_key(item)
        text = json.dumps(key, sort_keys=True)
        path = self.cache_dir / f"{hashlib.sha256(text.encode()).hexdigest()[:32]}.npz"
        if path.is_file():
            with np.load(path) as stored:
                if str(stored["key"]) == text:
                    return stored["input"], stored["labels"]
        tensor, labels = self._image(self._scan_points(item))
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, input=tensor, labels=labels, key=np.array(text))
        os.replace(tmp, path)
        return tensor, labels

    def sample(self, item: int) -> tuple[np.ndarray, np.ndarray]:
        """(6, H, W') float32 input and (H, W') uint16 labels of one item (see the class doc)."""
        rng = np.random.default_rng([self.seed, self.epoch, item])
        if self.augment_config is None:
            tensor, labels = self._cached_image(item)
        else:
            def draw_other() -> LabelledPoints:
                return self.labelled_points(int(rng.integers(len(self.items))))

            points = augment(self.labelled_points(item), rng, self.augment_config, draw_other, self.instance_classes)
            tensor, labels = self._image(points)
        if self.crop_width is not None and self.crop_width < tensor.shape[2]:
            start = int(rng.integers(tensor.shape[2] - self.crop_width + 1))
            tensor = tensor[:, :, start : start + self.crop_width]
            labels = labels[:, start : start + self.crop_width]
        return np.ascontiguousarray(tensor), np.ascontiguousarray(labels)

    def __getitem__(self, item: int) -> dict[str, Any]:
        tensor, labels = self.sample(item)
        return {
            "input": torch.from_numpy(tensor),
            "labels": torch.from_numpy(labels.astype(np.int64)),
            "index": item,
        }

    def label_counts(self) -> np.ndarray:
        """Per-class point counts over the items' labels (train ids), for the WCE weights.

        A computed sequence (the simulator) of more than :data:`COUNTED_SCANS` scans is counted on
        that many of them, spread evenly, and scaled to its length: its streets are drawn from one
        distribution, and simulating thousands only to count them would take longer than training.
        """
        counts = np.zeros(self.classes.num_classes, dtype=np.float64)
        for seq_index, index, weight in self._counted_scans():
            scan = self.sequences[seq_index][index]
            if scan.labels is None:
                raise DataError(f"{self.dataset} scan {scan.scan_id} of {getattr(self.sequences[seq_index], 'path', 'a sequence')}: "
                                "no labels to train on; list only labelled scans (data.train)")
            counts += weight * np.bincount(self.classes.to_train(scan.labels), minlength=counts.size)
        return np.rint(counts).astype(np.int64)

    def _counted_scans(self) -> list[tuple[int, int, float]]:
        """(sequence, scan, weight) of the scans :meth:`label_counts` reads."""
        out: list[tuple[int, int, float]] = []
        for seq_index, sequence in enumerate(self.sequences):
            size = len(sequence)
            if getattr(sequence, "cache_identity", None) is None or size <= COUNTED_SCANS:
                out += [(seq_index, i, 1.0) for i in range(size)]
            else:
                picked = np.linspace(0, size - 1, COUNTED_SCANS).round().astype(int)
                out += [(seq_index, int(i), size / COUNTED_SCANS) for i in picked]
        return out
