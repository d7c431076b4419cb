"""Normal contact force between spherocylinders and its torque (thesis Sec. 2.6, Eqs. 2.24 and 2.28).

Force on i from j:  F_ij = -(F_rep exp(-a_rep h) - F_att exp(-a_att h^2)) n_ij,  n_ij from i to j,
h = g - 2 the surface separation in units of b (Eq. 2.28); applied only for h < h_cut. The moment arm is
G_ij = u p_i + (g/2) n_ij (Eq. 2.24); since n x n = 0 the torque is u p_i x F_ij.

Units: forces in F_s = 6 pi eta0 b l / t_s, torques from moment arms in b, i.e. in b F_s; multiply by
contact_torque_factor (= 3/(4 r_p^2), the factor of Eq. 2.67) to get T_s = 8 pi eta0 l^3 / t_s.

``a_att`` multiplies h^2, so its unit is 1/b^2 (the thesis writes 1/b). Eq. 2.28's attraction is used as
written (Ch. 3 form); the constant-below-contact form of Eq. 4.4 belongs to the flexible model.
"""
from __future__ import annotations

import numpy as np

from .resistance import apply_transversely_isotropic

CONTACT_CUTOFF = 0.66
"""h_cut of Eq. 2.28 in b: the thesis's contact cut-off (the scenes' default, the analyses' contact distance)."""


def normal_force_magnitude(h: np.ndarray, f_rep: float, a_rep: float, f_att: float = 0.0, a_att: float = 0.0) -> np.ndarray:
    """f(h) = F_rep exp(-a_rep h) - F_att exp(-a_att h^2) (> 0 repulsive), Eq. 2.28."""
    f = f_rep * np.exp(-a_rep * h)
    if f_att:
        f = f - f_att * np.exp(-a_att * h * h)
    return f


def contact_torque_factor(aspect_ratio: float) -> float:
    """b F_s / T_s = 3 / (4 r_p^2) with r_p = l/b (Eq. 2.67)."""
    return 3.0 / (4.0 * aspect_ratio**2)


# ---- the contact law's own flow: the `split` integrator (engine/integrator.py, docs/simulator.md) ----------------------
def exact_gap_flow(h0: np.ndarray, t, f_rep: float, a_rep: float, mobility) -> np.ndarray:
    """Gap h(t) of one pair pushed apart by the repulsion of Eq. 2.28 alone at a fixed normal mobility M.

    dh/dt = M f_rep e^(-a_rep h) gives d(e^(a_rep h))/dt = a_rep M f_rep, so e^(a_rep h(t)) = e^(a_rep h0) + a_rep M f_rep t,
    i.e. h(t) = h0 + log1p(a_rep M f_rep e^(-a_rep h0) t) / a_rep: monotone, and finite for every t and h0.
    """
    return h0 + np.log1p(a_rep * mobility * f_rep * t * np.exp(-a_rep * h0)) / a_rep


def step_mean_repulsion(h: np.ndarray, f_rep: float, a_rep: float, mobility: np.ndarray, dt: float) -> np.ndarray:
    """The repulsion of Eq. 2.28 averaged over one step dt of its exact single-pair flow (exact_gap_flow):
    (h(dt) - h)/(M dt) = f e^(-a h) log1p(x)/x with x = a M dt f e^(-a h) the step's contact stiffness number.

    -> f e^(-a h) (1 - x/2 + ...) for a soft contact (x -> 0), ~ ln(x)/(a M dt) for a stiff one: the gap opens by
    at most what the exact flow opens it. The kernels (kernels/rigid.cu relaxed_force_magnitude) use the same
    operations in the same order.
    """
    f = f_rep * np.exp(-a_rep * h)
    x = a_rep * mobility * dt * f
    ratio = np.where(x > 0.0, np.log1p(x) / np.where(x > 0.0, x, 1.0), 1.0)
    return f * ratio


def stiffness_fraction(h: np.ndarray, f_rep: float, a_rep: float, mobility: np.ndarray, dt: float) -> np.ndarray:
    """x/(1 + x), x = a M dt f e^(-a h) (step_mean_repulsion): 0 for a contact soft on the step's scale, -> 1 for a
    stiff one (the fraction of the gap's deviation that one step of the exact flow removes)."""
    x = a_rep * mobility * dt * (f_rep * np.exp(-a_rep * h))
    return x / (1.0 + x)


def relaxed_force_magnitude(h: np.ndarray, f_rep: float, a_rep: float, f_att: float, a_att: float, mobility: np.ndarray,
                            dt: float) -> np.ndarray:
    """normal_force_magnitude with the repulsion replaced by its step mean (step_mean_repulsion); the attraction,
    soft, as it is."""
    f = step_mean_repulsion(h, f_rep, a_rep, mobility, dt)
    if f_att:
        f = f - f_att * np.exp(-a_att * h * h)
    return f


def contact_normal_mobility(p: np.ndarray, lever: np.ndarray, normal: np.ndarray, trans_mobility: tuple[float, float],
                            rot_mobility: tuple[float, float], torque_factor: float) -> np.ndarray:
    """Normal velocity of a fiber's contact point per unit normal force there, b/t_s per F_s.

    A force f n at the point lever*p moves the centre by A*^-1 f n and turns the fiber by C*^-1 (torque_factor f
    w), w = lever p x n (Eqs. 2.66-2.67), so the point's velocity along n is f (n.A*^-1.n + torque_factor w.C*^-1.w).
    ``trans_mobility``, ``rot_mobility``: (perpendicular, parallel) coefficients as RigidModel holds them.
    """
    w = np.cross(lever[:, None] * p, normal)
    trans = np.sum(normal * apply_transversely_isotropic(*trans_mobility, p, normal), axis=-1)
    rot = np.sum(w * apply_transversely_isotropic(*rot_mobility, p, w), axis=-1)
    return trans + torque_factor * rot
