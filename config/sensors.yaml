# Sensor profiles: the range-image geometry of each LiDAR the package knows.
# num_rings  – number of lasers (= range-image height for SU++)
# width      – range-image width used by the models trained for this sensor
# fov_up_deg / fov_down_deg – vertical field of view, used by spherical projection (SP)
# max_ring_points – validation rule of Alg. 1 (RIG): more points on one ring means RIG failed
# scan_period_s – time of one sweep (Δt of Eq. (3))
# beam_blocks_deg – optional beam layout, highest first: blocks of evenly spaced elevations as
#   [first, last, count] (the LiDAR simulator's beams)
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
hdl32e:            # nuScenes LIDAR_TOP
  num_rings: 32
  width: 1088
  fov_up_deg: 10.0
  fov_down_deg: -30.0
  max_ring_points: 1300
  scan_period_s: 0.05
vlp16:
  num_rings: 16
  width: 1024
  fov_up_deg: 15.0
  fov_down_deg: -15.0
  max_ring_points: 2000
  scan_period_s: 0.1
vlp32c:
  num_rings: 32
  width: 1024
  fov_up_deg: 15.0
  fov_down_deg: -25.0
  max_ring_points: 2000
  scan_period_s: 0.1
os128:
  num_rings: 128
  width: 1024
  fov_up_deg: 22.5
  fov_down_deg: -22.5
  max_ring_points: 2048
  scan_period_s: 0.1
pandora40:         # SemanticPOSS
  num_rings: 40
  width: 1800
  fov_up_deg: 7.0
  fov_down_deg: -16.0
  max_ring_points: 2000
  scan_period_s: 0.1
