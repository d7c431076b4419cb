"""Nematic order parameter, director and biaxiality (analysis.order)."""

import numpy as np
import pytest

import synthetic as syn
from fiberpipe.analysis.order import director, order_parameters, q_tensor


def test_perfect_alignment_gives_one(rng):
    n = syn.unit_vectors(rng, 1)[0]
    p = np.tile(n, (500, 1)) * rng.choice([-1.0, 1.0], size=(500, 1))  # p and -p are the same axis
    ds = order_parameters(p)
    assert ds.S.values[0] == pytest.approx(1.0, abs=1e-12)
    assert ds.biaxiality.values[0] == pytest.approx(0.0, abs=1e-12)
    assert abs(ds.director.values[0] @ n) == pytest.approx(1.0, abs=1e-12)
    assert np.trace(ds.Q.values[0]) == pytest.approx(0.0, abs=1e-12)


def test_isotropic_order_is_small_and_shrinks_like_inverse_sqrt_n(rng):
    means = {}
    for n in (100, 10_000):
        p = syn.unit_vectors(rng, 200 * n).reshape(200, n, 3)
        means[n] = order_parameters(p).S.values.mean()
    assert means[10_000] < 0.03
    # E[S] sqrt(N) tends to a constant: the ratio of the two means is sqrt(100) = 10
    assert means[100] / means[10_000] == pytest.approx(10.0, rel=0.1)


def test_planar_isotropic_is_biaxial():
    a = np.linspace(0, np.pi, 360, endpoint=False)
    p = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    ds = order_parameters(p)
    # <pp> = diag(1/2, 1/2, 0): eigenvalues of Q are 1/6, 1/6, -1/3
    assert ds.S.values[0] == pytest.approx(0.25, abs=1e-12)
    assert ds.biaxiality.values[0] == pytest.approx(0.25, abs=1e-12)


def test_director_of_a_tilted_nematic(rng):
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    p = n + 0.2 * rng.normal(size=(5000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    d = director(p)
    assert abs(d @ n) > 0.999
    assert 0.5 < order_parameters(p).S.values[0] < 1.0
    assert q_tensor(p).shape == (3, 3)
