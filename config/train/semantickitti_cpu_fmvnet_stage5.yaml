# Stage 5 of the profile-guided CPU family's recipe (issue 24; docs/cpu_models.md): from stage 4's
# weights (model.init; this run started from the copy committed at 3d67b9b,
# models/checkpoints/cpu_fmvnet_r16_stage4_last.pt), more of stage 4, sized so that r16's five stages
# reach 20x the 348 steps of the p24 default that issue 24 started from (3526 + 3434 = 6960):
# the same real scans, SemanticKITTI 00 scans 3-5 labelled anew by the family's most accurate
# member (r20 labels 00/000002 right at 91.8 %, the stage-2 r16 that labelled them for stages
# 3-4 at 91.3 %):
#   fmvnet pseudolabel models/cpu_fmvnet_r20_semantickitti_64x512.onnx \
#       ../shared/data/semantickitti/sequences/00 runs/self/semantickitti/sequences/00 --scans 3-5
# and 3927 new streets of the residential simulator, 30 % of them curving, warmed up again to
# stage 4's learning rate and annealed. Seeds 11000-14926 are new to the recipe; held out as
# before: 00/000002 (val), simulated streets 9000-9007, SemanticKITTI 07/000964. A smoke-scale
# recipe, NOT a substitute for the full dataset.
model:
  arch: cpu_fmvnet_r16
  stem: fmvnet
  init: runs/cpu_fmvnet_r16_s4/checkpoints/last.pt
data:
  dataset: semantickitti
  root: runs/self/semantickitti
  width: 512
  train:
    - {sequence: "00", scans: "0-1", repeat: 980}
    - {sequence: "00", scans: "3-5", repeat: 327}
    - {simulated: {seeds: "11000-13748", scans: 1}}
    - {simulated: {seeds: "13749-14337", scans: 1, yaw_rate: 0.15}}
    - {simulated: {seeds: "14338-14926", scans: 1, yaw_rate: -0.15}}
  val: [{sequence: "00", scans: "2"}]
  setting: su_sk_knni
  crop_width: 256
augment:
  scaling: [0.9, 1.1]
  flip: 0.5
  rotation: true
  polarmix: 0.5
  lasermix: 0.5
  polarmix_classes: [car, truck, other-vehicle, person, bicyclist, bicycle, motorcycle, motorcyclist, pole, trunk,
                     traffic-sign]
optim:
  lr: 0.0005
  weight_decay: 0.0001
  epochs: 1            # 3434 steps of batch 2
  batch_size: 2
  warmup_steps: 20
  min_lr_ratio: 0.01
run:
  out_dir: runs/cpu_fmvnet_r16_s5
  seed: 127
  threads: 1
  workers: 1
  log_every: 20
  checkpoint_every: 100
  eval_every: 1
