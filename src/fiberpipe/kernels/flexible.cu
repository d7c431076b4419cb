// Kernels of the flexible (linked-spherocylinder) model for backends/cupy_flexible.py, float64 only.
//
// Each kernel is the per-item body of one part of engine/flexible.py's FlexibleModel.evaluate (thesis Ch. 2
// Secs. 2.7-2.15, Ch. 4), written against the device functions of physics.cuh and keeping the NumPy operation
// order (compiled with --fmad=false), so that an evaluation follows the reference to rounding:
//
//   k_frames          per segment: frame rows (x, y, p) of Eq. 2.41, p renormalised (quaternion.axis)
//   k_pairs           per listed pair: minimum image, closest points, Eq. 4.4 force and its torques
//   k_gather          per segment: sum of its pair terms in np.bincount's order (no atomics: deterministic)
//   k_joints          per joint: bend / twist deviations and restoring torque Y (Eqs. 2.48-2.58, 4.3)
//   k_rates           per segment: a = U + A^-1 F^N, b = Omega - lambda (E.p) x p + C^-1 (C1 T^N + Y_(i+1) - Y_i)
//   k_add_loads       per segment: u0 = a + A^-1 F, omega0 = b + C^-1 (C1 T) (the friction loads)
//   k_joint_velocity  per segment: base + the velocities of joint forces X (A^-1 (X_(i+1) - X_i), C0 C^-1 p x ...)
//   k_joint_solve     per fiber: the block-tridiagonal joint system (Eqs. 2.94-2.97) by block Gaussian elimination
//   k_record_terms    per segment: its terms of a series record's sums (stresslet bracket, p p)
//   k_elastic_energy  per fiber: E_elas of Eq. 4.11
//
// Every kernel is a loop over its items: a grid-stride loop on the device, a plain loop when compiled for the host
// with -DFP_HOST_EMULATION (tests/test_gpu_flexible.py runs the backend on the CPU that way). Arrays are row-major
// float64: (M, 3) per segment, (M, 9) frames, (F, N-1, 3) per joint, (P, PAIR_STRIDE) per pair.
#include "physics.cuh"

#ifdef FP_HOST_EMULATION
#define FP_KERNEL extern "C"
#define FP_ITEMS(idx, n) for (long long idx = 0; idx < (long long)(n); ++idx)
#else
#define FP_KERNEL extern "C" __global__
#define FP_ITEMS(idx, n) \
    for (long long idx = blockIdx.x * (long long)blockDim.x + threadIdx.x; idx < (long long)(n); idx += (long long)gridDim.x * blockDim.x)
#endif

// per-pair record of k_pairs (keep in sync with backends/cupy_flexible.py)
#define PAIR_F 0      // force on i from j (3)
#define PAIR_TI 3     // u p_i x F (3)
#define PAIR_TJ 6     // t p_j x (-F) (3)
#define PAIR_H 9      // surface gap h = g - 2
#define PAIR_G 10     // centre-line gap g
#define PAIR_U 11     // closest-point parameter on i
#define PAIR_T 12     // closest-point parameter on j
#define PAIR_N 13     // unit normal from i to j (3)
#define PAIR_S 16     // minimum-image separation r_j - r_i (3)
#define PAIR_CZ 19    // z images crossed from i to j's minimum image
#define PAIR_STRIDE 20

