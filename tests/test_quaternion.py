"""Quaternion kinematics: the rate formula moves p as p_dot = omega x p, and frames stay orthonormal."""
import numpy as np

from fiberpipe.physics import quaternion


def test_rate_rotates_axis_as_omega_cross_p(rng):
    q = quaternion.normalise(rng.normal(size=(20, 4)))
    omega = rng.normal(size=(20, 3))
    eps = 1e-7
    p = quaternion.axis(q)
    p_eps = quaternion.axis(q + eps * quaternion.rate(q, omega))
    assert np.allclose((p_eps - p) / eps, np.cross(omega, p), atol=1e-5)


def test_rate_rotates_whole_frame(rng):
    # every body axis (rows of R) obeys the same rigid rotation: d(row)/dt = omega x row
    q = quaternion.normalise(rng.normal(size=(5, 4)))
    omega = rng.normal(size=(5, 3))
    eps = 1e-7
    R = quaternion.rotation_matrix(q)
    R_eps = quaternion.rotation_matrix(q + eps * quaternion.rate(q, omega))
    for row in range(3):
        assert np.allclose((R_eps[:, row] - R[:, row]) / eps, np.cross(omega, R[:, row]), atol=1e-5)


def test_rate_preserves_norm_to_first_order(rng):
    q = quaternion.normalise(rng.normal(size=(50, 4)))
    qd = quaternion.rate(q, rng.normal(size=(50, 3)))
    assert np.allclose(np.sum(q * qd, axis=1), 0.0, atol=1e-14)


def test_rotation_matrix_orthonormal_and_axis_row(rng):
    q = quaternion.normalise(rng.normal(size=(50, 4)))
    R = quaternion.rotation_matrix(q)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, 2], quaternion.axis(q))


def test_from_axis_round_trip(rng):
    p = rng.normal(size=(100, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    p[0] = [0, 0, -1]
    p[1] = [0, 0, 1]
    assert np.allclose(quaternion.axis(quaternion.from_axis(p)), p, atol=1e-12)


def test_constant_rotation_integrates_to_exact_angle():
    # spin about y at unit rate for pi/2: p = e_z goes to e_x (AB2 with small dt and renormalisation)
    from fiberpipe.engine.integrator import ab2_increment

    q = quaternion.from_axis(np.array([[0.0, 0.0, 1.0]]))
    omega = np.array([[0.0, 1.0, 0.0]])
    dt, prev, hist = 1e-3, None, False
    for _ in range(int(round(np.pi / 2 / dt))):
        rate = quaternion.rate(q, omega)
        q = quaternion.normalise(q + ab2_increment(rate, prev, dt, hist))
        prev, hist = rate, True
    assert np.allclose(quaternion.axis(q), [[1.0, 0.0, 0.0]], atol=2e-3)
