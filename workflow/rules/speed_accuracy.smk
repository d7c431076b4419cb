# Speed against accuracy (docs/speed_accuracy.md): `snakemake --cores 2 speed_accuracy`. Not part of `all`:
# the sweeps cost ~15 CPU minutes and measure the method rather than reproduce a thesis figure.

SPEED_ACCURACY_SCENES = ["jeffery", "diffusion", "rheology_pe1", "rheology_pe1000", "solid", "flexible"]


rule speed_accuracy_sweep:
    """One reference scene over its dt ladder: error against cost, failures recorded (fiberpipe speed-accuracy)."""
    output:
        f"{RESULTS}/speed_accuracy/{{scene}}.nc",
    log:
        f"{RESULTS}/logs/speed_accuracy/{{scene}}.log",
    wildcard_constraints:
        scene="|".join(SPEED_ACCURACY_SCENES),
    threads: 1
    conda:
        "../envs/fiberpipe.yaml"
    shell:
        "fiberpipe speed-accuracy {wildcards.scene} -o {output} > {log} 2>&1"


rule speed_accuracy_chart:
    """Error against wall time per scene and observable, Pareto front and the thesis's dt* = 1e-6 marked."""
    input:
        expand(f"{RESULTS}/speed_accuracy/{{scene}}.nc", scene=SPEED_ACCURACY_SCENES),
    output:
        f"{RESULTS}/speed_accuracy/speed_accuracy.png",
    log:
        f"{RESULTS}/logs/speed_accuracy/chart.log",
    conda:
        "../envs/fiberpipe.yaml"
    shell:
        "python -m fiberpipe.plots.speed_accuracy {output} {input} > {log} 2>&1"


rule speed_accuracy:
    """Target: every speed-accuracy sweep and its chart."""
    input:
        f"{RESULTS}/speed_accuracy/speed_accuracy.png",


# The split integrator beside AB2 (docs/speed_accuracy.md, "The split integrator"): the scenes of
# speed_accuracy.SPLIT_DTS, both integrators on the compiled CPU engine (same per-step cost basis), each over its
# own ladder; `snakemake --cores 2 speed_accuracy_split` (~3 CPU minutes). Committed copies: docs/speed_accuracy_split/.
SPLIT_SWEEP_SCENES = ["diffusion", "rheology_pe1", "solid"]


rule speed_accuracy_split_sweep:
    """One scene over its ladder with one integrator on the cpu backend (fiberpipe speed-accuracy --integrator)."""
    output:
        f"{RESULTS}/speed_accuracy_split/sa_{{scene}}_cpu_{{integrator}}.nc",
    log:
        f"{RESULTS}/logs/speed_accuracy_split/{{scene}}_{{integrator}}.log",
    wildcard_constraints:
        scene="|".join(SPLIT_SWEEP_SCENES),
        integrator="ab2|split",
    threads: 1
    conda:
        "../envs/fiberpipe.yaml"
    shell:
        "OMP_NUM_THREADS=1 fiberpipe speed-accuracy {wildcards.scene} --backend cpu --integrator {wildcards.integrator}"
        " -o {output} > {log} 2>&1"


rule speed_accuracy_split:
    """Target: the chart of AB2 and split sweeps, each split run measured against the AB2 reference."""
    input:
        expand(f"{RESULTS}/speed_accuracy_split/sa_{{scene}}_cpu_{{integrator}}.nc", scene=SPLIT_SWEEP_SCENES,
               integrator=["ab2", "split"]),
    output:
        f"{RESULTS}/speed_accuracy_split/speed_accuracy_split.png",
    log:
        f"{RESULTS}/logs/speed_accuracy_split/chart.log",
    conda:
        "../envs/fiberpipe.yaml"
    shell:
        "python -m fiberpipe.plots.speed_accuracy {output} {input} > {log} 2>&1"
