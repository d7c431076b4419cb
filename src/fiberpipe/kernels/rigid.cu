// Rigid Brownian spherocylinders on the GPU: the kernels behind fiberpipe.backends.cupy_backend.
//
// One step of all R replicas (fibers flattened as g = r * N + n; blocks never span replicas: grid (bpr, R)) is
// two launches, with no host decision in between, so that a run of steps can be captured in a CUDA graph:
//
//   k_integrate   per fiber: deterministic rates from the cached forces, the series record of the step
//                 (stresslet and <pp> sums) when step % every == 0, Philox noise, quaternion rate, AB2 (Euler
//                 on the first step), Lees-Edwards offset and wrap, AB2-history correction on z crossings,
//                 unwrap shift, non-affine end-point drift (block max -> one atomicMax per block and replica),
//                 the orientation-jump check and the binning of the new centre into its cell (atomic slot;
//                 the order inside a cell is fixed later by sorting each neighbour row); INERTIAL = true: the
//                 inertial model's exact velocity update (fiber_integrate_inertial, inertial.cuh) instead of AB2
//                 (its own instantiation: the inertialess one keeps its registers);
//   k_forces      per fiber: if the replica's drift criterion (VerletList.needs_rebuild) fired, this fiber's
//                 full (i and j) Verlet row over the Lees-Edwards cell stencil of neighbours.candidate_pairs,
//                 sorted by the neighbours' original index (a row is read only by its own thread); then a gather
//                 over the row (no write races), summed in the order of the NumPy bincount (neighbours above n,
//                 then below), each pair evaluated in its canonical (i < j) orientation; the virial / min-gap /
//                 contacts of the record; the NaN and overlap flag; end-of-step bookkeeping. The split integrator
//                 launches k_stiff_share (each fiber's share of its stiff pairs) in between, which then builds the rows.
//
// Fibers live in slots (the cell-ordered layout, sorted by the host between graph replays: CupyBackend._sort_by_cell);
// perm maps a slot to the fiber's original index and inv back. Everything a fiber computes follows original
// indices (noise counter, pair orientation, row order: fiber_list's nsplit), and record steps run the threads in
// original order (thread_fiber), so the layout changes no bit of a trajectory or a record.
//
// The template flag MERGED = false gives the earlier step with its own rebuild launch, k_build_list (see Kernels).
// Every value that changes during a run lives in device memory (step counters, offsets, strain, flags), read
// from one slot and written to its twin (or alternating by step parity), so a kernel never reads what a
// concurrent block of it writes. Sums that must be deterministic (forces, stress, virial) have a fixed order:
// per-block warp-shuffle trees, then the last block of a replica adds the per-block partials in block order.
//
// The per-fiber bodies (fiber_integrate, fiber_list, fiber_forces) are host-callable, so a CPU harness
// (host_harness.cu, tests/test_gpu_emulated.py) runs them fiber by fiber against the NumPy backend, and the CPU
// backend (host_engine.cpp, g++ with FP_HOST_ENGINE: no device-only code) runs them with pair_load as its engine.
#include "philox.cuh"
#include "physics.cuh"
#include "inertial.cuh"

