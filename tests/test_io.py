"""Trajectory files (docs/trajectory.md) and checkpoints: format, readers, resume and atomic writes."""
from __future__ import annotations

import netCDF4
import numpy as np
import pytest
from MDAnalysis.coordinates.TRJ import NCDFReader

from fiberpipe.engine.state import State
from fiberpipe.io.checkpoint import atomic_write_bytes, checkpoint_path, load_checkpoint, part_path, save_checkpoint
from fiberpipe.io.trajectory import TrajectoryWriter, iter_frame_chunks, read_trajectory, replica_paths, series
from fiberpipe.physics import quaternion
from fiberpipe.scene import load_scene

LE_OFFSET = 3.5


@pytest.fixture(scope="module")
def scene():
    return load_scene({"n_fibers": 50, "aspect_ratio": 5, "volume_fraction": 0.05, "dt": 1e-3, "t_end": 0.01,
                       "output": {"every": 0.005, "series_every": 5}})  # fmt: skip


def fake_frame(scene, seed):
    """Random per-replica frame data, keyed as TrajectoryWriter.write_frame expects."""
    rng = np.random.default_rng(seed)
    box = np.array(scene.box)
    center = (rng.random((scene.n_fibers, 3)) - 0.5) * box
    q = quaternion.from_axis(rng.normal(size=(scene.n_fibers, 3)))
    return dict(step=5 * seed, time=0.005 * seed, center=center, unwrapped_center=center + box * rng.integers(-2, 3, center.shape),
                orientation=quaternion.axis(q), quaternion=q, strain=0.005 * seed, le_offset=LE_OFFSET, box=box)  # fmt: skip


def fake_series(seed):
    rng = np.random.default_rng(100 + seed)
    parts = {name: rng.normal(size=6) for name in ("stress_virial", "stress_stresslet", "stress_brownian")}
    return dict(step=5 * seed, time=0.005 * seed, stress=sum(parts.values()), **parts,
                order_S=rng.random(), max_overlap=0.01 * seed, contacts=seed)  # fmt: skip


def end_points(scene, frame):
    l, c, p = scene.half_length, frame["center"], frame["orientation"]
    return np.stack([c - l * p, c + l * p], axis=1).reshape(-1, 3)


def expected_cell(frame):
    Lx, Ly, Lz = frame["box"]
    d = frame["le_offset"]
    beta = np.degrees(np.arccos(d / np.hypot(d, Lz)))
    return np.array([Lx, Ly, np.hypot(d, Lz), 90.0, beta, 90.0])


@pytest.fixture
def written(tmp_path, scene):
    """A finished three-frame trajectory with two of its three series entries written."""
    path = tmp_path / "run.nc"
    frames = [fake_frame(scene, k) for k in range(3)]
    writer = TrajectoryWriter(path, scene, replica=0)
    for k, frame in enumerate(frames):
        writer.write_frame(k, **frame)
    for k in range(2):
        writer.write_series(k, **fake_series(k))
    assert not path.exists() and part_path(path).exists()
    writer.finalize()
    return path, frames


def test_replica_paths(tmp_path):
    assert replica_paths(tmp_path / "out.nc", 1) == [tmp_path / "out.nc"]
    assert replica_paths(tmp_path / "out.nc", 2) == [tmp_path / "out_r000.nc", tmp_path / "out_r001.nc"]


def test_finalize_renames_part(written):
    path, _ = written
    assert path.exists() and not part_path(path).exists()


def test_close_without_finalize_keeps_part(tmp_path, scene):
    path = tmp_path / "run.nc"
    with TrajectoryWriter(path, scene, replica=0) as writer:
        writer.write_frame(0, **fake_frame(scene, 0))
    assert part_path(path).exists() and not path.exists()
    with netCDF4.Dataset(part_path(path)) as ds:
        assert ds.complete == "false"


