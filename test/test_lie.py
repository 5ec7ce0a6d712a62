"""SO(3) Exp / Log (fmvnet_core.scan.lie) against hand-computed rotations and each other."""

import numpy as np
import pytest

from fmvnet_core.scan.lie import hat, so3_exp, so3_log, vee


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_exp_matches_hand_computed_rotations():
    np.testing.assert_allclose(so3_exp(np.array([0.0, 0.0, 0.3])), rot_z(0.3), atol=1e-15)
    np.testing.assert_allclose(so3_exp(np.array([-1.2, 0.0, 0.0])), rot_x(-1.2), atol=1e-15)
    # 120 deg about (1,1,1)/sqrt(3) permutes the axes: x -> y -> z -> x.
    phi = np.full(3, 2 * np.pi / 3 / np.sqrt(3))
    np.testing.assert_allclose(so3_exp(phi), [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-15)


def test_log_matches_hand_computed_rotations():
    np.testing.assert_allclose(so3_log(rot_z(0.3)), [0.0, 0.0, 0.3], atol=1e-15)
    np.testing.assert_allclose(so3_log(rot_x(-1.2)), [-1.2, 0.0, 0.0], atol=1e-15)
    perm = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(so3_log(perm), np.full(3, 2 * np.pi / 3 / np.sqrt(3)), atol=1e-15)


def test_round_trip_vectorised_over_many_rotations():
    rng = np.random.default_rng(0)
    axis = rng.normal(size=(5000, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.0, np.pi - 1e-6, size=5000)
    phi = axis * angle[:, None]
    rotation = so3_exp(phi)
    assert rotation.shape == (5000, 3, 3)
    np.testing.assert_allclose(rotation @ np.swapaxes(rotation, 1, 2), np.broadcast_to(np.eye(3), rotation.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(rotation), 1.0, atol=1e-14)
    np.testing.assert_allclose(so3_log(rotation), phi, atol=1e-9)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-5, 9.99e-5, 1.01e-4])
def test_small_angles_are_exact_to_rounding(angle):
    phi = np.array([0.6, -0.8, 0.0]) * angle
    rotation = so3_exp(phi)
    # First-order expansion plus the exact second-order term.
    k = hat(phi)
    np.testing.assert_allclose(rotation, np.eye(3) + k + 0.5 * k @ k, atol=1e-16)
    np.testing.assert_allclose(so3_log(rotation), phi, atol=1e-18, rtol=1e-9)


@pytest.mark.parametrize("gap", [0.0, 1e-9, 1e-6, 1e-3, 0.2, 0.7])
def test_near_pi_recovers_axis_and_sign(gap):
    axis = np.array([2.0, -1.0, 0.5])
    axis /= np.linalg.norm(axis)
    phi = axis * (np.pi - gap)
    got = so3_log(so3_exp(phi))
    if gap == 0.0:  # +axis*pi and -axis*pi are the same rotation
        got = got * np.sign(got @ axis)
    np.testing.assert_allclose(got, phi, atol=1e-8)
    np.testing.assert_allclose(so3_exp(got), so3_exp(phi), atol=1e-12)


def test_hat_vee_and_shape_errors():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-0.5, 0.25, 4.0])
    np.testing.assert_allclose(hat(a) @ b, np.cross(a, b))
    np.testing.assert_allclose(vee(hat(a)), a)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        so3_exp(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"3, 3"):
        so3_log(np.zeros((3, 4)))
