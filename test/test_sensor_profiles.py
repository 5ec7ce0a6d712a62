"""Sensor profiles (config/sensors.yaml, config/drivers.yaml) and the simulator of any profile."""

import shutil

import numpy as np
import pytest

from fmvnet_core import config
from fmvnet_core.config import SensorProfile, driver_facts, sensor_profile, sensor_profiles
from fmvnet_core.config.loader import load
from fmvnet_core.errors import ConfigError
from fmvnet_core.simulation.simulator import SensorModel, hdl64e_s2_elevations_deg, simulate_sequence

ISSUE_13_PROFILES = [
    "os0-32", "os0-64", "os0-128", "os1-32", "os1-64", "os1-128", "os2-32", "os2-64", "os2-128",
    "vlp16", "vlp32c", "hdl32e", "pandar-xt32", "pandar-qt64",
]
#: Names tests, datasets and parameter files already use.
EXISTING = ["hdl64e", "hdl32e", "vlp16", "vlp32c", "os128", "pandora40"]


def test_every_named_profile_is_there_with_its_beams_and_drivers():
    profiles = sensor_profiles()
    for name in ISSUE_13_PROFILES + EXISTING:
        profile = profiles[name]
        elevations = profile.beam_elevations_deg()
        assert len(elevations) == profile.num_rings and (np.diff(elevations) < 0).all(), name
        assert sorted(profile.laser_rows()) == list(range(profile.num_rings)), name
        assert profile.drivers and set(profile.drivers) <= set(driver_facts()), name
    assert profiles["os128"] is profiles["os1-128"]
    assert {p.num_rings for n, p in profiles.items() if n.startswith("os")} == {32, 64, 128}


def test_laser_tables_are_the_calibrations():
    vlp32c = sensor_profile("vlp32c")
    # VeloView-VLP-32C.yaml: laser 0 at -25 deg, laser 29 at +15 deg, laser 5 at the horizon.
    assert vlp32c.laser_elevations_deg is not None
    assert (vlp32c.laser_elevations_deg[0], vlp32c.laser_elevations_deg[29], vlp32c.laser_elevations_deg[5]) == (
        -25.0, 15.0, 0.0)
    assert vlp32c.laser_rows()[29] == 0 and vlp32c.laser_rows()[0] == 31
    spacing = -np.diff(vlp32c.beam_elevations_deg())
    assert spacing.min() == pytest.approx(1 / 3, abs=1e-3) and spacing.max() > 4  # non-uniform
    hdl32e = sensor_profile("hdl32e").beam_elevations_deg()
    np.testing.assert_allclose(-np.diff(hdl32e), 4 / 3, atol=0.011)  # uniform once sorted
    xt32, qt64 = sensor_profile("pandar-xt32"), sensor_profile("pandar-qt64")
    np.testing.assert_array_equal(xt32.laser_rows(), np.arange(32))  # channel 1 at the top
    np.testing.assert_array_equal(qt64.laser_rows(), np.arange(64)[::-1])  # laser 1 at the bottom
    os1 = sensor_profile("os1-64").beam_elevations_deg()
    assert (os1[0], os1[-1]) == (22.5, -22.5) and np.allclose(np.diff(os1), -45 / 63)


def test_the_default_sensor_is_the_hdl64e_profile():
    default, hdl64e = SensorModel(), SensorModel.from_profile(sensor_profile("hdl64e"))
    np.testing.assert_array_equal(default.elevations_deg, hdl64e_s2_elevations_deg())
    np.testing.assert_array_equal(hdl64e.elevations_deg, default.elevations_deg)
    assert hdl64e.scan_period_s == default.scan_period_s and hdl64e.firings_per_ring == 2048


