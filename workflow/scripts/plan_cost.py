"""The cost of a config before it runs: per figure its simulations, batches, fiber-steps and estimated device-hours.

    python3 workflow/scripts/plan_cost.py --configfile config/thesis.yaml [--card H100] [--measured]

Estimates come from fiberpipe.cost (step times measured on each backend and card, docs/benchmarks.md); a
simulation that two figures share is counted in both rows and once in the total. GPU-h are the cupy jobs' hours, CPU-job-h the others' (one
job as the workflow runs it: one thread). ``--measured`` then holds the estimate against the finished runs: the
stepping time on the last line of each simulate log under the config's results folder. The SLURM runtime requests of
the workflow use the same estimate with the margin fiberpipe.cost.RUNTIME_MARGIN. Where a config runs a figure with
``integrator: split``, two more columns give the same figure's cost with AB2 (the config replanned with every
integrator set to ab2: AB2's stability law sets dt again) and the saving. A config whose total is under an hour
(the default) is printed in minutes.
"""
from __future__ import annotations

import argparse
import copy
import os
import sys
from pathlib import Path

import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fiberplan  # noqa: E402

from fiberpipe.cost import CARD_MEMORY_BYTES, RUNTIME_MARGIN, attempts_needed, device_memory_bytes, simulation_seconds  # noqa: E402
from fiberpipe.simulation import parse_log_line  # noqa: E402


def jobs_of(plan) -> dict[str, list[str]]:
    """Every job that runs a simulation: a batch or a single simulation -> its members (replica r = members[r])."""
    return {**plan.batches, **{name: [name] for name in plan.sims if name not in plan.batch_of}}


def job_seconds(plan, card=None) -> dict[str, tuple[float, list[str]]]:
    """Every job (jobs_of) -> (estimated seconds, members)."""
    return {job: (simulation_seconds(plan.sims[m[0]].scene, len(m), card), m) for job, m in jobs_of(plan).items()}


def check_device_memory(plan, card=None) -> None:
    """ValueError naming the first GPU job (batch or simulation) whose estimated device memory
    (fiberpipe.cost.device_memory_bytes) exceeds the card's, with both numbers and what to change."""
    card = card or "H100"
    have = CARD_MEMORY_BYTES.get(card)
    if have is None:
        raise ValueError(f"no device memory known for card {card!r}; known: {sorted(CARD_MEMORY_BYTES)}")
    for job, members in jobs_of(plan).items():
        scene, replicas = plan.sims[members[0]].scene, len(members)
        need = device_memory_bytes(scene, replicas)
        if need > have:
            what = f"batch {job} ({replicas} replicas)" if replicas > 1 else f"simulation {job}"
            rows = f"{scene['n_fibers']} x {scene['segments']} segments" if scene.get("model") == "flexible" else f"{scene['n_fibers']} fibers"
            raise ValueError(f"{what} needs about {need / 2**30:.1f} GiB of device memory ({replicas} x {rows},"
                             f" fiberpipe.cost.DEVICE_BYTES), the {card} has {have / 2**30:.0f} GiB; lower"
                             f" batch.max_fibers or the figure's sizing")


def figure_points(spec) -> set[str]:
    """The points a figure's input plots (its rows' ``point``)."""
    return {r["point"] for r in spec["points"]}


def report(plan, card=None) -> list[dict]:
    """One row per figure and a total: simulations, jobs (batches + single runs), fiber-steps, device-hours (all
    jobs) and of them the GPU-hours (cupy jobs; the rest are hours of a CPU job as the workflow runs it: one thread, two jobs on the 2-core machine)."""
    jobs = job_seconds(plan, card)
    job_of = {m: j for j, (_, members) in jobs.items() for m in members}
    share = {m: jobs[j][0] / len(jobs[j][1]) for m, j in job_of.items()}  # a batch's time split over its members

    def row(label, sims):
        sims = sorted(sims)
        on_gpu = [s for s in sims if plan.sims[s].scene.get("backend") == "cupy"]
        return {"figure": label, "simulations": len(sims), "jobs": len({job_of[s] for s in sims}),
                "fiber_steps": sum(plan.sims[s].n_steps * plan.sims[s].scene["n_fibers"] for s in sims),
                "device_hours": sum(share[s] for s in sims) / 3600.0,
                "gpu_hours": sum(share[s] for s in on_gpu) / 3600.0}

    rows = []
    for fig, spec in plan.figures.items():
        points = figure_points(spec)
        sims = {s for p in points for s in plan.points.get(p, [])}
        sims |= {plan.sims[s].parent for s in list(sims) if plan.sims[s].parent}  # runs a figure's runs start from
        rows.append(row(fig, sims))
    rows.append(row("total", plan.sims))
    return rows


def measured(plan, card=None) -> list[dict]:
    """Every job of ``plan`` whose ``fiberpipe simulate`` log (``results/logs/simulate/SIM.log`` or
    ``simulate_batch/BATCH.log``) ends with its run line: its name, measured stepping seconds, the estimate and their
    ratio. Jobs without a finished log are left out."""
    out = []
    for job, (estimate, members) in job_seconds(plan, card).items():
        kind = "simulate_batch" if job in plan.batches else "simulate"
        path = Path(plan.results) / "logs" / kind / f"{job}.log"
        run = parse_log_line(path.read_text()) if path.exists() else None
        if run is None or run["steps"] == 0:
            continue
        sim = plan.sims[members[0]]
        # a resumed run's line counts its own steps: scale the estimate to them
        estimate *= run["steps"] / max(sim.n_steps, 1)
        out.append({"job": job, "measured_s": run["wall_seconds"], "estimate_s": estimate,
                    "ratio": run["wall_seconds"] / max(estimate, 1e-12), "n_fibers": sim.scene["n_fibers"]})
    return out


