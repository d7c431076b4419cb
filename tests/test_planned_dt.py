"""The time step of each point without probing: the measured AB2 stability law, half of it in the plan, and the
accuracy bound (fiberpipe.step_laws.planned_dt), held against the measured stability map."""
import csv
import sys
from pathlib import Path

import pytest
import yaml

from fiberpipe.step_laws import automatic_integrator, integrator_stability_law, planned_dt, round_down_one_digit, stability_law

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow" / "scripts"))
import fiberplan  # noqa: E402


def _map_rows(name: str = "stability_map.csv"):
    lines = [x for x in (ROOT / "docs" / name).read_text().splitlines() if not x.startswith("#")]
    return list(csv.DictReader(lines))


@pytest.mark.parametrize("row", [r for r in _map_rows() if float(r["a_rep"]) >= 10 and float(r["f_rep"]) <= 150], ids=lambda r: f"a{r['a_rep']}-f{r['f_rep']}-pe{r['peclet']}")
def test_the_planned_step_is_below_every_measured_limit_of_a_stiff_law(row):
    """docs/stability_map.csv (r_p = 5, phi = 0.15, 1000 AB2 steps): the plan's step is stable wherever the law
    claims validity (a_rep >= 10, f_rep <= 150: the thesis's law and its neighbours), and within a factor of 20 of the measured limit (not wastefully small)."""
    step = planned_dt(5.0, float(row["peclet"]), float(row["a_rep"]), float(row["f_rep"]), tolerance=None, dt_max=1.0)
    measured = float(row["dt_max"])
    assert step.dt <= measured
    assert step.dt >= measured / 20, (step, measured)


@pytest.mark.parametrize("row", [r for r in _map_rows("stability_map_split.csv") if r["integrator"] == "split"],
                         ids=lambda r: f"a{r['a_rep']}-f{r['f_rep']}-pe{r['peclet']}")
def test_the_planned_split_step_is_below_its_measured_limit(row):
    """docs/stability_map_split.csv (the split's map, same scene as AB2's): the plan of a split scene is stable
    wherever the split was measured, and never below AB2's plan (at a_rep = 5 the split's constant, the solid's
    7e-4 / D_perp*, is below AB2's 0.036 / (a_rep^2 D_perp*): AB2's law holds there, and the split was measured
    stable at 5x it; docs/speed_accuracy.md)."""
    args = (5.0, float(row["peclet"]), float(row["a_rep"]), float(row["f_rep"]))
    split = planned_dt(*args, tolerance=None, dt_max=1.0, integrator="split")
    assert split.dt <= float(row["dt_max"]), (split, row)
    assert split.dt >= planned_dt(*args, tolerance=None, dt_max=1.0).dt


def test_the_measured_speed_accuracy_limits_hold():
    """Scene (c) of docs/speed_accuracy.md, r_p = 14, phi = 0.044, thesis law: stable at 2e-6 (Pe 1) and 1e-3 (Pe 1e3)."""
    for pe, stable in ((1.0, 2e-6), (1e3, 1e-3)):
        assert planned_dt(14.0, pe, 20.0, 150.0, tolerance=None).dt <= stable
    # the Brownian law scales as 1/(a_rep^2 D_perp*), D_perp* = D_R* x (4/3) r_p^2 Y^C / Y^A: ten times Pe, ten times dt
    hi, lo = stability_law(14.0, 1e3, 20.0, 150.0), stability_law(14.0, 1e2, 20.0, 150.0)
    assert hi["Brownian stability"] == pytest.approx(10 * lo["Brownian stability"])
    assert stability_law(14.0, 1.0, 20.0, 0.0) == {}  # no repulsion, no contact limit


def test_the_accuracy_bound_binds_at_rest_and_the_flow_at_high_peclet():
    rest = planned_dt(5.0, 0.0, 20.0, 150.0, tolerance=0.01)
    assert rest.binding == "accuracy" and rest.dt <= rest.limits["Brownian stability"]
    fast = planned_dt(14.0, 1e5, 20.0, 150.0, tolerance=0.01)
    assert fast.binding == "shear stability"


def _thesis():
    return yaml.safe_load((ROOT / "config" / "thesis.yaml").read_text())


