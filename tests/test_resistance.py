"""Resistance functions against closed forms and independently computed reference values."""
import numpy as np
import pytest

from fiberpipe.physics.resistance import (
    apply_transversely_isotropic,
    eccentricity,
    resistance_functions,
    transversely_isotropic,
)

# double-precision values from docs/thesis_code.md, Sec. 1.6 (r_e = 0.7 r_p)
REFERENCE = {
    14: (0.266776, 0.383356, 0.00708989, 0.134777, 0.131999),
    15: (0.259853, 0.375933, 0.00616285, 0.131105, 0.128748),
}


@pytest.mark.parametrize("rp", sorted(REFERENCE))
def test_reference_values(rp):
    r = resistance_functions(rp)
    assert np.allclose([r.X_A, r.Y_A, r.X_C, r.Y_C, r.Y_H], REFERENCE[rp], rtol=2e-5)


def test_eccentricity_is_the_prolate_one():
    # e = sqrt(1 - 1/r_e^2): real and in (0, 1) for r_e > 1 (the thesis's (1 - r_e^2)^(1/2) is imaginary)
    assert eccentricity(7.0) == pytest.approx(np.sqrt(48.0) / 7.0)
    with pytest.raises(ValueError):
        eccentricity(0.9)


@pytest.mark.parametrize("rp", [2.0, 5.0, 10.0, 50.0, 200.0])
def test_jeffery_shape_factor_is_exact(rp):
    r = resistance_functions(rp)
    re = 0.7 * rp
    assert r.jeffery_shape_factor == pytest.approx((re**2 - 1) / (re**2 + 1), rel=1e-10)


def test_sphere_limit():
    # as r_e -> 1 all functions tend to the sphere's value 1
    r = resistance_functions(1.001 / 0.7)  # r_e = 1.001: deviations are O(r_e - 1)
    assert np.allclose([r.X_A, r.Y_A, r.X_C, r.Y_C, r.X_M, r.Y_M, r.Z_M], 1.0, atol=5e-3)
    assert r.Y_H < 5e-3


def test_slender_body_limit():
    # slender body: axial drag 4 pi eta0 l / (ln 2 r_e - 1/2), i.e. X_A ~ 4 / (3 (2 ln 2 r_e - 1)); 1 %
    re = 0.7 * 2000
    r = resistance_functions(2000)
    assert r.X_A == pytest.approx(4.0 / (3.0 * (2 * np.log(2 * re) - 1)), rel=1e-2)


def test_power_tensors_eq_2_38(rng):
    p = rng.normal(size=(10, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    a, b = 0.4, 0.27
    M = transversely_isotropic(a, b, p)
    Minv = transversely_isotropic(1 / a, 1 / b, p)
    Mhalf = transversely_isotropic(a**0.5, b**0.5, p)
    eye = np.broadcast_to(np.eye(3), M.shape)
    assert np.allclose(M @ Minv, eye)
    assert np.allclose(Mhalf @ Mhalf, M)
    v = rng.normal(size=(10, 3))
    assert np.allclose(apply_transversely_isotropic(a, b, p, v), np.einsum("nij,nj->ni", M, v))


def test_stresslet_functions_slender_limit():
    """Kim & Karrila Table 3.4 for e -> 1: X^M -> 2/(15 (ln 2 r_e - 3/2)), Z^M -> 4/(5 r_e^2) (Hinch-Leal's 2 phi E term)."""
    r = resistance_functions(1e4)
    re = 0.7e4
    assert r.X_M == pytest.approx(2.0 / (15.0 * (np.log(2 * re) - 1.5)), rel=1e-3)
    assert r.Z_M == pytest.approx(4.0 / (5.0 * re**2), rel=1e-3)
