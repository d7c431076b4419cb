"""The whole linked-fiber step on the device (backends/cupy_flexible_step.py over kernels/flexible_step.cu) against
the compiled CPU engine (backends/cpu_flexible.py, itself checked against NumPy in tests/test_cpu_flexible.py).

Both run the same per-item bodies (flexible.cu, flexible_step.cuh) in the same order with the same sums, so the
states agree to the last bit, on the device (marker gpu) and in its host emulation (the kernel compiled with
-DFP_HOST_EMULATION behind a stub cupy: one thread a block, or four host threads a block meeting at a barrier; the
blocks a loop), which covers the new code in CI.
The scenes are tests/flexible_scenes.py's: static friction with Coulomb breaks, attraction, Lees-Edwards crossings,
Verlet rebuilds, the drying protocol's box changes, replicas.
"""
from __future__ import annotations

import importlib

import numpy as np
import pytest

from conftest import require_cuda
from emulated_cupy import emulated_module
from flexible_scenes import DRYING, POSITIONS, RATES, RESUMED, SHEARED, TRAJECTORY_FIELDS, crashed_and_resumed, same_blow_up_as_numpy

from fiberpipe.backends import cpu_build
from fiberpipe.engine.flexible import FlexibleState, initial_flexible_state
from fiberpipe.scene import load_scene

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")
FRICTIONLESS_SHEARED = {**SHEARED, "friction": 0.0}
SMALL_DRYING = {**DRYING, "n_fibers": 32}


EMULATED = {"emulated": ("-O2",),
            "emulated-4-threads": ("-O2", "-DFP_EMULATED_THREADS=4", "-DFP_TEAM_LANES=2", "-Xcompiler", "-pthread")}
"""nvcc options of the host emulation: one thread a block (the device code run sequentially), or four host threads
a block meeting at a barrier at each FP_SYNC (the phases' split over threads and their synchronisation), in two
teams of two (the warps of the shared dense friction solves)."""
TEAM_CONTACTS = 2
"""In these tests every friction group of two or more contacts goes to a team (a warp on the card): the scenes hold
no group of the default's 8."""


@pytest.fixture(params=[pytest.param("gpu", marks=pytest.mark.gpu), *EMULATED])
def device(request, monkeypatch):
    """The cupy_flexible_step module on the device, or on the CPU behind the stub."""
    try:
        from fiberpipe.backends.cpu_flexible import load_flexible_engine

        load_flexible_engine()
    except cpu_build.EngineUnavailable as exc:
        pytest.skip(f"the CPU engine does not build here: {exc}")
    monkeypatch.setattr("fiberpipe.backends.cpu_flexible.TEAM_CONTACTS", TEAM_CONTACTS)
    if request.param == "gpu":
        require_cuda()
        yield importlib.import_module("fiberpipe.backends.cupy_flexible_step")
        return
    yield from emulated_module(monkeypatch, "fiberpipe.backends.cupy_flexible_step", EMULATED[request.param])


def cpu_backend():
    from fiberpipe.backends.cpu_flexible import CpuFlexibleBackend

    return CpuFlexibleBackend


def counts(ev) -> tuple[int, ...]:
    return ev.contacts, ev.friction_candidates, ev.friction_contacts, ev.overlaps, ev.capped


def same_states(a: FlexibleState, b: FlexibleState) -> None:
    assert (a.step, a.has_history) == (b.step, b.has_history)
    for name in POSITIONS + RATES:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def follow(cpu, dev, steps: int, chunk: int = 10) -> tuple[list, list]:
    """Advance both in chunks: the same records and counts after every chunk, bit for bit; the counts and records."""
    seen, records = [], []
    for target in range(chunk, steps + 1, chunk):
        ra, rb = cpu.advance(target), dev.advance(target)
        assert [counts(e) for e in cpu._eval] == [counts(e) for e in dev._eval], target
        for x, y in zip(ra, rb):
            assert np.array_equal(x.stress, y.stress) and x.elastic_energy == y.elastic_energy, target
            assert (x.contacts, x.overlaps, x.capped_overlaps, x.volume_fraction, x.shear_rate, x.step) == (
                y.contacts, y.overlaps, y.capped_overlaps, y.volume_fraction, y.shear_rate, y.step)
        for e_cpu, e_dev in zip(cpu._eval, dev._eval):
            assert e_cpu.worst_pair == e_dev.worst_pair and e_cpu.min_gap == e_dev.min_gap
            for name in ("u", "omega", "X", "Y", "normal_force", "virial"):
                assert np.array_equal(getattr(e_cpu, name), getattr(e_dev, name)), (target, name)
        seen += [counts(e) for e in cpu._eval]
        records += rb
    return seen, records


