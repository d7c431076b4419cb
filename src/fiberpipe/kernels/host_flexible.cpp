// The CPU engine of the linked-fiber model (backends/cpu_flexible.py): the per-segment bodies of flexible.cu (over
// physics.cuh), the step's pieces of flexible_step.cuh and the friction solve of friction.cuh, compiled for the host
// with g++ and driven by a C++ step loop that advances many steps per call, in the NumPy backend's operation order:
//
//   list      Verlet pairs of segments with a centre-line gap below contact_gap + skin (engine/neighbours.py's
//             VerletList: the same pairs, sorted by (i, j), and its end-point drift rebuild rule), from an
//             LE-aware cell list;
//   evaluate  FlexibleModel.evaluate (engine/flexible.py): k_frames, k_pairs + k_gather (np.bincount's order),
//             k_joints, k_rates; static friction (friction.cuh: engine/friction.py's joint rule, FrictionSystem,
//             Coulomb passes with one break per connected group); k_joint_solve; the final velocities; the virials
//             (in flexible_step.cuh's 64 fixed chunks, as the device step sums them);
//   step      NumpyFlexibleBackend._step (flexible_step.cuh fiber_step): AB2 of centres of mass (mean segment
//             velocity) and quaternions, Lees-Edwards offset and wrap (history shifted on a z re-entry), regrowth,
//             the protocol's box change (targets from Python), the rebuild decision, the next evaluation, the NaN /
//             overlap check;
//   record    the series record of every step k % every == 0, before its step, into a row of raw sums
//             (flexible_step.cuh record_row: NumpyFlexibleBackend._record's virial, stresslet bracket, p p, E_elas;
//             cpu_flexible.py makes the stresses, S and <E_elas> from them, with the NumPy backend's formulas).
//
// The device step (flexible_step.cu) runs the same code in the same order, so the two agree bit for bit. The
// replicas are independent (one OpenMP thread a replica, no shared writes), so the bits do not depend on the
// number of threads. The state and the current evaluation live in the caller's numpy arrays; the lists and their
// drift live in the engine handle; the record rows go to a caller's buffer, one row a replica and record step.
#include <math.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#define FP_HD inline __attribute__((always_inline))
#define FP_HOST_EMULATION
#include "flexible.cu"

#include "flexible_step.cuh"
#include "friction.cuh"

