"""Hexatic bond order within layers and the bond-angle distribution f(theta) (thesis Eqs. 2.137-2.138, 3.23-3.24).

Layers are normal to the director n. Two fibers are in the same layer when their minimum-image centre separation
s has |s.n| < T/2 (slab thickness T, default r_p b: less than the layer spacing L + D, so a neighbouring smectic
layer is never counted; this local test needs no global layer positions and works across periodic and sheared
boundaries). For each fiber j the six nearest in-layer neighbours k (by the in-plane distance, within
``r_search``) give

    psi_j = (1/6) sum_k exp(6 i theta_kj),            <psi> = (1/N) sum_j psi_j,

where theta_kj is the angle of the in-plane projection of s_kj from a fixed reference axis e1 of the layer plane
(the lab axis least aligned with n, projected). ``psi6`` = |<psi>| (Eq. 3.24, global bond order: 1 on a
triangular lattice) and ``psi6_local`` = <|psi_j|> are reported; fibers with fewer than six in-layer neighbours
are left out (``n_valid`` counts those kept).

f(theta) is the distribution of the angle between the in-plane bonds to two of the six nearest neighbours
(all 15 pairs), cos theta = s_ij . s_ik / (|s_ij| |s_ik|), normalised to unit integral over theta in degrees;
a triangular lattice peaks at 60, 120 and 180 degrees (Sec. 3.2.4, Fig. 3.4c). The thesis's 3D bond vectors are
replaced by their in-plane projections, which is what an in-layer angle means.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from . import order
from .base import FRAME_PARAMETERS, AnalysisError, FrameAnalysis, count, positive, row_half_length
from .contacts import check_range, pairs_within, plane_basis
from .pairs import SLAB_THICKNESS

N_NEIGHBOURS = 6


def _nearest_in_layer(pos, box, offset, n, e1, e2, r_search, half_slab):
    """Sorted in-plane bond vectors (src, a, b, d) of in-layer neighbours within r_search, both directions."""
    i, j, s = pairs_within(pos, box, offset, np.hypot(r_search, half_slab))
    par = s @ n
    a, b = s @ e1, s @ e2
    d = np.hypot(a, b)
    keep = (np.abs(par) < half_slab) & (d < r_search)
    i, j, a, b, d = i[keep], j[keep], a[keep], b[keep], d[keep]
    src = np.concatenate([i, j])
    a = np.concatenate([a, -a])
    b = np.concatenate([b, -b])
    d = np.concatenate([d, d])
    srt = np.lexsort((d, src))
    return src[srt], a[srt], b[srt]


def hexatic_order(center, box, le_offset, *, half_length: float, orientation=None, director=None,
                  r_search: float = 8.0, slab_thickness=None, theta_bins: int = 180, time=None) -> xr.Dataset:  # fmt: skip
    """Per-frame psi_6 (per fiber and averaged) and f(theta) for centres (frames, N, 3) and offsets (frames,).

    The director comes from ``director`` (frames, 3) or ``orientation`` (frames, N, 3). Lengths in b.
    """
    x = np.asarray(center, dtype=float)
    if x.ndim == 2:
        x = x[None]
    n_frames, n_fib = x.shape[:2]
    box = np.asarray(box, dtype=float)
    offsets = np.broadcast_to(np.asarray(le_offset, dtype=float), (n_frames,))
    T = float(half_length) if slab_thickness is None else float(slab_thickness)
    for key, value in (("r_search", r_search), ("slab_thickness", T), ("theta_bins", theta_bins)):
        if not value > 0:
            raise AnalysisError(key, f"must be positive, got {value}")
    check_range("r_search", float(r_search), box, 0.5 * T)
    if director is not None:
        nvec = np.broadcast_to(np.asarray(director, dtype=float), (n_frames, 3))
    elif orientation is not None:
        nvec = order.director(np.asarray(orientation, dtype=float).reshape(n_frames, n_fib, 3))
    else:
        raise AnalysisError("orientation", "hexatic order needs the fiber orientations or a director")
    e1, e2 = plane_basis(nvec)
    edges = np.linspace(0.0, 180.0, int(theta_bins) + 1)
    psi_re = np.full((n_frames, n_fib), np.nan)
    psi_im = np.full((n_frames, n_fib), np.nan)
    f_theta = np.zeros((n_frames, int(theta_bins)))
    pairs_k = np.array([(p, q) for p in range(N_NEIGHBOURS) for q in range(p + 1, N_NEIGHBOURS)])
    for f in range(n_frames):
        src, a, b = _nearest_in_layer(x[f], box, offsets[f], nvec[f], e1[f], e2[f], float(r_search), 0.5 * T)
        counts = np.bincount(src, minlength=n_fib)
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        valid = np.flatnonzero(counts >= N_NEIGHBOURS)
        if valid.size == 0:
            continue
        take = first[valid][:, None] + np.arange(N_NEIGHBOURS)[None, :]  # (n_valid, 6) six nearest
        va, vb = a[take], b[take]
        theta = np.arctan2(vb, va)
        psi = np.mean(np.exp(6j * theta), axis=1)
        psi_re[f, valid] = psi.real
        psi_im[f, valid] = psi.imag
        norm = np.hypot(va, vb)
        ua, ub = va / norm, vb / norm
        cos = ua[:, pairs_k[:, 0]] * ua[:, pairs_k[:, 1]] + ub[:, pairs_k[:, 0]] * ub[:, pairs_k[:, 1]]
        ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).ravel()
        f_theta[f] = np.histogram(ang, bins=edges, density=True)[0]
    valid_mask = np.isfinite(psi_re)
    n_valid = valid_mask.sum(axis=1)
    with np.errstate(invalid="ignore"):
        mean_re = np.nansum(psi_re, axis=1) / n_valid
        mean_im = np.nansum(psi_im, axis=1) / n_valid
        local = np.nansum(np.hypot(psi_re, psi_im), axis=1) / n_valid
    centres = 0.5 * (edges[:-1] + edges[1:])
    ds = xr.Dataset(
        {
            "psi6": ("frame", np.hypot(mean_re, mean_im), {"units": "1", "equation": "|<psi>|, <psi> = (1/N) sum_j psi_j (Eq. 3.24)"}),
            "psi6_local": ("frame", local, {"units": "1", "equation": "<|psi_j|>"}),
            "n_valid": ("frame", n_valid, {"units": "1", "long_name": "fibers with six in-layer neighbours"}),
            "psi6_fiber_real": (("frame", "fiber"), psi_re, {"units": "1", "equation": "Re psi_j (Eq. 3.23)"}),
            "psi6_fiber_imag": (("frame", "fiber"), psi_im, {"units": "1", "equation": "Im psi_j (Eq. 3.23)"}),
            "f_theta": (("frame", "theta"), f_theta, {"units": "1/degree", "long_name": "bond-angle distribution f(theta)"}),
            "director": (("frame", "spatial"), np.array(nvec), {"units": "1"}),
        },
        coords={"frame": np.arange(n_frames), "theta": ("theta", centres, {"units": "degree"}), "spatial": list("xyz")},
        attrs={"analysis": "hexatic", "thesis": "Eqs. 2.137-2.138, 3.23-3.24, Sec. 3.2.4", "r_search": float(r_search),
               "slab_thickness": T, "neighbours": N_NEIGHBOURS},
    )  # fmt: skip
    if time is not None:
        ds["time"] = ("frame", np.asarray(time, dtype=float), {"units": "t_s"})
    return ds


PARAMETERS = (
    positive("r_search", 8.0, "largest in-plane distance of a hexatic neighbour (b)"),
    count("theta_bins", 180, "bins of f(theta) on [0, 180] degrees"),
)
"""The hexatic parameters besides ``slab_thickness`` (kinds ``hexatic`` and ``phase``)."""


def hexatic_options(values: dict) -> dict:
    """The keyword arguments of ``hexatic_order`` among an analysis's parameter values."""
    return {p.name: values[p.name] for p in (SLAB_THICKNESS, *PARAMETERS)}


class Hexatic(FrameAnalysis):
    """Kind ``hexatic``: ``hexatic_order`` of every frame, the director from all its fibers."""

    name = "hexatic"
    description = "psi_6 in layers and f(theta) (Eqs. 3.23-3.24)"
    parameters = FRAME_PARAMETERS + (SLAB_THICKNESS, *PARAMETERS)
    summary = ("psi6", "psi6_local", "f_theta")

    def _frames(self, traj, arrays, frame, time, box):
        return hexatic_order(arrays["center"], box, arrays["le_offset"], half_length=row_half_length(traj.meta),
                             orientation=arrays["orientation"], time=time, **hexatic_options(self.values))  # fmt: skip
