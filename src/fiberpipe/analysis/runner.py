"""Run an analysis over trajectory files and write a self-describing netCDF (``fiberpipe analyze``).

``run(kind, trajectories, out, **params)`` opens each trajectory through the checked reader (io/reader.py), feeds
the analysis ``chunk``
frames at a time (so long trajectories never sit in memory at once), stacks the per-file results along a ``run``
dimension, adds block statistics (statistics.summarise: blocks of ``block`` t_s from ``start``, pooled over runs
and, with several runs, over seeds) and writes ``out`` atomically (``out.tmp`` then os.replace). The file's
attributes name the inputs, the kind, the parameters (YAML) and the fiberpipe version.

CLI: ``fiberpipe analyze KIND TRAJ.nc [TRAJ2.nc ...] -o OUT.nc [--name value ...] [--allow-partial] [--overwrite]``;
values are read with the scene's strict YAML (config_yaml.parse_value: ``--r_max 30``, ``--start 1e9``,
``--directions y``, ``--max_fibers null``) and checked against each parameter's range. Bad kinds or parameters raise
``AnalysisError`` (a ValueError) whose message names the key and the allowed values.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr
import yaml

from .. import __version__
from ..config_yaml import parse_value
from ..io.reader import Trajectory, TrajectoryMeta, open_trajectory
from ..preflight import check_output, is_analysis_output
from ..scene import fiber_volume
from . import clusters as _clusters
from . import diffusion as _diffusion
from . import elastic as _elastic
from . import hexatic as _hexatic
from . import order as _order
from . import pairs as _pairs
from . import phase as _phase
from . import segregation as _segregation
from . import statistics
from . import stress as _stress
from .contacts import AnalysisError


class UnknownKindError(AnalysisError):
    """An analysis kind that does not exist."""

    def __init__(self, kind: str):
        self.key = "kind"
        ValueError.__init__(self, f"unknown analysis kind {kind!r}; allowed: {sorted(KINDS)}")


# ---- file information ---------------------------------------------------------------------------------------
FileInfo = TrajectoryMeta
"""What the analyses need from a trajectory: the reader's typed metadata (io/reader.py)."""


# ---- parameters ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    default: Any
    type: str  # float, int, bool, str; a trailing '?' allows None
    help: str
    low: float | None = None  # allowed range of a number: [low, high], (low, high] with low_open
    high: float | None = None
    low_open: bool = False

    def range_text(self) -> str:
        def text(v, missing):
            return missing if v is None else (str(int(v)) if float(v).is_integer() else f"{v:g}")

        lo, hi = text(self.low, "-inf"), text(self.high, "inf")
        return f"{'(' if self.low_open else '['}{lo}, {hi}]"


def _coerce(key: str, value, spec: Param):
    """A parameter value checked like a scene value: its type, a number in any spelling (1e9, '1e9'), finite
    and inside the parameter's range."""
    if value is None:
        if spec.type.endswith("?"):
            return None
        raise AnalysisError(key, f"must be a {spec.type}, got null")
    base = spec.type.rstrip("?")
    if base == "bool":
        if not isinstance(value, bool):
            raise AnalysisError(key, f"must be true or false, got {value!r}")
        return value
    if base == "str":
        if not isinstance(value, str):
            raise AnalysisError(key, f"must be a string, got {value!r}")
        return value
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise AnalysisError(
            key,
            f"must be a{'n' if base == 'int' else ''} {base}{' or null' if spec.type.endswith('?') else ''}, got {value!r}",
        )
    try:
        finite = math.isfinite(value)
    except OverflowError:
        finite = False
    if not finite:
        raise AnalysisError(key, f"must be finite, got {value!r}")
    if base == "int" and int(value) != value:
        raise AnalysisError(key, f"must be a whole number, got {value!r}")
    out = int(value) if base == "int" else float(value)
    if (spec.low is not None and (out < spec.low or (spec.low_open and out == spec.low))) or (
        spec.high is not None and out > spec.high
    ):
        raise AnalysisError(key, f"must be in {spec.range_text()}, got {value!r}")
    return out