namespace fp {

// ---- layouts shared with backends/rigid_layout.py (tests/test_kernel_layout.py) ----------------------------------------------------------
enum Prm {
    P_DT = 0, P_L, P_CONTACT_GAP, P_LIST_GAP, P_CUTOFF, P_FREP, P_AREP, P_FATT, P_AATT, P_TORQUE_FACTOR, P_SHAPE,
    P_TM_PERP, P_TM_DIFF, P_RM_PERP, P_RM_DIFF, P_TN_PERP, P_TN_DIFF, P_RN_PERP, P_RN_DIFF, P_SKIN, P_MAX_OVERLAP,
    P_LIST_CUTOFF,
    P_STRESS_FORM,  // StressForm
    P_XM, P_YM, P_ZM, P_YH,  // resistance functions of the spheroid stresslet (STRESS_SPHEROID)
    P_NOISE_SCHEME,  // NoiseScheme
    P_INTEGRATOR,  // IntegratorCode
    P_COUNT
};
// physics/stress.py STRESS_FORMS and engine/integrator.py NOISE_SCHEMES, in their order
enum StressForm { STRESS_THESIS = 0, STRESS_SPHEROID = 1 };
enum NoiseScheme { NOISE_AB2 = 0, NOISE_EULER = 1 };
enum IntegratorCode { INTEGRATOR_AB2 = 0, INTEGRATOR_SPLIT = 1 };  // engine/integrator.py INTEGRATORS
// RP_MAX_TURN_COS: cos of RigidModel.max_turn (0.5 rad + the 1e-9 Brownian tail of the replica's D_R* dt)
// RP_FORCE_UNIT: F_s per unit of P_FREP, P_FATT for the replica (1, or k_B T / b in F_s: Scene.force_unit_factors)
enum RPrm { RP_SHEAR = 0, RP_FNOISE, RP_TNOISE, RP_LX, RP_LY, RP_LZ, RP_WX, RP_WY, RP_WZ, RP_MAX_TURN_COS, RP_FORCE_UNIT, RP_STRIDE = 11 };
enum RInt { RI_NX = 0, RI_NY, RI_NZ, RI_BASE, RI_BRUTE, RI_SEED, RI_STREAM, RI_STRIDE = 8 };  // RI_SEED/STREAM: the noise key (Scene.noise_key), as uint32 bits
enum Rep { REP_OFF_A = 0, REP_OFF_B, REP_STRAIN, REP_ELAPSED, REP_STRIDE = 4 };
enum RepU { RU_DMAX2 = 0, RU_REBUILD, RU_FORCE_REBUILD, RU_TICKET_A, RU_TICKET_B, RU_DMAX2_B, RU_STRIDE = 8 };
enum Ctr { C_STEP = 0, C_STEP_NEXT, C_HIST, C_HIST_NEXT, C_BUILDS, C_COUNT = 8 };
enum Flg { F_BAD = 0, F_BAD_STEP, F_LIST_NEED, F_CELL_NEED, F_COUNT = 8 };
enum Rec { R_VIRIAL = 0, R_MINGAP = 9, R_CONTACTS = 10, R_STEP_F = 11, R_STRESSLET = 12, R_PP = 18, R_STEP_I = 24, R_STRIDE = 32 };
constexpr int PARTIAL_STRIDE = 16;
constexpr int MAX_WARPS = 8;  // blockDim.x <= 256

// ---- atomics that degrade to plain updates in the serial host harness ---------------------------------------------
FP_HD int at_add(int* a, int v) {
#ifdef __CUDA_ARCH__
    return atomicAdd(a, v);
#else
    const int old = *a;
    *a += v;
    return old;
#endif
}
FP_HD void at_max(unsigned long long* a, unsigned long long v) {
#ifdef __CUDA_ARCH__
    atomicMax(a, v);
#else
    if (v > *a) *a = v;
#endif
}

// ---- padded 4-wide storage --------------------------------------------------------------------------------------
template <typename T> struct Store;
template <> struct Store<float> {
    static FP_HD float4 raw(const float* a, long long i) { return reinterpret_cast<const float4*>(a)[i]; }
    static FP_HD V3<float> ld3(const float* a, long long i) { const float4 v = raw(a, i); return V3<float>{v.x, v.y, v.z}; }
    static FP_HD Q4<float> ld4(const float* a, long long i) { const float4 v = raw(a, i); return Q4<float>{v.x, v.y, v.z, v.w}; }
    static FP_HD void st3(float* a, long long i, const V3<float>& v) { reinterpret_cast<float4*>(a)[i] = make_float4(v.x, v.y, v.z, 0.f); }
    static FP_HD void st4(float* a, long long i, const Q4<float>& q) { reinterpret_cast<float4*>(a)[i] = make_float4(q.w, q.x, q.y, q.z); }
};
template <> struct Store<double> {
    static FP_HD V3<double> ld3(const double* a, long long i) {
        const double2 u = reinterpret_cast<const double2*>(a)[2 * i];
        const double2 w = reinterpret_cast<const double2*>(a)[2 * i + 1];
        return V3<double>{u.x, u.y, w.x};
    }
    static FP_HD Q4<double> ld4(const double* a, long long i) {
        const double2 u = reinterpret_cast<const double2*>(a)[2 * i];
        const double2 w = reinterpret_cast<const double2*>(a)[2 * i + 1];
        return Q4<double>{u.x, u.y, w.x, w.y};
    }
    static FP_HD void st3(double* a, long long i, const V3<double>& v) {
        reinterpret_cast<double2*>(a)[2 * i] = make_double2(v.x, v.y);
        reinterpret_cast<double2*>(a)[2 * i + 1] = make_double2(v.z, 0.0);
    }
    static FP_HD void st4(double* a, long long i, const Q4<double>& q) {
        reinterpret_cast<double2*>(a)[2 * i] = make_double2(q.w, q.x);
        reinterpret_cast<double2*>(a)[2 * i + 1] = make_double2(q.y, q.z);
    }
};

// ---- cells -------------------------------------------------------------------------------------------------------
struct Cell3 {
    int x, y, z;
};

template <typename T> FP_HD int cell_coord(T x, T L, T w, int n) {
    const double f = (double)f_floor((x + T(0.5) * L) / w);
    const double c = fmin(fmax(f, 0.0), (double)(n - 1));  // clip; NaN -> 0
    return (int)c;
}

template <typename T> FP_HD Cell3 cell_of(const V3<T>& r, const double* rp, const int* ri) {
    Cell3 c;
    c.x = cell_coord<T>(r.x, (T)rp[RP_LX], (T)rp[RP_WX], ri[RI_NX]);
    c.y = cell_coord<T>(r.y, (T)rp[RP_LY], (T)rp[RP_WY], ri[RI_NY]);
    c.z = cell_coord<T>(r.z, (T)rp[RP_LZ], (T)rp[RP_WZ], ri[RI_NZ]);
    return c;
}

FP_HD int pymod(int a, int n) { const int m = a % n; return m < 0 ? m + n : m; }

// The cell of centre r among its replica's cells (0 for an all-pairs replica)
template <typename T> FP_HD int cell_id_in_replica(const V3<T>& r, const double* rp, const int* ri) {
    if (ri[RI_BRUTE]) return 0;
    const Cell3 c = cell_of<T>(r, rp, ri);
    return (c.x * ri[RI_NY] + c.y) * ri[RI_NZ] + c.z;
}

template <typename T> FP_HD void bin_fiber(const V3<T>& r, int n, const double* rp, const int* ri, int* cell_count, int* cell_slots, int ccap,
                                          unsigned long long* flags) {
    const int cid = ri[RI_BASE] + cell_id_in_replica<T>(r, rp, ri);
    const int slot = at_add(cell_count + cid, 1);
    if (slot < ccap) cell_slots[(long long)cid * ccap + slot] = n;
    else at_max(flags + F_CELL_NEED, (unsigned long long)(slot + 1));
}

// =====================================================================================================================
// Per-fiber bodies
// =====================================================================================================================
struct StepInfo {
    long long step;
    double off_new;     // Lees-Edwards offset after this step (advance_offset of the current one)
    bool hist, record, observe, brownian, needs_pairs;
    unsigned int seed, stream;  // the replica's Philox key (Scene.noise_key)
};

// ---- the split integrator (engine/integrator.py, engine/rigid.py RigidModel.relaxed_force) ------------------------
// Integrator.split for the split integrator: AB2 on the flow's rates (u = U, om = Jeffery), the contact rates
// (mob, rmob) as dt x rate outside the history (ue, we; the Brownian rates are added to them).
template <typename T>
FP_HD void split_contact_rates(T u_flow_x, const V3<T>& mob, const V3<T>& rmob, const V3<T>& wj, V3<T>& u, V3<T>& om, V3<T>& ue, V3<T>& we) {
    u = v3<T>(u_flow_x, T(0), T(0));
    om = wj;
    ue = mob;
    we = rmob;
}

// Normal velocity of a fiber's contact point per unit normal force there (physics/forces.py contact_normal_mobility)
template <typename T> FP_HD T contact_normal_mobility(const V3<T>& p, T lever, const V3<T>& n, const double* prm) {
    const V3<T> w = cross(scale(lever, p), n);
    const V3<T> an = apply_ti<T>((T)prm[P_TM_PERP], (T)prm[P_TM_DIFF], p, n);
    const V3<T> aw = apply_ti<T>((T)prm[P_RM_PERP], (T)prm[P_RM_DIFF], p, w);
    const T trans = (n.x * an.x + n.y * an.y) + n.z * an.z;
    const T rot = (w.x * aw.x + w.y * aw.y) + w.z * aw.z;
    return trans + (T)prm[P_TORQUE_FACTOR] * rot;
}

// The two contact-point mobilities of a pair and its stiffness fraction w (0 when inactive)
template <typename T> struct PairStiff {
    T mi, mj, w;
};

// The per-fiber stresslet bracket of the scene's stress form (physics.cuh), float64, for axis P and rotation rate D.
FP_HD void stresslet_bracket(const double* prm, double shear_d, const double P[3], const double D[3], double out[6]) {
    if (prm[P_STRESS_FORM] == (double)STRESS_SPHEROID)
        spheroid_stresslet_bracket(shear_d, prm[P_XM], prm[P_YM], prm[P_ZM], prm[P_YH], P, D, out);
    else
        thesis_stresslet_bracket(shear_d, P, D, out);
}

// The end of every model's step for fiber g, from the old centre x and axis p to the unwrapped centre un and
// orientation qn: space.wrap with the new offset, the stored velocity hv shifted by the z crossings (the images
// removed; integrator.advance_replica), centre, quaternion, velocity and new axis stored, the unwrap shift, the
// end-point drift of the Verlet criterion and the orientation-jump check.
template <typename T>
FP_HD void fiber_move(long long g, const StepInfo& info, const double* prm, const double* rp, const V3<T>& x, const V3<T>& p, const V3<T>& un,
                      const Q4<T>& qn, V3<T> hv, T* pos, T* pax, T* quat, T* vprev, T* drift, double* shift, double& dmax2, V3<T>& wrapped,
                      bool& turned) {
    const double shear_d = rp[RP_SHEAR];
    const T shear = (T)shear_d, dt = (T)prm[P_DT], l = (T)prm[P_L];
    const T Lx = (T)rp[RP_LX], Ly = (T)rp[RP_LY], Lz = (T)rp[RP_LZ];
    const T cz = f_rint(un.z / Lz);
    const V3<T> wr = minimum_image<T>(un, Lx, Ly, Lz, (T)info.off_new);
    if (shear_d != 0.0) hv.x -= cz * shear * Lz;
    const V3<T> pn = quat_axis<T>(qn);
    turned = (double)((p.x * pn.x + p.y * pn.y) + p.z * pn.z) < rp[RP_MAX_TURN_COS];
    Store<T>::st3(pos, g, wr);
    Store<T>::st4(quat, g, qn);
    Store<T>::st3(vprev, g, hv);
    Store<T>::st3(pax, g, pn);
    const V3<T> sh = sub(wr, un);
    if (sizeof(T) == 8 || sh.x != T(0) || sh.y != T(0) || sh.z != T(0)) {
        double* s = shift + 4 * g;
        s[0] += (double)sh.x;
        s[1] += (double)sh.y;
        s[2] += (double)sh.z;
    }
    if (info.needs_pairs) {
        // VerletList.record_motion: end-point displacement minus the affine flow at the old end
        for (int e = 0; e < 2; ++e) {
            const T sl = (e == 0 ? T(-1) : T(1)) * l;
            const V3<T> oe = add(x, scale(sl, p));
            const V3<T> ne = add(un, scale(sl, pn));
            V3<T> d = sub(ne, oe);
            d.x -= shear * oe.z * dt;
            const V3<T> a = add(Store<T>::ld3(drift, 2 * g + e), d);
            Store<T>::st3(drift, 2 * g + e, a);
            dmax2 = fmax(dmax2, (double)dot_np(a, a));
        }
    }
    wrapped = wr;
}

// Rates, record terms, noise, AB2 (with the Brownian increment per P_NOISE_SCHEME), wrap, drift for fiber
// g = r * N + n. acc[0:6] stresslet bracket, acc[6:12] pp (only when info.record); dmax2 the largest squared end
// drift; turned: the axis rotated by more than its replica's limit (p_old . p_new < RP_MAX_TURN_COS); returns
// false if nothing was moved (observe).
template <typename T>
FP_HD bool fiber_integrate(long long g, int n, int r, const StepInfo& info, const double* prm, const double* rp, T* pos, T* pax, T* quat,
                           T* vprev, T* qprev, const T* force, const T* torque, T* drift, double* shift, double acc[12], double& dmax2,
                           V3<T>& wrapped, bool& turned) {
    const double shear_d = rp[RP_SHEAR];
    const T shear = (T)shear_d, dt = (T)prm[P_DT];
    const V3<T> x = Store<T>::ld3(pos, g);
    const V3<T> p = Store<T>::ld3(pax, g);
    const V3<T> F = Store<T>::ld3(force, g);
    const V3<T> Tq = Store<T>::ld3(torque, g);
    // deterministic rates (RigidModel.deterministic_rates)
    const V3<T> mob = apply_ti<T>((T)prm[P_TM_PERP], (T)prm[P_TM_DIFF], p, F);
    V3<T> u = v3<T>(shear * x.z + mob.x, T(0) + mob.y, T(0) + mob.z);
    const V3<T> wj = jeffery_angular_velocity<T>(p, shear, (T)prm[P_SHAPE]);
    const V3<T> rmob = apply_ti<T>((T)prm[P_RM_PERP], (T)prm[P_RM_DIFF], p, Tq);
    V3<T> om = add(wj, rmob);
    if (info.record) {
        // stresslet bracket and pp, in float64 (stress.stresslet_stress)
        const V3<double> pd3 = v3<double>(p.x, p.y, p.z);
        const V3<double> pdot = cross(v3<double>(om.x, om.y, om.z), pd3);
        const double P[3] = {pd3.x, pd3.y, pd3.z};
        const double D[3] = {pdot.x, pdot.y, pdot.z};
        stresslet_bracket(prm, shear_d, P, D, acc);
        const int ia[6] = {0, 0, 0, 1, 1, 2}, ib[6] = {0, 1, 2, 1, 2, 2};
#pragma unroll
        for (int k = 0; k < 6; ++k) acc[6 + k] = P[ia[k]] * P[ib[k]];
    }
    if (info.observe) return false;
    const Q4<T> q = Store<T>::ld4(quat, g);
    // Integrator.split: ab2 adds the Brownian rates to the AB2 rates; euler adds dt x them outside the history;
    // the split integrator takes the contact rates out of the history too (u, om: the flow's alone)
    const bool split = prm[P_INTEGRATOR] == (double)INTEGRATOR_SPLIT;
    const bool euler = split || (info.brownian && prm[P_NOISE_SCHEME] == (double)NOISE_EULER);
    V3<T> ue = v3<T>(T(0), T(0), T(0)), we = v3<T>(T(0), T(0), T(0));
    if (split) split_contact_rates<T>(shear * x.z, mob, rmob, wj, u, om, ue, we);
    if (info.brownian) {
        double z[6];
        brownian_six(info.seed, info.stream, info.step, (unsigned int)n, z);
        const V3<T> sf = v3<T>((T)z[0], (T)z[1], (T)z[2]);
        const V3<T> st = v3<T>((T)z[3], (T)z[4], (T)z[5]);
        const V3<T> ub = scale((T)rp[RP_FNOISE], apply_ti<T>((T)prm[P_TN_PERP], (T)prm[P_TN_DIFF], p, sf));
        const V3<T> wb = scale((T)rp[RP_TNOISE], apply_ti<T>((T)prm[P_RN_PERP], (T)prm[P_RN_DIFF], p, st));
        if (split) {
            ue = add(ue, ub);
            we = add(we, wb);
        } else if (euler) {
            ue = ub;
            we = wb;
        } else {
            u = add(u, ub);
            om = add(om, wb);
        }
    }
    const Q4<T> qr = quat_rate<T>(q, om);
    const V3<T> vp = Store<T>::ld3(vprev, g);
    const Q4<T> qp = Store<T>::ld4(qprev, g);
    const bool h = info.hist;
    V3<T> dx = v3<T>(ab2_increment(u.x, vp.x, dt, h), ab2_increment(u.y, vp.y, dt, h), ab2_increment(u.z, vp.z, dt, h));
    Q4<T> dq = Q4<T>{ab2_increment(qr.w, qp.w, dt, h), ab2_increment(qr.x, qp.x, dt, h), ab2_increment(qr.y, qp.y, dt, h),
                     ab2_increment(qr.z, qp.z, dt, h)};
    if (euler) {  // integrator.advance_replica: dx + dt * euler_velocity, dq + dt * euler_quat_rate
        const Q4<T> qe = quat_rate<T>(q, we);
        dx = add(dx, scale(dt, ue));
        dq = Q4<T>{dq.w + dt * qe.w, dq.x + dt * qe.x, dq.y + dt * qe.y, dq.z + dt * qe.z};
    }
    const V3<T> un = v3<T>(x.x + dx.x, x.y + dx.y, x.z + dx.z);
    const Q4<T> qn = quat_normalise<T>(Q4<T>{q.w + dq.w, q.x + dq.x, q.y + dq.y, q.z + dq.z});
    Store<T>::st4(qprev, g, qr);
    fiber_move<T>(g, info, prm, rp, x, p, un, qn, u, pos, pax, quat, vprev, drift, shift, dmax2, wrapped, turned);
    return true;
}

// RigidModel.deterministic_rates: u = U + A*^-1 F_c, omega = Omega - lambda (E.p) x p + C*^-1 T_c (Eqs. 2.66-2.67)
template <typename T>
FP_HD void deterministic_rates(const double* prm, const double* rp, const V3<T>& x, const V3<T>& p, const V3<T>& F, const V3<T>& Tq, V3<T>& u,
                               V3<T>& om) {
    const T shear = (T)rp[RP_SHEAR];
    const V3<T> mob = apply_ti<T>((T)prm[P_TM_PERP], (T)prm[P_TM_DIFF], p, F);
    u = v3<T>(shear * x.z + mob.x, T(0) + mob.y, T(0) + mob.z);
    om = add(jeffery_angular_velocity<T>(p, shear, (T)prm[P_SHAPE]), apply_ti<T>((T)prm[P_RM_PERP], (T)prm[P_RM_DIFF], p, Tq));
}

// The inertial model's step for fiber g = r * N + n (appendix A; NumpyBackend._step with InertialUpdate): vel (the
// vprev slot) and omega hold the translational and angular velocities, advanced by the exact per-axis OU update
// (inertial.cuh, coefficient row ``co``) towards the inertialess rates of the cached forces, with the twelve normals
// of blocks 0-2 of the fiber's counter; the quaternion-rate history (qprev) is left as it is. The record terms
// (from the inertialess rates, as NumPy records) and the rest of the step are fiber_integrate's.
template <typename T>
FP_HD bool fiber_integrate_inertial(long long g, int n, int r, const StepInfo& info, const double* prm, const double* rp, const double* co,
                                    T* pos, T* pax, T* quat, T* vel, T* omega, T* qprev, const T* force, const T* torque, T* drift,
                                    double* shift, double acc[12], double& dmax2, V3<T>& wrapped, bool& turned) {
    if (info.record) {
        StepInfo terms = info;
        terms.observe = true;
        fiber_integrate<T>(g, n, r, terms, prm, rp, pos, pax, quat, vel, qprev, force, torque, drift, shift, acc, dmax2, wrapped, turned);
    }
    if (info.observe) return false;
    const V3<T> x = Store<T>::ld3(pos, g);
    const V3<T> p = Store<T>::ld3(pax, g);
    const Q4<T> q = Store<T>::ld4(quat, g);
    V3<T> u, om;
    deterministic_rates<T>(prm, rp, x, p, Store<T>::ld3(force, g), Store<T>::ld3(torque, g), u, om);
    double z[12];
    brownian_blocks(info.seed, info.stream, info.step, (unsigned int)n, 3, z);
    // in float64 for a float32 state too: in float32, c = exp(-gamma dt) rounds to 1 (no friction) for gamma dt < 6e-8,
    // and the lab-body round trips of a float32 frame change |v| by ~1e-7 a step, the friction of m* ~ 1 at dt* = 1e-6
    const InertialMove<double> m = inertial_step<double>(widen(q), widen(Store<T>::ld3(vel, g)), widen(Store<T>::ld3(omega, g)), widen(u),
                                                         widen(om), co, z, prm[P_DT]);
    const V3<T> dx = narrow<T>(m.dx);
    Store<T>::st3(omega, g, narrow<T>(m.w));
    fiber_move<T>(g, info, prm, rp, x, p, v3<T>(x.x + dx.x, x.y + dx.y, x.z + dx.z), Q4<T>{(T)m.q.w, (T)m.q.x, (T)m.q.y, (T)m.q.z},
                  narrow<T>(m.v), pos, pax, quat, vel, drift, shift, dmax2, wrapped, turned);
    return true;
}

// VerletList.needs_rebuild from the replica's max squared drift (float64)
FP_HD bool rebuild_needed(double dmax2, double shear, double elapsed, double contact_gap, double skin) {
    const double d_max = sqrt(dmax2);
    const double affine = fabs(shear) * elapsed * (contact_gap + 2.0 * d_max);
    return 2.0 * d_max + affine >= skin;
}

// The original index of the fiber in slot m of a replica (the cell-ordered layout; identity without a permutation)
FP_HD int fiber_key(const int* perm, long long base, int m) { return perm != nullptr ? perm[base + m] : m; }

// The pair of slots n, m with original indices kn, km: the pair's filters in its canonical orientation i < j (by
// original index, exactly as neighbours.candidate_pairs / VerletList.build evaluate it); a hit is inserted into the
// row by original index (the row holds original indices until fiber_list translates them to slots).
template <typename T>
FP_HD void consider_pair(int kn, int m, int km, const V3<T>& xn, const V3<T>& pn, const T* pos, const T* pax, long long base, T Lx, T Ly, T Lz,
                         T off, T l, T lc2, T list_gap, int* row, int K, int& count) {
    const V3<T> xm = Store<T>::ld3(pos, base + m);
    const V3<T> pm = Store<T>::ld3(pax, base + m);
    const bool n_is_i = kn < km;
    const V3<T> s = minimum_image<T>(n_is_i ? sub(xm, xn) : sub(xn, xm), Lx, Ly, Lz, off);
    if (!(dot_np(s, s) < lc2)) return;
    const Contact<T> c = n_is_i ? segment_contact<T>(s, pn, pm, l) : segment_contact<T>(s, pm, pn, l);
    if (!(c.g < list_gap)) return;
    if (count < K) {  // insertion keeps the row sorted by original index
        int k = count;
        while (k > 0 && row[k - 1] > km) {
            row[k] = row[k - 1];
            --k;
        }
        row[k] = km;
    }
    ++count;
}

// The Verlet row of the fiber in slot n, sorted by the neighbours' original indices (the order of the reference's sums,
// whatever the layout); returns the number of neighbours found (may exceed K: overflow). With a layout (perm: slot
// -> original index, inv: original index -> slot, both per replica) the row is translated to slots at the end and
// *split receives the number of neighbours whose original index is below the fiber's own (fiber_forces's split);
// perm == nullptr: slots are original indices (the CPU engine).
template <typename T>
FP_HD int fiber_list(int n, int N, long long base, const double* prm, const double* rp, const int* ri, double off_d, const T* pos, const T* pax,
                     const int* cell_count, const int* cell_slots, int ccap, int* row, int K, const int* perm = nullptr,
                     const int* inv = nullptr, int* split = nullptr) {
    const V3<T> xn = Store<T>::ld3(pos, base + n);
    const V3<T> pn = Store<T>::ld3(pax, base + n);
    const int kn = fiber_key(perm, base, n);
    const T Lx = (T)rp[RP_LX], Ly = (T)rp[RP_LY], Lz = (T)rp[RP_LZ];
    const T off = (T)off_d;
    const T l = (T)prm[P_L], lc = (T)prm[P_LIST_CUTOFF], list_gap = (T)prm[P_LIST_GAP];
    const T lc2 = lc * lc;
    int count = 0;
    if (ri[RI_BRUTE]) {
        for (int m = 0; m < N; ++m)
            if (m != n) consider_pair<T>(kn, m, fiber_key(perm, base, m), xn, pn, pos, pax, base, Lx, Ly, Lz, off, l, lc2, list_gap, row, K, count);
    } else {
        const int nx = ri[RI_NX], ny = ri[RI_NY], nz = ri[RI_NZ], cbase = ri[RI_BASE];
        const Cell3 c = cell_of<T>(xn, rp, ri);
        const double shift_cells = off_d / rp[RP_WX];
        for (int dz = -1; dz <= 1; ++dz) {
            int z = c.z + dz;
            const int crosses = z >= nz ? 1 : (z < 0 ? -1 : 0);
            z = pymod(z, nz);
            // through the top face the neighbour image is displaced by +offset: 4 columns shifted by -offset
            const double x_shift = -(double)crosses * shift_cells;
            for (int dy = -1; dy <= 1; ++dy) {
                const int y = pymod(c.y + dy, ny);
                const int start = crosses != 0 ? (int)floor((double)(c.x - 1) + x_shift) : c.x - 1;
                const int ncol = crosses != 0 ? (nx < 4 ? nx : 4) : 3;
                for (int k = 0; k < ncol; ++k) {
                    const int x = pymod(start + k, nx);
                    const int cid = cbase + (x * ny + y) * nz + z;
                    const int occ = cell_count[cid] < ccap ? cell_count[cid] : ccap;
                    const int* slots = cell_slots + (long long)cid * ccap;
                    for (int s = 0; s < occ; ++s) {
                        const int m = slots[s];
                        if (m != n)
                            consider_pair<T>(kn, m, fiber_key(perm, base, m), xn, pn, pos, pax, base, Lx, Ly, Lz, off, l, lc2, list_gap, row, K,
                                             count);
                    }
                }
            }
        }
    }
    if (perm != nullptr) {
        const int kept = count < K ? count : K;
        int below = 0;
        for (int k = 0; k < kept; ++k) {
            below += row[k] < kn ? 1 : 0;
            row[k] = inv[base + row[k]];
        }
        *split = below;
    }
    return count;
}

// One listed pair in its canonical orientation i < j (RigidModel.interactions): s = r_j - r_i (minimum image), h,
// whether it is active (h < cutoff), the force on i from j and the contact torques on i and j (before the factor).
template <typename T> struct PairLoad {
    V3<T> s, Fi, Ti, Tj;
    T h;
    bool active;
    Contact<T> c;  // the closest approach (the split integrator's relax_pair)
    T f_rep, f_att;  // the replica's law in F_s, as applied (RP_FORCE_UNIT included)
};

// A replica's box (with its Lees-Edwards offset) and contact law as every pair loop uses them: the repulsion and
// attraction amplitudes in the replica's force unit (RP_FORCE_UNIT: interaction.units), the ranges and cutoff as given.
template <typename T> struct PairLaw {
    T Lx, Ly, Lz, off, l, cutoff, f_rep, a_rep, f_att, a_att;
};

template <typename T> FP_HD PairLaw<T> pair_law(const double* prm, const double* rp, double off) {
    PairLaw<T> o;
    o.Lx = (T)rp[RP_LX];
    o.Ly = (T)rp[RP_LY];
    o.Lz = (T)rp[RP_LZ];
    o.off = (T)off;
    o.l = (T)prm[P_L];
    o.cutoff = (T)prm[P_CUTOFF];
    o.f_rep = (T)(prm[P_FREP] * rp[RP_FORCE_UNIT]);
    o.a_rep = (T)prm[P_AREP];
    o.f_att = (T)(prm[P_FATT] * rp[RP_FORCE_UNIT]);
    o.a_att = (T)prm[P_AATT];
    return o;
}

template <typename T> FP_HD PairLoad<T> pair_load(const V3<T>& xi, const V3<T>& pi, const V3<T>& xj, const V3<T>& pj, const PairLaw<T>& law) {
    PairLoad<T> o;
    o.s = minimum_image<T>(sub(xj, xi), law.Lx, law.Ly, law.Lz, law.off);
    const Contact<T> c = segment_contact<T>(o.s, pi, pj, law.l);
    o.h = c.g - T(2);
    o.active = o.h < law.cutoff;
    const T f = o.active ? normal_force_magnitude<T>(o.h, law.f_rep, law.a_rep, law.f_att, law.a_att) : T(0);
    o.Fi = v3<T>((-f) * c.n.x, (-f) * c.n.y, (-f) * c.n.z);
    o.Ti = cross(scale(c.u, pi), o.Fi);
    o.Tj = cross(scale(c.t, pj), neg(o.Fi));
    o.c = c;
    o.f_rep = law.f_rep;
    o.f_att = law.f_att;
    return o;
}

// The record terms of a pair, added to its i's sums: virial s F_i (9), active count, smallest h
template <typename T> FP_HD void pair_virial(const PairLoad<T>& pl, double vir[10], double& min_gap) {
    const double sd[3] = {(double)pl.s.x, (double)pl.s.y, (double)pl.s.z};
    const double fd[3] = {(double)pl.Fi.x, (double)pl.Fi.y, (double)pl.Fi.z};
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) vir[3 * a + b] += sd[a] * fd[b];
    vir[9] += pl.active ? 1.0 : 0.0;
    min_gap = fmin(min_gap, (double)pl.h);
}

