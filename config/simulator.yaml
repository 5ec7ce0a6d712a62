# The simulator's measured facts (fmvnet_core/simulation/materials.py loads them).
#
# remission_deciles: the remission of each class's points, as its deciles (0, 10, ..., 100 %)
# over the labelled points of SemanticKITTI 00/000000-000001 (the training ground truth; never
# 07, nor 00/000002, which validates), as
#   fmvnet simstats ../shared/data/semantickitti/sequences/00 --scans 0-1 --json
# prints them (real.<class>.remission_deciles). A simulated point's remission is these deciles
# interpolated at a uniform draw (the inverse of the measured distribution function).
remission_deciles:
  car:          [0.0, 0.0, 0.0, 0.0, 0.0, 0.09, 0.17, 0.24, 0.3, 0.37, 0.99]
  motorcyclist: [0.0, 0.0, 0.0, 0.0, 0.0, 0.06, 0.21, 0.3, 0.41, 0.57, 0.99]
  road:         [0.0, 0.0, 0.11, 0.18, 0.21, 0.25, 0.27, 0.29, 0.31, 0.34, 0.79]
  parking:      [0.0, 0.19, 0.25, 0.29, 0.3, 0.31, 0.33, 0.34, 0.36, 0.38, 0.67]
  sidewalk:     [0.0, 0.19, 0.27, 0.29, 0.3, 0.31, 0.32, 0.34, 0.36, 0.38, 0.64]
  building:     [0.0, 0.27, 0.32, 0.36, 0.39, 0.42, 0.45, 0.5, 0.55, 0.64, 0.91]
  fence:        [0.0, 0.16, 0.21, 0.25, 0.29, 0.3, 0.32, 0.34, 0.37, 0.45, 0.64]
  vegetation:   [0.0, 0.17, 0.24, 0.29, 0.31, 0.34, 0.36, 0.39, 0.43, 0.48, 0.99]
  trunk:        [0.0, 0.13, 0.2, 0.24, 0.29, 0.31, 0.34, 0.37, 0.41, 0.48, 0.73]
  terrain:      [0.0, 0.16, 0.23, 0.28, 0.31, 0.33, 0.35, 0.38, 0.4, 0.43, 0.66]
  pole:         [0.0, 0.0, 0.0, 0.07, 0.14, 0.18, 0.24, 0.29, 0.35, 0.43, 0.71]
  traffic-sign: [0.0, 0.14, 0.19, 0.243, 0.29, 0.31, 0.34, 0.36, 0.508, 0.736, 0.99]

# Classes with no points in 00/0-1 take the deciles of a measured class of like surface:
# vehicles the car's (painted metal and glass), riders and people the motorcyclist's (a clothed
# rider, the one person-like instance there), other ground the sidewalk's (paved).
remission_like:
  truck: car
  other-vehicle: car
  bicycle: motorcyclist
  motorcycle: motorcyclist
  person: motorcyclist
  bicyclist: motorcyclist
  other-ground: sidewalk
