"""The inertial Brownian rigid-fiber step (thesis appendix A, Eqs. A.1-A.10), integrated exactly per body axis.

Per fiber, in its body frame (x_hat, y_hat, p) with the orientation frozen over the step, translation and
rotation are Ornstein-Uhlenbeck processes relaxing towards the inertialess rates:

    m* dv/dt = A* (v_target - v) + F_Br,   v_target = U + A*^-1 F_c
    I* dw/dt = C* (w_target - w) + T_Br - w x (I* w),   w_target = Omega - lambda (E.p) x p + C*^-1 T_c

with k_B T = (4/3) r_p^2 Y^C D_R* (in F_s b) for translation and Y^C D_R* (in T_s) for rotation (Eq. 2.62), and
the moments of inertia of Eq. A.5 made dimensionless by Eq. A.8. ``physics.langevin`` gives the exact update;
the rotation increment is applied to q as an exact finite rotation.

Correction to the thesis: the explicit scheme of Eqs. A.11-A.14 is stable only for dt < 2 m*/A*, which is why
Fig. A.1 needed dt* = 1e-7 at the smallest masses; the exact update removes that limit.
"""
from __future__ import annotations

import numpy as np

from ..physics import flow, quaternion
from ..physics.langevin import ou_coefficients
from ..physics.resistance import apply_transversely_isotropic


def rotate(quat: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Apply the finite rotation by the lab-frame rotation vector ``angle`` (N, 3) to q exactly.

    q_dot = M(omega) q is linear with M^2 = -|omega|^2/4, so exp(M) = cos(theta/2) + (2 sin(theta/2)/theta) M.
    """
    theta = np.linalg.norm(angle, axis=1, keepdims=True)
    small = theta < 1e-12
    factor = np.where(small, 1.0, 2.0 * np.sin(0.5 * theta) / np.where(small, 1.0, theta))
    return quaternion.normalise(np.cos(0.5 * theta) * quat + factor * quaternion.rate(quat, angle))


class InertialUpdate:
    """Per-scene constants of the inertial step: per-axis OU coefficients for each replica."""

    def __init__(self, scene, model):
        res = scene.resistance
        self.model = model
        self.dt = scene.dt
        i_perp, i_par = scene.moments_of_inertia
        self.inertia = np.array([i_perp, i_perp, i_par])
        rp2 = scene.aspect_ratio**2
        trans_drag = np.array([res.Y_A, res.Y_A, res.X_A])
        rot_drag = np.array([res.Y_C, res.Y_C, res.X_C])
        self.trans = []
        self.rot = []
        for d_r in scene.rotational_diffusivities:
            self.trans.append(ou_coefficients(trans_drag, scene.mass, 4.0 / 3.0 * rp2 * res.Y_C * d_r, scene.dt))
            self.rot.append([ou_coefficients(rot_drag[k], self.inertia[k], res.Y_C * d_r, scene.dt) for k in range(3)])

    def _gyroscopic(self, omega: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The term -w x (I w) of Eq. A.10 as an exact, energy-conserving sub-step.

        With w = a p + w_perp, w x (I w) = a (I_perp - I_par) p x w_perp: it turns w_perp about p at the rate
        -a (1 - I_par/I_perp) and leaves |w_perp| and a unchanged. Applied explicitly inside the relaxation it
        would pump energy into the rotation once the spin a dt is large (it is ~0.6 rad for m* = 1e-4, dt* = 1e-3).
        """
        i_perp, _, i_par = self.inertia
        a = np.sum(omega * p, axis=1, keepdims=True)
        w_perp = omega - a * p
        angle = -a * (1.0 - i_par / i_perp) * self.dt
        return a * p + w_perp * np.cos(angle) + np.cross(p, w_perp) * np.sin(angle)

    def step(self, position, quat, velocity, omega, inter, normals, replica):
        """Returns (displacement, quaternion_new, velocity_new, omega_new), all in the lab frame."""
        model, dt = self.model, self.dt
        R = quaternion.rotation_matrix(quat)  # rows: body axes in lab coordinates
        p = R[:, 2]
        rate = model.shear_rates[replica]
        v_target = flow.ambient_velocity(position, rate) + apply_transversely_isotropic(*model.trans_mobility, p, inter.force)
        w_target = flow.jeffery_angular_velocity(p, rate, model.shape_factor) + apply_transversely_isotropic(
            *model.rot_mobility, p, inter.torque)

        def ou(v_lab, target_lab, coeffs, xi1, xi2):
            vb = np.einsum("nij,nj->ni", R, v_lab)
            tb = np.einsum("nij,nj->ni", R, target_lab)
            c, drift, sv, a, b = (np.asarray(x) for x in coeffs)
            dev = vb - tb
            v_new = tb + dev * c + sv * xi1
            disp = tb * dt + dev * drift + a * xi1 + b * xi2
            return np.einsum("nji,nj->ni", R, v_new), np.einsum("nji,nj->ni", R, disp)

        trans = self.trans[replica]
        rot = [np.array([self.rot[replica][k][m] for k in range(3)]) for m in range(5)]
        v_new, displacement = ou(velocity, v_target, trans, normals[:, 0:3], normals[:, 3:6])
        w_new, rotation = ou(omega, w_target, rot, normals[:, 6:9], normals[:, 9:12])
        w_new = self._gyroscopic(w_new, p)
        # spin about p first, then the tilt of p: for an axisymmetric fiber the spin leaves p unchanged, so p
        # moves by exactly the perpendicular increment however fast the (physically irrelevant) spin is
        spin_angle = np.sum(rotation * p, axis=1, keepdims=True) * p
        q_new = rotate(rotate(quat, spin_angle), rotation - spin_angle)
        # the angular velocity turns with the body (its spin component stays along p): carry its body-frame
        # components into the new frame, so the fast spin does not leak into the tumbling of the next step
        w_new = np.einsum("nji,nj->ni", quaternion.rotation_matrix(q_new), np.einsum("nij,nj->ni", R, w_new))
        return displacement, q_new, v_new, w_new
