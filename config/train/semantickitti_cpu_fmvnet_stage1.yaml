# Stage 1 of the profile-guided CPU family's recipe (issue 24; docs/cpu_models.md): every rung
# (cpu_fmvnet_r16, r20, r24: model.arch=...) from random weights on real and simulated scans
# mixed, at a scale a 2-core CPU allows in hours.
# Data: SemanticKITTI 00 scans 0-1 with their ground truth and 3-5 with a teacher's labels
# (the folder `fmvnet pseudolabel` writes, relative to the repository root:
#   fmvnet pseudolabel models/cpu_fmvnet_p24_semantickitti_64x512.onnx \
#       ../shared/data/semantickitti/sequences/00 runs/distill/semantickitti/sequences/00 --scans 3-5
# links the recordings and scans 0-2's ground truth), and 3000 simulated streets, each seen
# once an epoch (the simulator streams them). The real scans are listed often enough to be a
# third of the items; rotation, PolarMix and LaserMix draw their partner from every item, so most
# mixed samples join a real scan and a simulated one. Scan 2 is held out (val); 07/000964 is
# never trained on, nor are simulated streets 9000-9007 (the held-out streets of the family's
# cards; 2000-2007, those of the older cards, lie inside this range). A smoke-scale recipe, NOT a
# substitute for the full dataset.
model:
  arch: cpu_fmvnet_r16
  stem: fmvnet
data:
  dataset: semantickitti
  root: runs/distill/semantickitti
  width: 512
  train:
    - {sequence: "00", scans: "0-1", repeat: 600}
    - {sequence: "00", scans: "3-5", repeat: 200}
    - {simulated: {seeds: "1000-3999", scans: 1}}
  val: [{sequence: "00", scans: "2"}]
  setting: su_sk_knni
  crop_width: 256
augment:
  scaling: [0.9, 1.1]
  flip: 0.5
  rotation: true
  polarmix: 0.5
  lasermix: 0.5
  polarmix_classes: [car, truck, other-vehicle, person, bicyclist, bicycle, motorcycle, pole, trunk, traffic-sign]
optim:
  lr: 0.002
  weight_decay: 0.0001
  epochs: 2            # 2400 steps of batch 2 an epoch: 4800 steps
  batch_size: 2
  warmup_steps: 50
  min_lr_ratio: 0.01
run:
  out_dir: runs/cpu_fmvnet_r16_s1
  seed: 123
  threads: 1
  workers: 1           # one process makes the samples while the other trains
  log_every: 20
  checkpoint_every: 100
  eval_every: 1
