// The CPU engine of the linked-fiber model (backends/cpu_flexible.py): the per-segment bodies of flexible.cu (over
// physics.cuh) compiled for the host with g++, driven by a C++ step loop that advances many steps per call, with
// the parts the GPU backend keeps on the host written here in the NumPy backend's operation order:
//
//   list      Verlet pairs of segments with a centre-line gap below contact_gap + skin (engine/neighbours.py's
//             VerletList: the same pairs, sorted by (i, j), and its end-point drift rebuild rule), from an
//             LE-aware cell list;
//   evaluate  FlexibleModel.evaluate (engine/flexible.py): k_frames, k_pairs + k_gather (np.bincount's order),
//             k_joints, k_rates; static friction (engine/friction.py: joint rule, FrictionSystem, Coulomb passes
//             with one break per connected group); k_joint_solve; the final velocities; the virial in pair order;
//   step      NumpyFlexibleBackend._step: AB2 of centres of mass (mean segment velocity) and quaternions,
//             Lees-Edwards offset and wrap (history shifted on a z re-entry), regrowth, the protocol's box change
//             (targets from Python), the rebuild decision, the next evaluation, the NaN / overlap check.
//
// The replicas are independent (one OpenMP thread a replica, no shared writes), so the bits do not depend on the
// number of threads. The state and the current evaluation live in the caller's numpy arrays; the lists and their
// drift live in the engine handle. The series records are made in Python between calls (the backend stops at
// every record step), from the evaluation arrays this engine fills.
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