namespace fp {
typedef double R8;

FP_HD V3<R8> load3(const R8* a, long long k) { return v3<R8>(a[3 * k], a[3 * k + 1], a[3 * k + 2]); }
FP_HD void store3(R8* a, long long k, const V3<R8>& v) {
    a[3 * k] = v.x;
    a[3 * k + 1] = v.y;
    a[3 * k + 2] = v.z;
}
FP_HD R8 norm3(const V3<R8>& a) { return f_sqrt(a.x * a.x + a.y * a.y + a.z * a.z); }

// physics/flexible.py _angle_and_axis: theta = angle(a, b) and theta (a x b) / |a x b| (0 at theta = 0)
FP_HD V3<R8> angle_and_axis(const V3<R8>& a, const V3<R8>& b, R8& theta) {
    const V3<R8> axb = cross(a, b);
    const R8 s = norm3(axb);
    const R8 c = dot_np(a, b);
    theta = atan2(s, c);
    const R8 sc = s > 1e-12 ? theta / s : (c > 0.0 ? 1.0 : 0.0);
    return scale(sc, axb);
}

// the projection of v normal to the unit vector c, normalised (joint_deviations' perp)
FP_HD V3<R8> perp_unit(const V3<R8>& v, const V3<R8>& c) {
    const R8 vc = dot_np(v, c);
    const V3<R8> w = v3<R8>(v.x - vc * c.x, v.y - vc * c.y, v.z - vc * c.z);
    const R8 n = np_max(norm3(w), 1e-300);
    return v3<R8>(w.x / n, w.y / n, w.z / n);
}

// 3 x 3 helpers for the joint solve (row-major)
struct M3 {
    R8 a[9];
};
FP_HD M3 ti_matrix(R8 perp, R8 diff, const V3<R8>& p) {  // perp delta + diff pp (resistance.transversely_isotropic)
    const R8 q[3] = {p.x, p.y, p.z};
    M3 m;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m.a[3 * r + c] = (r == c ? perp : 0.0) + diff * q[r] * q[c];
    return m;
}
FP_HD M3 m_add(const M3& x, const M3& y, R8 sy) {
    M3 m;
    for (int k = 0; k < 9; ++k) m.a[k] = x.a[k] + sy * y.a[k];
    return m;
}
FP_HD M3 m_mul(const M3& x, const M3& y) {
    M3 m;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m.a[3 * r + c] = x.a[3 * r] * y.a[c] + x.a[3 * r + 1] * y.a[3 + c] + x.a[3 * r + 2] * y.a[6 + c];
    return m;
}
FP_HD V3<R8> m_apply(const M3& x, const V3<R8>& v) {
    return v3<R8>(x.a[0] * v.x + x.a[1] * v.y + x.a[2] * v.z, x.a[3] * v.x + x.a[4] * v.y + x.a[5] * v.z,
                  x.a[6] * v.x + x.a[7] * v.y + x.a[8] * v.z);
}
FP_HD M3 m_inverse(const M3& x) {  // adjugate / determinant (the blocks are SPD and well conditioned)
    const R8* a = x.a;
    M3 m;
    m.a[0] = a[4] * a[8] - a[5] * a[7];
    m.a[1] = a[2] * a[7] - a[1] * a[8];
    m.a[2] = a[1] * a[5] - a[2] * a[4];
    m.a[3] = a[5] * a[6] - a[3] * a[8];
    m.a[4] = a[0] * a[8] - a[2] * a[6];
    m.a[5] = a[2] * a[3] - a[0] * a[5];
    m.a[6] = a[3] * a[7] - a[4] * a[6];
    m.a[7] = a[1] * a[6] - a[0] * a[7];
    m.a[8] = a[0] * a[4] - a[1] * a[3];
    const R8 det = a[0] * m.a[0] + a[1] * m.a[3] + a[2] * m.a[6];
    for (int k = 0; k < 9; ++k) m.a[k] /= det;
    return m;
}

// ---- sums in np.add.reduce's order ------------------------------------------------------------------------------------
// NumPy's pairwise_sum over n items at(first) .. at(first + n - 1): fewer than 8 in sequence; up to 128 in eight
// interleaved partial sums, combined ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), then the rest in sequence;
// beyond that the two halves (split at a multiple of 8) alone, then added. Recursive, so not force-inlined.
#ifdef __CUDACC__
#define FP_HD_RECURSIVE __host__ __device__
#else
#define FP_HD_RECURSIVE inline
#endif
template <class At> FP_HD_RECURSIVE R8 np_sum(const At& at, long long first, long long n) {
    if (n < 8) {
        R8 s = 0.0;
        for (long long i = 0; i < n; ++i) s += at(first + i);
        return s;
    }
    if (n <= 128) {
        R8 r[8];
        for (int k = 0; k < 8; ++k) r[k] = at(first + k);
        long long i = 8;
        for (; i < n - n % 8; i += 8)
            for (int k = 0; k < 8; ++k) r[k] += at(first + i + k);
        R8 s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; ++i) s += at(first + i);
        return s;
    }
    long long half = n / 2;
    half -= half % 8;
    return np_sum(at, first, half) + np_sum(at, first + half, n - half);
}

struct Squares {  // at(i) = a_i^2 (the elementwise a * a that np.sum then reduces)
    const R8* a;
    FP_HD R8 operator()(long long i) const { return a[i] * a[i]; }
};
}  // namespace fp

using namespace fp;