def test_contract(written, scene):
    path, frames = written
    with netCDF4.Dataset(path) as nc:
        assert nc.data_model == "NETCDF3_64BIT_OFFSET"
        assert nc.getncattr("volume_fraction") == pytest.approx(scene.volume_fraction)
        assert nc.getncattr("volume_fraction_spheroid") == pytest.approx(scene.hydrodynamic_volume_fraction)
        assert (nc.getncattr("stress_form"), nc.getncattr("noise_scheme")) == (scene.stress, scene.noise)
    n, n_series = scene.n_fibers, scene.n_steps // scene.series_every_steps + 1
    with read_trajectory(path) as ds:
        assert dict(ds.sizes) == {"frame": 3, "spatial": 3, "atom": 2 * n, "fiber": n, "cell_spatial": 3,
                                  "cell_angular": 3, "quaternion": 4, "series": n_series, "stress_component": 6}  # fmt: skip
        shapes = {
            "time": (3,), "coordinates": (3, 2 * n, 3), "cell_lengths": (3, 3), "cell_angles": (3, 3),
            "center": (3, n, 3), "unwrapped_center": (3, n, 3), "orientation": (3, n, 3), "quaternion": (3, n, 4),
            "step": (3,), "strain": (3,), "le_offset": (3,), "box": (3,), "series_step": (n_series,),
            "series_time": (n_series,), "series_stress": (n_series, 6), "series_stress_virial": (n_series, 6),
            "series_stress_stresslet": (n_series, 6), "series_stress_brownian": (n_series, 6),
            "series_order_S": (n_series,), "series_max_overlap": (n_series,), "series_contacts": (n_series,),
        }  # fmt: skip
        for name, shape in shapes.items():
            assert ds[name].shape == shape, name
        assert ds["coordinates"].dtype == np.float32 and ds["center"].dtype == np.float64
        assert ds["time"].attrs["units"] == "picosecond"
        assert ds["coordinates"].attrs["units"] == ds["cell_lengths"].attrs["units"] == "angstrom"
        assert ds["cell_angles"].attrs["units"] == "degree"
        assert [v.decode() for v in ds["cell_angular"].values] == ["alpha", "beta", "gamma"]
        attrs = ds.attrs
        assert attrs["Conventions"] == "AMBER" and attrs["ConventionVersion"] == "1.0"
        assert attrs["program"] == "fiberpipe" and attrs["complete"] == "true" and attrs["title"]
        assert attrs["replica"] == 0 and attrs["seed"] == scene.seed and attrs["n_fibers"] == n
        assert attrs["peclet"] == scene.peclet[0] and attrs["shear_rate"] == scene.shear_rates[0]
        assert attrs["aspect_ratio"] == scene.aspect_ratio and "programVersion" in attrs and "scene" in attrs
        for key, value in scene.units().items():
            assert attrs[key] == value
        np.testing.assert_array_equal(ds["quaternion"].values[2], frames[2]["quaternion"])
        np.testing.assert_array_equal(ds["step"].values, [0, 5, 10])
        np.testing.assert_allclose(ds["coordinates"].values[1], end_points(scene, frames[1]), rtol=1e-6, atol=1e-4)


