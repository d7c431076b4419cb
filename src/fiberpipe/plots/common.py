"""Shared helpers of the figure scripts (``python -m fiberpipe.plots FIG``; the registry: fiberpipe.plots).

A figure gets its points as a table (``--points POINTS.tsv``: one row per plotted point, the columns of its
parameters and of what groups it, ``file_KIND`` for its analysis outputs and ``traj`` for a snapshot's
trajectory), its title, scale line and options as arguments, and writes ``--png``, ``--pdf`` and ``--csv`` (the
plotted numbers). It reads analysis outputs of ``fiberpipe analyze`` only; snapshot panels read one frame of a
trajectory. The workflow writes the tables (workflow/scripts/plan_tables.py); a script or a test may as well call a
module's ``plot(FigureInput(...), out)`` with rows of its own.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from ..analysis.statistics import t_quantile
from ..physics.order import nematic_order

MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]
COLOURS = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:gray"]


@dataclass
class FigureInput:
    """What one figure plots: ``points`` (one dict per plotted point: its parameters, group columns, ``files``:
    analysis kind -> output file, and ``traj`` for snapshots), plain ``options`` (e.g. ``block_strain``), the
    ``title`` and the ``scale`` line printed under the plot."""

    figure: str
    points: list[dict]
    options: dict = field(default_factory=dict)
    title: str = ""
    scale: str = ""

    def option(self, key: str, default=None):
        value = self.options.get(key)
        return default if value is None else value


def parse_args(description: str, figures, argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m fiberpipe.plots", description=description)
    p.add_argument("figure", choices=figures)
    p.add_argument("--points", required=True, help="table of the points (TSV: parameters, file_KIND, traj)")
    p.add_argument("--title", default="")
    p.add_argument("--scale", default="", help="the scale of the simulations, printed under the plot")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a figure option; VALUE is JSON where it parses as JSON, else a string")
    p.add_argument("--png", required=True)
    p.add_argument("--pdf", required=True)
    p.add_argument("--csv", required=True)
    return p.parse_args(argv)


def _value(text: str):
    """A table cell or option value: JSON where it parses (numbers, lists, objects, null, strings in quotes),
    True/False, inf/nan, else the text itself."""
    if text in ("True", "False"):
        return text == "True"
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return float(text)  # inf, nan
    except ValueError:
        return text


def read_points(path: str) -> list[dict]:
    """The rows of a points table: typed cells (an empty cell: no such key in that row), the ``file_KIND`` columns
    gathered into ``files`` (kind -> path)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    out = []
    for r in rows:
        point = {k: _value(v) for k, v in r.items() if v != "" and not k.startswith("file_") and k != "traj"}
        point["files"] = {k[len("file_"):]: v for k, v in r.items() if k.startswith("file_") and v}
        if r.get("traj"):
            point["traj"] = r["traj"]
        out.append(point)
    return out


def figure_input(args: argparse.Namespace) -> FigureInput:
    options = {}
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--option {item!r}: expected KEY=VALUE")
        options[key] = _value(value)
    return FigureInput(args.figure, read_points(args.points), options, args.title, args.scale)


def groups(points: list[dict], key: str) -> list[tuple[object, list[dict]]]:
    """The points grouped by column ``key``, groups and rows in table order."""
    out: dict = {}
    for p in points:
        out.setdefault(p.get(key), []).append(p)
    return list(out.items())


def open_analysis(path: str) -> xr.Dataset:
    with xr.open_dataset(path, decode_times=False) as ds:
        return ds.load()


def value_ci(ds: xr.Dataset, name: str) -> tuple[float, float]:
    """Estimate and 95% half-width of a block-averaged quantity: over seeds when there are several
    (``name_seed_mean``/``name_seed_ci95``), else pooled blocks (``name_mean``/``name_ci95``)."""
    for mean, ci in ((f"{name}_seed_mean", f"{name}_seed_ci95"), (f"{name}_mean", f"{name}_ci95")):
        if mean in ds and ci in ds:
            m, c = float(ds[mean].values), float(ds[ci].values)
            if math.isfinite(m):
                return m, (c if math.isfinite(c) else float("nan"))
    return float("nan"), float("nan")


