"""The CuPy backend run on the CPU: its kernels' per-fiber bodies compiled for the host, cupy replaced by a stub.

tests/kernels/host_harness.cu emulates every kernel of kernels/rigid.cu serially with the very same per-fiber code
(fiber_integrate, fiber_list, fiber_forces); a stub ``cupy`` (numpy arrays, kernels called through ctypes,
graph capture recorded and replayed) lets fiberpipe.backends.cupy_backend run unchanged. This checks the
backend's host logic (layouts, ping-pong counters, records, snapshots, replays, blow-up handling) and the
kernels' formulas against the NumPy reference without a GPU; only the reductions, atomics and the real
graph are left to tests/test_gpu_backend.py. Needs nvcc (as a host compiler driver); marked slow.
"""
from __future__ import annotations

import ctypes
import importlib
import shutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import fiberpipe
from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.errors import BlowUp
from fiberpipe.engine.initial import initial_state
from fiberpipe.scene import build_scene
from fiberpipe.backends.rigid_layout import RP_FORCE_UNIT, RP_MAX_TURN_COS
from parity import (check_batch_equals_each_alone, check_layout_changes_no_bit, check_resume_is_exact, check_step_layouts_agree, compare_records,
                    compare_states, inertial_scene, rel, sheared_start)

pytestmark = pytest.mark.slow

KERNELS = Path(fiberpipe.__file__).parent / "kernels"
HARNESS = Path(__file__).resolve().parent / "kernels" / "host_harness.cu"


@pytest.fixture(scope="module")
def host_library(tmp_path_factory):
    nvcc = shutil.which("nvcc")
    if nvcc is None:
        pytest.skip("nvcc is not available")
    out = tmp_path_factory.mktemp("fp_host") / "libfiberpipe_host.so"
    cmd = [nvcc, "-std=c++17", "-Xcompiler", "-fPIC", "-shared", f"-I{KERNELS}", str(HARNESS), "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        pytest.fail(f"host harness does not build:\n{res.stderr}")
    return ctypes.CDLL(str(out))


# ---- a stub of the parts of cupy the backend uses ------------------------------------------------------------------
def _fake_cupy(lib):
    cp = types.ModuleType("cupy")
    stack: list = []

    class Stream:
        def __init__(self, null=False, non_blocking=False, ptds=False, priority=None):
            self.ptr = 0
            self.capture = None

        def __enter__(self):
            stack.append(self)
            return self

        def __exit__(self, *exc):
            stack.pop()

        def synchronize(self):
            pass

        def begin_capture(self, mode=None):
            self.capture = []

        def end_capture(self):
            calls, self.capture = self.capture, None
            return Graph(calls)

    class Graph:
        def __init__(self, calls):
            self.calls = calls

        def launch(self, stream=None):
            for call in self.calls:
                call()

    def convert(a):
        if isinstance(a, np.ndarray):
            return ctypes.c_void_p(a.ctypes.data)
        if isinstance(a, (np.int32, int)):
            return ctypes.c_int(int(a))
        if isinstance(a, np.uint32):
            return ctypes.c_uint(int(a))
        if isinstance(a, (np.float64, float)):
            return ctypes.c_double(float(a))
        if isinstance(a, np.int64):
            return ctypes.c_longlong(int(a))
        raise TypeError(f"unsupported kernel argument {type(a)}")

    class Kernel:
        def __init__(self, fn):
            self.fn = fn

        def __call__(self, grid, block, args, **kw):
            grid = tuple(grid) + (1,) * (2 - len(grid))
            c_args = [ctypes.c_int(grid[0]), ctypes.c_int(grid[1]), ctypes.c_int(block[0])] + [convert(a) for a in args]
            keep = list(args)

            def call():
                self.fn(*c_args)
                return keep

            current = stack[-1] if stack else None
            if current is not None and current.capture is not None:
                current.capture.append(call)
            else:
                call()

    class RawModule:
        def __init__(self, code=None, options=(), name_expressions=()):
            assert "#include \"" not in code
            self.options = options

        def get_function(self, name):
            if name.startswith("fp::"):
                kernel, targs = name[4:-1].split("<")
                targs = [a.strip() for a in targs.split(",")]
                symbol = "_".join([f"h_{kernel}", targs[0][0]] + targs[1:])
                if hasattr(lib, symbol):
                    return Kernel(getattr(lib, symbol))
            return lambda *a, **k: (_ for _ in ()).throw(NotImplementedError(name))

    cuda = types.SimpleNamespace(Stream=Stream, runtime=types.SimpleNamespace(getDeviceCount=lambda: 1))
    cp.cuda = cuda
    cp.RawModule = RawModule
    cp.zeros = np.zeros
    cp.empty_like = np.empty_like
    cp.asarray = lambda a, dtype=None: np.array(a, dtype=dtype, copy=True)
    cp.asnumpy = lambda a, stream=None: np.array(a, copy=True)
    cp.copyto = np.copyto
    cp.argsort = lambda a: np.argsort(a, kind="stable")
    cp.arange, cp.empty, cp.repeat = np.arange, np.empty, np.repeat
    return cp


@pytest.fixture
def cupy_backend(host_library, monkeypatch):
    monkeypatch.setitem(sys.modules, "cupy", _fake_cupy(host_library))
    sys.modules.pop("fiberpipe.backends.cupy_backend", None)
    module = importlib.import_module("fiberpipe.backends.cupy_backend")
    module._MODULES.clear()
    yield module
    sys.modules.pop("fiberpipe.backends.cupy_backend", None)


def _scene(**kw):
    base = dict(n_fibers=800, volume_fraction=0.05, peclet=[1.0, 3.0], replicas=2, dt=5e-6, t_end=1e-3, init="random",
                output=dict(every=1e-4, series_every=10), seed=11)
    base.update(kw)
    return build_scene(base)


@pytest.mark.parametrize("merged", [True, False])
def test_float64_matches_numpy_with_cells_shear_and_offset(cupy_backend, merged):
    scene = _scene()
    state = sheared_start(scene, [17.3, -31.9])
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=8, check_every=32, merged=merged)
    assert [geo[1] for geo in gpu.cell_geometry] == [False, False]  # the cell-list path, not all pairs
    for target in (40, 100, 200):
        ra, rb = ref.advance(target), gpu.advance(target)
        compare_records(ra, rb, 1e-12)
    diffs = compare_states(ref.state, gpu.state, 1e-12)
    assert gpu.pair_builds == ref.pair_builds and ref.pair_builds > 0, (gpu.pair_builds, ref.pair_builds, diffs)
    compare_records(ref.observe(), gpu.observe(), 1e-12)
    assert gpu.timings["graph_launches"] > 0
    print(diffs)


