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
  init: {type: string, enum: [auto, random, lattice]}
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
      dt: {oneOf: [{type: "null"}, {$ref: "#/$defs/positive"}], description: "fixed dt* for every scene"}
      courant: {$ref: "#/$defs/positive", description: "dt* = courant / (a_rep^2 r_p^2 D_R*)"}
      dt_max: {$ref: "#/$defs/positive", description: "cap of dt*"}
  sizing:
    type: object
    additionalProperties: false
    properties:
      box_min_L: {type: number, minimum: 1, description: "smallest box side in fibre lengths"}
      n_min: {type: integer, minimum: 1}
      n_fibers: {oneOf: [{type: "null"}, {type: integer, minimum: 1}], description: "fixed N (thesis: 3200)"}
  figure_common: &figure_common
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
  backend: {type: string, enum: [numpy, cupy]}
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
        type: object
        additionalProperties: false
        required: [f_rep, a_rep]
        properties:
          f_rep: {type: number, minimum: 0}
          a_rep: {$ref: "#/$defs/positive"}
          f_att: {type: number, minimum: 0}
          a_att: {type: number, minimum: 0}
          cutoff: {type: number, exclusiveMinimum: 0, maximum: 20}
      neighbour:
        type: object
        additionalProperties: false
        properties:
          skin: {type: number, exclusiveMinimum: 0, maximum: 50}
      max_overlap: {type: number, exclusiveMinimum: 0, maximum: 2}
      allow_small_box: {type: boolean}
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
          rest_init: {type: string, enum: [random, lattice]}
          rest_t_end: {$ref: "#/$defs/positive"}
          shear_duration: {$ref: "#/$defs/duration"}
          shear_frames: {type: integer, minimum: 2}
          snapshots: {type: integer, minimum: 1}
          block_strain: {$ref: "#/$defs/positive"}
  resources:
    type: object
    additionalProperties: false
    required: [simulate, analyze, figure]
    properties:
      simulate:
        type: object
        additionalProperties: false
        required: [fibre_steps_per_second, fixed_fibres_per_step, min_runtime, mem_mb]
        properties:
          fibre_steps_per_second: {$ref: "#/$defs/positive"}
          fixed_fibres_per_step: {type: number, minimum: 0}
          min_runtime: {type: integer, minimum: 1}
          mem_mb: {type: integer, minimum: 100}
      analyze: &job
        type: object
        additionalProperties: false
        required: [runtime, mem_mb]
        properties:
          runtime: {type: integer, minimum: 1}
          mem_mb: {type: integer, minimum: 100}
      figure: *job
