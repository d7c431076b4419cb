"""Region I of Fig. 3.6 (shear thinning below Pe = 1e-2 "with no change in <S>"): eta_r, its parts and <S> at
Pe = 1e-3 ... 1e-1 with the repulsion in the thesis's units and held fixed in k_B T / b (interaction.units).

A small rigid scene (r_p = 4, phi = 0.044, N = 200: panel (b) of the default Fig. 3.6 with the default soft law
f_rep = 30 F_s at t_s = 1/D_R, a_rep = 3) run on the cpu backend for t = 4 / D_R at every Pe (the same physical
time and time step: dt = 1e-4 / D_R), two seeds each. Below Pe = 1e-2 the two units are one law (t_s = 1/D_R), so
those runs serve both; above, `thesis` keeps f_rep = 30 F_s with t_s = 1/shear rate (30 Pe / 5.86 k_B T / b) and
`thermal` keeps 5.117 k_B T / b. Statistics: the first quarter of each run is dropped, the rest cut into blocks of
0.5 / D_R (3x the orientational correlation time 1/(6 D_R)), Student-t 95 % intervals over the blocks of both seeds.

    python validation/region_one.py --run DIR      # simulate (about 15 min on 2 cores) and print the table
    python validation/region_one.py DIR            # the table from existing runs

Results and their reading: docs/thesis_comparison.md, "Region I".
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

from fiberpipe.analysis.statistics import block_means, t_interval
from fiberpipe.io.trajectory import replica_paths
from fiberpipe.physics import stress
from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import load_scene, thermal_force_unit

RP, PHI, N, F_REP, T_RUN, DT_DR = 4.0, 0.044, 200, 30.0, 4.0, 1e-4
SEEDS = [11, 12]
START, BLOCK = 0.25, 0.5  # fraction of the run dropped; block length in 1/D_R


def scenes() -> dict[str, dict]:
    """name -> scene of every run (Pe < 1e-2: one run for both units)."""
    f_thermal = F_REP / thermal_force_unit(RP, resistance_functions(RP).Y_C, 1.0)
    base = dict(aspect_ratio=RP, n_fibers=N, volume_fraction=PHI, brownian=True, replicas=len(SEEDS), seed=SEEDS,
                interaction=dict(f_rep=F_REP, a_rep=3.0, f_att=0.0, a_att=35.0, cutoff=1.0), neighbour=dict(skin=1.5),
                max_overlap=1.5, backend="cpu")
    out = {}
    for pe in (0.0, 1e-3, 3e-3):  # Pe = 0: the same seeds at rest (the stress noise without any response)
        out[f"I_pe{pe:g}"] = {**base, "peclet": pe, "dt": DT_DR, "t_end": T_RUN, "output": {"every": 0.05, "series_every": 10}}
    for pe in (1e-2, 3e-2, 1e-1):  # t_s = 1/shear rate: times in strain, Pe times those in 1/D_R
        for units in ("thermal", "thesis"):
            it = dict(base["interaction"], units=units, f_rep=f_thermal if units == "thermal" else F_REP)
            out[f"{units}_pe{pe:g}"] = {**base, "interaction": it, "peclet": pe, "dt": float(f"{DT_DR * pe:.6g}"),
                                        "t_end": float(f"{T_RUN * pe:.6g}"),
                                        "output": {"every": float(f"{0.05 * pe:.6g}"), "series_every": 10}}
    # the thesis's law at Pe = 1e-2 with a 10x smaller step: does it still run away (the law, not the step)?
    out["thesis_pe0.01_dt1e-07"] = {**out["thesis_pe0.01"], "dt": 1e-7, "t_end": 1e-3,
                                    "output": {"every": 1e-4, "series_every": 10}}
    return out


def run(directory: Path) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for name, sc in scenes().items():
        path = directory / f"{name}.yaml"
        path.write_text(yaml.safe_dump(sc))
        print(f"== {name}", flush=True)
        subprocess.run([sys.executable, "-m", "fiberpipe.cli", "simulate", str(path), "-o", str(directory / f"{name}.nc"),
                        "--overwrite"], check=False)


def summary(directory: Path, name: str, cfg: dict) -> dict | None:
    """eta_r - 1 and its parts, sigma_xz in eta0 D_R, <S>, contacts, with 95 % intervals over blocks of both seeds."""
    scene = load_scene(cfg)
    files = replica_paths(directory / f"{name}.nc", scene.replicas)
    if not all(Path(f).exists() for f in files):
        return None
    gamma, d_r = scene.shear_rates[0] or 1.0, scene.rotational_diffusivities[0]  # at rest: sigma_xz / (eta0 D_R)
    parts = {"total": "series_stress", "virial": "series_stress_virial", "stresslet": "series_stress_stresslet",
             "brownian": "series_stress_brownian"}
    blocks: dict[str, list] = {k: [] for k in (*parts, "S", "contacts")}
    for f in files:
        with xr.open_dataset(f, decode_times=False) as ds:
            ok = ds["series_step"].values >= 0
            t = ds["series_time"].values[ok] * d_r  # in 1/D_R
            for key, var in parts.items():
                blocks[key].append(block_means(ds[var].values[ok, 2] / gamma, t, BLOCK, START * t.max())[0])
            blocks["S"].append(block_means(ds["series_order_S"].values[ok], t, BLOCK, START * t.max())[0])
            blocks["contacts"].append(block_means(ds["series_contacts"].values[ok].astype(float), t, BLOCK, START * t.max())[0])
    out = {"peclet": scene.peclet[0], "f_rep_kT_per_b": scene.normal_force_laws()[0][0] / thermal_force_unit(
        RP, scene.resistance.Y_C, d_r), "blocks": int(sum(len(b) for b in blocks["total"]))}
    for key, b in blocks.items():
        m, ci, _ = t_interval(np.concatenate(b))
        out[key] = (float(m), float(ci))
    out["per_seed"] = [float(np.nanmean(b)) for b in blocks["total"]]  # what one run of one seed reports
    m, ci = out["total"]
    pe = scene.peclet[0] or 1.0
    out["sigma_xz_eta0_DR"] = (m * pe, ci * pe)  # sigma_xz / (eta0 D_R) = (eta_r - 1) Pe
    out["sigma_per_seed"] = [v * pe for v in out["per_seed"]]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("directory", type=Path)
    ap.add_argument("--run", action="store_true", help="simulate first")
    args = ap.parse_args(argv)
    if args.run:
        run(args.directory)
    theory = {form: stress.dilute_zero_shear_viscosity(form, RP, PHI, resistance_functions(RP)) - 1.0 for form in stress.STRESS_FORMS}
    print(f"dilute Brownian spheroids at Pe -> 0, stress: thesis: eta_r - 1 = {theory['thesis']:.4f}")
    print("| run | Pe | f_rep (k_B T / b) | eta_r - 1 | per seed | virial | stresslet | Brownian | sigma_xz / (eta0 D_R) | per seed | <S> | contacts |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    pm = lambda v: f"{v[0]:.3g} ± {v[1]:.2g}"  # noqa: E731
    for name, cfg in scenes().items():
        s = summary(args.directory, name, cfg)
        if s is None:
            print(f"| {name} | {cfg['peclet']:g} | – | did not finish (see its log) | | | | | | | | |")
            continue
        seeds = ", ".join(f"{v:.3g}" for v in s["per_seed"])
        sigmas = ", ".join(f"{v:.3g}" for v in s["sigma_per_seed"])
        eta = [pm(s[k]) for k in ("total", "virial", "stresslet", "brownian")] if s["peclet"] > 0 else ["– (at rest)"] * 4
        print(f"| {name} | {s['peclet']:g} | {s['f_rep_kT_per_b']:.3g} | {eta[0]} | {seeds if s['peclet'] > 0 else '–'} |"
              f" {' | '.join(eta[1:])} | {pm(s['sigma_xz_eta0_DR'])} | {sigmas} | {pm(s['S'])} | {pm(s['contacts'])} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