// ---- per segment: frames (quaternion.rotation_matrix with the renormalised axis, FlexibleModel.frames) --------------
FP_HD void frames_item(long long n, const R8* q, R8* frame, R8* p) {
    const R8 q0 = q[4 * n], q1 = q[4 * n + 1], q2 = q[4 * n + 2], q3 = q[4 * n + 3];
    R8* R = frame + 9 * n;
    R[0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3;
    R[1] = 2 * (q1 * q2 + q0 * q3);
    R[2] = 2 * (q1 * q3 - q0 * q2);
    R[3] = 2 * (q1 * q2 - q0 * q3);
    R[4] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3;
    R[5] = 2 * (q2 * q3 + q0 * q1);
    const V3<R8> ax = v3<R8>(2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3);
    const R8 nrm = norm3(ax);
    const V3<R8> pn = v3<R8>(ax.x / nrm, ax.y / nrm, ax.z / nrm);
    R[6] = pn.x;
    R[7] = pn.y;
    R[8] = pn.z;
    store3(p, n, pn);
}
FP_KERNEL void k_frames(long long M, const R8* q, R8* frame, R8* p) {
    FP_ITEMS(n, M) frames_item(n, q, frame, p);
}

// ---- per pair: normal force of Eq. 4.4 at the closest points (FlexibleModel.evaluate, "normal forces") -----------
FP_HD void pair_item(long long k, const long long* pi, const long long* pj, const R8* pos, const R8* p, R8 Lx, R8 Ly, R8 Lz, R8 offset, R8 l, R8 f_rep, R8 a_rep, R8 f_att, R8 a_att, R8 h_min, R8 h_nor, R8* out) {
    const long long i = pi[k], j = pj[k];
    const V3<R8> raw = sub(load3(pos, j), load3(pos, i));
    const V3<R8> s = minimum_image(raw, Lx, Ly, Lz, offset);
    const V3<R8> ui = load3(p, i), uj = load3(p, j);
    const Contact<R8> c = segment_contact(s, ui, uj, l);
    const R8 h = c.g - 2.0;
    const R8 f = h < h_nor ? normal_force_eq44(h, f_rep, a_rep, f_att, a_att, h_min) : 0.0;
    const V3<R8> F = scale(-f, c.n);
    R8* o = out + PAIR_STRIDE * k;
    store3(o + PAIR_F, 0, F);
    store3(o + PAIR_TI, 0, cross(scale(c.u, ui), F));
    store3(o + PAIR_TJ, 0, cross(scale(c.t, uj), neg(F)));
    o[PAIR_H] = h;
    o[PAIR_G] = c.g;
    o[PAIR_U] = c.u;
    o[PAIR_T] = c.t;
    store3(o + PAIR_N, 0, c.n);
    store3(o + PAIR_S, 0, s);
    o[PAIR_CZ] = f_rint(raw.z / Lz);
}
FP_KERNEL void k_pairs(long long P, const long long* pi, const long long* pj, const R8* pos, const R8* p, R8 Lx, R8 Ly, R8 Lz,
                       R8 offset, R8 l, R8 f_rep, R8 a_rep, R8 f_att, R8 a_att, R8 h_min, R8 h_nor, R8* out) {
    FP_ITEMS(k, P) pair_item(k, pi, pj, pos, p, Lx, Ly, Lz, offset, l, f_rep, a_rep, f_att, a_att, h_min, h_nor, out);
}

// ---- per segment: pair sums in the order of np.bincount over concatenate([i, j]) -----------------------------------
// ptr (M + 1) and entry (2P) list the incidences of each segment in ascending concatenated index: entry e < P is
// side i of pair e, e >= P side j of pair e - P.
FP_HD void gather_item(long long n, long long P, const long long* ptr, const long long* entry, const R8* pairs, R8* force, R8* torque) {
    V3<R8> f = v3<R8>(0.0, 0.0, 0.0), t = v3<R8>(0.0, 0.0, 0.0);
    for (long long e = ptr[n]; e < ptr[n + 1]; ++e) {
        const long long k = entry[e];
        if (k < P) {
            f = add(f, load3(pairs + PAIR_STRIDE * k + PAIR_F, 0));
            t = add(t, load3(pairs + PAIR_STRIDE * k + PAIR_TI, 0));
        } else {
            f = add(f, neg(load3(pairs + PAIR_STRIDE * (k - P) + PAIR_F, 0)));
            t = add(t, load3(pairs + PAIR_STRIDE * (k - P) + PAIR_TJ, 0));
        }
    }
    store3(force, n, f);
    store3(torque, n, t);
}
FP_KERNEL void k_gather(long long M, long long P, const long long* ptr, const long long* entry, const R8* pairs, R8* force, R8* torque) {
    FP_ITEMS(n, M) gather_item(n, P, ptr, entry, pairs, force, torque);
}

// ---- per joint: restoring torques (physics/flexible.py joint_deviations, restoring_torques) ------------------------
FP_HD void joint_item(long long idx, int N, const R8* frame, const R8* r_eq, R8 k_b, R8 k_t, R8* Y, R8* theta, R8* phi) {
    const int J = N - 1;
    const long long f = idx / J, k = idx % J;
    const R8* prev = frame + 9 * (f * N + k);
    const R8* cur = prev + 9;
    R8 eq[9];  // R_eq @ prev: rows (x_eq, y_eq, p_eq) of the upper segment
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) eq[3 * r + c] = r_eq[3 * r] * prev[c] + r_eq[3 * r + 1] * prev[3 + c] + r_eq[3 * r + 2] * prev[6 + c];
    const V3<R8> p = v3<R8>(cur[6], cur[7], cur[8]), p_eq = v3<R8>(eq[6], eq[7], eq[8]);
    R8 th, ph;
    const V3<R8> bend = angle_and_axis(p, p_eq, th);
    V3<R8> cvec = v3<R8>(prev[6] + p.x, prev[7] + p.y, prev[8] + p.z);
    const R8 cn = norm3(cvec);
    cvec = v3<R8>(cvec.x / cn, cvec.y / cn, cvec.z / cn);
    const V3<R8> twist = angle_and_axis(perp_unit(v3<R8>(cur[3], cur[4], cur[5]), cvec), perp_unit(v3<R8>(eq[3], eq[4], eq[5]), cvec), ph);
    store3(Y, idx, sub(scale(-k_b, bend), scale(k_t, twist)));
    theta[idx] = th;
    phi[idx] = ph;
}
FP_KERNEL void k_joints(long long F, int N, const R8* frame, const R8* r_eq, R8 k_b, R8 k_t, R8* Y, R8* theta, R8* phi) {
    const int J = N - 1;
    FP_ITEMS(idx, F * J) joint_item(idx, N, frame, r_eq, k_b, k_t, Y, theta, phi);
}

