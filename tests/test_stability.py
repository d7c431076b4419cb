"""Failure modes just beyond the stability limit: the run stops with its diagnostic instead of writing garbage."""
import numpy as np
import pytest
import xarray as xr

from fiberpipe.engine.errors import BlowUp
from fiberpipe.simulation import run
from fiberpipe.scene import load_scene
from fiberpipe.stability import largest_stable_dt, probe

SOFT = {"aspect_ratio": 5.0, "n_fibers": 150, "volume_fraction": 0.15, "peclet": 0.0, "max_overlap": 1.5,
        "interaction": {"f_rep": 3.5, "a_rep": 5.0}, "seed": 2}


@pytest.mark.slow  # ~12 s of probes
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


def test_no_contact_force_sets_no_contact_range_bound():
    """suggest-dt's accuracy bound resolves the range of the contact law that acts; with f_rep = f_att = 0 there is
    none (it suggested 2e-7 from the unused a_rep before)."""
    from fiberpipe.step_laws import contact_range_inverse

    it = load_scene({**SOFT, "interaction": {"f_rep": 0.0, "a_rep": 20.0}}).interaction
    assert contact_range_inverse(it) == 0.0
    it = load_scene({**SOFT, "interaction": {"f_rep": 0.0, "f_att": 1.0, "a_att": 36.0}}).interaction
    assert contact_range_inverse(it) == pytest.approx(6.0)
    assert contact_range_inverse(load_scene(SOFT).interaction) == 5.0


@pytest.mark.slow
def test_suggested_dt_meets_its_tolerance_in_a_measured_error():
    """suggest-dt's step for 1 % at Pe = 1e3 (its shear-dominated accuracy bound, far above the Brownian bound's
    ~1e-4) reproduces eta_r of a run at dt = 2e-4 within 1 % plus two combined standard errors (~25 s)."""
    from fiberpipe.speed_accuracy import SCENES, suspension_scene
    from fiberpipe.stability import suggest_dt
    from fiberpipe.step_laws import ACCURACY_K_BROWNIAN

    config = SCENES["rheology_pe1000"][2]
    out = suggest_dt(config, tolerance=0.01, steps=300)
    assert out["dt"] > 2.0 * out["dt_accuracy"] * out["accuracy_k"] / ACCURACY_K_BROWNIAN  # the bound was relaxed
    ref = suspension_scene(config, 2e-4, 1.0, 0.25)
    got = suspension_scene(config, out["dt"], 1.0, 0.25)
    assert ref.failure is None and got.failure is None
    err = abs(got.values["eta_r"] - ref.values["eta_r"]) / ref.values["eta_r"]
    sem = np.hypot(got.errors["eta_r"], ref.errors["eta_r"]) / ref.values["eta_r"]
    assert err <= 0.01 + 2 * sem, (out["dt"], err, sem)


@pytest.mark.slow  # > 7 s on the 2-core machine: the default set stays under 5 min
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


# ---- linked fibers ------------------------------------------------------------------------------------------------
FLEXIBLE = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "bend_angle": 0.6, "stiffness": 0.05,
            "friction": 15.0, "attraction": 50.0, "n_fibers": 40, "box": [70.0] * 3, "allow_small_box": True,
            "dt": 1e-4, "t_end": 0.1, "output": {"every": 0.1, "series_every": 50}, "seed": 1}  # fmt: skip


@pytest.mark.filterwarnings("ignore:the smallest box side")
def test_flexible_suggestion_is_half_the_binding_limit_and_runs():
    """The suggestion for linked fibers takes the smallest of the elastic, attractive-contact and probed limits, never
    probes beyond the elastic one (the scene would reject it) and is itself a dt the scene accepts and survives."""
    from fiberpipe.physics import flexible as fx
    from fiberpipe.stability import suggest_dt

    out = suggest_dt(FLEXIBLE, steps=300)
    sc = load_scene(FLEXIBLE)
    assert out["dt_elastic"] == pytest.approx(fx.elastic_stability_limit(0.05, 5, 0.6, sc.resistance))
    assert out["dt_contact"] == pytest.approx(fx.contact_stability_limit(sc.f_rep, sc.a_rep, 50.0, sc.a_att, sc.resistance))
    assert all(p.dt <= out["dt_elastic"] for p in out["probes"])
    limits = {"elastic modes": out["dt_elastic"], "attractive contact": out["dt_contact"]}
    if out["dt_stability_limit"] is not None and out["binding"] == "probed run":
        limits["probed run"] = out["dt_stability_limit"]
    assert out["binding"] == min(limits, key=limits.get)
    assert out["dt"] == pytest.approx(0.5 * limits[out["binding"]], rel=0.5)  # rounded to one digit
    assert probe(FLEXIBLE, out["dt"], steps=300).stable
    assert probe(FLEXIBLE, 1.01 * out["dt_elastic"], steps=300).reason == "elastic"


