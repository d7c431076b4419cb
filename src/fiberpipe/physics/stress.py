"""Particle stress of a rigid-fibre suspension (thesis Sec. 2.15.4 and 3.2.3, Eqs. 2.127-2.131, 3.12-3.18).

Dimensionless stress sigma t_s / eta0, lengths in b, forces in F_s, for N fibres in a box of volume V* (b^3):

* Interparticle virial, -(1/V) sum_i r_i F_i (Eq. 2.128). Correction to the thesis: in a periodic box the sum
  must be taken over pairs with minimum-image separations, sum_i r_i F_i = -sum_pairs r_ij F_ij with
  r_ij = r_j - r_i and F_ij the force on i from j; absolute (wrapped) positions add spurious L F_ij terms for
  pairs across a boundary. In stress units the factor is 6 pi r_p (F_s b / (eta0 b^3 / t_s)).
* Slender-body stresslet with the particle's rotation rate (Eq. 2.131):
  4 pi r_p^3 / (3 ln(2 r_p) V*) sum_i [ G^T.pp + pp.G - pppp:G - (p p_dot + p_dot p) ], with
  G_ab = dU_b/dx_a the velocity-gradient tensor, so (G^T.pp)_ab = G_ka p_k p_b = ((p.nabla)U)_a p_b.
* Brownian stress. The thesis's code picks it up implicitly through p_dot = omega_n x p_(n+1), which depends on
  the order of operations and on dt (appendix_c_notes D26). Here the deterministic rotation rate enters the
  stresslet and the Brownian (entropic) part is the exact Kirkwood form sigma_B = 3 n k_B T (<pp> - delta/3).
  With k_B T t_s / eta0 = 8 pi l^3 Y^C D_R* (Eq. 2.62) this is 24 pi r_p^3 Y^C D_R* / V* sum_i (pp - delta/3).

Relative viscosity eta_r = 1 + sigma_xz / shear_rate*, N1 = sigma_xx - sigma_zz, N2 = sigma_zz - sigma_yy
(Eqs. 3.17-3.18), all in units of eta0 / t_s.
"""
from __future__ import annotations

import math

import numpy as np

COMPONENTS = ("xx", "xy", "xz", "yy", "yz", "zz")
_IDX = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


def to_components(tensor: np.ndarray) -> np.ndarray:
    """(…, 3, 3) -> (…, 6) in the order xx, xy, xz, yy, yz, zz (symmetrised)."""
    sym = 0.5 * (tensor + np.swapaxes(tensor, -1, -2))
    return np.stack([sym[..., a, b] for a, b in _IDX], axis=-1)


def virial_prefactor(aspect_ratio: float, volume: float) -> float:
    """6 pi r_p / V*: converts sum_pairs r_ij F_ij (b F_s) into eta0/t_s (Eq. 2.131)."""
    return 6.0 * math.pi * aspect_ratio / volume


def pair_virial(pair_separation: np.ndarray, pair_force: np.ndarray) -> np.ndarray:
    """sum_pairs r_ij F_ij (3, 3), summed strictly in pair order.

    A matrix product would sum in blocks whose boundaries move with the list length, so a superset Verlet list
    (extra pairs adding exact zeros) would change the last bits and a resumed run would not equal an
    uninterrupted one; bincount accumulates each component sequentially, like the force sums.
    """
    s = np.asarray(pair_separation, dtype=float)
    f = np.asarray(pair_force, dtype=float)
    terms = (s[:, :, None] * f[:, None, :]).reshape(-1, 9)
    component = np.broadcast_to(np.arange(9), terms.shape)
    return np.bincount(component.ravel(), weights=terms.ravel(), minlength=9).reshape(3, 3)


def virial_stress(pair_separation: np.ndarray, pair_force: np.ndarray, aspect_ratio: float, volume: float) -> np.ndarray:
    """(6 pi r_p / V*) sum_pairs r_ij F_ij  (3, 3): the interparticle part of Eq. 2.131 built from pairs."""
    return virial_prefactor(aspect_ratio, volume) * pair_virial(pair_separation, pair_force)


def stresslet_stress(p: np.ndarray, p_dot: np.ndarray, velocity_gradient: np.ndarray, aspect_ratio: float, volume: float) -> np.ndarray:
    """Slender-body stresslet sum of Eq. 2.131 (3, 3) for axes p and rates p_dot of shape (N, 3).

    ``velocity_gradient`` G has G[a, b] = dU_b / dx_a (so simple shear U = z e_x has G[2, 0] = shear rate).
    The bracket is G^T.pp + pp.G - pppp:G - (p p_dot + p_dot p), with (G^T.pp)_ab = G_ka p_k p_b.
    """
    G = np.asarray(velocity_gradient, dtype=float)
    Gt_p = p @ G  # (G^T p)_a = G_ka p_k = ((p . nabla) U)_a
    term1 = Gt_p[:, :, None] * p[:, None, :]
    term2 = p[:, :, None] * Gt_p[:, None, :]
    pGp = np.einsum("na,ab,nb->n", p, G, p)
    term3 = pGp[:, None, None] * p[:, :, None] * p[:, None, :]
    term4 = p[:, :, None] * p_dot[:, None, :] + p_dot[:, :, None] * p[:, None, :]
    bracket = np.sum(term1 + term2 - term3 - term4, axis=0)
    return 4.0 * math.pi * aspect_ratio**3 / (3.0 * math.log(2.0 * aspect_ratio) * volume) * bracket


def brownian_stress(p: np.ndarray, aspect_ratio: float, Y_C: float, rotational_diffusivity: float, volume: float) -> np.ndarray:
    """3 n k_B T sum (pp - delta/3) in units of eta0/t_s: 24 pi r_p^3 Y^C D_R* / V* sum_i (p_i p_i - delta/3)."""
    if rotational_diffusivity == 0.0:
        return np.zeros((3, 3))
    Q = np.einsum("na,nb->ab", p, p) - p.shape[0] * np.eye(3) / 3.0
    return 24.0 * math.pi * aspect_ratio**3 * Y_C * rotational_diffusivity / volume * Q


def relative_viscosity(stress_xz, shear_rate: float):
    """eta_r = 1 + sigma_p,xz / (eta0 shear rate) with sigma in eta0/t_s and shear_rate in 1/t_s."""
    return 1.0 + np.asarray(stress_xz) / shear_rate


def normal_stress_differences(components: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """N1 = sigma_xx - sigma_zz, N2 = sigma_zz - sigma_yy (Eqs. 3.17-3.18) from (..., 6) components."""
    c = np.asarray(components)
    return c[..., 0] - c[..., 5], c[..., 5] - c[..., 3]
