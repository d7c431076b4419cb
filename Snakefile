# fiberpipe: the figures of Chen (2020) from simulations of Brownian rigid spherocylinders (chapter 3) and of
# non-Brownian linked spherocylinders, never dried or dried and rehydrated (chapter 4).
#
#   snakemake --cores 2                                  # default config (config/config.yaml); cost: workflow/scripts/plan_cost.py
#   snakemake --cores 2 --configfile config/tiny.yaml    # a few minutes (tests, SLURM check)
#   snakemake --configfile config/thesis.yaml --workflow-profile workflow/profiles/slurm   # thesis scale, GPU
#   snakemake --report results/report.html               # HTML report with every figure
#   snakemake --cores 2 speed_accuracy                   # dt sweeps: error against cost (docs/speed_accuracy.md)
#   snakemake --cores 2 speed_accuracy_split             # the split integrator's sweeps beside AB2's (same doc)
#
# Layout after the Snakemake workflow template; see docs/workflow.md.
from snakemake.utils import min_version

min_version("8.0")


include: "workflow/rules/common.smk"
include: "workflow/rules/simulate.smk"
include: "workflow/rules/analyze.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/speed_accuracy.smk"


report: "workflow/report/workflow.rst"


rule all:
    input:
        ALL_FIGURES,
    default_target: True
