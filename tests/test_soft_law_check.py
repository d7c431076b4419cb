"""validation/soft_law_check.py: each point's two scenes (the default's law as planned, the thesis's law at the split
integrator's planned step on the same time grid) and the verdict rule of its table."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from fiberpipe.scene import load_scene
from fiberpipe.speed_accuracy import THESIS_LAW
from fiberpipe.step_laws import planned_dt

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("soft_law_check", ROOT / "validation" / "soft_law_check.py")
check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check)

SOFT = {"f_rep": 30.0, "a_rep": 3.0, "f_att": 0.0, "a_att": 35.0, "cutoff": 1.0}
REST = {"aspect_ratio": 5.0, "n_fibers": 114, "volume_fraction": 0.15, "peclet": 0.0, "brownian": True, "init": "random",
        "dt": 6.6e-05, "t_end": 0.60192, "output": {"every": 0.015048, "series_every": 9}, "interaction": SOFT,
        "max_overlap": 1.5, "neighbour": {"skin": 1.5}, "seed": 1, "replicas": 1, "title": "rp5 phi 0.15"}  # as planned


def test_the_thesis_law_runs_split_at_its_planned_step_on_the_default_time_grid():
    cfg = check.law_scene(REST, "thesis", [1, 2, 3, 4], 1.0)
    assert cfg["interaction"] == THESIS_LAW and cfg["integrator"] == "split"
    assert cfg["dt"] == planned_dt(5.0, 0.0, 20.0, 150.0, integrator="split").dt == 2e-5
    assert cfg["replicas"] == 4 and cfg["seed"] == [1, 2, 3, 4] and cfg["backend"] == "cpu"
    every = cfg["output"]["every"]
    assert abs(every - REST["output"]["every"]) <= 2e-5 * cfg["output"]["series_every"]  # the frames at the same times
    assert round(cfg["t_end"] / every) == round(REST["t_end"] / REST["output"]["every"])  # and as many
    scene = load_scene(cfg)  # a valid scene: every frame a whole number of steps and series entries
    assert scene.integrator == "split" and scene.replicas == 4


def test_the_default_law_keeps_its_step_and_the_sheared_thesis_law_keeps_ab2():
    default = check.law_scene(REST, "default", [1, 2], 0.5)
    assert default["interaction"] == SOFT and "integrator" not in default and default["dt"] == REST["dt"]
    assert default["t_end"] == pytest.approx(0.5 * REST["t_end"], rel=0.02)  # --scale shortens the run
    sheared = {**REST, "peclet": 1000.0, "dt": 5e-4, "t_end": 3.0, "output": {"every": 0.075, "series_every": 6}}
    thesis = check.law_scene(sheared, "thesis", [1, 2], 1.0)
    assert "integrator" not in thesis and thesis["dt"] == 5e-4  # the flow sets the step: AB2, as planned for both


def test_the_verdict_is_the_difference_against_its_interval():
    assert check.verdict((1.0, 0.03), (1.04, 0.04)) == "agrees"  # |0.04| <= hypot(0.03, 0.04) = 0.05
    assert check.verdict((1.0, 0.03), (1.06, 0.04)).startswith("differs: -5.7 %")
