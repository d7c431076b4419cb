"""Per-replica netCDF trajectories in the AMBER NetCDF convention 1.0 with fiberpipe extras (docs/trajectory.md).

A run writes ``OUT.nc.part`` through ``TrajectoryWriter`` and only ``finalize`` renames it to ``OUT.nc``.
The 64-bit-offset format (CDF-2) has no 64-bit integers, so the step counters are stored as int32 (runs of
more than 2^31 - 1 steps are refused) and the seed attribute as a double (exact for every 32-bit seed).
"""
from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import netCDF4
import numpy as np
import yaml

from .. import __version__
from ..space import cell_matrix
from .checkpoint import part_path
from .reader import open_trajectory

if TYPE_CHECKING:  # the writer needs no xarray (its import is 0.4-0.6 s of every simulate job)
    import xarray as xr

FORMAT = "NETCDF3_64BIT_OFFSET"
STRESS_COMPONENTS = ("xx", "xy", "xz", "yy", "yz", "zz")
SERIES_FIELDS = ("step", "time", "stress", "stress_virial", "stress_stresslet", "stress_brownian", "order_S", "max_overlap", "contacts")
"""The entries of every series record (TrajectoryWriter.write_series_entries)."""

# name: (netCDF type, dimensions, AMBER units or None)
_VARIABLES = {
    "spatial": ("S1", ("spatial",), None),
    "cell_spatial": ("S1", ("cell_spatial",), None),
    "cell_angular": ("S1", ("cell_angular", "label"), None),
    "time": ("f8", ("frame",), "picosecond"),
    "coordinates": ("f4", ("frame", "atom", "spatial"), "angstrom"),
    "cell_lengths": ("f8", ("frame", "cell_spatial"), "angstrom"),
    "cell_angles": ("f8", ("frame", "cell_angular"), "degree"),
    "center": ("f8", ("frame", "fiber", "spatial"), None),
    "unwrapped_center": ("f8", ("frame", "fiber", "spatial"), None),
    "orientation": ("f8", ("frame", "fiber", "spatial"), None),
    "quaternion": ("f8", ("frame", "fiber", "quaternion"), None),
    "step": ("i4", ("frame",), None),
    "strain": ("f8", ("frame",), None),
    "le_offset": ("f8", ("frame",), None),
    "box": ("f8", ("spatial",), None),
    "series_step": ("i4", ("series",), None),
    "series_time": ("f8", ("series",), None),
    "series_stress": ("f8", ("series", "stress_component"), None),
    "series_stress_virial": ("f8", ("series", "stress_component"), None),
    "series_stress_stresslet": ("f8", ("series", "stress_component"), None),
    "series_stress_brownian": ("f8", ("series", "stress_component"), None),
    "series_order_S": ("f8", ("series",), None),
    "series_max_overlap": ("f8", ("series",), None),
    "series_contacts": ("i4", ("series",), None),
}
# written only for the flexible (linked-spherocylinder) model, whose ``fiber`` dimension holds segments
_FLEXIBLE_VARIABLES = {
    "fiber_of_segment": ("i4", ("fiber",), None),
    "frame_box": ("f8", ("frame", "spatial"), None),
    "series_elastic_energy": ("f8", ("series",), None),
    "series_friction_contacts": ("i4", ("series",), None),
    "series_volume_fraction": ("f8", ("series",), None),
    "series_shear_rate": ("f8", ("series",), None),
    "series_overlaps": ("i4", ("series",), None),
    "series_capped_overlaps": ("i4", ("series",), None),
}


