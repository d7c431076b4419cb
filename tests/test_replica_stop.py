"""A blow-up in one replica of a batch of independent runs (a list of seeds) stops that replica only
(fiberpipe.simulation.run): its last good frame is kept in its ``.failed`` file, the others finish exactly as
their own runs alone, a resume keeps the stopped replica stopped, and the run ends with ReplicasStopped naming it.
Replicas that are streams of one seed still stop together (their noise depends on their place in the run).

The failing replica is a real one: the attracting, frictional, sheared linked-fiber scene of the parity tests with
one replica's A_N x 40, which pulls segments into a runaway overlap within two steps at dt* = 2e-4.
"""
from __future__ import annotations

import netCDF4
import numpy as np
import pytest

from flexible_scenes import SHEARED

from fiberpipe.engine.errors import BlowUp, ReplicasStopped
from fiberpipe.scene import load_scene
from fiberpipe.simulation import run

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")

SEEDS = [3, 4, 5]
BATCH = {**SHEARED, "n_fibers": 40, "box": [52.0] * 3, "replicas": 3, "seed": SEEDS, "attraction": [50.0, 2000.0, 50.0],
         "t_end": 0.016, "output": {"every": 0.004, "series_every": 5}, "backend": "numpy"}  # fmt: skip
FIELDS = ("center", "quaternion", "unwrapped_center", "le_offset", "series_stress", "series_elastic_energy", "step")


def alone(r: int) -> dict:
    return {**BATCH, "replicas": 1, "seed": SEEDS[r], "attraction": BATCH["attraction"][r]}


def same_file(a, b) -> None:
    with netCDF4.Dataset(a) as x, netCDF4.Dataset(b) as y:
        for name in FIELDS:
            if name in x.variables:
                assert np.array_equal(np.asarray(x[name][:]), np.asarray(y[name][:])), name


@pytest.mark.parametrize("backend", ["numpy", "cpu"])
def test_a_blown_up_replica_stops_alone_and_the_others_finish_as_their_own_runs(tmp_path, backend):
    if backend == "cpu":
        from fiberpipe.backends import cpu_build
        from fiberpipe.backends.cpu_flexible import load_flexible_engine

        try:
            load_flexible_engine()
        except cpu_build.EngineUnavailable as exc:
            pytest.skip(f"the CPU engine does not build here: {exc}")
    with pytest.raises(ReplicasStopped) as stop:
        run(load_scene({**BATCH, "backend": backend}), tmp_path / "batch" / "traj.nc")
    exc = stop.value
    assert len(exc.stopped) == 1 and exc.stopped[0].startswith("replica 1 (seed 4): runaway overlap at step 2 (replica 1)")
    assert "traj_r001.failed.nc" in exc.stopped[0] and isinstance(exc, BlowUp)
    assert [p.name for p in exc.finished] == ["traj_r000.nc", "traj_r002.nc"]
    for r in (0, 2):
        single = tmp_path / f"alone{r}" / "traj.nc"
        run(load_scene({**alone(r), "backend": backend}), single)
        same_file(single, tmp_path / "batch" / f"traj_r{r:03d}.nc")
    with netCDF4.Dataset(tmp_path / "batch" / "traj_r001.failed.nc") as ds:
        assert list(np.asarray(ds["step"][:])) == [0, 1]  # the start and the last good step
        assert np.all(np.isfinite(np.asarray(ds["center"][:])))
    assert not (tmp_path / "batch" / "traj.nc.ckpt.npz").exists()


def test_a_resume_after_a_replica_stopped_keeps_it_stopped_and_gives_the_same_files(tmp_path):
    class Crash(Exception):
        pass

    def crash(step, total):
        if step >= 40:
            raise Crash

    out = tmp_path / "crash" / "traj.nc"
    with pytest.raises(Crash):
        run(load_scene(BATCH), out, progress=crash)
    assert (tmp_path / "crash" / "traj_r001.failed.nc").exists() and not (tmp_path / "crash" / "traj_r001.nc.part").exists()
    with pytest.raises(ReplicasStopped) as stop:
        run(load_scene(BATCH), out, resume=True)
    assert len(stop.value.stopped) == 1 and stop.value.stopped[0].startswith("replica 1 (seed 4)")
    with pytest.raises(ReplicasStopped):
        run(load_scene(BATCH), tmp_path / "whole" / "traj.nc")
    for r in (0, 2):
        same_file(tmp_path / "whole" / f"traj_r{r:03d}.nc", tmp_path / "crash" / f"traj_r{r:03d}.nc")


def test_replicas_that_are_streams_of_one_seed_stop_together(tmp_path):
    streams = {**BATCH, "seed": 3}
    with pytest.raises(BlowUp) as stop:
        run(load_scene(streams), tmp_path / "traj.nc")
    assert not isinstance(stop.value, ReplicasStopped) and "(replica 1)" in str(stop.value)
    assert sorted(p.name for p in tmp_path.glob("*.nc")) == [f"traj_r{r:03d}.failed.nc" for r in range(3)]


def test_a_start_that_fails_its_check_raises_the_diagnosis_and_writes_nothing(tmp_path, monkeypatch):
    """An initial configuration that overlaps beyond max_overlap (e.g. an ``init`` file): the BlowUp of the check,
    no file."""
    import fiberpipe.simulation as simulation

    made = simulation.initial_state

    def overlapping(scene):
        st = made(scene)
        st.position[0, 1], st.quaternion[0, 1] = st.position[0, 0], st.quaternion[0, 0]
        return st

    monkeypatch.setattr(simulation, "initial_state", overlapping)
    scene = load_scene({"aspect_ratio": 5, "n_fibers": 80, "volume_fraction": 0.1, "dt": 1e-5, "t_end": 1e-4})
    with pytest.raises(BlowUp, match="runaway overlap at the initial configuration"):
        run(scene, tmp_path / "traj.nc")
    assert not list(tmp_path.iterdir())


def test_every_stopped_replica_is_named_by_its_place_in_the_whole_batch(tmp_path):
    """Two replicas blow up in turn: the second is named by its index in the batch, not among those still running."""
    with pytest.raises(ReplicasStopped) as stop:
        run(load_scene({**BATCH, "attraction": [2000.0, 50.0, 2000.0]}), tmp_path / "traj.nc")
    first, second = stop.value.stopped
    assert first.startswith("replica 0 (seed 3)") and "(replica 0)" in first
    assert second.startswith("replica 2 (seed 5)") and "(replica 2)" in second and "(replica 1)" not in second
    assert [p.name for p in stop.value.finished] == ["traj_r001.nc"]
