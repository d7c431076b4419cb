"""Validate and time the flexible model's CuPy backend on one GPU: ``python3 validation/gpu_flexible_validation.py``.

1. parity: the sheared, attracting, frictional scene PARITY_SCENE (also tests/test_gpu_flexible.py's) (60 fibers x 5 segments, 2
   replicas, 200 steps) on both backends; largest relative differences of positions, quaternions, joint forces,
   AB2 history and stress;
2. speed: the Ch. 4 parameter set (config/scenes/flexible_chapter4_nd.yaml: r_p 75, 5 segments, mu 15, A_N 50,
   dt 1e-4) at 1280 fibers and Phi = 0.003 and 0.012 from a random start: fiber-steps/s of NumPy and CuPy on this
   machine, and where a CuPy step's time goes (device parts synchronised one by one; the rest of the step is the
   host loop of numpy_flexible: AB2, regrowth, Verlet bookkeeping, records);
3. the joint solve: the kernel (block elimination per fiber) against cupy's batched dense solve of the same systems;
4. the static-friction solve: on the host (as the backend does) against moving it to the device, per solve.

A short table is printed last.
"""
from __future__ import annotations

import functools
import time
import warnings
from pathlib import Path

import numpy as np

CH4 = Path(__file__).resolve().parents[1] / "config" / "scenes" / "flexible_chapter4_nd.yaml"
# sheared, attracting and frictional: ~35 normal contacts and ~10 frictional ones (some broken) per replica; in 200
# steps fibers cross the sheared z face and the small skin makes the Verlet lists be rebuilt (7 times)
PARITY_SCENE = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "n_fibers": 60, "box": [60.0] * 3, "allow_small_box": True,
                "friction": 15.0, "attraction": 50.0, "dt": 2e-4, "t_end": 1.0, "seed": 3, "replicas": 2, "neighbour": {"skin": 0.4}}  # fmt: skip


