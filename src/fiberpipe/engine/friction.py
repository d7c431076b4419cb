"""Static friction between segments: no relative motion in the contact plane (thesis Secs. 2.7.2, 2.14.2, Eq. 4.5).

Contact c joins segments a < b (force F_c on a, -F_c on b, with n_c . F_c = 0) at the midpoint of their closest
approach; G_a = u p_a + (g/2) n and G_b = t p_b - (g/2) n are the lever arms from the segment centres (Eqs.
2.117-2.118). A force F_d applied to segment s at G_(s,d) (sign sigma_(s,d) = +1 on a, -1 on b) moves the point
G_(s,c) of s by sigma_(s,d) K_s(c, d) F_d, with K_s(c, d) = A_s^-1 - C1 G~_(s,c) C_s^-1 G~_(s,d) (G~ the
cross-product matrix, Eq. 2.68; C1 = 3/(4 r_ps^2)). Hence the relative velocity at contact c is

    du_c = du0_c + sum_d B_cd F_d,   B_cd = sum_(s in c and d) sigma_(s,c) sigma_(s,d) K_s(c, d),

which is the thesis's R_F with the J and J' blocks and the zeta sign rule of Tab. 2.2 (Eqs. 2.103-2.113): the
diagonal block is A_a^-1 + A_b^-1 - C1 G~_a C_a^-1 G~_a - C1 G~_b C_b^-1 G~_b. With the tangent basis E_c
(3 x 2) of each contact and F_c = E_c y_c (so n.F = 0 holds by construction), the conditions E_c^T du_c = 0 are
the symmetric system (E^T B E) y = -E^T du0, solved at once for all contacts (groups are its independent blocks).
du0 is the caller's: velocities from every force except friction, with the joint forces of the previous step
(Switzer's two-step approximation, Eqs. 2.92-2.93).

Coulomb's rule (Sec. 2.7.2, Ch. 4, mu_kin = 0): a contact with |F_c| > mu |F_N,c| breaks (no friction). Within each
connected group of contacts only the largest such |F_c| is broken per pass, and the group is solved again, until no
contact violates the rule. Groups are the connected components of the segment graph of the active contacts
(scipy.sparse.csgraph), recomputed after each pass, since breaking can split a group.

Corrections to the thesis's code (docs/thesis_code.md, Sec. 4): D7, every off-diagonal block uses the lever arms of
the shared segment in the two contacts; D10, the tangent basis starts from the coordinate axis least aligned
with n (the code's e_x fails for n || e_x); D11, the Coulomb test uses the same normal force (Eq. 4.4) as the
dynamics; D6, the Lees-Edwards image velocity is part of du0 (see engine/flexible.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DENSE_LIMIT = 64
"""Systems with at most this many unknowns are solved densely."""

JOINT_TIE = 1e-9
"""b: two contacts of one segment with the adjacent segments of a fiber whose gaps differ by less than this are a tie
(their closest points are the shared joint, so the gaps are equal up to round-off); the joint rule then keeps the
upper segment's contact. Without it the choice was decided by the last bits of h, so two backends that agree to
round-off took different contacts and different friction forces (measured: every seed of a drying test scene)."""


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix v~ with v~ . w = v x w (Eq. 2.68), for v (..., 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def tangent_basis(n: np.ndarray) -> np.ndarray:
    """(..., 3, 2) orthonormal basis (e1, e2) of the plane normal to the unit vectors n (correction D10)."""
    ref = np.eye(3)[np.argmin(np.abs(n), axis=-1)]
    e1 = ref - np.einsum("...k,...k->...", ref, n)[..., None] * n
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(n, e1)
    return np.stack([e1, e2], axis=-1)


def contact_groups(a: np.ndarray, b: np.ndarray, n_segments: int) -> np.ndarray:
    """Group label of every contact: connected components of the segment graph (Sec. 2.15.2's union-find)."""
    if a.size == 0:
        return np.zeros(0, dtype=np.int64)
    from scipy.sparse import coo_matrix  # scipy.sparse where used: the compiled engines never import it (0.2 s a run)
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(n_segments, n_segments))
    _, labels = connected_components(graph, directed=False)
    return labels[a]


