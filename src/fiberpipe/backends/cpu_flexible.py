"""The compiled CPU backend of the flexible (linked-spherocylinder) model: float64, the host's cores.

``CpuFlexibleBackend`` has the interface of ``NumpyFlexibleBackend`` (backends/numpy_flexible.py; advance,
observe, state, pair_builds, BlowUp with the same diagnosis) and runs its step in C++ (kernels/host_flexible.cpp,
built once by cpu_build and loaded with ctypes): the per-segment bodies of kernels/flexible.cu (frames, pair
forces, restoring torques, known velocities, joint solve) and, written in the NumPy backend's operation order,
the Verlet list, the static-friction solve with Coulomb's rule, AB2, the Lees-Edwards wrap, regrowth and the
protocol's box changes, for every replica (one OpenMP thread a replica).

* One engine call advances to the next series record (every ``output.series_every`` steps); the records are made
  here by the NumPy backend's code (``_record``) from the evaluation arrays the engine fills, and the protocol's
  shear rates and box targets of the steps of a call come from ``engine/protocol.py``, so both stay in one place.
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

from ..engine.flexible import Evaluation, FlexibleModel, FlexibleState, FrictionContacts
from ..physics import flexible as fx
from .cpu_build import load_library
from .numpy_flexible import NumpyFlexibleBackend

SOURCES = ("host_flexible.cpp", "flexible.cu", "flexible_step.cuh", "friction.cuh", "physics.cuh")
PARAMS = ("N", "F", "l", "k_b", "k_t", *(f"r_eq{k}" for k in range(9)), "f_rep", "a_rep", "f_att", "a_att", "h_nor", "h_fric",
          "mu", "iterations", "c1", "c0", "shape", "tm_perp", "tm_diff", "rm_perp", "rm_diff", "c2", "inv_ya", "inv_xa", "dt",
          "contact_gap", "skin", "max_overlap", "needs_pairs", "box_steps", "tm_par", "rm_par")  # fmt: skip
"""The engine's parameter vector, in the order of host_flexible.cpp's Param."""
I_MIN_GAP, I_WORST_I, I_WORST_J, I_CONTACTS, I_CANDIDATES, I_HELD, I_PASSES = range(7)
I_STRIDE = 8
O_STEPS, O_BAD, O_BUILDS, O_STRIDE = 0, 1, 2, 4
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
        lib.fpf_advance.argtypes, lib.fpf_advance.restype = [p, p, ll, ll, i, p, p, p], None
        if lib.fpf_param_count() != len(PARAMS):
            raise RuntimeError(f"host_flexible.cpp has {lib.fpf_param_count()} parameters, cpu_flexible.py {len(PARAMS)}")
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
              "needs_pairs": float(needs_pairs), "box_steps": box_steps, "tm_par": tm[1], "rm_par": rm[1]}  # fmt: skip
    return np.array([values[k] for k in PARAMS], dtype=np.float64)


class CpuFlexibleBackend(NumpyFlexibleBackend):
    """The flexible model's backend interface with the step loop compiled for the host (see the module docstring)."""

    name = "cpu"

    def __init__(self, scene, state: FlexibleState):
        if scene.precision != "float64":
            raise ValueError(f"the flexible cpu backend runs in float64 only, got precision {scene.precision!r}")
        self.scene = scene
        self.model = m = FlexibleModel(scene)
        self.protocol = scene.protocol
        self.box0 = np.asarray(scene.box, dtype=float)
        self.box_steps = self.protocol.box_update_steps(scene.dt)
        can_touch = scene.n_fibers > 1 or scene.segments > 2
        self.needs_pairs = can_touch and (scene.f_rep > 0 or scene.attraction > 0)
        self.pair_builds = 0
        R, F, N = state.n_replicas, m.F, m.N
        self._st = state.copy()
        for name in STATE_FIELDS:
            setattr(self._st, name, np.ascontiguousarray(getattr(self._st, name), dtype=np.float64))
        M, J = F * N, N - 1
        self._ev = {"u": (R, M, 3), "omega": (R, M, 3), "X": (R, F, J, 3), "Y": (R, F, J, 3), "theta": (R, F, J), "phi": (R, F, J),
                    "normal_force": (R, M, 3), "friction_force": (R, M, 3), "virial": (R, 3, 3), "info": (R, I_STRIDE)}  # fmt: skip
        self._ev = {k: np.zeros(shape) for k, shape in self._ev.items()}
        self._open_engine(engine_parameters(scene, m, self.needs_pairs, self.box_steps), R)
        self._evaluate_current()
        self._check(self._st, self._eval, last_good=None)

    def _open_engine(self, params: np.ndarray, replicas: int) -> None:
        """The compiled engine of ``replicas`` replicas with the parameter vector PARAMS (a subclass may run another
        engine over the same arrays: backends/cupy_flexible_step.py)."""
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
        return self._evaluations(copy=True)

    def _evaluations(self, copy: bool) -> list[Evaluation]:
        ev, out = self._ev, []
        take = (lambda a: a.copy()) if copy else (lambda a: a)
        for r in range(self._st.n_replicas):
            info = ev["info"][r]
            worst = None if info[I_WORST_I] < 0 else (int(info[I_WORST_I]), int(info[I_WORST_J]))
            out.append(Evaluation(
                u=take(ev["u"][r]), omega=take(ev["omega"][r]), X=take(ev["X"][r]), Y=take(ev["Y"][r]), theta=take(ev["theta"][r]),
                phi=take(ev["phi"][r]), normal_force=take(ev["normal_force"][r]), friction_force=take(ev["friction_force"][r]),
                virial=take(ev["virial"][r]), min_gap=float(info[I_MIN_GAP]), worst_pair=worst, contacts=int(info[I_CONTACTS]),
                friction_candidates=int(info[I_CANDIDATES]), friction_contacts=int(info[I_HELD]), friction_passes=int(info[I_PASSES]),
                friction=FrictionContacts.empty()))  # fmt: skip
        return out

    def observe(self):
        """The records of the current state (made from the engine's arrays in place, before the next call)."""
        return [self._record(r, self._st, ev) for r, ev in enumerate(self._evaluations(copy=False))]

    # ---- stepping -------------------------------------------------------------------------------------------------
    def advance(self, target_step: int):
        records = []
        every = self.scene.series_every_steps
        while self._st.step < target_step:
            step = self._st.step
            if step % every == 0:
                records.extend(self.observe())
            self._run(min(target_step, (step // every + 1) * every) - step)
        return records

    def _schedule(self, step0: int, n: int):
        """Shear rates of steps step0 .. step0 + n and the protocol's box after each of the n steps (NaN: unchanged)."""
        rates = np.array([self.shear_rate(k) for k in range(step0, step0 + n + 1)], dtype=np.float64)
        boxes = np.full((n, 3), np.nan)
        if self.box_steps:
            for k in range(step0 + 1, step0 + n + 1):
                if k % self.box_steps == 0:
                    boxes[k - step0 - 1] = self.box0 * self.protocol.box_scale(k * self.scene.dt)
        return rates, boxes

    def _call(self, n: int) -> np.ndarray:
        st = self._st
        rates, boxes = self._schedule(st.step, n)
        outcome = np.zeros((st.n_replicas, O_STRIDE), dtype=np.int64)
        self._lib.fpf_advance(self._handle, self._pointers(), st.step, n, int(st.has_history), _ptr(rates), _ptr(boxes), _ptr(outcome))
        return outcome

    def _run(self, n: int) -> None:
        start = self._st.copy()
        start_ev = {k: v.copy() for k, v in self._ev.items()}
        outcome = self._call(n)
        self.pair_builds += int(outcome[:, O_BUILDS].sum())
        bad = outcome[:, O_BAD] != 0
        if not np.any(bad):
            self._st.step += n
            self._st.has_history = True
            return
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
