"""The chapter-3 Snakemake workflow: lint, config validation, dry runs, reuse of simulations, SLURM resources,
and (slow) an end-to-end run of config/tiny.yaml with checks of the plotted numbers and of the HTML report.

Fast tests (default selection) take a few seconds each: they only parse the workflow. The end-to-end run and the
report rendering are marked slow (run with ``pytest -m slow tests/test_workflow.py``).
"""
from __future__ import annotations

import copy
import csv
import io
import math
import os
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEFILE = REPO / "Snakefile"
sys.path.insert(0, str(REPO / "workflow" / "scripts"))
import fiberplan
import fiberplan_flexible

from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import load_scene, thermal_force_unit
from fiberpipe.step_laws import automatic_integrator, planned_dt

pytestmark = pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake is not installed")


def load(name: str) -> dict:
    return yaml.safe_load((REPO / "config" / name).read_text())


def snakemake(*args, cwd=REPO, timeout=600, check=True) -> subprocess.CompletedProcess:
    cmd = ["snakemake", "-s", str(SNAKEFILE), *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env, check=False)
    if check and res.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stdout[-3000:]}\n{res.stderr[-6000:]}")
    return res


def job_counts(text: str) -> dict[str, int]:
    """The 'Job stats' table of a dry run: rule -> count."""
    counts, on = {}, False
    for line in text.splitlines():
        if line.startswith("job ") and "count" in line:
            on = True
            continue
        if on:
            parts = line.split()
            if len(parts) == 2 and parts[1].isdigit():
                counts[parts[0]] = int(parts[1])
            elif parts and parts[0] == "total":
                break
    return counts


def rows_of(plan, fig: str, **columns) -> list[dict]:
    """The input rows of figure ``fig`` whose ``columns`` have the given values."""
    return [r for r in plan.figures[fig]["points"] if all(r.get(k) == v for k, v in columns.items())]


def points_of(plan, fig: str, **columns) -> set[str]:
    return {r["point"] for r in rows_of(plan, fig, **columns)}


def panel_labels(plan, fig: str) -> list:
    return list(dict.fromkeys(r.get("panel") for r in plan.figures[fig]["points"]))


# ---- fast: structure -----------------------------------------------------------------------------------
@pytest.mark.slow  # ~16 s: snakemake --lint
def test_lint_is_clean():
    res = snakemake("--lint", check=False)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "Lints for" not in out, out
    assert "Congratulations" in out


_DRY: dict = {}


def dry_run(configfile, tmp_path_factory) -> str:
    """Output of one dry run per config (cached for the module: each costs seconds)."""
    if configfile not in _DRY:
        args = ["-n", "-d", str(tmp_path_factory.mktemp("dry"))]
        if configfile:
            args += ["--configfile", str(REPO / "config" / configfile)]
        res = snakemake(*args)
        _DRY[configfile] = res.stdout + res.stderr
    return _DRY[configfile]


@pytest.mark.parametrize("configfile", [pytest.param(None, marks=pytest.mark.slow), pytest.param("thesis.yaml", marks=pytest.mark.slow),
                                        "tiny.yaml"])  # the default and thesis configs: ~40 s, in the slow set
def test_dry_run_builds_every_figure(configfile, tmp_path_factory):
    counts = job_counts(dry_run(configfile, tmp_path_factory))
    plan = fiberplan.build(load(configfile or "config.yaml"))
    figure_jobs = sum(v for k, v in counts.items() if k.startswith("figure_fig"))
    assert figure_jobs == len(plan.figures) >= 13
    assert "figure_spec" not in counts  # the figure inputs are plan tables (results/plan), written at parse time
    assert {"fig3_2", "fig3_12", "figA_1", "figA_2"} <= set(plan.figures)
    assert set(fiberplan_flexible.FIGURE_IDS) <= set(plan.figures)  # Figs. 4.3-4.10
    assert counts["simulate"] + counts.get("batch_member", 0) == len(plan.sims)
    assert counts["batch_member"] == len(plan.batch_of) if plan.batches else "batch_member" not in counts
    assert counts.get("simulate_batch", 0) == len(plan.batches)
    assert counts["analyze"] == len(plan.analyses)


