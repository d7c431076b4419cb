"""The compiled CPU backend of the linked-fiber model (backends/cpu_flexible.py over kernels/host_flexible.cpp)
against the NumPy reference (backends/numpy_flexible.py).

The engine keeps NumPy's operation order except in the dense solves (joint forces by block elimination, friction
groups by LU, where NumPy calls LAPACK) and a few libm calls, so one evaluation agrees to ~1e-15 and a trajectory
to round-off for as long as no marginal discrete decision (a contact crossing h_fric, a Coulomb break, the
joint rule) is resolved differently; the scenes below are long enough to exercise every part of the step and
short enough that none is (checked: equal contact, candidate and held counts at every record).
"""
from __future__ import annotations

import warnings

import netCDF4
import numpy as np
import pytest

from conftest import run_with_threads

from fiberpipe.backends import cpu_build
from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.errors import BlowUp
from fiberpipe.engine.flexible import FlexibleState, initial_flexible_state
from fiberpipe.models import backend_for, resolve
from fiberpipe.simulation import run
from fiberpipe.scene import load_scene
from flexible_scenes import DRYING, POSITIONS, RATES, RESUMED, SHEARED, TRAJECTORY_FIELDS, crashed_and_resumed, same_blow_up_as_numpy
from parity import fiber_at_rest_in_its_equilibrium_shape, rel

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")



@pytest.fixture(scope="module")
def cpu():
    try:
        from fiberpipe.backends.cpu_flexible import CpuFlexibleBackend, load_flexible_engine

        load_flexible_engine()
    except cpu_build.EngineUnavailable as exc:
        pytest.skip(f"the CPU engine does not build here: {exc}")
    return CpuFlexibleBackend


def counts(ev) -> tuple[int, ...]:
    return ev.contacts, ev.friction_candidates, ev.friction_contacts, ev.overlaps, ev.capped


def follow(ref, eng, steps: int, chunk: int = 10, tol: float = 1e-12):
    """Advance both in chunks; assert equal counts after every chunk; returns the counts and NumPy's records."""
    seq, records = [], []
    for target in range(chunk, steps + 1, chunk):
        ra, rb = ref.advance(target), eng.advance(target)
        assert [counts(e) for e in ref._eval] == [counts(e) for e in eng._eval], target
        assert [(r.contacts, r.friction_contacts, r.overlaps, r.capped_overlaps) for r in ra] == [
            (r.contacts, r.friction_contacts, r.overlaps, r.capped_overlaps) for r in rb]
        for x, y in zip(ra, rb):
            for name in ("stress", "stress_virial", "stress_stresslet"):  # to tol of the record's stress
                assert np.max(np.abs(getattr(y, name) - getattr(x, name))) <= tol * np.max(np.abs(x.stress)), name
            assert abs(y.elastic_energy - x.elastic_energy) <= tol * x.elastic_energy + 1e-20
            assert abs(y.order_S - x.order_S) <= tol and abs(y.max_overlap - x.max_overlap) <= tol
            assert (y.volume_fraction, y.shear_rate, y.step, y.replica) == (x.volume_fraction, x.shear_rate, x.step, x.replica)
        seq += [counts(e) for e in ref._eval]
        records += ra
    return seq, records


def compare(a: FlexibleState, b: FlexibleState, tol_rates: float = 1e-12) -> None:
    assert a.step == b.step and a.has_history == b.has_history
    for name in POSITIONS:
        assert rel(getattr(a, name), getattr(b, name)) <= 1e-12, name
    for name in RATES:
        assert rel(getattr(a, name), getattr(b, name)) <= tol_rates, name


def test_a_drying_rehydrating_frictional_attracting_run_follows_numpy(cpu):
    sc = load_scene({**DRYING, "n_fibers": 32})
    st = initial_flexible_state(sc)
    ref, eng = NumpyFlexibleBackend(sc, st), cpu(sc, st)
    seq, records = follow(ref, eng, 220)
    compare(ref.state, eng.state)
    assert max(c[2] for c in seq) > 10  # held contacts
    assert max(r.volume_fraction for r in records) > 1.4 * sc.volume_fraction  # dried
    assert eng.pair_builds == ref.pair_builds > 5
    assert [r.shear_rate for r in eng.observe()] == [0.0]  # at rest after t5


