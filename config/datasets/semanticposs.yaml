# SemanticPOSS (Pan et al., IV 2020): Pandora 40-beam LiDAR, 14 classes (13 + ignored).
# Rings come from the per-point tag files; labels use the SemanticKITTI file layout.
name: semanticposs
sensor: pandora40
intensity_range: [0.0, 1.0]
# Farthest return the model can have been trained on: the Pandora's 40-beam LiDAR (Pandar40)
# is rated to 200 m. With intensity_range it bounds the network input.
max_range_m: 200.0
splits:
  train: ["00", "01", "03", "04", "05"]
  val: ["02"]
  test: ["02"]
classes:
  - {name: unlabeled,     raw_id: 0,  color: [0, 0, 0]}
  - {name: person,        raw_id: 4,  color: [255, 30, 30]}
  - {name: rider,         raw_id: 6,  color: [255, 40, 200]}
  - {name: car,           raw_id: 7,  color: [100, 150, 245]}
  - {name: trunk,         raw_id: 8,  color: [135, 60, 0]}
  - {name: plants,        raw_id: 9,  color: [0, 175, 0]}
  - {name: traffic-sign,  raw_id: 10, color: [255, 0, 0]}
  - {name: pole,          raw_id: 13, color: [255, 240, 150]}
  - {name: trashcan,      raw_id: 14, color: [125, 255, 0]}
  - {name: building,      raw_id: 15, color: [255, 200, 0]}
  - {name: cone-stone,    raw_id: 16, color: [50, 255, 255]}
  - {name: fence,         raw_id: 17, color: [255, 120, 50]}
  - {name: bike,          raw_id: 21, color: [100, 230, 245]}
  - {name: ground,        raw_id: 22, color: [128, 128, 128]}
learning_map:
  0: 0
  4: 1     # 1 person
  5: 1     # 2+ persons
  6: 2
  7: 3
  8: 4
  9: 5
  10: 6    # traffic signs 1-3 are one class
  11: 6
  12: 6
  13: 7
  14: 8
  15: 9
  16: 10
  17: 11
  21: 12
  22: 13
# SemanticPOSS arch configs of SalsaNext/CENet reuse the SemanticKITTI statistics.
normalization:
  means: [12.12, 10.88, 0.23, -1.04, 0.21]
  stds: [12.32, 11.47, 6.91, 0.86, 0.16]