LAYOUT_CASES = {  # scene, backend options, stops
    "two-launch step": (lambda: _scene(n_fibers=400), {}, (40, 100, 160)),
    "three-launch step": (lambda: _scene(n_fibers=400), {"merged": False}, (40, 100, 160)),
    "inertial": (lambda: inertial_scene(backend="cupy"), {}, (40, 100, 160)),
    "split integrator": (lambda: _scene(integrator="split", dt=1e-4, n_fibers=200, volume_fraction=0.06), {}, (20, 40, 60)),
}


@pytest.mark.parametrize("integrator", ["ab2", "split"])
def test_rebuild_inside_the_step_changes_no_bit(cupy_backend, integrator):
    """The rebuild inside the step (k_forces; k_stiff_share for the split integrator) = the rebuild in its own launch
    (k_build_list), bit for bit, with shear, offsets, several rebuilds and the cell-ordered layout."""
    scene = _scene(integrator=integrator, dt=1e-4 if integrator == "split" else 5e-6, n_fibers=200, volume_fraction=0.06)
    state = sheared_start(scene, [17.3, -31.9])
    check_step_layouts_agree(lambda merged: cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=16,
                                                                     merged=merged), (20, 40, 60))


@pytest.mark.parametrize("case", list(LAYOUT_CASES))
def test_cell_order_changes_no_bit(cupy_backend, case):
    """Issue 20's layout: fibers sorted by cell at rebuilds (and once scrambled at random) give the unsorted run's
    states, records, rebuild counts and observation bit for bit, on both step layouts, inertial and split."""
    make_scene, options, stops = LAYOUT_CASES[case]
    scene = make_scene()
    state = sheared_start(scene, [17.3, -31.9])

    def make(cell_order):
        return cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=16, cell_order=cell_order, **options)

    check_layout_changes_no_bit(make, scene, state, stops)


