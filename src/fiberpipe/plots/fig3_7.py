"""Fig. 3.7: block-averaged eta_r and <S> against phi at Pe = 1, 10, 100 (95% CI error bars)."""
from __future__ import annotations

import numpy as np

from . import common as c
from .fig3_6 import rheology_rows


FIGURES = ('fig3_7',)


def plot(inp: c.FigureInput, args) -> None:
    fig, (ax, bx) = c.plt.subplots(1, 2, figsize=(9.5, 3.9))
    rows = []
    for k, (pe, points) in enumerate(c.groups(inp.points, "peclet")):
        cr = rheology_rows(points, {"curve": f"Pe = {pe:g}"})
        cr.sort(key=lambda r: r["volume_fraction"])
        rows += cr
        phi = np.array([r["volume_fraction"] for r in cr])
        style = {"marker": c.MARKERS[k], "color": c.COLOURS[k], "label": f"Pe = {pe:g}", "markerfacecolor": "none"}
        c.errorbar(ax, phi, [r["eta_r"] for r in cr], np.array([r["eta_r_ci95"] for r in cr]), **style)
        c.errorbar(bx, phi, [r["S"] for r in cr], np.array([r["S_ci95"] for r in cr]), **style)
    for a in (ax, bx):
        a.set_xscale("log")
        a.set_xlabel(r"$\phi$")
    ax.set_ylabel(r"$\eta_r$")
    bx.set_ylabel(r"$\langle S \rangle$")
    bx.set_ylim(0, 1)
    ax.legend(frameon=False, fontsize=8)
    rp = inp.points[0]["aspect_ratio"]
    ax.set_title(f"(a) $r_p = {rp:g}$", loc="left", fontsize=9)
    bx.set_title(f"(b) $r_p = {rp:g}$", loc="left", fontsize=9)
    c.finish(fig, args, rows, inp, "bars: 95% CI of block averages", thesis="fig3_7")
