"""Isolated-fiber dynamics against exact results: diffusivities from the resistance functions,
fluctuation-dissipation of one step, and Jeffery orbits."""
import numpy as np
import pytest

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.initial import initial_state
from fiberpipe.engine.state import State
from fiberpipe.physics import quaternion
from fiberpipe.scene import load_scene

NO_CONTACTS = {"f_rep": 0.0, "f_att": 0.0}


def free_scene(n=2000, rp=10.0, dt=1e-4, peclet=0.0, **extra):
    # a dilute box of non-interacting fibers: each is an independent isolated-fiber sample
    cfg = {"aspect_ratio": rp, "n_fibers": n, "volume_fraction": 0.01, "peclet": peclet, "dt": dt, "t_end": 1.0,
           "output": {"every": dt, "series_every": 1000}, "interaction": NO_CONTACTS, "init": "random", "seed": 7}
    cfg.update(extra)
    return load_scene(cfg)


def analytic(scene):
    r, rp = scene.resistance, scene.aspect_ratio
    d_r = scene.rotational_diffusivities[0]
    return {"par": 4 / 3 * rp**2 * r.Y_C / r.X_A * d_r, "perp": 4 / 3 * rp**2 * r.Y_C / r.Y_A * d_r, "rot": d_r}


def test_one_step_fluctuation_dissipation():
    """Euler step covariance of displacement = 2 D dt in the body frame (parallel and perpendicular)."""
    sc = free_scene(n=4000, dt=1e-4)
    b = NumpyBackend(sc, initial_state(sc))
    st0 = b.state.copy()
    b.advance(1)
    d = b.state.unwrapped_position[0] - st0.position[0]
    p = st0.orientation[0]
    par = np.sum(d * p, axis=1)
    perp2 = np.sum(d * d, axis=1) - par**2
    D = analytic(sc)
    n = par.size
    # var estimates: relative standard error sqrt(2/n) for the parallel, sqrt(1/n) for the 2-d perpendicular
    assert np.mean(par**2) / (2 * D["par"] * sc.dt) == pytest.approx(1.0, abs=5 * np.sqrt(2 / n))
    assert np.mean(perp2) / (4 * D["perp"] * sc.dt) == pytest.approx(1.0, abs=5 * np.sqrt(1 / n))
    # no drift
    assert abs(np.mean(par)) < 5 * np.sqrt(2 * D["par"] * sc.dt / n)


def test_isolated_fiber_body_frame_diffusivities():
    """MSD over 100 steps projected on the initial axis gives D_par, D_perp (D_R t = 0.01: <1 % mixing)."""
    sc = free_scene(n=3000, dt=1e-4)
    b = NumpyBackend(sc, initial_state(sc))
    D = analytic(sc)
    par_sq, perp_sq = [], []
    for _ in range(8):
        start = b.state.copy()
        b.advance(b.state.step + 100)
        d = b.state.unwrapped_position[0] - start.unwrapped_position[0]
        p = start.orientation[0]
        par = np.sum(d * p, axis=1)
        par_sq.append(par**2)
        perp_sq.append(np.sum(d * d, axis=1) - par**2)
    t = 100 * sc.dt
    par_sq, perp_sq = np.concatenate(par_sq), np.concatenate(perp_sq)
    d_par = np.mean(par_sq) / (2 * t)
    d_perp = np.mean(perp_sq) / (4 * t)
    se_par = np.std(par_sq) / np.sqrt(par_sq.size) / (2 * t)
    se_perp = np.std(perp_sq) / np.sqrt(perp_sq.size) / (4 * t)
    # allow 4 standard errors plus the O(D_R t) = 1 % axis-rotation bias
    assert abs(d_par - D["par"]) < 4 * se_par + 0.01 * D["par"]
    assert abs(d_perp - D["perp"]) < 4 * se_perp + 0.01 * D["perp"]


def test_isolated_fiber_rotational_diffusivity_is_one_in_units_of_1_over_DR():
    """<p(t).p(0)> = exp(-2 D_R t) with D_R* = 1 when t_s = 1/D_R (Pe < 1e-2)."""
    sc = free_scene(n=2000, dt=1e-3)
    assert sc.time_scale == "rotational_diffusion" and analytic(sc)["rot"] == 1.0
    b = NumpyBackend(sc, initial_state(sc))
    p0 = b.state.orientation[0]
    times, corr, err = [], [], []
    for target in (100, 200, 400):
        b.advance(target)
        c = np.sum(b.state.orientation[0] * p0, axis=1)
        times.append(target * sc.dt)
        corr.append(c.mean())
        err.append(c.std() / np.sqrt(c.size))
    times, corr, err = map(np.array, (times, corr, err))
    d_r = -np.log(corr) / (2 * times)
    d_r_err = err / corr / (2 * times)
    assert np.all(np.abs(d_r - 1.0) < 4 * d_r_err + 0.01)


def jeffery_constant(p, re):
    """Orbit constant C = tan(theta) sqrt(re^2 sin^2 phi + cos^2 phi) / re; theta from the vorticity axis y,
    phi = atan2(p_z, p_x) in the flow-gradient plane."""
    theta = np.arccos(np.clip(p[..., 1], -1, 1))
    phi = np.arctan2(p[..., 2], p[..., 0])
    return np.tan(theta) * np.sqrt(re**2 * np.sin(phi) ** 2 + np.cos(phi) ** 2) / re


@pytest.mark.slow  # ~14 s
def test_jeffery_orbit_period_and_constant():
    sc = load_scene({"aspect_ratio": 10.0, "n_fibers": 1, "box": [200.0, 200.0, 200.0], "peclet": 1.0, "brownian": False,
                     "dt": 5e-3, "t_end": 200.0, "output": {"every": 5e-3, "series_every": 1000}, "interaction": NO_CONTACTS})
    re = sc.resistance.equivalent_aspect_ratio
    p0 = np.array([[0.4, 0.5, 0.6]])
    p0 /= np.linalg.norm(p0)
    st = State.fresh(np.zeros((1, 1, 3)), quaternion.from_axis(p0)[None], np.array([sc.box]))
    b = NumpyBackend(sc, st)
    period = sc.resistance.jeffery_period
    n_steps = int(2.2 * period / sc.dt)
    ps = np.empty((n_steps, 3))
    for k in range(n_steps):
        b.advance(k + 1)
        ps[k] = b.state.orientation[0, 0]
    t = sc.dt * np.arange(1, n_steps + 1)
    # p_x changes sign twice per period (it passes the gradient axis twice); period from the crossings
    x = ps[:, 0]
    crossings = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    t_cross = t[crossings] - x[crossings] * sc.dt / (x[crossings + 1] - x[crossings])
    measured = np.diff(t_cross)
    assert measured.size >= 1
    assert np.all(np.abs(measured / period - 1) < 5e-3)
    C = jeffery_constant(ps, re)
    assert np.ptp(C) / np.mean(C) < 1e-3
