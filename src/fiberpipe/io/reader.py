"""THE trajectory reader: every part of fiberpipe that reads a trajectory opens it here (docs/trajectory.md).

A file is checked, never trusted. ``open_trajectory`` refuses, with one ``TrajectoryError`` line naming the file:

* anything that is not a file, not netCDF, or not a fiberpipe trajectory (missing variables or attributes);
* a trajectory that is not complete (``complete`` attribute not "true": a ``.part`` of a running or killed run,
  a ``.failed.nc`` of a stopped one) unless ``allow_partial=True``, which then uses the frames that are fully on
  disk and says how many (a warning);
* a file shorter than its own header says (a truncated copy reads back as zeros otherwise): for the classic
  netCDF formats the byte layout is parsed from the header and every frame must lie inside the file;
* frame counts that disagree with the run (a complete file must end at its last step), non-increasing steps,
  and fill values or non-finite numbers in the frames it hands out.

The metadata the analyses need come back typed in ``TrajectoryMeta``: explicit attributes written by
``TrajectoryWriter`` (``rotational_diffusivity``, ``interaction_cutoff``, ``dt``, ...) where present, else inferred
from the older files' strings and scene text, so files of earlier versions stay readable.
"""
from __future__ import annotations

import math
import os
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import netCDF4
import numpy as np
import yaml

from ..physics.forces import CONTACT_CUTOFF

if TYPE_CHECKING:
    import xarray as xr

REQUIRED_VARIABLES = ("time", "center", "orientation", "box")
"""What every fiberpipe trajectory (also the oldest and the synthetic ones) has; analyses ask for more by name."""


class TrajectoryError(ValueError):
    """A trajectory file that cannot be used; the message names the file and why."""

    def __init__(self, path, message: str):
        self.path = str(path)
        super().__init__(f"{path}: {message}")


# ---- the classic netCDF byte layout (CDF-1 / CDF-2), to find truncated files --------------------------------
_NC_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 4, 6: 8}


@dataclass(frozen=True)
class _Layout:
    numrecs: int
    recsize: int
    fixed_end: int  # bytes that the non-record variables need
    records: tuple[tuple[int, int], ...]  # (begin, bytes of one record) of each record variable


def _classic_layout(path) -> _Layout | None:
    """The byte layout of a CDF-1/CDF-2 file from its header, or None for other formats (netCDF-4/HDF5)."""
    with open(path, "rb") as fh:
        head = fh.read(4)
        if len(head) < 4 or head[:3] != b"CDF" or head[3] not in (1, 2):  # a file cut inside its magic number too
            return None
        offset_size = 4 if head[3] == 1 else 8
        fh.seek(0)
        data = fh.read(min(os.path.getsize(path), 1 << 24))
    pos = 4

    def u32():
        nonlocal pos
        if pos + 4 > len(data):
            raise TrajectoryError(path, "the netCDF header is truncated")
        (v,) = struct.unpack(">I", data[pos : pos + 4])
        pos += 4
        return v

    def name():
        nonlocal pos
        n = u32()
        pos += n + (-n % 4)

    def attributes():
        nonlocal pos
        tag, count = u32(), u32()
        for _ in range(count if tag else 0):
            name()
            nc_type, n = u32(), u32()
            size = n * _NC_SIZES.get(nc_type, 1)
            pos += size + (-size % 4)

    numrecs = u32()
    tag, n_dims = u32(), u32()
    dims = []
    for _ in range(n_dims if tag else 0):
        name()
        dims.append(u32())
    attributes()
    tag, n_vars = u32(), u32()
    fixed_end, records, recsize = 0, [], 0
    for _ in range(n_vars if tag else 0):
        name()
        ids = [u32() for _ in range(u32())]
        attributes()
        nc_type, vsize = u32(), u32()
        if offset_size == 8:
            begin = (u32() << 32) | u32()
        else:
            begin = u32()
        if any(i >= len(dims) for i in ids):
            raise TrajectoryError(path, "the netCDF header is damaged (a variable names an unknown dimension)")
        shape = [dims[i] for i in ids]
        item = _NC_SIZES.get(nc_type, 1)
        if shape and shape[0] == 0:  # the record (unlimited) dimension
            nbytes = item * math.prod(shape[1:])
            records.append((begin, nbytes))
            recsize += vsize
        else:
            fixed_end = max(fixed_end, begin + item * math.prod(shape))
    if len(records) == 1:  # one record variable: records are not padded (netCDF classic format spec)
        recsize = records[0][1]
    return _Layout(numrecs=0 if numrecs == 0xFFFFFFFF else numrecs, recsize=recsize, fixed_end=fixed_end,
                   records=tuple(records))  # fmt: skip


