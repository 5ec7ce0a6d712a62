# nuScenes lidarseg (Fong et al., 2022): HDL-32E, 16 classes, 32x1088 range images.
# .pcd.bin holds float32 x, y, z, intensity (0-255), ring_index.
name: nuscenes
sensor: hdl32e
intensity_range: [0.0, 255.0]
# Farthest return the model can have been trained on: the HDL-32E is rated to 100 m and the
# LIDAR_TOP samples reach 103 m. With intensity_range it bounds the network input.
max_range_m: 120.0
splits:
  train: [train]
  val: [val]
  test: [test]
classes:
  - {name: unlabeled,            raw_id: 0,  color: [0, 0, 0]}
  - {name: barrier,              raw_id: 9,  color: [112, 128, 144]}
  - {name: bicycle,              raw_id: 14, color: [220, 20, 60]}
  - {name: bus,                  raw_id: 16, color: [255, 127, 80]}
  - {name: car,                  raw_id: 17, color: [255, 158, 0]}
  - {name: construction-vehicle, raw_id: 18, color: [233, 150, 70]}
  - {name: motorcycle,           raw_id: 21, color: [255, 61, 99]}
  - {name: pedestrian,           raw_id: 2,  color: [0, 0, 230]}
  - {name: traffic-cone,         raw_id: 12, color: [47, 79, 79]}
  - {name: trailer,              raw_id: 22, color: [255, 140, 0]}
  - {name: truck,                raw_id: 23, color: [255, 99, 71]}
  - {name: driveable-surface,    raw_id: 24, color: [0, 207, 191]}
  - {name: other-flat,           raw_id: 25, color: [175, 0, 75]}
  - {name: sidewalk,             raw_id: 26, color: [75, 0, 75]}
  - {name: terrain,              raw_id: 27, color: [112, 180, 60]}
  - {name: manmade,              raw_id: 28, color: [222, 184, 135]}
  - {name: vegetation,           raw_id: 30, color: [0, 175, 0]}
# nuScenes lidarseg general classes (0-31) -> the 16 challenge classes.
learning_map:
  1: 0      # animal
  2: 7      # human.pedestrian.adult
  3: 7      # child
  4: 7      # construction_worker
  5: 0      # personal_mobility
  6: 7      # police_officer
  7: 0      # stroller
  8: 0      # wheelchair
  9: 1      # movable_object.barrier
  10: 0     # debris
  11: 0     # pushable_pullable
  12: 8     # trafficcone
  13: 0     # static_object.bicycle_rack
  14: 2     # vehicle.bicycle
  15: 3     # bus.bendy
  16: 3     # bus.rigid
  17: 4     # car
  18: 5     # construction
  19: 0     # emergency.ambulance
  20: 0     # emergency.police
  21: 6     # motorcycle
  22: 9     # trailer
  23: 10    # truck
  24: 11    # flat.driveable_surface
  25: 12    # flat.other
  26: 13    # flat.sidewalk
  27: 14    # flat.terrain
  28: 15    # static.manmade
  29: 0     # static.other
  30: 16    # static.vegetation
  31: 0     # vehicle.ego
# Provisional: measured on the one real nuScenes sweep in shared/data (34,688 points,
# intensity in 0-255). Recompute on the train split before a serious training run.
normalization:
  means: [11.47, 0.98, -0.98, -0.50, 19.85]
  stds: [14.06, 12.05, 13.34, 2.00, 22.36]
