"""Twin of Fig. 3.7: eta_r - 1 against phi at each Pe with the thesis's stress model and with the spheroid's
(`stress`), 95% CI."""
from __future__ import annotations

from . import common as c
from .fig3_6_spheroid import plot_twin


FIGURES = ("fig3_7_spheroid",)


def plot(inp: c.FigureInput, args) -> None:
    plot_twin(args, inp, "volume_fraction", r"$\phi$", "peclet", lambda pe, points: {"curve": f"Pe = {pe:g}"},
              lambda j, pe, p: f"({chr(97 + j)}) $r_p = {p[0]['aspect_ratio']:g}$, Pe = {pe:g}")
