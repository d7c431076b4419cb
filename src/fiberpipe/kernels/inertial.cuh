// The inertial model (thesis appendix A) per fiber: engine/inertial.py's InertialUpdate.step with the exact per-axis
// Ornstein-Uhlenbeck update of physics/langevin.py, for the compiled rigid backends (rigid.cu's
// fiber_integrate_inertial; the CuPy kernels and the CPU engine). Templated on the real type and host-callable, as
// physics.cuh. The per-axis coefficients (c, drift, sigma_v, a, b of langevin.ou_coefficients, per replica) are
// computed once on the host (backends/rigid_layout.py, inertial_rows) in the Inr layout below. rigid.cu runs the step in
// float64 for float32 states too (see fiber_integrate_inertial).
//
// For float64 every expression keeps the operation order of the NumPy code: np.einsum("nij,nj->ni", R, v) adds the
// products (0 + 2) + 1 (as dot_np), np.einsum("nji,nj->ni", R, v) and np.sum over an axis of 3 add left to right
// (measured on the hosts of docs/cpu.md), so the CPU engine follows NumpyBackend bit for bit up to libm's sin/cos.
#pragma once

namespace fp {

// ---- layout of a replica's row of coefficients (backends/rigid_layout.py IN_*; tests/test_kernel_layout.py) -------
// translation at 0, rotation at IN_ROT, each five blocks of three body axes (x_hat, y_hat, p); IN_GYRO: 1 - I_par/I_perp
enum Inr { IN_C = 0, IN_DRIFT = 3, IN_SIGMA_V = 6, IN_A = 9, IN_B = 12, IN_ROT = 15, IN_GYRO = 30, IN_STRIDE = 32 };

FP_HD float f_sin(float x) { return sinf(x); }
FP_HD double f_sin(double x) { return sin(x); }
FP_HD float f_cos(float x) { return cosf(x); }
FP_HD double f_cos(double x) { return cos(x); }

// quaternion.rotation_matrix (Eq. 2.41): rows x_hat, y_hat (not renormalised, as in Python) and p (quat_axis)
template <typename T> struct Frame {
    V3<T> r0, r1, r2;
};

template <typename T> FP_HD Frame<T> quat_frame(const Q4<T>& q) {
    const T q0 = q.w, q1 = q.x, q2 = q.y, q3 = q.z;
    Frame<T> f;
    f.r0 = v3<T>(q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, T(2) * (q1 * q2 + q0 * q3), T(2) * (q1 * q3 - q0 * q2));
    f.r1 = v3<T>(T(2) * (q1 * q2 - q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, T(2) * (q2 * q3 + q0 * q1));
    f.r2 = quat_axis<T>(q);
    return f;
}

// R v (np.einsum("nij,nj->ni")): lab -> body components
template <typename T> FP_HD V3<T> to_body(const Frame<T>& R, const V3<T>& v) { return v3<T>(dot_np(R.r0, v), dot_np(R.r1, v), dot_np(R.r2, v)); }

// R^T b (np.einsum("nji,nj->ni")): body -> lab components
template <typename T> FP_HD V3<T> to_lab(const Frame<T>& R, const V3<T>& b) {
    return v3<T>((R.r0.x * b.x + R.r1.x * b.y) + R.r2.x * b.z, (R.r0.y * b.x + R.r1.y * b.y) + R.r2.y * b.z,
                 (R.r0.z * b.x + R.r1.z * b.y) + R.r2.z * b.z);
}

// np.sum(a * b, axis=-1) of 3-vectors: left to right
template <typename T> FP_HD T dot_lr(const V3<T>& a, const V3<T>& b) { return (a.x * b.x + a.y * b.y) + a.z * b.z; }

// One body axis k of langevin.py's update over dt: v' = v_t + (v - v_t) c + sigma_v xi1,
// dx = v_t dt + (v - v_t) drift + a xi1 + b xi2 (co: the five blocks of one motion, translation or rotation)
template <typename T> FP_HD void ou_axis(T vb, T tb, const double* co, int k, T xi1, T xi2, T dt, T& v_new, T& disp) {
    const T dev = vb - tb;
    v_new = (tb + dev * (T)co[IN_C + k]) + (T)co[IN_SIGMA_V + k] * xi1;
    disp = ((tb * dt + dev * (T)co[IN_DRIFT + k]) + (T)co[IN_A + k] * xi1) + (T)co[IN_B + k] * xi2;
}

// InertialUpdate.step's ``ou``: velocity v_lab relaxing to target_lab, per body axis, with normals z[0:3] (xi1) and
// z[3:6] (xi2); the new velocity and the displacement in the lab frame
template <typename T>
FP_HD void ou_lab(const Frame<T>& R, const V3<T>& v_lab, const V3<T>& target_lab, const double* co, const double* z, T dt, V3<T>& v_new,
                  V3<T>& disp) {
    const V3<T> vb = to_body(R, v_lab), tb = to_body(R, target_lab);
    V3<T> vn, d;
    ou_axis<T>(vb.x, tb.x, co, 0, (T)z[0], (T)z[3], dt, vn.x, d.x);
    ou_axis<T>(vb.y, tb.y, co, 1, (T)z[1], (T)z[4], dt, vn.y, d.y);
    ou_axis<T>(vb.z, tb.z, co, 2, (T)z[2], (T)z[5], dt, vn.z, d.z);
    v_new = to_lab(R, vn);
    disp = to_lab(R, d);
}

// InertialUpdate._gyroscopic: -w x (I w) of Eq. A.10 as the exact turn of w_perp about p by -a (1 - I_par/I_perp) dt
template <typename T> FP_HD V3<T> gyroscopic_turn(const V3<T>& w, const V3<T>& p, T gyro, T dt) {
    const T a = dot_lr(w, p);
    const V3<T> wp = sub(w, scale(a, p));
    const T angle = ((-a) * gyro) * dt;
    const T c = f_cos(angle), s = f_sin(angle);
    const V3<T> x = cross(p, wp);
    return v3<T>((a * p.x + wp.x * c) + x.x * s, (a * p.y + wp.y * c) + x.y * s, (a * p.z + wp.z * c) + x.z * s);
}

// engine/inertial.rotate: q turned exactly by the lab-frame rotation vector ``angle``
template <typename T> FP_HD Q4<T> rotate_exact(const Q4<T>& q, const V3<T>& angle) {
    const T theta = f_sqrt(dot_lr(angle, angle));
    const bool small = theta < T(1e-12);
    const T factor = small ? T(1) : (T(2) * f_sin(T(0.5) * theta)) / theta;
    const T c = f_cos(T(0.5) * theta);
    const Q4<T> r = quat_rate<T>(q, angle);
    return quat_normalise<T>(Q4<T>{c * q.w + factor * r.w, c * q.x + factor * r.x, c * q.y + factor * r.y, c * q.z + factor * r.z});
}

// float64 copies of a float32 state's vectors (the compiled backends do the inertial step in float64 for both)
template <typename T> FP_HD V3<double> widen(const V3<T>& v) { return v3<double>(v.x, v.y, v.z); }
template <typename T> FP_HD Q4<double> widen(const Q4<T>& q) { return Q4<double>{q.w, q.x, q.y, q.z}; }
template <typename T> FP_HD V3<T> narrow(const V3<double>& v) { return v3<T>((T)v.x, (T)v.y, (T)v.z); }

template <typename T> struct InertialMove {
    V3<T> dx, v, w;  // displacement, new translational and angular velocity (lab frame)
    Q4<T> q;         // new orientation
};

// InertialUpdate.step for one fiber: from q, the velocities v and w, the inertialess rates v_target and w_target
// (RigidModel.deterministic_rates), the replica's coefficient row ``co`` and the twelve normals z of
// brownian_normals(..., n_blocks=3) (xi1, xi2 of translation, then of rotation)
template <typename T>
FP_HD InertialMove<T> inertial_step(const Q4<T>& q, const V3<T>& v, const V3<T>& w, const V3<T>& v_target, const V3<T>& w_target,
                                   const double* co, const double z[12], T dt) {
    const Frame<T> R = quat_frame<T>(q);
    const V3<T> p = R.r2;
    InertialMove<T> m;
    V3<T> w_new, rotation;
    ou_lab<T>(R, v, v_target, co, z, dt, m.v, m.dx);
    ou_lab<T>(R, w, w_target, co + IN_ROT, z + 6, dt, w_new, rotation);
    w_new = gyroscopic_turn<T>(w_new, p, (T)co[IN_GYRO], dt);
    // spin about p first, then the tilt of p (see engine/inertial.py)
    const V3<T> spin = scale(dot_lr(rotation, p), p);
    m.q = rotate_exact<T>(rotate_exact<T>(q, spin), sub(rotation, spin));
    // the angular velocity turns with the body: its body-frame components carried into the new frame
    m.w = to_lab(quat_frame<T>(m.q), to_body(R, w_new));
    return m;
}

}  // namespace fp
