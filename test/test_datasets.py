"""Dataset adapters behind the ScanSequence interface: SemanticPOSS, nuScenes, the simulator."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from fmvnet_core.datasets.nuscenes import NuScenesSequence, read_lidarseg_labels
from fmvnet_core.datasets.registry import open_folder
from fmvnet_core.datasets.semanticposs import SemanticPossSequence, read_poss_rings
from fmvnet_core.errors import DataError
from fmvnet_core.projection.pipeline import PipelineConfig
from fmvnet_core.training.data import RangeImageDataset

REPO = Path(__file__).resolve().parents[1]


def _poss_sequence(root: Path, rings_cols: list[tuple[int, int]]) -> Path:
    """A SemanticPOSS-layout sequence with one scan whose points sit at the given cells.

    There is no real SemanticPOSS data here; the tag layout (40 x 1800 bytes, row-major, ring 0
    on top) is the format documented in fmvnet_core.datasets.semanticposs.
    """
    seq = root / "sequences" / "02"
    for folder in ("velodyne", "labels", "tag"):
        (seq / folder).mkdir(parents=True)
    cells = sorted(r * 1800 + c for r, c in rings_cols)
    n = len(cells)
    points = np.column_stack([np.arange(n) + 1.0, np.zeros(n), np.zeros(n), np.full(n, 0.5)]).astype(np.float32)
    points.tofile(seq / "velodyne" / "000000.bin")
    np.full(n, 22, dtype=np.uint32).tofile(seq / "labels" / "000000.label")  # 22: ground
    tag = np.zeros(40 * 1800, dtype=np.uint8)
    tag[cells] = 1
    tag.tofile(seq / "tag" / "000000.tag")
    return seq


def test_semanticposs_rings_from_tag_file(tmp_path):
    cells = [(0, 5), (0, 1799), (3, 0), (39, 100), (17, 900)]
    seq = SemanticPossSequence(_poss_sequence(tmp_path, cells))
    scan = seq[0]
    assert seq.dataset == "semanticposs" and seq.scan_ids == ["000000"]
    np.testing.assert_array_equal(scan.ring_index, [0, 0, 3, 17, 39])  # row-major order of the cells
    assert scan.ring_index.dtype == np.int32 and len(scan.points) == 5
    assert (scan.labels == 22).all()


def test_semanticposs_tag_mismatch_is_an_error(tmp_path):
    seq = _poss_sequence(tmp_path, [(0, 1), (1, 1)])
    with pytest.raises(DataError, match="2 set cells for a scan of 3 points"):
        read_poss_rings(seq / "tag" / "000000.tag", 3, 40, 1800)
    with pytest.raises(DataError, match="expected 64 x 2048"):
        read_poss_rings(seq / "tag" / "000000.tag", 2, 64, 2048)


def test_nuscenes_folder_mode_reads_the_real_sweep(nuscenes_scan):
    seq = NuScenesSequence(nuscenes_scan.parent)
    scan = seq[0]
    assert seq.dataset == "nuscenes" and len(seq) == 1
    assert scan.points.shape == (34688, 4) and scan.labels is None
    assert scan.ring_index.min() == 0 and scan.ring_index.max() == 31


def _nuscenes_tables(root: Path, sweep: Path, labels: np.ndarray) -> None:
    """Minimal nuScenes tables: two scenes, one keyframe each, the real sweep under both names."""
    version = root / "v1.0-mini"
    version.mkdir(parents=True)
    (root / "samples" / "LIDAR_TOP").mkdir(parents=True)
    (root / "lidarseg" / "v1.0-mini").mkdir(parents=True)
    sample_data, samples, scenes, lidarseg = [], [], [], []
    for i, scene in enumerate(["scene-0001", "scene-0002"]):
        name = f"samples/LIDAR_TOP/sweep{i}.pcd.bin"
        shutil.copy(sweep, root / name)
        label_name = f"lidarseg/v1.0-mini/sd{i}_lidarseg.bin"
        labels.astype(np.uint8).tofile(root / label_name)
        scenes.append({"token": f"sc{i}", "name": scene})
        samples.append({"token": f"s{i}", "scene_token": f"sc{i}", "timestamp": 1000 + i})
        sample_data.append({"token": f"sd{i}", "sample_token": f"s{i}", "filename": name, "is_key_frame": True,
                            "timestamp": 1_000_000 * (i + 1)})
        lidarseg.append({"token": f"ls{i}", "sample_data_token": f"sd{i}", "filename": label_name})
    sample_data.append({"token": "cam", "sample_token": "s0", "filename": "samples/CAM_FRONT/x.jpg", "is_key_frame": True,
                        "timestamp": 5})
    for table, rows in (("sample_data", sample_data), ("sample", samples), ("scene", scenes), ("lidarseg", lidarseg)):
        (version / f"{table}.json").write_text(json.dumps(rows))
    (root / "splits").mkdir()
    (root / "splits" / "val.txt").write_text("scene-0002\n")


def test_nuscenes_tables_labels_and_split(tmp_path, nuscenes_scan):
    # The real sweep has no lidarseg label; these labels are synthetic (ids 0..31 cycling).
    labels = np.arange(34688) % 32
    _nuscenes_tables(tmp_path, nuscenes_scan, labels)
    everything = NuScenesSequence(tmp_path, version="v1.0-mini")
    assert len(everything) == 2  # the camera record is not a LIDAR_TOP sweep
    val = NuScenesSequence(tmp_path, version="v1.0-mini", split="val")
    assert len(val) == 1 and val.sweep_path(0).name == "sweep1.pcd.bin"
    scan = val[0]
    np.testing.assert_array_equal(scan.labels, labels)
    assert scan.labels.dtype == np.uint32 and scan.stamp == 0.0
    with pytest.raises(DataError, match="no scene list for split 'train'"):
        NuScenesSequence(tmp_path, version="v1.0-mini", split="train")
    with pytest.raises(DataError, match="3 labels for a sweep of 34688 points"):
        np.zeros(3, np.uint8).tofile(tmp_path / "bad.bin")
        read_lidarseg_labels(tmp_path / "bad.bin", 34688)


def test_nuscenes_cache_follows_the_lidarseg_file(tmp_path, nuscenes_scan):
    """The label file is a source file of the sample: changing it changes the cache key."""
    _nuscenes_tables(tmp_path, nuscenes_scan, np.full(34688, 17))  # 17: car
    seq = NuScenesSequence(tmp_path, version="v1.0-mini", split="val")
    label_file = tmp_path / "lidarseg" / "v1.0-mini" / "sd1_lidarseg.bin"
    assert seq.source_files(0) == [seq.sweep_path(0), label_file]
    config, cache = PipelineConfig.from_dataset("nuscenes"), tmp_path / "cache"
    data = RangeImageDataset([seq], "su_dsk", config, cache_dir=cache)
    key = data.cache_key(0)
    car = data.classes.names.index("car")
    assert set(np.unique(data.sample(0)[1])) == {0, car}
    np.full(34688, 30, dtype=np.uint8).tofile(label_file)  # 30: vegetation, same size
    os.utime(label_file, ns=(1, 1))
    assert data.cache_key(0) != key
    fresh = RangeImageDataset([seq], "su_dsk", config, cache_dir=cache).sample(0)[1]
    assert set(np.unique(fresh)) == {0, data.classes.names.index("vegetation")}


def test_scan_range_errors_name_the_option(tmp_path, nuscenes_scan):
    with pytest.raises(DataError, match=r"^data.train\[0\].scans '5-9': no scans in that range \(have 0..0\)"):
        open_folder("nuscenes", nuscenes_scan.parent, "5-9", option="data.train[0].scans")
    with pytest.raises(DataError, match=r"^--scans 'a-b': expected A-B"):
        NuScenesSequence(nuscenes_scan.parent, scans="a-b")


# -- the simulator as a dataset -------------------------------------------------------------
def test_simulated_scans_are_deterministic_labelled_and_skewed(tmp_path):
    from fmvnet_core.config import dataset_config
    from fmvnet_core.datasets.simulated import SimulatedSequence
    from fmvnet_core.simulation.materials import MATERIALS

    seq = SimulatedSequence([1000, 1001], scans_per_seed=1)
    assert seq.dataset == "semantickitti" and seq.scan_ids == ["s1000_0", "s1001_0"] and seq.source_files(0) == []
    first, again, other = seq[0], SimulatedSequence([1000])[0], seq[1]
    assert np.array_equal(first.points, again.points) and np.array_equal(first.labels, again.labels)
    assert first.points.shape != other.points.shape or not np.array_equal(first.points, other.points)
    # Every point carries a SemanticKITTI raw id of one of the simulator's materials.
    classes = dataset_config("semantickitti").classes
    train = classes.to_train(first.labels)
    assert train.min() > 0
    assert {classes.names[i] for i in np.unique(train)} <= set(MATERIALS)
    assert {"road", "building", "car", "vegetation"} <= {classes.names[i] for i in np.unique(train)}
    assert first.ring_index is not None and first.ring_index.max() == 63
    # points are the deskewed twin; raw_points the true raw sweep (the sensor moves 0.8 m a sweep).
    raw = seq.raw_points(0)
    assert raw.shape == first.points.shape and np.array_equal(raw[:, 3], first.points[:, 3])
    assert 0.1 < np.abs(raw[:, :3] - first.points[:, :3]).max() < 1.0

    # Through the training input path: *_sk takes the raw sweep as is, *_dsk the stored twin.
    config = PipelineConfig.from_dataset("semantickitti", width=512)
    sk = RangeImageDataset([seq], "su_sk_knni", config, cache_dir=tmp_path)
    assert np.array_equal(sk._scan_points(0).points, raw)
    dsk = RangeImageDataset([seq], "su_dsk", config)
    assert np.array_equal(dsk._scan_points(0).points, first.points)
    tensor, labels = sk.sample(0)
    assert tensor.shape == (6, 64, 512) and set(np.unique(labels)) <= set(np.unique(train)) | {0}
    # The cache is keyed on what the scan is made from (seed, scan, simulator code), not files.
    keys = [sk.cache_key(i) for i in range(2)]
    assert "files" not in keys[0] and keys[0]["source"]["seed"] == 1000 and keys[1]["source"]["seed"] == 1001
    assert len(keys[0]["source"]["simulator"]) == 16
    assert np.array_equal(sk.sample(0)[0], tensor)  # served from the cache, same image


def test_simulated_training_entries_avoid_the_demo_seed():
    import argparse

    import yaml

    from fmvnet_core.datasets.simulated import DEMO_SEED, SimulatedSequence, parse_seed_range
    from fmvnet_core.training.sequences import open_sequences

    with pytest.raises(DataError, match="demo"):
        SimulatedSequence([DEMO_SEED, 1000])
    with pytest.raises(DataError, match="seeds"):
        parse_seed_range("10-2")
    mixed = open_sequences("semantickitti", REPO / ".." / "shared" / "data" / "semantickitti",
                           [{"simulated": {"seeds": "1000-1003", "scans": 2}, "repeat": 2}])
    assert len(mixed) == 2 and mixed[0] is mixed[1] and len(mixed[0]) == 8
    # What the checkpoint and ONNX metadata say: each sequence once with its repeat, and the start.
    from types import SimpleNamespace

    from fmvnet_core.training.trainer import Trainer

    fake = SimpleNamespace(
        dataset_name="semantickitti",
        setting=SimpleNamespace(name="su_sk_knni"), step=4, steps_per_epoch=2,
        config=SimpleNamespace(model=SimpleNamespace(init="/runs/a/last.pt"), data=SimpleNamespace(crop_width=256),
                               optim=SimpleNamespace(batch_size=2)),
    )
    fake.train_set = type("Items", (), {"sequences": mixed, "__len__": lambda self: 16})()
    text = Trainer.training_data(fake)
    assert "simulator seeds 1000-1003 x 2 sweeps" in text and "[s1000_0..s1003_1] x 2" in text
    assert text.count("simulator seeds") == 1 and "16 scans" in text and text.endswith("weights of /runs/a/last.pt")
    with pytest.raises(ValueError, match="SemanticKITTI"):
        open_sequences("semanticposs", "/nonexistent", [{"simulated": {"seeds": "1000"}}])
    # The demo's default seed is DEMO_SEED, and no shipped training config trains on it.
    from fmvnet_ros.commands.demo import add_arguments

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.parse_args([]).seed == DEMO_SEED
    seen = 0
    for path in sorted((REPO / "config" / "train").glob("*.yaml")):
        for entry in yaml.safe_load(path.read_text())["data"].get("train", []):
            if isinstance(entry, dict) and "simulated" in entry:
                seeds = parse_seed_range(entry["simulated"]["seeds"])
                assert DEMO_SEED not in seeds and min(seeds) >= 1000, path.name
                seen += 1
    assert seen >= 1
