"""The compiled CPU backend of the flexible (linked-spherocylinder) model: float64, the host's cores.

``CpuFlexibleBackend`` has the interface of ``NumpyFlexibleBackend`` (backends/numpy_flexible.py; advance,
observe, state, pair_builds, BlowUp with the same diagnosis) and runs its step in C++ (kernels/host_flexible.cpp,
built once by cpu_build and loaded with ctypes): the per-segment bodies of kernels/flexible.cu (frames, pair
forces, restoring torques, known velocities, joint solve) and, written in the NumPy backend's operation order,
the Verlet list, the static-friction solve with Coulomb's rule, AB2, the Lees-Edwards wrap, regrowth and the
protocol's box changes, for every replica (one OpenMP thread a replica).

* One engine call does a whole ``advance``. The series records (every ``output.series_every`` steps) are made in
  the compiled loop as rows of raw sums (the evaluation's virial, the segments' stresslet bracket and p p, the
  fibers' E_elas, in NumpyFlexibleBackend._record's order); ``_record_from_row`` turns a row into the record with
  the NumPy backend's formulas (``_make_record``: stresses, S, <E_elas>). The protocol's shear rates and box
  targets of the steps of a call come from ``engine/protocol.py``, so both stay in one place.
* The state and the current evaluation live in numpy arrays owned here (``state`` is a copy); the Verlet lists
  and their drift live in the engine.
* On NaN or runaway overlap the engine stops after the failing step; the call is replayed from its start to the
  step before (exact: the model is deterministic and lists only add zeros), which becomes ``BlowUp.last_good``,
  and the NumPy backend's check raises the same diagnosis from the failing step's arrays.
"""
from __future__ import annotations

import ctypes
import weakref

import numpy as np

from ..engine.flexible import Evaluation, FlexibleModel, FlexibleState, FrictionContacts, replica_models
from ..physics import flexible as fx
from ..physics.order import order_parameter
from .cpu_build import load_library
from .numpy_flexible import NumpyFlexibleBackend

SOURCES = ("host_flexible.cpp", "flexible.cu", "flexible_step.cuh", "friction.cuh", "physics.cuh")
PARAMS = ("N", "F", "l", "k_b", "k_t", *(f"r_eq{k}" for k in range(9)), "f_rep", "a_rep", "f_att", "a_att", "h_nor", "h_fric",
          "mu", "iterations", "c1", "c0", "shape", "tm_perp", "tm_diff", "rm_perp", "rm_diff", "c2", "inv_ya", "inv_xa", "dt",
          "contact_gap", "skin", "max_overlap", "needs_pairs", "box_steps", "tm_par", "rm_par", "h_min", "team_contacts")  # fmt: skip
"""The engine's parameter vector, in the order of host_flexible.cpp's Param."""
TEAM_CONTACTS = 8
"""Friction groups of at least this many contacts are solved by a team of threads (a warp) in the device step
(friction.cuh ``solve_group``), smaller ones by one thread each; the results do not depend on it, and the CPU
engine solves every group on one thread. A guess no card has timed: DeviceStepFlexibleBackend.team_contacts (and
benchmarks/flexible_gpu.py ``--team-contacts``) sets it per run."""
I_MIN_GAP, I_WORST_I, I_WORST_J, I_CONTACTS, I_CANDIDATES, I_HELD, I_PASSES, I_OVERLAPS, I_CAPPED = range(9)
I_STRIDE = 10
O_STEPS, O_BAD, O_BUILDS, O_STRIDE = 0, 1, 2, 4
REC_STEP, REC_VIRIAL, REC_BRACKET, REC_PP, REC_ENERGY, REC_MIN_GAP, REC_CONTACTS, REC_HELD, REC_BOX, REC_RATE = 0, 1, 10, 19, 25, 26, 27, 28, 29, 32
REC_OVERLAPS, REC_CAPPED = 33, 34
REC_STRIDE = 36
"""A record row of host_flexible.cpp (Record): step, virial (9), stresslet bracket (9), p p (6: xx, xy, xz, yy, yz,
zz), sum of E_elas over fibers, minimum gap, contacts, held contacts, box (3), shear rate."""
_PP = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
STATE_FIELDS = ("position", "quaternion", "velocity_prev", "quaternion_rate_prev", "unwrap_shift", "box", "le_offset", "strain",
                "center_of_mass", "joint_force")  # fmt: skip


