"""Rheology from the in-run stress series: eta_r, N1, N2 and S with block averages (thesis Eqs. 3.12-3.18).

The simulator accumulates the particle stress sigma_p t_s/eta0 (virial + stresslet + Brownian, see
``fiberpipe.physics.stress``) into ``series_stress``; this module only post-processes it:

    eta_r = 1 + sigma_xz / shear_rate*,   N1 = sigma_xx - sigma_zz,   N2 = sigma_zz - sigma_yy   (Eqs. 3.17-3.18)

with stresses in eta0/t_s (shear_rate* = shear rate x t_s). Fig. 3.12 plots N/(eta0 D_R): since
N/(eta0 D_R) = N* / D_R* with D_R* = D_R t_s, this equals N* x Pe when t_s = 1/shear rate (D_R* = 1/Pe) and N*
itself when t_s = 1/D_R; both forms are returned (``N1``, ``N1_per_DR``). The contributions of the stress parts to
eta_r - 1 are returned as ``eta_r_virial``, ``eta_r_stresslet`` and ``eta_r_brownian``. Block averages with
Student-t 95% intervals follow Sec. 3.3.3 (blocks of 10 t_s from t = 40; statistics.summarise).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..physics.stress import COMPONENTS, normal_stress_differences, relative_viscosity
from . import statistics
from .base import (
    BLOCK, END, ROTATIONAL_DIFFUSIVITY, START, WINDOW, Analysis, AnalysisError, count, effective_rotational_diffusivity,
)

SUMMARY = ("eta_r", "N1", "N2", "N1_per_DR", "N2_per_DR", "S", "sigma", "eta_r_virial", "eta_r_stresslet",
           "eta_r_brownian")  # fmt: skip


def stress_series(time, stress, shear_rate: float, *, parts: dict | None = None, order_S=None,
                  rotational_diffusivity=None) -> xr.Dataset:  # fmt: skip
    """Derived rheological series for ``stress`` (n, 6) components (xx, xy, xz, yy, yz, zz) in eta0/t_s.

    ``parts`` maps 'virial', 'stresslet', 'brownian' to (n, 6) arrays; ``order_S`` (n,) is the in-run S;
    ``rotational_diffusivity`` is D_R* = D_R t_s (None or 0: the N/(eta0 D_R) forms are NaN).
    eta_r is NaN without shear.
    """
    sigma = np.asarray(stress, dtype=float)
    t = np.asarray(time, dtype=float)
    xz = COMPONENTS.index("xz")
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = relative_viscosity(sigma[:, xz], shear_rate) if shear_rate else np.full(t.shape, np.nan)
    n1, n2 = normal_stress_differences(sigma)
    d_r = float(rotational_diffusivity) if rotational_diffusivity else np.nan
    su = "eta0/t_s"
    data = {
        "time": ("series", t, {"units": "t_s"}),
        "sigma": (("series", "component"), sigma, {"units": su, "long_name": "particle stress sigma_p t_s/eta0"}),
        "eta_r": ("series", eta, {"units": "1", "equation": "eta_r = 1 + sigma_xz / shear_rate (Sec. 3.2.3)"}),
        "N1": ("series", n1, {"units": su, "equation": "N1 = sigma_xx - sigma_zz (Eq. 3.17)"}),
        "N2": ("series", n2, {"units": su, "equation": "N2 = sigma_zz - sigma_yy (Eq. 3.18)"}),
        "N1_per_DR": (
            "series",
            n1 / d_r,
            {"units": "eta0 D_R", "equation": "N1/(eta0 D_R) = N1* / D_R* (= N1* Pe for t_s = 1/shear rate)"},
        ),
        "N2_per_DR": ("series", n2 / d_r, {"units": "eta0 D_R", "equation": "N2/(eta0 D_R) = N2* / D_R*"}),
    }
    if order_S is not None:
        data["S"] = (
            "series",
            np.asarray(order_S, dtype=float),
            {"units": "1", "long_name": "in-run nematic order parameter"},
        )
    for name, part in (parts or {}).items():
        part = np.asarray(part, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            contrib = part[:, xz] / shear_rate if shear_rate else np.full(t.shape, np.nan)
        data[f"sigma_{name}"] = (("series", "component"), part, {"units": su})
        data[f"eta_r_{name}"] = ("series", contrib, {"units": "1", "long_name": f"{name} contribution to eta_r - 1"})
    return xr.Dataset(
        data, coords={"series": np.arange(t.size), "component": list(COMPONENTS)},
        attrs={"analysis": "stress", "thesis": "Eqs. 3.12-3.18, Sec. 3.3.3", "shear_rate": float(shear_rate),
               "rotational_diffusivity": d_r, "stress_unit": su},
    )  # fmt: skip


def stress_analysis(time, stress, shear_rate: float, *, parts=None, order_S=None, rotational_diffusivity=None,
                    block: float = statistics.DEFAULT_BLOCK, start: float = statistics.DEFAULT_START) -> xr.Dataset:  # fmt: skip
    """``stress_series`` plus per-block values, means and 95% intervals of eta_r, N1, N2, S and the parts."""
    ds = stress_series(
        time, stress, shear_rate, parts=parts, order_S=order_S, rotational_diffusivity=rotational_diffusivity
    )
    names = [v for v in SUMMARY if v in ds]
    return ds.merge(
        statistics.summarise(ds, names, dim="series", time="time", block=block, start=start).squeeze("run", drop=True)
    )


SERIES_PARTS = {"virial": "series_stress_virial", "stresslet": "series_stress_stresslet",
                "brownian": "series_stress_brownian"}  # fmt: skip
"""The stress parts of a trajectory's in-run series, by name."""


class Stress(Analysis):
    """Kind ``stress``: ``stress_series`` of the written entries (``series_step >= 0``) of the in-run series."""

    name = "stress"
    description = "eta_r, N1, N2, S from the in-run stress series, block averaged (Eqs. 3.17-3.18)"
    parameters = (count("chunk", 100_000, "series entries read at a time"), BLOCK, START, END, ROTATIONAL_DIFFUSIVITY)
    ordered = WINDOW
    summary = SUMMARY
    time_dim = "series"
    needs = ("series_step", "series_time", "series_stress")

    def _compute(self, traj):
        ds, meta, p = traj.ds, traj.meta, self.values
        written = np.flatnonzero(np.asarray(ds["series_step"].values) >= 0)
        if written.size == 0:
            raise AnalysisError("trajectory", f"{meta.path} has no written series entries")
        d_r = effective_rotational_diffusivity(meta, p["rotational_diffusivity"])
        pieces = []
        for begin in range(0, written.size, p["chunk"]):
            sub = ds.isel(series=written[begin : begin + p["chunk"]])
            parts = {k: sub[v].values for k, v in SERIES_PARTS.items() if v in sub}
            order_S = sub["series_order_S"].values if "series_order_S" in sub else None
            pieces.append(stress_series(sub["series_time"].values, sub["series_stress"].values, meta.shear_rate,
                                        parts=parts, order_S=order_S, rotational_diffusivity=d_r))  # fmt: skip
        out = xr.concat(pieces, dim="series", data_vars="minimal", coords="minimal", compat="override")
        return out.assign_coords(series=np.arange(out.sizes["series"]))
