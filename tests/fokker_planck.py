"""Steady orientation distribution of a Brownian spheroid in simple shear: spherical-harmonic Galerkin solve.

Independent reference for the dilute-theory tests (tests/test_dilute_theory.py); nothing here is used by the package.
Time in 1/shear rate, U = z e_x (x flow, y vorticity, z gradient), D = D_R/shear rate = 1/Pe. The axis moves as
    p_dot = W.p + lambda (E.p - p (p.E.p)) = w(p) x p,   w(p) = Omega + lambda p x (E.p)
(Jeffery), so p_dot . grad f = w . (p x grad f) = i w . (L f) with the angular-momentum operator L = -i p x grad,
whose action on Y_lm is exact (L_z Y_lm = m Y_lm, L_+- Y_lm = sqrt((l -+ m)(l +- m + 1)) Y_l,m+-1; Condon-Shortley
phase, as scipy's sph_harm_y). The Fokker-Planck equation d psi/dt = -div(p_dot psi) + D lap psi, projected on
conj(Y_j) (integration by parts on the sphere), gives for psi = sum_k c_k Y_k
    dc_j/dt = sum_k [ int Y_k conj(p_dot . grad Y_j) dOmega ] c_k - D l_j (l_j + 1) c_j,
solved for the steady state with c_00 = 1/sqrt(4 pi) (normalisation). psi(p) = psi(-p) and the flow keeps l even,
so only even l enter. The integrals are evaluated exactly by Gauss-Legendre x uniform-azimuth quadrature (the
integrand is a polynomial of degree <= 2 l_max + 2 on the sphere).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
try:
    from scipy.special import sph_harm_y
except ImportError:  # scipy < 1.15 (pyproject allows >= 1.10): the older name, arguments (m, l, azimuth, polar)
    from scipy.special import sph_harm

    def sph_harm_y(l, m, theta, phi):
        return sph_harm(m, l, phi, theta)

STRAIN = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])  # E for unit shear rate
VORTICITY = np.array([0.0, 0.5, 0.0])  # Omega = curl(U)/2


@dataclass
class Steady:
    m2: np.ndarray  # <p_a p_b>
    m4: np.ndarray  # <p_a p_b p_c p_d>
    psi: np.ndarray  # on the quadrature grid
    axes: np.ndarray  # (3, n_theta, n_phi) unit vectors of the grid
    weights: np.ndarray  # (n_theta, n_phi) quadrature weights (sum 4 pi)
    basis: list  # (l, m) of the coefficients
    coefficients: np.ndarray

    def density(self, p: np.ndarray) -> np.ndarray:
        """psi at unit vectors p (n, 3)."""
        theta = np.arccos(np.clip(p[:, 2], -1.0, 1.0))
        phi = np.arctan2(p[:, 1], p[:, 0])
        return np.real(sum(c * sph_harm_y(l, m, theta, phi) for (l, m), c in zip(self.basis, self.coefficients)))


def _grid(l_max: int):
    n_t, n_p = l_max + 3, 2 * l_max + 6
    x, wx = np.polynomial.legendre.leggauss(n_t)
    theta = np.arccos(x)
    phi = 2.0 * np.pi * np.arange(n_p) / n_p
    T, P = np.meshgrid(theta, phi, indexing="ij")
    axes = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)])
    return T, P, axes, wx[:, None] * np.full(n_p, 2.0 * np.pi / n_p)[None, :]


def steady_state(shape_factor: float, peclet: float, l_max: int = 24) -> Steady:
    """Steady psi and its second and fourth moments for lambda = ``shape_factor`` at Pe = shear rate / D_R."""
    T, P, axes, W = _grid(l_max)
    basis = [(l, m) for l in range(0, l_max + 1, 2) for m in range(-l, l + 1)]
    Y = {lm: sph_harm_y(lm[0], lm[1], T, P) for lm in basis}
    zero = np.zeros_like(T, dtype=complex)

    def y(l, m):
        return Y[(l, m)] if abs(m) <= l else zero

    # w(p) = Omega + lambda p x (E.p) on the grid
    Ep = np.einsum("ab,bij->aij", STRAIN, axes)
    w = VORTICITY[:, None, None] + shape_factor * np.cross(axes, Ep, axis=0)
    Yk = np.array([Y[lm] for lm in basis]).reshape(len(basis), -1)
    drift = np.empty_like(Yk)
    for j, (l, m) in enumerate(basis):
        lp = np.sqrt((l - m) * (l + m + 1.0)) * y(l, m + 1)
        lm_ = np.sqrt((l + m) * (l - m + 1.0)) * y(l, m - 1)
        Lx, Ly, Lz = 0.5 * (lp + lm_), (lp - lm_) / 2j, m * Y[(l, m)]
        drift[j] = (1j * (w[0] * Lx + w[1] * Ly + w[2] * Lz)).ravel()  # p_dot . grad Y_j
    A = (np.conj(drift) * W.ravel()[None, :]) @ Yk.T
    A -= np.diag([l * (l + 1.0) / peclet for l, _ in basis])
    b = np.zeros(len(basis), dtype=complex)
    A[0, :] = 0.0
    A[0, 0] = 1.0
    b[0] = 1.0 / np.sqrt(4.0 * np.pi)
    c = np.linalg.solve(A, b)
    psi = np.real(c @ Yk).reshape(T.shape)
    m2 = np.einsum("ij,aij,bij->ab", W * psi, axes, axes)
    m4 = np.einsum("ij,aij,bij,cij,dij->abcd", W * psi, axes, axes, axes, axes)
    return Steady(m2, m4, psi, axes, W, basis, c)


def sample_orientations(steady: Steady, n: int, rng: np.random.Generator) -> np.ndarray:
    """n unit vectors drawn from the steady psi by rejection from the uniform distribution on the sphere."""
    bound = 1.2 * float(steady.psi.max())
    out = []
    while sum(len(o) for o in out) < n:
        p = rng.normal(size=(4 * n, 3))
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        out.append(p[rng.random(len(p)) * bound < steady.density(p)])
    return np.concatenate(out)[:n]
