"""Strain-resolved block means of the stress analysis series (Figs. 3.8 and 3.12)."""
from __future__ import annotations

import numpy as np


def block_series(ds, names, block: float) -> dict:
    """Means of ``names`` (run, series) over consecutive strain blocks of width ``block``, averaged over runs.

    Under shear (t_s = 1/shear rate) the series time equals the strain. Returns {"strain": centres, name: means}.
    """
    t = np.atleast_2d(ds["time"].values)
    out = {}
    tmax = np.nanmax(t)
    edges = np.arange(0.0, tmax + 1e-9, block)
    if edges.size < 2:
        edges = np.array([0.0, tmax])
    if edges[-1] < tmax - 1e-9:
        edges = np.append(edges, tmax)
    out["strain"] = 0.5 * (edges[:-1] + edges[1:])
    for name in names:
        v = np.atleast_2d(ds[name].values)
        means = np.full((v.shape[0], edges.size - 1), np.nan)
        for r in range(v.shape[0]):
            idx = np.searchsorted(edges, t[r], side="right") - 1
            ok = np.isfinite(v[r]) & (idx >= 0) & (idx < edges.size - 1)
            s = np.bincount(idx[ok], v[r][ok], minlength=edges.size - 1)
            n = np.bincount(idx[ok], minlength=edges.size - 1)
            with np.errstate(invalid="ignore"):
                means[r] = s / n
        out[name] = np.nanmean(means, axis=0) if means.shape[0] > 1 else means[0]
    return out
