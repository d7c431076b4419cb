"""The nematic order tensor and parameter, once (thesis Eqs. 2.136 and 3.22 as corrected in analysis/order.py).

Q = <p p> - I/3 over the fibers, S = (3/2) q_1 with q_1 its largest eigenvalue: S = 1 for perfect alignment and
~N^(-1/2) for N isotropic axes. Used by the in-run series of every backend, the order analysis and the plots.
"""
from __future__ import annotations

import numpy as np


def q_tensor(p: np.ndarray) -> np.ndarray:
    """Q = <p p> - I/3 over the fiber axis (second to last) of unit vectors p (..., N, 3); returns (..., 3, 3)."""
    p = np.asarray(p, dtype=float)
    return np.einsum("...na,...nb->...ab", p, p) / p.shape[-2] - np.eye(3) / 3.0


def order_parameter(largest_eigenvalue):
    """S = (3/2) q_1 from the largest eigenvalue q_1 of Q."""
    return 1.5 * largest_eigenvalue


def nematic_order(p: np.ndarray) -> float:
    """S of one set of axes p (N, 3)."""
    return float(order_parameter(np.linalg.eigvalsh(q_tensor(p))[-1]))
