// The CPU backend (backends/cpu_backend.py): the per-fibre bodies of rigid.cu (fibre_integrate, fibre_list,
// fibre_forces over physics.cuh and philox.cuh) compiled for the host with g++ -O3 -fopenmp, one evaluator for
// CPU and GPU. The GPU's launches, atomics and block reductions are replaced by a C++ step loop that advances
// many steps per call (all replicas in the same loop): OpenMP splits the fibres of all replicas over the cores,
// and every sum over fibres is done afterwards by one thread in fibre order, so results do not depend on the
// number of threads. Per step:
//
//   integrate  every fibre (parallel): rates from the cached forces, record terms, noise, AB2, wrap, drift;
//   bookkeep   one thread, per replica: the record's stresslet / <pp> sums, Lees-Edwards offset and strain, the
//              Verlet rebuild decision (VerletList.needs_rebuild) and, where it fired, the cell binning;
//   lists      the sorted rows of the replicas that rebuild (parallel; rows grow when they overflow);
//   forces     every fibre (parallel) from its row; then one thread sums the virial of record steps and
//              stops the loop at the first step with NaN, runaway overlap or an orientation jump.
//
// The state arrays belong to the caller (numpy arrays, 4-wide padded rows as on the GPU); forces, lists, cells
// and the pending half of a record (the virial of the current step, computed at the end of the previous one)
// live here. C interface at the end (fpe_*_d for float64, fpe_*_f for float32).
#include <math.h>

#include <algorithm>
#include <cstring>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

// the CUDA vocabulary the per-fibre bodies use, for the host
#define FP_HD inline __attribute__((always_inline))
struct alignas(16) float4 {
    float x, y, z, w;
};
struct alignas(16) double2 {
    double x, y;
};
inline float4 make_float4(float x, float y, float z, float w) { return float4{x, y, z, w}; }
inline double2 make_double2(double x, double y) { return double2{x, y}; }

#define FP_HOST_ENGINE
#include "rigid.cu"