def _positive(default, type_: str, help_: str) -> Param:
    return Param(default, type_, help_, low=0.0, low_open=True)


def _count(default, help_: str, low: int = 1, type_: str = "int") -> Param:
    return Param(default, type_, help_, low=low, high=2**31 - 1)


FRAMES = {
    "every": _count(1, "analyse every n-th frame"),
    "chunk": _count(50, "frames read at a time"),
    "block": _positive(statistics.DEFAULT_BLOCK, "float", "block length for averages (t_s)"),
    "start": Param(statistics.DEFAULT_START, "float", "first time of the block averages (t_s)"),
    "end": Param(None, "float?", "last time of the block averages (t_s, > start); default the end of the run"),
}
PAIRS = {
    "r_max": _positive(None, "float?", "range of g, g_par, g_perp (b); default 2 (L + D), limited by the box"),
    "dr": _positive(0.2, "float", "bin width (b)"),
    "disc_radius": _positive(None, "float?", "radius of the g_par discs (b); default r_p"),
    "slab_thickness": _positive(None, "float?", "length of the g_perp shells and the hexatic layer slab (b); default r_p"),
    "max_fibers": _count(_pairs.DEFAULT_MAX_FIBRES, "random subset of fibres per frame for the pair functions (null: all)",
                         type_="int?"),
    "seed": Param(0, "int", "seed of that subset", low=0, high=2**32 - 1),
}
HEXATIC = {
    "r_search": _positive(8.0, "float", "largest in-plane distance of a hexatic neighbour (b)"),
    "theta_bins": _count(180, "bins of f(theta) on [0, 180] degrees"),
}
_PHASE_RANGES = {  # each threshold's own range; their order is checked in validate (ORDERED)
    "S_isotropic_max": (-0.5, 1.0, False), "S_nematic_min": (-0.5, 1.0, False), "psi6_solid_min": (0.0, 1.0, False),
    "psi6_smectic_low": (0.0, 1.0, False), "psi6_smectic_high": (0.0, 1.0, False), "zero_level": (0.0, None, False),
    "peak_contrast": (0.0, None, True), "spacing_tolerance": (0.0, 1.0, True),
}  # fmt: skip
ORDERED = (
    ("start", "end", True), ("fit_start", "fit_end", True), ("h_min", "h_max", True),
    ("S_isotropic_max", "S_nematic_min", False), ("psi6_smectic_low", "psi6_smectic_high", False),
    ("psi6_smectic_high", "psi6_solid_min", False),
)
"""(lower, upper, strict): parameters whose first must lie below (strict) or not above the second, when both
are given."""


@dataclass(frozen=True)
class Kind:
    """One analysis the runner knows: its parameters, per-file processing and summary variables."""

    name: str
    description: str
    params: dict[str, Param]
    process: Callable[[Trajectory, FileInfo, dict], xr.Dataset]
    summary: tuple[str, ...] = ()
    time_dim: str = "frame"
    finalize: Callable[[xr.Dataset, dict], xr.Dataset] | None = None
    needs: tuple[str, ...] = ("time", "center", "orientation", "le_offset")  # variables the file must have


def validate(kind: str, params: dict) -> dict:
    """Full parameter set of ``kind``: defaults overridden by ``params``; unknown keys and bad values raise."""
    if kind not in KINDS:
        raise UnknownKindError(kind)
    spec = KINDS[kind].params
    unknown = sorted(set(params) - set(spec))
    if unknown:
        raise AnalysisError(unknown[0], f"not a parameter of analysis '{kind}'; allowed: {sorted(spec)}")
    out = {k: _coerce(k, params.get(k, p.default), p) for k, p in spec.items()}
    for low, high, strict in ORDERED:
        a, b = out.get(low), out.get(high)
        if a is not None and b is not None and (a >= b if strict else a > b):
            raise AnalysisError(high, f"must be {'above' if strict else 'at least'} '{low}' = {a:g}, got {b:g}")
    if "directions" in out:
        d = out["directions"]
        if not d or any(c not in "xyz" for c in d) or len(set(d)) != len(d):
            raise AnalysisError("directions", f"must be a non-empty subset of 'xyz' such as 'xyz' or 'y', got {d!r}")
    return out


