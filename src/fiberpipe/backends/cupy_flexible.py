"""The CuPy RawKernel backend of the flexible (linked-spherocylinder) model: float64, one CUDA device.

``CupyFlexibleBackend`` is ``NumpyFlexibleBackend`` (backends/numpy_flexible.py: the step loop, AB2, Lees-Edwards
wrap, regrowth, box protocol, Verlet lists, series records, BlowUp checks and messages) with the evaluation of a
configuration (``FlexibleModel.evaluate``, engine/flexible.py) replaced by ``DeviceEvaluation``, which does on
the GPU (kernels/flexible.cu):

* the per-segment terms: frames from the quaternions (Eq. 2.41), known velocities a, b (Eqs. 2.87-2.88), the
  velocities of the friction loads and of the joint forces (Eqs. 2.85-2.86);
* the pair work: minimum image, closest points of the axes and the Eq. 4.4 force and torques of every listed
  non-adjacent pair, summed per segment in np.bincount's order (a gather over a per-segment incidence list, no
  atomics, so a step is deterministic and follows the NumPy sums term by term);
* the restoring torques Y of every joint (Eqs. 2.48-2.58, 4.3);
* the joint forces: the block-tridiagonal system of each fiber (Eqs. 2.94-2.97) solved by block Gaussian
  elimination, one thread per fiber (the NumPy backend solves the same SPD systems densely with LAPACK, so the
  two agree to rounding).

On the host stay the neighbour list (engine/neighbours.VerletList; its pairs are uploaded after each rebuild)
and the static-friction solve of the (usually few) contacts within h_fric: their geometry and the velocities
of their segments are downloaded, the FrictionSystem and Coulomb passes of engine/friction.py run unchanged,
and the per-segment friction loads go back to the device (docs/benchmarks.md has the measurements).
The integration (AB2, regrowth) runs on the host too, on the downloaded velocities.

Importing this module raises ImportError when cupy or a CUDA device is missing (via cupy_backend).
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ..engine.flexible import Evaluation, FlexibleModel, FlexibleState, FrictionContacts
from ..engine.friction import drop_joint_duplicates, static_friction
from ..physics import flexible as fx
from ..physics.resistance import transversely_isotropic
from .cupy_backend import cp, float64_kernels
from .kernel_source import FLEXIBLE_KERNELS
from .numpy_flexible import NumpyFlexibleBackend

# per-pair record of k_pairs (keep in sync with kernels/flexible.cu)
PAIR_F, PAIR_TI, PAIR_TJ, PAIR_H, PAIR_G, PAIR_U, PAIR_T, PAIR_N, PAIR_S, PAIR_CZ, PAIR_STRIDE = 0, 3, 6, 9, 10, 11, 12, 13, 16, 19, 20
BLOCK = 128


def load_kernels() -> dict:
    """The compiled kernels of flexible.cu (float64, no fused multiply-add; cached per process)."""
    return float64_kernels("flexible.cu", FLEXIBLE_KERNELS)


@dataclass
class _PairList:
    """A replica's Verlet pairs without adjacent segments, on the device, with the incidence list of k_gather."""

    source: np.ndarray  # the VerletList.i this was made from (identity marks a rebuild)
    i: np.ndarray  # host copies (P,)
    j: np.ndarray
    d_i: object  # device (P,)
    d_j: object
    ptr: object  # (M + 1,) incidence offsets per segment
    entry: object  # (2P,) incidences in np.bincount order


def _f8(x) -> np.float64:
    return np.float64(x)


