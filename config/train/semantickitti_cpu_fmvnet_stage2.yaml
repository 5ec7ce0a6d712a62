# Stage 2 of the profile-guided CPU family's recipe (issue 24; docs/cpu_models.md): from stage 1's
# weights (config/train/semantickitti_cpu_fmvnet_stage1.yaml; model.init), the same real scans and
# 2000 streets of the simulator that holds every street class (docs/simulator.md), annealed to a
# low learning rate. Seeds 4000-5999 are new to the run; simulated streets 9000-9007 and
# SemanticKITTI 07/000964 stay held out, 00/000002 is the validation scan. A smoke-scale
# recipe, NOT a substitute for the full dataset.
model:
  arch: cpu_fmvnet_r16
  stem: fmvnet
  init: runs/cpu_fmvnet_r16_s1/checkpoints/last.pt
data:
  dataset: semantickitti
  root: runs/distill/semantickitti
  width: 512
  train:
    - {sequence: "00", scans: "0-1", repeat: 500}
    - {sequence: "00", scans: "3-5", repeat: 167}
    - {simulated: {seeds: "4000-5999", scans: 1}}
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
  lr: 0.001
  weight_decay: 0.0001
  epochs: 1            # 1750 steps of batch 2
  batch_size: 2
  warmup_steps: 20
  min_lr_ratio: 0.01
run:
  out_dir: runs/cpu_fmvnet_r16_s2
  seed: 124            # not stage 1's: other crops and mixes of the same real scans
  threads: 1
  workers: 1
  log_every: 20
  checkpoint_every: 100
  eval_every: 1
