"""Inference: the ONNX Runtime engine and the export of trained models to ONNX."""
