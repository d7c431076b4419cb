"""Fig. 3.9: snapshots of the suspensions that are nematic at rest (end of the run at rest), with <S>."""
from __future__ import annotations

from . import common as c


FIGURES = ('fig3_9',)


def plot(inp: c.FigureInput, args) -> None:
    pts = inp.points
    fig = c.plt.figure(figsize=(3.4 * len(pts), 3.6))
    rows = []
    for k, pt in enumerate(pts):
        frame = c.read_frame(pt["traj"])
        S, S_ci = c.value_ci(c.open_analysis(pt["files"]["order"]), "S")
        ax = fig.add_subplot(1, len(pts), k + 1, projection="3d")
        c.draw_rods(ax, frame, title=f"({chr(97 + k)}) $\\phi = {pt['volume_fraction']:g}$ ($\\phi^* = "
                                     f"{pt['reduced_volume_fraction']:.2f}$), $\\langle S \\rangle = {S:.2f}$")
        rows.append({**c.snapshot_row(frame, f"({chr(97 + k)})"), "volume_fraction": pt["volume_fraction"],
                     "phi_star": pt["reduced_volume_fraction"], "S": S, "S_ci95": S_ci})
    c.finish(fig, args, rows, inp, thesis="fig3_9")
