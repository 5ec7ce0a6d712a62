"""Arctangents fast enough for a per-point loop: atan(small / big) on one octant, compiled
inline into the kernels that need only its first digits exact (RIG's ring-elevation order,
``scan.ring_order``, and SU++'s columns, ``projection.projection._azimuth_columns``)."""

from __future__ import annotations

import numpy as np

from ..support.compiled import inline

_TAN_PI_8 = float(np.tan(np.pi / 8))
# atan(t) ~ t * P(t^2) on |t| <= tan(pi/8), least squares at Chebyshev nodes: 3.7e-9 rad off at
# most (on 4e6 points of the interval). Exact enough to decide what needs no exact arctan2: the
# order of the rings' elevations (float64) and SU++'s columns (float32, projection._azimuth_columns).
_ATAN_0, _ATAN_1, _ATAN_2, _ATAN_3, _ATAN_4 = (
    0.9999999030343603, -0.33332184265313924, 0.19961549539553491, -0.13751577271635754, 0.07726177754433323)
#: Largest error (rad) of :func:`atan_octant`, with room for the float64 arithmetic around it.
ATAN_ERROR_RAD = 4e-9
#: Largest error (rad) of :func:`atan_octant32`: float32 roundings of its few operations (the
#: quotient to 1.1e-7, the polynomial to 2.5e-7, the pi/4 to 3e-8) dwarf the polynomial's own.
ATAN32_ERROR_RAD = 5e-7
_F32 = np.float32
_TAN_PI_8_32, _PI_4_32 = _F32(_TAN_PI_8), _F32(np.pi / 4)
_ATAN32_0, _ATAN32_1, _ATAN32_2, _ATAN32_3, _ATAN32_4 = (_F32(_ATAN_0), _F32(_ATAN_1), _F32(_ATAN_2), _F32(_ATAN_3),
                                                         _F32(_ATAN_4))


@inline
def atan_octant(small: float, big: float) -> float:
    """atan(small / big) in [0, pi/4] for 0 <= small <= big (0 where both are 0), to
    ATAN_ERROR_RAD, without branches: above tan(pi/8) as pi/4 + atan((small - big) / (small + big)).
    One division, as LLVM's cost model keeps a loop with two scalar."""
    high = small > _TAN_PI_8 * big
    numerator = small - big if high else small
    denominator = small + big if high else big
    t = numerator / (denominator if denominator > 0 else 1.0)
    s = t * t
    angle = t * (_ATAN_0 + s * (_ATAN_1 + s * (_ATAN_2 + s * (_ATAN_3 + s * _ATAN_4))))
    return angle + np.pi / 4 if high else angle


@inline
def atan_octant32(small: np.float32, big: np.float32) -> np.float32:
    """:func:`atan_octant` in float32 (twice the lanes of a vector), to ATAN32_ERROR_RAD."""
    high = small > _TAN_PI_8_32 * big
    numerator = small - big if high else small
    denominator = small + big if high else big
    t = numerator / (denominator if denominator > 0 else _F32(1.0))
    s = t * t
    angle = t * (_ATAN32_0 + s * (_ATAN32_1 + s * (_ATAN32_2 + s * (_ATAN32_3 + s * _ATAN32_4))))
    octant: np.float32 = angle + _PI_4_32 if high else angle
    return octant
