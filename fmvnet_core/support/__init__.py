"""Support shared by the stages and commands: compiled kernels, allocator, options, timing, progress, plots, images, interrupts, outputs."""
