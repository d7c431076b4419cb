"""Fig. 4.8: fibers in the largest cluster, <S>/N_fib, against A_N for each mu: (a) never dried (1200-1500),
(b) dried and rehydrated (t4-t5); clusters are fibers connected through segment pairs closer than h_nor."""
from __future__ import annotations

from . import chapter4
from . import common as c


FIGURES = ('fig4_8',)


def plot(inp: c.FigureInput, args) -> None:
    rows = chapter4.table(inp, "clusters", "largest_fraction")
    fig, axes = c.plt.subplots(1, 2, figsize=(8.4, 3.8))
    for ax, w, title in ((axes[0], "ND", "(a) never dried"), (axes[1], "DR", "(b) dried and rehydrated")):
        chapter4.plot_against_attraction(ax, rows, f"largest_fraction_{w}", rf"$\langle S_{{{w}}} \rangle / N_{{fib}}$", title)
        ax.set_ylim(0, 1.05)
    fig.suptitle(inp.title, fontsize=10)
    chapter4.finish(fig, args, rows, inp, "S: fibers of the largest cluster in each frame", thesis="fig4_8")
