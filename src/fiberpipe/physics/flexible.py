"""Formulas of the linked-spherocylinder (flexible fiber) model: no state, no I/O (thesis Secs. 2.3, 2.7-2.11, 2.14-2.15, Ch. 4).

A fiber of aspect ratio r_p = L/D is N_seg rigid segments of half-length l = r_ps b, r_ps = r_p / N_seg, joined
end to end by ball-and-socket joints. Segment i of a fiber has centre r_i, frame R_i (rows x_i, y_i, p_i, from its
quaternion, Eq. 2.41) and touches joint i at r_i - l p_i and joint i+1 at r_i + l p_i; joints 1..N_seg-1 are
internal. Arrays here carry a leading fiber axis: (F, N_seg, ...) for segments, (F, N_seg - 1, ...) for joints,
where joint index k = 0..N_seg-2 is the thesis's joint k+1 (between segments k and k+1).

Units: lengths in b, forces in F_s = 6 pi eta0 b l / t_s, torques in T_s = 8 pi eta0 l^3 / t_s, with l the segment
half-length. A force X applied at +-l p gives the torque l p x X, i.e. (3 / (4 r_ps)) p x X in T_s (C0), and a
contact force at lever arm G (in b) gives (3 / (4 r_ps^2)) G x F (C1).

Corrections to the thesis (docs/thesis_code.md, Sec. 4):

* D17: the torque of the joint forces on segment i is l p_i x (X_{i+1} + X_i) (the thesis writes X_{i+1} - X_i):
  X_{i+1} acts at +l p_i and -X_i at -l p_i.
* The bend and twist deviations use atan2(|a x b|, a.b) and the torque -k theta (a x b)/|a x b| is written as
  -k (theta / sin theta) (a x b), which is smooth at theta = 0. The original code had a dead zone
  (no torque for a.b > 1 - 1e-6, i.e. deviations below 1.4 mrad), so fibers never relaxed fully.
* Eq. 4.4's attraction is constant (F_att) for overlapping surfaces h <= 0 (used here), unlike Eq. 2.28.
"""
from __future__ import annotations

import math

import numpy as np

from .resistance import ResistanceFunctions

TWIST_TO_BEND = 0.67
"""k_t / k_b = 1 / (1 + nu) with Poisson's ratio nu = 0.5 (Eq. 2.51, Sec. 2.11)."""


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for (..., 3) arrays (np.cross without its axis handling, which dominates small-array cost)."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


# ---- constants -----------------------------------------------------------------------------------------------
def bending_constant(stiffness: float, segments: int) -> float:
    """k_b* = k_b t_s / (8 pi eta0 l^3) = N_seg^4 S_eff / pi (Eqs. 2.64-2.65), in T_s per radian."""
    return segments**4 * stiffness / math.pi


def twisting_constant(stiffness: float, segments: int) -> float:
    """k_t* = 0.67 k_b* (Sec. 2.11)."""
    return TWIST_TO_BEND * bending_constant(stiffness, segments)


def joint_torque_factor(segment_aspect_ratio: float) -> float:
    """C0 = 3 / (4 r_ps): the torque of a joint force X at +-l p is C0 p x X in T_s."""
    return 3.0 / (4.0 * segment_aspect_ratio)


# ---- time-step limit of the elastic modes ----------------------------------------------------------------------
BENT_SHAPE_MARGIN = 0.8
"""Factor on the straight-chain limit for a bent equilibrium shape, whose bending and twisting modes couple.
Measured critical dt / straight-chain prediction (tests/test_flexible_stability.py, docs/flexible.md): 0.97, 0.91,
0.89, 0.90 at bend angles 0.3, 0.6, 0.9, 1.2 (N_seg = 5, r_ps = 5); 0.95 at 0.6 (N_seg = 5, r_ps = 15, Ch. 4);
0.91, 0.86 at 0.6, 0.9 (N_seg = 4, r_ps = 5); a twist angle alone changes nothing."""


