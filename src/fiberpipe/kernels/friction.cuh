// Static friction of the linked-fiber model (engine/friction.py) over raw scratch, in phases split over a replica's
// threads (Phases: the CPU engine's SerialPhases, the device block's BlockPhases): shared by the CPU engine
// (host_flexible.cpp) and the device step (flexible_step.cu), so both make the same contact, Coulomb and group
// decisions with the same sums, however many threads share the work.
//
//   friction_setup   of the candidates (friction_candidates: pairs with h < h_fric), the joint rule (drop_joint_duplicates,
//                    JOINT_TIE; per candidate), the kept contacts (a stable compaction by a scan) and their incidences
//                    per segment (atomic slots, scans over the segments, sorted per segment), the contact geometry
//                    (lever arms Eqs. 2.117-2.118, tangent basis, the LE image velocity; per contact) and the 2 x 2
//                    blocks of E^T B E (per incidence: its row of blocks)
//   friction_rhs     FrictionSystem.rhs from the segment velocities (contact_velocity; per contact)
//   coulomb_passes   static_friction: the connected groups of the contacts (first_groups: union-find per contact,
//                    numbered by root with scans, sorted per group), each solved densely (per group, a large one
//                    per team: LU with partial pivoting; minimum-norm least squares when singular) and its largest
//                    violator found; each violator broken and only its group split anew (next_groups: per group,
//                    numbered by scans) and solved again, until none violates
//   friction_loads   contact_loads in np.bincount's order (per segment)
//
// The scratch has fixed capacities (contacts, blocks, the dense entries of the groups solved in one pass); a call
// that would exceed one returns false, and the caller grows the scratch and repeats (never a silently wrong load).
#pragma once

