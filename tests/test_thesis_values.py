"""The comparison of each figure with the numbers the thesis states (plots/thesis_values.py, plots/common.py)."""
from __future__ import annotations

import importlib
import inspect
import math

import numpy as np
import pytest

from fiberpipe.plots import common as c
from fiberpipe.plots import thesis_values as tv

FIGURES = [name for name in tv.ENTRIES]


def verdict(rule, rows, inp=None) -> str:
    """The verdict of one synthetic entry holding ``rule``."""
    entry = tv.Entry("q", "cond", "value", "Sec. x", rule)
    saved = tv.ENTRIES.get("test")
    tv.ENTRIES["test"] = [entry]
    try:
        return c.thesis_comparison("test", rows, inp)[0]["verdict"]
    finally:
        tv.ENTRIES.pop("test") if saved is None else tv.ENTRIES.__setitem__("test", saved)


def test_value_inside_the_interval_agrees_and_outside_differs():
    rows = [{"phi": 0.1, "S": 0.40, "S_ci95": 0.05}]
    assert verdict(tv.Value("S", 0.44), rows) == "agrees"  # 0.04 < 0.05
    assert verdict(tv.Value("S", 0.46), rows) == "differs"  # 0.06 > 0.05
    # without an interval the tolerance decides
    bare = [{"phi": 0.1, "S": 0.40}]
    assert verdict(tv.Value("S", 0.44, tol=0.05), bare) == "agrees"
    assert verdict(tv.Value("S", 0.44, tol=0.03), bare) == "differs"


def test_bounds_and_resolved_signs():
    rows = [{"d": 0.02, "d_ci95": 0.03}]
    assert verdict(tv.Value("d", 0.0, op=">="), rows) == "agrees"  # consistent with >= 0
    assert verdict(tv.Value("d", 0.0, op=">"), rows) == "differs"  # the sign is not resolved
    assert verdict(tv.Value("d", 0.0, op=">"), [{"d": 0.05, "d_ci95": 0.03}]) == "agrees"


def test_a_series_is_pooled_with_a_student_t_interval():
    y = np.array([0.7, 0.8, 0.75, 0.85, 0.8])
    rows = [{"strain": float(k), "S": float(v)} for k, v in enumerate(y)]
    from scipy import stats

    half = stats.t.ppf(0.975, len(y) - 1) * y.std(ddof=1) / math.sqrt(len(y))
    assert verdict(tv.Value("S", y.mean() + 0.99 * half), rows) == "agrees"
    assert verdict(tv.Value("S", y.mean() + 1.01 * half), rows) == "differs"


def test_a_correlated_series_is_not_taken_as_independent_samples():
    """A transient sampled finely (60 points of a slow drift): its points are not 60 independent estimates, so the
    pooled interval is the decorrelated one, several times the naive t interval."""
    noise = np.random.default_rng(5).normal(size=60)
    y = np.empty(60)
    y[0] = noise[0]
    for k in range(1, 60):  # AR(1), coefficient 0.8
        y[k] = 0.8 * y[k - 1] + 0.6 * noise[k]
    y = 0.6 + 0.02 * y
    rows = [{"strain": 0.1 * k, "S": float(v)} for k, v in enumerate(y)]
    naive = 2.0 * y.std(ddof=1) / math.sqrt(y.size)
    assert verdict(tv.Value("S", y.mean() + 2 * naive), rows) == "agrees"
    assert verdict(tv.Value("S", y.mean() + 0.05), rows) == "differs"
    # a smooth drift (one slow oscillation) holds under two independent samples: no interval, the tolerance decides
    drift = [{"strain": 0.1 * k, "S": 0.6 + 0.05 * math.sin(0.1 * k)} for k in range(60)]
    mean = float(np.mean([r["S"] for r in drift]))
    assert verdict(tv.Value("S", mean + 0.04, tol=0.05), drift) == "agrees"
    assert verdict(tv.Value("S", mean + 0.06, tol=0.05), drift) == "differs"


def test_a_series_is_at_least_as_uncertain_as_its_points():
    """Rows that carry their own intervals (over seeds): averaging them along the series does not shrink an error
    that is the same at every point, so the pooled half-width is at least the rows' mean half-width."""
    rows = [{"t": float(k), "d": 0.5 + 1e-4 * (-1) ** k, "d_ci95": 0.1} for k in range(40)]
    assert verdict(tv.Value("d", 0.58), rows) == "agrees"
    assert verdict(tv.Value("d", 0.62), rows) == "differs"


def test_each_row_must_agree():
    rows = [{"mu": 0, "E": 0.0, "E_ci95": 0.01}, {"mu": 0, "E": 0.5, "E_ci95": 0.01}]
    assert verdict(tv.Value("E", 0.0, {"mu": 0}, each=True), rows) == "differs"
    assert verdict(tv.Value("E", 0.0, {"mu": 0}, each=True), rows[:1]) == "agrees"