namespace fp {

// per-replica doubles of the caller: Lees-Edwards offset, strain, time since the last Verlet build
enum EngineRep { E_OFF = 0, E_STRAIN, E_ELAPSED, E_STRIDE = 4 };
// what fpe_advance reports
enum Result { X_STEPS = 0, X_BAD, X_BAD_STEP, X_BUILDS, X_RECORDS, X_STRIDE = 8 };
constexpr int ACC = 12;  // record terms of fibre_integrate: stresslet bracket (6), pp (6)
constexpr int VIR = 11;  // record terms of fibre_forces: virial (9), active pairs, min gap

template <typename T> struct Engine {
    int R, N, every, brownian, needs_pairs;
    unsigned int seed;
    int total_cells;
    std::vector<double> prm, rprm;
    std::vector<int> rint;
    T *pos, *pax, *quat, *vprev, *qprev;  // caller's state, (R N, 4)
    double *shift, *rep;                  // (R N, 4) float64, (R, E_STRIDE)
    std::vector<T> force, torque, drift;
    std::vector<int> nbr, ncount, found, cell_count, cell_slots;
    int K, ccap;
    bool regrow;
    std::vector<double> acc, vir, dmax2, pending, off_next;
    std::vector<unsigned long long> bad;
    std::vector<char> rebuild;
    long long builds;

    const double* rp(int r) const { return rprm.data() + r * RP_STRIDE; }
    const int* ri(int r) const { return rint.data() + r * RI_STRIDE; }
    long long RN() const { return (long long)R * N; }

    // ---- cells and lists (one replica, called by one thread) --------------------------------------------------------
    void bin_replica(int r) {
        const int* rr = ri(r);
        if (rr[RI_BRUTE]) return;
        const int ncell = rr[RI_NX] * rr[RI_NY] * rr[RI_NZ];
        for (;;) {
            std::fill(cell_count.begin() + rr[RI_BASE], cell_count.begin() + rr[RI_BASE] + ncell, 0);
            unsigned long long flags[F_COUNT] = {0};
            for (int n = 0; n < N; ++n)
                bin_fibre<T>(Store<T>::ld3(pos, (long long)r * N + n), n, rp(r), rr, cell_count.data(), cell_slots.data(), ccap, flags);
            if (flags[F_CELL_NEED] <= (unsigned long long)ccap) return;
            grow_cells((int)flags[F_CELL_NEED]);
        }
    }

    void grow_cells(int need) {
        std::vector<int> old(cell_slots);
        const int old_cap = ccap;
        ccap = need * 3 / 2 + 16;
        cell_slots.assign((size_t)total_cells * ccap, 0);
        for (int c = 0; c < total_cells; ++c)
            for (int s = 0; s < std::min(cell_count[c], old_cap); ++s) cell_slots[(size_t)c * ccap + s] = old[(size_t)c * old_cap + s];
    }

    // the rows of fibres g in [0, RN) whose replica rebuilds (a shared loop inside a parallel region), grown and
    // redone until no row overflows
    void list_rows() {
        for (;;) {
#pragma omp for schedule(dynamic, 32)
            for (long long g = 0; g < RN(); ++g) {
                const int r = (int)(g / N), n = (int)(g - (long long)r * N);
                if (!rebuild[r]) continue;
                const long long base = (long long)r * N;
                found[g] = fibre_list<T>(n, N, base, prm.data(), rp(r), ri(r), rep[r * E_STRIDE + E_OFF], pos, pax, cell_count.data(),
                                         cell_slots.data(), ccap, nbr.data() + g * K, K);
                ncount[g] = found[g] < K ? found[g] : K;
                const V3<T> zero = v3<T>(T(0), T(0), T(0));
                Store<T>::st3(drift.data(), 2 * g, zero);
                Store<T>::st3(drift.data(), 2 * g + 1, zero);
            }
#pragma omp single
            {
                int need = 0;
                for (long long g = 0; g < RN(); ++g)
                    if (rebuild[g / N]) need = std::max(need, found[g]);
                regrow = need > K;
                if (regrow) {
                    K = (need * 5 / 4 / 8 + 1) * 8;
                    nbr.assign((size_t)RN() * K, 0);
                }
            }
            if (!regrow) return;
        }
    }

    // ---- forces of the current state --------------------------------------------------------------------------------
    // fibre g's forces and torques; its virial terms into vir[VIR g] when ``record``
    unsigned long long forces_of(long long g, bool record) {
        const int r = (int)(g / N), n = (int)(g - (long long)r * N);
        double* v = vir.data() + VIR * g;
        for (int k = 0; k < VIR - 1; ++k) v[k] = 0.0;
        v[VIR - 1] = INFINITY;
        return fibre_forces<T>(n, (long long)r * N, record, needs_pairs != 0, prm.data(), rp(r), rep[r * E_STRIDE + E_OFF], pos, pax, quat,
                               nbr.data() + g * K, ncount[g], force.data(), torque.data(), v, v[VIR - 1]);
    }

    // the virial half of a record row (R_VIRIAL, R_CONTACTS, R_MINGAP, R_STEP_F), summed in fibre order
    void virial_row(int r, long long step, double* row) const {
        double s[VIR - 1] = {0};
        double mn = INFINITY;
        for (int n = 0; n < N; ++n) {
            const double* v = vir.data() + VIR * ((long long)r * N + n);
            for (int k = 0; k < VIR - 1; ++k) s[k] += v[k];
            mn = fmin(mn, v[VIR - 1]);
        }
        for (int k = 0; k < 9; ++k) row[R_VIRIAL + k] = s[k];
        row[R_CONTACTS] = s[9];
        row[R_MINGAP] = mn;
        row[R_STEP_F] = (double)step;
    }

    // the stresslet half (R_STRESSLET, R_PP, R_STEP_I)
    void stresslet_row(int r, long long step, double* row) const {
        double s[ACC] = {0};
        for (int n = 0; n < N; ++n) {
            const double* a = acc.data() + ACC * ((long long)r * N + n);
            for (int k = 0; k < ACC; ++k) s[k] += a[k];
        }
        for (int k = 0; k < ACC; ++k) row[R_STRESSLET + k] = s[k];
        row[R_STEP_I] = (double)step;
    }

    StepInfo info(long long step, bool hist, bool observe, int r) const {
        StepInfo s;
        s.step = step;
        s.off_new = off_next[r];
        s.hist = hist;
        s.record = observe || step % every == 0;
        s.observe = observe;
        s.brownian = brownian != 0;
        s.needs_pairs = needs_pairs != 0;
        s.seed = seed;
        return s;
    }

    void next_offsets() {
        for (int r = 0; r < R; ++r) off_next[r] = advance_offset(rep[r * E_STRIDE + E_OFF], rp(r)[RP_SHEAR], rp(r)[RP_LX], rp(r)[RP_LZ], prm[P_DT]);
    }

    // Rebuild every list, compute the forces of the current state and the virial half of its record; returns the
    // blow-up bits (1 non-finite, 2 runaway overlap).
    unsigned long long reset(long long step) {
        for (int r = 0; r < R; ++r) {
            rebuild[r] = (char)needs_pairs;
            rep[r * E_STRIDE + E_ELAPSED] = 0.0;
            if (needs_pairs) bin_replica(r);
        }
        std::fill(drift.begin(), drift.end(), T(0));
        unsigned long long b = 0;
#pragma omp parallel reduction(| : b)
        {
            if (needs_pairs) list_rows();
#pragma omp for schedule(static)
            for (long long g = 0; g < RN(); ++g) b |= forces_of(g, true);
        }
        for (int r = 0; r < R; ++r) virial_row(r, step, pending.data() + (size_t)r * R_STRIDE);
        return b;
    }

    // The record row of the current state (the forces again, as the GPU's observe does), into out[R, R_STRIDE].
    void observe(long long step, bool hist, double* out) {
        next_offsets();
#pragma omp parallel for schedule(static)
        for (long long g = 0; g < RN(); ++g) {
            const int r = (int)(g / N), n = (int)(g - (long long)r * N);
            forces_of(g, true);
            double d2 = 0.0;
            bool turned = false;
            V3<T> wr;
            const StepInfo si = info(step, hist, true, r);
            fibre_integrate<T>(g, n, r, si, prm.data(), rp(r), pos, pax, quat, vprev, qprev, force.data(), torque.data(), drift.data(), shift,
                               acc.data() + ACC * g, d2, wr, turned);
        }
        for (int r = 0; r < R; ++r) {
            virial_row(r, step, out + (size_t)r * R_STRIDE);
            stresslet_row(r, step, out + (size_t)r * R_STRIDE);
        }
    }

    // Advance n_steps from ``step``; records of steps k % every == 0 into records[j, R, R_STRIDE]; stops after the
    // first step whose new state is bad (result[X_BAD] its bits, result[X_BAD_STEP] its step).
    void advance(long long step, bool hist, long long n_steps, double* records, long long max_records, long long* result) {
        next_offsets();
        long long done = 0, n_rec = 0;
        unsigned long long bad_bits = 0;
        bool any_rebuild = false, stop = false;
        const long long RNn = RN();
#pragma omp parallel
        {
            for (long long s = 0; s < n_steps; ++s) {
                const long long k = step + s;
                const bool record = k % every == 0;
                const bool h = hist || s > 0;
#pragma omp for schedule(static)
                for (long long g = 0; g < RNn; ++g) {
                    const int r = (int)(g / N), n = (int)(g - (long long)r * N);
                    double scratch[ACC];
                    double d2 = 0.0;
                    bool turned = false;
                    V3<T> wr;
                    const StepInfo si = info(k, h, false, r);
                    fibre_integrate<T>(g, n, r, si, prm.data(), rp(r), pos, pax, quat, vprev, qprev, force.data(), torque.data(), drift.data(),
                                       shift, record ? acc.data() + ACC * g : scratch, d2, wr, turned);
                    dmax2[g] = d2;
                    bad[g] = turned ? 4ull : 0ull;
                }
#pragma omp single
                {
                    any_rebuild = false;
                    for (int r = 0; r < R; ++r) {
                        if (record && n_rec < max_records) {
                            double* row = records + ((size_t)n_rec * R + r) * R_STRIDE;
                            std::memcpy(row, pending.data() + (size_t)r * R_STRIDE, sizeof(double) * R_STRIDE);
                            stresslet_row(r, k, row);
                        }
                        double* rr = rep + r * E_STRIDE;
                        rr[E_OFF] = off_next[r];
                        rr[E_STRAIN] = rr[E_STRAIN] + rp(r)[RP_SHEAR] * prm[P_DT];
                        rebuild[r] = 0;
                        if (needs_pairs) {
                            rr[E_ELAPSED] = rr[E_ELAPSED] + prm[P_DT];
                            double dm = 0.0;
                            for (int n = 0; n < N; ++n) dm = fmax(dm, dmax2[(size_t)r * N + n]);
                            if (rebuild_needed(dm, rp(r)[RP_SHEAR], rr[E_ELAPSED], prm[P_CONTACT_GAP], prm[P_SKIN])) {
                                rebuild[r] = 1;
                                any_rebuild = true;
                                rr[E_ELAPSED] = 0.0;
                                ++builds;
                                bin_replica(r);
                            }
                        }
                    }
                    if (record) ++n_rec;
                    next_offsets();
                }
                if (any_rebuild) list_rows();
                const bool record_next = (k + 1) % every == 0;
#pragma omp for schedule(static)
                for (long long g = 0; g < RNn; ++g) bad[g] |= forces_of(g, record_next);
#pragma omp single
                {
                    done = s + 1;
                    for (long long g = 0; g < RNn; ++g) bad_bits |= bad[g];
                    if (record_next)
                        for (int r = 0; r < R; ++r) virial_row(r, k + 1, pending.data() + (size_t)r * R_STRIDE);
                    if (bad_bits) stop = true;
                }
                if (stop) break;
            }
        }
        result[X_STEPS] = done;
        result[X_BAD] = (long long)bad_bits;
        result[X_BAD_STEP] = bad_bits ? step + done : -1;
        result[X_BUILDS] = builds;
        result[X_RECORDS] = n_rec;
    }
};

template <typename T>
Engine<T>* create(int R, int N, const double* prm, const double* rprm, const int* rint, int total_cells, int every, int brownian,
                  int needs_pairs, unsigned int seed, T* pos, T* pax, T* quat, T* vprev, T* qprev, double* shift, double* rep) {
    Engine<T>* e = new Engine<T>();
    e->R = R;
    e->N = N;
    e->every = every;
    e->brownian = brownian;
    e->needs_pairs = needs_pairs;
    e->seed = seed;
    e->total_cells = total_cells;
    e->prm.assign(prm, prm + P_COUNT);
    e->rprm.assign(rprm, rprm + (size_t)R * RP_STRIDE);
    e->rint.assign(rint, rint + (size_t)R * RI_STRIDE);
    e->pos = pos;
    e->pax = pax;
    e->quat = quat;
    e->vprev = vprev;
    e->qprev = qprev;
    e->shift = shift;
    e->rep = rep;
    const size_t RN = (size_t)R * N;
    e->force.assign(4 * RN, T(0));
    e->torque.assign(4 * RN, T(0));
    e->drift.assign(8 * RN, T(0));
    e->K = needs_pairs ? 32 : 1;
    e->nbr.assign(RN * e->K, 0);
    e->ncount.assign(RN, 0);
    e->found.assign(RN, 0);
    e->regrow = false;
    e->ccap = 16;
    e->cell_count.assign(total_cells, 0);
    e->cell_slots.assign((size_t)total_cells * e->ccap, 0);
    e->acc.assign(ACC * RN, 0.0);
    e->vir.assign(VIR * RN, 0.0);
    e->dmax2.assign(RN, 0.0);
    e->bad.assign(RN, 0ull);
    e->pending.assign((size_t)R * R_STRIDE, 0.0);
    e->off_next.assign(R, 0.0);
    e->rebuild.assign(R, 0);
    e->builds = 0;
    return e;
}

}  // namespace fp

