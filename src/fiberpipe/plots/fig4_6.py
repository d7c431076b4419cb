"""Fig. 4.6: stored elastic energy <E_elas> (Eq. 4.11, per fiber, k_b* units) at rest at the end of the runs against
A_N for each mu: (a) never dried, (b) dried and rehydrated, (c) Delta E_elas = DR - ND."""
from __future__ import annotations

from . import chapter4


FIGURES = ("fig4_6",)


def plot(inp, args) -> None:
    chapter4.nd_dr_delta_figure(inp, args, "elastic", "elastic_energy", r"E^{elas}",
                                "E_elas averaged over fibers, 1900-2000 (ND) and t6 - 100 to t6 (DR)")
