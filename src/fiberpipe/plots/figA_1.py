"""Fig. A.1: D_T* and D_R* of dilute fibers at rest against the reduced mass m* (inertial model, appendix A).

Against the exact inertialess values (D* = 1: the resistance-function diffusivities the analysis normalises by),
the measured inertialess run of the same scene, and the Langevin prediction of what the analysis's fits give for
free fibers of mass m* over the same lag windows (fiberpipe.analysis.diffusion.inertial_fit).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..analysis.diffusion import inertia_negligible_below, inertial_fit
from . import common as c

PANELS = (("D_T_star", r"$D_T^*$", "(a)"), ("D_R_star", r"$D_R^*$", "(b)"))


FIGURES = ('figA_1',)


def plot(inp: c.FigureInput, args) -> None:
    rows = sorted((c.diffusion_row(p) for p in inp.points if p["role"] == "inertial"), key=lambda r: r["mass"])
    ref = c.diffusion_row(next(p for p in inp.points if p["role"] == "inertialess"))
    rp, fit = ref["aspect_ratio"], ref["fit"]
    window = {k: fit[k] for k in ("fit_start", "fit_end", "trace_threshold")}
    masses = np.array([r["mass"] for r in rows])
    limits = {tol: inertia_negligible_below(fit["lag"], rp, tol, **window) for tol in (0.01, 0.02)}
    low = min(masses.min() / 10, limits[0.01] / 3) if limits[0.01] > 0 else masses.min() / 10
    grid = np.logspace(np.log10(low), np.log10(masses.max()) + 0.5, 200)
    pred = [inertial_fit(fit["lag"], m, rp, **window) for m in grid]
    for r in rows:
        p = inertial_fit(r["fit"]["lag"], r["mass"], rp, **window)
        r["D_T_star_predicted"], r["D_R_star_predicted"] = p["D_T_norm"], p["D_R_norm"]
    fig, axes = c.plt.subplots(1, 2, figsize=(8.6, 3.8))
    for ax, (key, label, panel) in zip(axes, PANELS):
        c.errorbar(ax, masses, [r[key] for r in rows], np.array([r[key + "_ci95"] for r in rows]), marker="o",
                   color="tab:red", markerfacecolor="none", linestyle="none", label="inertial model (95% CI)")
        ax.plot(grid, [p[key.replace("_star", "_norm")] for p in pred], color="tab:red", lw=0.9, alpha=0.7,
                label="Langevin prediction for these fits")
        ax.axhline(1.0, color="k", lw=0.9, label="inertialess, exact (resistance functions)")
        lo, hi = ref[key] - ref[key + "_ci95"], ref[key] + ref[key + "_ci95"]
        ax.axhspan(lo, hi, color="tab:blue", alpha=0.15, lw=0)
        ax.axhline(ref[key], color="tab:blue", lw=0.9, ls="--", label="inertialess, measured (95% CI band)")
        ax.axvline(limits[0.01], color="0.5", lw=0.7, ls=":", label=f"1% bias below m* = {limits[0.01]:.2g}")
        ax.set_xscale("log")
        ax.set_xlabel(r"$m^*$")
        ax.set_ylabel(label)
        ax.set_ylim(0, max(1.25, max(r[key] + np.nan_to_num(r[key + "_ci95"]) for r in rows) * 1.05))
        ax.set_title(f"{panel} $r_p = {rp:g}$, $nL^3 = {ref['nL3']:g}$", fontsize=9)
    axes[0].legend(frameon=False, fontsize=6.5, loc="lower left")
    out = c.csv_rows(rows) + c.csv_rows([{**ref, "D_T_star_predicted": 1.0, "D_R_star_predicted": 1.0}])
    extra = (f"Inertia may be neglected (D_T*, D_R* biased < 1 % / 2 %) for m* <= {limits[0.01]:.2g} / {limits[0.02]:.2g} "
             f"with these fit windows (MSD lags {window['fit_start']:g}-{window['fit_end']:g}, D_R up to Tr R = {window['trace_threshold']:g}).")
    c.layout(fig, c.footer_text(inp, extra))
    c.save(fig, args, out, dataclasses.replace(inp, scale=f"{inp.scale}; {extra}"), thesis="figA_1")
