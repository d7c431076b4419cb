// Serial host emulation of the kernels of rigid.cu, for checking the CuPy backend without a GPU.
//
// Each h_<kernel>_<f|d> takes the kernel's grid (gx, gy, bx) and exactly the kernel's arguments, and runs the
// same per-fiber bodies (fiber_integrate, fiber_list, fiber_forces) thread by thread; block reductions become
// serial sums and atomics plain updates. Built by tests/test_gpu_emulated.py with
//   nvcc -std=c++17 -Xcompiler -fPIC -shared -I src/fiberpipe/kernels tests/kernels/host_harness.cu -o libfiberpipe_host.so
// (nvcc only as the host compiler driver; nothing runs on a device).
#include <cmath>
#include <cstring>

#include "rigid.cu"

namespace fp {

template <typename T, bool MERGED, bool INERTIAL>
void h_integrate(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint, double* rep, unsigned long long* repu,
                 T* pos, T* pax, T* quat, T* vprev, T* qprev, const T* force, const T* torque, T* drift, double* shift, int* cell_count,
                 int* cell_slots, double* partial, double* records, unsigned long long* flags, int N, int every, int rec_cap, int ccap,
                 int total_cells, int brownian, int needs_pairs, int observe, const double* inertial_rows, T* omega, const int* perm,
                 const int* inv) {
    const long long step0 = ctr[C_STEP];
    const int nxt = MERGED ? (int)((step0 + 1) & 1) : 0;
    const int now = MERGED ? (int)(step0 & 1) : 0;
    for (int r = 0; r < gy; ++r) {
        const double* rp = rprm + r * RP_STRIDE;
        const int* ri = rint + r * RI_STRIDE;
        StepInfo info;
        info.step = step0;
        info.hist = ctr[C_HIST] != 0;
        info.observe = observe != 0;
        info.record = info.observe || (info.step % every) == 0;
        info.brownian = brownian != 0;
        info.needs_pairs = needs_pairs != 0;
        info.seed = (unsigned int)ri[RI_SEED];
        info.stream = (unsigned int)ri[RI_STREAM];
        info.off_new = advance_offset(rep[r * REP_STRIDE + REP_OFF_A], rp[RP_SHEAR], rp[RP_LX], rp[RP_LZ], prm[P_DT]);
        const bool cells = info.needs_pairs && !ri[RI_BRUTE];
        double sums[12] = {0};
        double dmax_all = 0.0;
        for (int t = 0; t < N; ++t) {  // threads in order; each on the fiber thread_fiber gives it
            double acc[12] = {0};
            double dmax2 = 0.0;
            V3<T> wr;
            bool turned = false;
            const FiberSlot f = thread_fiber(t, (long long)r * N, info.record, perm, inv);
            const long long g = (long long)r * N + f.slot;
            const int n = f.orig;
            const bool moved = INERTIAL ? fiber_integrate_inertial<T>(g, n, r, info, prm, rp, inertial_rows + r * IN_STRIDE, pos, pax, quat, vprev,
                                                                      omega, qprev, force, torque, drift, shift, acc, dmax2, wr, turned)
                                        : fiber_integrate<T>(g, n, r, info, prm, rp, pos, pax, quat, vprev, qprev, force, torque, drift, shift,
                                                             acc, dmax2, wr, turned);
            if (moved && cells)
                bin_fiber<T>(wr, f.slot, rp, ri, cell_count + (long long)nxt * total_cells, cell_slots + (long long)nxt * total_cells * ccap, ccap,
                             flags);
            if (turned) {
                flags[F_BAD] |= 4ull;
                if ((unsigned long long)(step0 + 1) < flags[F_BAD_STEP]) flags[F_BAD_STEP] = (unsigned long long)(step0 + 1);
            }
            for (int k = 0; k < 12; ++k) sums[k] += acc[k];
            dmax_all = fmax(dmax_all, dmax2);
        }
        if (!info.observe) {
            if (MERGED && cells) {
                const int ncell = ri[RI_NX] * ri[RI_NY] * ri[RI_NZ];
                for (int c = 0; c < ncell; ++c) cell_count[(long long)now * total_cells + ri[RI_BASE] + c] = 0;
            }
            unsigned long long* ru = repu + r * RU_STRIDE;
            if (info.needs_pairs) {
                unsigned long long bits;
                memcpy(&bits, &dmax_all, 8);
                at_max(ru + (nxt ? RU_DMAX2_B : RU_DMAX2), bits);
            }
            double* rr = rep + r * REP_STRIDE;
            rr[REP_OFF_B] = info.off_new;
            rr[REP_STRAIN] = rr[REP_STRAIN] + rp[RP_SHEAR] * prm[P_DT];
            if (MERGED) {
                if (info.needs_pairs) rr[REP_ELAPSED] = (ru[RU_REBUILD] ? 0.0 : rr[REP_ELAPSED]) + prm[P_DT];
                ru[now ? RU_DMAX2_B : RU_DMAX2] = 0ull;
                if (ru[RU_REBUILD]) ru[RU_FORCE_REBUILD] = 0ull;  // a forced rebuild has been done
            } else if (info.needs_pairs) {
                rr[REP_ELAPSED] = rr[REP_ELAPSED] + prm[P_DT];
            }
        }
        if (info.record) {
            const int slot = info.observe ? rec_cap : (int)((info.step / every) % rec_cap);
            double* out = records + ((long long)r * (rec_cap + 1) + slot) * R_STRIDE;
            for (int k = 0; k < 12; ++k) out[R_STRESSLET + k] = sums[k];
            out[R_STEP_I] = (double)info.step;
        }
    }
    if (!observe) {
        ctr[C_STEP_NEXT] = step0 + 1;
        ctr[C_HIST_NEXT] = 1;
    }
}

template <typename T>
void h_bin(int gx, int gy, int bx, const long long* ctr, const double* rprm, const int* rint, const T* pos, int* cell_count, int* cell_slots,
           unsigned long long* flags, int N, int ccap, int total_cells, int merged) {
    const long long b = merged ? (ctr[C_STEP] & 1) : 0;
    for (int r = 0; r < gy; ++r) {
        const int* ri = rint + r * RI_STRIDE;
        if (ri[RI_BRUTE]) continue;
        for (int n = 0; n < N; ++n)
            bin_fiber<T>(Store<T>::ld3(pos, (long long)r * N + n), n, rprm + r * RP_STRIDE, ri, cell_count + b * total_cells,
                         cell_slots + b * total_cells * ccap, ccap, flags);
    }
}

// Replica r's rebuild (replica_rebuilds on the drift maximum ru[dmax_slot], noted when `note`; then every row from
// the cells cc/cs): k_build_list's, and the merged step's (merged_rebuild) in k_forces or k_stiff_share.
template <typename T>
void h_rebuild(int r, bool note, int dmax_slot, long long* ctr, const double* prm, const double* rprm, const int* rint, const double* rep,
               unsigned long long* repu, const T* pos, const T* pax, T* drift, const int* cc, const int* cs, int* nbr, int* ncount,
               unsigned long long* flags, int N, int K, int ccap, int* nsplit, const int* perm, const int* inv) {
    const double* rp = rprm + r * RP_STRIDE;
    unsigned long long* ru = repu + r * RU_STRIDE;
    const bool rebuild = replica_rebuilds(prm, rp, rep + r * REP_STRIDE, ru, dmax_slot);
    if (note) note_rebuild(ctr, ru, rebuild);
    if (!rebuild) return;
    for (int n = 0; n < N; ++n)
        build_row<T>(n, N, (long long)r * N, prm, rp, rint + r * RI_STRIDE, rep[r * REP_STRIDE + REP_OFF_B], pos, pax, cc, cs, ccap, nbr, ncount,
                     K, perm, inv, nsplit, drift, flags);
}

// The merged step's rebuild of replica r: the drift maximum and the cells of the new state's parity.
template <typename T>
void h_merged_rebuild(int r, long long step, bool note, long long* ctr, const double* prm, const double* rprm, const int* rint, const double* rep,
                      unsigned long long* repu, const T* pos, const T* pax, T* drift, const int* cell_count, const int* cell_slots, int* nbr,
                      int* ncount, unsigned long long* flags, int N, int K, int ccap, int total_cells, int* nsplit, const int* perm,
                      const int* inv) {
    const int par = (int)(step & 1);
    h_rebuild<T>(r, note, par ? RU_DMAX2_B : RU_DMAX2, ctr, prm, rprm, rint, rep, repu, pos, pax, drift, cell_count + (long long)par * total_cells,
                 cell_slots + (long long)par * total_cells * ccap, nbr, ncount, flags, N, K, ccap, nsplit, perm, inv);
}

template <typename T>
void h_build_list(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint, const double* rep,
                  unsigned long long* repu, const T* pos, const T* pax, T* drift, const int* cell_count, const int* cell_slots, int* nbr, int* ncount,
                  unsigned long long* flags, int N, int K, int ccap, int* nsplit, const int* perm, const int* inv) {
    for (int r = 0; r < gy; ++r)
        h_rebuild<T>(r, true, RU_DMAX2, ctr, prm, rprm, rint, rep, repu, pos, pax, drift, cell_count, cell_slots, nbr, ncount, flags, N, K, ccap,
                     nsplit, perm, inv);
}

template <typename T, bool MERGED>
void h_stiff_share(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint, const double* rep,
                   unsigned long long* repu, const T* pos, const T* pax, T* drift, const int* cell_count, const int* cell_slots, int* nbr,
                   int* ncount, T* share, unsigned long long* flags, int N, int K, int ccap, int total_cells, int* nsplit, const int* perm,
                   const int* inv) {
    for (int r = 0; r < gy; ++r) {
        if (MERGED)
            h_merged_rebuild<T>(r, ctr[C_STEP_NEXT], true, ctr, prm, rprm, rint, rep, repu, pos, pax, drift, cell_count, cell_slots, nbr, ncount,
                                flags, N, K, ccap, total_cells, nsplit, perm, inv);
        const long long base = (long long)r * N;
        for (int n = 0; n < N; ++n)
            share[base + n] = fiber_share<T>(n, base, prm, rprm + r * RP_STRIDE, rep[r * REP_STRIDE + REP_OFF_B], pos, pax, nbr + (base + n) * K,
                                             ncount[base + n], nsplit[base + n]);
    }
}

template <typename T, bool MERGED>
void h_forces(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint, double* rep, unsigned long long* repu,
              const T* pos, const T* pax, const T* quat, T* force, T* torque, int* nbr, int* ncount, int* cell_count, const int* cell_slots, T* drift,
              double* partial, double* records, unsigned long long* flags, int N, int K, int every, int rec_cap, int ccap, int total_cells,
              int needs_pairs, int mode, const T* share, int* nsplit, const int* perm, const int* inv) {
    const long long step = ctr[C_STEP_NEXT];
    const bool observe = (mode & 2) != 0;
    const bool record = observe || (step % every) == 0;
    for (int r = 0; r < gy; ++r) {
        const double* rp = rprm + r * RP_STRIDE;
        const int* ri = rint + r * RI_STRIDE;
        const long long base = (long long)r * N;
        const bool split_integrator = prm[P_INTEGRATOR] == (double)INTEGRATOR_SPLIT;  // its rows: h_stiff_share
        if (MERGED && needs_pairs && !observe && !split_integrator)
            h_merged_rebuild<T>(r, step, (mode & 1) != 0, ctr, prm, rprm, rint, rep, repu, pos, pax, drift, cell_count, cell_slots, nbr, ncount,
                                flags, N, K, ccap, total_cells, nsplit, perm, inv);
        double sums[10] = {0};
        double min_all = INFINITY;
        for (int t = 0; t < N; ++t) {
            const int n = thread_fiber(t, base, record, perm, inv).slot;
            const long long g = base + n;
            double vir[10] = {0};
            double min_gap = INFINITY;
            const unsigned long long bad = fiber_forces<T>(n, base, record, needs_pairs != 0, prm, rp, rep[r * REP_STRIDE + REP_OFF_B], pos, pax,
                                                           quat, nbr + g * K, ncount[g], nsplit[g], force, torque, vir, min_gap,
                                                           split_integrator ? share : nullptr);
            if (bad && !observe) {
                flags[F_BAD] |= bad;
                if ((unsigned long long)step < flags[F_BAD_STEP]) flags[F_BAD_STEP] = (unsigned long long)step;
            }
            for (int k = 0; k < 10; ++k) sums[k] += vir[k];
            min_all = fmin(min_all, min_gap);
        }
        if (record) {
            const int slot = observe ? rec_cap : (int)((step / every) % rec_cap);
            double* out = records + ((long long)r * (rec_cap + 1) + slot) * R_STRIDE;
            for (int k = 0; k < 9; ++k) out[R_VIRIAL + k] = sums[k];
            out[R_CONTACTS] = sums[9];
            out[R_MINGAP] = min_all;
            out[R_STEP_F] = (double)step;
        }
        if (mode & 1) {
            if (!MERGED && needs_pairs && !ri[RI_BRUTE]) {
                const int ncell = ri[RI_NX] * ri[RI_NY] * ri[RI_NZ];
                for (int c = 0; c < ncell; ++c) cell_count[ri[RI_BASE] + c] = 0;
            }
            double* rr = rep + r * REP_STRIDE;
            rr[REP_OFF_A] = rr[REP_OFF_B];
            if (!MERGED) {
                unsigned long long* ru = repu + r * RU_STRIDE;
                if (ru[RU_REBUILD]) rr[REP_ELAPSED] = 0.0;
                ru[RU_DMAX2] = 0ull;
                ru[RU_FORCE_REBUILD] = 0ull;
            }
        }
    }
    if (mode & 1) {
        ctr[C_STEP] = ctr[C_STEP_NEXT];
        ctr[C_HIST] = ctr[C_HIST_NEXT];
    }
}

}  // namespace fp

