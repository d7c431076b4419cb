"""``fiberpipe bench``: fiber-steps per second against N for one or more backends (``--backend numpy,cpu``: back to
back at each N), optionally appended to a markdown file.

Scene: r_p = 10, Pe = 1, dt* = 1e-6 (stable for the thesis's repulsion), random or lattice start. The timing
excludes set-up (initial state, first neighbour list) and covers ``--steps`` steps including neighbour-list
rebuilds and Brownian noise.
"""
from __future__ import annotations

import datetime
import os
import platform
import subprocess
import time
import warnings
from pathlib import Path

from .models import backend_for
from .scene import load_scene

BENCH_BACKENDS = ("numpy", "cpu", "auto", "cupy")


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
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            name = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), name)
    except OSError:
        pass
    return f"CPU {name}, {os.cpu_count()} cores, Python {platform.python_version()}"


def bench_config(n: int, volume_fraction: float, aspect_ratio: float, init: str, replicas: int, backend_name: str, precision: str) -> dict:
    """The benchmark scene (also benchmarks/rigid_kernel_times.py's): r_p, phi, Pe = 1, dt* = 1e-6, a series record
    every 1000 steps."""
    return {"aspect_ratio": aspect_ratio, "n_fibers": n, "volume_fraction": volume_fraction, "peclet": 1.0, "dt": 1e-6, "t_end": 1.0,
            "output": {"every": 1e-3, "series_every": 1000}, "init": init, "replicas": replicas, "backend": backend_name,
            "allow_small_box": True, "precision": precision}


def time_backend(backend_name: str, n: int, steps: int, volume_fraction: float, aspect_ratio: float, init: str, replicas: int = 1,
                 min_seconds: float = 0.0, precision: str = "auto"):
    """Time ``steps`` steps (repeated until ``min_seconds`` of wall time) after 5 warm-up steps. Also the process's
    CPU time (all threads), the figure that a machine shared with other work does not distort. ``precision: auto`` is
    float32 on cupy and float64 elsewhere."""
    if precision == "auto":
        precision = "float32" if backend_name == "cupy" else "float64"
    with warnings.catch_warnings():  # small boxes are fine for timing
        warnings.simplefilter("ignore")
        scene = load_scene(bench_config(n, volume_fraction, aspect_ratio, init, replicas, backend_name, precision))
    backend = backend_for(scene)
    backend.advance(5)  # warm-up: first steps, kernel compilation
    t0, c0, done = time.perf_counter(), time.process_time(), 0
    while done == 0 or time.perf_counter() - t0 < min_seconds:
        backend.advance(5 + done + steps)
        done += steps
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    fs = n * replicas * done
    return {"n": n, "replicas": replicas, "steps": done, "wall_s": wall, "fiber_steps_per_s": fs / wall,
            "fiber_steps_per_cpu_s": fs / max(cpu, 1e-9), "us_per_step": 1e6 * wall / done, "backend": backend.name,
            "precision": precision,
            "load": os.getloadavg()[0]}


def main(args) -> int:
    sizes = [int(s) for s in args.sizes.split(",") if s]
    names = [b for b in args.backend.split(",") if b]
    for b in names:
        if b not in BENCH_BACKENDS:
            raise SystemExit(f"fiberpipe bench: unknown backend {b!r}; allowed: {', '.join(BENCH_BACKENDS)}")
    rows = []
    for n in sizes:
        for name in names:  # back to back at each N, so that a changing load hits every backend alike
            row = time_backend(name, n, args.steps, args.volume_fraction, args.aspect_ratio, args.init, args.replicas,
                               args.min_seconds, args.precision)
            rows.append(row)
            print(f"{row['backend']:>6} {row['precision']} N = {n:>6} x {row['replicas']} replica(s): {row['fiber_steps_per_s']:12,.0f} fiber-steps/s"
                  f"  ({row['us_per_step']:,.0f} us/step, {row['steps']} steps; {row['fiber_steps_per_cpu_s']:,.0f} per CPU-second;"
                  f" load {row['load']:.1f})", flush=True)
    if args.append:
        stamp = datetime.date.today().isoformat()
        lines = [
            "",
            f"### {', '.join(names)} backend, {stamp}, commit {_commit()}",
            f"Machine: {_machine(names[-1])}. Scene: r_p = {args.aspect_ratio}, phi = {args.volume_fraction}, Pe = 1,"
            f" dt* = 1e-6, init {args.init}, >= {args.steps} timed steps (`fiberpipe bench`). Load: the 1-minute load average"
            f" when the row finished; fiber-steps per CPU-second counts the CPU time of all the process's threads.",
            "",
            "| N | replicas | backend | precision | fiber-steps/s | us/step | fiber-steps per CPU-s | load |",
            "|---:|---:|---|---|---:|---:|---:|---:|",
        ]
        lines += [f"| {r['n']} | {r['replicas']} | {r['backend']} | {r['precision']} | {r['fiber_steps_per_s']:,.0f} | {r['us_per_step']:,.0f} |"
                  f" {r['fiber_steps_per_cpu_s']:,.0f} | {r['load']:.1f} |" for r in rows]
        path = Path(args.append)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            path.write_text("# Benchmarks\n\nEvery figure names its machine or card and the commit it ran on.\n")
        with path.open("a") as fh:
            fh.write("\n".join(lines) + "\n")
    return 0
