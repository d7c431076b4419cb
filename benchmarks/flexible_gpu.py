"""The whole linked-fiber step on one GPU (backend: cupy, backends/cupy_flexible_step.py): time per step and
fiber-steps per second for 1 system and R systems in one launch set, the thesis's Ch. 4 scene.

    python3 benchmarks/flexible_gpu.py [--replicas 1,24,96,192] [--phi 0.003,0.012] [--steps 200] [--warm 20]
                                       [--cpu-steps 20] [--flocculated CHECKPOINT] [--threads 128,256]
                                       [--team-contacts 8,1000000000] [--out rows.json]

Scene: config/scenes/flexible_chapter4_nd.yaml (1280 fibers x 5 segments, r_p 75, mu 15, A_N 50; --fibers,
--mu, --attraction change it) at each volume fraction, sheared, from the random start of seed 1, stepped --warm
steps before the timed window. The R systems are R copies of that state (the same work as R seeds, and one
random placement instead of R). Reported per row: us per step (all R systems), fiber-steps per second (R F steps
/ wall), the kernels' share of the wall time (the rest, the host share: records, transfers, the Python loop) and
the contacts; with --cpu-steps the compiled CPU engine on one system of the same state, for comparison. The last
lines are a table (.ci/gpu_flexible.sh prints them). ``--flocculated`` adds rows from a flocculated state: the
checkpoint (``traj.nc.ckpt.npz``) of a run of the same scene at Phi = ``--flocculated-phi`` made on the CPU (a
strain-15 state of the thesis's scene holds ~3 300 contacts, 2 200 of them held; its dilute start holds ~90),
since the card's budget cannot shear a suspension into flocs (docs/benchmarks.md, "What a flocculating chapter-4
run costs"). ``--make-flocculated FILE --strain 15`` makes one here: the scene at the first ``--phi`` sheared from
its random start on the CPU engine (one thread: about 10 minutes to strain 15), saved as a checkpoint.
``--threads`` times the single-system rows (R = 1) at each of these threads a block (the backend's default, 128,
for batches): a lone replica has one block, so more threads split its phases further (255 registers a thread
allow at most 256); the bits do not depend on it. ``--team-contacts`` times them at each of these thresholds too
(a friction group of that many contacts or more is solved by a warp, a smaller one by one thread; a huge value: every
group on one thread), the measure of cpu_flexible.TEAM_CONTACTS's guess. With --cpu-steps, one system is also
stepped as many steps on the device from each start and its state compared with the CPU engine's, bit for bit (from
the flocculated state: the default threshold on the groups a thesis run meets). The last table is
where a block's time goes: each phase's share (flexible_step.cu's phase clocks, summed over the replicas) in the
timed window.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import time
import warnings
from pathlib import Path

import numpy as np

from fiberpipe.engine.flexible import FlexibleState, initial_flexible_state
from fiberpipe.io.checkpoint import save_checkpoint
from fiberpipe.models import FLEXIBLE
from fiberpipe.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]


def scene(phi: float, replicas: int, args, backend: str):
    return load_scene(str(ROOT / "config" / "scenes" / "flexible_chapter4_nd.yaml"),
                      overrides={"n_fibers": args.fibers, "volume_fraction": phi, "friction": args.mu, "attraction": args.attraction,
                                 "replicas": replicas, "t_end": 1.0, "allow_small_box": True, "backend": backend,
                                 "output": {"every": 0.1, "series_every": args.series_every}})  # fmt: skip


def copies(st: FlexibleState, replicas: int) -> FlexibleState:
    return FlexibleState(**{k: (np.repeat(v[:1], replicas, axis=0) if isinstance(v, np.ndarray) else v) for k, v in vars(st).items()})


def digest(st: FlexibleState) -> str:
    """A hash of the first replica's state arrays (every bit of them)."""
    h = hashlib.sha256()
    for name, value in sorted(vars(st).items()):
        if isinstance(value, np.ndarray):
            h.update(name.encode() + np.ascontiguousarray(value[:1]).tobytes())
    return h.hexdigest()[:16]


def time_backend(name: str, sc, st: FlexibleState, steps: int, threads: int | None = None, team: int | None = None) -> dict:
    backend = FLEXIBLE.backend(name)(sc, st)
    if threads:
        backend.threads = threads
    if team:
        backend.team_contacts = team
    start = backend.state.step
    kernels0 = getattr(backend, "device_seconds", 0.0)
    ticks0 = backend.phase_ticks() if hasattr(backend, "phase_ticks") else None
    w0 = time.perf_counter()
    backend.advance(start + steps)
    wall = time.perf_counter() - w0
    kernels = getattr(backend, "device_seconds", 0.0) - kernels0
    phases = None
    if ticks0 is not None:
        ticks = backend.phase_ticks() - ticks0
        phases = dict(zip(backend.phases, (ticks / max(ticks.sum(), 1.0)).round(4).tolist()))
    ev = backend._eval
    R, F = st.n_replicas, sc.n_fibers
    return {"backend": name, "replicas": R, "threads": getattr(backend, "threads", None), "team": getattr(backend, "team_contacts", None), "fibers": F, "segments": F * sc.segments, "steps": steps, "us_per_step": 1e6 * wall / steps,
            "fiber_steps_per_s": R * F * steps / wall, "kernel_share": kernels / wall if name == "cupy" else None,
            "contacts": float(np.mean([e.contacts for e in ev])), "held": float(np.mean([e.friction_contacts for e in ev])),
            "phases": phases, "digest": digest(backend.state)}  # fmt: skip


