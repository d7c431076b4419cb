"""Twin of Fig. 3.6: eta_r - 1 and <S> against Pe with the thesis's law (f_rep, f_att in F_s, which scales with the
time unit) and with the repulsion held fixed in k_B T / b (`interaction.units: thermal`), with the zero-shear limit of
dilute Brownian spheroids of the same stress model; 95% CI."""
from __future__ import annotations

from . import common as c
from ..physics import stress
from ..physics.resistance import resistance_functions
from .fig3_6_spheroid import plot_twin

UNITS = {"thesis": ("tab:red", "o", "units: thesis (f_rep in F_s, Eq. 3.7)"),
         "thermal": ("tab:green", "s", "units: thermal (f_rep in k_B T / b)")}


def dilute_limit(panel: dict) -> float:
    """eta_r of dilute Brownian spheroids at Pe -> 0 (1 + k_0 n l^3, physics.stress.dilute_zero_shear_viscosity)
    for the panel's r_p, phi and the stress form of its points."""
    rp = float(panel["aspect_ratio"])
    form = panel["points"][0].get("stress", "thesis")
    return stress.dilute_zero_shear_viscosity(form, rp, float(panel["volume_fraction"]), resistance_functions(rp))


def draw_dilute_limit(ax, j: int, panel: dict) -> None:
    pe = [float(p["peclet"]) for p in panel["points"]]
    ax.hlines(dilute_limit(panel) - 1.0, min(pe), 1.0, colors="0.3", linestyles="--", lw=0.9,
              label=r"dilute theory, Pe $\to$ 0: $[\eta]\,\phi$" if j == 0 else None)


def main(argv=None) -> int:
    args = c.parse_args(__doc__, argv)
    spec = c.load_spec(args.spec)
    plot_twin(args, spec, "peclet", "Pe", lambda p: {"panel": p["label"], "eta_r_dilute_pe0": dilute_limit(p)},
              lambda j, p: f"{p['label']} $r_p = {p['aspect_ratio']:g}$, $\\phi = {p['volume_fraction']:g}$",
              styles=UNITS, column="units", order=True, reference=draw_dilute_limit,
              note="same seeds; Pe < 1e-2 and Pe = 1: one run (the laws agree there); dashed: dilute Brownian spheroids"
                   " at Pe -> 0 (same stress form, physics.stress); eta_r - 1 <= 0 is off the log axis (in the CSV);"
                   " bars: 95% CI of block averages")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