def test_a_batch_of_independent_seeds_matches_each_run_alone(cupy_backend):
    """A seed list (a workflow batch): each device replica draws its own (seed, 0) stream, so replica r equals the
    NumPy run of seed_r alone (the kernel reads the key per replica, not the launch's replica index)."""
    scene = _scene(seed=[23, 5], peclet=[1.0, 3.0])
    state = initial_state(scene)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=8, check_every=32)
    gpu.advance(60)
    for r, (seed, pe) in enumerate([(23, 1.0), (5, 3.0)]):
        alone = _scene(seed=seed, peclet=pe, replicas=1)
        ref = NumpyBackend(alone, initial_state(alone))
        ref.advance(60)
        assert rel(gpu.state.position[r], ref.state.position[0]) <= 1e-12
        assert rel(gpu.state.quaternion[r], ref.state.quaternion[0]) <= 1e-12


def test_a_batch_equals_each_member_alone_bit_for_bit(cupy_backend):
    """With the cell-ordered layout (sorted whenever any member rebuilt) a batch's member is the member run alone on
    the same backend to the bit, records included."""
    base = dict(n_fibers=400, volume_fraction=0.05, dt=5e-6, t_end=1e-3, init="random", output=dict(every=1e-4, series_every=10))
    check_batch_equals_each_alone(lambda scene, state: cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=8,
                                                                              check_every=32),
                                  base, [(23, 1.0), (5, 3.0)], 100)


def test_float64_dense_lattice_all_pairs_euler_history(cupy_backend):
    scene = build_scene(dict(n_fibers=1000, volume_fraction=0.3, init="lattice", dt=1e-6, t_end=1e-3, peclet=1.0,
                             output=dict(every=1e-4, series_every=7), seed=5))
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=5, check_every=20)
    assert gpu.cell_geometry[0][1]  # brute force: the box holds fewer than 3 cells a side
    compare_records(ref.advance(53), gpu.advance(53), 1e-12)
    compare_states(ref.state, gpu.state, 1e-12)


def test_float32_close_to_numpy(cupy_backend):
    scene = _scene(precision="float32", backend="cupy")
    state = sheared_start(scene, [5.0, -2.5])
    ref = NumpyBackend(build_scene({**scene.config, "precision": "float64", "backend": "numpy"}), state)
    gpu = cupy_backend.CupyBackend(scene, state)
    assert gpu.dtype == np.float32
    ra, rb = ref.advance(60), gpu.advance(60)
    a, b = ref.state, gpu.state
    assert rel(b.position, a.position) < 1e-5
    assert rel(b.quaternion, a.quaternion) < 1e-4
    for x, y in zip(ra, rb):
        assert abs(x.order_S - y.order_S) < 1e-4
        assert abs(x.stress[2] - y.stress[2]) < 1e-3 * max(1.0, np.max(np.abs(x.stress)))


@pytest.mark.parametrize("merged", [True, False])
def test_list_overflow_is_replayed_exactly(cupy_backend, merged):
    scene = _scene()
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=16, list_capacity=2, merged=merged)
    assert gpu.K > 2  # grown at the initial build
    ref.advance(10)
    gpu.advance(10)
    # shrink the lists again and force a rebuild inside the next chunk: it overflows and must be redone
    gpu.K = 1
    gpu._allocate_lists()
    gpu.repu[:, cupy_backend.RU_FORCE_REBUILD] = 1
    gpu.repu[:, cupy_backend.RU_REBUILD] = 0  # so that the next integrate step keeps the request
    compare_records(ref.advance(40), gpu.advance(40), 1e-12)
    assert gpu.timings["replays"] >= 1 and gpu.K > 1
    compare_states(ref.state, gpu.state, 1e-12)