def chain_mode_factor(segments: int) -> float:
    """4 sin^2(pi (N_seg - 1) / (2 N_seg)): the largest eigenvalue of the nearest-neighbour coupling of the joint
    springs along a chain of N_seg segments (the path-graph Laplacian); 2 for two segments, -> 4 for long fibers."""
    return 4.0 * math.sin(math.pi * (segments - 1) / (2.0 * segments)) ** 2


def elastic_stability_limit(stiffness: float, segments: int, bend_angle: float, res: ResistanceFunctions) -> float:
    """The largest dt* (t_s) at which the explicit AB2 step damps every bending and twisting mode of a fiber.

    Linearised about a straight equilibrium shape, the twist of segment i obeys d(phi_i)/dt = -(k_t / X^C) (2 phi_i
    - phi_(i-1) - phi_(i+1)) (restoring torques of Eqs. 2.48-2.49 on a segment of axial rotational resistance X^C),
    so its modes decay at rates (k_t / X^C) mu_m, mu_m the eigenvalues of the path Laplacian, the largest
    chain_mode_factor(N_seg). Bending is the same with k_b / Y^C (free rotation: the joint forces only slow it).
    AB2 (y_(n+1) = y_n + dt (3/2 f_n - 1/2 f_(n-1))) on y' = -lambda y is stable for lambda dt < 1, hence
    dt_max = 1 / (chain_mode_factor max(k_t / X^C, k_b / Y^C)), times BENT_SHAPE_MARGIN for a bent shape. Beyond
    it the deviations do not run away to NaN: they grow until the angles wrap and then stay large, so a run would
    write wrong fibers without failing; the scene therefore rejects such a dt (flexible_scene.build_flexible_scene).
    """
    k_b = bending_constant(stiffness, segments)
    rate = chain_mode_factor(segments) * max(TWIST_TO_BEND * k_b / res.X_C, k_b / res.Y_C)
    return (BENT_SHAPE_MARGIN if bend_angle > 0.0 else 1.0) / rate


# ---- normal force (Eq. 4.4) ----------------------------------------------------------------------------------
def normal_force_magnitude(h, f_rep: float, a_rep: float, f_att: float = 0.0, a_att: float = 0.0, h_min: float = -math.inf):
    """f(h) = F_rep e^(-a_rep h) - F_att e^(-a_att h^2) for h > 0 and F_rep e^(-a_rep h) - F_att for h <= 0 (Eq. 4.4).

    Below ``h_min`` the force is f(h_min): the thesis's code freezes the centre-line distance of an overlapping pair
    at its ``over_cut`` (1.85 b in its sample input, so h_min = -0.15 b and the repulsion stays below ~3000 F_s;
    docs/flexible.md, "Overlap cap"); -inf (the default) is Eq. 4.4 as printed.
    Positive is repulsive: the force on segment i from j is -f n_ij with n_ij from i to j.
    """
    h = np.maximum(np.asarray(h, dtype=float), h_min)
    f = f_rep * np.exp(-a_rep * h)
    if f_att:
        f = f - f_att * np.where(h > 0.0, np.exp(-a_att * h * h), 1.0)
    return f


def equilibrium_separation(f_rep: float, a_rep: float, f_att: float, a_att: float) -> float:
    """The mechanical-equilibrium surface separation h_eq > 0 of Eq. 4.4: F_rep e^(-a_rep h) = F_att e^(-a_att h^2).

    Taking logs, a_att h^2 - a_rep h + ln(F_rep / F_att) = 0; the stable zero (force repulsive below it, attractive
    above) is the smaller root. Returns nan when the attraction never balances the repulsion for h > 0.
    """
    if f_att <= 0.0:
        return math.nan
    c = math.log(f_rep / f_att)
    if a_att == 0.0:
        h = c / a_rep
        return h if h > 0 else math.nan
    disc = a_rep * a_rep - 4.0 * a_att * c
    if disc < 0.0:
        return math.nan
    h = (a_rep - math.sqrt(disc)) / (2.0 * a_att)
    return h if h > 0.0 else math.nan


