"""Twin of Fig. 3.6: eta_r - 1 against Pe with the thesis's stress model and with the spheroid's (`stress`), 95% CI."""
from __future__ import annotations

import numpy as np

from . import common as c
from .fig3_6 import rheology_rows

FORMS = {"thesis": ("tab:red", "o", "stress: thesis (slender body, Eq. 2.131)"),
         "spheroid": ("tab:blue", "s", "stress: spheroid (Kim-Karrila, lambda Brownian stress)")}


FIGURES = ("fig3_6_spheroid",)


def plot_twin(args, inp: c.FigureInput, x: str, xlabel: str, group: str, group_label, title) -> None:
    """eta_r - 1 against ``x`` for each group of points (column ``group``: a panel each) of every stress ``form``
    (column ``form``), both forms on every panel; ``group_label(key)`` tags the CSV rows, ``title(j, key, points)``
    heads panel j."""
    forms = dict(c.groups(inp.points, "form"))
    n_panels = len(c.groups(forms["thesis"], group))
    fig, axes = c.plt.subplots(1, n_panels, figsize=(4.4 * n_panels, 3.6), squeeze=False)
    rows = []
    for form in sorted(forms):  # spheroid first, the thesis's model drawn over it
        points = forms[form]
        colour, marker, label = FORMS[form]
        for j, (key, members) in enumerate(c.groups(points, group)):
            gr = rheology_rows(members, {**group_label(key), "stress": form})
            gr.sort(key=lambda r: r[x])
            rows += gr
            ax = axes[0, j]
            c.errorbar(ax, np.array([r[x] for r in gr]), np.array([r["eta_r"] for r in gr]) - 1.0,
                       np.array([r["eta_r_ci95"] for r in gr]), marker=marker, color=colour, markerfacecolor="none",
                       label=label if j == 0 else None)
            ax.set_title(title(j, key, members), fontsize=8.5, loc="left")
    for ax in axes[0]:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        if x == "peclet":  # the time unit changes here (Eq. 2.60)
            ax.axvline(1e-2, color="0.8", lw=0.6, ls=":")
    axes[0, 0].set_ylabel(r"$\eta_r - 1$")
    axes[0, 0].legend(frameon=False, fontsize=7)
    c.finish(fig, args, rows, inp, "same points, two stress models (docs/simulator.md); bars: 95% CI of block averages")


def plot(inp: c.FigureInput, args) -> None:
    plot_twin(args, inp, "peclet", "Pe", "panel", lambda label: {"panel": label},
              lambda j, label, p: f"{label or ''} $r_p = {p[0]['aspect_ratio']:g}$, $\\phi = {p[0]['volume_fraction']:g}$")
