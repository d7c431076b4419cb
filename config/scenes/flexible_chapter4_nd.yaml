# Thesis Ch. 4, never-dried (ND) suspension: 1280 fibers, r_p = 75, 5 segments, Phi = 0.003 (box ~ 4 L), sheared
# to t* = 1500 and at rest to 2000, dt* = 1e-4 (2e7 steps). Far beyond the numpy backend (docs/flexible.md,
# "Cost"); kept as the reference parameter set for the GPU port. Set friction (mu = 0, 5, 10, 15) and
# attraction (A_N = 0..50) per run.
model: flexible
aspect_ratio: 75
segments: 5
bend_angle: 0.6
twist_angle: 0.0
stiffness: 0.05
friction: 15
attraction: 50
cutoffs: {friction: 0.33, normal: 0.66}
# the thesis code's overlap cap (h frozen below g = 1.85 b) and no stop at an overlap: without them this scene
# ends in a runaway overlap at strain ~2 (docs/flexible.md, "Overlap cap"); as in config/thesis*.yaml
interaction: {f_rep: 150, a_rep: 20, a_att: 35, overlap_cap: 1.85}
max_overlap: 2.0
n_fibers: 1280
volume_fraction: 0.003
shear_rate: 1.0
dt: 1.0e-4
t_end: 2000
output: {every: 25, series_every: 5000}
protocol: {kind: none, rest_from: 1500}
seed: 1
title: Ch. 4 never-dried, mu = 15, A_N = 50
