"""Rheology post-processing (analysis.stress) and checks of the in-run stress formulas it relies on."""

import math

import numpy as np
import pytest

from fiberpipe import space
from fiberpipe.analysis import stress_analysis
from fiberpipe.analysis.contacts import pairs_within
from fiberpipe.physics.stress import stresslet_stress, virial_stress

RP = 5.0


def test_synthetic_series_gives_the_expected_viscosity(rng):
    t = np.arange(0, 100.0, 0.01)
    pe, eta_r, n1, n2 = 20.0, 3.2, 0.7, -0.2
    shear_rate = 1.0  # t_s = 1/shear rate
    sigma = np.zeros((t.size, 6))
    sigma[:, 2] = (eta_r - 1.0) * shear_rate + 0.5 * rng.normal(size=t.size)  # xz
    sigma[:, 3] = 0.1  # yy
    sigma[:, 5] = sigma[:, 3] + n2  # zz
    sigma[:, 0] = sigma[:, 5] + n1  # xx
    ds = stress_analysis(t, sigma, shear_rate, order_S=np.full(t.size, 0.4), rotational_diffusivity=1.0 / pe,
                         parts={"virial": sigma * 0.25, "stresslet": sigma * 0.75})  # fmt: skip
    assert int(ds.eta_r_block.sizes["block"]) == 6
    assert abs(float(ds.eta_r_mean) - eta_r) < float(ds.eta_r_ci95)
    assert float(ds.eta_r_ci95) < 0.05
    assert float(ds.N1_mean) == pytest.approx(n1) and float(ds.N2_mean) == pytest.approx(n2)
    assert float(ds.N1_per_DR_mean) == pytest.approx(n1 * pe)  # N/(eta0 D_R) = N* Pe for t_s = 1/shear rate
    assert float(ds.S_mean) == pytest.approx(0.4)
    assert float(ds.eta_r_virial_mean) + float(ds.eta_r_stresslet_mean) == pytest.approx(float(ds.eta_r_mean) - 1.0)
    assert ds.eta_r.attrs["units"] == "1" and ds.N1.attrs["units"] == "eta0/t_s"


def test_without_shear_eta_r_is_undefined():
    ds = stress_analysis(np.arange(0, 60.0, 1.0), np.ones((60, 6)), 0.0)
    assert np.isnan(float(ds.eta_r_mean))
    assert float(ds.N1_mean) == 0.0


# ---- the virial under periodic and sheared boundaries -------------------------------------------------------
BOX = np.array([20.0, 22.0, 24.0])
OFFSET = 6.3
CUT = 3.0


def pair_forces(x):
    """Soft repulsion between centres closer than CUT: F_ij (on i from j) = -k (CUT - r) s/r, s = r_j - r_i."""
    i, j, s = pairs_within(x, BOX, OFFSET, CUT)
    r = np.linalg.norm(s, axis=1)
    f = -(CUT - r)[:, None] * s / r[:, None]
    return i, j, s, f


def virial(x):
    _, _, s, f = pair_forces(x)
    return virial_stress(s, f, RP, np.prod(BOX))


def naive_virial(x):
    """Thesis Eq. 2.128 with absolute (wrapped) positions: -(6 pi r_p / V) sum_i r_i F_i."""
    i, j, _, f = pair_forces(x)
    total = np.zeros_like(x)
    np.add.at(total, i, f)
    np.add.at(total, j, -f)
    return -6.0 * math.pi * RP / np.prod(BOX) * np.einsum("na,nb->ab", x, total)


@pytest.fixture
def config(rng):
    return space.minimum_image((rng.random((600, 3)) - 0.5) * BOX, BOX, OFFSET)


def test_virial_is_unchanged_by_shifts_of_the_system(config):
    ref = virial(config)
    assert np.abs(ref).max() > 1.0
    lattice = space.cell_matrix(BOX, OFFSET)
    for shift in (lattice[2], lattice[0] - 2 * lattice[2], np.array([3.3, -7.1, 11.7])):
        moved = space.minimum_image(config + shift, BOX, OFFSET)
        np.testing.assert_allclose(virial(moved), ref, atol=1e-10 * np.abs(ref).max())


def test_naive_virial_depends_on_where_the_boundary_cuts(config):
    ref = virial(config)
    moved = space.minimum_image(config + np.array([3.3, -7.1, 11.7]), BOX, OFFSET)
    a, b = naive_virial(config), naive_virial(moved)
    assert np.abs(a - ref).max() > 0.1 * np.abs(ref).max()  # pairs across the boundary add L F_ij terms
    assert np.abs(a - b).max() > 0.1 * np.abs(ref).max()
    # away from every boundary both forms agree
    inner = config[np.all(np.abs(config) < 0.5 * BOX - CUT, axis=1)]
    np.testing.assert_allclose(naive_virial(inner), virial(inner), atol=1e-10 * np.abs(ref).max())


# ---- the slender-body stresslet by hand (Eq. 2.131) ----------------------------------------------------------
SHEAR = np.zeros((3, 3))
SHEAR[2, 0] = 1.0  # U = z e_x, G_ab = dU_b/dx_a
PREF = 4 * math.pi * RP**3 / (3 * math.log(2 * RP) * 1000.0)


def test_stresslet_of_a_fiber_along_the_flow_vanishes():
    # p = e_x: (p.nabla)U = p_z e_x = 0 and pp:G = 0, so the bracket is zero
    s = stresslet_stress(np.array([[1.0, 0, 0]]), np.zeros((1, 3)), SHEAR, RP, 1000.0)
    np.testing.assert_allclose(s, 0.0, atol=1e-15)


def test_stresslet_of_a_fiber_along_the_gradient():
    # p = e_z, p_dot = 0: G^T.pp = e_x e_z and pp.G = e_z e_x, so xz = zx = 1 and nothing else
    s = stresslet_stress(np.array([[0.0, 0, 1.0]]), np.zeros((1, 3)), SHEAR, RP, 1000.0)
    expected = np.zeros((3, 3))
    expected[0, 2] = expected[2, 0] = 1.0
    np.testing.assert_allclose(s, PREF * expected, atol=1e-15)


def test_stresslet_of_a_tilted_rotating_fiber():
    c = 0.8
    p = np.array([[1.0, 0.0, 1.0]]) / math.sqrt(2)
    p_dot = np.array([[0.0, c, 0.0]])
    # by hand: G^T p = e_x/sqrt2, pp:G = 1/2; bracket = e_x p + p e_x - pp/2 - (p p_dot + p_dot p)
    h = 1 / math.sqrt(2)
    expected = np.array([[0.75, -c * h, 0.25], [-c * h, 0.0, -c * h], [0.25, -c * h, -0.25]])
    np.testing.assert_allclose(stresslet_stress(p, p_dot, SHEAR, RP, 1000.0), PREF * expected, atol=1e-14)
