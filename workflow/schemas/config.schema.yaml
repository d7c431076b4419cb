$schema: "https://json-schema.org/draft/2020-12/schema"
title: fiberpipe chapter-3 workflow configuration
description: >
  Checked by snakemake.utils.validate when the workflow starts (workflow/rules/common.smk); see
  config/README.md for the meaning of every key. Unknown keys are refused so that a typo fails with its name.
type: object
additionalProperties: false
required: [label, backend, precision, seeds, scene, timestep, duration, sizing, random_init_max_phi, frames,
           series_points, analysis, figures, resources]

$defs:
  positive: {type: number, exclusiveMinimum: 0}
  fraction: {type: number, minimum: 0, maximum: 1}
  aspect_ratio: {type: number, exclusiveMinimum: 1.5}
  phi: {type: number, exclusiveMinimum: 0, maximum: 0.9069}
  phi_list: {type: array, minItems: 1, items: {$ref: "#/$defs/phi"}}
  peclet: {type: number, minimum: 0}
  peclet_list: {type: array, minItems: 1, items: {$ref: "#/$defs/peclet"}}
  init: {type: string, enum: [auto, random, lattice, hexagonal]}
  nL3: {type: number, exclusiveMinimum: 0, maximum: 200, description: "number density n L^3 (Eq. 2.122, L = 2 r_p b)"}
  mass: {type: number, exclusiveMinimum: 0, maximum: 1.0e+6, description: "reduced mass m* of Eq. A.8 (inertial model)"}
  duration:
    type: object
    additionalProperties: false
    properties:
      t_rest: {$ref: "#/$defs/positive", description: "t* of scenes at rest or with Pe < 1e-2 (units 1/D_R)"}
      strain_min: {$ref: "#/$defs/positive", description: "smallest strain of a scene with Pe >= 1"}
      strain_max: {$ref: "#/$defs/positive", description: "largest strain of a sheared scene"}
      strain_min_from_pe: {type: number, minimum: 0.01, description: "strain_min applies from this Pe on (default 1)"}
  timestep:
    type: object
    additionalProperties: false
    properties:
      rule: {type: string, enum: [fixed, auto], description: "auto: dt of each point from the measured stability law and the accuracy tolerance (fiberpipe.step_laws.planned_dt); fixed (default): dt, or the courant rule"}
      tolerance: {type: number, exclusiveMinimum: 0, maximum: 0.5, description: "relative accuracy target of rule auto (default 0.01)"}
      dt: {oneOf: [{type: "null"}, {$ref: "#/$defs/positive"}], description: "fixed dt* for every scene (replaced by half the stability law where it is beyond it, with a warning)"}
      courant: {$ref: "#/$defs/positive", description: "dt* = courant / (a_rep^2 r_p^2 D_R*)"}
      dt_max: {$ref: "#/$defs/positive", description: "cap of dt*"}
  sizing:
    type: object
    additionalProperties: false
    properties:
      box_min_L: {type: number, minimum: 1, description: "smallest box side in fiber lengths"}
      n_min: {type: integer, minimum: 1}
      n_fibers: {oneOf: [{type: "null"}, {type: integer, minimum: 1}], description: "fixed N (thesis: 3200)"}
  interaction:
    type: object
    additionalProperties: false
    properties:
      f_rep: {type: number, minimum: 0}
      a_rep: {$ref: "#/$defs/positive"}
      f_att: {type: number, minimum: 0}
      a_att: {type: number, minimum: 0}
      cutoff: {type: number, exclusiveMinimum: 0, maximum: 20}
  point_overrides:
    type: array
    description: "per-point changes (fiberplan.point_spec): the point at volume_fraction gets these keys"
    items:
      type: object
      additionalProperties: false
      required: [volume_fraction]
      properties:
        volume_fraction: {$ref: "#/$defs/phi"}
        init: {$ref: "#/$defs/init"}
        interaction: {$ref: "#/$defs/interaction"}
        duration: {$ref: "#/$defs/duration"}
        timestep: {$ref: "#/$defs/timestep"}
        frames: {type: integer, minimum: 2}
  integrator: {type: string, enum: [ab2, split, auto], description: "the rigid step (src/fiberpipe/engine/integrator.py): ab2 (thesis), split (stiff contacts relaxed exactly; its stability law sets dt) or auto (split where it was measured against AB2: inertialess, Pe <= 1; ab2 elsewhere; fiberpipe.step_laws.automatic_integrator)"}
  figure_common: &figure_common
    seeds: {type: array, minItems: 1, uniqueItems: true, items: {type: integer, minimum: 0, maximum: 4294967295},
            description: "the figure's own seeds (default: the config's); a point shared by figures runs the union"}
    integrator: {$ref: "#/$defs/integrator"}
    interaction: {$ref: "#/$defs/interaction"}
    init: {$ref: "#/$defs/init"}
    frames: {type: integer, minimum: 2}
    duration: {$ref: "#/$defs/duration"}
    timestep: {$ref: "#/$defs/timestep"}
    sizing: {$ref: "#/$defs/sizing"}
    allow_small_box: {type: boolean}
  block_analysis:
    type: object
    additionalProperties: false
    required: [start_fraction, blocks]
    properties:
      start_fraction: {type: number, minimum: 0, exclusiveMaximum: 1}
      blocks: {type: integer, minimum: 1}
      params: {type: object}

