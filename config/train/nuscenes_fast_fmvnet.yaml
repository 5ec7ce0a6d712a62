# Fast FMVNet on nuScenes lidarseg (Table XIII: 75.6 % mIoU on val).
# Rings are stored in the sweeps; the sweeps are used as stored (su_dsk_knni). 32x1088 images.
# The split scene lists are read from <root>/splits/{train,val}.txt (fmvnet_core.datasets.nuscenes).
model:
  arch: fast_fmvnet
  stem: fmvnet
data:
  dataset: nuscenes
  root: data/nuscenes               # holds samples/, lidarseg/, v1.0-trainval/, splits/
  train: [{split: train, version: v1.0-trainval}]
  val: [{split: val, version: v1.0-trainval}]
  setting: su_dsk_knni
augment:
  scaling: [0.95, 1.05]
  flip: 0.5
  rotation: true
  polarmix: 0.5
  lasermix: 0.5
  polarmix_classes: [bicycle, bus, car, construction-vehicle, motorcycle, pedestrian, trailer, truck]
optim:
  lr: 0.002
  weight_decay: 0.0001
  epochs: 50
  batch_size: 8
  warmup_steps: 1000
  min_lr_ratio: 0.01
loss: {wce: 1.0, lovasz: 1.0, boundary: 1.5, aux: 0.4, weight_power: 0.5}
run:
  out_dir: runs/nuscenes_fast_fmvnet
  seed: 123
  amp: auto
  workers: 8
  log_every: 50
  checkpoint_every: 1000
  eval_every: 5
