"""Issue 20 on a card: the rigid cupy step with and without the cell-ordered layout, back to back, with a roofline
column and the two kernels timed apart on steps with and without a Verlet rebuild.

    python3 benchmarks/rigid_kernel_times.py --sizes 3200,204800 --replicas 1,64 --precision float32
    python3 benchmarks/rigid_kernel_times.py --integrator split --compare merged --sizes 3200 --replicas 1,4

For each N x replicas and each setting of the compared option (``--compare``: the layout ``cell_order``, or
``merged``, the rebuild inside the step against its own k_build_list launch) off, then on: us/step and fiber-steps/s of the graph-replayed
step (``advance``, as ``fiberpipe bench``), the fraction of the bandwidth bound (``roofline``: the bytes a
fiber-step must move, ``step_bytes``, at the copy bandwidth measured in the same run), the step time of graph
replays back to back and the difference (the host work per step of advance's chunks), then ``--kernel-steps``
directly launched steps with CUDA events around k_integrate and k_forces: their mean times on steps where some
replica rebuilt its list and where none did, and the share of steps with a rebuild. The scene is fiberpipe bench's
(r_p = 10, Pe = 1, dt* = 1e-6; ``--volume-fraction``, ``--init``, ``--integrator``). Needs numpy, cupy and fiberpipe only.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

STATE_VECTORS_READ = 7 + 2  # k_integrate: position, axis, force, torque, quaternion, two AB2 histories; two drift vectors
STATE_VECTORS_WRITTEN = 5 + 2  # position, quaternion, two histories, axis; two drift vectors
FORCE_VECTORS = 3 + 2  # k_forces: its own position, axis, quaternion read; force and torque written
INDEX_BYTES = 8 + 4 + 4 + 4 + 32  # cell binning, perm, row count, nsplit, one 32-byte sector of the row


def step_bytes(itemsize: int) -> int:
    """DRAM bytes one fiber-step must move (docs/gpu.md, "Roofline"; neighbours' data assumed in L2)."""
    return (STATE_VECTORS_READ + STATE_VECTORS_WRITTEN + FORCE_VECTORS) * 4 * itemsize + INDEX_BYTES


def copy_bandwidth(cp, nbytes: int = 1 << 30, repeats: int = 10) -> float:
    """Device-to-device copy bandwidth in bytes/s (read + write counted)."""
    a = cp.zeros(nbytes // 8, dtype=np.float64)
    b = cp.empty_like(a)
    cp.copyto(b, a)
    start, stop = cp.cuda.Event(), cp.cuda.Event()
    start.record()
    for _ in range(repeats):
        cp.copyto(b, a)
    stop.record()
    stop.synchronize()
    return 2.0 * nbytes * repeats / (cp.cuda.get_elapsed_time(start, stop) * 1e-3)


def bench_scene(n: int, replicas: int, volume_fraction: float, init: str, precision: str, integrator: str = "ab2"):
    import warnings

    from fiberpipe.bench import bench_config
    from fiberpipe.scene import load_scene

    with warnings.catch_warnings():  # small boxes are fine for timing
        warnings.simplefilter("ignore")
        return load_scene({**bench_config(n, volume_fraction, 10.0, init, replicas, "cupy", precision), "integrator": integrator})


def graph_step_time(backend, steps: int, min_seconds: float) -> float:
    """us per step of advance() (graph replays), after 5 warm-up steps."""
    backend.advance(backend.step + 5)
    t0, done = time.perf_counter(), 0
    while done == 0 or time.perf_counter() - t0 < min_seconds:
        backend.advance(backend.step + steps)
        done += steps
    return 1e6 * (time.perf_counter() - t0) / done


def replay_step_time(cp, backend, launches: int = 20) -> float:
    """us per step of back-to-back replays of the captured graph (no snapshot, flag read or records between them):
    the device's own step time; advance()'s time minus this is the host work per step of its chunks."""
    if backend._graph is None:
        return float("nan")
    start, stop = cp.cuda.Event(), cp.cuda.Event()
    with backend.stream:
        start.record(backend.stream)
        for _ in range(launches):
            backend._graph.launch(backend.stream)
        stop.record(backend.stream)
        stop.synchronize()
    return cp.cuda.get_elapsed_time(start, stop) * 1e3 / (launches * backend.graph_steps)


def kernel_times(cp, backend, steps: int) -> dict:
    """Direct launches with events: mean us of k_integrate and of the rest of the step (k_build_list, k_stiff_share,
    k_forces: those the backend launches), on steps with and without
    a rebuild in some replica (RU_REBUILD after the step)."""
    from fiberpipe.backends.cupy_backend import F_CELL_NEED, F_LIST_NEED, RU_REBUILD

    e0, e1, e2 = cp.cuda.Event(), cp.cuda.Event(), cp.cuda.Event()
    rows = {True: [], False: []}
    with backend.stream:
        for _ in range(steps):
            e0.record(backend.stream)
            backend._k_integrate(0)
            e1.record(backend.stream)
            backend._launch_lists_and_forces()
            e2.record(backend.stream)
            e2.synchronize()
            rebuilt = bool(np.any(cp.asnumpy(backend.repu[:, RU_REBUILD], stream=backend.stream)))
            rows[rebuilt].append((cp.cuda.get_elapsed_time(e0, e1) * 1e3, cp.cuda.get_elapsed_time(e1, e2) * 1e3))
    flags = backend._read_flags()
    out = {"rebuild_share": len(rows[True]) / max(1, steps), "lists_overflowed": bool(flags[F_LIST_NEED] or flags[F_CELL_NEED])}
    for rebuilt, name in ((True, "rebuild"), (False, "plain")):
        t = np.array(rows[rebuilt]) if rows[rebuilt] else np.full((1, 2), np.nan)
        out[f"integrate_us_{name}"], out[f"forces_us_{name}"] = float(np.mean(t[:, 0])), float(np.mean(t[:, 1]))
    return out


def main(argv=None) -> int:
    import cupy as cp

    from fiberpipe.backends.cupy_backend import CupyBackend
    from fiberpipe.engine.initial import initial_state

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="3200,204800")
    ap.add_argument("--replicas", default="1,64", help="comma-separated; each with every size")
    ap.add_argument("--precision", default="float32", choices=["float32", "float64"])
    ap.add_argument("--volume-fraction", type=float, default=0.05)
    ap.add_argument("--init", default="random", choices=["random", "lattice"])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--min-seconds", type=float, default=0.5)
    ap.add_argument("--kernel-steps", type=int, default=300)
    ap.add_argument("--integrator", default="ab2", choices=["ab2", "split"])
    ap.add_argument("--compare", default="cell_order", choices=["cell_order", "merged"],
                    help="the backend option set off, then on, back to back: the cell-ordered layout, or the rebuild inside the"
                         " step (merged: 2 launches a step, 3 for the split integrator; off: k_build_list, one launch more)")
    args = ap.parse_args(argv)
    bandwidth = copy_bandwidth(cp)
    itemsize = np.dtype(args.precision).itemsize
    bound = bandwidth / step_bytes(itemsize)
    print(f"copy bandwidth {bandwidth / 1e12:.2f} TB/s; {step_bytes(itemsize)} B per fiber-step ({args.precision}):"
          f" bound {bound:.3g} fiber-steps/s", flush=True)
    print(f"integrator {args.integrator}; A/B of {args.compare}", flush=True)
    print(f"| N | replicas | {args.compare.replace('_', ' ')} | us/step | fiber-steps/s | roofline | graph replays us/step | host us/step |"
          " integrate us (plain / rebuild) | forces us (plain / rebuild) | steps with a rebuild |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---|---|---:|")
    for n in (int(s) for s in args.sizes.split(",") if s):
        for replicas in (int(r) for r in args.replicas.split(",") if r):
            scene = bench_scene(n, replicas, args.volume_fraction, args.init, args.precision, args.integrator)
            state = initial_state(scene)
            for on in (False, True):
                backend = CupyBackend(scene, state, **{args.compare: on})
                us = graph_step_time(backend, args.steps, args.min_seconds)
                rate = n * replicas / (us * 1e-6)
                device_us = replay_step_time(cp, backend)
                k = kernel_times(cp, backend, args.kernel_steps)
                note = " (a list overflowed: kernel times invalid)" if k["lists_overflowed"] else ""
                print(f"| {n} | {replicas} | {'on' if on else 'off'} | {us:.1f} | {rate:.3g} | {rate / bound:.1%} |"
                      f" {device_us:.1f} | {us - device_us:.1f} | {k['integrate_us_plain']:.1f} / {k['integrate_us_rebuild']:.1f} | {k['forces_us_plain']:.1f} /"
                      f" {k['forces_us_rebuild']:.1f} | {k['rebuild_share']:.0%}{note} |", flush=True)
                del backend
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
