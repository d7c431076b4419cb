"""``fiberpipe bench``: fibre-steps per second against N for a backend, optionally appended to a markdown file.

Scene: r_p = 10, Pe = 1, dt* = 1e-6 (stable for the thesis's repulsion), random or lattice start. The timing
excludes set-up (initial state, first neighbour list) and covers ``--steps`` steps including neighbour-list
rebuilds and Brownian noise.
"""
from __future__ import annotations

import datetime
import platform
import subprocess
import time
from pathlib import Path

from .backends import backend_for
from .scene import load_scene


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _machine(backend_name: str) -> str:
    if backend_name == "cupy":
        import cupy

        props = cupy.cuda.runtime.getDeviceProperties(0)
        return f"{props['name'].decode()} (driver {cupy.cuda.runtime.driverGetVersion()})"
    import os

    return f"CPU {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def time_backend(backend_name: str, n: int, steps: int, volume_fraction: float, aspect_ratio: float, init: str, replicas: int = 1):
    scene = load_scene({"aspect_ratio": aspect_ratio, "n_fibers": n, "volume_fraction": volume_fraction, "peclet": 1.0,
                        "dt": 1e-6, "t_end": 1.0, "output": {"every": 1e-3, "series_every": 1000}, "init": init,
                        "replicas": replicas, "backend": backend_name, "allow_small_box": True,
                        "precision": "float32" if backend_name == "cupy" else "float64"})
    backend = backend_for(scene)
    backend.advance(5)  # warm-up: first steps, kernel compilation
    t0 = time.perf_counter()
    backend.advance(5 + steps)
    wall = time.perf_counter() - t0
    return {"n": n, "replicas": replicas, "steps": steps, "wall_s": wall, "fiber_steps_per_s": n * replicas * steps / wall,
            "us_per_step": 1e6 * wall / steps}


def main(args) -> int:
    sizes = [int(s) for s in args.sizes.split(",") if s]
    rows = []
    for n in sizes:
        row = time_backend(args.backend, n, args.steps, args.volume_fraction, args.aspect_ratio, args.init, args.replicas)
        rows.append(row)
        print(f"N = {n:>8} x {row['replicas']} replica(s): {row['fiber_steps_per_s']:12,.0f} fibre-steps/s"
              f"  ({row['us_per_step']:,.0f} us/step, {row['steps']} steps)", flush=True)
    if args.append:
        stamp = datetime.date.today().isoformat()
        lines = [
            "",
            f"### {args.backend} backend, {stamp}, commit {_commit()}",
            f"Machine: {_machine(args.backend)}. Scene: r_p = {args.aspect_ratio}, phi = {args.volume_fraction}, Pe = 1,"
            f" dt* = 1e-6, init {args.init}, {args.steps} timed steps (`fiberpipe bench`).",
            "",
            "| N | replicas | fibre-steps/s | us/step |",
            "|---:|---:|---:|---:|",
        ]
        lines += [f"| {r['n']} | {r['replicas']} | {r['fiber_steps_per_s']:,.0f} | {r['us_per_step']:,.0f} |" for r in rows]
        path = Path(args.append)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            path.write_text("# Benchmarks\n\nEvery figure names its machine or card and the commit it ran on.\n")
        with path.open("a") as fh:
            fh.write("\n".join(lines) + "\n")
    return 0
