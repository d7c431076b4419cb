"""The non-Brownian linked-spherocylinder model: state, per-replica forces and velocities, initial states.

Thesis Secs. 2.3, 2.6-2.15 and Ch. 4; the formulas live in ``physics/flexible.py`` (joints, frames, regrowth) and
``engine/friction.py`` (static friction). One evaluation of a configuration at t_n (``FlexibleModel.evaluate``):

1. frames R_i and axes p_i of every segment from its quaternion (Eq. 2.41); segment centres are those regrown
   from the fiber centres of mass (Eqs. 2.125-2.126), contiguous along each fiber;
2. normal forces (Eq. 4.4) on every listed segment pair with h < h_nor except adjacent segments of one fiber,
   acting at the closest points of the axes (Eqs. 2.23-2.27); torques u p x F;
3. restoring torques Y at the joints from the body and equilibrium frames (Eqs. 2.48-2.58, 4.3);
4. the known velocities a_i = U(r_i) + A_i^-1 F_i^N and b_i = Omega - lambda (E.p) x p + C_i^-1 (C1 T_i^N + Y_(i+1) - Y_i)
   (Eqs. 2.87-2.88, segment resistance with r_e = 0.7 r_ps);
5. static friction on the contacts with h < h_fric, with a_i and b_i completed by the previous step's joint forces
   X_prev (Switzer's approximation, Eq. 2.92) and Coulomb breaking (engine/friction.py);
6. the joint forces X of this step from the per-fiber block-tridiagonal constraint system, solved exactly for
   all fibers at once (Eq. 2.93), and the final segment velocities u_i, omega_i (Eqs. 2.85-2.86 with D17's
   + sign in the joint torque).

A step then integrates the segment quaternions and the fiber centres of mass (mean segment velocity) with AB2
(Eqs. 2.83-2.84, 2.123), wraps the centres of mass with Lees-Edwards boundaries and regrows the segments, which
keeps every joint closed to round-off (backends/numpy_flexible.py).

Corrections to the thesis's code (docs/thesis_code.md, Sec. 4) made here: D3 (E_13 = shear/2, so the segments feel the
Jeffery strain torque), D4 (the LE offset grows by shear_rate L_z dt, and not at all at rest), D5 (the LE-aware cell
list of engine/neighbours.py), D6 (the relative ambient velocity across a sheared z face is the image's:
u_b - round((z_b - z_a)/L_z) shear_rate L_z e_x), D23 (the AB2 history of a centre of mass that re-enters through
a z face is shifted, engine/integrator.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import space
from ..physics import flexible as fx
from ..physics import flow, forces, quaternion, stress
from ..physics.geometry import segment_contact
from ..physics.resistance import apply_transversely_isotropic, transversely_isotropic
from .friction import FrictionSystem, drop_joint_duplicates, static_friction
from .initial import INITIAL_GAP, MAX_ATTEMPTS_PER_FIBER, InitialisationError, PlacementMonitor, last_init_frame
from .state import ArrayState


# ---- state ---------------------------------------------------------------------------------------------------
@dataclass
class FlexibleState(ArrayState):
    """Everything needed to continue a flexible run exactly. R replicas, F fibers, N segments per fiber, M = F N.

    ``position`` (R, M, 3) holds the segment centres regrown around the wrapped fiber centres of mass
    ``center_of_mass`` (R, F, 3) (a fiber is contiguous; its segments may stick out of the box); ``unwrap_shift``
    (R, M, 3) is the accumulated wrapping shift of each segment's fiber. ``velocity_prev`` (R, F, 3) and
    ``quaternion_rate_prev`` (R, M, 4) are the AB2 histories; ``joint_force`` (R, F, N-1, 3) the joint forces X of
    the previous step, which the friction solve of the next step uses (Eq. 2.92). Field names shared with
    ``State`` mean the same, so the run loop, writer and checkpoints treat both alike.
    """

    position: np.ndarray
    quaternion: np.ndarray
    velocity_prev: np.ndarray
    quaternion_rate_prev: np.ndarray
    unwrap_shift: np.ndarray
    box: np.ndarray
    le_offset: np.ndarray
    strain: np.ndarray
    center_of_mass: np.ndarray
    joint_force: np.ndarray
    step: int = 0
    has_history: bool = False

    @property
    def n_fibers(self) -> int:
        return self.center_of_mass.shape[1]

    @property
    def segments(self) -> int:
        return self.position.shape[1] // self.center_of_mass.shape[1]

    @classmethod
    def fresh(cls, center_of_mass: np.ndarray, quat: np.ndarray, box: np.ndarray, half_length: float) -> FlexibleState:
        """A state at step 0: centres of mass (R, F, 3) (wrapped into the box here), segment quaternions (R, M, 4),
        box (R, 3)."""
        R, F, _ = center_of_mass.shape
        M = quat.shape[1]
        N = M // F
        box = np.array(box, dtype=float).reshape(R, 3)
        center_of_mass = np.stack([space.wrap(c, b, 0.0)[0] for c, b in zip(np.asarray(center_of_mass, dtype=float), box)])
        q = quaternion.normalise(np.array(quat, dtype=float))
        p = quaternion.axis(q).reshape(R, F, N, 3)
        pos = fx.regrow(center_of_mass, p, half_length).reshape(R, M, 3)
        return cls(
            position=pos, quaternion=q, velocity_prev=np.zeros((R, F, 3)), quaternion_rate_prev=np.zeros((R, M, 4)),
            unwrap_shift=np.zeros((R, M, 3)), box=box, le_offset=np.zeros(R),
            strain=np.zeros(R), center_of_mass=center_of_mass, joint_force=np.zeros((R, F, N - 1, 3)),
        )  # fmt: skip


# ---- one evaluation ------------------------------------------------------------------------------------------
@dataclass
class FrictionContacts:
    """The candidate frictional contacts of one evaluation (h < h_fric, after the joint rule)."""

    a: np.ndarray  # (C,) first segment
    b: np.ndarray  # (C,) second segment (b > a)
    G_a: np.ndarray  # (C, 3) lever arm on a (b)
    G_b: np.ndarray  # (C, 3) lever arm on b
    normal: np.ndarray  # (C, 3) n from a to b
    image: np.ndarray  # (C,) z images crossed from a to b's minimum image
    force: np.ndarray  # (C, 3) friction force on a (zero where broken)
    normal_force: np.ndarray  # (C,) f(h) of Eq. 4.4 (> 0 repulsive)
    held: np.ndarray  # (C,) bool

    @classmethod
    def empty(cls) -> FrictionContacts:
        z3, z = np.zeros((0, 3)), np.zeros(0)
        return cls(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), z3, z3, z3, z, z3, z, np.zeros(0, dtype=bool))


@dataclass
class Evaluation:
    """Forces and velocities of one replica's configuration. Forces in F_s, torques in T_s unless noted."""

    u: np.ndarray  # (M, 3) segment velocities
    omega: np.ndarray  # (M, 3) segment angular velocities
    X: np.ndarray  # (F, N-1, 3) joint forces of this step
    Y: np.ndarray  # (F, N-1, 3) restoring torques
    theta: np.ndarray  # (F, N-1) bend deviations
    phi: np.ndarray  # (F, N-1) twist deviations
    normal_force: np.ndarray  # (M, 3)
    friction_force: np.ndarray  # (M, 3)
    virial: np.ndarray  # (3, 3) -sum r F over contacts and joints (b F_s), not yet divided by the volume
    min_gap: float
    worst_pair: tuple[int, int] | None
    contacts: int  # segment pairs with h < h_nor (adjacent segments excluded)
    overlaps: int  # of those, pairs that overlap (h < 0; the thesis code's ``overs``)
    capped: int  # of those, pairs deeper than the overlap cap (h < h_min: their force frozen; 0 without a cap)
    friction_candidates: int  # contacts with h < h_fric (after the joint rule)
    friction_contacts: int  # of those, held by static friction
    friction_passes: int
    friction: FrictionContacts


