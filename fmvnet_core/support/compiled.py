"""The one way this package compiles its per-point and per-pixel loops: ``@kernel``.

SU++'s LUT (a nearest-point scatter), KNNI (Alg. 2) and NLA are loops over points or pixels
whose every step depends on a few neighbours. numpy can only express them as many full passes
over scan-sized temporaries (gathers, masks, copies), which at 64x2048 cost more than the
3 ms the whole pre-processing may take; the same loops compiled by numba make one pass each.

Kernels are compiled on first call and cached on disk (``cache=True``: next to the source, or
in numba's user cache where the install is read-only), and release the GIL (``nogil=True``),
so that the node's worker thread never blocks its ROS executor. They take arrays of fixed
dtypes; the public functions around them check and convert their inputs, so each kernel is
compiled once per array layout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ParamSpec, TypeVar, cast

import numba

_P = ParamSpec("_P")
_R = TypeVar("_R")

_cached = numba.njit(cache=True, nogil=True)
_inlined = numba.njit(inline="always", nogil=True)


def kernel(function: Callable[_P, _R]) -> Callable[_P, _R]:
    """``function`` compiled, cached and without the GIL. Typed as the function itself, so that
    type checkers see a kernel's signature through numba's dispatcher (which has no types)."""
    return cast(Callable[_P, _R], _cached(function))


def inline(function: Callable[_P, _R]) -> Callable[_P, _R]:
    """For small helpers of kernels: numba inlines them into each caller before LLVM sees it, so a
    loop that calls one can still vectorise (a call cannot) and nothing is compiled or cached apart."""
    return cast(Callable[_P, _R], _inlined(function))
