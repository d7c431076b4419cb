"""Euler parameters (unit quaternions) and the fiber frame (thesis Sec. 2.10, Eqs. 2.35-2.47).

R (Eq. 2.41) maps lab vectors to the body frame; its rows are the body axes x_hat, y_hat and the fiber axis p
in lab coordinates. The rate q_dot = 1/2 W(q)^T omega (Eqs. 2.46-2.47) takes omega in the lab frame; it is the
same vector as the body-frame route of the thesis's code (omega_b = R omega), checked by
tests/test_quaternion.py against p_dot = omega x p.
"""
from __future__ import annotations

import numpy as np


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """R(q) of Eq. 2.41 for q of shape (..., 4); returns (..., 3, 3)."""
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    R[..., 0, 1] = 2 * (q1 * q2 + q0 * q3)
    R[..., 0, 2] = 2 * (q1 * q3 - q0 * q2)
    R[..., 1, 0] = 2 * (q1 * q2 - q0 * q3)
    R[..., 1, 1] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    R[..., 1, 2] = 2 * (q2 * q3 + q0 * q1)
    R[..., 2, :] = axis(q)
    return R


def axis(q: np.ndarray) -> np.ndarray:
    """The fiber axis p: third row of R (Eq. 2.41), renormalised against round-off."""
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    p = np.stack([2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3], axis=-1)
    return p / np.linalg.norm(p, axis=-1, keepdims=True)


def rate(q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """q_dot = 1/2 W(q)^T omega with W of Eq. 2.47; omega (..., 3) in the lab frame."""
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    wx, wy, wz = np.moveaxis(omega, -1, 0)
    return 0.5 * np.stack(
        [
            -q1 * wx - q2 * wy - q3 * wz,
            q0 * wx + q3 * wy - q2 * wz,
            -q3 * wx + q0 * wy + q1 * wz,
            q2 * wx - q1 * wy + q0 * wz,
        ],
        axis=-1,
    )


def normalise(q: np.ndarray) -> np.ndarray:
    """Project back onto |q| = 1 (Eq. 2.40) after an integration step."""
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def from_axis(p: np.ndarray) -> np.ndarray:
    """A unit quaternion whose fiber axis is p: the shortest rotation taking e_z to p, about k = e_z x p.

    With R of Eq. 2.41, q = (cos(a/2), sin(a/2) k_hat) with a = angle(e_z, p) gives axis(q) = p; for
    p = -e_z any perpendicular k works and e_x is used.
    """
    p = np.asarray(p, dtype=float)
    p = p / np.linalg.norm(p, axis=-1, keepdims=True)
    k = np.cross(np.array([0.0, 0.0, 1.0]), p)
    s = np.linalg.norm(k, axis=-1, keepdims=True)
    half = 0.5 * np.arctan2(s, p[..., 2:3])
    k_unit = np.where(s > 1e-12, k / np.maximum(s, 1e-300), np.array([1.0, 0.0, 0.0]))
    return np.concatenate([np.cos(half), np.sin(half) * k_unit], axis=-1)
