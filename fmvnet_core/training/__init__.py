"""Training and evaluation of the segmentation models (torch, except ``evaluate``).

``data`` (the five input settings as a torch Dataset), ``augment`` (point-level augmentation),
``losses`` (Eq. (14)), ``trainer`` (one CPU .. many GPUs under torchrun) and ``evaluate``
(numpy: per-point IoU of any predictor, shared with ``fmvnet eval``).
"""
