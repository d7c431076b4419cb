"""Fig. 4.4: relative viscosity eta_r against A_N for each mu: (a) never dried, (b) dried and rehydrated,
(c) Delta eta_r = eta_r,DR - eta_r,ND (block averages over 1000-1500 for ND and t4-t5 for DR, Sec. 4.3)."""
from __future__ import annotations

from . import chapter4


FIGURES = ("fig4_4",)


def plot(inp, args) -> None:
    chapter4.nd_dr_delta_figure(inp, args, "stress", "eta_r", r"\eta_r",
                                "eta_r = 1 + sigma_xz / shear rate (Sec. 4.2.4) while sheared")
