# A small sheared suspension of curved linked-spherocylinder fibers with friction and attraction (thesis Ch. 4
# model, shortened; runs in about a minute on 2 cores with the numpy backend). Keys: docs/flexible.md.
model: flexible
aspect_ratio: 25          # whole fiber r_p = L/D; each of the 5 segments has r_ps = 5
segments: 5
bend_angle: 0.6           # theta_eq (rad), the Ch. 4 C-shape
twist_angle: 0.0          # phi_eq (rad)
stiffness: 0.05           # S_eff (Eq. 2.65): k_b* = 5^4 S_eff / pi = 9.95, k_t* = 0.67 k_b*
friction: 15              # static mu (kinetic 0)
attraction: 20            # A_N: F_att* of Eq. 4.4
cutoffs: {friction: 0.33, normal: 0.66}
interaction: {f_rep: 150, a_rep: 20, a_att: 35}
n_fibers: 40
box: [70, 70, 70]
allow_small_box: true     # 70 b < 2.3 L = 115 b: a demonstration, not a production box
shear_rate: 1.0           # t_s = 1/shear rate
dt: 4.0e-4
t_end: 1.0
output: {every: 0.1, series_every: 25}
protocol: {kind: none, rest_from: 0.8}
seed: 1
title: example flexible suspension, r_p = 25, mu = 15, A_N = 20