def print_measured(rows: list[dict]) -> None:
    """The check of the estimate against the runs: totals, the spread of measured / estimate, the extremes."""
    if not rows:
        print("measured: no finished simulate logs under this config's results folder")
        return
    ratios = sorted(r["ratio"] for r in rows)
    total_m, total_e = sum(r["measured_s"] for r in rows), sum(r["estimate_s"] for r in rows)
    within = sum(1 for x in ratios if 1 / 1.5 <= x <= 1.5) / len(ratios)
    print(f"measured: {len(rows)} jobs, stepping {total_m:.0f} s against {total_e:.0f} s estimated ({total_m / total_e:.2f});"
          f" per job measured / estimate {ratios[0]:.2f} - {ratios[-1]:.2f}, median {ratios[len(ratios) // 2]:.2f},"
          f" {100 * within:.0f} % within 1.5x; SLURM asks for {RUNTIME_MARGIN:g}x the estimate + min_runtime")
    for r in sorted(rows, key=lambda r: r["ratio"])[:3] + sorted(rows, key=lambda r: r["ratio"])[-3:]:
        print(f"  {r['ratio']:5.2f}  {r['measured_s']:8.1f} s measured, {r['estimate_s']:8.1f} s estimated  {r['job']}")


SLURM_PROFILE = Path(__file__).resolve().parents[1] / "profiles" / "slurm" / "config.yaml"


def partition_limit(plan, simulate: dict, card=None, profile: Path = SLURM_PROFILE) -> list[str]:
    """Lines on the jobs longer than ``resources.simulate.max_runtime`` (none without one): how many, the attempts
    they need (each resumes from the last one's checkpoint), and a warning where the SLURM profile's ``retries``
    cannot give them that many."""
    limit = simulate.get("max_runtime")
    if limit is None:
        return []
    need = {job: attempts_needed(seconds, simulate["min_runtime"], limit) for job, (seconds, _) in job_seconds(plan, card).items()}
    long_jobs = [job for job, n in need.items() if n > 1]
    if not long_jobs:
        return [f"max_runtime: every simulate job fits in {limit} min"]
    most = max(need.values())
    retries = int((yaml.safe_load(profile.read_text()) or {}).get("retries", 0)) if profile.exists() else 0
    lines = [f"max_runtime: {len(long_jobs)} simulate jobs need more than {limit} min (with the margin): each goes on from"
             f" its checkpoint in the next attempt, up to {most} attempts"]
    if retries < most - 1:
        lines.append(f"warning: the SLURM profile ({profile}) allows {retries} retries; the longest jobs need {most - 1}"
                     f" (set `retries: {most - 1}` there or raise max_runtime)")
    return lines


def with_ab2(config: dict) -> dict | None:
    """The config with every figure on AB2 (``scene.integrator`` and each figure's ``integrator`` set to ab2), or
    None where it uses AB2 already: the baseline of the saving column."""
    specs = [f for f in config.get("figures", {}).values() if isinstance(f, dict)]
    if all(x.get("integrator", "ab2") == "ab2" for x in [config["scene"], *specs]):
        return None
    out = copy.deepcopy(config)
    for spec in [out["scene"], *(f for f in out.get("figures", {}).values() if isinstance(f, dict))]:
        spec["integrator"] = "ab2"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configfile", required=True)
    ap.add_argument("--card", default=None, help="card of the calibration table (default: H100 for cupy)")
    ap.add_argument("--measured", action="store_true",
                    help="also hold the estimate against the finished runs' logs in the config's results folder")
    args = ap.parse_args(argv)
    try:  # a config that cannot be planned is one line naming the file and the key, as Snakemake's own check
        with open(args.configfile) as fh:
            config = yaml.safe_load(fh)
        plan = fiberplan.build(config, config.get("results", "results"))
        baseline = with_ab2(config)
        ab2 = {r["figure"]: r for r in report(fiberplan.build(baseline, config.get("results", "results")), args.card)} if baseline else {}
        check_device_memory(plan, args.card)
        rows = report(plan, args.card)
    except (OSError, yaml.YAMLError, ValueError, KeyError) as exc:  # KeyError: a card without measured step costs
        print(f"plan_cost: {args.configfile}: {exc.args[0] if isinstance(exc, KeyError) else exc}", file=sys.stderr)
        return 2
    unit, per_hour = ("h", 1.0) if rows[-1]["device_hours"] >= 1.0 else ("min", 60.0)  # a small config in minutes
    extra = f" {'AB2 device-' + unit:>15} {'saving':>7}" if ab2 else ""
    print(f"{'figure':<15} {'sims':>6} {'jobs':>6} {'fiber-steps':>12} {'device-' + unit:>11} {'GPU-' + unit:>9}"
          f" {'CPU-job-' + unit:>12}{extra}")
    for r in rows:
        device, gpu = r["device_hours"] * per_hour, r["gpu_hours"] * per_hour
        line = (f"{r['figure']:<15} {r['simulations']:>6} {r['jobs']:>6} {r['fiber_steps']:>12.3g} {device:>11.1f}"
                f" {gpu:>9.1f} {device - gpu:>12.1f}")
        if ab2:
            base = ab2[r["figure"]]["device_hours"]
            line += f" {base * per_hour:>15.1f} {base / r['device_hours'] if r['device_hours'] > 0 else 1.0:>6.1f}x"
        print(line)
    for w in dict.fromkeys(plan.warnings):
        print(f"warning: {w}")
    for line in partition_limit(plan, config["resources"]["simulate"], args.card):
        print(line)
    if args.measured:
        print_measured(measured(plan, args.card))
    return 0


if __name__ == "__main__":
    sys.exit(main())