// ---- per segment: the known velocities (Eqs. 2.87-2.88) --------------------------------------------------------------
FP_HD void rates_item(long long n, int N, const R8* pos, const R8* p, const R8* f_normal, const R8* t_normal, const R8* Y, R8 shear, R8 shape, R8 c1, R8 tm_perp, R8 tm_diff, R8 rm_perp, R8 rm_diff, R8* a, R8* b) {
    const int i = (int)(n % N);
    const long long f = n / N;
    const V3<R8> pn = load3(p, n);
    // segment_joint_torques: (0 + Y_i) - Y_(i-1), without the missing end joints
    V3<R8> y = v3<R8>(0.0, 0.0, 0.0);
    if (i < N - 1) y = add(y, load3(Y, f * (N - 1) + i));
    if (i > 0) y = sub(y, load3(Y, f * (N - 1) + i - 1));
    V3<R8> u = apply_ti(tm_perp, tm_diff, pn, load3(f_normal, n));
    u.x = shear * pos[3 * n + 2] + u.x;
    u.y = 0.0 + u.y;
    u.z = 0.0 + u.z;
    store3(a, n, u);
    const V3<R8> tq = add(scale(c1, load3(t_normal, n)), y);
    store3(b, n, add(jeffery_angular_velocity(pn, shear, shape), apply_ti(rm_perp, rm_diff, pn, tq)));
}
FP_KERNEL void k_rates(long long M, int N, const R8* pos, const R8* p, const R8* f_normal, const R8* t_normal, const R8* Y, R8 shear,
                       R8 shape, R8 c1, R8 tm_perp, R8 tm_diff, R8 rm_perp, R8 rm_diff, R8* a, R8* b) {
    FP_ITEMS(n, M) rates_item(n, N, pos, p, f_normal, t_normal, Y, shear, shape, c1, tm_perp, tm_diff, rm_perp, rm_diff, a, b);
}

