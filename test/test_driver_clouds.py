"""Simulated scans laid out as each ROS 2 driver publishes them (fmvnet_core.simulation.driver_clouds)."""

from functools import cache

import numpy as np
import pytest

from fmvnet_core.config import driver, sensor_profile, sensor_profiles
from fmvnet_core.scan import pointcloud as pc
from fmvnet_core.simulation.driver_clouds import LAYOUTS, SEQUENCE_START_S, driver_cloud, ring_order, ring_values
from fmvnet_core.simulation.simulator import SensorModel, SimulatedScan, simulate_sequence

F32, U8, U16, U32, F64 = pc.FLOAT32, pc.UINT8, pc.UINT16, pc.UINT32, pc.FLOAT64
#: (name, offset, PointField datatype) and point_step of each driver, from its source (see the
#: module docstring and config/drivers.yaml for the files).
DRIVER_FIELDS = {
    "ouster_ros": ([("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 16, F32), ("t", 20, U32),
                    ("reflectivity", 24, U16), ("ring", 26, U16), ("ambient", 28, U16), ("range", 32, U32)], 48),
    "velodyne_pointcloud": ([("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 12, F32),
                             ("ring", 16, U16), ("time", 18, F32)], 22),
    "nebula_velodyne": ([("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 12, U8),
                         ("return_type", 13, U8), ("channel", 14, U16), ("azimuth", 16, F32),
                         ("elevation", 20, F32), ("distance", 24, F32), ("time_stamp", 28, U32)], 32),
    "hesai_ros_driver": ([("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 12, F32), ("ring", 16, U16),
                          ("timestamp", 18, F64)], 26),
}
DRIVER_FIELDS["nebula_hesai"] = DRIVER_FIELDS["nebula_velodyne"]


@cache
def simulated(name: str) -> SimulatedScan:
    return simulate_sequence(1, seed=5, sensor=SensorModel.from_profile(sensor_profile(name)))[0]


def elevation_deg(points: np.ndarray) -> np.ndarray:
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
    return np.degrees(np.arcsin(xyz[:, 2] / np.linalg.norm(xyz, axis=1)))


def hits(points: np.ndarray) -> np.ndarray:
    """Points that are returns: finite and not at the origin."""
    return np.isfinite(points["x"]) & ((points["x"] != 0) | (points["y"] != 0) | (points["z"] != 0))


@pytest.mark.parametrize("driver_name", sorted(DRIVER_FIELDS))
def test_byte_layout_is_the_drivers(driver_name):
    fields, point_step = DRIVER_FIELDS[driver_name]
    profile = sensor_profile("vlp16")
    buffer = driver_cloud(simulated("vlp16"), profile, driver_name).buffer()
    assert buffer.point_step == point_step
    assert [(f.name, f.offset, f.datatype, f.count) for f in buffer.fields] == [(*f, 1) for f in fields]
    assert buffer.row_step == buffer.width * point_step
    assert len(np.frombuffer(buffer.data, np.uint8)) == buffer.height * buffer.row_step


def assert_nebula_velodyne_conventions(points: np.ndarray) -> None:
    """distance = |xyz|, elevation = sin(elevation), azimuth clockwise from +x in radians,
    channels bottom-first."""
    distance = np.linalg.norm(np.stack([points[k] for k in "xyz"], axis=1).astype(np.float64), axis=1)
    np.testing.assert_allclose(points["distance"], distance, atol=1e-3)
    np.testing.assert_allclose(points["elevation"], points["z"] / distance, atol=1e-4)
    azimuth_gap = np.angle(np.exp(1j * (points["azimuth"] - np.arctan2(-points["y"], points["x"]))))
    assert np.abs(azimuth_gap).max() < 0.01
    channels = np.unique(points["channel"])
    medians = [np.median(points["z"][points["channel"] == c] / distance[points["channel"] == c]) for c in channels]
    assert (np.diff(medians) > 0).all()
    # ns from the cloud's stamp; the reference's packets share one stamp (it spans one packet)
    assert points["time_stamp"].max() < 0.11e9


def test_nebula_layout_and_conventions_match_its_real_reference_cloud(shared_data):
    """nebula's decoded VLP-16 cloud has our layout's field sizes and types, and our simulated
    nebula cloud follows its conventions."""
    pcd = shared_data / "velodyne_nebula" / "vlp16" / "1673400472138016708.pcd"
    header, _, body = pcd.read_bytes().partition(b"DATA binary\n")
    lines = dict(line.split(" ", 1) for line in header.decode().splitlines() if not line.startswith("#"))
    dtype = LAYOUTS["nebula_velodyne_xyzircaedt"].dtype
    assert lines["FIELDS"].split() == list(dtype.names)
    assert [int(s) for s in lines["SIZE"].split()] == [dtype.fields[n][0].itemsize for n in dtype.names]
    assert lines["TYPE"].split() == [{"f": "F", "u": "U"}[dtype.fields[n][0].kind] for n in dtype.names]
    reference = np.frombuffer(body, dtype=dtype)
    assert len(reference) == int(lines["POINTS"])
    assert_nebula_velodyne_conventions(reference)
    simulated_cloud = pc.cloud_to_array(
        driver_cloud(simulated("vlp16"), sensor_profile("vlp16"), "nebula_velodyne").buffer())
    assert_nebula_velodyne_conventions(simulated_cloud)
    assert simulated_cloud["time_stamp"].max() > 0.09e9  # a whole 0.1 s sweep


def test_organised_clouds_have_nan_where_rays_missed():
    profile, scan = sensor_profile("os1-32"), simulated("os1-32")
    cloud = driver_cloud(scan, profile, "ouster_ros")
    points = pc.cloud_to_array(cloud.buffer())
    assert (cloud.height, cloud.width) == (32, 1024) and not cloud.is_dense
    missed = np.isnan(points["x"])
    assert missed.sum() == 32 * 1024 - len(scan.raw_points)
    assert np.isnan(points["y"][missed]).all() and np.isnan(points["z"][missed]).all()
    assert (points["range"][missed] == 0).all() and (points["range"][~missed] > 0).all()
    rows = points["ring"].reshape(32, 1024)
    np.testing.assert_array_equal(rows, np.broadcast_to(np.arange(32)[:, None], (32, 1024)))  # ring = row, top
    # Each pixel holds the return of its beam and firing.
    grid = np.full((32, 1024, 3), np.nan, dtype=np.float32)
    grid[scan.ring_index, scan.firing_index] = scan.raw_points[:, :3]
    np.testing.assert_array_equal(np.stack([points[k] for k in "xyz"], axis=1), grid.reshape(-1, 3))
    t = points["t"].reshape(32, 1024)
    assert (t == t[0]).all() and t[0, 0] == 0 and (np.diff(t[0].astype(np.int64)) > 0).all()

    velodyne = driver_cloud(simulated("vlp32c"), sensor_profile("vlp32c"), "velodyne_pointcloud", organized=True)
    vpoints = pc.cloud_to_array(velodyne.buffer())
    assert (velodyne.height, velodyne.width) == (1024, 32)  # one row per firing, the ring as column
    np.testing.assert_array_equal(vpoints["ring"].reshape(1024, 32), np.broadcast_to(np.arange(32), (1024, 32)))
    vmissed = np.isnan(vpoints["x"])
    assert vmissed.sum() == 1024 * 32 - len(simulated("vlp32c").raw_points)
    assert np.isnan(vpoints["intensity"][vmissed]).all() and np.isfinite(vpoints["time"]).all()


def test_unorganised_clouds_drop_or_zero_the_missing_returns():
    profile, scan = sensor_profile("pandar-xt32"), simulated("pandar-xt32")
    nebula = pc.cloud_to_array(driver_cloud(scan, profile, "nebula_hesai").buffer())
    assert len(nebula) == len(scan.raw_points) and hits(nebula).all()
    hesai = driver_cloud(scan, profile, "hesai_ros_driver")
    points = pc.cloud_to_array(hesai.buffer())
    assert (hesai.height, hesai.width) == (1, 32 * 2000) and not hesai.is_dense
    assert hits(points).sum() == len(scan.raw_points)
    assert (points["intensity"][~hits(points)] == 0).all()
    # Firing by firing, each firing's 32 channels in order; timestamps absolute, per firing.
    np.testing.assert_array_equal(points["ring"], np.tile(np.arange(32), 2000))
    stamps = points["timestamp"].reshape(2000, 32)
    assert (stamps == stamps[:, :1]).all() and (np.diff(stamps[:, 0]) > 0).all()
    assert stamps[0, 0] == pytest.approx(SEQUENCE_START_S + scan.stamp + scan.firing_time[0])
    assert hesai.stamp_ns == round(stamps[0, 0] * 1e9)


@pytest.mark.parametrize("numbering", ["top_first", "bottom_first", "laser_id"])
def test_ring_numbering(numbering):
    profile = sensor_profile("vlp32c")
    points = pc.cloud_to_array(driver_cloud(simulated("vlp32c"), profile, "velodyne_pointcloud",
                                            ring_numbering=numbering).buffer())
    elevation = elevation_deg(points)
    medians = np.array([np.median(elevation[points["ring"] == r]) for r in range(32)])
    expected = {"top_first": profile.beam_elevations_deg(),
                "bottom_first": profile.beam_elevations_deg()[::-1],
                "laser_id": np.asarray(profile.laser_elevations_deg)}[numbering]
    np.testing.assert_allclose(medians, expected, atol=1e-3)
    assert sorted(ring_values(profile, numbering)) == list(range(32))
    assert ring_order(profile, numbering) == {"laser_id": "interleaved"}.get(numbering, numbering)


def test_drivers_number_rings_as_their_sources_say():
    """Median elevation by published ring: Ouster top-first, Velodyne drivers bottom-first,
    Hesai's laser ids top-first on the XT32 and bottom-first on the QT64."""
    for name, driver_name, top_first in [("os0-64", "ouster_ros", True), ("vlp16", "velodyne_pointcloud", False),
                                         ("vlp16", "nebula_velodyne", False), ("pandar-xt32", "hesai_ros_driver", True),
                                         ("pandar-qt64", "nebula_hesai", False)]:
        cloud = driver_cloud(simulated(name), sensor_profile(name), driver_name)
        points = pc.cloud_to_array(cloud.buffer())
        points = points[hits(points)]
        elevation, ring = elevation_deg(points), points[cloud.ring_field]
        medians = np.array([np.median(elevation[ring == r]) for r in np.unique(ring)])
        assert ((np.diff(medians) < 0) if top_first else (np.diff(medians) > 0)).all(), (name, driver_name)
        numbering = driver(driver_name).ring_numbering
        assert ring_order(sensor_profile(name), numbering) == ("top_first" if top_first else "bottom_first")


@pytest.mark.parametrize("dtype, scale", [("uint8", 255.0), ("uint16", 65535.0), ("float32", 1.0)])
def test_intensity_type_and_scale(dtype, scale):
    scan = simulated("os1-32")
    cloud = driver_cloud(scan, sensor_profile("os1-32"), "ouster_ros", intensity_dtype=dtype, intensity_scale=scale,
                         organized=False)
    points = pc.cloud_to_array(cloud.buffer())
    assert points.dtype["intensity"] == np.dtype(dtype) and cloud.buffer().point_step == 48
    remission = np.sort(scan.raw_points[:, 3].astype(np.float64))
    got = np.sort(points["intensity"].astype(np.float64))
    if dtype == "float32":
        np.testing.assert_allclose(got, remission, rtol=1e-6)
    else:
        np.testing.assert_array_equal(got, np.round(remission * scale))


def test_intensity_that_does_not_fit_the_layout_is_refused():
    with pytest.raises(ValueError, match="layout nebula_velodyne_xyzircaedt has 1 byte\\(s\\) for intensity; use uint8"):
        driver_cloud(simulated("vlp16"), sensor_profile("vlp16"), "nebula_velodyne", intensity_dtype="float32")
    with pytest.raises(ValueError, match="simulate it with SensorModel.from_profile\\('vlp16'\\)"):
        driver_cloud(simulated("vlp32c"), sensor_profile("vlp16"), "velodyne_pointcloud")


def test_every_profile_produces_a_cloud_from_each_of_its_drivers():
    for name, profile in sensor_profiles().items():
        scan = simulated(name)
        expected = np.sort(np.ascontiguousarray(scan.raw_points[:, :3]).view("V12").ravel())  # the points as a set
        for driver_name in profile.drivers:
            for organised in (False, True):
                cloud = driver_cloud(scan, profile, driver_name, organized=organised)
                points = pc.cloud_to_array(cloud.buffer())
                assert len(points) == cloud.height * cloud.width > 0, (name, driver_name)
                returned = hits(points)
                assert returned.sum() == len(scan.raw_points), (name, driver_name)
                rings = points[driver(driver_name).ring_field]
                assert rings.max() < profile.num_rings
                xyz = np.ascontiguousarray(np.stack([points[k][returned] for k in "xyz"], axis=1))
                np.testing.assert_array_equal(np.sort(xyz.view("V12").ravel()), expected)
