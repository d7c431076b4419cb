"""Errors that stop a run with a diagnostic."""
from __future__ import annotations


class BlowUp(RuntimeError):
    """The integration failed (NaN or runaway overlap). ``last_good`` is the State of the step before."""

    def __init__(self, message: str, *, step: int, replica: int, fibers: tuple[int, ...], last_good):
        super().__init__(message)
        self.step = step
        self.replica = replica
        self.fibers = fibers
        self.last_good = last_good
