"""Figure scripts of the workflow: ``python -m fiberpipe.plots FIG --points POINTS.tsv --png P --pdf F --csv C``.

Each plot module declares the figures it draws (``FIGURES = ("fig3_6", ...)``) and a function
``plot(inp, out)``: ``inp`` is a :class:`fiberpipe.plots.common.FigureInput` (the figure id, title, scale line,
options and its points: one row per plotted point with its parameters and analysis files), ``out`` the paths of
the PNG, the PDF and the CSV. It reads the analysis outputs named in the points (snapshots: one trajectory frame)
and writes the figure with the plotted numbers; see docs/workflow.md. :func:`figure_modules` is the registry,
read off the modules' declarations (without importing them: no matplotlib at workflow parse time).
"""
from __future__ import annotations

import ast
from functools import lru_cache
from pathlib import Path

PLOTS = Path(__file__).resolve().parent


@lru_cache(maxsize=None)
def _declared(path: Path) -> tuple[tuple[str, ...], set[str]]:
    """The ``FIGURES`` tuple of a module (empty without one) and the plot modules it imports (``from . import x``,
    ``from .x import y``)."""
    tree = ast.parse(path.read_text())
    figures, uses = (), set()
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "FIGURES" for t in node.targets):
            figures = tuple(ast.literal_eval(node.value))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            uses |= {node.module} if node.module else {a.name for a in node.names}
    return figures, uses


def figure_modules() -> dict[str, str]:
    """Figure id -> the plot module that draws it (each module's ``FIGURES``); a figure declared twice is an error."""
    found: dict[str, str] = {}
    for path in sorted(PLOTS.glob("*.py")):
        for fig in _declared(path)[0]:
            if fig in found:
                raise RuntimeError(f"figure {fig} is declared by plots/{found[fig]}.py and plots/{path.stem}.py")
            found[fig] = path.stem
    return found


def module_files(module: str) -> list[str]:
    """The source files a plot module runs: itself and the plot modules it imports, transitively (a figure is
    re-made when one of them changes)."""
    todo, seen = [module], set()
    while todo:
        m = todo.pop()
        if m in seen or not (PLOTS / f"{m}.py").exists():
            continue
        seen.add(m)
        todo += sorted(_declared(PLOTS / f"{m}.py")[1])
    return sorted(str(PLOTS / f"{m}.py") for m in seen)