properties:
  label: {type: string, minLength: 1, description: "name of the scale, printed on every figure"}
  results: {type: string, minLength: 1, description: "output folder (default results)"}
  backend: {type: string, enum: [numpy, cpu, auto, cupy], description: "auto: the compiled CPU engine (every model) where it builds, else numpy (docs/cpu.md)"}
  card: {type: string, description: "card of the cost calibration (fiberpipe.cost); default H100 for cupy"}
  batch:
    type: object
    additionalProperties: false
    description: >
      simulations that differ only in seed and Pe run as the replicas of one job (docs/workflow.md, "Batches"):
      at most max_replicas of them and max_fibers fibers in all; max_replicas 1 (the default) runs each alone
    properties:
      max_replicas: {type: integer, minimum: 1}
      max_fibers: {type: integer, minimum: 1}
  precision: {type: string, enum: [float64, float32]}
  gpu_model: {type: string, description: "SLURM gpu_model of simulate jobs (cupy only); empty: any GPU"}
  seeds: {type: array, minItems: 1, uniqueItems: true, items: {type: integer, minimum: 0, maximum: 4294967295}}
  scene:
    type: object
    description: "scene keys merged into every simulation (src/fiberpipe/scene.py)"
    additionalProperties: false
    required: [interaction]
    properties:
      interaction:
        allOf: [{$ref: "#/$defs/interaction"}, {required: [f_rep, a_rep]}]
      neighbour:
        type: object
        additionalProperties: false
        properties:
          skin: {type: number, exclusiveMinimum: 0, maximum: 50}
      max_overlap: {type: number, exclusiveMinimum: 0, maximum: 2}
      allow_small_box: {type: boolean}
      integrator: {$ref: "#/$defs/integrator"}
  timestep:
    allOf: [{$ref: "#/$defs/timestep"}, {required: [courant, dt_max]}]
  duration:
    allOf: [{$ref: "#/$defs/duration"}, {required: [t_rest, strain_min, strain_max]}]
  sizing:
    allOf: [{$ref: "#/$defs/sizing"}, {required: [box_min_L]}]
  random_init_max_phi: {$ref: "#/$defs/fraction"}
  frames: {type: integer, minimum: 2}
  series_points: {type: integer, minimum: 10}
  analysis:
    type: object
    additionalProperties: false
    required: [stress, order, diffusion, pairs, hexatic, phase]
    properties:
      stress: {$ref: "#/$defs/block_analysis"}
      order: {$ref: "#/$defs/block_analysis"}
      pairs: {$ref: "#/$defs/block_analysis"}
      hexatic: {$ref: "#/$defs/block_analysis"}
      phase: {$ref: "#/$defs/block_analysis"}
      diffusion:
        type: object
        additionalProperties: false
        required: [start_fraction, max_lag_fraction]
        properties:
          start_fraction: {type: number, minimum: 0, exclusiveMaximum: 1}
          max_lag_fraction: {type: number, exclusiveMinimum: 0, maximum: 1}
          params: {type: object}
  figures:
    type: object
    additionalProperties: false
    minProperties: 1
    properties:
      fig3_2:
        type: object
        additionalProperties: false
        required: [aspect_ratio, volume_fraction]
        properties:
          <<: *figure_common
          aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
          volume_fraction: {$ref: "#/$defs/phi_list"}
      phases:
        type: object
        additionalProperties: false
        required: [aspect_ratio, volume_fraction]
        properties:
          <<: *figure_common
          aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
          volume_fraction: {$ref: "#/$defs/phi_list"}
          labels: {type: array, items: {type: string}}
          point_overrides: {$ref: "#/$defs/point_overrides"}
      fig3_5:
        type: object
        additionalProperties: false
        required: [grid]
        properties:
          <<: *figure_common
          grid:
            type: array
            minItems: 1
            items:
              type: object
              additionalProperties: false
              required: [aspect_ratio]
              properties:
                aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
                volume_fraction: {$ref: "#/$defs/phi_list"}
                reduced_volume_fraction: {type: array, items: {type: number, exclusiveMinimum: 0, maximum: 1}}
                point_overrides: {$ref: "#/$defs/point_overrides"}
      fig3_6:
        type: object
        additionalProperties: false
        required: [peclet, panels]
        properties:
          <<: *figure_common
          peclet: {$ref: "#/$defs/peclet_list"}
          panels:
            type: array
            minItems: 1
            items:
              type: object
              additionalProperties: false
              required: [aspect_ratio, volume_fraction]
              properties:
                label: {type: string}
                thesis: {type: string}
                aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
                volume_fraction: {$ref: "#/$defs/phi"}
      fig3_6_spheroid:
        # the twin of Fig. 3.6: its points again with stress: spheroid (docs/simulator.md); takes fig3_6's spec
        type: object
        additionalProperties: false
        properties: {}
      fig3_6_thermal:
        # the twin of Fig. 3.6 with interaction.units: thermal beside the thesis's law (docs/simulator.md); takes
        # fig3_6's spec; thermal_peclet: the Pe of the thermal curve (default fig3_6's peclet)
        type: object
        additionalProperties: false
        properties:
          thermal_peclet: {$ref: "#/$defs/peclet_list"}
      fig3_7_spheroid:
        # the twin of Fig. 3.7: its points again with stress: spheroid (docs/simulator.md); takes fig3_7's spec
        type: object
        additionalProperties: false
        properties: {}
      fig3_7:
        type: object
        additionalProperties: false
        required: [aspect_ratio, volume_fraction, peclet]
        properties:
          <<: *figure_common
          aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
          volume_fraction: {$ref: "#/$defs/phi_list"}
          peclet: {$ref: "#/$defs/peclet_list"}
      fig3_8:
        type: object
        additionalProperties: false
        required: [aspect_ratio, volume_fraction, peclet]
        properties:
          <<: *figure_common
          aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
          volume_fraction: {$ref: "#/$defs/phi"}
          peclet: {type: number, exclusiveMinimum: 0}
          block_strain: {$ref: "#/$defs/positive"}
          snapshot_strains: {type: array, items: {type: number, minimum: 0}}
      nematic:
        type: object
        additionalProperties: false
        required: [aspect_ratio, volume_fraction, peclet]
        properties:
          <<: *figure_common
          aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
          volume_fraction: {type: array, minItems: 2, maxItems: 2, items: {$ref: "#/$defs/phi"}}
          peclet: {type: array, minItems: 1, items: {type: number, exclusiveMinimum: 0}}
          rest_init: {type: string, enum: [random, lattice, hexagonal]}
          rest_t_end: {$ref: "#/$defs/positive"}
          shear_duration: {$ref: "#/$defs/duration"}
          shear_frames: {type: integer, minimum: 2}
          snapshots: {type: integer, minimum: 1}
          block_strain: {$ref: "#/$defs/positive"}
      figA_1:
        type: object
        description: "appendix A: D_T*, D_R* vs reduced mass m* of dilute fibers at rest (inertial model)"
        additionalProperties: false
        required: [aspect_ratio, nL3, mass]
        properties:
          <<: *figure_common
          aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
          nL3: {$ref: "#/$defs/nL3"}
          mass: {type: array, minItems: 1, items: {$ref: "#/$defs/mass"}}
      figA_2:
        type: object
        description: "appendix A: D_T*, D_R* vs nL^3, inertial (one m*) and inertialess"
        additionalProperties: false
        required: [aspect_ratio, nL3, mass]
        properties:
          <<: *figure_common
          aspect_ratio: {$ref: "#/$defs/aspect_ratio"}
          nL3: {type: array, minItems: 1, items: {$ref: "#/$defs/nL3"}}
          mass: {$ref: "#/$defs/mass"}
      chapter4:
        type: object
        description: "Figs. 4.3-4.10 (one entry for all eight): linked fibers never dried (ND) and dried-rehydrated (DR),
          sheared then at rest (Sec. 4.3; workflow/scripts/fiberplan_flexible.py). Times in thesis units, x time_scale"
        additionalProperties: false
        required: [scene, dt, time_scale, friction, attraction, seeds, protocol, never_dried, windows, frame_every,
                   series_every, block, major_fraction, transient_friction, snapshots]
        properties:
          backend: {type: string, enum: [numpy, cpu, auto, cupy], description: "backend of these runs (default: the config's)"}
          scene:
            type: object
            description: "keys merged into every chapter-4 scene (docs/flexible.md)"
            additionalProperties: false
            required: [aspect_ratio, segments, n_fibers, volume_fraction]
            properties:
              aspect_ratio: {$ref: "#/$defs/aspect_ratio", description: "whole-fiber r_p = L/D"}
              segments: {type: integer, minimum: 2, maximum: 1000}
              bend_angle: {type: number, minimum: 0, maximum: 1.5707963}
              twist_angle: {type: number, minimum: -3.1415927, maximum: 3.1415927}
              stiffness: {$ref: "#/$defs/positive", description: "S_eff (Eq. 2.65)"}
              friction_iterations: {type: integer, minimum: 1, maximum: 1000}
              n_fibers: {type: integer, minimum: 1}
              volume_fraction: {$ref: "#/$defs/phi", description: "Phi_min"}
              cutoffs:
                type: object
                additionalProperties: false
                properties: {friction: {$ref: "#/$defs/positive"}, normal: {$ref: "#/$defs/positive"}}
              interaction:
                type: object
                additionalProperties: false
                properties:
                  f_rep: {type: number, minimum: 0}
                  a_rep: {$ref: "#/$defs/positive"}
                  a_att: {type: number, minimum: 0}
                  overlap_cap: {oneOf: [{type: "null"}, {type: number, exclusiveMinimum: 0, maximum: 2}], description: "centre-line distance (b) below which the normal force is frozen, the thesis code's over_cut (docs/flexible.md, 'Overlap cap')"}
              neighbour:
                type: object
                additionalProperties: false
                properties: {skin: {$ref: "#/$defs/positive"}}
              max_overlap: {$ref: "#/$defs/positive"}
              allow_small_box: {type: boolean}
          dt: {$ref: "#/$defs/positive"}
          time_scale: {type: number, exclusiveMinimum: 0, maximum: 1, description: "factor on every thesis time"}
          friction: {type: array, minItems: 1, uniqueItems: true, items: {type: number, minimum: 0}, description: "mu values"}
          attraction: {type: array, minItems: 1, uniqueItems: true, items: {type: number, minimum: 0}, description: "A_N values"}
          seeds:
            type: object
            additionalProperties: false
            required: [never_dried, dried]
            properties:
              never_dried: &seed_list {type: array, minItems: 1, uniqueItems: true, items: {type: integer, minimum: 0, maximum: 4294967295}}
              dried: *seed_list
          protocol:
            type: object
            description: "Eq. 4.6 in thesis units; alpha and beta become alpha^(1/time_scale), beta^(1/time_scale)"
            additionalProperties: false
            required: [t, alpha, beta, ratio, box_every]
            properties:
              t: {type: array, minItems: 6, maxItems: 6, items: {type: number, minimum: 0}, description: "t1 ... t6"}
              alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
              beta: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
              ratio: {type: number, exclusiveMinimum: 1, description: "Phi_max / Phi_min"}
              box_every: {$ref: "#/$defs/positive"}
          never_dried:
            type: object
            additionalProperties: false
            required: [rest_from, t_end]
            properties: {rest_from: {$ref: "#/$defs/positive"}, t_end: {$ref: "#/$defs/positive"}}
          windows:
            type: object
            description: "averaging windows [start, end] per analysis, thesis units"
            additionalProperties: false
            required: [never_dried, dried]
            properties:
              never_dried: &windows
                type: object
                additionalProperties: false
                required: [stress, segregation, clusters, elastic]
                properties:
                  stress: &window {type: array, minItems: 2, maxItems: 2, items: {type: number, minimum: 0}}
                  segregation: *window
                  clusters: *window
                  elastic: *window
              dried: *windows
          frame_every: {$ref: "#/$defs/positive", description: "frame spacing, thesis units (25)"}
          series_every: {$ref: "#/$defs/positive", description: "stress-series spacing, thesis units (0.5)"}
          block:
            type: object
            description: "block lengths of the averages, thesis units (at least one frame for frame analyses)"
            additionalProperties: false
            required: [stress, segregation, clusters, elastic]
            properties:
              stress: {$ref: "#/$defs/positive"}
              segregation: {$ref: "#/$defs/positive"}
              clusters: {$ref: "#/$defs/positive"}
              elastic: {$ref: "#/$defs/positive"}
          major_fraction: {type: number, exclusiveMinimum: 0, maximum: 1, description: "Fig. 4.9: clusters of >= this N_fib"}
          transient_friction: {type: number, minimum: 0, description: "mu of Fig. 4.3 (one of friction)"}
          snapshots:
            type: object
            additionalProperties: false
            required: [cases, never_dried_time, dried_times]
            properties:
              cases: {type: array, minItems: 1, items: {type: array, minItems: 2, maxItems: 2, items: {type: number, minimum: 0}}, description: "[mu, A_N] pairs"}
              never_dried_time: {$ref: "#/$defs/positive"}
              dried_times: {type: array, minItems: 1, items: {type: string, enum: [t1, t2, t3, t4, t5, t6]}}
  resources:
    type: object
    additionalProperties: false
    required: [simulate, analyze, figure]
    properties:
      simulate:
        type: object
        additionalProperties: false
        required: [min_runtime, mem_mb]
        properties:
          min_runtime: {type: integer, minimum: 1}
          max_runtime: {type: integer, minimum: 1, description: "minutes: the partition's wall-time limit; a longer simulation is asked for this and resumes from its checkpoint in the next attempt (the profile's retries)"}
          mem_mb: {type: integer, minimum: 100}
      analyze: &job
        type: object
        additionalProperties: false
        required: [runtime, mem_mb]
        properties:
          runtime: {type: integer, minimum: 1}
          mem_mb: {type: integer, minimum: 100}
      figure: *job
