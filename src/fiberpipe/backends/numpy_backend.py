"""The NumPy reference backend (float64, CPU): vectorised over fibers and pairs, a Python loop over replicas."""
from __future__ import annotations

import numpy as np

from .. import space
from ..engine.errors import BlowUp, check_replica
from ..engine.inertial import InertialUpdate
from ..engine.integrator import advance_replica
from ..engine.neighbours import VerletList
from ..engine.rigid import Interactions, RigidModel
from ..engine.series import SeriesRecord
from ..physics.order import nematic_order
from ..engine.state import State
from ..physics import quaternion
from ..physics.noise import brownian_normals



def check_orientation_jump(model: RigidModel, dt: float, cos: np.ndarray, step: int, last_good) -> None:
    """Raise BlowUp for the first replica (then fiber of smallest cos) whose p_old . p_new (R, N) is below its
    replica's limit cos (RigidModel.max_turn_cos: 0.5 rad plus the 1e-9 Brownian tail, engine.integrator)."""
    for r in range(cos.shape[0]):
        if np.min(cos[r]) < model.max_turn_cos[r]:
            k = int(np.argmin(cos[r]))
            angle = float(np.degrees(np.arccos(np.clip(cos[r, k], -1, 1))))
            raise BlowUp(
                f"orientation jump at step {step} (replica {r}): fiber {k} turned by {angle:.1f} degrees in one step"
                f" (limit {np.degrees(model.max_turn[r]):.0f}: 0.5 rad plus the Brownian tail of probability 1e-9);"
                f" the time step dt = {dt} is probably too large",
                step=step, replica=int(r), fibers=(k,), last_good=last_good, reason="orientation")


