"""The NumPy reference backend of the flexible (linked-spherocylinder) model: float64, CPU, a loop over replicas.

Same interface as ``NumpyBackend`` (see fiberpipe.backends): ``advance(target_step)``, ``observe()``, ``state``,
BlowUp on NaN or runaway overlap. One step of one replica (the evaluation of the current configuration is kept
from the end of the previous step, engine/flexible.py):

    u, omega, X at t_n -> AB2 of the segment quaternions and of the fiber centres of mass (mean segment velocity)
    -> Lees-Edwards offset advanced, centres of mass wrapped -> segments regrown (Eqs. 2.123-2.126)
    -> (dry-rehydrate) box changed every box_every: affine move of the centres of mass while drying
    -> Verlet check/rebuild -> evaluation at t_(n+1) -> NaN/overlap check.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import space
from ..engine.errors import BlowUp, check_replica
from ..engine.flexible import Evaluation, FlexibleState, replica_models
from ..engine.integrator import advance_replica
from ..engine.neighbours import VerletList
from ..engine.series import SeriesRecord
from ..physics.order import nematic_order
from ..physics import flexible as fx
from ..physics import quaternion


@dataclass
class FlexibleSeriesRecord(SeriesRecord):
    """SeriesRecord plus the flexible observables (written as series_elastic_energy, ...; docs/trajectory.md)."""

    elastic_energy: float = 0.0  # <E_elas> per fiber (Eq. 4.11), T_s x rad
    friction_contacts: int = 0  # contacts held by static friction
    volume_fraction: float = 0.0  # Phi of the current box
    shear_rate: float = 0.0  # shear rate of this step (the protocol may switch it off)
    overlaps: int = 0  # pairs that overlap (h < 0; the thesis code's ``overs``)
    capped_overlaps: int = 0  # of those, pairs deeper than the overlap cap (their force frozen; 0 without a cap)

    def as_kwargs(self) -> dict:
        out = super().as_kwargs()
        out.update(elastic_energy=self.elastic_energy, friction_contacts=self.friction_contacts,
                   volume_fraction=self.volume_fraction, shear_rate=self.shear_rate, overlaps=self.overlaps,
                   capped_overlaps=self.capped_overlaps)  # fmt: skip
        return out


class NumpyFlexibleBackend:
    """Advances a FlexibleState; the evaluation of the current state is kept for the next step."""

    name = "numpy"

    def __init__(self, scene, state: FlexibleState):
        self.scene = scene
        self.models = replica_models(scene)  # per replica: its friction and attraction
        self.model = self.models[0]  # the constants every replica shares (geometry, mobilities, elasticity, stress)
        self.state = state.copy()
        self.protocol = scene.protocol
        self.box0 = np.asarray(scene.box, dtype=float)
        self.box_steps = self.protocol.box_update_steps(scene.dt)
        m = self.model
        self.lists = [VerletList(m.l, scene.contact_gap, scene.skin) for _ in range(state.n_replicas)]
        self.needs_pairs = scene.pairs_interact
        self.pair_builds = 0
        self._shear = [self.shear_rate(self.state.step)] * state.n_replicas
        for r in range(state.n_replicas):
            self._build(r)
        self._eval = [self._evaluate(r) for r in range(state.n_replicas)]
        self._check(self.state, self._eval, last_good=None)

    # ------------------------------------------------------------------------------------------------
    def shear_rate(self, step: int) -> float:
        """The shear rate of step ``step`` (from t = step dt): the scene's while sheared, else 0."""
        return self.scene.shear_rate if self.protocol.sheared(step * self.scene.dt) else 0.0

    def _build(self, r: int) -> None:
        if not self.needs_pairs:
            return
        st = self.state
        wrapped = space.wrap(st.position[r], st.box[r], st.le_offset[r])[0]
        self.lists[r].build(wrapped, st.orientation[r], st.box[r], st.le_offset[r])

    def _evaluate(self, r: int) -> Evaluation:
        st, vl = self.state, self.lists[r]
        return self.models[r].evaluate(st.position[r], st.quaternion[r], st.joint_force[r], st.box[r], st.le_offset[r],
                                   self.shear_rate(st.step), vl.i, vl.j)  # fmt: skip

    def _check(self, state: FlexibleState, evals: list[Evaluation], last_good) -> None:
        for r, ev in enumerate(evals):
            check_replica(self.scene, state, r, ev.min_gap, ev.worst_pair, last_good, initial=last_good is None,
                          rates=ev.u, segments=self.scene.segments)

    def _record(self, r: int, st: FlexibleState, ev: Evaluation) -> FlexibleSeriesRecord:
        """The record of replica r of state ``st`` with its evaluation ``ev``."""
        p = st.orientation[r]
        rate = self.shear_rate(st.step)
        return self._make_record(r, st.step, st.box[r], rate, ev.virial, self.model.stresslet_bracket(p, ev.omega, rate),
                                 nematic_order(p), float(np.mean(self.model.elastic_energy(ev))), ev.min_gap, ev.contacts,
                                 ev.friction_contacts, ev.overlaps, ev.capped)  # fmt: skip

    def _make_record(self, r: int, step: int, box, rate: float, virial, bracket, order_S: float, elastic_energy: float,
                     min_gap: float, contacts: int, friction_contacts: int, overlaps: int, capped: int) -> FlexibleSeriesRecord:
        """A record from its sums: the evaluation's virial, the segments' stresslet bracket, S, <E_elas> per fiber (the
        cpu backend passes those its engine made)."""
        sc = self.scene
        volume = float(np.prod(box))
        total, vir, sl = self.model.stress(virial, bracket, volume)
        return FlexibleSeriesRecord(
            replica=r, step=step, time=step * sc.dt, stress=total, stress_virial=vir, stress_stresslet=sl,
            stress_brownian=np.zeros(6), order_S=order_S, max_overlap=max(0.0, -min_gap) if np.isfinite(min_gap) else 0.0,
            contacts=contacts, elastic_energy=elastic_energy, friction_contacts=friction_contacts,
            volume_fraction=sc.n_fibers * sc.fiber_volume / volume, shear_rate=rate, overlaps=overlaps, capped_overlaps=capped,
        )  # fmt: skip

    # ------------------------------------------------------------------------------------------------
    def observe(self) -> list[FlexibleSeriesRecord]:
        return [self._record(r, self.state, ev) for r, ev in enumerate(self._eval)]

    def advance(self, target_step: int) -> list[FlexibleSeriesRecord]:
        records: list[FlexibleSeriesRecord] = []
        every = self.scene.series_every_steps
        while self.state.step < target_step:
            records.extend(self._step(record=self.state.step % every == 0))
        return records

    def _change_box(self, new: FlexibleState, r: int) -> bool:
        """Set the protocol's box at t = new.step dt; move the centres of mass affinely if the box shrank."""
        target = self.box0 * self.protocol.box_scale(new.step * self.scene.dt)
        old = new.box[r].copy()
        if np.allclose(target, old, rtol=1e-14, atol=0.0):
            return False
        factor = target / old
        if np.all(factor < 1.0):  # drying: the fibers move with the box
            N = self.scene.segments
            new.center_of_mass[r] *= factor
            new.unwrap_shift[r] *= factor
            new.le_offset[r] *= factor[0]
            p = new.orientation[r].reshape(-1, N, 3)
            new.position[r] = fx.regrow(new.center_of_mass[r], p, self.model.l).reshape(-1, 3)
        new.box[r] = target
        return True

    def _step(self, record: bool) -> list[FlexibleSeriesRecord]:
        sc, st, m = self.scene, self.state, self.model
        dt, N, F = sc.dt, sc.segments, sc.n_fibers
        new = st.copy()
        records = [self._record(r, st, self._eval[r]) for r in range(st.n_replicas)] if record else []
        rate = self.shear_rate(st.step)
        p_all = st.orientation
        for r in range(st.n_replicas):
            ev = self._eval[r]
            u_cm = ev.u.reshape(F, N, 3).mean(axis=1)  # Eq. 2.124
            q_rate = quaternion.rate(st.quaternion[r], ev.omega)
            unwrapped, wrapped, q_new, off_new, shift, history = advance_replica(
                st.center_of_mass[r], st.quaternion[r], u_cm, q_rate, st.velocity_prev[r], st.quaternion_rate_prev[r],
                st.box[r], st.le_offset[r], rate, dt, st.has_history)
            p_new = quaternion.axis(q_new)
            seg_unwrapped = fx.regrow(unwrapped, p_new.reshape(F, N, 3), m.l).reshape(-1, 3)
            seg_shift = np.repeat(shift, N, axis=0)
            new.center_of_mass[r] = wrapped
            new.position[r] = seg_unwrapped + seg_shift
            new.quaternion[r] = q_new
            new.le_offset[r] = off_new
            new.unwrap_shift[r] = st.unwrap_shift[r] + seg_shift
            new.velocity_prev[r] = history
            new.quaternion_rate_prev[r] = q_rate
            new.strain[r] = st.strain[r] + rate * dt
            new.joint_force[r] = ev.X
            if self.needs_pairs:
                self.lists[r].record_motion(st.position[r], seg_unwrapped, p_all[r], p_new, rate, dt)
        new.step = st.step + 1
        new.has_history = True
        boxed = [False] * st.n_replicas
        if self.box_steps and new.step % self.box_steps == 0:
            boxed = [self._change_box(new, r) for r in range(st.n_replicas)]
        self.state, previous = new, st
        next_rate = self.shear_rate(new.step)
        for r, vl in enumerate(self.lists):
            if self.needs_pairs and (boxed[r] or next_rate != self._shear[r] or vl.needs_rebuild(next_rate)):
                self._build(r)
                self.pair_builds += 1
            self._shear[r] = next_rate
        self._eval = [self._evaluate(r) for r in range(new.n_replicas)]
        try:
            self._check(new, self._eval, last_good=previous)
        except BlowUp:
            self.state = previous
            raise
        return records
