"""``python -m fiberpipe.plots FIG --points POINTS.tsv [--title T] [--scale S] [--option KEY=JSON ...]
--png P --pdf F --csv C``: draw figure FIG with the module that declares it (fiberpipe.plots.figure_modules)."""
from __future__ import annotations

import importlib

from . import figure_modules


def main(argv=None) -> int:
    from . import common as c

    modules = figure_modules()
    args = c.parse_args(__doc__, sorted(modules), argv)
    inp = c.figure_input(args)
    importlib.import_module(f"fiberpipe.plots.{modules[args.figure]}").plot(inp, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