@pytest.mark.parametrize("name", ["vlp32c", "os0-32", "pandar-qt64"])
def test_from_profile_fires_the_profiles_beams(name):
    profile = sensor_profile(name)
    sensor = SensorModel.from_profile(profile)
    assert sensor.firings_per_ring == profile.width and sensor.scan_period_s == profile.scan_period_s
    scan = simulate_sequence(1, seed=3, sensor=sensor)[0]
    points = scan.raw_points
    pitch = np.degrees(np.arcsin(points[:, 2] / np.linalg.norm(points[:, :3], axis=1)))
    np.testing.assert_allclose(pitch, profile.beam_elevations_deg()[scan.ring_index], atol=1e-3)
    assert scan.firing_time.shape == (profile.width,)
    assert (np.diff(scan.firing_time) > 0).all()
    np.testing.assert_array_equal(scan.rel_time, scan.firing_time[scan.firing_index])
    assert scan.firing_time[-1] - scan.firing_time[0] < profile.scan_period_s


def test_profile_fields_are_checked_naming_the_key():
    good = dict(name="x", num_rings=32, width=1024, fov_up_deg=10.0, fov_down_deg=-10.0, max_ring_points=2048,
                scan_period_s=0.1)
    for key, value, says in [("num_rings", 0, "x.num_rings must be an integer >= 1, got 0"),
                             ("width", 10.5, "x.width must be an integer, got 10.5"),
                             ("scan_period_s", 0.0, "x.scan_period_s must be positive, got 0.0"),
                             ("fov_up_deg", -20.0, "x.fov_up_deg must be above fov_down_deg -10.0, got -20.0"),
                             ("fov_down_deg", "low", "x.fov_down_deg must be a number, got 'low'")]:
        with pytest.raises(ConfigError) as err:
            load(SensorProfile, {**good, key: value}, "x")
        assert str(err.value) == says


@pytest.fixture
def config_copy(tmp_path, monkeypatch):
    """A writable copy of config/ that the loaders read instead, caches cleared around it."""
    copy = tmp_path / "config"
    shutil.copytree(config.config_dir(), copy)
    monkeypatch.setenv(config.CONFIG_ENV, str(copy))
    config.sensor_profiles.cache_clear()
    config.driver_facts.cache_clear()
    yield copy
    config.sensor_profiles.cache_clear()
    config.driver_facts.cache_clear()


@pytest.mark.parametrize("entry, says", [
    ("bad: {num_rings: 2, width: 8, fov_up_deg: 1, fov_down_deg: -1, max_ring_points: 9, scan_period_s: 0.1, "
     "laser_elevations_deg: [1.0]}", "sensors.yaml: bad.laser_elevations_deg gives 1 beams but num_rings is 2"),
    ("bad: {num_rings: 2, width: 8, fov_up_deg: 1, fov_down_deg: -1, max_ring_points: 9, scan_period_s: 0.1, "
     "drivers: [rosbag_magic]}", "sensors.yaml: bad.drivers \\['rosbag_magic'\\] are not in config/drivers.yaml"),
    ("bad: os9-32", "sensor 'bad' is an alias of 'os9-32', which is not a profile"),
    ("bad: {num_rings: 2, beams: 3}", r"sensors.yaml: unknown keys in bad: \['beams'\] \(bad.beams\); known: name, "),
    ("bad: {num_rings: 2}", "sensors.yaml: bad.width, bad.fov_up_deg, .* are required"),
])
def test_a_broken_sensors_yaml_names_the_sensor_and_key(config_copy, entry, says):
    with (config_copy / "sensors.yaml").open("a") as f:
        f.write(entry + "\n")
    with pytest.raises(ConfigError, match=says):
        sensor_profiles()


def test_a_broken_drivers_yaml_names_the_driver_and_key(config_copy):
    text = (config_copy / "drivers.yaml").read_text().replace("ring_numbering: top_first", "ring_numbering: sideways")
    (config_copy / "drivers.yaml").write_text(text)
    with pytest.raises(ConfigError, match="drivers.yaml: ouster_ros.ring_numbering must be one of top_first, "
                                          "bottom_first, laser_id, got 'sideways'"):
        driver_facts()
