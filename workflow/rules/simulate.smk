# Simulations: one per row of the plan's simulations.tsv (a scene and a seed), named by its parameters plus a hash of
# the full scene. Where the config
# asks for batches (`batch: {max_replicas, max_fibers}`), simulations that differ only in seed and Pe run as the
# replicas of one `fiberpipe simulate` (one GPU job); each member's trajectory is then linked to its own name, so
# analyses, figures and reuse by name are the same either way.


rule scene:
    """Write the scene YAML of one simulation (the hash in its name changes with any scene value)."""
    output:
        f"{RESULTS}/sims/{{sim}}/scene.yaml",
    params:
        text=lambda wildcards: scene_yaml(sim_row(wildcards)["scene"]),
    log:
        f"{RESULTS}/logs/scene/{{sim}}.log",
    localrule: True
    conda:
        "../envs/fiberpipe.yaml"
    shell:  # printf, not a script: a Python process with Snakemake's preamble costs ~0.25 s, x 108 in the default
        "printf '%s' {params.text:q} > {output} && echo 'wrote {output}' > {log}"


rule simulate:
    """fiberpipe simulate; progress lines go to the log. --resume continues after a killed job."""
    input:
        scene=f"{RESULTS}/sims/{{sim}}/scene.yaml",
        init=sim_init,
    output:
        traj=f"{RESULTS}/sims/{{sim}}/traj.nc",
    wildcard_constraints:
        sim=names_regex(TABLES.unbatched()),
    log:
        f"{RESULTS}/logs/simulate/{{sim}}.log",
    params:
        backend=lambda wildcards: sim_row(wildcards)["backend"],
    threads: 1
    conda:
        "../envs/fiberpipe.yaml"
    resources:
        runtime=lambda wildcards, attempt: runtime_minutes(sim_row(wildcards)["seconds"], attempt),
        mem_mb=lambda wildcards, attempt: memory_mb(sim_row(wildcards)["n_fibers"], attempt),
        cpus_per_task=1,
        **sim_gpu_resources(sim_row),
    shell:
        "OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} "
        "fiberpipe simulate {input.scene} -o {output.traj} --backend {params.backend} --resume > {log} 2>&1"


rule batch_scene:
    """The scene of a batch: its members' scene with one seed and one Pe per replica."""
    output:
        f"{RESULTS}/batches/{{batch}}/scene.yaml",
    params:
        text=lambda wildcards: scene_yaml(TABLES.batches[wildcards.batch]["scene"]),
    log:
        f"{RESULTS}/logs/batch_scene/{{batch}}.log",
    localrule: True
    conda:
        "../envs/fiberpipe.yaml"
    shell:  # printf, not a script: a Python process with Snakemake's preamble costs ~0.25 s, x 108 in the default
        "printf '%s' {params.text:q} > {output} && echo 'wrote {output}' > {log}"


rule simulate_batch:
    """One fiberpipe simulate for all members of a batch (replica r writes traj_r{r:03d}.nc); the marker is
    written only when every member is complete, and --resume continues a killed batch from its checkpoint."""
    input:
        scene=f"{RESULTS}/batches/{{batch}}/scene.yaml",
    output:
        done=f"{RESULTS}/batches/{{batch}}/done",
    log:
        f"{RESULTS}/logs/simulate_batch/{{batch}}.log",
    params:
        traj=lambda wildcards: TABLES.batches[wildcards.batch]["traj"],
        backend=lambda wildcards: TABLES.batches[wildcards.batch]["backend"],
    threads: 1
    conda:
        "../envs/fiberpipe.yaml"
    resources:
        runtime=lambda wildcards, attempt: runtime_minutes(TABLES.batches[wildcards.batch]["seconds"], attempt),
        mem_mb=lambda wildcards, attempt: memory_mb(TABLES.batches[wildcards.batch]["n_fibers"], attempt),
        cpus_per_task=1,
        **sim_gpu_resources(lambda wildcards: TABLES.batches[wildcards.batch]),
    shell:
        "OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} "
        "fiberpipe simulate {input.scene} -o {params.traj} --backend {params.backend} --resume > {log} 2>&1 "
        "&& touch {output.done}"


rule batch_member:
    """A member's trajectory under its own name: a hard link to its batch's replica file (a copy across devices)."""
    input:
        done=lambda wildcards: f"{RESULTS}/batches/{sim_row(wildcards)['batch']}/done",
    output:
        traj=f"{RESULTS}/sims/{{sim}}/traj.nc",
    wildcard_constraints:
        sim=names_regex(TABLES.batched()),
    params:
        member=lambda wildcards: TABLES.member_file(wildcards.sim),
    log:
        f"{RESULTS}/logs/batch_member/{{sim}}.log",
    localrule: True
    conda:
        "../envs/fiberpipe.yaml"
    shell:
        "(ln -f {params.member} {output.traj} || cp {params.member} {output.traj}) > {log} 2>&1"