def scalar_ci(ds: xr.Dataset, name: str) -> tuple[float, float]:
    """Estimate and 95% half-width of a per-run scalar (diffusivities): a t interval over runs with two or more
    runs, else t_{0.975, groups-1} times the run's own standard error (from fiber groups)."""
    runs = ds.sizes.get("run", 1)
    if runs >= 2 and f"{name}_mean" in ds and f"{name}_ci95" in ds:
        return float(ds[f"{name}_mean"].values), float(ds[f"{name}_ci95"].values)
    v = float(np.ravel(ds[name].values)[0])
    sem = float(np.ravel(ds[f"{name}_sem"].values)[0]) if f"{name}_sem" in ds else float("nan")
    groups = int(ds.attrs.get("groups", 10) or 10)
    return v, sem * float(t_quantile(0.975, max(groups - 1, 1)))


def fmt(x: float) -> str:
    return f"{x:g}"


def footer_text(inp: FigureInput, extra: str = "") -> str:
    """The scale of the simulations (``inp.scale``) and ``extra`` on two lines."""
    text = inp.scale
    return f"{text}\n{extra}" if text and extra else text or extra


def finish(fig, args, rows: list[dict], inp: FigureInput, extra: str = "", *, thesis: str | None = None) -> None:
    """Lay out (one figure legend, error bars clipped to the view and marked, the scale footer with ``extra``) and
    save PNG, PDF and CSV (with the comparison table of figure ``thesis``, :func:`save`)."""
    layout(fig, footer_text(inp, extra))
    save(fig, args, rows, inp, thesis=thesis)


CLIPPED_GID = "clipped error bar end"
"""The ``gid`` of the carets that mark where an error bar was cut at the edge of its panel."""
BAR_REACH = 1.0
"""How far an error bar may widen a panel's autoscaled y range beyond its points, in units of the larger of the
points' span and the panel's median bar length (on a log axis in decades, at least one); longer bars are cut there
and marked."""


def layout(fig, footer: str = "", *, handles=None, labels=None) -> None:
    """Lay a figure out for reading: error bars cut to their panel and marked (:func:`clip_error_bars`), one legend
    for the whole figure below the panels (the entries of every panel's legend, each label once; ``handles``, with
    their own labels or ``labels``, replace them), ``footer`` in small grey text at the bottom."""
    for ax in fig.axes:
        if errorbar_containers(ax):
            fit_y_to_points(ax)
            clip_error_bars(ax)
    renderer = fig.canvas.get_renderer()
    height = fig.get_window_extent(renderer).height
    bottom = 0.0
    if footer:
        text = fig.text(0.01, 0.005, footer, fontsize=6.5, color="0.3", ha="left", va="bottom", wrap=True)
        bottom = 0.005 + text.get_window_extent(renderer).height / height + 0.01
    legend = figure_legend(fig, handles, labels, bottom=bottom)
    if legend is not None:
        bottom += legend.get_window_extent(renderer).height / height + 0.01
    fig.tight_layout(rect=(0, min(bottom, 0.5), 1, 1))


def figure_legend(fig, handles=None, labels=None, *, bottom: float = 0.0):
    """One legend for the figure, centred below its panels at height ``bottom`` (figure fraction), in as many
    columns as fit its width; the panels' own legends are removed. Without ``handles`` the entries are those of
    every panel (each label once, the first handle of it), and there is none when no panel had a legend."""
    if handles is None:
        had_legend = any(ax.get_legend() is not None for ax in fig.axes)
        entries: dict[str, object] = {}
        for ax in fig.axes:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                entries.setdefault(lab, h)
        if not had_legend or not entries:
            return None
        labels, handles = list(entries), list(entries.values())
    elif labels is None:
        labels = [h.get_label() for h in handles]
    for ax in fig.axes:
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    renderer = fig.canvas.get_renderer()
    width = fig.get_window_extent(renderer).width
    for ncol in range(len(handles), 0, -1):
        legend = fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, bottom), ncol=ncol,
                            fontsize=7, frameon=False, columnspacing=1.2, handletextpad=0.4)
        if ncol == 1 or legend.get_window_extent(renderer).width <= 0.98 * width:
            return legend
        legend.remove()
    return None