#define FP_EXPORT_I(T, S, M, I, NAME)                                                                                                          \
    extern "C" void NAME(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint,   \
                                             double* rep, unsigned long long* repu, T* pos, T* pax, T* quat, T* vprev, T* qprev,             \
                                             const T* force, const T* torque, T* drift, double* shift, int* cell_count, int* cell_slots,     \
                                             double* partial, double* records, unsigned long long* flags, int N, int every, int rec_cap,     \
                                             int ccap, int total_cells, int brownian, int needs_pairs, int observe,                           \
                                             const double* inertial_rows, T* omega, const int* perm, const int* inv) {                       \
        fp::h_integrate<T, M, I>(gx, gy, bx, ctr, prm, rprm, rint, rep, repu, pos, pax, quat, vprev, qprev, force, torque, drift, shift,     \
                                 cell_count, cell_slots, partial, records, flags, N, every, rec_cap, ccap, total_cells, brownian, needs_pairs,\
                                 observe, inertial_rows, omega, perm, inv);                                                                  \
    }

#define FP_EXPORT_M(T, S, M, MS)                                                                                                                 \
    FP_EXPORT_I(T, S, M, false, h_k_integrate_##S##_##MS)                                                                                        \
    FP_EXPORT_I(T, S, M, true, h_k_integrate_##S##_##MS##_true)                                                                                  \
    extern "C" void h_k_forces_##S##_##MS(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint,      \
                                          double* rep, unsigned long long* repu, const T* pos, const T* pax, const T* quat, T* force,          \
                                          T* torque, int* nbr, int* ncount, int* cell_count, const int* cell_slots, T* drift, double* partial, \
                                          double* records, unsigned long long* flags, int N, int K, int every, int rec_cap, int ccap,          \
                                          int total_cells, int needs_pairs, int mode, const T* share, int* nsplit, const int* perm,           \
                                          const int* inv) {                                                                                    \
        fp::h_forces<T, M>(gx, gy, bx, ctr, prm, rprm, rint, rep, repu, pos, pax, quat, force, torque, nbr, ncount, cell_count, cell_slots,   \
                           drift, partial, records, flags, N, K, every, rec_cap, ccap, total_cells, needs_pairs, mode, share, nsplit, perm,   \
                           inv);                                                                                                               \
    }                                                                                                                                            \
    extern "C" void h_k_stiff_share_##S##_##MS(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint, \
                                               const double* rep, unsigned long long* repu, const T* pos, const T* pax, T* drift,              \
                                               const int* cell_count, const int* cell_slots, int* nbr, int* ncount, T* share,                  \
                                               unsigned long long* flags, int N, int K, int ccap, int total_cells, int* nsplit,                \
                                               const int* perm, const int* inv) {                                                              \
        fp::h_stiff_share<T, M>(gx, gy, bx, ctr, prm, rprm, rint, rep, repu, pos, pax, drift, cell_count, cell_slots, nbr, ncount, share,     \
                                flags, N, K, ccap, total_cells, nsplit, perm, inv);                                                            \
    }