def _bincount3(idx: np.ndarray, weights: np.ndarray, n: int) -> np.ndarray:
    out = np.empty((n, 3))
    for k in range(3):
        out[:, k] = np.bincount(idx, weights=weights[:, k], minlength=n)
    return out


class FlexibleModel:
    """Constants and per-replica formulas of the linked-spherocylinder model for one FlexibleScene whose replicas
    share friction and attraction (``replica_models`` makes one per replica where they differ)."""

    def __init__(self, scene):
        self.scene = scene
        self.res = res = scene.resistance
        self.N = scene.segments
        self.F = scene.n_fibers
        self.M = self.F * self.N
        self.l = scene.segment_half_length
        self.rps = scene.segment_aspect_ratio
        self.torque_factor = forces.contact_torque_factor(self.rps)  # C1 = 3/(4 r_ps^2)
        self.joint_factor = fx.joint_torque_factor(self.rps)  # C0 = 3/(4 r_ps)
        self.shape_factor = res.jeffery_shape_factor
        self.trans_mobility = (1.0 / res.Y_A, 1.0 / res.X_A)
        self.rot_mobility = (1.0 / res.Y_C, 1.0 / res.X_C)
        self.k_b = scene.bending_constant
        self.k_t = scene.twisting_constant
        self.r_eq = fx.equilibrium_rotation(scene.bend_angle, scene.twist_angle)
        self.law = (scene.f_rep, scene.a_rep, scene.attraction, scene.a_att, scene.overlap_h_min)  # normal_force_magnitude
        self.h_nor = scene.normal_cutoff
        self.h_fric = scene.friction_cutoff
        self.mu = scene.friction
        self.friction_iterations = scene.friction_iterations
        self.fiber = np.repeat(np.arange(self.F), self.N)

    # ---- helpers ----------------------------------------------------------------------------------------------
    def frames(self, q: np.ndarray) -> np.ndarray:
        """(M, 3, 3) rows (x, y, p) with p renormalised as in quaternion.axis."""
        R = quaternion.rotation_matrix(q)
        R[..., 2, :] = quaternion.axis(q)
        return R

    def a_inv(self, p, v):
        return apply_transversely_isotropic(*self.trans_mobility, p, v)

    def c_inv(self, p, v):
        return apply_transversely_isotropic(*self.rot_mobility, p, v)

    def non_adjacent(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Mask of listed pairs (i < j) that are not neighbouring segments of one fiber."""
        return ~((j == i + 1) & (i // self.N == j // self.N))

    def friction_setup(self, a, b, h, normal, gap, u, t, p_a, p_b, a_inv_t, c_inv_t):
        """Lever arms G_a, G_b (Eqs. 2.117-2.118), the FrictionSystem and the Eq. 4.4 normal forces of candidate
        contacts a < b (indices into the per-segment mobility tensors ``a_inv_t``, ``c_inv_t``)."""
        half_g = 0.5 * gap[:, None]
        G_a = u[:, None] * p_a + half_g * normal
        G_b = t[:, None] * p_b - half_g * normal
        system = FrictionSystem(a, b, G_a, G_b, normal, a_inv_t, c_inv_t, self.torque_factor)
        return G_a, G_b, system, fx.normal_force_magnitude(h, *self.law)

    @staticmethod
    def contact_velocity(G_a, G_b, u_a, w_a, u_b, w_b, image_velocity):
        """Relative velocity du0 of the contact points (Eq. 2.92's right-hand side) from the segment velocities of
        both partners; the partner's image moves by -image_velocity e_x with its Lees-Edwards box (D6)."""
        image_u = u_b.copy()
        image_u[:, 0] -= image_velocity
        return u_a + fx.cross(w_a, G_a) - image_u - fx.cross(w_b, G_b)

    @staticmethod
    def contact_loads(a, b, G_a, G_b, Fc, n: int):
        """Forces and lever-arm moments G x F (n, 3) of contact forces Fc on a (and -Fc on b), summed per segment."""
        idx = np.concatenate([a, b])
        return (_bincount3(idx, np.concatenate([Fc, -Fc]), n),
                _bincount3(idx, np.concatenate([fx.cross(G_a, Fc), fx.cross(G_b, -Fc)]), n))  # fmt: skip

    def joint_velocities(self, p: np.ndarray, X: np.ndarray):
        """(du, domega) (M, 3) of joint forces X (F, N-1, 3): A^-1 (X_(i+1) - X_i), C0 C^-1 p x (X_(i+1) + X_i)."""
        diff = fx.joint_force_on_segments(X).reshape(-1, 3)
        total = fx.joint_force_sum(X).reshape(-1, 3)
        return self.a_inv(p, diff), self.joint_factor * self.c_inv(p, fx.cross(p, total))

    # ---- evaluation -------------------------------------------------------------------------------------------
    def evaluate(self, position, q, X_prev, box, offset, shear_rate, i, j) -> Evaluation:
        """Forces and velocities of one replica (see the module docstring). ``i, j`` is a superset list of
        segment pairs sorted by (i, j); pairs beyond the cutoffs contribute exact zeros."""
        M, N, F, l = self.M, self.N, self.F, self.l
        R = self.frames(q)
        p = R[:, 2, :]
        box = np.asarray(box, dtype=float)

        # normal forces (Eq. 4.4) over non-adjacent pairs
        keep = self.non_adjacent(i, j)
        i, j = i[keep], j[keep]
        f_normal = np.zeros((M, 3))
        t_normal = np.zeros((M, 3))
        virial = np.zeros((3, 3))
        min_gap, worst, n_contacts, n_overlaps, n_capped = np.inf, None, 0, 0, 0
        fric = np.zeros(0, dtype=np.int64)
        if i.size:
            raw = position[j] - position[i]
            s = space.minimum_image(raw, box, offset)
            cz = np.round(raw[:, 2] / box[2])
            c = segment_contact(s, p[i], p[j], l)
            h = c.gap - 2.0
            active = h < self.h_nor
            f = np.where(active, fx.normal_force_magnitude(h, *self.law), 0.0)
            F_i = -f[:, None] * c.normal
            idx = np.concatenate([i, j])
            f_normal = _bincount3(idx, np.concatenate([F_i, -F_i]), M)
            t_normal = _bincount3(idx, np.concatenate([fx.cross(c.u[:, None] * p[i], F_i), fx.cross(c.t[:, None] * p[j], -F_i)]), M)
            virial = stress.pair_virial(s, F_i)
            k = int(np.argmin(h))
            min_gap, worst, n_contacts = float(h[k]), (int(i[k]), int(j[k])), int(np.count_nonzero(active))
            n_overlaps, n_capped = int(np.count_nonzero(h < 0.0)), int(np.count_nonzero(h < self.law[4]))
            fric = np.flatnonzero(h < self.h_fric) if self.mu > 0.0 else np.zeros(0, dtype=np.int64)

        # restoring torques (Eqs. 2.48-2.58)
        Y, theta, phi = fx.restoring_torques(R.reshape(F, N, 3, 3), self.r_eq, self.k_b, self.k_t)
        y_seg = fx.segment_joint_torques(Y).reshape(M, 3)

        # known velocities (Eqs. 2.87-2.88)
        a = flow.ambient_velocity(position, shear_rate) + self.a_inv(p, f_normal)
        b = flow.jeffery_angular_velocity(p, shear_rate, self.shape_factor) + self.c_inv(p, self.torque_factor * t_normal + y_seg)

        # static friction with X_prev (Eq. 2.92), then this step's X (Eq. 2.93); with friction_iterations > 1 the
        # two are iterated (friction from the latest X), which removes the lag of Switzer's two-step method
        f_fric = np.zeros((M, 3))
        t_fric = np.zeros((M, 3))
        n_cand = n_held = passes = 0
        held = FrictionContacts.empty()
        system = None
        if fric.size:
            ci, cj = i[fric], j[fric]
            kept = drop_joint_duplicates(ci, cj, h[fric], N)
            sel = fric[kept]
            ci, cj = i[sel], j[sel]
            n_cand = int(sel.size)
            n = c.normal[sel]
            a_inv_t = transversely_isotropic(*self.trans_mobility, p)
            c_inv_t = transversely_isotropic(*self.rot_mobility, p)
            G_a, G_b, system, f_n = self.friction_setup(ci, cj, h[sel], n, c.gap[sel], c.u[sel], c.t[sel], p[ci], p[cj], a_inv_t, c_inv_t)
            image = cz[sel] * shear_rate * box[2]  # the partner's image moves with its LE box (D6)
        X = X_prev
        for _ in range(self.friction_iterations if system is not None else 1):
            if system is not None:
                du_x, dw_x = self.joint_velocities(p, X)
                a1, b1 = a + du_x, b + dw_x
                du0 = self.contact_velocity(G_a, G_b, a1[ci], b1[ci], a1[cj], b1[cj], image)
                result = static_friction(system, du0, f_n, self.mu, M)
                Fc = result.force
                f_fric, t_fric = self.contact_loads(ci, cj, G_a, G_b, Fc, M)
            u0 = a + self.a_inv(p, f_fric)
            omega0 = b + self.c_inv(p, self.torque_factor * t_fric)
            X = fx.solve_joint_forces(u0.reshape(F, N, 3), omega0.reshape(F, N, 3), p.reshape(F, N, 3), self.res, l)
        if system is not None:
            virial = virial + stress.pair_virial(s[sel], Fc)
            n_held, passes = int(np.count_nonzero(result.active)), result.passes
            held = FrictionContacts(ci, cj, G_a, G_b, n, cz[sel], Fc, f_n, result.active)

        # the final velocities (Eqs. 2.85-2.86)
        du, dw = self.joint_velocities(p, X)
        u, omega = u0 + du, omega0 + dw
        virial = virial + fx.joint_virial(p.reshape(F, N, 3), X, l)
        return Evaluation(
            u=u, omega=omega, X=X, Y=Y, theta=theta, phi=phi, normal_force=f_normal, friction_force=f_fric,
            virial=virial, min_gap=min_gap, worst_pair=worst, contacts=n_contacts, overlaps=n_overlaps, capped=n_capped,
            friction_candidates=n_cand, friction_contacts=n_held, friction_passes=passes, friction=held,
        )  # fmt: skip

    def slip_velocity(self, ev: Evaluation, box, shear_rate: float) -> np.ndarray:
        """Tangential relative velocity (C, 3) at each candidate frictional contact from the final u, omega:
        zero for a held contact up to the lag of X in Switzer's approximation."""
        fc = ev.friction
        ua = ev.u[fc.a] + fx.cross(ev.omega[fc.a], fc.G_a)
        ub = ev.u[fc.b] + fx.cross(ev.omega[fc.b], fc.G_b)
        ub[:, 0] -= fc.image * shear_rate * float(np.asarray(box)[2])
        du = ua - ub
        return du - np.einsum("ck,ck->c", du, fc.normal)[:, None] * fc.normal

    # ---- observables ------------------------------------------------------------------------------------------
    def elastic_energy(self, ev: Evaluation) -> np.ndarray:
        """E_elas per fiber (Eq. 4.11) in T_s x rad (k_b* units)."""
        return fx.elastic_energy(ev.theta, ev.phi, self.k_b, self.k_t)

    def stresslet_bracket(self, p: np.ndarray, omega: np.ndarray, shear_rate: float) -> np.ndarray:
        """The sum over segments (3, 3) of the thesis's stresslet bracket (Eq. 2.131) with p_dot = omega x p."""
        return stress.thesis_stresslet_bracket(p, fx.cross(omega, p), flow.velocity_gradient(shear_rate))

    def stress(self, virial: np.ndarray, bracket: np.ndarray, volume: float):
        """(total, virial, stresslet) particle stress components (6,) in eta0/t_s (Ch. 4, Eq. after 4.9) from an
        evaluation's ``virial`` and the ``stresslet_bracket`` sum of its segments.

        Stresslet: the slender-body bracket of every segment with the Ch. 4 prefactor 4 pi r_ps^3 / (3 ln(2 r_p) V*)
        (physics/stress.stresslet_prefactor with ln(2 r_ps) rescaled to ln(2 r_p)). The r F term of Ch. 4 is written
        as -sum r_i F_i of the non-hydrodynamic forces (normal, friction, joint), which equals sum r_i F_i^hyd for
        inertialess segments, from minimum-image pair separations (contacts) and joint separations (within a
        fiber), so periodic images add nothing spurious (see docs/flexible.md).
        """
        rps, rp = self.rps, self.scene.aspect_ratio
        v = stress.to_components(stress.virial_prefactor(rps, volume) * virial)
        sl = stress.to_components(stress.stresslet_prefactor("thesis", rps, volume) * bracket * np.log(2.0 * rps) / np.log(2.0 * rp))
        return v + sl, v, sl


# ---- initial states -------------------------------------------------------------------------------------------
def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniformly random rotations: normalised 4-D Gaussian vectors."""
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def equilibrium_shape(scene, first_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment frames (F, N, 3, 3) and centre offsets from the centre of mass (F, N, 3) of fibers in their
    equilibrium shape, given the frame of segment 0 of each (F, 3, 3)."""
    r_eq = fx.equilibrium_rotation(scene.bend_angle, scene.twist_angle)
    frames = fx.chain_frames(first_frame, r_eq, scene.segments)
    return frames, fx.joint_offsets(frames[..., 2, :], scene.segment_half_length)


def check_shape(scene) -> None:
    """Refuse an equilibrium shape whose non-adjacent segments overlap (e.g. a closed ring)."""
    h, i, j = fx.self_overlap(scene.bend_angle, scene.twist_angle, scene.segments, scene.segment_half_length)
    if h < 0.0:
        raise InitialisationError(
            f"the equilibrium shape (bend_angle {scene.bend_angle}, twist_angle {scene.twist_angle}, {scene.segments}"
            f" segments) makes segments {i} and {j} of one fiber overlap (h = {h:.3f} b)")


def random_sequential_addition(scene, rng: np.random.Generator, box, min_gap: float = INITIAL_GAP):
    """Fibers in their equilibrium shape at random centres of mass and random orientations, without overlaps
    (Sec. 4.2.3). Returns centres of mass (F, 3) and segment quaternions (F N, 4)."""
    F, N, l = scene.n_fibers, scene.segments, scene.segment_half_length
    box = np.asarray(box, dtype=float)
    reach = 2.0 * l + 2.0 + min_gap
    n_cells = np.maximum(np.floor(box / reach).astype(int), 1)
    width = box / n_cells
    cells: dict[tuple[int, int, int], list[int]] = {}
    seg_pos = np.empty((F * N, 3))
    seg_p = np.empty((F * N, 3))
    com = np.empty((F, 3))
    quats = np.empty((F * N, 4))
    monitor = PlacementMonitor(F, scene.volume_fraction, "linked fibers")
    for m in range(F):
        for _ in range(MAX_ATTEMPTS_PER_FIBER):
            monitor.attempt(m)
            r = (rng.random(3) - 0.5) * box
            q0 = random_quaternions(rng, 1)
            frames, d = equilibrium_shape(scene, quaternion.rotation_matrix(q0))
            pos = r + d[0]
            wrapped = space.minimum_image(pos, box, 0.0)
            p = frames[0, :, 2, :]
            keys = [tuple(k) for k in (np.floor((wrapped + 0.5 * box) / width).astype(int) % n_cells)]
            neigh = set()
            for key in set(keys):
                for dx in (-1, 0, 1):
                    for dy in (-1, 0, 1):
                        for dz in (-1, 0, 1):
                            neigh.update(cells.get(tuple((np.array(key) + (dx, dy, dz)) % n_cells), ()))
            if neigh:
                idx = np.fromiter(neigh, dtype=np.int64)
                a = np.repeat(np.arange(N), idx.size)
                b = np.tile(idx, N)
                s = space.minimum_image(seg_pos[b] - pos[a], box, 0.0)
                if np.any(segment_contact(s, p[a], seg_p[b], l).gap - 2.0 < min_gap):
                    continue
            sl = slice(m * N, (m + 1) * N)
            seg_pos[sl], seg_p[sl], com[m] = pos, p, r
            quats[sl] = fx.quaternion_from_matrix(frames[0])
            for k, key in enumerate(keys):
                cells.setdefault(key, []).append(m * N + k)
            break
        else:
            raise InitialisationError(
                f"config key 'init': random sequential addition placed only {m} of {F} fibers after"
                f" {MAX_ATTEMPTS_PER_FIBER} attempts for the next;"
                " the volume fraction is too high for init: random")
    return com, quats


def from_trajectory(path: str, scene, box):
    """Centres of mass and segment quaternions of the last frame of a (checked) flexible fiberpipe trajectory."""
    frame = last_init_frame(path, scene.n_fibers * scene.segments, box, flexible=True)
    centre, quat = np.asarray(frame["center"], dtype=float), np.asarray(frame["quaternion"], dtype=float)
    com = centre.reshape(scene.n_fibers, scene.segments, 3).mean(axis=1)
    return space.wrap(com, box, 0.0)[0], quat


def initial_flexible_state(scene) -> FlexibleState:
    """The scene's initial FlexibleState (each replica from its own seed)."""
    check_shape(scene)
    R, box = scene.replicas, np.asarray(scene.box)
    coms, quats = [], []
    for r in range(R):
        if scene.init == "random":
            rng = np.random.default_rng([*scene.noise_key(r), 0xF1E7])
            com, q = random_sequential_addition(scene, rng, box)
        else:
            com, q = from_trajectory(scene.init, scene, box)
        coms.append(com)
        quats.append(q)
    return FlexibleState.fresh(np.stack(coms), np.stack(quats), np.tile(box, (R, 1)), scene.segment_half_length)


def replica_models(scene) -> list["FlexibleModel"]:
    """The model of each replica of ``scene``: one object for all where friction and attraction agree, else one per
    distinct (mu, A_N) (scene.for_replica), shared by the replicas that have it."""
    made: dict[tuple[float, float], FlexibleModel] = {}
    for r in range(scene.replicas):
        key = (scene.frictions[r], scene.attractions[r])
        if key not in made:
            made[key] = FlexibleModel(scene.for_replica(r))
    return [made[(scene.frictions[r], scene.attractions[r])] for r in range(scene.replicas)]


# ---- run log ---------------------------------------------------------------------------------------------------
def _per_replica(values: tuple[float, ...]) -> str:
    """One value, or the replicas' values in order (``0, 5, 15 per replica``)."""
    if len(set(values)) == 1:
        return f"{values[0]:g}"
    return ", ".join(f"{v:g}" for v in values) + " per replica"


def model_plan(scene) -> list[str]:
    """The flexible model's modelling decisions, one line each with its reason (cf. engine/plan.py)."""
    lines = ["time unit: t_s = 1/shear rate (non-Brownian linked spherocylinders, Ch. 4)",
             f"fibers: {scene.n_fibers} x {scene.segments} segments, r_p = {scene.aspect_ratio:g}, r_ps = {scene.segment_aspect_ratio:g};"
             f" equilibrium shape theta = {scene.bend_angle:g}, phi = {scene.twist_angle:g}; k_b* = {scene.bending_constant:.4g},"
             f" k_t* = {scene.twisting_constant:.4g} (S_eff = {scene.stiffness:g}, Eq. 2.64)",
             "joints: exact per-fiber constraint solve (Eq. 2.93), segments regrown from the centres of mass (Eqs. 2.123-2.126)",
             f"normal force: Eq. 4.4 for h < {scene.normal_cutoff:g} b (f_rep = {scene.f_rep:g}, a_rep = {scene.a_rep:g},"
             f" A_N = {_per_replica(scene.attractions)})"
             + (f", frozen below g = {scene.overlap_cap:g} b (the thesis code's overlap cap)" if scene.overlap_cap is not None else "")
             + f"; LE cell list -> Verlet list (skin {scene.skin:g} b)"]
    if max(scene.frictions) > 0:
        how = "Switzer's two-step approximation" if scene.friction_iterations == 1 else f"{scene.friction_iterations} friction/joint passes"
        lines.append(f"friction: static, mu = {_per_replica(scene.frictions)} for h < {scene.friction_cutoff:g} b, groups by"
                     f" connected components, {how}")
    else:
        lines.append("friction: off (mu = 0)")
    p = scene.protocol
    if p.drying:
        lines.append(f"protocol: dry-rehydrate (Eq. 4.6) t = {list(p.times)}, ratio {p.ratio:g}, box every {p.box_every:g}")
    else:
        lines.append("protocol: never dried" + (f", shear off from t = {p.rest_from:g}" if p.rest_from is not None else ""))
    lines.append(f"shear: {'on' if scene.shear_rate > 0 else 'off'} (shear rate* = {scene.shear_rate:g}), Lees-Edwards boundaries")
    lines.append("integrator: Adams-Bashforth 2 with a forward-Euler first step (Eqs. 2.83-2.84, 2.123)")
    dt_elastic, dt_contact = scene.elastic_dt_limit, scene.contact_dt_limit
    lines.append(f"time step: dt* = {scene.dt:g} = {scene.dt / dt_elastic:.2f} of the bending/twisting limit {dt_elastic:.3g}"
                 + (f", {scene.dt / dt_contact:.2f} of the attractive-contact limit {dt_contact:.3g}" if math.isfinite(dt_contact) else "")
                 + " (neither fails loudly beyond it; `fiberpipe suggest-dt` also probes collisions)")
    lines.append(f"backend: {scene.backend} ({scene.precision})")
    return lines
