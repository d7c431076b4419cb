"""What a flocculating linked-fiber run costs a step, along the run: the numbers of fiberpipe.cost.FLOCCULATION.

    OMP_NUM_THREADS=1 python3 benchmarks/flexible_flocculation.py [--points 0.003:15:50,0.003:15:0]
        [--fibers 1280] [--strain 14] [--every 2] [--timed 200] [--out rows.jsonl]

The thesis's chapter-4 scene (config/scenes/flexible_chapter4_nd.yaml, with its overlap cap) at each point
PHI:MU:A_N, sheared from its random start on the CPU engine as the workflow runs a job (one thread); every
``--every`` strain units the next ``--timed`` steps are timed and the contacts and held (static-friction) contacts
recorded, up to the same collision strain c = strain x Phi / 0.003 at every point (a denser point is timed more
often and stops sooner). Last, per point, the surcharge over the first (dilute) row, s = (t - t_0) / segments,
and its fit s_sat (1 - exp(-c / ramp)) (fiberpipe.cost.Flocculation) at the given ``--ramp``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
import warnings
from pathlib import Path

from fiberpipe.engine.flexible import initial_flexible_state
from fiberpipe.models import FLEXIBLE
from fiberpipe.scene import load_scene

SCENE = Path(__file__).resolve().parents[1] / "config" / "scenes" / "flexible_chapter4_nd.yaml"


def along_the_run(phi: float, mu: float, a_n: float, fibers: int, strain: float, every: float, timed: int) -> list[dict]:
    scene = load_scene(str(SCENE), overrides={
        "n_fibers": fibers, "volume_fraction": phi, "friction": mu, "attraction": a_n, "backend": "cpu",
        "t_end": strain + 1.0, "allow_small_box": True, "protocol": {"kind": "none"},
        "output": {"every": 1.0, "series_every": 100}})  # fmt: skip
    backend = FLEXIBLE.backend("cpu")(scene, initial_flexible_state(scene))
    segments = scene.n_fibers * scene.segments
    rows = []
    for k in range(int(strain / every + 1e-9) + 1):
        start = round(k * every / scene.dt)
        backend.advance(start)
        w0 = time.perf_counter()
        backend.advance(start + timed)
        wall = time.perf_counter() - w0
        ev = backend._eval[0]
        rows.append({"phi": phi, "mu": mu, "A_N": a_n, "fibers": fibers, "segments": segments,
                     "strain": round(start * scene.dt, 6), "contacts": int(ev.contacts), "held": int(ev.friction_contacts),
                     "us_per_step": 1e6 * wall / timed, "load": os.getloadavg()[0]})  # fmt: skip
        print(json.dumps(rows[-1]), flush=True)
    return rows


def saturated_surcharge(rows: list[dict], ramp: float) -> float:
    """Least-squares s_sat of s(c) = s_sat (1 - exp(-c / ramp)) over the rows after the first (seconds a segment-step)."""
    first = rows[0]
    x = [1.0 - math.exp(-r["strain"] * r["phi"] / 0.003 / ramp) for r in rows[1:]]
    s = [(r["us_per_step"] - first["us_per_step"]) * 1e-6 / r["segments"] for r in rows[1:]]
    return sum(a * b for a, b in zip(x, s)) / sum(a * a for a in x)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="0.003:15:50,0.003:15:0,0.012:15:50,0.012:15:0", help="PHI:MU:A_N,...")
    ap.add_argument("--fibers", type=int, default=1280)
    ap.add_argument("--strain", type=float, default=14.0)
    ap.add_argument("--every", type=float, default=2.0)
    ap.add_argument("--timed", type=int, default=200)
    ap.add_argument("--ramp", type=float, default=6.0, help="ramp strain at Phi 0.003 for the fit")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # small boxes are fine for timing
    fits = []
    for point in args.points.split(","):
        phi, mu, a_n = (float(x) for x in point.split(":"))
        scale = 0.003 / phi  # the same collision strain c at every point: a denser one saturates sooner
        rows = along_the_run(phi, mu, a_n, args.fibers, args.strain * scale, args.every * scale, args.timed)
        if args.out:
            with open(args.out, "a") as fh:
                fh.writelines(json.dumps(r) + "\n" for r in rows)
        fits.append((phi, mu, a_n, rows[0]["us_per_step"], rows[-1]["us_per_step"], saturated_surcharge(rows, args.ramp)))
    print(f"\n{'Phi':>6} {'mu':>4} {'A_N':>4} {'dilute ms':>10} {'last ms':>8} {'s_sat us/segment':>17}  (ramp {args.ramp:g})")
    for phi, mu, a_n, t0, t1, s in fits:
        print(f"{phi:6g} {mu:4g} {a_n:4g} {t0 / 1e3:10.2f} {t1 / 1e3:8.2f} {s * 1e6:17.2f}")


if __name__ == "__main__":
    main()
