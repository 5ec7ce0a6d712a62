"""Shared fixtures. Real recordings come from ``../shared/data`` (or ``$FMVNET_DATA``) through
the one ``shared_data`` fixture; tests that need them skip, saying why, only when absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DATA_ENV = "FMVNET_DATA"


def _data_root() -> Path:
    return Path(os.environ.get(DATA_ENV, REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    root = _data_root()
    if not (root / "SOURCES.md").is_file():
        pytest.skip(f"real LiDAR data not found at {root} (set ${DATA_ENV} to its folder)")
    return root


@pytest.fixture(scope="session")
def kitti_sequence(shared_data: Path) -> Path:
    """SemanticKITTI sequence 00: scans 000000-000005, labels for 000000-000002."""
    path = shared_data / "semantickitti" / "sequences" / "00"
    if not (path / "velodyne" / "000000.bin").is_file():
        pytest.skip(f"SemanticKITTI sequence 00 not found under {shared_data}")
    return path


@pytest.fixture(scope="session")
def nuscenes_scan(shared_data: Path) -> Path:
    scans = sorted((shared_data / "nuscenes" / "samples" / "LIDAR_TOP").glob("*.pcd.bin"))
    if not scans:
        pytest.skip(f"nuScenes sample not found under {shared_data}")
    return scans[0]


#: Tests that take more than a few seconds on the 2-core machine and carry no ``slow`` mark in
#: their own file: a file (``test/test_x.py``), a test with all its parameters
#: (``test/test_x.py::test_y``) or one case (``...::test_y[z]``). ``python -m pytest -m "not slow"``,
#: the quick tier, leaves them out; ``test/test_quick_tier.py`` checks it still imports every module.
SLOW = (
    # seconds each under a load of 8 on the 2-core AMD EPYC (pytest --durations, setup included)
    "test/test_gpu_benchmark.py::test_cpu_run_times_inference_and_a_training_step",  # 190: a training step in torch
    "test/test_sensors.py::test_a_cloud_whose_ring_field_has_another_name_is_refused_naming_it",  # 72: a dynamic export
    "test/test_bench.py::test_compare_node_times_the_node_stages_of_two_checkouts_and_checks_their_clouds",  # 58
    "test/test_bench.py::test_bench_json_with_a_model",  # 41
    "test/test_bench.py::test_compare_times_two_checkouts_interleaved_and_says_whether_their_inputs_agree",  # 16
    # the node in its own process, 3-45 s a test; test_unparsable_ros_arguments_exit_2_with_one_line stays
    "test/test_node.py::test_unknown_parameter_overrides_are_warned_at_startup",
    "test/test_node.py::test_labelled_kitti_scans_match_the_offline_pipeline",
    "test/test_node.py::test_organised_cloud_uses_rows_as_rings_and_labels_missing_returns_0",
    "test/test_node.py::test_malformed_scans_are_logged_once_skipped_and_the_next_scan_comes_out",
    "test/test_node.py::test_kitti_rings_renumbered_bottom_first_or_as_laser_ids_give_the_same_labels",
    "test/test_node.py::test_a_32_beam_cloud_into_the_64_row_model_is_refused_on_its_first_scan",
    "test/test_node.py::test_32_beam_nuscenes_scan_with_channel_field",
    "test/test_node.py::test_invalid_parameters_fail_at_startup_naming_them",  # 11 node starts, 3-17 s each
    "test/test_node.py::test_a_signal_during_a_scan_finishes_it_and_exits_0_cleanly",
    "test/test_node.py::test_idle_without_subscribers_then_odometry_twist_skews_scans_before_projection",
    "test/test_lifecycle.py::test_configure_activate_deactivate_activate_labels_only_while_active",  # 41
    "test/test_lifecycle.py::test_cleanup_frees_the_model_and_shutdown_finalizes_in_process",  # 15
    "test/test_labeller.py::test_a_model_giving_non_finite_outputs_is_never_published_as_labels",  # 30: an export
    "test/test_labeller.py::test_a_model_on_spherical_projection_ignores_rings_and_uses_the_sensor_fov",  # 14: an export
    "test/test_replay.py::test_eval_of_a_model_on_held_out_simulated_streets",  # 29
    "test/test_replay.py::test_offline_replay_labels_every_scan_like_the_pipeline",  # 18
    "test/test_models.py::test_every_variant_gives_logits_at_input_resolution",  # 15 for fast_fmvnet, its last quick case
    "test/test_pseudolabels.py::test_unlabelled_scans_get_the_teachers_labels_and_the_rest_is_linked",  # 15
    "test/test_input_limits.py::test_an_intensity_of_flt_max_is_seen_as_the_brightest_trained_one",  # 11
    "test/test_model_choice.py::test_the_node_by_default_chooses_from_the_family_and_reports_it",  # 18: the node's process
)

#: Every test collected, before ``-m`` deselects any (for ``test/test_quick_tier.py``).
COLLECTED = pytest.StashKey[list[pytest.Item]]()


def is_listed(nodeid: str, entries: tuple[str, ...]) -> bool:
    """Whether the test ``nodeid`` is, or is in, one of ``entries`` (see :data:`SLOW`)."""
    return any(nodeid == entry or nodeid.startswith((f"{entry}::", f"{entry}[")) for entry in entries)


@pytest.hookimpl(tryfirst=True)  # before the mark plugin deselects by -m, so that it sees these marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    config.stash[COLLECTED] = list(items)
    for item in items:
        if is_listed(item.nodeid, SLOW):
            item.add_marker(pytest.mark.slow)
