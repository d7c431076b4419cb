# fiberpipe workflow (chapters 3, 4, appendix A): the DEFAULT configuration, scaled down so that `snakemake --cores 2`
# finishes within 30 minutes on 2 CPU cores (measured 22 min 16 s, config/README.md). Every figure states this scale.
# The thesis's own parameters are in config/thesis.yaml; what each key means is in config/README.md.
# Checked against workflow/schemas/config.schema.yaml when the workflow starts.

label: default
backend: auto             # auto (the compiled CPU engine where it applies, else numpy) | numpy | cpu | cupy (SLURM jobs ask for a GPU)
precision: float64
gpu_model: ""             # optional SLURM gpu_model for simulate jobs (cupy only), e.g. "a100"
seeds: [1]                # one simulation per seed and point (a figure may set its own: Figs. 3.6, 3.7); error bars
                          # from block averages, over seeds where a point has several

# Keys merged into every scene (see src/fiberpipe/scene.py): the thesis's repulsion (Sec. 3.2.1: f_rep = 150,
# a_rep = 20, cutoff 0.66 b). With AB2 it needs dt* <= 3e-6 at rest (r_p = 5); `integrator: auto` gives each point
# the stiff-contact `split` step where it was measured against AB2 (inertialess, Pe <= 1: dt* 10-40x AB2's) and AB2
# elsewhere (docs/speed_accuracy.md, "The split integrator"). max_overlap 1.5 b: a guard against runaways (the runs on
# this law overlap by at most 0.40 b, at Pe = 1e-2 where it is weakest against k_B T; appendix A's soft law 0.77 b).
scene:
  interaction: {f_rep: 150.0, a_rep: 20.0, f_att: 0.0, a_att: 35.0, cutoff: 0.66}
  neighbour: {skin: 1.5}
  max_overlap: 1.5
  integrator: auto

# rule auto: each point at half its integrator's measured stability law, AB2 also within its 1 % accuracy bound
# (fiberpipe.step_laws.planned_dt), capped at dt_max. `dt: <value>` fixes it instead (kept where it is inside the
# law); without `rule`, dt* = courant / (a_rep^2 r_p^2 D_R*). A figure may override any of these keys with its own
# `timestep:` mapping.
timestep:
  rule: auto
  tolerance: 0.01
  courant: 0.015
  dt_max: 5.0e-4

# Scenes at rest (or Pe < 1e-2) run to t* = t_rest (units 1/D_R); sheared scenes to the strain Pe t_rest
# (the same time in units of 1/D_R), at least strain_min when Pe >= 1, at most strain_max
# (units 1/shear rate, so t* = strain). Figures may override with their own `duration:`.
duration: {t_rest: 0.6, strain_min: 1.5, strain_max: 3.0}

# N from the smallest box that is >= box_min_L fiber lengths (and fits the neighbour reach); at least n_min.
sizing: {box_min_L: 3, n_min: 20}
random_init_max_phi: 0.2  # init "auto": random sequential addition up to this phi, aligned lattice above
frames: 40                # frames per simulation (figures may override; shared scenes must agree)
series_points: 1000       # in-run series entries (stress, S) per simulation

# `fiberpipe analyze KIND` parameters. Block statistics run from start_fraction x t_end to the end in
# `blocks` blocks (thesis: from t* = 40 in blocks of 10 up to t* = 100, i.e. 0.4 and 6); `params` are
# passed on as --name value (see `fiberpipe analyze --help`). Changing them re-runs analyses and figures only.
analysis:
  stress: {start_fraction: 0.4, blocks: 6}
  order: {start_fraction: 0.4, blocks: 6}
  diffusion: {start_fraction: 0.33, max_lag_fraction: 0.5, params: {trace_threshold: 0.3, groups: 10}}
  pairs: {start_fraction: 0.75, blocks: 3, params: {dr: 0.2}}
  hexatic: {start_fraction: 0.75, blocks: 3}
  phase: {start_fraction: 0.75, blocks: 3, params: {dr: 0.2}}

