"""Twin of Fig. 3.6: eta_r - 1 and <S> against Pe with the thesis's law (f_rep, f_att in F_s, which scales with the
time unit) and with the repulsion held fixed in k_B T / b (`interaction.units: thermal`), with the zero-shear limit of
dilute Brownian spheroids of the same stress model; 95% CI."""
from __future__ import annotations

from . import common as c
from ..physics import stress
from ..physics.resistance import resistance_functions
from .fig3_6_spheroid import panel_title, plot_twin

FIGURES = ("fig3_6_thermal",)
UNITS = {"thesis": ("tab:red", "o", "units: thesis (f_rep in F_s, Eq. 3.7)"),
         "thermal": ("tab:green", "s", "units: thermal (f_rep in k_B T / b)")}


def dilute_limit(points: list[dict]) -> float:
    """eta_r of dilute Brownian spheroids at Pe -> 0 (1 + k_0 n l^3, physics.stress.dilute_zero_shear_viscosity)
    for the panel's r_p, phi and the stress form of its points."""
    rp = float(points[0]["aspect_ratio"])
    form = points[0].get("stress", "thesis")
    return stress.dilute_zero_shear_viscosity(form, rp, float(points[0]["volume_fraction"]), resistance_functions(rp))


def draw_dilute_limit(ax, j: int, label, points: list[dict]) -> None:
    pe = [float(p["peclet"]) for p in points]
    ax.hlines(dilute_limit(points) - 1.0, min(pe), 1.0, colors="0.3", linestyles="--", lw=0.9,
              label=r"dilute theory, Pe $\to$ 0: $[\eta]\,\phi$" if j == 0 else None)


def plot(inp: c.FigureInput, args) -> None:
    plot_twin(args, inp, "peclet", "Pe", "panel", lambda label, points: {"panel": label, "eta_r_dilute_pe0": dilute_limit(points)},
              panel_title, styles=UNITS, column="units", order=True, reference=draw_dilute_limit,
              note="same seeds; Pe < 1e-2 and Pe = 1: one run (the laws agree there); dashed: dilute Brownian spheroids"
                   " at Pe -> 0 (same stress form, physics.stress); eta_r - 1 <= 0 is off the log axis (in the CSV);"
                   " bars: 95% CI of block averages")
