# Overfitting check on the three labelled real scans (SemanticKITTI seq 00 scans 0-2): a short
# CPU run that must drive their own mIoU high, proving loss, labels and projection agree. No
# augmentation (the images are cached); 64x256 random crops; evaluated at 64x2048 on the same
# scans. Started from the shipped model's checkpoint (model.init=...) to fit the CPU budget, or
# from scratch with more epochs.
model:
  arch: fast_fmvnet
  stem: fmvnet
data:
  dataset: semantickitti
  root: ../shared/data/semantickitti
  train: [{sequence: "00", scans: "0-2"}]
  val: [{sequence: "00", scans: "0-2"}]
  setting: su_sk_knni
  crop_width: 256
  repeat: 2
  cache_dir: runs/cache
augment: null
optim:
  lr: 0.001
  weight_decay: 0.0001
  epochs: 12             # 3 steps of 2 crops per epoch
  batch_size: 2
  warmup_steps: 0
  min_lr_ratio: 0.05
run:
  out_dir: runs/fast_fmvnet_cpu_overfit
  seed: 123
  threads: 2
  workers: 0
  log_every: 3
  checkpoint_every: 0
  eval_every: 12