namespace fpf {
// ---- per-replica engine state -----------------------------------------------------------------------------------
constexpr int THREAD_MIN_SEGMENTS = 2000;  // a lone replica this large splits its fibers over the threads

struct Work {
    int threads = 1;  // threads that share this replica's per-fiber work (1 when replicas run side by side)
    // Verlet list (VerletList): pairs sorted by (i, j), end-point drift since the build
    std::vector<long long> li, lj;
    std::vector<R8> drift;  // (M, 2, 3)
    R8 elapsed = 0.0, shear = 0.0;
    bool built = false;
    long long builds = 0;
    // the listed non-adjacent pairs and their incidences per segment in np.bincount's order (k_gather)
    std::vector<long long> pi, pj, ptr, entry;
    // cell list scratch: the segments of cell c are cell_items[cell_start[c] .. cell_start[c + 1]), ascending
    std::vector<long long> cell_start, cell_items, cell_of;
    std::vector<R8> wrapped;
    // evaluation scratch
    std::vector<R8> frame, p, pairs, tn, a, b, u0, w0, a1, b1, tf, dinv, ybuf, Xtmp;
    std::vector<R8> parts = std::vector<R8>(PART_STRIDE * SUM_CHUNKS);  // the chunks of the fixed-order reductions
    // static friction (friction.cuh) over storage grown on demand
    FrictionWork fr{};
    std::vector<R8> fr_real, fr_dense;
    std::vector<long long> fr_int;
    // record scratch: per-segment terms, per-fiber elastic energies
    std::vector<R8> terms, energy;
};

// FrictionWork capacities of at least (contacts, blocks, dense) for M segments: the contact and block storage carved
// anew where it grows (its content is remade by friction_setup), the dense matrices placed anew
void size_friction(Work& W, long long M, long long contacts, long long blocks, long long dense) {
    FrictionWork& S = W.fr;
    if (!S.k || contacts > S.contact_cap || blocks > S.block_cap) {
        S.contact_cap = std::max(contacts, S.contact_cap), S.block_cap = std::max(blocks, S.block_cap);
        long long sizes[2];
        carve_friction(S, M, nullptr, nullptr, sizes);
        W.fr_real.resize(sizes[0]);
        W.fr_int.resize(sizes[1]);
        carve_friction(S, M, W.fr_real.data(), W.fr_int.data(), sizes);
    }
    S.dense_cap = std::max(dense, S.dense_cap);
    W.fr_dense.resize(3 * S.dense_cap);
    place_dense(S, W.fr_dense.data());
}

// body(first, count) over [0, n) in one chunk a thread (W.threads chunks; one call when 1): the per-fiber and
// per-pair bodies write disjoint items, so the result does not depend on the split.
template <class Body> void over_range(const Work& W, long long n, Body body) {
    if (W.threads <= 1 || n < 2 * W.threads) {
        body(0LL, n);
        return;
    }
    const int T = W.threads;
#pragma omp parallel for num_threads(T) schedule(static)
    for (int t = 0; t < T; ++t) {
        const long long a = n * t / T, b = n * (t + 1) / T;
        if (b > a) body(a, b - a);
    }
}

// ---- Verlet list -------------------------------------------------------------------------------------------------
// VerletList.build: pairs with a centre-line gap below contact_gap + skin, candidates from cells of side >= 2 l +
// contact_gap + skin on the wrapped centres; across a z face the x cells are those of x -+ offset (Lees-Edwards).
void build_list(const Params& P, Work& W, const Rep& R) {
    const int M = P.M;
    const R8 off = *R.off;
    W.li.clear();
    W.lj.clear();
    W.wrapped.resize(3 * (size_t)M);
    for (int n = 0; n < M; ++n) st(W.wrapped.data(), n, fp::minimum_image(ld(R.pos, n), R.box[0], R.box[1], R.box[2], off));
    const CellGrid grid = cell_grid(P, R.box, std::numeric_limits<long long>::max());
    W.cell_start.assign(grid.count() + 1, 0);
    W.cell_of.resize(M);
    for (int n = 0; n < M; ++n) ++W.cell_start[(W.cell_of[n] = grid.index(&W.wrapped[3 * (size_t)n])) + 1];
    for (long long c = 0; c < grid.count(); ++c) W.cell_start[c + 1] += W.cell_start[c];
    W.cell_items.resize(M);
    {
        std::vector<long long> fill(W.cell_start.begin(), W.cell_start.end() - 1);
        for (int n = 0; n < M; ++n) W.cell_items[fill[W.cell_of[n]]++] = n;  // ascending in each cell
    }
    std::vector<long long> found;
    long long cells[NEIGHBOUR_CELLS];
    for (int i = 0; i < M; ++i) {
        found.clear();
        const int nc = grid.neighbours(&W.wrapped[3 * (size_t)i], off, cells);
        if (nc < 0)
            for (long long j = i + 1; j < M; ++j) found.push_back(j);
        for (int m = 0; m < nc; ++m) {
            const auto first = W.cell_items.begin() + W.cell_start[cells[m]], last = W.cell_items.begin() + W.cell_start[cells[m] + 1];
            found.insert(found.end(), std::upper_bound(first, last, (long long)i), last);  // the partners j > i
        }
        std::sort(found.begin(), found.end());
        for (long long j : found)
            if (listed_pair(P, W.wrapped.data(), W.p.data(), i, j, R.box, off)) {
                W.li.push_back(i);
                W.lj.push_back(j);
            }
    }
    // the non-adjacent pairs and their incidence lists (np.bincount over concatenate([i, j]))
    W.pi.clear();
    W.pj.clear();
    for (size_t k = 0; k < W.li.size(); ++k)
        if (!adjacent(P, W.li[k], W.lj[k])) {
            W.pi.push_back(W.li[k]);
            W.pj.push_back(W.lj[k]);
        }
    const long long np_ = (long long)W.pi.size();
    W.ptr.assign(M + 1, 0);
    for (long long k = 0; k < np_; ++k) ++W.ptr[W.pi[k] + 1], ++W.ptr[W.pj[k] + 1];
    for (int n = 0; n < M; ++n) W.ptr[n + 1] += W.ptr[n];
    W.entry.resize(2 * np_);
    std::vector<long long> fill(W.ptr.begin(), W.ptr.end() - 1);
    for (long long k = 0; k < np_; ++k) W.entry[fill[W.pi[k]]++] = k;
    for (long long k = 0; k < np_; ++k) W.entry[fill[W.pj[k]]++] = np_ + k;
    W.drift.assign(6 * (size_t)M, 0.0);
    W.elapsed = 0.0;
    W.built = true;
    ++W.builds;
}

// VerletList.needs_rebuild
bool needs_rebuild(const Params& P, const Work& W, R8 shear) {
    if (!W.built) return true;
    const R8 m = max_drift2(W.drift.data(), 0, (long long)W.drift.size() / 3);
    return rebuild_due(P, W.drift.empty() ? 0.0 : sqrt(m), shear, W.elapsed);
}

// ---- one evaluation (FlexibleModel.evaluate) ------------------------------------------------------------------------
// ``frames_ready``: W.frame and W.p already hold the frames of R.q (the step computed them).
void evaluate(const Params& P, Work& W, const Rep& R, R8 shear, bool frames_ready) {
    const int M = P.M, N = P.N, F = P.F, J = P.J;
    const R8 Lx = R.box[0], Ly = R.box[1], Lz = R.box[2], off = *R.off;
    if (!frames_ready)
        over_range(W, F, [&](long long f0, long long nf) { k_frames(nf * N, R.q + 4 * f0 * N, W.frame.data() + 9 * f0 * N, W.p.data() + 3 * f0 * N); });
    const long long np_ = (long long)W.pi.size();
    if (!np_) {  // else k_gather writes every segment
        std::memset(R.fn, 0, sizeof(R8) * 3 * M);
        std::fill(W.tn.begin(), W.tn.end(), 0.0);
    }
    const R8* rec = nullptr;
    if (np_) {
        W.pairs.resize((size_t)PAIR_STRIDE * np_);
        over_range(W, np_, [&](long long k0, long long nk) {
            k_pairs(nk, W.pi.data() + k0, W.pj.data() + k0, R.pos, W.p.data(), Lx, Ly, Lz, off, P.l, P.f_rep, P.a_rep, P.f_att, P.a_att,
                    P.h_min, P.h_nor, W.pairs.data() + PAIR_STRIDE * k0);
        });
        over_range(W, F, [&](long long f0, long long nf) {
            const long long s0 = f0 * N;
            k_gather(nf * N, np_, W.ptr.data() + s0, W.entry.data(), W.pairs.data(), R.fn + 3 * s0, W.tn.data() + 3 * s0);
        });
        rec = W.pairs.data();
    }
    for (int c = 0; c < SUM_CHUNKS; ++c) pair_summary_chunk(P, rec, np_, c, W.parts.data() + PART_STRIDE * c);
    pair_summary_combine(W.parts.data(), W.pi.data(), W.pj.data(), R.vir, R.info);
    over_range(W, F, [&](long long f0, long long nf) {
        const long long s0 = f0 * N, j0 = f0 * J;
        k_joints(nf, N, W.frame.data() + 9 * s0, P.r_eq, P.k_b, P.k_t, R.Y + 3 * j0, R.theta + j0, R.phi + j0);
        k_rates(nf * N, N, R.pos + 3 * s0, W.p.data() + 3 * s0, R.fn + 3 * s0, W.tn.data() + 3 * s0, R.Y + 3 * j0, shear, P.shape, P.c1,
                P.tm_perp, P.tm_diff, P.rm_perp, P.rm_diff, W.a.data() + 3 * s0, W.b.data() + 3 * s0);
    });

    // static friction on the candidates with h < h_fric, after the joint rule (friction.cuh)
    FrictionWork& S = W.fr;
    size_friction(W, M, std::max(np_, 1LL), 16 * std::max(np_, 1LL), 4096);
    const SerialPhases serial;
    while (true) {  // the candidates anew on every try: a setup that ran out of blocks has compacted them
        const long long C0 = friction_candidates(P, rec, 0, np_, S.k);
        if (friction_setup(P, S, C0, rec, W.pi.data(), W.pj.data(), W.p.data(), shear, Lz, serial)) break;
        size_friction(W, M, S.contact_cap, std::max(2 * S.block_cap, S.n[F_B]), S.dense_cap);
    }
    const long long C = S.n[F_C];
    std::vector<long long> touched;  // the fibers of the contacts' segments
    if (C) {
        std::vector<char> mark(F, 0);
        for (long long c = 0; c < C; ++c) mark[S.a[c] / N] = mark[S.b[c] / N] = 1;
        for (int f = 0; f < F; ++f)
            if (mark[f]) touched.push_back(f);
    }
    R8* Xcur = R.X;  // Switzer's two-step approximation: friction with the previous step's joint forces
    int passes = 0, held = 0, iters = C ? P.iterations : 1;
    if (!C) std::memset(R.ff, 0, sizeof(R8) * 3 * M);
    for (int it = 0; it < iters; ++it) {
        if (C) {
            for (long long f : touched) {  // a + the velocities of X, on the fibers the contacts need
                const long long s0 = 3 * f * N, x0 = 3 * f * J;
                k_joint_velocity(N, N, W.p.data() + s0, Xcur + x0, W.a.data() + s0, W.b.data() + s0, P.c0, P.tm_perp, P.tm_diff, P.rm_perp,
                                 P.rm_diff, W.a1.data() + s0, W.b1.data() + s0);
            }
            friction_rhs(S, W.a1.data(), W.b1.data(), serial);
            while (!coulomb_passes(P, S, serial)) size_friction(W, M, S.contact_cap, S.block_cap, 4 * S.dense_cap);
            passes = (int)S.n[F_PASSES], held = (int)S.n[F_HELD];
            std::memset(R.ff, 0, sizeof(R8) * 3 * M);
            std::fill(W.tf.begin(), W.tf.end(), 0.0);
            friction_loads(S, M, R.ff, W.tf.data(), serial);
            over_range(W, F, [&](long long f0, long long nf) {
                const long long s0 = 3 * f0 * N;
                k_add_loads(nf * N, W.p.data() + s0, W.a.data() + s0, W.b.data() + s0, R.ff + s0, W.tf.data() + s0, P.c1, P.tm_perp,
                            P.tm_diff, P.rm_perp, P.rm_diff, W.u0.data() + s0, W.w0.data() + s0);
            });
        } else {
            std::memcpy(W.u0.data(), W.a.data(), sizeof(R8) * 3 * M);
            std::memcpy(W.w0.data(), W.b.data(), sizeof(R8) * 3 * M);
        }
        over_range(W, F, [&](long long f0, long long nf) {
            const long long s0 = 3 * f0 * N, j0 = f0 * J;
            k_joint_solve(nf, N, W.u0.data() + s0, W.w0.data() + s0, W.p.data() + s0, P.l, P.inv_ya, P.inv_xa, P.c2, W.dinv.data() + 9 * j0,
                          W.ybuf.data() + 3 * j0, W.Xtmp.data() + 3 * j0);
        });
        std::memcpy(R.Xn, W.Xtmp.data(), sizeof(R8) * 3 * F * J);
        Xcur = R.Xn;
    }
    if (C) {
        for (int c = 0; c < SUM_CHUNKS; ++c) friction_virial_chunk(S, rec, c, W.parts.data() + PART_STRIDE * c);
        add_virial_parts(W.parts.data(), R.vir);
    }
    over_range(W, F, [&](long long f0, long long nf) {
        const long long s0 = 3 * f0 * N;
        k_joint_velocity(nf * N, N, W.p.data() + s0, R.Xn + 3 * f0 * J, W.u0.data() + s0, W.w0.data() + s0, P.c0, P.tm_perp, P.tm_diff,
                         P.rm_perp, P.rm_diff, R.u + s0, R.w + s0);
    });
    for (int c = 0; c < SUM_CHUNKS; ++c) joint_virial_chunk(P, W.p.data(), R.Xn, c, W.parts.data() + PART_STRIDE * c);
    add_virial_parts(W.parts.data(), R.vir);
    R.info[I_CANDIDATES] = (R8)C;
    R.info[I_HELD] = (R8)held;
    R.info[I_PASSES] = (R8)passes;
}

// The NaN / overlap check of NumpyFlexibleBackend._check (the message is made in Python).
int check(const Params& P, const Rep& R) {
    for (int n = 0; n < P.M; ++n)
        if (!segment_finite(R, n)) return BAD_NAN;
    return R.info[I_MIN_GAP] < -P.max_overlap ? BAD_OVERLAP : BAD_NONE;
}

void prepare(const Params& P, Work& W) {
    const size_t M = P.M, FJ = (size_t)P.F * P.J;
    W.frame.resize(9 * M), W.p.resize(3 * M), W.tn.resize(3 * M), W.a.resize(3 * M), W.b.resize(3 * M);
    W.u0.resize(3 * M), W.w0.resize(3 * M), W.a1.resize(3 * M), W.b1.resize(3 * M), W.tf.resize(3 * M);
    W.dinv.resize(9 * FJ), W.ybuf.resize(3 * FJ), W.Xtmp.resize(3 * FJ);
}

// The record row of the current state (step, its shear rate ``rate``): the per-segment terms and per-fiber
// energies here, their sums by flexible_step.cuh's record_row
void record_row(const Params& P, Work& W, const Rep& R, long long step, R8 rate, R8* row) {
    const int N = P.N;
    W.terms.resize((size_t)RECORD_TERMS * P.M), W.energy.resize(P.F);
    over_range(W, P.F, [&](long long f0, long long nf) {
        for (long long n = f0 * N; n < (f0 + nf) * N; ++n) record_terms_item(n, W.p.data(), R.w, rate, W.terms.data());
        for (long long f = f0; f < f0 + nf; ++f) elastic_energy_item(f, N, R.theta, R.phi, P.k_b, P.k_t, W.energy.data());
    });
    record_row(P, W.terms.data(), W.energy.data(), R, step, rate, row);
}

// Steps of one replica (NumpyFlexibleBackend._step); returns the number done and sets *bad on a failed check. The
// record of every step k % every == 0 goes to rows + j row_step, j = 0, 1, ... (at most max_rows).
long long advance(const Params& P, Work& W, const Rep& R, long long step0, long long n_steps, bool history, const R8* rates,
                  const R8* box_targets, long long every, R8* rows, long long row_step, long long max_rows, int* bad) {
    const int M = P.M, N = P.N, F = P.F;
    const R8 dt = P.dt;
    std::vector<R8> pnew(3 * (size_t)M);
    *bad = BAD_NONE;
    long long n_rows = 0;
    for (long long s = 0; s < n_steps; ++s) {
        const R8 rate = rates[s], next_rate = rates[s + 1];
        if ((step0 + s) % every == 0 && n_rows < max_rows) record_row(P, W, R, step0 + s, rate, rows + row_step * n_rows++);
        const R8 off_new = fp::advance_offset(*R.off, rate, R.box[0], R.box[2], dt);
        over_range(W, F, [&](long long f0, long long nf) {
            std::vector<R8> d(3 * (size_t)N), seg(3 * (size_t)N);
            for (long long f = f0; f < f0 + nf; ++f)
                fiber_step(P, R, f, rate, off_new, history, W.p.data(), W.frame.data(), pnew.data(), W.drift.data(), d.data(), seg.data());
        });
        if (P.needs_pairs) W.elapsed += dt;
        *R.off = off_new;
        *R.strain = *R.strain + rate * dt;
        std::memcpy(R.X, R.Xn, sizeof(R8) * 3 * F * P.J);
        history = true;
        const long long step = step0 + s + 1;
        // the protocol's box (NumpyFlexibleBackend._change_box); NaN targets: no change at this step
        R8 factor[3];
        const int change = box_change(P, step, box_targets + 3 * s, R.box, factor);
        if (change == BOX_SHRINK) {
            std::vector<R8> d(3 * (size_t)N);
            for (int f = 0; f < F; ++f) shrink_fiber(P, R, f, factor, pnew.data(), d.data());
            *R.off *= factor[0];
        }
        const bool boxed = change != BOX_NONE;
        if (boxed)
            for (int k = 0; k < 3; ++k) R.box[k] = box_targets[3 * s + k];
        std::memcpy(W.p.data(), pnew.data(), sizeof(R8) * 3 * M);  // the list is built on the new axes
        if (P.needs_pairs && (boxed || next_rate != W.shear || needs_rebuild(P, W, next_rate))) build_list(P, W, R);
        W.shear = next_rate;
        evaluate(P, W, R, next_rate, true);
        *bad = check(P, R);
        if (*bad) return s + 1;
    }
    return n_steps;
}

// replica r's parameters are the vector p + P_COUNT r (they differ in friction and attraction at most; the sizes
// N, F are common to all, so replica_view may take any of them)
struct Engine {
    std::vector<Params> P;
    int R;
    std::vector<Work> work;
    Engine(const double* p, int replicas) : R(replicas), work(replicas) {
        int threads = 1;
#ifdef _OPENMP
        threads = omp_get_max_threads();
#endif
        for (int r = 0; r < replicas; ++r) {
            P.emplace_back(p + (size_t)P_COUNT * r);
            prepare(P[r], work[r]);
            work[r].threads = (replicas == 1 && P[r].M >= THREAD_MIN_SEGMENTS) ? threads : 1;
        }
    }
};

}  // namespace fpf

