"""Parity of the CuPy RawKernel backend with the NumPy reference (needs cupy and a CUDA device).

Formula by formula (segment contact, minimum image, contact force, Philox words, Brownian normals) and then
whole steps and short trajectories of the backend against NumpyBackend. Deselected by default (marker gpu);
run on a GPU machine with ``pytest -m gpu``. The CPU-side logic of the same backend is also checked without
a GPU by tests/test_gpu_emulated.py.
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import require_cuda
from parity import (check_batch_equals_each_alone, check_layout_changes_no_bit, check_step_layouts_agree, compare_states, inertial_scene,
                    sheared_start)
from gpu_probes import load_probes

from fiberpipe import space
from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.initial import initial_state
from fiberpipe.physics import forces, noise
from fiberpipe.physics.geometry import segment_contact
from fiberpipe.scene import build_scene

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def cp():
    return require_cuda()


@pytest.fixture(scope="module")
def gpu(cp):
    from fiberpipe.backends import cupy_backend

    return cupy_backend


def _launch(cp, fn, n, args):
    fn(((n + 127) // 128,), (128,), args)
    cp.cuda.Device().synchronize()


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _pairs(rng, n):
    pi, pj = _unit(rng, n), _unit(rng, n)
    k = n // 20
    pj[:k] = pi[:k]  # parallel
    pj[k:2 * k] = -pi[k:2 * k]  # antiparallel
    near = pi[2 * k:3 * k] + 1e-6 * rng.normal(size=(k, 3))
    pj[2 * k:3 * k] = near / np.linalg.norm(near, axis=1, keepdims=True)
    s = rng.uniform(-25.0, 25.0, size=(n, 3))
    s[3 * k:4 * k] *= 0.05  # crossing axes
    return s, pi, pj


@pytest.mark.parametrize("dtype", ["double", "float"])
def test_segment_contact(cp, dtype):
    rng = np.random.default_rng(1)
    n = 100_000
    s, pi, pj = _pairs(rng, n)
    ref = segment_contact(s, pi, pj, 10.0)
    fn = load_probes(np.float64 if dtype == "double" else np.float32)["k_test_contact"]
    out = cp.zeros((n, 9))
    _launch(cp, fn, n, (cp.asarray(s), cp.asarray(pi), cp.asarray(pj), np.float64(10.0), np.int32(n), out))
    out = cp.asnumpy(out)
    if dtype == "double":
        assert np.max(np.abs(out[:, 2] - ref.gap)) <= 1e-12
        assert np.max(np.abs(out[:, 0] - ref.u)) <= 1e-9 and np.max(np.abs(out[:, 1] - ref.t)) <= 1e-9
        assert np.max(np.abs(out[:, 3:6] - ref.normal)) <= 1e-9
    else:
        assert np.max(np.abs(out[:, 2] - ref.gap)) <= 1e-4


def test_minimum_image_and_force(cp):
    rng = np.random.default_rng(2)
    n = 50_000
    m = load_probes(np.float64)
    s = rng.uniform(-300, 300, size=(n, 3))
    box = np.array([100.0, 90.0, 80.0])
    out = cp.zeros((n, 3))
    _launch(cp, m["k_test_minimum_image"], n, (cp.asarray(s), np.int32(n), *map(np.float64, (*box, 37.3)), out))
    assert np.array_equal(cp.asnumpy(out), space.minimum_image(s, box, 37.3))
    h = rng.uniform(-0.6, 0.7, n)
    f = cp.zeros(n)
    law = (150.0, 20.0, 3.0, 35.0)
    _launch(cp, m["k_test_force"], n, (cp.asarray(h), np.int32(n), *map(np.float64, law), f))
    ref = forces.normal_force_magnitude(h, *law)
    assert np.max(np.abs(cp.asnumpy(f) - ref) / np.abs(ref).max()) <= 4e-16


def test_philox_words_bit_identical_and_normals(cp):
    rng = np.random.default_rng(3)
    n = 20_000
    counter = rng.integers(0, 2**32, size=(n, 4), dtype=np.uint64).astype(np.uint32)
    out = cp.zeros((n, 4), dtype=np.uint32)
    m = load_probes(np.float64)
    _launch(cp, m["k_test_philox"], n, (cp.asarray(counter), np.uint32(123456789), np.uint32(77), np.int32(n), out))
    assert np.array_equal(cp.asnumpy(out), noise.philox4x32(counter, (123456789, 77)))
    z = cp.zeros((n, 6))
    step = 2**33 + 12345
    _launch(cp, m["k_test_normals"], n, (np.uint32(9), np.uint32(4), np.int64(step), np.int32(n), z))
    ref = noise.brownian_normals(9, 4, step, n)[:, :6]
    z = cp.asnumpy(z)
    # the same uniforms; log/sin/cos of libdevice and NumPy differ in the last bit for some numbers
    # (86 % of the normals were bitwise equal on an H100, 2026-12-12)
    assert np.max(np.abs(z - ref)) <= 4e-15
    assert np.mean(z == ref) > 0.5


def _small_scene(**kw):
    base = dict(n_fibers=800, volume_fraction=0.05, peclet=[1.0, 3.0], replicas=2, dt=2e-6, t_end=1e-2, init="random",
                output=dict(every=1e-4, series_every=10), seed=21)
    base.update(kw)
    return build_scene(base)


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("merged", [True, False])
def test_one_step_and_short_trajectory_float64(gpu, merged):
    scene = _small_scene()
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    dev = gpu.CupyBackend(scene, state, precision="float64", graph_steps=8, check_every=64, merged=merged)
    assert [g[1] for g in dev.cell_geometry] == [False, False]
    ref.advance(1)
    dev.advance(1)
    assert _rel(dev.state.position, ref.state.position) <= 1e-14
    assert _rel(dev.state.quaternion, ref.state.quaternion) <= 1e-14
    ra, rb = ref.advance(300), dev.advance(300)
    a, b = ref.state, dev.state
    for name in ("position", "quaternion", "velocity_prev", "unwrap_shift", "le_offset", "strain"):
        assert _rel(getattr(b, name), getattr(a, name)) <= 1e-10, name
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb):
        assert (x.step, x.replica) == (y.step, y.replica)
        assert _rel(y.stress, x.stress) <= 1e-10
        assert abs(x.order_S - y.order_S) <= 1e-12 and x.contacts == y.contacts
    assert dev.pair_builds == ref.pair_builds


@pytest.mark.parametrize("stress,noise", [("spheroid", "euler"), ("spheroid", "ab2"), ("thesis", "euler")])
def test_stress_forms_and_noise_schemes_float64(gpu, stress, noise):
    """The spheroid stresslet / lambda Brownian stress and the Euler-Maruyama noise follow NumPy on the card too."""
    scene = _small_scene(stress=stress, noise=noise, peclet=[1.0, 10.0])
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    dev = gpu.CupyBackend(scene, state, precision="float64", graph_steps=8, check_every=64)
    ra, rb = ref.advance(200), dev.advance(200)
    for name in ("position", "quaternion", "velocity_prev", "quaternion_rate_prev"):
        assert _rel(getattr(dev.state, name), getattr(ref.state, name)) <= 1e-10, name
    for x, y in zip(ra, rb):
        for f in ("stress", "stress_stresslet", "stress_brownian"):
            assert _rel(getattr(y, f), getattr(x, f)) <= 1e-10, f


def test_thermal_force_units_per_replica_float64(gpu):
    """interaction.units: thermal with Pe 0.05 and 0.4: each replica's f_rep, f_att in F_s (RP_FORCE_UNIT) on the card
    as in NumPy, with contacts in both replicas."""
    scene = _small_scene(peclet=[0.05, 0.4], n_fibers=300, volume_fraction=0.08, dt=5e-6, neighbour=dict(skin=1.5),
                         max_overlap=1.5, interaction=dict(f_rep=0.5, a_rep=3.0, f_att=0.05, cutoff=1.0, units="thermal"))
    state = sheared_start(scene, [3.1, -7.7])  # the emulated test's start: this weak law lets a random start overlap
    ref = NumpyBackend(scene, state)
    dev = gpu.CupyBackend(scene, state, precision="float64", graph_steps=8, check_every=64)
    ra, rb = ref.advance(60), dev.advance(60)
    assert min(r.contacts for r in ref.observe()) > 0  # both replicas' force units are used
    for name in ("position", "quaternion", "velocity_prev", "quaternion_rate_prev"):
        assert _rel(getattr(dev.state, name), getattr(ref.state, name)) <= 1e-10, name
    for x, y in zip(ra, rb):
        assert _rel(y.stress, x.stress) <= 1e-10 and x.contacts == y.contacts


def test_float32_trajectory_close(gpu):
    scene = _small_scene()
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    dev = gpu.CupyBackend(scene, state, precision="float32")
    ra, rb = ref.advance(200), dev.advance(200)
    assert _rel(dev.state.position, ref.state.position) < 1e-5
    assert _rel(dev.state.quaternion, ref.state.quaternion) < 1e-4
    for x, y in zip(ra, rb):
        assert abs(x.order_S - y.order_S) < 1e-4


def test_graph_and_direct_launches_are_bitwise_identical(gpu):
    scene = _small_scene()
    state = initial_state(scene)
    runs = []
    for use_graph in (True, False, True):
        dev = gpu.CupyBackend(scene, state, precision="float32", use_graph=use_graph, graph_steps=16, check_every=64)
        dev.advance(160)
        assert dev.timings["cell_sorts"] >= 1  # the cell-ordered layout is in use
        runs.append(dev.state)
    for other in runs[1:]:
        assert np.array_equal(other.position, runs[0].position)
        assert np.array_equal(other.quaternion, runs[0].quaternion)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("merged", [True, False])
def test_cell_order_changes_no_bit_on_the_card(gpu, merged, precision):
    """Issue 20's cell-ordered layout on the card (sorted after every chunk with a rebuild, once scrambled at random):
    states, records, rebuild counts and an observation equal the unsorted run's bit for bit, graph replays included."""
    scene = _small_scene()
    state = sheared_start(scene, [17.3, -31.9])
    check_layout_changes_no_bit(lambda cell_order: gpu.CupyBackend(scene, state, precision=precision, graph_steps=8, check_every=32,
                                                                   merged=merged, cell_order=cell_order),
                                scene, state, stops=(200, 600, 1000))


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("integrator", ["ab2", "split"])
def test_rebuild_inside_the_step_changes_no_bit_on_the_card(gpu, integrator, precision):
    """The rebuild inside the step (k_forces; k_stiff_share for the split integrator) = the rebuild in its own launch
    (k_build_list) on the card, bit for bit, graph replays and the cell-ordered layout included."""
    scene = _small_scene(integrator=integrator, dt=1e-5 if integrator == "split" else 2e-6)
    state = sheared_start(scene, [17.3, -31.9])
    check_step_layouts_agree(lambda merged: gpu.CupyBackend(scene, state, precision=precision, graph_steps=8, check_every=32, merged=merged),
                             (200, 600, 1000))


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_a_batch_equals_each_member_alone_bit_for_bit(gpu, precision):
    """A batch's member (layout sorted whenever any member rebuilt) = the member alone on the card, to the bit."""
    base = dict(aspect_ratio=10.0, n_fibers=800, volume_fraction=0.05, dt=2e-6, t_end=1e-2, init="random",
                output=dict(every=1e-4, series_every=10))
    check_batch_equals_each_alone(lambda scene, state: gpu.CupyBackend(scene, state, precision=precision), base,
                                  [(23, 1.0), (5, 3.0), (8, 1.0)], 1000)


