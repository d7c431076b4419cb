"""Phase label (isotropic / nematic / smectic / solid) from S, g_par and <psi6> (thesis Sec. 3.3.2).

The thesis's criteria, with the expected layer spacing L + D = 2 (r_p + 1) b (g_par peaks at r/D = 0 and
L/D + 1, Fig. 3.4a):

* isotropic: <S> <= 0.22; orientationally ordered: <S> >= 0.48 (values in between are not classified);
* smectic or solid: g_par has a peak one layer spacing away (searched within +-25% of L + D) and goes to zero
  between the peaks (its minimum between 0.25 and 0.75 of the peak position is <= ``zero_level``);
  peaks (peak / minimum >= ``peak_contrast``) without the zero suggest nematic-smectic coexistence;
* solid: <psi6> >= 0.48; smectic: the thesis observed 0.35 <= <psi6> <= 0.42. Layered systems with
  <psi6> < 0.48 are labelled smectic, and those outside the observed smectic range are flagged.

<psi6> here is the mean modulus <|psi_j|> (``psi6_local`` of analysis.hexatic). Eq. 3.24 averages the complex
psi_j and leaves the modulus implicit; the thesis's smectic value 0.37 settles it: a liquid layer has no
long-range bond orientation, so |<psi_j>| ~ N^(-1/2) there, while six random bond angles give
<|psi_j|> = sqrt(pi/24) ~ 0.36. The global |<psi_j>| is kept with the evidence (``psi6_global``).

``zero_level`` and ``peak_contrast`` are not given numerically in the thesis ("going to zero"); the defaults
0.1 and 2 are this package's reading. The label comes with all the evidence (values, thresholds, reasons).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from . import hexatic, order, pairs
from .base import FRAME_PARAMETERS, AnalysisError, FrameAnalysis, Parameter, row_half_length

THRESHOLDS = {
    "S_isotropic_max": 0.22,
    "S_nematic_min": 0.48,
    "psi6_solid_min": 0.48,
    "psi6_smectic_low": 0.35,
    "psi6_smectic_high": 0.42,
    "zero_level": 0.1,
    "peak_contrast": 2.0,
    "spacing_tolerance": 0.25,
}
LABELS = ("isotropic", "nematic", "smectic", "solid", "unclassified")


def layering(r, g_par, spacing: float, *, zero_level: float = 0.1, peak_contrast: float = 2.0,
             spacing_tolerance: float = 0.25) -> dict:  # fmt: skip
    """Peak of g_par near one layer spacing and the minimum before it; returns the evidence as a dict."""
    r = np.asarray(r, dtype=float)
    g = np.asarray(g_par, dtype=float)
    window = (r >= (1 - spacing_tolerance) * spacing) & (r <= (1 + spacing_tolerance) * spacing)
    if not window.any() or not np.isfinite(g[window]).any():
        return {
            "layered": False,
            "peaks": False,
            "peak_position": np.nan,
            "peak_value": np.nan,
            "minimum_value": np.nan,
            "reason": f"g_par does not reach one layer spacing ({spacing:.3g} b)",
        }
    k = np.flatnonzero(window)[np.nanargmax(g[window])]
    r_peak, g_peak = r[k], g[k]
    between = (r >= 0.25 * r_peak) & (r <= 0.75 * r_peak)
    g_min = float(np.nanmin(g[between])) if between.any() else np.nan
    peaks = bool(g_peak >= peak_contrast * max(g_min, 1e-300))
    layered = bool(peaks and g_min <= zero_level)
    return {"layered": layered, "peaks": peaks, "peak_position": float(r_peak), "peak_value": float(g_peak),
            "minimum_value": g_min, "reason": ""}  # fmt: skip


def classify_phase(S: float, r, g_par, psi6: float, half_length: float, *, psi6_global: float = float("nan"),
                   **thresholds) -> xr.Dataset:
    """Label a state from its averaged <S>, g_par(r) (r in b) and <psi6> = <|psi_j|>; the evidence comes with
    the label (``psi6_global`` = |<psi_j>|, reported only)."""
    unknown = set(thresholds) - set(THRESHOLDS)
    if unknown:
        raise AnalysisError(min(unknown), f"unknown threshold; allowed: {sorted(THRESHOLDS)}")
    th = {**THRESHOLDS, **thresholds}
    spacing = 2.0 * (float(half_length) + 1.0)  # L + D = 2 l + 2 b
    lay = layering(r, g_par, spacing, zero_level=th["zero_level"], peak_contrast=th["peak_contrast"],
                   spacing_tolerance=th["spacing_tolerance"])  # fmt: skip
    reasons, coexistence, outside = [], False, False
    if S <= th["S_isotropic_max"]:
        label = "isotropic"
        reasons.append(f"<S> = {S:.3f} <= {th['S_isotropic_max']}")
    elif S < th["S_nematic_min"]:
        label = "unclassified"
        reasons.append(f"{th['S_isotropic_max']} < <S> = {S:.3f} < {th['S_nematic_min']}: between the thesis's ranges")
    elif not lay["layered"]:
        label = "nematic"
        reasons.append(f"<S> = {S:.3f} >= {th['S_nematic_min']} and no layering in g_par")
        if lay["peaks"]:
            coexistence = True
            reasons.append(
                f"g_par peaks at {lay['peak_position']:.3g} b but its minimum {lay['minimum_value']:.3g} > "
                f"{th['zero_level']}: possible nematic-smectic coexistence"
            )
    elif psi6 >= th["psi6_solid_min"]:
        label = "solid"
        reasons.append(
            f"layered (g_par peak at {lay['peak_position']:.3g} b, minimum {lay['minimum_value']:.3g}) and "
            f"<psi6> = {psi6:.3f} >= {th['psi6_solid_min']}"
        )
    else:
        label = "smectic"
        reasons.append(
            f"layered (g_par peak at {lay['peak_position']:.3g} b, minimum {lay['minimum_value']:.3g}) and "
            f"<psi6> = {psi6:.3f} < {th['psi6_solid_min']}"
        )
        if not th["psi6_smectic_low"] <= psi6 <= th["psi6_smectic_high"]:
            outside = True
            reasons.append(
                f"<psi6> outside the thesis's observed smectic range [{th['psi6_smectic_low']}, {th['psi6_smectic_high']}]"
            )
    if lay["reason"]:
        reasons.append(lay["reason"])
    return xr.Dataset(
        {
            "phase": (
                (),
                label,
                {"long_name": "phase label", "allowed": ", ".join(LABELS), "reasons": "; ".join(reasons)},
            ),
            "S_avg": ((), float(S), {"units": "1", "long_name": "<S> used for the label"}),
            "psi6_avg": ((), float(psi6), {"units": "1", "long_name": "<psi6> = <|psi_j|> used for the label"}),
            "psi6_global": ((), float(psi6_global), {"units": "1", "long_name": "|<psi_j>| (not used for the label)"}),
            "layered": ((), int(lay["layered"])),
            "g_par_peaks": ((), int(lay["peaks"])),
            "g_par_peak_position": ((), lay["peak_position"], {"units": "b"}),
            "g_par_peak_value": ((), lay["peak_value"], {"units": "1"}),
            "g_par_minimum": (
                (),
                lay["minimum_value"],
                {"units": "1", "long_name": "minimum of g_par between the peaks"},
            ),
            "expected_layer_spacing": ((), spacing, {"units": "b", "equation": "L + D = 2 (r_p + 1) b"}),
            "coexistence_suspected": ((), int(coexistence)),
            "psi6_outside_smectic_range": ((), int(outside)),
        },
        attrs={
            "analysis": "phase",
            "thesis": "Sec. 3.3.2",
            "reasons": "; ".join(reasons),
            **{f"threshold_{k}": float(v) for k, v in th.items()},
        },
    )


def _threshold(name: str, doc: str, low: float, high: float | None, low_open: bool = False) -> Parameter:
    return Parameter(name, "float", THRESHOLDS[name], doc, low=low, high=high, low_open=low_open)


THRESHOLD_PARAMETERS = (
    _threshold("S_isotropic_max", "isotropic if <S> is at most this", -0.5, 1.0),
    _threshold("S_nematic_min", "orientationally ordered if <S> is at least this", -0.5, 1.0),
    _threshold("psi6_solid_min", "layered and <psi6> = <|psi_j|> at least this: solid", 0.0, 1.0),
    _threshold("psi6_smectic_low", "lower end of the smectic <psi6> the thesis observed (flag outside)", 0.0, 1.0),
    _threshold("psi6_smectic_high", "upper end of the smectic <psi6> the thesis observed (flag outside)", 0.0, 1.0),
    _threshold("zero_level", "g_par 'goes to zero' between the layers: its minimum is at most this", 0.0, None),
    _threshold("peak_contrast", "g_par has peaks: peak / minimum at least this", 0.0, None, low_open=True),
    _threshold("spacing_tolerance", "the g_par peak is searched within this fraction of L + D", 0.0, 1.0,
               low_open=True),
)  # fmt: skip
"""The classification thresholds (Sec. 3.3.2) as parameters of kind ``phase``."""


class Phase(FrameAnalysis):
    """Kind ``phase``: order, pairs and hexatic on every frame, block averaged, then ``classify_phase``."""

    name = "phase"
    description = "isotropic / nematic / smectic / solid from S, g_par and psi6 (Sec. 3.3.2)"
    parameters = FRAME_PARAMETERS + pairs.PARAMETERS + hexatic.PARAMETERS + THRESHOLD_PARAMETERS
    ordered = FrameAnalysis.ordered + (("S_isotropic_max", "S_nematic_min", False),
                                       ("psi6_smectic_low", "psi6_smectic_high", False),
                                       ("psi6_smectic_high", "psi6_solid_min", False))  # fmt: skip
    summary = ("S", "psi6", "psi6_local", "g", "g_par", "g_perp", "f_theta")

    def _frames(self, traj, arrays, frame, time, box):
        length = row_half_length(traj.meta)
        o = order.order_parameters(arrays["orientation"], time)
        n = o["director"].values
        g = pairs.pair_distributions(arrays["center"], box, arrays["le_offset"], half_length=length, director=n,
                                     time=time, frame_index=frame, **pairs.pair_options(self.values))  # fmt: skip
        h = hexatic.hexatic_order(arrays["center"], box, arrays["le_offset"], half_length=length, director=n,
                                  **hexatic.hexatic_options(self.values))  # fmt: skip
        return xr.merge([o[["S", "biaxiality", "director", "time"]], g[["g", "g_par", "g_perp"]],
                         h[["psi6", "psi6_local", "f_theta"]]], combine_attrs="drop")  # fmt: skip

    def _conclude(self, stacked):
        length = float(stacked["aspect_ratio"].values.ravel()[0])  # l = r_p b, lengths in b
        th = {k: self.values[k] for k in THRESHOLDS}
        return classify_phase(float(stacked["S_mean"]), stacked["r"].values, stacked["g_par_mean"].values,
                              float(stacked["psi6_local_mean"]), length, psi6_global=float(stacked["psi6_mean"]),
                              **th)  # fmt: skip
