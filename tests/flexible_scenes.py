"""The linked-fiber scenes of the compiled-engine parity tests (tests/test_cpu_flexible.py, tests/test_gpu_flexible_step.py)
and the state fields they compare; the blow-up and resume checks both make."""
import pytest

from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.errors import BlowUp
from fiberpipe.engine.flexible import initial_flexible_state
from fiberpipe.scene import load_scene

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
# a repulsion far too stiff for dt across a long range (h_nor = 5 b): a runaway overlap within a few steps
RUNAWAY = {**SHEARED, "replicas": 1, "n_fibers": 30, "box": [70.0] * 3, "dt": 1e-3, "cutoffs": {"normal": 5.0},
           "interaction": {"f_rep": 4e3, "a_rep": 2.0}, "output": {"every": 0.1, "series_every": 2}}  # fmt: skip


def same_blow_up_as_numpy(make):
    """NumPy's BlowUp and that of ``make(scene, state)`` on RUNAWAY: the same message, step (> 2), reason, fibers and
    replica, the engine left at its last good state; returns (NumPy's backend, the engine, NumPy's, the engine's)."""
    sc = load_scene(RUNAWAY)
    st = initial_flexible_state(sc)
    ref = NumpyFlexibleBackend(sc, st)
    with pytest.raises(BlowUp) as want:
        ref.advance(100)
    eng = make(sc, st)
    with pytest.raises(BlowUp) as got:
        eng.advance(100)
    assert str(got.value) == str(want.value) and got.value.step == want.value.step > 2
    assert (got.value.reason, got.value.fibers, got.value.replica) == (want.value.reason, want.value.fibers, want.value.replica)
    assert got.value.last_good.step == got.value.step - 1 == eng.state.step
    return ref, eng, want.value, got.value


# a short drying run written to a trajectory, and the variables a resumed run must reproduce
RESUMED = {**DRYING, "n_fibers": 24, "volume_fraction": 0.03, "t_end": 0.016, "output": {"every": 0.004, "series_every": 10}}
TRAJECTORY_FIELDS = ("center", "quaternion", "unwrapped_center", "le_offset", "series_stress", "series_elastic_energy",
                     "series_friction_contacts", "series_volume_fraction", "series_overlaps", "series_capped_overlaps")  # fmt: skip


def crashed_and_resumed(sc, out, at_step: int = 40) -> None:
    """fiberpipe's run of sc into out stopped by an exception at step ``at_step``, then resumed to its end."""
    from fiberpipe.simulation import run

    class Crash(Exception):
        pass

    def crash(step, total):
        if step >= at_step:
            raise Crash

    with pytest.raises(Crash):
        run(sc, out, progress=crash)
    run(sc, out, resume=True)
