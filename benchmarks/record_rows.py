"""Host time of a chunk's series records (the cupy and cpu backends' rigid_layout.records_from_rows, one pass over all
record rows of a chunk) for batches of 1 / 64 / 256 replicas x 3200 fibers and three record steps a chunk (the
default check_every of 256 steps at series_every 100). CPU only; prints us per chunk and per record.

    python3 benchmarks/record_rows.py
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from fiberpipe.backends.rigid_layout import R_MINGAP, R_STRIDE, records_from_rows
from fiberpipe.bench import bench_config
from fiberpipe.engine.rigid import RigidModel
from fiberpipe.scene import load_scene


def per_chunk_seconds(fn, min_seconds: float = 1.0) -> float:
    t0, n = time.perf_counter(), 0
    while n == 0 or time.perf_counter() - t0 < min_seconds:
        fn()
        n += 1
    return (time.perf_counter() - t0) / n


def main() -> int:
    steps_per_chunk = 3
    print("| replicas | records a chunk | us / chunk | us / record |")
    print("|---:|---:|---:|---:|")
    for replicas in (1, 64, 256):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene = load_scene(bench_config(3200, 0.05, 10.0, "random", replicas, "numpy", "float64"))
        model = RigidModel(scene)
        box = np.tile(np.asarray(scene.box, dtype=float), (replicas, 1))
        rows = np.random.default_rng(1).normal(size=(steps_per_chunk * replicas, R_STRIDE))
        rows[:, R_MINGAP] = 0.3
        reps = np.tile(np.arange(replicas), steps_per_chunk)
        steps = np.repeat(np.arange(steps_per_chunk) * 100, replicas)
        seconds = per_chunk_seconds(lambda: records_from_rows(scene, model, box, 3200, reps, steps, rows))
        print(f"| {replicas} | {len(rows)} | {1e6 * seconds:,.0f} | {1e6 * seconds / len(rows):,.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