def errorbar_containers(ax) -> list:
    from matplotlib.container import ErrorbarContainer

    return [cont for cont in ax.containers if isinstance(cont, ErrorbarContainer)]


def _bar_segments(ax):
    """(collection, segments) of the vertical error bars of ``ax``."""
    for cont in errorbar_containers(ax):
        for col in cont.lines[2]:
            segs = [np.asarray(s, dtype=float) for s in col.get_segments()]
            if segs and all(s.shape == (2, 2) and s[0, 0] == s[1, 0] for s in segs):
                yield col, segs


def fit_y_to_points(ax) -> None:
    """An autoscaled y axis covers the lines of ``ax`` (points, curves, horizontal reference lines) and its error
    bars up to :data:`BAR_REACH` beyond them, so that one wide bar cannot flatten the others (the bars cut there
    are marked by :func:`clip_error_bars`)."""
    if not ax.get_autoscaley_on():
        return
    log = ax.get_yscale() == "log"
    caps = {id(cap) for cont in errorbar_containers(ax) for cap in cont.lines[1]}
    points = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in ax.lines
                             if id(line) not in caps and line.get_transform().contains_branch_seperately(ax.transData)[1]]
                            or [np.empty(0)])
    bars = np.array([s[:, 1] for _, segs in _bar_segments(ax) for s in segs]).reshape(-1, 2)
    valid = np.isfinite(bars) & ((bars > 0) if log else True)
    keep = np.isfinite(points) & ((points > 0) if log else True)
    if not keep.any() or not valid.any():
        return
    ax.autoscale_view()
    view = ax.get_ylim()
    f = np.log10 if log else (lambda v: v)
    ends = f(bars[valid])
    whole = valid.all(axis=1)
    typical = float(np.median(np.abs(np.diff(f(bars[whole]), axis=1)))) if whole.any() else 0.0
    lo, hi = f(points[keep].min()), f(points[keep].max())
    reach = BAR_REACH * max(hi - lo, typical, 1.0 if log else abs(hi) * 0.1 or 1.0)
    lo_bar, hi_bar = min(lo, max(ends.min(), lo - reach)), max(hi, min(ends.max(), hi + reach))
    if f(view[0]) >= lo_bar - 1e-12 and f(view[1]) <= hi_bar + 1e-12:
        return  # the bars already fit within their reach
    margin = 0.05 * (hi_bar - lo_bar or 1.0)
    a, b = lo_bar - margin, hi_bar + margin
    ax.set_ylim(*((10**a, 10**b) if log else (a, b)))


def clip_error_bars(ax, bounds: tuple[float, float] | None = None) -> int:
    """Cut every vertical error bar of ``ax`` to ``bounds`` (default: the y view limits), drop the caps beyond
    them and mark each cut end with a caret at the bound pointing on (gid :data:`CLIPPED_GID`). Returns how many
    ends were cut."""
    ax.set_ylim(ax.get_ylim())  # fixed: the carets must not widen the view
    lo, hi = sorted(bounds if bounds is not None else ax.get_ylim())
    cut = 0
    for col, segs in _bar_segments(ax):
        colour = col.get_colors()[0] if len(col.get_colors()) else "0.3"
        ups, downs = [], []
        for s in segs:
            y0, y1 = sorted(s[:, 1])
            if y0 < lo:
                downs.append(s[0, 0])
            if y1 > hi:
                ups.append(s[0, 0])
            s[:, 1] = np.clip([y0, y1], lo, hi)
        col.set_segments(segs)
        for xs, y, marker in ((ups, hi, 10), (downs, lo, 11)):  # CARETUPBASE, CARETDOWNBASE
            if xs:
                ax.plot(xs, [y] * len(xs), ls="none", marker=marker, ms=6, color=colour, clip_on=False,
                        zorder=4, gid=CLIPPED_GID)
                cut += len(xs)
    for cont in errorbar_containers(ax):
        for cap in cont.lines[1]:
            y = np.asarray(cap.get_ydata(), dtype=float)
            cap.set_ydata(np.where((y < lo) | (y > hi), np.nan, y))
    return cut


