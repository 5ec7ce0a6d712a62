# Fast FMVNet on SemanticPOSS (Table XII: 54.3 % mIoU on sequence 02).
# Rings come from the tag files (SU++ needs no RIG); SemanticPOSS has no poses, so the scans
# are used as stored (su_dsk_knni). 40x1800 images (config/sensors.yaml, pandora40).
model:
  arch: fast_fmvnet
  stem: fmvnet
data:
  dataset: semanticposs
  root: data/semanticposs           # holds sequences/00 .. sequences/05
  train: [{split: train}]
  val: [{split: val}]
  setting: su_dsk_knni
augment:
  scaling: [0.95, 1.05]
  flip: 0.5
  rotation: true
  polarmix: 0.5
  lasermix: 0.5
  polarmix_classes: [person, rider, car, bike]
optim:
  lr: 0.002
  weight_decay: 0.0001
  epochs: 50
  batch_size: 8
  warmup_steps: 300
  min_lr_ratio: 0.01
loss: {wce: 1.0, lovasz: 1.0, boundary: 1.5, aux: 0.4, weight_power: 0.5}
run:
  out_dir: runs/semanticposs_fast_fmvnet
  seed: 123
  amp: auto
  workers: 8
  log_every: 50
  checkpoint_every: 1000
  eval_every: 5