def test_a_batch_of_independent_seeds_matches_each_run_alone(gpu):
    """A workflow batch (a list of seeds): device replica r equals the NumPy run of seed_r alone, so a member's
    trajectory does not depend on the batch it ran in (docs/workflow.md, "Batches")."""
    base = dict(aspect_ratio=10.0, n_fibers=800, volume_fraction=0.05, dt=5e-6, t_end=1e-3, init="random",
                output=dict(every=1e-4, series_every=10))
    batch = build_scene({**base, "replicas": 3, "seed": [23, 5, 8], "peclet": [1.0, 3.0, 1.0]})
    dev = gpu.CupyBackend(batch, initial_state(batch), precision="float64")
    dev.advance(100)
    for r, (seed, pe) in enumerate([(23, 1.0), (5, 3.0), (8, 1.0)]):
        alone = build_scene({**base, "seed": seed, "peclet": pe})
        ref = NumpyBackend(alone, initial_state(alone))
        ref.advance(100)
        scale = np.max(np.abs(ref.state.position[0]))
        assert np.max(np.abs(dev.state.position[r] - ref.state.position[0])) <= 1e-10 * scale
        assert np.max(np.abs(dev.state.quaternion[r] - ref.state.quaternion[0])) <= 1e-10


@pytest.mark.parametrize("merged", [True, False])
def test_inertial_model_float64(gpu, merged):
    """The inertial model (appendix A) on the card: 200 steps of two sheared replicas with contacts and rebuilds
    follow NumPy (tolerance as above: libdevice's log/sin/cos differ from NumPy's in the last bits), and a
    float32 run stays close."""
    scene = inertial_scene(backend="cupy")
    state = sheared_start(scene, [17.3, -31.9])
    ref = NumpyBackend(scene, state)
    dev = gpu.CupyBackend(scene, state, precision="float64", graph_steps=8, check_every=64, merged=merged)
    ra, rb = ref.advance(200), dev.advance(200)
    compare_states(ref.state, dev.state, 1e-10)
    assert dev.pair_builds == ref.pair_builds > 0
    for x, y in zip(ra, rb):
        assert (x.step, x.replica, x.contacts) == (y.step, y.replica, y.contacts)
        assert _rel(y.stress, x.stress) <= 1e-10
    single = gpu.CupyBackend(inertial_scene(backend="cupy", precision="float32"), state)
    single.advance(200)
    assert _rel(single.state.position, ref.state.position) < 1e-5
    for name, tol in (("quaternion", 1e-4), ("velocity_prev", 1e-3), ("angular_velocity", 1e-3)):  # as the CPU engine's
        assert _rel(getattr(single.state, name), getattr(ref.state, name)) < tol, name


