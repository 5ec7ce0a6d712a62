# The shipped CPU family that the node's `model_path: auto` chooses from
# (fmvnet_core/runtime/model_choice.py), most accurate first: the order of their held-out scores
# (the mean of the present-class mIoU on 00/000002 and on simulated streets 9000-9007, beside each;
# the models' cards and docs/cpu_models.md). At start-up the node times each through the whole
# per-scan path (convert, SU++, KNNI, inference, NLA, the labelled cloud and its message) on a
# sensor-sized scan and keeps the first whose median leaves `free_share` of the sensor's period
# free; where none does, the fastest, with a warning. Offline commands (replay, eval, demo) have
# no rate to keep: their default is the first.
family:
  candidates:
    - models/cpu_fmvnet_r24_semantickitti_64x512.onnx  # 65.6
    - models/cpu_fmvnet_r20_semantickitti_64x512.onnx  # 63.0
    - models/cpu_fmvnet_r16_semantickitti_64x512.onnx  # 62.8
  free_share: 0.15
  rounds: 5          # timed rounds per candidate, interleaved, after one untimed round
