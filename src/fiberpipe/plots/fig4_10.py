"""Fig. 4.10: surface separation <h> of segment pairs of different fibers in contact (h < h_nor), at rest at the
end of the runs, against A_N for each mu: (a) DR with the mechanical-equilibrium separation of Eq. 4.4 (crosses),
(b) Delta h = h_DR - h_ND, (c) the DR histogram of h at the largest A_N with h_eq marked."""
from __future__ import annotations

import numpy as np

from ..physics.flexible import equilibrium_separation
from ..scene import FLEXIBLE_DEFAULTS
from . import chapter4
from . import common as c

THESIS_LAW = FLEXIBLE_DEFAULTS["interaction"]
"""Eq. 4.4 of Ch. 4 (the scene defaults), overridden by a config's ``interaction``."""


def h_eq(row: dict) -> float:
    law = {**THESIS_LAW, **row.get("interaction", {})}
    return equilibrium_separation(law["f_rep"], law["a_rep"], row["attraction"], law["a_att"])


FIGURES = ('fig4_10',)


def plot(inp: c.FigureInput, args) -> None:
    rows = chapter4.table(inp, "elastic", "mean_h")
    dried = {(p["friction"], p["attraction"]): p for p in inp.points if p["protocol"] == "dr"}
    for r in rows:
        r["h_eq"] = h_eq(dried[(r["friction"], r["attraction"])])
    fig, axes = c.plt.subplots(1, 3, figsize=(12.0, 3.8))
    chapter4.plot_against_attraction(axes[0], rows, "mean_h_DR", r"$\langle h_{DR} \rangle$ (b)", "(a) dried and rehydrated")
    eq = sorted({(r["attraction"], r["h_eq"]) for r in rows})
    axes[0].plot([a for a, _ in eq], [h for _, h in eq], "x", color="tab:cyan", ms=8, mew=2, label="$h_{eq}$ (Eq. 4.4)")
    axes[0].legend(fontsize=7, frameon=False)
    chapter4.plot_against_attraction(axes[1], rows, "delta_mean_h", r"$\Delta h$ (b)", "(b) DR - ND", zero_line=True)
    a_max = max(inp.option("attraction"))
    ax = axes[2]
    for k, mu in enumerate(inp.option("friction")):
        row = dried[(mu, a_max)]
        ds = c.open_analysis(row["files"]["elastic"])
        hist = np.nanmean(ds["h_histogram_block"].values, axis=(0, 1))
        h = ds["h"].values
        ax.step(h, hist / max(hist.sum(), 1e-300) / (h[1] - h[0]), where="mid", color=c.COLOURS[k], lw=1,
                label=rf"$\mu = {mu:g}$")  # fmt: skip
    if np.isfinite(h_eq(row)):
        ax.axvline(h_eq(row), color="tab:cyan", lw=1.2, ls="--", label=rf"$h_{{eq}}$ at $A_N = {a_max:g}$ (panel c)")
    ax.set_xlabel("h (b)")
    ax.set_ylabel("pdf of h (1/b)")
    ax.set_title(f"(c) DR, $A_N = {a_max:g}$", fontsize=9, loc="left")
    ax.legend(fontsize=7, frameon=False)
    fig.suptitle(inp.title, fontsize=10)
    chapter4.finish(fig, args, rows, inp, "h_eq: no point for A_N = 0 (pure repulsion)", thesis="fig4_10")