def test_thesis_config_has_the_thesis_parameters():
    cfg = load("thesis.yaml")
    plan = fiberplan.build({**cfg, "figures": {k: v for k, v in cfg["figures"].items() if k.startswith(("fig3", "phases", "nematic"))}})
    assert cfg["backend"] == "cupy" and len(cfg["seeds"]) == 3
    # dt* = 1e-6 wherever the AB2 stability law allows it; the other points get half the law, each named in a warning
    # (tests/test_planned_dt.py checks the rule point by point)
    assert 1e-6 in {s.scene["dt"] for s in plan.sims.values()} and max(s.scene["dt"] for s in plan.sims.values()) == 1e-6
    assert any("beyond the AB2" in w for w in plan.warnings)
    ends = {round(s.scene["t_end"], 6) for s in plan.sims.values() if not s.parent}
    assert ends == {100.0}  # t* = 100 (strain 100 under shear)
    for s in plan.sims.values():  # the thesis's law; the units twin's in k_B T / b is 150 F_s at t_s = 1/D_R
        it, rp = s.scene["interaction"], s.scene["aspect_ratio"]
        unit = thermal_force_unit(rp, resistance_functions(rp).Y_C, 1.0) if it.get("units") == "thermal" else 1.0
        assert it["f_rep"] * unit == pytest.approx(150, rel=1e-8) and it["a_rep"] == 20, s.name
    rheo = [s for s in plan.sims.values() if s.point in points_of(plan, "fig3_6")]
    assert {s.scene["n_fibers"] for s in rheo} == {3200}
    # Fig. 3.8 is the Pe = 1e5 run of Fig. 3.6(b): one simulation serves both
    assert points_of(plan, "fig3_8") <= points_of(plan, "fig3_6", panel=panel_labels(plan, "fig3_6")[1])


def test_inertial_figures_reach_the_scene_and_share_runs():
    """Figs. A.1-A.2: m* reaches the scene (key `mass`) and the point name, the inertialess reference of A.1 is a
    point of A.2, nL^3 gives phi by Eq. 2.122, and the thesis's cupy config runs the inertial model on cupy."""
    plan = fiberplan.build(load("config.yaml"))
    a1 = rows_of(plan, "figA_1", role="inertial")
    (a1_ref,) = rows_of(plan, "figA_1", role="inertialess")
    spec = load("config.yaml")["figures"]["figA_1"]
    masses = [plan.sims[plan.points[r["point"]][0]].scene["mass"] for r in a1]
    assert masses == spec["mass"] and all(f"_m{r['mass']:g}-" in r["point"] for r in a1)
    ref = plan.sims[plan.points[a1_ref["point"]][0]].scene
    assert "mass" not in ref and ref["init"] == "random"
    assert a1_ref["point"] in points_of(plan, "figA_2", role="inertialess")
    rp = spec["aspect_ratio"]
    assert ref["volume_fraction"] == pytest.approx(spec["nL3"] * fiberplan.fiber_volume(rp) / (2 * rp) ** 3, rel=2e-3)
    assert [r["nL3"] for r in rows_of(plan, "figA_2", role="inertial")] == load("config.yaml")["figures"]["figA_2"]["nL3"]
    thesis = fiberplan.build(load("thesis.yaml"))
    inertial = [s for s in thesis.sims.values() if s.scene.get("mass")]
    assert inertial and {s.scene["backend"] for s in inertial} == {"cupy"}
    assert {s.scene["n_fibers"] for s in inertial} == {3200}


def chapter4_sims(plan, dried: bool):
    return [s for s in plan.sims.values() if s.scene.get("model") == "flexible"
            and (s.scene["protocol"]["kind"] == "dry_rehydrate") == dried]  # fmt: skip


@pytest.mark.parametrize("configfile", ["config.yaml", "thesis.yaml", "tiny.yaml"])
def test_chapter4_points_scale_the_thesis_protocol(configfile):
    """Figs. 4.3-4.10: one ND and one DR point per (mu, A_N), each with its own seeds, shared by all eight figures;
    every thesis time scaled by time_scale onto the dt and frame grids, alpha' = alpha^(1/time_scale) still dries to
    Phi_max within t2 - t1, and the averaging windows lie inside the scaled thesis windows (DR: t4 .. t5)."""
    cfg = load(configfile)
    spec = cfg["figures"]["chapter4"]
    plan = fiberplan.build(cfg)
    grid = len(spec["friction"]) * len(spec["attraction"])
    nd, dr = chapter4_sims(plan, False), chapter4_sims(plan, True)
    assert len(nd) == grid * len(spec["seeds"]["never_dried"]) and len(dr) == grid * len(spec["seeds"]["dried"])
    scale, dt = spec["time_scale"], spec["dt"]
    for sim in nd + dr:
        sc = sim.scene
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the small boxes of the scaled configs are allowed, with a warning
            load_scene(sc)  # valid scenes, the time-step limits of linked fibers included (docs/flexible.md)
        assert sim.name.startswith(f"flex_rp{sc['aspect_ratio']:g}_n{sc['segments']}_mu{sc['friction']:g}_an{sc['attraction']:g}_")
        assert sc["dt"] == dt and sc["n_fibers"] == spec["scene"]["n_fibers"]
        every = sc["output"]["every"]
        assert round(every / dt) * dt == pytest.approx(every) and round(sc["t_end"] / dt) * dt == pytest.approx(sc["t_end"])
    for sim in dr:
        p, thesis = sim.scene["protocol"], spec["protocol"]
        t = p["t"]
        assert t[5] == sim.scene["t_end"] and t == pytest.approx([x * scale for x in thesis["t"]], abs=dt)
        assert p["alpha"] == pytest.approx(thesis["alpha"] ** (1 / scale))
        assert t[1] - t[0] >= math.log(thesis["ratio"]) / (-10 * math.log(p["alpha"]))  # drying reaches Phi_max
        assert t[3] - t[2] >= math.log(thesis["ratio"]) / (-10 * math.log(p["beta"]))
        win = plan.point_meta[sim.point]["analysis"]
        assert t[3] - 1e-9 <= win["stress"]["start"] < win["stress"]["end"] <= t[4] + 1e-9
        args = plan.analysis_args(sim.point, "stress")
        assert args[args.index("--end") + 1] == f"{win['stress']['end']:.12g}"
    for sim in nd:
        assert sim.scene["protocol"]["rest_from"] == pytest.approx(spec["never_dried"]["rest_from"] * scale, abs=dt)
    figs = plan.figures
    assert points_of(plan, "fig4_4") == {s.point for s in nd + dr}
    assert points_of(plan, "fig4_4", protocol="dr") == {s.point for s in dr}
    snaps = points_of(plan, "fig4_5")
    assert snaps <= {s.point for s in nd + dr}  # the snapshots reuse grid runs


