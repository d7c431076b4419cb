"""What every analysis is: declared parameters, their validation, a compute over trajectories, one Dataset.

In the style of freud (``RDF(bins, r_max).compute(system)`` returns the object, results by name) and of
MDAnalysis's ``AnalysisBase`` (``_prepare`` / ``_single_frame`` / ``_conclude``)::

    ds = Order(start=0.0, block=1.0).compute("a.nc", "b.nc").dataset

An analysis class declares its ``parameters`` once (``Parameter``: name, type, default, allowed range, doc); the
constructor validates them (one ``AnalysisError`` naming the parameter and its range, as the scene's
ConfigError does), and the same declarations give the command line's help and docs/analysis.md's tables
(analysis/catalogue.py). ``compute`` takes trajectory files (opened through the checked reader, io/reader.py),
opened ``Trajectory`` objects, or arrays wrapped by ``trajectory_from_arrays``; per source it calls
``_compute(traj)`` (per-frame analyses: ``FrameAnalysis._frames`` on each run of frames that share one box),
stacks the results along ``run``, adds the block statistics of the ``summary`` variables (statistics.summarise)
and ``_conclude``'s over-run results. The physics stays in the modules' pure functions; a class only adapts
them to files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import xarray as xr
import yaml

from .. import __version__, config_yaml
from ..io.reader import Trajectory, TrajectoryMeta, open_trajectory
from ..scene import DEFAULTS, FLEXIBLE_DEFAULTS
from . import statistics


class AnalysisError(ValueError):
    """A bad input or parameter of an analysis; the message names the key and what is allowed."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"analysis parameter '{key}': {message}")


# ---- parameters ---------------------------------------------------------------------------------------------
INT_MAX = 2**31 - 1


@dataclass(frozen=True)
class Parameter:
    """One analysis parameter, declared once: name, type, default, allowed range and what it means.

    ``type`` is 'int', 'float', 'bool' or 'str'; a trailing '?' allows null (None). Numbers must lie in
    [low, high] ((low, high] with ``low_open``); a 'str' with ``letters`` must be a non-empty set of those
    letters, each at most once."""

    name: str
    type: str
    default: Any
    doc: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    letters: str | None = None

    def range_text(self) -> str:
        """The allowed values as text: '[1, 2147483647]', '(0, inf]', 'finite', "letters of 'xyz'"."""
        if self.letters is not None:
            return f"letters of {self.letters!r}"
        base = self.type.rstrip("?")
        if base == "bool":
            return "true or false"
        if base == "str":
            return "any string"

        if self.low is None and self.high is None:
            return "finite"

        def text(v, missing):
            return missing if v is None else (str(int(v)) if float(v).is_integer() else f"{v:g}")

        return f"{'(' if self.low_open else '['}{text(self.low, '-inf')}, {text(self.high, 'inf')}]"

    def coerce(self, value):
        """``value`` checked like a scene value: its type, a number in any spelling (1e9, '1e9'), finite and in
        range; raises AnalysisError naming the parameter."""
        key, nullable, base = self.name, self.type.endswith("?"), self.type.rstrip("?")
        if value is None:
            if nullable:
                return None
            raise AnalysisError(key, f"must be a {self.type}, got null")
        if base == "bool":
            if not isinstance(value, bool):
                raise AnalysisError(key, f"must be true or false, got {value!r}")
            return value
        if base == "str":
            if not isinstance(value, str):
                raise AnalysisError(key, f"must be a string, got {value!r}")
            if self.letters is not None and (not value or any(c not in self.letters for c in value)
                                             or len(set(value)) != len(value)):  # fmt: skip
                raise AnalysisError(key, f"must be a non-empty subset of {self.letters!r} such as"
                                         f" {self.letters!r} or {self.letters[1]!r}, got {value!r}")  # fmt: skip
            return value
        number, wrong = config_yaml.as_number(value, base == "int")
        if wrong == "number":
            article = "an" if base == "int" else "a"
            raise AnalysisError(key, f"must be {article} {base}{' or null' if nullable else ''}, got {value!r}")
        if wrong == "finite":
            raise AnalysisError(key, f"must be finite, got {value!r}")
        if wrong == "whole":
            raise AnalysisError(key, f"must be a whole number, got {value!r}")
        value = number  # the range message names the number as read, as before
        out = value if base == "int" else float(value)
        if (self.low is not None and (out < self.low or (self.low_open and out == self.low))) or (
            self.high is not None and out > self.high
        ):
            raise AnalysisError(key, f"must be in {self.range_text()}, got {value!r}")
        return out


