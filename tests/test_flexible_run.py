"""Flexible runs end to end: trajectory layout (segments in ``fiber``), exact resume, blow-up, stress and analyses."""
import math

import netCDF4
import numpy as np
import pytest
import xarray as xr

from fiberpipe.analysis.clusters import find_clusters
from fiberpipe.analysis.contacts import segment_contacts
from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.errors import BlowUp
from fiberpipe.engine.flexible import FlexibleState, initial_flexible_state
from fiberpipe.simulation import run
from fiberpipe.io.trajectory import series
from fiberpipe.physics import flexible as fx
from fiberpipe.scene import load_scene

from flexible_scenes import TRAJECTORY_FIELDS, crashed_and_resumed

SMALL = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "n_fibers": 30, "box": [70.0] * 3, "allow_small_box": True,
         "friction": 10.0, "attraction": 20.0, "dt": 1e-4, "t_end": 0.02, "output": {"every": 0.005, "series_every": 40},
         "seed": 5}  # fmt: skip

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")


def test_run_writes_segments_with_their_fiber_index(tmp_path):
    sc = load_scene(SMALL)
    out = tmp_path / "flex.nc"
    summary = run(sc, out)
    assert summary.steps == 200 and summary.fiber_steps == 200 * 30
    with xr.open_dataset(out, decode_times=False) as ds:
        assert ds.sizes["fiber"] == 150 and ds.sizes["atom"] == 300 and ds.sizes["frame"] == 5
        assert ds.attrs["model"] == "flexible" and int(ds.attrs["segments"]) == 5 and int(ds.attrs["n_fibers"]) == 30
        assert ds.attrs["aspect_ratio"] == 5.0 and ds.attrs["fiber_aspect_ratio"] == 25.0  # element half-length l/b
        assert ds.attrs["bending_constant"] == pytest.approx(sc.bending_constant)
        fos = ds["fiber_of_segment"].values
        assert fos.dtype == np.int32 and fos.tolist() == np.repeat(np.arange(30), 5).tolist()
        center, p, q = ds["center"].values[-1], ds["orientation"].values[-1], ds["quaternion"].values[-1]
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
        assert np.allclose(ds["frame_box"].values, 70.0)
        ends = ds["coordinates"].values[-1].reshape(150, 2, 3)
        assert np.allclose(ends.mean(axis=1), center, atol=1e-4)  # end points of each segment (float32)
        assert np.allclose(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1), 10.0, atol=1e-4)
    # fibers are stored contiguous: joints closed in the file
    assert fx.joint_gaps(center.reshape(30, 5, 3), p.reshape(30, 5, 3), 5.0).max() < 1e-9
    s = series(out)
    for name in ("series_stress", "series_elastic_energy", "series_volume_fraction", "series_shear_rate"):
        assert np.all(np.isfinite(s[name].values)), name
    assert np.all(s["series_friction_contacts"].values >= 0) and np.all(s["series_stress_brownian"].values == 0)
    assert s["series_elastic_energy"].values[0] < 1e-20 < s["series_elastic_energy"].values[-1]
    # the existing analyses read the segments, with the fiber index for fiber-level results
    c = segment_contacts(center, p, [70.0] * 3, 0.0, 5.0, 0.66, fos)
    assert np.all(fos[c.i] != fos[c.j])
    cl = find_clusters(center[None], p[None], [70.0] * 3, 0.0, half_length=5.0, h_cut=0.66, fiber=fos)
    assert 1 <= cl["largest_size"].values[0] <= 30 and cl["n_clusters"].values[0] <= 30  # counted in fibers


def test_resume_equals_uninterrupted(tmp_path):
    sc = load_scene(SMALL)
    ref = tmp_path / "ref.nc"
    run(sc, ref)
    out = tmp_path / "crash.nc"
    crashed_and_resumed(sc, out, at_step=100)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b:
        for name in TRAJECTORY_FIELDS:
            assert np.array_equal(np.asarray(a[name][:]), np.asarray(b[name][:])), name


def test_blow_up_names_the_step_and_keeps_the_last_good_frame(tmp_path):
    # a repulsion far too stiff for dt across a long range: segments within h_nor = 5 b collide in one step
    cfg = {**SMALL, "dt": 1e-3, "t_end": 0.6, "output": {"every": 0.03, "series_every": 5},
           "cutoffs": {"normal": 5.0}, "interaction": {"f_rep": 1e4, "a_rep": 2.0}}
    out = tmp_path / "bad.nc"
    with pytest.raises(BlowUp) as info:
        run(load_scene(cfg), out)
    assert info.value.reason == "overlap" and "dt = 0.001" in str(info.value) and (tmp_path / "bad.failed.nc").exists()