@pytest.mark.parametrize("merged", [True, False])
def test_blowup_last_good_matches_numpy(cupy_backend, merged):
    scene = build_scene(dict(n_fibers=1000, volume_fraction=0.3, init="lattice", dt=5e-5, t_end=1.0, peclet=1.0,
                             output=dict(every=5e-3, series_every=10), seed=3))
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=64, merged=merged)
    with pytest.raises(BlowUp) as e_ref:
        ref.advance(1000)
    with pytest.raises(BlowUp) as e_gpu:
        gpu.advance(1000)
    assert e_gpu.value.step == e_ref.value.step
    assert e_gpu.value.last_good.step == e_ref.value.last_good.step == e_ref.value.step - 1
    assert rel(e_gpu.value.last_good.position, e_ref.value.last_good.position) < 1e-12
    assert gpu.state.step == ref.state.step


def test_single_fiber_replicas(cupy_backend):
    scene = build_scene(dict(n_fibers=1, replicas=5, peclet=0.0, dt=1e-4, t_end=1.0, allow_small_box=True, box=[200, 200, 200],
                             output=dict(every=1e-2, series_every=25), seed=2))
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64")
    compare_records(ref.advance(120), gpu.advance(120), 1e-12)
    compare_states(ref.state, gpu.state, 1e-12)


@pytest.mark.parametrize("stress,noise", [("spheroid", "euler"), ("spheroid", "ab2"), ("thesis", "euler")])
def test_float64_stress_forms_and_noise_schemes(cupy_backend, stress, noise):
    """stress: spheroid (Kim-Karrila stresslet with the contact-torque rotation, lambda Brownian stress) and
    noise: euler (Brownian increment outside the AB2 history) in the kernels = NumPy, with contacts and shear."""
    scene = _scene(stress=stress, noise=noise, peclet=[1.0, 10.0], n_fibers=300, volume_fraction=0.08)
    state = sheared_start(scene, [3.1, -7.7])
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=16)
    for target in (20, 40):
        compare_records(ref.advance(target), gpu.advance(target), 1e-12)
    assert max(r.contacts for r in ref.observe()) > 0  # contact torques enter p_dot of the stresslet
    compare_states(ref.state, gpu.state, 1e-12)
    compare_records(ref.observe(), gpu.observe(), 1e-12)


def test_orientation_jump_limit_is_per_replica(cupy_backend):
    """A replica whose Brownian step is large (D_R* dt = 0.01) runs where the fixed 0.5 rad check tripped; the
    kernel reads each replica's own limit (RP_MAX_TURN_COS) as NumPy does."""
    scene = build_scene(dict(n_fibers=300, peclet=[1e-3, 1e-3], replicas=2, dt=1e-2, t_end=1.0, volume_fraction=0.002,
                             interaction=dict(f_rep=0.0), output=dict(every=0.2, series_every=5), seed=4, noise="euler"))
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=5, check_every=10)
    assert np.allclose(gpu.rprm[:, RP_MAX_TURN_COS], ref.model.max_turn_cos)
    compare_records(ref.advance(30), gpu.advance(30), 1e-12)
    compare_states(ref.state, gpu.state, 1e-12)



@pytest.mark.parametrize("merged", [True, False])
def test_inertial_float64_matches_numpy(cupy_backend, merged):
    """The inertial model (appendix A) in k_integrate (fiber_integrate_inertial): 200 steps of two sheared replicas
    with contacts, rebuilds and LE offsets, graph chunks and records between calls = NumPy to 1e-12."""
    scene = inertial_scene(backend="cupy")
    state = sheared_start(scene, [17.3, -31.9])
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=8, check_every=32, merged=merged)
    for target in (23, 120, 200):
        compare_records(ref.advance(target), gpu.advance(target), 1e-12)
    compare_states(ref.state, gpu.state, 1e-12)
    assert gpu.pair_builds == ref.pair_builds > 0
    assert gpu.timings["graph_launches"] > 0
    compare_records(ref.observe(), gpu.observe(), 1e-12)
    single = cupy_backend.CupyBackend(inertial_scene(backend="cupy", precision="float32"), state, merged=merged)
    single.advance(200)
    for name, tol in (("position", 1e-5), ("quaternion", 1e-4), ("velocity_prev", 1e-3), ("angular_velocity", 1e-3)):
        assert rel(getattr(single.state, name), getattr(ref.state, name)) < tol, name