def across_the_z_faces(sc, st: FlexibleState) -> FlexibleState:
    """The state moved along z (a symmetry at zero LE offset) so that half the fibers sit beyond the top face: they
    are wrapped through it at the first step and fibers near it cross back and forth later."""
    moved = st.copy()
    for r in range(st.n_replicas):
        dz = 0.5 * sc.box[2] - float(np.median(st.center_of_mass[r, :, 2]))
        moved.position[r, ..., 2] += dz
        moved.center_of_mass[r, :, 2] += dz
    return moved


@pytest.mark.parametrize("scene, steps", [(SHEARED, 200),
                                          ({**FRICTIONLESS_SHEARED, "n_fibers": 24, "box": [44.0] * 3, "neighbour": {"skin": 0.1}}, 40)])  # fmt: skip
def test_sheared_attracting_frictional_replicas_follow_the_cpu_engine_bit_for_bit(device, scene, steps):
    """Sheared, attracting replicas: Lees-Edwards crossings (x and z unwrap shifts), Verlet rebuilds, Coulomb breaks."""
    sc = load_scene(scene)
    st = across_the_z_faces(sc, initial_flexible_state(sc))
    cpu, dev = cpu_backend()(sc, st), device.DeviceStepFlexibleBackend(sc, st)
    seen, _ = follow(cpu, dev, steps)
    same_states(cpu.state, dev.state)
    assert min(c[0] for c in seen) > 3 and cpu.shear_rate(steps) != 0.0  # contacts, shear
    assert np.all(np.any(dev.state.unwrap_shift[..., 2] != 0.0, axis=1))  # z crossings in every replica
    assert dev.pair_builds == cpu.pair_builds > 2
    if sc.friction > 0:
        assert max(c[2] for c in seen) > 2  # held contacts
    if steps >= 200:
        assert any(c[2] < c[1] for c in seen)  # Coulomb breaks


def test_a_drying_rehydrating_frictional_attracting_run_follows_the_cpu_engine_bit_for_bit(device):
    """The drying protocol: box changes every 8 steps (fibers carried by the shrinking box), held, rehydrated, at rest."""
    sc = load_scene(SMALL_DRYING)
    st = initial_flexible_state(sc)
    cpu, dev = cpu_backend()(sc, st), device.DeviceStepFlexibleBackend(sc, st)
    _, records = follow(cpu, dev, 220, chunk=20)
    same_states(cpu.state, dev.state)
    assert max(r.volume_fraction for r in records) > 1.4 * sc.volume_fraction and dev.pair_builds == cpu.pair_builds > 5
    assert max(r.friction_contacts for r in records) > 10


def test_friction_and_joint_force_passes_follow_the_cpu_engine_bit_for_bit(device):
    """friction_iterations > 1: friction from the latest joint forces, the joint solve repeated (engine/flexible.py)."""
    sc = load_scene({**DRYING, "n_fibers": 24, "volume_fraction": 0.03, "friction_iterations": 3})
    st = initial_flexible_state(sc)
    cpu, dev = cpu_backend()(sc, st), device.DeviceStepFlexibleBackend(sc, st)
    seen, _ = follow(cpu, dev, 60, chunk=20)
    same_states(cpu.state, dev.state)
    assert seen[-1][2] > 5


def test_replicas_are_each_their_own_run(device):
    cfg = {**DRYING, "n_fibers": 24, "volume_fraction": 0.03}
    sc = load_scene({**cfg, "replicas": 2})
    st = initial_flexible_state(sc)
    both = device.DeviceStepFlexibleBackend(sc, st)
    both.advance(60)
    one = load_scene(cfg)
    for r in range(2):
        alone = device.DeviceStepFlexibleBackend(one, FlexibleState(**{k: (v[r:r + 1] if isinstance(v, np.ndarray) else v) for k, v in vars(st).items()}))
        alone.advance(60)
        for name in POSITIONS + RATES:
            assert np.array_equal(getattr(alone.state, name)[0], getattr(both.state, name)[r]), (r, name)


