"""Neighbour search in O(N): a cell list (Lees-Edwards aware) and a Verlet list of segment pairs with a skin.

``candidate_pairs`` returns every pair whose minimum-image centre distance is below a cutoff, from a cell list
whose cells are at least one cutoff wide. Across the sheared z faces the image box is displaced by the offset,
so the x-range of neighbouring cells is shifted by -offset and widened to four cells there. With fewer than
three cells along a side the search falls back to all pairs (chunked), which is then the cheaper choice.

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
    """
    position = np.asarray(position, dtype=float)
    box = np.asarray(box, dtype=float)
    n_cells = np.floor(box / cutoff).astype(int)
    if np.any(n_cells < 3) or position.shape[0] < 64:
        i, j = _brute_force_pairs(position, box, offset, cutoff)
        return _sorted(i, j, position.shape[0])
    width = box / n_cells
    frac = (position + 0.5 * box) / width
    cell3 = np.clip(np.floor(frac).astype(int), 0, n_cells - 1)
    nx, ny, nz = (int(v) for v in n_cells)
    cell_id = (cell3[:, 0] * ny + cell3[:, 1]) * nz + cell3[:, 2]
    order = np.argsort(cell_id, kind="stable")
    counts = np.bincount(cell_id, minlength=nx * ny * nz)
    max_occ = int(counts.max())
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(position.shape[0]) - starts[cell_id[order]]
    members = np.full((nx * ny * nz, max_occ), -1, dtype=np.int64)
    members[cell_id[order], rank] = order

    # stencil: for each particle, the neighbour cells (x varies fastest over up to 4 shifted columns at z faces)
    cx, cy, cz = cell3[:, 0], cell3[:, 1], cell3[:, 2]
    shift_cells = offset / width[0]
    neighbour_cells = []
    for dz in (-1, 0, 1):
        z = cz + dz
        crosses = np.where(z >= nz, 1, np.where(z < 0, -1, 0))
        z = z % nz
        # a neighbour reached through the top face sits in the image displaced by +offset: its own x is
        # x_i - offset in the primary box (and +offset through the bottom face)
        x_shift = -crosses * shift_cells
        for dy in (-1, 0, 1):
            y = (cy + dy) % ny
            start = np.where(crosses != 0, np.floor(cx - 1 + x_shift).astype(int), cx - 1)
            for k in range(4):
                # no crossing: columns cx-1..cx+1; through a z face: 4 columns shifted by the offset
                valid = (crosses != 0) | (k < 3)
                x = (start + k) % nx
                cid = (x * ny + y) * nz + z
                neighbour_cells.append(np.where(valid, cid, -1))
    neighbour_cells = np.stack(neighbour_cells, axis=1)  # (N, 36)
    cand = np.where(neighbour_cells[:, :, None] >= 0, members[np.maximum(neighbour_cells, 0)], -1)
    cand = cand.reshape(position.shape[0], -1)
    i = np.repeat(np.arange(position.shape[0]), cand.shape[1])
    j = cand.ravel()
    keep = j > i
    i, j = i[keep], j[keep]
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
