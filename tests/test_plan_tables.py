"""The plan as tables (workflow/scripts/plan_tables.py) and the registry of figures (fiberpipe.plots): what the
rules read is what the planner decided, a broken table fails naming where, and every planned figure has exactly
one plot module. The planner's modules import each other without a cycle."""
from __future__ import annotations

import ast
import shlex
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "workflow" / "scripts"
sys.path.insert(0, str(SCRIPTS))
import fiberplan  # noqa: E402
import plan_tables  # noqa: E402

from fiberpipe.plots import figure_modules, module_files  # noqa: E402
from fiberpipe.plots.common import read_points  # noqa: E402


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    work = tmp_path_factory.mktemp("plan")
    plan = fiberplan.build(yaml.safe_load((REPO / "config" / "tiny.yaml").read_text()), str(work / "results"))
    directory = str(work / "results" / "plan")
    written = plan_tables.write(plan, directory, figure_modules())
    return plan, directory, written


def test_tables_hold_the_plan(tiny):
    plan, directory, written = tiny
    assert written and plan_tables.write(plan, directory, figure_modules()) == []  # a second write touches nothing
    t = plan_tables.read(directory)
    assert set(t.simulations) == set(plan.sims) and set(t.points) == set(plan.points) and set(t.figures) == set(plan.figures)
    for name, sim in plan.sims.items():
        row = t.simulations[name]
        assert row["scene"] == sim.scene and row["parent"] == sim.parent and row["traj"] == plan.traj(name)
    assert set(t.analyses) == plan.analyses
    for (point, kind), row in t.analyses.items():
        assert shlex.split(row["args"]) == plan.analysis_args(point, kind) and row["trajs"] == plan.trajs(point)
    for fig, spec in plan.figures.items():
        files = {f for r in spec["points"] for f in r["files"].values()} | {r["traj"] for r in spec["points"] if "traj" in r}
        assert set(t.figure_inputs.get(fig, [])) == files
        assert t.figures[fig]["options"] == spec["options"] and t.figures[fig]["title"] == spec["title"]


def test_a_figure_reads_back_its_rows(tiny):
    """The points table of a figure gives the plot module the planner's rows (empty cells: absent keys)."""
    plan, directory, _ = tiny
    t = plan_tables.read(directory)
    for fig, spec in plan.figures.items():
        rows = read_points(t.figures[fig]["points"])
        expected = [{k: v for k, v in r.items() if v is not None} for r in spec["points"]]
        assert rows == expected, fig


def test_a_broken_table_names_table_line_and_column(tiny, tmp_path):
    _, directory, _ = tiny
    for name in plan_tables.SCHEMA:
        (tmp_path / f"{name}.tsv").write_text(Path(directory, f"{name}.tsv").read_text())
    (tmp_path / "figures").symlink_to(Path(directory, "figures"))
    sims = (tmp_path / "simulations.tsv").read_text().splitlines()
    head = sims[0].split("\t")
    cells = sims[1].split("\t")
    cells[head.index("n_fibers")] = "many"
    (tmp_path / "simulations.tsv").write_text("\n".join([sims[0], "\t".join(cells)] + sims[2:]) + "\n")
    with pytest.raises(ValueError, match=r"simulations.tsv, line 2, column n_fibers"):
        plan_tables.read(str(tmp_path))
    (tmp_path / "simulations.tsv").write_text("\n".join(sims[:1] + sims[2:]) + "\n")  # a simulation left out
    with pytest.raises(ValueError, match=r"no simulation"):
        plan_tables.read(str(tmp_path))


def test_every_planned_figure_has_one_plot_module():
    modules = figure_modules()
    assert set(modules) == set(fiberplan.FIGURES)
    for fig, module in modules.items():
        files = module_files(module)
        assert any(f.endswith(f"/{module}.py") for f in files) and any(f.endswith("/common.py") for f in files)
        assert callable(getattr(__import__(f"fiberpipe.plots.{module}", fromlist=["plot"]), "plot"))


def test_planner_modules_import_without_a_cycle():
    """plan_model imports no figure module; the chapter-4 builders import plan_model, not fiberplan."""
    def imports(name):
        tree = ast.parse((SCRIPTS / f"{name}.py").read_text())
        return {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
            {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}

    local = {"fiberplan", "fiberplan_flexible", "plan_model", "plan_tables"}
    assert not imports("plan_model") & local
    assert imports("fiberplan_flexible") & local == {"plan_model"}
    assert imports("fiberplan") & local == {"plan_model", "fiberplan_flexible"}
