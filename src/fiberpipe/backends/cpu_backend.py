"""The compiled CPU backend: the GPU kernels' per-fiber bodies (kernels/rigid.cu) run by a C++ step loop on the
host (kernels/host_engine.cpp, built once by cpu_build and loaded with ctypes), for R replicas at once.

* one ``advance`` is one call into the engine, whatever the number of steps: integration, Verlet rebuilds, the
  series records and the blow-up checks all happen inside the compiled loop, over OpenMP threads;
* the state lives in numpy arrays owned here (the 4-wide padded rows of the GPU backend), so ``state`` is a copy
  and a restore is a copy back; forces, lists and cells live in the engine;
* float64 follows the NumPy reference to rounding (same operation order, no contraction; sums in fiber order
  by one thread, so the bits do not depend on the number of threads), noise is the same counter-based stream;
* the inertial model (``mass > 0``, appendix A) advances the velocities (``velocity_prev``, ``angular_velocity``)
  by the exact per-axis OU update of kernels/inertial.cuh instead of AB2;
* on NaN, runaway overlap or an orientation jump the engine stops at the failing step; the call is then replayed
  from its start to the step before, exactly (counter-based noise, lists that only add zeros), and that state
  becomes ``BlowUp.last_good`` with the NumPy backend's diagnosis (rigid_layout.raise_blowup).
"""
from __future__ import annotations

import ctypes

import numpy as np

from .cpu_build import REAL_SUFFIX, load_engine
from .rigid_layout import R_STRIDE, inertial_rows, kernel_constants, raise_blowup, records_from_rows
from ..engine.rigid import RigidModel
from ..engine.series import SeriesRecord
from ..engine.state import State
from ..physics import quaternion

E_OFF, E_STRAIN, E_ELAPSED, E_STRIDE = 0, 1, 2, 4  # per-replica doubles (kernels/host_engine.cpp, EngineRep)
X_STEPS, X_BAD, X_BAD_STEP, X_BUILDS, X_RECORDS, X_STRIDE = 0, 1, 2, 3, 4, 8  # fpe_advance's result


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(a.ctypes.data)