// The split integrator's two passes over a pair in its canonical orientation (pl from pair_load): its mobilities
// and stiffness fraction; then, with each fiber's share = max(1, sum of w over its pairs in bincount order), the
// force and torques at the shared mobility share_i m_i + share_j m_j (forces.relaxed_force_magnitude).
template <typename T> FP_HD PairStiff<T> pair_stiffness(const PairLoad<T>& pl, const V3<T>& pi, const V3<T>& pj, const double* prm) {
    PairStiff<T> o;
    o.mi = contact_normal_mobility<T>(pi, pl.c.u, pl.c.n, prm);
    o.mj = contact_normal_mobility<T>(pj, pl.c.t, pl.c.n, prm);
    o.w = pl.active ? stiffness_fraction<T>(pl.h, pl.f_rep, (T)prm[P_AREP], o.mi + o.mj, (T)prm[P_DT]) : T(0);
    return o;
}

template <typename T>
FP_HD void relax_pair(PairLoad<T>& pl, const PairStiff<T>& ps, const V3<T>& pi, const V3<T>& pj, T share_i, T share_j, const double* prm) {
    const T f = pl.active ? relaxed_force_magnitude<T>(pl.h, pl.f_rep, (T)prm[P_AREP], pl.f_att, (T)prm[P_AATT],
                                                       share_i * ps.mi + share_j * ps.mj, (T)prm[P_DT])
                          : T(0);
    pl.Fi = v3<T>((-f) * pl.c.n.x, (-f) * pl.c.n.y, (-f) * pl.c.n.z);
    pl.Ti = cross(scale(pl.c.u, pi), pl.Fi);
    pl.Tj = cross(scale(pl.c.t, pj), neg(pl.Fi));
}

