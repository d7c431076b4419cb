"""Run a scene to its end: frames, in-run series, checkpoints, resume and blow-up handling.

Frames are written every ``output.every`` (steps 0, k, 2k, ...), series entries every ``output.series_every``
steps, and a checkpoint of the full state after every frame. Backend-agnostic: it talks to a backend only
through ``advance``, ``observe`` and ``state`` (see fiberpipe.backends).
"""
from __future__ import annotations

import contextlib
import errno
import logging
import re
import signal
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable


import numpy as np

from .engine.errors import BlowUp, ReplicasStopped, RunStopped
from .engine.state import ArrayState
from .io import checkpoint as ckpt
from .io.reader import TrajectoryError, open_trajectory
from .io.trajectory import TrajectoryWriter, replica_paths
from .models import backend_for, initial_state, model_of
from .physics import quaternion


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

    def log_line(self, n_fibers: int, replicas: int) -> str:
        """The last line of ``fiberpipe simulate`` (what :func:`parse_log_line` reads back, e.g. for the cost model's
        check against the runs, ``workflow/scripts/plan_cost.py --measured``)."""
        return (f"fiberpipe: {self.steps} steps of {n_fibers} fibers x {replicas} replica(s) in {self.wall_seconds:.1f} s"
                f" ({self.fiber_steps_per_second:,.0f} fiber-steps/s, {self.pair_builds} neighbour-list builds, backend"
                f" {self.backend}) -> " + ", ".join(str(p) for p in self.outputs))


_LOG_LINE = re.compile(r"^fiberpipe: (\d+) steps of (\d+) fibers x (\d+) replica\(s\) in ([0-9.]+) s \(.*?(\d+) neighbour-list"
                       r" builds, backend (\w*)\)", re.MULTILINE)


def parse_log_line(text: str) -> dict | None:
    """The run of a ``fiberpipe simulate`` log (its :meth:`RunSummary.log_line`): steps, n_fibers, replicas,
    wall_seconds (the stepping, frames and records included, start-up not), pair_builds, backend; None where the log
    has no such line (a run that stopped or is still going). A resumed run's line counts its own steps only."""
    found = _LOG_LINE.findall(text)
    if not found:
        return None
    steps, n, r, seconds, builds, backend = found[-1]
    return {"steps": int(steps), "n_fibers": int(n), "replicas": int(r), "wall_seconds": float(seconds),
            "pair_builds": int(builds), "backend": backend}


def _write_frame(writers, state: ArrayState, index: int, dt: float) -> None:
    p = quaternion.axis(state.quaternion)
    for r, w in enumerate(writers):
        w.write_frame(
            index, step=state.step, time=state.step * dt, center=state.position[r],
            unwrapped_center=state.unwrapped_position[r], orientation=p[r], quaternion=state.quaternion[r],
            strain=float(state.strain[r]), le_offset=float(state.le_offset[r]), box=state.box[r])


def _write_series(writers, records, every: int) -> None:
    """Each replica's records, in runs of consecutive series entries, one write a run and variable."""
    runs: dict[int, list] = {}
    for rec in records:
        index, run = rec.step // every, runs.setdefault(rec.replica, [])
        if run and run[-1][0] + len(run[-1][1]) == index:
            run[-1][1].append(rec.as_kwargs())
        else:
            run.append((index, [rec.as_kwargs()]))
    for replica, run in runs.items():
        for first, entries in run:
            writers[replica].write_series_entries(first, entries)


def _resume_state(scene, paths, checkpoint_file, select: int | None = None):
    """The checkpointed state (without its replica ``select`` where given: one that stopped), after checking the
    checkpoint and that every ``.part`` holds the frames up to it (io/reader.py); a damaged one is refused with what
    to do instead (ValueError: an input error)."""
    try:
        state, frame_index, series_index, _ = model_of(scene).load_state(checkpoint_file)
        if select is not None:
            state = state.select([r for r in range(state.n_replicas) if r != select])
    except Exception as exc:  # a torn or foreign .npz fails in zipfile, numpy or the state's own checks
        raise ValueError(f"checkpoint {checkpoint_file} is damaged ({type(exc).__name__}: {exc}); --overwrite starts"
                         f" the run again") from None  # fmt: skip
    if state.n_replicas != scene.replicas or state.step > scene.n_steps:
        raise ValueError(f"checkpoint {checkpoint_file} (step {state.step}, {state.n_replicas} replicas) does not belong"
                         f" to this scene; --overwrite starts the run again")  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a .part is partial by definition
        for p in paths:
            try:
                with open_trajectory(ckpt.part_path(p), allow_partial=True, purpose="--resume") as traj:
                    have = traj.meta.n_frames
            except TrajectoryError as exc:
                raise ValueError(f"cannot resume: {exc}; --overwrite starts the run again") from None
            if have < frame_index:  # frames before the checkpoint's must be on disk (its own is rewritten)
                raise ValueError(f"cannot resume: {ckpt.part_path(p)} holds {have} intact frames, the checkpoint needs"
                                 f" {frame_index}; --overwrite starts the run again")  # fmt: skip
    return state


