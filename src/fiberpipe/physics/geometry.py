"""Closest approach of two finite segments (the axes of two spherocylinders).

Thesis Sec. 2.6, Eqs. 2.23-2.27. The unconstrained minimiser of Eqs. 2.26-2.27 is clamped exactly: because
|s + t p_j - u p_i|^2 is a convex quadratic in (u, t), when its free minimiser lies outside the square
[-l_i, l_i] x [-l_j, l_j] the constrained minimum lies on the square's boundary, and on each edge it is the
clamped 1-D projection. Checking the four edges is therefore exact for side-side, end-side and end-end contacts.

Near-parallel axes (1 - (p_i.p_j)^2 < PARALLEL_TOLERANCE) have a line of closest points; the contact is put at
the midpoint of the axial overlap, as in the thesis's code, which makes the torque of two stacked parallel rods
vanish by symmetry. The distance itself is exact in every case.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PARALLEL_TOLERANCE = 1e-9


@dataclass
class SegmentContact:
    """Closest points of segment pairs: r_i + u p_i on i and r_j + t p_j on j.

    ``separation`` d = (r_j + t p_j) - (r_i + u p_i) points from i to j; ``gap`` g = |d| is the centre-line
    distance g_ij of Eq. 2.25, so the surface separation is h = g - 2 (lengths in units of the radius b).
    ``normal`` n = d/g (Eq. 2.23), with a perpendicular fallback when the axes touch (g = 0).
    """

    u: np.ndarray
    t: np.ndarray
    separation: np.ndarray
    gap: np.ndarray
    normal: np.ndarray


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, b)


def _fallback_normal(p_i: np.ndarray, p_j: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to p_i (and to p_j when they are not parallel)."""
    n = np.cross(p_i, p_j)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    # parallel axes: any vector perpendicular to p_i
    axis = np.where(np.abs(p_i[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    alt = np.cross(p_i, axis)
    alt /= np.linalg.norm(alt, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, n / np.maximum(norm, 1e-300), alt)


def segment_contact(s: np.ndarray, p_i: np.ndarray, p_j: np.ndarray, half_length_i, half_length_j=None) -> SegmentContact:
    """Closest points between segments i and j, vectorised over the leading axes.

    Parameters
    ----------
    s : (..., 3) centre separation r_j - r_i (already the periodic minimum image).
    p_i, p_j : (..., 3) unit axis vectors.
    half_length_i, half_length_j : half-lengths l (scalar or broadcastable); j defaults to i.
    """
    li = np.asarray(half_length_i, dtype=float)
    lj = li if half_length_j is None else np.asarray(half_length_j, dtype=float)
    c = _dot(p_i, p_j)
    si = _dot(p_i, s)
    sj = _dot(p_j, s)
    denom = 1.0 - c * c
    parallel = denom < PARALLEL_TOLERANCE
    safe = np.where(parallel, 1.0, denom)
    # Eqs. 2.26-2.27 with r_i - r_j = -s: u on i, t on j
    u_free = (si - c * sj) / safe
    t_free = (c * si - sj) / safe
    inside = (np.abs(u_free) <= li) & (np.abs(t_free) <= lj) & ~parallel

    # the four edges of the (u, t) square; each candidate is the clamped projection on that edge
    cands_u = []
    cands_t = []
    for sign in (1.0, -1.0):
        t_edge = sign * lj
        cands_u.append(np.clip(si + t_edge * c, -li, li))
        cands_t.append(np.broadcast_to(t_edge, si.shape))
        u_edge = sign * li
        cands_u.append(np.broadcast_to(u_edge, si.shape))
        cands_t.append(np.clip(u_edge * c - sj, -lj, lj))
    cu = np.stack(cands_u, axis=0)
    ct = np.stack(cands_t, axis=0)
    d = s[None] + ct[..., None] * p_j[None] - cu[..., None] * p_i[None]
    d2 = _dot(d, d)
    best = np.argmin(d2, axis=0)
    u_edge = np.take_along_axis(cu, best[None], axis=0)[0]
    t_edge = np.take_along_axis(ct, best[None], axis=0)[0]

    u = np.where(inside, u_free, u_edge)
    t = np.where(inside, t_free, t_edge)

    if np.any(parallel):
        # midpoint of the axial overlap of j's projection onto i's axis
        lo = np.maximum(-li, np.minimum(si - lj * np.abs(c), si + lj * np.abs(c)))
        hi = np.minimum(li, np.maximum(si - lj * np.abs(c), si + lj * np.abs(c)))
        overlapping = parallel & (lo <= hi)
        u_mid = 0.5 * (lo + hi)
        t_mid = np.clip(u_mid * c - sj, -lj, lj)
        u = np.where(overlapping, u_mid, u)
        t = np.where(overlapping, t_mid, t)

    d = s + t[..., None] * p_j - u[..., None] * p_i
    g = np.sqrt(_dot(d, d))
    touching = g <= 1e-12
    n = d / np.where(touching, 1.0, g)[..., None]
    if np.any(touching):
        n = np.where(touching[..., None], _fallback_normal(p_i, p_j), n)
    return SegmentContact(u=u, t=t, separation=d, gap=g, normal=n)


CYLINDER_CLOSE_PACKING = math.pi / (2.0 * math.sqrt(3.0))
"""0.9069: close packing of infinitely long cylinders, the limit r_p -> inf of ``close_packing`` and its upper
bound at every aspect ratio (no spherocylinder suspension can be denser)."""


def close_packing(aspect_ratio: float) -> float:
    """Close-packing volume fraction of spherocylinders with L/D = r_p (Eq. 3.25, Bolhuis and Frenkel 1997)."""
    rp = aspect_ratio
    return 2.0 / (math.sqrt(2.0) + math.sqrt(3.0) * rp) * (math.pi / 6.0 + math.pi * rp / 4.0)


def image_reach(segment_length: float, cutoff: float, skin: float) -> float:
    """The farthest centre-to-centre distance at which two segments of length ``segment_length`` interact and are
    listed: L + 2 (two radii) + the contact cutoff + the neighbour skin. A box side must exceed twice it, so that
    each pair has one nearest image (minimum image convention)."""
    return segment_length + 2.0 + cutoff + skin
