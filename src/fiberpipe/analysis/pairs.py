"""Pair distribution functions g(r), g_par and g_perp of fiber centres (thesis Sec. 2.15.4, Fig. 2.8, Sec. 3.2.4).

For N centres in a periodic box of volume V, with H(bin) the number of unordered pairs whose minimum-image
separation falls in a bin of volume V_bin, every function is

    g(bin) = 2 H(bin) / (N (N - 1) / V * V_bin),

so a uniform random (ideal-gas) configuration gives exactly 1 in expectation. The bins differ:

* g(r): spherical shells r <= |s| < r + dr, V_bin = 4/3 pi ((r + dr)^3 - r^3);
* g_par(r): thin discs stacked along the director n: pairs with |s.n| in [r, r + dr) and a perpendicular
  distance below ``disc_radius`` R, V_bin = 2 pi R^2 dr (discs on both sides of the central fiber);
* g_perp(r): cylindrical shells about n of length ``slab_thickness`` T (|s.n| < T/2), perpendicular distance
  in [r, r + dr), V_bin = pi ((r + dr)^2 - r^2) T. The thesis keeps T at most r_p so that only the central
  fiber's own smectic/solid layer is counted (layer spacing L + D).

Defaults: R = T = r_p b (half a fiber length) and a range r_max of two layer spacings, 2 (L + D), limited so
that every bin lies inside the sphere of radius min(L_box)/2, where minimum images are unique (also under
Lees-Edwards shear). ``max_fibers`` (default 2000, None for all) analyses a random subset of M fibers per frame,
drawn afresh each frame; the estimator stays unbiased, with (M - 1)/V in place of (N - 1)/V, and the cost, which
grows like M^2 r_max^3 / V, stays bounded (10^4 fibers at full size cost ~25 times more per frame).
The director of each frame is that of all its fibers (order.director).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from . import order
from .base import FRAME_PARAMETERS, AnalysisError, FrameAnalysis, Parameter, count, positive, row_half_length
from .contacts import check_range, pairs_within

DEFAULT_MAX_FIBERS = 2000
"""Fibers per frame used for the pair functions unless told otherwise (None: all)."""


def default_ranges(half_length: float, box, r_max=None, disc_radius=None, slab_thickness=None):
    """Fill in r_max, disc radius R and slab thickness T (all in b; defaults from the fiber half-length l) and
    check that they fit the box."""
    rp = float(half_length)
    R = rp if disc_radius is None else float(disc_radius)
    T = rp if slab_thickness is None else float(slab_thickness)
    pad = max(R, 0.5 * T)
    limit = 0.5 * float(np.min(box))
    if r_max is None:
        r_max = min(4.0 * (rp + 1.0), 0.999 * np.sqrt(max(limit * limit - pad * pad, 0.0)))
    for key, value in (("r_max", r_max), ("disc_radius", R), ("slab_thickness", T)):
        if not value > 0:
            raise AnalysisError(key, f"must be positive, got {value}")
    check_range("r_max", float(r_max), box, pad)
    return float(r_max), R, T


def pair_distributions(center, box, le_offset, *, half_length: float, orientation=None, director=None,
                       r_max=None, dr: float = 0.2, disc_radius=None, slab_thickness=None, max_fibers=DEFAULT_MAX_FIBERS,
                       seed: int = 0, time=None, frame_index=None) -> xr.Dataset:  # fmt: skip
    """Per-frame g(r), g_par(r), g_perp(r) for centres (frames, N, 3) (wrapped) and LE offsets (frames,).

    The director is taken from ``director`` (frames, 3) or computed from ``orientation`` (frames, N, 3); without
    either, only g(r) is meaningful (g_par and g_perp then use n = e_z). ``frame_index`` (frames,) seeds the
    per-frame subsample (default 0, 1, ...) so that chunked runs draw the same subsets.
    """
    x = np.asarray(center, dtype=float)
    if x.ndim == 2:
        x = x[None]
    n_frames, n = x.shape[:2]
    box = np.asarray(box, dtype=float)
    offsets = np.broadcast_to(np.asarray(le_offset, dtype=float), (n_frames,))
    if not dr > 0:
        raise AnalysisError("dr", f"must be positive, got {dr}")
    r_max, R, T = default_ranges(half_length, box, r_max, disc_radius, slab_thickness)
    if director is not None:
        nvec = np.broadcast_to(np.asarray(director, dtype=float), (n_frames, 3))
    elif orientation is not None:
        nvec = order.director(np.asarray(orientation, dtype=float).reshape(n_frames, n, 3))
    else:
        nvec = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n_frames, 3))
    m = n if max_fibers is None or max_fibers >= n else int(max_fibers)
    if m < 2:
        raise AnalysisError("max_fibers", f"needs at least 2 fibers, got {m}")
    frames = np.arange(n_frames) if frame_index is None else np.asarray(frame_index)

    n_bins = int(np.ceil(r_max / dr - 1e-9))
    edges = dr * np.arange(n_bins + 1)
    edges[-1] = min(edges[-1], r_max)
    cutoff = np.hypot(r_max, max(R, 0.5 * T))
    volume = float(np.prod(box))
    v_sphere = 4.0 / 3.0 * np.pi * np.diff(edges**3)
    v_disc = 2.0 * np.pi * R * R * np.diff(edges)
    v_shell = np.pi * np.diff(edges**2) * T
    out = {name: np.zeros((n_frames, n_bins)) for name in ("g", "g_par", "g_perp")}
    for f in range(n_frames):
        pos = x[f]
        if m < n:
            pos = pos[np.random.default_rng([int(seed), int(frames[f])]).choice(n, m, replace=False)]
        _, _, s = pairs_within(pos, box, offsets[f], cutoff)
        dist = np.sqrt(np.einsum("pk,pk->p", s, s))
        par = np.abs(s @ nvec[f])
        perp = np.sqrt(np.maximum(dist * dist - par * par, 0.0))
        density = m * (m - 1) / volume  # ordered pairs per unit volume squared (ideal gas)
        for name, value, mask, vbin in (
            ("g", dist, dist < r_max, v_sphere),
            ("g_par", par, (perp < R) & (par < r_max), v_disc),
            ("g_perp", perp, (par < 0.5 * T) & (perp < r_max), v_shell),
        ):
            counts = np.bincount(np.minimum((value[mask] / dr).astype(np.int64), n_bins - 1), minlength=n_bins)
            out[name][f] = 2.0 * counts / (density * vbin)
    r = 0.5 * (edges[:-1] + edges[1:])
    attrs_common = {"units": "1", "normalisation": "ideal gas in the periodic box = 1"}
    ds = xr.Dataset(
        {
            "g": (("frame", "r"), out["g"], {**attrs_common, "long_name": "radial pair distribution g(r)"}),
            "g_par": (("frame", "r"), out["g_par"], {**attrs_common, "long_name": "g_par(|r.n|), discs stacked along n",
                                                      "disc_radius": R}),
            "g_perp": (("frame", "r"), out["g_perp"], {**attrs_common, "long_name": "g_perp(r_perp), cylindrical shells about n",
                                                        "slab_thickness": T}),
            "director": (("frame", "spatial"), np.array(nvec), {"units": "1"}),
        },
        coords={"frame": np.arange(n_frames), "r": ("r", r, {"units": "b", "long_name": "bin centre"}),
                "r_over_D": ("r", r / 2.0, {"units": "D = 2b"}), "spatial": list("xyz")},
        attrs={"analysis": "pairs", "thesis": "Sec. 2.15.4 (Fig. 2.8), Sec. 3.2.4", "r_max": r_max, "dr": float(dr),
               "disc_radius": R, "slab_thickness": T, "fibers_per_frame": m, "seed": int(seed)},
    )  # fmt: skip
    if time is not None:
        ds["time"] = ("frame", np.asarray(time, dtype=float), {"units": "t_s"})
    return ds


SLAB_THICKNESS = positive("slab_thickness", None, "length of the g_perp shells and the hexatic layer slab (b); default r_p",
                          type="float?")  # fmt: skip
PARAMETERS = (
    positive("r_max", None, "range of g, g_par, g_perp (b); default 2 (L + D), limited by the box", type="float?"),
    positive("dr", 0.2, "bin width (b)"),
    positive("disc_radius", None, "radius of the g_par discs (b); default r_p", type="float?"),
    SLAB_THICKNESS,
    count("max_fibers", DEFAULT_MAX_FIBERS, "random subset of fibers per frame for the pair functions (null: all)",
          type="int?"),
    Parameter("seed", "int", 0, "seed of that subset", low=0, high=2**32 - 1),
)  # fmt: skip
"""The pair-function parameters (kinds ``pairs`` and ``phase``)."""


def pair_options(values: dict) -> dict:
    """The keyword arguments of ``pair_distributions`` among an analysis's parameter values."""
    return {p.name: values[p.name] for p in PARAMETERS}


class Pairs(FrameAnalysis):
    """Kind ``pairs``: ``pair_distributions`` of every frame, the director from all its fibers."""

    name = "pairs"
    description = "g(r), g_par(r), g_perp(r) per frame"
    parameters = FRAME_PARAMETERS + PARAMETERS
    summary = ("g", "g_par", "g_perp")

    def _frames(self, traj, arrays, frame, time, box):
        return pair_distributions(arrays["center"], box, arrays["le_offset"], half_length=row_half_length(traj.meta),
                                  orientation=arrays["orientation"], time=time, frame_index=frame,
                                  **pair_options(self.values))  # fmt: skip
