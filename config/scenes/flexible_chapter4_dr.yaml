# Thesis Ch. 4, dried and rehydrated (DR) suspension (Sec. 4.2.2, Eq. 4.6): Phi_min = 0.003, Phi_max = 4 Phi_min,
# alpha = beta = 0.9995, box changed every 0.1 t_s, sheared to t5 = 1256 and at rest to t6 = 1756, dt* = 1e-4.
# Reference parameter set (numpy is far too slow for it; docs/flexible.md, "Cost").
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
t_end: 1756
output: {every: 25, series_every: 5000}
protocol: {kind: dry_rehydrate, t: [100, 378, 678, 956, 1256, 1756], alpha: 0.9995, beta: 0.9995, ratio: 4, box_every: 0.1}
seed: 1
title: Ch. 4 dried and rehydrated, mu = 15, A_N = 50
