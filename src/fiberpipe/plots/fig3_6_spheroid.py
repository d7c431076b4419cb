"""Twin of Fig. 3.6: eta_r - 1 against Pe with the thesis's stress model and with the spheroid's (`stress`), 95% CI."""
from __future__ import annotations

import numpy as np

from . import common as c
from .fig3_6 import rheology_rows

FORMS = {"thesis": ("tab:red", "o", "stress: thesis (slender body, Eq. 2.131)"),
         "spheroid": ("tab:blue", "s", "stress: spheroid (Kim-Karrila, lambda Brownian stress)")}


FIGURES = ("fig3_6_spheroid",)


def plot_twin(args, inp: c.FigureInput, x: str, xlabel: str, group: str, group_label, title, *, styles=FORMS,
              column: str = "stress", order: bool = False, reference=None,
              note: str = "same points, two stress models (docs/simulator.md); bars: 95% CI of block averages") -> None:
    """eta_r - 1 against ``x`` for each group of points (column ``group``: a panel each) of every ``form`` (column
    ``form``, styled by ``styles[form]`` and named in the CSV column ``column``), every form on every panel;
    ``group_label(key, points)`` tags the CSV rows, ``title(j, key, points)`` heads panel j. ``order``: a second
    row with <S>; ``reference(ax, j, key, points)`` draws a theory line on panel j (points: the thesis form's)."""
    forms = dict(c.groups(inp.points, "form"))
    panels = c.groups(forms["thesis"], group)
    fig, axes = c.plt.subplots(2 if order else 1, len(panels), figsize=(4.4 * len(panels), 6.4 if order else 3.6),
                               squeeze=False)
    rows = []
    for form in sorted(forms, key=lambda f: f == "thesis"):  # the thesis's form drawn last, over the other
        colour, marker, label = styles[form]
        for j, (key, members) in enumerate(c.groups(forms[form], group)):
            gr = rheology_rows(members, {**group_label(key, members), column: form})
            gr.sort(key=lambda r: r[x])
            rows += gr
            xs = np.array([r[x] for r in gr])
            c.errorbar(axes[0, j], xs, np.array([r["eta_r"] for r in gr]) - 1.0, np.array([r["eta_r_ci95"] for r in gr]),
                       marker=marker, color=colour, markerfacecolor="none", label=label if j == 0 else None)
            axes[0, j].set_title(title(j, key, members), fontsize=8.5, loc="left")
            if order:
                c.errorbar(axes[1, j], xs, np.array([r["S"] for r in gr]), np.array([r["S_ci95"] for r in gr]),
                           marker=marker, color=colour, markerfacecolor="none")
    if reference is not None:
        for j, (key, members) in enumerate(panels):
            reference(axes[0, j], j, key, members)
    for ax in axes[0]:
        ax.set_yscale("log")
    for ax in axes.ravel():
        ax.set_xscale("log")
        if x == "peclet":  # the time unit changes here (Eq. 2.60)
            ax.axvline(1e-2, color="0.8", lw=0.6, ls=":")
    for ax in axes[-1]:
        ax.set_xlabel(xlabel)
    axes[0, 0].set_ylabel(r"$\eta_r - 1$")
    if order:
        for ax in axes[1]:
            ax.set_ylim(0, 1)
        axes[1, 0].set_ylabel(r"$\langle S \rangle$")
    axes[0, 0].legend(frameon=False, fontsize=7)
    c.finish(fig, args, rows, inp, note)


def panel_title(j: int, label, points) -> str:
    return f"{label or ''} $r_p = {points[0]['aspect_ratio']:g}$, $\\phi = {points[0]['volume_fraction']:g}$"


def plot(inp: c.FigureInput, args) -> None:
    plot_twin(args, inp, "peclet", "Pe", "panel", lambda label, points: {"panel": label}, panel_title)