#define FP_EXPORT(T, S)                                                                                                                          \
    FP_EXPORT_M(T, S, true, true)                                                                                                                \
    FP_EXPORT_M(T, S, false, false)                                                                                                              \
    extern "C" void h_k_bin_##S(int gx, int gy, int bx, const long long* ctr, const double* rprm, const int* rint, const T* pos,               \
                                int* cell_count, int* cell_slots, unsigned long long* flags, int N, int ccap, int total_cells, int merged) {   \
        fp::h_bin<T>(gx, gy, bx, ctr, rprm, rint, pos, cell_count, cell_slots, flags, N, ccap, total_cells, merged);                            \
    }                                                                                                                                            \
    extern "C" void h_k_build_list_##S(int gx, int gy, int bx, long long* ctr, const double* prm, const double* rprm, const int* rint,         \
                                       const double* rep, unsigned long long* repu, const T* pos, const T* pax, T* drift,                     \
                                       const int* cell_count, const int* cell_slots, int* nbr, int* ncount, unsigned long long* flags, int N, \
                                       int K, int ccap, int* nsplit, const int* perm, const int* inv) {                                        \
        fp::h_build_list<T>(gx, gy, bx, ctr, prm, rprm, rint, rep, repu, pos, pax, drift, cell_count, cell_slots, nbr, ncount, flags, N, K,   \
                            ccap, nsplit, perm, inv);                                                                                           \
    }                                                                                                                                            \
    extern "C" void h_k_cell_key_##S(int gx, int gy, int bx, const double* rprm, const int* rint, const T* pos, long long* key, int N,         \
                                     int total_cells) {                                                                                          \
        for (int r = 0; r < gy; ++r)                                                                                                             \
            for (int n = 0; n < N; ++n)                                                                                                          \
                key[(long long)r * N + n] = (long long)r * total_cells +                                                                         \
                                            fp::cell_id_in_replica<T>(fp::Store<T>::ld3(pos, (long long)r * N + n), rprm + r * fp::RP_STRIDE,    \
                                                                      rint + r * fp::RI_STRIDE);                                                 \
    }

