"""Keep the memory a scan frees for the next scan (glibc ``mallopt``), as real-time nodes do.

One scan through the pipeline allocates ~10 MB of scan-sized arrays (2-3 MB each) and frees
them. glibc serves blocks that large with ``mmap`` and trims freed memory at the top of the
heap back to the OS, so every scan faults all of those pages in again: measured on the real
scans at 64x2048, :meth:`~fmvnet_core.projection.pipeline.Pipeline.preprocess` takes twice as long
(page faults cost more than the computation). The ROS 2 real-time guidance is the usual fix:
serve large blocks from the heap and never trim it, so the process keeps its high-water
mark of memory and a scan reuses the pages of the previous one.

This changes the whole process, so only entry points that own their process call it (the
node, the latency benchmarks), never library code.
"""

from __future__ import annotations

import ctypes
import ctypes.util

# mallopt parameters, from glibc's <malloc.h>.
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: glibc's largest accepted mmap threshold on 64-bit (DEFAULT_MMAP_THRESHOLD_MAX): blocks
#: up to 32 MB, every array of a 64x2048 or 128x2048 scan, come from the heap.
MMAP_THRESHOLD = 32 * 1024 * 1024
#: Free memory at the top of the heap kept instead of returned to the OS.
TRIM_THRESHOLD = 1024 * 1024 * 1024


def retain_freed_memory() -> str:
    """Apply the settings; returns what was done, for the caller's log."""
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):
        return f"allocator left as it is: no glibc mallopt in {name or 'this C library'}"
    if not (mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)):
        return "allocator left as it is: mallopt refused the settings"
    return (
        f"allocator: blocks up to {MMAP_THRESHOLD >> 20} MB from the heap, freed memory kept "
        f"(up to {TRIM_THRESHOLD >> 20} MB): scans reuse their pages"
    )
