// The whole linked-fiber step on the device (issue 15): one thread block per replica advances a chunk of steps
// with no host decision inside, in the order of operations of the CPU engine (host_flexible.cpp advance), over the
// same bodies (flexible.cu's items, flexible_step.cuh's fiber step, box change, rebuild rule, cell grid):
//
//   step      per fiber: fiber_step (AB2, wrap, regrowth, drift); the offset, strain, joint-force history; the
//             protocol's box (targets from Python, one row a step, NaN: none); the axes of the new state
//   list      the rebuild decision (VerletList.needs_rebuild on the largest drift) and, when due, the Verlet list:
//             cells filled through atomic slots, per segment the partners j > i of its neighbour cells counted, a
//             chunked prefix sum, the partners written in ascending j (the CPU engine's sorted (i, j) order, adjacent
//             segments left out), the per-segment incidence lists of k_gather (the (i, n) half sorted per segment)
//   evaluate  frames -> pairs -> gather -> joints -> rates -> static friction -> joint solve -> velocities; the
//             virials, argmin, contact counters and friction candidates in flexible_step.cuh's fixed chunks
//   friction  friction.cuh over the block's threads (BlockPhases): joint rule per candidate, compaction and
//             incidence lists by scans and atomic slots, geometry per contact, the E^T B E blocks per incidence,
//             groups by a lock-free union-find, each group solved densely by one thread (a large one by a warp:
//             WarpTeam), each pass's breaks and splits a group a thread, the loads per segment, the virial in chunks
//   check     NaN per segment, runaway overlap: the replica stops after the failing step (O_BAD, O_STEPS)
//
// Every phase is a loop over its items strided by the block's threads, the phases separated by FP_SYNC. In the
// host emulation (-DFP_HOST_EMULATION) a block has one thread and FP_SYNC is nothing, so the same text runs
// sequentially; the replicas (blocks) are then a loop.
//
// The scratch has fixed capacities (Capacity: listed pairs, cells, friction blocks, the dense entries of the friction
// groups solved in one pass). A replica that would exceed one stops with BAD_CAPACITY before finishing the step; the
// caller grows the scratch and replays the chunk (a larger cell or list scratch finds the same pairs; nothing is
// ever silently dropped).
#include "flexible.cu"
#include "flexible_step.cuh"
#include "friction.cuh"

#if defined(FP_HOST_EMULATION) && defined(FP_EMULATED_THREADS)
// a block of FP_EMULATED_THREADS host threads meeting at a barrier (tests/test_gpu_flexible_step.py: the phases'
// splits and synchronisation checked on the CPU)
#include <pthread.h>
static __thread long long fp_thread_id;
static pthread_barrier_t fp_barrier;
#ifndef FP_TEAM_LANES
#define FP_TEAM_LANES 2  // the block's teams: FP_EMULATED_THREADS / FP_TEAM_LANES, each with its own barrier
#endif
static_assert(FP_EMULATED_THREADS % FP_TEAM_LANES == 0, "an emulated block holds whole teams");
static pthread_barrier_t fp_team_barrier[FP_EMULATED_THREADS / FP_TEAM_LANES];
#endif
#ifdef FP_HOST_EMULATION
#include <time.h>  // the phase clocks' host clock
#endif
#if defined(FP_HOST_EMULATION) && !defined(__CUDA_ARCH__) && defined(FP_EMULATED_THREADS)
#define FP_TID fp_thread_id
#define FP_THREADS ((long long)FP_EMULATED_THREADS)
#define FP_SYNC() pthread_barrier_wait(&fp_barrier)
#define FP_TEAM_SYNC() pthread_barrier_wait(&fp_team_barrier[fp_thread_id / FP_TEAM_LANES])
#elif defined(FP_HOST_EMULATION) && !defined(__CUDA_ARCH__)
#define FP_TID 0LL
#define FP_THREADS 1LL
#define FP_SYNC()
#define FP_TEAM_LANES 1
#define FP_TEAM_SYNC()
#else
#define FP_TID ((long long)threadIdx.x)
#define FP_THREADS ((long long)blockDim.x)
#define FP_SYNC() __syncthreads()
#define FP_TEAM_LANES 32  // a warp; the block's threads a multiple of it (cupy_flexible_step.TEAM_LANES)
#define FP_TEAM_SYNC() __syncwarp()
#endif
#define FP_BLOCK_ITEMS(idx, n) for (long long idx = FP_TID; idx < (long long)(n); idx += FP_THREADS)
#define FP_ONE_THREAD if (FP_TID == 0)

