"""Twin of Fig. 3.6: eta_r - 1 against Pe with the thesis's stress model and with the spheroid's (`stress`), 95% CI."""
from __future__ import annotations

import numpy as np

from . import common as c
from .fig3_6 import rheology_rows

FORMS = {"thesis": ("tab:red", "o", "stress: thesis (slender body, Eq. 2.131)"),
         "spheroid": ("tab:blue", "s", "stress: spheroid (Kim-Karrila, lambda Brownian stress)")}


def plot_twin(args, spec, x: str, xlabel: str, group_label, title) -> None:
    """eta_r - 1 against ``x`` for each group of points (a panel each) of ``spec["forms"]``, both stress forms on
    every panel; ``group_label(group)`` tags the CSV rows, ``title(j, group)`` heads panel j."""
    n_panels = len(spec["forms"]["thesis"])
    fig, axes = c.plt.subplots(1, n_panels, figsize=(4.4 * n_panels, 3.6), squeeze=False)
    rows = []
    for form, groups in spec["forms"].items():
        colour, marker, label = FORMS[form]
        for j, group in enumerate(groups):
            gr = rheology_rows(group["points"], {**group_label(group), "stress": form})
            gr.sort(key=lambda r: r[x])
            rows += gr
            ax = axes[0, j]
            c.errorbar(ax, np.array([r[x] for r in gr]), np.array([r["eta_r"] for r in gr]) - 1.0,
                       np.array([r["eta_r_ci95"] for r in gr]), marker=marker, color=colour, markerfacecolor="none",
                       label=label if j == 0 else None)
            ax.set_title(title(j, group), fontsize=8.5, loc="left")
    for ax in axes[0]:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        if x == "peclet":  # the time unit changes here (Eq. 2.60)
            ax.axvline(1e-2, color="0.8", lw=0.6, ls=":")
    axes[0, 0].set_ylabel(r"$\eta_r - 1$")
    axes[0, 0].legend(frameon=False, fontsize=7)
    c.finish(fig, args, rows, spec, "same points, two stress models (docs/simulator.md); bars: 95% CI of block averages")


def main(argv=None) -> int:
    args = c.parse_args(__doc__, argv)
    spec = c.load_spec(args.spec)
    plot_twin(args, spec, "peclet", "Pe", lambda panel: {"panel": panel["label"]},
              lambda j, p: f"{p['label']} $r_p = {p['aspect_ratio']:g}$, $\\phi = {p['volume_fraction']:g}$")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
