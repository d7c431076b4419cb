"""The linked-fiber model on the NumPy and the compiled CPU backend, back to back on this machine.

    python3 benchmarks/flexible_cpu.py [--config config/config.yaml] [--large 1280] [--steps 300] [--out rows.json]

Scenes: (a) the default workflow's chapter-4 DR point with friction and attraction (figures.chapter4 of the config,
the plan's own scene: 48 fibers x 4 segments at the default), started from the plan's random state and stepped by
the cpu backend into the drying (t1 + 10 % of the drying time) so that contacts, friction and box changes are in
the timed window; (b) the thesis's Ch. 4 parameter set (config/scenes/flexible_chapter4_nd.yaml: r_p 75, 5
segments, mu 15, A_N 50) at ``--large`` fibers from a random start at Phi = 0.003. Each backend starts from the
same state, does a few warm-up steps and is timed over its steps (NumPy over fewer: it is the slow one); reported
are fiber-steps and segment-steps per second of wall time and per CPU-second of this process (the figure a shared
machine distorts least), and the load average.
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

from fiberpipe.engine.flexible import initial_flexible_state  # noqa: E402
from fiberpipe.models import FLEXIBLE  # noqa: E402
from fiberpipe.scene import load_scene  # noqa: E402


def chapter4_scene(config: Path, mu: float, a_n: float) -> dict:
    cfg = yaml.safe_load(config.read_text())
    cfg["figures"] = {"fig4_4": cfg["figures"]["fig4_4"]} if "fig4_4" in cfg["figures"] else cfg["figures"]
    plan = fiberplan.build(cfg, "/tmp/flexible_cpu_bench", validate_scenes=False)
    for sim in plan.sims.values():
        sc = sim.scene
        if sc.get("model") == "flexible" and sc["protocol"]["kind"] == "dry_rehydrate" and (sc["friction"], sc["attraction"]) == (mu, a_n):
            return sc
    raise SystemExit(f"no dried chapter-4 point with mu = {mu}, A_N = {a_n} in {config}")


def time_backend(name: str, scene, state, steps: int, warm: int) -> dict:
    backend = FLEXIBLE.backend(name)(scene, state)
    backend.advance(state.step + warm)
    start = backend.state.step
    w0, c0 = time.perf_counter(), time.process_time()
    backend.advance(start + steps)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    ev = backend._eval[0]
    F, N = scene.n_fibers, scene.segments
    return {"backend": name, "fibers": F, "segments": F * N, "steps": steps, "ms_per_step": 1e3 * wall / steps,
            "fiber_steps_per_s": F * steps / wall, "segment_steps_per_s": F * N * steps / wall,
            "fiber_steps_per_cpu_s": F * steps / cpu, "contacts": ev.contacts, "held": ev.friction_contacts,
            "load": os.getloadavg()[0]}  # fmt: skip


def compare(label: str, scene, state, steps: int, numpy_steps: int, warm: int) -> list[dict]:
    rows = []
    for name, n in (("numpy", numpy_steps), ("cpu", steps)):
        row = time_backend(name, scene, state, n, warm)
        row["scene"] = label
        rows.append(row)
        print(json.dumps(row), flush=True)
    rows[1]["speedup_wall"] = rows[1]["fiber_steps_per_s"] / rows[0]["fiber_steps_per_s"]
    rows[1]["speedup_cpu"] = rows[1]["fiber_steps_per_cpu_s"] / rows[0]["fiber_steps_per_cpu_s"]
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "config.yaml"))
    ap.add_argument("--mu", type=float, default=15.0)
    ap.add_argument("--attraction", type=float, default=50.0)
    ap.add_argument("--large", type=int, default=1280, help="fibers of the thesis-parameter scene (0: skip it)")
    ap.add_argument("--steps", type=int, default=3000, help="cpu steps of scene (a); NumPy does a tenth")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # small boxes are fine for timing
    rows = []
    sc_dict = chapter4_scene(Path(args.config), args.mu, args.attraction)
    sc = load_scene({**sc_dict, "backend": "cpu"})
    st = initial_flexible_state(sc)
    t1, t2 = sc_dict["protocol"]["t"][:2]
    prefix = FLEXIBLE.backend("cpu")(sc, st)
    prefix.advance(round((t1 + 0.1 * (t2 - t1)) / sc.dt))
    rows += compare(f"default chapter-4 DR point (mu {args.mu:g}, A_N {args.attraction:g}), from t = {prefix.state.step * sc.dt:g}",
                    sc, prefix.state, args.steps, max(50, args.steps // 10), warm=10)  # fmt: skip
    if args.large:
        big = load_scene(str(ROOT / "config" / "scenes" / "flexible_chapter4_nd.yaml"),
                         overrides={"n_fibers": args.large, "volume_fraction": 0.003, "t_end": 1.0, "allow_small_box": True,
                                    "output": {"every": 0.1, "series_every": 100}})  # fmt: skip
        rows += compare(f"Ch. 4 thesis parameters, {args.large} fibers, Phi 0.003, random start", big, initial_flexible_state(big),
                        max(100, args.steps // 10), 30, warm=5)  # fmt: skip
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
