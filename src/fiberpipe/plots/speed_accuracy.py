"""Error against cost for the speed-accuracy sweeps (one panel per scene and observable, Pareto front marked).

Reads only the sweep datasets written by ``fiberpipe speed-accuracy``. Usage:
    python -m fiberpipe.plots.speed_accuracy OUT.png SWEEP.nc [SWEEP.nc ...]
"""
from __future__ import annotations

import sys
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
import xarray as xr

from ..speed_accuracy import difference_sem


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
    """'backend precision (machine)' of a sweep."""
    machine = ds.attrs.get("machine", "CPU")
    return f"{ds.attrs.get('backend', 'numpy')} {ds.attrs.get('precision', 'float64')} ({machine})"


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


def plot(datasets: list[xr.Dataset], out: str) -> None:
    """One panel per scene and observable; every sweep of that scene (backend, precision, machine) in its own
    colour, all measured against the NumPy float64 sweep's reference where there is one."""
    scenes: dict[str, list[xr.Dataset]] = {}
    for ds in datasets:
        scenes.setdefault(ds.attrs["scene"], []).append(ds)
    panels = []
    for group in scenes.values():
        group.sort(key=lambda d: (not variant(d).startswith("numpy float64"), variant(d)))
        panels += [(group, name) for name in observables(group[0])]
    ncol = min(3, len(panels))
    nrow = int(np.ceil(len(panels) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
    for ax, (group, name) in zip(axes.flat, panels):
        ref = group[0]
        every = [(ds, *errors_against(ds, ref, name)) for ds in group if name in ds]
        # the axis follows the reference sweep's own errors: a variant that agrees with it far below them (a GPU
        # float64 run at the reference dt matches NumPy to ~1e-15) is drawn at the floor as a down-triangle
        positive = next((e[e > 0] for _, e, _ in every if np.any(e > 0)), np.array([]))  # reference sweep first
        floor = np.nanmin(positive) / 10 if positive.size else 1e-8
        for k, (ds, err, sem) in enumerate(every):
            colour, tag = f"C{k}", variant(ds) if len(every) > 1 else ""
            cost, dt = ds["wall_s"].values, ds["dt"].values
            failed = ds["failure"].values != ""
            shown = np.where(err > floor, err, floor)
            ok = ~failed
            reference = ok & (err == 0)
            below = ok & ~reference & (err <= floor)
            noise = ok & ~reference & ~below & np.isfinite(sem) & (err < 2 * sem)
            bias = ok & ~reference & ~below & ~noise
            if below.any():
                ax.plot(cost[below], shown[below], "v", color=colour, ms=7,
                        label=f"{tag} below the axis (error in brackets)".strip())
            yerr = np.where(np.isfinite(sem), sem, 0)
            if bias.any():
                ax.errorbar(cost[bias], shown[bias], yerr=yerr[bias], fmt="o", color=colour, capsize=3,
                            label=f"{tag} error beyond 2 s.e.".strip())
            if noise.any():
                ax.errorbar(cost[noise], shown[noise], yerr=yerr[noise], fmt="o", mfc="white", color=colour, capsize=3,
                            label=f"{tag} within 2 s.e. of the reference".strip())
            if reference.any():
                ax.plot(cost[reference], shown[reference], "D", color="k" if k == 0 else colour,
                        label="reference (error 0 by definition)" if k == 0 else None)
            front = pareto(cost, np.where(ok, err, np.nan))
            if front.size:
                ax.plot(cost[front], shown[front], "-", color=colour, alpha=0.5, label="Pareto front" if k == 0 else None)
            for c, e, d, low, true in zip(cost[ok], shown[ok], dt[ok], below[ok], err[ok]):
                ax.annotate(f"{d:g} ({true:.0e})" if low else f"{d:g}", (c, e), textcoords="offset points", xytext=(4, 4),
                            fontsize=6, color=colour)
            if failed.any():
                ax.plot(cost[failed], np.full(failed.sum(), floor), "x", color=colour, ms=9,
                        label=f"{tag} run failed (dt too large)".strip())
            thesis = np.isclose(dt, ds.attrs.get("thesis_dt", 1e-6))
            if np.any(thesis & ok):
                ax.plot(cost[thesis & ok], shown[thesis & ok], "*", color="C1", ms=14 if k == 0 else 9,
                        label=f"thesis dt* = {ds.attrs.get('thesis_dt', 1e-6):g}" if k == 0 else None)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("wall time (s)" + ("" if len(every) > 1 else f", {variant(ref)}"))
        ax.set_ylabel(f"relative error of {name}")
        ax.set_title(textwrap.fill(ref.attrs["description"], 60), fontsize=8)
        ax.legend(fontsize=5)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out, paths = argv[0], argv[1:]
    plot([xr.open_dataset(p) for p in paths], out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
