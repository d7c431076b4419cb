"""The whole step of the flexible (linked-spherocylinder) model on the device (issue 15): float64, one CUDA device.

``DeviceStepFlexibleBackend`` is ``CpuFlexibleBackend`` (backends/cpu_flexible.py: the arrays of the state and
evaluation, the records made from the engine's rows, the protocol's schedule, the exact replay of a blow-up) with
the compiled CPU engine replaced by kernels/flexible_step.cu: one thread block per replica does a whole
``advance`` with no host decision inside (AB2, Lees-Edwards wrap with history shift, regrowth, box changes, the
Verlet list with its drift-triggered rebuild, the evaluation with static friction, the NaN / overlap check, the
series record rows of its record steps into a device buffer), over the same code as the CPU engine (flexible.cu,
flexible_step.cuh, friction.cuh), so the two agree to the last bits (tests/test_gpu_flexible_step.py).

* The state lives on the device between calls; it is uploaded after a restore and downloaded after every call
  (a replay starts from the host copies).
* The Verlet list, the cells and the friction contacts live in per-replica scratch of fixed capacities
  (``capacity``: pairs, cells, friction blocks, the dense entries of the friction groups solved in one pass); a replica that would
  outgrow one stops (BAD_CAPACITY), the scratch is grown and the call replayed from its start (exact: a rebuild
  only adds or removes pairs that carry no force), so a friction group is never solved partly.

Importing this module raises ImportError when cupy or a CUDA device is missing (via cupy_backend).
"""
from __future__ import annotations

import time

import numpy as np

from .cpu_flexible import O_BAD, O_STRIDE, PARAMS, REC_STRIDE, STATE_FIELDS, CpuFlexibleBackend
from .cupy_backend import cp, float64_kernels
from .kernel_source import FLEXIBLE_STEP_KERNELS

BAD_CAPACITY = 3  # flexible_step.cuh Bad
MODE_ADVANCE, MODE_FRESH, MODE_RECORD = 0, 1, 2  # flexible_step.cu Mode
THREADS = 128
"""Threads of a replica's block."""
TEAM_LANES = 32
"""Threads of a team (flexible_step.cu FP_TEAM_LANES: a warp), which solves one large friction group; a block holds
whole teams."""
PHASES = ("step", "list", "forces", "rates, candidates", "friction setup", "friction passes", "joint solve", "velocities",
          "check", "record")
"""The phases of flexible_step.cu's clocks (enum Clock), in order."""


def load_step_kernels() -> dict:
    """The compiled kernels of flexible_step.cu (float64, no fused multiply-add; cached per process)."""
    return float64_kernels("flexible_step.cu", FLEXIBLE_STEP_KERNELS)


def _address(a) -> int:
    data = a.data
    return int(data.ptr) if hasattr(data, "ptr") else int(a.ctypes.data)


