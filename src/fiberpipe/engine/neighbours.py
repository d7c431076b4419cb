"""Neighbour search in O(N): a cell list (Lees-Edwards aware) and a Verlet list of segment pairs with a skin.

``candidate_pairs`` returns every pair whose minimum-image centre distance is below a cutoff, from a periodic
k-d tree (scipy's cKDTree, the cell-list idea with a compiled core) built in sheared coordinates in which the
Lees-Edwards lattice is orthorhombic. Small systems fall back to all pairs (chunked).

``VerletList`` keeps the segment pairs with centre-line gap g < 2 + cutoff + skin and is rebuilt only when the
largest non-affine end-point displacement since the last build could have brought an unlisted pair inside the
interaction range (see ``needs_rebuild``); that is exact under shear too.
"""
from __future__ import annotations

import numpy as np

from .. import space
from ..physics.geometry import segment_contact

_BRUTE_FORCE_CHUNK = 2_000_000


def _brute_force_pairs(position: np.ndarray, box: np.ndarray, offset: float, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    n = position.shape[0]
    ii, jj = [], []
    rows_per_chunk = max(1, _BRUTE_FORCE_CHUNK // max(n, 1))
    for start in range(0, n, rows_per_chunk):
        i = np.arange(start, min(n, start + rows_per_chunk))
        s = space.minimum_image(position[None, :, :] - position[i, None, :], box, offset)
        d2 = np.einsum("ijk,ijk->ij", s, s)
        mask = (d2 < cutoff * cutoff) & (np.arange(n)[None, :] > i[:, None])
        a, b = np.nonzero(mask)
        ii.append(i[a])
        jj.append(b)
    if not ii:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(ii).astype(np.int64), np.concatenate(jj).astype(np.int64)


def candidate_pairs(position: np.ndarray, box, offset: float, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """All pairs i < j with minimum-image centre distance < cutoff, sorted by (i, j).

    position (N, 3) wrapped into the box centred on the origin; box (3,); offset the Lees-Edwards offset.
    The sheared lattice (a, b, c = (offset, 0, Lz)) becomes orthorhombic in the coordinates
    x' = x - k z with k = offset / Lz, so a periodic k-d tree finds candidates there; a real separation s maps
    to M s with |M s| <= sigma |s|, sigma = (|k| + sqrt(k^2 + 4)) / 2 the largest singular value of the shear
    M, so querying at sigma * cutoff misses nothing. The true Lees-Edwards minimum image then filters them.
    """
    position = np.asarray(position, dtype=float)
    box = np.asarray(box, dtype=float)
    k = float(offset) / box[2]
    sigma = 0.5 * (abs(k) + np.sqrt(k * k + 4.0))
    if position.shape[0] < 64 or sigma * cutoff >= 0.5 * box.min():
        i, j = _brute_force_pairs(position, box, offset, cutoff)
        return _sorted(i, j, position.shape[0])
    sheared = position.copy()
    sheared[:, 0] -= k * position[:, 2]
    sheared = np.mod(sheared + 0.5 * box, box)
    sheared = np.where(sheared >= box, 0.0, sheared)  # mod can round up to the box side itself
    from scipy.spatial import cKDTree  # here: every analysis process imports this module, few search pairs (0.25 s)

    found = cKDTree(sheared, boxsize=box).query_pairs(sigma * cutoff, output_type="ndarray")
    if found.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    i, j = np.minimum(found[:, 0], found[:, 1]), np.maximum(found[:, 0], found[:, 1])
    s = space.minimum_image(position[j] - position[i], box, offset)
    close = np.einsum("pk,pk->p", s, s) < cutoff * cutoff
    return _sorted(i[close], j[close], position.shape[0])


def _sorted(i: np.ndarray, j: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    key = np.unique(i.astype(np.int64) * n + j.astype(np.int64))
    return key // n, key % n


class VerletList:
    """Segment pairs of one replica within g < contact_gap + skin, with a displacement-triggered rebuild."""

    def __init__(self, half_length: float, contact_gap: float, skin: float):
        self.half_length = float(half_length)
        self.contact_gap = float(contact_gap)
        self.skin = float(skin)
        self.i = np.zeros(0, dtype=np.int64)
        self.j = np.zeros(0, dtype=np.int64)
        self.builds = 0
        self._drift = None  # (N, 2, 3) non-affine end displacements since the build
        self._elapsed = 0.0

    @property
    def list_gap(self) -> float:
        return self.contact_gap + self.skin

    def build(self, position: np.ndarray, p: np.ndarray, box, offset: float) -> None:
        ci, cj = candidate_pairs(position, box, offset, 2.0 * self.half_length + self.list_gap)
        if ci.size:
            s = space.minimum_image(position[cj] - position[ci], box, offset)
            contact = segment_contact(s, p[ci], p[cj], self.half_length)
            keep = contact.gap < self.list_gap
            ci, cj = ci[keep], cj[keep]
        self.i, self.j = ci, cj
        self._drift = np.zeros((position.shape[0], 2, 3))
        self._elapsed = 0.0
        self.builds += 1

    def record_motion(self, old_position, new_unwrapped_position, old_p, new_p, shear_rate: float, dt: float) -> None:
        """Accumulate each end point's displacement minus the affine flow shear_rate * z * dt e_x."""
        if self._drift is None:
            return
        l = self.half_length
        for k, sign in enumerate((-1.0, 1.0)):
            old_end = old_position + sign * l * old_p
            new_end = new_unwrapped_position + sign * l * new_p
            d = new_end - old_end
            d[:, 0] -= shear_rate * old_end[:, 2] * dt
            self._drift[:, k, :] += d
        self._elapsed += dt

    def needs_rebuild(self, shear_rate: float) -> bool:
        """True if some pair outside the list could now be within the contact gap.

        Every point of a segment moves (non-affinely) by at most d_max, the largest end-point drift, so a pair's
        closest-point separation changes by at most 2 d_max plus the affine shear of its z separation, which
        stays below contact_gap + 2 d_max for any pair that could come into range.
        """
        if self._drift is None:
            return True
        d_max = float(np.sqrt(np.max(np.einsum("nek,nek->ne", self._drift, self._drift)))) if self._drift.size else 0.0
        affine = abs(shear_rate) * self._elapsed * (self.contact_gap + 2.0 * d_max)
        return 2.0 * d_max + affine >= self.skin
