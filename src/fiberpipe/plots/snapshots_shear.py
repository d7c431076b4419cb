"""Figs. 3.10 and 3.11: snapshots under shear at several strains, one row per Pe."""
from __future__ import annotations

import numpy as np

from . import common as c


FIGURES = ("fig3_10", "fig3_11")


def plot(inp: c.FigureInput, args) -> None:
    """Figure ``inp.figure`` (fig3_10 or fig3_11: its entries of plots/thesis_values.py)."""
    pts = sorted(inp.points, key=lambda p: p["peclet"])
    n = int(inp.option("snapshots", 5))
    fig = c.plt.figure(figsize=(2.3 * n, 2.5 * len(pts)))
    rows, k = [], 0
    for i, pt in enumerate(pts):
        for j, g in enumerate(np.linspace(0.0, pt["t_end"], n)):
            frame = c.read_frame(pt["traj"], strain=float(g))
            ax = fig.add_subplot(len(pts), n, i * n + j + 1, projection="3d")
            lab = f"({chr(97 + k)})" if k < 26 else f"({k})"
            c.draw_rods(ax, frame, title=f"{lab} Pe = {pt['peclet']:g}, $\\gamma = {frame['strain']:.2g}$", linewidth=0.7)
            rows.append({**c.snapshot_row(frame, lab), "peclet": pt["peclet"], "volume_fraction": pt["volume_fraction"]})
            k += 1
    c.finish(fig, args, rows, inp, "rods coloured by |p_x| (red, flow), |p_y| (green, vorticity), |p_z| (blue, gradient)",
             thesis=inp.figure)
