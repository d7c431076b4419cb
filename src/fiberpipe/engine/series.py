"""Per-step scalars accumulated in-run (the stress needs forces and rotation rates that frames do not keep)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SeriesRecord:
    """Observables of one replica at one step; stresses are (6,) components xx, xy, xz, yy, yz, zz."""

    replica: int
    step: int
    time: float
    stress: np.ndarray
    stress_virial: np.ndarray
    stress_stresslet: np.ndarray
    stress_brownian: np.ndarray
    order_S: float
    max_overlap: float
    contacts: int

    def as_kwargs(self) -> dict:
        return {k: getattr(self, k) for k in ("step", "time", "stress", "stress_virial", "stress_stresslet", "stress_brownian", "order_S", "max_overlap", "contacts")}