FP_EXPORT(float, f)
FP_EXPORT(double, d)

extern "C" void h_contact_d(const double* s, const double* a, const double* b, double l, int P, double* out) {
    for (int k = 0; k < P; ++k) {
        const fp::V3<double> sv{s[3 * k], s[3 * k + 1], s[3 * k + 2]}, pa{a[3 * k], a[3 * k + 1], a[3 * k + 2]}, pb{b[3 * k], b[3 * k + 1], b[3 * k + 2]};
        const fp::Contact<double> c = fp::segment_contact<double>(sv, pa, pb, l);
        double* o = out + 9 * k;
        o[0] = c.u; o[1] = c.t; o[2] = c.g; o[3] = c.n.x; o[4] = c.n.y; o[5] = c.n.z; o[6] = c.d.x; o[7] = c.d.y; o[8] = c.d.z;
    }
}

extern "C" void h_philox(const unsigned int* c, unsigned int k0, unsigned int k1, int P, unsigned int* out) {
    for (int k = 0; k < P; ++k) {
        const fp::Words4 w = fp::philox4x32_10(c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3], k0, k1);
        out[4 * k] = w.w0; out[4 * k + 1] = w.w1; out[4 * k + 2] = w.w2; out[4 * k + 3] = w.w3;
    }
}