template <typename T> FP_HD T stiff_share(T sum) { return sum > T(1) ? sum : T(1); }

// relax_pair of the pair of slots (n, m) in its canonical orientation (n_is_i: n's original index is the smaller),
// with the shares of both fibers (GPU path: fiber_forces)
template <typename T>
FP_HD void relax_canonical(PairLoad<T>& pl, int n, int m, bool n_is_i, long long base, const V3<T>& pn, const V3<T>& pm, const T* share,
                           const double* prm) {
    const V3<T>& pi = n_is_i ? pn : pm;
    const V3<T>& pj = n_is_i ? pm : pn;
    relax_pair<T>(pl, pair_stiffness<T>(pl, pi, pj, prm), pi, pj, share[base + (n_is_i ? n : m)], share[base + (n_is_i ? m : n)], prm);
}

// Visits the pairs of slot n's row (slots sorted by original index, the first `split` below n's own) in the order of
// RigidModel.interactions' bincount: neighbours above n, then below. Each pair is loaded in its canonical orientation
// (n_is_i: n's original index is the smaller) and handed to visit(pl, m, n_is_i, pm), pm being m's axis.
template <typename T, typename Visit>
FP_HD void visit_row(int n, long long base, const PairLaw<T>& law, const T* pos, const T* pax, const int* row, int cnt, int split, Visit visit) {
    const V3<T> xn = Store<T>::ld3(pos, base + n);
    const V3<T> pn = Store<T>::ld3(pax, base + n);
    for (int kk = 0; kk < cnt; ++kk) {
        int k = split + kk;
        if (k >= cnt) k -= cnt;
        const int m = row[k];
        const V3<T> xm = Store<T>::ld3(pos, base + m);
        const V3<T> pm = Store<T>::ld3(pax, base + m);
        const bool n_is_i = k >= split;
        visit(pair_load<T>(n_is_i ? xn : xm, n_is_i ? pn : pm, n_is_i ? xm : xn, n_is_i ? pm : pn, law), m, n_is_i, pm);
    }
}