@pytest.mark.slow
def test_many_contacts_sparse_in_numpy_dense_groups_here_follow_numpy(cpu):
    """The 48 fibers of the default: > 32 candidates, where NumPy's friction solve goes sparse (SuperLU)."""
    sc = load_scene(DRYING)
    st = initial_flexible_state(sc)
    ref, eng = NumpyFlexibleBackend(sc, st), cpu(sc, st)
    seq, _ = follow(ref, eng, 220)
    compare(ref.state, eng.state)
    assert max(c[1] for c in seq) > 32


def same_records(a, b, order_tol: float = 0.0) -> None:
    """Records equal bitwise, S to ``order_tol`` (NumPy's einsum chooses its own order of the p p sum)."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (x.replica, x.step) == (y.replica, y.step)
        for name, value in x.as_kwargs().items():
            if name == "order_S":
                assert abs(value - y.order_S) <= order_tol, x.step
            else:
                assert np.array_equal(value, getattr(y, name)), (x.step, name)


def numpy_records_of(eng):
    """NumPy's records (NumpyFlexibleBackend._record) of the engine's current state and evaluation arrays."""
    return [NumpyFlexibleBackend._record(eng, r, eng.state, ev) for r, ev in enumerate(eng._eval)]


@pytest.mark.parametrize("cfg", [{**DRYING, "n_fibers": 24, "volume_fraction": 0.03},
                                 {**SHEARED, "n_fibers": 30, "friction": 0.0, "output": {"every": 0.1, "series_every": 7}},
                                 # > 128 fibers and > 8 joints: np.mean's and np.sum's pairwise orders
                                 {**SHEARED, "n_fibers": 130, "segments": 10, "aspect_ratio": 40.0, "box": [160.0] * 3,
                                  "replicas": 1, "dt": 1e-4, "output": {"every": 0.1, "series_every": 25}}],
                         ids=["drying", "sheared-replicas", "long-fibers"])  # fmt: skip
def test_records_made_in_the_engine_are_the_numpy_records_bit_for_bit(cpu, cfg):
    """The records of a many-steps call (one engine call) are those NumPy's _record makes of the engine's own state
    at each record step, bitwise (the same sums in the same order: the stresslet over segments in sequence, E_elas
    in np.sum's and np.mean's pairwise order); S to 1e-15."""
    sc = load_scene(cfg)
    st = initial_flexible_state(sc)
    every = sc.series_every_steps
    whole = cpu(sc, st)
    calls = []
    original = whole._call
    whole._call = lambda *a: calls.append(a) or original(*a)
    records = whole.advance(4 * every + 3)
    assert len(calls) == 1 and len(records) == 5 * sc.replicas and records[-1].step == 4 * every
    stepped = cpu(sc, st)
    expected = []
    for k in range(5):
        stepped.advance(k * every)
        assert np.all([r.step == k * every for r in stepped.observe()])
        same_records(stepped.observe(), numpy_records_of(stepped), order_tol=1e-15)
        expected += stepped.observe()
    same_records(records, expected)
    same_records(whole.observe(), numpy_records_of(whole), order_tol=1e-15)


def test_friction_and_joint_force_passes_follow_numpy(cpu):
    """friction_iterations > 1: friction from the latest joint forces, the joint solve repeated (engine/flexible.py)."""
    sc = load_scene({**DRYING, "n_fibers": 24, "volume_fraction": 0.03, "friction_iterations": 3})
    st = initial_flexible_state(sc)
    ref, eng = NumpyFlexibleBackend(sc, st), cpu(sc, st)
    seq, _ = follow(ref, eng, 100, chunk=20)
    compare(ref.state, eng.state)
    assert seq[-1][2] > 10


@pytest.mark.slow
def test_sheared_replicas_with_coulomb_breaks_follow_numpy(cpu):
    sc = load_scene(SHEARED)
    st = initial_flexible_state(sc)
    ref, eng = NumpyFlexibleBackend(sc, st), cpu(sc, st)
    seq, _ = follow(ref, eng, 200, chunk=25, tol=1e-11)
    compare(ref.state, eng.state, tol_rates=1e-11)  # rates and stress carry 1e-12 of the two dense solves here
    assert any(c[2] < c[1] for c in seq) and all(c[1] > 5 and c[0] > 20 for c in seq)
    assert eng.pair_builds == ref.pair_builds > 0 and np.any(ref.state.unwrap_shift != 0.0)


def test_the_verlet_skin_changes_when_lists_are_built_never_a_bit(cpu):
    """The skin only decides how often the list is rebuilt and how many pairs without force it carries (they add exact
    zeros), so sheared, frictional replicas take the same trajectory, bit for bit, at every skin."""
    states, builds = [], []
    for skin in (0.2, 0.4, 1.5):
        sc = load_scene({**SHEARED, "neighbour": {"skin": skin}})
        eng = cpu(sc, initial_flexible_state(sc))
        eng.advance(200)
        states.append(eng.state)
        builds.append(eng.pair_builds)
    assert builds[0] > builds[1] > builds[2], builds  # e.g. 18, 7 and no rebuild after the first list
    for other in states[1:]:
        for name in POSITIONS + RATES:
            assert np.array_equal(getattr(states[0], name), getattr(other, name)), name


def test_a_new_backend_from_a_state_continues_bit_for_bit(cpu):
    """What a resume does: the lists are rebuilt, pairs beyond the cut-offs add exact zeros."""
    sc = load_scene({**DRYING, "n_fibers": 24, "volume_fraction": 0.03})
    st = initial_flexible_state(sc)
    whole = cpu(sc, st)
    whole.advance(120)
    first = cpu(sc, st)
    first.advance(47)
    second = cpu(sc, first.state)
    second.advance(120)
    a, b = whole.state, second.state
    for name in POSITIONS + RATES:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_resume_through_run_is_exact_and_follows_numpy(cpu, tmp_path):
    sc = load_scene(RESUMED)
    ref = tmp_path / "ref.nc"
    run(sc, ref)
    out = tmp_path / "crash.nc"
    crashed_and_resumed(sc, out)
    reference = tmp_path / "numpy.nc"
    run(load_scene({**RESUMED, "backend": "numpy"}), reference)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b, netCDF4.Dataset(reference) as c:
        for name in TRAJECTORY_FIELDS:
            assert np.array_equal(np.asarray(a[name][:]), np.asarray(b[name][:])), name
            assert rel(np.asarray(a[name][:]), np.asarray(c[name][:])) <= 1e-12, name


def without_variables(path, names) -> None:
    """Rewrite the netCDF file ``path`` without the variables ``names`` (a file of an earlier layout)."""
    old = path.with_name(path.name + ".old")
    path.rename(old)
    with netCDF4.Dataset(old) as src, netCDF4.Dataset(path, "w", format=src.data_model) as dst:
        dst.setncatts({k: src.getncattr(k) for k in src.ncattrs()})
        for name, dim in src.dimensions.items():
            dst.createDimension(name, None if dim.isunlimited() else len(dim))
        for name, var in src.variables.items():
            if name not in names:
                out = dst.createVariable(name, var.dtype, var.dimensions)
                out.setncatts({k: var.getncattr(k) for k in var.ncattrs()})
                out.set_auto_mask(False), var.set_auto_mask(False)
                out[:] = var[:]
    old.unlink()


def test_a_run_begun_without_the_overlap_series_resumes_with_them(cpu, tmp_path):
    """A .part of an earlier layout, without series_overlaps / series_capped_overlaps, resumed by this version: the
    two are added, "not written" (-1) for the entries before the checkpoint, counted from it on; the rest of the file
    is the uninterrupted run's."""
    from fiberpipe.io.trajectory import part_path

    sc = load_scene(RESUMED)
    ref = tmp_path / "ref.nc"
    run(sc, ref)
    out = tmp_path / "old.nc"
    new = ("series_overlaps", "series_capped_overlaps")
    with pytest.raises(RuntimeError):
        run(sc, out, progress=lambda step, total: (_ for _ in ()).throw(RuntimeError("crash")) if step >= 40 else None)
    with netCDF4.Dataset(part_path(out)) as ds:
        before = int(np.count_nonzero(np.asarray(ds["series_step"][:]) >= 0))
    without_variables(part_path(out), new)
    run(sc, out, resume=True)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b:
        for name in TRAJECTORY_FIELDS:
            if name not in new:
                assert np.array_equal(np.asarray(a[name][:]), np.asarray(b[name][:])), name
        for name in new:
            got, want = np.asarray(b[name][:]), np.asarray(a[name][:])
            rewritten = np.flatnonzero(got >= 0)
            assert 0 < rewritten[0] <= before and np.all(got[:rewritten[0]] == -1), name
            assert np.array_equal(got[rewritten[0]:], want[rewritten[0]:]) and np.all(want >= 0), name


