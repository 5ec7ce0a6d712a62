"""fmvnet replay on the six real scans: offline, and live through the node process over DDS."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmvnet_core.config import dataset_config
from fmvnet_core.data.bags import read_clouds
from fmvnet_core.datasets.semantickitti import SemanticKittiSequence
from fmvnet_core.datasets.simulated import SimulatedSequence
from fmvnet_core.evaluation.metrics import ConfusionMatrix
from fmvnet_core.inference.engine import InferenceEngine
from fmvnet_core.projection.pipeline import Pipeline
from fmvnet_core.runtime import health
from fmvnet_core.runtime.topics import OUTPUT_TOPIC
from fmvnet_core.scan.pointcloud import pack_rgb
from fmvnet_core.scan.rings import ring_indices
from fmvnet_core.training.evaluate import evaluate_sequences
from fmvnet_ros.cli import main as fmvnet

from bag_helpers import random_model
from ros_helpers import domain_id, wait_until

INPUT_FIELDS = ("x", "y", "z", "intensity", "time", "ring")
# 64 x 256 test models see all ~124k points of a scan; the node's default cap (2 x rings x width)
# is meant for full-width models. One runtime for the offline replay and the node (ros_helpers.RUNTIME:
# auto may choose apart in two processes where several runtimes run the model).
NODE_PARAMETERS = ["-p", "max_points:=200000", "-p", "providers:=[cpu]"]


@pytest.fixture(scope="module")
def model(tmp_path_factory, kitti_sequence):
    return random_model(tmp_path_factory, kitti_sequence)


@pytest.fixture(scope="module")
def scan_bag(tmp_path_factory, kitti_sequence):
    out = tmp_path_factory.mktemp("replay") / "seq00"
    assert fmvnet(["kitti2bag", str(kitti_sequence), str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def offline(scan_bag, model, tmp_path_factory):
    out = tmp_path_factory.mktemp("offline") / "labelled"
    assert fmvnet(["replay", str(scan_bag), "--model", str(model), "--out", str(out), *NODE_PARAMETERS]) == 0
    return out


def _summary(capsys) -> dict:
    text = capsys.readouterr().out
    return json.loads(text[text.index("{"):])


def test_offline_replay_labels_every_scan_like_the_pipeline(offline, scan_bag, model, kitti_sequence):
    inputs = list(read_clouds(scan_bag))
    outputs = list(read_clouds(offline, OUTPUT_TOPIC))
    assert len(outputs) == len(inputs) == 6
    # the labelled bag also holds everything the input bag held
    assert [c.cloud.tobytes() for c in read_clouds(offline, "/velodyne_points")] == [c.cloud.tobytes() for c in inputs]

    engine = InferenceEngine(model)
    pipeline = Pipeline(engine.pipeline_config)
    palette = pack_rgb(engine.metadata.colors_array)
    sequence = SemanticKittiSequence(kitti_sequence)
    for index, (source, labelled) in enumerate(zip(inputs, outputs)):
        assert (labelled.stamp_ns, labelled.frame_id) == (source.stamp_ns, source.frame_id)
        for name in INPUT_FIELDS:
            assert np.array_equal(labelled.cloud[name], source.cloud[name]), name
        # Independent path: the scan file -> RIG -> pipeline -> model -> NLA.
        scan = sequence[index]
        prepared = pipeline.preprocess(scan.points, ring_indices(scan.points).ring_index)
        label_image, confidence_image = engine.run(prepared.tensor)
        labels, confidence = pipeline.postprocess(prepared, label_image, confidence_image)
        assert np.array_equal(labelled.cloud["label"], labels)
        assert np.array_equal(labelled.cloud["confidence"], confidence)
        assert np.array_equal(labelled.cloud["rgb"].view(np.uint32), palette[labels])
        assert len(np.unique(labels)) > 1  # a random model still predicts several classes


@pytest.mark.ros
@pytest.mark.slow
def test_live_replay_through_the_node_matches_offline(offline, scan_bag, model, tmp_path, capsys):
    out = tmp_path / "live"
    code = fmvnet([
        "replay", str(scan_bag), "--model", str(model), "--out", str(out), "--live", "--lockstep",
        "--domain-id", str(domain_id()), "--timeout", "60", "--json", *NODE_PARAMETERS,
    ])
    summary = _summary(capsys)
    assert code == 0, summary
    assert (summary["published"], summary["received"], summary["dropped"]) == (6, 6, 0)
    latency = summary["latency_ms"]
    assert latency["n"] == 6 and 0 < latency["min"] <= latency["median"] <= latency["p90"] <= latency["max"]
    # the node's own per-stage timings came back over its debug topics
    assert summary["stage_ms"]["inference"]["n"] == 6
    assert summary["stage_ms"]["total"]["median"] < latency["median"]
    live = sorted(read_clouds(out, OUTPUT_TOPIC), key=lambda c: c.stamp_ns)
    recorded = list(read_clouds(offline, OUTPUT_TOPIC))
    assert [c.stamp_ns for c in live] == [c.stamp_ns for c in recorded]
    for got, expected in zip(live, recorded):
        assert got.cloud.dtype == expected.cloud.dtype
        assert got.cloud.tobytes() == expected.cloud.tobytes()  # the node's output, byte for byte


@pytest.mark.ros
@pytest.mark.slow
def test_a_looped_bag_replayed_live_counts_a_stamp_jump_per_restart_and_no_losses_beyond_dds(scan_bag, model, tmp_path):
    """The bag played three times over at its recorded rate, as ``ros2 bag play --loop`` does
    (stamps start over each time), then scans with stray stamps (0, negative, 2033) among ones
    that go on: every scan received, none lost by stamp gaps, one jump per restart and two per
    stray stamp (away and back)."""
    from fmvnet_core.data import bags
    from fmvnet_core.runtime.pacing import PacedSender
    from fmvnet_core.scan.cdr import header_stamp_ns
    from fmvnet_ros.live import live_node, record_diagnostics, wait_for_totals
    from fmvnet_ros.messages import array_message

    clouds = list(read_clouds(scan_bag))
    raw = [m for m in bags.read_raw_messages(scan_bag) if m.msgtype == bags.CLOUD_TYPE]
    period_ns = int(round(dataset_config("semantickitti").sensor.scan_period_s * 1e9))
    loops = 3
    # Reliable with room for a backlog: DDS loses nothing, so any loss counted would be the node's error.
    overrides = {"max_points": 200000, "qos.input.depth": 10, "diagnostics.period_s": 0.5}
    diagnostics: dict[str, str] = {}
    with live_node(model, None, overrides, domain_id(), tmp_path / "node.log") as (recorder, process):
        record_diagnostics(recorder, diagnostics)
        first = raw[0].log_time_ns
        span = raw[-1].log_time_ns - first + period_ns
        looped = PacedSender(recorder.publisher.publish,
                             lambda i: ((i // len(raw)) * span + raw[i % len(raw)].log_time_ns - first) * 1e-9)
        looped.send_all(loops * len(raw), lambda i: (header_stamp_ns(raw[i % len(raw)].data), raw[i % len(raw)].data))
        last = clouds[-1].stamp_ns
        strays = (0, -3_000_000_000, 2_000_000_000_000_000_000)
        stamps = [last + period_ns]
        for index, stray in enumerate(strays):
            stamps += [stray, last + (index + 2) * period_ns]
        stray_sender = PacedSender(recorder.publisher.publish, lambda i: (i + 1) * period_ns * 1e-9)
        stray_sender.send_all(len(stamps), lambda i: (stamps[i], array_message(clouds[0].cloud, stamps[i], clouds[0].frame_id)))
        sent = looped.sent + stray_sender.sent
        wait_for_totals(recorder, diagnostics, sent, timeout=30)

        def total(counter: str) -> int:
            return int(diagnostics.get(health.total_key(counter), 0))

        def settled() -> bool:
            with recorder.lock:
                return sum(total(c) for c in health.HANDLED) == sent
        assert wait_until(settled, 60), diagnostics
        assert process.poll() is None
    assert (total(health.RECEIVED), total(health.LOST), total(health.LOST_FROM_STAMPS)) == (sent, 0, 0), diagnostics
    assert total(health.LOST) == total(health.LOST_REPORTED)  # no loss beyond what DDS reported (none)
    assert total(health.STAMP_JUMP) == (loops - 1) + 2 * len(strays), diagnostics
    assert total(health.REJECTED) == total(health.IDLE) == 0 and total(health.PROCESSED) >= 1  # the rest dropped: a slow CPU
    text = (tmp_path / "node.log").read_text()
    back = (clouds[-1].stamp_ns - clouds[0].stamp_ns) * 1e-9
    assert f"header stamp jumped back by {back:.9g} s" in text and "counted as a stamp jump, not as lost scans" in text
    assert text.count("counted as a stamp jump") == 1, text  # the others within 10 s are only counted
    assert "Traceback" not in text


def test_replay_without_a_model_says_what_to_do(scan_bag, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    missing = tmp_path / "nope.onnx"
    assert fmvnet(["replay", str(scan_bag), "--model", str(missing), "--out", str(tmp_path / "x")]) == 1
    assert f"model file {str(missing)!r} not found" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def _expected_matrix(kitti_sequence, labelled_bag) -> ConfusionMatrix:
    """Ground truth straight from the .label files against the labelled bag's predictions."""
    classes = dataset_config("semantickitti").classes
    sequence = SemanticKittiSequence(kitti_sequence)
    matrix = ConfusionMatrix(classes.num_classes)
    outputs = list(read_clouds(labelled_bag, OUTPUT_TOPIC))
    for index in range(len(sequence)):
        scan = sequence[index]
        if scan.labels is not None:
            matrix.update(classes.to_train(scan.labels), outputs[index].cloud["label"])
    return matrix


