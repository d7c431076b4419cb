"""Stored elastic energy of linked fibers and contact-separation histograms (thesis Eqs. 2.132, 4.11).

    E_elas = (1/2) sum_{i=2}^{N_seg} [ k_b (theta_i - theta_i^eq)^2 + k_t (phi_i - phi_i^eq)^2 ]

per fiber, over its N_seg - 1 joints, in the units of k_b and k_t (torque per radian, so energy; T_s in the
thesis's scaling). Correction to the thesis: Eq. 2.132 puts the 1/2 on the bending term only; Eq. 4.11 applies it to both
terms, which is the consistent energy of the restoring torques k_b (theta - theta_eq) and k_t (phi - phi_eq) and
is used here (appendix C Sec. 3.6.4 agrees). The thesis's code measures the bend as the angle between p_i and
its equilibrium direction p_eq (and the twist likewise), i.e. it passes deviations directly: call with
theta_eq = phi_eq = 0 in that case. Rigid fibers (one segment) have no joints and E_elas = 0.

The contact-separation histogram counts segment pairs of different fibers by surface separation h = g - 2 (b),
from ``contacts.segment_contacts`` (candidate_pairs + segment_contact).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..physics.forces import CONTACT_CUTOFF

from .base import (
    FRAME_PARAMETERS, AnalysisError, FrameAnalysis, Parameter, count, default_cutoff, positive, row_half_length,
)
from .contacts import segment_contacts


def elastic_energy(theta, phi, *, k_b: float, k_t: float, theta_eq=0.0, phi_eq=0.0) -> xr.Dataset:
    """E_elas per fiber (Eq. 4.11) for joint angles theta, phi of shape (..., fiber, joint) (radians).

    Returns ``energy`` (..., fiber), its bending and twisting parts and ``mean_energy`` (...) over fibers.
    """
    th = np.asarray(theta, dtype=float)
    ph = np.asarray(phi, dtype=float)
    if th.shape != ph.shape or th.ndim < 2:
        raise AnalysisError(
            "theta", f"theta and phi need the same shape (..., fiber, joint), got {th.shape} and {ph.shape}"
        )
    bend = 0.5 * k_b * np.sum((th - theta_eq) ** 2, axis=-1)
    twist = 0.5 * k_t * np.sum((ph - phi_eq) ** 2, axis=-1)
    dims = tuple(f"dim_{k}" for k in range(th.ndim - 2)) + ("fiber",)
    eq = "E = 1/2 sum_joints [k_b (theta - theta_eq)^2 + k_t (phi - phi_eq)^2] (Eq. 4.11)"
    return xr.Dataset(
        {
            "energy": (dims, bend + twist, {"units": "units of k_b", "equation": eq}),
            "bending_energy": (dims, bend, {"units": "units of k_b"}),
            "twisting_energy": (dims, twist, {"units": "units of k_t"}),
            "mean_energy": (
                dims[:-1],
                np.mean(bend + twist, axis=-1),
                {"units": "units of k_b", "long_name": "<E_elas> over fibers"},
            ),
        },
        attrs={
            "analysis": "elastic",
            "thesis": "Eq. 4.11 (Eq. 2.132 with the 1/2 on both terms)",
            "k_b": float(k_b),
            "k_t": float(k_t),
        },
    )


def separation_histogram(h, *, h_max: float, bins: int = 50, h_min: float = -1.0) -> tuple[np.ndarray, np.ndarray]:
    """Counts of surface separations h in ``bins`` equal bins on [h_min, h_max); returns (counts, edges)."""
    if not h_max > h_min:
        raise AnalysisError("h_max", f"must exceed h_min = {h_min}, got {h_max}")
    edges = np.linspace(h_min, h_max, int(bins) + 1)
    return np.histogram(np.asarray(h, dtype=float), bins=edges)[0], edges


def contact_separations(center, orientation, box, le_offset, *, half_length: float, h_max: float = CONTACT_CUTOFF,
                        bins: int = 50, h_min: float = -1.0, fiber=None, time=None) -> xr.Dataset:  # fmt: skip
    """Per-frame histogram of surface separations h < h_max of segment pairs (frames, M, 3 inputs)."""
    x = np.asarray(center, dtype=float)
    p = np.asarray(orientation, dtype=float)
    if x.ndim == 2:
        x, p = x[None], p[None]
    offsets = np.broadcast_to(np.asarray(le_offset, dtype=float), (x.shape[0],))
    hist, n_pairs, h_low, h_mean = [], [], [], []
    edges = None
    for f in range(x.shape[0]):
        c = segment_contacts(x[f], p[f], box, offsets[f], half_length, h_max, fiber)
        counts, edges = separation_histogram(c.h, h_max=h_max, bins=bins, h_min=h_min)
        hist.append(counts)
        n_pairs.append(c.h.size)
        h_low.append(float(c.h.min()) if c.h.size else np.nan)
        h_mean.append(float(c.h.mean()) if c.h.size else np.nan)
    centres = 0.5 * (edges[:-1] + edges[1:])
    ds = xr.Dataset(
        {
            "h_histogram": (
                ("frame", "h"),
                np.array(hist),
                {"units": "pairs per bin", "long_name": "segment pairs by surface separation"},
            ),
            "n_close_pairs": (
                "frame",
                np.array(n_pairs, dtype=float),
                {"units": "1", "long_name": f"pairs with h < {h_max}"},
            ),
            "min_h": (
                "frame",
                np.array(h_low),
                {"units": "b", "long_name": "smallest surface separation (negative: overlap)"},
            ),
            "mean_h": (
                "frame",
                np.array(h_mean),
                {"units": "b", "long_name": f"mean surface separation of the pairs with h < {h_max} (Fig. 4.10's <h>)"},
            ),
        },
        coords={
            "frame": np.arange(x.shape[0]),
            "h": ("h", centres, {"units": "b", "long_name": "surface separation h = g - 2"}),
        },
        attrs={"analysis": "elastic", "h_max": float(h_max), "h_min": float(h_min), "bins": int(bins)},
    )
    if time is not None:
        ds["time"] = ("frame", np.asarray(time, dtype=float), {"units": "t_s"})
    return ds


class Elastic(FrameAnalysis):
    """Kind ``elastic``: ``contact_separations`` of every frame and the in-run Eq. 4.11 energy of linked fibers
    at each frame's step (``series_elastic_energy``; 0 for rigid fibers)."""

    name = "elastic"
    description = "contact-separation histograms (and E_elas, zero for rigid fibers; Eq. 4.11)"
    parameters = FRAME_PARAMETERS + (
        positive("h_max", None, "largest separation counted (b); default the scene's cutoff", type="float?"),
        Parameter("h_min", "float", -1.0, "smallest separation bin edge (b, < h_max)", low=-2.0),
        count("bins", 50, "histogram bins"),
    )  # fmt: skip
    ordered = FrameAnalysis.ordered + (("h_min", "h_max", True),)
    summary = ("h_histogram", "n_close_pairs", "mean_h", "elastic_energy")

    def _frames(self, traj, arrays, frame, time, box):
        p, meta, ds = self.values, traj.meta, traj.ds
        out = contact_separations(arrays["center"], arrays["orientation"], box, arrays["le_offset"],
                                  half_length=row_half_length(meta), h_max=default_cutoff(meta, p["h_max"]),
                                  bins=p["bins"], h_min=p["h_min"], fiber=meta.fiber_of_segment, time=time)  # fmt: skip
        if "series_elastic_energy" in ds:
            # linked fibers: the in-run Eq. 4.11 energy at the series entry of each frame's step
            steps = ds["series_step"].values
            energy = ds["series_elastic_energy"].values
            at = np.searchsorted(steps, ds["step"].values[frame])
            value = np.where(at < steps.size, energy[np.minimum(at, steps.size - 1)], np.nan)
            note = "in-run stored elastic energy of the linked fibers (series_elastic_energy, Eq. 4.11)"
        else:
            value = np.zeros(len(frame))
            note = "rigid fibers have no joints: E_elas = 0 (Eq. 4.11)"
        attrs = {"units": "k_b* units (T_s)", "long_name": "<E_elas> over fibers", "note": note}
        out["elastic_energy"] = ("frame", value, attrs)
        return out
