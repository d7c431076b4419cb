"""Fig. 3.12: transient <S>, eta_r, N1/(eta0 D_R), N2/(eta0 D_R) against strain for the nematic-at-rest
suspensions (low phi: solid red, high phi: dotted blue), one column per Pe."""
from __future__ import annotations

from . import common as c
from .transient import block_series

QUANTITIES = [("S", r"$\langle S \rangle$"), ("eta_r", r"$\eta_r$"), ("N1_per_DR", r"$\langle N_1 \rangle/\eta_0 D_R$"),
              ("N2_per_DR", r"$\langle N_2 \rangle/\eta_0 D_R$")]


FIGURES = ('fig3_12',)


def plot(inp: c.FigureInput, args) -> None:
    pes, phis = inp.option("peclet"), inp.option("volume_fraction")
    fig, axes = c.plt.subplots(len(QUANTITIES), len(pes), figsize=(3.6 * len(pes), 2.2 * len(QUANTITIES)), squeeze=False,
                               sharex="col")
    rows = []
    styles = [{"color": "tab:red", "ls": "-"}, {"color": "tab:blue", "ls": ":"}]
    for curve in inp.points:
        j, k = pes.index(curve["peclet"]), phis.index(curve["volume_fraction"])
        ds = c.open_analysis(curve["files"]["stress"])
        block = inp.option("block_strain") or curve["t_end"] / 60.0
        b = block_series(ds, [q for q, _ in QUANTITIES], float(block))
        for i, (q, label) in enumerate(QUANTITIES):
            ax = axes[i, j]
            ax.plot(b["strain"], b[q], lw=1.1, label=f"$\\phi = {curve['volume_fraction']:g}$", **styles[k % 2])
            ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"({chr(97 + j)}) Pe = {curve['peclet']:g}", loc="left", fontsize=9)
                ax.set_ylim(0, 1)
            if i == len(QUANTITIES) - 1:
                ax.set_xlabel(r"$\gamma$")
        for n, g in enumerate(b["strain"]):
            rows.append({"peclet": curve["peclet"], "volume_fraction": curve["volume_fraction"], "strain": float(g),
                         **{q: float(b[q][n]) for q, _ in QUANTITIES}})
    axes[0, 0].legend(frameon=False, fontsize=7)
    for ax in axes.ravel():
        ax.axhline(0, color="0.85", lw=0.5)
    c.finish(fig, args, rows, inp, "N/(eta0 D_R) = N* Pe for t_s = 1/shear rate", thesis="fig3_12")
