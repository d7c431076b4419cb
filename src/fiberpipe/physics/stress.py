"""Particle stress of a rigid-fiber suspension (thesis Sec. 2.15.4 and 3.2.3, Eqs. 2.127-2.131, 3.12-3.18).

Dimensionless stress sigma t_s / eta0, lengths in b, forces in F_s, for N fibers in a box of volume V* (b^3):

* Interparticle virial, -(1/V) sum_i r_i F_i (Eq. 2.128). Correction to the thesis: in a periodic box the sum
  must be taken over pairs with minimum-image separations, sum_i r_i F_i = -sum_pairs r_ij F_ij with
  r_ij = r_j - r_i and F_ij the force on i from j; absolute (wrapped) positions add spurious L F_ij terms for
  pairs across a boundary. In stress units the factor is 6 pi r_p (F_s b / (eta0 b^3 / t_s)).
Two forms of the hydrodynamic part (scene key ``stress``; docs/simulator.md derives both):

``thesis`` (the thesis's, kept for reproduction)
* Slender-body stresslet with the particle's rotation rate (Eq. 2.131):
  4 pi r_p^3 / (3 ln(2 r_p) V*) sum_i [ G^T.pp + pp.G - pppp:G - (p p_dot + p_dot p) ], with
  G_ab = dU_b/dx_a the velocity-gradient tensor, so (G^T.pp)_ab = G_ka p_k p_b = ((p.nabla)U)_a p_b.
* Brownian stress. The thesis's code picks it up implicitly through p_dot = omega_n x p_(n+1), which depends on
  the order of operations and on dt (docs/thesis_code.md, D26). Here the deterministic rotation rate enters the
  stresslet and the Brownian (entropic) part is the exact Kirkwood form sigma_B = 3 n k_B T (<pp> - delta/3).
  With k_B T t_s / eta0 = 8 pi l^3 Y^C D_R* (Eq. 2.62) this is 24 pi r_p^3 Y^C D_R* / V* sum_i (pp - delta/3).
  (The exact Brownian stress of a spheroid has a factor lambda = Y^H/Y^C: the ``thesis`` form omits it.)

``spheroid`` (consistent with the mobility: the same equivalent spheroid, semi-axes l and l/r_e)
* Stresslet of the spheroid rotating at its actual deterministic rate (Kim & Karrila 1991, Sec. 3.3, Table 3.4):
  S = (20/3) pi eta0 l^3 [X^M d0 + Y^M d1 + Z^M d2] : E + 4 pi eta0 l^3 Y^H [p (W.p - p_dot) + (W.p - p_dot) p],
  with E, W the rate-of-strain and vorticity tensors (W.p = Omega x p) and
  d0:E = 3/2 (pp - delta/3)(p.E.p), d1:E = p(E.p) + (E.p)p - 2 pp (p.E.p),
  d2:E = E + delta (p.E.p)/2 - p(E.p) - (E.p)p + pp (p.E.p)/2. In eta0/t_s: 4 pi r_p^3 / V* sum_i bracket_i with
  bracket = 5/3 [X^M d0 + Y^M d1 + Z^M d2]:E + Y^H [p (W.p - p_dot) + (W.p - p_dot) p].
* Brownian stress 3 n k_B T lambda (<pp> - delta/3) (Hinch & Leal 1972), lambda = Y^H / Y^C:
  24 pi r_p^3 Y^H D_R* / V* sum_i (pp - delta/3).

Relative viscosity eta_r = 1 + sigma_xz / shear_rate*, N1 = sigma_xx - sigma_zz, N2 = sigma_zz - sigma_yy
(Eqs. 3.17-3.18), all in units of eta0 / t_s.
"""
from __future__ import annotations

import math

import numpy as np

STRESS_FORMS = ("thesis", "spheroid")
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


def thesis_stresslet_bracket(p: np.ndarray, p_dot: np.ndarray, velocity_gradient: np.ndarray) -> np.ndarray:
    """sum_i [G^T.pp + pp.G - pppp:G - (p p_dot + p_dot p)] (3, 3) of Eq. 2.131 for axes p and rates p_dot (N, 3).

    ``velocity_gradient`` G has G[a, b] = dU_b / dx_a (so simple shear U = z e_x has G[2, 0] = shear rate);
    (G^T.pp)_ab = G_ka p_k p_b.
    """
    G = np.asarray(velocity_gradient, dtype=float)
    Gt_p = p @ G  # (G^T p)_a = G_ka p_k = ((p . nabla) U)_a
    term1 = Gt_p[:, :, None] * p[:, None, :]
    term2 = p[:, :, None] * Gt_p[:, None, :]
    pGp = np.einsum("na,ab,nb->n", p, G, p)
    term3 = pGp[:, None, None] * p[:, :, None] * p[:, None, :]
    term4 = p[:, :, None] * p_dot[:, None, :] + p_dot[:, :, None] * p[:, None, :]
    return np.sum(term1 + term2 - term3 - term4, axis=0)


