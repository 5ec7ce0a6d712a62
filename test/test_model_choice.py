"""``model_path: auto``: the shipped family timed through the whole per-scan path, the most
accurate model that leaves 15 % of the period free kept (fmvnet_core/runtime/model_choice.py)."""

from __future__ import annotations

import logging
import shutil
import signal

import pytest

from fmvnet_core import config
from fmvnet_core.errors import ConfigError
from fmvnet_core.runtime.model_choice import Candidate, choose, open_labeller
from fmvnet_core.runtime.parameters import AUTO_MODEL, SHIPPED_MODEL, NodeSettings

from ros_helpers import REPO, NodeProcess, Peer, kitti_cloud

#: Two shipped models, "most accurate" first as a family file would list them.
FAMILY = ("models/cpu_fmvnet_p24_semantickitti_64x512.onnx", "models/cpu_fmvnet_r16_semantickitti_64x512.onnx")


def test_choose_keeps_the_first_candidate_that_leaves_the_free_share():
    candidates = [Candidate("a.onnx", "a", 90.0), Candidate("b.onnx", "b", 80.0), Candidate("c.onnx", "c", 40.0)]
    choice = choose(candidates, period_s=0.1, free_share=0.15)
    assert choice.budget_ms == pytest.approx(85.0)
    assert (choice.chosen, choice.fits) == (1, True)  # a (90 ms) leaves less than 15 % of 100 ms free
    assert [line.startswith("* ") for line in choice.table()] == [False, True, False]
    assert "b (the most accurate that fits; budget 85.0 ms" in choice.summary()


def test_choose_takes_the_fastest_when_none_fits():
    candidates = [Candidate("a.onnx", "a", 120.0), Candidate("b.onnx", "b", 95.0), Candidate("c.onnx", "c", 101.0)]
    choice = choose(candidates, period_s=0.1, free_share=0.15)
    assert (choice.chosen, choice.fits) == (1, False)
    assert "none fits: the fastest" in choice.summary()


def test_shipped_family_lists_models_that_exist():
    family = config.model_family()
    assert family.candidates[0] == SHIPPED_MODEL
    assert all((REPO / path).is_file() for path in family.candidates)
    assert family.free_share == pytest.approx(0.15)


@pytest.fixture
def family_config(tmp_path, monkeypatch):
    """A copy of config/ whose models.yaml is written by the test (``write(text)``)."""
    folder = tmp_path / "config"
    shutil.copytree(REPO / "config", folder)
    monkeypatch.setenv(config.CONFIG_ENV, str(folder))
    monkeypatch.chdir(REPO)  # the family's paths are relative to the project
    config.model_family.cache_clear()
    yield lambda text: (folder / "models.yaml").write_text(text)
    config.model_family.cache_clear()


def _settings(rate_hz: float) -> NodeSettings:
    return NodeSettings.from_values({"model_path": AUTO_MODEL, "providers": ["cpu"], "threads": 1,
                                     "scan_rate_hz": rate_hz}, warn=print)


def _family(free_share: float = 0.15) -> str:
    listed = "".join(f"\n    - {path}" for path in FAMILY)
    return f"family:\n  candidates:{listed}\n  free_share: {free_share}\n  rounds: 2\n"


def test_auto_keeps_the_most_accurate_when_the_rate_allows_it(family_config, caplog):
    family_config(_family())
    with caplog.at_level(logging.INFO):
        labeller, choice = open_labeller(_settings(rate_hz=0.01), logging.getLogger("test"))  # 100 s a scan
    assert choice is not None and choice.chosen == 0 and choice.fits
    assert labeller.model_path == REPO / FAMILY[0]
    assert [c.architecture for c in choice.candidates] == ["cpu_fmvnet_p24", "cpu_fmvnet_r16"]
    assert all(c.scan_ms > 0 for c in choice.candidates)
    assert "model_path auto: cpu_fmvnet_p24 (the most accurate that fits; budget 85000.0 ms" in caplog.text


def test_auto_falls_back_to_the_fastest_and_warns_when_none_keeps_the_rate(family_config, caplog):
    family_config(_family())
    with caplog.at_level(logging.INFO):
        labeller, choice = open_labeller(_settings(rate_hz=1000.0), logging.getLogger("test"))  # 1 ms a scan
    assert choice is not None and not choice.fits
    fastest = min(range(len(FAMILY)), key=lambda i: choice.candidates[i].scan_ms)
    assert choice.chosen == fastest and labeller.model_path == REPO / FAMILY[fastest]
    assert "no model of the family keeps 1000 Hz with 15% of the period free here" in caplog.text


def test_a_named_model_is_kept_untimed():
    settings = NodeSettings.from_values({"model_path": FAMILY[1], "providers": ["cpu"], "threads": 1}, warn=print)
    labeller, choice = open_labeller(settings, logging.getLogger("test"))
    assert choice is None and labeller.model_path.name == FAMILY[1].rsplit("/", 1)[1]


def test_a_bad_family_file_names_the_file_and_the_key(family_config):
    family_config(_family(free_share=1.5))
    with pytest.raises(ConfigError, match=r"models\.yaml: family\.free_share must be a number in \[0, 1\), got 1\.5"):
        config.model_family()


@pytest.mark.ros
def test_the_node_by_default_chooses_from_the_family_and_reports_it(tmp_path, kitti_sequence):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import PointCloud2

    from fmvnet_core.runtime import topics
    from fmvnet_core.scan.readers import read_kitti_scan
    from fmvnet_core.scan.rings import ring_indices
    from fmvnet_ros.messages import array_message

    labels_topic = topics.qualified(topics.LABELS)
    node = NodeProcess(tmp_path / "node.log", {"qos.input.reliability": "reliable", "diagnostics.period_s": 0.5})
    peer = Peer({labels_topic: PointCloud2, topics.DIAGNOSTICS: DiagnosticArray})
    try:
        assert peer.wait_connected(labels_topic, timeout=120), node.stderr_text()
        points = read_kitti_scan(kitti_sequence / "velodyne" / "000000.bin")
        peer.publisher.publish(array_message(kitti_cloud(points, ring_indices(points).ring_index), 1, "velodyne"))
        assert len(peer.wait_for(labels_topic, 1, 60)) == 1, node.stderr_text()
        peer.wait_for(topics.DIAGNOSTICS, 2, 10)
        chosen = peer.diagnostic("fmvnet_node", "model chosen at start-up (model_path auto)")
        model = peer.diagnostic("fmvnet_node", "model")
    finally:
        peer.close()
        rc = node.stop(signal.SIGTERM)
    log = node.stderr_text()
    assert rc == 0 and "Traceback" not in log, log
    family = config.model_family().candidates
    assert chosen is not None and chosen.split(" ", 1)[0].startswith("cpu_fmvnet_"), chosen
    assert model is not None and any(model.endswith(path) for path in family), model
    assert "model_path auto: " in log and f"budget {0.85 * 100:.1f} ms = 85% of 100 ms" in log
