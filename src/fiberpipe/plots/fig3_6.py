"""Fig. 3.6: block-averaged <S> and eta_r against Pe for two (r_p, phi), 95% CI error bars."""
from __future__ import annotations

import numpy as np

from . import common as c


def rheology_rows(points, extra: dict) -> list[dict]:
    rows = []
    for pt in points:
        ds = c.open_analysis(pt["files"]["stress"])
        eta, eta_ci = c.value_ci(ds, "eta_r")
        S, S_ci = c.value_ci(ds, "S")
        rows.append({**extra, "peclet": pt["peclet"], "aspect_ratio": pt["aspect_ratio"], "volume_fraction": pt["volume_fraction"],
                     "n_fibers": pt["n_fibers"], "t_end": pt["t_end"], "time_unit": pt["time_unit"], "eta_r": eta,
                     "eta_r_ci95": eta_ci, "S": S, "S_ci95": S_ci})
    return rows


FIGURES = ('fig3_6',)


def plot(inp: c.FigureInput, args) -> None:
    panels = c.groups(inp.points, "panel")
    fig, axes = c.plt.subplots(2, len(panels), figsize=(4.6 * len(panels), 6.4), squeeze=False)
    rows = []
    for j, (label, points) in enumerate(panels):
        pr = rheology_rows(points, {"panel": label})
        pr.sort(key=lambda r: r["peclet"])
        rows += pr
        pe = np.array([r["peclet"] for r in pr])
        eta = np.array([r["eta_r"] for r in pr])
        eta_ci = np.array([r["eta_r_ci95"] for r in pr])
        ax = axes[0, j]
        c.errorbar(ax, pe, eta, eta_ci, marker="o", color="tab:red", markerfacecolor="none")  # cut bars: marked
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel(r"$\eta_r$")
        ax.set_title(f"{label or ''} $r_p = {points[0]['aspect_ratio']:g}$, $\\phi = {points[0]['volume_fraction']:g}$"
                     f"  (thesis: {points[0].get('panel_thesis', '')})", fontsize=8.5, loc="left")
        bx = axes[1, j]
        c.errorbar(bx, pe, [r["S"] for r in pr], np.array([r["S_ci95"] for r in pr]), marker="s", color="tab:blue",
                   markerfacecolor="none")
        bx.set_xscale("log")
        bx.set_ylim(0, 1)
        bx.set_xlabel("Pe")
        bx.set_ylabel(r"$\langle S \rangle$")
        for a in (ax, bx):
            a.axvline(1e-2, color="0.8", lw=0.6, ls=":")
    c.finish(fig, args, rows, inp, "dotted: Pe = 1e-2 (time unit 1/D_R below, 1/shear rate above); bars: 95% CI of block averages", thesis="fig3_6")
