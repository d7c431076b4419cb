# Analyses: `fiberpipe analyze KIND` over every seed of a point, one per row of the plan's analyses.tsv. They read
# trajectories and never write them; their parameters (config `analysis`, the table's `args`) are rule params, so
# changing one re-runs only analyses and figures.


rule analyze:
    input:
        lambda wildcards: analysis_row(wildcards)["trajs"],
    output:
        f"{RESULTS}/analysis/{{point}}/{{kind}}.nc",
    log:
        f"{RESULTS}/logs/analyze/{{point}}_{{kind}}.log",
    params:
        args=lambda wildcards: analysis_row(wildcards)["args"],
    threads: 1
    conda:
        "../envs/fiberpipe.yaml"
    resources:
        runtime=config["resources"]["analyze"]["runtime"],
        mem_mb=config["resources"]["analyze"]["mem_mb"],
        cpus_per_task=1,
    shell:
        "OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} "
        "fiberpipe analyze {wildcards.kind} {input} -o {output} {params.args} > {log} 2>&1"
