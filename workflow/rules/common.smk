# Shared set-up: the config (validated), the plan of simulations/analyses/figures, helpers for the rules.
import json
import os
import shlex
import sys

from snakemake.logging import logger
from snakemake.utils import validate

_USER_CONFIGFILES = [str(f) for f in (getattr(workflow, "overwrite_configfiles", None) or [])]
if "label" not in config:
    if _USER_CONFIGFILES:  # never fill a user's config from the default beneath it
        raise ValueError(f"fiberpipe: config {', '.join(_USER_CONFIGFILES)} has no 'label' (the name of its scale,"
                         f" printed on every figure); every config must set it, e.g. label: my-scale")


    configfile: os.path.join(workflow.basedir, "config", "config.yaml")


    logger.warning(f"fiberpipe: no --configfile given: using the default config/config.yaml (label"
                   f" '{config.get('label')}'; ~22 min on 2 cores)")


validate(config, "../schemas/config.schema.yaml")

sys.path.insert(0, os.path.join(workflow.basedir, "workflow", "scripts"))
import fiberplan  # noqa: E402
from fiberpipe.cost import RUNTIME_MARGIN, simulation_seconds  # noqa: E402

RESULTS = config.get("results", "results")
PLAN = fiberplan.build(config, RESULTS)
for _w in dict.fromkeys(PLAN.warnings):
    logger.warning(f"fiberpipe plan: {_w}")
FIGURE_IDS = list(PLAN.figures)
ALL_FIGURES = [f"{RESULTS}/figures/{f}.{ext}" for f in FIGURE_IDS for ext in ("png", "pdf", "csv")]
CUPY = config["backend"] == "cupy"


wildcard_constraints:
    sim=r"[A-Za-z0-9_.\-]+",
    batch=r"batch_[A-Za-z0-9_.\-]+",
    point=r"[A-Za-z0-9_.\-]+",
    kind="|".join(fiberplan.KINDS),
    fig="|".join(FIGURE_IDS) if FIGURE_IDS else "none",


def sim_scene_yaml(wildcards):
    """The scene of one simulation as YAML text (fiberpipe simulate's input)."""
    import yaml

    return yaml.safe_dump(PLAN.sims[wildcards.sim].scene, sort_keys=True)


def sim_init(wildcards):
    """The parent trajectory of a scene that starts from another run's last frame (else nothing)."""
    parent = PLAN.sims[wildcards.sim].parent
    return [PLAN.traj(parent)] if parent else []


def sim_runtime(wildcards, attempt):
    """Minutes of wall time for a simulation: the plan-time estimate (fiberpipe.cost, the same as
    workflow/scripts/plan_cost.py) x RUNTIME_MARGIN plus min_runtime, longer on each retry."""
    sim = PLAN.sims[wildcards.sim]
    return runtime_minutes(simulation_seconds(sim.scene, 1, config.get("card") or None), attempt)


def runtime_minutes(estimate_s, attempt):
    return int(config["resources"]["simulate"]["min_runtime"] + RUNTIME_MARGIN * estimate_s / 60.0) * attempt


def sim_mem(wildcards, attempt):
    """MB of memory: frames of positions, orientations, quaternions buffered by the writer, plus numpy arrays."""
    r = config["resources"]["simulate"]
    n = PLAN.sims[wildcards.sim].scene["n_fibers"]
    return int(r["mem_mb"] + n * 0.05) * attempt


def batch_scene_yaml(wildcards):
    """The scene of one batch as YAML text."""
    import yaml

    return yaml.safe_dump(PLAN.batch_scene(wildcards.batch), sort_keys=True)


def names_regex(names):
    """A wildcard constraint that matches exactly these names (none: a pattern that matches nothing)."""
    import re

    names = sorted(names)
    return "|".join(re.escape(n) for n in names) if names else "(?!x)x"


def batch_runtime(wildcards, attempt):
    """Minutes of wall time for a batch: the estimate of its replicas in one launch set, as for one simulation."""
    members = PLAN.batches[wildcards.batch]
    return runtime_minutes(simulation_seconds(PLAN.sims[members[0]].scene, len(members), config.get("card") or None), attempt)


def batch_mem(wildcards, attempt):
    """MB of memory of a batch: as for one simulation of all its replicas' fibres."""
    r = config["resources"]["simulate"]
    n = sum(PLAN.sims[m].scene["n_fibers"] for m in PLAN.batches[wildcards.batch])
    return int(r["mem_mb"] + n * 0.05) * attempt


def sim_gpu_resources():
    """SLURM GPU request of the simulate rule: one GPU (and its model) only for the cupy backend."""
    if not CUPY:
        return {}
    res = {"gpu": 1}
    if config.get("gpu_model"):
        res["gpu_model"] = config["gpu_model"]
    return res


def point_trajs(wildcards):
    return PLAN.trajs(wildcards.point)


def analysis_args(wildcards):
    return " ".join(shlex.quote(a) for a in PLAN.analysis_args(wildcards.point, wildcards.kind))


def figure_inputs_for(fig):
    """Every analysis output (and snapshot trajectory) figure ``fig`` reads, from its spec."""
    files = []

    def walk(x):
        if isinstance(x, dict):
            for k, v in x.items():
                if k == "files":
                    files.extend(v.values())
                elif k == "traj":
                    files.append(v)
                else:
                    walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    walk(PLAN.figures[fig])
    return sorted(set(files))


PLOTS_DIR = os.path.join(workflow.basedir, "src", "fiberpipe", "plots")
PLOT_MODULES = {"fig3_10": "snapshots_shear", "fig3_11": "snapshots_shear", "fig3_8": "transient", "fig3_12": "transient",
                "fig3_7": "fig3_6", "fig3_6_spheroid": "fig3_6", "fig3_6_thermal": "fig3_6_spheroid", "fig3_7_spheroid": "fig3_6_spheroid", "figA_2": "figA_1"}


def figure_code(fig):
    """The figure script and the shared plotting code it uses (chapter4.py for Figs. 4.x)."""
    names = {fig, "common", PLOT_MODULES.get(fig, fig)} | ({"chapter4"} if fig.startswith("fig4_") else set())
    return sorted(os.path.join(PLOTS_DIR, f"{n}.py") for n in names)


def figure_spec(wildcards):
    return json.dumps(PLAN.figures[wildcards.fig], sort_keys=True, indent=1) + "\n"
