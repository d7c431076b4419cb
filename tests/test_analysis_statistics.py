"""Block averages and Student-t intervals (analysis.statistics)."""

import numpy as np
import pytest
import xarray as xr

from fiberpipe.analysis.statistics import (block_average, block_edges, debiased_lag1, decorrelated_interval,
                                          lag1_autocorrelation, regularized_incomplete_beta, summarise, t_interval,
                                          t_quantile)


def test_block_edges_follow_the_thesis_protocol():
    t = np.arange(0, 1001) * 0.1  # t = 0 .. 100
    np.testing.assert_allclose(block_edges(t, 10.0, 40.0), [40, 50, 60, 70, 80, 90, 100])
    np.testing.assert_allclose(block_edges(t[:-1], 10.0, 40.0), [40, 50, 60, 70, 80, 90, 100])  # ends at 99.9
    np.testing.assert_allclose(block_edges(t[:-5], 10.0, 40.0), [40, 50, 60, 70, 80, 90])  # 99.5: last incomplete


def test_block_average_ci_covers_the_mean_of_iid_data(rng):
    t = np.arange(0, 1000) * 0.1  # 6 blocks of 10 from t = 40
    hits = 0
    trials = 600
    for _ in range(trials):
        x = 3.0 + rng.normal(size=t.size)
        ds = block_average(x, t, 10.0, 40.0)
        assert int(ds.n_blocks) == 6
        hits += abs(float(ds["mean"]) - 3.0) <= float(ds.ci95)
    # binomial 3-sigma band around 95%; a normal (1.96) interval with 6 blocks would cover only ~89%
    assert abs(hits / trials - 0.95) < 3 * np.sqrt(0.95 * 0.05 / trials)


def test_t_interval_matches_textbook_values():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    mean, half, n = t_interval(x)
    assert mean == 2.5 and n == 4
    assert half == pytest.approx(3.182446305 * np.std(x, ddof=1) / 2.0)


DOFS = [*range(1, 41), 0.5, 1.5, 2.7, 60, 100, 1000]


def test_t_quantile_matches_scipy_in_the_tails():
    """The hand-written quantile against scipy.stats.t.ppf to 1e-12 at the levels intervals use and beyond."""
    stats = pytest.importorskip("scipy.stats")
    for p in (1e-9, 1e-4, 0.005, 0.025, 0.1, 0.25, 0.75, 0.9, 0.95, 0.975, 0.995, 1 - 1e-4, 1 - 1e-9):
        for dof in DOFS:
            assert t_quantile(p, dof) == pytest.approx(stats.t.ppf(p, dof), rel=1e-12), (p, dof)
        # beyond a few thousand degrees of freedom log B(dof/2, 1/2) from lgamma differences loses digits
        assert t_quantile(p, 1e4) == pytest.approx(stats.t.ppf(p, 1e4), rel=1e-10), p


def test_t_quantile_inverts_the_cdf_near_the_centre():
    """Near p = 1/2, where closed forms and scipy lose digits to cancellation, the quantile's CDF is p to 1e-13."""
    stats = pytest.importorskip("scipy.stats")
    for p in (0.3, 0.45, 0.4999, 0.5001, 0.55, 0.7):
        for dof in DOFS:
            t = t_quantile(p, dof)
            assert np.sign(t) == np.sign(p - 0.5)
            assert stats.t.cdf(t, dof) == pytest.approx(p, abs=1e-13), (p, dof)
    assert t_quantile(0.5, 3) == 0.0
    assert t_quantile(0.975, 1) == pytest.approx(np.tan(np.pi * 0.475), rel=1e-13)  # Cauchy: tan(pi (p - 1/2))
    assert t_quantile(0.975, 2) == pytest.approx(0.95 / np.sqrt(2 * 0.975 * 0.025), rel=1e-13)


def test_t_quantile_takes_arrays_and_rejects_what_has_no_quantile():
    q = t_quantile(0.975, np.array([[1, 2], [5, 5]]))
    assert q.shape == (2, 2) and q[1, 0] == q[1, 1] == pytest.approx(2.5705818356363146, rel=1e-13)  # t_{0.975, 5}
    assert isinstance(t_quantile(0.975, 5), float)
    assert np.isnan(t_quantile(1.0, 5)) and np.isnan(t_quantile(0.975, 0))


