"""Run a scene to its end: frames, in-run series, checkpoints, resume and blow-up handling.

Frames are written every ``output.every`` (steps 0, k, 2k, ...), series entries every ``output.series_every``
steps, and a checkpoint of the full state after every frame. Backend-agnostic: it talks to a backend only
through ``advance``, ``observe`` and ``state`` (see fiberpipe.backends).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable


from ..backends import backend_for
from ..io import checkpoint as ckpt
from ..io.trajectory import TrajectoryWriter, replica_paths
from ..physics import quaternion
from .errors import BlowUp
from .initial import initial_state
from .state import State


@dataclass
class RunSummary:
    steps: int
    fiber_steps: int
    wall_seconds: float
    pair_builds: int
    outputs: list[Path]
    backend: str = ""  # the backend that ran (``auto`` resolved)

    @property
    def fiber_steps_per_second(self) -> float:
        return self.fiber_steps / max(self.wall_seconds, 1e-12)


def _write_frame(writers, state: State, index: int, dt: float) -> None:
    p = quaternion.axis(state.quaternion)
    for r, w in enumerate(writers):
        w.write_frame(
            index, step=state.step, time=state.step * dt, center=state.position[r],
            unwrapped_center=state.unwrapped_position[r], orientation=p[r], quaternion=state.quaternion[r],
            strain=float(state.strain[r]), le_offset=float(state.le_offset[r]), box=state.box[r])


def _write_series(writers, records, every: int) -> None:
    for rec in records:
        writers[rec.replica].write_series(rec.step // every, **rec.as_kwargs())


def run(scene, out: str | Path, *, resume: bool = False, progress: Callable[[int, int], None] | None = None) -> RunSummary:
    """Simulate ``scene`` into ``out`` (one file per replica). Raises BlowUp after saving the last good frame."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = replica_paths(out, scene.replicas)
    checkpoint_file = ckpt.checkpoint_path(out)
    if resume and checkpoint_file.exists() and all(ckpt.part_path(p).exists() for p in paths):
        state, _, _, _ = ckpt.load_checkpoint(checkpoint_file)
        if getattr(scene, "model", "rigid") == "flexible":  # linked fibres keep more state (engine/flexible.py)
            from .flexible import FlexibleState

            state = FlexibleState.from_checkpoint(checkpoint_file)
        writers = [TrajectoryWriter(p, scene, r, resume=True) for r, p in enumerate(paths)]
    else:
        state = initial_state(scene)
        writers = [TrajectoryWriter(p, scene, r) for r, p in enumerate(paths)]
        _write_frame(writers, state, 0, scene.dt)
        ckpt.save_checkpoint(checkpoint_file, state, frame_index=0, series_index=0)
    backend = backend_for(scene, state)
    k, n_steps, every = scene.frame_every_steps, scene.n_steps, scene.series_every_steps
    start_step = state.step
    t0 = time.perf_counter()
    try:
        while backend.state.step < n_steps:
            target = min(n_steps, (backend.state.step // k + 1) * k)
            _write_series(writers, backend.advance(target), every)
            st = backend.state
            _write_frame(writers, st, -(-st.step // k), scene.dt)
            ckpt.save_checkpoint(checkpoint_file, st, frame_index=-(-st.step // k), series_index=st.step // every)
            if progress:
                progress(st.step, n_steps)
        if n_steps % every == 0:
            _write_series(writers, backend.observe(), every)
    except BlowUp as exc:
        good = exc.last_good if exc.last_good is not None else backend.state
        if good.step % k:  # frames at multiples of k are on disk already
            _write_frame(writers, good, good.step // k + 1, scene.dt)
        failed = []
        for w, p in zip(writers, paths):
            w.close()
            target = p.with_name(p.stem + ".failed" + p.suffix)
            ckpt.part_path(p).replace(target)
            failed.append(target)
        exc.args = (exc.args[0] + f"; the last good frame (step {good.step}) is saved in {', '.join(map(str, failed))}",)
        raise
    except BaseException:
        for w in writers:
            w.close()
        raise
    wall = time.perf_counter() - t0
    for w in writers:
        w.finalize()
    checkpoint_file.unlink(missing_ok=True)
    steps = n_steps - start_step
    return RunSummary(steps, steps * scene.n_fibers * scene.replicas, wall, getattr(backend, "pair_builds", 0), paths,
                      getattr(backend, "name", scene.backend))
