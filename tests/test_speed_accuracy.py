"""The speed-accuracy sweep's error bars: paired differences of runs sampled at the same times."""
import math

import numpy as np
import pytest

from fiberpipe import speed_accuracy as sa


def test_difference_sem_removes_what_paired_samples_share():
    rng = np.random.default_rng(0)
    x = rng.normal(size=500).cumsum()  # a strongly correlated series
    # a run that differs from the reference by a constant: its mean differs by exactly that, with no uncertainty
    assert sa.difference_sem(x + 0.1, x, 1.0, 1.0) == pytest.approx(0.0, abs=1e-12)
    # unpaired (no samples, other lengths or a failed run's NaNs): the two errors combined as independent
    assert sa.difference_sem(None, x, 0.3, 0.4) == pytest.approx(0.5)
    assert sa.difference_sem(x[:-1], x, 0.3, 0.4) == pytest.approx(0.5)
    assert sa.difference_sem(np.full_like(x, np.nan), x, 0.3, 0.4) == pytest.approx(0.5)
    # otherwise the blocked error of the difference
    y = rng.normal(size=500)
    assert sa.difference_sem(x + y, x, 1.0, 1.0) == pytest.approx(sa._blocked(y)[1], rel=1e-12)


@pytest.mark.filterwarnings("ignore:the smallest box side")
def test_flexible_sweep_keeps_its_samples_and_pairs_them_with_the_reference(monkeypatch):
    description, kind, config, _, _, _ = sa.SCENES["flexible"]
    monkeypatch.setitem(sa.SCENES, "flexible", (description, kind, config, (5e-4, 2.5e-4), 0.1, 0.02))
    ds = sa.sweep("flexible")
    assert ds.attrs["thesis_dt"] == sa.THESIS_DT_FLEXIBLE and list(ds["failure"].values) == ["", ""]
    assert ds.attrs["paired_errors"] == "yes"
    for name in ("eta_r", "E_elas", "S"):
        samples = ds[f"{name}_series"].values
        assert samples.shape == (2, 50) and np.all(np.isfinite(samples))
        assert ds[name].values[0] == pytest.approx(samples[0].mean())
        ref = float(ds[f"{name}_reference"])
        assert ref == ds[name].values[0]  # the smallest dt is the reference
        assert ds[f"{name}_error"].values[0] == 0 and ds[f"{name}_error_sem"].values[0] == 0
        expected = sa._blocked(samples[1] - samples[0])[1] / abs(ref)
        assert ds[f"{name}_error_sem"].values[1] == pytest.approx(expected, rel=1e-12)
        assert math.isfinite(ds[f"{name}_error"].values[1])


def test_brownian_sweep_combines_the_errors_instead_of_pairing(monkeypatch):
    """Runs at two dt get different Brownian kicks: their difference drifts from the common start, so the samples are
    not paired and the error bar is the two runs' errors combined."""
    description, kind, config, _, _, _ = sa.SCENES["rheology_pe1000"]
    monkeypatch.setitem(sa.SCENES, "rheology_pe1000", (description, kind, config, (1e-3, 5e-4), 0.05, 0.002))
    ds = sa.sweep("rheology_pe1000")
    assert ds.attrs["paired_errors"] == "no"
    r = float(ds["eta_r_reference"])
    sem = ds["eta_r_sem"].values
    assert ds["eta_r_error_sem"].values[1] == pytest.approx(math.hypot(sem[1], sem[0]) / abs(r), rel=1e-12)


def test_a_split_sweep_runs_its_own_ladder(monkeypatch):
    """``integrator='split'`` without dts sweeps SPLIT_DTS's ladder of the scene (AB2's otherwise) and records the
    integrator, which the chart's variant names."""
    description, kind, config, _, _, _ = sa.SCENES["rheology_pe1000"]
    small = {**config, "aspect_ratio": 5.0, "n_fibers": 20, "volume_fraction": 0.01}  # placed at once
    monkeypatch.setitem(sa.SCENES, "rheology_pe1000", (description, kind, small, (5e-4,), 0.02, 0.002))
    monkeypatch.setitem(sa.SPLIT_DTS, "rheology_pe1000", (1e-3, 2e-3))
    ds = sa.sweep("rheology_pe1000", integrator="split")
    assert list(ds["dt"].values) == [1e-3, 2e-3] and ds.attrs["integrator"] == "split"
    assert list(sa.sweep("rheology_pe1000")["dt"].values) == [5e-4]


def test_gpu_sweeps_in_docs_chart_against_one_reference(tmp_path):
    """The committed GPU sweep files (docs/speed_accuracy_gpu) chart together: a variant's error is measured against
    the reference sweep's reference value, and the float32 sweep stays within 1e-3 of float64 where both ran."""
    from pathlib import Path

    import xarray as xr

    from fiberpipe.plots.speed_accuracy import errors_against, plot

    root = Path(__file__).resolve().parents[1] / "docs" / "speed_accuracy_gpu"
    f64 = xr.open_dataset(root / "sa_rheology_pe1000_cupy_float64.nc")
    f32 = xr.open_dataset(root / "sa_rheology_pe1000_cupy_float32.nc")
    err, sem = errors_against(f32, f64, "eta_r")
    r = float(f64["eta_r_reference"])
    assert np.allclose(err, np.abs(f32["eta_r"].values - r) / abs(r), equal_nan=True)
    ran = f32["failure"].values == ""
    assert ran.sum() >= 2 and np.all(err[ran] < 1e-3 + f64["eta_r_error"].values[ran]) and np.all(np.isfinite(sem[ran]))
    plot([f64, f32], str(tmp_path / "chart.png"))
    assert (tmp_path / "chart.png").stat().st_size > 10_000
