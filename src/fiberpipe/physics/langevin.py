"""Exact one-step update of an Ornstein-Uhlenbeck velocity and its displacement (inertial model, appendix A).

For each body axis k of a fiber with mass m (or moment of inertia I) and drag A_k (or C_k), the Langevin
equation m dv = [A_k (v_target - v)] dt + sqrt(2 k_B T A_k) dW has, over a step dt with the orientation and the
target velocity frozen (gamma = A_k/m, c = exp(-gamma dt)),

    v(t+dt) - v_t = (v - v_t) c + sigma_v xi_1
    x(t+dt) - x   = v_t dt + (v - v_t)(1 - c)/gamma + sigma_xv/sigma_v xi_1 + sqrt(sigma_x^2 - sigma_xv^2/sigma_v^2) xi_2

with sigma_v^2 = (kT/m)(1 - c^2), sigma_x^2 = kT/(m gamma^2) (2 gamma dt - 3 + 4c - c^2),
sigma_xv = kT/(m gamma) (1 - c)^2 (Gillespie 1996). Unlike the explicit scheme of Eqs. A.11-A.14 it is stable for
any dt and tends to the inertialess Brownian step (displacement variance 2 kT/A_k dt) as m -> 0, which is what
lets one scene span m* = 1e-6 ... 1e2 (Fig. A.1).
"""
from __future__ import annotations

import numpy as np


def ou_coefficients(drag: np.ndarray, inertia: float, kT: float, dt: float):
    """Per-axis (c, drift_factor, sigma_v, a, b): v' = v_t + (v-v_t) c + sigma_v xi1, dx = v_t dt + (v-v_t) drift + a xi1 + b xi2."""
    drag = np.asarray(drag, dtype=float)
    gamma = drag / inertia
    gdt = gamma * dt
    c = np.exp(-gdt)
    one_minus_c = -np.expm1(-gdt)
    drift = one_minus_c / gamma
    var_v = kT / inertia * (1.0 - c * c)
    # 2 g dt - 3 + 4c - c^2 loses all digits for small g dt: use its series 2/3 (g dt)^3 - 1/2 (g dt)^4 + ...
    poly = np.where(gdt > 1e-3, 2.0 * gdt - 3.0 + 4.0 * c - c * c, (2.0 / 3.0) * gdt**3 - 0.5 * gdt**4 + (7.0 / 30.0) * gdt**5)
    var_x = kT / (inertia * gamma * gamma) * poly
    cov = kT / (inertia * gamma) * one_minus_c**2
    sigma_v = np.sqrt(var_v)
    a = np.where(sigma_v > 0, cov / np.where(sigma_v > 0, sigma_v, 1.0), 0.0)
    b = np.sqrt(np.maximum(var_x - a * a, 0.0))
    return c, drift, sigma_v, a, b


def moments_of_inertia(mass: float, aspect_ratio: float) -> tuple[float, float]:
    """(I_perp*, I_par*) in 8 pi eta0 l^3 t_s of a spherocylinder of reduced mass m* (Eqs. A.5, A.8):
    I_xx = m (4 l^2 + 3 b^2)/12 -> m* (4 r_p^2 + 3)/(16 r_p^2); I_zz = m b^2/2 -> 3 m*/(8 r_p^2)."""
    rp2 = aspect_ratio**2
    return mass * (4.0 * rp2 + 3.0) / (16.0 * rp2), 3.0 * mass / (8.0 * rp2)


def relaxation_times(mass: float, aspect_ratio: float) -> dict[str, float]:
    """Momentum relaxation times (in t_s) of a free fiber: m*/X^A, m*/Y^A (translation along / across the axis)
    and I_perp*/Y^C (tumbling), from the drags of Eqs. A.9-A.10; all 0 without inertia."""
    from .resistance import resistance_functions

    res = resistance_functions(aspect_ratio)
    i_perp, _ = moments_of_inertia(mass, aspect_ratio)
    return {"par": mass / res.X_A, "perp": mass / res.Y_A, "rot": i_perp / res.Y_C}


def ballistic_time(t: np.ndarray, tau: float) -> np.ndarray:
    """t - tau (1 - exp(-t/tau)): the mean-square displacement of an Ornstein-Uhlenbeck velocity is 2 D times this
    (per axis; Langevin 1908). It is ~ t^2/(2 tau) for t << tau and t - tau for t >> tau: the long-time D is that of
    the inertialess model, reached only after a few tau."""
    t = np.asarray(t, dtype=float)
    if tau <= 0:
        return t
    return t + tau * np.expm1(-t / tau)