def test_the_thesis_config_keeps_its_step_where_stable_and_names_each_point_where_not(tmp_path):
    plan = fiberplan.build(_thesis(), str(tmp_path))
    for name, sim in plan.sims.items():
        sc = sim.scene
        if sc.get("model") == "flexible" or sc.get("mass"):
            continue
        limits = stability_law(sc["aspect_ratio"], sc["peclet"], sc["interaction"]["a_rep"], sc["interaction"]["f_rep"])
        if sc["dt"] != 1e-6:
            assert sc["dt"] <= 0.5 * min(limits.values())
            assert any(f"r_p = {fiberplan.fmt(sc['aspect_ratio'])}, Pe = {fiberplan.fmt(sc['peclet'])}:" in w for w in plan.warnings)
        else:
            assert not limits or 1e-6 <= min(limits.values())
    assert any(s.scene["dt"] == 1e-6 for s in plan.sims.values())  # the thesis's step where it is stable


def test_rule_auto_gives_every_point_its_planned_step(tmp_path):
    cfg = yaml.safe_load((ROOT / "config" / "thesis_fast.yaml").read_text())
    plan = fiberplan.build(cfg, str(tmp_path))
    for sim in plan.sims.values():
        sc = sim.scene
        if sc.get("model") == "flexible" or sc.get("mass"):
            continue
        it = sc["interaction"]
        assert sc["dt"] == planned_dt(sc["aspect_ratio"], sc["peclet"], it["a_rep"], it["f_rep"], tolerance=0.01, dt_max=1e-3,
                                      integrator=sc.get("integrator", "ab2")).dt
    # chapter 3 on split at Pe <= 1 (thesis_fast's integrator: auto) and everywhere in the nematic figures, AB2 at
    # Pe > 1 elsewhere; appendix A on AB2, as its figure says
    rigid = [s.scene for s in plan.sims.values() if s.scene.get("model") != "flexible" and not s.scene.get("mass")]
    assert sum(sc.get("integrator") == "split" for sc in rigid) >= 300
    def points(*figures):
        return {r["point"] for f in figures for r in plan.figures[f]["points"]}
    nematic, appendix = points("fig3_10", "fig3_11", "fig3_12"), points("figA_1", "figA_2")
    for sim in plan.sims.values():
        sc = sim.scene
        if sc.get("model") == "flexible" or sim.point in appendix:
            continue
        want = "split" if sim.point in nematic or sc["peclet"] <= 1 else "ab2"
        assert sc.get("integrator", "ab2") == want, sim.name


def test_the_planner_passes_each_figure_its_integrator_and_that_integrators_law(tmp_path):
    """A figure's ``integrator`` (or scene.integrator) reaches its scenes, names its points, and sets dt: the thesis's
    fixed dt* = 1e-6 kept under split where it is beyond AB2's law (r_p 30 at rest), a fixed dt beyond split's law
    halved to it, and AB2's points unchanged; a figure of the inertial model with split is refused at plan time."""
    cfg = _thesis()
    cfg["figures"] = {"fig3_5": {**cfg["figures"]["fig3_5"], "grid": [{"aspect_ratio": 30, "reduced_volume_fraction": [0.1]}]}}
    ab2 = next(iter(fiberplan.build(cfg, str(tmp_path)).sims.values())).scene
    cfg["figures"]["fig3_5"]["integrator"] = "split"
    plan = fiberplan.build(cfg, str(tmp_path))
    name, sim = next(iter(plan.sims.items()))
    assert sim.scene["integrator"] == "split" and "_split" in name and "integrator" not in ab2
    law = stability_law(30.0, 0.0, 20.0, 150.0)["Brownian stability"]
    assert ab2["dt"] < 1e-6 < law * 10  # AB2 halves the thesis's step here (its law is 2.3e-7) ...
    assert sim.scene["dt"] == 1e-6  # ... split keeps it: inside split's law
    assert not any("r_p = 30" in w for w in plan.warnings)
    cfg["figures"]["fig3_5"]["timestep"] = {"dt": 1e-3}  # beyond split's law too: half of it, named
    plan = fiberplan.build(cfg, str(tmp_path))
    dt = next(iter(plan.sims.values())).scene["dt"]
    split_law = min(integrator_stability_law(30.0, 0.0, 20.0, 150.0, integrator="split").values())
    assert dt == round_down_one_digit(0.5 * split_law)
    assert any("r_p = 30" in w and "split Brownian stability" in w for w in plan.warnings)
    inertial = _thesis()
    inertial["figures"] = {"figA_1": {**inertial["figures"]["figA_1"], "integrator": "split"}}
    with pytest.raises(ValueError, match="integrator 'split' is for the inertialess model"):
        fiberplan.build(inertial, str(tmp_path))