def _frames_on_disk(path, layout: _Layout, stored: int) -> int:
    """How many of the ``stored`` frames lie completely inside the file (-1: even the fixed-size data do not).
    Files whose ``frame`` dimension is not the record dimension (xarray writes it fixed) are all or nothing."""
    size = os.path.getsize(path)
    if layout.fixed_end > size:
        return -1
    if not layout.records:
        return stored
    n = layout.numrecs
    for begin, nbytes in layout.records:
        if layout.recsize > 0:
            n = min(n, max(0, (size - begin - nbytes) // layout.recsize + 1) if size >= begin + nbytes else 0)
    return n


# ---- metadata -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrajectoryMeta:
    """Typed metadata of one trajectory file (docs/trajectory.md, "Global attributes")."""

    path: str
    model: str  # 'rigid' or 'flexible'
    complete: bool
    n_frames: int  # frames this reader hands out
    n_frames_stored: int  # frames the header lists
    n_rows: int  # rows of the fiber dimension (fibers, or segments of linked fibers)
    n_fibers: int
    segments: int
    aspect_ratio: float  # half-length / radius of one row (r_p rigid, r_ps linked)
    fiber_aspect_ratio: float
    peclet: float
    shear_rate: float
    rotational_diffusivity: float  # D_R* = D_R t_s (0 without Brownian motion, nan if unknown)
    interaction_cutoff: float  # h_cut (rigid) or cutoffs.normal (linked), in b
    dt: float  # nan if unknown
    n_steps: int | None
    frame_every_steps: int | None
    replica: int
    seed: float
    scene: dict = field(repr=False)
    fiber_of_segment: np.ndarray | None = field(default=None, repr=False)

    @property
    def flexible(self) -> bool:
        return self.model == "flexible"


def scene_config(attrs) -> dict:
    """The validated scene a file was written from (its ``scene`` attribute), {} when absent or unreadable."""
    try:
        cfg = yaml.safe_load(str(attrs.get("scene", ""))) or {}
    except yaml.YAMLError:
        cfg = {}
    return cfg if isinstance(cfg, dict) else {}


def _float(value, default=math.nan) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def _rotational_diffusivity(attrs, cfg: dict) -> float:
    """Explicit ``rotational_diffusivity``; older files: 1 for t_s = 1/D_R, 1/Pe for t_s = 1/shear rate, 0
    without Brownian motion."""
    if "rotational_diffusivity" in attrs:
        return _float(attrs["rotational_diffusivity"])
    if cfg.get("brownian", True) is False or cfg.get("model") == "flexible":
        return 0.0
    if "D_R" in str(attrs.get("time_unit", "")):
        return 1.0
    pe = _float(attrs.get("peclet"))
    return 1.0 / pe if pe > 0 else math.nan


def _interaction_cutoff(attrs, cfg: dict, flexible: bool) -> float:
    if "interaction_cutoff" in attrs:
        return _float(attrs["interaction_cutoff"])
    section = (cfg.get("cutoffs") or {}).get("normal") if flexible else (cfg.get("interaction") or {}).get("cutoff")
    return _float(section, CONTACT_CUTOFF)  # the default of every version of the scene


def _optional_int(attrs, key: str) -> int | None:
    v = _float(attrs.get(key))
    return int(v) if math.isfinite(v) else None


# ---- the reader ---------------------------------------------------------------------------------------------
def _is_fill(values: np.ndarray, fill) -> np.ndarray:
    bad = values == fill if fill is not None else np.zeros(values.shape, bool)
    if np.issubdtype(values.dtype, np.floating):
        bad |= ~np.isfinite(values)
    return bad


def _fill_value(var) -> float | int | None:
    fill = getattr(var, "_FillValue", None)
    if fill is not None:
        return None if isinstance(fill, float) and math.isnan(fill) else fill
    return netCDF4.default_fillvals.get(var.dtype.str[1:])


def _written_prefix(nc, n: int) -> int:
    """Frames (from the start) whose every per-frame variable holds no fill value, checked from the end."""
    frame_vars = [v for v in nc.variables.values() if v.dimensions[:1] == ("frame",)]
    while n > 0:
        if not any(np.any(_is_fill(np.asarray(v[n - 1]), _fill_value(v))) for v in frame_vars):
            return n
        n -= 1
    return 0


class Trajectory:
    """An opened, checked trajectory: ``meta`` (TrajectoryMeta) and ``ds``, the xarray Dataset of its usable
    frames (lazy). Close it, or use it as a context manager."""

    def __init__(self, path, ds: xr.Dataset, meta: TrajectoryMeta, fills: dict | None = None):
        self.path, self.ds, self.meta = str(path), ds, meta
        self._fills = dict(fills or {})  # variable -> its fill value (None: NaN or none)

    def require(self, names, purpose: str) -> None:
        """Refuse a file without the variables ``names`` that ``purpose`` needs."""
        missing = [n for n in names if n not in self.ds.variables]
        if missing:
            raise TrajectoryError(self.path, f"has no variable {missing[0]!r}, which {purpose} needs; variables:"
                                             f" {sorted(self.ds.data_vars)}")  # fmt: skip

    def frames(self, variables: list[str], every: int = 1, chunk: int = 100):
        """Yield ``(frame indices, {variable: array}, time)`` for ``chunk`` analysed frames at a time, each
        array checked: a fill value or a non-finite number raises TrajectoryError naming variable and frame."""
        n = self.meta.n_frames
        self.require(list(variables) + ["time"], "reading frames")
        step = chunk * every
        for begin in range(0, n, step):
            sel = slice(begin, min(begin + step, n), every)
            idx = np.arange(n)[sel]
            sub = self.ds[list(variables) + ["time"]].isel(frame=sel)
            arrays = {v: self._checked(v, np.asarray(sub[v].values), idx) for v in variables}
            yield idx, arrays, self._checked("time", np.asarray(sub["time"].values, dtype=float), idx)

    def frame_values(self, name: str) -> np.ndarray:
        """A per-frame variable over all usable frames (``time``, ``step``, ``strain``, ...), checked."""
        self.require([name], "reading frames")
        return self._checked(name, np.asarray(self.ds[name].values), np.arange(self.meta.n_frames))

    def frame(self, index: int, variables: list[str]) -> dict[str, np.ndarray]:
        """The checked arrays of one frame (negative indices count from the last usable frame)."""
        n = self.meta.n_frames
        if not -n <= index < n:
            raise TrajectoryError(self.path, f"has {n} frames, frame {index} does not exist")
        index %= n
        self.require(variables, "reading a frame")
        return {v: self._checked(v, np.asarray(self.ds[v].isel(frame=index).values), np.array([index]), single=True)
                for v in variables}  # fmt: skip

    def _checked(self, name: str, values: np.ndarray, idx: np.ndarray, single: bool = False) -> np.ndarray:
        fill = self._fills.get(name)
        bad = _is_fill(values, fill)
        if np.any(bad):
            where = np.argwhere(bad)[0]
            frame = int(idx[0] if single else idx[where[0]])
            raise TrajectoryError(self.path, f"variable {name!r} holds a fill value or a non-finite number at frame"
                                             f" {frame}; the file is damaged or was not written by a finished run")  # fmt: skip
        return values

    def close(self) -> None:
        self.ds.close()

    def __enter__(self) -> "Trajectory":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_trajectory(path, *, allow_partial: bool = False, purpose: str = "reading") -> Trajectory:
    """Open and check a trajectory (module docstring); raises TrajectoryError with one line naming the file."""
    path = Path(path)
    if str(path) == "":
        raise TrajectoryError("''", "empty file name")
    if not path.exists():
        raise TrajectoryError(path, "file not found")
    if not path.is_file():
        raise TrajectoryError(path, "is not a regular file (a directory or a device?)")
    try:
        layout = _classic_layout(path)
    except OSError as exc:
        raise TrajectoryError(path, f"cannot be read ({exc.strerror or exc})") from None
    try:
        nc = netCDF4.Dataset(path)
    except OSError as exc:
        raise TrajectoryError(path, f"is not a netCDF file ({exc.strerror or exc})") from None
    except Exception as exc:  # netCDF4 reports format errors in several types
        raise TrajectoryError(path, f"is not a readable netCDF file ({exc})") from None
    try:
        nc.set_auto_mask(False)
        meta, fills = _check(path, nc, layout, allow_partial, purpose)
    finally:
        nc.close()
    import xarray as xr  # here, not at the top: a simulation that never reads a trajectory skips its 0.4-0.6 s import

    try:
        ds = xr.open_dataset(path, decode_times=False, mask_and_scale=False)
    except Exception as exc:
        raise TrajectoryError(path, f"is not readable by xarray ({exc})") from None
    if "frame" in ds.dims and meta.n_frames < ds.sizes["frame"]:
        ds = ds.isel(frame=slice(0, meta.n_frames))
    return Trajectory(path, ds, meta, fills)


def _check(path, nc, layout: _Layout | None, allow_partial: bool, purpose: str):
    attrs = {k: nc.getncattr(k) for k in nc.ncattrs()}
    missing = [v for v in REQUIRED_VARIABLES if v not in nc.variables]
    if missing or "aspect_ratio" not in attrs or "frame" not in nc.dimensions:
        what = f"variable {missing[0]!r}" if missing else ("the 'frame' dimension" if "aspect_ratio" in attrs else
                                                            "the 'aspect_ratio' attribute")  # fmt: skip
        raise TrajectoryError(path, f"is not a fiberpipe trajectory (no {what})")
    complete = str(attrs.get("complete", "false")).strip().lower() == "true"
    stored = len(nc.dimensions["frame"])
    n = stored
    damaged = []
    if layout is not None:
        on_disk = _frames_on_disk(path, layout, n)
        if on_disk < 0:
            raise TrajectoryError(path, f"is truncated: {os.path.getsize(path)} bytes, shorter than the"
                                        f" {layout.fixed_end} bytes its header lays out before the first frame")  # fmt: skip
        if on_disk < n:
            damaged.append(f"truncated: only {on_disk} of its {n} frames are on disk ({os.path.getsize(path)} bytes)")
            n = on_disk
    written = _written_prefix(nc, n)
    if written < n:
        damaged.append(f"frames {written} to {n - 1} are not fully written")
        n = written
    cfg = scene_config(attrs)
    step = np.asarray(nc["step"][:n]) if "step" in nc.variables else np.arange(n)
    if n > 1 and np.any(np.diff(step.astype(np.int64)) <= 0):
        first = int(np.flatnonzero(np.diff(step.astype(np.int64)) <= 0)[0]) + 1
        damaged.append(f"its step counter does not increase at frame {first}")
        n = first
    n_steps = _optional_int(attrs, "n_steps")
    if complete and not damaged and n_steps is not None and n and int(step[n - 1]) != n_steps:
        damaged.append(f"its last frame is step {int(step[n - 1])}, not the run's last step {n_steps}")
    if damaged or not complete:
        kind = "a stopped run's" if ".failed" in path.name else "an unfinished run's (.part)"
        why = "; ".join(damaged) if damaged else "'complete' is not true"
        if not allow_partial:
            head = f"is damaged ({why})" if complete else f"is not a complete trajectory ({kind} file: {why})"
            raise TrajectoryError(path, f"{head}; {purpose} needs a finished run's intact file; --allow-partial uses"
                                        f" its {n} fully written frames")  # fmt: skip
        what = "damaged" if complete else f"partial ({kind} file)"
        last = f", up to step {int(step[n - 1])}" if n else ""
        warnings.warn(f"{path} is {what}: {why}; using {n} of its {stored} frames{last}", stacklevel=3)
    if n == 0:
        raise TrajectoryError(path, "has no written frames")
    flexible = str(attrs.get("model", cfg.get("model", "rigid"))) == "flexible"
    segments = int(_float(attrs.get("segments"), 1)) if flexible else 1
    rows = len(nc.dimensions["fiber"]) if "fiber" in nc.dimensions else nc["center"].shape[1]
    fiber = np.asarray(nc["fiber_of_segment"][:], dtype=int) if flexible and "fiber_of_segment" in nc.variables else None
    fills = {name: _fill_value(var) for name, var in nc.variables.items()}
    meta = TrajectoryMeta(
        path=str(path), model="flexible" if flexible else "rigid", complete=complete, n_frames=n,
        n_frames_stored=stored, n_rows=rows, n_fibers=int(_float(attrs.get("n_fibers"), rows // segments)),
        segments=segments, aspect_ratio=_float(attrs["aspect_ratio"]),
        fiber_aspect_ratio=_float(attrs.get("fiber_aspect_ratio", attrs["aspect_ratio"])),
        peclet=_float(attrs.get("peclet")), shear_rate=_float(attrs.get("shear_rate"), 0.0),
        rotational_diffusivity=_rotational_diffusivity(attrs, cfg),
        interaction_cutoff=_interaction_cutoff(attrs, cfg, flexible), dt=_float(attrs.get("dt", cfg.get("dt"))),
        n_steps=n_steps, frame_every_steps=_optional_int(attrs, "frame_every_steps"),
        replica=int(_float(attrs.get("replica"), 0)), seed=_float(attrs.get("seed")), scene=cfg, fiber_of_segment=fiber,
    )  # fmt: skip
    if not math.isfinite(meta.aspect_ratio) or meta.aspect_ratio <= 0:
        raise TrajectoryError(path, f"has an invalid 'aspect_ratio' attribute {attrs['aspect_ratio']!r}")
    return meta, fills