def save(fig, args, rows: list[dict], inp: FigureInput | None = None, *, thesis: str | None = None) -> None:
    """PNG (150 dpi) + PDF with metadata, and the plotted numbers as CSV; with ``thesis`` (a figure id of
    plots/thesis_values.py) the CSV starts with that figure's comparison with the thesis (:func:`thesis_comparison`)."""
    meta = {"Title": inp.title if inp else "", "Subject": inp.scale if inp else "", "Creator": "fiberpipe"}
    for path in (args.png, args.pdf):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=150, metadata={k: v for k, v in meta.items() if k in ("Title", "Creator")})
    fig.savefig(args.pdf, metadata=meta)
    plt.close(fig)
    table = thesis_comparison(thesis, csv_rows(rows), inp) if thesis else None
    write_csv(args.csv, rows, inp, thesis=table)


def write_csv(path: str, rows: list[dict], inp: FigureInput | None = None, *, thesis: list[dict] | None = None) -> None:
    """The rows as CSV after ``#`` lines: the title and scale of ``inp`` and the ``thesis`` table
    (:func:`thesis_lines`)."""
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with open(path, "w", newline="") as fh:
        if inp:
            fh.write(f"# {inp.title}\n# {inp.scale}\n")
        if thesis:
            fh.write("".join(line + "\n" for line in thesis_lines(thesis)))
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def errorbar(ax, x, y, ci, **kw):
    """Symbols with 95% CI bars (NaN half-widths draw no bar)."""
    ci = np.where(np.isfinite(ci), ci, 0.0)
    kw.setdefault("capsize", 2.5)
    kw.setdefault("linestyle", "-")
    kw.setdefault("markersize", 5)
    kw.setdefault("linewidth", 1.0)
    return ax.errorbar(x, y, yerr=ci, **kw)


# ---- snapshots -----------------------------------------------------------------------------------------
def read_frame(traj: str, *, time: float | None = None, strain: float | None = None, index: int = -1) -> dict:
    """One checked frame of a trajectory (io/reader.py): centres, orientations, box, LE offset, time, strain
    (the frame nearest to ``time`` or ``strain`` when given)."""
    from ..io.reader import open_trajectory

    with open_trajectory(traj, purpose="a snapshot") as t:
        ds = t.ds
        if strain is not None and "strain" in ds:
            index = int(np.argmin(np.abs(t.frame_values("strain") - strain)))
        elif time is not None:
            index = int(np.argmin(np.abs(t.frame_values("time") - time)))
        optional = [v for v in ("frame_box", "le_offset", "strain") if v in ds.variables]
        f = t.frame(index, ["center", "orientation", "time"] + optional)
        return {
            "center": np.asarray(f["center"], dtype=float),
            "orientation": np.asarray(f["orientation"], dtype=float),
            "box": np.asarray(f["frame_box"] if "frame_box" in f else ds["box"].values, dtype=float),  # its own box
            "le_offset": float(f["le_offset"]) if "le_offset" in f else 0.0,
            "time": float(f["time"]),
            "strain": float(f["strain"]) if "strain" in f else 0.0,
            "half_length": t.meta.aspect_ratio,
            "index": index if index >= 0 else t.meta.n_frames + index,
        }


