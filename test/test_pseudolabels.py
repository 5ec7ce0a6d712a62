"""fmvnet pseudolabel: a teacher's labels for the unlabelled real scans, in a sequence folder that
links the recordings (never copies them) and trains like any other."""

from __future__ import annotations

import numpy as np
import pytest

from fmvnet_core.config import dataset_config
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.inference.engine import InferenceEngine
from fmvnet_core.projection.pipeline import Pipeline
from fmvnet_core.training.evaluate import predict_scan
from fmvnet_core.training.setting import parse_setting
from fmvnet_ros.cli import main as fmvnet

from bag_helpers import random_model


@pytest.fixture(scope="module")
def teacher(tmp_path_factory, kitti_sequence):
    return random_model(tmp_path_factory, kitti_sequence)


def test_unlabelled_scans_get_the_teachers_labels_and_the_rest_is_linked(teacher, kitti_sequence, tmp_path, capsys):
    out = tmp_path / "semantickitti" / "sequences" / "00"
    assert fmvnet(["pseudolabel", str(teacher), str(kitti_sequence), str(out), "--scans", "3-3"]) == 0
    assert "labels for scans 000003" in capsys.readouterr().out
    assert (out / "velodyne").resolve() == (kitti_sequence / "velodyne").resolve()  # a link: nothing copied
    assert sorted(p.name for p in (out / "labels").iterdir()) == [f"00000{i}.label" for i in range(4)]
    assert all((out / "labels" / f"00000{i}.label").is_symlink() for i in range(3))  # the ground truth, linked
    # The file holds what the teacher gives each point through the run-time pipeline and NLA, as raw ids.
    engine = InferenceEngine(teacher)
    sequence = SemanticKittiSequence(kitti_sequence, "3-3")
    _, expected = predict_scan(sequence, 0, parse_setting("su_sk_knni"), Pipeline(engine.pipeline_config), engine.run)
    written = np.fromfile(out / "labels" / "000003.label", dtype="<u4")
    assert written.size == len(sequence[0].points)
    np.testing.assert_array_equal(written, dataset_config("semantickitti").classes.to_raw(expected))
    # It reads back as a labelled sequence, the teacher's labels for scan 3.
    np.testing.assert_array_equal(SemanticKittiSequence(out, "3-3")[0].labels, written)


def test_ground_truth_is_never_overwritten_and_an_existing_folder_is_kept(teacher, kitti_sequence, tmp_path, capsys):
    out = tmp_path / "00"
    assert fmvnet(["pseudolabel", str(teacher), str(kitti_sequence), str(out), "--scans", "2-3"]) == 1
    assert "scans 000002 have ground-truth labels; pseudo-label only scans without" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "00.partial").exists()
    out.mkdir()
    assert fmvnet(["pseudolabel", str(teacher), str(kitti_sequence), str(out), "--scans", "4-4"]) == 1
    assert f"{out} exists; choose a new folder" in capsys.readouterr().err
    assert list(out.iterdir()) == []
