# The shipped CPU model at full width (models/fast_fmvnet_semantickitti.onnx): Fast FMVNet at
# 64x2048, trained like models/fast_fmvnet_semantickitti_64x512.onnx
# (config/train/semantickitti_fast_fmvnet_cpu_64x512.yaml): the labelled real scans SemanticKITTI
# seq 00 0-1 (scan 2 held out, the validation scan) plus simulated streets (fmvnet_core.simulation.simulator)
# of seeds 1000-1031, one sweep each; the demo simulates seed 0, which training never sees (the
# adapter refuses it). The real scans are listed 8 times per epoch (16 of 48 items). 64x256
# random crops of the 64x2048 SU++ +SK +KNNI images (the model is fully convolutional; it is
# exported and evaluated at 64x2048); the simulator's scans are skewed already (their true raw
# sweep is used). The model shipped before (real scans 0-1 only, 150 steps) was trained with this
# file's previous version, semantickitti_fast_fmvnet_cpu_seq00.yaml (git history).
# Paths are relative to the repository root (shared/ beside it). A smoke-scale model, NOT a
# substitute for training on the full dataset.
# This file is stage 1 of the shipped model; the later fine-tuning stages (model.init from the
# previous stage, real scans x16, 48 steps at lr 0.001) are command-line overrides of it, listed
# with their figures in models/fast_fmvnet_semantickitti.md.
model:
  arch: fast_fmvnet
  stem: fmvnet
data:
  dataset: semantickitti
  root: ../shared/data/semantickitti
  width: 2048
  train:
    - {sequence: "00", scans: "0-1", repeat: 8}
    - {simulated: {seeds: "1000-1031", scans: 1}}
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
  epochs: 5            # 24 steps of batch 2 per epoch: 120 steps (sized to ~25 min on the shared 2 cores)
  batch_size: 2
  warmup_steps: 10
  min_lr_ratio: 0.01
run:
  out_dir: runs/fast_fmvnet_cpu_64x2048
  seed: 123
  threads: 2
  workers: 0
  log_every: 4
  checkpoint_every: 8
  eval_every: 2