def test_replicas_are_each_their_own_run(cpu):
    sc = load_scene({**DRYING, "n_fibers": 24, "volume_fraction": 0.03, "replicas": 2})
    st = initial_flexible_state(sc)
    both = cpu(sc, st)
    both.advance(60)
    one = load_scene({**DRYING, "n_fibers": 24, "volume_fraction": 0.03})
    for r in range(2):
        alone = cpu(one, FlexibleState(**{k: (v[r:r + 1] if isinstance(v, np.ndarray) else v) for k, v in vars(st).items()}))
        alone.advance(60)
        for name in POSITIONS + RATES:
            assert np.array_equal(getattr(alone.state, name)[0], getattr(both.state, name)[r]), (r, name)


def test_equilibrium_shape_is_kept_at_rest(cpu):
    sc, st = fiber_at_rest_in_its_equilibrium_shape()
    eng = cpu(sc, st)
    eng.advance(500)
    assert np.max(np.abs(eng.state.position - st.position)) < 1e-12
    assert np.max(np.abs(eng.state.quaternion - st.quaternion)) < 1e-12


def test_blow_up_has_the_numpy_diagnosis_and_last_good_state(cpu):
    ref, eng, want, got = same_blow_up_as_numpy(cpu)
    compare(want.last_good, got.last_good)
    compare(ref.state, eng.state)  # both left at the last good state