// The share of the fiber in slot n over its row (GPU path, k_stiff_share): w of each pair in fiber_forces's order
template <typename T>
FP_HD T fiber_share(int n, long long base, const double* prm, const double* rp, double off_d, const T* pos, const T* pax, const int* row, int cnt,
                    int split) {
    const V3<T> pn = Store<T>::ld3(pax, base + n);
    T w = T(0);
    visit_row<T>(n, base, pair_law<T>(prm, rp, off_d), pos, pax, row, cnt, split,
                 [&](const PairLoad<T>& pl, int, bool n_is_i, const V3<T>& pm) { w = w + pair_stiffness<T>(pl, n_is_i ? pn : pm, n_is_i ? pm : pn, prm).w; });
    return stiff_share<T>(w);
}

// Forces and torques on the fiber in slot n from its row (slots sorted by original index; the first `split` below
// the fiber's own: RigidModel.interactions, bincount order, neighbours above n then below); vir[0:9] the virial sum
// over pairs with n = i, vir[9] their active count, min_gap their smallest h (only when record).
// Returns the blow-up bits: 1 non-finite position or quaternion, 2 some h < -max_overlap.
template <typename T>
FP_HD unsigned long long fiber_forces(int n, long long base, bool record, bool needs_pairs, const double* prm, const double* rp, double off_d,
                                      const T* pos, const T* pax, const T* quat, const int* row, int cnt, int split, T* force, T* torque,
                                      double vir[10], double& min_gap, const T* share) {
    const long long g = base + n;
    const V3<T> xn = Store<T>::ld3(pos, g);
    const V3<T> pn = Store<T>::ld3(pax, g);
    V3<T> F = v3<T>(T(0), T(0), T(0));
    V3<T> Tq = v3<T>(T(0), T(0), T(0));
    unsigned long long bad = 0ull;
    if (needs_pairs) {
        const T limit = -(T)prm[P_MAX_OVERLAP];
        visit_row<T>(n, base, pair_law<T>(prm, rp, off_d), pos, pax, row, cnt, split, [&](PairLoad<T> pl, int m, bool n_is_i, const V3<T>& pm) {
            if (share != nullptr) relax_canonical<T>(pl, n, m, n_is_i, base, pn, pm, share, prm);
            if (n_is_i) {
                F = add(F, pl.Fi);
                Tq = add(Tq, pl.Ti);
                if (record) pair_virial(pl, vir, min_gap);
            } else {
                F = add(F, neg(pl.Fi));
                Tq = add(Tq, pl.Tj);
            }
            if (pl.h < limit) bad |= 2ull;
        });
    }
    const Q4<T> q = Store<T>::ld4(quat, g);
    if (!(f_isfinite(xn.x) && f_isfinite(xn.y) && f_isfinite(xn.z) && f_isfinite(q.w) && f_isfinite(q.x) && f_isfinite(q.y) && f_isfinite(q.z)))
        bad |= 1ull;
    Store<T>::st3(force, g, F);
    Store<T>::st3(torque, g, scale((T)prm[P_TORQUE_FACTOR], Tq));
    return bad;
}

