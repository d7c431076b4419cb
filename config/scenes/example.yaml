# A small Brownian suspension of rigid spherocylinders in simple shear (runs in about a minute on 2 cores).
# Every key is documented in docs/scene.md; lengths are in fiber radii b, times in t_s (Eq. 2.60).
model: rigid
aspect_ratio: 10          # r_p = L/D
n_fibers: 500
volume_fraction: 0.05
peclet: 1.0               # t_s = 1/shear rate for Pe >= 1e-2
brownian: true
dt: 1.0e-6                # the thesis's step; stable for f_rep = 150, a_rep = 20
t_end: 0.02
output: {every: 0.002, series_every: 100}
seed: 1
init: random
interaction: {f_rep: 150, a_rep: 20, f_att: 0, a_att: 35, cutoff: 0.66}
title: example sheared suspension, r_p = 10, phi = 0.05, Pe = 1