def test_auto_resolves_to_the_engine_and_cpu_falls_back_without_a_compiler(cpu, monkeypatch, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert resolve(load_scene({**DRYING, "backend": "auto"})) == "cpu"
    monkeypatch.setattr(cpu_build, "_LOADED", {})
    monkeypatch.setenv("FIBERPIPE_CACHE", str(tmp_path))
    monkeypatch.setattr(cpu_build, "find_compiler", lambda: None)
    sc = load_scene(DRYING)
    with pytest.warns(UserWarning, match="no C\\+\\+ compiler") as notes:
        backend = backend_for(sc)
    assert len([n for n in notes if "compiler" in str(n.message)]) == 1 and backend.name == "numpy"


@pytest.mark.slow  # the random start of 400 fibers takes ~8 s here
@pytest.mark.parametrize("replicas", [1, 2])  # a lone large replica splits its fibers; replicas take a thread each
def test_results_do_not_depend_on_the_number_of_threads(cpu, tmp_path, replicas):
    script = (
        "import numpy as np, sys, warnings\n"
        "warnings.simplefilter('ignore')\n"
        "from fiberpipe.scene import load_scene\n"
        "from fiberpipe.engine.flexible import initial_flexible_state\n"
        "from fiberpipe.backends.cpu_flexible import CpuFlexibleBackend\n"
        f"sc = load_scene({{**{SHEARED!r}, 'n_fibers': 400, 'box': [140.0] * 3, 'replicas': {replicas}}})\n"
        "b = CpuFlexibleBackend(sc, initial_flexible_state(sc))\n"
        "rec = b.advance(60)\n"
        "s = b.state\n"
        "np.save(sys.argv[1], np.concatenate([s.position.ravel(), s.quaternion.ravel(), s.joint_force.ravel(),"
        " np.ravel([r.stress for r in rec])]))\n"
        "print(b.threads, sum(e.friction_contacts for e in b._eval))\n")
    out = run_with_threads(script, tmp_path)
    assert [int(words[-2]) for _, words in out.values()] == [1, 2] and all(int(w[-1]) > 0 for _, w in out.values())
    assert np.array_equal(out[1][0], out[2][0])


def test_a_non_finite_state_has_the_numpy_diagnosis(cpu):
    """A NaN in one fiber's AB2 history: the first step makes it non-finite; the same step, reason and last good
    state as NumPy. The fibers named differ: NumPy solves all friction groups in one dense system, whose
    elimination carries the NaN (0 x NaN) into every group, while here each group is solved alone, so only the
    fibers the NaN reaches through forces are named (a subset of NumPy's)."""
    sc = load_scene({**DRYING, "n_fibers": 24, "volume_fraction": 0.03})
    st = initial_flexible_state(sc)
    ref = NumpyFlexibleBackend(sc, st)
    ref.advance(5)
    bad = ref.state
    bad.velocity_prev[0, 7, 1] = np.nan
    results = []
    for backend in (NumpyFlexibleBackend(sc, bad), cpu(sc, bad)):
        with pytest.raises(BlowUp) as info:
            backend.advance(20)
        results.append(info.value)
    want, got = results
    assert want.reason == got.reason == "nan" and (got.step, got.replica) == (want.step, want.replica) == (6, 0)
    assert 7 in got.fibers and set(got.fibers) <= set(want.fibers)
    assert str(got).split("fibers")[0] == str(want).split("fibers")[0]
    assert got.last_good.step == want.last_good.step == 5
    for name in POSITIONS + RATES:  # the injected NaN included
        assert np.array_equal(getattr(got.last_good, name), getattr(want.last_good, name), equal_nan=True), name