def test_mdanalysis_reads_it(written, scene):
    path, frames = written
    reader = NCDFReader(str(path))
    try:
        assert reader.n_frames == 3 and reader.n_atoms == 2 * scene.n_fibers
        ts = reader[1]
        np.testing.assert_allclose(ts.positions, end_points(scene, frames[1]), rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(ts.dimensions, expected_cell(frames[1]), rtol=1e-6)
        assert ts.dimensions[4] != pytest.approx(90.0)
    finally:
        reader.close()


def test_resume_overwrites_frames(tmp_path, scene):
    path = tmp_path / "run.nc"
    writer = TrajectoryWriter(path, scene, replica=0)
    for k in range(3):
        writer.write_frame(k, **fake_frame(scene, k))
    writer.close()
    new = [{**fake_frame(scene, 10 + k), "step": 5 * (k + 1)} for k in range(2)]  # new data, the same steps
    writer = TrajectoryWriter(path, scene, replica=0, resume=True)
    writer.write_frame(1, **new[0])
    writer.write_frame(2, **new[1])
    writer.finalize()
    with read_trajectory(path) as ds:
        assert ds.sizes["frame"] == 3
        np.testing.assert_array_equal(ds["center"].values[1:], [f["center"] for f in new])
        np.testing.assert_array_equal(ds["center"].values[0], fake_frame(scene, 0)["center"])


def test_resume_refuses_other_replica(tmp_path, scene):
    path = tmp_path / "run.nc"
    TrajectoryWriter(path, scene, replica=0).close()
    with pytest.raises(ValueError, match="another scene or replica"):
        TrajectoryWriter(path, scene, replica=1, resume=True)


def test_checkpoint_round_trip(tmp_path, scene):
    rng = np.random.default_rng(7)
    R, N = 2, scene.n_fibers
    state = State(position=rng.normal(size=(R, N, 3)), quaternion=quaternion.normalise(rng.normal(size=(R, N, 4))),
                  velocity_prev=rng.normal(size=(R, N, 3)), quaternion_rate_prev=rng.normal(size=(R, N, 4)),
                  unwrap_shift=rng.normal(size=(R, N, 3)), box=np.tile(scene.box, (R, 1)), le_offset=rng.normal(size=R),
                  strain=rng.random(R), step=1234, has_history=True)  # fmt: skip
    path = checkpoint_path(tmp_path / "run.nc")
    save_checkpoint(path, state, frame_index=3, series_index=7, extra={"wall_time": 1.5, "note": "x", "v": np.arange(3)})
    save_checkpoint(path, state, frame_index=3, series_index=7, extra={"wall_time": 1.5, "note": "x", "v": np.arange(3)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc.ckpt.npz"]
    loaded, frame_index, series_index, extra = load_checkpoint(path, State)
    assert (frame_index, series_index) == (3, 7)
    assert extra["wall_time"] == 1.5 and extra["note"] == "x"
    np.testing.assert_array_equal(extra["v"], np.arange(3))
    for name, value in state.to_arrays().items():
        np.testing.assert_array_equal(getattr(loaded, name), value, err_msg=name)
    assert loaded.step == 1234 and loaded.has_history is True


def test_atomic_write_bytes(tmp_path):
    path = tmp_path / "summary.json"
    atomic_write_bytes(path, b"old")
    atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_iter_frame_chunks_matches_full_read(written):
    path, _ = written
    names = ["coordinates", "center", "step"]
    with netCDF4.Dataset(path) as ds:
        full = {name: ds[name][:] for name in names}
    chunks = list(iter_frame_chunks(path, names, chunk=1))
    assert [s for s, _ in chunks] == [slice(0, 1), slice(1, 2), slice(2, 3)]
    for name in names:
        np.testing.assert_array_equal(np.concatenate([c[name] for _, c in chunks]), full[name])
    assert [s for s, _ in iter_frame_chunks(path, names, chunk=2)] == [slice(0, 2), slice(2, 3)]


def test_a_run_of_series_entries_is_written_as_its_entries_one_by_one(tmp_path, scene):
    """write_series_entries (one write a variable for consecutive entries) leaves the file write_series would."""
    entries = [fake_series(k) for k in range(3)]
    paths = {"one_by_one": tmp_path / "a.nc", "run": tmp_path / "b.nc"}
    for how, path in paths.items():
        writer = TrajectoryWriter(path, scene, replica=0)
        for k in range(3):
            writer.write_frame(k, **fake_frame(scene, k))
        if how == "run":
            writer.write_series_entries(1, entries[1:])
            writer.write_series_entries(0, entries[:1])
        else:
            for k, entry in enumerate(entries):
                writer.write_series(k, **entry)
        with pytest.raises(IndexError, match="outside"):
            writer.write_series_entries(2, entries[:2])  # entries 2 and 3 of 3
        with pytest.raises(TypeError, match="order_S"):
            writer.write_series_entries(0, [{k: v for k, v in entries[0].items() if k != "order_S"}])
        writer.finalize()
    a, b = (series(path) for path in paths.values())
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values)
    np.testing.assert_array_equal(b["series_stress"].values[2], entries[2]["stress"])


def test_series_returns_written_entries(written):
    path, _ = written
    s = series(path)
    assert s.sizes["series_time"] == 2
    np.testing.assert_allclose(s["series_time"].values, [0.0, 0.005])
    np.testing.assert_array_equal(s["series_step"].values, [0, 5])
    np.testing.assert_array_equal(s["series_stress"].values[1], fake_series(1)["stress"])
    assert not np.isnan(s["series_order_S"].values).any()