class _StopSignals:
    """While active, SIGTERM and SIGINT only set ``received`` (the run loop then stops at the next safe point)."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self):
        self.received = None
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.received = signal.Signals(signum).name

    def __exit__(self, *exc):
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


_log = logging.getLogger("fiberpipe")

POLL_SECONDS = 2.0
"""Longest wall time between two checks for a stop signal (the backend advances in pieces of about this)."""
FIRST_PIECE_STEPS = 100
"""Steps of the first piece, before the rate is known."""

_DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def _disk_full(exc: BaseException) -> bool:
    if isinstance(exc, OSError) and exc.errno in _DISK_FULL:
        return True
    text = str(exc)
    return isinstance(exc, (OSError, RuntimeError)) and ("No space left" in text or "Disk quota" in text)


def run(scene, out: str | Path, *, resume: bool = False, progress: Callable[[int, int], None] | None = None) -> RunSummary:
    """Simulate ``scene`` into ``out`` (one file per replica). Raises BlowUp after saving the last good frame,
    RunStopped after a stop signal (final checkpoint written) or a full disk (last checkpoint kept).

    In a batch of independent runs (a list of seeds) a blow-up stops only its replica: its last good frame is
    saved in its ``.failed`` file, the others go on from the last checkpoint without it (each replica is the run
    of its own seed, so theirs do not change) and finish; then BlowUp names every replica that stopped."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = replica_paths(out, scene.replicas)
    checkpoint_file = ckpt.checkpoint_path(out)
    writers: list[TrajectoryWriter] = []
    backend = None
    saved = {"step": None}
    active = list(range(scene.replicas))  # the replicas still running (those of ``writers`` and the backend)
    stopped: list[str] = []  # the replicas that stopped, each its diagnosis

    def checkpoint(st):
        extra = {"active": np.asarray(active), "stopped": "\n".join(stopped)} if stopped else None
        ckpt.save_checkpoint(checkpoint_file, st, frame_index=-(-st.step // k), series_index=st.step // every, extra=extra)
        saved["step"] = st.step

    k, n_steps, every = scene.frame_every_steps, scene.n_steps, scene.series_every_steps
    stop = _StopSignals()
    with contextlib.ExitStack() as handlers:
        try:
            if resume and checkpoint_file.exists():  # replicas that stopped before the checkpoint stay stopped
                active, stopped = _checkpointed_replicas(checkpoint_file, scene.replicas)
            resuming = resume and checkpoint_file.exists() and all(ckpt.part_path(paths[i]).exists() for i in active)
            if not resuming:
                active, stopped = list(range(scene.replicas)), []
            running = _running(scene, active)
            state = _resume_state(running, [paths[i] for i in active], checkpoint_file) if resuming else initial_state(scene)
            backend = backend_for(running, state)  # before any file is written: a backend that cannot start leaves none
            if resuming:
                saved["step"] = state.step
                writers = [TrajectoryWriter(paths[i], scene, i, resume=True) for i in active]
            else:
                writers = [TrajectoryWriter(p, scene, r) for r, p in enumerate(paths)]
                _write_frame(writers, state, 0, scene.dt)
                checkpoint(state)
            handlers.enter_context(stop)  # from here a signal stops at a safe point (before: nothing to keep)
            start_step = state.step
            t0 = time.perf_counter()
            piece = max(1, min(k, FIRST_PIECE_STEPS))
            step = state.step  # advance(t) ends at step t; backend.state (a device copy on the GPU) is read per frame
            while step < n_steps:
                try:
                    target = min(n_steps, (step // k + 1) * k)
                    while step < target:
                        t_piece = time.perf_counter()
                        step = min(target, step + piece)
                        _write_series(writers, backend.advance(step), every)
                        if stop.received and step < target:  # mid-frame: checkpoint where it is
                            checkpoint(backend.state)
                            raise RunStopped(f"stopped by {stop.received} at step {saved['step']}")
                        elapsed = time.perf_counter() - t_piece
                        piece = max(1, int(piece * min(4.0, POLL_SECONDS / max(elapsed, 1e-6))))
                except BlowUp as exc:
                    if len(active) < 2 or not scene.replica_seeds:
                        raise
                    # the replica stops; the others go on from the last checkpoint (their runs do not depend on it)
                    r, good = exc.replica, exc.last_good if exc.last_good is not None else backend.state
                    kept_in = _save_failed(good, r, writers[r], paths[active[r]], k, scene.dt)
                    stopped.append(f"replica {active[r]} (seed {scene.replica_seeds[active[r]]}): "
                                   f"{_renamed(exc.args[0], active[r])}; the last good frame (step {good.step}) is saved"
                                   f" in {kept_in}")
                    _log.warning("%s; the other %d replicas go on from step %s", stopped[-1], len(active) - 1, saved["step"])
                    del writers[r], active[r]
                    running = _running(scene, active)
                    state = _resume_state(running, [paths[i] for i in active], checkpoint_file, select=r)
                    backend = backend_for(running, state)
                    checkpoint(state)
                    step = state.step
                    continue
                st = backend.state
                _write_frame(writers, st, -(-st.step // k), scene.dt)
                checkpoint(st)
                if progress:
                    progress(st.step, n_steps)
                if stop.received and st.step < n_steps:  # at a frame: its frame and checkpoint are written
                    raise RunStopped(f"stopped by {stop.received} at step {saved['step']}")
            if n_steps % every == 0:
                _write_series(writers, backend.observe(), every)
        except BlowUp as exc:
            if backend is None:  # the start failed (the initial configuration): nothing was written
                raise
            good = exc.last_good if exc.last_good is not None else backend.state
            failed = [_save_failed(good, r, w, paths[i], k, scene.dt) for r, (w, i) in enumerate(zip(writers, active))]
            what = _renamed(exc.args[0], active[exc.replica]) if 0 <= exc.replica < len(active) else exc.args[0]
            exc.args = ("; ".join(stopped + [f"{what}; the last good frame (step {good.step}) is saved in"
                                             f" {', '.join(map(str, failed))}"]),)
            raise
        except BaseException as exc:
            _close_quietly(writers)
            kept = (f"the checkpoint of step {saved['step']} ({checkpoint_file}) and the frames up to it in"
                    f" {ckpt.part_path(paths[active[0]] if active else paths[0])}{' ...' if len(active) > 1 else ''} are"
                    f" kept; continue with --resume")  # fmt: skip
            if isinstance(exc, RunStopped):
                raise RunStopped(f"{exc}: {kept}") from None
            if _disk_full(exc) and saved["step"] is not None:
                where = getattr(exc, "filename", None) or out.parent
                raise RunStopped(f"no space left on the device of {where} (at step {_step_of(backend)}): {kept}"
                                 f" after freeing space") from None  # fmt: skip
            if _disk_full(exc):
                raise RunStopped(f"no space left on the device of {out.parent} before the first checkpoint; nothing"
                                 f" to keep, free space and run again") from None  # fmt: skip
            raise
    wall = time.perf_counter() - t0
    for w in writers:
        w.finalize()
    checkpoint_file.unlink(missing_ok=True)
    if stopped:
        raise ReplicasStopped(stopped, [paths[i] for i in active])
    steps = n_steps - start_step
    return RunSummary(steps, steps * scene.n_fibers * scene.replicas, wall, getattr(backend, "pair_builds", 0), paths,
                      getattr(backend, "name", scene.backend))


def _renamed(message: str, replica: int) -> str:
    """A backend's diagnosis with the replica named by its index in the whole scene (a scene without stopped replicas
    counts only those still running: engine/errors.check_replica writes '(replica r')."""
    return re.sub(r"\(replica \d+", f"(replica {replica}", message, count=1)


def _running(scene, active: list[int]):
    """The scene of the replicas still running (``scene`` itself while all are)."""
    return scene if len(active) == scene.replicas else scene.subset(active)


def _save_failed(good: ArrayState, r: int, writer, path: Path, k: int, dt: float) -> Path:
    """Replica r's last good frame (of the state ``good``) written where it is not on disk yet, its file closed and
    kept as ``NAME.failed.nc`` (an earlier failure's file is kept too); returns that name."""
    if good.step % k:  # frames at multiples of k are on disk already
        _write_frame([writer], good.select([r]), good.step // k + 1, dt)
    writer.close()
    target = _unused(path.with_name(path.stem + ".failed" + path.suffix))
    ckpt.part_path(path).replace(target)
    return target


def _checkpointed_replicas(checkpoint_file: Path, replicas: int) -> tuple[list[int], list[str]]:
    """The replicas a checkpoint goes on with and the diagnoses of those that stopped before it (all and none where
    it names none; a damaged checkpoint is reported by _resume_state)."""
    try:
        extra = ckpt.load_extra(checkpoint_file)
    except Exception:
        return list(range(replicas)), []
    if "active" not in extra:
        return list(range(replicas)), []
    return [int(i) for i in np.atleast_1d(extra["active"])], [line for line in str(extra.get("stopped", "")).split("\n") if line]


def _unused(path: Path) -> Path:
    """``path``, or ``NAME.1.SUFFIX``, ``NAME.2.SUFFIX``, ... if it exists (an earlier failure's file is kept)."""
    k, candidate = 0, path
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.stem}.{k}{path.suffix}")
    return candidate


def _step_of(backend) -> str:
    """The step a failed run had reached, for its message ('?' before the backend existed)."""
    try:
        return str(backend.state.step) if backend is not None else "?"
    except Exception:
        return "?"


def _close_quietly(writers) -> None:
    for w in writers:
        try:
            w.close()
        except Exception:  # closing a file on a full disk may fail again; the checkpoint is what matters
            pass
