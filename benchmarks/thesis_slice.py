"""A measured slice of the thesis at full scale on one GPU: the batches the plan makes for Fig. 3.6(b) (r_p = 14,
phi = 0.044, N = 3200, 10 Pe x 3 seeds) and a 64 x 3200 batch, each stepped for a while, against fiberpipe.cost.

    python3 benchmarks/thesis_slice.py [--config config/thesis_fast.yaml] [--steps 2000] [--out slice.json]

For each batch: replicas, dt, measured us per step and fiber-steps/s, the estimate of fiberpipe.cost, their ratio,
and the projected hours of the batch's full run. Also one member alone, for the batching gain. The initial states
are the plan's own (random addition per seed; one per seed, shared by the Pe of a batch).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow" / "scripts"))
import fiberplan  # noqa: E402

from fiberpipe.models import RIGID  # noqa: E402
from fiberpipe.cost import simulation_seconds  # noqa: E402
from fiberpipe.engine.initial import initial_state  # noqa: E402
from fiberpipe.engine.state import State  # noqa: E402
from fiberpipe.scene import load_scene  # noqa: E402

_STARTS: dict[tuple, State] = {}


def start_of(scene_cfg: dict, seed: int) -> State:
    """The initial state a one-replica run of ``seed`` starts from (cached: the Pe of a batch share it)."""
    key = (seed, scene_cfg["n_fibers"], scene_cfg["volume_fraction"], scene_cfg["aspect_ratio"])
    if key not in _STARTS:
        one = {**scene_cfg, "replicas": 1, "seed": seed, "peclet": 1.0}
        _STARTS[key] = initial_state(load_scene(one))
    return _STARTS[key]


def batch_state(cfg: dict, start_seeds=None) -> State:
    """The replicas' starts: each seed's own, or (``start_seeds``) those of a few seeds in turn, for a speed-only
    measurement of many replicas without as many random additions."""
    seeds = cfg["seed"] if start_seeds is None else [start_seeds[k % len(start_seeds)] for k in range(len(cfg["seed"]))]
    parts = [start_of(cfg, s) for s in seeds]
    return State.fresh(np.concatenate([p.position for p in parts]), np.concatenate([p.quaternion for p in parts]),
                       np.concatenate([p.box for p in parts]))


def measure(cfg: dict, steps: int, backend_name: str = "cupy", start_seeds=None) -> dict:
    """Step a scene mapping (one or more replicas) on a backend (cupy; numpy for a CPU smoke run); wall time of ``steps`` steady steps."""
    R = int(cfg["replicas"])
    run_cfg = {**cfg, "t_end": cfg["dt"] * (steps + 400), "output": {"every": cfg["dt"] * (steps + 400), "series_every": 100}}
    scene = load_scene({k: v for k, v in run_cfg.items() if k != "init"} | {"init": "random"})
    state = batch_state(run_cfg, start_seeds) if R > 1 else start_of(run_cfg, int(run_cfg["seed"]))
    backend = RIGID.backend(backend_name)(scene, state)
    warm = 200 if backend_name == "cupy" else 2
    backend.advance(warm)  # compile, graph capture, first rebuilds
    t0 = time.perf_counter()
    backend.advance(warm + steps)
    _ = backend.state  # synchronise
    wall = time.perf_counter() - t0
    n = int(cfg["n_fibers"]) * R
    full_steps = round(float(cfg["t_end"]) / float(cfg["dt"]))
    member = {**{k: v for k, v in cfg.items() if k not in ("seed", "peclet", "replicas")}, "t_end": cfg["dt"], "backend": backend_name}
    est_step = simulation_seconds(member, R)
    return {"replicas": R, "n_total": n, "dt": cfg["dt"], "precision": cfg["precision"], "steps": steps,
            "us_per_step": 1e6 * wall / steps, "fiber_steps_per_s": n * steps / wall,
            "estimate_us_per_step": 1e6 * est_step, "measured_over_estimate": (wall / steps) / est_step,
            "full_run_hours": full_steps * wall / steps / 3600.0, "pair_builds": getattr(backend, "pair_builds", None)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "thesis_fast.yaml"))
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--out", default=None)
    ap.add_argument("--big", type=int, default=64, help="replicas of the large batch (0: none)")
    ap.add_argument("--backend", default="cupy", help="cupy (the measurement); numpy for a smoke run on the CPU")
    ap.add_argument("--max-batches", type=int, default=None, help="measure only the first few batches")
    args = ap.parse_args(argv)
    cfg = yaml.safe_load(Path(args.config).read_text())
    cfg["figures"] = {"fig3_6": cfg["figures"]["fig3_6"]}
    plan = fiberplan.build(cfg, "/tmp/thesis_slice")
    rows = plan.figures["fig3_6"]["points"]  # panel (b): the second panel's rows
    panel_b = [r for r in rows if r["panel"] == list(dict.fromkeys(r["panel"] for r in rows))[1]]
    sims = [s for row in panel_b for s in plan.points[row["point"]]]
    batches = sorted({plan.batch_of[s] for s in sims if s in plan.batch_of})[:args.max_batches]
    rows = []
    for b in batches:
        sc = plan.batch_scene(b)
        row = measure(sc, args.steps, args.backend)
        row.update(job=b, peclet=sorted(set(sc["peclet"])))
        rows.append(row)
        print(json.dumps(row), flush=True)
    one = plan.sims[plan.batches[batches[-1]][0]].scene
    alone = measure(one, args.steps, args.backend)
    alone.update(job="one member alone", peclet=[one["peclet"]])
    rows.append(alone)
    print(json.dumps(alone), flush=True)
    if args.big:
        base = plan.batch_scene(batches[-1])
        big = {**base, "replicas": args.big, "seed": list(range(1, args.big + 1)), "peclet": [1000.0] * args.big, "dt": 4e-4}
        row = measure(big, args.steps // 2, args.backend, start_seeds=base["seed"][:3])
        row.update(job=f"{args.big} x 3200 at Pe 1e3", peclet=[1000.0])
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(f"\n{'job':<58} {'R':>3} {'dt':>8} {'us/step':>9} {'fiber-steps/s':>14} {'est us':>8} {'meas/est':>8} {'full run h':>10}")
    for r in rows:
        print(f"{r['job'][:58]:<58} {r['replicas']:>3} {r['dt']:>8.1e} {r['us_per_step']:>9.1f} {r['fiber_steps_per_s']:>14.3e}"
              f" {r['estimate_us_per_step']:>8.1f} {r['measured_over_estimate']:>8.2f} {r['full_run_hours']:>10.2f}")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