figures:
  fig3_2:                 # D_T*, D_R* vs phi (thesis: r_p = 5, lattice start, box >= 5 L)
    aspect_ratio: 5       # random start up to phi = 0.2 (isotropic from t = 0), lattice above
    volume_fraction: [0.02, 0.05, 0.1, 0.15, 0.3, 0.4]
  phases:                 # Figs. 3.3 and 3.4: the four phases at r_p = 5 (thesis phi)
    aspect_ratio: 5
    volume_fraction: [0.15, 0.45, 0.52, 0.7]
    labels: [isotropic, nematic, smectic, solid]
    # The solid starts its layers on a triangular lattice (the aligned lattice of the others would need far longer
    # than t* = 0.6 to order them hexagonally); the same law as every other point.
    point_overrides: &solid
      - {volume_fraction: 0.7, init: hexagonal}
  fig3_5:                 # phase map; the thesis spans 2 <= r_p <= 30
    grid:
      - {aspect_ratio: 3, reduced_volume_fraction: [0.2, 0.45, 0.6, 0.68]}
      - {aspect_ratio: 5, volume_fraction: [0.15, 0.3, 0.4, 0.45, 0.52, 0.7], point_overrides: *solid}
  fig3_6:                 # thesis: (r_p, phi) = (50, 0.031) and (14, 0.044), 1e-4 <= Pe <= 1e5
    # At 1e-2 <= Pe < 1 t_s = 1/shear rate and the thesis's repulsion (150 F_s, Eq. 3.7) is only 0.1-2.6 k_B T / b; its
    # steep range keeps the fibers apart (largest overlap 0.3-0.4 b; the softer law of earlier defaults ran away there)
    peclet: [1.0e-3, 3.0e-3, 1.0e-2, 3.0e-2, 0.1, 1, 10, 100, 1000, 10000]
    # Sheared runs to a strain of 20 (Pe >= 100; Pe = 10: 6), about one Jeffery period at r_p = 4 (19.8) and half of
    # one at r_p = 8 (36): <S> and eta_r near their aligned state rather than in the start-up transient of strain 3.
    # Costs 3.4 min of the 2 cores (workflow/scripts/plan_cost.py); the thesis ran to strain 100.
    duration: {strain_max: 20}
    # Three seeds (the thesis's "averaged over 3 runs"; its twins and Fig. 3.7's shared phi = 0.044 points run them
    # too): intervals over seeds, not only one seed's blocks. Costs 5 min 17 s more for Figs. 3.6, 3.7 and their
    # twins (measured: 2 min 56 s with one seed, 8 min 13 s with three)
    seeds: [1, 2, 3]
    panels:
      - {label: "(a)", aspect_ratio: 8, volume_fraction: 0.031, thesis: "r_p = 50, phi = 0.031"}
      - {label: "(b)", aspect_ratio: 4, volume_fraction: 0.044, thesis: "r_p = 14, phi = 0.044"}
  fig3_6_spheroid: {}     # the twin of fig3_6 with stress: spheroid (its spec; docs/simulator.md "Particle stress")
  fig3_6_thermal:         # its twin with interaction.units: thermal beside the thesis's law (docs/thesis_comparison.md, Region I)
    thermal_peclet: [1.0e-3, 3.0e-3, 1.0e-2, 0.1, 1]   # the repulsion held in k_B T / b across the time-unit switch
  fig3_7:                 # thesis: r_p = 14, 3e-4 <= phi <= 0.093, Pe = 1, 10, 100
    aspect_ratio: 4
    volume_fraction: [3.0e-4, 3.0e-3, 0.01, 0.044, 0.093]
    peclet: [1, 10, 100]
    duration: {strain_max: 20}   # as fig3_6 (its phi = 0.044 runs are fig3_6's panel (b))
    seeds: [1, 2, 3]             # as fig3_6
  fig3_7_spheroid: {}     # the twin of fig3_7 with stress: spheroid (its spec)
  fig3_8:                 # thesis: r_p = 14, phi = 0.044, Pe = 1e5, strain 100 (Jeffery period 62)
    aspect_ratio: 4       # Jeffery period 2 pi (r_e + 1/r_e) = 19.8 at r_p = 4
    volume_fraction: 0.044
    peclet: 100000
    duration: {strain_min: 20, strain_max: 20}
    frames: 40
    block_strain: 1.0
    snapshot_strains: [0, 2.5, 5, 10, 20]
  nematic:                # Figs. 3.9-3.12: thesis r_p = 10, phi = 0.30 and 0.46, Pe = 0.1, 1, 10
    aspect_ratio: 5
    volume_fraction: [0.3, 0.45]
    peclet: [1, 10, 100]  # thesis: 0.1, 1, 10; Pe = 0.1 needs 10x more steps per unit strain
    rest_init: lattice
    timestep: {dt_max: 2.0e-4}   # dense and sheared: not probed beyond 2e-4 here
    # split at every Pe: the sheared runs continue from the split rest state, whose contacts overlap more than AB2
    # takes (AB2 at Pe = 100 from it: runaway overlap at its 2nd step, measured); Pe = 10, 100 are outside the range
    # where split was measured against AB2 (the run log warns; the captions say so)
    integrator: split
    # sheared to Pe x 0.6, at least 2 and at most 10: Pe = 1 to 2 (100,020 split steps at phi = 0.45), Pe = 10 to 6,
    # Pe = 100 to 10 (0.4 min of the two cores more than a strain of 2 for all, workflow/scripts/plan_cost.py)
    shear_duration: {strain_min: 2.0, strain_max: 10.0}
    shear_frames: 30
    snapshots: 5
  # Appendix A (inertial model, scene key `mass`). Thesis: r_p = 10, N = 3200, t* = 20; here r_p = 5, N = 300,
  # t* = 2 with a fixed dt = 2e-4 on AB2 (the inertial update has no split form). The fits then span lags <= 0.67 t_s,
  # so inertia biases D* from m* ~ 1e-2 on (the thesis's t* = 20 moves that up for D_T*). These dilute runs keep the
  # softer law f_rep = 30, a_rep = 3, cutoff 1 b (stable with AB2 at 2e-4): with the thesis's law AB2 needs
  # dt* = 8e-7 (250x the steps; 20 min of the default's time for the four m* = 0 references alone), and the
  # diffusivities of these dilute suspensions barely depend on the contact law (docs/thesis_comparison.md: the two
  # laws agree within their intervals at phi <= 0.15).
  figA_1:                 # D_T*, D_R* vs m* (thesis: 1e-6 <= m* <= 1e2 at nL^3 = 0.27)
    aspect_ratio: 5
    nL3: 0.27
    mass: [1.0e-3, 1.0e-2, 3.0e-2, 0.1, 1.0]
    sizing: {n_fibers: 300}
    interaction: {f_rep: 30.0, a_rep: 3.0, cutoff: 1.0}
    integrator: ab2
    timestep: {dt: 2.0e-4}
    duration: {t_rest: 2.0}
    frames: 50
  figA_2:                 # D_T*, D_R* vs nL^3 (thesis: m* = 1e-4, 0.1 <= nL^3 <= 75); m* = 1e-2: the thesis's limit
    aspect_ratio: 5       # random addition holds phi <= 0.2 (nL^3 <= 5.6) at r_p = 5
    nL3: [0.27, 1, 2.5, 5]
    mass: 1.0e-2
    sizing: {n_fibers: 300}
    interaction: {f_rep: 30.0, a_rep: 3.0, cutoff: 1.0}
    integrator: ab2
    timestep: {dt: 2.0e-4}
    duration: {t_rest: 2.0}
    frames: 50
  # Figs. 4.3-4.10 share one entry: linked fibers never dried (ND) or dried and rehydrated (DR), sheared, then at
  # rest. Thesis (config/thesis.yaml): 1280 fibers, r_p = 75, 5 segments, Phi_min = 0.003, dt* = 1e-4, t* to 2000
  # (ND) and t6 = 1756 (DR), mu = 0-15, A_N = 0-50. Here (about 7 minutes on 2 cores): 48 fibers of 4 segments,
  # r_p = 20, Phi_min = 0.01 (nL^3 = 5 at Phi_min; thesis 21), every time x 0.004 (t6 = 7.0; drying and
  # rehydration rates alpha^(1/0.004)), box changes every 0.4 thesis units (4 thesis Phi steps at once), and
  # Eq. 4.4 with every length x 4 (a_rep = 20/4, a_att = 35/16, cutoffs x 4; forces and A_N as in the thesis) at
  # dt* = 2e-4. Measured (config/README.md): with the thesis's law at r_ps = 5, or with this law at dt* = 4e-4 or at
  # Phi_min = 0.02, the dense attractive runs grow an unstable mode (velocities x1.3 per step) and stop with a
  # runaway overlap.
  chapter4:
    scene:
      aspect_ratio: 20
      segments: 4
      bend_angle: 0.6
      stiffness: 0.05
      n_fibers: 48
      volume_fraction: 0.01
      cutoffs: {friction: 1.32, normal: 2.64}
      interaction: {f_rep: 150, a_rep: 5, a_att: 2.1875}
      allow_small_box: true       # box 1.35 L at Phi_max, 2.1 L at Phi_min (thesis: >= 2.3 L at Phi_max)
    dt: 1.0e-4                    # 2e-4 ran away (runaway overlap early in rehydration, mu = 0, A_N = 50) at times x 0.02 and 0.05
    time_scale: 0.01              # every thesis time x 0.01: 3 strain units between rehydration and t5 (thesis 300)
    friction: [0, 15]             # thesis: 0, 5, 10, 15
    attraction: [0, 50]           # thesis: 0 ... 50
    seeds: {never_dried: [1, 2, 3], dried: [1, 2, 3, 4, 5]}   # the thesis's 3 and 5: error bars over seeds
    protocol: {t: [100, 378, 678, 956, 1256, 1756], alpha: 0.9995, beta: 0.9995, ratio: 4, box_every: 0.4}
    never_dried: {rest_from: 1500, t_end: 2000}
    windows:                      # Sec. 4.3, thesis units
      never_dried: {stress: [1000, 1500], segregation: [1000, 1500], clusters: [1200, 1500], elastic: [1900, 2000]}
      dried: {stress: [956, 1256], segregation: [956, 1256], clusters: [956, 1256], elastic: [1656, 1756]}
    frame_every: 12.5             # thesis: snapshots every 25
    series_every: 0.5             # stress every 0.5 (Sec. 4.2.4)
    block: {stress: 10, segregation: 25, clusters: 25, elastic: 25}   # Fig. 4.3: blocks of 10
    major_fraction: 0.8           # Fig. 4.9: clusters of at least 80 % of the fibers
    transient_friction: 15        # Fig. 4.3: mu = 15
    snapshots: {cases: [[0, 0], [0, 50], [15, 0], [15, 50]], never_dried_time: 1500, dried_times: [t1, t3, t4, t5]}

# Resources of the jobs (SLURM profile: workflow/profiles/slurm). Simulation wall time: min_runtime + 2 x the
# estimate of fiberpipe.cost (measured step times per backend and card; workflow/scripts/plan_cost.py prints it).
resources:
  simulate: {min_runtime: 10, mem_mb: 1000}
  analyze: {runtime: 30, mem_mb: 2000}
  figure: {runtime: 15, mem_mb: 2000}
