"""Validate and benchmark the CuPy backend on one GPU in one go: ``python3 validation/gpu_validation.py``.

Parts (each guarded, so one failure leaves the others; a short table is printed last):

  env   card, driver, CUDA, measured copy bandwidth and FP32/FP64 FMA rates (the roofline ceilings), NVRTC time
  f     formula parity: segment contact, minimum image, contact force, Philox words, Brownian normals
  a     identical state and noise, dense sheared system (r_p 10, phi 0.3 lattice, Pe 1 and 4, dt 1e-6, 1000 steps):
        float64 GPU vs NumPy (bound 1e-10), float32 GPU vs NumPy (reported); plus a cell-list case (phi 0.05, 3200)
  b     isolated fibers (R replicas of n_fibers = 1): D_par, D_perp, D_R vs the analytic values; Jeffery period
  c     3200-fiber sheared suspension: S and eta_r, GPU replicas vs NumPy within statistical error
  d     fiber-steps/s vs N (phi 0.05 random, phi 0.5 lattice; float32 and float64; single system and 64 x 3200),
        graph vs direct launches, NumPy on the same host

Everything also goes to $OUT (results.json, benchmarks.png, log.txt) when OUT is set. Options: ``--quick``
(smaller sizes), ``--parts a,b`` (a subset).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
import traceback

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests"))
from gpu_probes import load_probes  # noqa: E402  (the probe kernels of tests/kernels/probes.cu)

THESIS_H100_US_PER_STEP = {1600: 65.0, 6400: 78.0, 25600: 180.0}  # thesis's CUDA program on one H100 (issue 4)

_LOG: list[str] = []


def log(msg: str = "") -> None:
    print(msg, flush=True)
    _LOG.append(msg)


# ---- helpers ----------------------------------------------------------------------------------------------------------
def _scene(**kw):
    from fiberpipe.scene import build_scene

    base = dict(peclet=1.0, dt=1e-6, t_end=1.0, output=dict(every=1e-3, series_every=100), seed=1)
    base.update(kw)
    return build_scene(base)


def _rsa_state(n: int, phi: float, seed: int = 1):
    """A random start (the engine's random sequential addition) of one replica."""
    from fiberpipe.engine.initial import initial_state

    sc = _scene(n_fibers=n, volume_fraction=phi, init="random", seed=seed)
    return sc, initial_state(sc)


def _tile(state, box, factors):
    """Periodic copies of a one-replica state (at zero Lees-Edwards offset): a larger valid random start."""
    from fiberpipe.engine.state import State

    kx, ky, kz = factors
    pos, quat = state.position[0], state.quaternion[0]
    box = np.asarray(box, dtype=float)
    shifts = np.array([(i - (kx - 1) / 2, j - (ky - 1) / 2, k - (kz - 1) / 2) for i in range(kx) for j in range(ky) for k in range(kz)]) * box
    P = (pos[None] + shifts[:, None]).reshape(-1, 3)
    Q = np.tile(quat, (len(shifts), 1))
    new_box = box * np.array(factors)
    return State.fresh(P[None], Q[None], new_box[None]), new_box


def _replicate(state, R):
    from fiberpipe.engine.state import State

    return State.fresh(np.repeat(state.position, R, axis=0), np.repeat(state.quaternion, R, axis=0), np.repeat(state.box, R, axis=0))


def _min_image_rel(a, b):
    """max |minimum-image(a - b)| / (L/2) over fibers and replicas (positions)."""
    from fiberpipe import space

    worst = 0.0
    for r in range(a.n_replicas):
        d = space.minimum_image(a.position[r] - b.position[r], b.box[r], b.le_offset[r])
        worst = max(worst, float(np.max(np.abs(d)) / (0.5 * np.min(b.box[r]))))
    return worst


def _rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _record_diffs(ra, rb):
    if len(ra) != len(rb) or any((x.step, x.replica) != (y.step, y.replica) for x, y in zip(ra, rb)):
        return {"records_match": False}
    s_ref = np.array([x.stress for x in ra])
    s_gpu = np.array([y.stress for y in rb])
    return {
        "records_match": True,
        "stress_rel": float(np.max(np.abs(s_gpu - s_ref)) / max(np.max(np.abs(s_ref)), 1e-300)),
        "S_abs": float(np.max(np.abs(np.array([x.order_S for x in ra]) - np.array([y.order_S for y in rb])))),
        "contacts_equal": bool(all(x.contacts == y.contacts for x, y in zip(ra, rb))),
        "max_overlap_abs": float(max(abs(x.max_overlap - y.max_overlap) for x, y in zip(ra, rb))),
    }


def _state_diffs(a, b):
    return {
        "position_rel": _min_image_rel(a, b),
        "unwrapped_rel": float(np.max(np.abs(a.unwrapped_position - b.unwrapped_position)) / (0.5 * float(np.min(b.box)))),
        "quaternion_abs": float(np.max(np.abs(a.quaternion - b.quaternion))),
        "le_offset_abs": float(np.max(np.abs(a.le_offset - b.le_offset))),
    }


# ---- parts ----------------------------------------------------------------------------------------------------------------
def part_env(res, args):
    import cupy as cp

    from fiberpipe.backends import cupy_backend as cb

    rt = cp.cuda.runtime
    props = rt.getDeviceProperties(0)
    name = props["name"].decode() if isinstance(props["name"], bytes) else str(props["name"])
    info = {
        "card": name, "sm_count": int(props["multiProcessorCount"]), "cc": f"{props['major']}.{props['minor']}",
        "memory_GiB": round(props["totalGlobalMem"] / 2**30, 1), "l2_MB": round(props.get("l2CacheSize", 0) / 1e6, 1),
        "cuda_driver_api": rt.driverGetVersion(), "cuda_runtime": rt.runtimeGetVersion(), "cupy": cp.__version__,
        "numpy": np.__version__, "python": platform.python_version(), "cpu": _cpu_name(),
    }
    try:
        q = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version,clocks.max.sm,clocks.sm,power.limit", "--format=csv,noheader"],
                           capture_output=True, text=True, timeout=20)
        info["nvidia_smi"] = q.stdout.strip()
        info["driver"] = q.stdout.split(",")[1].strip() if q.stdout.count(",") >= 1 else "?"
    except Exception as exc:  # pragma: no cover
        info["nvidia_smi"] = f"unavailable ({exc})"
        info["driver"] = "?"
    for mod in ("netCDF4", "xarray", "yaml", "matplotlib"):
        try:
            __import__(mod)
            info[f"has_{mod}"] = True
        except Exception:
            info[f"has_{mod}"] = False
    t0 = time.perf_counter()
    cb.load_module(np.float32)
    t1 = time.perf_counter()
    cb.load_module(np.float64)
    t2 = time.perf_counter()
    info["nvrtc_s"] = {"float32": round(t1 - t0, 2), "float64": round(t2 - t1, 2)}
    # ceilings: a large device-to-device copy (bytes read + written) and an FMA chain kernel
    n = 1 << 28  # 1 GiB of float32
    a = cp.random.random(n, dtype=cp.float32)
    b = cp.empty_like(a)
    times = []
    for _ in range(6):
        e0, e1 = cp.cuda.Event(), cp.cuda.Event()
        e0.record()
        cp.copyto(b, a)
        e1.record()
        e1.synchronize()
        times.append(cp.cuda.get_elapsed_time(e0, e1) * 1e-3)
    info["copy_TBps"] = round(2 * a.nbytes / float(np.median(times[1:])) / 1e12, 3)
    del a, b
    for dt_name, dt in (("fp32", np.float32), ("fp64", np.float64)):
        fn = load_probes(dt)["k_flops"]
        blocks, threads, iters = props["multiProcessorCount"] * 16, 256, 4096
        out = cp.zeros(blocks * threads, dtype=dt)
        fn((blocks,), (threads,), (out, np.int32(iters), dt(1.0)))
        e0, e1 = cp.cuda.Event(), cp.cuda.Event()
        e0.record()
        fn((blocks,), (threads,), (out, np.int32(iters), dt(1.0)))
        e1.record()
        e1.synchronize()
        sec = cp.cuda.get_elapsed_time(e0, e1) * 1e-3
        info[f"{dt_name}_TFLOPs"] = round(blocks * threads * iters * 8 * 2 / sec / 1e12, 1)
    res["env"] = info
    log(f"[env] {name} ({info['driver']}), CUDA driver API {info['cuda_driver_api']}, runtime {info['cuda_runtime']}, cupy {cp.__version__};"
        f" copy {info['copy_TBps']} TB/s, FP32 {info['fp32_TFLOPs']} TFLOP/s, FP64 {info['fp64_TFLOPs']} TFLOP/s; NVRTC {info['nvrtc_s']}")


