"""Fig. 4.7: intensity of segregation <I> (Eq. 4.12, cubic bins of side r_ps b) against A_N for each mu:
(a) never dried, (b) dried and rehydrated, (c) Delta I = DR - ND (1000-1500 for ND, t4-t5 for DR)."""
from __future__ import annotations

from . import chapter4


FIGURES = ("fig4_7",)


def plot(inp, args) -> None:
    chapter4.nd_dr_delta_figure(inp, args, "segregation", "intensity", "I", "bins of side r_ps b in each frame's box")
