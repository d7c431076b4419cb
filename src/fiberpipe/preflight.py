"""Checks before any work starts: outputs that would destroy data, disk space and memory (docs/trajectory.md,
"Guarantees").

Every refusal is an ``OutputError`` or ``ResourceError`` (ValueErrors, exit code 2 on the command line) whose one
line names the path or the size and what to do instead.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from .io.checkpoint import checkpoint_path, part_path
from .io.reader import TrajectoryError, open_trajectory, scene_config

BYTES_PER_FIBER_REPLICA = 1024
"""A lower bound of the simulator's memory per fiber (or segment) and replica: the State and its
Adams-Bashforth history (~140 B), the backend's per-fiber work arrays and the neighbour pairs of a dilute
suspension. Only sizes that certainly cannot fit are refused."""


class OutputError(ValueError):
    """An output path that would destroy data or cannot be written."""

    def __init__(self, path, message: str):
        self.path = str(path)
        super().__init__(f"output {str(path)!r}: {message}")


class ResourceError(ValueError):
    """A run that cannot fit the machine (memory or disk), refused before it starts."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _existing_ancestor(path: Path) -> Path:
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    return parent


def check_output(out, *, inputs=(), overwrite: bool = False, replaceable=None) -> Path:
    """Refuse an output path that is empty, an input, a directory or device, in an unwritable directory, or an
    existing file (unless ``overwrite`` or ``replaceable(path)`` says it may be replaced). Returns the Path."""
    if out is None or str(out).strip() == "":
        raise OutputError(out or "", "empty file name; give the output file with -o FILE")
    path = Path(out)
    for source in inputs:
        if source is not None and str(source) and _same_file(path, Path(source)):
            raise OutputError(path, f"is also an input ({source}); writing it would destroy the input: choose another -o")
    if path.exists() or path.is_symlink():
        if path.is_dir():
            raise OutputError(path, "is a directory; give a file name such as DIR/out.nc")
        if not path.is_file():
            raise OutputError(path, "exists and is not a regular file (a device, pipe or socket); choose a file path")
        if not overwrite and not (replaceable is not None and replaceable(path)):
            raise OutputError(path, "exists; pass --overwrite to replace it, or choose another -o")
    directory = _existing_ancestor(path)
    if not directory.is_dir():
        raise OutputError(path, f"{directory} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".fiberpipe-write-test.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(path, f"directory {directory} is not writable ({exc.strerror or exc})") from None
    return path


def is_analysis_output(path) -> bool:
    """True for a file written by ``fiberpipe analyze`` (its attributes name the analysis): it is derived data
    that a new analysis may replace; trajectories and foreign files are never replaced without --overwrite."""
    try:
        import netCDF4

        with netCDF4.Dataset(path) as ds:
            return "analysis" in ds.ncattrs() and getattr(ds, "program", "") == "fiberpipe"
    except Exception:
        return False


def check_free_space(path, needed: int, what: str) -> None:
    """Refuse when the file system of ``path`` has less than ``needed`` bytes free."""
    directory = _existing_ancestor(Path(path))
    free = shutil.disk_usage(directory).free
    if free < needed:
        raise ResourceError(f"{what} needs about {_size(needed)} on {directory}, only {_size(free)} are free;"
                            f" free space or write elsewhere")  # fmt: skip


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1024 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1024.0
    return f"{n:.3g} PB"


def trajectory_bytes(scene) -> int:
    """Size of one replica's trajectory file (docs/trajectory.md): frames, series and the header."""
    rows = scene.n_fibers * int(getattr(scene, "segments", 1))
    frames = -(-scene.n_steps // scene.frame_every_steps) + 1
    per_frame = rows * (2 * 3 * 4 + 3 * 3 * 8 + 4 * 8) + 128
    per_series = 4 * 6 * 8 + 12 * 8
    return frames * per_frame + (scene.n_steps // scene.series_every_steps + 1) * per_series + 64 * 1024


def checkpoint_bytes(scene) -> int:
    rows = scene.n_fibers * int(getattr(scene, "segments", 1))
    return scene.replicas * rows * 24 * 8 + 4096


def available_memory() -> int | None:
    """MemAvailable of /proc/meminfo (bytes), else the physical memory, else None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(scene) -> None:
    """Refuse a scene whose fibers x replicas cannot fit the memory of this machine (estimate in the message)."""
    rows = scene.n_fibers * int(getattr(scene, "segments", 1))
    need = rows * scene.replicas * BYTES_PER_FIBER_REPLICA
    have = available_memory()
    if have is not None and need > have:
        raise ResourceError(f"config keys 'n_fibers' x 'replicas': {rows} fibers/segments x {scene.replicas} replicas"
                            f" need at least {_size(need)} of memory (~{BYTES_PER_FIBER_REPLICA} B each), this"
                            f" machine has {_size(have)} available")  # fmt: skip


def simulation_outputs_state(scene, out, *, scene_file=None, resume: bool = False, overwrite: bool = False) -> str:
    """Check the outputs of ``fiberpipe simulate`` before the run; returns 'fresh', 'resume' or 'complete'.

    Refuses (OutputError) an output that is an input, a directory or a device; an existing complete output
    without --overwrite; a partial run (its .part files or checkpoint) without --resume or --overwrite.
    'complete' means every replica's file exists and is a complete trajectory of this scene and --resume was
    given: there is nothing to do.
    """
    from .io.trajectory import replica_paths

    if resume and overwrite:
        raise OutputError(out, "--resume and --overwrite contradict each other; give one")
    out = check_output(out, inputs=[scene_file], overwrite=True)
    init = getattr(scene, "init", "")
    inputs = [scene_file] + ([init] if isinstance(init, str) and init.endswith(".nc") else [])
    finals = replica_paths(out, scene.replicas)
    ckpt = checkpoint_path(out)
    for p in finals + [part_path(p) for p in finals] + [ckpt]:
        check_output(p, inputs=inputs, overwrite=True)
    partial = [p for p in [part_path(p) for p in finals] + [ckpt] if p.exists()]
    existing = [p for p in finals if p.exists()]
    if existing and not overwrite:
        if not all(_complete_of_scene(p, scene) for p in finals):
            raise OutputError(existing[0], "exists and is not a complete trajectory of this scene; pass --overwrite"
                                           " to replace it, or choose another -o")  # fmt: skip
        if not resume:
            raise OutputError(existing[0], "exists and is a complete trajectory of this scene; --resume says so and"
                                           " exits, --overwrite runs it again (the old file stays until the new one is"
                                           " complete)")  # fmt: skip
        if not partial:
            return "complete"
        # else: an --overwrite run of this output was stopped; --resume continues it (it replaces the old files
        # only when it is complete)
    if partial and not (resume or overwrite):
        raise OutputError(partial[0], "a partial run of this output exists (its .part files and checkpoint);"
                                      " --resume continues it, --overwrite discards it and starts again")  # fmt: skip
    need = scene.replicas * trajectory_bytes(scene) + 2 * checkpoint_bytes(scene)
    if resume:
        need -= sum(part_path(p).stat().st_size for p in finals if part_path(p).exists())
    check_free_space(out, max(need, 0), f"the run ({scene.replicas} trajectory file(s) and checkpoints)")
    return "resume" if resume and partial else "fresh"


def _complete_of_scene(path, scene) -> bool:
    import yaml

    try:
        with open_trajectory(path) as traj:
            return scene_config(traj.ds.attrs) == yaml.safe_load(yaml.safe_dump(scene.config))
    except TrajectoryError:
        return False