def test_inertial_list_overflow_replay_keeps_the_velocities(cupy_backend):
    """A chunk redone after a list overflow restores the angular velocities from the snapshot too."""
    scene = inertial_scene(backend="cupy")
    state = sheared_start(scene, [3.0, -5.0])
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=16)
    ref.advance(10)
    gpu.advance(10)
    gpu.K = 1
    gpu._allocate_lists()
    gpu.repu[:, cupy_backend.RU_FORCE_REBUILD] = 1
    gpu.repu[:, cupy_backend.RU_REBUILD] = 0
    compare_records(ref.advance(40), gpu.advance(40), 1e-12)
    assert gpu.timings["replays"] >= 1
    compare_states(ref.state, gpu.state, 1e-12)


def test_inertial_resume_is_exact(cupy_backend, tmp_path):
    """Through simulation.run on the (emulated) cupy backend: a crashed and resumed inertial run equals the
    uninterrupted one bit for bit (velocities and angular velocities are in the checkpoint) and NumPy to 1e-12."""
    config = dict(aspect_ratio=5.0, n_fibers=120, volume_fraction=0.1, peclet=2.0, dt=1e-4, t_end=0.03, mass=1e-2,
                  output=dict(every=0.01, series_every=50), seed=11, backend="cupy", precision="float64")
    check_resume_is_exact(config, tmp_path, names=("center", "quaternion", "unwrapped_center", "series_stress"))


def test_per_replica_force_units_of_the_thermal_law(cupy_backend):
    """interaction.units: thermal with a list of Pe: each replica's f_rep, f_att in F_s differ (RP_FORCE_UNIT, the
    replica's k_B T / b); the kernels follow NumPy with contacts in both replicas."""
    scene = _scene(peclet=[0.05, 0.4], n_fibers=300, volume_fraction=0.08, neighbour=dict(skin=1.5), max_overlap=1.5,
                   interaction=dict(f_rep=0.5, a_rep=3.0, f_att=0.05, cutoff=1.0, units="thermal"))
    state = sheared_start(scene, [3.1, -7.7])
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=16)
    assert np.array_equal(gpu.rprm[:, RP_FORCE_UNIT], scene.force_unit_factors())
    for target in (20, 40):
        compare_records(ref.advance(target), gpu.advance(target), 1e-12)
    assert min(r.contacts for r in ref.observe()) > 0
    compare_states(ref.state, gpu.state, 1e-12)



@pytest.mark.parametrize("merged", [True, False])
def test_split_integrator_float64_matches_numpy(cupy_backend, merged):
    """integrator: split in the kernels (k_stiff_share, then relax_pair inside k_forces; three launches a step with
    the rebuild in k_stiff_share, four with k_build_list) = NumPy, with stiff contacts (dt = 1e-4, 5x the AB2 limit),
    shear, Lees-Edwards offsets, graph replays and a replay from a snapshot (check_every)."""
    scene = _scene(integrator="split", dt=1e-4, peclet=[1.0, 3.0], n_fibers=200, volume_fraction=0.06)
    state = sheared_start(scene, [3.1, -7.7])
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=4, check_every=16, merged=merged)
    for target in (20, 40):
        compare_records(ref.advance(target), gpu.advance(target), 1e-10)
    assert max(r.contacts for r in ref.observe()) > 0
    compare_states(ref.state, gpu.state, 1e-10)
    compare_records(ref.observe(), gpu.observe(), 1e-10)


def test_split_integrator_dense_lattice_all_pairs(cupy_backend):
    scene = build_scene(dict(n_fibers=300, aspect_ratio=5.0, volume_fraction=0.3, init="lattice", dt=2e-5, t_end=1e-2, peclet=0.0,
                             output=dict(every=1e-4, series_every=7), seed=5, integrator="split"))
    state = initial_state(scene)
    ref = NumpyBackend(scene, state)
    gpu = cupy_backend.CupyBackend(scene, state, precision="float64", graph_steps=5, check_every=20)
    compare_records(ref.advance(60), gpu.advance(60), 1e-10)
    compare_states(ref.state, gpu.state, 1e-10)
