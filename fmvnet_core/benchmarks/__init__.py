"""Benchmark scripts (run as modules; they print medians, they are not tests)."""
