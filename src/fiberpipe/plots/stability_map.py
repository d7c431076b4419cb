"""The stability map: largest stable dt* against the repulsion stiffness a_rep, one line per f_rep and one panel per
Pe, each point marked by how the next dt on the ladder failed.

Several maps (each made with its own ``--integrator``) are drawn beside each other in the same panels, one line style
per integrator (AB2 solid, split dash-dotted), on the f_rep values they share. Each integrator's own law is drawn beside
its points: AB2's contact-resolution law C / (a_rep^2 D_perp*) with C the map's median, the split's
step_laws.SPLIT_STABILITY_C_BROWNIAN / D_perp* (independent of a_rep).

Reads only the datasets written by ``fiberpipe stability-map``; writes the chart and the plotted numbers (CSV next to
it, same name; an ``integrator`` column when several maps are drawn). Usage:
    python -m fiberpipe.plots.stability_map OUT.png MAP.nc [MAP.nc ...]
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
from ..step_laws import SPLIT_STABILITY_C_BROWNIAN
from .common import COLOURS, FigureInput, layout, write_csv

FAILURE_MARKERS = {"overlap": ("x", "runaway overlap"), "orientation": ("^", "orientation jump"), "nan": ("s", "NaN")}
STABLE = ("o", "stable at the largest dt tried")
BELOW_LADDER = 5e-8
"""Where a cell whose every probe failed is drawn (the ladder starts at 1e-7)."""
LINE_STYLES = {"ab2": "-", "split": "-."}
"""The line of each integrator's map."""


def integrator_of(ds: xr.Dataset) -> str:
    """The scene key ``integrator`` the map was made with (ab2 when its base scene does not name one)."""
    return str(ast.literal_eval(ds.attrs["base_scene"]).get("integrator", "ab2"))


def rows(ds: xr.Dataset, f_rep=None) -> list[dict]:
    """One row per cell (of the f_rep values ``f_rep``, default all), with its integrator."""
    out = []
    for a in ds["a_rep"].values:
        for f in ds["f_rep"].values if f_rep is None else f_rep:
            for pe in ds["peclet"].values:
                cell = ds.sel(a_rep=a, f_rep=f, peclet=pe)
                out.append({"integrator": integrator_of(ds), "a_rep": float(a), "f_rep": float(f), "peclet": float(pe),
                            "dt_max": float(cell["dt_max"].values), "failure": str(cell["failure"].values)})
    return out


def contact_scale(ds: xr.Dataset, peclet: float) -> float:
    """a_rep^2 D_perp* dt of the Brownian step against the repulsion range is what the limit follows
    (fiberpipe.stability): returns 1/D_perp* of the base scene at this Pe, so that dt = C / (a_rep^2 D_perp*)."""
    rp = float(ast.literal_eval(ds.attrs["base_scene"])["aspect_ratio"])
    d_r = 1.0 if peclet < 1e-2 else 1.0 / peclet
    return 1.0 / short_time_diffusivities(rp, d_r)["D_perp0"]


def law_line(ax, ds: xr.Dataset, table: list[dict], pe: float, a_all: np.ndarray, style: str) -> str:
    """Draw the integrator's stability law in one panel; returns the panel title's note on it."""
    scale = contact_scale(ds, pe)
    if integrator_of(ds) == "split":  # dt_max D_perp* = const, set by the Brownian step against max_overlap
        ax.plot(a_all, np.full(a_all.shape, SPLIT_STABILITY_C_BROWNIAN * scale), style, color="0.3", lw=0.8,
                label=f"split: {SPLIT_STABILITY_C_BROWNIAN:g}" + r"$/D_\perp^*$ (step_laws)")
        return ""
    # the contact-resolution law dt = C / (a_rep^2 D_perp*), C the median over the cells (f_rep <= 150)
    cs = [r["dt_max"] * r["a_rep"] ** 2 / scale for r in table
          if r["peclet"] == pe and r["f_rep"] <= 150 and np.isfinite(r["dt_max"])]
    if not cs:
        return ""
    C = float(np.median(cs))
    ax.plot(a_all, C * scale / a_all**2, style, color="0.5", lw=0.8,
            label=r"$C/(a_{rep}^2 D_\perp^*)$, C: median over $f_{rep} \leq 150$")
    return f"; C = {C:.2g}"


