"""Diffusivities from synthetic Brownian paths with known D (analysis.diffusion)."""

import numpy as np
import pytest

import synthetic as syn
from fiberpipe.analysis.diffusion import DiffusionAccumulator, diffusivities, finish, short_time_diffusivities
from fiberpipe.physics.resistance import resistance_functions

BOX = np.array([50.0, 50.0, 50.0])


def within(ds, name, truth, k=4.0):
    value, sem = float(ds[name]), float(ds[f"{name}_sem"])
    assert sem < 0.05 * truth, (name, sem)
    assert abs(value - truth) < k * sem, (name, value, truth, sem)


def test_msd_of_random_walks_recovers_D(rng):
    unw, _ = syn.translational_walk(rng, 1000, 120, 0.05, 0.7, BOX)
    orient = np.broadcast_to([0.0, 0.0, 1.0], unw.shape)
    ds = diffusivities(unw, orient, np.arange(120) * 0.05, max_lag=2.0, origin_every=0.2)
    within(ds, "D_T", 0.7)
    assert float(ds.msd[0]) == 0.0


def test_rotational_random_walk_recovers_D_R(rng):
    q, p = syn.rotational_walk(rng, 3000, 100, 0.02, 1.0, substeps=10)
    ds = diffusivities(np.zeros(p.shape), p, np.arange(100) * 0.02, q, max_lag=1.5, origin_every=0.1)
    within(ds, "D_R", 1.0)
    # Tr <R> = 3 exp(-2 D_R t) along the curve; 3 <p.p'> over N fibers has an error of at most ~ sqrt(3/N)
    # (origins closer than the decorrelation time 1/(2 D_R) add little)
    lag = ds.lag.values
    sel = lag <= 1.0
    assert np.all(np.abs(ds.trace_R.values - 3 * np.exp(-2 * lag))[sel] < 4 * np.sqrt(3.0 / 3000))
    assert 1.0 < ds.attrs["D_R_fit_end"] < 1.2  # stops where Tr R falls to 0.3 (t = ln(10)/2 = 1.15)


def test_body_frame_diffusivities_of_anisotropic_rods(rng):
    d_par, d_perp, d_r = 1.0, 0.5, 0.1
    r, q, p = syn.brownian_rods(rng, 1000, 80, 0.1, d_par, d_perp, d_r, BOX, substeps=5)
    ds = diffusivities(r, p, np.arange(80) * 0.1, q, max_lag=3.0)
    within(ds, "D_par", d_par)
    within(ds, "D_perp", d_perp)
    within(ds, "D_T", (d_par + 2 * d_perp) / 3)  # lab frame, isotropic orientations
    within(ds, "D_R", d_r)


def test_vorticity_direction_under_shear(rng):
    unw, _ = syn.translational_walk(rng, 800, 100, 0.05, 0.4, BOX)
    # add the affine flow U = z e_x integrated along each path
    unw[:, :, 0] += np.cumsum(np.concatenate([np.zeros((1, 800)), unw[:-1, :, 2] * 0.05]), axis=0)
    orient = np.broadcast_to([1.0, 0.0, 0.0], unw.shape)
    ds_y = diffusivities(unw, orient, np.arange(100) * 0.05, directions="y", max_lag=2.0)
    ds_all = diffusivities(unw, orient, np.arange(100) * 0.05, directions="xyz", max_lag=2.0)
    within(ds_y, "D_T", 0.4)
    assert float(ds_all.D_T) > 2.0 * 0.4  # convection by the flow inflates the full MSD


def test_chunked_accumulation_equals_one_pass(rng):
    unw, _ = syn.translational_walk(rng, 50, 40, 0.1, 1.0, BOX)
    q, p = syn.rotational_walk(rng, 50, 40, 0.1, 0.5, substeps=2)
    a, b = DiffusionAccumulator(50, 10, 2, 3), DiffusionAccumulator(50, 10, 2, 3)
    a.add(unw, p, q)
    for k in range(0, 40, 7):
        b.add(unw[k : k + 7], p[k : k + 7], q[k : k + 7])
    da, db = finish(a, 0.1), finish(b, 0.1)
    np.testing.assert_allclose(da.msd.values, db.msd.values)
    np.testing.assert_allclose(da.trace_R.values, db.trace_R.values)
    assert float(da.D_T) == float(db.D_T)


def test_short_time_values_follow_from_the_resistance_functions():
    rp, kT, eta, b = 5.0, 1.3, 0.7, 1.0
    rf = resistance_functions(rp)
    l = rp * b
    d_r = kT / (8 * np.pi * eta * l**3 * rf.Y_C)
    ref = short_time_diffusivities(rp, 1.0)  # in b^2 D_R
    assert ref["D_par0"] == pytest.approx(kT / (6 * np.pi * eta * l * rf.X_A) / d_r)
    assert ref["D_perp0"] == pytest.approx(kT / (6 * np.pi * eta * l * rf.Y_A) / d_r)
    assert ref["D_T0"] == pytest.approx((ref["D_par0"] + 2 * ref["D_perp0"]) / 3)
    assert short_time_diffusivities(rp, 0.25)["D_T0"] == pytest.approx(0.25 * ref["D_T0"])
    assert ref["D_par0"] > ref["D_perp0"]  # a rod moves more easily along its axis


def test_normalised_values(rng):
    ref = short_time_diffusivities(5.0, 1.0)
    r, q, p = syn.brownian_rods(rng, 300, 30, 0.05, ref["D_par0"], ref["D_perp0"], 1.0, BOX, substeps=5)
    ds = diffusivities(r, p, np.arange(30) * 0.05, q, max_lag=0.5, aspect_ratio=5.0, rotational_diffusivity=1.0)
    assert abs(float(ds.D_T_norm) - 1.0) < 4 * float(ds.D_T_norm_sem)
    assert abs(float(ds.D_R_norm) - 1.0) < 4 * float(ds.D_R_norm_sem)
