# Shared set-up: the config (validated), the plan written as tables and read back (TABLES), helpers for the rules.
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
                   f" '{config.get('label')}'; ~22 min on 2 cores, config/README.md)")


validate(config, "../schemas/config.schema.yaml")

sys.path.insert(0, os.path.join(workflow.basedir, "workflow", "scripts"))
import fiberplan  # noqa: E402
import plan_tables  # noqa: E402
from fiberpipe.cost import runtime_request_minutes  # noqa: E402
from fiberpipe.plots import figure_modules, module_files  # noqa: E402

RESULTS = config.get("results", "results")
PLAN_DIR = f"{RESULTS}/plan"
# The plan (workflow/scripts/fiberplan.py) is written as tables (plan_tables.py: simulations, batches, points,
# analyses, figures, figure inputs, each figure's points); the rules below read only those tables.
_plan = fiberplan.build(config, RESULTS)
for _w in dict.fromkeys(_plan.warnings):
    logger.warning(f"fiberpipe plan: {_w}")
plan_tables.write(_plan, PLAN_DIR, figure_modules(), config.get("card") or None)
del _plan
TABLES = plan_tables.read(PLAN_DIR)
FIGURE_IDS = list(TABLES.figures)
ALL_FIGURES = [f"{RESULTS}/figures/{f}.{ext}" for f in FIGURE_IDS for ext in ("png", "pdf", "csv")]


wildcard_constraints:
    sim=r"[A-Za-z0-9_.\-]+",
    batch=r"batch_[A-Za-z0-9_.\-]+",
    point=r"[A-Za-z0-9_.\-]+",
    kind="|".join(fiberplan.KINDS),
    fig="|".join(FIGURE_IDS) if FIGURE_IDS else "none",


def scene_yaml(scene: dict) -> str:
    """A scene as the YAML text of fiberpipe simulate's input."""
    import yaml

    return yaml.safe_dump(scene, sort_keys=True)


def sim_row(wildcards):
    return TABLES.simulations[wildcards.sim]


def sim_init(wildcards):
    """The parent trajectory of a scene that starts from another run's last frame (else nothing)."""
    parent = sim_row(wildcards)["parent"]
    return [TABLES.simulations[parent]["traj"]] if parent else []


def runtime_minutes(estimate_s, attempt):
    """Minutes of wall time for the plan-time estimate (fiberpipe.cost, the same as workflow/scripts/plan_cost.py):
    fiberpipe.cost.runtime_request_minutes, at most resources.simulate.max_runtime."""
    res = config["resources"]["simulate"]
    return runtime_request_minutes(estimate_s, attempt, res["min_runtime"], res.get("max_runtime"))


def memory_mb(n_fibers, attempt):
    """MB of memory: frames of positions, orientations, quaternions buffered by the writer, plus numpy arrays."""
    return int(config["resources"]["simulate"]["mem_mb"] + n_fibers * 0.05) * attempt


def names_regex(names):
    """A wildcard constraint that matches exactly these names (none: a pattern that matches nothing)."""
    import re

    names = sorted(names)
    return "|".join(re.escape(n) for n in names) if names else "(?!x)x"


def sim_gpu_resources(row_of):
    """SLURM GPU request of the simulate jobs, each read from its table row ``row_of(wildcards)``. One GPU (and its
    model) for a job on the cupy backend, none for the others (e.g. chapter 4 on the CPU engine in a cupy config);
    no request at all where no simulation of the plan runs on cupy."""
    if not any(r["backend"] == "cupy" for r in TABLES.simulations.values()):
        return {}
    res = {"gpu": lambda wildcards: int(row_of(wildcards)["backend"] == "cupy")}
    if config.get("gpu_model"):
        res["gpu_model"] = config["gpu_model"]
    return res


def analysis_row(wildcards):
    return TABLES.analyses[(wildcards.point, wildcards.kind)]


def figure_arguments(fig):
    """The plot module's plain arguments of figure ``fig``: title, scale line and options (figures.tsv)."""
    row = TABLES.figures[fig]
    args = ["--title", row["title"], "--scale", row["scale"]]
    for key, value in row["options"].items():
        args += ["--option", f"{key}={json.dumps(value)}"]
    return shlex.join(args)