class DeviceStepFlexibleBackend(CpuFlexibleBackend):
    """The flexible model's backend interface with every part of the step on the device (see the module docstring)."""

    name = "cupy"
    phases = PHASES

    def _open_engine(self, params: np.ndarray, replicas: int) -> None:
        self._kernels = load_step_kernels()
        self.threads = THREADS
        self._params = cp.asarray(params)
        self._replicas = replicas
        M = self.model.F * self.model.N
        self.capacity = np.array([max(1024, 8 * M), max(64, M), max(4096, 32 * M), 4096], dtype=np.int64)
        """pairs, cells, friction blocks, dense entries of a pass's friction groups (flexible_step.cu Capacity)"""
        self._device = None
        self.device_seconds = 0.0
        """wall time of the kernels (launch to synchronise), for the host share of a step (benchmarks/flexible_gpu.py)"""
        self._allocate()

    def _allocate(self) -> None:
        """Zeroed scratch for the current capacities (the lists are rebuilt by the next fresh evaluation)."""
        sizes = cp.zeros(2, dtype=np.int64)
        self._capacity = cp.asarray(self.capacity)
        self._kernels["k_flexible_layout"]((1,), (1,), (self._params, self._capacity, sizes))
        real, whole = (int(x) for x in cp.asnumpy(sizes))
        self._rscratch = cp.zeros(self._replicas * real, dtype=np.float64)
        self._iscratch = cp.zeros(self._replicas * whole, dtype=np.int64)

    @property
    def team_contacts(self) -> int:
        """Friction groups of at least this many contacts are solved by a warp, smaller ones by one thread
        (cpu_flexible.TEAM_CONTACTS unless set); the bits do not depend on it."""
        return int(cp.asnumpy(self._params[0, PARAMS.index("team_contacts")]))

    @team_contacts.setter
    def team_contacts(self, contacts: int) -> None:
        if int(contacts) != contacts or contacts < 1:
            raise ValueError(f"team_contacts must be an integer >= 1, not {contacts!r}")
        self._params[:, PARAMS.index("team_contacts")] = float(contacts)

    def phase_ticks(self) -> np.ndarray:
        """The time of each phase (PHASES) since the scratch was allocated, summed over the replicas: flexible_step.cu's
        clocks, at the start of every replica's integer scratch (SM cycles on a card; differences of two calls time
        a window)."""
        return cp.asnumpy(self._iscratch.reshape(self._replicas, -1)[:, : len(PHASES)]).sum(axis=0).astype(float)

    # ---- the arrays on the device ------------------------------------------------------------------------------------
    def _host_arrays(self) -> list[np.ndarray]:
        return [getattr(self._st, k) for k in STATE_FIELDS] + list(self._ev.values())

    def _upload(self) -> None:
        host = self._host_arrays()
        if self._device is None:
            self._device = [cp.asarray(a) for a in host]
            self._table = cp.asarray(np.array([_address(d) for d in self._device], dtype=np.uint64))
        else:
            for d, a in zip(self._device, host):
                d[...] = cp.asarray(a)

    def _download(self) -> None:
        for d, a in zip(self._device, self._host_arrays()):
            a[...] = cp.asnumpy(d)

    def _launch(self, step0: int, n: int, history: bool, mode: int, rates: np.ndarray, boxes: np.ndarray, n_records: int = 0):
        """One k_flexible_advance over every replica, the arrays downloaded after; the outcome (R, O_STRIDE) and the
        record rows (n_records, R, REC_STRIDE)."""
        outcome = cp.zeros((self._replicas, O_STRIDE), dtype=np.int64)
        rows = cp.zeros((max(n_records, 1), self._replicas, REC_STRIDE), dtype=np.float64)
        args = (np.int32(self._replicas), self._params, self._table, self._rscratch, self._iscratch, self._capacity, np.int64(step0),
                np.int64(n), np.int32(history), np.int32(mode), cp.asarray(np.ascontiguousarray(rates, dtype=np.float64)),
                cp.asarray(np.ascontiguousarray(boxes, dtype=np.float64)), np.int64(self.scene.series_every_steps), rows,
                np.int64(n_records), outcome)  # fmt: skip
        if self.threads <= 0 or self.threads % TEAM_LANES:
            raise ValueError(f"threads of a block must be a positive multiple of {TEAM_LANES} (a warp), not {self.threads}")
        t0 = time.perf_counter()
        self._kernels["k_flexible_advance"]((self._replicas,), (self.threads,), args)
        cp.cuda.Device().synchronize()
        self.device_seconds += time.perf_counter() - t0
        self._download()
        return cp.asnumpy(outcome), cp.asnumpy(rows)[:n_records]

    # ---- the engine calls of CpuFlexibleBackend ---------------------------------------------------------------------
    def _evaluate_current(self) -> None:
        self._upload()
        rates = np.array([self.shear_rate(self._st.step)], dtype=np.float64)
        outcome, _ = self._launch(self._st.step, 0, False, MODE_FRESH, rates, np.zeros((1, 3)))
        if np.any(outcome[:, O_BAD] == BAD_CAPACITY):
            self._grow()
            self._evaluate_current()

    def _grow(self) -> None:
        """Every capacity larger (the one that overflowed is not reported; the dense matrix grows with its side squared)."""
        self.capacity *= np.array([2, 2, 2, 4], dtype=np.int64)
        self._allocate()

    def observe(self):
        """The records of the current state (rows made on the device from its current evaluation)."""
        st = self._st
        rates = np.array([self.shear_rate(st.step)], dtype=np.float64)
        rows = self._launch(st.step, 0, st.has_history, MODE_RECORD, rates, np.zeros((1, 3)), 1)[1][0]
        return [self._record_from_row(r, row) for r, row in enumerate(rows)]

    def _call(self, n: int, n_records: int = 0):
        start = self._st.copy()
        while True:
            rates, boxes = self._schedule(start.step, n)
            outcome, rows = self._launch(start.step, n, start.has_history, MODE_ADVANCE, rates, boxes, n_records)
            if not np.any(outcome[:, O_BAD] == BAD_CAPACITY):
                return outcome, rows
            self._grow()
            self._restore(start)
