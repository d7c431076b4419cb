"""Failure modes just beyond the stability limit: the run stops with its diagnostic instead of writing garbage."""
import numpy as np
import pytest
import xarray as xr

from fiberpipe.engine.errors import BlowUp
from fiberpipe.engine.simulation import run
from fiberpipe.scene import load_scene
from fiberpipe.stability import largest_stable_dt, probe

SOFT = {"aspect_ratio": 5.0, "n_fibers": 150, "volume_fraction": 0.15, "peclet": 0.0, "max_overlap": 1.5,
        "interaction": {"f_rep": 3.5, "a_rep": 5.0}, "seed": 2}


def test_limit_is_bracketed_by_a_stable_and_a_failing_probe():
    limit, probes = largest_stable_dt(SOFT, steps=600, ladder=(2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3))
    assert limit is not None and limit < 1e-3
    assert any(p.stable and p.dt == limit for p in probes)
    last = probes[-1]
    # the contact instability shows as a runaway overlap or as the axis it flings round
    assert not last.stable and last.dt > limit and last.reason in ("overlap", "orientation")


def test_run_beyond_the_limit_stops_and_keeps_only_finite_frames(tmp_path):
    cfg = {**SOFT, "dt": 1e-3, "t_end": 1.0, "output": {"every": 5e-3, "series_every": 5}}
    with pytest.raises(BlowUp) as info:
        run(load_scene(cfg), tmp_path / "t.nc")
    assert info.value.reason in ("overlap", "orientation") and "time step" in str(info.value)
    ds = xr.open_dataset(tmp_path / "t.failed.nc", decode_times=False)
    assert np.all(np.isfinite(ds["center"].values)) and np.all(np.isfinite(ds["quaternion"].values))
    assert int(ds["step"].values[-1]) < info.value.step


def test_orientation_blow_up_is_detected():
    # no contacts; a rotational Brownian step of sqrt(2 dt) ~ 1 rad is meaningless and must stop the run
    cfg = {"aspect_ratio": 5.0, "n_fibers": 200, "volume_fraction": 0.01, "peclet": 0.0,
           "interaction": {"f_rep": 0.0, "f_att": 0.0}}
    result = probe(cfg, 0.5, steps=20)
    assert not result.stable and result.reason == "orientation"
    assert probe(cfg, 1e-3, steps=20).stable


@pytest.mark.slow
def test_suggested_dt_meets_its_tolerance_in_a_measured_error():
    """suggest-dt's step for 1 % at Pe = 1e3 (its shear-dominated accuracy bound, far above the Brownian bound's
    ~1e-4) reproduces eta_r of a run at dt = 2e-4 within 1 % plus two combined standard errors (~25 s)."""
    from fiberpipe.speed_accuracy import SCENES, suspension_scene
    from fiberpipe.stability import ACCURACY_K_BROWNIAN, suggest_dt

    config = SCENES["rheology_pe1000"][2]
    out = suggest_dt(config, tolerance=0.01, steps=300)
    assert out["dt"] > 2.0 * out["dt_accuracy"] * out["accuracy_k"] / ACCURACY_K_BROWNIAN  # the bound was relaxed
    ref = suspension_scene(config, 2e-4, 1.0, 0.25)
    got = suspension_scene(config, out["dt"], 1.0, 0.25)
    assert ref.failure is None and got.failure is None
    err = abs(got.values["eta_r"] - ref.values["eta_r"]) / ref.values["eta_r"]
    sem = np.hypot(got.errors["eta_r"], ref.errors["eta_r"]) / ref.values["eta_r"]
    assert err <= 0.01 + 2 * sem, (out["dt"], err, sem)


def test_stability_map_chart_and_table(tmp_path):
    """A one-cell map drawn by plots.stability_map: the CSV holds the cell's limit and how the next dt failed."""
    from fiberpipe.plots.stability_map import plot
    from fiberpipe.stability import stability_map

    ds = stability_map({k: SOFT[k] for k in ("aspect_ratio", "n_fibers", "volume_fraction", "max_overlap")},
                       a_rep=(5.0,), f_rep=(3.5,), peclet=(0.0,), steps=200)
    rows = plot(ds, str(tmp_path / "map.png"))
    assert (tmp_path / "map.png").stat().st_size > 0
    text = (tmp_path / "map.csv").read_text()
    assert len(rows) == 1 and rows[0]["dt_max"] == float(ds["dt_max"].values.ravel()[0])
    assert rows[0]["failure"] in ("overlap", "orientation", "nan") and rows[0]["failure"] in text
