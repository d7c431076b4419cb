"""The CuPy RawKernel backend: the NumPy reference step on the GPU, for R replicas at once.

Design (docs/gpu.md has the full account):

* the kernels in ``fiberpipe/kernels`` (``rigid.cu`` with ``physics.cuh`` and ``philox.cuh``) mirror
  physics/*.py and the engine one function at a time; the float64 build keeps NumPy's operation order and is
  compiled with ``--fmad=false``, so it follows the reference to rounding (tests/test_gpu_backend.py);
* a step is two launches over all replicas (integrate; forces, with the Verlet rebuild of each fiber's row
  where its replica's drift criterion fired; the split integrator's k_stiff_share between them, which then does
  the rebuild; ``merged=False`` gives the earlier step with a k_build_list launch before them) with every
  changing scalar in device memory, so runs of ``graph_steps`` steps are captured once in a CUDA graph and
  replayed; the host reads one flag word every ``check_every`` steps;
* the inertial model (``mass > 0``, appendix A): k_integrate advances the velocities (``velocity_prev`` in the
  vprev slot, ``angular_velocity``) by the exact per-axis OU update of kernels/inertial.cuh instead of AB2, with
  the coefficient rows of rigid_layout.inertial_rows;
* the state arrays are cell-ordered: after every chunk in which a Verlet list was rebuilt the fibers of each replica
  are sorted by cell (``_sort_by_cell``; ``perm`` / ``inv`` map slots to original indices and back), so that a
  warp's fibers and their neighbours sit in nearby slots; the noise counter, every sum's order and the records
  follow the original indices, so trajectories and records are bitwise those of the unsorted layout
  (``cell_order=False``), and ``state`` / checkpoints are in original order;
* the state is kept in the scene's precision (``float32`` or ``float64``); the Lees-Edwards offset, strain,
  unwrap shifts, the Box-Muller transform and every stress / virial accumulator are float64 in both;
* failures are found after the fact and replayed exactly (noise is counter-based and all sums have a fixed
  order): on a full neighbour or cell list the chunk is redone from its snapshot with larger lists; on NaN or
  runaway overlap the chunk is replayed to the step before the failure, which becomes ``BlowUp.last_good``.

Importing this module raises ImportError when cupy or a CUDA device is missing (Model.backend reports it).
"""
from __future__ import annotations

import math

import numpy as np

try:
    import cupy as cp
except Exception as exc:  # pragma: no cover - depends on the host
    raise ImportError(f"cupy is not installed or cannot load ({exc}); install fiberpipe[gpu]") from exc

try:
    if cp.cuda.runtime.getDeviceCount() < 1:  # pragma: no cover
        raise ImportError("no CUDA device is visible")
except ImportError:
    raise
except Exception as exc:  # pragma: no cover - CUDARuntimeError without a driver
    raise ImportError(f"no usable CUDA device ({exc})") from exc

from .kernel_source import compile_options, kernel_source, rigid_name_expressions
from .rigid_layout import R_STEP_F, R_STEP_I, R_STRIDE, inertial_rows, kernel_constants, raise_blowup, records_from_rows
from ..engine.rigid import RigidModel
from ..engine.series import SeriesRecord
from ..engine.state import State

# ---- layouts (keep in sync with kernels/rigid.cu; the parameter and record layouts are in rigid_layout) -------------
REP_OFF_A, REP_OFF_B, REP_STRAIN, REP_ELAPSED = range(4)
REP_STRIDE = 4
RU_DMAX2, RU_REBUILD, RU_FORCE_REBUILD, RU_TICKET_A, RU_TICKET_B, RU_DMAX2_B = range(6)
RU_STRIDE = 8
C_STEP, C_STEP_NEXT, C_HIST, C_HIST_NEXT, C_BUILDS = range(5)
F_BAD, F_BAD_STEP, F_LIST_NEED, F_CELL_NEED = range(4)
PARTIAL_STRIDE = 16
NO_STEP = np.uint64(0xFFFFFFFFFFFFFFFF)