@pytest.mark.parametrize("two_bags", [False, True])
def test_eval_of_a_labelled_bag(offline, scan_bag, kitti_sequence, capsys, two_bags):
    bags_args = [str(scan_bag), str(offline)] if two_bags else [str(offline)]
    assert fmvnet(["eval", *bags_args, "--json"]) == 0
    scores = _summary(capsys)
    expected = _expected_matrix(kitti_sequence, offline)
    assert scores["scans"] == 3  # scans 000000-000002 have ground truth
    assert scores["points"] == int(expected.counts.sum()) > 300_000
    names = dataset_config("semantickitti").classes.names
    iou = expected.iou()
    assert scores["iou"] == {names[c]: pytest.approx(iou[c]) for c in expected.scored_classes}
    assert scores["miou"] == pytest.approx(expected.miou())
    assert fmvnet(["eval", *bags_args]) == 0
    table = capsys.readouterr().out
    assert "3 scans" in table and "mIoU" in table and "car" in table


def test_eval_needs_both_kinds_of_label(scan_bag, capsys):
    assert fmvnet(["eval", str(scan_bag)]) == 1  # ground truth only, no predictions
    assert "predicted labels" in capsys.readouterr().err


def test_eval_of_a_model_on_held_out_simulated_streets(model, capsys):
    assert fmvnet(["eval", str(model), "--simulated", "2000-2001", "--json"]) == 0
    scores = _summary(capsys)
    assert scores["scans"] == ["s2000_0", "s2001_0"] and scores["setting"] == "su_sk_knni"  # the true raw sweeps
    engine = InferenceEngine(model, precision="fp32")
    sequence = SimulatedSequence([2000, 2001])
    expected = evaluate_sequences([sequence], "su_sk_knni", engine.pipeline_config, engine.run,
                                  dataset_config("semantickitti").classes.num_classes)
    assert scores["points"] == int(expected.counts.sum()) > 200_000
    assert scores["miou"] == pytest.approx(expected.miou())
    assert fmvnet(["eval", str(model), "--simulated", "0-1"]) == 1  # the demo's street: never a held-out one
    assert "seeds [0] are the demo's" in capsys.readouterr().err
    assert fmvnet(["eval", str(model), "--simulated", "2005-2002"]) == 1  # not an empty score
    assert "--simulated '2005-2002': expected 0 <= A <= B" in capsys.readouterr().err
    assert fmvnet(["eval", str(model), "../somewhere", "--simulated", "2000"]) == 2
    assert "a dataset folder or --simulated SEEDS, not both" in capsys.readouterr().err
