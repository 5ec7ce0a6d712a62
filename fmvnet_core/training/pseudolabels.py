"""Teacher labels for scans that have none: distillation by pseudo-labels (numpy and ONNX Runtime).

A trained model (the teacher) labels the unlabelled scans of a SemanticKITTI sequence folder
through the run-time pipeline (projection, KNNI, network, NLA), and the result is a new sequence
folder that a training config reads like any other: its point clouds, calibration, poses and
times are symbolic links to the original (the recordings are never copied), its ``labels/``
links the original ground truth and holds the teacher's labels for the scans asked for. A
smaller model trained on it learns the teacher's labels where there is no ground truth.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from ..config import dataset_config
from ..datasets.registry import open_folder
from ..datasets.semantickitti import SemanticKittiSequence
from ..errors import DataError, OutputError
from ..projection.pipeline import Pipeline
from ..support.interrupts import uninterrupted
from .evaluate import default_setting, load_model, predict_scan
from .setting import parse_setting

#: What a sequence folder holds beside ``labels/``, linked as it is.
LINKED = ("velodyne", "calib.txt", "poses.txt", "times.txt")


def write_pseudo_labels(model: Path, sequence_dir: Path, out: Path, scans: str) -> list[str]:
    """Write ``out``, a sequence folder like ``sequence_dir`` whose scans ``scans`` (A-B) carry
    ``model``'s labels; returns their ids. Scans with ground truth are refused: their labels
    are the truth, not the teacher's. ``out`` appears whole or not at all."""
    predict, config, dataset, _ = load_model(model)
    if dataset != "semantickitti":
        raise DataError(f"{model}: a {dataset} model; pseudo-labels are written for SemanticKITTI folders only")
    sequence = open_folder(dataset, sequence_dir, scans)
    assert isinstance(sequence, SemanticKittiSequence)
    labelled = [sequence.scan_path(i).stem for i in range(len(sequence)) if sequence.label_path(i).is_file()]
    if labelled:
        raise DataError(f"{sequence_dir}: scans {', '.join(labelled)} have ground-truth labels; pseudo-label "
                        "only scans without (--scans)")
    if out.exists():
        raise OutputError(f"{out} exists; choose a new folder for the pseudo-labelled sequence")
    staged = out.with_name(out.name + ".partial")
    shutil.rmtree(staged, ignore_errors=True)
    try:
        _link_sequence(sequence_dir.resolve(), staged)
        setting = parse_setting(default_setting(config, sequence))
        pipeline = Pipeline(config)
        classes = dataset_config(dataset).classes
        written = []
        for index in range(len(sequence)):
            _, labels = predict_scan(sequence, index, setting, pipeline, predict)
            name = sequence.label_path(index).name
            classes.to_raw(labels).astype("<u4").tofile(staged / "labels" / name)
            written.append(sequence.scan_path(index).stem)
        with uninterrupted():
            staged.rename(out)
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise
    return written


def _link_sequence(source: Path, staged: Path) -> None:
    try:
        (staged / "labels").mkdir(parents=True)
    except OSError as err:
        raise OutputError(f"cannot write the pseudo-labelled sequence {staged.with_suffix('')}: {err.strerror}; "
                          "choose a path in a folder you can write") from err
    for name in LINKED:
        if (source / name).exists():
            os.symlink(source / name, staged / name)
    truth = source / "labels"
    for label in sorted(truth.glob("*.label")) if truth.is_dir() else ():
        os.symlink(label, staged / "labels" / label.name)