def test_trend_agrees_differs_or_is_not_resolved():
    up = [{"x": 1.0, "y": 1.0, "y_ci95": 0.1}, {"x": 2.0, "y": 1.5, "y_ci95": 0.1}]
    assert verdict(tv.Trend("x", "y", "increases"), up) == "trend agrees"
    assert verdict(tv.Trend("x", "y", "decreases"), up) == "trend differs"
    flat = [{"x": 1.0, "y": 1.0, "y_ci95": 0.3}, {"x": 2.0, "y": 1.2, "y_ci95": 0.3}]
    assert verdict(tv.Trend("x", "y", "increases"), flat) == "trend not resolved"
    assert verdict(tv.Trend("x", "y", "constant"), flat) == "trend agrees"
    # per group: one group against the thesis makes the trend differ
    groups = [{**r, "g": "a"} for r in up] + [{"x": 1.0, "y": 2.0, "y_ci95": 0.1, "g": "b"},
                                             {"x": 2.0, "y": 1.0, "y_ci95": 0.1, "g": "b"}]
    assert verdict(tv.Trend("x", "y", "increases", by="g"), groups) == "trend differs"


def test_not_comparable_at_this_scale():
    rows = [{"aspect_ratio": 8, "S": 0.6, "S_ci95": 0.05}]
    v = verdict(tv.Value("S", 0.9, requires={"aspect_ratio": 50}), rows)
    assert v.startswith("not comparable at this scale") and "aspect_ratio = 8 here (thesis 50)" in v
    # the condition read from the spec where the rows lack the column
    v = verdict(tv.Value("S", 0.6, requires={"aspect_ratio": 14}), [{"S": 0.6}], c.FigureInput("test", [{"aspect_ratio": 4}]))
    assert "aspect_ratio = 4 here (thesis 14)" in v
    assert verdict(tv.Value("S", 0.6, {"peclet": 0.1}), rows).startswith("not comparable")  # no such point
    assert verdict(tv.Trend("x", "S", "increases"), [{"x": 1.0, "S": 0.2}]).startswith("not comparable")
    assert verdict(tv.Words("no number"), rows) == "not comparable: no number"


def test_ratio_errors_add_in_quadrature():
    rows = [{"pe": 1, "eta": 5.0, "eta_ci95": 0.5}, {"pe": 100, "eta": 1.0, "eta_ci95": 0.1}]
    # ratio 5 +- 5 * sqrt(0.1^2 + 0.1^2) = 5 +- 0.707
    assert verdict(tv.Ratio("eta", {"pe": 1}, {"pe": 100}, 5.6, tol_rel=0.0), rows) == "agrees"
    assert verdict(tv.Ratio("eta", {"pe": 1}, {"pe": 100}, 5.8, tol_rel=0.0), rows) == "differs"


def test_oscillation_period_and_anticorrelation_of_a_known_series():
    g = np.arange(0.5, 40.5, 1.0)
    rows = [{"panel": "(a)", "strain": float(s), "S": 0.5 + 0.2 * math.sin(2 * math.pi * s / 10),
             "eta_r": 2.0 - 0.3 * math.sin(2 * math.pi * s / 10)} for s in g]
    T, dT, _ = tv.oscillation_period(rows, {})
    assert abs(T - 10.0) <= dT
    rho, half, _ = tv.anticorrelation(rows, {})
    assert rho < -0.99 and rho + half < 0
    with pytest.raises(tv.NotComparable):
        tv.oscillation_period([{**r, "S": 0.5 + 0.001 * r["strain"]} for r in rows], {})  # no oscillation


def test_isotropic_floor_grows_as_one_over_root_n():
    small, large = tv.isotropic_S_floor(50), tv.isotropic_S_floor(800)
    assert 2.5 < small / large < 5.5  # sqrt(16) = 4
    assert large > 0.015  # the thesis's 0.015 needs N of several thousand


@pytest.mark.parametrize("figure", FIGURES)
def test_every_figure_has_entries_and_passes_its_id(figure):
    assert tv.ENTRIES[figure], figure
    for e in tv.ENTRIES[figure]:
        assert e.quantity and e.thesis and e.where.startswith(("Sec.", "App."))
    from fiberpipe.plots import chapter4, figure_modules

    module = importlib.import_module(f"fiberpipe.plots.{figure_modules()[figure]}")
    assert figure in module.FIGURES
    src = inspect.getsource(module)
    if "nd_dr_delta_figure" in src:  # Figs. 4.4, 4.6, 4.7: the shared figure compares under the figure's own id
        assert "thesis=inp.figure" in inspect.getsource(chapter4.nd_dr_delta_figure)
    elif len(module.FIGURES) > 1:  # Figs. 3.10, 3.11 (snapshots_shear)
        assert "thesis=inp.figure" in src
    else:
        assert f'thesis="{figure}"' in src


