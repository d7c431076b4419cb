# Snakemake workflow profile for SLURM (snakemake-executor-plugin-slurm >= 2.x):
#   snakemake --workflow-profile workflow/profiles/slurm [--configfile config/thesis.yaml]
# No partition or account is fixed here: give them on the command line where a cluster needs them, e.g.
#   --default-resources slurm_partition=gpu slurm_account=myproject
# Per-rule requests come from the workflow (workflow/rules/*.smk): simulate asks for runtime and mem_mb from
# the scene's size, cpus_per_task=1 and, only with backend: cupy, gpu=1 (plus gpu_model when the config sets
# one); analyze and figure are CPU jobs. scene and batch_scene are local rules (they only write small files).
executor: slurm
jobs: 100
latency-wait: 30
retries: 1                    # a killed simulation resumes from its checkpoint (--resume) with 2x the time
rerun-incomplete: true
printshellcmds: true
# Job status: the plugin's default (sacct) needs SLURM accounting. On a cluster without slurmdbd add
#   --slurm-status-command squeue   (needs MinJobAge >= 120 s in slurm.conf; .ci/slurm/run_slurm_test.sh does so)
default-resources:
  runtime: 30
  mem_mb: 2000
  cpus_per_task: 1
