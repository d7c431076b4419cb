"""Error against cost for the speed-accuracy sweeps: one block of panels per scene (one panel per observable),
every sweep of a scene (backend, precision, integrator, machine) in its own colour and marker, the Pareto front
emphasised; a split sweep is measured against the AB2 reference like any other variant.

Each panel's y axis has three parts: the errors on a log scale, a bottom row for runs at error 0 or below the
scale (the reference run, a variant that matches it to round-off: its error in brackets) and a top row for runs
that blew up. Error bars are cut at the log scale's ends and the cut ends marked by a caret. One legend for the
figure. Reads only the sweep datasets written by ``fiberpipe speed-accuracy``. Usage:
    python -m fiberpipe.plots.speed_accuracy OUT.png SWEEP.nc [SWEEP.nc ...]
"""
from __future__ import annotations

import sys
import textwrap
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
import xarray as xr
from matplotlib.lines import Line2D

from ..engine.integrator import INTEGRATORS
from ..speed_accuracy import difference_sem
from .common import clip_error_bars

MARKERS = ["o", "s", "p", "h", "P", "d"]
"""One marker per variant (with its colour C0, C1, ...); the black diamond marks reference runs, the X failures,
triangles the cut ends of error bars."""
ROW = 0.1
"""The height of the bottom (error 0 or below the scale) and top (blew up) rows, as a fraction of the panel."""
NAMES = {"jeffery_period": "Jeffery period", "D_T_norm": "$D_T^*$", "D_R_norm": "$D_R^*$", "S": r"$\langle S\rangle$",
         "P_c": "$P_c$", "eta_r": r"$\eta_r$", "E_elas": "$E_{elas}$", "max_overlap": "largest overlap"}
PANELS_PER_ROW = 5
"""At most this many panels side by side (more when one scene has more observables)."""


def observables(ds: xr.Dataset) -> list[str]:
    return [v[: -len("_error")] for v in ds.data_vars if v.endswith("_error") and not v.endswith("_sem_error")]