def make_flocculated(args) -> None:
    sc = scene(float(args.phi.split(",")[0]), 1, args, "cpu")
    backend = FLEXIBLE.backend("cpu")(sc, initial_flexible_state(sc))
    backend.advance(round(args.strain / sc.dt))
    save_checkpoint(args.make_flocculated, backend.state, frame_index=0, series_index=0)
    ev = backend._eval[0]
    print(f"{args.make_flocculated}: strain {backend.state.step * sc.dt:g}, {ev.contacts} contacts, {ev.friction_contacts} held")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicas", default="1,24,96,192")
    ap.add_argument("--phi", default="0.003,0.012")
    ap.add_argument("--fibers", type=int, default=1280)
    ap.add_argument("--mu", type=float, default=15.0)
    ap.add_argument("--attraction", type=float, default=50.0)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warm", type=int, default=20)
    ap.add_argument("--series-every", type=int, default=5000, help="steps between records (made on the device)")
    ap.add_argument("--cpu-steps", type=int, default=0, help="also time the CPU engine on one system (0: skip)")
    ap.add_argument("--flocculated", default=None, help="checkpoint of a flocculated run of the scene (CPU-made)")
    ap.add_argument("--flocculated-phi", type=float, default=0.003)
    ap.add_argument("--make-flocculated", default=None, help="shear the scene on the CPU to --strain, save it here, stop")
    ap.add_argument("--strain", type=float, default=15.0)
    ap.add_argument("--threads", default="", help="threads a block of the R = 1 rows (default: the backend's)")
    ap.add_argument("--team-contacts", default="", help="friction groups solved by a warp from this size on, R = 1 rows (default: the backend's)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.make_flocculated:
        make_flocculated(args)
        return
    starts = [(phi, "random", None) for phi in (float(x) for x in args.phi.split(",") if x)]
    if args.flocculated:
        flocs = FLEXIBLE.load_state(args.flocculated)[0]
        if flocs.center_of_mass.shape[1] != args.fibers:
            raise SystemExit(f"{args.flocculated}: {flocs.center_of_mass.shape[1]} fibers, not --fibers {args.fibers}")
        starts.append((args.flocculated_phi, "flocculated", flocs))
    rows = []
    for phi, start, st in starts:
        if st is None:
            one = scene(phi, 1, args, "cupy")
            warm = FLEXIBLE.backend("cupy")(one, initial_flexible_state(one))
            warm.advance(args.warm)
            st = warm.state
        if args.cpu_steps:
            rows.append({"phi": phi, "start": start, **time_backend("cpu", scene(phi, 1, args, "cpu"), st, args.cpu_steps)})
            same = time_backend("cupy", scene(phi, 1, args, "cupy"), copies(st, 1), args.cpu_steps)["digest"] == rows[-1]["digest"]
            rows[-1]["device_bitwise"] = same
            print(json.dumps(rows[-1]), flush=True)
        for R in (int(x) for x in args.replicas.split(",") if x):
            single = R == 1
            for threads in ([int(x) for x in args.threads.split(",") if x] or [None]) if single else [None]:
                for team in ([int(x) for x in args.team_contacts.split(",") if x] or [None]) if single else [None]:
                    rows.append({"phi": phi, "start": start,
                                 **time_backend("cupy", scene(phi, R, args, "cupy"), copies(st, R), args.steps, threads, team)})
                    print(json.dumps(rows[-1]), flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))
    print(f"{'Phi':>6} {'start':>11} {'backend':>7} {'R':>4} {'threads':>7} {'team':>10} {'us/step':>10} {'fiber-steps/s':>14} {'kernels':>8} {'contacts':>9} {'held':>7}")
    for r in rows:
        share = "-" if r["kernel_share"] is None else f"{100 * r['kernel_share']:.1f}%"
        print(f"{r['phi']:>6g} {r['start']:>11} {r['backend']:>7} {r['replicas']:>4} {r['threads'] or '-':>7} {r['team'] or '-':>10} {r['us_per_step']:>10.1f} {r['fiber_steps_per_s']:>14.3e}"
              f" {share:>8} {r['contacts']:>9.1f} {r['held']:>7.1f}")
    for r in rows:
        if "device_bitwise" in r:
            print(f"device = CPU engine bit for bit after {r['steps']} steps from the {r['start']} state at Phi {r['phi']:g}: "
                  + ("yes" if r["device_bitwise"] else "NO"))
    timed = [r for r in rows if r["phases"]]
    if timed:  # where a block's time goes (flexible_step.cu's phase clocks), in % of the block's time
        print(f"{'Phi':>6} {'start':>11} {'R':>4} {'threads':>7} {'team':>10} " + " ".join(f"{p[:10]:>10}" for p in timed[0]["phases"]))
        for r in timed:
            print(f"{r['phi']:>6g} {r['start']:>11} {r['replicas']:>4} {r['threads'] or '-':>7} {r['team'] or '-':>10} "
                  + " ".join(f"{100 * share:>9.1f}%" for share in r["phases"].values()))


if __name__ == "__main__":
    main()
