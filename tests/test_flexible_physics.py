"""Formulas of the linked-spherocylinder model: frames, regrowth, joint forces, restoring torques, Eq. 4.4, friction."""
import math

import numpy as np
import pytest

from fiberpipe.engine.friction import (
    FrictionSystem,
    drop_joint_duplicates,
    static_friction,
    tangent_basis,
)
from fiberpipe.physics import flexible as fx
from fiberpipe.physics import quaternion
from fiberpipe.physics.resistance import resistance_functions, transversely_isotropic


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    return quaternion.rotation_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))


def rotation_about(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K  # active rotation of column vectors


def test_stiffness_constants_follow_eq_2_64():
    assert fx.bending_constant(0.05, 5) == pytest.approx(625 * 0.05 / math.pi)  # 9.95, the thesis's k_b* ~ 10
    assert fx.twisting_constant(0.05, 5) == pytest.approx(0.67 * 625 * 0.05 / math.pi)


def test_quaternion_from_matrix_inverts_eq_2_41(rng):
    R = random_rotations(rng, 500)
    assert np.allclose(quaternion.rotation_matrix(fx.quaternion_from_matrix(R)), R, atol=1e-14)
    for axis in np.eye(3):  # half turns, where the q0-based formulas of Eqs. 2.42-2.45 fail
        q = np.concatenate([[0.0], axis])
        assert np.allclose(quaternion.rotation_matrix(fx.quaternion_from_matrix(quaternion.rotation_matrix(q))),
                           quaternion.rotation_matrix(q), atol=1e-14)


def test_equilibrium_rotation_is_a_bend_after_a_twist():
    th, ph = 0.6, 0.4
    R = fx.equilibrium_rotation(th, ph)
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    # p_eq makes the bend angle with p_(i-1) and lies at azimuth ph from x_(i-1); y_eq is y turned by ph about p
    assert R[2] @ np.array([0, 0, 1.0]) == pytest.approx(math.cos(th))
    assert math.atan2(R[2, 1], R[2, 0]) == pytest.approx(ph)
    assert np.allclose(R[1], [-math.sin(ph), math.cos(ph), 0.0])


def test_chain_frames_have_zero_deviation_and_constant_joint_angles(rng):
    first = random_rotations(rng, 7)
    r_eq = fx.equilibrium_rotation(0.6, 0.25)
    frames = fx.chain_frames(first, r_eq, 5)
    theta, phi, bend, twist = fx.joint_deviations(frames, r_eq)
    assert np.max(theta) < 1e-7 and np.max(phi) < 1e-7  # arctan2 of a round-off cross product
    p = frames[..., 2, :]
    assert np.allclose(np.einsum("fnk,fnk->fn", p[:, 1:], p[:, :-1]), math.cos(0.6))
    Y, _, _ = fx.restoring_torques(frames, r_eq, 10.0, 6.7)
    assert np.max(np.abs(Y)) < 1e-12


def test_regrowth_closes_joints_and_keeps_the_centre_of_mass(rng):
    p = rng.normal(size=(6, 5, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    com = rng.normal(size=(6, 3)) * 50
    r = fx.regrow(com, p, 7.5)
    assert np.allclose(r.mean(axis=1), com, atol=1e-12)
    assert np.max(fx.joint_gaps(r, p, 7.5)) < 1e-12
    # Eqs. 2.125-2.126 written out for segment 1 (r_1 of the thesis) and segment 3
    l, N = 7.5, 5
    r1 = com - (l / N) * sum(p[:, 0] + p[:, i] + 2 * sum((p[:, j] for j in range(1, i)), np.zeros_like(com)) for i in range(1, N))
    assert np.allclose(r[:, 0], r1)
    assert np.allclose(r[:, 3], r1 + l * p[:, 0] + 2 * l * (p[:, 1] + p[:, 2]) + l * p[:, 3])


def test_restoring_torque_turns_each_segment_toward_its_equilibrium_frame():
    r_eq = fx.equilibrium_rotation(0.6, 0.0)
    frames = fx.chain_frames(np.eye(3)[None], r_eq, 3)  # a planar arc bent about y
    eps, k_b, k_t = 0.05, 10.0, 6.7
    # pure bend: turn segment 1 by eps about its own y axis (e_y here)
    bent = frames.copy()
    bent[0, 1] = frames[0, 1] @ rotation_about([0, 1, 0], eps).T
    Y, theta, phi = fx.restoring_torques(bent, r_eq, k_b, k_t)
    assert theta[0, 0] == pytest.approx(eps, rel=1e-12) and phi[0, 0] == pytest.approx(0.0, abs=1e-12)
    seg = fx.segment_joint_torques(Y)
    # segment 1 gets -Y_1 + Y_2 = k_b eps about -e_y from joint 1 and the reaction of joint 2 (bent by -eps)
    assert np.allclose(seg[0, 1], [0.0, -2 * k_b * eps, 0.0], atol=1e-12)
    assert np.allclose(seg[0, 0], [0.0, k_b * eps, 0.0]) and np.allclose(seg[0, 2], [0.0, k_b * eps, 0.0])
    # twist: turning segment 2 about its axis is undone by a torque along -p (up to the twist axis c)
    twisted = frames.copy()
    twisted[0, 2] = frames[0, 2] @ rotation_about(frames[0, 2, 2], eps).T
    Y, theta, phi = fx.restoring_torques(twisted, r_eq, k_b, k_t)
    seg = fx.segment_joint_torques(Y)
    assert seg[0, 2] @ frames[0, 2, 2] < 0.0 and phi[0, 1] > 0.9 * eps
    # equal and opposite on the two segments of a joint: no net torque on the fiber
    assert np.allclose(seg.sum(axis=1), 0.0, atol=1e-12)


def test_elastic_energy_eq_4_11():
    theta = np.array([[0.1, 0.0, 0.2]])
    phi = np.array([[0.0, 0.3, 0.0]])
    assert fx.elastic_energy(theta, phi, 10.0, 6.7)[0] == pytest.approx(0.5 * (10 * (0.01 + 0.04) + 6.7 * 0.09))


def test_joint_forces_make_the_velocities_satisfy_every_joint(rng):
    res = resistance_functions(15.0)
    F, N, l = 8, 5, 15.0
    p = rng.normal(size=(F, N, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    u = rng.normal(size=(F, N, 3))
    w = rng.normal(size=(F, N, 3))
    X = fx.solve_joint_forces(u, w, p, res, l)
    diff = fx.joint_force_on_segments(X)
    total = fx.joint_force_sum(X)
    du = np.einsum("fnij,fnj->fni", transversely_isotropic(1 / res.Y_A, 1 / res.X_A, p), diff)
    dw = fx.joint_torque_factor(l) * np.einsum("fnij,fnj->fni", transversely_isotropic(1 / res.Y_C, 1 / res.X_C, p), fx.cross(p, total))
    assert np.max(np.abs(fx.joint_mismatch(u + du, w + dw, p, l))) < 1e-10
    M = fx.joint_matrix(p, res)
    assert np.allclose(M, np.swapaxes(M, 1, 2)) and np.all(np.linalg.eigvalsh(M) > 0)  # symmetric positive definite
    # internal forces: no net force on a fiber; the joint torque uses X_(i+1) + X_i (correction D17)
    assert np.allclose(diff.sum(axis=1), 0.0)


def test_normal_force_eq_4_4_is_continuous_and_constant_attraction_below_contact():
    f = fx.normal_force_magnitude(np.array([-0.2, -1e-12, 0.0, 1e-12, 0.1]), 150.0, 20.0, 50.0, 35.0)
    assert f[0] == pytest.approx(150 * math.exp(4.0) - 50.0)
    assert f[1] == pytest.approx(f[2]) and f[3] == pytest.approx(f[2], rel=1e-9)
    assert f[4] == pytest.approx(150 * math.exp(-2.0) - 50 * math.exp(-0.35))
    h = fx.equilibrium_separation(150.0, 20.0, 50.0, 35.0)
    assert h == pytest.approx(0.0616, abs=5e-5)  # docs/thesis_code.md, Sec. 3.6.1
    assert fx.normal_force_magnitude(h, 150.0, 20.0, 50.0, 35.0) == pytest.approx(0.0, abs=1e-10)
    assert fx.normal_force_magnitude(h - 1e-3, 150.0, 20.0, 50.0, 35.0) > 0 > fx.normal_force_magnitude(h + 1e-3, 150.0, 20.0, 50.0, 35.0)
    assert math.isnan(fx.equilibrium_separation(150.0, 20.0, 0.0, 35.0))


def test_tangent_basis_is_orthonormal_even_along_the_axes(rng):
    n = np.concatenate([np.eye(3), -np.eye(3), rng.normal(size=(50, 3))])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    E = tangent_basis(n)
    assert np.allclose(np.einsum("cki,ckj->cij", E, E), np.eye(2))
    assert np.allclose(np.einsum("ck,cki->ci", n, E), 0.0)


def _random_contacts(rng, M, C):
    a = rng.integers(0, M - 1, size=C)
    b = np.minimum(a + 1 + rng.integers(0, 3, size=C), M - 1)
    keep = a < b
    a, b = a[keep], b[keep]
    pairs = np.unique(np.stack([a, b], 1), axis=0)
    a, b = pairs[:, 0], pairs[:, 1]
    n = rng.normal(size=(a.size, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return a, b, rng.normal(size=(a.size, 3)) * 3, rng.normal(size=(a.size, 3)) * 3, n


def test_friction_forces_remove_the_tangential_relative_velocity(rng):
    """Apply the solved forces to free segments and recompute the contact velocities from scratch."""
    res = resistance_functions(10.0)
    M = 12
    p = rng.normal(size=(M, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    a_inv = transversely_isotropic(1 / res.Y_A, 1 / res.X_A, p)
    c_inv = transversely_isotropic(1 / res.Y_C, 1 / res.X_C, p)
    c1 = 3 / (4 * 10.0**2)
    a, b, Ga, Gb, n = _random_contacts(rng, M, 10)
    u0, w0 = rng.normal(size=(M, 3)), rng.normal(size=(M, 3))
    du0 = u0[a] + np.cross(w0[a], Ga) - u0[b] - np.cross(w0[b], Gb)
    system = FrictionSystem(a, b, Ga, Gb, n, a_inv, c_inv, c1)
    res_f = static_friction(system, du0, np.full(a.size, 1e9), mu=1.0, n_segments=M)
    assert res_f.active.all() and res_f.broken == 0
    Fc = res_f.force
    assert np.allclose(np.einsum("ck,ck->c", Fc, n), 0.0)  # in the contact plane
    f = np.zeros((M, 3))
    t = np.zeros((M, 3))
    np.add.at(f, a, Fc)
    np.add.at(f, b, -Fc)
    np.add.at(t, a, np.cross(Ga, Fc))
    np.add.at(t, b, np.cross(Gb, -Fc))
    u = u0 + np.einsum("mij,mj->mi", a_inv, f)
    w = w0 + c1 * np.einsum("mij,mj->mi", c_inv, t)
    du = u[a] + np.cross(w[a], Ga) - u[b] - np.cross(w[b], Gb)
    tangential = du - np.einsum("ck,ck->c", du, n)[:, None] * n
    assert np.max(np.abs(tangential)) < 1e-10


def test_coulomb_breaks_the_largest_violator_of_each_group_and_resolves(rng):
    res = resistance_functions(10.0)
    M = 6
    p = rng.normal(size=(M, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    a_inv = transversely_isotropic(1 / res.Y_A, 1 / res.X_A, p)
    c_inv = transversely_isotropic(1 / res.Y_C, 1 / res.X_C, p)
    # one group: contacts (0,1), (1,2), (2,3); a second group: (4,5)
    a, b = np.array([0, 1, 2, 4]), np.array([1, 2, 3, 5])
    n = rng.normal(size=(4, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    Ga, Gb = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    system = FrictionSystem(a, b, Ga, Gb, n, a_inv, c_inv, 0.03)
    du0 = rng.normal(size=(4, 3))
    free = static_friction(system, du0, np.ones(4), mu=1e12, n_segments=M).force
    mag = np.linalg.norm(free, axis=1)
    fn = np.ones(4)
    mu = 0.999 * min(mag)  # every contact violates at first
    out = static_friction(system, du0, fn, mu=mu, n_segments=M, max_passes=2)
    first = int(np.argmax(mag[:3]))
    assert not out.active[first] and not out.active[3] and out.active.sum() == 2  # one break per group per pass
    final = static_friction(system, du0, fn, mu=mu, n_segments=M)
    held = final.active
    assert np.all(np.linalg.norm(final.force[held], axis=1) <= mu * fn[held])
    # the surviving contacts' forces are those of the system without the broken ones
    solo = system.solve(system.rhs(du0), held)
    assert np.allclose(solo, final.force)


def test_a_contact_at_a_joint_counts_once():
    # segment 0 (fiber 0) touches segments 6 and 7 (adjacent, fiber 1) near their joint; also 2-9 (far)
    a = np.array([0, 0, 2])
    b = np.array([6, 7, 9])
    h = np.array([0.2, 0.1, 0.3])
    keep = drop_joint_duplicates(a, b, h, segments=5)
    assert keep.tolist() == [False, True, True]
    # 4 and 5 are not one fiber's neighbours (fibers 0 and 1 meet there): both kept
    assert drop_joint_duplicates(np.array([9, 9]), np.array([14, 15]), np.array([0.1, 0.2]), 5).tolist() == [True, True]


def test_a_tie_at_a_joint_does_not_depend_on_round_off():
    """Closest points at the shared joint give gaps equal up to round-off: the upper segment's contact is kept
    whichever of the two is larger in the last bits, the closer one beyond JOINT_TIE."""
    a, b = np.array([0, 0]), np.array([6, 7])
    for h in ([0.2, 0.2 + 3e-16], [0.2 + 3e-16, 0.2], [0.2, 0.2]):
        assert drop_joint_duplicates(a, b, np.array(h), segments=5).tolist() == [False, True]
    assert drop_joint_duplicates(a, b, np.array([0.2, 0.2 + 1e-8]), segments=5).tolist() == [True, False]


def test_joint_forces_exert_no_net_torque_on_a_fiber_only_with_the_plus_sign(rng):
    """Correction D17: with X_(i+1) at r_i + l p_i and -X_i at r_i - l p_i, sum_i [r_i x F_i + l p_i x (X_(i+1) + X_i)]
    vanishes for any X (the joint points coincide); the thesis's l p_i x (X_(i+1) - X_i) does not."""
    F, N, l = 4, 5, 6.0
    p = rng.normal(size=(F, N, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    r = fx.regrow(rng.normal(size=(F, 3)), p, l)
    X = rng.normal(size=(F, N - 1, 3))
    force = fx.joint_force_on_segments(X)
    plus = np.cross(r, force) + l * np.cross(p, fx.joint_force_sum(X))
    minus = np.cross(r, force) + l * np.cross(p, force)
    assert np.allclose(plus.sum(axis=1), 0.0, atol=1e-10)
    assert not np.allclose(minus.sum(axis=1), 0.0, atol=1e-3)
