"""Fig. 3.2: long-time D_T* and D_R* (normalised by the isolated-fiber values) against phi at r_p = 5.

D_R from the aftereffect operator (Eq. 3.21: Tr <R> = 3 exp(-2 D_R t)) assumes an isotropic state; where the run is
orientationally ordered (<S> above the isotropic limit of analysis.phase, 0.22) the decay of Tr <R> measures the
confinement of the orientations, not rotational diffusion. Those D_R* are drawn apart (grey crosses) and flagged
in the CSV (``D_R_star_valid`` = 0) rather than joined to the curve.
"""
from __future__ import annotations

import numpy as np

from ..analysis.phase import THRESHOLDS
from . import common as c


FIGURES = ('fig3_2',)


def plot(inp: c.FigureInput, args) -> None:
    rows = []
    for pt in inp.points:
        ds = c.open_analysis(pt["files"]["diffusion"])
        dt, dt_ci = c.scalar_ci(ds, "D_T_norm")
        dr, dr_ci = c.scalar_ci(ds, "D_R_norm")
        S, S_ci = c.value_ci(c.open_analysis(pt["files"]["order"]), "S")
        rows.append({"volume_fraction": pt["volume_fraction"], "aspect_ratio": pt["aspect_ratio"], "n_fibers": pt["n_fibers"],
                     "init": pt["init"], "D_T_star": dt, "D_T_star_ci95": dt_ci, "D_R_star": dr, "D_R_star_ci95": dr_ci,
                     "D_T": float(np.ravel(ds["D_T"].values)[0]), "D_R": float(np.ravel(ds["D_R"].values)[0]),
                     "D_T0": float(np.ravel(ds["D_T0"].values)[0]), "D_R0": float(np.ravel(ds["D_R0"].values)[0]),
                     "S": S, "S_ci95": S_ci, "D_R_star_valid": int(S <= THRESHOLDS["S_isotropic_max"])})
    rows.sort(key=lambda r: r["volume_fraction"])
    phi = np.array([r["volume_fraction"] for r in rows])
    fig, ax = c.plt.subplots(figsize=(4.8, 3.9))
    c.errorbar(ax, phi, [r["D_T_star"] for r in rows], np.array([r["D_T_star_ci95"] for r in rows]), marker="o",
               color="tab:red", label=r"$D_T^*$", markerfacecolor="none")
    valid = np.array([r["D_R_star_valid"] == 1 for r in rows])
    dr = np.array([r["D_R_star"] for r in rows])
    dr_ci = np.array([r["D_R_star_ci95"] for r in rows])
    c.errorbar(ax, phi[valid], dr[valid], dr_ci[valid], marker="s", color="tab:blue", label=r"$D_R^*$",
               markerfacecolor="none")
    if (~valid).any():
        ax.plot(phi[~valid], dr[~valid], "x", color="0.5", ms=7,
                label=rf"$D_R^*$ of ordered runs ($\langle S\rangle > {THRESHOLDS['S_isotropic_max']}$): not a diffusivity")
    ax.set_xlabel(r"$\phi$")
    ax.set_ylabel(r"$D_T^*,\ D_R^*$")
    top = max([1.15] + [r[k] + (r[k + "_ci95"] if np.isfinite(r[k + "_ci95"]) else 0) for r in rows
                        for k in ("D_T_star", "D_R_star") if np.isfinite(r[k])])
    ax.set_ylim(0, min(top * 1.05, 3.0))
    ax.set_xlim(0, max(0.45, phi.max() * 1.1))
    ax.axhline(1.0, color="0.7", lw=0.6, ls=":")
    ax.legend(frameon=False, fontsize=7)
    ax.set_title(f"$r_p = {rows[0]['aspect_ratio']:g}$ (error bars: 95% CI)", fontsize=9)
    c.finish(fig, args, rows, inp, thesis="fig3_2")