def drop_joint_duplicates(a: np.ndarray, b: np.ndarray, h: np.ndarray, segments: int) -> np.ndarray:
    """Mask of the contacts to keep: a segment touching two adjacent segments of one fiber (at their joint) makes
    one frictional contact, the closer one (docs/thesis_code.md, Sec. 3.6.6, the code's ``group`` rule); within
    JOINT_TIE the upper segment's."""
    keep = np.ones(a.size, dtype=bool)
    if a.size < 2:
        return keep
    own = np.concatenate([a, b])
    other = np.concatenate([b, a])
    cid = np.concatenate([np.arange(a.size), np.arange(a.size)])
    order = np.lexsort((other, own))
    own, other, cid = own[order], other[order], cid[order]
    dup = (own[1:] == own[:-1]) & (other[1:] == other[:-1] + 1) & (other[1:] // segments == other[:-1] // segments)
    for k in np.flatnonzero(dup):
        c1, c2 = cid[k], cid[k + 1]
        keep[c2 if h[c2] > h[c1] + JOINT_TIE else c1] = False
    return keep


@dataclass
class FrictionResult:
    force: np.ndarray  # (C, 3) friction force on a from b (zero for broken contacts)
    active: np.ndarray  # (C,) bool: contacts that hold (static friction)
    broken: int  # contacts broken by Coulomb's rule
    passes: int  # solves needed


class FrictionSystem:
    """The assembled tangential system E^T B E of one configuration's candidate contacts."""

    def __init__(self, a, b, G_a, G_b, n, a_inv, c_inv, torque_factor: float):
        self.a, self.b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
        self.C = self.a.size
        self.E = tangent_basis(n)
        C = self.C
        seg = np.concatenate([self.a, self.b])
        contact = np.concatenate([np.arange(C), np.arange(C)])
        sigma = np.concatenate([np.ones(C), -np.ones(C)])
        lever = np.concatenate([G_a, G_b])
        # all ordered pairs of incidences (e1, e2) on one segment
        order = np.argsort(seg, kind="stable")
        seg_s = seg[order]
        _, start, count = np.unique(seg_s, return_index=True, return_counts=True)
        m = np.repeat(count, count)  # group size of each sorted incidence
        s0 = np.repeat(start, count)
        e1 = np.repeat(np.arange(seg.size), m)
        first = np.repeat(np.cumsum(m) - m, m)
        e2 = np.repeat(s0, m) + (np.arange(e1.size) - first)
        e1, e2 = order[e1], order[e2]
        s = seg[e1]
        Gt1, Gt2 = skew(lever[e1]), skew(lever[e2])
        K = a_inv[s] - torque_factor * Gt1 @ c_inv[s] @ Gt2
        K *= (sigma[e1] * sigma[e2])[:, None, None]
        c1, c2 = contact[e1], contact[e2]
        blocks = np.einsum("pki,pkl,plj->pij", self.E[c1], K, self.E[c2])  # (P, 2, 2)
        rows = (2 * c1[:, None, None] + np.arange(2)[None, :, None]) + np.zeros((1, 1, 2), dtype=np.int64)
        cols = (2 * c2[:, None, None] + np.arange(2)[None, None, :]) + np.zeros((1, 2, 1), dtype=np.int64)
        if 2 * C <= DENSE_LIMIT:
            self.K = np.zeros((2 * C, 2 * C))
            np.add.at(self.K, (rows.ravel(), cols.ravel()), blocks.ravel())
        else:
            from scipy.sparse import csr_matrix

            self.K = csr_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(2 * C, 2 * C))

    def rhs(self, du0: np.ndarray) -> np.ndarray:
        return -np.einsum("cki,ck->ci", self.E, du0).ravel()

    def solve(self, rhs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Friction forces (C, 3) of the active contacts (zero elsewhere) for the right-hand side ``rhs`` (2C,)."""
        F = np.zeros((self.C, 3))
        idx = np.flatnonzero(active)
        if idx.size == 0:
            return F
        dof = (2 * idx[:, None] + np.arange(2)).ravel()
        r = rhs[dof]
        if isinstance(self.K, np.ndarray):
            y = _dense_solve(self.K[np.ix_(dof, dof)], r)
        elif dof.size <= DENSE_LIMIT:
            y = _dense_solve(self.K[dof][:, dof].toarray(), r)
        else:
            K = self.K[dof][:, dof]
            with np.errstate(all="ignore"):
                from scipy.sparse.linalg import spsolve

                y = spsolve(K.tocsc(), r)
            if not np.all(np.isfinite(y)):
                y = _dense_solve(K.toarray(), r)
        F[idx] = np.einsum("cij,cj->ci", self.E[idx], y.reshape(-1, 2))
        return F


def _dense_solve(K: np.ndarray, r: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(K, r)
    except np.linalg.LinAlgError:  # redundant constraints: the minimum-norm friction
        return np.linalg.lstsq(K, r, rcond=None)[0]


def static_friction(system: FrictionSystem, du0: np.ndarray, normal_force: np.ndarray, mu: float, n_segments: int,
                    max_passes: int | None = None) -> FrictionResult:  # fmt: skip
    """Solve the no-slip conditions and apply Coulomb's rule with one break per violating group per pass."""
    C = system.C
    active = np.ones(C, dtype=bool)
    if C == 0 or mu <= 0.0:
        return FrictionResult(np.zeros((C, 3)), np.zeros(C, dtype=bool), C, 0)
    rhs = system.rhs(du0)
    limit = mu * np.abs(normal_force)
    passes = 0
    while True:
        F = system.solve(rhs, active)
        passes += 1
        mag = np.linalg.norm(F, axis=1)
        bad = active & (mag > limit)
        if not np.any(bad) or (max_passes is not None and passes >= max_passes):
            break
        idx = np.flatnonzero(active)
        labels = np.full(C, -1, dtype=np.int64)
        labels[idx] = contact_groups(system.a[idx], system.b[idx], n_segments)
        cand = np.flatnonzero(bad)
        # the largest |F| among the violators of each group
        order = np.lexsort((-mag[cand], labels[cand]))
        cand = cand[order]
        first = np.concatenate([[True], labels[cand][1:] != labels[cand][:-1]])
        active[cand[first]] = False
    F[~active] = 0.0
    return FrictionResult(F, active, int(C - np.count_nonzero(active)), passes)
