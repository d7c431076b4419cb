"""Block averages and Student-t intervals (analysis.statistics)."""

import numpy as np
import pytest
import xarray as xr

from fiberpipe.analysis.statistics import block_average, block_edges, summarise, t_interval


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
    assert float(s.x_ci95) < float(s.x_seed_ci95)
