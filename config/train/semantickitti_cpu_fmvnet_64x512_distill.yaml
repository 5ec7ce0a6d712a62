# Stage 4 of the CPU family's recipe (issue 18; docs/cpu_models.md): distillation by pseudo-labels.
# Stages 1-3 are config/train/semantickitti_fast_fmvnet_cpu_64x512.yaml with model.arch=<variant>
# and the overrides listed in models/fast_fmvnet_semantickitti_64x512.md (the shipped Fast FMVNet's
# own recipe, so the variants and Fast FMVNet are compared after the same training). This stage
# starts from stage 3 (model.init) and adds the three unlabelled real scans 3-5, labelled by the
# shipped Fast FMVNet 64x512 (the teacher) with
#   fmvnet pseudolabel models/fast_fmvnet_semantickitti_64x512.onnx \
#       ../shared/data/semantickitti/sequences/00 runs/distill/semantickitti/sequences/00 --scans 3-5
# which links the recordings and their ground truth (scans 0-2) and writes the teacher's labels.
# Scan 2 stays held out (val). All 32 training streets (seeds 1000-1031) come back: with stage 3's
# 16 only, the variants lagged Fast FMVNet by 8 points on the held-out streets.
model:
  arch: cpu_fmvnet_p24
  stem: fmvnet
  init: runs/p24_s3/checkpoints/last.pt
data:
  dataset: semantickitti
  root: runs/distill/semantickitti
  width: 512
  train:
    - {sequence: "00", scans: "0-1", repeat: 16}
    - {sequence: "00", scans: "3-5", repeat: 8}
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
  lr: 0.001
  weight_decay: 0.0001
  epochs: 3            # 44 steps of batch 2 per epoch: 132 steps
  batch_size: 2
  warmup_steps: 4
  min_lr_ratio: 0.01
run:
  out_dir: runs/p24_s4b
  seed: 123
  threads: 1           # one thread: with two, on a shared 2-core machine, a step took 20x longer
  workers: 0
  log_every: 4
  checkpoint_every: 8
  eval_every: 2