// The fiber that thread t (< N) of a replica handles (base = r N): its slot in the cell-ordered layout and its original
// index. Record steps go in original order, so that the record's block trees sum over the same fibers in the same
// order whatever the layout; every other step in layout order (coalesced loads, neighbours in nearby slots).
struct FiberSlot {
    int slot, orig;
};
FP_HD FiberSlot thread_fiber(int t, long long base, bool original_order, const int* perm, const int* inv) {
    return original_order ? FiberSlot{inv[base + t], t} : FiberSlot{t, perm[base + t]};
}

#ifndef FP_HOST_ENGINE  // kernels/host_engine.cpp (the CPU backend) compiles only the per-fiber bodies above with g++
// =====================================================================================================================
// The Verlet rebuild of a replica, shared by the kernels below and the serial host harness (host_harness.cu)
// =====================================================================================================================
// Whether the replica rebuilds its lists for the new state: forced (upload, restore), or VerletList.needs_rebuild on
// the drift maximum held as the bits of a double in ru[dmax_slot] and the time since its last rebuild.
FP_HD bool replica_rebuilds(const double* prm, const double* rp, const double* rep_r, const unsigned long long* ru, int dmax_slot) {
    const unsigned long long bits = ru[dmax_slot];
    double dmax2;
#ifdef __CUDA_ARCH__
    dmax2 = __longlong_as_double((long long)bits);
#else
    __builtin_memcpy(&dmax2, &bits, sizeof dmax2);
#endif
    return ru[RU_FORCE_REBUILD] != 0ull || rebuild_needed(dmax2, rp[RP_SHEAR], rep_r[REP_ELAPSED], prm[P_CONTACT_GAP], prm[P_SKIN]);
}

// One thread of the replica: the decision for the step's bookkeeping, and the count of unforced rebuilds.
FP_HD void note_rebuild(long long* ctr, unsigned long long* ru, bool rebuild) {
    if (rebuild && ru[RU_FORCE_REBUILD] == 0ull) {
#ifdef __CUDA_ARCH__
        atomicAdd((unsigned long long*)(ctr + C_BUILDS), 1ull);
#else
        ctr[C_BUILDS] += 1;
#endif
    }
    ru[RU_REBUILD] = rebuild ? 1ull : 0ull;
}

// Slot n's new Verlet row from the cells cc/cs (fiber_list), its count (capped at K, the need flagged), its drift reset.
template <typename T>
FP_HD void build_row(int n, int N, long long base, const double* prm, const double* rp, const int* ri, double off, const T* pos, const T* pax,
                     const int* cc, const int* cs, int ccap, int* nbr, int* ncount, int K, const int* perm, const int* inv, int* nsplit,
                     T* drift, unsigned long long* flags) {
    const long long g = base + n;
    const int count = fiber_list<T>(n, N, base, prm, rp, ri, off, pos, pax, cc, cs, ccap, nbr + g * K, K, perm, inv, nsplit + g);
    ncount[g] = count < K ? count : K;
    if (count > K) at_max(flags + F_LIST_NEED, (unsigned long long)count);
    const V3<T> zero = v3<T>(T(0), T(0), T(0));
    Store<T>::st3(drift, 2 * g, zero);
    Store<T>::st3(drift, 2 * g + 1, zero);
}

// =====================================================================================================================
// Device-only helpers: fixed-order block reductions and the last-block ticket
// =====================================================================================================================
// Sum K doubles over the block; the result is valid in thread 0. Order: shuffle tree in each warp, warps in order.
template <int K> __device__ __forceinline__ void block_sum(double (&v)[K], double (*smem)[K]) {
    const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5, nwarps = (blockDim.x + 31) >> 5;
#pragma unroll
    for (int k = 0; k < K; ++k) {
#pragma unroll
        for (int off = 16; off > 0; off >>= 1) v[k] += __shfl_down_sync(0xffffffffu, v[k], off);
    }
    if (lane == 0) {
#pragma unroll
        for (int k = 0; k < K; ++k) smem[warp][k] = v[k];
    }
    __syncthreads();
    if (threadIdx.x == 0) {
        for (int w = 1; w < nwarps; ++w) {
#pragma unroll
            for (int k = 0; k < K; ++k) v[k] += smem[w][k];
        }
    }
}

__device__ __forceinline__ double block_max(double v, double* smem) {
#pragma unroll
    for (int off = 16; off > 0; off >>= 1) v = fmax(v, __shfl_down_sync(0xffffffffu, v, off));
    if ((threadIdx.x & 31) == 0) smem[threadIdx.x >> 5] = v;
    __syncthreads();
    double m = smem[0];
    for (int w = 1; w < (int)((blockDim.x + 31) >> 5); ++w) m = fmax(m, smem[w]);
    return m;  // valid in every thread
}

__device__ __forceinline__ double block_min(double v, double* smem) {
#pragma unroll
    for (int off = 16; off > 0; off >>= 1) v = fmin(v, __shfl_down_sync(0xffffffffu, v, off));
    if ((threadIdx.x & 31) == 0) smem[threadIdx.x >> 5] = v;
    __syncthreads();
    double m = smem[0];
    for (int w = 1; w < (int)((blockDim.x + 31) >> 5); ++w) m = fmin(m, smem[w]);
    return m;
}

// Thread 0 of each block has written its partial row; true in every thread of the last block of the replica.
__device__ __forceinline__ bool last_block(unsigned long long* ticket) {
    __shared__ bool is_last;
    __threadfence();
    __syncthreads();
    if (threadIdx.x == 0) {
        const unsigned long long t = atomicAdd(ticket, 1ull);
        is_last = (t == (unsigned long long)(gridDim.x - 1));
    }
    __syncthreads();
    return is_last;
}