def positive(name: str, default, doc: str, type: str = "float") -> Parameter:
    """A length, width or time that must be > 0."""
    return Parameter(name, type, default, doc, low=0.0, low_open=True)


def count(name: str, default, doc: str, low: int = 1, type: str = "int") -> Parameter:
    """A whole number >= ``low`` (a 32-bit int, as netCDF stores it)."""
    return Parameter(name, type, default, doc, low=low, high=INT_MAX)


# The block protocol of the thesis (Sec. 3.3.3), shared by every analysis of a time series.
EVERY = count("every", 1, "analyse every n-th frame")
CHUNK = count("chunk", 50, "frames read at a time")
BLOCK = positive("block", statistics.DEFAULT_BLOCK, "block length for averages (t_s)")
START = Parameter("start", "float", statistics.DEFAULT_START, "first time of the block averages (t_s)")
END = Parameter("end", "float?", None, "last time of the block averages (t_s, > start); default the end of the run")
ROTATIONAL_DIFFUSIVITY = Parameter("rotational_diffusivity", "float?", None,
                                   "D_R* = D_R t_s (for N/(eta0 D_R) and D_R0); default from the file",
                                   low=0.0)  # fmt: skip
FRAME_PARAMETERS = (EVERY, CHUNK, BLOCK, START, END)
WINDOW = (("start", "end", True),)