def spheroid_stresslet_bracket(p: np.ndarray, p_dot: np.ndarray, velocity_gradient: np.ndarray, res) -> np.ndarray:
    """sum_i 5/3 [X^M d0 + Y^M d1 + Z^M d2]:E + Y^H [p (W.p - p_dot) + (W.p - p_dot) p]  (3, 3); module docstring.

    ``res`` holds X_M, Y_M, Z_M, Y_H (physics.resistance); G as in thesis_stresslet_bracket, so that
    E = (G + G^T)/2 and W.p = p.(G - G^T)/2 = Omega x p.
    """
    G = np.asarray(velocity_gradient, dtype=float)
    E = 0.5 * (G + G.T)
    Ep = p @ E
    Wp = p @ (0.5 * (G - G.T))
    pEp = np.sum(p * Ep, axis=-1)
    pp = p[:, :, None] * p[:, None, :]
    sym = p[:, :, None] * Ep[:, None, :] + Ep[:, :, None] * p[:, None, :]
    eye = np.eye(3)
    d0 = 1.5 * (pp - eye / 3.0) * pEp[:, None, None]
    d1 = sym - 2.0 * pp * pEp[:, None, None]
    d2 = E + 0.5 * eye * pEp[:, None, None] - sym + 0.5 * pp * pEp[:, None, None]
    slip = Wp - p_dot
    rot = p[:, :, None] * slip[:, None, :] + slip[:, :, None] * p[:, None, :]
    per_fiber = (5.0 / 3.0) * (res.X_M * d0 + res.Y_M * d1 + res.Z_M * d2) + res.Y_H * rot
    return np.sum(per_fiber, axis=0)


def stresslet_prefactor(form: str, aspect_ratio: float, volume: float) -> float:
    """Converts the bracket sum into eta0/t_s: 4 pi r_p^3/(3 ln(2 r_p) V*) (thesis) or 4 pi r_p^3/V* (spheroid)."""
    if form == "thesis":
        return 4.0 * math.pi * aspect_ratio**3 / (3.0 * math.log(2.0 * aspect_ratio) * volume)
    if form == "spheroid":
        return 4.0 * math.pi * aspect_ratio**3 / volume
    raise ValueError(f"stress form must be one of {STRESS_FORMS}, got {form!r}")


def stresslet_stress(p: np.ndarray, p_dot: np.ndarray, velocity_gradient: np.ndarray, aspect_ratio: float, volume: float,
                     form: str = "thesis", res=None) -> np.ndarray:
    """Stresslet part of the particle stress (3, 3) in eta0/t_s: prefactor x bracket sum of the chosen form."""
    if form == "spheroid":
        bracket = spheroid_stresslet_bracket(p, p_dot, velocity_gradient, res)
    else:
        bracket = thesis_stresslet_bracket(p, p_dot, velocity_gradient)
    return stresslet_prefactor(form, aspect_ratio, volume) * bracket


def brownian_coefficient(form: str, res) -> float:
    """Y^C (thesis: 3 n kT (<pp> - delta/3)) or Y^H = lambda Y^C (spheroid: 3 n kT lambda (<pp> - delta/3))."""
    if form == "thesis":
        return res.Y_C
    if form == "spheroid":
        return res.Y_H
    raise ValueError(f"stress form must be one of {STRESS_FORMS}, got {form!r}")


def brownian_stress_from_sum(pp_sum: np.ndarray, n_fibers: int, aspect_ratio: float, coefficient: float,
                             rotational_diffusivity, volume) -> np.ndarray:
    """24 pi r_p^3 c D_R* / V* (sum_i p_i p_i - N delta/3) from the orientation sum (3, 3); c = brownian_coefficient.
    Batched: pp_sum (..., 3, 3) with rotational_diffusivity and volume of shape (...) (the records of a batch at
    once); exactly zero where D_R* = 0."""
    d_r = np.asarray(rotational_diffusivity, dtype=float)
    Q = np.asarray(pp_sum) - n_fibers * np.eye(3) / 3.0
    scale = (24.0 * math.pi * aspect_ratio**3 * coefficient * d_r / np.asarray(volume, dtype=float))[..., None, None]
    return np.where((d_r == 0.0)[..., None, None], 0.0, scale * Q)


def brownian_stress(p: np.ndarray, aspect_ratio: float, coefficient: float, rotational_diffusivity: float, volume: float) -> np.ndarray:
    """3 n k_B T (c/Y^C) sum (pp - delta/3) in eta0/t_s: 24 pi r_p^3 c D_R* / V* sum_i (p_i p_i - delta/3)."""
    pp_sum = np.einsum("na,nb->ab", p, p)
    return brownian_stress_from_sum(pp_sum, p.shape[0], aspect_ratio, coefficient, rotational_diffusivity, volume)