_MODULES: dict = {}


def load_module(dtype, extra=()):
    """The compiled RawModule for one real type (cached per process)."""
    dtype = np.dtype(dtype)
    key = (dtype.str, tuple(extra))
    if key not in _MODULES:
        names = rigid_name_expressions(dtype)
        mod = cp.RawModule(code=kernel_source(), options=compile_options(dtype, extra), name_expressions=list(names.values()))
        _MODULES[key] = {k: mod.get_function(v) for k, v in names.items()}
    return _MODULES[key]


def float64_kernels(main: str, names: tuple[str, ...]) -> dict:
    """The extern "C" kernels ``names`` of ``main`` (flexible.cu, flexible_step.cu), float64 without fused multiply-add
    (cached per process)."""
    key = (main, tuple(names))
    if key not in _MODULES:
        mod = cp.RawModule(code=kernel_source(main), options=compile_options(np.float64))
        _MODULES[key] = {name: mod.get_function(name) for name in names}
    return _MODULES[key]


def _i32(x):
    return np.int32(x)


class CupyBackend:
    """The backend interface of fiberpipe.backends on one CUDA device (all replicas batched)."""

    name = "cupy"

    def __init__(self, scene, state: State, *, precision: str | None = None, graph_steps: int | None = None,
                 check_every: int | None = None, use_graph: bool = True, block: int | None = None, extra_options=(),
                 list_capacity: int | None = None, merged: bool = True, cell_order: bool = True):
        self.scene = scene
        self.model = RigidModel(scene)
        self.precision = precision or scene.precision
        if self.precision not in ("float32", "float64"):
            raise ValueError(f"precision must be 'float32' or 'float64', got {self.precision!r}")
        self.dtype = np.dtype(np.float32 if self.precision == "float32" else np.float64)
        self.fns = load_module(self.dtype, extra_options)
        self.inertial = scene.mass > 0.0
        # split integrator: k_forces needs every neighbour's share (k_stiff_share) first, so k_stiff_share builds the rows
        self.relax = self.model.integrator.relaxes_contacts
        # rebuild inside the step (2 launches a step, 3 for the split integrator) or in k_build_list (3, 4)
        self.merged = bool(merged)
        layout = "merged" if self.merged else "split"
        self._kint = self.fns[f"k_integrate_{layout}" + ("_inertial" if self.inertial else "")]
        self._kfor = self.fns[f"k_forces_{layout}"]
        self._kshare = self.fns[f"k_stiff_share_{layout}"]
        self.R, self.N = state.n_replicas, state.n_fibers
        if self.R > 65535:
            raise ValueError("at most 65535 replicas per backend (grid y dimension)")
        it = scene.interaction  # as NumpyBackend: no pair search when no pair can interact
        self.needs_pairs = scene.n_fibers > 1 and (it.f_rep > 0 or it.f_att > 0)
        self.every = int(scene.series_every_steps)
        self.use_graph = bool(use_graph)
        self.cell_order = bool(cell_order) and self.needs_pairs  # the layout only matters for the neighbour loads
        n_total = self.N * self.R
        if graph_steps is None:
            graph_steps = 32 if n_total < 2_000_000 else 8
        self.graph_steps = max(1, int(graph_steps))
        if check_every is None:
            check_every = 8 * self.graph_steps
        self.check_every = max(self.graph_steps, int(check_every) // self.graph_steps * self.graph_steps)
        self.rec_cap = self.check_every // self.every + 2
        self._list_capacity = list_capacity
        if block is None:
            block = 128 if self.N >= 128 else max(32, -(-self.N // 32) * 32)
        self.block = int(block)
        self.bpr = -(-self.N // self.block)
        self.stream = cp.cuda.Stream(non_blocking=True)
        self._graph = None
        self._host_state: State | None = None
        self.step = int(state.step)
        self.has_history = bool(state.has_history)
        self.timings = {"graph_launches": 0, "direct_steps": 0, "replays": 0, "cell_sorts": 0}
        self._setup_constants(state)
        with self.stream:
            self._allocate()
            self._upload(state)
            self._initial_pass()
        flags = self._read_flags()
        if flags[F_BAD]:
            self._raise_blowup(state, None, initial=True)
        self._sorted_builds = -1
        self._sort_if_rebuilt()

    # ---- setup -------------------------------------------------------------------------------------------------------
    def _setup_constants(self, state: State) -> None:
        c = kernel_constants(self.scene, self.model, state.box, self.N)
        self._prm_host, self._rprm_host, self._rint_host, self._box = c.prm, c.rprm, c.rint, c.box
        self.cell_geometry, self.total_cells = c.cell_geometry, c.total_cells
        self.ccap = int(max(16, math.ceil(2.5 * c.occupancy + 16)))
        self.K = (int(self._list_capacity) if self._list_capacity else 32) if self.needs_pairs else 1

    def _allocate(self) -> None:
        R, N, T = self.R, self.N, self.dtype
        RN = R * N
        z = lambda *shape, dtype=T: cp.zeros(shape, dtype=dtype)  # noqa: E731
        self.pos, self.pax, self.quat = z(RN, 4), z(RN, 4), z(RN, 4)
        self.vprev, self.qprev = z(RN, 4), z(RN, 4)
        # the inertial model's angular velocities and coefficient rows (one placeholder row without inertia)
        self.omega = z(RN if self.inertial else 1, 4)
        self.inertial_rows = cp.asarray(inertial_rows(self.scene, self.model))
        self.force, self.torque = z(RN, 4), z(RN, 4)
        self.drift = z(RN, 2, 4)
        self.share = z(RN if self.relax else 1)  # split integrator: each fiber's share of its stiff pairs (k_stiff_share)
        self.shift = z(RN, 4, dtype=np.float64)
        self.ctr = z(8, dtype=np.int64)
        self.rep = z(R, REP_STRIDE, dtype=np.float64)
        self.repu = z(R, RU_STRIDE, dtype=np.uint64)
        self.flags = z(8, dtype=np.uint64)
        self.prm = cp.asarray(self._prm_host)
        self.rprm = cp.asarray(self._rprm_host)
        self.rint = cp.asarray(self._rint_host)
        self.partial_a = z(R, self.bpr, PARTIAL_STRIDE, dtype=np.float64)
        self.partial_b = z(R, self.bpr, PARTIAL_STRIDE, dtype=np.float64)
        self.records = z(R, self.rec_cap + 1, R_STRIDE, dtype=np.float64)
        # the layout: slot -> original index and original index -> slot, per replica (local indices); the sort keys
        self.perm, self.inv = z(RN, dtype=np.int32), z(RN, dtype=np.int32)
        self.cell_key = z(RN, dtype=np.int64)
        # per slot: how many of its row's neighbours have a smaller original index (fiber_list's split)
        self.nsplit = z(RN, dtype=np.int32)
        self._allocate_lists()
        self._snap = None

    def _allocate_lists(self) -> None:
        RN = self.R * self.N
        self.nbr = cp.zeros((RN, self.K), dtype=np.int32)
        self.ncount = cp.zeros(RN, dtype=np.int32)
        # two cell buffers, alternating by step parity in the merged path (buffer 0 only in the split path)
        self.cell_count = cp.zeros(2 * self.total_cells, dtype=np.int32)
        self.cell_slots = cp.zeros((2 * self.total_cells, self.ccap), dtype=np.int32)
        self._graph = None

    def _upload(self, state: State) -> None:
        R, N, T = self.R, self.N, self.dtype

        def pad(a, width=4, dtype=T):
            out = np.zeros((R * N, width), dtype=dtype)
            a = np.asarray(a, dtype=np.float64).reshape(R * N, -1)
            out[:, : a.shape[1]] = a
            return cp.asarray(out)

        from ..physics import quaternion

        self.pos[...] = pad(state.position)
        self.quat[...] = pad(state.quaternion)
        # p as the kernels compute it (quaternion.axis of the stored quaternion)
        self.pax[...] = pad(quaternion.axis(np.asarray(state.quaternion, dtype=T).astype(np.float64)))
        self.vprev[...] = pad(state.velocity_prev)
        self.qprev[...] = pad(state.quaternion_rate_prev)
        if self.inertial:
            self.omega[...] = pad(state.angular_velocity)
        self.shift[...] = pad(state.unwrap_shift, dtype=np.float64)
        self.drift.fill(0)
        self.force.fill(0)
        self.torque.fill(0)
        identity = np.tile(np.arange(N, dtype=np.int32), R)  # uploaded in original order
        self.perm[...] = cp.asarray(identity)
        self.inv[...] = cp.asarray(identity)
        ctr = np.zeros(8, dtype=np.int64)
        ctr[C_STEP] = ctr[C_STEP_NEXT] = state.step
        ctr[C_HIST] = ctr[C_HIST_NEXT] = int(state.has_history)
        self.ctr[...] = cp.asarray(ctr)
        rep = np.zeros((R, REP_STRIDE))
        rep[:, REP_OFF_A] = rep[:, REP_OFF_B] = np.asarray(state.le_offset, dtype=np.float64)
        rep[:, REP_STRAIN] = np.asarray(state.strain, dtype=np.float64)
        self.rep[...] = cp.asarray(rep)
        self.step = int(state.step)
        self.has_history = bool(state.has_history)
        self._host_state = None

    # ---- launches ----------------------------------------------------------------------------------------------------
    def _grid(self):
        return (self.bpr, self.R), (self.block,)

    def _k_integrate(self, observe: int) -> None:
        grid, block = self._grid()
        self._kint(grid, block, (
            self.ctr, self.prm, self.rprm, self.rint, self.rep, self.repu, self.pos, self.pax, self.quat, self.vprev,
            self.qprev, self.force, self.torque, self.drift, self.shift, self.cell_count, self.cell_slots,
            self.partial_a, self.records, self.flags, _i32(self.N), _i32(self.every), _i32(self.rec_cap),
            _i32(self.ccap), _i32(self.total_cells), _i32(int(self.scene.brownian)), _i32(int(self.needs_pairs)),
            _i32(observe), self.inertial_rows, self.omega, self.perm, self.inv))

    def _k_bin(self) -> None:
        grid, block = self._grid()
        self.fns["k_bin"](grid, block, (self.ctr, self.rprm, self.rint, self.pos, self.cell_count, self.cell_slots, self.flags,
                                        _i32(self.N), _i32(self.ccap), _i32(self.total_cells), _i32(int(self.merged))))

    def _k_build_list(self) -> None:
        grid, block = self._grid()
        self.fns["k_build_list"](grid, block, (
            self.ctr, self.prm, self.rprm, self.rint, self.rep, self.repu, self.pos, self.pax, self.drift,
            self.cell_count, self.cell_slots, self.nbr, self.ncount, self.flags, _i32(self.N), _i32(self.K),
            _i32(self.ccap), self.nsplit, self.perm, self.inv))

    def _k_forces(self, mode: int) -> None:
        grid, block = self._grid()
        self._kfor(grid, block, (
            self.ctr, self.prm, self.rprm, self.rint, self.rep, self.repu, self.pos, self.pax, self.quat, self.force,
            self.torque, self.nbr, self.ncount, self.cell_count, self.cell_slots, self.drift, self.partial_b, self.records,
            self.flags, _i32(self.N), _i32(self.K), _i32(self.every), _i32(self.rec_cap), _i32(self.ccap),
            _i32(self.total_cells), _i32(int(self.needs_pairs)), _i32(mode), self.share, self.nsplit, self.perm, self.inv))

    def _k_stiff_share(self) -> None:
        grid, block = self._grid()
        self._kshare(grid, block, (
            self.ctr, self.prm, self.rprm, self.rint, self.rep, self.repu, self.pos, self.pax, self.drift, self.cell_count,
            self.cell_slots, self.nbr, self.ncount, self.share, self.flags, _i32(self.N), _i32(self.K), _i32(self.ccap),
            _i32(self.total_cells), self.nsplit, self.perm, self.inv))

    def _launch_step(self) -> None:
        self._k_integrate(0)
        self._launch_lists_and_forces()

    def _launch_lists_and_forces(self) -> None:
        """The step after k_integrate: k_build_list (merged=False), k_stiff_share (split integrator), k_forces."""
        if self.needs_pairs and not self.merged:
            self._k_build_list()
        if self.needs_pairs and self.relax:
            self._k_stiff_share()
        self._k_forces(1)

    def _initial_pass(self) -> None:
        """Rebuild every list and compute the forces of the current device state (upload / restore)."""
        while True:
            self.flags[...] = cp.asarray(np.array([0, NO_STEP, 0, 0, 0, 0, 0, 0], dtype=np.uint64))
            repu = np.zeros((self.R, RU_STRIDE), dtype=np.uint64)
            repu[:, RU_FORCE_REBUILD] = 1
            self.repu[...] = cp.asarray(repu)
            self.cell_count.fill(0)
            if self.needs_pairs:
                self._k_bin()
                if not self.merged:
                    self._k_build_list()
                if self.relax:
                    self._k_stiff_share()
            self._k_forces(1)
            flags = self._read_flags()
            if self._grow(flags):
                continue
            return

    def _grow(self, flags) -> bool:
        """Enlarge the neighbour or cell lists after an overflow; True if anything was reallocated."""
        grew = False
        if int(flags[F_LIST_NEED]) > self.K:
            self.K = (int(flags[F_LIST_NEED]) * 5 // 4 // 8 + 1) * 8
            grew = True
        if int(flags[F_CELL_NEED]) > self.ccap:
            self.ccap = int(int(flags[F_CELL_NEED]) * 3 // 2 + 16)
            grew = True
        if grew:
            self._allocate_lists()
        return grew

    def _read_flags(self) -> np.ndarray:
        with self.stream:
            out = cp.asnumpy(self.flags, stream=self.stream)
        self.stream.synchronize()
        return out

    # ---- the cell-ordered layout ------------------------------------------------------------------------------------------
    def _sort_if_rebuilt(self) -> None:
        """Sort by cell when a Verlet list was rebuilt since the last sort (and once at the start)."""
        if not self.cell_order:
            return
        builds = self.pair_builds
        if builds != self._sorted_builds:
            self._sort_by_cell()
            self._sorted_builds = builds

    def _sort_by_cell(self) -> None:
        """Move every per-fiber array into cell order (the replica the slowest index of the key, so each replica keeps
        its N slots). Nothing a fiber computes depends on its slot: the noise counter, the canonical orientation of a
        pair and the order of every force sum follow original indices (perm), the rows are translated to the new
        slots, and record steps run in original order (inv), so the trajectory and the records do not change by a bit.
        In place, so a captured graph stays valid; the cells need nothing: they are binned afresh every step."""
        with self.stream:
            self._permute(self._cell_order())
        self.timings["cell_sorts"] += 1

    def _cell_order(self):
        """New slot -> old slot (global indices): a sort of (replica, cell of the centre)."""
        grid, block = self._grid()
        self.fns["k_cell_key"](grid, block, (self.rprm, self.rint, self.pos, self.cell_key, _i32(self.N), _i32(self.total_cells)))
        return cp.argsort(self.cell_key)

    def _permute(self, order) -> None:
        """Slot g of every per-fiber array takes what slot order[g] held (order keeps each replica in its N slots)."""
        R, N = self.R, self.N
        order = cp.asarray(order).astype(np.int32)  # slot indices (R N < 2**31); a host array from the tests too
        rbase = cp.repeat(cp.arange(R, dtype=np.int32) * np.int32(N), N)
        new_of_old = cp.empty(R * N, dtype=np.int32)
        new_of_old[order] = cp.arange(R * N, dtype=np.int32)
        moved = [self.pos, self.pax, self.quat, self.vprev, self.qprev, self.force, self.torque, self.drift, self.shift, self.ncount,
                 self.nsplit, self.perm]
        if self.inertial:
            moved.append(self.omega)
        if self.relax:
            moved.append(self.share)
        for a in moved:
            a[...] = a[order]
        self.nbr[...] = new_of_old[self.nbr[order] + rbase[:, None]] - rbase[:, None]
        self.inv[rbase + self.perm] = cp.arange(R * N, dtype=np.int32) - rbase
        self._host_state = None

    # ---- snapshots -----------------------------------------------------------------------------------------------------
    def _snapshot_arrays(self):
        return (self.pos, self.pax, self.quat, self.vprev, self.qprev, self.omega, self.shift, self.ctr, self.rep)

    def _snapshot(self) -> None:
        arrays = self._snapshot_arrays()
        if self._snap is None:
            self._snap = [cp.empty_like(a) for a in arrays]
        for dst, src in zip(self._snap, arrays):
            cp.copyto(dst, src)
        self._snap_meta = (self.step, self.has_history)

    def _restore(self) -> None:
        for dst, src in zip(self._snapshot_arrays(), self._snap):
            cp.copyto(dst, src)
        self.step, self.has_history = self._snap_meta
        self.drift.fill(0)
        self._host_state = None
        self._initial_pass()
        self.timings["replays"] += 1

    # ---- stepping ------------------------------------------------------------------------------------------------------
    def _capture(self) -> None:
        self.stream.begin_capture()
        try:
            for _ in range(self.graph_steps):
                self._launch_step()
        finally:
            self._graph = self.stream.end_capture()

    def _run_steps(self, n: int, allow_graph: bool = True) -> None:
        if allow_graph and self.use_graph and n >= self.graph_steps:
            if self._graph is None:
                self._capture()
            for _ in range(n // self.graph_steps):
                self._graph.launch(self.stream)
                self.timings["graph_launches"] += 1
            n -= (n // self.graph_steps) * self.graph_steps
        for _ in range(n):
            self._launch_step()
            self.timings["direct_steps"] += 1

    def advance(self, target_step: int) -> list[SeriesRecord]:
        records: list[SeriesRecord] = []
        with self.stream:
            while self.step < target_step:
                n = min(int(target_step) - self.step, self.check_every)
                self._snapshot()
                start = self.step
                self._run_steps(n)
                flags = self._read_flags()
                if self._grow(flags):  # a list overflowed somewhere in the chunk: redo it with larger lists
                    self._restore()
                    continue
                if flags[F_BAD]:
                    self._blowup(int(flags[F_BAD_STEP]))
                self.step = start + n
                self.has_history = True
                self._host_state = None
                records.extend(self._collect(start, self.step))
                self._sort_if_rebuilt()
        return records

    def observe(self) -> list[SeriesRecord]:
        with self.stream:
            self._k_forces(2)
            self._k_integrate(1)
            rec = cp.asnumpy(self.records[:, self.rec_cap], stream=self.stream)
        self.stream.synchronize()
        return self._make_records(np.arange(self.R), [self.step] * self.R, rec)

    # ---- records -------------------------------------------------------------------------------------------------------
    def _collect(self, start: int, stop: int) -> list[SeriesRecord]:
        steps = [k for k in range(start, stop) if k % self.every == 0]
        if not steps:
            return []
        rec = cp.asnumpy(self.records, stream=self.stream)
        self.stream.synchronize()
        slots = [(k // self.every) % self.rec_cap for k in steps]
        rows = rec[:, slots].transpose(1, 0, 2)  # (steps, replicas, R_STRIDE): the records in (step, replica) order
        want = np.asarray(steps, dtype=np.float64)[:, None]
        for col in (R_STEP_I, R_STEP_F):
            bad = np.argwhere(rows[:, :, col] != want)
            if len(bad):
                j, r = bad[0]
                raise RuntimeError(f"series record of step {steps[j]} (replica {r}) was not written (found steps"
                                   f" {rows[j, r, R_STEP_I]}, {rows[j, r, R_STEP_F]})")
        return self._make_records(np.tile(np.arange(self.R), len(steps)), np.repeat(steps, self.R), rows.reshape(-1, R_STRIDE))

    def _make_records(self, replicas, steps, rows) -> list[SeriesRecord]:
        """All records of a chunk in one pass (rigid_layout.records_from_rows: no Python loop per replica)."""
        return records_from_rows(self.scene, self.model, self._box, self.N, replicas, steps, rows)

    # ---- host state ------------------------------------------------------------------------------------------------------
    @property
    def pair_builds(self) -> int:
        with self.stream:
            c = cp.asnumpy(self.ctr, stream=self.stream)
        self.stream.synchronize()
        return int(c[C_BUILDS])

    @property
    def state(self) -> State:
        if self._host_state is None:
            self._host_state = self._download()
        return self._host_state

    def _download(self) -> State:
        R, N = self.R, self.N
        with self.stream:
            get = lambda a: cp.asnumpy(a, stream=self.stream)  # noqa: E731
            pos, quat, vp, qp, sh, rep = get(self.pos), get(self.quat), get(self.vprev), get(self.qprev), get(self.shift), get(self.rep)
            om = get(self.omega) if self.inertial else None
            inv = get(self.inv)
        self.stream.synchronize()
        slot = (np.repeat(np.arange(R, dtype=np.int64) * N, N) + inv).reshape(R, N)  # original (r, n) -> its slot
        f = lambda a, w: np.array(a[slot, :w], dtype=np.float64)  # noqa: E731
        return State(position=f(pos, 3), quaternion=f(quat, 4), velocity_prev=f(vp, 3), quaternion_rate_prev=f(qp, 4),
                     unwrap_shift=f(sh, 3), box=self._box.copy(), le_offset=rep[:, REP_OFF_A].copy(),
                     strain=rep[:, REP_STRAIN].copy(), step=self.step, has_history=self.has_history,
                     angular_velocity=None if om is None else f(om, 3))

    # ---- blow-ups --------------------------------------------------------------------------------------------------------
    def _blowup(self, bad_step: int) -> None:
        """Replay the chunk to the step before ``bad_step`` and raise BlowUp with that state."""
        self._restore()
        self._run_steps(bad_step - 1 - self.step, allow_graph=False)
        self.step = bad_step - 1
        self.has_history = self.has_history or self.step > self._snap_meta[0]
        self._host_state = None
        last_good = self._download()
        self._run_steps(1, allow_graph=False)
        self.step = bad_step
        self.has_history = True
        failed = self._download()
        # leave the backend at the last good state, as the NumPy backend does
        self._upload(last_good)
        self._initial_pass()
        self._raise_blowup(failed, last_good)

    def _raise_blowup(self, state: State, last_good, initial: bool = False) -> None:
        """Raise the BlowUp the NumPy backend would raise for ``state`` (rigid_layout.raise_blowup)."""
        raise_blowup(self.scene, self.model, state, last_good, initial=initial,
                     unexplained=f"the GPU flagged a blow-up at step {state.step} that the host check does not reproduce"
                                 f" ({self.precision} rounding near a threshold)")

    # ---- parity helpers ----------------------------------------------------------------------------------------------------
    def device_arrays(self) -> dict:
        """Raw device arrays (for tests and diagnostics), in slot order: slot g of replica r holds original fiber
        perm[g] (nbr: slots)."""
        return {"force": self.force, "torque": self.torque, "nbr": self.nbr, "ncount": self.ncount, "pax": self.pax, "perm": self.perm,
                "inv": self.inv}
