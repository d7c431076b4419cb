// The CPU backend (backends/cpu_backend.py): the per-fiber bodies of rigid.cu (fiber_integrate, fiber_list,
// fiber_forces over physics.cuh and philox.cuh) compiled for the host with g++ -O3 -fopenmp, one evaluator for
// CPU and GPU. The GPU's launches, atomics and block reductions are replaced by a C++ step loop that advances
// many steps per call (all replicas in the same loop). With at least as many replicas as threads each thread
// advances whole replicas; otherwise OpenMP splits the fibers of every phase over the threads, and every sum over
// fibers or pairs is done afterwards by one thread in fiber (pair) order, so results do not depend on the number
// of threads. A step k -> k+1:
//
//   integrate  every fiber: rates from its force, record terms, noise, AB2, wrap, drift (fiber_integrate; the
//              inertial model's exact velocity update instead of AB2 after fpe_inertial: fiber_integrate_inertial);
//   bookkeep   one thread a replica: stop at a bad state, offset and strain, the record row of step k (virial of
//              state k's pairs, stresslet sums of this integration), the Verlet rebuild decision
//              (VerletList.needs_rebuild) and, where it fired, the cell binning;
//   lists      the sorted rows of the replicas that rebuild (fiber_list; rows grow when they overflow), and the
//              half list of each pair once;
//   pairs      each listed pair once, by its i (pair_load);
//   gather     each fiber's force and torque in fiber_forces's order, fused with the next integration.
//
// The state arrays belong to the caller (numpy arrays, 4-wide padded rows as on the GPU); forces, lists, cells and
// the current pairs live here. C interface at the end (fpe_*_d for float64, fpe_*_f for float32).
#include <math.h>

#include <algorithm>
#include <cstring>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

// the CUDA vocabulary the per-fiber bodies use, for the host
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
constexpr int ACC = 12;  // record terms of fiber_integrate: stresslet bracket (6), pp (6)

// One replica's Verlet rows (full rows, sorted: fiber_list) and the half list derived from them: each pair is
// evaluated once, by its i, into ``pairs`` (the entries above n of row n, from start[n]); the entries below n
// point to their pair through ``lower``.
template <typename T> struct Lists {
    int K = 32;
    std::vector<int> nbr, count, found, split, start, lower;
    std::vector<PairLoad<T>> pairs;
    std::vector<PairStiff<T>> stiff;  // the split integrator's pair mobilities and stiffness fractions
    int n_pairs = 0;
};

// Where one replica stands inside an advance call
struct Progress {
    long long n_rec = 0, builds = 0, bad_step = -1;
    unsigned long long bad = 0;
    bool rebuild = false;
    double off_next = 0.0;  // the offset of the state after the next integration
};

