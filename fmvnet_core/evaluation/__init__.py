"""Evaluation: the metrics and segmentation scores, and the scoring of labelled bags and models."""