@pytest.mark.parametrize("merged", [True, False])
@pytest.mark.parametrize("precision,tol", [("float64", 1e-10), ("float32", None)])
def test_split_integrator_on_the_card(gpu, precision, tol, merged):
    """integrator: split (k_stiff_share + relax_pair in k_forces; the rebuild in k_stiff_share, or in k_build_list)
    against NumPy at a step where the contacts are stiff (r_p = 10, dt = 1e-5: 5x the AB2 limit): float64 to 1e-10,
    float32 positions within 1e-4."""
    scene = _small_scene(integrator="split", dt=1e-5, peclet=[1.0, 3.0])
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    dev = gpu.CupyBackend(scene, state, precision=precision, graph_steps=8, check_every=64, merged=merged)
    ra, rb = ref.advance(100), dev.advance(100)
    assert max(r.contacts for r in ra) > 0
    if tol is None:
        assert _rel(dev.state.position, ref.state.position) <= 1e-4
        return
    for name in ("position", "quaternion", "velocity_prev", "quaternion_rate_prev"):
        assert _rel(getattr(dev.state, name), getattr(ref.state, name)) <= tol, name
    for x, y in zip(ra, rb):
        for f in ("stress", "stress_virial", "stress_stresslet"):
            assert _rel(getattr(y, f), getattr(x, f)) <= tol, f
