# fiberpipe chapter-3 workflow at the THESIS's scale with the steps the project has proven instead of the thesis's
# dt* = 1e-6: the thesis's repulsion integrated by the stiff-contact `split` integrator (docs/simulator.md, "Stiff
# contacts") where it was measured against AB2 (at rest and Pe <= 1; AB2 above: `integrator: auto`), every point at
# half its integrator's measured stability law (fiberpipe.step_laws.planned_dt; split's 10-40x AB2's,
# docs/speed_accuracy.md, "The split integrator": within 2 s.e. of AB2 on the measured scenes, not to 1 %; every
# caption says so), float32 on the GPU (the speed-accuracy sweeps show it within 1.2e-4 of float64); appendix A's
# inertial runs on AB2 and chapter 4 on the compiled CPU engine (~4.6x the host-bound GPU backend's rate on one thread, until the linked-fiber
# step runs on the device). Otherwise config/thesis.yaml. Cost (with AB2's beside it):
# python3 workflow/scripts/plan_cost.py --configfile config/thesis_fast.yaml
label: thesis_fast
backend: cupy
precision: float32
gpu_model: ""
batch: {max_replicas: 64, max_fibers: 250000}   # seeds and Pe of a point as replicas of one GPU job (~6 % of a card each)
seeds: [1, 2, 3]          # "averaged over 3 runs that started with different seeds"

scene:                    # Sec. 3.2.1: F_rep* = 150, a = 20/b, no attraction; Sec. 2.x: cutoff 0.66 b
  interaction: {f_rep: 150.0, a_rep: 20.0, f_att: 0.0, a_att: 35.0, cutoff: 0.66}
  neighbour: {skin: 2.0}
  max_overlap: 0.6
  integrator: auto        # split at rest and Pe <= 1, AB2 above (step_laws.automatic_integrator); a figure may set its own

timestep: {rule: auto, tolerance: 0.01, courant: 0.015, dt_max: 1.0e-3}   # each point at half its integrator's measured stability limit (fiberpipe.step_laws.planned_dt; AB2 also within 1 %)
duration: {t_rest: 100, strain_min: 100, strain_max: 100, strain_min_from_pe: 0.01}  # t* = 100 (= strain for Pe >= 1e-2)

sizing: {box_min_L: 5, n_min: 1000}   # diffusivities and nematic runs: box >= 5 L; figures below override
random_init_max_phi: 0.0  # at rest the thesis starts every run on the aligned lattice (Secs. 3.3.1-3.3.2)
frames: 1000              # every 0.1 t*
series_points: 10000      # every 0.01 t* (10^4 steps)

analysis:
  stress: {start_fraction: 0.4, blocks: 6}       # blocks of 10 from t* = 40 (Sec. 3.3.3)
  order: {start_fraction: 0.4, blocks: 6}
  diffusion: {start_fraction: 0.75, max_lag_fraction: 1.0, params: {trace_threshold: 0.3, groups: 10}}  # t' = 0 at t* = 75, lags to 25
  pairs: {start_fraction: 0.9, blocks: 2, params: {dr: 0.1, max_fibers: 4000}}  # last 10 t* (not stated)
  hexatic: {start_fraction: 0.9, blocks: 2}
  phase: {start_fraction: 0.9, blocks: 2, params: {dr: 0.1, max_fibers: 4000}}