def _cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except Exception:
        pass
    return platform.processor()


def part_formulas(res, args):
    import cupy as cp

    from fiberpipe import space
    from fiberpipe.physics import forces, noise
    from fiberpipe.physics.geometry import segment_contact
    from fiberpipe.backends import cupy_backend as cb

    rng = np.random.default_rng(1)
    n = 200_000
    pi, pj = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    pi /= np.linalg.norm(pi, axis=1, keepdims=True)
    pj /= np.linalg.norm(pj, axis=1, keepdims=True)
    k = n // 20
    pj[:k] = pi[:k]
    pj[k:2 * k] = -pi[k:2 * k]
    near = pi[2 * k:3 * k] + 1e-6 * rng.normal(size=(k, 3))
    pj[2 * k:3 * k] = near / np.linalg.norm(near, axis=1, keepdims=True)
    s = rng.uniform(-25, 25, size=(n, 3))
    s[3 * k:4 * k] *= 0.05
    ref = segment_contact(s, pi, pj, 10.0)
    out = {}
    grid = ((n + 127) // 128,)
    for label, dt in (("f64", np.float64), ("f32", np.float32)):
        o = cp.zeros((n, 9))
        load_probes(dt)["k_test_contact"](grid, (128,), (cp.asarray(s), cp.asarray(pi), cp.asarray(pj), np.float64(10.0), np.int32(n), o))
        o = cp.asnumpy(o)
        out[f"contact_gap_maxabs_{label}"] = float(np.max(np.abs(o[:, 2] - ref.gap)))
        out[f"contact_ut_maxabs_{label}"] = float(max(np.max(np.abs(o[:, 0] - ref.u)), np.max(np.abs(o[:, 1] - ref.t))))
        out[f"contact_identical_{label}"] = float(np.mean((o[:, 0] == ref.u) & (o[:, 1] == ref.t) & (o[:, 2] == ref.gap)))
    m = load_probes(np.float64)
    sv = rng.uniform(-300, 300, size=(n, 3))
    mi = cp.zeros((n, 3))
    m["k_test_minimum_image"](grid, (128,), (cp.asarray(sv), np.int32(n), np.float64(100.0), np.float64(90.0), np.float64(80.0), np.float64(37.3), mi))
    out["minimum_image_identical"] = bool(np.array_equal(cp.asnumpy(mi), space.minimum_image(sv, np.array([100.0, 90.0, 80.0]), 37.3)))
    h = rng.uniform(-0.6, 0.7, n)
    f = cp.zeros(n)
    law = (150.0, 20.0, 3.0, 35.0)
    m["k_test_force"](grid, (128,), (cp.asarray(h), np.int32(n), *map(np.float64, law), f))
    fr = forces.normal_force_magnitude(h, *law)
    out["force_rel"] = float(np.max(np.abs(cp.asnumpy(f) - fr)) / np.max(np.abs(fr)))
    c = rng.integers(0, 2**32, size=(n, 4), dtype=np.uint64).astype(np.uint32)
    w = cp.zeros((n, 4), dtype=np.uint32)
    m["k_test_philox"](grid, (128,), (cp.asarray(c), np.uint32(123456789), np.uint32(77), np.int32(n), w))
    out["philox_bit_identical"] = bool(np.array_equal(cp.asnumpy(w), noise.philox4x32(c, (123456789, 77))))
    z = cp.zeros((n, 6))
    m["k_test_normals"](grid, (128,), (np.uint32(9), np.uint32(4), np.int64(2**33 + 5), np.int32(n), z))
    zr = noise.brownian_normals(9, 4, 2**33 + 5, n)[:, :6]
    z = cp.asnumpy(z)
    out["normals_maxabs"] = float(np.max(np.abs(z - zr)))
    out["normals_identical_fraction"] = float(np.mean(z == zr))
    res["formulas"] = out
    log("[f] " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in out.items()))


