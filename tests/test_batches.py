"""Batches: replicas as independent runs (a list of seeds), the workflow's grouping of simulations into batch jobs,
and the plan-time cost estimate."""
import copy
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.initial import initial_state
from fiberpipe.scene import ConfigError, load_scene

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow" / "scripts"))
import fiberplan  # noqa: E402

BASE = {"aspect_ratio": 5.0, "n_fibers": 80, "volume_fraction": 0.1, "dt": 1e-5, "t_end": 0.001, "init": "random",
        "output": {"every": 0.0005, "series_every": 10}}


def test_each_replica_of_a_seed_list_is_the_run_of_its_own_seed():
    """Replica r of a batch (seed list, Pe list) is bitwise the one-replica run of seed_r and Pe_r: its noise and
    initial state are keyed by (seed_r, 0), never by its place in the batch."""
    members = [(4, 1.0), (7, 2.0), (9, 1.0)]
    batch = load_scene({**BASE, "replicas": 3, "seed": [s for s, _ in members], "peclet": [pe for _, pe in members]})
    b = NumpyBackend(batch, initial_state(batch))
    b.advance(40)
    for r, (seed, pe) in enumerate(members):
        alone = load_scene({**BASE, "seed": seed, "peclet": pe})
        a = NumpyBackend(alone, initial_state(alone))
        a.advance(40)
        assert np.array_equal(a.state.position[0], b.state.position[r])
        assert np.array_equal(a.state.quaternion[0], b.state.quaternion[r])
        assert batch.replica_config(r) == alone.config  # the member's file carries its own scene
    # with one seed the replicas stay streams of it, (seed, r), as before
    streams = load_scene({**BASE, "replicas": 2, "seed": 4, "peclet": 1.0})
    assert [streams.noise_key(r) for r in range(2)] == [(4, 0), (4, 1)]


def test_a_seed_list_needs_one_seed_per_replica():
    with pytest.raises(ConfigError, match="one value per replica"):
        load_scene({**BASE, "replicas": 3, "seed": [1, 2]})
    with pytest.raises(ConfigError, match="seed"):
        load_scene({**BASE, "replicas": 2, "seed": [1, -2]})


def _thesis(**batch):
    cfg = yaml.safe_load((ROOT / "config" / "thesis.yaml").read_text())
    cfg["batch"] = batch or cfg["batch"]
    return cfg


def test_the_thesis_plan_batches_seeds_and_peclet_numbers_of_one_scene(tmp_path):
    plan = fiberplan.build(_thesis(), str(tmp_path / "results"))
    assert plan.batches and len(plan.batches) < len(plan.sims)
    rigid = {b: m for b, m in plan.batches.items() if plan.sims[m[0]].scene.get("model") != "flexible"}
    for batch, members in rigid.items():
        scenes = [plan.sims[m].scene for m in members]
        assert 2 <= len(members) <= 64 and sum(s["n_fibers"] for s in scenes) <= 250000
        common = [{k: v for k, v in s.items() if k not in ("seed", "peclet", "title")} for s in scenes]
        assert all(c == common[0] for c in common)
        assert len({(s["seed"], s["peclet"]) for s in scenes}) == len(members)
        assert len({s["peclet"] < fiberplan.LOW_PECLET for s in scenes}) == 1  # one time-scale regime
        sc = load_scene({k: v for k, v in plan.batch_scene(batch).items() if k != "init"} | {"init": "random"})
        assert sc.replicas == len(members)
    batched = set(plan.batch_of)
    assert not any(plan.sims[s].parent for s in batched)
    # Fig. 3.6(b): its 10 Pe x 3 seeds at N = 3200 run as fewer jobs than points (Pe of one dt and regime together)
    rows = plan.figures["fig3_6"]["points"]
    panel_b = [r for r in rows if r["panel"] == list(dict.fromkeys(r["panel"] for r in rows))[1]]
    sims = [s for row in panel_b for s in plan.points[row["point"]]]
    assert all(s in plan.batch_of for s in sims) and len({plan.batch_of[s] for s in sims}) < len(panel_b)


