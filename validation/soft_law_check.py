"""The default's soft repulsion (f_rep = 30, a_rep = 3) against the thesis's (150, 20) on the default's own points
(issue 17, item 5): does the model change move the structure and the rheology that the default's figures show?

Points, taken from the default config's plan (workflow/scripts/fiberplan.build: N, box, start, run length, frame
grid and the analysis windows of each point exactly as the workflow makes them):

* r_p = 5 at rest, phi = 0.15, 0.3, 0.52 and 0.7 (Figs. 3.2-3.4; 0.52 is the default's point nearest 0.5, its
  "smectic"; 0.7 is the default's "solid", whose own law is the config's steeper (60, 6) on a hexagonal start):
  <S>, the contact peaks of g_perp (side by side, r/D <= 1.5) and of g_par (end to end, at one layer spacing
  L + D), <psi6> = <|psi_j|> and the phase label (analysis ``phase``, the classifier of Figs. 3.3-3.5);
* Fig. 3.6's points at Pe = 1 and 1e3 (panels (a) r_p = 8, phi = 0.031 and (b) r_p = 4, phi = 0.044):
  eta_r and <S> (analysis ``stress``).

Each point runs twice, with the default's law at the default's dt and with the thesis's law at the planned dt of
``integrator: split`` (step_laws.planned_dt) where the Brownian steps set the limit (at rest and Pe = 1); at
Pe = 1e3 the thesis's law runs with AB2 at the default's dt (the flow sets the step there, and planned_dt gives the
same 5e-4 for both laws). Every run holds ``--seeds`` (default 4) as replicas of one batch on ``backend: cpu``; each
value is the mean over the seeds with its Student-t 95 % interval over the seeds' own block averages. The verdict
per quantity: "agrees" when the difference of the two laws lies within its 95 % interval (the two half-widths in
quadrature), else "differs" by the default's difference relative to the thesis's value.

    nice python3 validation/soft_law_check.py --work /tmp/soft_law [--seeds 1,2,3,4] [--scale 1] [--out table.md]

``--scale`` shortens every run (times the run length; analysis windows scale with it). Results are kept in
``--work``: a finished run is not repeated. ``--bench STEPS`` times both laws' batches per point instead (the best
of three timings of STEPS steps of one replica, from the last frame of each law's finished run in ``--work``) and
prints the cost of the thesis's law per step and per run. ``--ab2-check DT,T`` runs, from the last frame of each
point's thesis run, the thesis's law for a time T with the split (its planned dt) and with AB2 at DT, and compares
their contact structure (is the split's the law's own?). Results and their reading: docs/thesis_comparison.md, "The default's
soft law".
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow" / "scripts"))
import fiberplan  # noqa: E402

from fiberpipe import simulation  # noqa: E402
from fiberpipe.models import backend_for  # noqa: E402
from fiberpipe.analysis import runner  # noqa: E402
from fiberpipe.analysis.statistics import t_interval  # noqa: E402
from fiberpipe.io.trajectory import replica_paths  # noqa: E402
from fiberpipe.scene import load_scene  # noqa: E402
from fiberpipe.speed_accuracy import THESIS_LAW  # noqa: E402
from fiberpipe.step_laws import planned_dt  # noqa: E402

REST_PHI = (0.15, 0.3, 0.52, 0.7)
SHEAR_POINTS = ((8.0, 0.031), (4.0, 0.044))  # Fig. 3.6 panels (a), (b) of the default
SHEAR_PECLET = (1.0, 1000.0)
CONTACT_PEAK_MAX_R_OVER_D = 1.5  # side-by-side contact of g_perp: its first peak, below 1.5 D
SPLIT_BELOW_PECLET = 1e2  # the Brownian steps set the thesis law's step below this (docs/speed_accuracy.md)


def default_points(config_file: Path, work: Path) -> list[tuple[str, dict, dict]]:
    """(name, scene of the point's first seed, the point's plan meta) of every point checked, from the default plan."""
    plan = fiberplan.build(yaml.safe_load(config_file.read_text()), str(work / "plan"), validate_scenes=False)
    found = {}
    for sim in plan.sims.values():
        sc = sim.scene
        if sim.parent or "stress" in sc or "mass" in sc or sc.get("model") == "flexible":
            continue
        rp, phi, pe = float(sc["aspect_ratio"]), float(sc["volume_fraction"]), float(sc["peclet"])
        rest = rp == 5.0 and pe == 0.0 and phi in REST_PHI
        shear = (rp, phi) in SHEAR_POINTS and pe in SHEAR_PECLET
        if rest or shear:
            name = f"rp{rp:g}_phi{phi:g}_pe{pe:g}"
            found.setdefault(name, (name, sc, plan.point_meta[sim.point], plan, sim.point))
    missing = len(REST_PHI) + len(SHEAR_POINTS) * len(SHEAR_PECLET) - len(found)
    if missing:
        raise SystemExit(f"{missing} of the checked points are not in {config_file}'s plan: {sorted(found)}")
    return [found[k] for k in sorted(found)]


def law_scene(scene: dict, law: str, seeds: list[int], scale: float) -> dict:
    """The point's scene with ``law`` (default | thesis), the seeds as replicas, cpu backend, run length x scale, the
    frame grid kept in time (whole multiples of the law's dt)."""
    pe = float(scene["peclet"])
    cfg = {k: v for k, v in scene.items() if k != "title"}
    dt = float(scene["dt"])
    if law == "thesis":
        cfg["interaction"] = dict(THESIS_LAW)
        if pe < SPLIT_BELOW_PECLET:
            dt = planned_dt(float(scene["aspect_ratio"]), pe, THESIS_LAW["a_rep"], THESIS_LAW["f_rep"],
                            integrator="split").dt
            cfg["integrator"] = "split"
    frames = round(float(scene["t_end"]) / float(scene["output"]["every"]))
    frame_steps = max(1, round(scale * float(scene["output"]["every"]) / dt))
    series_steps = max(1, round(frame_steps * frames / 1000))  # the default's 1000 series points a run
    frame_steps = series_steps * max(1, round(frame_steps / series_steps))
    every = float(f"{frame_steps * dt:.12g}")
    cfg.update(dt=dt, t_end=float(f"{frames * every:.12g}"), output={"every": every, "series_every": series_steps},
               seed=list(seeds), replicas=len(seeds), peclet=pe, backend="cpu", title=f"soft-law check {law}")
    return cfg


def simulate(cfg: dict, out: Path) -> tuple[list[str], float]:
    """Run the batch once (kept in ``out``); its replica files and the wall time of the run (0 if it existed)."""
    paths = [str(p) for p in replica_paths(out / "traj.nc", cfg["replicas"])]
    done = out / "done.json"
    if done.exists():
        return paths, float(json.loads(done.read_text())["wall_s"])
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary = simulation.run(load_scene(cfg), out / "traj.nc")
    wall = time.perf_counter() - t0
    done.write_text(json.dumps({"wall_s": wall, "fiber_steps": summary.fiber_steps, "scene": cfg}))
    return paths, wall


def analysis_params(plan, point: str, meta: dict, cfg: dict, kind: str) -> dict:
    """The workflow's parameters of ``kind`` for the point (plan.analysis_args) on this run's time grid."""
    plan.point_meta[point] = {**meta, "t_end": cfg["t_end"], "frame_every": cfg["output"]["every"]}
    try:
        _, _, params = runner.parse_rest(plan.analysis_args(point, kind))
    finally:
        plan.point_meta[point] = meta
    return params


def contact_peaks(ds: xr.Dataset) -> dict[str, float]:
    """The side-by-side contact peak of g_perp (its largest value below 1.5 D) and g_par's peak at one layer spacing
    (end to end), from one seed's ``phase`` analysis."""
    r_over_d = ds["r_over_D"].values
    g_perp = ds["g_perp_mean"].values
    near = r_over_d <= CONTACT_PEAK_MAX_R_OVER_D
    return {"g_perp_contact": float(np.nanmax(g_perp[near])), "g_par_layer": float(ds["g_par_peak_value"].values)}


def measure(plan, point: str, meta: dict, cfg: dict, paths: list[str], work: Path) -> dict:
    """Per-seed values of the point's quantities (``phase`` at rest, ``stress`` under shear) and the labels."""
    kind = "phase" if float(cfg["peclet"]) == 0.0 else "stress"
    params = analysis_params(plan, point, meta, cfg, kind)
    per_seed: dict[str, list] = {}
    for k, path in enumerate(paths):
        out = work / f"{kind}_r{k:03d}.nc"
        ds = xr.open_dataset(out) if out.exists() else runner.run(kind, [path], str(out), **params)
        values = {"S": float(ds["S_mean"].values)}
        if kind == "phase":
            values |= {"psi6": float(ds["psi6_local_mean"].values), **contact_peaks(ds), "phase": str(ds["phase"].values)}
        else:
            values["eta_r"] = float(ds["eta_r_mean"].values)
        for name, v in values.items():
            per_seed.setdefault(name, []).append(v)
    return per_seed


def summarise(per_seed: dict) -> dict:
    """Mean and 95 % half-width over the seeds of every numeric quantity; the labels counted."""
    out = {}
    for name, values in per_seed.items():
        if name == "phase":
            out[name] = ", ".join(f"{lab} {values.count(lab)}/{len(values)}" for lab in sorted(set(values)))
        else:
            mean, half, _ = t_interval(np.asarray(values, dtype=float))
            out[name] = (float(mean), float(half))
    return out


def verdict(default: tuple[float, float], thesis: tuple[float, float]) -> str:
    """'agrees' when the difference thesis - default lies within its 95 % interval (the two half-widths combined in
    quadrature), else 'differs' with the difference relative to the thesis's value."""
    (ma, ha), (mb, hb) = default, thesis
    half = math.hypot(ha, hb)
    if abs(mb - ma) <= half:
        return "agrees"
    return f"differs: {100 * (ma - mb) / abs(mb):+.2g} % ± {100 * half / abs(mb):.2g} %"


def table(rows: list[dict]) -> str:
    """The Markdown table: one line per point and quantity."""
    lines = ["| point | quantity | the default's law | the thesis's law (150, 20) | verdict |", "|---|---|---|---|---|"]
    for row in rows:
        for name in ("S", "g_perp_contact", "g_par_layer", "psi6", "phase", "eta_r"):
            if name not in row["default"]:
                continue
            a, b = row["default"][name], row["thesis"][name]
            if name == "phase":
                same = "agrees" if a.split()[0] == b.split()[0] and len(a.split(",")) == len(b.split(",")) == 1 else "differs"
                lines.append(f"| {row['point']} | phase label (seeds) | {a} | {b} | {same} |")
                continue
            lines.append(f"| {row['point']} | {name} | {a[0]:.4g} ± {a[1]:.2g} | {b[0]:.4g} ± {b[1]:.2g} | {verdict(a, b)} |")
    return "\n".join(lines)


def cost_lines(rows: list[dict]) -> str:
    """Each run's law, dt, integrator, steps, fiber-steps and wall time (the machine is shared: indicative)."""
    lines = ["| point | law | integrator | dt* | t_end | steps | fibers x replicas | wall s |", "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        for law in ("default", "thesis"):
            c = row["runs"][law]
            steps = round(c["t_end"] / c["dt"])
            lines.append(f"| {row['point']} | {law} {c['interaction']['f_rep']:g}/{c['interaction']['a_rep']:g} | "
                         f"{c.get('integrator', 'ab2')} | {c['dt']:g} | {c['t_end']:g} | {steps} | {c['n_fibers']} x "
                         f"{c['replicas']} | {row['wall'][law]:.0f} |")
    return "\n".join(lines)


def step_seconds(cfg: dict, steps: int, rounds: int = 3) -> float:
    """Wall seconds of one step of the batch (its initial state, after a warm-up), the best of ``rounds`` timings:
    the least disturbed by the other jobs of a shared machine."""
    backend = backend_for(load_scene(cfg))
    backend.advance(20)
    best = math.inf
    for k in range(rounds):
        t0 = time.perf_counter()
        backend.advance(20 + (k + 1) * steps)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def bench_lines(points, seeds: list[int], steps: int, work: Path) -> str:
    """The cost of the thesis's law against the default's per point: seconds a step of each (``step_seconds``; one
    replica, from the last frame of the law's finished run in ``work`` where there is one, so that both laws are
    timed with their own steady contacts, else from the initial state) and the run's cost ratio (steps x seconds a
    step)."""
    lines = ["| point | default: s/step (dt*) | thesis: s/step (dt*, integrator) | per step | per run | timed from |",
             "|---|---|---|---|---|---|"]
    for name, scene, _, _, _ in points:
        cfgs, start = {}, "initial state"
        for law in ("default", "thesis"):
            cfg = law_scene(scene, law, seeds[:1], 1.0)
            last = work / name / law / "traj_r000.nc"
            if last.exists():
                cfg["init"], start = str(last), "last frame of the run"
            cfgs[law] = cfg
        sd, st = step_seconds(cfgs["default"], steps), step_seconds(cfgs["thesis"], steps)
        d, t = cfgs["default"], cfgs["thesis"]
        run = (st * t["t_end"] / t["dt"]) / (sd * d["t_end"] / d["dt"])
        lines.append(f"| {name} | {sd:.3g} ({d['dt']:g}) | {st:.3g} ({t['dt']:g}, {t.get('integrator', 'ab2')}) | "
                     f"{st / sd:.2f}x | {run:.2f}x | {start} |")
        print(lines[-1], flush=True)
    return "\n".join(lines)


def ab2_check(point, seeds: list[int], work: Path, dt_ab2: float, t_run: float) -> str:
    """Is the split's structure at its planned dt the thesis law's own? From the last frame of the thesis run (seed
    ``seeds[0]``), run the thesis's law for ``t_run`` with the split at its planned dt and with AB2 at ``dt_ab2`` (its
    converged step), and compare the ``phase`` quantities over that window (the contact structure relaxes within
    it; S and psi6 stay near the common start, so their agreement is weak evidence)."""
    name, scene, meta, plan, pt = point
    base = law_scene(scene, "thesis", seeds[:1], 1.0)
    start = work / name / "thesis" / "traj_r000.nc"
    frames = 20
    out = {}
    every = float(f"{max(1, round(t_run / frames / base['dt'])) * base['dt']:.12g}")  # a multiple of both steps
    for label, integrator, dt in (("split", "split", base["dt"]), ("ab2", "ab2", dt_ab2)):
        series = max(1, round(every / dt / 10))
        cfg = {**base, "integrator": integrator, "dt": dt, "init": str(start), "t_end": float(f"{frames * every:.12g}"),
               "output": {"every": every, "series_every": series}, "title": f"soft-law check: thesis law, {label}"}
        if integrator == "ab2":
            cfg.pop("noise", None)
        run_dir = work / name / f"check_{label}_{dt:g}"
        paths, wall = simulate(cfg, run_dir)
        check_meta = {**meta, "t_end": cfg["t_end"], "frame_every": every}
        params = analysis_params(plan, pt, check_meta, cfg, "phase")
        params["start"], params["block"] = 0.5 * t_run, float(f"{0.5 * t_run / 3 * (1 - 1e-9):.9g}")
        res = work / name / f"check_{label}_{dt:g}" / "phase.nc"
        ds = xr.open_dataset(res) if res.exists() else runner.run("phase", paths, str(res), **params)
        out[label] = ({"S": float(ds["S_mean"].values), "psi6": float(ds["psi6_local_mean"].values), **contact_peaks(ds)},
                      {"S": float(ds["S_ci95"].values), "psi6": float(ds["psi6_local_ci95"].values)}, dt, wall)
    lines = [f"| {name}, thesis law from the run's last frame, t* = {t_run:g} | split dt* = {out['split'][2]:g} | "
             f"ab2 dt* = {out['ab2'][2]:g} |", "|---|---|---|"]
    for key in ("S", "psi6", "g_perp_contact", "g_par_layer"):
        cells = []
        for label in ("split", "ab2"):
            v, ci = out[label][0][key], out[label][1].get(key)
            cells.append(f"{v:.4g}" + (f" ± {ci:.2g}" if ci is not None else ""))
        lines.append(f"| {key} | {cells[0]} | {cells[1]} |")
    lines.append(f"| wall s | {out['split'][3]:.0f} | {out['ab2'][3]:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "config.yaml"))
    ap.add_argument("--work", required=True, help="directory of the runs and analyses (reused)")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--scale", type=float, default=1.0, help="run length x this")
    ap.add_argument("--only", default="", help="comma-separated point names (default: all)")
    ap.add_argument("--out", default=None, help="write the Markdown tables here")
    ap.add_argument("--bench", type=int, default=0, metavar="STEPS",
                    help="instead: time STEPS steps of each law's batch per point (best of 3) and print the cost table")
    ap.add_argument("--ab2-check", default="", metavar="DT,T",
                    help="instead: from each point's finished thesis run, the split against AB2 at DT over a time T")
    args = ap.parse_args(argv)
    work = Path(args.work)
    seeds = [int(s) for s in args.seeds.split(",")]
    only = {s for s in args.only.split(",") if s}
    points = [p for p in default_points(Path(args.config), work) if not only or p[0] in only]
    if args.ab2_check:
        dt_ab2, t_run = (float(x) for x in args.ab2_check.split(","))
        text = "\n\n".join(ab2_check(p, seeds, work, dt_ab2, t_run) for p in points) + "\n"
        print(text)
        if args.out:
            Path(args.out).write_text(text)
        return 0
    if args.bench:
        text = bench_lines(points, seeds, args.bench, work) + "\n"
        if args.out:
            Path(args.out).write_text(text)
        return 0
    rows = []
    for name, scene, meta, plan, point in points:
        row = {"point": name, "runs": {}, "wall": {}}
        for law in ("default", "thesis"):
            cfg = law_scene(scene, law, seeds, args.scale)
            run_dir = work / name / law
            paths, row["wall"][law] = simulate(cfg, run_dir)
            row["runs"][law] = cfg
            row[law] = summarise(measure(plan, point, meta, cfg, paths, run_dir))
            print(f"{name} {law}: {row[law]} ({row['wall'][law]:.0f} s)", flush=True)
        rows.append(row)
    text = table(rows) + "\n\n" + cost_lines(rows) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
