# Sensor profiles: the range-image geometry of each LiDAR the package knows.
# num_rings  – number of lasers (= range-image height for SU++)
# width      – range-image columns per sweep (the sensor's columns in its common mode where
#   that is how its models are trained; the simulator fires this many times per ring)
# fov_up_deg / fov_down_deg – vertical field of view, used by spherical projection (SP)
# max_ring_points – validation rule of Alg. 1 (RIG): more points on one ring means RIG failed
# scan_period_s – time of one sweep (Δt of Eq. (3))
# Beam elevations (the simulator's beams), at most one of:
#   laser_elevations_deg – one per laser, in laser-id (firing) order, as the sensor's
#     calibration lists them; the row of a beam is its place in that list sorted highest first
#   beam_blocks_deg – blocks of evenly spaced elevations as [first, last, count], highest first
#   neither – num_rings beams evenly spread over the vertical FOV, highest first (Ouster's
#     uniform beam spacing)
#   With blocks or the uniform spread, laser id = beam row from the top (Ouster's channel).
# drivers – the ROS 2 drivers that publish it, first the vendor's (facts in config/drivers.yaml)
# A name whose value is another name is an alias of that profile; a name starting with '_'
# holds values that profiles share (a YAML anchor), not a profile.

hdl64e:
  num_rings: 64
  width: 2048
  fov_up_deg: 3.0
  fov_down_deg: -25.0
  max_ring_points: 2180
  scan_period_s: 0.1
  # HDL-64E S2 nominal layout: upper block +2.0 .. -8.33 deg in 1/3 deg steps, lower block
  # -8.83 .. -24.8 deg in ~0.515 deg steps.
  beam_blocks_deg: [[2.0, -8.333, 32], [-8.833, -24.8, 32]]
  drivers: [velodyne_pointcloud]
hdl32e:            # nuScenes LIDAR_TOP (20 Hz); its 32x1088 images
  num_rings: 32
  width: 1088
  # The projection FOV nuScenes models use; the beams reach 1 deg beyond it.
  fov_up_deg: 10.0
  fov_down_deg: -30.0
  max_ring_points: 1300
  scan_period_s: 0.05
  # ros-drivers/velodyne (ros2 branch) velodyne_pointcloud/params/32db.yaml, vert_correction
  # in degrees: interleaved, -30.67 .. +10.67 in 4/3 deg steps.
  laser_elevations_deg: [-30.67, -9.33, -29.33, -8.0, -28.0, -6.67, -26.67, -5.33,
                         -25.33, -4.0, -24.0, -2.67, -22.67, -1.33, -21.33, 0.0,
                         -20.0, 1.33, -18.67, 2.67, -17.33, 4.0, -16.0, 5.33,
                         -14.67, 6.67, -13.33, 8.0, -12.0, 9.33, -10.67, 10.67]
  drivers: [velodyne_pointcloud]
vlp16:
  num_rings: 16
  width: 1024      # range-image width; the sensor fires ~1800 times per sweep at 10 Hz
  fov_up_deg: 15.0
  fov_down_deg: -15.0
  max_ring_points: 2000
  scan_period_s: 0.1
  # ros-drivers/velodyne (ros2) velodyne_pointcloud/params/VLP16db.yaml: interleaved 2 deg steps.
  laser_elevations_deg: [-15.0, 1.0, -13.0, 3.0, -11.0, 5.0, -9.0, 7.0,
                         -7.0, 9.0, -5.0, 11.0, -3.0, 13.0, -1.0, 15.0]
  drivers: [velodyne_pointcloud, nebula_velodyne]
vlp32c:
  num_rings: 32
  width: 1024      # range-image width; the sensor fires ~1800 times per sweep at 10 Hz
  fov_up_deg: 15.0
  fov_down_deg: -25.0
  max_ring_points: 2000
  scan_period_s: 0.1
  # ros-drivers/velodyne (ros2) velodyne_pointcloud/params/VeloView-VLP-32C.yaml,
  # vert_correction in degrees: non-uniform (dense near the horizon) and not sorted.
  laser_elevations_deg: [-25.0, -1.0, -1.667, -15.639, -11.31, 0.0, -0.667, -8.843,
                         -7.254, 0.333, -0.333, -6.148, -5.333, 1.333, 0.667, -4.0,
                         -4.667, 1.667, 1.0, -3.667, -3.333, 3.333, 2.333, -2.667,
                         -3.0, 7.0, 4.667, -2.333, -2.0, 15.0, 10.333, -1.333]
  drivers: [velodyne_pointcloud, nebula_velodyne]