#define FP_ENGINE_EXPORT(T, S)                                                                                                                 \
    extern "C" void* fpe_create_##S(int R, int N, const double* prm, const double* rprm, const int* rint, int total_cells, int every,          \
                                    int brownian, int needs_pairs, unsigned int seed, T* pos, T* pax, T* quat, T* vprev, T* qprev,           \
                                    double* shift, double* rep) {                                                                            \
        return fp::create<T>(R, N, prm, rprm, rint, total_cells, every, brownian, needs_pairs, seed, pos, pax, quat, vprev, qprev, shift, rep); \
    }                                                                                                                                          \
    extern "C" void fpe_destroy_##S(void* e) { delete static_cast<fp::Engine<T>*>(e); }                                                        \
    extern "C" unsigned long long fpe_reset_##S(void* e, long long step) { return static_cast<fp::Engine<T>*>(e)->reset(step); }             \
    extern "C" void fpe_observe_##S(void* e, long long step, int hist, double* out) {                                                         \
        static_cast<fp::Engine<T>*>(e)->observe(step, hist != 0, out);                                                                       \
    }                                                                                                                                          \
    extern "C" void fpe_advance_##S(void* e, long long step, int hist, long long n_steps, double* records, long long max_records,             \
                                    long long* result) {                                                                                      \
        static_cast<fp::Engine<T>*>(e)->advance(step, hist != 0, n_steps, records, max_records, result);                                     \
    }                                                                                                                                          \
    extern "C" void fpe_lists_##S(void* e, int* nbr, int* ncount, int cap) {                                                                  \
        const fp::Engine<T>* x = static_cast<fp::Engine<T>*>(e);                                                                              \
        for (long long g = 0; g < x->RN(); ++g) {                                                                                             \
            ncount[g] = x->ncount[g];                                                                                                         \
            for (int k = 0; k < std::min(cap, x->ncount[g]); ++k) nbr[g * cap + k] = x->nbr[g * x->K + k];                                  \
        }                                                                                                                                      \
    }

FP_ENGINE_EXPORT(double, d)
FP_ENGINE_EXPORT(float, f)

extern "C" int fpe_threads() {
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
}