def contact_stability_limit(f_rep: float, a_rep: float, f_att: float, a_att: float, res: ResistanceFunctions) -> float:
    """The largest dt* at which explicit AB2 holds an attractive contact at its equilibrium separation (Eq. 4.4).

    Linearised at h_eq the normal force changes by -k dh, k = (a_rep - 2 a_att h_eq) F_att e^(-a_att h_eq^2), and
    two free segments pushed at their centres close the gap at 2 / Y^A per unit force: lambda = 2 k / Y^A, stable
    for lambda dt < 1. The joints of real fibers only lower that mobility (two crossed fibers at A_N = 50 stay put
    at 1.3x this dt), while a contact near a segment end adds lever-arm rotation (up to 0.75 / Y^C per segment).
    Beyond the limit the gap oscillates about h_eq without any overlap, so no run check can see it. Infinite
    without attraction or without a separation where the forces balance."""
    if f_att <= 0.0:
        return math.inf
    h_eq = equilibrium_separation(f_rep, a_rep, f_att, a_att)
    if not math.isfinite(h_eq):
        return math.inf
    stiffness = (a_rep - 2.0 * a_att * h_eq) * f_att * math.exp(-a_att * h_eq * h_eq)
    return res.Y_A / (2.0 * stiffness) if stiffness > 0.0 else math.inf


# ---- frames ----------------------------------------------------------------------------------------------------
def equilibrium_rotation(bend_angle: float, twist_angle: float) -> np.ndarray:
    """R_eq: body frame of segment i-1 -> equilibrium frame of segment i (Sec. 2.9, docs/thesis_code.md, Sec. 3.6.2).

    Rows: x_eq = (cos t cos f, cos t sin f, -sin t), y_eq = (-sin f, cos f, 0), p_eq = (sin t cos f, sin t sin f, cos t)
    in the basis (x_{i-1}, y_{i-1}, p_{i-1}): a rotation by the twist angle f about p_{i-1}, then by the bend
    angle t about the new y axis (the transpose of Eq. 2.33 with psi = 0, as in the thesis's code).
    """
    ct, st = math.cos(bend_angle), math.sin(bend_angle)
    cf, sf = math.cos(twist_angle), math.sin(twist_angle)
    return np.array([[ct * cf, ct * sf, -st], [-sf, cf, 0.0], [st * cf, st * sf, ct]])


