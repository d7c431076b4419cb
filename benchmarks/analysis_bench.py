"""Time each analysis on a synthetic set (default 10^4 fibers x 100 frames): ``python3 benchmarks/analysis_bench.py``.

The set is a smectic-like stack of layers (r_p = 5, Phi ~ 0.3, layer spacing L + D) whose fibers random-walk
between frames, with a sheared (Lees-Edwards) box; every analysis runs with its default parameters.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from fiberpipe import space
from fiberpipe.physics import quaternion as quat
from fiberpipe.analysis.clusters import find_clusters
from fiberpipe.analysis.diffusion import diffusivities
from fiberpipe.analysis.elastic import contact_separations
from fiberpipe.analysis.hexatic import hexatic_order
from fiberpipe.analysis.order import order_parameters
from fiberpipe.analysis.pairs import pair_distributions
from fiberpipe.analysis.phase import classify_phase
from fiberpipe.analysis.segregation import intensity_of_segregation
from fiberpipe.analysis.stress import stress_analysis

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import synthetic as syn  # noqa: E402  (the synthetic sets of the tests)


def make_set(n_fibers: int, n_frames: int, aspect_ratio: float, phi: float, seed: int = 0):
    """Frames of a layered configuration with Brownian-like displacements: dict of arrays."""
    rng = np.random.default_rng(seed)
    spacing = 2.0 * (aspect_ratio + 1.0)
    v_fib = 2.0 * np.pi * aspect_ratio + 4.0 * np.pi / 3.0
    n_layers = max(3, round((n_fibers * v_fib / phi) ** (1 / 3) / spacing))
    per_layer = int(np.ceil(n_fibers / n_layers))
    width = np.sqrt(n_fibers * v_fib / phi / (n_layers * spacing))
    x0, _, box = syn.layered(rng, n_layers, per_layer, spacing, width, jitter=0.5)
    x0 = x0[:n_fibers]
    steps = rng.normal(scale=0.3, size=(n_frames, n_fibers, 3))
    steps[0] = 0.0
    unwrapped = x0 + np.cumsum(steps, axis=0)
    p = np.array([0.0, 0.0, 1.0]) + 0.15 * rng.normal(size=(n_frames, n_fibers, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    offset = ((np.arange(n_frames) * 0.37 * box[2]) + 0.5 * box[0]) % box[0] - 0.5 * box[0]
    center = space.minimum_image(unwrapped, box, offset[:, None])
    return {"center": center, "unwrapped": unwrapped, "orientation": p, "quaternion": quat.from_axis(p),
            "offset": offset, "box": box, "time": 0.1 * np.arange(n_frames), "aspect_ratio": aspect_ratio}  # fmt: skip


def analyses(d):
    rp, box, x, p, off, t = d["aspect_ratio"], d["box"], d["center"], d["orientation"], d["offset"], d["time"]
    n_series = 100 * len(t)
    series = np.random.default_rng(1).normal(size=(n_series, 6))
    return {
        "order": lambda: order_parameters(p, t),
        "pairs": lambda: pair_distributions(x, box, off, half_length=rp, orientation=p),
        "hexatic": lambda: hexatic_order(x, box, off, half_length=rp, orientation=p),
        "clusters": lambda: find_clusters(x, p, box, off, half_length=rp),
        "segregation": lambda: intensity_of_segregation(x, box, bin_side=1.5 * rp, aspect_ratio=rp),
        "elastic (h histogram)": lambda: contact_separations(x, p, box, off, half_length=rp),
        "phase (order+pairs+hexatic)": lambda: _phase(d),
        "diffusion": lambda: diffusivities(d["unwrapped"], p, t, d["quaternion"]),
        "stress (series)": lambda: stress_analysis(np.arange(n_series) * 1e-3, series, 1.0, start=0.0, block=1.0),
    }


def _phase(d):
    rp, box, x, p, off = d["aspect_ratio"], d["box"], d["center"], d["orientation"], d["offset"]
    n = order_parameters(p).director.values
    g = pair_distributions(x, box, off, half_length=rp, director=n)
    h = hexatic_order(x, box, off, half_length=rp, director=n)
    return classify_phase(float(np.mean(order_parameters(p).S)), g.r.values, g.g_par.values.mean(axis=0),
                          float(h.psi6_local.mean()), rp)  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fibers", type=int, default=10_000)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--aspect-ratio", type=float, default=5.0)
    ap.add_argument("--phi", type=float, default=0.3)
    ap.add_argument("--only", nargs="*", help="analyses to time (default: all)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    d = make_set(args.fibers, args.frames, args.aspect_ratio, args.phi)
    print(f"synthetic set: {args.fibers} fibers x {args.frames} frames, r_p = {args.aspect_ratio:g}, "
          f"box {np.round(d['box'], 1).tolist()} b, built in {time.perf_counter() - t0:.1f} s")  # fmt: skip
    print(f"{'analysis':28s} {'wall (s)':>9s} {'cpu (s)':>9s} {'wall per frame (ms)':>20s}")
    for name, fn in analyses(d).items():
        if args.only and not any(name.startswith(o) for o in args.only):
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        print(f"{name:28s} {dt:9.2f} {dc:9.2f} {1e3 * dt / args.frames:20.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