def part_a(res, args):
    from fiberpipe.backends.numpy_backend import NumpyBackend
    from fiberpipe.engine.initial import initial_state
    from fiberpipe.backends import cupy_backend as cb

    steps = 300 if args.quick else 1000
    out = {}
    sc = _scene(n_fibers=1000, volume_fraction=0.3, init="lattice", dt=1e-6, peclet=[1.0, 4.0], replicas=2,
                output=dict(every=1e-4, series_every=50), seed=7)
    state = initial_state(sc)
    t0 = time.perf_counter()
    ref = NumpyBackend(sc, state)
    rec_ref = ref.advance(steps)
    out["numpy_s"] = round(time.perf_counter() - t0, 2)
    out["numpy_pair_builds"] = ref.pair_builds
    for prec in ("float64", "float32"):
        dev = cb.CupyBackend(sc, state, precision=prec)
        rec = dev.advance(steps)
        d = {**_state_diffs(dev.state, ref.state), **_record_diffs(rec_ref, rec), "pair_builds": dev.pair_builds}
        out[prec] = d
        log(f"[a] phi 0.3 lattice N=1000 R=2, {steps} steps, {prec}: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in d.items()))
    out["numpy_S_final"] = [r.order_S for r in rec_ref[-2:]]
    # a second case through the cell list (box wide enough for >= 3 cells a side), with a random start
    sc2, st2 = args.base3200
    sc2 = _scene(n_fibers=3200, volume_fraction=0.05, dt=2e-6, peclet=[1.0, 2.0], replicas=2, output=dict(every=1e-4, series_every=25), seed=3)
    state2 = _replicate(st2, 2)
    steps2 = 150 if args.quick else 400
    ref2 = NumpyBackend(sc2, state2)
    rec2 = ref2.advance(steps2)
    for prec in ("float64", "float32"):
        dev = cb.CupyBackend(sc2, state2, precision=prec)
        rec = dev.advance(steps2)
        d = {**_state_diffs(dev.state, ref2.state), **_record_diffs(rec2, rec), "pair_builds": dev.pair_builds, "numpy_pair_builds": ref2.pair_builds}
        out[f"cells_{prec}"] = d
        log(f"[a] phi 0.05 random N=3200 R=2 (cells), {steps2} steps, {prec}: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in d.items()))
    dev = cb.CupyBackend(sc2, state2, precision="float64", merged=False)
    rec = dev.advance(steps2)
    d = {**_state_diffs(dev.state, ref2.state), **_record_diffs(rec2, rec), "pair_builds": dev.pair_builds}
    out["cells_float64_split"] = d
    log("[a] same, float64, three-launch path: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in d.items()))
    out["pass_float64"] = bool(all(out[k]["position_rel"] <= 1e-10 and out[k]["quaternion_abs"] <= 1e-10 and out[k].get("stress_rel", 1) <= 1e-10
                                   for k in ("float64", "cells_float64", "cells_float64_split")))
    res["a"] = out


def part_b(res, args):
    from fiberpipe.engine.state import State
    from fiberpipe.physics import quaternion
    from fiberpipe.backends import cupy_backend as cb

    out = {}
    R = 4000 if args.quick else 20000
    steps, sample = (2000, 5) if args.quick else (5000, 5)
    dt = 1e-4
    sc = _scene(n_fibers=1, replicas=R, peclet=0.0, brownian=True, dt=dt, box=[100.0, 100.0, 100.0], output=dict(every=1.0, series_every=100000), seed=5)
    rng = np.random.default_rng(11)
    p0 = rng.normal(size=(R, 3))
    p0 /= np.linalg.norm(p0, axis=1, keepdims=True)
    state = State.fresh(np.zeros((R, 1, 3)), quaternion.from_axis(p0)[:, None, :], np.tile(sc.box, (R, 1)))
    res_f = sc.resistance
    rp = sc.aspect_ratio
    expect = {"D_R": 1.0, "D_par": 4.0 / 3.0 * rp**2 * res_f.Y_C / res_f.X_A, "D_perp": 4.0 / 3.0 * rp**2 * res_f.Y_C / res_f.Y_A}
    out["analytic"] = expect
    for prec in ("float64", "float32"):
        dev = cb.CupyBackend(sc, state, precision=prec, graph_steps=sample, check_every=sample)
        import cupy as cp

        def grab():
            x = cp.asnumpy(dev.pos[:, :3]).astype(np.float64) - cp.asnumpy(dev.shift[:, :3])
            q = cp.asnumpy(dev.quat).astype(np.float64)
            return x, q

        x_prev, q_prev = grab()
        pz0 = quaternion.axis(q_prev)
        X = np.zeros((R, 3))
        corr_t, corr = [], []
        t0 = time.perf_counter()
        for k in range(sample, steps + 1, sample):
            dev.advance(k)
            x, q = grab()
            Ra, Rb = quaternion.rotation_matrix(q_prev), quaternion.rotation_matrix(q)
            frame = Ra + Rb
            frame /= np.linalg.norm(frame, axis=2, keepdims=True)
            X += np.einsum("rak,rk->ra", frame, x - x_prev)
            x_prev, q_prev = x, q
            corr_t.append(k * dt)
            corr.append(np.sum(quaternion.axis(q) * pz0, axis=1))
        wall = time.perf_counter() - t0
        T = steps * dt
        d_perp = float(np.mean(X[:, 0] ** 2 + X[:, 1] ** 2) / (4 * T))
        d_par = float(np.mean(X[:, 2] ** 2) / (2 * T))
        corr = np.array(corr)
        t_arr = np.array(corr_t)
        c_mean = corr.mean(axis=1)
        sel = c_mean > 0.2
        d_r = float(-np.polyfit(t_arr[sel], np.log(c_mean[sel]), 1)[0] / 2) if np.any(sel) else float("nan")
        d_r_end = float(-np.log(c_mean[-1]) / (2 * t_arr[-1]))
        d_r_err = float(np.std(corr[-1]) / math.sqrt(R) / c_mean[-1] / (2 * t_arr[-1]))
        rel_err = math.sqrt(2.0 / R)
        d = {
            "R": R, "steps": steps, "dt": dt, "wall_s": round(wall, 2),
            "D_par": d_par, "D_par_ratio": d_par / expect["D_par"], "D_par_stat_err": rel_err,
            "D_perp": d_perp, "D_perp_ratio": d_perp / expect["D_perp"], "D_perp_stat_err": rel_err / math.sqrt(2),
            "D_R_fit": d_r, "D_R_end": d_r_end, "D_R_ratio": d_r_end / expect["D_R"], "D_R_stat_err": d_r_err,
        }
        out[prec] = d
        log(f"[b] isolated fibers R={R}, {prec}: D_par/analytic={d['D_par_ratio']:.4f}, D_perp/analytic={d['D_perp_ratio']:.4f} (+-{rel_err:.3f}),"
            f" D_R/analytic={d['D_R_ratio']:.4f} (+-{d_r_err:.3f}, fit {d_r:.4f}), {wall:.1f} s")
    # Jeffery orbits (no Brownian motion, shear rate 1): period 2 pi (r_e + 1/r_e)
    dtj = 2e-3
    period = res_f.jeffery_period
    n_steps = int(2.2 * period / dtj)
    tilts = np.radians([90.0, 70.0, 50.0, 30.0])
    Rj = len(tilts)
    p0 = np.stack([np.sin(tilts), np.cos(tilts), np.zeros(Rj)], axis=1)  # from the vorticity axis y towards x
    scj = _scene(n_fibers=1, replicas=Rj, peclet=1.0, brownian=False, dt=dtj, box=[100.0, 100.0, 100.0],
                 output=dict(every=dtj * 10, series_every=100000), seed=1)
    statej = State.fresh(np.zeros((Rj, 1, 3)), quaternion.from_axis(p0)[:, None, :], np.tile(scj.box, (Rj, 1)))

    for prec in ("float64", "float32"):
        every = 10
        dev = cb.CupyBackend(scj, statej, precision=prec, graph_steps=every, check_every=every)
        ts, px = [0.0], [p0[:, 0].copy()]
        for k in range(every, n_steps + 1, every):
            dev.advance(k)
            px.append(cp.asnumpy(dev.pax[:, 0]).astype(np.float64))
            ts.append(k * dtj)
        ts, px = np.array(ts), np.array(px)
        periods = []
        for r in range(Rj):
            s = px[:, r]
            idx = np.nonzero(np.sign(s[1:]) != np.sign(s[:-1]))[0]
            cross = ts[idx] - s[idx] * (ts[idx + 1] - ts[idx]) / (s[idx + 1] - s[idx])
            if len(cross) >= 3:
                periods.append(2.0 * float(np.mean(np.diff(cross))))
        measured = float(np.mean(periods)) if periods else float("nan")
        out[f"jeffery_{prec}"] = {"analytic": period, "measured": measured, "rel": (measured - period) / period, "per_orbit": periods}
        log(f"[b] Jeffery period {prec}: measured {measured:.4f} vs 2 pi (r_e + 1/r_e) = {period:.4f} ({100 * (measured - period) / period:+.3f} %)")
    res["b"] = out


def part_c(res, args):
    from fiberpipe.backends.numpy_backend import NumpyBackend
    from fiberpipe.backends import cupy_backend as cb

    _, base = args.base3200
    steps = 1000 if args.quick else 3000
    every = 20
    R = 16
    out = {"steps": steps, "dt": 2e-6, "R_gpu": R}
    sc1 = _scene(n_fibers=3200, volume_fraction=0.05, dt=2e-6, peclet=1.0, replicas=1, output=dict(every=1e-4, series_every=every), seed=17)
    scR = _scene(n_fibers=3200, volume_fraction=0.05, dt=2e-6, peclet=1.0, replicas=R, output=dict(every=1e-4, series_every=every), seed=17)
    t0 = time.perf_counter()
    ref = NumpyBackend(sc1, base)
    rec_np = ref.advance(steps)
    out["numpy_s"] = round(time.perf_counter() - t0, 1)
    out["numpy_fiber_steps_per_s"] = 3200 * steps / out["numpy_s"]

    def stats(records, replicas):
        half = [r for r in records if r.step >= steps // 2]
        S = np.array([[r.order_S for r in half if r.replica == k] for k in replicas])
        eta = np.array([[1.0 + r.stress[2] / sc1.shear_rates[0] for r in half if r.replica == k] for k in replicas])
        return S.mean(axis=1), eta.mean(axis=1), S, eta

    S_np, eta_np, S_np_t, eta_np_t = stats(rec_np, [0])
    out["numpy"] = {"S": float(S_np[0]), "eta_r": float(eta_np[0])}
    for prec in ("float32", "float64"):
        dev = cb.CupyBackend(scR, _replicate(base, R), precision=prec)
        t0 = time.perf_counter()
        rec = dev.advance(steps)
        wall = time.perf_counter() - t0
        S_g, eta_g, S_t, eta_t = stats(rec, list(range(R)))
        others_S, others_eta = S_g[1:], eta_g[1:]
        se_S = float(np.std(others_S, ddof=1))
        se_eta = float(np.std(others_eta, ddof=1))
        z_S = float((S_np[0] - others_S.mean()) / (se_S * math.sqrt(1 + 1 / len(others_S))))
        z_eta = float((eta_np[0] - others_eta.mean()) / (se_eta * math.sqrt(1 + 1 / len(others_eta))))
        twin = {"S_abs": float(np.max(np.abs(S_t[0] - S_np_t[0]))), "eta_abs": float(np.max(np.abs(eta_t[0] - eta_np_t[0])))}
        out[prec] = {"S_mean": float(others_S.mean()), "S_replica_std": se_S, "eta_mean": float(others_eta.mean()), "eta_replica_std": se_eta,
                     "z_S": z_S, "z_eta": z_eta, "twin_replica0_vs_numpy": twin, "wall_s": round(wall, 2), "pair_builds": dev.pair_builds}
        log(f"[c] 3200 fibers, phi 0.05, {steps} steps, {prec}: S numpy {S_np[0]:.4f} vs GPU {others_S.mean():.4f} +- {se_S:.4f} (z {z_S:+.2f});"
            f" eta_r numpy {eta_np[0]:.4f} vs GPU {others_eta.mean():.4f} +- {se_eta:.4f} (z {z_eta:+.2f}); twin |dS| {twin['S_abs']:.2e} |d eta| {twin['eta_abs']:.2e}")
    res["c"] = out


def _bench_gpu(scene, state, precision, seconds, **kw):
    from fiberpipe.backends import cupy_backend as cb

    dev = cb.CupyBackend(scene, state, precision=precision, **kw)
    warm = dev.check_every
    t0 = time.perf_counter()
    dev.advance(dev.step + warm)
    t_warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    dev.advance(dev.step + warm)
    est = (time.perf_counter() - t0) / warm
    n = max(warm, int(seconds / max(est, 1e-9)) // warm * warm)
    b0 = dev.pair_builds
    t0 = time.perf_counter()
    dev.advance(dev.step + n)
    wall = time.perf_counter() - t0
    fibers = state.n_fibers * state.n_replicas
    return {"us_per_step": wall / n * 1e6, "fiber_steps_per_s": fibers * n / wall, "s_per_1e5_steps": wall / n * 1e5, "steps": n,
            "builds_per_1000_steps": 1000.0 * (dev.pair_builds - b0) / n, "K": dev.K, "graph_steps": dev.graph_steps,
            "first_chunk_s": round(t_warm, 3)}


def _kernel_breakdown(scene_small, st_small, scene_large, st_large):
    """Device time of one steady step (graph replay, CUDA events) and of one empty graph node (float32).

    Only whole steps are timed: repeating one kernel alone is not a valid measurement here (k_integrate bins
    into the same cells again and again, and the rebuild criterion then fires on every k_forces).
    """
    import cupy as cp

    from fiberpipe.backends import cupy_backend as cb

    out = {}
    for label, scene, st in (("N3200", scene_small, st_small), ("N204800", scene_large, st_large)):
        dev = cb.CupyBackend(scene, st, precision="float32")
        dev.advance(dev.check_every)
        row = {}
        with dev.stream:
            if dev._graph is None:
                dev._capture()
            dev._graph.launch(dev.stream)
            e0, e1 = cp.cuda.Event(), cp.cuda.Event()
            e0.record(dev.stream)
            for _ in range(8):
                dev._graph.launch(dev.stream)
            e1.record(dev.stream)
            e1.synchronize()
            row["step_device_us"] = round(cp.cuda.get_elapsed_time(e0, e1) * 1e3 / (8 * dev.graph_steps), 2)
            empty = load_probes(np.float32)["k_test_force"]
            nothing = cp.zeros(1)
            dev.stream.begin_capture()
            for _ in range(200):
                empty((1,), (32,), (nothing, np.int32(0), np.float64(0), np.float64(0), np.float64(0), np.float64(0), nothing))
            graph = dev.stream.end_capture()
            graph.launch(dev.stream)
            e0.record(dev.stream)
            graph.launch(dev.stream)
            e1.record(dev.stream)
            e1.synchronize()
            row["empty_node_us"] = round(cp.cuda.get_elapsed_time(e0, e1) * 1e3 / 200, 2)
        out[label] = row
        log(f"[d] device time {label} (float32): {row}")
    return out


def part_d(res, args):
    from fiberpipe.backends.numpy_backend import NumpyBackend
    from fiberpipe.engine.initial import initial_state

    out = {"runs": []}
    res["d"] = out
    sc1600, st1600 = args.base1600
    sc3200, st3200 = args.base3200
    sec = 0.25 if args.quick else 0.5

    def run(label, N, phi, R, precision, scene, state, **kw):
        row = {"label": label, "N": N, "R": R, "phi": phi, "precision": precision, **{k: v for k, v in kw.items()}}
        try:
            row.update(_bench_gpu(scene, state, precision, sec, **kw))
            log(f"[d] {label:<22} N={N:>9} R={R:>3} phi={phi:<4} {precision}: {row['us_per_step']:9.2f} us/step "
                f"{row['fiber_steps_per_s']:.3e} fiber-steps/s, {row['builds_per_1000_steps']:.1f} rebuilds/1000 steps, K={row['K']}")
        except Exception as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
            log(f"[d] {label} N={N} {precision}: FAILED {row['error']}")
        out["runs"].append(row)

    # phi = 0.05, random start: RSA of 1600 / 3200 fibers, larger systems as periodic tilings of the 3200 one
    factors = [(1, 1, 1), (2, 1, 1), (2, 2, 2), (4, 2, 2), (4, 4, 4), (8, 4, 4), (8, 8, 4), (8, 8, 8)]
    if args.quick:
        factors = [(1, 1, 1), (2, 2, 2), (4, 4, 4)]
    sizes = [(1600, sc1600.box, st1600)]
    for f in factors:
        st, box = _tile(st3200, sc3200.box, f)
        sizes.append((st.n_fibers, box, st))
    for precision in ("float32", "float64"):
        for N, box, st in sizes:
            if precision == "float64" and N > 500_000:
                continue
            scene = _scene(n_fibers=N, box=[float(v) for v in box], output=dict(every=1e-3, series_every=100))
            run("phi0.05-random", N, 0.05, 1, precision, scene, st)
    # phi = 0.5 aligned lattice
    lattice_N = [3200, 6400, 25600, 102400, 409600, 1_000_000] if not args.quick else [3200, 102400]
    for precision in ("float32", "float64"):
        for N in lattice_N:
            if precision == "float64" and N > 500_000:
                continue
            try:
                scene = _scene(n_fibers=N, volume_fraction=0.5, init="lattice", allow_small_box=N < 2000, dt=5e-7,
                               output=dict(every=1e-3, series_every=100))
                st = initial_state(scene)
            except Exception as exc:
                log(f"[d] lattice N={N}: cannot build ({exc})")
                continue
            run("phi0.5-lattice", N, 0.5, 1, precision, scene, st)
    # 64 replicas of 3200 fibers
    for precision in ("float32", "float64"):
        scene = _scene(n_fibers=3200, volume_fraction=0.05, replicas=64, output=dict(every=1e-3, series_every=100))
        run("phi0.05-64x3200", 3200, 0.05, 64, precision, scene, _replicate(st3200, 64))
    # launch overhead: one 3200-fiber system, graph replay vs direct launches, graph length, 2 vs 3 launches a step
    scene = _scene(n_fibers=3200, volume_fraction=0.05, output=dict(every=1e-3, series_every=100))
    run("3200-direct", 3200, 0.05, 1, "float32", scene, st3200, use_graph=False)
    run("3200-graph8", 3200, 0.05, 1, "float32", scene, st3200, graph_steps=8)
    run("3200-graph128", 3200, 0.05, 1, "float32", scene, st3200, graph_steps=128)
    run("3200-block64", 3200, 0.05, 1, "float32", scene, st3200, block=64)
    run("3200-block32", 3200, 0.05, 1, "float32", scene, st3200, block=32)
    run("3200-split", 3200, 0.05, 1, "float32", scene, st3200, merged=False)
    run("3200-split-direct", 3200, 0.05, 1, "float32", scene, st3200, merged=False, use_graph=False)
    st, box = _tile(st3200, sc3200.box, (4, 4, 4))
    sceneL = _scene(n_fibers=st.n_fibers, box=[float(v) for v in box], output=dict(every=1e-3, series_every=100))
    run("204800-split", st.n_fibers, 0.05, 1, "float32", sceneL, st, merged=False)
    scene64 = _scene(n_fibers=3200, volume_fraction=0.05, replicas=64, output=dict(every=1e-3, series_every=100))
    run("64x3200-split", 3200, 0.05, 64, "float32", scene64, _replicate(st3200, 64), merged=False)
    try:
        out["kernels"] = _kernel_breakdown(scene, st3200, sceneL, st)
    except Exception:
        out["kernels_error"] = traceback.format_exc()
        log(out["kernels_error"])
    # NumPy on the same host (small N)
    out["numpy"] = []
    for label, N, scene, st in (("phi0.05-random", 1600, _scene(n_fibers=1600, volume_fraction=0.05), st1600),
                                ("phi0.05-random", 3200, _scene(n_fibers=3200, volume_fraction=0.05), st3200)):
        b = NumpyBackend(scene, st)
        steps = 60 if args.quick else 150
        t0 = time.perf_counter()
        b.advance(steps)
        wall = time.perf_counter() - t0
        row = {"label": label, "N": N, "us_per_step": wall / steps * 1e6, "fiber_steps_per_s": N * steps / wall, "s_per_1e5_steps": wall / steps * 1e5}
        out["numpy"].append(row)
        log(f"[d] numpy {label} N={N}: {row['us_per_step']:.0f} us/step, {row['fiber_steps_per_s']:.3e} fiber-steps/s")
    try:
        scene = _scene(n_fibers=3200, volume_fraction=0.5, init="lattice")
        b = NumpyBackend(scene, initial_state(scene))
        t0 = time.perf_counter()
        b.advance(40)
        wall = time.perf_counter() - t0
        out["numpy"].append({"label": "phi0.5-lattice", "N": 3200, "us_per_step": wall / 40 * 1e6, "fiber_steps_per_s": 3200 * 40 / wall,
                             "s_per_1e5_steps": wall / 40 * 1e5})
    except Exception as exc:
        log(f"[d] numpy lattice: {exc}")


# ---- output ---------------------------------------------------------------------------------------------------------------
def _chart(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in res.get("d", {}).get("runs", []) if "error" not in r and r["R"] == 1 and "-" in r["label"] and r["label"].startswith("phi")]
    fig, ax = plt.subplots(figsize=(7, 5))
    for (label, prec), style in {("phi0.05-random", "float32"): "o-", ("phi0.05-random", "float64"): "o--",
                                 ("phi0.5-lattice", "float32"): "s-", ("phi0.5-lattice", "float64"): "s--"}.items():
        pts = sorted((r["N"], r["s_per_1e5_steps"]) for r in runs if r["label"] == label and r["precision"] == prec)
        if pts:
            ax.loglog(*zip(*pts), style, label=f"GPU {prec}, {label.replace('phi', 'phi=').replace('-', ', ')}")
    np_pts = sorted((r["N"], r["s_per_1e5_steps"]) for r in res.get("d", {}).get("numpy", []) if r["label"] == "phi0.05-random")
    if np_pts:
        ax.loglog(*zip(*np_pts), "k^:", label="NumPy backend (CPU), phi=0.05")
    th = sorted(THESIS_H100_US_PER_STEP.items())
    ax.loglog([n for n, _ in th], [u * 1e-6 * 1e5 for _, u in th], "rx-", label="thesis CUDA program, H100 (phi=0.05)")
    ax.set_xlabel("number of fibers N")
    ax.set_ylabel("wall time per 10^5 steps (s)")
    card = res.get("env", {}).get("card", "GPU")
    ax.set_title(f"cupy backend, {card}\nr_p = 10, Pe = 1, dt = 1e-6 (phi 0.5: 5e-7)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _summary(res):
    rows = []
    env = res.get("env", {})
    rows.append(("card", f"{env.get('card', '?')}, driver {env.get('driver', '?')}, CUDA {env.get('cuda_driver_api', '?')}/{env.get('cuda_runtime', '?')}"))
    if env:
        rows.append(("ceilings", f"copy {env.get('copy_TBps')} TB/s, FP32 {env.get('fp32_TFLOPs')} TFLOP/s, FP64 {env.get('fp64_TFLOPs')} TFLOP/s"))
    f = res.get("formulas")
    if f:
        rows.append(("formulas f64", f"contact |dg| {f['contact_gap_maxabs_f64']:.1e} ({100 * f['contact_identical_f64']:.1f}% bitwise), min-image identical {f['minimum_image_identical']},"
                                     f" force rel {f['force_rel']:.1e}, philox bit-identical {f['philox_bit_identical']}, normals |dz| {f['normals_maxabs']:.1e} ({100 * f['normals_identical_fraction']:.2f}% bitwise)"))
    a = res.get("a")
    if a:
        for key in ("float64", "float32", "cells_float64", "cells_float32", "cells_float64_split"):
            if key in a:
                d = a[key]
                rows.append((f"(a) {key}", f"pos {d['position_rel']:.1e}, quat {d['quaternion_abs']:.1e}, stress {d.get('stress_rel', float('nan')):.1e}, S {d.get('S_abs', float('nan')):.1e}, contacts equal {d.get('contacts_equal')}"))
        rows.append(("(a) float64 <= 1e-10", "PASS" if a.get("pass_float64") else "FAIL"))
    b = res.get("b")
    if b:
        for prec in ("float64", "float32"):
            if prec in b:
                d = b[prec]
                rows.append((f"(b) diffusion {prec}", f"D_par {d['D_par_ratio']:.4f}, D_perp {d['D_perp_ratio']:.4f} (+-{d['D_par_stat_err']:.3f}), D_R {d['D_R_ratio']:.4f} (+-{d['D_R_stat_err']:.3f}) x analytic"))
            j = b.get(f"jeffery_{prec}")
            if j:
                rows.append((f"(b) Jeffery {prec}", f"T = {j['measured']:.4f} vs {j['analytic']:.4f} ({100 * j['rel']:+.3f} %)"))
    c = res.get("c")
    if c:
        for prec in ("float32", "float64"):
            if prec in c:
                d = c[prec]
                rows.append((f"(c) 3200 {prec}", f"S {c['numpy']['S']:.4f} vs {d['S_mean']:.4f}+-{d['S_replica_std']:.4f} (z {d['z_S']:+.2f}); eta_r {c['numpy']['eta_r']:.4f} vs {d['eta_mean']:.4f}+-{d['eta_replica_std']:.4f} (z {d['z_eta']:+.2f})"))
    d = res.get("d")
    if d:
        for r in d.get("runs", []):
            if "error" in r:
                rows.append((f"(d) {r['label']} N={r['N']} {r['precision']}", "FAILED " + r["error"][:60]))
                continue
            rows.append((f"(d) {r['label']} N={r['N']} R={r['R']} {r['precision'][-2:]}", f"{r['us_per_step']:9.2f} us/step  {r['fiber_steps_per_s']:.3e} fs/s  {r['s_per_1e5_steps']:8.2f} s/1e5"))
        for r in d.get("numpy", []):
            rows.append((f"(d) numpy {r['label']} N={r['N']}", f"{r['us_per_step']:9.0f} us/step  {r['fiber_steps_per_s']:.3e} fs/s"))
        for label, row in d.get("kernels", {}).items():
            rows.append((f"(d) kernels {label} us", ", ".join(f"{k} {v}" for k, v in row.items())))
    for k, v in res.get("errors", {}).items():
        rows.append((f"ERROR {k}", v.strip().splitlines()[-1][:100]))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes and shorter runs")
    ap.add_argument("--parts", default="env,f,a,b,c,d", help="comma-separated subset of env,f,a,b,c,d")
    args = ap.parse_args(argv)
    out_dir = os.environ.get("OUT")
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    res: dict = {"started": time.strftime("%Y-%m-%d %H:%M:%S"), "argv": sys.argv, "errors": {}}
    try:
        res["git"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10).stdout.strip() or "?"
    except Exception:
        res["git"] = "?"
    t_start = time.perf_counter()
    try:
        from fiberpipe.backends import cupy_backend  # noqa: F401
    except ImportError as exc:
        log(f"cupy backend unavailable: {exc}")
        return 2
    if any(p in parts for p in ("a", "c", "d")):
        t0 = time.perf_counter()
        args.base3200 = _rsa_state(3200, 0.05, seed=1)
        args.base1600 = _rsa_state(1600, 0.05, seed=1) if "d" in parts else None
        log(f"[init] random starts built in {time.perf_counter() - t0:.1f} s")
    table = {"env": part_env, "f": part_formulas, "a": part_a, "b": part_b, "c": part_c, "d": part_d}
    for p in parts:
        t0 = time.perf_counter()
        try:
            table[p](res, args)
        except Exception:
            res["errors"][p] = traceback.format_exc()
            log(f"[{p}] FAILED:\n{res['errors'][p]}")
        res.setdefault("part_seconds", {})[p] = round(time.perf_counter() - t0, 1)
        log(f"[{p}] done in {time.perf_counter() - t0:.1f} s (total {time.perf_counter() - t_start:.1f} s)")
        if out_dir:
            _write(res, out_dir, chart=False)
    summary = _summary(res)
    res["summary"] = summary
    if out_dir:
        _write(res, out_dir, chart=True)
    log("")
    log("=" * 100)
    log(summary)
    return 0 if not res["errors"] else 1


def _write(res, out_dir, chart):
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "results.json"), "w") as fh:
        json.dump(res, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    with open(os.path.join(out_dir, "log.txt"), "w") as fh:
        fh.write("\n".join(_LOG) + "\n")
    if chart and "d" in res:
        try:
            _chart(res, os.path.join(out_dir, "benchmarks.png"))
        except Exception:
            res["errors"]["chart"] = traceback.format_exc()


if __name__ == "__main__":
    sys.exit(main())
