"""The inertial model (appendix A): equipartition, the ballistic short-time limit, and the inertialess limit."""
import numpy as np
import pytest

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.initial import initial_state
from fiberpipe.physics.langevin import ou_coefficients
from fiberpipe.scene import load_scene


def free_inertial(mass, dt, n=2000):
    return load_scene({"aspect_ratio": 10.0, "n_fibers": n, "volume_fraction": 0.01, "peclet": 0.0, "dt": dt,
                       "t_end": 10.0, "output": {"every": dt, "series_every": 1000}, "mass": mass,
                       "interaction": {"f_rep": 0.0, "f_att": 0.0}, "seed": 5})


def kT(scene):
    return 4 / 3 * scene.aspect_ratio**2 * scene.resistance.Y_C, scene.resistance.Y_C


def test_ou_coefficients_limits():
    # dt >> tau: velocity forgets, displacement variance -> 2 kT/A dt; dt << tau: ballistic
    c, drift, sv, a, b = ou_coefficients(np.array([0.5]), 1e-6, 2.0, 1e-2)
    assert c[0] == pytest.approx(0.0, abs=1e-12)
    assert a[0] ** 2 + b[0] ** 2 == pytest.approx(2 * 2.0 / 0.5 * 1e-2, rel=1e-3)
    c, drift, sv, a, b = ou_coefficients(np.array([0.5]), 1e3, 2.0, 1e-2)
    assert drift[0] == pytest.approx(1e-2, rel=1e-5)
    # sigma_x^2 = (2/3) (kT/m) gamma dt^3 to leading order (series branch)
    assert a[0] ** 2 + b[0] ** 2 == pytest.approx(2 / 3 * 2.0 / 1e3 * 0.5 / 1e3 * 1e-6, rel=1e-2)


def test_equipartition_is_kept_through_the_dynamics():
    sc = free_inertial(mass=1e-2, dt=1e-4, n=3000)
    b = NumpyBackend(sc, initial_state(sc))
    b.advance(300)
    kt_t, kt_r = kT(sc)
    v = b.state.velocity_prev[0]
    n = v.size
    assert sc.mass * np.mean(v * v) == pytest.approx(kt_t, rel=5 * np.sqrt(2 / n))
    p = b.state.orientation[0]
    w = b.state.angular_velocity[0]
    w_perp = w - np.sum(w * p, axis=1, keepdims=True) * p
    i_perp = sc.moments_of_inertia[0]
    assert i_perp * np.mean(np.sum(w_perp**2, axis=1)) / 2 == pytest.approx(kt_r, rel=5 * np.sqrt(1 / p.shape[0]))


def test_ballistic_short_time_msd():
    """For t << m/A: MSD = <v^2> t^2 = 3 (kT/m) t^2."""
    sc = free_inertial(mass=10.0, dt=1e-3, n=3000)
    b = NumpyBackend(sc, initial_state(sc))
    x0 = b.state.unwrapped_position[0].copy()
    b.advance(10)  # t = 0.01, tau = m/A ~ 25
    msd = np.mean(np.sum((b.state.unwrapped_position[0] - x0) ** 2, axis=1))
    t = 10 * sc.dt
    assert msd == pytest.approx(3 * kT(sc)[0] / sc.mass * t**2, rel=0.05)


@pytest.mark.slow  # > 7 s on the 2-core machine: the default set stays under 5 min
def test_small_mass_recovers_inertialess_diffusivities():
    sc = free_inertial(mass=1e-6, dt=1e-4, n=2000)
    b = NumpyBackend(sc, initial_state(sc))
    x0 = b.state.unwrapped_position[0].copy()
    p0 = b.state.orientation[0].copy()
    b.advance(2000)
    t = 2000 * sc.dt
    res, rp = sc.resistance, sc.aspect_ratio
    d_t0 = (4 / 3 * rp**2 * res.Y_C / res.X_A + 2 * 4 / 3 * rp**2 * res.Y_C / res.Y_A) / 3
    sq = np.sum((b.state.unwrapped_position[0] - x0) ** 2, axis=1)
    assert np.mean(sq) / (6 * t) == pytest.approx(d_t0, abs=4 * np.std(sq) / np.sqrt(sq.size) / (6 * t) + 0.01 * d_t0)
    corr = np.sum(b.state.orientation[0] * p0, axis=1)
    d_r = -np.log(corr.mean()) / (2 * t)
    d_r_err = corr.std() / np.sqrt(corr.size) / corr.mean() / (2 * t)
    assert d_r == pytest.approx(1.0, abs=4 * d_r_err + 0.01)


def test_fitted_diffusivities_follow_the_langevin_prediction_of_fig_a1():
    """Free fibers with m* = 0.1 over lags <= 0.68 t_s: the analysis's D_T*, D_R* are ~25 % low, as
    analysis.diffusion.inertial_fit predicts for those windows (within 3 standard errors + 3 % for its first-order
    approximation); the biases come from the ballistic start, not from a changed long-time diffusivity."""
    from fiberpipe.analysis.diffusion import diffusivities, inertial_fit

    sc = load_scene({"aspect_ratio": 5.0, "n_fibers": 400, "volume_fraction": 0.005, "peclet": 0.0, "dt": 1e-3,
                     "t_end": 2.0, "output": {"every": 0.04, "series_every": 1000}, "mass": 0.1,
                     "interaction": {"f_rep": 0.0, "f_att": 0.0}, "seed": 3})
    b = NumpyBackend(sc, initial_state(sc))
    frames = {"c": [], "p": [], "q": [], "t": []}
    for f in range(51):
        if f:
            b.advance(40 * f)
        frames["c"].append(b.state.unwrapped_position[0].copy())
        frames["p"].append(b.state.orientation[0].copy())
        frames["q"].append(b.state.quaternion[0].copy())
        frames["t"].append(b.state.step * sc.dt)
    d = diffusivities(*(np.array(frames[k]) for k in "cptq"), start=0.68, max_lag=0.68, aspect_ratio=5.0,
                      rotational_diffusivity=1.0)
    pred = inertial_fit(d["lag"].values, 0.1, 5.0, fit_end=float(d.attrs["fit_end"]), trace_threshold=0.3)
    for name in ("D_T_norm", "D_R_norm"):
        assert pred[name] < 0.8  # a bias far beyond the noise
        assert abs(float(d[name]) - pred[name]) < 3 * float(d[name + "_sem"]) + 0.03, (name, float(d[name]), pred[name])
