"""Fig. 4.9: DR clusters holding at least 80 % of the fibers, against A_N for each mu: (a) radius of gyration
R_g / L_box (R_g = sqrt(tr G_y), Eq. 4.13), (b) volume V / L_box^3 (V = 12^(3/2) sqrt(det G_y), the cuboid of the
same gyration tensor); frames of t4-t5 whose largest cluster is smaller are left out (no point: none qualified)."""
from __future__ import annotations

from . import chapter4
from . import common as c


FIGURES = ('fig4_9',)


def plot(inp: c.FigureInput, args) -> None:
    rows = chapter4.table(inp, "clusters", "rg_major", which=("dried",))
    for r, v in zip(rows, chapter4.table(inp, "clusters", "volume_major", which=("dried",))):
        r.update(v)
    fig, axes = c.plt.subplots(1, 2, figsize=(8.4, 3.8))
    chapter4.plot_against_attraction(axes[0], rows, "rg_major_DR", r"$\langle R_{g,DR} \rangle / L_{box}$", "(a) radius of gyration")
    chapter4.plot_against_attraction(axes[1], rows, "volume_major_DR", r"$\langle V_{DR} \rangle / L_{box}^3$", "(b) cluster volume")
    fig.suptitle(inp.title, fontsize=10)
    chapter4.finish(fig, args, rows, inp, f"clusters of >= {inp.option('major_fraction'):g} N_fib only", thesis="fig4_9")
