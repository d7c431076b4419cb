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


def nematic_order(p: np.ndarray) -> float:
    """S = (3/2) lambda_max(<pp> - delta/3): 1 for perfect alignment, ~0 isotropic (see docs/analysis.md)."""
    Q = np.einsum("na,nb->ab", p, p) / p.shape[0] - np.eye(3) / 3.0
    return float(1.5 * np.linalg.eigvalsh(Q)[-1])