def load_flexible_engine() -> ctypes.CDLL:
    """The linked-fiber engine (built and cached on first use). Raises cpu_build.EngineUnavailable."""
    lib = load_library(SOURCES, stem="fiberpipe_flexible")
    if not getattr(lib, "_fp_declared", False):
        p, i, ll, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_longlong, ctypes.c_double
        lib.fpf_create.argtypes, lib.fpf_create.restype = [p, i], p
        lib.fpf_destroy.argtypes, lib.fpf_destroy.restype = [p], None
        lib.fpf_param_count.restype = i
        lib.fpf_threads.restype = i
        lib.fpf_evaluate.argtypes, lib.fpf_evaluate.restype = [p, p, d], None
        lib.fpf_advance.argtypes, lib.fpf_advance.restype = [p, p, ll, ll, i, p, p, ll, p, ll, p], None
        lib.fpf_record.argtypes, lib.fpf_record.restype = [p, p, ll, d, p], None
        lib.fpf_record_stride.restype = i
        if lib.fpf_param_count() != len(PARAMS):
            raise RuntimeError(f"host_flexible.cpp has {lib.fpf_param_count()} parameters, cpu_flexible.py {len(PARAMS)}")
        if lib.fpf_record_stride() != REC_STRIDE:
            raise RuntimeError(f"host_flexible.cpp has record rows of {lib.fpf_record_stride()}, cpu_flexible.py {REC_STRIDE}")
        lib._fp_declared = True
    return lib


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(a.ctypes.data)


def engine_parameters(scene, model: FlexibleModel, needs_pairs: bool, box_steps: int) -> np.ndarray:
    """The parameter vector PARAMS of a scene (mobility differences formed here, once, as the NumPy code does)."""
    m, res = model, model.res
    tm, rm = m.trans_mobility, m.rot_mobility
    values = {"N": m.N, "F": m.F, "l": m.l, "k_b": m.k_b, "k_t": m.k_t, **{f"r_eq{k}": v for k, v in enumerate(np.ravel(m.r_eq))},
              "f_rep": m.law[0], "a_rep": m.law[1], "f_att": m.law[2], "a_att": m.law[3], "h_nor": m.h_nor, "h_fric": m.h_fric,
              "mu": m.mu, "iterations": m.friction_iterations, "c1": m.torque_factor, "c0": m.joint_factor, "shape": m.shape_factor,
              "tm_perp": tm[0], "tm_diff": tm[1] - tm[0], "rm_perp": rm[0], "rm_diff": rm[1] - rm[0],
              "c2": fx.joint_projection_factor(res), "inv_ya": 1.0 / res.Y_A, "inv_xa": 1.0 / res.X_A, "dt": scene.dt,
              "contact_gap": scene.contact_gap, "skin": scene.skin, "max_overlap": scene.max_overlap,
              "needs_pairs": float(needs_pairs), "box_steps": box_steps, "tm_par": tm[1], "rm_par": rm[1], "h_min": m.law[4],
              "team_contacts": TEAM_CONTACTS}  # fmt: skip
    return np.array([values[k] for k in PARAMS], dtype=np.float64)


