"""Errors that stop a run with a diagnostic."""
from __future__ import annotations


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


class RunStopped(RuntimeError):
    """The run was stopped from outside (a signal, a full disk); its checkpoint and written frames are kept."""
