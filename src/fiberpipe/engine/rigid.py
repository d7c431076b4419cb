"""The Brownian rigid-spherocylinder model: pair interactions and rates of one replica (thesis Eqs. 2.66-2.82).

A small compute object over pure functions: ``RigidModel(scene)`` holds the dimensionless constants; its
methods take arrays of one replica and return arrays. The CUDA kernels implement the same sequence.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import space
from ..physics import flow, forces, stress
from .integrator import Integrator, orientation_jump_cos, orientation_jump_limit
from ..physics.geometry import segment_contact
from ..physics.resistance import apply_transversely_isotropic


@dataclass
class Interactions:
    """Pair forces of one replica at one instant. Torques in T_s units (already times 3/(4 r_p^2))."""

    force: np.ndarray  # (N, 3) in F_s
    torque: np.ndarray  # (N, 3) in T_s
    virial: np.ndarray  # (3, 3) sum over pairs r_ij F_ij (F_s b), not yet divided by the volume
    min_gap: float  # smallest surface separation h among listed pairs (inf if none)
    worst_pair: tuple[int, int] | None
    contacts: int  # pairs with h < cutoff


class RigidModel:
    """Constants and per-replica formulas of the rigid model for one scene."""

    def __init__(self, scene):
        self.scene = scene
        res = scene.resistance
        self.half_length = scene.half_length
        self.torque_factor = forces.contact_torque_factor(scene.aspect_ratio)
        self.shape_factor = res.jeffery_shape_factor
        # mobilities A*^-1, C*^-1 and the noise operators A*^-1/2, C*^-1/2 (Eq. 2.38 with powers -1, -1/2)
        self.trans_mobility = (1.0 / res.Y_A, 1.0 / res.X_A)
        self.rot_mobility = (1.0 / res.Y_C, 1.0 / res.X_C)
        self.trans_noise_op = (res.Y_A**-0.5, res.X_A**-0.5)
        self.rot_noise_op = (res.Y_C**-0.5, res.X_C**-0.5)
        self.force_noise = scene.force_noise_amplitudes()
        self.torque_noise = scene.torque_noise_amplitudes()
        self.shear_rates = scene.shear_rates
        self.rotational_diffusivities = scene.rotational_diffusivities
        self.laws = scene.normal_force_laws()  # per replica, forces in F_s (interaction.units converted)
        self.cutoff = scene.interaction.cutoff
        self.stress_form = scene.stress
        self.brownian_coefficient = stress.brownian_coefficient(scene.stress, res)
        self.integrator = Integrator(scene.noise, scene.integrator)
        self.dt = scene.dt
        # per replica: the largest believable turn of an axis in one step and its cosine (integrator.orientation_jump_limit)
        self.max_turn = tuple(orientation_jump_limit(d, scene.dt, self.integrator) for d in self.rotational_diffusivities)
        self.max_turn_cos = tuple(orientation_jump_cos(t) for t in self.max_turn)

    # ---- interactions -------------------------------------------------------------------------------
    def interactions(self, position, p, box, offset, i, j, replica: int = 0) -> Interactions:
        """Normal forces and torques over the listed pairs (i, j) of replica ``replica`` (Eqs. 2.24, 2.28).

        Contributions are summed with bincount in pair order, so any superset list sorted by (i, j) gives
        bitwise the same sums (pairs beyond the cutoff add exact zeros): resume stays exact.
        """
        n = position.shape[0]
        if i.size == 0:
            zero = np.zeros((n, 3))
            return Interactions(zero, zero.copy(), np.zeros((3, 3)), np.inf, None, 0)
        s = space.minimum_image(position[j] - position[i], box, offset)
        c = segment_contact(s, p[i], p[j], self.half_length)
        h = c.gap - 2.0
        active = h < self.cutoff
        if self.integrator.relaxes_contacts:
            f = np.where(active, self.relaxed_force(p, i, j, c, active, n, replica), 0.0)
        else:
            f = np.where(active, forces.normal_force_magnitude(h, *self.laws[replica]), 0.0)
        F_i = -f[:, None] * c.normal  # force on i from j
        T_i = np.cross(c.u[:, None] * p[i], F_i)
        T_j = np.cross(c.t[:, None] * p[j], -F_i)
        force = np.empty((n, 3))
        torque = np.empty((n, 3))
        idx = np.concatenate([i, j])
        for k in range(3):
            force[:, k] = np.bincount(idx, weights=np.concatenate([F_i[:, k], -F_i[:, k]]), minlength=n)
            torque[:, k] = np.bincount(idx, weights=np.concatenate([T_i[:, k], T_j[:, k]]), minlength=n)
        worst = int(np.argmin(h))
        return Interactions(
            force=force,
            torque=self.torque_factor * torque,
            virial=stress.pair_virial(s, F_i),
            min_gap=float(h[worst]),
            worst_pair=(int(i[worst]), int(j[worst])),
            contacts=int(np.count_nonzero(active)),
        )

    def relaxed_force(self, p, i, j, c, active, n, replica: int = 0):
        """Magnitudes of the pair forces of the ``split`` integrator: the repulsion's mean over one step of each
        pair's exact normal relaxation (forces.relaxed_force_magnitude) at the shared mobility M = s_i m_i + s_j m_j.

        m: the normal mobility of each fiber's contact point (forces.contact_normal_mobility); s: the fiber's share,
        its number of contacts that are stiff on the step's scale, max(1, sum of w = x/(1 + x) over its active pairs), x the
        pair's stiffness number at its own mobility m_i + m_j (forces.stiffness_fraction). A fiber pushed by k
        stiff pairs at once moves k times as far as each pair alone would move it; sharing its mobility among them
        keeps the Jacobi step of the gaps from overshooting (docs/simulator.md), while soft pairs (w -> 0) and an
        isolated pair (s_i = s_j = 1: its exact flow) are left as they are.
        """
        h = c.gap - 2.0
        m_i = forces.contact_normal_mobility(p[i], c.u, c.normal, self.trans_mobility, self.rot_mobility, self.torque_factor)
        m_j = forces.contact_normal_mobility(p[j], c.t, c.normal, self.trans_mobility, self.rot_mobility, self.torque_factor)
        law = self.laws[replica]  # (f_rep, a_rep, f_att, a_att) in F_s
        w = np.where(active, forces.stiffness_fraction(h, law[0], law[1], m_i + m_j, self.dt), 0.0)
        share = np.maximum(1.0, np.bincount(np.concatenate([i, j]), weights=np.concatenate([w, w]), minlength=n))
        return forces.relaxed_force_magnitude(h, *law, share[i] * m_i + share[j] * m_j, self.dt)

    # ---- rates --------------------------------------------------------------------------------------
    def rate_parts(self, position, p, inter: Interactions, replica: int):
        """(U, Omega - lambda (E.p) x p) of the flow and (A*^-1 F_c, C*^-1 T_c) of the contacts (Eqs. 2.66-2.67)."""
        rate = self.shear_rates[replica]
        u_flow = flow.ambient_velocity(position, rate)
        omega_flow = flow.jeffery_angular_velocity(p, rate, self.shape_factor)
        u_contact = apply_transversely_isotropic(*self.trans_mobility, p, inter.force)
        omega_contact = apply_transversely_isotropic(*self.rot_mobility, p, inter.torque)
        return u_flow, omega_flow, u_contact, omega_contact

    def deterministic_rates(self, position, p, inter: Interactions, replica: int):
        """u = U + A*^-1 F_c and omega = Omega - lambda (E.p) x p + C*^-1 T_c (Eqs. 2.66-2.67 without noise)."""
        u_flow, omega_flow, u_contact, omega_contact = self.rate_parts(position, p, inter, replica)
        return u_flow + u_contact, omega_flow + omega_contact

    def brownian_rates(self, p, normals, replica: int):
        """Velocities from the Brownian force and torque: A*^-1 F_Br = a_F A*^-1/2 sigma_F (Eqs. 2.74-2.80)."""
        u = self.force_noise[replica] * apply_transversely_isotropic(*self.trans_noise_op, p, normals[:, 0:3])
        omega = self.torque_noise[replica] * apply_transversely_isotropic(*self.rot_noise_op, p, normals[:, 3:6])
        return u, omega

    # ---- observables --------------------------------------------------------------------------------
    def stress(self, p, omega_deterministic, inter: Interactions, volume: float, replica: int):
        """(total, virial, stresslet, brownian) particle stress components (6,) each, in eta0/t_s (scene.stress form)."""
        rp = self.scene.aspect_ratio
        v = stress.to_components(stress.virial_prefactor(rp, volume) * inter.virial)
        p_dot = np.cross(omega_deterministic, p)
        G = flow.velocity_gradient(self.shear_rates[replica])
        sl = stress.to_components(stress.stresslet_stress(p, p_dot, G, rp, volume, self.stress_form, self.scene.resistance))
        br = stress.to_components(stress.brownian_stress(p, rp, self.brownian_coefficient, self.rotational_diffusivities[replica], volume))
        return v + sl + br, v, sl, br