def relative(a, b) -> float:
    """max |a - b| / max |b|."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def parity() -> dict:
    from fiberpipe.engine.flexible import initial_flexible_state
    from fiberpipe.scene import load_scene
    from fiberpipe.backends.cupy_flexible import CupyFlexibleBackend
    from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend

    sc = load_scene(PARITY_SCENE)
    st = initial_flexible_state(sc)
    ref, dev = NumpyFlexibleBackend(sc, st), CupyFlexibleBackend(sc, st)
    ref.advance(200)
    dev.advance(200)
    a, b = dev.state, ref.state
    out = {"position": relative(a.position, b.position), "quaternion": relative(a.quaternion, b.quaternion),
           "joint_force": relative(a.joint_force, b.joint_force), "velocity_prev": relative(a.velocity_prev, b.velocity_prev),
           "stress": max(relative(x.stress, y.stress) for x, y in zip(dev.observe(), ref.observe())),
           "contacts": [(e.contacts, e.friction_candidates, e.friction_contacts) for e in ref._eval]}  # fmt: skip
    print(f"parity after 200 steps (max relative difference): {out}", flush=True)
    return out


@functools.lru_cache(maxsize=None)
def _ch4(n_fibers: int, phi: float, backend: str):
    """The Ch. 4 scene at n_fibers and phi with its random start (cached: random addition of 1280 fibers takes
    a while, and backends do not modify the state they start from)."""
    from fiberpipe.engine.flexible import initial_flexible_state
    from fiberpipe.scene import load_scene

    sc = load_scene(str(CH4), overrides={"n_fibers": n_fibers, "volume_fraction": phi, "t_end": 1.0, "backend": backend, "allow_small_box": True,
                                         "output": {"every": 0.1, "series_every": 100}})  # fmt: skip
    return sc, initial_flexible_state(sc)


def speed(n_fibers: int, phi: float, numpy_steps: int = 100, cupy_steps: int = 300, warm: int = 20) -> dict:
    from fiberpipe.models import FLEXIBLE

    sc, st = _ch4(n_fibers, phi, "numpy")
    row = {"n_fibers": n_fibers, "phi": phi}
    for name, steps in (("numpy", numpy_steps), ("cupy", cupy_steps)):
        b = FLEXIBLE.backend(name)(sc, st)
        b.advance(warm)
        t0 = time.perf_counter()
        b.advance(warm + steps)
        dt = time.perf_counter() - t0
        row[f"{name}_ms"] = 1e3 * dt / steps
        row[f"{name}_fsps"] = n_fibers * steps / dt
        ev = b._eval[0]
        row["contacts"], row["friction"] = ev.contacts, ev.friction_candidates
    # where a step of the host-loop GPU path (CupyFlexibleBackend; ``cupy`` above is the device step) spends its time
    from fiberpipe.backends.cupy_flexible import CupyFlexibleBackend

    b = CupyFlexibleBackend(sc, st)
    b.advance(warm)
    dev = next(iter(b.devices.values()))  # one DeviceEvaluation: every replica shares mu and A_N here
    dev.profile, dev.timings = True, {}
    evaluate = b._evaluate
    spent = {"evaluate": 0.0}

    def timed(r):
        t = time.perf_counter()
        out = evaluate(r)
        spent["evaluate"] += time.perf_counter() - t
        return out

    b._evaluate = timed
    steps = 100
    t0 = time.perf_counter()
    b.advance(warm + steps)
    total = time.perf_counter() - t0
    parts = {k: 1e3 * v / steps for k, v in dev.timings.items()}
    parts["host step loop"] = 1e3 * (total - spent["evaluate"]) / steps
    parts["profiled total"] = 1e3 * total / steps
    row["parts"] = parts
    row["pair_list"] = int(b.lists[0].i.size)
    print(f"speed {row}", flush=True)
    return row


def _time_us(fn, reps: int) -> float:
    """Microseconds per call of ``fn`` after one warm-up call, the device synchronised before and after."""
    import cupy as cp

    fn()
    cp.cuda.Device().synchronize()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    cp.cuda.Device().synchronize()
    return 1e6 * (time.perf_counter() - t0) / reps


def joint_solve_comparison(n_fibers: int = 1280) -> dict:
    import cupy as cp

    from fiberpipe.engine.flexible import FlexibleModel
    from fiberpipe.physics import flexible as fx
    from fiberpipe.backends.cupy_flexible import DeviceEvaluation

    sc, st = _ch4(n_fibers, 0.003, "numpy")
    m = FlexibleModel(sc)
    dev = DeviceEvaluation(m)
    F, N = m.F, m.N
    rng = np.random.default_rng(0)
    p = st.orientation[0].reshape(F, N, 3)
    u0, w0 = rng.normal(size=(F * N, 3)), rng.normal(size=(F * N, 3))
    ref = fx.solve_joint_forces(u0.reshape(F, N, 3), w0.reshape(F, N, 3), p, m.res, m.l)
    d_u, d_w, d_p = cp.asarray(u0), cp.asarray(w0), cp.asarray(np.ascontiguousarray(p.reshape(-1, 3)))
    X = cp.empty((F, N - 1, 3))
    scratch = (cp.empty((F, N - 1, 9)), cp.empty((F, N - 1, 3)))

    def kernel():
        dev._launch("k_joint_solve", F, np.int64(F), np.int32(N), d_u, d_w, d_p, np.float64(m.l), np.float64(1.0 / m.res.Y_A),
                    np.float64(1.0 / m.res.X_A), dev.c2, *scratch, X)  # fmt: skip

    A = cp.asarray(fx.joint_matrix(p, m.res))
    rhs = cp.asarray(-fx.joint_mismatch(u0.reshape(F, N, 3), w0.reshape(F, N, 3), p, m.l).reshape(F, -1, 1))

    def dense():
        return cp.linalg.solve(A, rhs)

    out = {"kernel": _time_us(kernel, 200), "cupy batched dense solve": _time_us(dense, 200)}
    out["kernel vs numpy (max rel)"] = relative(cp.asnumpy(X), ref)
    out["dense vs numpy (max rel)"] = relative(cp.asnumpy(dense()).reshape(ref.shape), ref)
    host = time.perf_counter()
    for _ in range(20):
        fx.solve_joint_forces(u0.reshape(F, N, 3), w0.reshape(F, N, 3), p, m.res, m.l)
    out["numpy host solve"] = 1e6 * (time.perf_counter() - host) / 20
    print(f"joint solve (us per solve of {F} fibers): {out}", flush=True)
    return out


def friction_solve_comparison(n_fibers: int = 1280, phi: float = 0.012, warm: int = 20) -> dict:
    """Where the static-friction solve should run. The backend assembles the no-slip system of the frictional
    contacts (engine/friction.py: dense up to DENSE_LIMIT unknowns, sparse above) and solves it on the host, once
    per Coulomb pass. Capture the systems of a real run (the Ch. 4 scene, as in speed()) and time, per step, the
    host solve as the backend does it (static_friction, all passes) against one device solve of the same first-pass
    system (upload, cupy's dense or cupyx's sparse solve, download): the device side is a lower bound of moving it."""
    import cupy as cp
    import cupyx.scipy.sparse as csp
    import cupyx.scipy.sparse.linalg as csl

    from fiberpipe.backends import cupy_flexible
    from fiberpipe.engine import friction

    sc, st = _ch4(n_fibers, phi, "numpy")
    captured = []
    solve = cupy_flexible.static_friction

    def capture(system, du0, f_n, mu, n_segments, **kw):
        captured.append((system, du0, f_n, mu, n_segments))
        return solve(system, du0, f_n, mu, n_segments, **kw)

    cupy_flexible.static_friction = capture
    try:
        cupy_flexible.CupyFlexibleBackend(sc, st).advance(warm)
    finally:
        cupy_flexible.static_friction = solve
    systems = captured[-10:]
    if not systems:
        return {"contacts": 0}

    def host():
        for args in systems:
            friction.static_friction(*args)

    def device():
        for system, du0, *_ in systems:
            rhs = cp.asarray(system.rhs(du0))
            if isinstance(system.K, np.ndarray):
                y = cp.linalg.solve(cp.asarray(system.K), rhs)
            else:
                y = csl.spsolve(csp.csr_matrix(system.K), rhs)
            cp.asnumpy(y)

    out = {"contacts": float(np.mean([sy.C for sy, *_ in systems])), "dense": isinstance(systems[-1][0].K, np.ndarray)}
    out["host (all passes)"] = _time_us(host, 10) / len(systems)
    out["device (one pass, incl. transfers)"] = _time_us(device, 10) / len(systems)
    print(f"friction solve (us per step, mean of {len(systems)} steps): {out}", flush=True)
    return out


def main() -> None:
    warnings.simplefilter("ignore")
    import cupy as cp

    props = cp.cuda.runtime.getDeviceProperties(0)
    print(f"device: {props['name'].decode()}, cupy {cp.__version__}", flush=True)
    par = parity()
    rows = [speed(1280, 0.003), speed(1280, 0.012)]
    js = joint_solve_comparison()
    fs = friction_solve_comparison()
    print("\n| what | value |\n|---|---|")
    for k in ("position", "quaternion", "joint_force", "velocity_prev", "stress"):
        print(f"| parity {k} (max rel, 200 steps) | {par[k]:.2e} |")
    for r in rows:
        tag = f"Phi {r['phi']}, {r['n_fibers']} fibers ({r['contacts']} contacts, {r['friction']} frictional)"
        print(f"| {tag}: NumPy | {r['numpy_fsps']:,.0f} fiber-steps/s ({r['numpy_ms']:.2f} ms/step) |")
        print(f"| {tag}: CuPy | {r['cupy_fsps']:,.0f} fiber-steps/s ({r['cupy_ms']:.2f} ms/step) |")
        for k, v in r["parts"].items():
            print(f"| {tag}: CuPy {k} | {v:.3f} ms/step |")
    for k, v in js.items():
        print(f"| joint solve {k} | {v:.3g} |")
    for k, v in fs.items():
        print(f"| friction solve (Phi 0.012, 1280 fibers) {k} | {v:.3g} |")


if __name__ == "__main__":
    main()
