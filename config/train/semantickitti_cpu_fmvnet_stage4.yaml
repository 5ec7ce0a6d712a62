# Stage 4 of the profile-guided CPU family's recipe (issue 24; docs/cpu_models.md): from stage 3's
# weights (model.init), the same real scans and self-training labels as stage 3 (runs/self, see
# that config) and 1000 streets of the residential simulator (docs/simulator.md: facades in
# segments, vehicles on axles, low fences, road camber), 30 % of them curving, annealed from stage
# 3's learning rate. Seeds 10000-10999 are new to the recipe; held out as before: 00/000002 (val),
# simulated streets 9000-9007, SemanticKITTI 07/000964. A smoke-scale recipe, NOT a substitute
# for the full dataset.
model:
  arch: cpu_fmvnet_r16
  stem: fmvnet
  init: runs/cpu_fmvnet_r16_s3/checkpoints/last.pt
data:
  dataset: semantickitti
  root: runs/self/semantickitti
  width: 512
  train:
    - {sequence: "00", scans: "0-1", repeat: 200}
    - {sequence: "00", scans: "3-5", repeat: 67}
    - {simulated: {seeds: "10000-10699", scans: 1}}
    - {simulated: {seeds: "10700-10849", scans: 1, yaw_rate: 0.15}}
    - {simulated: {seeds: "10850-10999", scans: 1, yaw_rate: -0.15}}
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
  epochs: 1            # 800 steps of batch 2
  batch_size: 2
  warmup_steps: 20
  min_lr_ratio: 0.01
run:
  out_dir: runs/cpu_fmvnet_r16_s4
  seed: 126
  threads: 1
  workers: 1
  log_every: 20
  checkpoint_every: 100
  eval_every: 1
