// Device versions of fiberpipe/physics/*.py and space.py, one function per Python function, templated on the
// real type (float or double). Host-callable too (FP_HD), so the formulas can be checked without a GPU.
//
// For the float64 build every expression keeps the operation order of the NumPy code and the module is
// compiled with --fmad=false, so that a step differs from the NumPy reference only by the last-bit differences
// of exp/log/sin/cos and of the order of a few sums (the parity tests measure this). The float32 build uses
// the same formulas with two robustness changes in segment_contact (see there).
#pragma once

#ifndef FP_HD
#define FP_HD __host__ __device__ __forceinline__
#endif

namespace fp {

// ---- scalar helpers (overloads for float / double) ----------------------------------------------------
FP_HD float f_rint(float x) { return rintf(x); }
FP_HD double f_rint(double x) { return rint(x); }
FP_HD float f_sqrt(float x) { return sqrtf(x); }
FP_HD double f_sqrt(double x) { return sqrt(x); }
FP_HD float f_exp(float x) { return expf(x); }
FP_HD double f_exp(double x) { return exp(x); }
FP_HD float f_abs(float x) { return fabsf(x); }
FP_HD double f_abs(double x) { return fabs(x); }
FP_HD float f_floor(float x) { return floorf(x); }
FP_HD double f_floor(double x) { return floor(x); }
FP_HD bool f_isfinite(float x) { return isfinite(x); }
FP_HD bool f_isfinite(double x) { return isfinite(x); }

// np.maximum / np.minimum / np.clip for finite values (ties keep the first operand, as NumPy does)
template <typename T> FP_HD T np_max(T a, T b) { return a >= b ? a : b; }
template <typename T> FP_HD T np_min(T a, T b) { return a <= b ? a : b; }
template <typename T> FP_HD T np_clip(T x, T lo, T hi) { return np_min(np_max(x, lo), hi); }

// ---- 3-vectors ----------------------------------------------------------------------------------------------
template <typename T> struct V3 {
    T x, y, z;
};
template <typename T> FP_HD V3<T> v3(T x, T y, T z) { return V3<T>{x, y, z}; }
template <typename T> FP_HD T dot(const V3<T>& a, const V3<T>& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
// np.einsum("...k,...k->...") on contiguous float64 rows sums (x0 + x2) + x1 (measured on an AVX-512 host;
// the order is NumPy's choice and may differ elsewhere, which costs only last-bit agreement)
FP_HD double dot_np(const V3<double>& a, const V3<double>& b) { return (a.x * b.x + a.z * b.z) + a.y * b.y; }
FP_HD float dot_np(const V3<float>& a, const V3<float>& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
template <typename T> FP_HD V3<T> cross(const V3<T>& a, const V3<T>& b) {
    // np.cross: (a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0)
    return V3<T>{a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <typename T> FP_HD V3<T> scale(T s, const V3<T>& a) { return V3<T>{s * a.x, s * a.y, s * a.z}; }
template <typename T> FP_HD V3<T> add(const V3<T>& a, const V3<T>& b) { return V3<T>{a.x + b.x, a.y + b.y, a.z + b.z}; }
template <typename T> FP_HD V3<T> sub(const V3<T>& a, const V3<T>& b) { return V3<T>{a.x - b.x, a.y - b.y, a.z - b.z}; }
template <typename T> FP_HD V3<T> neg(const V3<T>& a) { return V3<T>{-a.x, -a.y, -a.z}; }

// ---- space.py ----------------------------------------------------------------------------------------------
// minimum_image: the z image first, because crossing a z face shifts x by the Lees-Edwards offset.
template <typename T> FP_HD V3<T> minimum_image(V3<T> s, T Lx, T Ly, T Lz, T offset) {
    const T cz = f_rint(s.z / Lz);
    s.x -= cz * offset;
    s.z -= cz * Lz;
    s.x -= f_rint(s.x / Lx) * Lx;
    s.y -= f_rint(s.y / Ly) * Ly;
    return s;
}

// advance_offset (always float64): delta + shear_rate * L_z * dt, wrapped to [-L_x/2, L_x/2)
FP_HD double advance_offset(double offset, double shear_rate, double Lx, double Lz, double dt) {
    const double nw = offset + shear_rate * Lz * dt;
    return nw - rint(nw / Lx) * Lx;
}

// ---- physics/geometry.py: segment_contact ---------------------------------------------------------------------
template <typename T> struct Contact {
    T u, t, g;
    V3<T> d, n;
};

template <typename T> struct ParallelTolerance;
template <> struct ParallelTolerance<double> { static constexpr double value = 1e-9; };  // PARALLEL_TOLERANCE
template <> struct ParallelTolerance<float> { static constexpr float value = 1e-6f; };

FP_HD double parallel_denominator(const V3<double>&, const V3<double>&, double c) {
    return 1.0 - c * c;  // as in geometry.py
}
FP_HD float parallel_denominator(const V3<float>& pi, const V3<float>& pj, float) {
    // float32: |p_i x p_j|^2 equals 1 - c^2 for unit vectors but keeps its relative accuracy near parallel
    const V3<float> x = cross(pi, pj);
    return dot(x, x);
}

template <typename T> FP_HD V3<T> fallback_normal(const V3<T>& pi, const V3<T>& pj) {
    const V3<T> n = cross(pi, pj);
    const T norm = f_sqrt(dot(n, n));
    const V3<T> ax = f_abs(pi.x) < T(0.9) ? v3<T>(1, 0, 0) : v3<T>(0, 1, 0);
    V3<T> alt = cross(pi, ax);
    const T an = f_sqrt(dot(alt, alt));
    alt = V3<T>{alt.x / an, alt.y / an, alt.z / an};
    if (norm > T(1e-12)) return V3<T>{n.x / norm, n.y / norm, n.z / norm};  // n / max(norm, 1e-300)
    return alt;
}

// Closest points r_i + u p_i and r_j + t p_j of two segments of half-length l; s = r_j - r_i (minimum image).
template <typename T> FP_HD Contact<T> segment_contact(const V3<T>& s, const V3<T>& pi, const V3<T>& pj, T l) {
    const T c = dot_np(pi, pj);
    const T si = dot_np(pi, s);
    const T sj = dot_np(pj, s);
    const T denom = parallel_denominator(pi, pj, c);
    const bool parallel = denom < ParallelTolerance<T>::value;
    const T safe = parallel ? T(1) : denom;
    const T u_free = (si - c * sj) / safe;
    const T t_free = (c * si - sj) / safe;
    const bool inside = (f_abs(u_free) <= l) && (f_abs(t_free) <= l) && !parallel;

    // the four edges of the (u, t) square in geometry.py's order: t=+l, u=+l, t=-l, u=-l; first minimum wins
    T cu[4], ct[4];
    cu[0] = np_clip(si + l * c, -l, l);
    ct[0] = l;
    cu[1] = l;
    ct[1] = np_clip(l * c - sj, -l, l);
    cu[2] = np_clip(si + (-l) * c, -l, l);
    ct[2] = -l;
    cu[3] = -l;
    ct[3] = np_clip((-l) * c - sj, -l, l);
    T best_u = cu[0], best_t = ct[0], best_d2 = T(0);
#pragma unroll
    for (int k = 0; k < 4; ++k) {
        const V3<T> d = v3<T>((s.x + ct[k] * pj.x) - cu[k] * pi.x, (s.y + ct[k] * pj.y) - cu[k] * pi.y,
                              (s.z + ct[k] * pj.z) - cu[k] * pi.z);
        const T d2 = dot_np(d, d);
        if (k == 0 || d2 < best_d2) {
            best_d2 = d2;
            best_u = cu[k];
            best_t = ct[k];
        }
    }
    T u = inside ? u_free : best_u;
    T t = inside ? t_free : best_t;
    if (sizeof(T) == 4 && inside) {
        // float32: the free minimiser of nearly parallel axes carries a large rounding error; keep it only
        // when it is really closer than the best edge point (in exact arithmetic this never changes the result)
        const V3<T> d = v3<T>((s.x + t_free * pj.x) - u_free * pi.x, (s.y + t_free * pj.y) - u_free * pi.y,
                              (s.z + t_free * pj.z) - u_free * pi.z);
        if (dot_np(d, d) > best_d2) {
            u = best_u;
            t = best_t;
        }
    }
    if (parallel) {
        const T ac = f_abs(c);
        const T a = si - l * ac, b = si + l * ac;
        const T lo = np_max(-l, np_min(a, b));
        const T hi = np_min(l, np_max(a, b));
        if (lo <= hi) {
            const T u_mid = T(0.5) * (lo + hi);
            u = u_mid;
            t = np_clip(u_mid * c - sj, -l, l);
        }
    }
    Contact<T> out;
    out.u = u;
    out.t = t;
    out.d = v3<T>((s.x + t * pj.x) - u * pi.x, (s.y + t * pj.y) - u * pi.y, (s.z + t * pj.z) - u * pi.z);
    out.g = f_sqrt(dot_np(out.d, out.d));
    if (out.g > T(1e-12)) {
        out.n = v3<T>(out.d.x / out.g, out.d.y / out.g, out.d.z / out.g);
    } else {
        out.n = fallback_normal(pi, pj);
    }
    return out;
}

// ---- physics/forces.py --------------------------------------------------------------------------------------
template <typename T> FP_HD T normal_force_magnitude(T h, T f_rep, T a_rep, T f_att, T a_att) {
    T f = f_rep * f_exp(-a_rep * h);
    if (f_att != T(0)) f = f - f_att * f_exp(-a_att * h * h);
    return f;
}

// ---- physics/forces.py: the split integrator's step mean of the repulsion (same operations, same order) ----------
FP_HD float f_log1p(float x) { return log1pf(x); }
FP_HD double f_log1p(double x) { return log1p(x); }
template <typename T> FP_HD T stiffness_fraction(T h, T f_rep, T a_rep, T mobility, T dt) {
    const T x = a_rep * mobility * dt * (f_rep * f_exp(-a_rep * h));
    return x / (T(1) + x);
}
template <typename T> FP_HD T relaxed_force_magnitude(T h, T f_rep, T a_rep, T f_att, T a_att, T mobility, T dt) {
    const T e = f_rep * f_exp(-a_rep * h);
    const T x = a_rep * mobility * dt * e;
    T f = e * (x > T(0) ? f_log1p(x) / x : T(1));
    if (f_att != T(0)) f = f - f_att * f_exp(-a_att * h * h);
    return f;
}

// ---- physics/flexible.py: normal_force_magnitude (Eq. 4.4) -----------------------------------------------------
// The ch. 4 law: as above for h > 0, but the attraction is the constant F_att for overlapping surfaces (h <= 0);
// below h_min (interaction.overlap_cap - 2; -inf without a cap) the force is that of h_min.
template <typename T> FP_HD T normal_force_eq44(T h, T f_rep, T a_rep, T f_att, T a_att, T h_min) {
    if (h < h_min) h = h_min;
    T f = f_rep * f_exp(-a_rep * h);
    if (f_att != T(0)) f = f - f_att * (h > T(0) ? f_exp(-a_att * h * h) : T(1));
    return f;
}

// ---- physics/resistance.py ------------------------------------------------------------------------------------
// (a delta + (b - a) pp) . v, with diff = b - a computed once as in Python
template <typename T> FP_HD V3<T> apply_ti(T a, T diff, const V3<T>& p, const V3<T>& v) {
    const T pv = p.x * v.x + p.y * v.y + p.z * v.z;
    const T w = diff * pv;
    return v3<T>(a * v.x + w * p.x, a * v.y + w * p.y, a * v.z + w * p.z);
}

// ---- physics/flow.py -----------------------------------------------------------------------------------------
template <typename T> FP_HD V3<T> jeffery_angular_velocity(const V3<T>& p, T shear_rate, T shape) {
    const T half = T(0.5) * shear_rate;
    const V3<T> Ep = v3<T>(half * p.z, T(0), half * p.x);
    const V3<T> x = cross(p, Ep);
    V3<T> w = v3<T>(shape * x.x, shape * x.y, shape * x.z);
    w.y += half;
    return w;
}

// ---- physics/stress.py (float64, simple shear G[2][0] = shear; components xx, xy, xz, yy, yz, zz) -------------
// entry (a, b) of thesis_stresslet_bracket of one fiber: G^T.pp + pp.G - pppp:G - (p p_dot + p_dot p), P the axis,
// D = p_dot (Eq. 2.131). Entries (a, b) and (b, a) may differ in the last bit (pppp:G is formed as NumPy does).
FP_HD double thesis_stresslet_entry(double shear, const double P[3], const double D[3], int a, int b) {
    const double G[3] = {P[2] * shear, 0.0, 0.0};  // (p . G)_b
    const double pGp = (P[2] * shear) * P[0];
    const double t1 = G[a] * P[b], t2 = P[a] * G[b], t3 = (pGp * P[a]) * P[b];
    const double t4 = P[a] * D[b] + D[a] * P[b];
    return ((t1 + t2) - t3) - t4;
}

// thesis_stresslet_bracket of one fiber, components xx, xy, xz, yy, yz, zz
FP_HD void thesis_stresslet_bracket(double shear, const double P[3], const double D[3], double out[6]) {
    const int ia[6] = {0, 0, 0, 1, 1, 2}, ib[6] = {0, 1, 2, 1, 2, 2};
#pragma unroll
    for (int k = 0; k < 6; ++k) out[k] = thesis_stresslet_entry(shear, P, D, ia[k], ib[k]);
}

// spheroid_stresslet_bracket of one fiber: 5/3 [X^M d0 + Y^M d1 + Z^M d2]:E + Y^H [p (W.p - p_dot) + (W.p - p_dot) p]
FP_HD void spheroid_stresslet_bracket(double shear, double XM, double YM, double ZM, double YH, const double P[3], const double D[3],
                                      double out[6]) {
    const int ia[6] = {0, 0, 0, 1, 1, 2}, ib[6] = {0, 1, 2, 1, 2, 2};
    const double half = 0.5 * shear;
    const double E[3][3] = {{0.0, 0.0, half}, {0.0, 0.0, 0.0}, {half, 0.0, 0.0}};
    const double Ep[3] = {P[2] * half, 0.0, P[0] * half};    // p . E
    const double Wp[3] = {P[2] * half, 0.0, P[0] * (-half)};  // p . (G - G^T)/2 = Omega x p
    const double pEp = (P[0] * Ep[0] + P[1] * Ep[1]) + P[2] * Ep[2];
    const double slip[3] = {Wp[0] - D[0], Wp[1] - D[1], Wp[2] - D[2]};
#pragma unroll
    for (int k = 0; k < 6; ++k) {
        const int a = ia[k], b = ib[k];
        const double delta = a == b ? 1.0 : 0.0;
        const double pp = P[a] * P[b];
        const double sym = P[a] * Ep[b] + Ep[a] * P[b];
        const double d0 = 1.5 * (pp - delta / 3.0) * pEp;
        const double d1 = sym - 2.0 * pp * pEp;
        const double d2 = ((E[a][b] + 0.5 * delta * pEp) - sym) + 0.5 * pp * pEp;
        const double rot = P[a] * slip[b] + slip[a] * P[b];
        out[k] = (5.0 / 3.0) * ((XM * d0 + YM * d1) + ZM * d2) + YH * rot;
    }
}

// ---- physics/quaternion.py --------------------------------------------------------------------------------------
template <typename T> struct Q4 {
    T w, x, y, z;  // q0..q3
};

template <typename T> FP_HD Q4<T> quat_rate(const Q4<T>& q, const V3<T>& om) {
    const T h = T(0.5);
    return Q4<T>{h * ((-q.x) * om.x - q.y * om.y - q.z * om.z), h * (q.w * om.x + q.z * om.y - q.y * om.z),
                 h * ((-q.z) * om.x + q.w * om.y + q.x * om.z), h * (q.y * om.x - q.x * om.y + q.w * om.z)};
}

template <typename T> FP_HD Q4<T> quat_normalise(const Q4<T>& q) {
    const T n = f_sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    return Q4<T>{q.w / n, q.x / n, q.y / n, q.z / n};
}

template <typename T> FP_HD V3<T> quat_axis(const Q4<T>& q) {
    const V3<T> p = v3<T>(T(2) * (q.x * q.z + q.w * q.y), T(2) * (q.y * q.z - q.w * q.x),
                          q.w * q.w - q.x * q.x - q.y * q.y + q.z * q.z);
    const T n = f_sqrt(dot(p, p));
    return v3<T>(p.x / n, p.y / n, p.z / n);
}

// ---- engine/integrator.py ----------------------------------------------------------------------------------------
template <typename T> FP_HD T ab2_increment(T rate, T prev, T dt, bool has_history) {
    return has_history ? dt * (T(1.5) * rate - T(0.5) * prev) : dt * rate;
}

}  // namespace fp
