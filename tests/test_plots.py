"""Charts a person can read: one legend per figure, no data under it, error bars cut at their panel and marked.

Checked on the drawn figure itself (the renderer's window extents of the legends and of every plotted point)."""
from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from matplotlib.legend import Legend

from fiberpipe.plots import common as c
from fiberpipe.plots import speed_accuracy as sa


def points_under_legends(fig) -> list[tuple[str, float, float]]:
    """(artist, x, y) in pixels of every plotted point (line vertices, markers, error bar ends) inside a legend."""
    renderer = fig.canvas.get_renderer()
    boxes = [leg.get_window_extent(renderer) for leg in fig.findobj(Legend)]
    found = []
    for ax in fig.axes:
        xy = [(str(line), line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float)))
              for line in ax.lines]
        xy += [(str(col), col.get_transform().transform(np.concatenate(col.get_segments())))
               for col in ax.collections if hasattr(col, "get_segments") and len(col.get_segments())]
        for name, pts in xy:
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            found += [(name, x, y) for box in boxes for x, y in pts if box.contains(x, y)]
    return found


def carets(fig) -> list[tuple[float, float]]:
    """Data coordinates of the markers of cut error bar ends."""
    return [(x, y) for ax in fig.axes for line in ax.lines if line.get_gid() == c.CLIPPED_GID
            for x, y in line.get_xydata()]


def sweep(scene: str, backend: str, precision: str, dt, wall, values, sems, failure, reference=None) -> xr.Dataset:
    """A sweep dataset as ``fiberpipe speed-accuracy`` writes it (one observable ``eta_r``), errors against the
    smallest completed dt unless ``reference`` is given (an exact value)."""
    values, sems = np.asarray(values, float), np.asarray(sems, float)
    ok = np.array([f == "" for f in failure])
    at = int(np.flatnonzero(ok)[np.argmin(np.asarray(dt)[ok])])
    r = values[at] if reference is None else reference
    err_sem = np.hypot(sems, 0 if reference is not None else sems[at]) / abs(r)
    if reference is None:
        err_sem[at] = 0.0
    return xr.Dataset(
        {"wall_s": ("dt", np.asarray(wall, float)), "failure": ("dt", np.array(failure)), "eta_r": ("dt", values),
         "eta_r_sem": ("dt", sems), "eta_r_error": ("dt", np.where(ok, np.abs(values - r) / abs(r), np.nan)),
         "eta_r_error_sem": ("dt", np.where(ok, err_sem, np.nan)), "eta_r_reference": r},
        coords={"dt": np.asarray(dt, float)},
        attrs={"scene": scene, "description": f"({scene}) synthetic scene", "thesis_dt": 1e-4, "backend": backend,
               "precision": precision, "machine": "CPU" if backend == "numpy" else "GPU", "paired_errors": "no"})


def synthetic_sweeps() -> list[xr.Dataset]:
    dt = [1e-4, 2e-4, 5e-4, 1e-3]
    failed = ["", "", "", "overlap at step 7"]
    nan = float("nan")
    return [
        # dt = 5e-4: error 0.02 with a standard error 0.3: its bar reaches far below 0 and far above the points
        sweep("a", "numpy", "float64", dt, [40.0, 20.0, 8.0, 0.5], [2.0, 2.002, 2.04, nan], [1e-3, 1e-3, 0.6, nan],
              failed),
        sweep("a", "cupy", "float32", dt, [1.0, 0.5, 0.2, 0.01], [2.0, 2.003, 2.05, nan], [1e-3, 1e-3, 1e-3, nan],
              failed),
        sweep("b", "numpy", "float64", [0.01, 0.03, 0.1], [3.0, 1.0, 0.3], [1.0001, 1.001, 1.01], [1e-6] * 3,
              ["", "", ""], reference=1.0),
    ]


def test_speed_accuracy_chart_reads():
    """One legend for the figure, outside every panel and over no point; the wide bar is cut at the scale's ends
    and both cut ends are marked; the failed dt sits in the 'blew up' row; every variant has its legend entry."""
    datasets = synthetic_sweeps()
    fig = sa.chart(datasets)
    fig.canvas.draw()
    legends = fig.findobj(Legend)
    assert len(legends) == 1
    assert points_under_legends(fig) == []
    labels = [t.get_text() for t in legends[0].get_texts()]
    assert {sa.variant(d) for d in datasets} <= set(labels)
    assert any("blew up" in lab for lab in labels) and any("Pareto" in lab for lab in labels)

    panel = fig.axes[0]  # scene (a)
    runs = [sa.Runs.of(d, datasets[0], "eta_r", sa.floor_of(datasets[0], "eta_r")) for d in datasets[:2]]
    lo, hi = sa.scale_limits(runs)
    wide = float(datasets[0]["wall_s"][2])
    cut = sorted(y for x, y in carets(fig) if x == wide)
    assert cut == pytest.approx([lo, hi])  # err - sem < 0 and err + sem > 10 x the largest error: both ends cut
    (ymin, ymax), _, y_top = sa.row_positions(lo, hi)
    assert panel.get_ylim() == pytest.approx((ymin, ymax))
    blown = [line for line in panel.lines if line.get_marker() == "X"]
    assert len(blown) == 2 and all(line.get_ydata()[0] == pytest.approx(y_top) for line in blown)
    stars = sorted(float(line.get_xdata()[0]) for line in panel.lines if line.get_marker() == "*")
    assert stars == [1.0, 40.0]  # the thesis's dt = 1e-4 of both variants
    sa.plt.close(fig)