// ---- per segment: u0 = a + A^-1 F, omega0 = b + C^-1 (C1 T) ------------------------------------------------------------
FP_HD void add_loads_item(long long n, const R8* p, const R8* a, const R8* b, const R8* force, const R8* torque, R8 c1, R8 tm_perp, R8 tm_diff, R8 rm_perp, R8 rm_diff, R8* u0, R8* w0) {
    const V3<R8> pn = load3(p, n);
    store3(u0, n, add(load3(a, n), apply_ti(tm_perp, tm_diff, pn, load3(force, n))));
    store3(w0, n, add(load3(b, n), apply_ti(rm_perp, rm_diff, pn, scale(c1, load3(torque, n)))));
}
FP_KERNEL void k_add_loads(long long M, const R8* p, const R8* a, const R8* b, const R8* force, const R8* torque, R8 c1, R8 tm_perp,
                           R8 tm_diff, R8 rm_perp, R8 rm_diff, R8* u0, R8* w0) {
    FP_ITEMS(n, M) add_loads_item(n, p, a, b, force, torque, c1, tm_perp, tm_diff, rm_perp, rm_diff, u0, w0);
}

// ---- per segment: base velocities plus those of the joint forces (FlexibleModel.joint_velocities) -------------------
FP_HD void joint_velocity_item(long long n, int N, const R8* p, const R8* X, const R8* base_u, const R8* base_w, R8 c0, R8 tm_perp, R8 tm_diff, R8 rm_perp, R8 rm_diff, R8* out_u, R8* out_w) {
    const int i = (int)(n % N);
    const long long f = n / N;
    V3<R8> d = v3<R8>(0.0, 0.0, 0.0), s = v3<R8>(0.0, 0.0, 0.0);  // X_(i+1) - X_i and X_(i+1) + X_i
    if (i < N - 1) {
        const V3<R8> x = load3(X, f * (N - 1) + i);
        d = add(d, x);
        s = add(s, x);
    }
    if (i > 0) {
        const V3<R8> x = load3(X, f * (N - 1) + i - 1);
        d = sub(d, x);
        s = add(s, x);
    }
    const V3<R8> pn = load3(p, n);
    store3(out_u, n, add(load3(base_u, n), apply_ti(tm_perp, tm_diff, pn, d)));
    store3(out_w, n, add(load3(base_w, n), scale(c0, apply_ti(rm_perp, rm_diff, pn, cross(pn, s)))));
}
FP_KERNEL void k_joint_velocity(long long M, int N, const R8* p, const R8* X, const R8* base_u, const R8* base_w, R8 c0, R8 tm_perp,
                                R8 tm_diff, R8 rm_perp, R8 rm_diff, R8* out_u, R8* out_w) {
    FP_ITEMS(n, M) joint_velocity_item(n, N, p, X, base_u, base_w, c0, tm_perp, tm_diff, rm_perp, rm_diff, out_u, out_w);
}