def torque_free_spheroid_stress(m2: np.ndarray, m4: np.ndarray, velocity_gradient: np.ndarray, res,
                                rotational_diffusivity: float) -> np.ndarray:
    """Mean particle stress of torque-free Brownian spheroids per fiber, in units of 4 pi eta0 l^3 / t_s (3, 3).

    From the orientation moments m2 = <pp> (3, 3) and m4 = <pppp> (3, 3, 3, 3) alone (dilute theory, no
    interactions): the ``spheroid`` stresslet with the Jeffery rate p_dot = W.p + lambda (E.p - pp.E.p), which
    makes the rotation term -lambda Y^H d1:E, plus the Brownian stress 6 lambda Y^C D_R* (<pp> - delta/3)
    (= 3 kT lambda (<pp> - delta/3) / (4 pi eta0 l^3), kT = 8 pi eta0 l^3 Y^C D_R*). Multiply by
    4 pi r_p^3 N / V* for eta0/t_s.
    """
    G = np.asarray(velocity_gradient, dtype=float)
    E = 0.5 * (G + G.T)
    lam = res.Y_H / res.Y_C
    eye = np.eye(3)
    m4E = np.einsum("abkl,kl->ab", m4, E)  # <pp (p.E.p)>
    m3E = np.einsum("ak,kb->ab", m2, E)  # <p (E.p)> = <pp>.E
    sym = m3E + m3E.T
    trE = np.einsum("ab,ab->", m2, E)  # <p.E.p>
    d0 = 1.5 * (m4E - eye * trE / 3.0)
    d1 = sym - 2.0 * m4E
    d2 = E + 0.5 * eye * trE - sym + 0.5 * m4E
    hydro = (5.0 / 3.0) * (res.X_M * d0 + res.Z_M * d2) + ((5.0 / 3.0) * res.Y_M - lam * res.Y_H) * d1
    return hydro + 6.0 * lam * res.Y_C * rotational_diffusivity * (m2 - eye / 3.0)


def zero_shear_intrinsic_viscosity(form: str, aspect_ratio: float, res) -> float:
    """k_0 = lim_{Pe -> 0} (eta_r - 1) / (n l^3) of dilute torque-free Brownian spheroids with stress form ``form``.

    At first order in Pe the orientations are isotropic in every term linear in E (<pppp> = (dd + dd + dd)/15,
    so <pppp>:E = 2E/15) and <pp> = I/3 + lambda E/(15 D_R) in the Brownian term (tests/test_dilute_theory.py
    checks <p_x p_z> = lambda Pe/30). With the Jeffery rate p_dot = W.p + lambda (E.p - pp.E.p):

    * ``thesis`` (Eq. 2.131 with 3 n kT (<pp> - I/3)): the bracket averages to (4/15 - lambda/5) times the shear
      rate, the Brownian stress to n kT lambda/(10 D_R), i.e. with kT = 8 pi eta0 l^3 Y^C D_R (Eq. 2.62)
          k_0 = 4 pi (4/15 - lambda/5) / (3 ln(2 r_p)) + (4 pi/5) lambda Y^C;
    * ``spheroid``: the rotation term -lambda Y^H (2/5) E and the Brownian 3 n kT lambda lambda E/(15 D_R) cancel,
          k_0 = (2 pi/3) (X^M + 2 Y^M + 2 Z^M),
      Simha's [eta] = k_0 r_e^2 (3/(4 pi)) per spheroid volume fraction.

    eta_r = 1 + k_0 n l^3 to first order in the concentration (dilute_zero_shear_viscosity).
    """
    lam = res.Y_H / res.Y_C
    if form == "thesis":
        return 4.0 * math.pi * (4.0 / 15.0 - lam / 5.0) / (3.0 * math.log(2.0 * aspect_ratio)) + 0.8 * math.pi * lam * res.Y_C
    if form == "spheroid":
        return 2.0 * math.pi / 3.0 * (res.X_M + 2.0 * res.Y_M + 2.0 * res.Z_M)
    raise ValueError(f"stress form must be one of {STRESS_FORMS}, got {form!r}")


def dilute_zero_shear_viscosity(form: str, aspect_ratio: float, volume_fraction: float, res) -> float:
    """eta_r = 1 + k_0 n l^3 at Pe -> 0, first order in concentration: n l^3 = Phi r_p^3 / v_fib with Phi the
    spherocylinders' volume fraction and v_fib = 2 pi r_p + 4 pi/3 (b^3) as in the scene (Eq. 2.121)."""
    n_l3 = volume_fraction * aspect_ratio**3 / (2.0 * math.pi * aspect_ratio + 4.0 * math.pi / 3.0)
    return 1.0 + zero_shear_intrinsic_viscosity(form, aspect_ratio, res) * n_l3


def relative_viscosity(stress_xz, shear_rate: float):
    """eta_r = 1 + sigma_p,xz / (eta0 shear rate) with sigma in eta0/t_s and shear_rate in 1/t_s."""
    return 1.0 + np.asarray(stress_xz) / shear_rate


def normal_stress_differences(components: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """N1 = sigma_xx - sigma_zz, N2 = sigma_zz - sigma_yy (Eqs. 3.17-3.18) from (..., 6) components."""
    c = np.asarray(components)
    return c[..., 0] - c[..., 5], c[..., 5] - c[..., 3]
