"""Twin of Fig. 3.6: eta_r - 1 against Pe with the thesis's stress model and with the spheroid's (`stress`), 95% CI."""
from __future__ import annotations

import numpy as np

from . import common as c
from .fig3_6 import rheology_rows

FORMS = {"thesis": ("tab:red", "o", "stress: thesis (slender body, Eq. 2.131)"),
         "spheroid": ("tab:blue", "s", "stress: spheroid (Kim-Karrila, lambda Brownian stress)")}


def plot_twin(args, spec, x: str, xlabel: str, group_label, title, *, styles=FORMS, column: str = "stress",
              order: bool = False, reference=None,
              note: str = "same points, two stress models (docs/simulator.md); bars: 95% CI of block averages") -> None:
    """eta_r - 1 against ``x`` for each group of points (a panel each) of ``spec["forms"]`` (form -> groups, styled by
    ``styles[form]`` and named in the CSV column ``column``), every form on every panel; ``group_label(group)`` tags
    the CSV rows, ``title(j, group)`` heads panel j. ``order``: a second row with <S>; ``reference(ax, j, group)``
    draws a theory line on panel j (group: the first form's)."""
    groups_of = list(spec["forms"].values())
    n_panels = len(groups_of[0])
    fig, axes = c.plt.subplots(2 if order else 1, n_panels, figsize=(4.4 * n_panels, 6.4 if order else 3.6), squeeze=False)
    rows = []
    for form, groups in spec["forms"].items():
        colour, marker, label = styles[form]
        for j, group in enumerate(groups):
            gr = rheology_rows(group["points"], {**group_label(group), column: form})
            gr.sort(key=lambda r: r[x])
            rows += gr
            ax = axes[0, j]
            xs = np.array([r[x] for r in gr])
            c.errorbar(ax, xs, np.array([r["eta_r"] for r in gr]) - 1.0,
                       np.array([r["eta_r_ci95"] for r in gr]), marker=marker, color=colour, markerfacecolor="none",
                       label=label if j == 0 else None)
            ax.set_title(title(j, group), fontsize=8.5, loc="left")
            if order:
                c.errorbar(axes[1, j], xs, np.array([r["S"] for r in gr]), np.array([r["S_ci95"] for r in gr]),
                           marker=marker, color=colour, markerfacecolor="none")
    if reference is not None:
        for j, group in enumerate(groups_of[0]):
            reference(axes[0, j], j, group)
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
    c.finish(fig, args, rows, spec, note)


def main(argv=None) -> int:
    args = c.parse_args(__doc__, argv)
    spec = c.load_spec(args.spec)
    plot_twin(args, spec, "peclet", "Pe", lambda panel: {"panel": panel["label"]},
              lambda j, p: f"{p['label']} $r_p = {p['aspect_ratio']:g}$, $\\phi = {p['volume_fraction']:g}$")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