# ---- the analysis -------------------------------------------------------------------------------------------
class Analysis:
    """An analysis of trajectories (module docstring). Subclasses declare the class attributes below and
    implement ``_compute``; ``_conclude`` adds results over all runs."""

    name: ClassVar[str]
    description: ClassVar[str]
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    ordered: ClassVar[tuple[tuple[str, str, bool], ...]] = ()
    """(lower, upper, strict): parameters whose first must lie below (strict) or not above the second, when both
    are given."""
    summary: ClassVar[tuple[str, ...]] = ()
    """Variables that get block statistics (``v_block``, ``v_mean``, ``v_ci95``, ``v_seed_*``)."""
    time_dim: ClassVar[str] = "frame"
    needs: ClassVar[tuple[str, ...]] = ("time", "center", "orientation", "le_offset")
    """Variables a trajectory must have for this analysis."""
    params: ClassVar[dict[str, Parameter]] = {}
    """The declarations by name (built from ``parameters``)."""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.params = {p.name: p for p in cls.parameters}
        if len(cls.params) != len(cls.parameters):
            raise TypeError(f"{cls.__name__} declares a parameter twice")
        for low, high, _ in cls.ordered:
            if low not in cls.params or high not in cls.params:
                raise TypeError(f"{cls.__name__}.ordered names an undeclared parameter ({low!r}, {high!r})")

    def __init__(self, **params):
        self.values: dict[str, Any] = self.validate(params)
        self.dataset: xr.Dataset | None = None

    @classmethod
    def validate(cls, params: dict) -> dict:
        """The full parameter set: defaults overridden by ``params``; unknown keys and bad values raise."""
        unknown = sorted(set(params) - set(cls.params))
        if unknown:
            raise AnalysisError(unknown[0], f"not a parameter of analysis '{cls.name}'; allowed: {sorted(cls.params)}")
        out = {k: p.coerce(params.get(k, p.default)) for k, p in cls.params.items()}
        for low, high, strict in cls.ordered:
            a, b = out[low], out[high]
            if a is not None and b is not None and (a >= b if strict else a > b):
                raise AnalysisError(high, f"must be {'above' if strict else 'at least'} '{low}' = {a:g}, got {b:g}")
        return out

    # -- compute --
    def compute(self, *sources, allow_partial: bool = False) -> "Analysis":
        """Analyse ``sources`` (paths, or opened ``Trajectory`` objects, e.g. from ``trajectory_from_arrays``)
        and keep the result in ``self.dataset``; returns self. Paths go through the checked reader
        (``allow_partial`` admits unfinished runs' files, using their fully written frames)."""
        if not sources:
            raise AnalysisError("trajectories", "give at least one trajectory file")
        per_file, inputs = [], []
        for source in sources:
            if isinstance(source, Trajectory):
                res, meta = self._compute_checked(source), source.meta
                inputs.append(source.path)
            else:
                with open_trajectory(source, allow_partial=allow_partial, purpose=f"analysis '{self.name}'") as traj:
                    res, meta = self._compute_checked(traj), traj.meta
                inputs.append(str(source))
            for key in ("aspect_ratio", "shear_rate", "peclet", "rotational_diffusivity"):
                res[key] = ((), getattr(meta, key))
            res["input"] = ((), inputs[-1])
            per_file.append(res)
        self.dataset = self._combine(per_file, inputs)
        return self

    def _compute_checked(self, traj: Trajectory) -> xr.Dataset:
        traj.require(self.needs, f"analysis '{self.name}'")
        return self._compute(traj)

    def _compute(self, traj: Trajectory) -> xr.Dataset:
        """The result of one trajectory (MDAnalysis's _prepare + _single_frame loop)."""
        raise NotImplementedError

    def _conclude(self, stacked: xr.Dataset) -> xr.Dataset | None:
        """Results over all runs, merged into the output (None: none)."""
        return None

    def _combine(self, per_file: list[xr.Dataset], inputs: list[str]) -> xr.Dataset:
        p = self.values
        stacked = xr.concat(per_file, dim="run", data_vars="all", coords="minimal", compat="override", join="outer",
                            combine_attrs="override")  # fmt: skip
        stacked = stacked.assign_coords(run=np.arange(len(per_file)))
        attrs = dict(per_file[0].attrs)
        names = [v for v in self.summary if v in stacked]
        if names:
            self._check_blocks(stacked, inputs)
            stacked = stacked.merge(statistics.summarise(stacked, names, dim=self.time_dim, time="time",
                                                         block=p["block"], start=p["start"], end=p["end"]))  # fmt: skip
        concluded = self._conclude(stacked)
        if concluded is not None:
            stacked = stacked.merge(concluded, combine_attrs="override")
        stacked.attrs = {
            **attrs, "analysis": self.name, "description": self.description, "inputs": "\n".join(inputs),
            "n_inputs": len(inputs), "params": yaml.safe_dump(p, sort_keys=True), "program": "fiberpipe",
            "programVersion": __version__, "length_unit": "b (fiber radius)", "time_unit": "t_s of the input files",
        }  # fmt: skip
        if "phase" in stacked:
            stacked.attrs["phase"] = str(stacked["phase"].values)
            stacked.attrs["phase_reasons"] = str(stacked["phase"].attrs.get("reasons", ""))
        return _clean_attrs(stacked)

    def _check_blocks(self, stacked: xr.Dataset, inputs: list[str]) -> None:
        p = self.values
        for r, path in enumerate(inputs):
            t = stacked["time"].isel(run=r).values
            if statistics.block_edges(t, p["block"], p["start"], p["end"]).size < 2:
                t = t[np.isfinite(t)]
                span = f"{t.min():g} to {t.max():g}" if t.size else "empty"
                window = f"after t = {p['start']:g}" + ("" if p["end"] is None else f" up to t = {p['end']:g}")
                raise AnalysisError("start", f"no complete block of {p['block']:g} t_s {window} in {path} "
                                             f"(times {span}); lower 'start' or 'block'")  # fmt: skip


