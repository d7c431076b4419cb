"""Fig. 3.8: (a) transient <S> and eta_r against strain at high Pe (blocks of Delta gamma = 1), (b)-(f) snapshots."""
from __future__ import annotations

import numpy as np

from . import common as c
from .transient import block_series


FIGURES = ('fig3_8',)


def plot(inp: c.FigureInput, args) -> None:
    pt = inp.points[0]
    ds = c.open_analysis(pt["files"]["stress"])
    b = block_series(ds, ["S", "eta_r"], float(inp.option("block_strain") or 1.0))
    strains = inp.option("snapshot_strains") or list(np.linspace(0, pt["t_end"], 5))
    n = len(strains)
    fig = c.plt.figure(figsize=(max(10, 2.4 * n), 6.6))
    gs = fig.add_gridspec(2, n, height_ratios=[1.1, 1])
    ax = fig.add_subplot(gs[0, :])
    ax.plot(b["strain"], b["S"], "o-", color="tab:blue", ms=3, lw=1, label=r"$\langle S \rangle$")
    ax.set_xlabel(r"$\gamma$")
    ax.set_ylabel(r"$\langle S \rangle$", color="tab:blue")
    ax.set_ylim(0, 1)
    ax2 = ax.twinx()
    ax2.plot(b["strain"], b["eta_r"], "s-", color="tab:red", ms=3, lw=1, label=r"$\eta_r$")
    ax2.set_ylabel(r"$\eta_r$", color="tab:red")
    ax.set_title(f"(a) $r_p = {pt['aspect_ratio']:g}$, $\\phi = {pt['volume_fraction']:g}$, Pe = {pt['peclet']:g}; "
                 f"blocks of $\\Delta_B\\gamma = {inp.option('block_strain', 1.0):g}$", loc="left", fontsize=9)
    rows = [{"panel": "(a)", "strain": float(g), "S": float(s), "eta_r": float(e)} for g, s, e in zip(b["strain"], b["S"], b["eta_r"])]
    for k, g in enumerate(strains):
        frame = c.read_frame(pt["traj"], strain=float(g))
        axk = fig.add_subplot(gs[1, k], projection="3d")
        lab = f"({chr(98 + k)})"
        c.draw_rods(axk, frame, title=f"{lab} $\\gamma = {frame['strain']:.3g}$")
        ax.axvline(frame["strain"], color="0.7", lw=0.6, ls=":")
        ax.text(frame["strain"], 0.97, lab, fontsize=7, ha="center", va="top")
        rows.append(c.snapshot_row(frame, lab))
    c.finish(fig, args, rows, inp, "flow U = shear rate z e_x; rods coloured by |p_x| (red), |p_y| (green), |p_z| (blue)", thesis="fig3_8")