class CpuFlexibleBackend(NumpyFlexibleBackend):
    """The flexible model's backend interface with the step loop compiled for the host (see the module docstring)."""

    name = "cpu"

    def __init__(self, scene, state: FlexibleState):
        if scene.precision != "float64":
            raise ValueError(f"the flexible cpu backend runs in float64 only, got precision {scene.precision!r}")
        self.scene = scene
        self.models = replica_models(scene)  # per replica: its friction and attraction (its row of the parameters)
        self.model = m = self.models[0]  # the constants every replica shares
        self.protocol = scene.protocol
        self.box0 = np.asarray(scene.box, dtype=float)
        self.box_steps = self.protocol.box_update_steps(scene.dt)
        self.needs_pairs = scene.pairs_interact
        self.pair_builds = 0
        R, F, N = state.n_replicas, m.F, m.N
        self._st = state.copy()
        for name in STATE_FIELDS:
            setattr(self._st, name, np.ascontiguousarray(getattr(self._st, name), dtype=np.float64))
        M, J = F * N, N - 1
        self._ev = {"u": (R, M, 3), "omega": (R, M, 3), "X": (R, F, J, 3), "Y": (R, F, J, 3), "theta": (R, F, J), "phi": (R, F, J),
                    "normal_force": (R, M, 3), "friction_force": (R, M, 3), "virial": (R, 3, 3), "info": (R, I_STRIDE)}  # fmt: skip
        self._ev = {k: np.zeros(shape) for k, shape in self._ev.items()}
        params = np.stack([engine_parameters(scene, model, self.needs_pairs, self.box_steps) for model in self.models])
        self._open_engine(params, R)
        self._evaluate_current()
        self._check(self._st, self._eval, last_good=None)

    def _open_engine(self, params: np.ndarray, replicas: int) -> None:
        """The compiled engine of ``replicas`` replicas with their parameter vectors PARAMS (``params`` (R, P_COUNT)
        float64; a subclass may run another engine over the same arrays: backends/cupy_flexible_step.py)."""
        self._lib = load_flexible_engine()
        self.threads = int(self._lib.fpf_threads())
        self._handle = self._lib.fpf_create(_ptr(params), replicas)
        weakref.finalize(self, self._lib.fpf_destroy, self._handle)

    # ---- arrays ---------------------------------------------------------------------------------------------------
    @property
    def state(self) -> FlexibleState:
        return self._st.copy()

    def _pointers(self):
        arrays = [getattr(self._st, k) for k in STATE_FIELDS] + list(self._ev.values())
        table = (ctypes.c_void_p * len(arrays))(*[a.ctypes.data for a in arrays])
        self._table = table  # kept alive for the call
        return ctypes.cast(table, ctypes.c_void_p)

    def _evaluate_current(self) -> None:
        """Evaluate the current state anew (lists rebuilt), as after a restore."""
        self._lib.fpf_evaluate(self._handle, self._pointers(), float(self.shear_rate(self._st.step)))

    def _restore(self, st: FlexibleState) -> None:
        for name in STATE_FIELDS:
            getattr(self._st, name)[...] = getattr(st, name)
        self._st.step, self._st.has_history = st.step, st.has_history
        self._evaluate_current()

    @property
    def _eval(self) -> list[Evaluation]:
        """The current evaluation of each replica as NumPy's Evaluation (copies; ``friction`` holds no contact details)."""
        ev, out = self._ev, []
        for r in range(self._st.n_replicas):
            info = ev["info"][r]
            worst = None if info[I_WORST_I] < 0 else (int(info[I_WORST_I]), int(info[I_WORST_J]))
            out.append(Evaluation(
                **{k: ev[k][r].copy() for k in ("u", "omega", "X", "Y", "theta", "phi", "normal_force", "friction_force", "virial")},
                min_gap=float(info[I_MIN_GAP]), worst_pair=worst, contacts=int(info[I_CONTACTS]),
                overlaps=int(info[I_OVERLAPS]), capped=int(info[I_CAPPED]), friction_candidates=int(info[I_CANDIDATES]), friction_contacts=int(info[I_HELD]), friction_passes=int(info[I_PASSES]),
                friction=FrictionContacts.empty()))  # fmt: skip
        return out

    def observe(self):
        """The records of the current state (rows made by the engine from its current evaluation)."""
        rows = np.zeros((self._st.n_replicas, REC_STRIDE))
        st = self._st
        self._lib.fpf_record(self._handle, self._pointers(), st.step, float(self.shear_rate(st.step)), _ptr(rows))
        return [self._record_from_row(r, row) for r, row in enumerate(rows)]

    def _record_from_row(self, r: int, row: np.ndarray):
        """The FlexibleSeriesRecord of replica r from an engine record row (REC_*)."""
        pp = np.empty((3, 3))
        for k, (a, b) in enumerate(_PP):
            pp[a, b] = pp[b, a] = row[REC_PP + k]
        q = pp / self.model.M - np.eye(3) / 3.0  # physics.order.q_tensor from the summed p p
        return self._make_record(
            r, int(row[REC_STEP]), row[REC_BOX:REC_BOX + 3], float(row[REC_RATE]), row[REC_VIRIAL:REC_VIRIAL + 9].reshape(3, 3),
            row[REC_BRACKET:REC_BRACKET + 9].reshape(3, 3), float(order_parameter(np.linalg.eigvalsh(q)[-1])),
            float(row[REC_ENERGY] / self.model.F), float(row[REC_MIN_GAP]), int(row[REC_CONTACTS]), int(row[REC_HELD]),
            int(row[REC_OVERLAPS]), int(row[REC_CAPPED]))  # fmt: skip

    # ---- stepping -------------------------------------------------------------------------------------------------
    def advance(self, target_step: int):
        """Steps to ``target_step`` in one engine call; the records of its steps k % series_every == 0."""
        step = self._st.step
        if target_step <= step:
            return []
        every = self.scene.series_every_steps
        rows = self._run(target_step - step, len(range(-(-step // every) * every, target_step, every)))
        return [self._record_from_row(r, rows[j, r]) for j in range(rows.shape[0]) for r in range(rows.shape[1])]

    def _schedule(self, step0: int, n: int):
        """Shear rates of steps step0 .. step0 + n and the protocol's box after each of the n steps (NaN: unchanged)."""
        rates = np.array([self.shear_rate(k) for k in range(step0, step0 + n + 1)], dtype=np.float64)
        boxes = np.full((n, 3), np.nan)
        if self.box_steps:
            for k in range(step0 + 1, step0 + n + 1):
                if k % self.box_steps == 0:
                    boxes[k - step0 - 1] = self.box0 * self.protocol.box_scale(k * self.scene.dt)
        return rates, boxes

    def _call(self, n: int, n_records: int = 0):
        """n steps in one engine call; returns the outcome (R, O_STRIDE) and the record rows (n_records, R, REC_STRIDE)."""
        st = self._st
        rates, boxes = self._schedule(st.step, n)
        outcome = np.zeros((st.n_replicas, O_STRIDE), dtype=np.int64)
        rows = np.zeros((n_records, st.n_replicas, REC_STRIDE))
        self._lib.fpf_advance(self._handle, self._pointers(), st.step, n, int(st.has_history), _ptr(rates), _ptr(boxes),
                              self.scene.series_every_steps, _ptr(rows), n_records, _ptr(outcome))  # fmt: skip
        return outcome, rows

    def _run(self, n: int, n_records: int) -> np.ndarray:
        start = self._st.copy()
        start_ev = {k: v.copy() for k, v in self._ev.items()}
        outcome, rows = self._call(n, n_records)
        self.pair_builds += int(outcome[:, O_BUILDS].sum())
        bad = outcome[:, O_BAD] != 0
        if not np.any(bad):
            self._st.step += n
            self._st.has_history = True
            return rows
        # replay to the step before the first failure, exactly; then the failing step, checked as NumPy does
        fail = start.step + int(outcome[bad, O_STEPS].min())
        self._restore(start)
        for k, v in start_ev.items():
            self._ev[k][...] = v
        if fail - 1 > start.step:
            self._call(fail - 1 - start.step)
            self._st.step, self._st.has_history = fail - 1, True
        last_good = self._st.copy()
        self._call(1)
        failing = self._st.copy()
        failing.step, failing.has_history = fail, True
        evals = self._eval
        self._restore(last_good)
        self._check(failing, evals, last_good=last_good)
        raise RuntimeError(f"the cpu engine reported a failed check at step {fail} that the NumPy check does not confirm")