template <typename T> struct Engine {
    int R, N, every, brownian, needs_pairs;
    int total_cells;
    std::vector<double> prm, rprm;
    std::vector<int> rint;
    T *pos, *pax, *quat, *vprev, *qprev;  // caller's state, (R N, 4)
    double *shift, *rep;                  // (R N, 4) float64, (R, E_STRIDE)
    std::vector<T> force, torque, drift;
    bool split;           // prm[P_INTEGRATOR]: contacts relaxed by their pair flows (relax_pair)
    std::vector<T> share;  // per fiber: max(1, sum of its pairs' stiffness fractions) (split only)
    std::vector<int> cell_count, cell_slots;
    int ccap;
    std::vector<double> acc, dmax2;
    std::vector<unsigned long long> bad_jump, bad_force;  // per fiber: orientation jump of the last integration;
                                                           // NaN (1) or runaway overlap (2) of the current forces
    std::vector<Lists<T>> lists;
    std::vector<Progress> prog;
    long long builds;
    // the inertial model (fpe_inertial_*): its coefficient rows (R, IN_STRIDE) and the caller's angular velocities
    std::vector<double> inertial_rows;
    T* omega = nullptr;

    const double* rp(int r) const { return rprm.data() + r * RP_STRIDE; }
    const int* ri(int r) const { return rint.data() + r * RI_STRIDE; }
    long long RN() const { return (long long)R * N; }
    double off(int r) const { return rep[r * E_STRIDE + E_OFF]; }

    // ---- phases of one step; [n0, n1) a range of the fibers of replica r ----------------------------------------------
    void integrate(int r, int n0, int n1, long long k, bool h, bool record) {
        StepInfo si;
        si.step = k;
        si.off_new = prog[r].off_next;
        si.hist = h;
        si.record = record;
        si.observe = false;
        si.brownian = brownian != 0;
        si.needs_pairs = needs_pairs != 0;
        si.seed = (unsigned int)ri(r)[RI_SEED];
        si.stream = (unsigned int)ri(r)[RI_STREAM];
        for (int n = n0; n < n1; ++n) {
            const long long g = (long long)r * N + n;
            double scratch[ACC];
            double d2 = 0.0;
            bool turned = false;
            V3<T> wr;
            double* a = record ? acc.data() + ACC * g : scratch;
            if (omega)
                fiber_integrate_inertial<T>(g, n, r, si, prm.data(), rp(r), inertial_rows.data() + (size_t)r * IN_STRIDE, pos, pax, quat, vprev,
                                            omega, qprev, force.data(), torque.data(), drift.data(), shift, a, d2, wr, turned);
            else
                fiber_integrate<T>(g, n, r, si, prm.data(), rp(r), pos, pax, quat, vprev, qprev, force.data(), torque.data(), drift.data(), shift,
                                   a, d2, wr, turned);
            dmax2[g] = d2;
            bad_jump[g] = turned ? 4ull : 0ull;
        }
    }

    // One thread a replica, after integrate(k): stop if state k's forces were bad; else the offset and strain of
    // state k+1, the record row of step k (the virial of state k's pairs, the stresslet sums of integrate(k)); stop
    // if an axis jumped; else the rebuild decision for state k+1 and its binning. Returns false to stop.
    bool bookkeep(int r, long long k, bool record, double* records, long long max_records) {
        Progress& pr = prog[r];
        if (unsigned long long b = any_bad(bad_force, r)) {
            pr.bad = b;
            pr.bad_step = k;
            return false;
        }
        double* rr = rep + r * E_STRIDE;
        rr[E_OFF] = pr.off_next;
        rr[E_STRAIN] = rr[E_STRAIN] + rp(r)[RP_SHEAR] * prm[P_DT];
        pr.off_next = advance_offset(rr[E_OFF], rp(r)[RP_SHEAR], rp(r)[RP_LX], rp(r)[RP_LZ], prm[P_DT]);
        if (record) {
            if (pr.n_rec < max_records) {
                double* row = records + ((size_t)pr.n_rec * R + r) * R_STRIDE;
                virial_row(r, k, row);
                stresslet_row(r, k, row);
            }
            ++pr.n_rec;
        }
        if (unsigned long long b = any_bad(bad_jump, r)) {
            pr.bad = b;
            pr.bad_step = k + 1;
            return false;
        }
        pr.rebuild = false;
        if (!needs_pairs) return true;
        rr[E_ELAPSED] = rr[E_ELAPSED] + prm[P_DT];
        double dm = 0.0;
        for (int n = 0; n < N; ++n) dm = fmax(dm, dmax2[(size_t)r * N + n]);
        if (rebuild_needed(dm, rp(r)[RP_SHEAR], rr[E_ELAPSED], prm[P_CONTACT_GAP], prm[P_SKIN])) {
            pr.rebuild = true;
            rr[E_ELAPSED] = 0.0;
            ++pr.builds;
            bin_replica(r);
        }
        return true;
    }

    unsigned long long any_bad(const std::vector<unsigned long long>& bits, int r) const {
        unsigned long long b = 0;
        for (int n = 0; n < N; ++n) b |= bits[(size_t)r * N + n];
        return b;
    }

    void bin_replica(int r) {
        const int* rr = ri(r);
        if (rr[RI_BRUTE]) return;
        const int ncell = rr[RI_NX] * rr[RI_NY] * rr[RI_NZ];
        for (;;) {
            std::fill(cell_count.begin() + rr[RI_BASE], cell_count.begin() + rr[RI_BASE] + ncell, 0);
            unsigned long long flags[F_COUNT] = {0};
            for (int n = 0; n < N; ++n)
                bin_fiber<T>(Store<T>::ld3(pos, (long long)r * N + n), n, rp(r), rr, cell_count.data(), cell_slots.data(), ccap, flags);
            if (flags[F_CELL_NEED] <= (unsigned long long)ccap) return;
            // more fibers in a cell than slots (cell_slots is shared by the replicas: binning runs on one thread)
            std::vector<int> old(cell_slots);
            const int old_cap = ccap;
            ccap = (int)flags[F_CELL_NEED] * 3 / 2 + 16;
            cell_slots.assign((size_t)total_cells * ccap, 0);
            for (int c = 0; c < total_cells; ++c)
                for (int s = 0; s < std::min(cell_count[c], old_cap); ++s) cell_slots[(size_t)c * ccap + s] = old[(size_t)c * old_cap + s];
        }
    }

    void list_rows(int r, int n0, int n1) {
        Lists<T>& L = lists[r];
        const long long base = (long long)r * N;
        for (int n = n0; n < n1; ++n) {
            L.found[n] = fiber_list<T>(n, N, base, prm.data(), rp(r), ri(r), off(r), pos, pax, cell_count.data(), cell_slots.data(), ccap,
                                       L.nbr.data() + (size_t)n * L.K, L.K);
            L.count[n] = std::min(L.found[n], L.K);
            const V3<T> zero = v3<T>(T(0), T(0), T(0));
            Store<T>::st3(drift.data(), 2 * (base + n), zero);
            Store<T>::st3(drift.data(), 2 * (base + n) + 1, zero);
        }
    }

    // after list_rows of all of replica r's fibers: false if a row overflowed (then the rows are larger: redo them);
    // else the half list
    bool finish_lists(int r) {
        Lists<T>& L = lists[r];
        const int need = *std::max_element(L.found.begin(), L.found.end());
        if (need > L.K) {
            L.K = (need * 5 / 4 / 8 + 1) * 8;
            L.nbr.assign((size_t)N * L.K, 0);
            L.lower.assign((size_t)N * L.K, 0);
            return false;
        }
        int total = 0;
        for (int n = 0; n < N; ++n) {
            const int* row = L.nbr.data() + (size_t)n * L.K;
            L.split[n] = (int)(std::upper_bound(row, row + L.count[n], n) - row);
            L.start[n] = total;
            total += L.count[n] - L.split[n];
        }
        L.n_pairs = needs_pairs ? total : 0;
        L.pairs.resize(std::max(total, 1));
        if (split) L.stiff.resize(std::max(total, 1));
        for (int n = 0; n < N; ++n) {
            const int* row = L.nbr.data() + (size_t)n * L.K;
            for (int k = 0; k < L.split[n]; ++k) {
                const int m = row[k];
                const int* up = L.nbr.data() + (size_t)m * L.K;
                const int at = (int)(std::lower_bound(up + L.split[m], up + L.count[m], n) - up);
                L.lower[(size_t)n * L.K + k] = L.start[m] + at - L.split[m];
            }
        }
        return true;
    }

    // each pair once, by its i (RigidModel.interactions), in pair order (i, then j); bit 2 for runaway overlap
    void pairs_of(int r, int n0, int n1) {
        Lists<T>& L = lists[r];
        const PairLaw<T> law = pair_law<T>(prm.data(), rp(r), off(r));
        const T limit = -(T)prm[P_MAX_OVERLAP];
        for (int n = n0; n < n1; ++n) {
            const long long g = (long long)r * N + n;
            const V3<T> xn = Store<T>::ld3(pos, g), pn = Store<T>::ld3(pax, g);
            const int* row = L.nbr.data() + (size_t)n * L.K;
            bad_force[g] = 0ull;
            for (int k = L.split[n]; k < L.count[n]; ++k) {
                const long long gm = (long long)r * N + row[k];
                const PairLoad<T> pl = pair_load<T>(xn, pn, Store<T>::ld3(pos, gm), Store<T>::ld3(pax, gm), law);
                L.pairs[L.start[n] + k - L.split[n]] = pl;
                if (split) L.stiff[L.start[n] + k - L.split[n]] = pair_stiffness<T>(pl, pn, Store<T>::ld3(pax, gm), prm.data());
                if (pl.h < limit) bad_force[g] |= 2ull;
            }
        }
    }

    // split integrator, after pairs_of: each fiber's share of its stiff pairs (w summed in gather's order, that of
    // the NumPy bincount), then each pair's force at the shared mobility (relax_pair)
    void share_of(int r, int n0, int n1) {
        const Lists<T>& L = lists[r];
        for (int n = n0; n < n1; ++n) {
            T w = T(0);
            for (int k = L.split[n]; k < L.count[n]; ++k) w = w + L.stiff[L.start[n] + k - L.split[n]].w;
            for (int k = 0; k < L.split[n]; ++k) w = w + L.stiff[L.lower[(size_t)n * L.K + k]].w;
            share[(size_t)r * N + n] = stiff_share<T>(w);
        }
    }

    void relax_of(int r, int n0, int n1) {
        Lists<T>& L = lists[r];
        for (int n = n0; n < n1; ++n) {
            const long long g = (long long)r * N + n;
            const V3<T> pn = Store<T>::ld3(pax, g);
            const int* row = L.nbr.data() + (size_t)n * L.K;
            for (int k = L.split[n]; k < L.count[n]; ++k) {
                const long long gm = (long long)r * N + row[k];
                const int at = L.start[n] + k - L.split[n];
                relax_pair<T>(L.pairs[at], L.stiff[at], pn, Store<T>::ld3(pax, gm), share[g], share[gm], prm.data());
            }
        }
    }

    // force and torque of each fiber in fiber_forces's order (its pairs above n, then below); bit 1 for NaN
    void gather(int r, int n0, int n1) {
        const Lists<T>& L = lists[r];
        const T tf = (T)prm[P_TORQUE_FACTOR];
        for (int n = n0; n < n1; ++n) {
            const long long g = (long long)r * N + n;
            V3<T> F = v3<T>(T(0), T(0), T(0)), Tq = F;
            if (needs_pairs) {
                for (int k = L.split[n]; k < L.count[n]; ++k) {
                    const PairLoad<T>& pl = L.pairs[L.start[n] + k - L.split[n]];
                    F = add(F, pl.Fi);
                    Tq = add(Tq, pl.Ti);
                }
                for (int k = 0; k < L.split[n]; ++k) {
                    const PairLoad<T>& pl = L.pairs[L.lower[(size_t)n * L.K + k]];
                    F = add(F, neg(pl.Fi));
                    Tq = add(Tq, pl.Tj);
                }
            }
            const V3<T> x = Store<T>::ld3(pos, g);
            const Q4<T> qq = Store<T>::ld4(quat, g);
            const bool finite = f_isfinite(x.x) && f_isfinite(x.y) && f_isfinite(x.z) && f_isfinite(qq.w) && f_isfinite(qq.x) &&
                                f_isfinite(qq.y) && f_isfinite(qq.z);
            bad_force[g] = (needs_pairs ? bad_force[g] : 0ull) | (finite ? 0ull : 1ull);
            Store<T>::st3(force.data(), g, F);
            Store<T>::st3(torque.data(), g, scale(tf, Tq));
        }
    }

    // the virial half of a record row (R_VIRIAL, R_CONTACTS, R_MINGAP, R_STEP_F) from the current pairs, summed in
    // pair order as stress.pair_virial does
    void virial_row(int r, long long step, double* row) const {
        double v[10] = {0};
        double mn = INFINITY;
        const Lists<T>& L = lists[r];
        for (int p = 0; p < L.n_pairs; ++p) pair_virial(L.pairs[p], v, mn);
        for (int k = 0; k < 9; ++k) row[R_VIRIAL + k] = v[k];
        row[R_CONTACTS] = v[9];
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

    // ---- one replica on one thread: a whole call without synchronisation ---------------------------------------------
    // A step is integrate(k), bookkeep(k), [lists], the pairs and forces of state k+1; state k's forces are there
    // when a call starts (reset, or the previous call).
    void forces_serial(int r) {
        if (needs_pairs) pairs_of(r, 0, N);
        if (needs_pairs && split) {
            share_of(r, 0, N);
            relax_of(r, 0, N);
        }
        gather(r, 0, N);
    }

    void lists_serial(int r) {
        do list_rows(r, 0, N);
        while (!finish_lists(r));
    }

    void finish(int r, long long k_end) {
        Progress& pr = prog[r];
        if (pr.bad) return;
        if (unsigned long long b = any_bad(bad_force, r)) {
            pr.bad = b;
            pr.bad_step = k_end;
        }
    }

    void advance_replica(int r, long long step, bool hist, long long n_steps, double* records, long long max_records) {
        for (long long s = 0; s < n_steps; ++s) {
            const long long k = step + s;
            integrate(r, 0, N, k, hist || s > 0, k % every == 0);
            bool go;
#pragma omp critical(fp_cells)  // the cell buffer (and its capacity) is shared by the replicas
            {
                go = bookkeep(r, k, k % every == 0, records, max_records);
                if (go && prog[r].rebuild) lists_serial(r);
            }
            if (!go) return;
            forces_serial(r);
        }
        finish(r, step + n_steps);
    }

    // ---- all replicas, fibers shared by the threads (fewer replicas than threads): 3 barriers a step -----------------
    void advance_shared(long long step, bool hist, long long n_steps, double* records, long long max_records) {
        const long long RNn = RN();
        bool any_rebuild = false, regrow = false, stop = false;
#pragma omp parallel
        {
#pragma omp for schedule(static)
            for (long long g = 0; g < RNn; ++g) integrate((int)(g / N), (int)(g % N), (int)(g % N) + 1, step, hist, step % every == 0);
            for (long long s = 0; s < n_steps; ++s) {
                const long long k = step + s;
#pragma omp single
                {
                    any_rebuild = false;
                    for (int r = 0; r < R; ++r) {
                        if (!bookkeep(r, k, k % every == 0, records, max_records)) stop = true;
                        any_rebuild = any_rebuild || prog[r].rebuild;
                    }
                    any_rebuild = any_rebuild && !stop;
                }
                if (stop) break;
                while (any_rebuild) {
#pragma omp for schedule(dynamic, 32)
                    for (long long g = 0; g < RNn; ++g)
                        if (prog[g / N].rebuild) list_rows((int)(g / N), (int)(g % N), (int)(g % N) + 1);
#pragma omp single
                    {
                        regrow = false;
                        for (int r = 0; r < R; ++r)
                            if (prog[r].rebuild && !finish_lists(r)) regrow = true;
                    }
                    if (!regrow) break;
                }
                if (needs_pairs) {
#pragma omp for schedule(static)
                    for (long long g = 0; g < RNn; ++g) pairs_of((int)(g / N), (int)(g % N), (int)(g % N) + 1);
                }
                if (needs_pairs && split) {
#pragma omp for schedule(static)
                    for (long long g = 0; g < RNn; ++g) share_of((int)(g / N), (int)(g % N), (int)(g % N) + 1);
#pragma omp for schedule(static)
                    for (long long g = 0; g < RNn; ++g) relax_of((int)(g / N), (int)(g % N), (int)(g % N) + 1);
                }
                const bool more = s + 1 < n_steps;
#pragma omp for schedule(static)
                for (long long g = 0; g < RNn; ++g) {  // a fiber's force is all its next integration needs
                    const int r = (int)(g / N), n = (int)(g % N);
                    gather(r, n, n + 1);
                    if (more) integrate(r, n, n + 1, k + 1, true, (k + 1) % every == 0);
                }
            }
        }
        if (!stop)
            for (int r = 0; r < R; ++r) finish(r, step + n_steps);
    }

    // Advance n_steps from ``step``; records of steps k % every == 0 into records[j, R, R_STRIDE]; a replica stops
    // at its first bad state (result[X_BAD] the bits, result[X_BAD_STEP] the first bad step, the arrays then hold
    // anything: the caller replays).
    void advance(long long step, bool hist, long long n_steps, double* records, long long max_records, long long* result) {
        for (int r = 0; r < R; ++r) {
            Progress& pr = prog[r];
            pr.n_rec = pr.builds = 0;
            pr.bad = 0;
            pr.bad_step = -1;
            pr.off_next = advance_offset(off(r), rp(r)[RP_SHEAR], rp(r)[RP_LX], rp(r)[RP_LZ], prm[P_DT]);
        }
#ifdef _OPENMP
        const bool by_replica = R >= omp_get_max_threads() && R > 1;
#else
        const bool by_replica = false;
#endif
        if (n_steps <= 0) {
        } else if (by_replica) {
#pragma omp parallel for schedule(dynamic, 1)
            for (int r = 0; r < R; ++r) advance_replica(r, step, hist, n_steps, records, max_records);
        } else {
            advance_shared(step, hist, n_steps, records, max_records);
        }
        unsigned long long bits = 0;
        long long first_bad = -1, done = step + n_steps, n_rec = 0;
        for (int r = 0; r < R; ++r) {
            const Progress& pr = prog[r];
            bits |= pr.bad;
            builds += pr.builds;
            if (pr.bad && (first_bad < 0 || pr.bad_step < first_bad)) first_bad = pr.bad_step;
            done = std::min(done, pr.bad ? pr.bad_step : step + n_steps);
            n_rec = std::max(n_rec, pr.n_rec);
        }
        result[X_STEPS] = done - step;
        result[X_BAD] = (long long)bits;
        result[X_BAD_STEP] = first_bad;
        result[X_BUILDS] = builds;
        result[X_RECORDS] = n_rec;
    }

    // Rebuild every list and compute the forces of the current state; returns the blow-up bits (1 non-finite,
    // 2 runaway overlap).
    unsigned long long reset() {
        std::fill(drift.begin(), drift.end(), T(0));
        unsigned long long bits = 0;
        for (int r = 0; r < R; ++r) {
            rep[r * E_STRIDE + E_ELAPSED] = 0.0;
            if (needs_pairs) {
                bin_replica(r);
                lists_serial(r);
            }
            forces_serial(r);
            bits |= any_bad(bad_force, r);
        }
        return bits;
    }

    // The record row of the current state into out[R, R_STRIDE]: its pairs' virial, the stresslet sums of its rates
    void observe(long long step, bool hist, double* out) {
        for (int r = 0; r < R; ++r) {
            virial_row(r, step, out + (size_t)r * R_STRIDE);
            StepInfo si;
            si.step = step;
            si.off_new = off(r);
            si.hist = hist;
            si.record = si.observe = true;
            si.brownian = brownian != 0;
            si.needs_pairs = needs_pairs != 0;
            si.seed = (unsigned int)ri(r)[RI_SEED];
        si.stream = (unsigned int)ri(r)[RI_STREAM];
            for (int n = 0; n < N; ++n) {
                const long long g = (long long)r * N + n;
                double d2 = 0.0;
                bool turned = false;
                V3<T> wr;
                fiber_integrate<T>(g, n, r, si, prm.data(), rp(r), pos, pax, quat, vprev, qprev, force.data(), torque.data(), drift.data(),
                                   shift, acc.data() + ACC * g, d2, wr, turned);
            }
            stresslet_row(r, step, out + (size_t)r * R_STRIDE);
        }
    }
};

template <typename T>
Engine<T>* create(int R, int N, const double* prm, const double* rprm, const int* rint, int total_cells, int every, int brownian,
                  int needs_pairs, T* pos, T* pax, T* quat, T* vprev, T* qprev, double* shift, double* rep) {
    Engine<T>* e = new Engine<T>();
    e->R = R;
    e->N = N;
    e->every = every;
    e->brownian = brownian;
    e->needs_pairs = needs_pairs;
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
    e->split = prm[P_INTEGRATOR] == (double)INTEGRATOR_SPLIT;
    e->share.assign(RN, T(1));
    e->torque.assign(4 * RN, T(0));
    e->drift.assign(8 * RN, T(0));
    e->ccap = 16;
    e->cell_count.assign(total_cells, 0);
    e->cell_slots.assign((size_t)total_cells * e->ccap, 0);
    e->acc.assign(ACC * RN, 0.0);
    e->dmax2.assign(RN, 0.0);
    e->bad_jump.assign(RN, 0ull);
    e->bad_force.assign(RN, 0ull);
    e->lists.resize(R);
    for (Lists<T>& L : e->lists) {
        L.K = needs_pairs ? 32 : 1;
        L.nbr.assign((size_t)N * L.K, 0);
        for (std::vector<int>* v : {&L.count, &L.found, &L.split, &L.start}) v->assign(N, 0);
        L.lower.assign((size_t)N * L.K, 0);
        L.pairs.resize(1);
    }
    e->prog.resize(R);
    e->builds = 0;
    return e;
}

}  // namespace fp