# ---- per-frame processing -----------------------------------------------------------------------------------
def frame_boxes(ds: xr.Dataset) -> np.ndarray:
    """Box sides of every frame, (frames, 3): ``frame_box`` where the file has it (linked fibres, whose box changes
    every ``box_every`` while drying, Eq. 4.6), else the file's one ``box`` for every frame."""
    n = ds.sizes["frame"]
    if "frame_box" in ds:
        return np.asarray(ds["frame_box"].values, dtype=float).reshape(n, 3)
    return np.broadcast_to(np.asarray(ds["box"].values, dtype=float), (n, 3))


def _per_frame(traj: Trajectory, params, variables, fn) -> xr.Dataset:
    """Concatenate ``fn(arrays, frame_indices, time, box)`` over the (checked) frames, called once per run of
    consecutive analysed frames that share one box (so every frame is analysed in its own box)."""
    boxes = frame_boxes(traj.ds)
    pieces = []
    for idx, arrays, time in traj.frames(variables, params["every"], params["chunk"]):
        b = boxes[idx]
        cuts = np.flatnonzero(np.any(b[1:] != b[:-1], axis=1)) + 1
        for part in np.split(np.arange(idx.size), cuts):
            piece = fn({k: v[part] for k, v in arrays.items()}, idx[part], time[part], b[part[0]])
            pieces.append(piece.assign_coords(frame=idx[part]))
    if not pieces:
        raise AnalysisError("trajectory", "the file has no frames")
    return xr.concat(pieces, dim="frame", data_vars="minimal", coords="minimal", compat="override", join="outer")


def _order_fn(traj, info, p):
    return _per_frame(traj, p, ["orientation"], lambda a, idx, t, box: _order.order_parameters(a["orientation"], t))


def _pair_kw(p):
    return {k: p[k] for k in ("r_max", "dr", "disc_radius", "slab_thickness", "max_fibers", "seed")}


def _pairs_fn(traj, info, p):
    def fn(a, idx, t, box):
        return _pairs.pair_distributions(a["center"], box, a["le_offset"], aspect_ratio=info.aspect_ratio,
                                         orientation=a["orientation"], time=t, frame_index=idx, **_pair_kw(p))  # fmt: skip

    return _per_frame(traj, p, ["center", "orientation", "le_offset"], fn)


def _hexatic_fn(traj, info, p):
    def fn(a, idx, t, box):
        return _hexatic.hexatic_order(a["center"], box, a["le_offset"], aspect_ratio=info.aspect_ratio,
                                      orientation=a["orientation"], r_search=p["r_search"],
                                      slab_thickness=p["slab_thickness"], theta_bins=p["theta_bins"], time=t)  # fmt: skip

    return _per_frame(traj, p, ["center", "orientation", "le_offset"], fn)


def _h_cut(p, info, key="h_cut"):
    return info.interaction_cutoff if p[key] is None else p[key]


def _clusters_fn(traj, info, p):
    def fn(a, idx, t, box):
        return _clusters.find_clusters(
            a["center"], a["orientation"], box, a["le_offset"], half_length=info.aspect_ratio,
            h_cut=_h_cut(p, info), fibre=info.fibre_of_segment, min_size=p["min_size"], major_fraction=p["major_fraction"],
            time=t,
        )  # fmt: skip

    return _per_frame(traj, p, ["center", "orientation", "le_offset"], fn)


