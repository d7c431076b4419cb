"""Twin of Fig. 3.7: eta_r - 1 against phi at each Pe with the thesis's stress model and with the spheroid's
(`stress`), 95% CI."""
from __future__ import annotations

import numpy as np

from . import common as c
from .fig3_6 import rheology_rows
from .fig3_6_spheroid import FORMS


def main(argv=None) -> int:
    args = c.parse_args(__doc__, argv)
    spec = c.load_spec(args.spec)
    n_panels = len(spec["forms"]["thesis"])
    fig, axes = c.plt.subplots(1, n_panels, figsize=(4.2 * n_panels, 3.6), squeeze=False)
    rows = []
    for form, curves in spec["forms"].items():
        colour, marker, label = FORMS[form]
        for j, curve in enumerate(curves):
            cr = rheology_rows(curve["points"], {"curve": f"Pe = {curve['peclet']:g}", "stress": form})
            cr.sort(key=lambda r: r["volume_fraction"])
            rows += cr
            ax = axes[0, j]
            c.errorbar(ax, np.array([r["volume_fraction"] for r in cr]), np.array([r["eta_r"] for r in cr]) - 1.0,
                       np.array([r["eta_r_ci95"] for r in cr]), marker=marker, color=colour, markerfacecolor="none",
                       label=label if j == 0 else None)
            rp = curve["points"][0]["aspect_ratio"]
            ax.set_title(f"({chr(97 + j)}) $r_p = {rp:g}$, Pe = {curve['peclet']:g}", fontsize=8.5, loc="left")
    for ax in axes[0]:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(r"$\phi$")
    axes[0, 0].set_ylabel(r"$\eta_r - 1$")
    axes[0, 0].legend(frameon=False, fontsize=7)
    c.finish(fig, args, rows, spec, "same points, two stress models (docs/simulator.md); bars: 95% CI of block averages")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