def plot(maps, out: str) -> list[dict]:
    """Draw one map (a Dataset) or several (a list: one per integrator) into ``out``; returns the plotted rows."""
    maps = [maps] if isinstance(maps, xr.Dataset) else list(maps)
    several = len(maps) > 1
    shared = sorted(set.intersection(*(set(m["f_rep"].values.tolist()) for m in maps)))
    if not shared:
        raise ValueError("the maps share no f_rep value: nothing to draw beside each other")
    tables = [rows(m, shared if several else None) for m in maps]
    table = [r for t in tables for r in t]
    pes = sorted(set.union(*(set(m["peclet"].values.tolist()) for m in maps)))
    base = ast.literal_eval(maps[0].attrs["base_scene"])
    a_all = np.array(sorted(set.union(*(set(m["a_rep"].values.tolist()) for m in maps))), dtype=float)
    fig, axes = plt.subplots(1, len(pes), figsize=(4.2 * len(pes), 3.9), squeeze=False, sharey=True)
    seen = set()
    lines_of = [(m, t, f) for m, t in zip(maps, tables) for f in sorted({r["f_rep"] for r in t})]
    for ax, pe in zip(axes[0], pes):
        title = f"Pe = {pe:g}" + (" (t_s = 1/D_R)" if pe < 1e-2 else " (t_s = 1/shear rate)")
        for j, (m, t, f) in enumerate(lines_of):
            pts = [r for r in t if r["peclet"] == pe and r["f_rep"] == f]
            if not pts:
                continue
            name = integrator_of(m)
            style = LINE_STYLES.get(name, "-")
            a = np.array([r["a_rep"] for r in pts])
            dt = np.array([r["dt_max"] for r in pts])
            colour = COLOURS[j % len(COLOURS)]
            shift = 1.0 + 0.035 * (j - 1.5)  # side by side where lines coincide
            label = f"{name}, " * several + f"$f_{{rep}} = {f:g}$"
            ax.plot(a * shift, dt, style, color=colour, lw=0.9, label=label)
            for r in pts:
                marker, what = FAILURE_MARKERS.get(r["failure"], STABLE)
                # even the smallest dt of the ladder failed: drawn below it
                y = r["dt_max"] if np.isfinite(r["dt_max"]) else BELOW_LADDER
                ax.plot(r["a_rep"] * shift, y, marker, color=colour, mfc="none" if marker == "o" else colour, ms=6)
                seen.add((marker, what))
        for m, t in zip(maps, tables):
            if pe in m["peclet"].values:
                note = law_line(ax, m, t, pe, a_all, ":" if integrator_of(m) == "split" else "--")
                title += note.replace("; C", "; AB2 C") if several else note
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(a_all, [f"{x:g}" for x in a_all])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel(r"repulsion stiffness $a_{rep}$ (1/b)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="major", lw=0.3, alpha=0.5)
        ax.axhline(BELOW_LADDER * 1.4, color="0.6", lw=0.5, ls=":")
    axes[0, 0].set_ylabel(r"largest stable $\Delta t^*$")
    handles, labels = [], []
    for ax in axes[0]:  # every line and law once (a panel may lack a map's Pe)
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    markers = [plt.Line2D([], [], marker=m, color="0.3", ls="none", mfc="none" if m == "o" else "0.3", label=f"next dt: {lab}")
               for m, lab in sorted(seen)]
    names = " and ".join(("AB2" if integrator_of(m) == "ab2" else integrator_of(m)) for m in maps)
    steps = sorted({str(m.attrs.get("steps_per_probe")) for m in maps})
    note = (f"{names}, r_p = {base['aspect_ratio']:g}, N = {base['n_fibers']}, phi = {base['volume_fraction']:g} (random start), "
            f"max_overlap = {base.get('max_overlap', 0.6):g} b; {', '.join(steps)} steps per probe, "
            "bisection on the ladder 1e-7, 2e-7, 5e-7, ..., 5e-2")
    layout(fig, note, handles=handles + markers)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    columns = table if several else [{k: v for k, v in r.items() if k != "integrator"} for r in table]
    write_csv(str(Path(out).with_suffix(".csv")), columns,
              FigureInput("stability_map", [], title=f"largest stable dt* of {names} (fiberpipe stability-map)",
                          scale=f"{', '.join(steps)} steps per probe; base scenes "
                                + "; ".join(str(m.attrs.get("base_scene", "")) for m in maps)))
    return columns


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out, paths = argv[0], argv[1:]
    maps = []
    for path in paths:
        with xr.open_dataset(path) as ds:
            maps.append(ds.load())
    plot(maps if len(maps) > 1 else maps[0], out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
