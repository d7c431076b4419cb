"""Replicas of one linked-fiber run that differ in friction and attraction (``friction``, ``attraction`` as lists of
one value per replica, flexible_scene.py): the scene's checks, each replica's file, and each replica of a batch being
exactly the run of its own scene alone, on the NumPy backend and the compiled CPU engine (the device step's
emulation: tests/test_gpu_flexible_step.py).

The batch mixes frictionless and frictional, attracting and purely repulsive replicas on the attracting,
frictional, sheared scene of the parity tests (Coulomb breaks, Lees-Edwards crossings, Verlet rebuilds).
"""
from __future__ import annotations

import netCDF4
import numpy as np
import pytest
import yaml

from flexible_scenes import POSITIONS, RATES, SHEARED

from fiberpipe.backends import cpu_build
from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.flexible import initial_flexible_state, model_plan, replica_models
from fiberpipe.scene import ConfigError, load_scene
from fiberpipe.simulation import run

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")

SEEDS, MU, A_N = [3, 4, 5], [15.0, 0.0, 5.0], [50.0, 50.0, 0.0]
BATCH = {**SHEARED, "n_fibers": 40, "box": [52.0] * 3, "replicas": 3, "seed": SEEDS, "friction": MU, "attraction": A_N}


def alone(r: int) -> dict:
    """Replica r of BATCH as a scene of its own."""
    return {**BATCH, "replicas": 1, "seed": SEEDS[r], "friction": MU[r], "attraction": A_N[r]}


def test_lists_need_one_valid_value_per_replica():
    with pytest.raises(ConfigError, match=r"'friction'.*one value per replica \(3\), got 2"):
        load_scene({**BATCH, "friction": [1.0, 2.0]})
    with pytest.raises(ConfigError, match=r"'attraction'.*must be in \[0.0, inf\], got -1.0"):
        load_scene({**BATCH, "attraction": [1.0, -1.0, 2.0]})
    with pytest.raises(ConfigError, match=r"'friction'.*a number"):
        load_scene({**BATCH, "friction": [1.0, "high", 2.0]})


def test_a_shared_value_is_asked_for_by_replica_where_they_differ():
    sc = load_scene(BATCH)
    with pytest.raises(ValueError, match=r"differ in friction \(15, 0, 5\).*for_replica"):
        sc.friction
    assert (sc.for_replica(1).friction, sc.for_replica(2).attraction) == (0.0, 0.0)
    assert sc.frictions == tuple(MU) and sc.attractions == tuple(A_N)
    same = load_scene({**BATCH, "friction": 15.0, "attraction": [50.0] * 3})
    assert same.uniform_replicas and same.friction == 15.0 and same.for_replica(2) is same
    models = replica_models(sc)
    assert [(m.mu, m.law[2]) for m in models] == list(zip(MU, A_N))
    assert len(set(map(id, replica_models(same)))) == 1
    # the densest-holding limit is the strongest attraction's; the run log names every replica's values
    assert sc.contact_dt_limit == load_scene(alone(0)).contact_dt_limit < load_scene(alone(2)).contact_dt_limit
    log = "\n".join(model_plan(sc))
    assert "A_N = 50, 50, 0 per replica" in log and "mu = 15, 0, 5 per replica" in log


def test_each_replica_file_names_its_own_scene(tmp_path):
    sc = load_scene({**BATCH, "t_end": 0.002, "output": {"every": 0.001, "series_every": 5}, "backend": "numpy"})
    summary = run(sc, tmp_path / "traj.nc")
    for r, path in enumerate(summary.outputs):
        with netCDF4.Dataset(path) as ds:
            assert (float(ds.friction), float(ds.attraction), int(ds.seed)) == (MU[r], A_N[r], SEEDS[r])
            own = load_scene(yaml.safe_load(ds.scene))
            assert (own.replicas, own.friction, own.attraction) == (1, MU[r], A_N[r])


def _each_replica_is_its_own_run(make, steps: int) -> None:
    sc = load_scene(BATCH)
    batch = make(sc, initial_flexible_state(sc))
    batch.advance(steps)
    held = []
    for r in range(3):
        one = load_scene(alone(r))
        single = make(one, initial_flexible_state(one))
        single.advance(steps)
        for name in POSITIONS + RATES:
            assert np.array_equal(getattr(single.state, name)[0], getattr(batch.state, name)[r]), (r, name)
        ev = single._eval[0]
        assert (ev.contacts, ev.friction_contacts) == (batch._eval[r].contacts, batch._eval[r].friction_contacts)
        held.append(ev.friction_contacts)
    # the replicas did differ: friction holds contacts only where mu > 0, and the attraction makes more contacts
    assert held[1] == 0 and held[0] > 0 and held[2] > 0, held


def test_numpy_replicas_with_their_own_friction_and_attraction_are_each_their_own_run():
    _each_replica_is_its_own_run(NumpyFlexibleBackend, 40)


def test_engine_replicas_with_their_own_friction_and_attraction_are_each_their_own_run():
    try:
        from fiberpipe.backends.cpu_flexible import CpuFlexibleBackend, load_flexible_engine

        load_flexible_engine()
    except cpu_build.EngineUnavailable as exc:
        pytest.skip(f"the CPU engine does not build here: {exc}")
    _each_replica_is_its_own_run(CpuFlexibleBackend, 120)
