# Fast FMVNet on SemanticKITTI, the paper's setting (Sec. VII): SU++ on skewed scans +
# KNNI-A, 64x2048, AdamW lr 0.002 / wd 0.0001, batch 8, 50 epochs, seed 123, Eq. (14).
# Paper (Table XI, no pre-training): 67.4 % mIoU on sequence 08.
# GPUs: torchrun --nproc_per_node 4 -m fmvnet_ros.cli train config/train/semantickitti_fast_fmvnet.yaml data.root=/path/to/dataset
model:
  arch: fast_fmvnet
  stem: fmvnet
data:
  dataset: semantickitti
  root: data/semantickitti          # holds sequences/00 .. sequences/21
  train: [{split: train}]
  val: [{split: val}]
  setting: su_sk_knni
  cache_dir: null                   # augmented samples are rebuilt every time anyway
augment:
  scaling: [0.95, 1.05]
  flip: 0.5
  rotation: true
  polarmix: 0.5
  lasermix: 0.5
  polarmix_classes: [car, bicycle, motorcycle, truck, other-vehicle, person, bicyclist, motorcyclist]
optim:
  lr: 0.002
  weight_decay: 0.0001
  epochs: 50
  batch_size: 8                     # global, split over the ranks
  warmup_steps: 1000
  min_lr_ratio: 0.01
loss: {wce: 1.0, lovasz: 1.0, boundary: 1.5, aux: 0.4, weight_power: 0.5}
run:
  out_dir: runs/semantickitti_fast_fmvnet
  seed: 123
  amp: auto                         # bf16 (or fp16 + GradScaler) on GPU, fp32 on CPU
  workers: 8
  log_every: 50
  checkpoint_every: 1000
  eval_every: 5
