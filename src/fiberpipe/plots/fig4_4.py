"""Fig. 4.4: relative viscosity eta_r against A_N for each mu: (a) never dried, (b) dried and rehydrated,
(c) Delta eta_r = eta_r,DR - eta_r,ND (block averages over 1000-1500 for ND and t4-t5 for DR, Sec. 4.3)."""
from __future__ import annotations

from . import chapter4


def main(argv=None) -> int:
    return chapter4.nd_dr_delta_figure(argv, __doc__, "stress", "eta_r", r"\eta_r",
                                       "eta_r = 1 + sigma_xz / shear rate (Sec. 4.2.4) while sheared", figure="fig4_4")


if __name__ == "__main__":
    raise SystemExit(main())