pandora40:         # SemanticPOSS (Hesai Pandora: a Pandar40 with cameras)
  num_rings: 40
  width: 1800
  fov_up_deg: 7.0
  fov_down_deg: -16.0
  max_ring_points: 2000
  scan_period_s: 0.1
  drivers: [hesai_ros_driver]

# Ouster OS-0/OS-1/OS-2 in their 1024x10 mode: beams evenly spread over the datasheet FOV
# (90, 45 and 22.5 deg; a unit's own beam_altitude_angles differ slightly: the OS-2-128 in
# ../shared/data spans +10.76 .. -11.09 deg).
_ouster: &ouster
  width: 1024
  scan_period_s: 0.1
  max_ring_points: 2048
  drivers: [ouster_ros]
os0-32:  {<<: *ouster, num_rings: 32, fov_up_deg: 45.0, fov_down_deg: -45.0}
os0-64:  {<<: *ouster, num_rings: 64, fov_up_deg: 45.0, fov_down_deg: -45.0}
os0-128: {<<: *ouster, num_rings: 128, fov_up_deg: 45.0, fov_down_deg: -45.0}
os1-32:  {<<: *ouster, num_rings: 32, fov_up_deg: 22.5, fov_down_deg: -22.5}
os1-64:  {<<: *ouster, num_rings: 64, fov_up_deg: 22.5, fov_down_deg: -22.5}
os1-128: {<<: *ouster, num_rings: 128, fov_up_deg: 22.5, fov_down_deg: -22.5}
os2-32:  {<<: *ouster, num_rings: 32, fov_up_deg: 11.25, fov_down_deg: -11.25}
os2-64:  {<<: *ouster, num_rings: 64, fov_up_deg: 11.25, fov_down_deg: -11.25}
os2-128: {<<: *ouster, num_rings: 128, fov_up_deg: 11.25, fov_down_deg: -11.25}
os128: os1-128

pandar-xt32:
  num_rings: 32
  width: 2000      # 0.18 deg at 10 Hz
  fov_up_deg: 15.0
  fov_down_deg: -16.0
  max_ring_points: 2100
  scan_period_s: 0.1
  # tier4/nebula src/nebula_hesai/nebula_hesai_decoders/calibration/PandarXT32.csv, Elevation
  # by channel: about 1 deg apart, channel 1 at the top.
  laser_elevations_deg: [14.972, 13.952, 12.939, 11.931, 10.926, 9.922, 8.917, 7.917,
                         6.92, 5.92, 4.922, 3.925, 2.93, 1.936, 0.945, -0.048,
                         -1.04, -2.036, -3.029, -4.025, -5.02, -6.016, -7.014, -8.014,
                         -9.011, -10.011, -11.006, -12.004, -12.996, -13.997, -15.005, -16.024]
  drivers: [hesai_ros_driver, nebula_hesai]
pandar-qt64:
  num_rings: 64
  width: 600       # 0.6 deg at 10 Hz
  fov_up_deg: 52.133
  fov_down_deg: -52.121
  max_ring_points: 640
  scan_period_s: 0.1
  # tier4/nebula src/nebula_hesai/nebula_hesai_decoders/calibration/PandarQT64.csv, Elevation
  # by laser id: non-uniform (denser near the horizon), laser 1 at the bottom.
  laser_elevations_deg: [-52.121, -49.785, -47.577, -45.477, -43.465, -41.528, -39.653, -37.831,
                         -36.055, -34.32, -32.619, -30.95, -29.308, -27.69, -26.094, -24.517,
                         -22.964, -21.42, -19.889, -18.372, -16.865, -15.368, -13.88, -12.399,
                         -10.925, -9.457, -7.994, -6.535, -5.079, -3.626, -2.175, -0.725,
                         0.725, 2.175, 3.626, 5.079, 6.534, 7.993, 9.456, 10.923,
                         12.397, 13.877, 15.365, 16.861, 18.368, 19.885, 21.415, 22.959,
                         24.524, 26.101, 27.697, 29.315, 30.957, 32.627, 34.328, 36.064,
                         37.84, 39.662, 41.537, 43.475, 45.487, 47.587, 49.795, 52.133]
  drivers: [hesai_ros_driver, nebula_hesai]
