"""Twin of Fig. 3.6: eta_r - 1 against Pe with the thesis's stress model and with the spheroid's (`stress`), 95% CI."""
from __future__ import annotations

import numpy as np

from . import common as c
from .fig3_6 import rheology_rows

FORMS = {"thesis": ("tab:red", "o", "stress: thesis (slender body, Eq. 2.131)"),
         "spheroid": ("tab:blue", "s", "stress: spheroid (Kim-Karrila, lambda Brownian stress)")}


def main(argv=None) -> int:
    args = c.parse_args(__doc__, argv)
    spec = c.load_spec(args.spec)
    n_panels = len(spec["forms"]["thesis"])
    fig, axes = c.plt.subplots(1, n_panels, figsize=(4.6 * n_panels, 3.6), squeeze=False)
    rows = []
    for form, panels in spec["forms"].items():
        colour, marker, label = FORMS[form]
        for j, panel in enumerate(panels):
            pr = rheology_rows(panel["points"], {"panel": panel["label"], "stress": form})
            pr.sort(key=lambda r: r["peclet"])
            rows += pr
            ax = axes[0, j]
            c.errorbar(ax, np.array([r["peclet"] for r in pr]), np.array([r["eta_r"] for r in pr]) - 1.0,
                       np.array([r["eta_r_ci95"] for r in pr]), marker=marker, color=colour, markerfacecolor="none",
                       label=label if j == 0 else None)
            ax.set_title(f"{panel['label']} $r_p = {panel['aspect_ratio']:g}$, $\\phi = {panel['volume_fraction']:g}$",
                         fontsize=8.5, loc="left")
    for ax in axes[0]:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("Pe")
        ax.axvline(1e-2, color="0.8", lw=0.6, ls=":")
    axes[0, 0].set_ylabel(r"$\eta_r - 1$")
    axes[0, 0].legend(frameon=False, fontsize=7)
    c.finish(fig, args, rows, spec, "same points, two stress models (docs/simulator.md); bars: 95% CI of block averages")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