def frame_boxes(ds: xr.Dataset) -> np.ndarray:
    """Box sides of every frame, (frames, 3): ``frame_box`` where the file has it (linked fibers, whose box changes
    every ``box_every`` while drying, Eq. 4.6), else the file's one ``box`` for every frame."""
    n = ds.sizes["frame"]
    if "frame_box" in ds:
        return np.asarray(ds["frame_box"].values, dtype=float).reshape(n, 3)
    return np.broadcast_to(np.asarray(ds["box"].values, dtype=float), (n, 3))


class FrameAnalysis(Analysis):
    """An analysis of each frame: ``_frames`` is called on every run of consecutive analysed frames that share
    one box (so each frame is analysed in its own box), ``chunk`` frames read at a time, every ``every``-th."""

    parameters = FRAME_PARAMETERS
    ordered = WINDOW
    variables: ClassVar[tuple[str, ...]] = ("center", "orientation", "le_offset")
    """The per-frame arrays ``_frames`` gets."""

    def _frames(self, traj: Trajectory, arrays: dict, frame: np.ndarray, time: np.ndarray,
                box: np.ndarray) -> xr.Dataset:  # fmt: skip
        """The result of frames ``frame`` of ``traj`` (arrays (frames, rows, ...), their times, one box (3,))."""
        raise NotImplementedError

    def _compute(self, traj: Trajectory) -> xr.Dataset:
        boxes = frame_boxes(traj.ds)
        pieces = []
        for idx, arrays, time in traj.frames(list(self.variables), self.values["every"], self.values["chunk"]):
            b = boxes[idx]
            cuts = np.flatnonzero(np.any(b[1:] != b[:-1], axis=1)) + 1
            for part in np.split(np.arange(idx.size), cuts):
                piece = self._frames(traj, {k: v[part] for k, v in arrays.items()}, idx[part], time[part],
                                     b[part[0]])  # fmt: skip
                pieces.append(piece.assign_coords(frame=idx[part]))
        if not pieces:
            raise AnalysisError("trajectory", "the file has no frames")
        return xr.concat(pieces, dim="frame", data_vars="minimal", coords="minimal", compat="override", join="outer")


def row_half_length(meta: TrajectoryMeta) -> float:
    """The half-length l (in b) of one row of a trajectory: its aspect ratio r_p (r_ps for the segments of linked
    fibers), lengths being in the fiber radius b. Functions that need a length take ``half_length``; those that
    need the dimensionless shape (resistance functions, the fiber volume) take ``aspect_ratio``."""
    return meta.aspect_ratio


def default_cutoff(meta: TrajectoryMeta, value: float | None) -> float:
    """``value``, or the trajectory's interaction cut-off (h_cut rigid, cutoffs.normal linked) when None."""
    return meta.interaction_cutoff if value is None else value


def effective_rotational_diffusivity(meta: TrajectoryMeta, value: float | None) -> float:
    """``value``, or the trajectory's D_R* when None."""
    return meta.rotational_diffusivity if value is None else value


# ---- output attributes --------------------------------------------------------------------------------------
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
    """Attributes that netCDF can store: bools as 0/1, None as 'null', structures as YAML."""
    ds.attrs = {k: _attr_value(v) for k, v in ds.attrs.items()}
    for var in ds.variables.values():
        var.attrs = {k: _attr_value(v) for k, v in var.attrs.items()}
    return ds


