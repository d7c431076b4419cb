"""Does the thesis's repulsion (f_rep = 150 F_s, a_rep = 20, Eq. 3.7) keep fibers apart at 1e-2 <= Pe <= 0.1, where
t_s = 1/shear rate makes it weak against k_B T? The default config's Fig. 3.6 points at Pe = 1e-2, 3e-2, 0.1 (both
panels, the default's seed, split integrator) run at their planned dt and at a tenth of it; the table gives each run's
end (ran, or the stop message), its largest surface overlap and its mean number of contacts (in-run series).

    python validation/thesis_law_low_pe.py DIR        # about 2 min on 2 cores

Results: config/README.md ("Further reductions": Fig. 3.6) and docs/thesis_comparison.md ("Region I").
"""
from __future__ import annotations

import argparse
import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
from netCDF4 import Dataset

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow" / "scripts"))
import fiberplan  # noqa: E402

PECLET = [0.01, 0.03, 0.1]
STEP_FACTORS = (1, 10)


def scenes(config: dict, out: Path):
    """(name, step factor, scene dict) of every Fig. 3.6 point at PECLET, its dt divided by each factor."""
    cfg = copy.deepcopy(config)
    cfg["figures"] = {"fig3_6": {**cfg["figures"]["fig3_6"], "peclet": PECLET}}
    plan = fiberplan.build(cfg, str(out / "results"))
    for name, sim in sorted(plan.sims.items()):
        for factor in STEP_FACTORS:
            scene = copy.deepcopy(sim.scene)
            scene["dt"] = sim.scene["dt"] / factor
            n = sim.n_steps * factor
            scene["t_end"] = float(f"{n * scene['dt']:.12g}")
            scene["output"] = {"every": float(f"{(n // 10) * scene['dt']:.12g}"), "series_every": max(1, n // 1000)}
            yield name, factor, scene


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    args = ap.parse_args(argv)
    config = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    print("| point | dt* | steps | end | largest overlap (b) | mean contacts |\n|---|---|---|---|---|---|")
    for name, factor, scene in scenes(config, args.dir):
        run = args.dir / f"{name}_dt_over_{factor}"
        run.mkdir(parents=True, exist_ok=True)
        (run / "scene.yaml").write_text(yaml.safe_dump(scene))
        done = subprocess.run(["fiberpipe", "simulate", str(run / "scene.yaml"), "-o", str(run / "traj.nc"), "--overwrite"],
                              capture_output=True, text=True)
        stop = [line for line in (done.stdout + done.stderr).splitlines() if "run stopped" in line]
        traj = run / "traj.nc" if (run / "traj.nc").exists() else run / "traj.failed.nc"
        with Dataset(traj) as ds:
            overlap, contacts = float(np.max(ds["series_max_overlap"][:])), float(np.mean(ds["series_contacts"][:]))
        end = stop[0].split("run stopped: ")[-1][:80] if stop else "ran"
        steps = round(scene["t_end"] / scene["dt"])
        print(f"| {name} | {scene['dt']:.1e} | {steps} | {end} | {overlap:.3f} | {contacts:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
