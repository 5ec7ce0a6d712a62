"""SO(3) exponential and logarithm maps (the paper's ``Exp`` and ``Log`` of Eq. (3)
and Eq. (6)), vectorised over any leading shape.

Rotation vectors ``phi`` are axis * angle (radians); ``so3_exp`` is Rodrigues' formula and
``so3_log`` its inverse with the angle in [0, pi]. Both switch to Taylor series near 0, and
``so3_log`` reads the axis from the symmetric part of R near pi, where the antisymmetric part
vanishes and ``theta / (2 sin theta)`` blows up.
"""

from __future__ import annotations

import numpy as np

#: Below this angle (rad) Rodrigues' coefficients come from their Taylor series; the
#: truncation error there is below 1e-16 relative.
SMALL_ANGLE = 1e-4
#: Above this angle (rad) ``so3_log`` takes the axis from ``(R + R^T) / 2``: there
#: ``sin(theta) < 0.6`` would amplify rounding in the antisymmetric part.
LARGE_ANGLE = 2.5


def hat(phi: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew-symmetric matrices with ``hat(a) @ b == cross(a, b)``."""
    phi = np.asarray(phi, dtype=np.float64)
    zero = np.zeros(phi.shape[:-1])
    x, y, z = phi[..., 0], phi[..., 1], phi[..., 2]
    return np.stack(
        [
            np.stack([zero, -z, y], axis=-1),
            np.stack([z, zero, -x], axis=-1),
            np.stack([-y, x, zero], axis=-1),
        ],
        axis=-2,
    )


def vee(matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3): the vector of the antisymmetric part (inverse of :func:`hat`)."""
    m = np.asarray(matrix, dtype=np.float64)
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Exp: (..., 3) rotation vectors -> (..., 3, 3) rotation matrices (Rodrigues, Eq. (6)).

    ``R = I + a K + b K^2`` with ``K = hat(phi)``, ``a = sin(t)/t``, ``b = (1 - cos(t))/t^2``.
    """
    phi = np.asarray(phi, dtype=np.float64)
    if phi.shape[-1:] != (3,):
        raise ValueError(f"so3_exp: expected rotation vectors of shape (..., 3), got {phi.shape}")
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0 + theta2**2 / 120.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0 + theta2**2 / 720.0, (1.0 - np.cos(safe)) / safe**2)
    k = hat(phi)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def so3_log(rotation: np.ndarray) -> np.ndarray:
    """Log: (..., 3, 3) rotation matrices -> (..., 3) rotation vectors, angle in [0, pi] (Eq. (3)).

    The angle is ``atan2(|vee(R)|, (tr R - 1) / 2)``, accurate at every angle. Below
    :data:`LARGE_ANGLE` the vector is ``theta / sin(theta) * vee(R)`` (Taylor series near 0);
    above it the axis is the dominant column of ``(R + R^T)/2 - cos(theta) I = (1 - cos) u u^T``,
    signed by ``vee(R)``. At exactly pi both signs are valid and the positive one is returned.
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f"so3_log: expected rotation matrices of shape (..., 3, 3), got {r.shape}")
    w = vee(r)  # sin(theta) * axis
    sin_theta = np.linalg.norm(w, axis=-1)
    cos_theta = 0.5 * (np.trace(r, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sin_theta, cos_theta)

    small = theta < SMALL_ANGLE
    safe_sin = np.where(small, 1.0, sin_theta)
    scale = np.where(small, 1.0 + theta**2 / 6.0 + 7.0 * theta**4 / 360.0, theta / safe_sin)
    phi = scale[..., None] * w

    large = theta > LARGE_ANGLE
    if np.any(large):
        rl = r[large]
        cl = cos_theta[large]
        outer = 0.5 * (rl + np.swapaxes(rl, -1, -2)) - cl[:, None, None] * np.eye(3)  # (1-c) u u^T
        column = np.argmax(np.diagonal(outer, axis1=-2, axis2=-1), axis=-1)
        picked = np.take_along_axis(outer, column[:, None, None], axis=-1)[..., 0]
        axis = picked / np.linalg.norm(picked, axis=-1, keepdims=True)
        sign = np.where(np.sum(axis * w[large], axis=-1) < 0.0, -1.0, 1.0)
        phi[large] = (sign * theta[large])[:, None] * axis
    return phi