def test_chapter4_thesis_parameters():
    spec = load("thesis.yaml")["figures"]["chapter4"]
    plan = fiberplan.build(load("thesis.yaml"))
    dr = chapter4_sims(plan, True)
    sc = dr[0].scene
    assert (sc["n_fibers"], sc["aspect_ratio"], sc["segments"], sc["stiffness"], sc["dt"]) == (1280, 75, 5, 0.05, 1e-4)
    assert sc["protocol"]["t"] == [100, 378, 678, 956, 1256, 1756] and sc["protocol"]["alpha"] == 0.9995
    assert sc["interaction"] == {"f_rep": 150, "a_rep": 20, "a_att": 35, "overlap_cap": 1.85} and sc["volume_fraction"] == 0.003
    assert sc["max_overlap"] == 2.0  # the thesis code's cap and no stop at an overlap (docs/flexible.md, "Overlap cap")
    assert {s.scene["t_end"] for s in chapter4_sims(plan, False)} == {2000}
    assert spec["friction"] == [0, 5, 10, 15] and spec["seeds"] == {"never_dried": [1, 2, 3], "dried": [1, 2, 3, 4, 5]}


def test_chapter4_bad_values_name_the_key(tmp_path):
    from snakemake.utils import validate

    cfg = load("tiny.yaml")
    cfg["figures"]["chapter4"]["time_scale"] = 2
    with pytest.raises(Exception, match="time_scale"):
        validate(cfg, str(REPO / "workflow" / "schemas" / "config.schema.yaml"))
    cfg = load("tiny.yaml")
    cfg["figures"]["chapter4"]["transient_friction"] = 7
    with pytest.raises(ValueError, match="transient_friction"):
        fiberplan.build(cfg)


