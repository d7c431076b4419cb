"""Shared pair machinery of the analyses: minimum-image neighbour pairs and segment contacts.

Everything geometric is delegated: the neighbour search to ``fiberpipe.engine.neighbours.candidate_pairs``
(k-d tree in sheared coordinates, Lees-Edwards aware), separations to ``fiberpipe.space.minimum_image`` and closest approach of
two segments to ``fiberpipe.physics.geometry.segment_contact`` (surface separation h = g - 2, lengths in b).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import space
from ..engine.neighbours import candidate_pairs
from ..physics.geometry import segment_contact
from .base import AnalysisError


def check_range(key: str, value: float, box, extra: float = 0.0) -> None:
    """Refuse a search radius whose sphere (radius value, padded by ``extra``) would see two images of a pair."""
    limit = 0.5 * float(np.min(box))
    reach = float(np.hypot(value, extra))
    if reach >= limit:
        raise AnalysisError(key, f"reach {reach:.4g} b must stay below half the smallest box side ({limit:.4g} b)")


def pairs_within(position: np.ndarray, box, offset: float, cutoff: float):
    """Pairs i < j with minimum-image centre distance < cutoff and their separations s = r_j - r_i (minimum image)."""
    box = np.asarray(box, dtype=float)
    i, j = candidate_pairs(position, box, float(offset), float(cutoff))
    s = space.minimum_image(position[j] - position[i], box, float(offset))
    return i, j, s


@dataclass
class Contacts:
    """Segment pairs closer than a surface separation: indices, separation vectors, h and closest points."""

    i: np.ndarray
    j: np.ndarray
    centre_separation: np.ndarray  # minimum-image r_j - r_i of the segment centres
    h: np.ndarray  # surface separation g - 2 (b)


def segment_contacts(center: np.ndarray, orientation: np.ndarray, box, offset: float, half_length: float,
                     h_max: float, fiber: np.ndarray | None = None) -> Contacts:  # fmt: skip
    """All segment pairs with surface separation h = g - 2 < h_max, excluding pairs of one fiber.

    center, orientation: (M, 3) segment centres (wrapped) and unit axes; half_length the segment half-length l
    (= r_p for a rigid fiber); fiber: (M,) fiber index of each segment (None: one segment per fiber). Two
    segments can only be that close if their centres are within 2 l + 2 + h_max.
    """
    center = np.asarray(center, dtype=float)
    orientation = np.asarray(orientation, dtype=float)
    i, j, s = pairs_within(center, box, offset, 2.0 * half_length + 2.0 + h_max)
    if fiber is not None:
        fiber = np.asarray(fiber)
        other = fiber[i] != fiber[j]
        i, j, s = i[other], j[other], s[other]
    if i.size == 0:
        return Contacts(i, j, s, np.zeros(0))
    c = segment_contact(s, orientation[i], orientation[j], half_length)
    h = c.gap - 2.0
    keep = h < h_max
    return Contacts(i[keep], j[keep], s[keep], h[keep])


def plane_basis(n: np.ndarray):
    """Two unit vectors e1, e2 with (e1, e2, n) right-handed, for directors n (..., 3).

    e1 is the lab axis least aligned with n, projected onto the plane normal to n: a fixed reference axis in the
    layer plane (Eqs. 2.137 and 3.23).
    """
    n = np.asarray(n, dtype=float)
    axis = np.eye(3)[np.argmin(np.abs(n), axis=-1)]
    e1 = axis - np.sum(axis * n, axis=-1, keepdims=True) * n
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    return e1, np.cross(n, e1)