namespace fpf {
struct WarpTeam {  // a team of BlockPhases::teams: FP_TEAM_LANES consecutive threads (a warp on the device)
    int lane, lanes;
    FP_HD void sync() const { FP_TEAM_SYNC(); }
};

// friction.cuh's phases over the threads of a block, each followed by the block's barrier; scan: x[0, n) replaced by
// its inclusive prefix sums, each of SUM_CHUNKS chunks summed, the chunk sums scanned by one thread (in chunk, SUM_CHUNKS
// + 1), then each chunk scanned from its base (integers: exact in any split)
struct BlockPhases {
    typedef WarpTeam Team;
    FP_HD void scan(long long* x, long long n, long long* chunk) const {
        FP_BLOCK_ITEMS(c, SUM_CHUNKS) {
            long long sum = 0;
            for (long long k = chunk_start(n, c); k < chunk_start(n, c + 1); ++k) sum += x[k];
            chunk[c + 1] = sum;
        }
        FP_SYNC();
        FP_ONE_THREAD {
            chunk[0] = 0;
            for (int c = 0; c < SUM_CHUNKS; ++c) chunk[c + 1] += chunk[c];
        }
        FP_SYNC();
        FP_BLOCK_ITEMS(c, SUM_CHUNKS) {
            long long sum = chunk[c];
            for (long long k = chunk_start(n, c); k < chunk_start(n, c + 1); ++k) sum += x[k], x[k] = sum;
        }
        FP_SYNC();
    }
    template <class Body> FP_HD void over(long long n, Body&& body) const {
        FP_BLOCK_ITEMS(i, n) body(i);
        FP_SYNC();
    }
    template <class Body> FP_HD void teams(long long n, Body&& body) const {
        const WarpTeam team{(int)(FP_TID % FP_TEAM_LANES), FP_TEAM_LANES};
        for (long long i = FP_TID / FP_TEAM_LANES; i < n; i += FP_THREADS / FP_TEAM_LANES) body(i, team);
        FP_SYNC();
    }
    template <class Body> FP_HD void one(Body&& body) const {
        FP_ONE_THREAD body();
        FP_SYNC();
    }
};

// Phase clocks: thread 0 adds the time since the last mark to a phase's total at the mark after the phase's closing
// barrier, so a phase's time is the block's (DeviceStepFlexibleBackend.phase_ticks; benchmarks/flexible_gpu.py).
// SM cycles on the device (clock64), nanoseconds in the host emulation; read as shares of their sum.
enum Clock { K_STEP = 0, K_LIST, K_FORCES, K_CANDIDATES, K_SETUP, K_PASSES, K_JOINTS, K_VELOCITIES, K_CHECK, K_RECORD, K_LAST, K_COUNT };
#if defined(FP_HOST_EMULATION) && !defined(__CUDA_ARCH__)
FP_HD long long clock_now() {
    timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}
#else
FP_HD long long clock_now() { return (long long)clock64(); }
#endif
#define FP_CLOCK(W, phase)                                       \
    FP_ONE_THREAD {                                              \
        const long long now_ = clock_now();                      \
        (W).clock[phase] += now_ - (W).clock[K_LAST];            \
        (W).clock[K_LAST] = now_;                                \
    }

// control words of a replica's scratch (integers, then reals)
enum Control { C_BUILT = 0, C_BUILDS, C_PAIRS, C_BAD, C_NAN, C_CHANGE, C_REBUILD, C_CONTACTS, C_HELD, C_PASSES, C_CONTROL };
enum ControlReal { CR_ELAPSED = 0, CR_SHEAR, CR_FACTOR, CR_CONTROL = CR_FACTOR + 3 };

// one replica's scratch, carved from its slices of the real and integer scratch (sizes: layout())
struct DeviceWork {
    R8 *frame, *p, *pnew, *tn, *a, *b, *a1, *b1, *u0, *w0, *tf, *drift, *wrapped, *fiber, *pairs, *dinv, *ybuf, *parts, *terms, *energy,
        *ctl;
    long long *clock, *pi, *pj, *ptr, *entry, *cell_start, *cell_fill, *cell_items, *offset, *fill, *chunk, *ictl;  // clock: first
    FrictionWork fr;  // contacts: as many as pairs
};

// the capacities of a replica's scratch
struct Capacity {
    long long pairs, cells, blocks, dense;
};

// carve (or, with null bases, only measure) the scratch of one replica; sizes (2) get its real and integer sizes
FP_HD void carve(const Params& P, const Capacity& cap, R8* rb, long long* ib, DeviceWork* w, long long* sizes) {
    const long long M = P.M, FJ = (long long)P.F * P.J;
    long long r = 0, i = 0;
    auto R_ = [&](long long n) { R8* p = rb ? rb + r : nullptr; r += n; return p; };
    auto I_ = [&](long long n) { long long* p = ib ? ib + i : nullptr; i += n; return p; };
    DeviceWork v;
    v.frame = R_(9 * M), v.p = R_(3 * M), v.pnew = R_(3 * M), v.tn = R_(3 * M), v.a = R_(3 * M), v.b = R_(3 * M);
    v.a1 = R_(3 * M), v.b1 = R_(3 * M), v.u0 = R_(3 * M), v.w0 = R_(3 * M), v.tf = R_(3 * M);
    v.drift = R_(6 * M), v.wrapped = R_(3 * M), v.fiber = R_(6 * M), v.pairs = R_(PAIR_STRIDE * cap.pairs);
    v.dinv = R_(9 * FJ), v.ybuf = R_(3 * FJ), v.parts = R_(2 * PART_STRIDE * SUM_CHUNKS);
    v.terms = R_(RECORD_TERMS * M), v.energy = R_(P.F), v.ctl = R_(CR_CONTROL);
    v.clock = I_(K_COUNT);  // at the start of the replica's integers (the host reads it there)
    v.pi = I_(cap.pairs), v.pj = I_(cap.pairs), v.ptr = I_(M + 1), v.entry = I_(2 * cap.pairs), v.cell_start = I_(cap.cells + 1);
    v.cell_fill = I_(cap.cells), v.cell_items = I_(M), v.offset = I_(M + 1), v.fill = I_(M), v.chunk = I_(SUM_CHUNKS + 1);
    v.ictl = I_(C_CONTROL);
    v.fr = FrictionWork{};
    v.fr.contact_cap = cap.pairs, v.fr.block_cap = cap.blocks, v.fr.dense_cap = cap.dense;
    long long fs[2];
    carve_friction(v.fr, M, rb ? rb + r : nullptr, ib ? ib + i : nullptr, fs);
    r += fs[0], i += fs[1];
    place_dense(v.fr, R_(3 * cap.dense));
    if (w) *w = v;
    sizes[0] = r, sizes[1] = i;
}

// ---- Verlet list ---------------------------------------------------------------------------------------------------
// the listed non-adjacent partners j > i of segment i: counted (out = null) or written in ascending j into out
FP_HD long long partners(const Params& P, const DeviceWork& W, const CellGrid& g, const R8* box, R8 off, long long i, long long* out) {
    long long cells[NEIGHBOUR_CELLS], n = 0;
    auto consider = [&](long long j) {
        if (j <= i || adjacent(P, i, j) || !listed_pair(P, W.wrapped, W.p, i, j, box, off)) return;
        if (out) {  // insertion into the ascending run written so far
            long long k = n;
            while (k > 0 && out[k - 1] > j) out[k] = out[k - 1], --k;
            out[k] = j;
        }
        ++n;
    };
    const int nc = g.neighbours(W.wrapped + 3 * i, off, cells);
    if (nc < 0)  // every segment is a candidate
        for (long long j = i + 1; j < P.M; ++j) consider(j);
    for (int m = 0; m < nc; ++m)
        for (long long e = W.cell_start[cells[m]]; e < W.cell_start[cells[m] + 1]; ++e) consider(W.cell_items[e]);
    return n;
}

// VerletList.build for one replica (the block); false if the pairs do not fit the scratch. Every phase is split over
// the block's threads: the cells are filled in any order (partners() sorts what it finds), and the incidence lists'
// second halves (the pairs (i, n), i < n, of segment n), filled in any order, are sorted per segment, so the lists
// are the same however many threads make them.
FP_HD bool build_list(const Params& P, const DeviceWork& W, const Rep& R, const Capacity& cap) {
    const long long M = P.M;
    const R8 off = *R.off;
    FP_BLOCK_ITEMS(n, M) st(W.wrapped, n, fp::minimum_image(ld(R.pos, n), R.box[0], R.box[1], R.box[2], off));
    const CellGrid g = cell_grid(P, R.box, cap.cells);
    const long long nc = g.count();
    FP_BLOCK_ITEMS(c, nc + 1) W.cell_start[c] = 0;
    FP_SYNC();
    FP_BLOCK_ITEMS(n, M) fetch_add(W.cell_start + g.index(W.wrapped + 3 * n) + 1, 1);
    FP_SYNC();
    BlockPhases().scan(W.cell_start + 1, nc, W.chunk);
    FP_BLOCK_ITEMS(c, nc) W.cell_fill[c] = W.cell_start[c];
    FP_SYNC();
    FP_BLOCK_ITEMS(n, M) W.cell_items[fetch_add(W.cell_fill + g.index(W.wrapped + 3 * n), 1)] = n;
    FP_SYNC();
    FP_BLOCK_ITEMS(i, M) W.offset[i + 1] = partners(P, W, g, R.box, off, i, nullptr);
    FP_ONE_THREAD W.offset[0] = 0;
    FP_SYNC();
    BlockPhases().scan(W.offset + 1, M, W.chunk);
    const long long np_ = W.offset[M];
    FP_ONE_THREAD W.ictl[C_PAIRS] = np_;
    if (np_ > cap.pairs) return false;
    FP_BLOCK_ITEMS(i, M) {
        partners(P, W, g, R.box, off, i, W.pj + W.offset[i]);
        for (long long k = W.offset[i]; k < W.offset[i + 1]; ++k) W.pi[k] = i;
        W.fill[i] = 0;
    }
    FP_BLOCK_ITEMS(e, 6 * M) W.drift[e] = 0.0;
    FP_SYNC();
    // the incidence lists of k_gather (np.bincount over concatenate([i, j])): segment n's pairs (n, j) (k ascending,
    // the rows offset[n] .. offset[n + 1]), then its pairs (i, n) (np + k, k ascending)
    FP_BLOCK_ITEMS(k, np_) fetch_add(W.fill + W.pj[k], 1);
    FP_ONE_THREAD W.ptr[0] = 0;
    FP_SYNC();
    FP_BLOCK_ITEMS(n, M) W.ptr[n + 1] = W.offset[n + 1] - W.offset[n] + W.fill[n];
    FP_SYNC();
    BlockPhases().scan(W.ptr + 1, M, W.chunk);
    FP_BLOCK_ITEMS(n, M) {
        const long long own = W.offset[n + 1] - W.offset[n];
        for (long long t = 0; t < own; ++t) W.entry[W.ptr[n] + t] = W.offset[n] + t;
        W.fill[n] = W.ptr[n] + own;
    }
    FP_SYNC();
    FP_BLOCK_ITEMS(k, np_) W.entry[fetch_add(W.fill + W.pj[k], 1)] = np_ + k;
    FP_SYNC();
    FP_BLOCK_ITEMS(n, M) {
        const long long theirs = W.ptr[n] + W.offset[n + 1] - W.offset[n];  // the (i, n) half
        sort_ascending(W.entry + theirs, W.ptr[n + 1] - theirs);
    }
    FP_ONE_THREAD {
        W.ctl[CR_ELAPSED] = 0.0;
        W.ictl[C_BUILT] = 1;
        ++W.ictl[C_BUILDS];
    }
    FP_SYNC();
    return true;
}

// ---- one evaluation (FlexibleModel.evaluate) ---------------------------------------------------------------------
// false if the friction scratch is too small (C_BAD = BAD_CAPACITY)
FP_HD bool evaluate(const Params& P, const DeviceWork& W, const Rep& R, R8 shear) {
    const long long M = P.M, F = P.F, J = P.J;
    const R8 Lx = R.box[0], Ly = R.box[1], Lz = R.box[2], off = *R.off;
    const long long np_ = P.needs_pairs ? W.ictl[C_PAIRS] : 0;
    if (!np_) FP_BLOCK_ITEMS(e, 3 * M) R.fn[e] = 0.0, W.tn[e] = 0.0;
    FP_BLOCK_ITEMS(k, np_)
    pair_item(k, W.pi, W.pj, R.pos, W.p, Lx, Ly, Lz, off, P.l, P.f_rep, P.a_rep, P.f_att, P.a_att, P.h_min, P.h_nor, W.pairs);
    FP_BLOCK_ITEMS(k, F * J) joint_item(k, P.N, W.frame, P.r_eq, P.k_b, P.k_t, R.Y, R.theta, R.phi);
    FP_SYNC();
    if (np_) FP_BLOCK_ITEMS(n, M) gather_item(n, np_, W.ptr, W.entry, W.pairs, R.fn, W.tn);
    FP_SYNC();
    FP_CLOCK(W, K_FORCES);
    FP_BLOCK_ITEMS(n, M)
    rates_item(n, P.N, R.pos, W.p, R.fn, W.tn, R.Y, shear, P.shape, P.c1, P.tm_perp, P.tm_diff, P.rm_perp, P.rm_diff, W.a, W.b);
    // the pair virial, np.argmin of the gaps, the contacts and the friction candidates in chunks; then the friction
    // (friction.cuh) over the block
    FrictionWork S = W.fr;
    FP_BLOCK_ITEMS(c, SUM_CHUNKS) {  // the reductions and the friction candidates in chunks
        pair_summary_chunk(P, W.pairs, np_, c, W.parts + PART_STRIDE * c);
        W.chunk[c + 1] = friction_candidates(P, W.pairs, chunk_start(np_, c), chunk_start(np_, c + 1), nullptr);
    }
    FP_SYNC();
    FP_ONE_THREAD {
        W.chunk[0] = 0;
        for (int c = 0; c < SUM_CHUNKS; ++c) W.chunk[c + 1] += W.chunk[c];
    }
    FP_SYNC();
    FP_BLOCK_ITEMS(c, SUM_CHUNKS) friction_candidates(P, W.pairs, chunk_start(np_, c), chunk_start(np_, c + 1), S.k + W.chunk[c]);
    FP_SYNC();
    FP_CLOCK(W, K_CANDIDATES);
    FP_ONE_THREAD pair_summary_combine(W.parts, W.pi, W.pj, R.vir, R.info);
    const BlockPhases ph;
    const bool fits = friction_setup(P, S, W.chunk[SUM_CHUNKS], W.pairs, W.pi, W.pj, W.p, shear, Lz, ph);
    FP_ONE_THREAD {
        if (!fits) W.ictl[C_BAD] = BAD_CAPACITY;
        W.ictl[C_CONTACTS] = fits ? S.n[F_C] : 0;
        W.ictl[C_HELD] = W.ictl[C_PASSES] = 0;
    }
    FP_SYNC();
    FP_CLOCK(W, K_SETUP);
    if (W.ictl[C_BAD] == BAD_CAPACITY) return false;
    const long long C = W.ictl[C_CONTACTS];
    const R8 *u0 = C ? W.u0 : W.a, *w0 = C ? W.w0 : W.b;  // the velocities without the joint forces
    if (!C) FP_BLOCK_ITEMS(e, 3 * M) R.ff[e] = 0.0;
    for (int it = 0; it < (C ? P.iterations : 1); ++it) {
        if (C) {  // Switzer's two-step approximation: friction with the previous step's joint forces first
            FP_BLOCK_ITEMS(n, M)
            joint_velocity_item(n, P.N, W.p, it ? R.Xn : R.X, W.a, W.b, P.c0, P.tm_perp, P.tm_diff, P.rm_perp, P.rm_diff, W.a1, W.b1);
            FP_BLOCK_ITEMS(e, 3 * M) R.ff[e] = 0.0, W.tf[e] = 0.0;
            FP_SYNC();
            friction_rhs(S, W.a1, W.b1, ph);
            const bool solved = coulomb_passes(P, S, ph);
            if (solved) friction_loads(S, M, R.ff, W.tf, ph);
            FP_ONE_THREAD {
                if (!solved) W.ictl[C_BAD] = BAD_CAPACITY;
                W.ictl[C_PASSES] = S.n[F_PASSES], W.ictl[C_HELD] = S.n[F_HELD];
            }
            FP_SYNC();
            FP_CLOCK(W, K_PASSES);
            if (W.ictl[C_BAD] == BAD_CAPACITY) return false;
            FP_BLOCK_ITEMS(n, M)
            add_loads_item(n, W.p, W.a, W.b, R.ff, W.tf, P.c1, P.tm_perp, P.tm_diff, P.rm_perp, P.rm_diff, W.u0, W.w0);
            FP_SYNC();
        }
        FP_BLOCK_ITEMS(f, F) joint_solve_item(f, P.N, u0, w0, W.p, P.l, P.inv_ya, P.inv_xa, P.c2, W.dinv, W.ybuf, R.Xn);
        FP_SYNC();
        FP_CLOCK(W, K_JOINTS);
    }
    FP_BLOCK_ITEMS(n, M)
    joint_velocity_item(n, P.N, W.p, R.Xn, u0, w0, P.c0, P.tm_perp, P.tm_diff, P.rm_perp, P.rm_diff, R.u, R.w);
    R8* const friction_parts = W.parts + PART_STRIDE * SUM_CHUNKS;
    FP_BLOCK_ITEMS(c, SUM_CHUNKS) {
        joint_virial_chunk(P, W.p, R.Xn, c, W.parts + PART_STRIDE * c);
        if (C) friction_virial_chunk(S, W.pairs, c, friction_parts + PART_STRIDE * c);
    }
    FP_SYNC();
    FP_ONE_THREAD {
        if (C) add_virial_parts(friction_parts, R.vir);
        add_virial_parts(W.parts, R.vir);
        R.info[I_CANDIDATES] = (R8)C;
        R.info[I_HELD] = (R8)W.ictl[C_HELD];
        R.info[I_PASSES] = (R8)W.ictl[C_PASSES];
    }
    FP_SYNC();
    FP_CLOCK(W, K_VELOCITIES);
    return true;
}

// the check of NumpyFlexibleBackend._check into C_BAD (a capacity or friction stop already there stays)
FP_HD void check(const Params& P, const DeviceWork& W, const Rep& R) {
    FP_ONE_THREAD W.ictl[C_NAN] = 0;
    FP_SYNC();
    FP_BLOCK_ITEMS(n, P.M) if (!segment_finite(R, n)) W.ictl[C_NAN] = 1;
    FP_SYNC();
    FP_ONE_THREAD if (W.ictl[C_BAD] == BAD_NONE) W.ictl[C_BAD] = W.ictl[C_NAN] ? BAD_NAN : (R.info[I_MIN_GAP] < -P.max_overlap ? BAD_OVERLAP : BAD_NONE);
    FP_SYNC();
    FP_CLOCK(W, K_CHECK);
}

// the series record row of the current state (step, its shear rate) into row (host_flexible.cpp record_row)
FP_HD void record(const Params& P, const DeviceWork& W, const Rep& R, long long step, R8 rate, R8* row) {
    FP_BLOCK_ITEMS(n, P.M) record_terms_item(n, W.p, R.w, rate, W.terms);
    FP_BLOCK_ITEMS(f, P.F) elastic_energy_item(f, P.N, R.theta, R.phi, P.k_b, P.k_t, W.energy);
    FP_SYNC();
    FP_ONE_THREAD record_row(P, W.terms, W.energy, R, step, rate, row);
    FP_SYNC();
    FP_CLOCK(W, K_RECORD);
}

enum Mode { MODE_ADVANCE = 0, MODE_FRESH = 1, MODE_RECORD = 2 };

// MODE_FRESH: forget the list, frames of the state, the list where pairs can interact, the evaluation at rates[0];
// MODE_RECORD: the record row of the current state (step0, rates[0]) into rows; MODE_ADVANCE: n_steps steps from
// step0 (host_flexible.cpp advance), the record of every step k % every == 0 into rows + j row_step (j < max_rows).
// outcome: steps done, Bad, builds.
FP_HD void replica(const Params& P, const DeviceWork& W, const Rep& R, const Capacity& cap, long long step0, long long n_steps,
                   bool history, int mode, const R8* rates, const R8* box_targets, long long every, R8* rows, long long row_step,
                   long long max_rows, long long* outcome) {
    const bool fresh = mode == MODE_FRESH;
    const long long M = P.M, F = P.F, N = P.N;
    FP_ONE_THREAD W.ictl[C_BAD] = BAD_NONE;
    FP_ONE_THREAD W.clock[K_LAST] = clock_now();
    const long long builds0 = W.ictl[C_BUILDS];
    long long done = 0;
    FP_SYNC();
    if (fresh) {
        FP_BLOCK_ITEMS(n, M) frames_item(n, R.q, W.frame, W.p);
        FP_SYNC();
        if (P.needs_pairs && !build_list(P, W, R, cap)) {
            FP_ONE_THREAD W.ictl[C_BAD] = BAD_CAPACITY;
        } else {
            FP_ONE_THREAD W.ctl[CR_SHEAR] = rates[0];
            evaluate(P, W, R, rates[0]);
        }
    }
    if (mode == MODE_RECORD) record(P, W, R, step0, rates[0], rows);
    long long n_rows = 0;
    for (long long s = 0; s < n_steps && mode == MODE_ADVANCE; ++s) {
        const R8 rate = rates[s], next_rate = rates[s + 1];
        if ((step0 + s) % every == 0 && n_rows < max_rows) record(P, W, R, step0 + s, rate, rows + row_step * n_rows++);
        const R8 off_new = fp::advance_offset(*R.off, rate, R.box[0], R.box[2], P.dt);
        FP_BLOCK_ITEMS(f, F)
        fiber_step(P, R, f, rate, off_new, history, W.p, W.frame, W.pnew, W.drift, W.fiber + 6 * N * f, W.fiber + 6 * N * f + 3 * N);
        FP_BLOCK_ITEMS(k, 3 * F * P.J) R.X[k] = R.Xn[k];
        FP_SYNC();
        history = true;
        const long long step = step0 + s + 1;
        FP_ONE_THREAD {
            if (P.needs_pairs) W.ctl[CR_ELAPSED] += P.dt;
            *R.off = off_new;
            *R.strain = *R.strain + rate * P.dt;
            W.ictl[C_CHANGE] = box_change(P, step, box_targets + 3 * s, R.box, W.ctl + CR_FACTOR);
        }
        FP_SYNC();
        const int change = (int)W.ictl[C_CHANGE];
        if (change == BOX_SHRINK) FP_BLOCK_ITEMS(f, F) shrink_fiber(P, R, f, W.ctl + CR_FACTOR, W.pnew, W.fiber + 6 * N * f);
        FP_BLOCK_ITEMS(e, 3 * M) W.p[e] = W.pnew[e];  // the list is built on the new axes
        FP_BLOCK_ITEMS(c, SUM_CHUNKS) W.parts[c] = max_drift2(W.drift, chunk_start(2 * M, c), chunk_start(2 * M, c + 1));
        FP_SYNC();
        FP_ONE_THREAD {
            if (change == BOX_SHRINK) *R.off *= W.ctl[CR_FACTOR];
            if (change != BOX_NONE)
                for (int k = 0; k < 3; ++k) R.box[k] = box_targets[3 * s + k];
            bool rebuild = false;
            if (P.needs_pairs) {
                rebuild = change != BOX_NONE || next_rate != W.ctl[CR_SHEAR] || !W.ictl[C_BUILT];
                R8 m = -1.0;  // the chunks' largest drifts (below)
                for (int c = 0; c < SUM_CHUNKS; ++c) m = W.parts[c] > m ? W.parts[c] : m;
                rebuild = rebuild || rebuild_due(P, sqrt(m), next_rate, W.ctl[CR_ELAPSED]);
            }
            W.ictl[C_REBUILD] = rebuild;
            W.ctl[CR_SHEAR] = next_rate;
        }
        FP_SYNC();
        FP_CLOCK(W, K_STEP);
        done = s + 1;
        if (W.ictl[C_REBUILD] && !build_list(P, W, R, cap)) {
            FP_ONE_THREAD W.ictl[C_BAD] = BAD_CAPACITY;
            FP_SYNC();
            break;
        }
        FP_CLOCK(W, K_LIST);
        if (!evaluate(P, W, R, next_rate)) break;
        check(P, W, R);
        if (W.ictl[C_BAD] != BAD_NONE) break;
    }
    FP_ONE_THREAD {
        outcome[O_STEPS] = done;
        outcome[O_BAD] = W.ictl[C_BAD];
        outcome[O_BUILDS] = W.ictl[C_BUILDS] - builds0;
    }
}
}  // namespace fpf