// =====================================================================================================================
// Kernels. MERGED = true (the default path): two launches a step, k_integrate and k_forces, the Verlet rebuild
// done inside k_forces (merged_rebuild); the split integrator adds k_stiff_share between them, which then does the
// rebuild instead. The drift maximum and the cell lists alternate between two slots by step parity, and the
// per-step resets move to k_integrate. MERGED = false: the earlier path with k_build_list before k_forces (and
// before k_stiff_share): three launches a step, four for the split integrator.
// =====================================================================================================================
template <typename T, bool MERGED, bool INERTIAL = false>
__global__ void k_integrate(long long* ctr, const double* __restrict__ prm, const double* __restrict__ rprm, const int* __restrict__ rint,
                            double* rep, unsigned long long* repu, T* pos, T* pax, T* quat, T* vprev, T* qprev,
                            const T* __restrict__ force, const T* __restrict__ torque, T* drift, double* shift, int* cell_count,
                            int* cell_slots, double* partial, double* records, unsigned long long* flags, int N, int every,
                            int rec_cap, int ccap, int total_cells, int brownian, int needs_pairs, int observe,
                            const double* __restrict__ inertial_rows, T* omega, const int* __restrict__ perm, const int* __restrict__ inv) {
    __shared__ double red12[MAX_WARPS][12];
    __shared__ double redmax[MAX_WARPS];
    const int r = blockIdx.y;
    const int t = blockIdx.x * blockDim.x + threadIdx.x;
    const long long base = (long long)r * N;
    const double* rp = rprm + r * RP_STRIDE;
    const int* ri = rint + r * RI_STRIDE;
    StepInfo info;
    info.step = ctr[C_STEP];
    info.hist = ctr[C_HIST] != 0;
    info.observe = observe != 0;
    info.record = info.observe || (info.step % every) == 0;
    info.brownian = brownian != 0;
    info.needs_pairs = needs_pairs != 0;
    info.seed = (unsigned int)ri[RI_SEED];
    info.stream = (unsigned int)ri[RI_STREAM];
    info.off_new = advance_offset(rep[r * REP_STRIDE + REP_OFF_A], rp[RP_SHEAR], rp[RP_LX], rp[RP_LZ], prm[P_DT]);
    // slots of the state being written (next) and of the state being left (now)
    const int nxt = MERGED ? (int)((info.step + 1) & 1) : 0;
    const int now = MERGED ? (int)(info.step & 1) : 0;
    const bool cells = info.needs_pairs && !ri[RI_BRUTE];

    double acc[12];
#pragma unroll
    for (int k = 0; k < 12; ++k) acc[k] = 0.0;
    double dmax2 = 0.0;
    if (t < N) {
        const FiberSlot f = thread_fiber(t, base, info.record, perm, inv);
        const long long g = base + f.slot;
        const int n = f.orig;  // the noise counter's fiber index
        V3<T> wr;
        bool turned = false;
        const bool moved = INERTIAL ? fiber_integrate_inertial<T>(g, n, r, info, prm, rp, inertial_rows + r * IN_STRIDE, pos, pax, quat, vprev,
                                                                  omega, qprev, force, torque, drift, shift, acc, dmax2, wr, turned)
                                    : fiber_integrate<T>(g, n, r, info, prm, rp, pos, pax, quat, vprev, qprev, force, torque, drift, shift, acc,
                                                         dmax2, wr, turned);
        if (moved && cells)
            bin_fiber<T>(wr, f.slot, rp, ri, cell_count + (long long)nxt * total_cells, cell_slots + (long long)nxt * total_cells * ccap, ccap,
                         flags);
        if (turned) {
            atomicOr(flags + F_BAD, 4ull);
            atomicMin(flags + F_BAD_STEP, (unsigned long long)(info.step + 1));
        }
    }
    if (!info.observe) {
        if (MERGED && cells) {  // clear the cells of the state left behind: they are next filled one step from now
            const int ncell = ri[RI_NX] * ri[RI_NY] * ri[RI_NZ];
            int* cc = cell_count + (long long)now * total_cells + ri[RI_BASE];
            for (int c = t; c < ncell; c += gridDim.x * blockDim.x) cc[c] = 0;
        }
        if (info.needs_pairs) {
            const double m = block_max(dmax2, redmax);
            if (threadIdx.x == 0) atomicMax(repu + r * RU_STRIDE + (nxt ? RU_DMAX2_B : RU_DMAX2), (unsigned long long)__double_as_longlong(m));
        }
        if (t == 0) {
            double* rr = rep + r * REP_STRIDE;
            rr[REP_OFF_B] = info.off_new;
            rr[REP_STRAIN] = rr[REP_STRAIN] + rp[RP_SHEAR] * prm[P_DT];
            if (MERGED) {
                unsigned long long* ru = repu + r * RU_STRIDE;
                if (info.needs_pairs) rr[REP_ELAPSED] = (ru[RU_REBUILD] ? 0.0 : rr[REP_ELAPSED]) + prm[P_DT];
                ru[now ? RU_DMAX2_B : RU_DMAX2] = 0ull;
                if (ru[RU_REBUILD]) ru[RU_FORCE_REBUILD] = 0ull;  // a forced rebuild has been done
            } else if (info.needs_pairs) {
                rr[REP_ELAPSED] = rr[REP_ELAPSED] + prm[P_DT];
            }
            if (r == 0) {
                ctr[C_STEP_NEXT] = info.step + 1;
                ctr[C_HIST_NEXT] = 1;
            }
        }
    }
    if (info.record) {  // uniform over the grid
        block_sum<12>(acc, red12);
        if (threadIdx.x == 0) {
            double* row = partial + ((long long)r * gridDim.x + blockIdx.x) * PARTIAL_STRIDE;
            for (int k = 0; k < 12; ++k) row[k] = acc[k];
        }
        if (last_block(repu + r * RU_STRIDE + RU_TICKET_A)) {
            const int slot = info.observe ? rec_cap : (int)((info.step / every) % rec_cap);
            double* out = records + ((long long)r * (rec_cap + 1) + slot) * R_STRIDE;
            if (threadIdx.x < 12) {
                double s = 0.0;
                for (int b = 0; b < (int)gridDim.x; ++b) s += __ldcg(partial + ((long long)r * gridDim.x + b) * PARTIAL_STRIDE + threadIdx.x);
                out[R_STRESSLET + threadIdx.x] = s;  // R_STRESSLET..+5 then R_PP..+5
            }
            if (threadIdx.x == 0) {
                out[R_STEP_I] = (double)info.step;
                repu[r * RU_STRIDE + RU_TICKET_A] = 0ull;
            }
        }
    }
}

// Bin every fiber (after an upload or restore, when the cell counts are zero) into the slot of the current step.
template <typename T>
__global__ void k_bin(const long long* ctr, const double* __restrict__ rprm, const int* __restrict__ rint, const T* __restrict__ pos,
                      int* cell_count, int* cell_slots, unsigned long long* flags, int N, int ccap, int total_cells, int merged) {
    const int r = blockIdx.y;
    const int n = blockIdx.x * blockDim.x + threadIdx.x;  // a slot
    if (n >= N) return;
    const int* ri = rint + r * RI_STRIDE;
    if (ri[RI_BRUTE]) return;
    const long long b = merged ? (ctr[C_STEP] & 1) : 0;
    bin_fiber<T>(Store<T>::ld3(pos, (long long)r * N + n), n, rprm + r * RP_STRIDE, ri, cell_count + b * total_cells,
                 cell_slots + b * total_cells * ccap, ccap, flags);
}

// The sort key of the cell-ordered layout (CupyBackend._sort_by_cell): the replica, then the cell of the centre
// (the replica slowest, so a stable sort keeps every replica in its own N slots; all-pairs replicas keep their order).
template <typename T>
__global__ void k_cell_key(const double* __restrict__ rprm, const int* __restrict__ rint, const T* __restrict__ pos, long long* key, int N,
                           int total_cells) {
    const int r = blockIdx.y;
    const int n = blockIdx.x * blockDim.x + threadIdx.x;  // a slot
    if (n >= N) return;
    const long long g = (long long)r * N + n;
    key[g] = (long long)r * total_cells + cell_id_in_replica<T>(Store<T>::ld3(pos, g), rprm + r * RP_STRIDE, rint + r * RI_STRIDE);
}

// k_build_list (merged = false only): the rebuild decision and the sorted rows of replicas that need it
template <typename T>
__global__ void k_build_list(long long* ctr, const double* __restrict__ prm, const double* __restrict__ rprm, const int* __restrict__ rint,
                             const double* rep, unsigned long long* repu, const T* __restrict__ pos, const T* __restrict__ pax, T* drift,
                             const int* __restrict__ cell_count, const int* __restrict__ cell_slots, int* nbr, int* ncount,
                             unsigned long long* flags, int N, int K, int ccap, int* nsplit, const int* __restrict__ perm,
                             const int* __restrict__ inv) {
    const int r = blockIdx.y;
    const int n = blockIdx.x * blockDim.x + threadIdx.x;  // a slot
    const double* rp = rprm + r * RP_STRIDE;
    const bool rebuild = replica_rebuilds(prm, rp, rep + r * REP_STRIDE, repu + r * RU_STRIDE, RU_DMAX2);
    if (n == 0) note_rebuild(ctr, repu + r * RU_STRIDE, rebuild);
    if (!rebuild || n >= N) return;
    build_row<T>(n, N, (long long)r * N, prm, rp, rint + r * RI_STRIDE, rep[r * REP_STRIDE + REP_OFF_B], pos, pax, cell_count, cell_slots, ccap,
                 nbr, ncount, K, perm, inv, nsplit, drift, flags);
}