def test_the_thesis_plan_batches_the_chapter_4_grid_with_friction_and_attraction_per_replica(tmp_path):
    """thesis.yaml runs chapter 4 on the device step: the (mu, A_N) grid and seeds of one protocol share batches,
    each member's own mu and A_N a replica's; thesis_fast.yaml runs it on the CPU engine, one job a simulation."""
    plan = fiberplan.build(_thesis(), str(tmp_path / "results"))
    flexible = [s for s, sim in plan.sims.items() if sim.scene.get("model") == "flexible"]
    assert len(flexible) == 4 * 6 * (3 + 5) and all(s in plan.batch_of for s in flexible)
    batches = {plan.batch_of[s] for s in flexible}
    assert len(batches) < len(flexible) / 20
    for batch in batches:
        members = [plan.sims[m].scene for m in plan.batches[batch]]
        assert sum(m["n_fibers"] * m["segments"] for m in members) <= 250000 and len(members) <= 64
        common = [{k: v for k, v in m.items() if k not in ("seed", "friction", "attraction", "title")} for m in members]
        assert all(c == common[0] for c in common)
        scene = plan.batch_scene(batch)
        assert scene["friction"] == [m["friction"] for m in members] and scene["seed"] == [m["seed"] for m in members]
        sc = load_scene(scene)
        assert sc.replicas == len(members) and sc.attractions == tuple(m["attraction"] for m in members)
    assert len({plan.sims[m].scene["friction"] for b in batches for m in plan.batches[b]}) == 4
    fast = yaml.safe_load((ROOT / "config" / "thesis_fast.yaml").read_text())
    fast_plan = fiberplan.build(fast, str(tmp_path / "fast"), validate_scenes=False)
    assert not any(fast_plan.sims[s].scene.get("model") == "flexible" for s in fast_plan.batch_of)


def test_finished_simulations_are_not_batched_again_and_a_new_seed_reruns_nothing_else(tmp_path):
    cfg = _thesis(max_replicas=64, max_fibers=250000)
    cfg["figures"] = {"fig3_6": cfg["figures"]["fig3_6"]}
    results = tmp_path / "results"
    plan = fiberplan.build(cfg, str(results))
    for name in plan.sims:  # every simulation finished
        path = Path(plan.traj(name))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"")
    cfg2 = copy.deepcopy(cfg)
    cfg2["seeds"] = cfg["seeds"] + [4]
    plan2 = fiberplan.build(cfg2, str(results))
    new = set(plan2.sims) - set(plan.sims)
    assert new and all(n.endswith("_s4") for n in new)
    assert plan2.batch_of and set(plan2.batch_of) <= new  # only the new seed's runs are batched (and run)


def test_a_card_without_measured_step_costs_is_one_line_naming_the_calibrated_ones(tmp_path, capsys):
    import plan_cost

    path = tmp_path / "thesis.yaml"
    path.write_text(yaml.safe_dump({**_thesis(), "results": str(tmp_path / "results")}))
    assert plan_cost.main(["--configfile", str(path), "--card", "H200"]) == 2
    err = capsys.readouterr().err
    assert "no measured step cost for ('cupy', 'H200'" in err and "calibrated:" in err and "Traceback" not in err


def test_a_runtime_request_is_capped_at_the_partition_limit_and_the_rest_resumes():
    """fiberpipe.cost.runtime_request_minutes: min_runtime + margin x the estimate, longer on a retry, at most
    max_runtime; attempts_needed counts the attempts of that length a job needs with the margin."""
    from fiberpipe.cost import RUNTIME_MARGIN, attempts_needed, runtime_request_minutes

    hour = 3600.0
    assert runtime_request_minutes(10 * hour, 1, 60) == int(60 + RUNTIME_MARGIN * 600)
    assert runtime_request_minutes(10 * hour, 2, 60) == 2 * int(60 + RUNTIME_MARGIN * 600)
    assert runtime_request_minutes(10 * hour, 1, 60, max_runtime=2880) == int(60 + RUNTIME_MARGIN * 600)  # fits
    assert runtime_request_minutes(30 * hour, 1, 60, max_runtime=2880) == 2880
    assert runtime_request_minutes(30 * hour, 3, 60, max_runtime=2880) == 2880
    assert attempts_needed(30 * hour, 60) == 1  # no limit: one attempt
    assert attempts_needed(10 * hour, 60, 2880) == 1
    assert attempts_needed(30 * hour, 60, 2880) == 2  # 60 + 3600 min in 2880-min attempts
    assert attempts_needed(70 * hour, 60, 2880) == 3