using namespace fpf;

extern "C" {
// arrays (20 pointers): position, quaternion, velocity_prev, quaternion_rate_prev, unwrap_shift, box, le_offset,
// strain, center_of_mass, joint_force (the FlexibleState), then u, omega, X, Y, theta, phi, normal_force,
// friction_force, virial (R, 9), info (R, I_STRIDE) (the Evaluation)
// params: (replicas, P_COUNT), one parameter vector per replica
void* fpf_create(const double* params, int replicas) { return new Engine(params, replicas); }
void fpf_destroy(void* h) { delete static_cast<Engine*>(h); }
int fpf_param_count() { return P_COUNT; }
int fpf_record_stride() { return REC_STRIDE; }
int fpf_threads() {
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
}

// Forget the lists (the state was replaced) and evaluate every replica's current state at the shear rate
// ``rate``; the lists are built first where pairs can interact.
void fpf_evaluate(void* h, double** arrays, double rate) {
    Engine& E = *static_cast<Engine*>(h);
    for (int r = 0; r < E.R; ++r) {
        const Params& P = E.P[r];
        Rep v = replica_view(P, arrays, r);
        Work& W = E.work[r];
        W.built = false;
        k_frames(P.M, v.q, W.frame.data(), W.p.data());
        if (P.needs_pairs) build_list(P, W, v);
        W.shear = rate;
        evaluate(P, W, v, rate, true);
    }
}

// The record rows (R, REC_STRIDE) of the current state (step ``step``, shear rate ``rate``).
void fpf_record(void* h, double** arrays, long long step, double rate, double* rows) {
    Engine& E = *static_cast<Engine*>(h);
    for (int r = 0; r < E.R; ++r) record_row(E.P[r], E.work[r], replica_view(E.P[r], arrays, r), step, rate, rows + (size_t)REC_STRIDE * r);
}

// Advance every replica by n_steps from step0: rates (n_steps + 1) are the shear rates of steps step0 .. step0 +
// n_steps, box_targets (n_steps, 3) the protocol's box after each step (NaN: none); the records of the steps
// k % every == 0 into rows (max_rows, R, REC_STRIDE). outcome (R, O_STRIDE): steps done, the failed check (Bad),
// list builds.
void fpf_advance(void* h, double** arrays, long long step0, long long n_steps, int history, const double* rates,
                 const double* box_targets, long long every, double* rows, long long max_rows, long long* outcome) {
    Engine& E = *static_cast<Engine*>(h);
    auto one = [&](int r) {
        Rep v = replica_view(E.P[r], arrays, r);
        Work& W = E.work[r];
        const long long b0 = W.builds;
        int bad = 0;
        outcome[O_STRIDE * r + O_STEPS] = advance(E.P[r], W, v, step0, n_steps, history != 0, rates, box_targets, every,
                                                  rows + (size_t)REC_STRIDE * r, (long long)REC_STRIDE * E.R, max_rows, &bad);
        outcome[O_STRIDE * r + O_BAD] = bad;
        outcome[O_STRIDE * r + O_BUILDS] = W.builds - b0;
    };
    if (E.R == 1) {  // a lone replica may split its fibers over the threads (Work.threads)
        one(0);
        return;
    }
#pragma omp parallel for schedule(dynamic, 1)
    for (int r = 0; r < E.R; ++r) one(r);
}
}