@pytest.mark.slow  # ~13 s of snakemake runs
def test_bad_config_fails_naming_the_key(tmp_path):
    cfg = load("tiny.yaml")
    cfg["figures"]["fig3_7"]["peclet"] = ["fast"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    res = snakemake("-n", "--configfile", str(bad), "-d", str(tmp_path), check=False)
    out = res.stdout + res.stderr
    assert res.returncode != 0
    assert "peclet" in out and "fig3_7" in out, out[-2000:]
    from snakemake.utils import (
        validate,  # the same check in-process: a typo of a top-level key
    )

    cfg = load("tiny.yaml")
    cfg["seedz"] = [1]
    with pytest.raises(Exception, match="seedz"):
        validate(cfg, str(REPO / "workflow" / "schemas" / "config.schema.yaml"))
    for name in ("config.yaml", "thesis.yaml", "tiny.yaml"):
        validate(load(name), str(REPO / "workflow" / "schemas" / "config.schema.yaml"))
    cfg = load("tiny.yaml")
    cfg["figures"]["figA_2"]["mass"] = -1.0  # the inertial figures' keys are checked too
    with pytest.raises(Exception, match="mass"):
        validate(cfg, str(REPO / "workflow" / "schemas" / "config.schema.yaml"))


def test_scenes_shared_between_figures_run_once():
    plan = fiberplan.build(load("config.yaml"))
    phase_map = points_of(plan, "fig3_5")
    snapshots = points_of(plan, "fig3_3")
    assert snapshots <= phase_map  # Fig. 3.3/3.4 reuse the phase-map runs at r_p = 5
    rest = points_of(plan, "fig3_9")
    assert rest <= phase_map  # the nematic-at-rest runs are phase-map runs too
    shared_pe = points_of(plan, "fig3_6", panel=panel_labels(plan, "fig3_6")[1])
    fig37 = points_of(plan, "fig3_7")
    assert shared_pe & fig37  # (r_p, phi) of Fig. 3.6(b) at Pe = 1, 10, 100 serve Fig. 3.7
    assert len(plan.sims) == len(set(plan.sims))
    for sim in rigid_sims(plan):  # readable names: the parameters are in the path (chapter 4: flex_...)
        rp, phi = sim.scene["aspect_ratio"], sim.scene["volume_fraction"]
        assert sim.name.startswith(f"rp{rp:g}_phi{phi:g}_pe")


def test_units_twin_shares_the_runs_where_the_laws_agree_and_holds_the_repulsion_in_kT():
    """fig3_6_thermal: the thesis's law is fig3_6's points; the thermal curve reuses them where t_s = 1/D_R makes the
    two laws one (Pe < 1e-2, Pe = 1) and elsewhere runs f_rep in k_B T / b, so that its force in F_s (t_s = 1/shear
    rate) is the thesis law's value at Pe = 1 divided by Pe."""
    cfg = load("config.yaml")
    plan = fiberplan.build(cfg)
    thesis = [r["point"] for r in rows_of(plan, "fig3_6_thermal", form="thesis")]
    assert thesis == [r["point"] for r in rows_of(plan, "fig3_6")]
    shared = set(thesis)
    f_thesis = cfg["scene"]["interaction"]["f_rep"]
    own = 0
    thermal = rows_of(plan, "fig3_6_thermal", form="thermal")
    for label in panel_labels(plan, "fig3_6"):
        assert [r["peclet"] for r in thermal if r["panel"] == label] == cfg["figures"]["fig3_6_thermal"]["thermal_peclet"]
    for row in thermal:
        pe = row["peclet"]
        if pe < 1e-2 or pe == 1.0:
            assert row["point"] in shared
            continue
        own += 1
        assert "_thermal-" in row["point"] and row["point"] not in shared
        for sim in plan.points[row["point"]]:
            scene = load_scene(plan.sims[sim].scene)
            assert scene.interaction.units == "thermal" and scene.time_scale == "shear"
            assert scene.normal_force_laws()[0][0] == pytest.approx(f_thesis / pe, rel=1e-8)
    assert own == 4  # Pe = 1e-2 and 0.1 in both panels


def test_stress_twin_reuses_the_thesis_runs_and_adds_spheroid_ones():
    """fig3_6_spheroid plots fig3_6's points (the same simulations) and a twin of each with stress: spheroid."""
    plan = fiberplan.build(load("tiny.yaml"))
    thesis = points_of(plan, "fig3_6_spheroid", form="thesis")
    spheroid = points_of(plan, "fig3_6_spheroid", form="spheroid")
    assert thesis == points_of(plan, "fig3_6")
    assert len(spheroid) == len(thesis) and not spheroid & thesis
    for point in spheroid:
        assert plan.point_meta[point]["stress"] == "spheroid" and "_spheroid-" in point
        assert all(plan.sims[s].scene["stress"] == "spheroid" for s in plan.points[point])
    assert all("stress" not in plan.sims[s].scene for point in thesis for s in plan.points[point])


def test_a_figure_s_own_seeds_run_its_points_and_shared_points_run_the_union():
    """figures.X.seeds: that figure's points (and its twins', which copy its spec) run those seeds; every other
    figure keeps the config's; a point two figures share runs the seeds of both, and a sheared point continues the
    rest run of its own seed."""
    cfg = load("config.yaml")
    cfg["seeds"] = [1]
    cfg["figures"]["fig3_6"]["seeds"] = [1, 2, 3]
    cfg["figures"]["fig3_7"].pop("seeds", None)
    cfg["figures"]["nematic"]["seeds"] = [4, 5]
    plan = fiberplan.build(cfg)
    seeds = lambda point: sorted(plan.sims[s].scene["seed"] for s in plan.points[point])  # noqa: E731
    for fig in ("fig3_6", "fig3_6_spheroid", "fig3_6_thermal"):
        for point in points_of(plan, fig):
            assert seeds(point) == [1, 2, 3] and plan.point_meta[point]["seeds"] == [1, 2, 3]
        assert "seeds = 3," in plan.figures[fig]["scale"]
    fig36, fig37 = points_of(plan, "fig3_6"), points_of(plan, "fig3_7")
    assert fig36 & fig37 and all(seeds(p) == [1] for p in fig37 - fig36)
    assert "seeds = 1-3," in plan.figures["fig3_7"]["scale"]  # the shared points (phi = 0.044) run 3
    nematic = {p for f in ("fig3_9", "fig3_10") for p in points_of(plan, f)}
    assert all(seeds(p) == [1] for p in points_of(plan, "fig3_2") - nematic)
    for point in points_of(plan, "fig3_10"):  # rest (a fig3_5 point too: seeds 1, 4, 5) and sheared runs
        meta = plan.point_meta[point]
        if meta["parent"]:
            assert seeds(point) == [4, 5]
            for s in plan.points[point]:
                sim = plan.sims[s]
                assert sim.parent == f"{meta['parent']}_s{sim.scene['seed']}" and sim.parent in plan.sims
        else:
            assert {4, 5} <= set(seeds(point))


def test_a_figure_seed_list_is_checked_by_the_schema():
    from snakemake.utils import validate

    schema = str(REPO / "workflow" / "schemas" / "config.schema.yaml")
    for bad in ([1, 1], [], [-1], ["one"]):
        cfg = load("config.yaml")
        cfg["figures"]["fig3_6"]["seeds"] = bad
        with pytest.raises(Exception, match="seeds"):
            validate(cfg, schema)


def rigid_sims(plan):
    return [s for s in plan.sims.values() if s.scene.get("model", "rigid") != "flexible"]


def test_analysis_parameters_do_not_rename_simulations():
    cfg = load("config.yaml")
    base = fiberplan.build(cfg)
    cfg2 = copy.deepcopy(cfg)
    cfg2["analysis"]["stress"]["start_fraction"] = 0.5
    cfg2["analysis"]["pairs"]["params"]["dr"] = 0.1
    other = fiberplan.build(cfg2)
    assert set(base.sims) == set(other.sims)
    point = next(iter(base.points))
    assert base.analysis_args(point, "stress") != other.analysis_args(point, "stress")
    cfg3 = copy.deepcopy(cfg)
    cfg3["scene"]["interaction"]["a_att"] = 36.0  # a scene value gives new names (the rigid scenes' only; appendix
    # A's own interaction replaces f_rep, a_rep and cutoff, not a_att)
    assert not {s.name for s in rigid_sims(base)} & set(fiberplan.build(cfg3).sims)


def test_time_step_and_duration_rules():
    # the default: rule auto, integrator auto (split where measured: Pe <= 1, inertialess; ab2 elsewhere)
    cfg = load("config.yaml")
    assert cfg["timestep"]["rule"] == "auto" and cfg["scene"]["integrator"] == "auto"
    plan = fiberplan.build(cfg)
    nematic = points_of(plan, "fig3_12") | points_of(plan, "fig3_9")
    appendix = {p: f for f in ("figA_1", "figA_2") for p in points_of(plan, f)}
    seen = set()
    for sim in rigid_sims(plan):
        sc, pe = sim.scene, sim.scene["peclet"]
        spec = cfg["figures"]["nematic" if sim.point in nematic else appendix.get(sim.point, "fig3_2")]
        if sc.get("mass"):  # Figs. A.1, A.2: the inertial runs at their figure's fixed dt, on AB2
            assert sc["dt"] == spec["timestep"]["dt"] and sc.get("integrator", "ab2") == "ab2"
            continue
        integrator = spec.get("integrator") or automatic_integrator(pe)
        assert sc.get("integrator", "ab2") == integrator
        seen.add(integrator)
        it = sc["interaction"]
        dt_max = spec.get("timestep", {}).get("dt_max", cfg["timestep"]["dt_max"])
        assert sc["dt"] == planned_dt(sc["aspect_ratio"], pe, it["a_rep"], it["f_rep"], tolerance=cfg["timestep"]["tolerance"],
                                      dt_max=dt_max, integrator=integrator).dt
        k = round(sc["output"]["every"] / sc["dt"])
        assert abs(k * sc["dt"] - sc["output"]["every"]) < 1e-9 * sc["output"]["every"]
        assert round(sc["t_end"] / sc["dt"]) % k == 0
    assert seen == {"ab2", "split"}


def test_slurm_resources_gpu_only_for_cupy(tmp_path_factory):
    # thesis: cupy -> simulate asks for one GPU; analyses are CPU jobs
    out = dry_run("thesis.yaml", tmp_path_factory)
    blocks = out.split("\nrule ")
    sim = [b for b in blocks if b.startswith("simulate:")]
    ana = [b for b in blocks if b.startswith("analyze:")]
    assert sim and ana
    assert all("gpu=1" in b and "runtime=" in b and "mem_mb=" in b and "cpus_per_task=1" in b for b in sim[:5])
    assert not any("gpu=" in b for b in ana)
    assert "gpu=" not in dry_run(None, tmp_path_factory)  # numpy default: no GPU request
    prof = yaml.safe_load((REPO / "workflow" / "profiles" / "slurm" / "config.yaml").read_text())
    assert prof["executor"] == "slurm"
    text = yaml.safe_dump(prof)
    assert "slurm_partition" not in text and "slurm_account" not in text


@pytest.mark.slow
def test_slurm_asks_a_gpu_only_for_the_cupy_jobs_of_a_mixed_config(tmp_path_factory):
    # thesis_fast: chapter 3 on cupy (batches and single runs), chapter 4 on the compiled CPU engine
    blocks = dry_run("thesis_fast.yaml", tmp_path_factory).split("\nrule ")
    flexible = {n for n, s in fiberplan.build(load("thesis_fast.yaml")).sims.items() if s.scene.get("model") == "flexible"}
    sims = [b for b in blocks if b.startswith("simulate:")]
    on_cpu = [b for b in sims if any(f"sim={n}" in b for n in flexible)]
    assert on_cpu and all("gpu=0" in b for b in on_cpu)
    assert all("gpu=1" in b for b in sims if b not in on_cpu)
    assert all("gpu=1" in b for b in blocks if b.startswith("simulate_batch:"))


# ---- slow: end to end ----------------------------------------------------------------------------------
def read_csv(path: Path) -> list[dict]:
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return list(csv.DictReader(io.StringIO("\n".join(lines))))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    work = tmp_path_factory.mktemp("tiny")
    snakemake("--configfile", str(REPO / "config" / "tiny.yaml"), "--cores", "2", "-d", str(work), timeout=1500)
    return work


@pytest.mark.slow
def test_tiny_end_to_end_figure_data(tiny_run):
    figs = tiny_run / "results" / "figures"
    plan = fiberplan.build(load("tiny.yaml"))
    for fig in plan.figures:
        for ext in ("png", "pdf", "csv"):
            assert (figs / f"{fig}.{ext}").stat().st_size > 0, f"{fig}.{ext}"
    from fiberpipe.plots.thesis_values import ENTRIES, HEADER

    for fig in plan.figures:  # the comparison with the thesis heads every CSV: one line per entry and a header
        if fig in ENTRIES:
            table = [ln for ln in (figs / f"{fig}.csv").read_text().splitlines() if ln.startswith(HEADER)]
            assert len(table) == len(ENTRIES[fig]) + 1, fig
            assert all(ln.rsplit(" | ", 1)[1].startswith(("agrees", "differs", "trend", "not comparable"))
                       for ln in table[1:]), fig
    logs = list((tiny_run / "results" / "logs" / "simulate").glob("*.log"))
    assert len(logs) == len(plan.sims) and all("step " in p.read_text() for p in logs)  # progress lines

    # Fig. 3.3: a random start is isotropic (S of N ~ 40 random axes ~ N^-1/2 ~ 0.15 < 0.3) and an aligned
    # lattice start at phi = 0.55 stays aligned over t* = 0.1 (rotational relaxation needs t* ~ 1/6): S > 0.9
    rows = {r["phase_label"]: r for r in read_csv(figs / "fig3_3.csv")}
    assert float(rows["isotropic"]["S_frame"]) < 0.3
    assert float(rows["solid"]["S_frame"]) > 0.9
    # Fig. 3.5: those two states are told apart, with one boundary between them
    states = [r for r in read_csv(figs / "fig3_5.csv") if r["kind"] == "state"]
    labels = {float(r["volume_fraction"]): r["phase"] for r in states}
    assert labels[0.1] == "isotropic" and labels[0.55] in ("nematic", "smectic", "solid")
    assert any(r["kind"] == "boundary" for r in read_csv(figs / "fig3_5.csv"))
    # Fig. 3.2: at phi = 0.05 the fibers barely meet: D_T* = 1 within 30% (one short run; 95% CI ~ 0.2)
    d = {float(r["volume_fraction"]): r for r in read_csv(figs / "fig3_2.csv")}
    assert abs(float(d[0.05]["D_T_star"]) - 1.0) < 0.3
    assert float(d[0.3]["D_T_star"]) < float(d[0.05]["D_T_star"])  # crowding slows translation
    # D_R* from the aftereffect operator counts only for isotropic runs (<S> <= 0.22): flagged otherwise
    assert all(int(r["D_R_star_valid"]) == int(float(r["S"]) <= 0.22) for r in d.values())
    assert int(d[0.05]["D_R_star_valid"]) == 1
    # Fig. 3.8: at Pe = 1e5 the flow aligns a random start: S grows from ~0.15 to > 0.3 within strain 2
    s8 = [r for r in read_csv(figs / "fig3_8.csv") if r["panel"] == "(a)"]
    assert float(s8[0]["S"]) < 0.25 and float(s8[-1]["S"]) > 0.3
    # Fig. 3.6: eta_r is finite; the dilute suspension at Pe = 100 has eta_r ~ 1 + O(phi): 1 < eta_r < 1.5
    r6 = {float(r["peclet"]): r for r in read_csv(figs / "fig3_6.csv")}
    assert 1.0 < float(r6[100.0]["eta_r"]) < 1.5
    # Fig. 3.12: the nematic-at-rest suspensions stay ordered over strain 0.5 at Pe = 100 (S > 0.7)
    r12 = read_csv(figs / "fig3_12.csv")
    assert r12 and all(float(r["S"]) > 0.7 for r in r12)
    check_chapter4_csvs(figs, load("tiny.yaml")["figures"]["chapter4"])


def check_chapter4_csvs(figs: Path, spec: dict) -> None:
    """Figs. 4.3-4.10 of a finished run: one row per (mu, A_N), finite values in their physical ranges."""
    grid = {(float(m), float(a)) for m in spec["friction"] for a in spec["attraction"]}

    def rows(fig, columns):
        out = read_csv(figs / f"{fig}.csv")
        assert {(float(r["friction"]), float(r["attraction"])) for r in out} == grid, fig
        for r in out:
            for col in columns:
                assert math.isfinite(float(r[col])), (fig, col, r)
        return out

    for r in rows("fig4_4", ["eta_r_ND", "eta_r_DR", "delta_eta_r"]):  # dilute, sheared: eta_r ~ 1 + O(Phi)
        assert 0.5 < float(r["eta_r_ND"]) < 10 and 0.5 < float(r["eta_r_DR"]) < 10
    for r in rows("fig4_6", ["elastic_energy_ND", "elastic_energy_DR"]):
        assert float(r["elastic_energy_ND"]) >= 0 and float(r["elastic_energy_DR"]) >= 0
    for r in rows("fig4_7", ["intensity_ND", "intensity_DR"]):
        assert float(r["intensity_ND"]) >= 0 and float(r["intensity_DR"]) >= 0
    for r in rows("fig4_8", ["largest_fraction_ND", "largest_fraction_DR"]):
        assert 0 < float(r["largest_fraction_ND"]) <= 1 and 0 < float(r["largest_fraction_DR"]) <= 1
    rows("fig4_9", [])
    h_nor = spec["scene"]["cutoffs"]["normal"]
    for r in rows("fig4_10", ["mean_h_DR", "mean_h_ND"]):
        assert -1 < float(r["mean_h_DR"]) < h_nor and -1 < float(r["mean_h_ND"]) < h_nor
        assert (float(r["attraction"]) == 0) == (not math.isfinite(float(r["h_eq"])))
    r3 = read_csv(figs / "fig4_3.csv")
    assert r3 and all(math.isfinite(float(r["delta_eta_r"])) for r in r3)
    snaps = read_csv(figs / "fig4_5.csv")  # each frame in its own box: Phi_max at t3 is `ratio` x Phi at t1
    box = {(r["protocol"], r["panel"].rsplit(" ", 1)[-1]): float(r["box_side"]) for r in snaps}
    assert box[("dr", "t1")] / box[("dr", "t3")] == pytest.approx(spec["protocol"]["ratio"] ** (1 / 3), rel=0.03)
    assert all(0 <= float(r["S_frame"]) <= 1 for r in snaps)


@pytest.mark.slow
def test_changing_an_analysis_parameter_reruns_only_analyses_and_figures(tiny_run, tmp_path):
    cfg = load("tiny.yaml")
    cfg["analysis"]["stress"]["start_fraction"] = 0.5
    changed = tmp_path / "tiny_changed.yaml"
    changed.write_text(yaml.safe_dump(cfg))
    res = snakemake("-n", "--configfile", str(changed), "-d", str(tiny_run))
    counts = job_counts(res.stdout + res.stderr)
    assert counts.get("simulate", 0) == 0 and counts.get("scene", 0) == 0
    assert counts.get("analyze", 0) > 0
    assert sum(v for k, v in counts.items() if k.startswith("figure_fig")) > 0


def chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run", "--virtual-time-budget=15000"]


def dump_dom(url: str) -> str:
    res = subprocess.run([chromium(), *CHROMIUM_FLAGS, "--dump-dom", url], capture_output=True, text=True, timeout=240,
                         check=False)
    return res.stdout


@pytest.mark.slow
@pytest.mark.skipif(chromium() is None, reason="no chromium (apt-get install chromium)")
def test_report_renders_every_figure_in_headless_chromium(tiny_run, tmp_path):
    """snakemake --report writes one self-contained HTML file (a React app whose results, images included, are
    embedded as data URIs; a .zip report would hold them as files). Checks: the app renders in Chromium; every
    figure is in the report with its caption and exactly the bytes of results/figures/FIG.png; and Chromium
    decodes every embedded figure to an image of the figure's size."""
    import base64
    import json
    import re
    import struct

    report = tiny_run / "results" / "report.html"
    snakemake("--configfile", str(REPO / "config" / "tiny.yaml"), "-d", str(tiny_run), "--report", str(report))
    assert not zipfile.is_zipfile(report), "expected the self-contained HTML report"
    html = report.read_text()

    dom = dump_dom(report.as_uri())
    app = re.search(r'<div id="app">(.*?)</div>\s*<script', dom, re.DOTALL)
    assert app and len(app.group(1)) > 100, "the report app did not render"
    assert "fiberpipe: chapter 3" in dom

    plan = fiberplan.build(load("tiny.yaml"))
    figs = tiny_run / "results" / "figures"
    images = []
    for fig in plan.figures:
        key = f'"results/figures/{fig}.png": '
        assert key in html, f"{fig} is not in the report"
        entry = json.JSONDecoder().raw_decode(html, html.index(key) + len(key))[0]
        assert entry["caption"] and "Compared with the thesis" in entry["caption"], fig
        uri = entry["data_uri"] if "data_uri" in entry else next(v for v in entry.values() if isinstance(v, str) and v.startswith("data:image/png"))
        data = base64.b64decode(uri.split(",", 1)[1])
        assert data == (figs / f"{fig}.png").read_bytes(), fig
        width, height = struct.unpack(">II", data[16:24])
        images.append((fig, uri, width, height))
    page = tmp_path / "figures.html"
    page.write_text("<html><body>" + "".join(f'<img id="{f}" src="{u}">' for f, u, _, _ in images) +
                    "<script>window.onload = () => { for (const i of document.images)"
                    " i.setAttribute('data-size', i.naturalWidth + 'x' + i.naturalHeight); };</script></body></html>")
    rendered = dump_dom(page.as_uri())
    for fig, _, width, height in images:
        m = re.search(rf'id="{fig}"[^>]*data-size="(\d+)x(\d+)"', rendered) or re.search(rf'data-size="(\d+)x(\d+)"[^>]*id="{fig}"', rendered)
        assert m, f"Chromium did not render {fig}"
        assert (int(m.group(1)), int(m.group(2))) == (width, height), fig


def test_plan_validates_every_scene_and_cross_field_rule():
    """Bad values that only a job would have found fail the plan, naming the figure, the point and the key."""
    cases = [
        (lambda c: c["figures"]["chapter4"].__setitem__("dt", 0.5), r"fig4_.*config key 'dt'"),
        (lambda c: c["figures"]["chapter4"]["protocol"].__setitem__("t", [100, 378, 300, 956, 1256, 1756]),
         r"fig4_.*config key 'protocol.t'"),
        (lambda c: c["duration"].update(strain_min=100.0, strain_max=10.0), "strain_min = 100"),
        (lambda c: c["figures"]["phases"].__setitem__("labels", ["isotropic"]), r"figures.phases.labels: 1 labels"),
        (lambda c: c["analysis"]["pairs"]["params"].__setitem__("dr", -0.25), r"analysis 'pairs'.*'dr': must be in"),
        (lambda c: c["analysis"]["diffusion"]["params"].__setitem__("trace_threshold", "1e9"),
         r"analysis 'diffusion'.*'trace_threshold'"),
    ]
    for change, message in cases:
        cfg = load("tiny.yaml")
        change(cfg)
        with pytest.raises(ValueError, match=message):
            fiberplan.build(cfg)
    fiberplan.build(load("tiny.yaml"))  # and the shipped config passes


@pytest.mark.slow  # ~12 s of snakemake runs
def test_config_without_label_is_refused(tmp_path):
    cfg = load("tiny.yaml")
    del cfg["label"]
    bad = tmp_path / "nolabel.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    res = snakemake("-n", "--configfile", str(bad), "-d", str(tmp_path), check=False)
    out = res.stdout + res.stderr
    assert res.returncode != 0 and "has no 'label'" in out, out[-2000:]


def _leaves(x, path=()):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(x, list):
        for k, v in enumerate(x):
            yield from _leaves(v, path + (k,))
    else:
        yield path


@pytest.mark.slow  # ~7 s on the 2-core machine (schema validation and a plan per case)
def test_fuzzed_configs_are_rejected_by_the_schema_or_the_plan_or_planned():
    """One config value changed to an odd one (hypothesis, derandomized): the schema refuses it, the plan refuses it
    with a ValueError naming the key, or the plan is built; never another exception (which would be a traceback)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st
    from snakemake.utils import validate

    base = load("tiny.yaml")
    leaves = sorted(_leaves(base), key=str)
    schema = str(REPO / "workflow" / "schemas" / "config.schema.yaml")

    @settings(max_examples=40, deadline=None, derandomize=True, database=None)
    @given(path=st.sampled_from(leaves), value=st.sampled_from([0, -1, 1e-9, 1e9, 0.5, 2, 1000, [], [0], "x", None,
                                                                 True, 1e-3, 3.0]))  # fmt: skip
    def check(path, value):
        cfg = copy.deepcopy(base)
        node = cfg
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        try:
            validate(cfg, schema)
        except Exception:
            return
        try:
            fiberplan.build(cfg)
        except ValueError:
            pass

    check()


def test_the_fig3_7_twin_plots_its_points_with_both_stress_models():
    """fig3_7_spheroid: every point of fig3_7 (the same simulations) and a stress: spheroid twin of each."""
    plan = fiberplan.build(load("tiny.yaml"))
    thesis = points_of(plan, "fig3_7_spheroid", form="thesis")
    assert thesis == points_of(plan, "fig3_7")
    spheroid = points_of(plan, "fig3_7_spheroid", form="spheroid")
    assert len(spheroid) == len(thesis) and not spheroid & thesis
    assert all(plan.point_meta[p]["stress"] == "spheroid" for p in spheroid)