class CpuBackend:
    """The backend interface of fiberpipe.backends, compiled for the host (rigid model, with or without inertia)."""

    name = "cpu"

    def __init__(self, scene, state: State, *, precision: str | None = None):
        self.scene = scene
        self.model = RigidModel(scene)
        self.precision = precision or scene.precision
        if self.precision not in REAL_SUFFIX:
            raise ValueError(f"precision must be 'float32' or 'float64', got {self.precision!r}")
        self.dtype = np.dtype(np.float32 if self.precision == "float32" else np.float64)
        self._lib = load_engine()
        self._fn = {k: getattr(self._lib, f"fpe_{k}_{REAL_SUFFIX[self.precision]}")
                    for k in ("create", "destroy", "reset", "observe", "advance", "lists", "inertial")}
        self.R, self.N = state.n_replicas, state.n_fibers
        it = scene.interaction  # as NumpyBackend: no pair search when no pair can interact
        self.needs_pairs = scene.n_fibers > 1 and (it.f_rep > 0 or it.f_att > 0)
        self.every = int(scene.series_every_steps)
        self.constants = kernel_constants(scene, self.model, state.box, self.N)
        self.threads = int(self._lib.fpe_threads())
        RN = self.R * self.N
        self.inertial = scene.mass > 0.0
        self._arrays = {k: np.zeros((RN, 4), dtype=self.dtype) for k in ("pos", "pax", "quat", "vprev", "qprev", "omega")}
        self._arrays["shift"] = np.zeros((RN, 4))
        self._arrays["rep"] = np.zeros((self.R, E_STRIDE))
        a = self._arrays
        c = self.constants
        self._engine = self._fn["create"](
            self.R, self.N, _ptr(c.prm), _ptr(c.rprm), _ptr(c.rint), c.total_cells, self.every, int(scene.brownian),
            int(self.needs_pairs), *(_ptr(a[k]) for k in ("pos", "pax", "quat", "vprev", "qprev", "shift", "rep")))
        if self.inertial:
            self._inertial_rows = inertial_rows(scene, self.model)
            self._fn["inertial"](self._engine, _ptr(self._inertial_rows), _ptr(a["omega"]))
        self._result = np.zeros(X_STRIDE, dtype=np.int64)
        self.pair_builds = 0
        self._builds_base = 0  # pair_builds minus the engine's count (which also counts the builds of replays)
        self._upload(state)
        if self._reset():
            raise_blowup(scene, self.model, self.state, None, initial=True)

    def __del__(self):
        engine = getattr(self, "_engine", None)
        if engine:
            self._fn["destroy"](engine)
            self._engine = None

    # ---- state -------------------------------------------------------------------------------------------------------
    def _upload(self, state: State) -> None:
        a, RN = self._arrays, self.R * self.N

        def put(name, value):
            a[name][...] = 0
            v = np.asarray(value, dtype=np.float64).reshape(RN, -1)
            a[name][:, : v.shape[1]] = v

        put("pos", state.position)
        put("quat", state.quaternion)
        # p as the kernels compute it (quaternion.axis of the stored quaternion)
        put("pax", quaternion.axis(np.asarray(state.quaternion, dtype=self.dtype).astype(np.float64)))
        put("vprev", state.velocity_prev)
        put("qprev", state.quaternion_rate_prev)
        put("omega", state.angular_velocity)
        put("shift", state.unwrap_shift)
        a["rep"][...] = 0
        a["rep"][:, E_OFF] = np.asarray(state.le_offset, dtype=np.float64)
        a["rep"][:, E_STRAIN] = np.asarray(state.strain, dtype=np.float64)
        self.step = int(state.step)
        self.has_history = bool(state.has_history)

    def _reset(self) -> int:
        """Fresh lists and the forces of the current state; returns the blow-up bits (NaN 1, overlap 2)."""
        return int(self._fn["reset"](self._engine))

    @property
    def state(self) -> State:
        a, R, N = self._arrays, self.R, self.N
        f = lambda name, w: np.array(a[name][:, :w], dtype=np.float64).reshape(R, N, w)  # noqa: E731
        return State(position=f("pos", 3), quaternion=f("quat", 4), velocity_prev=f("vprev", 3), quaternion_rate_prev=f("qprev", 4),
                     unwrap_shift=f("shift", 3), box=self.constants.box.copy(), le_offset=a["rep"][:, E_OFF].copy(),
                     strain=a["rep"][:, E_STRAIN].copy(), step=self.step, has_history=self.has_history,
                     angular_velocity=f("omega", 3))

    def neighbour_rows(self) -> list[list[int]]:
        """The engine's Verlet rows (for tests): the sorted neighbours of each fiber g = r N + n."""
        RN = self.R * self.N
        count = np.zeros(RN, dtype=np.int32)
        self._fn["lists"](self._engine, ctypes.c_void_p(0), _ptr(count), 0)
        cap = max(1, int(count.max(initial=0)))
        rows = np.zeros((RN, cap), dtype=np.int32)
        self._fn["lists"](self._engine, _ptr(rows), _ptr(count), cap)
        return [rows[g, : count[g]].tolist() for g in range(RN)]

    # ---- stepping ------------------------------------------------------------------------------------------------------
    def _run(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """n_steps in one engine call; returns (result, record rows (records, R, R_STRIDE))."""
        first = -(-self.step // self.every) * self.every
        n_rec = max(0, -(-(self.step + n_steps - first) // self.every))
        rows = np.zeros((max(n_rec, 1), self.R, R_STRIDE))
        self._fn["advance"](self._engine, self.step, int(self.has_history), n_steps, _ptr(rows), n_rec, _ptr(self._result))
        done = int(self._result[X_STEPS])
        self.pair_builds = self._builds_base + int(self._result[X_BUILDS])
        if done:
            self.step += done
            self.has_history = True
        return self._result.copy(), rows[: int(self._result[X_RECORDS])]

    def advance(self, target_step: int) -> list[SeriesRecord]:
        n = int(target_step) - self.step
        if n <= 0:
            return []
        start = self.step
        snapshot = {k: v.copy() for k, v in self._arrays.items()}, self.step, self.has_history
        result, rows = self._run(n)
        if result[X_BAD]:
            self._blowup(snapshot, int(result[X_BAD_STEP]))
        steps = range(-(-start // self.every) * self.every, self.step, self.every)
        return records_from_rows(self.scene, self.model, self.constants.box, self.N, np.tile(np.arange(self.R), len(steps)),
                                 np.repeat(np.asarray(steps, dtype=np.int64), self.R), rows[:len(steps)].reshape(-1, R_STRIDE))

    def observe(self) -> list[SeriesRecord]:
        rows = np.zeros((self.R, R_STRIDE))
        self._fn["observe"](self._engine, self.step, int(self.has_history), _ptr(rows))
        return records_from_rows(self.scene, self.model, self.constants.box, self.N, np.arange(self.R), [self.step] * self.R, rows)

    # ---- blow-ups --------------------------------------------------------------------------------------------------------
    def _restore(self, snapshot) -> None:
        arrays, self.step, self.has_history = snapshot
        for k, v in arrays.items():
            np.copyto(self._arrays[k], v)
        self._reset()

    def _blowup(self, snapshot, bad_step: int) -> None:
        """Replay the call to the step before ``bad_step`` and raise BlowUp with that state as last_good."""
        builds = self.pair_builds
        self._restore(snapshot)
        if bad_step - 1 > self.step:
            self._run(bad_step - 1 - self.step)
        last_good = self.state
        self._run(1)
        failed = self.state
        # leave the backend at the last good state, as the NumPy backend does
        self._upload(last_good)
        self._reset()
        self._builds_base = builds - int(self._result[X_BUILDS])
        self.pair_builds = builds
        raise_blowup(self.scene, self.model, failed, last_good,
                     unexplained=f"the CPU engine flagged a blow-up at step {failed.step} that the host check does not"
                                 f" reproduce ({self.precision} rounding near a threshold)")