namespace fpf {
// 3 x 3 row-major helpers in NumPy's order (transversely_isotropic, matmul, skew)
struct M3 {
    R8 a[9];
};
inline M3 ti(R8 perp, R8 par, const V& p) {  // perp delta + (par - perp) p_i p_j (resistance.transversely_isotropic)
    const R8 d = par - perp, q[3] = {p.x, p.y, p.z};
    M3 m;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m.a[3 * r + c] = (r == c ? perp : 0.0) + d * q[r] * q[c];
    return m;
}
inline M3 mul(const M3& x, const M3& y) {
    M3 m;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m.a[3 * r + c] = (x.a[3 * r] * y.a[c] + x.a[3 * r + 1] * y.a[3 + c]) + x.a[3 * r + 2] * y.a[6 + c];
    return m;
}
inline M3 skew(const V& v) {  // friction.skew
    M3 m;
    m.a[0] = 0.0, m.a[1] = -v.z, m.a[2] = v.y;
    m.a[3] = v.z, m.a[4] = 0.0, m.a[5] = -v.x;
    m.a[6] = -v.y, m.a[7] = v.x, m.a[8] = 0.0;
    return m;
}

// ---- dense solves of the friction groups ---------------------------------------------------------------------------
// LU with partial pivoting (the first largest pivot, as LAPACK's getf2); false if a pivot is exactly zero.
bool lu_solve(std::vector<R8>& A, std::vector<R8>& b, int n) {
    for (int k = 0; k < n; ++k) {
        int piv = k;
        R8 best = fabs(A[(size_t)k * n + k]);
        for (int r = k + 1; r < n; ++r)
            if (fabs(A[(size_t)r * n + k]) > best) best = fabs(A[(size_t)r * n + k]), piv = r;
        if (best == 0.0) {  // singular, unless the column holds NaN (which then propagates, as in LAPACK)
            bool nan = false;
            for (int r = k; r < n; ++r) nan |= A[(size_t)r * n + k] != A[(size_t)r * n + k];
            if (!nan) return false;
        }
        if (piv != k) {
            for (int c = 0; c < n; ++c) std::swap(A[(size_t)k * n + c], A[(size_t)piv * n + c]);
            std::swap(b[k], b[piv]);
        }
        const R8 inv = 1.0 / A[(size_t)k * n + k];
        for (int r = k + 1; r < n; ++r) {
            const R8 f = A[(size_t)r * n + k] * inv;
            if (f == 0.0) continue;
            A[(size_t)r * n + k] = f;
            for (int c = k + 1; c < n; ++c) A[(size_t)r * n + c] -= f * A[(size_t)k * n + c];
            b[r] -= f * b[k];
        }
    }
    for (int r = n - 1; r >= 0; --r) {
        R8 s = b[r];
        for (int c = r + 1; c < n; ++c) s -= A[(size_t)r * n + c] * b[c];
        b[r] = s / A[(size_t)r * n + r];
    }
    return true;
}

// Minimum-norm least squares of a symmetric system (numpy.linalg.lstsq with rcond = eps max(n, n)): cyclic Jacobi
// eigen-decomposition, singular values |lambda| below rcond * max |lambda| dropped.
void min_norm_solve(const std::vector<R8>& K, std::vector<R8>& b, int n) {
    std::vector<R8> A(K), V((size_t)n * n, 0.0);
    for (int k = 0; k < n; ++k) V[(size_t)k * n + k] = 1.0;
    for (int sweep = 0; sweep < 100; ++sweep) {
        R8 off = 0.0, diag = 0.0;
        for (int r = 0; r < n; ++r)
            for (int c = 0; c < n; ++c) (r == c ? diag : off) += A[(size_t)r * n + c] * A[(size_t)r * n + c];
        if (off <= 1e-30 * diag) break;
        for (int p = 0; p < n; ++p)
            for (int q = p + 1; q < n; ++q) {
                const R8 apq = A[(size_t)p * n + q];
                if (apq == 0.0) continue;
                const R8 tau = (A[(size_t)q * n + q] - A[(size_t)p * n + p]) / (2.0 * apq);
                const R8 t = (tau >= 0.0 ? 1.0 : -1.0) / (fabs(tau) + sqrt(1.0 + tau * tau));
                const R8 c = 1.0 / sqrt(1.0 + t * t), s = t * c;
                for (int k = 0; k < n; ++k) {  // A <- A G (columns p, q)
                    const R8 akp = A[(size_t)k * n + p], akq = A[(size_t)k * n + q];
                    A[(size_t)k * n + p] = c * akp - s * akq;
                    A[(size_t)k * n + q] = s * akp + c * akq;
                }
                for (int k = 0; k < n; ++k) {  // A <- G^T A (rows p, q)
                    const R8 apk = A[(size_t)p * n + k], aqk = A[(size_t)q * n + k];
                    A[(size_t)p * n + k] = c * apk - s * aqk;
                    A[(size_t)q * n + k] = s * apk + c * aqk;
                }
                for (int k = 0; k < n; ++k) {
                    const R8 vkp = V[(size_t)k * n + p], vkq = V[(size_t)k * n + q];
                    V[(size_t)k * n + p] = c * vkp - s * vkq;
                    V[(size_t)k * n + q] = s * vkp + c * vkq;
                }
            }
    }
    R8 top = 0.0;
    for (int k = 0; k < n; ++k) top = std::max(top, fabs(A[(size_t)k * n + k]));
    const R8 cut = std::numeric_limits<R8>::epsilon() * n * top;
    std::vector<R8> x(n, 0.0);
    for (int k = 0; k < n; ++k) {
        const R8 lam = A[(size_t)k * n + k];
        if (fabs(lam) <= cut) continue;
        R8 proj = 0.0;
        for (int r = 0; r < n; ++r) proj += V[(size_t)r * n + k] * b[r];
        for (int r = 0; r < n; ++r) x[r] += V[(size_t)r * n + k] * (proj / lam);
    }
    b = x;
}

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
    // cell list scratch
    std::vector<long long> cell_head, cell_next;
    std::vector<R8> wrapped;
    // evaluation scratch
    std::vector<R8> frame, p, pairs, tn, a, b, u0, w0, a1, b1, tf, dinv, ybuf, Xtmp;
};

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
    W.cell_head.assign(grid.count(), -1);
    W.cell_next.assign(M, -1);
    for (int n = M - 1; n >= 0; --n) {
        const long long c = grid.index(&W.wrapped[3 * (size_t)n]);
        W.cell_next[n] = W.cell_head[c];
        W.cell_head[c] = n;
    }
    std::vector<long long> found;
    long long cells[NEIGHBOUR_CELLS];
    for (int i = 0; i < M; ++i) {
        found.clear();
        const int nc = grid.neighbours(&W.wrapped[3 * (size_t)i], off, cells);
        if (nc < 0)
            for (long long j = i + 1; j < M; ++j) found.push_back(j);
        for (int m = 0; m < nc; ++m)
            for (long long j = W.cell_head[cells[m]]; j >= 0; j = W.cell_next[j])
                if (j > i) found.push_back(j);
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
    R8 m = -1.0;
    for (size_t e = 0; e < W.drift.size() / 3; ++e) m = std::max(m, fp::dot_np(ld(W.drift.data(), e), ld(W.drift.data(), e)));
    return rebuild_due(P, W.drift.empty() ? 0.0 : sqrt(m), shear, W.elapsed);
}

