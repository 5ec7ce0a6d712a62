"""The simulated streets as training data: every street class over a range of seeds, remission
drawn from the distributions measured on real scans (config/simulator.yaml), statistics near
the real scans'."""

import json

import numpy as np
import pytest

from fmvnet_core.config import dataset_config
from fmvnet_core.evaluation.class_stats import DECILES, PointFeatures, class_statistics, scan_features
from fmvnet_core.simulation.materials import MATERIALS, draw_remission, remission_deciles, simulator_facts
from fmvnet_core.simulation.simulator import simulate_sequence
from fmvnet_core.simulation.street import BLOCK_M, Trajectory, lay_out_street

CLASSES = dataset_config("semantickitti").classes
SEEDS = range(1000, 1012)


@pytest.fixture(scope="module")
def streets():
    """One sweep of each seed's street, as the statistics see it."""
    scans = [simulate_sequence(1, seed=seed)[0] for seed in SEEDS]
    features = PointFeatures.concatenate(scan_features(s.deskewed_points, s.labels_train, CLASSES.names)
                                         for s in scans)
    return scans, class_statistics(features, CLASSES.names)


def test_the_streets_hold_every_street_class(streets):
    scans, stats = streets
    assert set(MATERIALS) == set(CLASSES.names) - {"unlabeled"}
    assert [name for name in MATERIALS if not stats[name]["points"]] == []
    # most streets have their own vehicles, people and vegetation, not one street all of them
    for name in ("car", "person", "vegetation", "building", "sidewalk"):
        holding = sum(CLASSES.names.index(name) in np.unique(s.labels_train) for s in scans)
        assert holding >= len(scans) // 2, (name, holding)


def test_streets_vary_with_the_seed(streets):
    scans, _ = streets
    shares = np.array([np.bincount(s.labels_train, minlength=CLASSES.num_classes) / len(s.labels_train)
                       for s in scans])
    road = shares[:, CLASSES.names.index("road")]
    assert road.max() - road.min() > 0.1  # narrow and wide streets
    again = simulate_sequence(1, seed=SEEDS[0])[0]
    np.testing.assert_array_equal(again.deskewed_points, scans[0].deskewed_points)
    np.testing.assert_array_equal(again.labels_raw, scans[0].labels_raw)


def test_remission_follows_the_measured_deciles(streets):
    """Each class with enough points has the deciles config/simulator.yaml gives it (its own or
    those of the class it is like), within 0.03."""
    _, stats = streets
    facts = simulator_facts()
    for name in MATERIALS:
        if stats[name]["points"] < 2000:
            continue
        measured = facts.remission_deciles[facts.remission_like.get(name, name)]
        np.testing.assert_allclose(stats[name]["remission_deciles"][1:-1], measured[1:-1], atol=0.03, err_msg=name)


def test_draw_remission_inverts_the_deciles():
    deciles = remission_deciles()
    material = np.full(200_000, MATERIALS.index("building"))
    drawn = draw_remission(np.random.default_rng(0), deciles, material)
    np.testing.assert_allclose(np.quantile(drawn, DECILES), deciles[MATERIALS.index("building")], atol=0.01)


def test_the_streets_are_near_the_real_scans(kitti_sequence, capsys):
    """``fmvnet simstats`` on 00/0-1 (the training ground truth): the simulated streets hold the
    classes those scans hold, with shares and remission histograms near theirs (docs/simulator.md
    has the tables: share TV 8.1 %, remission histogram TV 7.1 % over seeds 1000-1019; 10.4 and
    7.1 % before the residential layout, 21.6 and 49.9 % before the measured remission). Streets
    vary by seed, so the sample is 20 of them."""
    from fmvnet_ros.cli import main as fmvnet

    assert fmvnet(["simstats", str(kitti_sequence), "--scans", "0-1", "--seeds", "1000-1019", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    real, simulated = result["real"], result["simulated"]
    assert result["gap"]["classes_missing"] == 0
    assert result["gap"]["share_tv_pct"] < 14
    assert result["gap"]["remission_histogram_tv_pct"] < 12
    for name in ("road", "sidewalk", "building", "vegetation"):
        assert real[name]["share"] / 2 < simulated[name]["share"] < 2 * real[name]["share"], name


def test_shares_of_buildings_and_vehicles_are_those_of_a_residential_street(streets):
    """00/000000-000001: buildings 15.6 % of the points, cars 3.6 %, no trucks nor buses. The
    streets' facades hold their share, cars come near theirs and trucks and buses are rare (they
    were 2 % before, walls on wheels a model took buildings for)."""
    _, stats = streets
    assert 10 < stats["building"]["share"] < 22
    assert 2 < stats["car"]["share"] < 6
    assert stats["truck"]["share"] + stats["other-vehicle"]["share"] < 1


def test_facades_are_rows_of_segments_with_their_own_setbacks():
    """A house is not one flat box: along each block of a side, the facade segments stand at
    several setbacks (recessed entrances, bays, a little in and out), within a few metres."""
    scene = lay_out_street(np.random.default_rng(3), Trajectory(8.0, 0.0), -100.0, 100.0, -1.73)
    building = np.array(scene.solids.material) == "building"
    x, y = scene.centers[building, 0], scene.centers[building, 1]  # straight street: y is lateral
    front = np.abs(y) - scene.sizes[building, 1]
    per_block = []
    for side in (y > 0, y < 0):
        for block in np.unique(x[side] // BLOCK_M):
            fronts = front[side & (x // BLOCK_M == block)]
            per_block.append(len(np.unique(np.round(fronts, 1))))
            assert np.ptp(fronts) < 6, fronts
    assert np.median(per_block) >= 3, per_block
