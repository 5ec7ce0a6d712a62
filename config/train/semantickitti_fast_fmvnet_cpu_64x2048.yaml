# The shipped CPU model (models/fast_fmvnet_semantickitti.onnx): Fast FMVNet on the only
# labelled scans available here, SemanticKITTI seq 00 scans 0-1, scan 2 held out. 64x256 random
# crops of the 64x2048 SU++ +SK +KNNI images (the model is fully convolutional; it is exported
# and evaluated at 64x2048). Paths are relative to the repository root (shared/ beside it).
# This is a smoke-scale model, NOT a substitute for training on the full dataset.
model:
  arch: fast_fmvnet
  stem: fmvnet
data:
  dataset: semantickitti
  root: ../shared/data/semantickitti
  train: [{sequence: "00", scans: "0-1"}]
  val: [{sequence: "00", scans: "2"}]
  setting: su_sk_knni
  crop_width: 256
augment:
  scaling: [0.95, 1.05]
  flip: 0.5
  rotation: false
  polarmix: 0.0
  lasermix: 0.0
optim:
  lr: 0.002
  weight_decay: 0.0001
  epochs: 150          # one step of two crops per epoch (BN in the PPM needs >= 2 samples)
  batch_size: 2
  warmup_steps: 20
  min_lr_ratio: 0.01
run:
  out_dir: runs/fast_fmvnet_cpu_seq00
  seed: 123
  threads: 2
  workers: 0
  log_every: 5
  checkpoint_every: 10
  eval_every: 50
