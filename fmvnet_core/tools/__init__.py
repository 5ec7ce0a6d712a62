"""Developer tools over the source tree (no runtime dependencies)."""
