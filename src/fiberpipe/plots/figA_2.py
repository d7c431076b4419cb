"""Fig. A.2: D_T* and D_R* against the number density nL^3 (Eq. 2.122), inertial (one m*) and inertialess model.

The exact inertialess value of an isolated fiber (D* = 1) and the Langevin prediction for an isolated fiber of
the same m* over the analysis's fit windows (fiberpipe.analysis.diffusion.inertial_fit) mark the dilute limit.
"""
from __future__ import annotations

import matplotlib.ticker
import numpy as np

from ..analysis.diffusion import inertial_fit
from . import common as c
from .figA_1 import PANELS


FIGURES = ('figA_2',)


def plot(inp: c.FigureInput, args) -> None:
    mass = float(inp.option("mass"))
    series = {name: sorted((c.diffusion_row(p) for p in inp.points if p["role"] == name), key=lambda r: r["nL3"])
              for name in ("inertial", "inertialess")}
    first = series["inertialess"][0]
    fit = first["fit"]
    dilute = inertial_fit(fit["lag"], mass, first["aspect_ratio"], fit_start=fit["fit_start"], fit_end=fit["fit_end"],
                          trace_threshold=fit["trace_threshold"])
    fig, axes = c.plt.subplots(1, 2, figsize=(8.6, 3.8))
    styles = {"inertial": dict(marker="o", color="tab:red", label=f"inertial, $m^* = {mass:g}$"),
              "inertialess": dict(marker="s", color="tab:blue", label="inertialess")}
    for ax, (key, label, panel) in zip(axes, PANELS):
        for name, rows in series.items():
            x = np.array([r["nL3"] for r in rows]) * (1.04 if name == "inertial" else 1.0)  # side by side
            c.errorbar(ax, x, [r[key] for r in rows], np.array([r[key + "_ci95"] for r in rows]),
                       markerfacecolor="none", **styles[name])
        ax.axhline(1.0, color="k", lw=0.9, label="isolated fiber, inertialess (exact)")
        ax.axhline(dilute[key.replace("_star", "_norm")], color="tab:red", lw=0.8, ls=":",
                   label=f"isolated fiber, $m^* = {mass:g}$ (Langevin, these fits)")
        ax.set_xscale("log")
        ticks = [r["nL3"] for r in series["inertialess"]]
        ax.set_xticks(ticks, [f"{x:g}" for x in ticks])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel(r"$nL^3$")
        ax.set_ylabel(label)
        top = max(r[key] + np.nan_to_num(r[key + "_ci95"]) for rows in series.values() for r in rows)
        ax.set_ylim(0, max(1.2, top * 1.05))
        ax.set_title(f"{panel} $r_p = {first['aspect_ratio']:g}$ (error bars: 95% CI)", fontsize=9)
    axes[0].legend(frameon=False, fontsize=6.5, loc="lower left")
    out = [{"model": name, **r} for name, rows in series.items() for r in c.csv_rows(rows)]
    c.finish(fig, args, out, inp, thesis="figA_2")