def test_regularized_incomplete_beta_against_scipy():
    special = pytest.importorskip("scipy.special")
    for a, b in ((0.5, 0.5), (0.5, 3.0), (2.0, 0.5), (10.0, 0.5), (0.5, 500.0), (7.3, 2.2)):
        for x in (0.0, 1e-12, 1e-3, 0.2, 0.5, 0.8, 0.999, 1.0):
            assert regularized_incomplete_beta(x, a, b) == pytest.approx(special.betainc(a, b, x), rel=1e-12, abs=1e-300)


def test_summarise_pools_blocks_and_seeds(rng):
    t = np.arange(0, 100.0, 0.5)
    runs = np.stack([5.0 + k + 0.01 * rng.normal(size=t.size) for k in range(3)])  # seeds differ by 1
    ds = xr.Dataset({"x": (("run", "frame"), runs), "time": (("run", "frame"), np.tile(t, (3, 1)))})
    s = summarise(ds, ["x"], block=10.0, start=40.0)
    assert s.x_block.shape == (3, 6)
    assert float(s.x_mean) == pytest.approx(6.0, abs=1e-2)
    assert float(s.x_seed_mean) == pytest.approx(6.0, abs=1e-2)
    # over seeds: t(0.975, 2) * 1 / sqrt(3)
    assert float(s.x_seed_ci95) == pytest.approx(4.302653 / np.sqrt(3), rel=1e-3)
    # the pooled blocks sit in three groups (one per seed): correlated about the grand mean, so the pooled interval
    # is not the naive one over 18 "independent" blocks, which would hide the seeds' spread
    naive = t_interval(s.x_block.values.ravel())[1]
    assert float(s.x_ci95) > 3 * naive and float(s.x_seed_ci95) > naive
    assert float(s.x_block_r1) > 0.5


def _ar1_blocks(rng, n_blocks, rho, n_series):
    """n_series AR(1) sequences of block means with unit variance and coefficient rho (true mean 0)."""
    x = np.empty((n_series, n_blocks))
    noise = rng.normal(size=(n_series, n_blocks))
    x[:, 0] = noise[:, 0]
    for k in range(1, n_blocks):
        x[:, k] = rho * x[:, k - 1] + np.sqrt(1.0 - rho * rho) * noise[:, k]
    return x


@pytest.mark.parametrize("n_blocks", [6, 48])
def test_decorrelated_interval_keeps_95_percent_on_independent_blocks(rng, n_blocks):
    trials = 1500
    series = _ar1_blocks(rng, n_blocks, 0.0, trials)
    hits = sum(abs(m) <= h for m, h, *_ in (decorrelated_interval(b[None]) for b in series))
    # it may only be more cautious than the plain interval: 95 % to 97 % (96 % measured), +- 3 binomial sigma
    sigma = np.sqrt(0.95 * 0.05 / trials)
    assert 0.95 - 3 * sigma <= hits / trials <= 0.97 + 3 * sigma


@pytest.mark.parametrize("rho, floor", [(0.5, 0.91), (0.8, 0.86)])
def test_decorrelated_interval_covers_correlated_blocks_where_the_plain_one_fails(rng, rho, floor):
    """48 blocks whose means are AR(1) with coefficient rho, as chapter 4's short blocks are (0.7-0.94 measured):
    the plain t interval covers ~75 % (rho = 0.5) and ~46 % (0.8); the decorrelated one ~93 % and ~88 %."""
    trials = 1500
    series = _ar1_blocks(rng, 48, rho, trials)
    plain = np.mean([abs(m) <= h for m, h, _ in (t_interval(b) for b in series)])
    results = [decorrelated_interval(b[None]) for b in series]
    hits = np.mean([abs(m) <= h for m, h, *_ in results])
    sigma = np.sqrt(0.9 * 0.1 / trials)
    assert plain < 0.8
    assert hits >= floor - 3 * sigma
    assert np.median([merged for _, _, merged, *_ in results]) >= 2  # it merged blocks to get there


def test_debiased_lag1_recovers_the_ar1_coefficient(rng):
    for rho in (0.0, 0.5, 0.8):
        raw = np.array([float(lag1_autocorrelation(b[None])) for b in _ar1_blocks(rng, 40, rho, 4000)])
        assert np.mean(debiased_lag1(raw, 40)) == pytest.approx(rho, abs=0.02)
        assert np.mean(raw) < rho - 0.02  # the sample value is biased low by (1 + 3 rho)/n