using namespace fpf;

// sizes (2) of one replica's real and integer scratch for the capacities (4: pairs, cells, blocks, dense)
FP_KERNEL void k_flexible_layout(const double* params, const long long* capacity, long long* sizes) {
    const Params P(params);
    const Capacity cap{capacity[0], capacity[1], capacity[2], capacity[3]};
    carve(P, cap, nullptr, nullptr, nullptr, sizes);
}

// replicas blocks: replica r = blockIdx.x (a loop in the host emulation) with the parameter vector params + P_COUNT r
// (params: (R, P_COUNT); the replicas differ in friction and attraction at most). arrays: the 20 R-stacked arrays of
// replica_view (device pointers); rscratch, iscratch: R slices of k_flexible_layout's sizes, zeroed before the first
// call; mode (Mode); rates (n_steps + 1) and box_targets (n_steps, 3) as host_flexible.cpp fpf_advance; the records
// of the steps k % every == 0 into rows (max_rows, R, REC_STRIDE) (MODE_RECORD: one, (R, REC_STRIDE)); outcome
// (R, O_STRIDE).
FP_KERNEL void k_flexible_advance(int replicas, const double* params, R8* const* arrays, R8* rscratch, long long* iscratch,
                                  const long long* capacity, long long step0, long long n_steps, int history, int mode, const R8* rates,
                                  const R8* box_targets, long long every, R8* rows, long long max_rows, long long* outcome) {
    const Capacity cap{capacity[0], capacity[1], capacity[2], capacity[3]};
    long long sizes[2];
    carve(Params(params), cap, nullptr, nullptr, nullptr, sizes);  // the layout depends on N, F only: any replica's
#ifdef FP_HOST_EMULATION
    for (int r = 0; r < replicas; ++r) {
#else
    {
        const int r = blockIdx.x;
        if (r >= replicas) return;
#endif
        const Params P(params + (long long)P_COUNT * r);
        DeviceWork W;
        carve(P, cap, rscratch + sizes[0] * r, iscratch + sizes[1] * r, &W, sizes);
        const Rep view = replica_view(P, arrays, r);
        R8* const row = rows + (long long)REC_STRIDE * r;  // this replica's first record row
        const long long row_step = (long long)REC_STRIDE * replicas;
#ifdef FP_EMULATED_THREADS
        struct Launch {
            long long tid;
            const Params* P;
            const DeviceWork* W;
            const Rep* R;
            const Capacity* cap;
            long long step0, n_steps;
            bool history;
            int mode;
            const R8 *rates, *box_targets;
            long long every;
            R8* rows;
            long long row_step, max_rows;
            long long* outcome;
            static void* run(void* a) {
                const Launch& L = *static_cast<Launch*>(a);
                fp_thread_id = L.tid;
                replica(*L.P, *L.W, *L.R, *L.cap, L.step0, L.n_steps, L.history, L.mode, L.rates, L.box_targets, L.every, L.rows, L.row_step,
                        L.max_rows, L.outcome);
                return nullptr;
            }
        };
        pthread_t threads[FP_EMULATED_THREADS];
        Launch launch[FP_EMULATED_THREADS];
        pthread_barrier_init(&fp_barrier, nullptr, FP_EMULATED_THREADS);
        for (pthread_barrier_t& b : fp_team_barrier) pthread_barrier_init(&b, nullptr, FP_TEAM_LANES);
        for (int t = 0; t < FP_EMULATED_THREADS; ++t) {
            launch[t] = Launch{t, &P, &W, &view, &cap, step0, n_steps, history != 0, mode, rates, box_targets, every, row, row_step,
                               max_rows, outcome + O_STRIDE * r};
            pthread_create(&threads[t], nullptr, Launch::run, &launch[t]);
        }
        for (int t = 0; t < FP_EMULATED_THREADS; ++t) pthread_join(threads[t], nullptr);
        pthread_barrier_destroy(&fp_barrier);
        for (pthread_barrier_t& b : fp_team_barrier) pthread_barrier_destroy(&b);
#else
        replica(P, W, view, cap, step0, n_steps, history != 0, mode, rates, box_targets, every, row, row_step, max_rows, outcome + O_STRIDE * r);
#endif
    }
}