def replica_paths(out_path, n_replicas: int) -> list[Path]:
    """Output file per replica: ``[OUT.nc]`` for one replica, else ``OUT_r000.nc``, ``OUT_r001.nc``, ..."""
    out = Path(out_path)
    if n_replicas == 1:
        return [out]
    return [out.with_name(f"{out.stem}_r{r:03d}{out.suffix}") for r in range(n_replicas)]


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    """Angle between two vectors in degrees."""
    cos = np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _check_shape(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    if value.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (one replica), got {value.shape}")
    return value


class TrajectoryWriter:
    """Writes one replica's trajectory and time series to ``path + ".part"``.

    ``resume=True`` re-opens an existing ``.part`` (checking that it belongs to the same scene and replica) so
    that frames and series entries can be rewritten from a checkpoint on. As a context manager the file is
    closed on exit but never finalized: call ``finalize()`` explicitly once the run has finished.
    """

    def __init__(self, path, scene, replica: int, resume: bool = False):
        self.path = Path(path)
        self.part = part_path(path)
        self.flexible = scene.model == "flexible"  # the file layout of docs/trajectory.md, "Flexible fibers"
        self.segments = int(getattr(scene, "segments", 1))  # the fiber dimension holds n_fibers x segments rows
        self.half_length = getattr(scene, "segment_half_length", scene.half_length)
        self.n_fibers = scene.n_fibers * self.segments
        self.n_series = scene.n_steps // scene.series_every_steps + 1
        scene_yaml = yaml.safe_dump(scene.replica_config(replica))  # a batch member's own scene
        if scene.n_steps > np.iinfo(np.int32).max:
            raise ValueError(f"{scene.n_steps} steps exceed the int32 step counter of the {FORMAT} format")
        if resume:
            self._ds = netCDF4.Dataset(self.part, "a")
            if self._ds.getncattr("scene") != scene_yaml or int(self._ds.getncattr("replica")) != replica:
                self._ds.close()
                raise ValueError(f"{self.part} was written for another scene or replica; cannot resume it")
            # a file of an earlier version lacks the series added since: their entries so far read "not written"
            self._add_variables({k: v for k, v in self._layout().items() if k not in self._ds.variables})
        else:
            self._ds = netCDF4.Dataset(self.part, "w", format=FORMAT)
            self._create(scene, replica, scene_yaml)
        self._ds.set_auto_mask(False)

    def _layout(self) -> dict:
        return {**_VARIABLES, **(_FLEXIBLE_VARIABLES if self.flexible else {})}

    def _add_variables(self, variables: dict) -> None:
        for name, (dtype, dims, units) in variables.items():
            var = self._ds.createVariable(name, dtype, dims)
            if units:
                var.units = units
            if dims[0] == "series":
                var[:] = -1 if dtype == "i4" else np.nan  # "not written yet"

    def _create(self, scene, replica: int, scene_yaml: str) -> None:
        ds = self._ds
        sizes = {
            "frame": None, "spatial": 3, "atom": 2 * self.n_fibers, "fiber": self.n_fibers,
            "cell_spatial": 3, "cell_angular": 3, "label": 5, "quaternion": 4,
            "series": self.n_series, "stress_component": len(STRESS_COMPONENTS),
        }  # fmt: skip
        for name, size in sizes.items():
            ds.createDimension(name, size)
        self._add_variables(self._layout())
        ds["spatial"][:] = np.array(list("xyz"), "S1")
        ds["cell_spatial"][:] = np.array(list("abc"), "S1")
        ds["cell_angular"][:] = netCDF4.stringtochar(np.array(["alpha", "beta", "gamma"], "S5"))
        title = scene.config.get("title") or (
            f"fiberpipe rigid fibers: N={scene.n_fibers}, r_p={scene.aspect_ratio:g}, "
            f"Pe={scene.peclet[replica]:g}, replica {replica}"
            if not self.flexible else
            f"fiberpipe linked fibers: N={scene.n_fibers} x {self.segments} segments, r_p={scene.aspect_ratio:g}, "
            f"mu={scene.frictions[replica]:g}, A_N={scene.attractions[replica]:g}, protocol {scene.protocol.kind}, replica {replica}"
        )
        ds.setncatts({
            "Conventions": "AMBER", "ConventionVersion": "1.0", "program": "fiberpipe",
            "programVersion": __version__, "title": title, "scene": scene_yaml, "replica": np.int32(replica),
            "seed": np.float64(scene.noise_key(replica)[0]), "peclet": np.float64(scene.peclet[replica]),
            "shear_rate": np.float64(scene.shear_rates[replica]), "aspect_ratio": np.float64(scene.aspect_ratio),
            "n_fibers": np.int32(scene.n_fibers), **scene.units(), "complete": "false",
            # explicit run metadata for the reader (io/reader.py), so nothing is inferred from strings
            "model": "flexible" if self.flexible else "rigid",
            "rotational_diffusivity": np.float64(scene.rotational_diffusivities[replica]),
            "interaction_cutoff": np.float64(scene.interaction.cutoff), "dt": np.float64(scene.dt),
            "n_steps": np.int32(scene.n_steps), "frame_every_steps": np.int32(scene.frame_every_steps),
            "series_every_steps": np.int32(scene.series_every_steps),
        })  # fmt: skip
        if not self.flexible:  # docs/trajectory.md: both volume fractions; the stress and noise forms of the run
            ds.setncatts({
                "volume_fraction": np.float64(scene.volume_fraction),
                "volume_fraction_spheroid": np.float64(scene.hydrodynamic_volume_fraction),
                "stress_form": scene.stress, "noise_scheme": scene.noise, "integrator": scene.integrator,
            })  # fmt: skip
        if self.flexible:  # docs/trajectory.md, "Flexible fibers"
            ds["fiber_of_segment"][:] = np.repeat(np.arange(scene.n_fibers, dtype=np.int32), self.segments)
            ds.setncatts({
                "model": "flexible", "segments": np.int32(self.segments),
                "aspect_ratio": np.float64(scene.segment_aspect_ratio),
                "fiber_aspect_ratio": np.float64(scene.aspect_ratio),
                "segment_aspect_ratio": np.float64(scene.segment_aspect_ratio),
                "bending_constant": np.float64(scene.bending_constant),
                "twisting_constant": np.float64(scene.twisting_constant),
                "bend_angle": np.float64(scene.bend_angle), "twist_angle": np.float64(scene.twist_angle),
                "friction": np.float64(scene.frictions[replica]), "attraction": np.float64(scene.attractions[replica]),
                "protocol": scene.protocol.kind,
            })  # fmt: skip

    def write_frame(
        self, index: int, *, step: int, time: float, center, unwrapped_center, orientation, quaternion,
        strain: float, le_offset: float, box,
    ) -> None:  # fmt: skip
        """Write (or overwrite) frame ``index`` of this replica, then sync the file to disk.

        Arrays are per fiber, (N, 3) or (N, 4) for the quaternion. ``coordinates`` gets the two end points
        r -+ l p of each fiber; the cell is the sheared triclinic box a = (Lx,0,0), b = (0,Ly,0), c = (delta,0,Lz).
        """
        n = self.n_fibers
        center = _check_shape("center", center, (n, 3))
        p = _check_shape("orientation", orientation, (n, 3))
        box = _check_shape("box", box, (3,))
        ends = np.stack([center - self.half_length * p, center + self.half_length * p], axis=1).reshape(2 * n, 3)
        a, b, c = cell_matrix(box, le_offset)
        ds = self._ds
        ds["time"][index] = time
        ds["step"][index] = step
        ds["coordinates"][index] = ends.astype(np.float32)
        ds["cell_lengths"][index] = [np.linalg.norm(a), np.linalg.norm(b), np.linalg.norm(c)]
        ds["cell_angles"][index] = [_angle(b, c), _angle(a, c), _angle(a, b)]
        ds["center"][index] = center
        ds["unwrapped_center"][index] = _check_shape("unwrapped_center", unwrapped_center, (n, 3))
        ds["orientation"][index] = p
        ds["quaternion"][index] = _check_shape("quaternion", quaternion, (n, 4))
        ds["strain"][index] = strain
        ds["le_offset"][index] = le_offset
        ds["box"][:] = box
        if self.flexible:
            ds["frame_box"][index] = box
        self.sync()

    def write_series(self, index: int, **entry) -> None:
        """Write (or overwrite) series entry ``index`` (write_series_entries of one entry)."""
        self.write_series_entries(index, [entry])

    def write_series_entries(self, first: int, entries: list[dict]) -> None:
        """Write (or overwrite) the consecutive series entries ``first``, ``first + 1``, ..., one write a variable.

        Each entry holds step, time, stress, stress_virial, stress_stresslet, stress_brownian (6 components: xx, xy,
        xz, yy, yz, zz), order_S, max_overlap and contacts; a flexible trajectory's entries add the model's
        elastic_energy, friction_contacts, volume_fraction, shear_rate, overlaps and capped_overlaps. Entry ``name`` goes to ``series_<name>``.
        """
        k = len(entries)
        if not (0 <= first and first + k <= self.n_series):
            raise IndexError(f"series entries {first} .. {first + k - 1} outside [0, {self.n_series})")
        if not k:
            return
        missing = [name for name in SERIES_FIELDS if name not in entries[0]]
        if missing:
            raise TypeError(f"series entries lack {missing}")
        ds = self._ds
        for name in entries[0]:
            var = f"series_{name}"
            if var not in ds.variables:
                raise ValueError(f"this trajectory has no series variable '{var}'")
            values = [entry[name] for entry in entries]
            if name.startswith("stress"):
                values = _check_shape(var, values, (k, len(STRESS_COMPONENTS)))
            ds[var][first:first + k] = values

    def sync(self) -> None:
        """Flush everything written so far to disk."""
        self._ds.sync()

    def close(self) -> None:
        """Close the ``.part`` file without finalizing it (after a crash or an abort); safe to call twice."""
        if self._ds.isopen():
            self._ds.close()

    def finalize(self) -> None:
        """Mark the file complete, close it and rename ``OUT.nc.part`` to ``OUT.nc``."""
        self._ds.setncattr("complete", "true")
        self.close()
        os.replace(self.part, self.path)

    def __enter__(self) -> "TrajectoryWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_trajectory(path, *, allow_partial: bool = False) -> xr.Dataset:
    """Open a checked trajectory lazily with xarray (io/reader.open_trajectory; times are not decoded)."""
    return open_trajectory(path, allow_partial=allow_partial).ds


def iter_frame_chunks(path, variables: list[str], chunk: int = 100) -> Iterator[tuple[slice, dict[str, np.ndarray]]]:
    """Yield ``(frame_slice, {name: array})`` for at most ``chunk`` frames at a time of per-frame variables
    of a checked trajectory (io/reader.py)."""
    if chunk < 1:
        raise ValueError(f"chunk must be at least 1, got {chunk}")
    with open_trajectory(path) as traj:
        for name in variables:
            traj.require([name], "iter_frame_chunks")
            if traj.ds[name].dims[:1] != ("frame",):
                raise ValueError(f"variable {name!r} is not per frame (dimensions {traj.ds[name].dims})")
        for idx, arrays, _ in traj.frames(variables, chunk=chunk):
            yield slice(int(idx[0]), int(idx[-1]) + 1), arrays


def series(path) -> xr.Dataset:
    """The written time-series entries (``series_step >= 0``), loaded and indexed by ``series_time``."""
    with read_trajectory(path) as ds:
        names = [name for name in ds.data_vars if ds[name].dims[:1] == ("series",)]
        written = np.flatnonzero(ds["series_step"].values >= 0)
        out = ds[names].isel(series=written).load()
    return out.set_coords("series_time").swap_dims({"series": "series_time"})