def orientation_colours(p: np.ndarray) -> np.ndarray:
    """RGB from |p_x|, |p_y|, |p_z| (x flow: red, y vorticity: green, z gradient: blue)."""
    c = np.abs(p)
    return np.clip(c / np.maximum(c.max(axis=1, keepdims=True), 1e-12), 0, 1) * 0.85 + 0.1


def draw_rods(ax, frame: dict, *, linewidth: float | None = None, title: str = "") -> None:
    """3-D rendering of the fibers as segments centre +- l p, coloured by orientation (Line3DCollection)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    c, p, box, l = frame["center"], frame["orientation"], frame["box"], frame["half_length"]
    seg = np.stack([c - l * p, c + l * p], axis=1)
    if linewidth is None:
        linewidth = float(np.clip(150.0 / box.max(), 0.5, 3.0))
    ax.add_collection3d(Line3DCollection(seg, colors=orientation_colours(p), linewidths=linewidth))
    h = box / 2
    # the periodic box outline
    for s1 in (-1, 1):
        for s2 in (-1, 1):
            ax.plot([-h[0], h[0]], [s1 * h[1]] * 2, [s2 * h[2]] * 2, color="0.6", lw=0.5)
            ax.plot([s1 * h[0]] * 2, [-h[1], h[1]], [s2 * h[2]] * 2, color="0.6", lw=0.5)
            ax.plot([s1 * h[0]] * 2, [s2 * h[1]] * 2, [-h[2], h[2]], color="0.6", lw=0.5)
    m = box.max() / 2 + l
    ax.set_xlim(-m, m)
    ax.set_ylim(-m, m)
    ax.set_zlim(-m, m)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (flow)", fontsize=7, labelpad=-14)
    ax.set_ylabel("y (vorticity)", fontsize=7, labelpad=-14)
    ax.set_zlabel("z (gradient)", fontsize=7, labelpad=-14)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # no ticks: the box outline gives the scale (and drawing 3-D ticks
        axis.set_ticks([])                        # is most of a snapshot figure's time)
    ax.view_init(elev=18, azim=-60)
    if title:
        ax.set_title(title, fontsize=8)


def snapshot_row(frame: dict, label: str) -> dict:
    p = frame["orientation"]
    S = nematic_order(p)
    return {"panel": label, "time": frame["time"], "strain": frame["strain"], "frame": frame["index"],
            "n_fibers": len(p), "S_frame": S}


def phase_label(path: str) -> str:
    """The label of a ``fiberpipe analyze phase`` output (isotropic, nematic, smectic, solid, unclassified)."""
    return str(open_analysis(path)["phase"].values)


# ---- diffusivities (Figs. 3.2, A.1, A.2) --------------------------------------------------------------------
def diffusion_row(point: dict) -> dict:
    """A point's parameters with D_T*, D_R* and their 95 % half-widths from its ``fiberpipe analyze diffusion``
    output, plus the analysis's fit windows (attrs) and lags for predictions over the same windows."""
    ds = open_analysis(point["files"]["diffusion"])
    row = {k: point[k] for k in ("aspect_ratio", "volume_fraction", "nL3", "n_fibers", "dt", "t_end") if k in point}
    row["mass"] = point.get("mass", 0.0)
    for name, key in (("D_T_norm", "D_T_star"), ("D_R_norm", "D_R_star")):
        row[key], row[key + "_ci95"] = scalar_ci(ds, name)
    row["fit"] = {"lag": ds["lag"].values, "fit_start": float(ds.attrs["fit_start"]), "fit_end": float(ds.attrs["fit_end"]),
                  "trace_threshold": float(ds.attrs["trace_threshold"])}
    return row


def csv_rows(rows: list[dict]) -> list[dict]:
    """The rows without their non-scalar entries (for the CSV)."""
    return [{k: v for k, v in r.items() if not isinstance(v, (dict, list, np.ndarray))} for r in rows]


