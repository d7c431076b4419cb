"""Twin of Fig. 3.7: eta_r - 1 against phi at each Pe with the thesis's stress model and with the spheroid's
(`stress`), 95% CI."""
from __future__ import annotations

from . import common as c
from .fig3_6_spheroid import plot_twin


def main(argv=None) -> int:
    args = c.parse_args(__doc__, argv)
    spec = c.load_spec(args.spec)
    plot_twin(args, spec, "volume_fraction", r"$\phi$", lambda curve: {"curve": f"Pe = {curve['peclet']:g}"},
              lambda j, cv: f"({chr(97 + j)}) $r_p = {cv['points'][0]['aspect_ratio']:g}$, Pe = {cv['peclet']:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
