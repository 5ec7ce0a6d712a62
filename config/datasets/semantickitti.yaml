# SemanticKITTI (Behley et al., ICCV 2019): the single-scan 19-class benchmark.
# Raw labels are uint32: low 16 bits semantic class, high 16 bits instance id.
name: semantickitti
sensor: hdl64e
# Remission in the .bin files lies in [0, 1].
intensity_range: [0.0, 1.0]
# Farthest return the model can have been trained on: the HDL-64E's rated range (the scans'
# returns end near 80 m). With intensity_range it bounds the network input (Normalization.limits).
max_range_m: 120.0
# When each azimuth of a sweep fired, relative to the pose a (deskewed) scan is expressed in
# (fmvnet_core.config.SweepConvention): the HDL-64E spins clockwise seen from above, the sweep
# starts and ends behind the car, and the scans are deskewed to the mid-sweep pose, when the
# laser faces forward and the cameras are triggered. Established from the data:
# docs/measurements.md.
sweep: {clockwise: true, start_azimuth_deg: 180.0, reference_fraction: 0.5}
splits:
  train: ["00", "01", "02", "03", "04", "05", "06", "07", "09", "10"]
  val: ["08"]
  test: ["11", "12", "13", "14", "15", "16", "17", "18", "19", "20", "21"]
# Train ids, in order; id 0 is "ignored" and never scored or voted.
# raw_id is the raw label written back for that train id; color is RGB.
classes:
  - {name: unlabeled,     raw_id: 0,  color: [0, 0, 0]}
  - {name: car,           raw_id: 10, color: [100, 150, 245]}
  - {name: bicycle,       raw_id: 11, color: [100, 230, 245]}
  - {name: motorcycle,    raw_id: 15, color: [30, 60, 150]}
  - {name: truck,         raw_id: 18, color: [80, 30, 180]}
  - {name: other-vehicle, raw_id: 20, color: [0, 0, 255]}
  - {name: person,        raw_id: 30, color: [255, 30, 30]}
  - {name: bicyclist,     raw_id: 31, color: [255, 40, 200]}
  - {name: motorcyclist,  raw_id: 32, color: [150, 30, 90]}
  - {name: road,          raw_id: 40, color: [255, 0, 255]}
  - {name: parking,       raw_id: 44, color: [255, 150, 255]}
  - {name: sidewalk,      raw_id: 48, color: [75, 0, 75]}
  - {name: other-ground,  raw_id: 49, color: [175, 0, 75]}
  - {name: building,      raw_id: 50, color: [255, 200, 0]}
  - {name: fence,         raw_id: 51, color: [255, 120, 50]}
  - {name: vegetation,    raw_id: 70, color: [0, 175, 0]}
  - {name: trunk,         raw_id: 71, color: [135, 60, 0]}
  - {name: terrain,       raw_id: 72, color: [150, 240, 80]}
  - {name: pole,          raw_id: 80, color: [255, 240, 150]}
  - {name: traffic-sign,  raw_id: 81, color: [255, 0, 0]}
# Raw id -> train id; raw ids not listed map to 0.
learning_map:
  0: 0
  1: 0
  10: 1
  11: 2
  13: 5
  15: 3
  16: 5
  18: 4
  20: 5
  30: 6
  31: 7
  32: 8
  40: 9
  44: 10
  48: 11
  49: 12
  50: 13
  51: 14
  52: 0
  60: 9
  70: 15
  71: 16
  72: 17
  80: 18
  81: 19
  99: 0
  252: 1
  253: 7
  254: 6
  255: 8
  256: 5
  257: 5
  258: 4
  259: 5
# Input normalisation of (range, x, y, z, remission); the mask channel stays 0/1.
# RangeNet++ (lidar-bonnetal arch config) figures, computed on the SemanticKITTI train split.
normalization:
  means: [12.12, 10.88, 0.23, -1.04, 0.21]
  stds: [12.32, 11.47, 6.91, 0.86, 0.16]
