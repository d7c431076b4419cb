"""Drying and rehydration (Sec. 4.2.2, Eq. 4.6): the volume-fraction schedule, box updates, affine drying, shear regions."""
import math

import numpy as np
import pytest
import xarray as xr
from test_flexible_dynamics import backend, frame_along

from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.flexible import initial_flexible_state
from fiberpipe.engine.protocol import Protocol
from fiberpipe.simulation import run
from fiberpipe.io.trajectory import series
from fiberpipe.physics import flexible as fx
from fiberpipe.physics.geometry import segment_contact
from fiberpipe.scene import ConfigError, load_scene
from fiberpipe.space import minimum_image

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


# ---- box changes while rehydrating (docs/flexible.md, "Box changes while rehydrating") ----------------------------
def test_the_largest_rehydration_jump_is_the_largest_growth_of_the_side_over_the_steps():
    """largest_box_jump against the side at every step of the rehydration, at the steps where the backends change it
    (box_update_steps), and against the unclamped growth side (1 - beta^(10 box_every / 3)) of the last changes."""
    side, dt = 587.567, 1e-4
    for beta, every in ((0.9995, 0.1), (0.99, 0.1), (0.995, 0.4)):
        p = Protocol(kind="dry_rehydrate", times=THESIS.times, alpha=0.9995, beta=beta, ratio=4.0, box_every=every)
        k = p.box_update_steps(dt)
        steps = range(int(p.times[2] / dt) // k * k, int(p.times[3] / dt) + 2 * k, k)
        sides = np.array([side * p.box_scale(s * dt) for s in steps])
        assert p.largest_box_jump(side) == pytest.approx(np.diff(sides).max(), rel=1e-9)
        assert p.largest_box_jump(side) <= side * (1 - beta ** (10 * every / 3)) * (1 + 1e-12)
    assert p.largest_box_jump(side) == pytest.approx(side * (1 - 0.995 ** (4 / 3)), rel=0.01)
    assert THESIS.largest_box_jump(side) == pytest.approx(0.0979, abs=1e-4)  # the thesis's run at 1280 x 5, Phi_min = 0.003
    assert Protocol(kind="none").largest_box_jump(side) == 0.0


def test_a_rehydration_box_change_pushes_fibers_interlocked_across_a_face_into_each_other():
    """The mechanism behind the check: the box grows with the centres of mass fixed, so the image of a fiber that
    sticks out through the bottom face moves up by the growth dL at once. Fiber J (axis (1, 0, 1)/sqrt 2, centre
    just inside the bottom) pokes its first segment out; its image near the top sits 0.1 b above fiber I (along y)
    along their common normal n = (1, 0, -1)/sqrt 2. One change closes their gap by dL |n_z| = dL / sqrt 2 exactly."""
    protocol = {"kind": "dry_rehydrate", "t": [0.0, 0.1, 0.2, 0.5, 0.6, 0.7], "alpha": 0.2, "beta": 0.85, "ratio": 1.5,
                "box_every": 0.01}  # fmt: skip
    L0, gap = 200.0, 0.1
    side = L0 * Protocol(kind="dry_rehydrate", times=tuple(protocol["t"]), alpha=0.2, beta=0.85, ratio=1.5).box_scale(0.29)
    pj, n = np.array([1.0, 0.0, 1.0]) / math.sqrt(2), np.array([1.0, 0.0, -1.0]) / math.sqrt(2)
    com_j = np.array([0.0, 0.0, 5.0 - side / 2])
    image = com_j - 2 * 10.0 * pj + [0.0, 0.0, side]  # J's first segment (segment length 10 b) seen across the face
    com_i = image - (2.0 + gap) * n
    sc, b = backend({"bend_angle": 0.0, "shear_rate": 0.0, "box": [L0] * 3, "protocol": protocol, "t_end": 0.7},
                    [com_i, com_j], [frame_along([0, 1, 0]), frame_along(pj)])

    def h(state):
        x = state.position[0]
        s = minimum_image(x[5] - x[2], state.box[0], 0.0)  # J's first segment from I's middle one
        return float(segment_contact(s, np.array([0.0, 1.0, 0.0]), pj, sc.segment_half_length).gap[()]) - 2.0

    st = b.state.copy()
    st.step, st.box[0] = int(round(0.3 / sc.dt)), side  # rehydrating: the box at t = 0.29, about to grow
    before = h(st)
    assert b._change_box(st, 0)
    jump = st.box[0][2] - side
    assert before == pytest.approx(gap, abs=1e-9) and jump > 0.5 and abs(com_j[2] - st.center_of_mass[0][1][2]) < 1e-12
    assert h(st) - before == pytest.approx(-jump / math.sqrt(2), rel=1e-9)


def test_the_largest_drying_jump_is_the_largest_shrink_over_the_steps_times_the_reach():
    side_reach = 152.0  # two touching fibers of L = 150 b: centres at most L + 2 b apart
    for alpha, every in ((0.9995, 0.1), (0.99, 0.1), (0.995, 0.4)):
        p = Protocol(kind="dry_rehydrate", times=THESIS.times, alpha=alpha, beta=0.9995, ratio=4.0, box_every=every)
        k, dt = p.box_update_steps(1e-4), 1e-4
        steps = range(int(p.times[0] / dt) // k * k, int(p.times[1] / dt) + 2 * k, k)
        scales = np.array([p.box_scale(s * dt) for s in steps])
        assert p.largest_drying_jump(side_reach) == pytest.approx(side_reach * (1 - scales[1:] / scales[:-1]).max(), rel=1e-9)
    assert THESIS.largest_drying_jump(side_reach) == pytest.approx(152.0 * (1 - 0.9995 ** (1 / 3)), rel=1e-9)
    assert Protocol(kind="none").largest_drying_jump(side_reach) == 0.0


def test_a_drying_box_change_moves_a_fiber_touching_another_with_its_end_by_its_centres_distance():
    """Drying scales the centres of mass by f and keeps the shapes: fiber J (along z) touches fiber I (along x, at the
    origin) with its lower end 0.1 b away, its centre 27.1 b up; one change closes the gap by (1 - f) 27.1 b exactly,
    far more than the (1 - f) 2.1 b of two fibers touching side to side."""
    protocol = {"kind": "dry_rehydrate", "t": [0.0, 0.1, 0.2, 0.5, 0.6, 0.7], "alpha": 0.2, "beta": 0.85, "ratio": 1.5,
                "box_every": 0.01}  # fmt: skip
    gap = 0.1
    com_j = np.array([0.0, 0.0, 2.0 + gap + 5.0 + 20.0])  # lowest segment 20 b below the centre, half-axis 5 b
    sc, b = backend({"bend_angle": 0.0, "shear_rate": 0.0, "box": [200.0] * 3, "protocol": protocol, "t_end": 0.7},
                    [np.zeros(3), com_j], [frame_along([1, 0, 0]), frame_along([0, 0, 1])])

    def h(state):
        x = state.position[0]
        s = minimum_image(x[5] - x[2], state.box[0], 0.0)
        return float(segment_contact(s, np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), sc.segment_half_length).gap[()]) - 2.0

    st = b.state.copy()
    st.step = int(round(0.01 / sc.dt))  # the first drying change
    before = h(st)
    assert b._change_box(st, 0)
    f = st.box[0][2] / 200.0
    assert before == pytest.approx(gap, abs=1e-9) and f < 0.999
    assert h(st) - before == pytest.approx(-(1 - f) * com_j[2], rel=1e-9)


def test_a_capped_scene_whose_box_jumps_exceed_the_cap_is_refused():
    """The thesis's rates pass (drying 0.025 b, rehydration 0.098 b a change at 1280 x 5, against the cap's 0.15 b);
    rehydrating ten times faster (0.98 b) is refused naming protocol.beta, drying ten times faster (0.25 b) naming
    protocol.alpha, each with the rates that would pass, unless allow_box_jumps; an uncapped scene is not checked (a
    jump that deep ends in a runaway overlap, which stops the run)."""
    thesis = {"model": "flexible", "n_fibers": 1280, "segments": 5, "aspect_ratio": 75.0, "volume_fraction": 0.003,
              "interaction": {"overlap_cap": 1.85}, "dt": 1e-4, "t_end": 1756.0,
              "protocol": {"kind": "dry_rehydrate", "t": [100, 378, 678, 956, 1256, 1756]}}  # fmt: skip
    assert load_scene(thesis).protocol.beta == 0.9995
    fast = {**thesis, "t_end": 76.0, "protocol": {"kind": "dry_rehydrate", "t": [5, 33, 38, 66, 71, 76], "alpha": 0.995, "beta": 0.995}}
    with pytest.raises(ConfigError, match=r"protocol\.alpha.*152\.0 b.*0\.254 b.*0\.150 b.*alpha >= 0\.99704.*allow_box_jumps"):
        load_scene(fast)
    wet = {**fast, "protocol": {**fast["protocol"], "alpha": 0.9995, "t": [5, 300, 305, 333, 338, 343]}, "t_end": 343.0}
    with pytest.raises(ConfigError, match=r"protocol\.beta.*0\.980 b.*0\.150 b.*beta >= 0\.99923.*allow_box_jumps"):
        load_scene(wet)
    assert load_scene({**fast, "protocol": {**fast["protocol"], "allow_box_jumps": True}}).protocol.beta == 0.995
    assert load_scene({**fast, "interaction": {"overlap_cap": None}}).overlap_cap is None
    with pytest.raises(ConfigError, match="protocol.allow_box_jumps"):
        load_scene({**fast, "protocol": {**fast["protocol"], "allow_box_jumps": "yes"}})