def _segregation_fn(traj, info, p):
    side = 1.5 * info.aspect_ratio if p["bin_side"] is None else p["bin_side"]
    volume = p["segment_volume"]
    if volume is None and info.fibre_of_segment is not None:  # linked fibres: Phi = N_fib (2 pi r_p + 4 pi/3) / V
        volume = fiber_volume(info.fiber_aspect_ratio) / info.segments
    return _per_frame(
        traj,
        p,
        ["center"],
        lambda a, idx, t, box: _segregation.intensity_of_segregation(
            a["center"],
            box,
            bin_side=side,
            segment_volume=volume,
            aspect_ratio=info.aspect_ratio,
            time=t,
        ),
    )


def _elastic_fn(traj, info, p):
    ds = traj.ds

    def fn(a, idx, t, box):
        out = _elastic.contact_separations(
            a["center"], a["orientation"], box, a["le_offset"], half_length=info.aspect_ratio,
            h_max=_h_cut(p, info, "h_max"), bins=p["bins"], h_min=p["h_min"], fibre=info.fibre_of_segment, time=t,
        )  # fmt: skip
        if "series_elastic_energy" in ds:
            # linked fibres: the in-run Eq. 4.11 energy at the series entry of each frame's step
            steps = ds["series_step"].values
            energy = ds["series_elastic_energy"].values
            at = np.searchsorted(steps, ds["step"].values[idx])
            value = np.where(at < steps.size, energy[np.minimum(at, steps.size - 1)], np.nan)
            note = "in-run stored elastic energy of the linked fibres (series_elastic_energy, Eq. 4.11)"
        else:
            value = np.zeros(len(idx))
            note = "rigid fibres have no joints: E_elas = 0 (Eq. 4.11)"
        attrs = {"units": "k_b* units (T_s)", "long_name": "<E_elas> over fibres", "note": note}
        out["elastic_energy"] = ("frame", value, attrs)
        return out

    return _per_frame(traj, p, ["center", "orientation", "le_offset"], fn)


def _phase_fn(traj, info, p):
    def fn(a, idx, t, box):
        o = _order.order_parameters(a["orientation"], t)
        n = o["director"].values
        g = _pairs.pair_distributions(a["center"], box, a["le_offset"], aspect_ratio=info.aspect_ratio, director=n,
                                      time=t, frame_index=idx, **_pair_kw(p))  # fmt: skip
        h = _hexatic.hexatic_order(a["center"], box, a["le_offset"], aspect_ratio=info.aspect_ratio, director=n,
                                   r_search=p["r_search"], slab_thickness=p["slab_thickness"], theta_bins=p["theta_bins"])  # fmt: skip
        return xr.merge([o[["S", "biaxiality", "director", "time"]], g[["g", "g_par", "g_perp"]],
                         h[["psi6", "psi6_local", "f_theta"]]], combine_attrs="drop")  # fmt: skip

    return _per_frame(traj, p, ["center", "orientation", "le_offset"], fn)


def _phase_finalize(stacked: xr.Dataset, p: dict) -> xr.Dataset:
    rp = float(stacked["aspect_ratio"].values.ravel()[0])
    th = {k: p[k] for k in _phase.THRESHOLDS}
    return _phase.classify_phase(float(stacked["S_mean"]), stacked["r"].values, stacked["g_par_mean"].values,
                                 float(stacked["psi6_local_mean"]), rp, psi6_global=float(stacked["psi6_mean"]),
                                 **th)  # fmt: skip


