"""Fig. 4.3: Delta eta_r(t*) = eta_r,DR(t*) - <eta_r,ND> over the rehydrated, sheared region t4 < t* <= t5 for one
mu and each A_N: DR block averages (thesis: blocks of 10) minus the ND run's average (1000-1500)."""
from __future__ import annotations

import numpy as np

from ..analysis.statistics import t_interval
from . import common as c


FIGURES = ('fig4_3',)


def plot(inp: c.FigureInput, args) -> None:
    fig, ax = c.plt.subplots(figsize=(6.4, 4.2))
    rows = []
    mu = inp.option("transient_friction")
    for k, a_n in enumerate(inp.option("attraction")):
        nd, dr = (next(p for p in inp.points if p["attraction"] == a_n and p["protocol"] == which) for which in ("nd", "dr"))
        eta_nd, ci_nd = c.value_ci(c.open_analysis(nd["files"]["stress"]), "eta_r")
        ds = c.open_analysis(dr["files"]["stress"])
        window = dr["analysis"]["stress"]
        blocks = ds["eta_r_block"].values  # (run, block)
        mean, half, _ = t_interval(blocks, axis=0)  # over DR seeds (NaN with one)
        t = np.nanmean(ds["block_start"].values, axis=0) + 0.5 * window["block"]
        delta = mean - eta_nd
        c.errorbar(ax, t, delta, np.asarray(half), marker=c.MARKERS[k % len(c.MARKERS)], color=c.COLOURS[k % len(c.COLOURS)],
                   markersize=3, markerfacecolor="none", label=rf"$A_N = {a_n:g}$")  # fmt: skip
        rows += [{"friction": mu, "attraction": a_n, "t": float(ti), "delta_eta_r": float(d),
                  "delta_eta_r_ci95": float(h), "eta_r_ND": eta_nd, "eta_r_ND_ci95": ci_nd} for ti, d, h in zip(t, delta, half)]  # fmt: skip
    ax.axhline(0.0, color="0.6", lw=0.6, ls=":")
    ax.set_xlabel(r"$t^*$")
    ax.set_ylabel(r"$\Delta\eta_r$")
    ax.set_title(inp.title, fontsize=9, loc="left")
    ax.legend(fontsize=7, frameon=False, ncol=2)
    c.finish(fig, args, rows, inp, "points: DR block averages of eta_r minus the ND mean; bars: 95% CI over DR seeds "
                                    "(none with one seed)", thesis="fig4_3")  # fmt: skip