class NumpyBackend:
    """Advances a State with the rigid model; forces of the current state are kept for the next step."""

    name = "numpy"

    def __init__(self, scene, state: State):
        self.scene = scene
        self.model = RigidModel(scene)
        self.state = state.copy()
        self.lists = [VerletList(scene.half_length, scene.contact_gap, scene.skin) for _ in range(state.n_replicas)]
        # model no more than the scene needs: no pair search when no pair can interact
        it = scene.interaction
        self.needs_pairs = scene.n_fibers > 1 and (it.f_rep > 0 or it.f_att > 0)
        self.pair_builds = 0
        self.inertial = InertialUpdate(scene, self.model) if scene.mass > 0 else None
        p = self.state.orientation
        for r, vl in enumerate(self.lists):
            if self.needs_pairs:
                vl.build(self.state.position[r], p[r], self.state.box[r], self.state.le_offset[r])
        self._inter = [self._interactions(r, p[r]) for r in range(state.n_replicas)]
        self._check(self.state, self._inter, last_good=None)

    # ------------------------------------------------------------------------------------------------
    def _interactions(self, r: int, p: np.ndarray) -> Interactions:
        st, vl = self.state, self.lists[r]
        return self.model.interactions(st.position[r], p, st.box[r], st.le_offset[r], vl.i, vl.j, r)

    def _check(self, state: State, inter: list[Interactions], last_good) -> None:
        for r, it in enumerate(inter):
            check_replica(self.scene, state, r, it.min_gap, it.worst_pair, last_good, initial=last_good is None)

    def _check_rotation(self, p_old: np.ndarray, p_new: np.ndarray, state: State, last_good) -> None:
        """An axis turning by more than its replica's model.max_turn in one step means the step is far too large."""
        check_orientation_jump(self.model, self.scene.dt, np.sum(p_old * p_new, axis=-1), state.step, last_good)

    def _record(self, r: int, p: np.ndarray, omega_det: np.ndarray) -> SeriesRecord:
        st, it = self.state, self._inter[r]
        volume = float(np.prod(st.box[r]))
        total, vir, sl, br = self.model.stress(p, omega_det, it, volume, r)
        return SeriesRecord(
            replica=r, step=st.step, time=st.step * self.scene.dt, stress=total, stress_virial=vir,
            stress_stresslet=sl, stress_brownian=br, order_S=nematic_order(p),
            max_overlap=max(0.0, -it.min_gap) if np.isfinite(it.min_gap) else 0.0, contacts=it.contacts)

    # ------------------------------------------------------------------------------------------------
    def observe(self) -> list[SeriesRecord]:
        p = self.state.orientation
        out = []
        for r in range(self.state.n_replicas):
            _, w_det = self.model.deterministic_rates(self.state.position[r], p[r], self._inter[r], r)
            out.append(self._record(r, p[r], w_det))
        return out

    def advance(self, target_step: int) -> list[SeriesRecord]:
        records: list[SeriesRecord] = []
        every = self.scene.series_every_steps
        while self.state.step < target_step:
            records.extend(self._step(record=self.state.step % every == 0))
        return records

    def _step(self, record: bool) -> list[SeriesRecord]:
        sc, st, model = self.scene, self.state, self.model
        dt = sc.dt
        new = st.copy()
        p_all = st.orientation
        records = []
        for r in range(st.n_replicas):
            p = p_all[r]
            u_flow, omega_flow, u_contact, omega_contact = model.rate_parts(st.position[r], p, self._inter[r], r)
            if record:
                records.append(self._record(r, p, omega_flow + omega_contact))
            if self.inertial is not None:
                normals = brownian_normals(*sc.noise_key(r), st.step, sc.n_fibers, n_blocks=3)
                displacement, q_new, velocity, new.angular_velocity[r] = self.inertial.step(
                    st.position[r], st.quaternion[r], st.velocity_prev[r], st.angular_velocity[r], self._inter[r], normals, r)
                unwrapped = st.position[r] + displacement
                off_new = space.advance_offset(st.le_offset[r], model.shear_rates[r], st.box[r], dt)
                wrapped, shift, crossings = space.wrap(unwrapped, st.box[r], off_new)
                velocity[:, 0] -= crossings * model.shear_rates[r] * st.box[r, 2]
                q_rate = st.quaternion_rate_prev[r]
            else:
                u_b = w_b = None
                if sc.brownian:
                    normals = brownian_normals(*sc.noise_key(r), st.step, sc.n_fibers)
                    u_b, w_b = model.brownian_rates(p, normals, r)
                u, u_euler = model.integrator.split(u_flow, u_contact, u_b)
                omega, w_euler = model.integrator.split(omega_flow, omega_contact, w_b)
                q_rate = quaternion.rate(st.quaternion[r], omega)
                q_euler = None if w_euler is None else quaternion.rate(st.quaternion[r], w_euler)
                unwrapped, wrapped, q_new, off_new, shift, velocity = advance_replica(
                    st.position[r], st.quaternion[r], u, q_rate, st.velocity_prev[r], st.quaternion_rate_prev[r],
                    st.box[r], st.le_offset[r], model.shear_rates[r], dt, st.has_history, u_euler, q_euler)
            new.position[r] = wrapped
            new.quaternion[r] = q_new
            new.le_offset[r] = off_new
            new.unwrap_shift[r] = st.unwrap_shift[r] + shift
            new.velocity_prev[r] = velocity
            new.quaternion_rate_prev[r] = q_rate
            new.strain[r] = st.strain[r] + model.shear_rates[r] * dt
            if self.needs_pairs:
                vl = self.lists[r]
                vl.record_motion(st.position[r], unwrapped, p, quaternion.axis(q_new), model.shear_rates[r], dt)
        new.step = st.step + 1
        new.has_history = True
        p_new = new.orientation
        self.state, previous = new, st
        for r, vl in enumerate(self.lists):
            if self.needs_pairs and vl.needs_rebuild(model.shear_rates[r]):
                vl.build(new.position[r], p_new[r], new.box[r], new.le_offset[r])
                self.pair_builds += 1
        self._inter = [self._interactions(r, p_new[r]) for r in range(new.n_replicas)]
        try:
            self._check(new, self._inter, last_good=previous)
            self._check_rotation(p_all, p_new, new, last_good=previous)
        except BlowUp:
            self.state = previous
            raise
        return records