def test_contact_limit_is_the_linearised_eq_4_4_stiffness():
    """lambda = 2 k / Y^A with k = -dF/dh at h_eq (finite differences of Eq. 4.4); no attraction: no limit."""
    from fiberpipe.physics import flexible as fx
    from fiberpipe.physics.resistance import resistance_functions

    res = resistance_functions(15.0)
    h = fx.equilibrium_separation(150.0, 20.0, 50.0, 35.0)
    eps = 1e-7
    k = -(fx.normal_force_magnitude(h + eps, 150.0, 20.0, 50.0, 35.0) - fx.normal_force_magnitude(h - eps, 150.0, 20.0, 50.0, 35.0)) / (2 * eps)
    assert fx.contact_stability_limit(150.0, 20.0, 50.0, 35.0, res) == pytest.approx(res.Y_A / (2 * k), rel=1e-6)
    assert fx.contact_stability_limit(150.0, 20.0, 0.0, 35.0, res) == np.inf


def test_rigid_suggestion_still_takes_the_brownian_route():
    """suggest_dt on a rigid scene: the stability probes and the accuracy bound (the flexible route has neither)."""
    from fiberpipe.stability import suggest_dt

    out = suggest_dt({"aspect_ratio": 5.0, "n_fibers": 60, "volume_fraction": 0.05, "peclet": 0.0, "seed": 1}, steps=50)
    assert out["dt_accuracy"] > 0 and out["dt"] <= out["dt_accuracy"] and "binding" not in out


def test_suggestions_round_down():
    from fiberpipe.step_laws import round_down_one_digit

    assert [round_down_one_digit(x) for x in (9.9e-4, 1.02e-4, 1e-4, 8.74e-7, 3e-3)] == [9e-4, 1e-4, 1e-4, 8e-7, 3e-3]


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:the smallest box side")
def test_flexible_accuracy_check_halves_until_the_measured_error_is_within_tolerance(monkeypatch):
    """The measured check (dt against dt/2 on the probed scene) rejects a dt whose error bound exceeds the target
    and halves it; the accepted dt is the first whose bound (first-order Richardson, difference + 2 s.e.) is within.

    The target is set from the first check's own measurement (half its bound), so the rejection branch is taken
    whatever contact events this platform's rounding produces: the linked model is discontinuous in its data
    (docs/flexible.md), and an earlier version of this test that relied on one particular contact event at
    dt = 2e-4 passed on one NumPy/BLAS build and failed on another."""
    from fiberpipe import stability
    from fiberpipe.stability import ERROR_PER_HALVING, check_flexible_accuracy

    measured = {}
    real_check = stability.flexible_accuracy_check

    def once_per_dt(config, scene, dt, **run):
        if dt not in measured:
            measured[dt] = real_check(config, scene, dt, **run)
        return measured[dt]

    monkeypatch.setattr(stability, "flexible_accuracy_check", once_per_dt)
    scene = load_scene(FLEXIBLE)
    first = once_per_dt(FLEXIBLE, scene, 2e-4, strain=0.3, skip=0.05)
    assert first.failure is None and set(first.difference) == {"eta_r", "E_elas"}
    for k, d in first.difference.items():
        assert first.error_bound[k] == pytest.approx(ERROR_PER_HALVING * (d + 2 * first.difference_sem[k]))
    tolerance = 0.5 * max(first.error_bound.values())
    assert tolerance > 0
    accepted, checks = check_flexible_accuracy(FLEXIBLE, scene, 2e-4, tolerance, halvings=1, strain=0.3, skip=0.05)
    assert checks[0] is first and not first.within(tolerance)
    assert len(checks) == 2 and checks[1].dt == pytest.approx(1e-4)
    assert accepted == (pytest.approx(1e-4) if checks[1].within(tolerance) else None)
    # a halved step does not make the measured difference worse by more than its noise
    assert checks[1].difference["E_elas"] <= first.difference["E_elas"] + 3 * first.difference_sem["E_elas"] + 1e-12


def test_check_accuracy_is_refused_for_rigid_scenes(tmp_path, capsys):
    from fiberpipe.cli import main

    path = tmp_path / "rigid.yaml"
    path.write_text("aspect_ratio: 5\nn_fibers: 10\nvolume_fraction: 0.01\n")
    assert main(["suggest-dt", str(path), "--check-accuracy"]) == 2
    assert "--check-accuracy applies to linked-fiber scenes" in capsys.readouterr().err
    assert main(["suggest-dt", str(path), "--check-strain", "0"]) == 2
    assert "--check-strain must be > 0" in capsys.readouterr().err
