# fiberpipe workflow: a TINY configuration for tests and the SLURM check (every figure, a few minutes on
# 2 CPU cores). Numbers are not meaningful beyond the checks in tests/test_workflow.py; see config/README.md.
label: tiny
backend: auto
precision: float64
gpu_model: ""
seeds: [1]
scene:
  interaction: {f_rep: 30.0, a_rep: 3.0, f_att: 0.0, a_att: 35.0, cutoff: 1.0}
  neighbour: {skin: 1.5}
  max_overlap: 1.5
timestep: {dt: null, courant: 0.015, dt_max: 5.0e-4}
duration: {t_rest: 0.1, strain_min: 0.5, strain_max: 0.5}
sizing: {box_min_L: 3, n_min: 10}
random_init_max_phi: 0.2
frames: 12
series_points: 200
analysis:
  stress: {start_fraction: 0.4, blocks: 3}
  order: {start_fraction: 0.4, blocks: 3}
  diffusion: {start_fraction: 0.25, max_lag_fraction: 0.5, params: {trace_threshold: 0.3, groups: 5}}
  pairs: {start_fraction: 0.5, blocks: 2, params: {dr: 0.25}}
  hexatic: {start_fraction: 0.5, blocks: 2}
  phase: {start_fraction: 0.5, blocks: 2, params: {dr: 0.25}}
figures:
  fig3_2: {aspect_ratio: 3, volume_fraction: [0.05, 0.3]}
  phases: {aspect_ratio: 3, volume_fraction: [0.1, 0.55], labels: [isotropic, solid]}
  fig3_5:
    grid:
      - {aspect_ratio: 3, volume_fraction: [0.1, 0.55]}
  fig3_6:
    peclet: [1.0e-3, 100]
    panels:
      - {label: "(a)", aspect_ratio: 3, volume_fraction: 0.05, thesis: "r_p = 50, phi = 0.031"}
  fig3_6_spheroid: {}       # its twin with stress: spheroid (the same points, the spheroid's stress model)
  fig3_6_thermal: {thermal_peclet: [1.0e-3, 0.1]}   # its twin with interaction.units: thermal
  fig3_7: {aspect_ratio: 3, volume_fraction: [0.01, 0.05], peclet: [100]}
  fig3_7_spheroid: {}       # its twin with stress: spheroid
  fig3_8:
    aspect_ratio: 3
    volume_fraction: 0.05
    peclet: 100000
    duration: {strain_min: 2, strain_max: 2}
    block_strain: 0.25
    snapshot_strains: [0, 1, 2]
  nematic:
    aspect_ratio: 3
    volume_fraction: [0.45, 0.55]
    peclet: [100]
    rest_init: lattice
    timestep: {dt_max: 2.0e-4}
    shear_duration: {strain_min: 0.5, strain_max: 0.5}
    shear_frames: 6
    snapshots: 3
  figA_1: {aspect_ratio: 3, nL3: 0.27, mass: [0.01, 1.0], sizing: {n_fibers: 80}, timestep: {dt: 2.0e-4}, frames: 12}
  figA_2: {aspect_ratio: 3, nL3: [0.27, 1.5], mass: 0.01, sizing: {n_fibers: 80}, timestep: {dt: 2.0e-4}, frames: 12}
  chapter4:               # 20 fibers of 3 segments, times x 0.001 (t6 = 1.76), mu = 15, A_N = 0 and 50
    scene: {aspect_ratio: 12, segments: 3, bend_angle: 0.6, stiffness: 0.05, n_fibers: 20, volume_fraction: 0.012,
            cutoffs: {friction: 1.32, normal: 2.64}, interaction: {f_rep: 150, a_rep: 5, a_att: 2.1875}, allow_small_box: true}
    dt: 4.0e-4
    time_scale: 0.001
    friction: [15]
    attraction: [0, 50]
    seeds: {never_dried: [1], dried: [1]}
    protocol: {t: [100, 378, 678, 956, 1256, 1756], alpha: 0.9995, beta: 0.9995, ratio: 4, box_every: 0.4}
    never_dried: {rest_from: 1500, t_end: 2000}
    windows:
      never_dried: {stress: [1000, 1500], segregation: [1000, 1500], clusters: [1200, 1500], elastic: [1900, 2000]}
      dried: {stress: [956, 1256], segregation: [956, 1256], clusters: [956, 1256], elastic: [1656, 1756]}
    frame_every: 25
    series_every: 0.5
    block: {stress: 50, segregation: 50, clusters: 50, elastic: 25}
    major_fraction: 0.8
    transient_friction: 15
    snapshots: {cases: [[15, 50]], never_dried_time: 1500, dried_times: [t1, t3, t5]}
resources:
  simulate: {min_runtime: 5, mem_mb: 500}
  analyze: {runtime: 10, mem_mb: 1000}
  figure: {runtime: 10, mem_mb: 1000}
