"""Periodic geometry with Lees-Edwards sliding boundaries, owned in one place (thesis Sec. 2.13, Fig. 2.5).

The box is centred on the origin, coordinates lie in [-L/2, L/2). Simple shear U = shear_rate * z e_x:
x is the flow, y the vorticity and z the gradient direction. ``offset`` is the running Lees-Edwards
displacement delta of the image box above (z + L_z) in x, kept in [-L_x/2, L_x/2) (Allen & Tildesley).

Correction to the thesis's code: the offset grows by shear_rate * L_z * dt (the code used L_x, right only for
cubic boxes), and a particle that re-enters through a z face has its stored Adams-Bashforth velocity shifted by
-+ shear_rate * L_z as well (the code left the history inconsistent for one step).
"""
from __future__ import annotations

import numpy as np


def minimum_image(s: np.ndarray, lengths: np.ndarray, offset) -> np.ndarray:
    """Minimum-image separation vectors under Lees-Edwards boundaries.

    s : (..., 3) raw separations r_j - r_i; lengths : (..., 3) box sides broadcastable to s;
    offset : Lees-Edwards offset broadcastable to s[..., 0].
    The z image is resolved first because crossing a z face shifts x by the offset.
    """
    s = np.array(s, dtype=float, copy=True)
    lengths = np.asarray(lengths, dtype=float)
    Lx, Ly, Lz = lengths[..., 0], lengths[..., 1], lengths[..., 2]
    cz = np.round(s[..., 2] / Lz)
    s[..., 0] -= cz * offset
    s[..., 2] -= cz * Lz
    s[..., 0] -= np.round(s[..., 0] / Lx) * Lx
    s[..., 1] -= np.round(s[..., 1] / Ly) * Ly
    return s


def wrap(r: np.ndarray, lengths: np.ndarray, offset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Put positions back into the box. Returns (wrapped, shift, z_crossings).

    ``shift`` is what was added (wrapped = r + shift), so unwrapped trajectories are r_wrapped - sum(shift).
    ``z_crossings`` counts the z images crossed (+1 for leaving through +L_z/2); the caller uses it to shift
    stored velocities by -z_crossings * shear_rate * L_z in x.
    """
    wrapped = minimum_image(r, lengths, offset)
    lengths = np.asarray(lengths, dtype=float)
    z_crossings = np.round(np.asarray(r)[..., 2] / lengths[..., 2])
    return wrapped, wrapped - r, z_crossings


def advance_offset(offset, shear_rate, lengths: np.ndarray, dt: float):
    """delta(t + dt) = delta(t) + shear_rate * L_z * dt, wrapped to [-L_x/2, L_x/2)."""
    lengths = np.asarray(lengths, dtype=float)
    Lx, Lz = lengths[..., 0], lengths[..., 2]
    new = np.asarray(offset, dtype=float) + shear_rate * Lz * dt
    return new - np.round(new / Lx) * Lx


def cell_matrix(lengths, offset) -> np.ndarray:
    """Triclinic cell vectors (rows a, b, c) of the sheared periodic lattice: c = (delta, 0, L_z)."""
    Lx, Ly, Lz = (float(v) for v in lengths)
    return np.array([[Lx, 0.0, 0.0], [0.0, Ly, 0.0], [float(offset), 0.0, Lz]])
