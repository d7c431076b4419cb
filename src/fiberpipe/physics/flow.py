"""Simple shear and the rigid-fiber kinematics in it (thesis Eqs. 2.66-2.72).

U = shear_rate z e_x (x flow, y vorticity, z gradient), Omega = (0, shear_rate/2, 0),
E = shear_rate/2 (e_x e_z + e_z e_x), velocity gradient G[a, b] = dU_b/dx_a with G[2, 0] = shear_rate.
"""
from __future__ import annotations

import numpy as np


def velocity_gradient(shear_rate: float) -> np.ndarray:
    G = np.zeros((3, 3))
    G[2, 0] = shear_rate
    return G


def ambient_velocity(position: np.ndarray, shear_rate: float) -> np.ndarray:
    """U(r) = shear_rate z e_x (Eq. 2.70)."""
    u = np.zeros_like(position)
    u[..., 0] = shear_rate * position[..., 2]
    return u


def jeffery_angular_velocity(p: np.ndarray, shear_rate: float, shape_factor: float) -> np.ndarray:
    """Omega - lambda (E.p) x p = Omega + lambda p x (E.p), the flow terms of Eq. 2.67 (lambda = Y^H/Y^C).

    Then p_dot = omega x p = W.p + lambda (E.p - (p.E.p) p): Jeffery's equation for a spheroid.
    """
    Ep = np.zeros_like(p)
    Ep[..., 0] = 0.5 * shear_rate * p[..., 2]
    Ep[..., 2] = 0.5 * shear_rate * p[..., 0]
    omega = shape_factor * np.cross(p, Ep)
    omega[..., 1] += 0.5 * shear_rate
    return omega