// The merged step's rebuild, in the first kernel of the step that reads the rows (k_forces; k_stiff_share for the split
// integrator): the replica's decision on the drift maximum of the new state's parity (noted by thread 0 when `note`)
// and, if it rebuilds, slot n's row from the cells binned for the new state (buffer step & 1). A row is read only by
// its own thread until the kernel ends, so it can be built right before use.
template <typename T>
__device__ __forceinline__ void merged_rebuild(int t, int n, int r, long long step, bool note, long long* ctr, const double* prm,
                                               const double* rp, const int* ri, const double* rep, unsigned long long* repu, const T* pos,
                                               const T* pax, const int* cell_count, const int* cell_slots, int ccap, int total_cells,
                                               int* nbr, int* ncount, int K, const int* perm, const int* inv, int* nsplit, T* drift,
                                               unsigned long long* flags, int N) {
    const int par = (int)(step & 1);
    unsigned long long* ru = repu + r * RU_STRIDE;
    const bool rebuild = replica_rebuilds(prm, rp, rep + r * REP_STRIDE, ru, par ? RU_DMAX2_B : RU_DMAX2);
    if (t == 0 && note) note_rebuild(ctr, ru, rebuild);
    if (rebuild && t < N)
        build_row<T>(n, N, (long long)r * N, prm, rp, ri, rep[r * REP_STRIDE + REP_OFF_B], pos, pax, cell_count + (long long)par * total_cells,
                     cell_slots + (long long)par * total_cells * ccap, ccap, nbr, ncount, K, perm, inv, nsplit, drift, flags);
}

// k_stiff_share (split integrator: before k_forces, which needs the share of both fibers of a pair for relax_pair):
// each fiber's share of its stiff pairs. MERGED: the step's rebuild first (merged_rebuild), so the split integrator's
// step is three launches (k_integrate, k_stiff_share, k_forces); otherwise after k_build_list (four).
template <typename T, bool MERGED>
__global__ void k_stiff_share(long long* ctr, const double* __restrict__ prm, const double* __restrict__ rprm, const int* __restrict__ rint,
                              const double* rep, unsigned long long* repu, const T* __restrict__ pos, const T* __restrict__ pax, T* drift,
                              const int* __restrict__ cell_count, const int* __restrict__ cell_slots, int* nbr, int* ncount, T* share,
                              unsigned long long* flags, int N, int K, int ccap, int total_cells, int* nsplit, const int* __restrict__ perm,
                              const int* __restrict__ inv) {
    const int r = blockIdx.y;
    const int n = blockIdx.x * blockDim.x + threadIdx.x;  // a slot
    const double* rp = rprm + r * RP_STRIDE;
    if (MERGED)
        merged_rebuild<T>(n, n, r, ctr[C_STEP_NEXT], true, ctr, prm, rp, rint + r * RI_STRIDE, rep, repu, pos, pax, cell_count, cell_slots, ccap,
                          total_cells, nbr, ncount, K, perm, inv, nsplit, drift, flags, N);
    if (n >= N) return;
    const long long g = (long long)r * N + n;
    share[g] = fiber_share<T>(n, (long long)r * N, prm, rp, rep[r * REP_STRIDE + REP_OFF_B], pos, pax, nbr + g * K, ncount[g], nsplit[g]);
}

// k_forces: (MERGED: the rebuild decision and this fiber's new row first) forces and torques of the new state,
// record parts, blow-up flag, step bookkeeping. mode bit 0: end-of-step bookkeeping; bit 1: observe (record into
// the extra slot, no flags, no rebuild)
template <typename T, bool MERGED>
__global__ void k_forces(long long* ctr, const double* __restrict__ prm, const double* __restrict__ rprm, const int* __restrict__ rint,
                         double* rep, unsigned long long* repu, const T* __restrict__ pos, const T* __restrict__ pax, const T* __restrict__ quat,
                         T* force, T* torque, int* nbr, int* ncount, int* cell_count, const int* __restrict__ cell_slots, T* drift,
                         double* partial, double* records, unsigned long long* flags, int N, int K, int every, int rec_cap, int ccap,
                         int total_cells, int needs_pairs, int mode, const T* share, int* nsplit, const int* __restrict__ perm,
                         const int* __restrict__ inv) {
    __shared__ double red10[MAX_WARPS][10];
    __shared__ double redmin[MAX_WARPS];
    const int r = blockIdx.y;
    const int t = blockIdx.x * blockDim.x + threadIdx.x;
    const long long base = (long long)r * N;
    const long long step = ctr[C_STEP_NEXT];  // the step of the state these forces belong to
    const bool observe = (mode & 2) != 0;
    const bool record = observe || (step % every) == 0;
    const int n = t < N ? thread_fiber(t, base, record, perm, inv).slot : 0;  // this thread's slot
    const long long g = base + n;
    const double* rp = rprm + r * RP_STRIDE;
    const int* ri = rint + r * RI_STRIDE;

    const bool split_integrator = prm[P_INTEGRATOR] == (double)INTEGRATOR_SPLIT;  // its rows: k_stiff_share
    if (MERGED && needs_pairs && !observe && !split_integrator)
        merged_rebuild<T>(t, n, r, step, (mode & 1) != 0, ctr, prm, rp, ri, rep, repu, pos, pax, cell_count, cell_slots, ccap, total_cells, nbr,
                          ncount, K, perm, inv, nsplit, drift, flags, N);

    double vir[10];
#pragma unroll
    for (int k = 0; k < 10; ++k) vir[k] = 0.0;
    double min_gap = __longlong_as_double(0x7ff0000000000000LL);  // +inf
    if (t < N) {
        const unsigned long long bad = fiber_forces<T>(n, base, record, needs_pairs != 0, prm, rp, rep[r * REP_STRIDE + REP_OFF_B], pos, pax, quat,
                                                       nbr + g * K, ncount[g], nsplit[g], force, torque, vir, min_gap,
                                                       split_integrator ? share : nullptr);
        if (bad && !observe) {
            atomicOr(flags + F_BAD, bad);
            atomicMin(flags + F_BAD_STEP, (unsigned long long)step);
        }
    }
    if (record) {
        block_sum<10>(vir, red10);
        const double m = block_min(min_gap, redmin);
        if (threadIdx.x == 0) {
            double* rowp = partial + ((long long)r * gridDim.x + blockIdx.x) * PARTIAL_STRIDE;
            for (int k = 0; k < 10; ++k) rowp[k] = vir[k];
            rowp[10] = m;
        }
        if (last_block(repu + r * RU_STRIDE + RU_TICKET_B)) {
            const int slot = observe ? rec_cap : (int)((step / every) % rec_cap);
            double* out = records + ((long long)r * (rec_cap + 1) + slot) * R_STRIDE;
            if (threadIdx.x < 11) {
                const bool is_min = threadIdx.x == 10;
                double s = is_min ? __longlong_as_double(0x7ff0000000000000LL) : 0.0;
                for (int b = 0; b < (int)gridDim.x; ++b) {
                    const double v = __ldcg(partial + ((long long)r * gridDim.x + b) * PARTIAL_STRIDE + threadIdx.x);
                    s = is_min ? fmin(s, v) : s + v;
                }
                const int dst = threadIdx.x < 9 ? R_VIRIAL + (int)threadIdx.x : (threadIdx.x == 9 ? R_CONTACTS : R_MINGAP);
                out[dst] = s;
            }
            if (threadIdx.x == 0) {
                out[R_STEP_F] = (double)step;
                repu[r * RU_STRIDE + RU_TICKET_B] = 0ull;
            }
        }
    }
    if (mode & 1) {
        if (!MERGED && needs_pairs && !ri[RI_BRUTE]) {  // clear this replica's cell counts for the next binning
            const int ncell = ri[RI_NX] * ri[RI_NY] * ri[RI_NZ];
            for (int c = t; c < ncell; c += gridDim.x * blockDim.x) cell_count[ri[RI_BASE] + c] = 0;
        }
        if (t == 0) {
            double* rr = rep + r * REP_STRIDE;
            rr[REP_OFF_A] = rr[REP_OFF_B];
            if (!MERGED) {
                unsigned long long* ru = repu + r * RU_STRIDE;
                if (ru[RU_REBUILD]) rr[REP_ELAPSED] = 0.0;
                ru[RU_DMAX2] = 0ull;
                ru[RU_FORCE_REBUILD] = 0ull;
            }
            if (r == 0) {
                ctr[C_STEP] = ctr[C_STEP_NEXT];
                ctr[C_HIST] = ctr[C_HIST_NEXT];
            }
        }
    }
}

#endif  // FP_HOST_ENGINE
}  // namespace fp
