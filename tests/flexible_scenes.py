"""The linked-fiber scenes of the compiled-engine parity tests (tests/test_cpu_flexible.py, tests/test_gpu_flexible_step.py)
and the state fields they compare."""

# the default workflow's chapter-4 fibers (48 x 4 segments, r_p 20, the stretched Eq. 4.4 lengths, mu 15, A_N 50)
# dried to 1.5 Phi_min in 90 steps, held, rehydrated, then at rest from step 200 (box changes every 8 steps)
DRYING = {"model": "flexible", "aspect_ratio": 20, "segments": 4, "bend_angle": 0.6, "n_fibers": 48, "volume_fraction": 0.02,
          "cutoffs": {"friction": 1.32, "normal": 2.64}, "interaction": {"f_rep": 150, "a_rep": 5, "a_att": 2.1875},
          "allow_small_box": True, "friction": 15.0, "attraction": 50.0, "dt": 2e-4, "t_end": 0.044, "seed": 2,
          "output": {"every": 0.01, "series_every": 10}, "backend": "cpu",
          "protocol": {"kind": "dry_rehydrate", "t": [0.0, 0.018, 0.022, 0.04, 0.04, 0.044], "alpha": 0.1, "beta": 0.1,
                       "ratio": 1.5, "box_every": 0.0016}}  # fmt: skip
# sheared, attracting, frictional, 2 replicas: LE crossings, Coulomb breaks, 7 Verlet rebuilds in 200 steps
# (validation/gpu_flexible_validation.PARITY_SCENE)
SHEARED = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "n_fibers": 60, "box": [60.0] * 3, "allow_small_box": True,
           "friction": 15.0, "attraction": 50.0, "dt": 2e-4, "t_end": 1.0, "seed": 3, "replicas": 2, "neighbour": {"skin": 0.4},
           "output": {"every": 0.1, "series_every": 10}, "backend": "cpu"}  # fmt: skip
POSITIONS = ("position", "quaternion", "center_of_mass", "unwrap_shift", "box", "le_offset", "strain")
RATES = ("velocity_prev", "quaternion_rate_prev", "joint_force")