# ---- the thesis's stated values beside the project's (plots/thesis_values.py) --------------------------------
def _matches(value, wanted) -> bool:
    if isinstance(wanted, tuple):
        return _number(value) is not None and wanted[0] <= float(value) <= wanted[1]
    if isinstance(wanted, (int, float)) and not isinstance(wanted, bool):
        v = _number(value)
        return v is not None and math.isclose(v, wanted, rel_tol=1e-6, abs_tol=1e-12)
    return value == wanted


def _number(value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def select_rows(rows: list[dict], select: dict, column: str | None = None) -> list[dict]:
    """The rows whose columns match ``select`` (a value, a (lo, hi) range, or "min"/"max": the extreme value of
    that column among the rows left) and, with ``column``, carry a finite value of it."""
    out = [r for r in rows if column is None or _number(r.get(column)) is not None]
    for key, wanted in select.items():
        if wanted in ("min", "max"):
            vals = [_number(r.get(key)) for r in out if _number(r.get(key)) is not None]
            if not vals:
                return []
            wanted = (min if wanted == "min" else max)(vals)
        out = [r for r in out if _matches(r.get(key), wanted)]
    return out


def _pooled(rows: list[dict], column: str) -> tuple[float, float]:
    """One row (or rows repeating one estimate, as the per-r rows of Fig. 3.4): its value and ``column_ci95``;
    several estimates (a series in time, in table order): their mean, with the larger of two half-widths: the
    decorrelated interval of the series (statistics.decorrelated_interval: neighbouring points of a transient are
    not independent samples; none where they hold under two independent samples) and the mean of the rows' own
    ``column_ci95`` (averaging does not shrink errors that are correlated along the series, as seed-to-seed
    differences are; that mean is their bound)."""
    if len({(r[column], r.get(f"{column}_ci95")) for r in rows}) == 1:
        r = rows[0]
        return float(r[column]), float(_number(r.get(f"{column}_ci95")) or float("nan"))
    from ..analysis.statistics import decorrelated_interval

    m, half, _, _, n_eff = decorrelated_interval(np.array([[float(r[column]) for r in rows]]))
    own = [c for c in (_number(r.get(f"{column}_ci95")) for r in rows) if c is not None]
    # a drift holding under two independent samples (a slow transient) gives no interval of its own
    widths = [w for w in (float(half) if n_eff >= 2.0 else math.nan, float(np.mean(own)) if own else math.nan)
              if math.isfinite(w)]
    return float(m), max(widths) if widths else math.nan


def _judge(value: float, ci: float, target: float, op: str, tol: float) -> bool:
    """Whether ``value`` agrees with the thesis, within its 95 % half-width ``ci`` (0 where there is none) widened
    by ``tol``, the precision the thesis states its value with ("about 0.8": 0.05): "=" the target lies inside;
    "<=", ">=" the interval reaches the allowed side of the bound (consistent); "<", ">" the whole interval lies on
    that side (a resolved sign)."""
    half = (ci if math.isfinite(ci) else 0.0) + tol
    if op == "=":
        return abs(value - target) <= half
    if op == "<=":
        return value - half <= target
    if op == ">=":
        return value + half >= target
    if op == "<":
        return value + half < target
    return value - half > target


def _pm(value: float, ci: float) -> str:
    return f"{value:.3g} +- {ci:.2g}" if math.isfinite(ci) else f"{value:.3g} (no interval)"


def _point_values(inp: FigureInput | None, key: str) -> list:
    """``key`` of the figure's points."""
    return [p.get(key) for p in (inp.points if inp else [])]


def _not_comparable_at_scale(rows: list[dict], requires: dict, inp: FigureInput | None = None) -> str:
    """Why the rows (or, where they lack the column, the figure's points) differ from the thesis's conditions."""
    off = []
    for key, wanted in requires.items():
        values = [r.get(key) for r in rows] if any(key in r for r in rows) else _point_values(inp, key)
        have = sorted({_number(v) for v in values if _number(v) is not None})
        if not have or any(not math.isclose(h, wanted, rel_tol=1e-6) for h in have):
            off.append(f"{key} = {', '.join(f'{h:g}' for h in have) or '?'} here (thesis {wanted:g})")
    return "not comparable at this scale: " + "; ".join(off) if off else ""


def _evaluate_value(rule, rows, inp):
    sel = select_rows(rows, rule.select, rule.column)
    if not sel:
        return "no such row", "not comparable at this scale: these runs have no point " + _describe(rule.select)
    groups = [[r] for r in sel] if rule.each else [sel]
    texts, ok = [], []
    for g in groups:
        v, ci = _pooled(g, rule.column)
        target = float(g[0][rule.target]) if isinstance(rule.target, str) else float(rule.target)
        ok.append(_judge(v, ci, target, rule.op, rule.tol))
        texts.append(_pm(v, ci) + (f" (vs {rule.target} {target:.3g})" if isinstance(rule.target, str) else ""))
    distinct = len({(r[rule.column], r.get(f"{rule.column}_ci95")) for r in sel})
    project = "; ".join(texts) + (f" [{distinct} values pooled]" if not rule.each and distinct > 1 else "")
    scale = _not_comparable_at_scale(sel, rule.requires, inp)
    return project, scale or ("agrees" if all(ok) else "differs")


def _describe(select: dict) -> str:
    from .thesis_values import describe_selection
    return describe_selection(select)


def _evaluate_ratio(rule, rows, inp):
    parts = []
    for which in (rule.numerator, rule.denominator):
        sel = select_rows(rows, which, rule.column)
        if not sel:
            return "no such row", "not comparable at this scale: these runs have no point " + _describe(which)
        parts.append((*_pooled(sel, rule.column), sel))
    (a, ca, sa), (b, cb, sb) = parts
    ratio = a / b if b else float("nan")
    rel = math.hypot(ca / a if a else float("nan"), cb / b if b else float("nan"))
    ci = abs(ratio) * rel
    scale = _not_comparable_at_scale(sa + sb, rule.requires, inp)
    return _pm(ratio, ci), scale or ("agrees" if _judge(ratio, ci, rule.target, "=", rule.tol_rel * rule.target) else "differs")


def _points(rows, x, y):
    """(x, y, ci) per distinct x, several rows at one x pooled (:func:`_pooled`)."""
    xs = sorted({float(r[x]) for r in rows})
    return [(xv, *_pooled([r for r in rows if float(r[x]) == xv], y)) for xv in xs]


def _groups(rule, rows):
    sel = [r for r in select_rows(rows, rule.select, rule.y) if _number(r.get(rule.x)) is not None]
    keys = sorted({r[rule.by] for r in sel}, key=str) if rule.by else [None]
    return [(k, _points([r for r in sel if rule.by is None or r[rule.by] == k], rule.x, rule.y)) for k in keys]


def _evaluate_trend(rule, rows):
    texts, verdicts = [], []
    for key, pts in _groups(rule, rows):
        name = f"{rule.by} = {key}: " if rule.by else ""
        if len(pts) < 2:
            texts.append(f"{name}{len(pts)} value(s) of {rule.x}")
            continue
        (x0, y0, c0), (x1, y1, c1) = pts[0], pts[-1]
        d = y1 - y0
        ci = math.hypot(*(c if math.isfinite(c) else 0.0 for c in (c0, c1)))
        texts.append(f"{name}{y0:.3g} at {x0:g} -> {y1:.3g} at {x1:g} (change {d:+.3g} +- {ci:.2g})")
        if rule.direction == "constant":
            verdicts.append("agrees" if abs(d) <= ci else "differs")
        elif abs(d) <= ci:
            verdicts.append("not resolved")
        else:
            verdicts.append("agrees" if (d > 0) == (rule.direction == "increases") else "differs")
    if not verdicts:
        return "; ".join(texts) or "no rows", f"not comparable at this scale: fewer than two values of {rule.x}"
    verdict = "differs" if "differs" in verdicts else "not resolved" if "not resolved" in verdicts else "agrees"
    return "; ".join(texts), f"trend {verdict}"


def _evaluate_peak(rule, rows):
    texts, verdicts = [], []
    for key, pts in _groups(rule, rows):
        name = f"{rule.by} = {key}: " if rule.by else ""
        if len(pts) < 3:
            texts.append(f"{name}{len(pts)} values of {rule.x}")
            continue
        k = int(np.argmax([p[1] for p in pts]))
        texts.append(f"{name}largest at {rule.x} = {pts[k][0]:g}")
        inside = 0 < k < len(pts) - 1 and pts[k - 1][0] < rule.target < pts[k + 1][0]
        verdicts.append("agrees" if inside else "differs")
    if not verdicts:
        return "; ".join(texts) or "no rows", f"not comparable at this scale: a peak needs three or more values of {rule.x}"
    return "; ".join(texts), "trend " + ("agrees" if all(v == "agrees" for v in verdicts) else "differs")


def _evaluate_measure(rule, rows, inp):
    from .thesis_values import Missing, NotComparable

    try:
        value, ci, note = rule.function(rows, inp)
    except NotComparable as e:
        return "-", f"not comparable at this scale: {e}"
    except Missing as e:
        return str(e), "trend differs" if rule.trend else "differs"
    project = _pm(value, ci) + (f" ({note})" if note else "")
    scale = _not_comparable_at_scale(rows, rule.requires, inp)
    if scale:
        return project, scale
    if rule.bracket is not None:
        lo, hi = rule.bracket
        half = ci if math.isfinite(ci) else rule.tol
        return project + f"; thesis phi* {lo:.3g}..{hi:.3g}", "agrees" if value + half >= lo and value - half <= hi else "differs"
    ok = _judge(value, ci, rule.target, rule.op, rule.tol)
    return project, ("trend " if rule.trend else "") + ("agrees" if ok else "differs")


def thesis_comparison(figure: str, rows: list[dict], inp: FigureInput | None = None) -> list[dict]:
    """The figure's entries of plots/thesis_values.py evaluated on its (CSV) ``rows``: per entry the quantity,
    condition, thesis value, where stated, the project's value (with its 95 % interval where the rows have one)
    and a verdict (agrees / differs / trend agrees / trend differs / trend not resolved / not comparable ...)."""
    from . import thesis_values as tv

    out = []
    for e in tv.ENTRIES[figure]:
        r = e.rule
        if isinstance(r, tv.Words):
            project, verdict = "-", f"not comparable: {r.reason}"
        elif isinstance(r, tv.Value):
            project, verdict = _evaluate_value(r, rows, inp)
        elif isinstance(r, tv.Ratio):
            project, verdict = _evaluate_ratio(r, rows, inp)
        elif isinstance(r, tv.Trend):
            project, verdict = _evaluate_trend(r, rows)
        elif isinstance(r, tv.Peak):
            project, verdict = _evaluate_peak(r, rows)
        else:
            project, verdict = _evaluate_measure(r, rows, inp)
        out.append({"quantity": e.quantity, "condition": e.condition, "thesis": e.thesis, "where": e.where,
                    "project": project, "verdict": verdict})
    return out


def thesis_lines(table: list[dict]) -> list[str]:
    """The comparison table as ``# thesis:`` lines (one per entry, fields separated by ' | ')."""
    from .thesis_values import HEADER

    head = HEADER + "quantity | condition | thesis (where stated) | here (95 % interval) | verdict"
    return [head] + [HEADER + " | ".join([t["quantity"], t["condition"], f"thesis: {t['thesis']} ({t['where']})",
                                         f"here: {t['project']}", t["verdict"]]).replace("\n", " ") for t in table]
