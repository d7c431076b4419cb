"""Helpers of the parity tests of the compiled backends against the NumPy reference (test_cpu_backend.py,
test_gpu_emulated.py, test_gpu_backend.py): relative differences, state and record comparisons, a start valid for
any LE offset, the inertial parity scene."""
from __future__ import annotations

import dataclasses

import numpy as np

from fiberpipe.engine.initial import random_sequential_addition, thermal_velocities
from fiberpipe.engine.state import State
from fiberpipe.physics import quaternion
from fiberpipe.scene import build_scene

STATE_FIELDS = ("position", "quaternion", "velocity_prev", "quaternion_rate_prev", "unwrap_shift", "le_offset", "strain",
                "angular_velocity")


def rel(a, b) -> float:
    """max |a - b| / max |b|."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


def compare_states(ref, other, tol) -> dict:
    """Assert that ``other`` (a State) follows ``ref`` to ``tol`` in every field; returns the differences."""
    assert ref.step == other.step and ref.has_history == other.has_history
    out = {}
    for name in STATE_FIELDS:
        out[name] = rel(getattr(other, name), getattr(ref, name))
        assert out[name] <= tol, (name, out)
    return out


def compare_records(ra, rb, tol) -> None:
    """Series records of the same steps and replicas, stresses to ``tol``, equal contact counts."""
    assert [(r.step, r.replica) for r in ra] == [(r.step, r.replica) for r in rb]
    for x, y in zip(ra, rb):
        for f in ("stress", "stress_virial", "stress_stresslet", "stress_brownian"):
            assert rel(getattr(y, f), getattr(x, f)) <= tol, (f, x.step, getattr(x, f), getattr(y, f))
        assert abs(x.order_S - y.order_S) <= tol
        assert abs(x.max_overlap - y.max_overlap) <= tol * max(1.0, x.max_overlap)
        assert x.contacts == y.contacts


def scrambled_order(n_replicas: int, n_fibers: int, seed: int = 3) -> np.ndarray:
    """A random slot order that keeps every replica in its own n_fibers slots (global indices), for
    CupyBackend._permute: a layout as far from the cell order as any."""
    rng = np.random.default_rng(seed)
    return np.concatenate([r * n_fibers + rng.permutation(n_fibers) for r in range(n_replicas)])


def check_layout_changes_no_bit(make_backend, scene, state, stops=(40, 100, 160)) -> None:
    """The cell-ordered layout is invisible: ``make_backend(cell_order)`` with the layout (sorted at rebuilds, and
    scrambled by a random slot order after the first stop) gives the run without it bit for bit: states, records,
    rebuild counts, an observation. make_backend(cell_order) -> a backend of ``scene`` from ``state``."""
    plain, ordered = make_backend(False), make_backend(True)
    for k, stop in enumerate(stops):
        compare_records(plain.advance(stop), ordered.advance(stop), 0.0)
        if k == 0:
            ordered._permute(scrambled_order(scene.replicas, scene.n_fibers))
    compare_states(plain.state, ordered.state, 0.0)
    assert plain.pair_builds == ordered.pair_builds > 0
    compare_records(plain.observe(), ordered.observe(), 0.0)
    assert ordered.timings["cell_sorts"] >= 2 and plain.timings["cell_sorts"] == 0
    perm = np.asarray(ordered.perm).reshape(scene.replicas, scene.n_fibers)
    assert not np.array_equal(perm, np.tile(np.arange(scene.n_fibers), (scene.replicas, 1)))  # the layout is not the identity


def check_step_layouts_agree(make_backend, stops=(40, 100, 160)) -> None:
    """The merged step (the rebuild inside the step: k_forces, or k_stiff_share for the split integrator) gives the step
    with its own rebuild launch (k_build_list) bit for bit: records, states, rebuild counts, an observation.
    make_backend(merged) -> a backend."""
    separate, merged = make_backend(False), make_backend(True)
    for stop in stops:
        compare_records(separate.advance(stop), merged.advance(stop), 0.0)
    compare_states(separate.state, merged.state, 0.0)
    assert separate.pair_builds == merged.pair_builds > 0
    compare_records(separate.observe(), merged.observe(), 0.0)


def check_batch_equals_each_alone(make_backend, base: dict, members, stop: int) -> None:
    """A batch of independent members (seeds and Pe, as the workflow batches them) equals each member run alone on the
    same backend bit for bit: states and records (make_backend(scene) -> a backend of scene from initial_state)."""
    from fiberpipe.engine.initial import initial_state

    batch = build_scene({**base, "replicas": len(members), "seed": [m[0] for m in members], "peclet": [m[1] for m in members]})
    together = make_backend(batch, initial_state(batch))
    records = together.advance(stop)
    assert together.pair_builds > 0
    for r, (seed, pe) in enumerate(members):
        alone_scene = build_scene({**base, "seed": seed, "peclet": pe})
        alone = make_backend(alone_scene, initial_state(alone_scene))
        mine = [dataclasses.replace(rec, replica=0) for rec in records if rec.replica == r]
        compare_records(alone.advance(stop), mine, 0.0)
        for name in STATE_FIELDS:
            a, b = getattr(alone.state, name), getattr(together.state, name)
            if a is not None:
                assert np.array_equal(a[0], b[r]), (name, r)


def sheared_start(scene, offsets) -> State:
    """A random start that stays valid for any Lees-Edwards offset (no fiber interacts across the z faces), with
    the given offsets (and thermal velocities for the inertial model)."""
    box = np.asarray(scene.box, dtype=float)
    inner = box.copy()
    inner[2] -= 2.0 * scene.half_length + 2.0 + scene.interaction.cutoff + 1.0
    pos, quat = [], []
    for r in range(scene.replicas):
        p, axes = random_sequential_addition(scene.n_fibers, inner, scene.half_length, np.random.default_rng([scene.seed, r]), min_gap=0.2)
        pos.append(p)
        quat.append(quaternion.from_axis(axes))
    st = State.fresh(np.stack(pos), np.stack(quat), np.tile(box, (scene.replicas, 1)))
    st.le_offset[:] = offsets
    if scene.mass > 0:
        thermal_velocities(scene, st)
    return st


def inertial_scene(**kw):
    """The inertial parity scene (appendix A, m* = 1e-2): two sheared replicas (Pe 1 and 3) of 200 fibers at phi 0.08
    in boxes of 3+ cells a side, with contacts, Verlet rebuilds within 200 steps and LE offsets (sheared_start)."""
    base = dict(aspect_ratio=5.0, n_fibers=200, volume_fraction=0.08, peclet=[1.0, 3.0], replicas=2, dt=1e-4, t_end=0.1,
                init="random", output=dict(every=1e-2, series_every=10), seed=11, mass=1e-2)
    base.update(kw)
    return build_scene(base)


RESUME_VARIABLES = ("center", "quaternion", "unwrapped_center", "le_offset", "series_stress", "series_order_S")


def check_resume_is_exact(config: dict, tmp_path, crash_step: int = 200, names=RESUME_VARIABLES, tol: float = 1e-12) -> None:
    """Run ``config`` through simulation.run whole, and crashed at ``crash_step`` then resumed: the two files are
    bitwise equal in ``names``, and within ``tol`` of the same config on the NumPy backend."""
    import netCDF4
    import pytest

    from fiberpipe.simulation import run

    class Crash(Exception):
        pass

    def crash(step, total):
        if step >= crash_step:
            raise Crash

    scene = build_scene(config)
    whole, resumed, reference = tmp_path / "whole.nc", tmp_path / "crash.nc", tmp_path / "numpy.nc"
    run(scene, whole)
    with pytest.raises(Crash):
        run(scene, resumed, progress=crash)
    run(scene, resumed, resume=True)
    run(build_scene({**config, "backend": "numpy"}), reference)
    with netCDF4.Dataset(whole) as a, netCDF4.Dataset(resumed) as b, netCDF4.Dataset(reference) as c:
        for name in names:
            assert np.array_equal(np.asarray(a[name][:]), np.asarray(b[name][:])), name
            assert rel(np.asarray(a[name][:]), np.asarray(c[name][:])) <= tol, name


def fiber_at_rest_in_its_equilibrium_shape():
    """(scene, state): one linked fiber of 5 segments built exactly in its equilibrium shape (bend 0.6, twist 0.3),
    at rest (no flow, no contacts): any backend must keep it there to round-off."""
    from fiberpipe.engine.flexible import FlexibleState
    from fiberpipe.physics import flexible as fx
    from fiberpipe.scene import load_scene

    sc = load_scene({"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "box": [200.0] * 3, "allow_small_box": True,
                     "n_fibers": 1, "bend_angle": 0.6, "twist_angle": 0.3, "shear_rate": 0.0, "dt": 1e-3, "t_end": 1.0})  # fmt: skip
    p = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    x = np.cross([0.0, 1.0, 0.0], p)
    x /= np.linalg.norm(x)
    frames = fx.chain_frames(np.stack([x, np.cross(p, x), p])[None], fx.equilibrium_rotation(0.6, 0.3), 5)
    q = fx.quaternion_from_matrix(frames).reshape(1, -1, 4)
    return sc, FlexibleState.fresh(np.array([[[3.0, -2.0, 1.0]]]), q, np.array([sc.box]), sc.segment_half_length)