# ---- arrays as a trajectory ---------------------------------------------------------------------------------
def trajectory_from_arrays(center, orientation=None, *, box, aspect_ratio: float, time=None, le_offset=0.0,
                           unwrapped_center=None, quaternion=None, frame_box=None, fiber_of_segment=None,
                           fiber_aspect_ratio: float | None = None, shear_rate: float = 0.0,
                           peclet: float = math.nan, rotational_diffusivity: float = math.nan,
                           interaction_cutoff: float | None = None, series: dict | None = None,
                           name: str = "<arrays>") -> Trajectory:  # fmt: skip
    """Frames given as arrays, as a ``Trajectory`` that every analysis computes on (like a file of the reader).

    ``center``, ``orientation``, ``unwrapped_center`` (frames, rows, 3), ``quaternion`` (frames, rows, 4),
    ``time`` (frames,) (default 0, 1, ...), ``le_offset`` scalar or (frames,), ``box`` (3,), ``frame_box``
    (frames, 3), ``fiber_of_segment`` (rows,) for linked fibers; ``series`` maps 'time', 'stress', 'stress_virial',
    ... to the in-run series (step defaults to 0, 1, ...). ``interaction_cutoff`` defaults to the scene's."""
    center = np.asarray(center, dtype=float)
    if center.ndim == 2:
        center = center[None]
    n_frames, rows = center.shape[:2]
    flexible = fiber_of_segment is not None
    frame_vars = {"center": center, "orientation": orientation, "unwrapped_center": unwrapped_center,
                  "quaternion": quaternion}  # fmt: skip
    data = {}
    for key, value in frame_vars.items():
        if value is not None:
            value = np.asarray(value, dtype=float)
            data[key] = (("frame", "fiber", "quaternion" if key == "quaternion" else "spatial"),
                         value.reshape((n_frames, rows, -1)))  # fmt: skip
    times = np.arange(n_frames, dtype=float) if time is None else np.asarray(time, dtype=float).reshape(n_frames)
    data["time"] = ("frame", times)
    data["step"] = ("frame", np.arange(n_frames))
    data["le_offset"] = ("frame", np.broadcast_to(np.asarray(le_offset, dtype=float), (n_frames,)).copy())
    data["box"] = ("spatial", np.asarray(box, dtype=float).reshape(3))
    if frame_box is not None:
        data["frame_box"] = (("frame", "spatial"), np.broadcast_to(np.asarray(frame_box, dtype=float), (n_frames, 3)))
    if flexible:
        data["fiber_of_segment"] = ("fiber", np.asarray(fiber_of_segment, dtype=int))
    for key, value in (series or {}).items():
        value = np.asarray(value)
        data[f"series_{key}"] = (("series", "stress_component")[: value.ndim], value)
    if series and "step" not in series:
        data["series_step"] = ("series", np.arange(np.asarray(series["time"]).size))
    if interaction_cutoff is None:
        interaction_cutoff = (FLEXIBLE_DEFAULTS["cutoffs"]["normal"] if flexible
                              else DEFAULTS["interaction"]["cutoff"])  # fmt: skip
    fiber = None if fiber_of_segment is None else np.asarray(fiber_of_segment, dtype=int)
    n_fibers = rows if fiber is None else int(fiber.max()) + 1
    meta = TrajectoryMeta(
        path=name, model="flexible" if flexible else "rigid", complete=True, n_frames=n_frames,
        n_frames_stored=n_frames, n_rows=rows, n_fibers=n_fibers, segments=rows // n_fibers,
        aspect_ratio=float(aspect_ratio),
        fiber_aspect_ratio=float(aspect_ratio if fiber_aspect_ratio is None else fiber_aspect_ratio),
        peclet=float(peclet), shear_rate=float(shear_rate), rotational_diffusivity=float(rotational_diffusivity),
        interaction_cutoff=float(interaction_cutoff), dt=math.nan, n_steps=None, frame_every_steps=None, replica=0,
        seed=math.nan, scene={}, fiber_of_segment=fiber,
    )  # fmt: skip
    return Trajectory(name, xr.Dataset(data), meta)