def test_the_cost_report_names_an_unplannable_config_in_one_line(tmp_path, capsys):
    import plan_cost

    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    cfg["figures"] = {"fig3_7": {**cfg["figures"]["fig3_7"], "aspect_ratio": 50, "sizing": {"n_fibers": 1000}}}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    assert plan_cost.main(["--configfile", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"plan_cost: {bad}: figure fig3_7") and "config key 'box'" in err[0]
    assert plan_cost.main(["--configfile", str(tmp_path / "missing.yaml")]) == 2
    assert "No such file" in capsys.readouterr().err


def test_the_cost_report_shows_the_split_integrators_saving_per_figure(tmp_path):
    import plan_cost

    cfg = yaml.safe_load((ROOT / "config" / "thesis_fast.yaml").read_text())
    cfg["figures"] = {k: cfg["figures"][k] for k in ("fig3_2", "figA_1")}
    base = plan_cost.with_ab2(cfg)
    assert base["scene"]["integrator"] == "ab2" and plan_cost.with_ab2(base) is None
    split = {r["figure"]: r for r in plan_cost.report(fiberplan.build(cfg, str(tmp_path)))}
    ab2 = {r["figure"]: r for r in plan_cost.report(fiberplan.build(base, str(tmp_path)))}
    # fig3_2 (r_p 5 at rest): split's law is 10x AB2's and more; a split step costs SPLIT_STEP_FACTOR AB2 steps
    assert ab2["fig3_2"]["device_hours"] > 8 * split["fig3_2"]["device_hours"]
    assert ab2["figA_1"]["device_hours"] == split["figA_1"]["device_hours"]  # inertial: AB2 in both


def test_every_thesis_phase_map_point_starts_including_the_densest(tmp_path):
    """r_p = 2 at phi* = 0.8 (phi 0.687) fits no lattice with 0.1 b gaps; the denser gaps of
    engine.initial.DENSE_LATTICE_GAPS hold it without overlap, and its first steps run at the plan's dt."""
    from fiberpipe.backends.numpy_backend import NumpyBackend
    from fiberpipe.engine.initial import initial_state
    from fiberpipe.scene import load_scene

    cfg = _thesis()
    cfg["figures"] = {"fig3_5": {**cfg["figures"]["fig3_5"], "grid": [{"aspect_ratio": 2, "reduced_volume_fraction": [0.8]}]}}
    plan = fiberplan.build(cfg, str(tmp_path))
    assert not [w for w in plan.warnings if "fail at its start" in w]
    sim = next(iter(plan.sims.values()))
    scene = load_scene({**sim.scene, "backend": "numpy", "precision": "float64", "t_end": 20 * sim.scene["dt"],
                        "output": {"every": 20 * sim.scene["dt"], "series_every": 10}})
    backend = NumpyBackend(scene, initial_state(scene))
    assert backend._inter[0].min_gap > 0  # no overlap at the start
    backend.advance(20)
    assert backend._inter[0].min_gap > -scene.max_overlap


def test_automatic_integrator_is_split_only_where_measured():
    # split was measured against AB2 at rest and up to Pe = 1, inertialess and Brownian; AB2 everywhere else
    assert [automatic_integrator(pe) for pe in (0.0, 1e-3, 0.1, 1.0)] == ["split"] * 4
    assert [automatic_integrator(pe) for pe in (1.0 + 1e-9, 10.0, 1e5)] == ["ab2"] * 3
    assert automatic_integrator(0.0, mass=1e-2) == "ab2"
    assert automatic_integrator(0.0, brownian=False) == "ab2"


def test_ab2_continuing_a_split_run_is_named_in_the_plan_warnings():
    # the default's nematic runs are on split at every Pe; left to `auto`, their Pe > 1 runs would put AB2 on a split
    # rest state (measured: a runaway overlap at the 2nd step), which the plan names
    import fiberplan

    cfg = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    assert not [w for w in fiberplan.build(cfg, "results").warnings if "continues a split run" in w]
    cfg["figures"]["nematic"].pop("integrator")
    named = {w.split(":")[0] for w in fiberplan.build(cfg, "results").warnings if "continues a split run" in w}
    assert named == {f"r_p = 5, phi = {phi}, Pe = {pe}" for phi in ("0.3", "0.45") for pe in ("10", "100")}
