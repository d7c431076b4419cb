"""Checkpoints and atomic small-file writes, plus the names of a run's in-progress files (docs/trajectory.md).

Everything here is written to a temporary file in the target's directory and renamed over the target with
``os.replace``, so a reader (or a resumed run) sees either the old file or the new one, never a torn one.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

_EXTRA_PREFIX = "extra."


def part_path(out_path) -> Path:
    """The trajectory being written: ``OUT.nc.part`` (renamed to ``OUT.nc`` when the run finishes)."""
    return Path(str(out_path) + ".part")


def checkpoint_path(out_path) -> Path:
    """The checkpoint beside a trajectory: ``OUT.nc.ckpt.npz``."""
    return Path(str(out_path) + ".ckpt.npz")


@contextmanager
def _atomic_file(path):
    """Yield a binary file handle whose content replaces ``path`` atomically once the block succeeds."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same directory, then rename)."""
    with _atomic_file(path) as fh:
        fh.write(data)


def save_checkpoint(path, state, *, frame_index: int, series_index: int, extra: dict | None = None) -> None:
    """Save the full engine state (any state with ``to_arrays``) with the next frame and series indices, atomically, as ``.npz``.

    ``extra`` maps names to numbers, strings or arrays (no pickled objects); they come back from
    ``load_checkpoint`` as Python scalars (0-d values) or numpy arrays.
    """
    arrays = state.to_arrays()
    arrays["frame_index"] = np.asarray(frame_index)
    arrays["series_index"] = np.asarray(series_index)
    for name, value in (extra or {}).items():
        arrays[_EXTRA_PREFIX + name] = np.asarray(value)
    with _atomic_file(path) as fh:
        np.savez(fh, **arrays)


def load_checkpoint(path, state_class) -> tuple[object, int, int, dict]:
    """Read a checkpoint written by ``save_checkpoint``: (state, frame_index, series_index, extra), the state an
    instance of ``state_class`` (its model's: fiberpipe.models.Model.load_state)."""
    with np.load(path, allow_pickle=False) as data:
        state = state_class.from_arrays(data)
        return state, int(data["frame_index"]), int(data["series_index"]), _extras(data)


def load_extra(path) -> dict:
    """Only the ``extra`` values of a checkpoint (as ``load_checkpoint`` returns them)."""
    with np.load(path, allow_pickle=False) as data:
        return _extras(data)


def _extras(data) -> dict:
    """The ``extra`` values of an open checkpoint: 0-d values as Python scalars, the rest as arrays."""
    return {key[len(_EXTRA_PREFIX):]: (data[key].item() if data[key].ndim == 0 else data[key])
            for key in data.files if key.startswith(_EXTRA_PREFIX)}
