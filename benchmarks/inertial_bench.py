"""Fiber-steps per second of the inertial model (appendix A) on the NumPy and the compiled CPU backend, back to back,
on the scenes of the workflow's Fig. A.1 (the plan's own simulations of a config, one per m*).

    python3 benchmarks/inertial_bench.py [--config config/config.yaml] [--steps 300] [--masses 1e-3,1.0] [--out rows.json]

For each m*: wall-clock and CPU-time rates (CPU time of all the process's threads: what a free core would do on a
shared machine), after a few warm-up steps, from the plan's initial state (random addition, thermal velocities).
The inertialess run of the same scene is timed too, for the cost of the inertial step itself.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow" / "scripts"))
import fiberplan  # noqa: E402

from fiberpipe.models import RIGID  # noqa: E402
from fiberpipe.engine.initial import initial_state  # noqa: E402
from fiberpipe.scene import load_scene  # noqa: E402


def measure(scene_cfg: dict, backend_name: str, steps: int, warm: int = 5) -> dict:
    cfg = {**scene_cfg, "backend": backend_name, "t_end": scene_cfg["dt"] * (steps + warm + 10),
           "output": {"every": scene_cfg["dt"] * (steps + warm + 10), "series_every": 100}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = load_scene(cfg)
    backend = RIGID.backend(backend_name)(scene, initial_state(scene))
    backend.advance(warm)
    t0, c0 = time.perf_counter(), time.process_time()
    backend.advance(warm + steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    fs = scene.n_fibers * scene.replicas * steps
    return {"mass": scene.mass, "n": scene.n_fibers, "replicas": scene.replicas, "backend": backend.name, "steps": steps,
            "fiber_steps_per_s": fs / wall, "fiber_steps_per_cpu_s": fs / max(cpu, 1e-9), "us_per_step": 1e6 * wall / steps,
            "load": os.getloadavg()[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "config.yaml"))
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--masses", default=None, help="comma-separated m* of the figure to time (default: all)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    cfg = yaml.safe_load(Path(args.config).read_text())
    cfg["figures"] = {"figA_1": cfg["figures"]["figA_1"]}
    plan = fiberplan.build(cfg, "/tmp/inertial_bench", validate_scenes=False)
    scenes = sorted((s.scene for s in plan.sims.values()), key=lambda sc: float(sc.get("mass", 0.0)))
    if args.masses:
        keep = {float(m) for m in args.masses.split(",")} | {0.0}
        scenes = [sc for sc in scenes if float(sc.get("mass", 0.0)) in keep]
    rows = []
    for sc in scenes:
        for name in ("numpy", "cpu"):  # back to back, so that a changing load hits both alike
            row = measure(sc, name, args.steps)
            rows.append(row)
            print(f"m* = {row['mass']:<8g} N = {row['n']} {row['backend']:>5}: {row['fiber_steps_per_s']:11,.0f} fiber-steps/s"
                  f" ({row['us_per_step']:,.0f} us/step; {row['fiber_steps_per_cpu_s']:,.0f} per CPU-s; load {row['load']:.1f})",
                  flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
