"""Benchmark scripts (``python -m fmvnet_core.benchmarks.<name>``): they print medians; not tests."""