def test_replicas_with_their_own_friction_and_attraction_follow_the_cpu_engine_bit_for_bit(device):
    """A batch whose replicas differ in mu and A_N (each its own parameter vector, params + P_COUNT r): the CPU engine's
    batch (itself each replica's own run, tests/test_flexible_replicas.py), bit for bit."""
    from test_flexible_replicas import BATCH

    sc = load_scene(BATCH)
    st = initial_flexible_state(sc)
    cpu, dev = cpu_backend()(sc, st), device.DeviceStepFlexibleBackend(sc, st)
    seen, _ = follow(cpu, dev, 60, chunk=20)
    same_states(cpu.state, dev.state)
    held = [e.friction_contacts for e in dev._eval]
    assert held[1] == 0 < min(held[0], held[2]), held  # mu = 0 holds none


@pytest.mark.parametrize("which", range(4))
def test_scratch_too_small_is_grown_and_the_chunk_replayed(device, which):
    """Each capacity set far too small: pairs, friction blocks and dense group entries are grown, cells coarsened to fit
    (cells larger than the list's reach find the same pairs); the same run either way."""
    sc = load_scene({**DRYING, "n_fibers": 24, "volume_fraction": 0.03})
    st = initial_flexible_state(sc)
    cpu, dev = cpu_backend()(sc, st), device.DeviceStepFlexibleBackend(sc, st)
    small = dev.capacity.copy()
    small[which] = 4
    dev.capacity = small.copy()
    dev._allocate()
    dev._evaluate_current()
    cpu.advance(40), dev.advance(40)
    assert (dev.capacity[which] > 4) == (which != 1)
    same_states(cpu.state, dev.state)


def test_phase_clocks_time_every_phase_of_a_step(device):
    """flexible_step.cu's phase clocks: every phase of a sheared, frictional step with rebuilds and records takes time,
    and a window's ticks are what its steps added."""
    sc = load_scene({**SHEARED, "output": {"every": 0.01, "series_every": 5}})
    dev = device.DeviceStepFlexibleBackend(sc, initial_flexible_state(sc))
    start = dev.phase_ticks()
    builds = dev.pair_builds
    dev.advance(60)
    window = dev.phase_ticks() - start
    assert dev.pair_builds > builds
    assert len(window) == len(device.PHASES) and np.all(window > 0), dict(zip(device.PHASES, window))


def test_who_solves_a_friction_group_changes_no_bit(device):
    """Every group on one thread (team_contacts huge) or every group on a team (team_contacts 1): the same states,
    evaluations and records; a threshold below 1 is refused."""
    sc = load_scene(SHEARED)
    st = initial_flexible_state(sc)
    alone, shared = device.DeviceStepFlexibleBackend(sc, st), device.DeviceStepFlexibleBackend(sc, st)
    alone.team_contacts, shared.team_contacts = 10**9, 1
    assert (alone.team_contacts, shared.team_contacts) == (10**9, 1)
    seen, records = follow(alone, shared, 100)
    assert max(c[2] for c in seen) > 2  # held contacts (SHEARED has groups of several: a broken team solve fails here)
    same_states(alone.state, shared.state)
    with pytest.raises(ValueError, match="team_contacts"):
        alone.team_contacts = 0


def test_blow_up_has_the_numpy_diagnosis_and_last_good_state(device):
    got = same_blow_up_as_numpy(device.DeviceStepFlexibleBackend)[3]
    same_states(same_blow_up_as_numpy(cpu_backend())[3].last_good, got.last_good)  # the CPU engine's, bit for bit


def test_a_run_through_simulate_resumed_after_a_crash_is_the_cpu_engines_run(device, tmp_path):
    """fiberpipe's run loop with backend: cupy (the trajectory, the series, a resume) gives the cpu backend's file."""
    netCDF4 = pytest.importorskip("netCDF4")
    from fiberpipe.simulation import run

    ref, out = tmp_path / "cpu.nc", tmp_path / "cupy.nc"
    run(load_scene(RESUMED), ref)
    crashed_and_resumed(load_scene({**RESUMED, "backend": "cupy"}), out)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b:
        for name in TRAJECTORY_FIELDS:
            assert np.array_equal(np.asarray(a[name][:]), np.asarray(b[name][:])), name