// ---- static friction (engine/friction.py) ----------------------------------------------------------------------
struct Block {  // one 2 x 2 block E_c1^T K E_c2 of the system, in FrictionSystem's np.add.at order
    int c1, c2;
    R8 v[4];
};

struct Contacts {
    int C = 0;
    std::vector<long long> a, b, k;  // segments and pair record
    std::vector<R8> Ga, Gb, E, fn, image, F, mag, rhs;
    std::vector<Block> blocks;
    std::vector<char> active;
};

long long find_root(std::vector<long long>& parent, long long x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
}

// Group labels (a representative segment) of the active contacts: connected components of the segment graph.
void groups(const Contacts& S, std::vector<long long>& label, std::vector<long long>& parent) {
    for (int c = 0; c < S.C; ++c) parent[S.a[c]] = S.a[c], parent[S.b[c]] = S.b[c];
    for (int c = 0; c < S.C; ++c)
        if (S.active[c]) {
            const long long ra = find_root(parent, S.a[c]), rb = find_root(parent, S.b[c]);
            if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
        }
    for (int c = 0; c < S.C; ++c) label[c] = S.active[c] ? find_root(parent, S.a[c]) : -1;
}

// FrictionSystem.solve for the active contacts, group by group: each connected group's part of E^T B E is an
// independent block, assembled from the blocks in their order (the entries get NumPy's sums) and solved densely.
void solve_active(Contacts& S, std::vector<long long>& label, std::vector<long long>& parent) {
    groups(S, label, parent);
    std::fill(S.F.begin(), S.F.end(), 0.0);
    std::vector<int> order;  // active contacts by group, ascending within a group
    for (int c = 0; c < S.C; ++c)
        if (S.active[c]) order.push_back(c);
    std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return label[x] < label[y]; });
    std::vector<int> group_of(S.C, -1), pos(S.C, -1), start;
    for (size_t m = 0; m < order.size(); ++m) {
        if (m == 0 || label[order[m]] != label[order[m - 1]]) start.push_back((int)m);
        group_of[order[m]] = (int)start.size() - 1;
        pos[order[m]] = (int)m - start.back();
    }
    start.push_back((int)order.size());
    const int G = (int)start.size() - 1;
    std::vector<std::vector<R8>> A(G);
    for (int g = 0; g < G; ++g) A[g].assign((size_t)4 * (start[g + 1] - start[g]) * (start[g + 1] - start[g]), 0.0);
    for (const Block& bl : S.blocks) {
        if (!S.active[bl.c1] || !S.active[bl.c2]) continue;
        const int g = group_of[bl.c1], n = 2 * (start[g + 1] - start[g]);  // c1 and c2 share a segment: one group
        for (int i = 0; i < 2; ++i)
            for (int j = 0; j < 2; ++j) A[g][(size_t)(2 * pos[bl.c1] + i) * n + 2 * pos[bl.c2] + j] += bl.v[2 * i + j];
    }
    std::vector<R8> y;
    for (int g = 0; g < G; ++g) {
        const int n = 2 * (start[g + 1] - start[g]);
        y.resize(n);
        for (int r = 0; r < n; ++r) y[r] = S.rhs[2 * order[start[g] + r / 2] + r % 2];
        const std::vector<R8> K0(A[g]), y0(y);
        if (!lu_solve(A[g], y, n)) {  // redundant constraints: the minimum-norm friction (as numpy.linalg.lstsq)
            y = y0;
            min_norm_solve(K0, y, n);
        }
        for (int m = 0; m < n / 2; ++m) {
            const int c = order[start[g] + m];
            const R8* E = &S.E[6 * (size_t)c];  // rows k, columns (e1, e2)
            for (int i = 0; i < 3; ++i) S.F[3 * c + i] = E[2 * i] * y[2 * m] + E[2 * i + 1] * y[2 * m + 1];
        }
    }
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
    for (int k = 0; k < 9; ++k) R.vir[k] = 0.0;
    R8 min_gap = INFINITY;
    long long worst = -1, contacts = 0;
    const R8* rec = nullptr;
    if (np_) {
        W.pairs.resize((size_t)PAIR_STRIDE * np_);
        over_range(W, np_, [&](long long k0, long long nk) {
            k_pairs(nk, W.pi.data() + k0, W.pj.data() + k0, R.pos, W.p.data(), Lx, Ly, Lz, off, P.l, P.f_rep, P.a_rep, P.f_att, P.a_att,
                    P.h_nor, W.pairs.data() + PAIR_STRIDE * k0);
        });
        over_range(W, F, [&](long long f0, long long nf) {
            const long long s0 = f0 * N;
            k_gather(nf * N, np_, W.ptr.data() + s0, W.entry.data(), W.pairs.data(), R.fn + 3 * s0, W.tn.data() + 3 * s0);
        });
        rec = W.pairs.data();
        for (long long k = 0; k < np_; ++k) {  // stress.pair_virial: each component summed in pair order
            const R8* o = rec + PAIR_STRIDE * k;
            for (int x = 0; x < 3; ++x)
                for (int y = 0; y < 3; ++y) R.vir[3 * x + y] += o[PAIR_S + x] * o[PAIR_F + y];
            const R8 h = o[PAIR_H];
            if (worst < 0 || (min_gap == min_gap && (h < min_gap || h != h))) min_gap = h, worst = k;  // np.argmin
            contacts += h < P.h_nor;
        }
    }
    over_range(W, F, [&](long long f0, long long nf) {
        const long long s0 = f0 * N, j0 = f0 * J;
        k_joints(nf, N, W.frame.data() + 9 * s0, P.r_eq, P.k_b, P.k_t, R.Y + 3 * j0, R.theta + j0, R.phi + j0);
        k_rates(nf * N, N, R.pos + 3 * s0, W.p.data() + 3 * s0, R.fn + 3 * s0, W.tn.data() + 3 * s0, R.Y + 3 * j0, shear, P.shape, P.c1,
                P.tm_perp, P.tm_diff, P.rm_perp, P.rm_diff, W.a.data() + 3 * s0, W.b.data() + 3 * s0);
    });

    // static friction on the candidates with h < h_fric, after the joint rule (drop_joint_duplicates)
    Contacts S;
    std::vector<long long> cand;
    if (np_ && P.mu > 0.0)
        for (long long k = 0; k < np_; ++k)
            if (rec[PAIR_STRIDE * k + PAIR_H] < P.h_fric) cand.push_back(k);
    if (!cand.empty()) {
        const int C0 = (int)cand.size();
        std::vector<char> keep(C0, 1);
        if (C0 >= 2) {
            struct Inc {
                long long own, other;
                int cid;
            };
            std::vector<Inc> inc;
            inc.reserve(2 * C0);
            for (int c = 0; c < C0; ++c) inc.push_back({W.pi[cand[c]], W.pj[cand[c]], c});
            for (int c = 0; c < C0; ++c) inc.push_back({W.pj[cand[c]], W.pi[cand[c]], c});
            std::stable_sort(inc.begin(), inc.end(), [](const Inc& x, const Inc& y) { return x.own != y.own ? x.own < y.own : x.other < y.other; });
            for (int e = 0; e + 1 < 2 * C0; ++e)
                if (inc[e + 1].own == inc[e].own && inc[e + 1].other == inc[e].other + 1 && inc[e + 1].other / N == inc[e].other / N) {
                    const int c1 = inc[e].cid, c2 = inc[e + 1].cid;
                    const R8 h1 = rec[PAIR_STRIDE * cand[c1] + PAIR_H], h2 = rec[PAIR_STRIDE * cand[c2] + PAIR_H];
                    keep[h2 > h1 + JOINT_TIE ? c2 : c1] = 0;
                }
        }
        for (int c = 0; c < C0; ++c)
            if (keep[c]) S.k.push_back(cand[c]);
    }
    S.C = (int)S.k.size();
    const int C = S.C, D = 2 * C;
    std::vector<long long> label(C), parent(M), touched;  // touched: the fibers of the contacts' segments
    if (C) {
        std::vector<char> mark(F, 0);
        for (int c = 0; c < C; ++c)
            for (long long s : {W.pi[S.k[c]], W.pj[S.k[c]]})
                mark[s / N] = 1;
        for (int f = 0; f < F; ++f)
            if (mark[f]) touched.push_back(f);
        S.a.resize(C), S.b.resize(C), S.Ga.resize(3 * C), S.Gb.resize(3 * C), S.E.resize(6 * C), S.fn.resize(C), S.image.resize(C);
        S.F.assign(3 * C, 0.0), S.mag.resize(C), S.rhs.resize(D), S.active.assign(C, 1);
        for (int c = 0; c < C; ++c) {
            const R8* o = rec + PAIR_STRIDE * S.k[c];
            S.a[c] = W.pi[S.k[c]];
            S.b[c] = W.pj[S.k[c]];
            const V n = ld(o + PAIR_N, 0), pa = ld(W.p.data(), S.a[c]), pb = ld(W.p.data(), S.b[c]);
            const R8 half_g = 0.5 * o[PAIR_G];
            st(S.Ga.data(), c, fp::add(fp::scale(o[PAIR_U], pa), fp::scale(half_g, n)));  // Eqs. 2.117-2.118
            st(S.Gb.data(), c, fp::sub(fp::scale(o[PAIR_T], pb), fp::scale(half_g, n)));
            S.fn[c] = fp::normal_force_eq44(o[PAIR_H], P.f_rep, P.a_rep, P.f_att, P.a_att);
            S.image[c] = o[PAIR_CZ] * shear * Lz;  // the partner's image moves with its LE box (D6)
            // tangent_basis (D10): the coordinate axis least aligned with n, made normal to n
            const R8 an[3] = {fabs(n.x), fabs(n.y), fabs(n.z)};
            const int ax = (an[1] < an[0]) ? ((an[2] < an[1]) ? 2 : 1) : ((an[2] < an[0]) ? 2 : 0);
            const R8 nk = comp(n, ax);
            V e1 = fp::v3<R8>((ax == 0 ? 1.0 : 0.0) - nk * n.x, (ax == 1 ? 1.0 : 0.0) - nk * n.y, (ax == 2 ? 1.0 : 0.0) - nk * n.z);
            const R8 en = fp::norm3(e1);
            e1 = fp::v3<R8>(e1.x / en, e1.y / en, e1.z / en);
            const V e2 = fp::cross(n, e1);
            R8* E = &S.E[6 * (size_t)c];
            E[0] = e1.x, E[1] = e2.x, E[2] = e1.y, E[3] = e2.y, E[4] = e1.z, E[5] = e2.z;
        }
        // the blocks of E^T B E: every ordered pair of incidences on one segment, segments ascending, incidences
        // in the order of concatenate([a, b]) (np.add.at in FrictionSystem's order)
        S.blocks.clear();
        std::vector<long long> start(M + 1, 0), inc(2 * C);
        for (int e = 0; e < 2 * C; ++e) ++start[(e < C ? S.a[e] : S.b[e - C]) + 1];
        for (int n = 0; n < M; ++n) start[n + 1] += start[n];
        std::vector<long long> fill(start.begin(), start.end() - 1);
        for (int e = 0; e < 2 * C; ++e) inc[fill[e < C ? S.a[e] : S.b[e - C]]++] = e;
        for (int s = 0; s < M; ++s) {
            if (start[s + 1] == start[s]) continue;
            const V ps = ld(W.p.data(), s);
            const M3 Ai = ti(P.tm_perp, P.tm_par, ps), Ci = ti(P.rm_perp, P.rm_par, ps);
            for (long long x = start[s]; x < start[s + 1]; ++x)
                for (long long y = start[s]; y < start[s + 1]; ++y) {
                    const long long e1 = inc[x], e2 = inc[y];
                    const int c1 = (int)(e1 % C), c2 = (int)(e2 % C);
                    const R8 sg = (e1 < C ? 1.0 : -1.0) * (e2 < C ? 1.0 : -1.0);
                    M3 G1 = skew(e1 < C ? ld(S.Ga.data(), c1) : ld(S.Gb.data(), c1));
                    for (int k = 0; k < 9; ++k) G1.a[k] = P.c1 * G1.a[k];
                    const M3 G2 = skew(e2 < C ? ld(S.Ga.data(), c2) : ld(S.Gb.data(), c2));
                    const M3 T = mul(mul(G1, Ci), G2);
                    M3 K;
                    for (int k = 0; k < 9; ++k) K.a[k] = (Ai.a[k] - T.a[k]) * sg;
                    const R8 *E1 = &S.E[6 * (size_t)c1], *E2 = &S.E[6 * (size_t)c2];
                    Block bl{c1, c2, {0.0, 0.0, 0.0, 0.0}};
                    for (int i = 0; i < 2; ++i)
                        for (int j = 0; j < 2; ++j)
                            for (int k = 0; k < 3; ++k)
                                for (int l = 0; l < 3; ++l) bl.v[2 * i + j] += E1[2 * k + i] * K.a[3 * k + l] * E2[2 * l + j];
                    S.blocks.push_back(bl);
                }
        }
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
            for (int c = 0; c < C; ++c) {  // FlexibleModel.contact_velocity, then FrictionSystem.rhs
                const V Ga = ld(S.Ga.data(), c), Gb = ld(S.Gb.data(), c);
                V ub = ld(W.a1.data(), S.b[c]);
                ub.x -= S.image[c];
                const V du = fp::sub(fp::sub(fp::add(ld(W.a1.data(), S.a[c]), fp::cross(ld(W.b1.data(), S.a[c]), Ga)), ub),
                                     fp::cross(ld(W.b1.data(), S.b[c]), Gb));
                const R8* E = &S.E[6 * (size_t)c];
                for (int i = 0; i < 2; ++i) S.rhs[2 * c + i] = -((E[i] * du.x + E[2 + i] * du.y) + E[4 + i] * du.z);
            }
            // static_friction: solve, then break the largest violator of each group, until none violates
            std::fill(S.active.begin(), S.active.end(), 1);
            passes = 0;
            while (true) {
                solve_active(S, label, parent);
                ++passes;
                bool any = false;
                for (int c = 0; c < C; ++c) {
                    S.mag[c] = fp::norm3(ld(S.F.data(), c));
                    any |= S.active[c] && S.mag[c] > P.mu * fabs(S.fn[c]);
                }
                if (!any) break;
                groups(S, label, parent);
                std::vector<int> worst_of(M, -1);
                for (int c = 0; c < C; ++c)
                    if (S.active[c] && S.mag[c] > P.mu * fabs(S.fn[c])) {
                        int& wc = worst_of[label[c]];
                        if (wc < 0 || S.mag[c] > S.mag[wc]) wc = c;
                    }
                for (int c = 0; c < C; ++c)
                    if (S.active[c] && worst_of[label[c]] == c) S.active[c] = 0;
            }
            held = 0;
            for (int c = 0; c < C; ++c) {
                if (!S.active[c]) S.F[3 * c] = S.F[3 * c + 1] = S.F[3 * c + 2] = 0.0;
                held += S.active[c];
            }
            // contact_loads in np.bincount's order: every contact's a side, then every b side
            std::memset(R.ff, 0, sizeof(R8) * 3 * M);
            std::fill(W.tf.begin(), W.tf.end(), 0.0);
            for (int c = 0; c < C; ++c) {
                const V Fc = ld(S.F.data(), c);
                st(R.ff, S.a[c], fp::add(ld(R.ff, S.a[c]), Fc));
                st(W.tf.data(), S.a[c], fp::add(ld(W.tf.data(), S.a[c]), fp::cross(ld(S.Ga.data(), c), Fc)));
            }
            for (int c = 0; c < C; ++c) {
                const V Fc = fp::neg(ld(S.F.data(), c));
                st(R.ff, S.b[c], fp::add(ld(R.ff, S.b[c]), Fc));
                st(W.tf.data(), S.b[c], fp::add(ld(W.tf.data(), S.b[c]), fp::cross(ld(S.Gb.data(), c), Fc)));
            }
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
    if (C) {  // + stress.pair_virial of the friction forces, summed on its own first
        R8 fv[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
        for (int c = 0; c < C; ++c) {
            const R8* o = rec + PAIR_STRIDE * S.k[c];
            for (int x = 0; x < 3; ++x)
                for (int y = 0; y < 3; ++y) fv[3 * x + y] += o[PAIR_S + x] * S.F[3 * c + y];
        }
        for (int k = 0; k < 9; ++k) R.vir[k] = R.vir[k] + fv[k];
    }
    over_range(W, F, [&](long long f0, long long nf) {
        const long long s0 = 3 * f0 * N;
        k_joint_velocity(nf * N, N, W.p.data() + s0, R.Xn + 3 * f0 * J, W.u0.data() + s0, W.w0.data() + s0, P.c0, P.tm_perp, P.tm_diff,
                         P.rm_perp, P.rm_diff, R.u + s0, R.w + s0);
    });
    R8 jv[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};  // joint_virial: sum (r_k - r_(k-1)) X_k
    for (int f = 0; f < F; ++f)
        for (int k = 0; k < J; ++k) {
            const V d = fp::scale(P.l, fp::add(ld(W.p.data(), (long long)f * N + k), ld(W.p.data(), (long long)f * N + k + 1)));
            const V x = ld(R.Xn, (long long)f * J + k);
            for (int a = 0; a < 3; ++a)
                for (int b = 0; b < 3; ++b) jv[3 * a + b] += comp(d, a) * comp(x, b);
        }
    for (int k = 0; k < 9; ++k) R.vir[k] = R.vir[k] + jv[k];
    R.info[I_MIN_GAP] = min_gap;
    R.info[I_WORST_I] = worst >= 0 ? (R8)W.pi[worst] : -1.0;
    R.info[I_WORST_J] = worst >= 0 ? (R8)W.pj[worst] : -1.0;
    R.info[I_CONTACTS] = (R8)contacts;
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

// Steps of one replica (NumpyFlexibleBackend._step); returns the number done and sets *bad on a failed check.
long long advance(const Params& P, Work& W, const Rep& R, long long step0, long long n_steps, bool history, const R8* rates,
                  const R8* box_targets, int* bad) {
    const int M = P.M, N = P.N, F = P.F;
    const R8 dt = P.dt;
    std::vector<R8> pnew(3 * (size_t)M);
    *bad = BAD_NONE;
    for (long long s = 0; s < n_steps; ++s) {
        const R8 rate = rates[s], next_rate = rates[s + 1];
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

struct Engine {
    Params P;
    int R;
    std::vector<Work> work;
    Engine(const double* p, int replicas) : P(p), R(replicas), work(replicas) {
        int threads = 1;
#ifdef _OPENMP
        threads = omp_get_max_threads();
#endif
        for (auto& w : work) {
            prepare(P, w);
            w.threads = (replicas == 1 && P.M >= THREAD_MIN_SEGMENTS) ? threads : 1;
        }
    }
};

}  // namespace fpf

using namespace fpf;

extern "C" {
// arrays (20 pointers): position, quaternion, velocity_prev, quaternion_rate_prev, unwrap_shift, box, le_offset,
// strain, center_of_mass, joint_force (the FlexibleState), then u, omega, X, Y, theta, phi, normal_force,
// friction_force, virial (R, 9), info (R, I_STRIDE) (the Evaluation)
void* fpf_create(const double* params, int replicas) { return new Engine(params, replicas); }
void fpf_destroy(void* h) { delete static_cast<Engine*>(h); }
int fpf_param_count() { return P_COUNT; }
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
        Rep v = replica_view(E.P, arrays, r);
        Work& W = E.work[r];
        W.built = false;
        k_frames(E.P.M, v.q, W.frame.data(), W.p.data());
        if (E.P.needs_pairs) build_list(E.P, W, v);
        W.shear = rate;
        evaluate(E.P, W, v, rate, true);
    }
}

// Advance every replica by n_steps from step0: rates (n_steps + 1) are the shear rates of steps step0 .. step0 +
// n_steps, box_targets (n_steps, 3) the protocol's box after each step (NaN: none). outcome (R, O_STRIDE): steps
// done, the failed check (Bad), list builds.
void fpf_advance(void* h, double** arrays, long long step0, long long n_steps, int history, const double* rates,
                 const double* box_targets, long long* outcome) {
    Engine& E = *static_cast<Engine*>(h);
    auto one = [&](int r) {
        Rep v = replica_view(E.P, arrays, r);
        Work& W = E.work[r];
        const long long b0 = W.builds;
        int bad = 0;
        outcome[O_STRIDE * r + O_STEPS] = advance(E.P, W, v, step0, n_steps, history != 0, rates, box_targets, &bad);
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
