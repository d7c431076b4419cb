"""Errors that stop a run with a diagnostic."""
from __future__ import annotations

import numpy as np


class BlowUp(RuntimeError):
    """The integration failed (NaN or runaway overlap). ``last_good`` is the State of the step before."""

    REASONS = ("nan", "overlap", "orientation", "unspecified")

    def __init__(self, message: str, *, step: int, replica: int, fibers: tuple[int, ...], last_good, reason: str = "unspecified"):
        super().__init__(message)
        self.reason = reason
        self.step = step
        self.replica = replica
        self.fibers = fibers
        self.last_good = last_good


class ReplicasStopped(BlowUp):
    """Replicas of a batch of independent runs blew up, each saved as its ``.failed`` file, and the others finished
    (fiberpipe.simulation.run). ``stopped``: each stopped replica's diagnosis; ``finished``: the complete files.
    ``step`` and ``replica`` are -1 (there may be several: see ``stopped``)."""

    def __init__(self, stopped: list[str], finished: list):
        super().__init__(f"{'; '.join(stopped)}; the other replicas finished: {', '.join(map(str, finished))}", step=-1,
                         replica=-1, fibers=(), last_good=None)
        self.stopped = stopped
        self.finished = finished


class RunStopped(RuntimeError):
    """The run was stopped from outside (a signal, a full disk); its checkpoint and written frames are kept."""


def check_replica(scene, state, r: int, min_gap: float, worst_pair, last_good, *, initial: bool = False,
                  rates=None, segments: int = 1) -> None:
    """Raise the BlowUp of replica ``r`` of ``state`` if it has one (every backend's one check, same order, same
    text): non-finite positions or orientations (or ``rates``, the velocities, where given) first, then an overlap
    ``min_gap`` beyond ``-scene.max_overlap`` of the pair ``worst_pair``. With ``segments`` > 1 the rows are the
    segments of linked fibers: the message names the segments and their fibers."""
    finite = np.all(np.isfinite(state.position[r]), axis=1) & np.all(np.isfinite(state.quaternion[r]), axis=1)
    if rates is not None:
        finite &= np.all(np.isfinite(rates), axis=1)
    if not np.all(finite):
        bad = tuple(np.unique(np.nonzero(~finite)[0] // segments)[:10].tolist())
        what = "positions, orientations or velocities" if rates is not None else "positions or orientations"
        raise BlowUp(f"non-finite {what} at step {state.step} (replica {r}, fibers {bad}); the time step"
                     f" dt = {scene.dt} is probably too large", step=state.step, replica=r, fibers=bad,
                     last_good=last_good, reason="nan")
    if min_gap < -scene.max_overlap:
        when = "the initial configuration" if initial else f"step {state.step}"
        fibers = tuple(int(k) // segments for k in worst_pair)
        who = f"segments {tuple(worst_pair)} (fibers {fibers})" if segments > 1 else f"fibers {tuple(worst_pair)}"
        it = scene.interaction
        raise BlowUp(f"runaway overlap at {when} (replica {r}): {who} overlap by {-min_gap:.3f} b, beyond"
                     f" max_overlap = {scene.max_overlap} b; the time step dt = {scene.dt} is probably too large for"
                     f" the repulsion (f_rep = {it.f_rep}, a_rep = {it.a_rep})", step=state.step, replica=r,
                     fibers=fibers, last_good=last_good, reason="overlap")
