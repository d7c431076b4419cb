"""Drying and rehydration (Sec. 4.2.2, Eq. 4.6): the volume-fraction schedule, box updates, affine drying, shear regions."""
import math

import numpy as np
import pytest
import xarray as xr

from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.flexible import initial_flexible_state
from fiberpipe.engine.protocol import Protocol
from fiberpipe.simulation import run
from fiberpipe.io.trajectory import series
from fiberpipe.physics import flexible as fx
from fiberpipe.scene import load_scene

THESIS = Protocol(kind="dry_rehydrate", times=(100, 378, 678, 956, 1256, 1756), alpha=0.9995, beta=0.9995, ratio=4.0)

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")


def test_eq_4_6_with_the_thesis_parameters():
    p = THESIS
    assert p.phi_ratio(0.0) == 1.0 and p.phi_ratio(99.99) == 1.0
    for t in (100.0, 150.0, 250.0, 377.0):
        assert p.phi_ratio(t) == pytest.approx(min(0.9995 ** (-10 * (t - 100)), 4.0), rel=1e-12)
    assert p.phi_ratio(378.0) == 4.0 and p.phi_ratio(677.9) == 4.0
    for t in (678.0, 800.0, 955.0):
        assert p.phi_ratio(t) == pytest.approx(max(4 * 0.9995 ** (10 * (t - 678)), 1.0), rel=1e-12)
    assert p.phi_ratio(956.0) == 1.0 and p.phi_ratio(1756.0) == 1.0
    # the drying branch reaches Phi_max = 4 Phi_min after 277.19 t_s, inside the thesis's t2 - t1 = 278
    assert Protocol.drying_time(0.9995, 4.0) == pytest.approx(math.log(4) / (-10 * math.log(0.9995))) == pytest.approx(277.19, abs=0.01)
    assert p.box_scale(500.0) == pytest.approx(4 ** (-1 / 3))
    assert p.sheared(1255.9) and not p.sheared(1256.0)
    assert p.box_update_steps(1e-4) == 1000  # the box changes every 0.1 t_s
    nd = Protocol(kind="none", rest_from=1500.0)
    assert nd.phi_ratio(700.0) == 1.0 and nd.sheared(1499.0) and not nd.sheared(1500.0)
    assert Protocol(kind="none").sheared(1e9) and Protocol(kind="none").box_update_steps(1e-4) == 0


TIMES = [0.02, 0.13, 0.15, 0.26, 0.28, 0.32]
SMALL_DR = {
    "model": "flexible", "aspect_ratio": 10.0, "segments": 2, "n_fibers": 3, "box": [60.0] * 3, "allow_small_box": True,
    "stiffness": 0.05, "dt": 1e-3, "t_end": 0.32, "output": {"every": 0.01, "series_every": 10}, "seed": 4,
    "protocol": {"kind": "dry_rehydrate", "t": TIMES, "alpha": 1 / 1.5, "beta": 1 / 1.5, "ratio": 1.5, "box_every": 0.01},
}  # fmt: skip


def test_a_dry_rehydrate_run_follows_the_schedule(tmp_path):
    sc = load_scene(SMALL_DR)
    out = tmp_path / "dr.nc"
    run(sc, out)
    with xr.open_dataset(out, decode_times=False) as ds:
        t = ds["time"].values
        box = ds["frame_box"].values
        strain = ds["strain"].values
    expected = np.array([60.0 * sc.protocol.box_scale(v) for v in t])
    assert np.allclose(box, expected[:, None], rtol=1e-12)  # box updates land on the frames (both every 0.01)
    phi = sc.volume_fraction * np.array([sc.protocol.phi_ratio(v) for v in t])
    assert np.allclose(sc.n_fibers * sc.fiber_volume / box.prod(axis=1), phi, rtol=1e-12)
    assert box.min() == pytest.approx(60.0 / 1.5 ** (1 / 3))
    s = series(out)
    ts = s["series_time"].values
    assert np.allclose(s["series_volume_fraction"].values, sc.volume_fraction * np.array([sc.protocol.phi_ratio(v) for v in ts]))
    sheared = s["series_shear_rate"].values
    assert np.all(sheared[ts < TIMES[4] - 1e-9] == 1.0) and np.all(sheared[ts >= TIMES[4] - 1e-9] == 0.0)
    # region II is at rest: the strain stops growing at t5
    assert strain[-1] == pytest.approx(TIMES[4], abs=1.5e-3) and np.ptp(strain[t >= TIMES[4]]) == 0.0


def test_drying_moves_centres_of_mass_affinely_and_rehydration_does_not():
    sc = load_scene(SMALL_DR)
    b = NumpyFlexibleBackend(sc, initial_flexible_state(sc))
    st = b.state.copy()
    shape = st.position[0].reshape(3, 2, 3) - st.center_of_mass[0][:, None]
    st.step = int(round(0.05 / sc.dt))  # drying
    st.box[0] = 60.0 * sc.protocol.box_scale(0.04)
    before = st.copy()
    assert b._change_box(st, 0)
    factor = st.box[0] / before.box[0]
    assert np.all(factor < 1)
    assert np.allclose(st.center_of_mass[0], before.center_of_mass[0] * factor)
    assert np.allclose(st.unwrapped_position[0].reshape(3, 2, 3).mean(1), before.unwrapped_position[0].reshape(3, 2, 3).mean(1) * factor)
    assert np.allclose(st.position[0].reshape(3, 2, 3) - st.center_of_mass[0][:, None], shape)  # shapes kept
    p = st.orientation[0].reshape(3, 2, 3)
    assert np.max(fx.joint_gaps(st.position[0].reshape(3, 2, 3), p, sc.segment_half_length)) < 1e-12
    # rehydration: only the box grows
    st2 = st.copy()
    st2.step, st2.box[0] = int(round(0.2 / sc.dt)), 60.0 * sc.protocol.box_scale(0.19)
    old_box = st2.box[0].copy()
    assert b._change_box(st2, 0)
    assert np.all(st2.box[0] > old_box) and np.array_equal(st2.center_of_mass, st.center_of_mass)
    # holding at Phi_max: nothing changes
    st3 = st.copy()
    st3.step, st3.box[0] = int(round(0.14 / sc.dt)), 60.0 * sc.protocol.box_scale(0.14)
    assert not b._change_box(st3, 0)
    assert math.isclose(sc.protocol.box_scale(0.14), 1.5 ** (-1 / 3))


class Crash(Exception):
    pass


def test_a_resumed_dry_rehydrate_run_equals_an_uninterrupted_one(tmp_path):
    import netCDF4

    sc = load_scene(SMALL_DR)
    ref = tmp_path / "ref.nc"
    run(sc, ref)
    out = tmp_path / "crash.nc"

    def crash(step, total):
        if step >= 140:  # while drying
            raise Crash

    with pytest.raises(Crash):
        run(sc, out, progress=crash)
    run(sc, out, resume=True)
    with netCDF4.Dataset(ref) as a, netCDF4.Dataset(out) as b:
        for name in ("center", "quaternion", "unwrapped_center", "frame_box", "le_offset", "series_stress", "series_volume_fraction"):
            assert np.array_equal(np.asarray(a[name][:]), np.asarray(b[name][:])), name
