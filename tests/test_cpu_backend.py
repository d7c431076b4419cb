"""The compiled CPU backend (backends/cpu_backend.py over kernels/host_engine.cpp) against the NumPy reference.

float64 parity on identical states and the same counter-based noise: the engine runs the GPU kernels' per-fiber
bodies with NumPy's operation order and sums in fiber order, so on this host the trajectories agree bit for bit
(the tolerance 1e-12 allows for a libm whose last bits differ from NumPy's); exact resume; the same blow-up
diagnosis; results that do not depend on the number of threads; the fallback to NumPy where nothing builds.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from fiberpipe.backends import cpu_build
from fiberpipe.models import backend_for, resolve
from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.errors import BlowUp
from fiberpipe.engine.initial import initial_state
from fiberpipe.scene import ConfigError, build_scene, load_scene
from conftest import run_with_threads
from parity import check_resume_is_exact, compare_records, compare_states, inertial_scene, rel, sheared_start


def _cells_scene(**kw):
    """Two sheared replicas (Pe 1 and 3) in boxes of 3+ cells a side: the cell-list path with Lees-Edwards."""
    base = dict(aspect_ratio=5.0, n_fibers=400, volume_fraction=0.05, peclet=[1.0, 3.0], replicas=2, dt=2e-5, t_end=1e-2,
                init="random", output=dict(every=1e-3, series_every=10), seed=11, backend="cpu")
    base.update(kw)
    return build_scene(base)


def test_float64_matches_numpy_with_cells_shear_offsets_and_rebuilds(cpu):
    scene = _cells_scene()
    state = sheared_start(scene, [17.3, -31.9])
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    assert [geo[1] for geo in eng.constants.cell_geometry] == [False, False]  # cells, not all pairs
    for target in (23, 51, 70):  # calls that end between records
        compare_records(ref.advance(target), eng.advance(target), 1e-12)
    compare_states(ref.state, eng.state, 1e-12)
    assert eng.pair_builds == ref.pair_builds > 0
    compare_records(ref.observe(), eng.observe(), 1e-12)


def test_a_batch_of_seeds_is_each_seed_alone(cpu):
    """Replicas of a seed list (issue 16's batches) are keyed (seed_r, 0): replica r equals the one-replica run."""
    batch = _cells_scene(seed=[21, 8], n_fibers=300)
    state = initial_state(batch)
    eng = cpu(batch, state)
    eng.advance(30)
    for r, seed in enumerate((21, 8)):
        alone = _cells_scene(seed=seed, n_fibers=300, replicas=1, peclet=batch.peclet[r])
        single = initial_state(alone)
        assert np.array_equal(single.position[0], state.position[r])
        one = cpu(alone, single)
        one.advance(30)
        assert np.array_equal(one.state.position[0], eng.state.position[r])
        assert np.array_equal(one.state.quaternion[0], eng.state.quaternion[r])


def test_verlet_rows_equal_the_numpy_list(cpu):
    scene = _cells_scene(replicas=1, peclet=1.0)
    state = sheared_start(scene, [7.1])
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    vl = ref.lists[0]
    expected = [[] for _ in range(scene.n_fibers)]
    for i, j in zip(vl.i.tolist(), vl.j.tolist()):
        expected[i].append(j)
        expected[j].append(i)
    assert eng.neighbour_rows() == [sorted(row) for row in expected]


def test_dense_lattice_all_pairs_and_euler_start(cpu):
    scene = build_scene(dict(aspect_ratio=5.0, n_fibers=300, volume_fraction=0.3, init="lattice", dt=1e-6, t_end=1e-3, peclet=1.0,
                             output=dict(every=1e-4, series_every=7), seed=5, backend="cpu"))
    state = initial_state(scene)
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    assert eng.constants.cell_geometry[0][1]  # all pairs
    compare_records(ref.advance(53), eng.advance(53), 1e-12)
    compare_states(ref.state, eng.state, 1e-12)


def test_split_integrator_float64_matches_numpy_sheared_cells(cpu):
    """integrator: split at a step where the contacts are stiff (dt = 1e-4, 5x the AB2 limit), two sheared replicas
    with Lees-Edwards offsets on the cell path: states and records to 1e-10 (the limit allows for log1p's last bits)."""
    scene = _cells_scene(integrator="split", dt=1e-4, n_fibers=200, volume_fraction=0.06)
    state = sheared_start(scene, [17.3, -31.9])
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    for target in (23, 40):
        compare_records(ref.advance(target), eng.advance(target), 1e-10)
    compare_states(ref.state, eng.state, 1e-10)
    assert max(r.contacts for r in ref.advance(41)) > 0


def test_split_integrator_float64_matches_numpy_dense_lattice_threads_shared(cpu):
    """The phi = 0.3 lattice at rest on the all-pairs path, one replica (fibers shared by the threads: the share and
    relax passes between barriers) at dt = 2e-5, 4x the AB2 limit of a solid."""
    scene = build_scene(dict(aspect_ratio=5.0, n_fibers=300, volume_fraction=0.3, init="lattice", dt=2e-5, t_end=1e-2, peclet=0.0,
                             output=dict(every=1e-4, series_every=7), seed=5, backend="cpu", integrator="split"))
    state = initial_state(scene)
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    compare_records(ref.advance(60), eng.advance(60), 1e-10)
    compare_states(ref.state, eng.state, 1e-10)


@pytest.mark.parametrize("replicas", [1, 2])  # fibers shared by the threads; a thread a replica
def test_results_do_not_depend_on_the_number_of_threads(cpu, tmp_path, replicas):
    """Sums over fibers are done in fiber order by one thread: 1 and 2 threads give the same bits."""
    script = (
        "import numpy as np, sys\n"
        "from fiberpipe.scene import build_scene\n"
        "from fiberpipe.engine.initial import initial_state\n"
        "from fiberpipe.backends.cpu_backend import CpuBackend\n"
        f"sc = build_scene(dict(aspect_ratio=5.0, n_fibers=400, volume_fraction=0.05, peclet=[1.0, 3.0][:{replicas}],"
        f" replicas={replicas}, dt=2e-5, t_end=1e-2, output=dict(every=1e-3, series_every=10), seed=3, backend='cpu',"
        " init='lattice'))\n"
        "b = CpuBackend(sc, initial_state(sc))\n"
        "rec = b.advance(60)\n"
        "np.save(sys.argv[1], np.concatenate([b.state.position.ravel(), b.state.quaternion.ravel(),"
        " np.ravel([r.stress for r in rec])]))\n"
        "print(b.threads)\n")
    out = run_with_threads(script, tmp_path)
    assert [int(words[-1]) for _, words in out.values()] == [1, 2]
    assert np.array_equal(out[1][0], out[2][0])


def test_single_fiber_replicas_without_pairs(cpu):
    scene = build_scene(dict(n_fibers=1, replicas=5, peclet=0.0, dt=1e-4, t_end=1.0, allow_small_box=True, box=[200, 200, 200],
                             output=dict(every=1e-2, series_every=25), seed=2, backend="cpu"))
    state = initial_state(scene)
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    compare_records(ref.advance(60), eng.advance(60), 1e-12)
    compare_states(ref.state, eng.state, 1e-12)


def test_float32_close_to_numpy(cpu):
    scene = _cells_scene(precision="float32")
    state = sheared_start(scene, [5.0, -2.5])
    ref = NumpyBackend(build_scene({**scene.config, "precision": "float64", "backend": "numpy"}), state)
    eng = cpu(scene, state)
    assert eng.dtype == np.float32
    ra, rb = ref.advance(40), eng.advance(40)
    assert rel(eng.state.position, ref.state.position) < 1e-5
    assert rel(eng.state.quaternion, ref.state.quaternion) < 1e-4
    for x, y in zip(ra, rb):
        assert abs(x.order_S - y.order_S) < 1e-4


def same_blowup_as_numpy(cpu, scene):
    """Both backends stop on ``scene`` with the same message, the same last good state, and are left there."""
    state = initial_state(scene)
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    with pytest.raises(BlowUp) as e_ref:
        ref.advance(1000)
    with pytest.raises(BlowUp) as e_cpu:
        eng.advance(1000)
    assert str(e_cpu.value) == str(e_ref.value)
    compare_states(e_ref.value.last_good, e_cpu.value.last_good, 1e-12)
    compare_states(ref.state, eng.state, 1e-12)  # both left at the last good state
    return e_ref.value, e_cpu.value


@pytest.mark.parametrize("replicas", [1, 2])  # fibers shared by the threads; a thread a replica
def test_blowup_last_good_matches_numpy(cpu, replicas):
    scene = build_scene(dict(aspect_ratio=5.0, n_fibers=300, volume_fraction=0.3, init="lattice", dt=5e-5, t_end=1.0,
                             peclet=[1.0, 2.0][:replicas], replicas=replicas, output=dict(every=5e-3, series_every=10), seed=3,
                             backend="cpu"))
    e_ref, e_cpu = same_blowup_as_numpy(cpu, scene)
    assert (e_cpu.step, e_cpu.reason, e_cpu.fibers) == (e_ref.step, e_ref.reason, e_ref.fibers)
    assert e_cpu.last_good.step == e_ref.step - 1


def test_orientation_jump_same_diagnosis_as_numpy(cpu):
    """Rotational noise far too large for dt (D_R* dt = 0.15 at rest, no pairs): the same fiber, step and text."""
    scene = build_scene(dict(n_fibers=40, replicas=2, peclet=0.0, dt=0.15, t_end=100.0, allow_small_box=True, box=[300, 300, 300],
                             output=dict(every=1.5, series_every=10), seed=4, backend="cpu"))
    state = initial_state(scene)
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    with pytest.raises(BlowUp) as e_ref:
        ref.advance(200)
    with pytest.raises(BlowUp) as e_cpu:
        eng.advance(200)
    assert e_ref.value.reason == "orientation"
    assert str(e_cpu.value) == str(e_ref.value) and e_cpu.value.fibers == e_ref.value.fibers
    compare_states(e_ref.value.last_good, e_cpu.value.last_good, 1e-12)


def test_inertial_float64_matches_numpy_with_contacts_shear_and_rebuilds(cpu):
    """The inertial model (appendix A): the exact OU update of velocities and angular velocities, same noise (blocks
    0-2 of each fiber's counter), over 200 steps of two sheared replicas with contacts, LE offsets and rebuilds."""
    scene = inertial_scene(backend="cpu")
    state = sheared_start(scene, [17.3, -31.9])
    assert np.any(state.angular_velocity != 0)  # thermal start
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    assert eng.inertial
    for target in (23, 120, 200):  # calls that end between records
        compare_records(ref.advance(target), eng.advance(target), 1e-12)
    compare_states(ref.state, eng.state, 1e-12)
    assert eng.pair_builds == ref.pair_builds > 0
    assert min(r.contacts for r in ref.observe()) > 0
    assert np.any(ref.state.unwrap_shift != 0)  # fibers crossed the periodic faces
    compare_records(ref.observe(), eng.observe(), 1e-12)
    single = cpu(inertial_scene(backend="cpu", precision="float32"), state)  # float32: close (1e-6 .. 9e-6 measured)
    single.advance(200)
    for name, tol in (("position", 1e-5), ("quaternion", 1e-4), ("velocity_prev", 1e-3), ("angular_velocity", 1e-3)):
        assert rel(getattr(single.state, name), getattr(ref.state, name)) < tol, name


def test_inertial_float32_keeps_the_friction_of_heavy_fibers(cpu):
    """m* = 100 at dt* = 1e-5 (gamma dt ~ 1e-7): in float32, c = exp(-gamma dt) has almost no digits of 1 - c and the
    lab-body round trips of a float32 frame change |v| by ~1e-7 a step; the engine does the step in float64, so a
    float32 run follows the float64 one far closer than the relaxation it must resolve (measured 9e-6 vs 1.8e-4; a
    float32 step gave 1.7e-4, all of it)."""
    config = dict(aspect_ratio=5.0, n_fibers=50, peclet=0.0, dt=1e-5, t_end=1.0, mass=100.0, allow_small_box=True,
                  box=[200, 200, 200], interaction=dict(f_rep=0.0), output=dict(every=0.1), seed=3, backend="cpu")
    double, single = build_scene(config), build_scene({**config, "precision": "float32"})
    state = initial_state(double)
    state.velocity_prev *= 100  # far from equilibrium: the friction dominates the noise
    state.angular_velocity *= 100
    a, b = cpu(double, state), cpu(single, state)
    a.advance(2000)
    b.advance(2000)
    relaxed = rel(a.state.velocity_prev, state.velocity_prev)
    assert relaxed > 1e-4
    assert rel(b.state.velocity_prev, a.state.velocity_prev) < 0.2 * relaxed
    assert rel(b.state.angular_velocity, a.state.angular_velocity) < 0.2 * rel(a.state.angular_velocity, state.angular_velocity)


def test_inertial_blowup_same_diagnosis_as_numpy(cpu):
    """A dense lattice with inertia and a step far too large for the repulsion: same BlowUp and last good state."""
    scene = build_scene(dict(aspect_ratio=5.0, n_fibers=300, volume_fraction=0.3, init="lattice", dt=5e-4, t_end=1.0, peclet=1.0,
                             output=dict(every=5e-2, series_every=10), seed=3, backend="cpu", mass=1e-3))
    same_blowup_as_numpy(cpu, scene)


SMALL = dict(aspect_ratio=5.0, n_fibers=120, volume_fraction=0.1, peclet=2.0, dt=1e-5, t_end=0.003,
             output=dict(every=0.001, series_every=50), seed=11, backend="cpu")


def test_resume_is_exact_and_equals_numpy(cpu, tmp_path):
    check_resume_is_exact(SMALL, tmp_path)


def test_auto_and_cpu_resolve(cpu):
    assert resolve(build_scene({**SMALL, "backend": "auto"})) == "cpu"
    assert resolve(build_scene({**SMALL, "backend": "auto", "mass": 1e-3})) == "cpu"  # the inertial model too
    with pytest.raises(ConfigError, match="precision"):
        build_scene({**SMALL, "backend": "auto", "precision": "float32"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its small box
        flexible = load_scene(Path(__file__).parents[1] / "config/scenes/flexible_example.yaml", overrides={"backend": "auto"})
    assert resolve(flexible) == "cpu"  # the linked-fiber engine (backends/cpu_flexible.py)


def test_inertial_resume_is_exact_and_equals_numpy(cpu, tmp_path):
    """Velocities and angular velocities are checkpointed: a crashed and resumed inertial run is bit-identical."""
    check_resume_is_exact({**SMALL, "mass": 1e-2}, tmp_path)


def test_no_compiler_falls_back_to_numpy_with_one_notice(monkeypatch, tmp_path):
    monkeypatch.setattr(cpu_build, "_LOADED", {})
    monkeypatch.setenv("FIBERPIPE_CACHE", str(tmp_path))
    monkeypatch.setattr(cpu_build, "find_compiler", lambda: None)
    scene = build_scene(SMALL)
    with pytest.warns(UserWarning, match="no C\\+\\+ compiler") as notes:
        backend = backend_for(scene)
    assert len(notes) == 1 and backend.name == "numpy"


def test_compile_failure_falls_back_to_numpy(monkeypatch, tmp_path):
    monkeypatch.setattr(cpu_build, "_LOADED", {})
    monkeypatch.setenv("FIBERPIPE_CACHE", str(tmp_path))
    broken = tmp_path / "broken-cxx"
    broken.write_text("#!/bin/sh\necho 'broken-cxx 1.0'\n[ \"$1\" = --version ] && exit 0\necho 'error: no' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("CXX", str(broken))
    with pytest.warns(UserWarning, match="does not build") as notes:
        backend = backend_for(build_scene({**SMALL, "backend": "auto"}))
    assert len(notes) == 1 and backend.name == "numpy"
    assert not list(tmp_path.glob("*.so")) and not list(tmp_path.glob("*.tmp"))


def test_unwritable_cache_falls_back_to_numpy(monkeypatch, tmp_path):
    monkeypatch.setattr(cpu_build, "_LOADED", {})
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("FIBERPIPE_CACHE", str(blocker / "cache"))  # below a file: cannot be created
    with pytest.warns(UserWarning, match="cannot write to the cache") as notes:
        backend = backend_for(build_scene(SMALL))
    assert len(notes) == 1 and backend.name == "numpy"