def test_a_split_sweep_is_measured_against_the_ab2_reference():
    """A split sweep of a scene is its own variant (legend entry) and never the reference: its errors are against the
    AB2 sweep's reference value, even when it sorts first by backend (cpu before numpy) and reaches a smaller dt."""
    ab2 = sweep("a", "numpy", "float64", [1e-6, 2e-6], [10.0, 5.0], [2.0, 2.02], [0.01, 0.01], ["", ""])
    split = sweep("a", "cpu", "float64", [5e-7, 2e-5, 1e-4], [9.0, 0.6, 0.1], [2.5, 2.04, 2.1], [0.01] * 3, ["", "", ""])
    split.attrs["integrator"] = "split"
    assert sa.variant(split) == "cpu float64 split (GPU)" and sa.variant(ab2) == "numpy float64 (CPU)"
    names = sorted([sa.variant(split), sa.variant(ab2)], key=sa.reference_first)
    assert names[0] == sa.variant(ab2)
    fig = sa.chart([split, ab2])
    labels = [t.get_text() for t in fig.findobj(Legend)[0].get_texts()]
    assert sa.variant(split) in labels
    err, _ = sa.errors_against(split, ab2, "eta_r")
    assert err == pytest.approx(np.abs(np.array([2.5, 2.04, 2.1]) - 2.0) / 2.0)  # its 5e-7 run is not the reference
    sa.plt.close(fig)


def stability_map_of(integrator: str, a_rep, f_rep, dt_max) -> xr.Dataset:
    """A map as ``fiberpipe stability-map`` writes it (Pe 0 and 100), its base scene naming ``integrator``."""
    shape = (len(a_rep), len(f_rep), 2)
    base = {"aspect_ratio": 5.0, "n_fibers": 150, "volume_fraction": 0.15, "max_overlap": 1.0}
    if integrator != "ab2":
        base["integrator"] = integrator
    return xr.Dataset({"dt_max": (("a_rep", "f_rep", "peclet"), np.asarray(dt_max, float).reshape(shape)),
                       "failure": (("a_rep", "f_rep", "peclet"), np.full(shape, "overlap"))},
                      coords={"a_rep": list(a_rep), "f_rep": list(f_rep), "peclet": [0.0, 100.0]},
                      attrs={"steps_per_probe": 1000, "base_scene": repr(base)})


@pytest.mark.slow  # two charts: ~9 s on the loaded 2-core machine
def test_stability_maps_of_two_integrators_chart_on_their_shared_cells(tmp_path):
    """AB2's and split's maps in one chart: the CSV holds every cell of the f_rep they share, each with its
    integrator and limit, and nothing of the f_rep only one of them has; one map alone keeps its old columns."""
    from fiberpipe.plots import stability_map as sm

    ab2 = stability_map_of("ab2", [5.0, 20.0], [30.0, 150.0], [1e-4, 1e-3, 2e-4, 2e-3, 5e-6, 1e-3, 5e-6, 1e-3])
    split = stability_map_of("split", [20.0, 40.0], [150.0], [2e-4, 2e-2, 2e-4, 2e-2])
    rows = sm.plot([ab2, split], str(tmp_path / "both.png"))
    assert (tmp_path / "both.png").stat().st_size > 10_000
    assert {r["f_rep"] for r in rows} == {150.0}
    got = {(r["integrator"], r["a_rep"], r["peclet"]): r["dt_max"] for r in rows}
    assert got == {("ab2", 5.0, 0.0): 2e-4, ("ab2", 5.0, 100.0): 2e-3, ("ab2", 20.0, 0.0): 5e-6,
                   ("ab2", 20.0, 100.0): 1e-3, ("split", 20.0, 0.0): 2e-4, ("split", 20.0, 100.0): 2e-2,
                   ("split", 40.0, 0.0): 2e-4, ("split", 40.0, 100.0): 2e-2}
    header = [x for x in (tmp_path / "both.csv").read_text().splitlines() if not x.startswith("#")][0]
    assert header.split(",")[0] == "integrator"
    one = sm.plot(ab2, str(tmp_path / "one.png"))
    assert len(one) == 8 and "integrator" not in one[0]


def test_shared_layout_one_legend_and_marked_bars():
    """plots.common.layout: the same entries in two panels' legends become one legend below the panels, over no
    point; a bar far longer than the spread of the points no longer sets the y range but is cut and marked."""
    fig, axes = c.plt.subplots(1, 2, figsize=(7, 3))
    x = np.array([1.0, 2.0, 3.0])
    for ax in axes:
        for k in range(3):
            c.errorbar(ax, x, x + k, np.array([0.1, 0.1, 50.0 if k == 1 else 0.1]), marker="o", label=f"mu = {k}")
        ax.legend()
    axes[1].set_ylim(0, 10)  # a fixed range is kept, its cut bars marked
    c.layout(fig, "scale: a footer\nbars: 95% CI")
    fig.canvas.draw()
    legends = fig.findobj(Legend)
    assert len(legends) == 1 and [t.get_text() for t in legends[0].get_texts()] == ["mu = 0", "mu = 1", "mu = 2"]
    assert points_under_legends(fig) == []
    lo, hi = axes[0].get_ylim()
    assert lo > -10 and hi < 15  # points span 1..5: the 50-wide bar reaches one span beyond them
    assert sorted(y for x, y in carets(fig) if x == 3.0) == pytest.approx(sorted([lo, hi, 0.0, 10.0]))
    c.plt.close(fig)
