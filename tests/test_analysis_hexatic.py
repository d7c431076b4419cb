"""Hexatic order psi_6 and bond-angle distribution f(theta) (analysis.hexatic)."""

import numpy as np
import pytest

import synthetic as syn
from fiberpipe.analysis.hexatic import hexatic_order


def lattice(a=2.2, nx=20, ny=20):
    pos, lx, ly = syn.triangular_layer(nx, ny, a)
    return pos, np.array([lx, ly, 40.0])


def mass_near(ds, angle, width=3.0):
    theta, f = ds.theta.values, ds.f_theta.values[0]
    dtheta = theta[1] - theta[0]
    return np.sum(f[np.abs(theta - angle) < width]) * dtheta


@pytest.mark.parametrize("offset", [0.0, 3.7])
def test_triangular_lattice_has_psi6_one_and_f_peaks_at_60_120(offset):
    pos, box = lattice()
    ds = hexatic_order(pos, box, offset, half_length=3.0, orientation=np.tile([0.0, 0.0, 1.0], (pos.shape[0], 1)))
    assert ds.psi6.values[0] == pytest.approx(1.0, abs=1e-12)
    assert ds.psi6_local.values[0] == pytest.approx(1.0, abs=1e-12)
    assert ds.n_valid.values[0] == pos.shape[0]
    # of the 15 pairs of the six neighbours, 6 are 60 deg apart, 6 are 120 deg and 3 are 180 deg
    assert mass_near(ds, 60.0) == pytest.approx(6 / 15)
    assert mass_near(ds, 120.0) == pytest.approx(6 / 15)
    assert mass_near(ds, 180.0) == pytest.approx(3 / 15)
    assert np.sum(ds.f_theta.values[0]) * (ds.theta.values[1] - ds.theta.values[0]) == pytest.approx(1.0)


def test_rotated_lattice_keeps_global_order():
    pos, _box = lattice(nx=30, ny=30)
    c, s = np.cos(0.3), np.sin(0.3)
    inner = pos[np.linalg.norm(pos[:, :2], axis=1) < 18.0] @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    ds = hexatic_order(
        inner, np.array([80.0, 80.0, 40.0]), 0.0, half_length=3.0, director=[0.0, 0.0, 1.0], r_search=1.2 * 2.2
    )
    # with only the first shell in range, rim fibers (fewer than six neighbours) are left out
    assert 0.7 * inner.shape[0] < ds.n_valid.values[0] < inner.shape[0]
    assert ds.psi6.values[0] == pytest.approx(1.0, abs=1e-12)


def test_random_layer_has_small_psi6(rng):
    box = np.array([60.0, 60.0, 40.0])
    pos = syn.uniform_positions(rng, 700, box)
    pos[:, 2] = 0.0
    ds = hexatic_order(pos, box, 0.0, half_length=3.0, director=[0.0, 0.0, 1.0], r_search=8.0)
    n = ds.n_valid.values[0]
    assert n > 500
    # |<psi>| of n independent unit-modulus phases is ~ n^-1/2; neighbours share bonds, so allow 5 n^-1/2
    assert ds.psi6.values[0] < 5.0 / np.sqrt(n)
    assert 0.2 < ds.psi6_local.values[0] < 0.6  # local order of a random (Poisson) layer


def test_neighbouring_layers_are_not_counted(rng):
    pos, box = lattice()
    other = syn.uniform_positions(rng, 400, box)
    other[:, 2] = 12.0  # a disordered layer one layer spacing (r_p = 5: L + D = 12) above
    both = np.concatenate([pos, other])
    ds = hexatic_order(both, box, 0.0, half_length=5.0, director=[0.0, 0.0, 1.0])
    psi = ds.psi6_fiber_real.values[0, : pos.shape[0]]
    np.testing.assert_allclose(psi, 1.0, atol=1e-12)
