"""Fig. 4.5: snapshots (3-D rods coloured by orientation, as Figs. 3.3 and 3.9) of ND suspensions at t* = 1500
(thesis units) and DR suspensions at t1, t3, t4, t5, one row per (mu, A_N); x flow, y vorticity, z gradient. Each
frame is drawn in its own box (the DR box shrinks and grows)."""
from __future__ import annotations

from . import common as c


FIGURES = ('fig4_5',)


def plot(inp: c.FigureInput, args) -> None:
    cases = [{"never_dried": next(p for p in points if p["protocol"] == "nd"),
              "dried": next(p for p in points if p["protocol"] == "dr")} for _, points in c.groups(inp.points, "case")]
    for case, (mu, a_n) in zip(cases, inp.option("cases")):  # (mu, A_N) as the config gives them
        case.update(friction=mu, attraction=a_n)
    times = inp.option("times")
    columns = [("never_dried", t) for t in times["never_dried"]] + [("dried", t) for t in times["dried"]]
    fig = c.plt.figure(figsize=(2.3 * len(columns), 2.4 * len(cases) + 0.5))
    rows = []
    for i, case in enumerate(cases):
        for j, (which, t) in enumerate(columns):
            frame = c.read_frame(case[which]["traj"], time=t["time"])
            ax = fig.add_subplot(len(cases), len(columns), i * len(columns) + j + 1, projection="3d")
            label = f"({chr(97 + i)}) mu = {case['friction']:g}, A_N = {case['attraction']:g}: {t['label']}"
            c.draw_rods(ax, frame, title=f"{t['label']}: t* = {frame['time']:.3g}, L = {frame['box'][0]:.3g} b\n"
                                         f"$\\mu = {case['friction']:g}$, $A_N = {case['attraction']:g}$")  # fmt: skip
            rows.append({**c.snapshot_row(frame, label), "n_fibers": case[which]["n_fibers"],
                         "n_segments": len(frame["orientation"]), "friction": case["friction"],
                         "attraction": case["attraction"], "protocol": case[which]["protocol"],
                         "box_side": float(frame["box"][0])})  # fmt: skip
    fig.suptitle(inp.title, fontsize=10)
    c.finish(fig, args, rows, inp, thesis="fig4_5")