class DeviceEvaluation:
    """FlexibleModel.evaluate with the per-segment, pair and joint work on the GPU (see the module docstring)."""

    def __init__(self, model: FlexibleModel):
        self.m = model
        self.k = load_kernels()
        res = model.res
        self.tm = (_f8(model.trans_mobility[0]), _f8(model.trans_mobility[1] - model.trans_mobility[0]))
        self.rm = (_f8(model.rot_mobility[0]), _f8(model.rot_mobility[1] - model.rot_mobility[0]))
        self.c2 = _f8(fx.joint_projection_factor(res))
        self.r_eq = cp.asarray(np.ascontiguousarray(model.r_eq, dtype=np.float64))
        self.lists: dict[int, _PairList] = {}
        self.profile = False  # synchronise around each part and add its wall time to ``timings``
        self.timings: dict[str, float] = {}

    @contextmanager
    def _part(self, name: str):
        if not self.profile:
            yield
            return
        cp.cuda.Device().synchronize()
        t0 = time.perf_counter()
        yield
        cp.cuda.Device().synchronize()
        self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0

    def _launch(self, name: str, items: int, *args) -> None:
        if items > 0:
            self.k[name](((items + BLOCK - 1) // BLOCK,), (BLOCK,), args)

    def pair_list(self, replica: int, i: np.ndarray, j: np.ndarray) -> _PairList:
        """The device copy of a replica's listed pairs (uploaded again only after a rebuild)."""
        cached = self.lists.get(replica)
        if cached is not None and cached.source is i:
            return cached
        keep = self.m.non_adjacent(i, j)
        ki, kj = np.ascontiguousarray(i[keep], dtype=np.int64), np.ascontiguousarray(j[keep], dtype=np.int64)
        idx = np.concatenate([ki, kj])
        ptr = np.zeros(self.m.M + 1, dtype=np.int64)
        np.cumsum(np.bincount(idx, minlength=self.m.M), out=ptr[1:])
        entry = np.argsort(idx, kind="stable").astype(np.int64)  # per segment: ascending concatenated index
        out = _PairList(i, ki, kj, cp.asarray(ki), cp.asarray(kj), cp.asarray(ptr), cp.asarray(entry))
        self.lists[replica] = out
        return out

    def evaluate(self, replica: int, position, q, X_prev, box, offset, shear_rate, i, j) -> Evaluation:
        """Evaluation of one replica's configuration, equal to FlexibleModel.evaluate to rounding."""
        m = self.m
        M, N, F, l = m.M, m.N, m.F, m.l
        J = N - 1
        box = np.asarray(box, dtype=float)
        tm, rm = self.tm, self.rm
        with self._part("upload"):
            d_pos = cp.asarray(np.ascontiguousarray(position, dtype=np.float64))
            d_q = cp.asarray(np.ascontiguousarray(q, dtype=np.float64))
            X = cp.asarray(np.ascontiguousarray(X_prev, dtype=np.float64))
            pl = self.pair_list(replica, i, j)
        with self._part("segments"):
            frame = cp.empty((M, 9))
            p = cp.empty((M, 3))
            self._launch("k_frames", M, np.int64(M), d_q, frame, p)
            Y = cp.empty((F, J, 3))
            theta = cp.empty((F, J))
            phi = cp.empty((F, J))
            self._launch("k_joints", F * J, np.int64(F), np.int32(N), frame, self.r_eq, _f8(m.k_b), _f8(m.k_t), Y, theta, phi)

        f_normal = cp.zeros((M, 3))
        t_normal = cp.zeros((M, 3))
        virial = np.zeros((3, 3))
        min_gap, worst, n_contacts, n_overlaps, n_capped = np.inf, None, 0, 0, 0
        fric = np.zeros(0, dtype=np.int64)
        P = pl.i.size
        if P:
            with self._part("pairs"):
                pairs = cp.empty((P, PAIR_STRIDE))
                self._launch("k_pairs", P, np.int64(P), pl.d_i, pl.d_j, d_pos, p, _f8(box[0]), _f8(box[1]), _f8(box[2]), _f8(offset),
                             _f8(l), *(_f8(v) for v in m.law), _f8(m.h_nor), pairs)  # fmt: skip
                self._launch("k_gather", M, np.int64(M), np.int64(P), pl.ptr, pl.entry, pairs, f_normal, t_normal)
                h = pairs[:, PAIR_H]
                virial = cp.asnumpy(pairs[:, PAIR_S:PAIR_S + 3].T @ pairs[:, PAIR_F:PAIR_F + 3])
                k = int(cp.argmin(h))
                min_gap, worst, n_contacts = float(h[k]), (int(pl.i[k]), int(pl.j[k])), int(cp.count_nonzero(h < m.h_nor))
                n_overlaps, n_capped = int(cp.count_nonzero(h < 0.0)), int(cp.count_nonzero(h < m.law[4]))
                if m.mu > 0.0:
                    fric = cp.asnumpy(cp.flatnonzero(h < m.h_fric))

        with self._part("segments"):
            a = cp.empty((M, 3))
            b = cp.empty((M, 3))
            self._launch("k_rates", M, np.int64(M), np.int32(N), d_pos, p, f_normal, t_normal, Y, _f8(shear_rate), _f8(m.shape_factor),
                         _f8(m.torque_factor), *tm, *rm, a, b)  # fmt: skip
            p_host = cp.asnumpy(p)

        # static friction on the host (engine/friction.py) for the candidates within h_fric, in local segment indices
        n_cand = n_held = passes = 0
        held = FrictionContacts.empty()
        system = None
        f_fric_host = np.zeros((M, 3))
        if fric.size:
            with self._part("friction_host"):
                rec = cp.asnumpy(pairs[cp.asarray(fric)])
                ci, cj = pl.i[fric], pl.j[fric]
                kept = drop_joint_duplicates(ci, cj, rec[:, PAIR_H], N)
                rec, ci, cj = rec[kept], ci[kept], cj[kept]
                n_cand = int(ci.size)
                segs, inverse = np.unique(np.concatenate([ci, cj]), return_inverse=True)
                la, lb = inverse[:n_cand], inverse[n_cand:]
                p_loc = p_host[segs]
                n = rec[:, PAIR_N:PAIR_N + 3]
                G_a, G_b, system, f_n = m.friction_setup(la, lb, rec[:, PAIR_H], n, rec[:, PAIR_G], rec[:, PAIR_U], rec[:, PAIR_T],
                                                         p_loc[la], p_loc[lb], transversely_isotropic(*m.trans_mobility, p_loc),
                                                         transversely_isotropic(*m.rot_mobility, p_loc))  # fmt: skip
                image = rec[:, PAIR_CZ] * shear_rate * box[2]  # the partner's image moves with its LE box (D6)
                d_segs = cp.asarray(segs)
        u0, w0 = a, b
        for _ in range(m.friction_iterations if system is not None else 1):
            if system is not None:
                with self._part("friction_host"):
                    a1 = cp.empty((M, 3))
                    b1 = cp.empty((M, 3))
                    self._launch("k_joint_velocity", M, np.int64(M), np.int32(N), p, X, a, b, _f8(m.joint_factor), *tm, *rm, a1, b1)
                    a_loc, b_loc = cp.asnumpy(a1[d_segs]), cp.asnumpy(b1[d_segs])
                    du0 = m.contact_velocity(G_a, G_b, a_loc[la], b_loc[la], a_loc[lb], b_loc[lb], image)
                    result = static_friction(system, du0, f_n, m.mu, segs.size)
                    Fc = result.force
                    f_loc, t_loc = m.contact_loads(la, lb, G_a, G_b, Fc, segs.size)
                    f_fric = cp.zeros((M, 3))
                    t_fric = cp.zeros((M, 3))
                    f_fric[d_segs] = cp.asarray(f_loc)
                    t_fric[d_segs] = cp.asarray(t_loc)
                    u0 = cp.empty((M, 3))
                    w0 = cp.empty((M, 3))
                    self._launch("k_add_loads", M, np.int64(M), p, a, b, f_fric, t_fric, _f8(m.torque_factor), *tm, *rm, u0, w0)
            with self._part("joint_solve"):
                X = cp.empty((F, J, 3))
                self._launch("k_joint_solve", F, np.int64(F), np.int32(N), u0, w0, p, _f8(l), _f8(1.0 / m.res.Y_A), _f8(1.0 / m.res.X_A),
                             self.c2, cp.empty((F, J, 9)), cp.empty((F, J, 3)), X)  # fmt: skip
        if system is not None:
            f_fric_host[segs] = f_loc
            virial = virial + rec[:, PAIR_S:PAIR_S + 3].T @ Fc
            n_held, passes = int(np.count_nonzero(result.active)), result.passes
            held = FrictionContacts(ci, cj, G_a, G_b, n, rec[:, PAIR_CZ], Fc, f_n, result.active)

        with self._part("segments"):
            u = cp.empty((M, 3))
            w = cp.empty((M, 3))
            self._launch("k_joint_velocity", M, np.int64(M), np.int32(N), p, X, u0, w0, _f8(m.joint_factor), *tm, *rm, u, w)
        with self._part("download"):
            X_host = cp.asnumpy(X)
            out = Evaluation(
                u=cp.asnumpy(u), omega=cp.asnumpy(w), X=X_host, Y=cp.asnumpy(Y), theta=cp.asnumpy(theta), phi=cp.asnumpy(phi),
                normal_force=cp.asnumpy(f_normal), friction_force=f_fric_host,
                virial=virial + fx.joint_virial(p_host.reshape(F, N, 3), X_host, l), min_gap=min_gap, worst_pair=worst,
                contacts=n_contacts, overlaps=n_overlaps, capped=n_capped, friction_candidates=n_cand, friction_contacts=n_held, friction_passes=passes, friction=held,
            )  # fmt: skip
        return out


class CupyFlexibleBackend(NumpyFlexibleBackend):
    """The flexible model's backend interface (advance, observe, state, pair_builds, BlowUp) with the evaluation
    of each configuration on the GPU. float64 only (the scene's precision)."""

    name = "cupy"

    def __init__(self, scene, state: FlexibleState):
        if scene.precision != "float64":
            raise ValueError(f"the flexible cupy backend runs in float64 only, got precision {scene.precision!r}")
        self.devices: dict[int, DeviceEvaluation] = {}  # per distinct replica model, made on its first evaluation
        super().__init__(scene, state)

    def _evaluate(self, r: int) -> Evaluation:
        model = self.models[r]
        device = self.devices.get(id(model))
        if device is None:
            device = self.devices[id(model)] = DeviceEvaluation(model)
        st, vl = self.state, self.lists[r]
        return device.evaluate(r, st.position[r], st.quaternion[r], st.joint_force[r], st.box[r], st.le_offset[r],
                                    self.shear_rate(st.step), vl.i, vl.j)  # fmt: skip