#define FP_ENGINE_EXPORT(T, S)                                                                                                                 \
    extern "C" void* fpe_create_##S(int R, int N, const double* prm, const double* rprm, const int* rint, int total_cells, int every,          \
                                    int brownian, int needs_pairs, T* pos, T* pax, T* quat, T* vprev, T* qprev,                              \
                                    double* shift, double* rep) {                                                                            \
        return fp::create<T>(R, N, prm, rprm, rint, total_cells, every, brownian, needs_pairs, pos, pax, quat, vprev, qprev, shift, rep);       \
    }                                                                                                                                          \
    extern "C" void fpe_destroy_##S(void* e) { delete static_cast<fp::Engine<T>*>(e); }                                                        \
    extern "C" unsigned long long fpe_reset_##S(void* e) { return static_cast<fp::Engine<T>*>(e)->reset(); }                                 \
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
            const fp::Lists<T>& L = x->lists[g / x->N];                                                                                       \
            const int n = (int)(g % x->N);                                                                                                    \
            ncount[g] = L.count[n];                                                                                                           \
            for (int k = 0; k < std::min(cap, L.count[n]); ++k) nbr[g * cap + k] = L.nbr[(size_t)n * L.K + k];                              \
        }                                                                                                                                      \
    }

FP_ENGINE_EXPORT(double, d)
FP_ENGINE_EXPORT(float, f)

// Switch an engine to the inertial model (appendix A): rows (R, IN_STRIDE) of inertial.cuh's coefficients (copied) and
// the caller's angular velocities omega (R N, 4), advanced in place with the translational ones in vprev.
#define FP_INERTIAL_EXPORT(T, S)                                                                                                               \
    extern "C" void fpe_inertial_##S(void* e, const double* rows, T* omega) {                                                               \
        fp::Engine<T>* x = static_cast<fp::Engine<T>*>(e);                                                                                    \
        x->inertial_rows.assign(rows, rows + (size_t)x->R * fp::IN_STRIDE);                                                                    \
        x->omega = omega;                                                                                                                      \
    }

FP_INERTIAL_EXPORT(double, d)
FP_INERTIAL_EXPORT(float, f)

extern "C" int fpe_threads() {
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
}