def chain_frames(first: np.ndarray, r_eq: np.ndarray, segments: int) -> np.ndarray:
    """Frames (rows x, y, p) of every segment of fibers in their equilibrium shape: R_i = R_eq R_(i-1).

    first : (F, 3, 3) frame of segment 0 of each fiber; returns (F, segments, 3, 3).
    """
    out = np.empty(first.shape[:-2] + (segments, 3, 3))
    out[..., 0, :, :] = first
    for i in range(1, segments):
        out[..., i, :, :] = r_eq @ out[..., i - 1, :, :]
    return out


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion q with rotation_matrix(q) = R (Eqs. 2.42-2.45), robust for every rotation (Shepperd's choice).

    R : (..., 3, 3) proper rotation in the convention of Eq. 2.41 (rows are the body axes in lab coordinates).
    """
    R = np.asarray(R, dtype=float)
    r11, r12, r13 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r21, r22, r23 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r31, r32, r33 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    squares = np.stack([1 + r11 + r22 + r33, 1 + r11 - r22 - r33, 1 - r11 + r22 - r33, 1 - r11 - r22 + r33], axis=-1)
    k = np.argmax(squares, axis=-1)
    big = 0.5 * np.sqrt(np.maximum(np.take_along_axis(squares, k[..., None], axis=-1)[..., 0], 1e-300))
    f = 0.25 / big
    q = np.empty(R.shape[:-2] + (4,))
    cases = [
        (big, (r23 - r32) * f, (r31 - r13) * f, (r12 - r21) * f),
        ((r23 - r32) * f, big, (r12 + r21) * f, (r13 + r31) * f),
        ((r31 - r13) * f, (r12 + r21) * f, big, (r23 + r32) * f),
        ((r12 - r21) * f, (r13 + r31) * f, (r23 + r32) * f, big),
    ]
    for case, comps in enumerate(cases):
        sel = k == case
        for c in range(4):
            q[..., c] = np.where(sel, comps[c], q[..., c]) if case else comps[c]
    q *= np.where(q[..., :1] < 0.0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def self_overlap(bend_angle: float, twist_angle: float, segments: int, half_length: float) -> tuple[float, int, int]:
    """Smallest surface separation h between non-adjacent segments of a fiber in its equilibrium shape, and the pair.

    Returns (inf, -1, -1) for fewer than three segments. A negative h means the shape overlaps itself (a ring).
    """
    from .geometry import segment_contact

    if segments < 3:
        return math.inf, -1, -1
    frames = chain_frames(np.eye(3)[None], equilibrium_rotation(bend_angle, twist_angle), segments)[0]
    p = frames[:, 2, :]
    d = joint_offsets(p[None], half_length)[0]
    ii, jj = np.triu_indices(segments, k=2)
    h = segment_contact(d[jj] - d[ii], p[ii], p[jj], half_length).gap - 2.0
    k = int(np.argmin(h))
    return float(h[k]), int(ii[k]), int(jj[k])


# ---- regrowth (Eqs. 2.123-2.126) -------------------------------------------------------------------------------
def joint_offsets(p: np.ndarray, half_length: float) -> np.ndarray:
    """Segment centres relative to their fiber's centre of mass for axes p (F, N, 3) (Eqs. 2.125-2.126).

    Each joint joins r_(i-1) + l p_(i-1) and r_i - l p_i, so r_i - r_(i-1) = l (p_(i-1) + p_i); the offsets are
    shifted so that they average to zero (Eq. 2.124).
    """
    steps = half_length * (p[..., :-1, :] + p[..., 1:, :])
    d = np.concatenate([np.zeros_like(p[..., :1, :]), np.cumsum(steps, axis=-2)], axis=-2)
    return d - d.mean(axis=-2, keepdims=True)


def regrow(center_of_mass: np.ndarray, p: np.ndarray, half_length: float) -> np.ndarray:
    """Segment centres (F, N, 3) of fibers regrown from their centres of mass (F, 3) (Eqs. 2.125-2.126)."""
    return center_of_mass[..., None, :] + joint_offsets(p, half_length)


def joint_gaps(center: np.ndarray, p: np.ndarray, half_length: float) -> np.ndarray:
    """|r_(i-1) + l p_(i-1) - (r_i - l p_i)| per joint (F, N-1): zero for an inextensible fiber (Eq. 2.29)."""
    gap = center[..., :-1, :] + half_length * p[..., :-1, :] - center[..., 1:, :] + half_length * p[..., 1:, :]
    return np.linalg.norm(gap, axis=-1)


# ---- restoring torques (Eqs. 2.48-2.58, 4.3) ------------------------------------------------------------------
def _angle_and_axis(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """theta = angle(a, b) in [0, pi] and theta (a x b) / |a x b| (the rotation vector taking a to b; 0 at theta = 0)."""
    axb = cross(a, b)
    s = np.linalg.norm(axb, axis=-1)
    c = np.einsum("...k,...k->...", a, b)
    theta = np.arctan2(s, c)
    # theta / sin(theta) -> 1 as theta -> 0; at theta = pi the axis is undefined and no torque is applied
    scale = np.where(s > 1e-12, theta / np.where(s > 1e-12, s, 1.0), np.where(c > 0.0, 1.0, 0.0))
    return theta, scale[..., None] * axb


def joint_deviations(frames: np.ndarray, r_eq: np.ndarray):
    """Bend and twist deviations of every joint from the equilibrium shape (Eqs. 2.52-2.58).

    frames : (F, N, 3, 3) rows (x, y, p) per segment; r_eq (3, 3) or (F, N-1, 3, 3).
    Returns (theta, phi, bend_vector, twist_vector): theta, phi (F, N-1) in [0, pi]; bend_vector = theta e_b with
    e_b = p_i x p_eq / |...|; twist_vector = phi e_t with e_t = y_perp x y_eq_perp / |...|, where y and y_eq are
    projected onto the plane normal to c = (r_i - r_(i-1)) / |...| ∝ p_(i-1) + p_i. Segment i here is the
    upper segment of the joint.
    """
    prev, cur = frames[..., :-1, :, :], frames[..., 1:, :, :]
    eq = r_eq @ prev  # equilibrium frames of the upper segments, rows (x_eq, y_eq, p_eq)
    p, p_eq = cur[..., 2, :], eq[..., 2, :]
    theta, bend = _angle_and_axis(p, p_eq)
    c = prev[..., 2, :] + p
    c = c / np.linalg.norm(c, axis=-1, keepdims=True)

    def perp(v):
        w = v - np.einsum("...k,...k->...", v, c)[..., None] * c
        return w / np.maximum(np.linalg.norm(w, axis=-1, keepdims=True), 1e-300)

    phi, twist = _angle_and_axis(perp(cur[..., 1, :]), perp(eq[..., 1, :]))
    return theta, phi, bend, twist


def restoring_torques(frames: np.ndarray, r_eq: np.ndarray, k_b: float, k_t: float):
    """Joint torques Y (F, N-1, 3) in T_s (Eqs. 2.48-2.49, 4.3) and the deviations (theta, phi).

    Y_i = -k_b theta_i e_b - k_t phi_i e_t. Segment i receives Y_(i+1) - Y_i (Eq. 2.7), so the upper segment of a
    joint gets -Y (turning p toward p_eq, y toward y_eq) and the lower one +Y.
    """
    theta, phi, bend, twist = joint_deviations(frames, r_eq)
    return -k_b * bend - k_t * twist, theta, phi


def segment_joint_torques(Y: np.ndarray) -> np.ndarray:
    """Y_(i+1) - Y_i per segment (F, N, 3) from joint torques (F, N-1, 3), with Y = 0 at the free ends."""
    F, J, _ = Y.shape
    out = np.zeros((F, J + 1, 3))
    out[:, :-1] += Y
    out[:, 1:] -= Y
    return out


def elastic_energy(theta: np.ndarray, phi: np.ndarray, k_b: float, k_t: float) -> np.ndarray:
    """E_elas per fiber = 1/2 sum_joints [k_b theta^2 + k_t phi^2] (Eq. 4.11) for deviations (F, N-1), in T_s x rad."""
    return 0.5 * (k_b * np.sum(theta * theta, axis=-1) + k_t * np.sum(phi * phi, axis=-1))


# ---- joint (inextensibility) forces (Eqs. 2.94-2.101) ---------------------------------------------------------
def _mobility(perp: float, par: float, p: np.ndarray) -> np.ndarray:
    eye = np.eye(3)
    return perp * eye + (par - perp) * p[..., :, None] * p[..., None, :]


def joint_projection_factor(res: ResistanceFunctions) -> float:
    """C2 = 3 / (4 Y^C): l (omega x p) of a joint force pair X at +-l p is C2 (delta - pp) X (joint_matrix)."""
    return 3.0 / (4.0 * res.Y_C)


def joint_matrix(p: np.ndarray, res: ResistanceFunctions) -> np.ndarray:
    """The symmetric block-tridiagonal matrix M (F, 3(N-1), 3(N-1)) of the joint velocity constraints.

    X adds A_k^-1 (X_(k+1) - X_k) to u_k and l (omega_k x p_k) = C2 P_k (X_(k+1) + X_k) with C2 = 3/(4 Y^C) and
    P_k = delta - p_k p_k, so the mismatch of joint k (between segments k-1 and k) grows by
        (-A_(k-1)^-1 + C2 P_(k-1)) X_(k-1) + (A_(k-1)^-1 + A_k^-1 + C2 (P_(k-1) + P_k)) X_k + (-A_k^-1 + C2 P_k) X_(k+1),
    the thesis's S, T, U blocks (Eqs. 2.95-2.97) up to an overall sign.
    """
    F, N, _ = p.shape
    J = N - 1
    a_inv = _mobility(1.0 / res.Y_A, 1.0 / res.X_A, p)
    c2 = joint_projection_factor(res)
    proj = c2 * (np.eye(3) - p[..., :, None] * p[..., None, :])
    M = np.zeros((F, J, 3, J, 3))
    for k in range(J):  # joint k joins segments k (lower) and k+1 (upper)
        M[:, k, :, k, :] = a_inv[:, k] + a_inv[:, k + 1] + proj[:, k] + proj[:, k + 1]
        if k + 1 < J:
            off = -a_inv[:, k + 1] + proj[:, k + 1]
            M[:, k, :, k + 1, :] = off
            M[:, k + 1, :, k, :] = off
    return M.reshape(F, 3 * J, 3 * J)


def joint_mismatch(u: np.ndarray, omega: np.ndarray, p: np.ndarray, half_length: float) -> np.ndarray:
    """d/dt of r_(k-1) + l p_(k-1) - r_k + l p_k per joint (F, N-1, 3) (Eq. 2.94)."""
    tip = u + half_length * cross(omega, p)
    tail = u - half_length * cross(omega, p)
    return tip[:, :-1] - tail[:, 1:]


def solve_joint_forces(u: np.ndarray, omega: np.ndarray, p: np.ndarray, res: ResistanceFunctions, half_length: float) -> np.ndarray:
    """Joint forces X (F, N-1, 3) that make the segment velocities (u, omega) (F, N, 3) satisfy every joint (Eq. 2.93)."""
    F, N, _ = p.shape
    rhs = -joint_mismatch(u, omega, p, half_length).reshape(F, 3 * (N - 1), 1)
    return np.linalg.solve(joint_matrix(p, res), rhs).reshape(F, N - 1, 3)


def joint_force_on_segments(X: np.ndarray) -> np.ndarray:
    """X_(i+1) - X_i per segment (F, N, 3), X = 0 at the free ends."""
    F, J, _ = X.shape
    out = np.zeros((F, J + 1, 3))
    out[:, :-1] += X
    out[:, 1:] -= X
    return out


def joint_force_sum(X: np.ndarray) -> np.ndarray:
    """X_(i+1) + X_i per segment (F, N, 3): the joint forces' torque is l p_i x this (correction D17)."""
    F, J, _ = X.shape
    out = np.zeros((F, J + 1, 3))
    out[:, :-1] += X
    out[:, 1:] += X
    return out


def joint_virial(p: np.ndarray, X: np.ndarray, half_length: float) -> np.ndarray:
    """sum over joints of (r_k - r_(k-1)) X_k (3, 3) in b F_s: the joints' part of -sum_i r_i F_i (Eq. 2.128).

    Segment k-1 gets +X_k and segment k gets -X_k, so -sum r F = sum (r_k - r_(k-1)) X_k with
    r_k - r_(k-1) = l (p_(k-1) + p_k); fibers are contiguous, so no periodic image enters.
    """
    d = half_length * (p[:, :-1] + p[:, 1:])
    return np.einsum("fja,fjb->ab", d, X)
