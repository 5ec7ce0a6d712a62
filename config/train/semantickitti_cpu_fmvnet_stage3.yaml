# Stage 3 of the profile-guided CPU family's recipe (issue 24; docs/cpu_models.md): from stage 2's
# weights (model.init), self-training: SemanticKITTI 00 scans 3-5 labelled anew by the stage-2
# model, which labels the held-out 00/000002 better than the stage-1 teacher (p24):
#   fmvnet export runs/cpu_fmvnet_r16_s2/checkpoints/last.pt runs/cpu_fmvnet_r16_s2.onnx
#   fmvnet pseudolabel runs/cpu_fmvnet_r16_s2.onnx ../shared/data/semantickitti/sequences/00 \
#       runs/self/semantickitti/sequences/00 --scans 3-5
# and 1200 new streets, a quarter of them curving each way (yaw rate 0.15 rad/s at 8 m/s: a
# 53 m radius), annealed to a tenth of stage 2's learning rate. Held out as before: 00/000002
# (val), simulated streets 9000-9007, SemanticKITTI 07/000964. A smoke-scale recipe, NOT a
# substitute for the full dataset.
model:
  arch: cpu_fmvnet_r16
  stem: fmvnet
  init: runs/cpu_fmvnet_r16_s2/checkpoints/last.pt
data:
  dataset: semantickitti
  root: runs/self/semantickitti
  width: 512
  train:
    - {sequence: "00", scans: "0-1", repeat: 250}
    - {sequence: "00", scans: "3-5", repeat: 84}
    - {simulated: {seeds: "6000-6599", scans: 1}}
    - {simulated: {seeds: "7000-7299", scans: 1, yaw_rate: 0.15}}
    - {simulated: {seeds: "7500-7799", scans: 1, yaw_rate: -0.15}}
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
  epochs: 1            # 976 steps of batch 2
  batch_size: 2
  warmup_steps: 20
  min_lr_ratio: 0.01
run:
  out_dir: runs/cpu_fmvnet_r16_s3
  seed: 125
  threads: 1
  workers: 1
  log_every: 20
  checkpoint_every: 100
  eval_every: 1
