"""Segment-segment closest approach against dense brute-force sampling, for every contact type."""
import numpy as np
import pytest

from fiberpipe.physics.geometry import segment_contact

L_HALF = 3.0


def brute_force_gap(s, pi, pj, l, n=801):
    u = np.linspace(-l, l, n)
    a = u[:, None] * pi  # points on i
    b = s + u[:, None] * pj  # points on j
    d = b[None, :, :] - a[:, None, :]
    return np.sqrt(np.min(np.einsum("abk,abk->ab", d, d)))


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


CASES = {
    "side-side crossing": (np.array([0.2, 0.1, 1.5]), unit([1, 0, 0]), unit([0, 1, 0])),
    "end-side": (np.array([4.0, 0.0, 1.0]), unit([1, 0, 0]), unit([0, 0, 1])),
    "end-end": (np.array([7.0, 1.0, 0.5]), unit([1, 0, 0]), unit([1, 1, 0])),
    "parallel overlapping": (np.array([1.0, 0.0, 2.1]), unit([1, 0, 0]), unit([1, 0, 0])),
    "antiparallel offset": (np.array([-2.0, 2.1, 0.0]), unit([1, 0, 0]), unit([-1, 0, 0])),
    "parallel end to end": (np.array([7.5, 0.3, 0.0]), unit([1, 0, 0]), unit([1, 0, 0])),
    "nearly parallel": (np.array([0.5, 1.8, 0.0]), unit([1, 0, 0]), unit([1, 1e-7, 0])),
    "crossing axes": (np.array([0.0, 0.0, 0.0]), unit([1, 0, 0]), unit([0, 1, 0])),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_cases_against_brute_force(name):
    s, pi, pj = CASES[name]
    c = segment_contact(s[None], pi[None], pj[None], L_HALF)
    assert c.gap[0] == pytest.approx(brute_force_gap(s, pi, pj, L_HALF), abs=2e-4)
    # the closest points are on the segments and realise the gap
    assert abs(c.u[0]) <= L_HALF + 1e-12 and abs(c.t[0]) <= L_HALF + 1e-12
    d = s + c.t[0] * pj - c.u[0] * pi
    assert np.linalg.norm(d) == pytest.approx(c.gap[0], abs=1e-12)
    assert np.linalg.norm(c.normal[0]) == pytest.approx(1.0)


def test_random_pairs_against_brute_force(rng):
    n = 300
    s = rng.uniform(-8, 8, size=(n, 3))
    pi = rng.normal(size=(n, 3))
    pj = rng.normal(size=(n, 3))
    pi /= np.linalg.norm(pi, axis=1, keepdims=True)
    pj /= np.linalg.norm(pj, axis=1, keepdims=True)
    c = segment_contact(s, pi, pj, L_HALF)
    brute = np.array([brute_force_gap(s[k], pi[k], pj[k], L_HALF) for k in range(n)])
    # the exact minimum can only be below the sampled one, and by no more than the sampling resolution
    assert np.all(c.gap <= brute + 1e-9)
    assert np.max(brute - c.gap) < 2e-4


def test_parallel_contact_at_midpoint_of_overlap():
    # j shifted by 2 along the common axis: the overlap on i is [-1, 3], its midpoint u = 1, t = -1
    c = segment_contact(np.array([[2.0, 0.0, 2.5]]), np.array([[1.0, 0, 0]]), np.array([[1.0, 0, 0]]), L_HALF)
    assert c.u[0] == pytest.approx(1.0) and c.t[0] == pytest.approx(-1.0)
    assert c.gap[0] == pytest.approx(2.5)
    assert np.allclose(c.normal[0], [0, 0, 1])


def test_symmetry_under_exchange(rng):
    s = rng.uniform(-6, 6, size=(50, 3))
    pi = rng.normal(size=(50, 3)); pi /= np.linalg.norm(pi, axis=1, keepdims=True)
    pj = rng.normal(size=(50, 3)); pj /= np.linalg.norm(pj, axis=1, keepdims=True)
    a = segment_contact(s, pi, pj, L_HALF)
    b = segment_contact(-s, pj, pi, L_HALF)
    assert np.allclose(a.gap, b.gap)
    assert np.allclose(a.normal, -b.normal)
