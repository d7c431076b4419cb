"""Error against cost for the speed-accuracy sweeps (one panel per scene and observable, Pareto front marked).

Reads only the sweep datasets written by ``fiberpipe speed-accuracy``. Usage:
    python -m fiberpipe.plots.speed_accuracy OUT.png SWEEP.nc [SWEEP.nc ...]
"""
from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
import xarray as xr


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


def plot(datasets: list[xr.Dataset], out: str) -> None:
    panels = [(ds, name) for ds in datasets for name in observables(ds)]
    ncol = min(3, len(panels))
    nrow = int(np.ceil(len(panels) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
    for ax, (ds, name) in zip(axes.flat, panels):
        cost = ds["wall_s"].values
        err = ds[f"{name}_error"].values
        sem = ds[f"{name}_error_sem"].values
        dt = ds["dt"].values
        failed = ds["failure"].values != ""
        floor = np.nanmin(err[err > 0]) / 10 if np.any(err > 0) else 1e-8
        shown = np.where(err > 0, err, floor)
        ok = ~failed
        reference = ok & (err == 0)
        noise = ok & ~reference & np.isfinite(sem) & (err < 2 * sem)
        bias = ok & ~reference & ~noise
        yerr = np.where(np.isfinite(sem), sem, 0)
        if bias.any():
            ax.errorbar(cost[bias], shown[bias], yerr=yerr[bias], fmt="o", color="C0", capsize=3, label="error beyond 2 s.e.")
        if noise.any():
            ax.errorbar(cost[noise], shown[noise], yerr=yerr[noise], fmt="o", mfc="white", color="C0", capsize=3,
                        label="within 2 s.e. of the reference")
        if reference.any():
            ax.plot(cost[reference], shown[reference], "D", color="k", label="reference (error 0 by definition)")
        front = pareto(cost, np.where(ok, err, np.nan))
        if front.size:
            ax.plot(cost[front], shown[front], "-", color="C0", alpha=0.5, label="Pareto front")
        for c, e, d in zip(cost[ok], shown[ok], dt[ok]):
            ax.annotate(f"{d:g}", (c, e), textcoords="offset points", xytext=(4, 4), fontsize=7)
        if failed.any():
            ax.plot(cost[failed], np.full(failed.sum(), floor), "x", color="C3", ms=9, label="run failed (dt too large)")
        thesis = np.isclose(dt, ds.attrs.get("thesis_dt", 1e-6))
        if np.any(thesis & ok):
            ax.plot(cost[thesis & ok], shown[thesis & ok], "*", color="C1", ms=14, label="thesis dt* = 1e-6")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("wall time (s, CPU)")
        ax.set_ylabel(f"relative error of {name}")
        ax.set_title(ds.attrs["description"], fontsize=8)
        ax.legend(fontsize=6)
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