def test_the_cost_report_names_the_jobs_longer_than_the_partition_and_the_retries_they_need(tmp_path):
    import plan_cost

    plan = fiberplan.build(_thesis(), str(tmp_path / "results"))
    jobs = plan_cost.job_seconds(plan)
    longest = max(seconds for seconds, _ in jobs.values())
    profile = tmp_path / "profile.yaml"
    profile.write_text("retries: 1\n")
    simulate = {"min_runtime": 60}
    assert plan_cost.partition_limit(plan, simulate, profile=profile) == []  # no limit set
    fits = plan_cost.partition_limit(plan, {**simulate, "max_runtime": int(60 + 2 * longest / 60) + 1}, profile=profile)
    assert fits == [f"max_runtime: every simulate job fits in {int(60 + 2 * longest / 60) + 1} min"]
    limit = 2880
    lines = plan_cost.partition_limit(plan, {**simulate, "max_runtime": limit}, profile=profile)
    n_long = sum(1 for seconds, _ in jobs.values() if 60 + 2 * seconds / 60 > limit)
    most = -(-(60 + 2 * longest / 60) // limit)
    assert lines[0].startswith(f"max_runtime: {n_long} simulate jobs need more than {limit} min")
    assert f"up to {most:.0f} attempts" in lines[0] and n_long > 0
    assert lines[1].startswith("warning:") and f"retries: {most - 1:.0f}" in lines[1]
    profile.write_text(f"retries: {most - 1:.0f}\n")
    assert len(plan_cost.partition_limit(plan, {**simulate, "max_runtime": limit}, profile=profile)) == 1  # enough


def test_max_replicas_one_runs_every_simulation_alone(tmp_path):
    assert not fiberplan.build(_thesis(max_replicas=1), str(tmp_path)).batches


def test_cost_report_counts_each_simulation_once_in_the_total(tmp_path):
    import plan_cost

    plan = fiberplan.build(_thesis(), str(tmp_path))
    rows = {r["figure"]: r for r in plan_cost.report(plan)}
    total = rows["total"]
    assert total["simulations"] == len(plan.sims)
    assert total["jobs"] == len(plan.batches) + len(set(plan.sims) - set(plan.batch_of))
    assert total["fiber_steps"] == sum(s.n_steps * s.scene["n_fibers"] for s in plan.sims.values())
    assert max(r["device_hours"] for f, r in rows.items() if f != "total") <= total["device_hours"]
    # batching is what makes chapter 3 cheaper: the same plan with one job per simulation costs more (the 3200-fiber
    # systems of Fig. 3.6 sit near the card's latency floor, which a batch pays once)
    alone = {r["figure"]: r for r in plan_cost.report(fiberplan.build(_thesis(max_replicas=1), str(tmp_path)))}
    assert alone["fig3_6"]["jobs"] == alone["fig3_6"]["simulations"] > 4 * rows["fig3_6"]["jobs"]
    assert alone["fig3_6"]["device_hours"] > 1.5 * rows["fig3_6"]["device_hours"]


@pytest.mark.slow
def test_the_cpu_estimate_is_within_a_factor_of_three_of_a_measured_run(tmp_path):
    """fiberpipe.cost against a short NumPy run on this machine (a planning figure: a factor of three)."""
    from fiberpipe.cost import simulation_seconds
    from fiberpipe.simulation import run

    cfg = {"aspect_ratio": 10.0, "n_fibers": 1000, "volume_fraction": 0.05, "peclet": 1.0, "dt": 1e-6, "t_end": 3e-4,
           "init": "random", "output": {"every": 1e-4, "series_every": 50}, "seed": 1, "backend": "numpy"}
    scene = load_scene(cfg)
    run(scene, tmp_path / "warm.nc")  # imports and caches
    summary = run(scene, tmp_path / "t.nc")
    measured = summary.wall_seconds  # the stepping (with frames and checkpoints), not the initial placement
    estimate = simulation_seconds({**cfg, "precision": "float64"})
    assert summary.steps == 300
    assert estimate / 3 < measured < 3 * estimate, (measured, estimate)


def test_the_cost_model_applies_each_fitted_step_factor_once():
    """fiberpipe.cost.STEP_FACTORS: a cpu split step, a step below Pe = 1 and an inertial step each cost their
    factor over a sheared AB2 step of the same N and phi; a batch steps at the pace of its smallest Pe; numpy and
    cupy apply the split's factor only."""
    from fiberpipe.cost import STEP_FACTORS, simulation_seconds

    base = {"aspect_ratio": 5.0, "n_fibers": 300, "volume_fraction": 0.1, "peclet": 10.0, "dt": 1e-5, "t_end": 0.01,
            "backend": "cpu", "precision": "float64"}
    sheared = simulation_seconds(base)
    cpu = STEP_FACTORS["cpu"]
    assert simulation_seconds({**base, "integrator": "split"}) == pytest.approx(cpu["split"] * sheared)
    assert simulation_seconds({**base, "peclet": 0.0}) == pytest.approx(cpu["brownian"] * sheared)
    assert simulation_seconds({**base, "peclet": 0.0, "brownian": False}) == pytest.approx(sheared)
    assert simulation_seconds({**base, "mass": 0.01}) == pytest.approx(cpu["inertial"] * sheared)
    both = {**base, "peclet": 0.0, "integrator": "split", "mass": 0.01}
    assert simulation_seconds(both) == pytest.approx(cpu["split"] * cpu["brownian"] * cpu["inertial"] * sheared)
    batch = {**base, "replicas": 2, "seed": [1, 2], "peclet": [0.5, 10.0]}
    assert simulation_seconds(batch, 2) == pytest.approx(cpu["brownian"] * simulation_seconds({**base, "peclet": 10.0}, 2))
    for backend in ("numpy", "cupy"):
        other = {**base, "backend": backend}
        assert simulation_seconds({**other, "integrator": "split", "peclet": 0.0, "mass": 0.01}) == pytest.approx(
            STEP_FACTORS[backend]["split"] * simulation_seconds(other))


@pytest.mark.slow
def test_the_cpu_estimate_holds_a_one_thread_run_as_the_workflow_runs_it(tmp_path):
    """The cpu rows of fiberpipe.cost are for one thread a job (the workflow's simulate jobs): a one-thread run of a
    dense split scene at rest and a sheared dilute AB2 one on this machine each within 2.5x of the estimate (the fit
    is to runs that shared the two cores with another job; a free core is faster)."""
    import json
    import os
    import subprocess

    from fiberpipe.cost import simulation_seconds

    scenes = {
        "dense split at rest": {"aspect_ratio": 5.0, "n_fibers": 342, "volume_fraction": 0.45, "peclet": 0.0,
                                "dt": 2e-5, "t_end": 0.04, "init": "lattice", "integrator": "split"},
        "dilute AB2 at Pe = 100": {"aspect_ratio": 5.0, "n_fibers": 300, "volume_fraction": 0.05, "peclet": 100.0,
                                   "dt": 1e-4, "t_end": 0.2, "init": "random"},
    }
    code = ("import json, sys; from fiberpipe.scene import load_scene; from fiberpipe.simulation import run;"
            "cfg = json.loads(sys.argv[1]); s = load_scene(cfg); run(s, sys.argv[2] + '/w.nc');"
            "print(json.dumps([run(s, sys.argv[2] + '/t.nc').wall_seconds]))")
    for label, sc in scenes.items():
        cfg = {**sc, "interaction": {"f_rep": 150.0, "a_rep": 20.0, "cutoff": 0.66}, "seed": 1, "backend": "cpu",
               "output": {"every": sc["t_end"] / 4, "series_every": 50}}
        res = subprocess.run([sys.executable, "-c", code, json.dumps(cfg), str(tmp_path)], capture_output=True,
                             text=True, env={**os.environ, "OMP_NUM_THREADS": "1"}, check=True)
        measured = json.loads(res.stdout.strip().splitlines()[-1])[0]
        estimate = simulation_seconds({**cfg, "precision": "float64"})
        assert estimate / 2.5 < measured < 2.5 * estimate, (label, measured, estimate)


def test_the_estimate_is_held_against_the_run_line_of_each_finished_log(tmp_path, capsys):
    """plan_cost --measured: the stepping seconds of each simulate log's last line (RunSummary.log_line, read back by
    parse_log_line) against the job's estimate; logs of stopped runs and missing logs are left out."""
    import plan_cost

    from fiberpipe.simulation import RunSummary, parse_log_line

    cfg = yaml.safe_load((ROOT / "config" / "tiny.yaml").read_text())
    plan = fiberplan.build(cfg, str(tmp_path / "results"))
    jobs = plan_cost.job_seconds(plan)
    done, stopped = sorted(n for n in jobs if n not in plan.batches)[:2]
    sim = plan.sims[done]
    estimate = jobs[done][0]
    line = RunSummary(sim.n_steps, sim.n_steps * sim.scene["n_fibers"], 123.4, 7, [Path(plan.traj(done))],
                      "cpu").log_line(sim.scene["n_fibers"], 1)
    assert parse_log_line("progress ...\n" + line + "\n")["wall_seconds"] == 123.4
    logs = tmp_path / "results" / "logs" / "simulate"
    logs.mkdir(parents=True)
    (logs / f"{done}.log").write_text("step 10/20 ( 50.0 %)\n" + line + "\n")
    (logs / f"{stopped}.log").write_text("step 10/20 ( 50.0 %)\nfiberpipe: stopped: runaway overlap\n")
    rows = plan_cost.measured(plan)
    assert [r["job"] for r in rows] == [done]
    assert rows[0]["ratio"] == pytest.approx(123.4 / estimate)
    plan_cost.print_measured(rows)
    assert "1 jobs" in capsys.readouterr().out


def test_a_batch_without_a_measured_batch_cost_is_estimated_as_its_members_in_turn():
    """The linked fibers' device step has no measured batch row: a batch is its members one after another (an upper
    bound); the rigid GPU batch, measured, costs less than that."""
    from fiberpipe.cost import batch_measured, simulation_seconds

    flexible = {"model": "flexible", "backend": "cupy", "n_fibers": 1280, "segments": 5, "t_end": 1.0, "dt": 1e-4,
                "volume_fraction": 0.003}
    assert not batch_measured("cupy", "flexible", "float64")
    assert simulation_seconds(flexible, 39) == pytest.approx(39 * simulation_seconds(flexible, 1), rel=1e-12)
    rigid = {"backend": "cupy", "precision": "float32", "n_fibers": 3200, "t_end": 1.0, "dt": 1e-4, "peclet": 1.0}
    assert batch_measured("cupy", "rigid", "float32") and simulation_seconds(rigid, 64) < 0.5 * 64 * simulation_seconds(rigid, 1)


def test_a_gpu_job_larger_than_the_card_is_refused_by_the_cost_report_with_the_numbers(tmp_path, capsys):
    import plan_cost

    cfg = _thesis(max_replicas=1)
    cfg["figures"] = {"fig3_8": {**cfg["figures"]["fig3_8"], "sizing": {"box_min_L": 3, "n_fibers": 100_000_000}}}
    path = tmp_path / "big.yaml"
    path.write_text(yaml.safe_dump({**cfg, "results": str(tmp_path / "results")}))
    assert plan_cost.main(["--configfile", str(path)]) == 2
    err = capsys.readouterr().err  # float64: 1e8 x 1536 B + the 2 GiB reserve
    assert "needs about 145.1 GiB of device memory (1 x 100000000 fibers" in err and "the H100 has 78 GiB" in err
    assert plan_cost.main(["--configfile", str(path), "--card", "A100"]) == 2  # an unknown card: one line, no traceback
    assert "no device memory known for card 'A100'" in capsys.readouterr().err
    cfg["figures"]["fig3_8"]["sizing"]["n_fibers"] = 40_000_000  # 59 GiB: fits
    plan_cost.check_device_memory(fiberplan.build(cfg, str(tmp_path / "results"), validate_scenes=False))


@pytest.mark.filterwarnings("ignore:the smallest box side")
def test_the_device_memory_table_covers_the_gpu_backends_own_allocations():
    """fiberpipe.cost.DEVICE_BYTES against the arrays the backends allocate, counted on their host emulation: the
    linked-fiber device step's state, evaluation and scratch per segment (kernels/flexible_step.cu's layout), at
    most half the table's entry (the other half for scratch grown on overflow)."""
    import shutil

    if shutil.which("nvcc") is None:
        pytest.skip("nvcc is not available")
    from emulated_cupy import fake_cupy

    from fiberpipe.cost import DEVICE_BYTES
    from fiberpipe.engine.flexible import initial_flexible_state

    saved = {k: sys.modules.pop(k) for k in ("cupy", "fiberpipe.backends.cupy_backend", "fiberpipe.backends.cupy_flexible_step")
             if k in sys.modules}
    sys.modules["cupy"] = fake_cupy(("-O2",))
    try:
        import fiberpipe.backends.cupy_flexible_step as step

        sc = load_scene(str(ROOT / "config" / "scenes" / "flexible_chapter4_nd.yaml"),
                        overrides={"n_fibers": 200, "volume_fraction": 0.012, "allow_small_box": True, "t_end": 0.01,
                                   "replicas": 2, "seed": [1, 2]})  # fmt: skip
        b = step.DeviceStepFlexibleBackend(sc, initial_flexible_state(sc))
        per_segment = (b._rscratch.nbytes + b._iscratch.nbytes + sum(a.nbytes for a in b._device)) / (2 * sc.n_segments)
    finally:
        for k in ("cupy", "fiberpipe.backends.cupy_backend", "fiberpipe.backends.cupy_flexible_step"):
            sys.modules.pop(k, None)
        sys.modules.update(saved)
    assert 0.3 * DEVICE_BYTES[("flexible", "float64")] < per_segment <= 0.5 * DEVICE_BYTES[("flexible", "float64")]