// ---- per fiber: joint forces X from the block-tridiagonal constraint system (physics/flexible.py joint_matrix,
// solve_joint_forces). Joint k couples to k +- 1 through B_k = -A_(k+1)^-1 + C2 P_(k+1) (symmetric); D_k is the
// diagonal block. Forward elimination D'_k = D_k - B_(k-1) D'_(k-1)^-1 B_(k-1), y'_k = r_k - B_(k-1) D'_(k-1)^-1 y'_(k-1),
// then back substitution; the matrix is SPD, so no pivoting is needed. dinv (F, J, 9) and ybuf (F, J, 3) are scratch.
FP_HD void joint_solve_item(long long f, int N, const R8* u0, const R8* w0, const R8* p, R8 l, R8 inv_ya, R8 inv_xa, R8 c2, R8* dinv, R8* ybuf, R8* X) {
    const int J = N - 1;
    const long long s0 = f * N, j0 = f * J;
    M3 w_prev;  // B_(k-1) D'_(k-1)^-1
    for (int k = 0; k < J; ++k) {
        const V3<R8> pa = load3(p, s0 + k), pb = load3(p, s0 + k + 1);
        const M3 ma = ti_matrix(inv_ya, inv_xa - inv_ya, pa), mb = ti_matrix(inv_ya, inv_xa - inv_ya, pb);
        const M3 qa = ti_matrix(c2, -c2, pa), qb = ti_matrix(c2, -c2, pb);
        M3 D = m_add(m_add(m_add(ma, mb, 1.0), qa, 1.0), qb, 1.0);
        // right-hand side: minus the joint mismatch (tip of k) - (tail of k + 1) (joint_mismatch)
        const V3<R8> tip = add(load3(u0, s0 + k), scale(l, cross(load3(w0, s0 + k), pa)));
        const V3<R8> tail = sub(load3(u0, s0 + k + 1), scale(l, cross(load3(w0, s0 + k + 1), pb)));
        V3<R8> r = neg(sub(tip, tail));
        if (k > 0) {
            const M3 B = m_add(qa, ma, -1.0);  // B_(k-1) = C2 P_k - A_k^-1
            D = m_add(D, m_mul(w_prev, B), -1.0);
            r = sub(r, m_apply(w_prev, load3(ybuf, j0 + k - 1)));
        }
        const M3 Di = m_inverse(D);
        for (int e = 0; e < 9; ++e) dinv[9 * (j0 + k) + e] = Di.a[e];
        store3(ybuf, j0 + k, r);
        if (k + 1 < J) w_prev = m_mul(m_add(qb, mb, -1.0), Di);  // B_k D'_k^-1
    }
    V3<R8> x = v3<R8>(0.0, 0.0, 0.0);
    for (int k = J - 1; k >= 0; --k) {
        M3 Di;
        for (int e = 0; e < 9; ++e) Di.a[e] = dinv[9 * (j0 + k) + e];
        V3<R8> r = load3(ybuf, j0 + k);
        if (k + 1 < J) {
            const V3<R8> pb = load3(p, s0 + k + 1);
            const M3 B = m_add(ti_matrix(c2, -c2, pb), ti_matrix(inv_ya, inv_xa - inv_ya, pb), -1.0);
            r = sub(r, m_apply(B, x));
        }
        x = m_apply(Di, r);
        store3(X, j0 + k, x);
    }
}
FP_KERNEL void k_joint_solve(long long F, int N, const R8* u0, const R8* w0, const R8* p, R8 l, R8 inv_ya, R8 inv_xa, R8 c2,
                             R8* dinv, R8* ybuf, R8* X) {
    FP_ITEMS(f, F) joint_solve_item(f, N, u0, w0, p, l, inv_ya, inv_xa, c2, dinv, ybuf, X);
}

// ---- per segment: the series record's terms (FlexibleModel.stresslet_bracket and physics/order.q_tensor) ------------
// terms (M, 15): the thesis's stresslet bracket of the segment (Eq. 2.131, all 9 entries, row-major) with
// p_dot = omega x p, then p p (xx, xy, xz, yy, yz, zz); summed over segments in order by the caller
FP_HD void record_terms_item(long long n, const R8* p, const R8* omega, R8 shear, R8* terms) {
    const V3<R8> pn = load3(p, n), pd = cross(load3(omega, n), pn);
    const R8 P[3] = {pn.x, pn.y, pn.z}, D[3] = {pd.x, pd.y, pd.z};
    R8* t = terms + 15 * n;
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) t[3 * a + b] = thesis_stresslet_entry(shear, P, D, a, b);
    const int ia[6] = {0, 0, 0, 1, 1, 2}, ib[6] = {0, 1, 2, 1, 2, 2};
    for (int k = 0; k < 6; ++k) t[9 + k] = P[ia[k]] * P[ib[k]];
}
FP_KERNEL void k_record_terms(long long M, const R8* p, const R8* omega, R8 shear, R8* terms) {
    FP_ITEMS(n, M) record_terms_item(n, p, omega, shear, terms);
}

// ---- per fiber: elastic energy 1/2 sum_joints [k_b theta^2 + k_t phi^2] (Eq. 4.11, physics/flexible.elastic_energy) --
FP_HD void elastic_energy_item(long long f, int N, const R8* theta, const R8* phi, R8 k_b, R8 k_t, R8* energy) {
    const int J = N - 1;
    const R8 bend = np_sum(Squares{theta}, f * J, J), twist = np_sum(Squares{phi}, f * J, J);
    energy[f] = 0.5 * (k_b * bend + k_t * twist);
}
FP_KERNEL void k_elastic_energy(long long F, int N, const R8* theta, const R8* phi, R8 k_b, R8 k_t, R8* energy) {
    FP_ITEMS(f, F) elastic_energy_item(f, N, theta, phi, k_b, k_t, energy);
}
