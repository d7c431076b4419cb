"""The stability map of the explicit AB2 scheme: largest stable dt* against the repulsion stiffness a_rep, one line
per f_rep and one panel per Pe, each point marked by how the next dt on the ladder failed.

Reads only the dataset written by ``fiberpipe stability-map``; writes the chart and the plotted numbers (CSV next to
it, same name). Usage:
    python -m fiberpipe.plots.stability_map OUT.png MAP.nc
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
import xarray as xr

from ..physics.resistance import short_time_diffusivities
from .common import COLOURS, FigureInput, layout, write_csv

FAILURE_MARKERS = {"overlap": ("x", "runaway overlap"), "orientation": ("^", "orientation jump"), "nan": ("s", "NaN")}
STABLE = ("o", "stable at the largest dt tried")
BELOW_LADDER = 5e-8
"""Where a cell whose every probe failed is drawn (the ladder starts at 1e-7)."""


def rows(ds: xr.Dataset) -> list[dict]:
    out = []
    for a in ds["a_rep"].values:
        for f in ds["f_rep"].values:
            for pe in ds["peclet"].values:
                cell = ds.sel(a_rep=a, f_rep=f, peclet=pe)
                out.append({"a_rep": float(a), "f_rep": float(f), "peclet": float(pe),
                            "dt_max": float(cell["dt_max"].values), "failure": str(cell["failure"].values)})
    return out


def contact_scale(ds: xr.Dataset, peclet: float) -> float:
    """a_rep^2 D_perp* dt of the Brownian step against the repulsion range is what the limit follows
    (fiberpipe.stability): returns 1/D_perp* of the base scene at this Pe, so that dt = C / (a_rep^2 D_perp*)."""
    rp = float(ast.literal_eval(ds.attrs["base_scene"])["aspect_ratio"])
    d_r = 1.0 if peclet < 1e-2 else 1.0 / peclet
    return 1.0 / short_time_diffusivities(rp, d_r)["D_perp0"]


def plot(ds: xr.Dataset, out: str) -> list[dict]:
    table = rows(ds)
    pes = list(ds["peclet"].values)
    base = ast.literal_eval(ds.attrs["base_scene"])
    a_all = np.array(ds["a_rep"].values, dtype=float)
    fig, axes = plt.subplots(1, len(pes), figsize=(4.2 * len(pes), 3.9), squeeze=False, sharey=True)
    seen = set()
    for ax, pe in zip(axes[0], pes):
        for j, f in enumerate(ds["f_rep"].values):
            pts = [r for r in table if r["peclet"] == pe and r["f_rep"] == f]
            a = np.array([r["a_rep"] for r in pts])
            dt = np.array([r["dt_max"] for r in pts])
            colour = COLOURS[j % len(COLOURS)]
            shift = 1.0 + 0.035 * (j - 1.5)  # side by side where lines coincide
            ax.plot(a * shift, dt, "-", color=colour, lw=0.9, label=f"$f_{{rep}} = {f:g}$")
            for r in pts:
                marker, label = FAILURE_MARKERS.get(r["failure"], STABLE)
                # even the smallest dt of the ladder failed: drawn below it
                y = r["dt_max"] if np.isfinite(r["dt_max"]) else BELOW_LADDER
                ax.plot(r["a_rep"] * shift, y, marker, color=colour, mfc="none" if marker == "o" else colour, ms=6)
                seen.add((marker, label))
        # the contact-resolution law dt = C / (a_rep^2 D_perp*), C the median over the cells (f_rep <= 150)
        scale = contact_scale(ds, pe)
        cs = [r["dt_max"] * r["a_rep"] ** 2 / scale for r in table if r["peclet"] == pe and r["f_rep"] <= 150 and np.isfinite(r["dt_max"])]
        title = f"Pe = {pe:g}" + (" (t_s = 1/D_R)" if pe < 1e-2 else " (t_s = 1/shear rate)")
        if cs:
            C = float(np.median(cs))
            ax.plot(a_all, C * scale / a_all**2, "--", color="0.5", lw=0.8,
                    label=r"$C/(a_{rep}^2 D_\perp^*)$, C: median over $f_{rep} \leq 150$")
            title += f"; C = {C:.2g}"
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(a_all, [f"{x:g}" for x in a_all])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel(r"repulsion stiffness $a_{rep}$ (1/b)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
        ax.axhline(BELOW_LADDER * 1.4, color="0.6", lw=0.5, ls=":")
    axes[0, 0].set_ylabel(r"largest stable $\Delta t^*$")
    lines = axes[0, 0].get_legend_handles_labels()[0]  # the same f_rep lines and law in every panel
    markers = [plt.Line2D([], [], marker=m, color="0.3", ls="none", mfc="none" if m == "o" else "0.3", label=f"next dt: {lab}")
               for m, lab in sorted(seen)]
    note = (f"AB2, r_p = {base['aspect_ratio']:g}, N = {base['n_fibers']}, phi = {base['volume_fraction']:g} (random start), "
            f"max_overlap = {base.get('max_overlap', 0.6):g} b; {ds.attrs.get('steps_per_probe')} steps per probe, "
            "bisection on the ladder 1e-7, 2e-7, 5e-7, ..., 5e-2")
    layout(fig, note, handles=lines + markers)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    write_csv(str(Path(out).with_suffix(".csv")), table,
              FigureInput("stability_map", [], title="largest stable dt* of AB2 (fiberpipe stability-map)",
                          scale=f"{ds.attrs.get('steps_per_probe', '')} steps per probe; base scene {ds.attrs.get('base_scene', '')}"))
    return table


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out, path = argv[0], argv[1]
    with xr.open_dataset(path) as ds:
        plot(ds.load(), out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