def pareto(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of points not beaten in both cost and error, by increasing cost."""
    order = np.argsort(cost)
    best, front = np.inf, []
    for k in order:
        if np.isfinite(error[k]) and error[k] < best:
            front.append(k)
            best = error[k]
    return np.array(front, dtype=int)


def variant(ds: xr.Dataset) -> str:
    """'backend precision [integrator] (machine)' of a sweep; the integrator is named when it is not AB2."""
    machine = ds.attrs.get("machine", "CPU")
    integrator = ds.attrs.get("integrator", "ab2")
    scheme = "" if integrator == "ab2" else f" {integrator}"
    return f"{ds.attrs.get('backend', 'numpy')} {ds.attrs.get('precision', 'float64')}{scheme} ({machine})"


def errors_against(ds: xr.Dataset, ref: xr.Dataset, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Relative error of ``ds``'s values of ``name`` against the reference of sweep ``ref`` (its smallest completed
    dt, or the exact value), with the combined standard error. ``ds is ref``: the sweep's own stored errors."""
    if ds is ref:
        return ds[f"{name}_error"].values, ds[f"{name}_error_sem"].values
    r = float(ref[f"{name}_reference"])
    at = np.flatnonzero(ref[f"{name}_error"].values == 0)  # the reference run of ref (absent for an exact reference)
    r_sem = float(ref[f"{name}_sem"].values[at[0]]) if at.size else 0.0
    series = f"{name}_series"
    paired = ref.attrs.get("paired_errors") == "yes" and ds.attrs.get("paired_errors") == "yes"
    r_series = ref[series].values[at[0]] if paired and at.size and series in ref and series in ds else None
    v, e = ds[name].values, ds[f"{name}_sem"].values
    sem = np.array([difference_sem(ds[series].values[k] if r_series is not None else None, r_series, e[k], r_sem)
                    for k in range(v.size)])
    scale = abs(r) if r else 1.0
    return np.abs(v - r) / scale, sem / scale


@dataclass
class Runs:
    """One sweep's runs in one panel: cost, dt, error against the scene's reference and what kind of point each is."""

    ds: xr.Dataset
    cost: np.ndarray
    dt: np.ndarray
    err: np.ndarray
    sem: np.ndarray
    failed: np.ndarray
    reference: np.ndarray  # error 0 by definition
    below: np.ndarray  # completed, error at or below the scale's floor (not the reference)
    shown: np.ndarray  # completed, error on the log scale

    @classmethod
    def of(cls, ds: xr.Dataset, ref: xr.Dataset, name: str, floor: float) -> Runs:
        err, sem = errors_against(ds, ref, name)
        failed = ds["failure"].values != ""
        ok = ~failed & np.isfinite(err)
        reference = ok & (err == 0)
        below = ok & ~reference & (err <= floor)
        return cls(ds, ds["wall_s"].values, ds["dt"].values, err, sem, failed, reference, below,
                   ok & ~reference & ~below)


def floor_of(ref: xr.Dataset, name: str) -> float:
    """A tenth of the reference sweep's smallest nonzero error: a variant's error at or below it (a GPU float64
    run at the reference dt matches NumPy to ~1e-15) is drawn in the bottom row, with its value."""
    err = ref[f"{name}_error"].values[ref["failure"].values == ""]
    err = err[np.isfinite(err) & (err > 0)]
    return float(err.min()) / 10 if err.size else 0.0


def scale_limits(runs: list[Runs]) -> tuple[float, float]:
    """(lo, hi) of the log scale: half the smallest error to the highest bar top, at most ten times the largest
    error (and at least a decade)."""
    pts = np.concatenate([r.err[r.shown] for r in runs])
    if not pts.size:
        return 1e-8, 1e-6
    tops = np.concatenate([(r.err + r.sem)[r.shown] for r in runs])
    lo = pts.min() / 2
    hi = min(max(np.nanmax(tops, initial=0), pts.max() * 2), pts.max() * 10)
    return lo, max(hi, lo * 10)


def row_positions(lo: float, hi: float) -> tuple[tuple[float, float], float, float]:
    """The panel's y limits and the heights of the bottom and the top row, the log scale filling [lo, hi]."""
    span = np.log10(hi / lo) / (1 - 2 * ROW)
    pad = 10 ** (ROW * span)
    return (lo / pad, hi * pad), lo / pad**0.5, hi * pad**0.5


def draw_panel(ax, runs: list[Runs], floor: float, styles: dict[str, tuple[str, str]]) -> None:
    """Draw one observable of one scene (``runs[0]``: the reference sweep)."""
    lo, hi = scale_limits(runs)
    (ymin, ymax), y_bottom, y_top = row_positions(lo, hi)
    plotted = [np.where(r.shown, r.err, np.where(r.failed, y_top, y_bottom)) for r in runs]
    # the Pareto front of every completed run with an error (the reference's 0 is a definition, not a measurement)
    cost = np.concatenate([r.cost for r in runs])
    err = np.concatenate([np.where(r.shown | r.below, r.err, np.nan) for r in runs])
    y = np.concatenate(plotted)
    front = pareto(cost, err)
    if front.size:
        ax.step(cost[front], y[front], where="post", color="0.55", lw=6, alpha=0.35, solid_capstyle="round", zorder=1)
    starts = np.cumsum([0] + [r.dt.size for r in runs])
    sweep_of = np.searchsorted(starts, front, side="right") - 1
    on_front = {(int(k), int(i - starts[k])) for k, i in zip(sweep_of, front)}  # (sweep, run) pairs
    thesis = float(runs[0].ds.attrs.get("thesis_dt", 1e-6))
    for k, (r, yk) in enumerate(zip(runs, plotted)):
        colour, marker = styles[variant(r.ds)]
        done = r.shown | r.below | r.reference
        order = np.argsort(r.dt)
        line = order[done[order]]
        ax.plot(r.cost[line], yk[line], "-", color=colour, lw=0.8, alpha=0.6, zorder=2)
        noise = r.shown & np.isfinite(r.sem) & (r.err < 2 * r.sem)
        for sel, face in ((r.shown & ~noise, colour), (noise, "white")):
            if sel.any():
                ax.errorbar(r.cost[sel], r.err[sel], yerr=np.where(np.isfinite(r.sem[sel]), r.sem[sel], 0), fmt=marker,
                            color=colour, mfc=face, ms=6, capsize=2.5, lw=1, zorder=3)
        if r.below.any():
            ax.plot(r.cost[r.below], yk[r.below], marker, color=colour, ms=6, ls="none", zorder=3)
        if r.reference.any():
            ax.plot(r.cost[r.reference], yk[r.reference], "D", color="k", ms=6, ls="none", zorder=3)
        if r.failed.any():
            ax.plot(r.cost[r.failed], yk[r.failed], "X", color=colour, mec="k", mew=0.6, ms=8, ls="none", zorder=3)
        at_thesis = np.isclose(r.dt, thesis, rtol=1e-9, atol=0)
        if at_thesis.any():
            ax.plot(r.cost[at_thesis], yk[at_thesis], "*", mfc="none", mec="k", mew=0.8, ms=17, ls="none", zorder=5)
    # each dt labelled once: at its run on the front if there is one, else at the reference sweep's (else the
    # first); of the runs that blew up only the smallest dt (the stability limit: larger ones fail too)
    failed_dts = [d for r in runs for d in r.dt[r.failed].tolist()]
    label_at: dict[float, tuple[int, int]] = {}
    for k, r in enumerate(runs):
        for j, d in enumerate(r.dt.tolist()):
            if r.failed[j] and d != min(failed_dts):
                continue
            if d not in label_at or ((k, j) in on_front and label_at[d] not in on_front):
                label_at[d] = (k, j)
    for k, j in label_at.values():
        r = runs[k]
        text = f"{r.dt[j]:g}" + (f" ({r.err[j]:.0e})" if r.below[j] else "")
        ax.annotate(text, (r.cost[j], plotted[k][j]), textcoords="offset points", xytext=(4, 3), fontsize=6,
                    color=styles[variant(r.ds)][0] if k else "0.2", zorder=6)
    ax.set_yscale("log")
    ax.set_ylim(ymin, ymax)
    for y_edge in (lo, hi):
        ax.axhline(y_edge, color="0.75", lw=0.6, ls=":", zorder=0)
    clear = (ymin * (ymax / ymin) ** (ROW + 0.03), ymax / (ymax / ymin) ** (ROW + 0.03))  # away from the rows' labels
    decades = [t for t in matplotlib.ticker.LogLocator(subs=(1.0,) if hi / lo > 30 else (1.0, 2.0, 5.0)).tick_values(lo, hi)
               if clear[0] <= t <= clear[1]]
    sci = matplotlib.ticker.LogFormatterSciNotation(labelOnlyBase=False)
    bottom = f"≤{sci(float(f'{floor:.0e}'))}" if floor > 0 else "0"
    ax.set_yticks(decades + [y_bottom, y_top], [sci(t) for t in decades] + [bottom, "blew up"], fontsize=7)
    ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.tick_params(axis="x", labelsize=7)
    clip_error_bars(ax, (lo, hi))


def legend_entries(styles: dict[str, tuple[str, str]]) -> list[Line2D]:
    grey = "0.45"
    entries = [Line2D([], [], color=c, marker=m, ms=6, lw=0.8, label=v) for v, (c, m) in styles.items()]
    return entries + [
        Line2D([], [], color=grey, marker="o", ms=6, ls="none", label="error beyond 2 s.e. (a bias)"),
        Line2D([], [], color=grey, marker="o", mfc="white", ms=6, ls="none", label="within 2 s.e. of the reference (noise)"),
        Line2D([], [], color="0.55", lw=6, alpha=0.35, label="Pareto front: the cheapest run at each error level"),
        Line2D([], [], color="k", marker="*", mfc="none", ms=13, ls="none", label="the thesis's dt*"),
        Line2D([], [], color="k", marker="D", ms=5, ls="none",
               label="bottom row: the reference run (error 0) or a variant below the scale (its error in brackets)"),
        Line2D([], [], color=grey, marker="X", mec="k", mew=0.6, ms=8, ls="none",
               label="top row: the run blew up (dt too large), at its wall time to the failure"),
        Line2D([], [], color=grey, marker=10, ms=6, ls="none", label="error bar cut at the end of the scale"),
    ]


def rows_of(counts: list[int]) -> list[list[int]]:
    """Scenes (by index, in order) into rows of panels, at most PANELS_PER_ROW wide (wider for one larger scene)."""
    width = max([PANELS_PER_ROW, *counts])
    rows: list[list[int]] = [[]]
    for k, n in enumerate(counts):
        if rows[-1] and sum(counts[j] for j in rows[-1]) + n > width:
            rows.append([])
        rows[-1].append(k)
    return rows


def reference_first(name: str) -> tuple:
    """Sort key of variants: AB2 before any other integrator (the reference is an AB2 sweep), NumPy float64 first
    (the reference), then the other float64 ones, then by name."""
    ab2 = not any(f" {k} " in name for k in INTEGRATORS if k != "ab2")
    return not ab2, not name.startswith("numpy float64"), "float64" not in name, name


def chart(datasets: list[xr.Dataset]) -> plt.Figure:
    """The figure: per scene (sorted by its description) one panel per observable, every variant (a split sweep
    too) measured against the reference value of the scene's NumPy float64 AB2 sweep (without one: of another
    float64 AB2 sweep)."""
    scenes: dict[str, list[xr.Dataset]] = {}
    for ds in datasets:
        scenes.setdefault(ds.attrs["scene"], []).append(ds)
    groups = sorted(scenes.values(), key=lambda g: g[0].attrs["description"])
    for group in groups:
        group.sort(key=lambda d: reference_first(variant(d)))
    names = sorted({variant(d) for d in datasets}, key=reference_first)
    styles = {v: (f"C{k}", MARKERS[k % len(MARKERS)]) for k, v in enumerate(names)}
    counts = [len(observables(g[0])) for g in groups]
    rows = rows_of(counts)
    width = max(sum(counts[j] for j in row) for row in rows)
    fig = plt.figure(figsize=(3.1 * width, 3.3 * len(rows) + 1.0), layout="constrained")
    top, *blocks = fig.subfigures(len(rows) + 1, 1, height_ratios=[1.0] + [3.3] * len(rows))
    for block, row in zip(blocks, rows):
        used = sum(counts[j] for j in row)
        ratios = [counts[j] for j in row] + ([width - used] if used < width else [])
        cells = np.atleast_1d(block.subfigures(1, len(ratios), width_ratios=ratios, wspace=0.02))
        for cell, j in zip(cells, row):
            group, obs = groups[j], observables(groups[j][0])
            axes = np.atleast_1d(cell.subplots(1, len(obs), sharex=True))
            for ax, name in zip(axes, obs):
                floor = floor_of(group[0], name)
                draw_panel(ax, [Runs.of(ds, group[0], name, floor) for ds in group if name in ds], floor, styles)
                ax.set_title(NAMES.get(name, name), fontsize=9)
                ax.set_xlabel("wall time (s)", fontsize=8)
            axes[0].set_ylabel("relative error", fontsize=8)
            cell.suptitle(textwrap.fill(group[0].attrs["description"], 44 * len(obs)), fontsize=8.5)
    entries = legend_entries(styles)
    top.legend(handles=entries, loc="center", ncol=3, fontsize=7.5, frameon=False, columnspacing=1.5)
    top.suptitle("Relative error against wall time; labels: dt*; bars: standard error of the difference from the "
                 "reference", fontsize=10)
    return fig


def plot(datasets: list[xr.Dataset], out: str) -> None:
    fig = chart(datasets)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out, paths = argv[0], argv[1:]
    plot([xr.open_dataset(p) for p in paths], out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