def test_stress_of_a_fiber_does_not_depend_on_its_periodic_image():
    cfg = {**SMALL, "n_fibers": 1, "friction": 0.0, "attraction": 0.0, "bend_angle": 0.6}
    sc = load_scene(cfg)
    frames = fx.chain_frames(np.eye(3)[None] @ np.array([[1, 0, 0], [0, 0.8, 0.6], [0, -0.6, 0.8]]), fx.equilibrium_rotation(0.6, 0.0), 5)
    q = fx.quaternion_from_matrix(frames).reshape(1, 5, 4)
    out = []
    for z in (0.0, 34.0):  # the second fiber straddles the sheared z face
        st = FlexibleState.fresh(np.array([[[1.0, 2.0, z]]]), q, np.array([sc.box]), sc.segment_half_length)
        b = NumpyFlexibleBackend(sc, st)
        out.append(b.observe()[0])
    assert np.allclose(out[0].stress, out[1].stress, rtol=1e-10, atol=1e-12)
    assert abs(out[0].stress_virial[2]) > 0 and abs(out[0].stress_stresslet[2]) > 0  # xz: tension and stresslet
    # at rest an undeformed fiber carries no stress
    sc0 = load_scene({**cfg, "shear_rate": 0.0})
    b0 = NumpyFlexibleBackend(sc0, FlexibleState.fresh(np.array([[[1.0, 2.0, 0.0]]]), q, np.array([sc0.box]), sc0.segment_half_length))
    assert np.allclose(b0.observe()[0].stress, 0.0, atol=1e-12)


def test_stresslet_uses_the_chapter_4_prefactor():
    """A lone straight segment chain along x in shear: the bracket with p = e_x gives sigma_xz = 0 from pp.G terms
    (p_z = 0) minus the rotation term; check the prefactor 4 pi r_ps^3 / (3 ln(2 r_p) V) against a direct sum."""
    cfg = {**SMALL, "n_fibers": 1, "friction": 0.0, "attraction": 0.0, "bend_angle": 0.0}
    sc = load_scene(cfg)
    frames = fx.chain_frames(np.array([[[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]]), np.eye(3), 5)
    q = fx.quaternion_from_matrix(frames).reshape(1, 5, 4)
    b = NumpyFlexibleBackend(sc, FlexibleState.fresh(np.zeros((1, 1, 3)), q, np.array([sc.box]), sc.segment_half_length))
    rec = b.observe()[0]
    ev = b._eval[0]
    p = b.state.orientation[0]
    pdot = np.cross(ev.omega, p)
    G = np.zeros((3, 3))
    G[2, 0] = 1.0
    bracket = sum(np.outer(pi @ G, pi) + np.outer(pi, pi @ G) - (pi @ G @ pi) * np.outer(pi, pi) - np.outer(pi, pd) - np.outer(pd, pi)
                  for pi, pd in zip(p, pdot))  # fmt: skip
    pref = 4 * math.pi * 5.0**3 / (3 * math.log(2 * 25.0) * 70.0**3)
    assert rec.stress_stresslet[2] == pytest.approx(pref * 0.5 * (bracket[0, 2] + bracket[2, 0]), rel=1e-12)


def test_init_from_a_flexible_trajectory(tmp_path):
    sc = load_scene(SMALL)
    out = tmp_path / "a.nc"
    run(sc, out)
    sc2 = load_scene({**SMALL, "init": str(out)})
    st = initial_flexible_state(sc2)
    with xr.open_dataset(out, decode_times=False) as ds:
        assert np.allclose(st.position[0], ds["center"].values[-1], atol=1e-9)
        assert np.allclose(st.quaternion[0], ds["quaternion"].values[-1])


def test_verlet_list_holds_every_interacting_segment_pair_in_a_sheared_run():
    """The forces from the displacement-triggered Verlet list equal those from all segment pairs, step after step."""
    cfg = {**SMALL, "n_fibers": 40, "box": [60.0] * 3, "dt": 4e-4, "neighbour": {"skin": 1.0}, "output": {"every": 0.004, "series_every": 10}}
    sc = load_scene(cfg)
    b = NumpyFlexibleBackend(sc, initial_flexible_state(sc))
    M = sc.n_segments
    ii, jj = np.triu_indices(M, k=1)
    for _ in range(8):
        b.advance(b.state.step + 60)
        st = b.state
        full = b.model.evaluate(st.position[0], st.quaternion[0], st.joint_force[0], st.box[0], st.le_offset[0],
                                b.shear_rate(st.step), ii.astype(np.int64), jj.astype(np.int64))  # fmt: skip
        ev = b._eval[0]
        assert ev.contacts == full.contacts and ev.friction_candidates == full.friction_candidates
        assert np.allclose(ev.normal_force, full.normal_force, rtol=1e-12, atol=1e-12)
        assert np.allclose(ev.u, full.u, rtol=1e-9, atol=1e-9)
    assert b.pair_builds >= 1 and b._eval[0].contacts > 0


def test_replicas_get_their_own_initial_states(tmp_path):
    sc = load_scene({**SMALL, "replicas": 2, "t_end": 0.004, "output": {"every": 0.002, "series_every": 20}})
    out = tmp_path / "rep.nc"
    summary = run(sc, out)
    assert [p.name for p in summary.outputs] == ["rep_r000.nc", "rep_r001.nc"]
    with xr.open_dataset(summary.outputs[0], decode_times=False) as a, xr.open_dataset(summary.outputs[1], decode_times=False) as b:
        assert not np.allclose(a["center"].values[0], b["center"].values[0])
        assert int(a.attrs["replica"]) == 0 and int(b.attrs["replica"]) == 1
