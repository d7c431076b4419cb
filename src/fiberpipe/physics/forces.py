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
