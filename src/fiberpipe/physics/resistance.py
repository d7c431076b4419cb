"""Resistance functions of the equivalent prolate spheroid and the tensors built from them.

Thesis Sec. 2.4, Eqs. 2.10-2.18 and Eq. 2.38; the stresslet functions X^M, Y^M, Z^M (not in the thesis) are those
of Kim & Karrila, "Microhydrodynamics" (1991), Table 3.4, in the same eccentricity and normalisation (S in units of
(20/3) pi eta0 l^3 E), used by the ``stress: spheroid`` form of physics/stress.py.

Correction to the thesis: Sec. 2.4 writes the eccentricity as e = (1 - r_e^2)^(1/2), which is imaginary for a
prolate body (r_e > 1). The correct value, used here and in the thesis's own code, is e = sqrt(1 - 1/r_e^2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EQUIVALENT_ASPECT_FRACTION = 0.7
"""r_e / r_p: the spheroid with r_e = 0.7 r_p has the Jeffery period of the spherocylinder (Sec. 2.4)."""


@dataclass(frozen=True)
class ResistanceFunctions:
    """Scalar resistance functions X^A, Y^A, X^C, Y^C, Y^H (Eqs. 2.13-2.17) and X^M, Y^M, Z^M of a prolate spheroid.

    A* = Y^A delta + (X^A - Y^A) pp in units of 6 pi eta0 l;  C* likewise in units of 8 pi eta0 l^3;
    M = X^M d0 + Y^M d1 + Z^M d2 (Kim & Karrila Sec. 3.3, Table 3.4) in units of (20/3) pi eta0 l^3.
    All are 1 for a sphere except Y^H (0).
    """

    equivalent_aspect_ratio: float
    X_A: float
    Y_A: float
    X_C: float
    Y_C: float
    Y_H: float
    X_M: float
    Y_M: float
    Z_M: float

    @property
    def jeffery_shape_factor(self) -> float:
        """lambda = Y^H / Y^C = (r_e^2 - 1)/(r_e^2 + 1), the factor of the strain term in Eq. 2.67."""
        return self.Y_H / self.Y_C

    @property
    def jeffery_period(self) -> float:
        """Jeffery orbit period in units of 1/shear-rate: T = 2 pi (r_e + 1/r_e)."""
        r_e = self.equivalent_aspect_ratio
        return 2.0 * np.pi * (r_e + 1.0 / r_e)


def eccentricity(equivalent_aspect_ratio: float) -> float:
    """e = sqrt(1 - 1/r_e^2) (the thesis's Sec. 2.4 misprints it as sqrt(1 - r_e^2))."""
    r_e = float(equivalent_aspect_ratio)
    if r_e <= 1.0:
        raise ValueError(f"equivalent aspect ratio must exceed 1 for a prolate spheroid, got {r_e}")
    return float(np.sqrt(1.0 - 1.0 / r_e**2))


def resistance_functions(aspect_ratio: float, fraction: float = EQUIVALENT_ASPECT_FRACTION) -> ResistanceFunctions:
    """Eqs. 2.13-2.18 for a (segment) aspect ratio r_p = l/b, with r_e = fraction * r_p."""
    r_e = fraction * float(aspect_ratio)
    e = eccentricity(r_e)
    E = np.log((1.0 + e) / (1.0 - e))  # Eq. 2.18
    common = -2.0 * e + (1.0 + e**2) * E
    X_A = (8.0 / 3.0) * e**3 / common  # Eq. 2.13
    Y_A = (16.0 / 3.0) * e**3 / (2.0 * e + (3.0 * e**2 - 1.0) * E)  # Eq. 2.14
    X_C = (4.0 / 3.0) * e**3 * (1.0 - e**2) / (2.0 * e - (1.0 - e**2) * E)  # Eq. 2.15
    Y_C = (4.0 / 3.0) * e**3 * (2.0 - e**2) / common  # Eq. 2.16
    Y_H = (4.0 / 3.0) * e**5 / common  # Eq. 2.17
    # Kim & Karrila Table 3.4 (stresslet of a spheroid held fixed in a pure strain)
    X_M = (8.0 / 15.0) * e**5 / ((3.0 - e**2) * E - 6.0 * e)
    Y_M = (4.0 / 5.0) * e**5 * (2.0 * e * (1.0 - 2.0 * e**2) - (1.0 - e**2) * E) / (
        (2.0 * e * (2.0 * e**2 - 3.0) + 3.0 * (1.0 - e**2) * E) * common)
    Z_M = (16.0 / 5.0) * e**5 * (1.0 - e**2) / (3.0 * (1.0 - e**2) ** 2 * E - 2.0 * e * (3.0 - 5.0 * e**2))
    return ResistanceFunctions(r_e, float(X_A), float(Y_A), float(X_C), float(Y_C), float(Y_H), float(X_M), float(Y_M), float(Z_M))


def transversely_isotropic(perpendicular: float, parallel: float, p: np.ndarray) -> np.ndarray:
    """M = a delta + (b - a) pp for unit vectors p of shape (..., 3); returns (..., 3, 3).

    With (a, b) = (Y^p, X^p) this is Eq. 2.38: any power of a tensor that is diagonal in the body frame.
    """
    eye = np.eye(3)
    return perpendicular * eye + (parallel - perpendicular) * p[..., :, None] * p[..., None, :]


def apply_transversely_isotropic(perpendicular: float, parallel: float, p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(a delta + (b - a) pp) . v without forming the matrix (Eq. 2.38 applied to a vector)."""
    pv = np.sum(p * v, axis=-1, keepdims=True)
    return perpendicular * v + (parallel - perpendicular) * pv * p


def short_time_diffusivities(aspect_ratio: float, rotational_diffusivity: float = 1.0) -> dict[str, float]:
    """Isolated-fiber D_par0, D_perp0, D_T0 (b^2/t_s) and D_R0 (1/t_s) for D_R* = D_R t_s: Stokes-Einstein with the
    resistance functions, D = k_B T / resistance, and k_B T t_s / (8 pi eta0 l^3) = Y^C D_R* (Eq. 2.62)."""
    rf = resistance_functions(aspect_ratio)
    rp2 = float(aspect_ratio) ** 2
    d_par = 4.0 / 3.0 * rp2 * rf.Y_C / rf.X_A * rotational_diffusivity
    d_perp = 4.0 / 3.0 * rp2 * rf.Y_C / rf.Y_A * rotational_diffusivity
    return {
        "D_par0": d_par,
        "D_perp0": d_perp,
        "D_T0": (d_par + 2.0 * d_perp) / 3.0,
        "D_R0": float(rotational_diffusivity),
    }