def test_csv_header_holds_the_table_and_the_data_rows_are_unchanged(tmp_path):
    rows = [{"volume_fraction": 0.02, "D_T_star": 0.97, "D_T_star_ci95": 0.05, "D_R_star": 0.95,
             "D_R_star_ci95": 0.05, "D_R_star_valid": 1, "S": 0.1, "S_ci95": 0.02},
            {"volume_fraction": 0.3, "D_T_star": 0.5, "D_T_star_ci95": 0.05, "D_R_star": 0.6,
             "D_R_star_ci95": 0.05, "D_R_star_valid": 1, "S": 0.15, "S_ci95": 0.02}]
    path = tmp_path / "fig3_2.csv"
    c.write_csv(str(path), rows, c.FigureInput("fig3_2", [], title="Fig. 3.2", scale="tiny"),
                thesis=c.thesis_comparison("fig3_2", rows))
    lines = path.read_text().splitlines()
    table = [ln for ln in lines if ln.startswith(tv.HEADER)]
    assert len(table) == 1 + len(tv.ENTRIES["fig3_2"])
    assert table[1].endswith("| agrees") and "0.97 +- 0.05" in table[1]
    assert all(ln.endswith("trend agrees") for ln in table[3:5])
    data = [ln for ln in lines if not ln.startswith("#")]
    plain = tmp_path / "plain.csv"
    c.write_csv(str(plain), rows, c.FigureInput("fig3_2", [], title="Fig. 3.2", scale="tiny"))
    assert data == [ln for ln in plain.read_text().splitlines() if not ln.startswith("#")]
    # the report caption: the CSV's table as an rst list, or the thesis's statements before the run
    text = tv.caption("fig3_2", str(path))
    assert text.count("\n- ") == len(tv.ENTRIES["fig3_2"]) - 1 and "agrees" in text
    assert "not yet computed" in tv.caption("fig3_2", str(tmp_path / "missing.csv"))


def test_caption_object_has_a_fixed_repr():
    """Snakemake ignores parameters it cannot represent; a fixed repr keeps re-runs from being triggered either way."""
    assert repr(tv.Caption("fig3_8")) == "Caption('fig3_8')"
    assert isinstance(tv.Caption("fig3_8").text(None), str)


def test_docs_list_the_same_entries():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "thesis_comparison.md").read_text()
    assert tv.markdown() in doc, "regenerate the tables of docs/thesis_comparison.md from thesis_values.markdown()"


def test_peak_needs_three_points_and_lies_between_its_neighbours():
    rows = [{"a": a, "E": e, "E_ci95": 0.01} for a, e in ((0, 0.1), (20, 0.2), (40, 0.5), (50, 0.3))]
    assert verdict(tv.Peak("a", "E", 30.0), rows) == "trend agrees"  # largest at 40, neighbours 20 and 50
    assert verdict(tv.Peak("a", "E", 10.0), rows) == "trend differs"
    assert verdict(tv.Peak("a", "E", 30.0), rows[:2]).startswith("not comparable")


def test_phase_boundary_against_the_thesis_bracket():
    from fiberpipe.physics.geometry import close_packing

    cp = close_packing(5.0)
    states = [{"kind": "state", "aspect_ratio": 5, "volume_fraction": phi, "phase": lab}
              for phi, lab in ((0.15, "isotropic"), (0.3, "isotropic"), (0.45, "nematic"))]
    inside = [*states, {"kind": "boundary", "aspect_ratio": 5, "transition": "I-N", "phi_star": 0.375 / cp,
                        "uncertainty": 0.075 / cp}]
    rule = tv.ENTRIES["fig3_5"][0].rule  # I-N between phi = 0.15 and 0.45
    assert verdict(rule, inside) == "agrees"
    assert verdict(rule, states) == "differs"  # the thesis's I-N transition is missing
    assert verdict(rule, [{**s, "aspect_ratio": 3} for s in states]).startswith("not comparable at this scale")


def test_region_one_selection_excludes_the_time_unit_switch():
    # Region I is Pe < 1e-2; Pe = 1e-2 already runs with t_s = 1/shear rate, so the closed range stops below it
    from fiberpipe.plots.common import _matches
    from fiberpipe.plots.thesis_values import REGION_ONE_BELOW, describe_selection
    rng = (0, REGION_ONE_BELOW)
    assert _matches(3e-3, rng) and not _matches(1e-2, rng)
    assert describe_selection({"peclet": rng, "panel": "(a)"}) == "peclet 0..<0.01, panel = (a)"
    assert describe_selection({"peclet": (100, math.inf)}) == "peclet 100..inf"