figures:
  fig3_2:                 # r_p = 5, lattice, 3610 <= N <= 7688 (box >= 5 L); phi values read off Fig. 3.2
    aspect_ratio: 5
    volume_fraction: [0.01, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
  phases:                 # Fig. 3.3: isotropic 0.15, nematic 0.45, smectic 0.52, solid 0.70
    aspect_ratio: 5
    volume_fraction: [0.15, 0.45, 0.52, 0.7]
    labels: [isotropic, nematic, smectic, solid]
    sizing: {box_min_L: 3, n_min: 1000}
  fig3_5:                 # 2 <= r_p <= 30, 0.001 <= phi* <= 0.8, lattice, box >= 3 L, 1014 <= N <= 24300
    sizing: {box_min_L: 3, n_min: 1000}
    grid:
      - {aspect_ratio: 2, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
      - {aspect_ratio: 3, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
      - {aspect_ratio: 5, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
      - {aspect_ratio: 7, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
      - {aspect_ratio: 10, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
      - {aspect_ratio: 15, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
      - {aspect_ratio: 20, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
      - {aspect_ratio: 30, reduced_volume_fraction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]}
  fig3_6:                 # 3200 fibers, random start, box ~ 3 L, 1e-4 <= Pe <= 1e5
    init: random
    sizing: {box_min_L: 3, n_fibers: 3200}
    peclet: [1.0e-4, 1.0e-3, 1.0e-2, 0.1, 1, 10, 100, 1000, 10000, 100000]
    panels:
      - {label: "(a)", aspect_ratio: 50, volume_fraction: 0.031, thesis: "r_p = 50, phi = 0.031"}
      - {label: "(b)", aspect_ratio: 14, volume_fraction: 0.044, thesis: "r_p = 14, phi = 0.044"}
  fig3_7:                 # 3200 fibers, random start, Pe = 1, 10, 100, 3e-4 <= phi <= 0.093
    init: random
    sizing: {box_min_L: 3, n_fibers: 3200}
    aspect_ratio: 14
    volume_fraction: [3.0e-4, 1.0e-3, 3.0e-3, 0.01, 0.02, 0.044, 0.07, 0.093]
    peclet: [1, 10, 100]
  fig3_8:                 # the Pe = 1e5 run of Fig. 3.6(b): the same scene, simulated once
    init: random
    sizing: {box_min_L: 3, n_fibers: 3200}
    aspect_ratio: 14
    volume_fraction: 0.044
    peclet: 100000
    block_strain: 1.0
    snapshot_strains: [0, 15, 30, 45, 100]   # (b)-(f); the thesis's strains are marked on its figure only
  nematic:                # Figs. 3.9-3.12: r_p = 10, phi = 0.30 (N = 11094) and 0.46 (N = 9680), box >= 5 L
    aspect_ratio: 10
    volume_fraction: [0.3, 0.46]
    peclet: [0.1, 1, 10]
    rest_init: lattice
    sizing: {box_min_L: 5, n_min: 1000}
    shear_duration: {t_rest: 100, strain_min: 500, strain_max: 500, strain_min_from_pe: 0.01}   # not stated; Fig. 3.12 shows periods of ~280
    shear_frames: 500
    snapshots: 5
    block_strain: 1.0
    integrator: split     # at every Pe: the sheared runs continue from the split rest state (AB2 from such a state ran
                          # away at its 2nd step at the default's scale); Pe = 10 is outside split's measured range
  # Appendix A: random starts, N = 3200, t* = 20 (Sec. A.3). The inertial model runs on the cupy backend like
  # any rigid scene (its kernels have not run on a card yet: docs/gpu.md). The appendix's law also had attraction (F_att = 100, a_att = 35),
  # which the shared `scene` above does not; its dt grew with m* (1e-7 ... 1e-2), here one dt (the exact
  # per-axis update has no inertial stability limit).
  figA_1:                 # box 500 b: nL^3 = 0.205 with L = 2 r_p b (the text's 0.27 counts the caps, L + 2 b)
    integrator: ab2       # the inertial model's own exact update (split is inertialess only)
    aspect_ratio: 10
    nL3: 0.27
    mass: [1.0e-6, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2, 0.1, 1.0, 10.0, 100.0]
    init: random
    sizing: {n_fibers: 3200}
    timestep: {dt: 5.0e-6}
    duration: {t_rest: 20}
    frames: 2000
  figA_2:                 # m* = 1e-4, dt* = 5e-6; the thesis's 0.1 <= nL^3 <= 75 (values not stated). Random
    integrator: ab2
    aspect_ratio: 10      # addition jams near phi ~ 0.15 at r_p = 10 (nL^3 ~ 18): the densest points need overlaps
    nL3: [0.1, 0.27, 1, 3, 10]
    mass: 1.0e-4
    init: random
    sizing: {n_fibers: 3200}
    timestep: {dt: 5.0e-6}
    duration: {t_rest: 20}
    frames: 2000
  # Figs. 4.3-4.10 (one entry; Secs. 4.2.3-4.3): 1280 fibers, r_p = 75, 5 segments, theta_eq = 0.6, S_eff = 0.05,
  # Phi_min = 0.003 (box 588 b = 3.9 L; 370 b = 2.5 L at Phi_max), dt* = 1e-4, ND sheared to 1500 and at rest to 2000,
  # DR t1..t6 = 100, 378, 678, 956, 1256, 1756, 3 ND and 5 DR seeds. One run is 2e7 steps: GPU backend (numpy
  # takes ~3.5 days per run, docs/flexible.md); the compiled CPU engine runs it at ~4.6x the host-bound GPU backend's rate on one thread
  # (docs/benchmarks.md), so each run is a CPU job until the linked-fiber step runs on the device.
  chapter4:
    backend: cpu
    scene:
      aspect_ratio: 75
      segments: 5
      bend_angle: 0.6
      twist_angle: 0.0
      stiffness: 0.05
      n_fibers: 1280
      volume_fraction: 0.003
      cutoffs: {friction: 0.33, normal: 0.66}
      # the thesis code's overlap cap (h frozen below g = 1.85 b) and no stop at an overlap: without them a run of
      # this scene at dt* = 1e-4 ends in a runaway overlap at strain ~2 (docs/flexible.md, "Overlap cap")
      interaction: {f_rep: 150, a_rep: 20, a_att: 35, overlap_cap: 1.85}
      max_overlap: 2.0
    dt: 1.0e-4
    time_scale: 1
    friction: [0, 5, 10, 15]
    attraction: [0, 9, 20, 30, 40, 50]   # 0 <= A_N <= 50; the grid is not stated, the text names 9, 20, 30 and 50
    seeds: {never_dried: [1, 2, 3], dried: [1, 2, 3, 4, 5]}
    protocol: {t: [100, 378, 678, 956, 1256, 1756], alpha: 0.9995, beta: 0.9995, ratio: 4, box_every: 0.1}
    never_dried: {rest_from: 1500, t_end: 2000}
    windows:
      never_dried: {stress: [1000, 1500], segregation: [1000, 1500], clusters: [1200, 1500], elastic: [1900, 2000]}
      dried: {stress: [956, 1256], segregation: [956, 1256], clusters: [956, 1256], elastic: [1656, 1756]}
    frame_every: 25           # cluster snapshots every 25 (Sec. 4.3)
    series_every: 0.5         # stress averaged every 0.5 (Sec. 4.2.4)
    block: {stress: 10, segregation: 25, clusters: 25, elastic: 25}   # Fig. 4.3: blocks of 10
    major_fraction: 0.8
    transient_friction: 15
    snapshots: {cases: [[0, 0], [0, 50], [15, 0], [15, 50]], never_dried_time: 1500, dried_times: [t1, t3, t4, t5]}

resources:                # one GPU per simulation; a rough rate for the runtime request (minutes)
  simulate: {min_runtime: 60, mem_mb: 8000}
  # add max_runtime: <your partition's wall-time limit, minutes>; plan_cost.py then names the jobs that resume past it
  analyze: {runtime: 240, mem_mb: 16000}
  figure: {runtime: 30, mem_mb: 4000}