def _stress_fn(traj, info, p):
    ds = traj.ds
    written = np.flatnonzero(np.asarray(ds["series_step"].values) >= 0)
    if written.size == 0:
        raise AnalysisError("trajectory", f"{info.path} has no written series entries")
    names = {
        "virial": "series_stress_virial",
        "stresslet": "series_stress_stresslet",
        "brownian": "series_stress_brownian",
    }
    d_r = info.rotational_diffusivity if p["rotational_diffusivity"] is None else p["rotational_diffusivity"]
    pieces = []
    for begin in range(0, written.size, p["chunk"]):
        sub = ds.isel(series=written[begin : begin + p["chunk"]])
        parts = {k: sub[v].values for k, v in names.items() if v in sub}
        pieces.append(_stress.stress_series(
            sub["series_time"].values, sub["series_stress"].values, info.shear_rate, parts=parts,
            order_S=sub["series_order_S"].values if "series_order_S" in sub else None, rotational_diffusivity=d_r))  # fmt: skip
    out = xr.concat(pieces, dim="series", data_vars="minimal", coords="minimal", compat="override")
    return out.assign_coords(series=np.arange(out.sizes["series"]))


def _diffusion_fn(traj, info, p):
    ds = traj.ds
    time = traj.frame_values("time")
    dt = _diffusion.frame_spacing(time)
    start_frame = int(np.searchsorted(time, p["start"] - 1e-9 * dt))
    span = time.size - 1 - start_frame
    if span < 2:
        raise AnalysisError("start", f"leaves {span + 1} frames (the trajectory ends at t = {time[-1]:g})")
    n_fib = ds.sizes["fiber"]
    acc = _diffusion.DiffusionAccumulator(
        n_fib, _diffusion.to_frames("max_lag", p["max_lag"], dt, max(span // 2, 1)),
        _diffusion.to_frames("origin_every", p["origin_every"], dt, 1), start_frame, p["directions"], p["groups"])  # fmt: skip
    use_q = "quaternion" in ds
    variables = ["unwrapped_center", "orientation"] + (["quaternion"] if use_q else [])
    for _, arrays, _ in traj.frames(variables, 1, p["chunk"]):
        acc.add(arrays["unwrapped_center"], arrays["orientation"], arrays.get("quaternion"))
    d_r = info.rotational_diffusivity if p["rotational_diffusivity"] is None else p["rotational_diffusivity"]
    return _diffusion.finish(acc, dt, fit_start=p["fit_start"], fit_end=p["fit_end"], trace_threshold=p["trace_threshold"],
                             aspect_ratio=info.aspect_ratio, rotational_diffusivity=d_r if np.isfinite(d_r) else None)  # fmt: skip


def _over_runs(stacked: xr.Dataset, p: dict) -> xr.Dataset:
    """Mean and Student-t 95% half-width over runs of every scalar result (diffusivities)."""
    out = {}
    for name, var in stacked.data_vars.items():
        if var.dims == ("run",) and np.issubdtype(var.dtype, np.floating) and not name.endswith("_sem"):
            mean, half = statistics.over_runs(var.values)
            out[f"{name}_mean"] = ((), float(mean), var.attrs)
            out[f"{name}_ci95"] = ((), float(half), {**var.attrs, "estimate": "95% Student-t half-width over runs"})
    return xr.Dataset(out)


_STRESS_PARAMS = {
    "chunk": _count(100_000, "series entries read at a time"),
    "block": FRAMES["block"], "start": FRAMES["start"], "end": FRAMES["end"],
    "rotational_diffusivity": Param(None, "float?", "D_R* = D_R t_s for N/(eta0 D_R); default from the file", low=0.0),
}  # fmt: skip
_DIFFUSION_PARAMS = {
    "chunk": FRAMES["chunk"],
    "start": Param(0.0, "float", "first time origin (t_s)", low=0.0),
    "max_lag": _positive(None, "float?", "longest lag (t_s); default half the span after start"),
    "origin_every": _positive(None, "float?", "spacing of time origins (t_s); default every frame"),
    "fit_start": Param(0.0, "float", "start of the MSD fit window (t_s)", low=0.0),
    "fit_end": _positive(None, "float?", "end of the MSD fit window (t_s, > fit_start); default max_lag"),
    "trace_threshold": Param(0.3, "float", "D_R is fitted until Tr<R> first falls to this value", low=0.0, high=1.0,
                             low_open=True),
    "directions": Param("xyz", "str", "components of the MSD ('y' under shear)"),
    "groups": _count(10, "fibre groups for the standard errors", low=2),
    "rotational_diffusivity": _STRESS_PARAMS["rotational_diffusivity"],
}  # fmt: skip

KINDS: dict[str, Kind] = {
    "stress": Kind("stress", "eta_r, N1, N2, S from the in-run stress series, block averaged (Eqs. 3.17-3.18)",
                   _STRESS_PARAMS, _stress_fn, _stress.SUMMARY, time_dim="series",
                   needs=("series_step", "series_time", "series_stress")),
    "order": Kind("order", "Q tensor, S, director, biaxiality per frame (Eq. 3.22)", dict(FRAMES), _order_fn,
                  ("S", "biaxiality"), needs=("time", "orientation")),
    "pairs": Kind("pairs", "g(r), g_par(r), g_perp(r) per frame", {**FRAMES, **PAIRS}, _pairs_fn, ("g", "g_par", "g_perp")),
    "hexatic": Kind("hexatic", "psi_6 in layers and f(theta) (Eqs. 3.23-3.24)",
                    {**FRAMES, "slab_thickness": PAIRS["slab_thickness"], **HEXATIC}, _hexatic_fn,
                    ("psi6", "psi6_local", "f_theta")),
    "diffusion": Kind("diffusion", "MSD, aftereffect operator, D_T, D_R (Eqs. 3.19-3.21)", _DIFFUSION_PARAMS,
                      _diffusion_fn, finalize=_over_runs, needs=("time", "unwrapped_center", "orientation")),
    "clusters": Kind("clusters", "contact clusters: sizes, centres, gyration tensors (Eqs. 2.139-2.141)",
                     {**FRAMES, "h_cut": _positive(None, "float?", "contact if h < h_cut (b); default the scene's cutoff"),
                      "min_size": _count(2, "smallest cluster listed in the table"),
                      "major_fraction": Param(0.8, "float", "rg_major, volume_major: largest clusters of at least this fraction of the fibres",
                                              low=0.0, high=1.0, low_open=True)},
                     _clusters_fn, ("n_clusters", "largest_size", "largest_fraction", "mean_size", "weight_average_size",
                                    "rg_largest", "n_contacts", "rg_major", "volume_major")),
    "segregation": Kind("segregation", "intensity of segregation (Eqs. 2.142-2.143)",
                        {**FRAMES, "bin_side": _positive(None, "float?", "bin side (b); default 1.5 r_p"),
                         "segment_volume": _positive(None, "float?", "volume per segment (b^3); default the spherocylinder (linked fibres: the fibre's / N_seg)")},
                        _segregation_fn, ("intensity",), needs=("time", "center")),
    "elastic": Kind("elastic", "contact-separation histograms (and E_elas, zero for rigid fibres; Eq. 4.11)",
                    {**FRAMES, "h_max": _positive(None, "float?", "largest separation counted (b); default the scene's cutoff"),
                     "h_min": Param(-1.0, "float", "smallest separation bin edge (b, < h_max)", low=-2.0),
                     "bins": _count(50, "histogram bins")},
                    _elastic_fn, ("h_histogram", "n_close_pairs", "mean_h", "elastic_energy")),
    "phase": Kind("phase", "isotropic / nematic / smectic / solid from S, g_par and psi6 (Sec. 3.3.2)",
                  {**FRAMES, **PAIRS, **HEXATIC,
                   **{k: Param(v, "float", "classification threshold (Sec. 3.3.2)", *_PHASE_RANGES[k])
                      for k, v in _phase.THRESHOLDS.items()}},
                  _phase_fn, ("S", "psi6", "psi6_local", "g", "g_par", "g_perp", "f_theta"), finalize=_phase_finalize),
}  # fmt: skip


# ---- run ----------------------------------------------------------------------------------------------------
def _attr_value(value):
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if value is None:
        return "null"
    if isinstance(value, (str, int, float, np.integer, np.floating)):
        return value
    if isinstance(value, (list, tuple, np.ndarray)) and all(
        isinstance(v, (int, float, np.integer, np.floating)) for v in value
    ):
        return np.asarray(value)
    return yaml.safe_dump(value, default_flow_style=True).strip()


def _clean_attrs(ds: xr.Dataset) -> xr.Dataset:
    ds.attrs = {k: _attr_value(v) for k, v in ds.attrs.items()}
    for var in ds.variables.values():
        var.attrs = {k: _attr_value(v) for k, v in var.attrs.items()}
    return ds


def write_atomic(ds: xr.Dataset, out: str) -> None:
    """Write ``ds`` to ``out`` through ``out + '.tmp'`` and os.replace, so ``out`` is never half written."""
    tmp = str(out) + ".tmp"
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    try:
        ds.to_netcdf(tmp)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _check_blocks(stacked: xr.Dataset, kind: Kind, p: dict, paths: list[str]) -> None:
    time = "time"
    for r, path in enumerate(paths):
        t = stacked[time].isel(run=r).values
        if statistics.block_edges(t, p["block"], p["start"], p["end"]).size < 2:
            t = t[np.isfinite(t)]
            span = f"{t.min():g} to {t.max():g}" if t.size else "empty"
            window = f"after t = {p['start']:g}" + ("" if p["end"] is None else f" up to t = {p['end']:g}")
            raise AnalysisError("start", f"no complete block of {p['block']:g} t_s {window} in {path} "
                                         f"(times {span}); lower 'start' or 'block'")  # fmt: skip


def run(kind: str, trajectories: list[str], out: str, *, allow_partial: bool = False, overwrite: bool = False,
        **params) -> xr.Dataset:
    """Analyse ``trajectories`` with analysis ``kind`` and write the result to ``out``; returns the dataset.

    Every input goes through the checked reader (io/reader.py; ``allow_partial`` admits unfinished runs' files).
    ``out`` must not be an input, a directory or a device; an existing file there is replaced only if it is an
    earlier analysis output, or with ``overwrite`` (preflight.check_output)."""
    p = validate(kind, params)
    spec = KINDS[kind]
    if not trajectories:
        raise AnalysisError("trajectories", "give at least one trajectory file")
    check_output(out, inputs=trajectories, overwrite=overwrite, replaceable=is_analysis_output)
    per_file, infos = [], []
    for path in trajectories:
        with open_trajectory(path, allow_partial=allow_partial, purpose=f"analysis '{kind}'") as traj:
            traj.require(spec.needs, f"analysis '{kind}'")
            info = traj.meta
            res = spec.process(traj, info, p)
        for name, value in (
            ("aspect_ratio", info.aspect_ratio),
            ("shear_rate", info.shear_rate),
            ("peclet", info.peclet),
            ("rotational_diffusivity", info.rotational_diffusivity),
        ):
            res[name] = ((), value)
        res["input"] = ((), str(path))
        per_file.append(res)
        infos.append(info)
    stacked = xr.concat(per_file, dim="run", data_vars="all", coords="minimal", compat="override", join="outer",
                        combine_attrs="override")  # fmt: skip
    stacked = stacked.assign_coords(run=np.arange(len(per_file)))
    attrs = dict(per_file[0].attrs)
    names = [v for v in spec.summary if v in stacked]
    if names:
        _check_blocks(stacked, spec, p, list(trajectories))
        stacked = stacked.merge(statistics.summarise(stacked, names, dim=spec.time_dim, time="time",
                                                     block=p["block"], start=p["start"], end=p["end"]))  # fmt: skip
    if spec.finalize is not None:
        stacked = stacked.merge(spec.finalize(stacked, p), combine_attrs="override")
    stacked.attrs = {
        **attrs, "analysis": kind, "description": spec.description, "inputs": "\n".join(str(t) for t in trajectories),
        "n_inputs": len(trajectories), "params": yaml.safe_dump(p, sort_keys=True), "program": "fiberpipe",
        "programVersion": __version__, "length_unit": "b (fibre radius)", "time_unit": "t_s of the input files",
    }  # fmt: skip
    if "phase" in stacked:
        stacked.attrs["phase"] = str(stacked["phase"].values)
        stacked.attrs["phase_reasons"] = str(stacked["phase"].attrs.get("reasons", ""))
    stacked = _clean_attrs(stacked)
    write_atomic(stacked, out)
    return stacked


# ---- command line -------------------------------------------------------------------------------------------
def _kinds_help() -> str:
    lines = ["analysis kinds and parameters (--name value):"]
    for name, k in KINDS.items():
        lines.append(f"  {name}: {k.description}")
        lines.append("      " + ", ".join(f"{key}={v.default!r}" for key, v in k.params.items()))
    return "\n".join(lines)


def add_cli(subparsers) -> argparse.ArgumentParser:
    """Register ``analyze KIND TRAJ.nc [TRAJ2.nc ...] -o OUT.nc [--name value ...]`` on an argparse subparsers.

    The handler ``main_analyze`` is set as both ``func`` and ``handler`` defaults.
    """
    parser = subparsers.add_parser(
        "analyze", help="analyse trajectory files", formatter_class=argparse.RawDescriptionHelpFormatter,
        usage="%(prog)s KIND TRAJ.nc [TRAJ2.nc ...] -o OUT.nc [--name value ...]", epilog=_kinds_help(),
    )  # fmt: skip
    parser.add_argument("kind", help=f"one of {sorted(KINDS)}")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="trajectories, -o OUT.nc and --name value pairs")
    parser.set_defaults(func=main_analyze, handler=main_analyze)
    return parser


FLAGS = {"--allow-partial": "allow_partial", "--overwrite": "overwrite"}
"""Options of ``analyze`` without a value."""


def parse_rest(tokens: list[str]) -> tuple[list[str], str | None, dict]:
    """Split ``TRAJ... -o OUT --name value ...`` into trajectories, output and parameters (values parsed like the
    scene's YAML, config_yaml.parse_value: 1e9 is a number). The flags ``--allow-partial`` and ``--overwrite``
    come back as True under ``allow_partial`` / ``overwrite``."""
    trajectories, out, params = [], None, {}
    k = 0
    while k < len(tokens):
        tok = tokens[k]
        if tok in ("-o", "--out", "--output"):
            if k + 1 >= len(tokens):
                raise AnalysisError("out", "-o needs a file name")
            out, k = tokens[k + 1], k + 2
            continue
        if tok in FLAGS:
            params[FLAGS[tok]] = True
            k += 1
            continue
        if tok.startswith("--"):
            name, eq, value = tok[2:].partition("=")
            if not eq:
                if k + 1 >= len(tokens):
                    raise AnalysisError(name.replace("-", "_"), "needs a value (--name value)")
                value, k = tokens[k + 1], k + 1
            try:
                params[name.replace("-", "_")] = parse_value(value)
            except ValueError as exc:
                raise AnalysisError(name, f"value {value!r} is not valid ({exc})") from None
            k += 1
            continue
        trajectories.append(tok)
        k += 1
    return trajectories, out, params


def main_analyze(args) -> int:
    """Handler of ``fiberpipe analyze``: parses the remaining tokens, runs and prints a one-line summary."""
    if args.kind in ("-h", "--help") or "-h" in args.rest or "--help" in args.rest:
        print(_kinds_help())
        return 0
    trajectories, out, params = parse_rest(list(args.rest))
    if out is None:
        raise AnalysisError("out", "give the output file with -o OUT.nc")
    ds = run(args.kind, trajectories, out, **params)
    note = f" (phase: {ds['phase'].values})" if "phase" in ds else ""
    print(f"analysis '{args.kind}' of {len(trajectories)} file(s) written to {out}{note}")
    return 0
