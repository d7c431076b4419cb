# Simulations: one per scene and seed, named by its parameters plus a hash of the full scene.


rule scene:
    """Write the scene YAML of one simulation (the hash in its name changes with any scene value)."""
    output:
        f"{RESULTS}/sims/{{sim}}/scene.yaml",
    params:
        text=sim_scene_yaml,
    log:
        f"{RESULTS}/logs/scene/{{sim}}.log",
    localrule: True
    conda:
        "../envs/fiberpipe.yaml"
    script:
        "../scripts/write_text.py"


rule simulate:
    """fiberpipe simulate; progress lines go to the log. --resume continues after a killed job."""
    input:
        scene=f"{RESULTS}/sims/{{sim}}/scene.yaml",
        init=sim_init,
    output:
        traj=f"{RESULTS}/sims/{{sim}}/traj.nc",
    log:
        f"{RESULTS}/logs/simulate/{{sim}}.log",
    params:
        backend=lambda wildcards: PLAN.sims[wildcards.sim].scene["backend"],  # numpy for the inertial model
    threads: 1
    conda:
        "../envs/fiberpipe.yaml"
    resources:
        runtime=sim_runtime,
        mem_mb=sim_mem,
        cpus_per_task=1,
        **sim_gpu_resources(),
    shell:
        "OMP_NUM_THREADS={threads} OPENBLAS_NUM_THREADS={threads} "
        "fiberpipe simulate {input.scene} -o {output.traj} --backend {params.backend} --resume > {log} 2>&1"
