"""Intensity of segregation I (Danckwerts; thesis Eqs. 2.142-2.143 and 4.12).

The box is cut into n_x n_y n_z bins, n_k = max(1, round(L_k / bin_side)), so the bins are the closest to cubes
of side ``bin_side`` that tile the box (1.5 r_p b in Ch. 2, r_ps in Ch. 4; default 1.5 r_p). Each segment's
volume is assigned to the bin holding its centre (the thesis's rule), Phi_loc,i = (sum of those volumes)/V_bin,
Phi = total fiber volume / V, and

    sigma_Phi^2 = (1/N_bin) sum_i (Phi_loc,i - Phi)^2,      I = sigma_Phi^2 / (Phi (1 - Phi)).

I = 0 when every bin holds the same volume; with everything in one bin, I = Phi (N_bin - 1)/(1 - Phi) (the
upper bound for a given Phi when Phi N_bin <= 1). Positions must be wrapped into the box centred on the origin
(the trajectory's ``center``); the sheared boundary does not enter because the bins tile the primary box.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..scene import fiber_volume
from .base import FRAME_PARAMETERS, AnalysisError, FrameAnalysis, positive, row_half_length


def bin_counts(box, bin_side: float) -> np.ndarray:
    """Bins per axis, n_k = max(1, round(L_k / bin_side))."""
    if not bin_side > 0:
        raise AnalysisError("bin_side", f"must be positive, got {bin_side}")
    return np.maximum(1, np.round(np.asarray(box, dtype=float) / bin_side)).astype(int)


def local_volume_fraction(position: np.ndarray, box, bin_side: float, segment_volume) -> np.ndarray:
    """Phi_loc on the (n_x, n_y, n_z) grid for segment centres (M, 3) with volumes (scalar or (M,))."""
    box = np.asarray(box, dtype=float)
    nb = bin_counts(box, bin_side)
    idx = np.floor((np.asarray(position, dtype=float) + 0.5 * box) / box * nb).astype(int)
    idx = np.clip(idx, 0, nb - 1)  # a centre exactly on the +L/2 face
    flat = np.ravel_multi_index(idx.T, nb)
    weights = np.broadcast_to(np.asarray(segment_volume, dtype=float), (position.shape[0],))
    vol = np.bincount(flat, weights=weights, minlength=int(np.prod(nb)))
    return (vol / (np.prod(box) / np.prod(nb))).reshape(nb)


def intensity_of_segregation(center, box, *, bin_side: float, segment_volume=None, aspect_ratio=None,
                             time=None) -> xr.Dataset:  # fmt: skip
    """Per-frame I for segment centres (frames, M, 3); segment volume defaults to a rigid spherocylinder of r_p."""
    x = np.asarray(center, dtype=float)
    if x.ndim == 2:
        x = x[None]
    if segment_volume is None:
        if aspect_ratio is None:
            raise AnalysisError("segment_volume", "give the segment volume (b^3) or the aspect ratio")
        segment_volume = fiber_volume(aspect_ratio)
    box = np.asarray(box, dtype=float)
    nb = bin_counts(box, bin_side)
    n_frames = x.shape[0]
    intensity, variance, phi = np.zeros(n_frames), np.zeros(n_frames), np.zeros(n_frames)
    for f in range(n_frames):
        loc = local_volume_fraction(x[f], box, bin_side, segment_volume)
        phi[f] = float(np.sum(np.broadcast_to(segment_volume, (x.shape[1],)))) / float(np.prod(box))
        variance[f] = np.mean((loc - phi[f]) ** 2)
        intensity[f] = variance[f] / (phi[f] * (1.0 - phi[f]))
    ds = xr.Dataset(
        {
            "intensity": (
                "frame",
                intensity,
                {"units": "1", "equation": "I = sigma_Phi^2 / (Phi (1 - Phi)) (Eq. 2.142)"},
            ),
            "variance": (
                "frame",
                variance,
                {"units": "1", "equation": "sigma_Phi^2 = mean_i (Phi_loc,i - Phi)^2 (Eq. 2.143)"},
            ),
            "phi": ("frame", phi, {"units": "1", "long_name": "mean volume fraction Phi"}),
        },
        coords={"frame": np.arange(n_frames)},
        attrs={
            "analysis": "segregation",
            "thesis": "Eqs. 2.142-2.143, 4.12",
            "bin_side": float(bin_side),
            "bins": nb.tolist(),
            "bin_widths": (box / nb).tolist(),
        },
    )
    if time is not None:
        ds["time"] = ("frame", np.asarray(time, dtype=float), {"units": "t_s"})
    return ds


class Segregation(FrameAnalysis):
    """Kind ``segregation``: ``intensity_of_segregation`` of every frame."""

    name = "segregation"
    description = "intensity of segregation (Eqs. 2.142-2.143)"
    parameters = FRAME_PARAMETERS + (
        positive("bin_side", None, "bin side (b); default 1.5 r_p", type="float?"),
        positive("segment_volume", None,
                 "volume per segment (b^3); default the spherocylinder (linked fibers: the fiber's / N_seg)",
                 type="float?"),
    )  # fmt: skip
    summary = ("intensity",)
    needs = ("time", "center")
    variables = ("center",)

    def _frames(self, traj, arrays, frame, time, box):
        p, meta = self.values, traj.meta
        side = 1.5 * row_half_length(meta) if p["bin_side"] is None else p["bin_side"]
        volume = p["segment_volume"]
        if volume is None and meta.fiber_of_segment is not None:  # linked: Phi = N_fib (2 pi r_p + 4 pi/3) / V
            volume = fiber_volume(meta.fiber_aspect_ratio) / meta.segments
        return intensity_of_segregation(arrays["center"], box, bin_side=side, segment_volume=volume,
                                        aspect_ratio=meta.aspect_ratio, time=time)  # fmt: skip