namespace fpf {
constexpr R8 EPSILON = 2.220446049250313080847e-16;  // numpy.finfo(float64).eps

FP_HD fp::M3 skew(const V& v) {  // friction.skew
    fp::M3 m;
    m.a[0] = 0.0, m.a[1] = -v.z, m.a[2] = v.y;
    m.a[3] = v.z, m.a[4] = 0.0, m.a[5] = -v.x;
    m.a[6] = -v.y, m.a[7] = v.x, m.a[8] = 0.0;
    return m;
}

// Control words of a FrictionWork, shared by the threads of a block (each thread holds its own copy of the struct)
enum FrictionCount { F_C = 0, F_B, F_G, F_ANY, F_BAD, F_PASSES, F_HELD, F_LIST, F_BIG, F_BROKEN, F_NEXT, F_CONTROL };

// The connected groups of a Coulomb pass: group g holds the contacts order[start[g] .. start[g] + size[g]) in
// ascending contact order (its matrix's row order, as FrictionSystem's); dirty[g]: it is new (the first pass, or a
// part of a group that had a break), so it is solved
struct GroupList {
    long long *start, *size, *dirty;
};

struct FrictionWork {
    long long contact_cap, block_cap, dense_cap;  // capacities (dense: the entries of all groups solved in one pass)
    long long* n;                                 // F_CONTROL counts and flags (FrictionCount)
    // per contact (contact_cap): pair record, segments, state, label (its group's smallest segment); order (with the
    // group lists, n[F_LIST] the current one), group_of and gpos (its group and place there), tmp (a group's
    // contacts while it is split); per group: gdense (its matrix's place in A), gworst (its largest violator, or -1);
    // big: the dirty groups of a pass left to teams (n[F_BIG] of them, in any order)
    long long *k, *a, *b, *active, *label, *order, *group_of, *gpos, *tmp, *gdense, *gworst, *big;
    GroupList list[2];
    R8 *Ga, *Gb, *E, *fn, *image, *F, *mag, *rhs, *y, *y0, *x;  // y, y0, x: 2 contact_cap
    long long *bc1, *bc2;                                        // per block (block_cap)
    R8* bv;                                                      // 4 per block
    // per segment (M; only the contacts' segments are set): union-find parent, group of a root, incidences (deg,
    // their start istart in inc, their blocks' start bseg); per incidence (2 contact_cap: a sides, then b sides):
    // its place xloc among its segment's, inc the incidences segment by segment (ascending); chunk: a scan's scratch
    long long *parent, *gid, *deg, *istart, *bseg, *xloc, *inc, *chunk;
    R8 *A, *K0, *V;  // dense_cap each: the groups' matrices and copies
};

// A team of threads sharing one item of a phase (a large group's dense solve): thread `lane` of `lanes`, sync() their
// barrier (with memory ordering among them). SoloTeam: one thread, the CPU engine's and each small group's.
struct SoloTeam {
    int lane = 0, lanes = 1;
    FP_HD void sync() const {}
};

// The phases of a solve over a replica's threads: over(n, body) runs body(i) for i < n, split over the threads, then
// waits for all; teams(n, body) runs body(i, team) for i < n, each item on one team of threads (Phases::Team), then
// waits; one(body) runs body on one thread, then waits; scan(x, n, chunk) makes x[0, n) its inclusive prefix sums
// (chunk: SUM_CHUNKS + 1 scratch). The CPU engine runs them in sequence (SerialPhases), the device step over a block
// (flexible_step.cu BlockPhases); every phase writes disjoint items, so the bits do not depend on the split.
struct SerialPhases {
    typedef SoloTeam Team;
    template <class Body> FP_HD void over(long long n, Body&& body) const {
        for (long long i = 0; i < n; ++i) body(i);
    }
    template <class Body> FP_HD void teams(long long n, Body&& body) const {
        for (long long i = 0; i < n; ++i) body(i, SoloTeam{});
    }
    template <class Body> FP_HD void one(Body&& body) const { body(); }
    FP_HD void scan(long long* x, long long n, long long*) const {  // x[0, n) -> its inclusive prefix sums
        for (long long i = 1; i < n; ++i) x[i] += x[i - 1];
    }
};

// carve (or, with null bases, only measure) the scratch of S's contact and block capacities for M segments from rb /
// ib; sizes (2) get the reals and integers it takes (the dense matrices: place_dense)
FP_HD void carve_friction(FrictionWork& S, long long M, R8* rb, long long* ib, long long* sizes) {
    long long r = 0, i = 0;
    auto R_ = [&](long long n) { R8* q = rb ? rb + r : nullptr; r += n; return q; };
    auto I_ = [&](long long n) { long long* q = ib ? ib + i : nullptr; i += n; return q; };
    const long long C = S.contact_cap;
    S.n = I_(F_CONTROL);
    S.k = I_(C), S.a = I_(C), S.b = I_(C), S.active = I_(C), S.order = I_(C), S.group_of = I_(C), S.gpos = I_(C);
    S.tmp = I_(C), S.gdense = I_(C), S.gworst = I_(C), S.label = I_(C), S.big = I_(C);
    for (GroupList& L : S.list) L.start = I_(C), L.size = I_(C), L.dirty = I_(C);
    S.Ga = R_(3 * C), S.Gb = R_(3 * C), S.E = R_(6 * C), S.fn = R_(C), S.image = R_(C), S.F = R_(3 * C), S.mag = R_(C);
    S.rhs = R_(2 * C), S.y = R_(2 * C), S.y0 = R_(2 * C), S.x = R_(2 * C);
    S.bc1 = I_(S.block_cap), S.bc2 = I_(S.block_cap), S.bv = R_(4 * S.block_cap);
    S.parent = I_(M), S.gid = I_(M), S.deg = I_(M), S.istart = I_(M), S.bseg = I_(M);
    S.xloc = I_(2 * C), S.inc = I_(2 * C), S.chunk = I_(SUM_CHUNKS + 1);
    sizes[0] = r, sizes[1] = i;
}

// the dense matrices (3 dense_cap reals from base), apart from the rest so that they can grow alone
FP_HD void place_dense(FrictionWork& S, R8* base) { S.A = base, S.K0 = base + S.dense_cap, S.V = base + 2 * S.dense_cap; }

// LU with partial pivoting (the first largest pivot, as LAPACK's getf2); false if a pivot is exactly zero. Over a
// team: every lane finds the pivot (the same loads, the same answer), the rows are swapped and eliminated split over
// the lanes (each entry gets the same operations in the same order as on one thread), the back substitution is the
// first lane's (its sums in the serial order).
template <class Team> FP_HD bool lu_solve(R8* A, R8* b, int n, const Team& t) {
    for (int k = 0; k < n; ++k) {
        int piv = k;
        R8 best = fabs(A[(long long)k * n + k]);
        for (int r = k + 1; r < n; ++r)
            if (fabs(A[(long long)r * n + k]) > best) best = fabs(A[(long long)r * n + k]), piv = r;
        if (best == 0.0) {  // singular, unless the column holds NaN (which then propagates, as in LAPACK)
            bool nan = false;
            for (int r = k; r < n; ++r) nan |= A[(long long)r * n + k] != A[(long long)r * n + k];
            if (!nan) return false;
        }
        t.sync();  // every lane has read column k (the elimination overwrites it with the multipliers)
        if (piv != k) {
            for (int c = t.lane; c < n; c += t.lanes) {
                const R8 v = A[(long long)k * n + c];
                A[(long long)k * n + c] = A[(long long)piv * n + c], A[(long long)piv * n + c] = v;
            }
            if (t.lane == 0) {
                const R8 v = b[k];
                b[k] = b[piv], b[piv] = v;
            }
            t.sync();
        }
        const R8 inv = 1.0 / A[(long long)k * n + k];
        for (int r = k + 1 + t.lane; r < n; r += t.lanes) {
            const R8 f = A[(long long)r * n + k] * inv;
            if (f == 0.0) continue;
            A[(long long)r * n + k] = f;
            for (int c = k + 1; c < n; ++c) A[(long long)r * n + c] -= f * A[(long long)k * n + c];
            b[r] -= f * b[k];
        }
        t.sync();
    }
    if (t.lane == 0)
        for (int r = n - 1; r >= 0; --r) {
            R8 s = b[r];
            for (int c = r + 1; c < n; ++c) s -= A[(long long)r * n + c] * b[c];
            b[r] = s / A[(long long)r * n + r];
        }
    t.sync();
    return true;
}

// Minimum-norm least squares of a symmetric system K y = b (numpy.linalg.lstsq with rcond = eps max(n, n)): cyclic
// Jacobi eigen-decomposition of A (a copy of K, overwritten) with eigenvectors V, |lambda| below rcond * max |lambda|
// dropped; x: scratch of n. b gets the solution.
FP_HD void min_norm_solve(R8* A, R8* V, R8* x, R8* b, int n) {
    for (long long e = 0; e < (long long)n * n; ++e) V[e] = 0.0;
    for (int k = 0; k < n; ++k) V[(long long)k * n + k] = 1.0;
    for (int sweep = 0; sweep < 100; ++sweep) {
        R8 off = 0.0, diag = 0.0;
        for (int r = 0; r < n; ++r)
            for (int c = 0; c < n; ++c) {
                const R8 v = A[(long long)r * n + c] * A[(long long)r * n + c];
                if (r == c) diag += v;
                else off += v;
            }
        if (off <= 1e-30 * diag) break;
        for (int p = 0; p < n; ++p)
            for (int q = p + 1; q < n; ++q) {
                const R8 apq = A[(long long)p * n + q];
                if (apq == 0.0) continue;
                const R8 tau = (A[(long long)q * n + q] - A[(long long)p * n + p]) / (2.0 * apq);
                const R8 t = (tau >= 0.0 ? 1.0 : -1.0) / (fabs(tau) + sqrt(1.0 + tau * tau));
                const R8 c = 1.0 / sqrt(1.0 + t * t), s = t * c;
                for (int k = 0; k < n; ++k) {  // A <- A G (columns p, q)
                    const R8 akp = A[(long long)k * n + p], akq = A[(long long)k * n + q];
                    A[(long long)k * n + p] = c * akp - s * akq;
                    A[(long long)k * n + q] = s * akp + c * akq;
                }
                for (int k = 0; k < n; ++k) {  // A <- G^T A (rows p, q)
                    const R8 apk = A[(long long)p * n + k], aqk = A[(long long)q * n + k];
                    A[(long long)p * n + k] = c * apk - s * aqk;
                    A[(long long)q * n + k] = s * apk + c * aqk;
                }
                for (int k = 0; k < n; ++k) {
                    const R8 vkp = V[(long long)k * n + p], vkq = V[(long long)k * n + q];
                    V[(long long)k * n + p] = c * vkp - s * vkq;
                    V[(long long)k * n + q] = s * vkp + c * vkq;
                }
            }
    }
    R8 top = 0.0;
    for (int k = 0; k < n; ++k) top = fp::np_max(top, fabs(A[(long long)k * n + k]));
    const R8 cut = EPSILON * n * top;
    for (int r = 0; r < n; ++r) x[r] = 0.0;
    for (int k = 0; k < n; ++k) {
        const R8 lam = A[(long long)k * n + k];
        if (fabs(lam) <= cut) continue;
        R8 proj = 0.0;
        for (int r = 0; r < n; ++r) proj += V[(long long)r * n + k] * b[r];
        for (int r = 0; r < n; ++r) x[r] += V[(long long)r * n + k] * (proj / lam);
    }
    for (int r = 0; r < n; ++r) b[r] = x[r];
}

// Union-find over segments whose every link points to a smaller segment, so a root is its group's smallest segment.
// find_root halves the path as it goes (each write an ancestor's index: safe while other threads unite); unite hooks
// the larger of two roots under the smaller by compare-and-swap, retrying from the new parent when another thread
// hooked it first (ECL-CC's scheme): the same groups and roots however many threads unite, in any order.
FP_HD long long find_root(long long* parent, long long x) {
    long long up = load_shared(parent + x);
    while (up != x) {
        const long long upper = load_shared(parent + up);
        if (upper != up) store_shared(parent + x, upper);
        x = up, up = upper;
    }
    return x;
}

FP_HD void unite(long long* parent, long long a, long long b) {
    long long ra = find_root(parent, a), rb = find_root(parent, b);
    while (ra != rb) {
        if (ra > rb) {
            const long long t = ra;
            ra = rb, rb = t;
        }
        const long long was = compare_swap(parent + rb, rb, ra);  // hook rb under ra if rb is still a root
        if (was == rb) return;
        rb = find_root(parent, was);
        ra = find_root(parent, ra);
    }
}

// the index of the listed pair (i, j), i < j, in the (i, j)-sorted pairs [lo, hi) of cand (pair indices), or -1
FP_HD long long find_pair(const long long* pi, const long long* pj, const long long* cand, long long n, long long i, long long j) {
    long long lo = 0, hi = n;
    while (lo < hi) {
        const long long mid = (lo + hi) / 2, k = cand[mid];
        if (pi[k] < i || (pi[k] == i && pj[k] < j)) lo = mid + 1;
        else hi = mid;
    }
    return lo < n && pi[cand[lo]] == i && pj[cand[lo]] == j ? lo : -1;
}

// The friction candidates among the pairs [lo, hi) (records rec): those with h < h_fric when mu > 0, counted and,
// where out is given, written from out on in pair order (the device makes the list in chunks side by side)
FP_HD long long friction_candidates(const Params& P, const R8* rec, long long lo, long long hi, long long* out) {
    long long n = 0;
    if (P.mu > 0.0)
        for (long long k = lo; k < hi; ++k)
            if (rec[PAIR_STRIDE * k + PAIR_H] < P.h_fric) {
                if (out) out[n] = k;
                ++n;
            }
    return n;
}

// the segment of incidence e of C contacts (a sides, then b sides: the order of concatenate([a, b]))
FP_HD long long incidence_segment(const FrictionWork& S, long long C, long long e) { return e < C ? S.a[e] : S.b[e - C]; }

// The contacts of an evaluation from the C0 candidates in S.k (friction_candidates of the listed pairs: records rec,
// segments pi < pj sorted by (i, j)): the joint rule, their geometry and the blocks of E^T B E. p: the axes; shear,
// Lz: the LE image velocity. False if the blocks exceed their capacity (the contacts fit: contact_cap >= pairs).
//
// The blocks of E^T B E are every ordered pair of incidences on one segment (the 2 x 2 B_cd of contacts c, d
// sharing it), stored segment by segment, the incidences of a segment in the order of concatenate([a, b]); an entry
// of a group's matrix is one block (c != d share one segment) or the sum of two (the diagonal: segments a and b),
// so its value does not depend on the order in which the blocks are added (FrictionSystem's np.add.at order).
template <class Phases>
FP_HD bool friction_setup(const Params& P, FrictionWork& S, long long C0, const R8* rec, const long long* pi, const long long* pj,
                          const R8* p, R8 shear, R8 Lz, const Phases& ph) {
    const long long N = P.N, M = P.M;
    long long* const n = S.n;
    // drop_joint_duplicates: a segment ``own`` touching both x and x + 1 of one fiber keeps the upper contact when
    // the gaps tie within JOINT_TIE, else the closer (every such couple decided on its own, in any order)
    ph.over(C0, [&](long long c) { S.active[c] = 1; });
    ph.over(C0, [&](long long c1) {
        for (int side = 0; side < 2; ++side) {
            const long long own = side ? pj[S.k[c1]] : pi[S.k[c1]], other = side ? pi[S.k[c1]] : pj[S.k[c1]], next = other + 1;
            if (next / N != other / N || next == own) continue;
            const long long c2 = find_pair(pi, pj, S.k, C0, own < next ? own : next, own < next ? next : own);
            if (c2 < 0) continue;
            const R8 h1 = rec[PAIR_STRIDE * S.k[c1] + PAIR_H], h2 = rec[PAIR_STRIDE * S.k[c2] + PAIR_H];
            store_shared(S.active + (h2 > h1 + JOINT_TIE ? c2 : c1), 0);  // two couples may drop one contact: the same 0
        }
    });
    // the kept contacts in candidate order (a stable compaction: tmp their places + 1, order a copy)
    ph.over(C0, [&](long long c) { S.tmp[c] = S.active[c]; });
    ph.scan(S.tmp, C0, S.chunk);
    ph.over(C0, [&](long long c) {
        if (S.active[c]) S.order[S.tmp[c] - 1] = S.k[c];
    });
    const long long C = C0 ? S.tmp[C0 - 1] : 0;
    ph.over(M, [&](long long s) { S.deg[s] = 0; });
    ph.over(C, [&](long long c) { S.k[c] = S.order[c], S.a[c] = pi[S.order[c]], S.b[c] = pj[S.order[c]]; });
    // the incidences segment by segment (segments ascending, a segment's in the order of concatenate([a, b])), the
    // place of every segment's blocks
    ph.over(2 * C, [&](long long e) { S.xloc[e] = fetch_add(S.deg + incidence_segment(S, C, e), 1); });
    ph.over(M, [&](long long s) { S.istart[s] = S.deg[s], S.bseg[s] = S.deg[s] * S.deg[s]; });
    ph.scan(S.istart, M, S.chunk);
    ph.scan(S.bseg, M, S.chunk);
    ph.over(M, [&](long long s) { S.istart[s] -= S.deg[s], S.bseg[s] -= S.deg[s] * S.deg[s]; });
    const long long blocks = M ? S.bseg[M - 1] + S.deg[M - 1] * S.deg[M - 1] : 0;  // (read after the last change)
    ph.one([&] { n[F_C] = C, n[F_B] = blocks, n[F_BAD] = blocks > S.block_cap; });
    if (n[F_BAD]) return false;
    ph.over(2 * C, [&](long long e) { S.inc[S.istart[incidence_segment(S, C, e)] + S.xloc[e]] = e; });
    ph.over(M, [&](long long s) {
        long long* const row = S.inc + S.istart[s];
        sort_ascending(row, S.deg[s]);
        for (long long q = 0; q < S.deg[s]; ++q) S.xloc[row[q]] = q;
    });
    ph.over(C, [&](long long c) {
        const R8* o = rec + PAIR_STRIDE * S.k[c];
        const V nv = ld(o + PAIR_N, 0), pa = ld(p, S.a[c]), pb = ld(p, S.b[c]);
        const R8 half_g = 0.5 * o[PAIR_G];
        st(S.Ga, c, fp::add(fp::scale(o[PAIR_U], pa), fp::scale(half_g, nv)));  // Eqs. 2.117-2.118
        st(S.Gb, c, fp::sub(fp::scale(o[PAIR_T], pb), fp::scale(half_g, nv)));
        S.fn[c] = fp::normal_force_eq44(o[PAIR_H], P.f_rep, P.a_rep, P.f_att, P.a_att, P.h_min);
        S.image[c] = o[PAIR_CZ] * shear * Lz;  // the partner's image moves with its LE box (D6)
        // tangent_basis (D10): the coordinate axis least aligned with n, made normal to n
        const R8 an[3] = {fabs(nv.x), fabs(nv.y), fabs(nv.z)};
        const int ax = (an[1] < an[0]) ? ((an[2] < an[1]) ? 2 : 1) : ((an[2] < an[0]) ? 2 : 0);
        const R8 nk = comp(nv, ax);
        V e1 = fp::v3<R8>((ax == 0 ? 1.0 : 0.0) - nk * nv.x, (ax == 1 ? 1.0 : 0.0) - nk * nv.y, (ax == 2 ? 1.0 : 0.0) - nk * nv.z);
        const R8 en = fp::norm3(e1);
        e1 = fp::v3<R8>(e1.x / en, e1.y / en, e1.z / en);
        const V e2 = fp::cross(nv, e1);
        R8* E = S.E + 6 * c;
        E[0] = e1.x, E[1] = e2.x, E[2] = e1.y, E[3] = e2.y, E[4] = e1.z, E[5] = e2.z;
    });
    // the row of blocks of incidence e1: (e1, e2) for every incidence e2 of its segment
    ph.over(2 * C, [&](long long e1) {
        const long long s = incidence_segment(S, C, e1), d = S.deg[s], c1 = e1 % C;
        const V ps = ld(p, s);
        const fp::M3 Ai = fp::ti_matrix(P.tm_perp, P.tm_par - P.tm_perp, ps), Ci = fp::ti_matrix(P.rm_perp, P.rm_par - P.rm_perp, ps);
        for (long long y = 0; y < d; ++y) {
            const long long e2 = S.inc[S.istart[s] + y], c2 = e2 % C;
            const R8 sg = (e1 < C ? 1.0 : -1.0) * (e2 < C ? 1.0 : -1.0);
            fp::M3 G1 = skew(e1 < C ? ld(S.Ga, c1) : ld(S.Gb, c1));
            for (int k = 0; k < 9; ++k) G1.a[k] = P.c1 * G1.a[k];
            const fp::M3 G2 = skew(e2 < C ? ld(S.Ga, c2) : ld(S.Gb, c2));
            const fp::M3 T = fp::m_mul(fp::m_mul(G1, Ci), G2);
            fp::M3 K;
            for (int k = 0; k < 9; ++k) K.a[k] = (Ai.a[k] - T.a[k]) * sg;
            const R8 *E1 = S.E + 6 * c1, *E2 = S.E + 6 * c2;
            const long long blk = S.bseg[s] + S.xloc[e1] * d + y;
            R8* v = S.bv + 4 * blk;
            for (int i = 0; i < 2; ++i)
                for (int j = 0; j < 2; ++j) {
                    v[2 * i + j] = 0.0;
                    for (int k = 0; k < 3; ++k)
                        for (int l = 0; l < 3; ++l) v[2 * i + j] += E1[2 * k + i] * K.a[3 * k + l] * E2[2 * l + j];
                }
            S.bc1[blk] = c1, S.bc2[blk] = c2;
        }
    });
    return true;
}

// FrictionSystem.rhs of every contact from the segment velocities u, omega (FlexibleModel.contact_velocity)
template <class Phases> FP_HD void friction_rhs(FrictionWork& S, const R8* u, const R8* w, const Phases& ph) {
    ph.over(S.n[F_C], [&](long long c) {
        const V Ga = ld(S.Ga, c), Gb = ld(S.Gb, c);
        V ub = ld(u, S.b[c]);
        ub.x -= S.image[c];
        const V du = fp::sub(fp::sub(fp::add(ld(u, S.a[c]), fp::cross(ld(w, S.a[c]), Ga)), ub), fp::cross(ld(w, S.b[c]), Gb));
        const R8* E = S.E + 6 * c;
        for (int i = 0; i < 2; ++i) S.rhs[2 * c + i] = -((E[i] * du.x + E[2 + i] * du.y) + E[4 + i] * du.z);
    });
}

// The contacts list[0 .. m) (ascending) but ``skip``, labelled (S.label), appended as groups to L from group G and
// contact place pos on (both advanced): numbered in the order of their first contact, each in ascending contact
// order, all dirty. list may not overlap order[pos ..).
FP_HD void number_groups(FrictionWork& S, const long long* list, long long m, long long skip, GroupList& L, long long& G, long long& pos) {
    for (long long q = 0; q < m; ++q) S.gid[S.label[list[q]]] = -1;
    const long long G0 = G;
    for (long long q = 0; q < m; ++q) {
        const long long c = list[q];
        if (c == skip) continue;
        long long& g = S.gid[S.label[c]];
        if (g < 0) g = G, L.size[G++] = 0;
        S.group_of[c] = g, S.gpos[c] = L.size[g]++;
    }
    for (long long g = G0; g < G; ++g) L.start[g] = pos, pos += L.size[g], L.dirty[g] = 1;
    for (long long q = 0; q < m; ++q)
        if (list[q] != skip) S.order[L.start[S.group_of[list[q]]] + S.gpos[list[q]]] = list[q];
}

// The connected parts of the contacts list[0 .. m) but ``skip`` (a group without its broken contact), labelled by
// their smallest segment (S.label; union-find on one thread); their number. The segments of one group are no
// other group's, so groups are split side by side.
FP_HD long long label_parts(FrictionWork& S, const long long* list, long long m, long long skip) {
    for (long long q = 0; q < m; ++q) S.parent[S.a[list[q]]] = S.a[list[q]], S.parent[S.b[list[q]]] = S.b[list[q]];
    for (long long q = 0; q < m; ++q)
        if (list[q] != skip) unite(S.parent, S.a[list[q]], S.b[list[q]]);
    for (long long q = 0; q < m; ++q) S.label[list[q]] = find_root(S.parent, S.a[list[q]]), S.gid[S.label[list[q]]] = -1;
    long long parts = 0;
    for (long long q = 0; q < m; ++q)
        if (list[q] != skip && S.gid[S.label[list[q]]] < 0) S.gid[S.label[list[q]]] = parts++;
    return parts;
}

// The dense storage of the dirty groups of L (G of them; a group of m contacts takes 4 m^2 entries): S.gdense[g] the
// place of group g's matrix, by a scan; returns the entries of all of them.
template <class Phases> FP_HD long long place_dense_groups(FrictionWork& S, const GroupList& L, long long G, const Phases& ph) {
    auto entries = [&](long long g) { return L.dirty[g] ? 4 * L.size[g] * L.size[g] : 0; };
    ph.over(G, [&](long long g) { S.gdense[g] = entries(g); });
    ph.scan(S.gdense, G, S.chunk);
    ph.over(G, [&](long long g) { S.gdense[g] -= entries(g); });
    return G ? S.gdense[G - 1] + entries(G - 1) : 0;
}

// The groups of the next pass, into the other group list, over the threads: a group without a violator kept as it is
// (clean: its system, hence its forces, are unchanged), one with a violator without its largest (broken, its force
// zero) and split into its connected parts (breaking can split a group) in its place; each group's parts counted
// (label_parts, per group), the new groups numbered by a scan of the counts (in the order of the old groups, a
// group's parts in the order of their first contacts), then the dense storage of the dirty groups. n[F_ANY]:
// a contact broke; n[F_BAD]: the dense storage exceeds dense_cap.
template <class Phases> FP_HD void next_groups(FrictionWork& S, const Phases& ph) {
    long long* const n = S.n;
    const GroupList& cur = S.list[n[F_LIST]];
    GroupList& nxt = S.list[1 - n[F_LIST]];
    const long long G = n[F_G];
    long long* const parts = S.gdense;  // the current groups' matrices are solved: their places hold the counts
    ph.over(G, [&](long long g) {
        const long long w = S.gworst[g];
        if (w < 0) {
            parts[g] = 1;
            return;
        }
        fetch_add(n + F_BROKEN, 1);
        S.active[w] = 0, S.F[3 * w] = S.F[3 * w + 1] = S.F[3 * w + 2] = 0.0;
        long long* const list = S.tmp + cur.start[g];
        for (long long q = 0; q < cur.size[g]; ++q) list[q] = S.order[cur.start[g] + q];
        parts[g] = label_parts(S, list, cur.size[g], w);
    });
    ph.scan(parts, G, S.chunk);
    ph.over(G, [&](long long g) {
        long long first = g ? parts[g - 1] : 0, pos = cur.start[g];
        if (g == G - 1) n[F_NEXT] = parts[g];
        if (S.gworst[g] < 0) nxt.start[first] = cur.start[g], nxt.size[first] = cur.size[g], nxt.dirty[first] = 0;
        else number_groups(S, S.tmp + cur.start[g], cur.size[g], S.gworst[g], nxt, first, pos);  // its parts fill its places
    });
    const long long Gn = G ? n[F_NEXT] : 0;
    const long long dense = place_dense_groups(S, nxt, Gn, ph);
    ph.one([&] {
        ++n[F_PASSES];
        n[F_ANY] = n[F_BROKEN] > 0, n[F_BROKEN] = 0, n[F_BIG] = 0;
        n[F_G] = Gn, n[F_LIST] = 1 - n[F_LIST], n[F_BAD] = dense > S.dense_cap;
    });
}

// The first pass's groups (group list 0, all dirty), over the threads: every contact united (lock-free union-find),
// labelled by its root, the groups numbered by root (a scan over the segments), each group's contacts placed through
// atomic slots and sorted (ascending: the matrix's row order), the dense storage of each group (place_dense_groups).
template <class Phases> FP_HD void first_groups(const Params& P, FrictionWork& S, const Phases& ph) {
    long long* const n = S.n;
    const long long C = n[F_C], M = P.M;
    GroupList& L = S.list[0];
    // a segment of several contacts is set by each of them, to the same value: shared stores (no data race)
    ph.over(C, [&](long long c) { S.active[c] = 1, store_shared(S.parent + S.a[c], S.a[c]), store_shared(S.parent + S.b[c], S.b[c]); });
    ph.over(C, [&](long long c) { unite(S.parent, S.a[c], S.b[c]); });
    ph.over(M, [&](long long s) { S.gid[s] = 0; });
    ph.over(C, [&](long long c) { S.label[c] = find_root(S.parent, S.a[c]), store_shared(S.gid + S.label[c], 1); });
    ph.scan(S.gid, M, S.chunk);  // a root's group + 1
    const long long G = M ? S.gid[M - 1] : 0;
    ph.over(G, [&](long long g) { L.size[g] = 0, L.dirty[g] = 1; });
    ph.over(C, [&](long long c) {
        S.group_of[c] = S.gid[S.label[c]] - 1;
        S.gpos[c] = fetch_add(L.size + S.group_of[c], 1);  // a slot; sorted below
    });
    ph.over(G, [&](long long g) { L.start[g] = L.size[g]; });
    ph.scan(L.start, G, S.chunk);
    ph.over(G, [&](long long g) { L.start[g] -= L.size[g]; });
    const long long dense = place_dense_groups(S, L, G, ph);
    ph.over(C, [&](long long c) { S.order[L.start[S.group_of[c]] + S.gpos[c]] = c; });
    ph.over(G, [&](long long g) {
        long long* const row = S.order + L.start[g];
        sort_ascending(row, L.size[g]);
        for (long long q = 0; q < L.size[g]; ++q) S.gpos[row[q]] = q;
    });
    ph.one([&] { n[F_G] = G, n[F_LIST] = 0, n[F_PASSES] = 0, n[F_HELD] = 0, n[F_BIG] = 0, n[F_BROKEN] = 0, n[F_BAD] = dense > S.dense_cap; });
}

// FrictionSystem.solve of group g of L over team t (a team for groups of at least P.team_contacts contacts, the
// Coulomb pass's stragglers: 23 contacts, a 46 x 46 system, at the flocculated chapter-4 state; one thread for the
// others): its matrix assembled from the blocks of its contacts' rows (a row per lane), solved densely (lu_solve; the
// minimum-norm least squares as numpy.linalg.lstsq when singular, on the first lane), the forces written; then
// Coulomb's test: gworst[g] gets the first contact of largest |F| among those with |F| > mu |F_N|, or -1. The same
// bits on any team.
template <class Team> FP_HD void solve_group(const Params& P, FrictionWork& S, const GroupList& L, long long C, long long g, const Team& t) {
    const long long first = L.start[g], m = L.size[g];
    const int n = (int)(2 * m);
    R8 *A = S.A + S.gdense[g], *K0 = S.K0 + S.gdense[g], *V = S.V + S.gdense[g];
    R8 *y = S.y + 2 * first, *y0 = S.y0 + 2 * first, *x = S.x + 2 * first;
    for (long long e = t.lane; e < (long long)n * n; e += t.lanes) A[e] = 0.0;
    t.sync();
    for (long long q = t.lane; q < m; q += t.lanes)
        for (int side = 0; side < 2; ++side) {  // the blocks (c, d) of the row of c's incidence on segment a, then b
            const long long c = S.order[first + q], e = side ? C + c : c, s = incidence_segment(S, C, e), d = S.deg[s];
            const long long r0 = 2 * q;
            for (long long blk = S.bseg[s] + S.xloc[e] * d; blk < S.bseg[s] + (S.xloc[e] + 1) * d; ++blk) {
                if (!S.active[S.bc2[blk]]) continue;  // active and sharing s with c: in c's group
                const long long c0 = 2 * S.gpos[S.bc2[blk]];
                for (int i = 0; i < 2; ++i)
                    for (int j = 0; j < 2; ++j) A[(r0 + i) * n + c0 + j] += S.bv[4 * blk + 2 * i + j];
            }
        }
    for (int r = t.lane; r < n; r += t.lanes) y0[r] = y[r] = S.rhs[2 * S.order[first + r / 2] + r % 2];
    t.sync();
    for (long long e = t.lane; e < (long long)n * n; e += t.lanes) K0[e] = A[e];
    t.sync();
    if (!lu_solve(A, y, n, t)) {  // redundant constraints: the minimum-norm friction (as numpy.linalg.lstsq)
        if (t.lane == 0) {
            for (int r = 0; r < n; ++r) y[r] = y0[r];
            for (long long e = 0; e < (long long)n * n; ++e) A[e] = K0[e];
            min_norm_solve(A, V, x, y, n);
        }
        t.sync();
    }
    for (long long q = t.lane; q < m; q += t.lanes) {
        const long long c = S.order[first + q];
        const R8* E = S.E + 6 * c;  // rows k, columns (e1, e2)
        for (int i = 0; i < 3; ++i) S.F[3 * c + i] = E[2 * i] * y[2 * q] + E[2 * i + 1] * y[2 * q + 1];
        S.mag[c] = fp::norm3(ld(S.F, c));
    }
    t.sync();
    if (t.lane == 0) {
        long long worst = -1;
        for (long long q = 0; q < m; ++q) {
            const long long c = S.order[first + q];
            if (S.mag[c] > P.mu * fabs(S.fn[c]) && (worst < 0 || S.mag[c] > S.mag[worst])) worst = c;
        }
        S.gworst[g] = worst;
    }
    t.sync();
}

// static_friction: solve every group, break the largest violator of each group, solve again the parts of the groups
// that had a break, until none violates; the broken contacts' forces are zero. S.n gets the passes and the held
// contacts; false if the groups do not fit the dense scratch.
template <class Phases> FP_HD bool coulomb_passes(const Params& P, FrictionWork& S, const Phases& ph) {
    long long* const n = S.n;
    const long long C = n[F_C];
    first_groups(P, S, ph);
    while (!n[F_BAD]) {
        ph.over(n[F_G], [&](long long g) {
            const GroupList& L = S.list[n[F_LIST]];
            if (!L.dirty[g]) S.gworst[g] = -1;  // unchanged since its last solve, which had no violator
            else if (L.size[g] < P.team_contacts) solve_group(P, S, L, C, g, SoloTeam{});
            else S.big[fetch_add(n + F_BIG, 1)] = g;
        });
        ph.teams(n[F_BIG], [&](long long i, const typename Phases::Team& team) { solve_group(P, S, S.list[n[F_LIST]], C, S.big[i], team); });
        next_groups(S, ph);
        if (!n[F_ANY]) break;
    }
    if (n[F_BAD]) return false;
    ph.over(C, [&](long long c) {  // n[F_HELD] zeroed by first_groups
        if (S.active[c]) fetch_add(n + F_HELD, 1);
    });
    return true;
}

// contact_loads in np.bincount's order (every contact's a side, then every b side), segment by segment (M segments):
// force ff, torque tf (M, 3), zeroed by the caller
template <class Phases> FP_HD void friction_loads(const FrictionWork& S, long long M, R8* ff, R8* tf, const Phases& ph) {
    const long long C = S.n[F_C];
    ph.over(M, [&](long long s) {
        for (long long q = S.istart[s]; q < S.istart[s] + S.deg[s]; ++q) {
            const long long e = S.inc[q], c = e % C;
            const V Fc = e < C ? ld(S.F, c) : fp::neg(ld(S.F, c));
            st(ff, s, fp::add(ld(ff, s), Fc));
            st(tf, s, fp::add(ld(tf, s), fp::cross(e < C ? ld(S.Ga, c) : ld(S.Gb, c), Fc)));
        }
    });
}

// chunk q of stress.pair_virial of the friction forces (SUM_CHUNKS chunks of the contacts, each summed in contact
// order: the same bits however many threads share them), into part (9; added up by add_virial_parts)
FP_HD void friction_virial_chunk(const FrictionWork& S, const R8* rec, long long q, R8* part) {
    for (int k = 0; k < 9; ++k) part[k] = 0.0;
    const long long C = S.n[F_C];
    for (long long c = chunk_start(C, q); c < chunk_start(C, q + 1); ++c) {
        const R8* o = rec + PAIR_STRIDE * S.k[c];
        for (int x = 0; x < 3; ++x)
            for (int y = 0; y < 3; ++y) part[3 * x + y] += o[PAIR_S + x] * S.F[3 * c + y];
    }
}
}  // namespace fpf
