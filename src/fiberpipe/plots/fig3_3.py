"""Fig. 3.3: snapshots of the four phases at r_p = 5 (last frame; rods coloured by |p_x|, |p_y|, |p_z|)."""
from __future__ import annotations

from . import common as c


FIGURES = ('fig3_3',)


def plot(inp: c.FigureInput, args) -> None:
    pts = inp.points
    ncol = min(len(pts), 4)
    nrow = -(-len(pts) // ncol)
    fig = c.plt.figure(figsize=(3.2 * ncol, 3.6 * nrow))
    rows = []
    for k, pt in enumerate(pts):
        frame = c.read_frame(pt["traj"])
        ax = fig.add_subplot(nrow, ncol, k + 1, projection="3d")
        name = pt.get("label") or ""
        found = c.phase_label(pt["files"]["phase"]) if "phase" in pt.get("files", {}) else ""
        c.draw_rods(ax, frame, title=f"({chr(97 + k)}) thesis: {name}, $\\phi = {pt['volume_fraction']:g}$\n"
                                     f"classified here: {found}, $t^* = {frame['time']:.3g}$")
        rows.append({**c.snapshot_row(frame, f"({chr(97 + k)})"), "phase_label": name, "phase_classified": found,
                     "volume_fraction": pt["volume_fraction"], "aspect_ratio": pt["aspect_ratio"], "init": pt["init"]})
    c.finish(fig, args, rows, inp, "colour: red = flow x, green = vorticity y, blue = gradient z component of p", thesis="fig3_3")
