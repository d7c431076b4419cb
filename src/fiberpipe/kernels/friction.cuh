// Static friction of the linked-fiber model (engine/friction.py) over raw scratch, run by one thread of a replica:
// shared by the CPU engine (host_flexible.cpp) and the device step (flexible_step.cu), so both make the same
// contact, Coulomb and group decisions with the same sums.
//
//   friction_setup   of the candidates (friction_candidates: pairs with h < h_fric), the joint rule (drop_joint_duplicates, JOINT_TIE), the
//                    contact geometry (lever arms Eqs. 2.117-2.118, tangent basis, the LE image velocity) and the
//                    2 x 2 blocks of E^T B E in FrictionSystem's np.add.at order
//   friction_rhs     FrictionSystem.rhs from the segment velocities (contact_velocity)
//   coulomb_passes   static_friction: every connected group of active contacts solved densely (LU with partial
//                    pivoting; minimum-norm least squares when singular), the largest violator of each group broken,
//                    until none violates
//   friction_loads   contact_loads in np.bincount's order
//
// The scratch has fixed capacities (contacts, blocks, dense entries of one group's matrix); a call that would
// exceed one returns false, and the caller grows the scratch and repeats (never a silently wrong load).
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

struct FrictionWork {
    long long contact_cap, block_cap, dense_cap;  // capacities
    long long C, B;                               // contacts, blocks of the current evaluation
    // per contact (contact_cap): pair record, segments, state, group order
    long long *k, *a, *b, *active, *label, *order, *group_of, *gpos, *gstart, *bstart;
    R8 *Ga, *Gb, *E, *fn, *image, *F, *mag, *rhs, *y, *y0, *x;  // y, y0, x: 2 contact_cap
    long long *bc1, *bc2, *border;                               // per block (block_cap)
    R8* bv;                                                      // 4 per block
    long long *parent, *worst, *seg_start, *seg_fill, *inc;      // per segment (M + 1), inc: 2 contact_cap
    R8 *A, *K0, *V;                                              // dense_cap each: one group's matrix and copies
};

// carve (or, with null bases, only measure) the scratch of S's contact and block capacities for M segments from rb /
// ib; sizes (2) get the reals and integers it takes (the dense matrices: place_dense)
FP_HD void carve_friction(FrictionWork& S, long long M, R8* rb, long long* ib, long long* sizes) {
    long long r = 0, i = 0;
    auto R_ = [&](long long n) { R8* q = rb ? rb + r : nullptr; r += n; return q; };
    auto I_ = [&](long long n) { long long* q = ib ? ib + i : nullptr; i += n; return q; };
    const long long C = S.contact_cap;
    S.k = I_(C), S.a = I_(C), S.b = I_(C), S.active = I_(C), S.label = I_(C), S.order = I_(C), S.group_of = I_(C);
    S.gpos = I_(2 * C), S.gstart = I_(C + 1), S.bstart = I_(C + 1);
    S.Ga = R_(3 * C), S.Gb = R_(3 * C), S.E = R_(6 * C), S.fn = R_(C), S.image = R_(C), S.F = R_(3 * C), S.mag = R_(C);
    S.rhs = R_(2 * C), S.y = R_(2 * C), S.y0 = R_(2 * C), S.x = R_(2 * C);
    S.bc1 = I_(S.block_cap), S.bc2 = I_(S.block_cap), S.border = I_(S.block_cap), S.bv = R_(4 * S.block_cap);
    S.parent = I_(M), S.worst = I_(M), S.seg_start = I_(M + 1), S.seg_fill = I_(M), S.inc = I_(2 * C);
    sizes[0] = r, sizes[1] = i;
}

// the dense matrices (3 dense_cap reals from base), apart from the rest so that they can grow alone
FP_HD void place_dense(FrictionWork& S, R8* base) { S.A = base, S.K0 = base + S.dense_cap, S.V = base + 2 * S.dense_cap; }

// LU with partial pivoting (the first largest pivot, as LAPACK's getf2); false if a pivot is exactly zero.
FP_HD bool lu_solve(R8* A, R8* b, int n) {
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
        if (piv != k) {
            for (int c = 0; c < n; ++c) {
                const R8 t = A[(long long)k * n + c];
                A[(long long)k * n + c] = A[(long long)piv * n + c], A[(long long)piv * n + c] = t;
            }
            const R8 t = b[k];
            b[k] = b[piv], b[piv] = t;
        }
        const R8 inv = 1.0 / A[(long long)k * n + k];
        for (int r = k + 1; r < n; ++r) {
            const R8 f = A[(long long)r * n + k] * inv;
            if (f == 0.0) continue;
            A[(long long)r * n + k] = f;
            for (int c = k + 1; c < n; ++c) A[(long long)r * n + c] -= f * A[(long long)k * n + c];
            b[r] -= f * b[k];
        }
    }
    for (int r = n - 1; r >= 0; --r) {
        R8 s = b[r];
        for (int c = r + 1; c < n; ++c) s -= A[(long long)r * n + c] * b[c];
        b[r] = s / A[(long long)r * n + r];
    }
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

FP_HD long long find_root(long long* parent, long long x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
}

// Group labels (a representative segment) of the active contacts: connected components of the segment graph.
FP_HD void label_groups(FrictionWork& S) {
    for (long long c = 0; c < S.C; ++c) S.parent[S.a[c]] = S.a[c], S.parent[S.b[c]] = S.b[c];
    for (long long c = 0; c < S.C; ++c)
        if (S.active[c]) {
            const long long ra = find_root(S.parent, S.a[c]), rb = find_root(S.parent, S.b[c]);
            if (ra != rb) S.parent[ra > rb ? ra : rb] = ra < rb ? ra : rb;
        }
    for (long long c = 0; c < S.C; ++c) S.label[c] = S.active[c] ? find_root(S.parent, S.a[c]) : -1;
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

// The contacts of an evaluation from the C0 candidates in S.k (friction_candidates of the listed pairs: records rec,
// segments pi < pj sorted by (i, j)): the joint rule, their geometry and the blocks of E^T B E. p: the axes; shear,
// Lz: the LE image velocity. False if the blocks exceed their capacity (the contacts fit: contact_cap >= pairs).
FP_HD bool friction_setup(const Params& P, FrictionWork& S, long long C0, const R8* rec, const long long* pi, const long long* pj,
                          const R8* p, R8 shear, R8 Lz) {
    const long long M = P.M, N = P.N;
    S.C = S.B = 0;
    // drop_joint_duplicates: a segment ``own`` touching both x and x + 1 of one fiber keeps the upper contact when
    // the gaps tie within JOINT_TIE, else the closer (every such couple decided on its own, in any order)
    for (long long c = 0; c < C0; ++c) S.active[c] = 1;
    for (long long c1 = 0; c1 < C0; ++c1)
        for (int side = 0; side < 2; ++side) {
            const long long own = side ? pj[S.k[c1]] : pi[S.k[c1]], other = side ? pi[S.k[c1]] : pj[S.k[c1]], next = other + 1;
            if (next / N != other / N || next == own) continue;
            const long long c2 = find_pair(pi, pj, S.k, C0, own < next ? own : next, own < next ? next : own);
            if (c2 < 0) continue;
            const R8 h1 = rec[PAIR_STRIDE * S.k[c1] + PAIR_H], h2 = rec[PAIR_STRIDE * S.k[c2] + PAIR_H];
            S.active[h2 > h1 + JOINT_TIE ? c2 : c1] = 0;
        }
    long long C = 0;
    for (long long c = 0; c < C0; ++c)
        if (S.active[c]) S.k[C++] = S.k[c];
    S.C = C;
    for (long long c = 0; c < C; ++c) {
        const R8* o = rec + PAIR_STRIDE * S.k[c];
        S.a[c] = pi[S.k[c]];
        S.b[c] = pj[S.k[c]];
        const V n = ld(o + PAIR_N, 0), pa = ld(p, S.a[c]), pb = ld(p, S.b[c]);
        const R8 half_g = 0.5 * o[PAIR_G];
        st(S.Ga, c, fp::add(fp::scale(o[PAIR_U], pa), fp::scale(half_g, n)));  // Eqs. 2.117-2.118
        st(S.Gb, c, fp::sub(fp::scale(o[PAIR_T], pb), fp::scale(half_g, n)));
        S.fn[c] = fp::normal_force_eq44(o[PAIR_H], P.f_rep, P.a_rep, P.f_att, P.a_att, P.h_min);
        S.image[c] = o[PAIR_CZ] * shear * Lz;  // the partner's image moves with its LE box (D6)
        // tangent_basis (D10): the coordinate axis least aligned with n, made normal to n
        const R8 an[3] = {fabs(n.x), fabs(n.y), fabs(n.z)};
        const int ax = (an[1] < an[0]) ? ((an[2] < an[1]) ? 2 : 1) : ((an[2] < an[0]) ? 2 : 0);
        const R8 nk = comp(n, ax);
        V e1 = fp::v3<R8>((ax == 0 ? 1.0 : 0.0) - nk * n.x, (ax == 1 ? 1.0 : 0.0) - nk * n.y, (ax == 2 ? 1.0 : 0.0) - nk * n.z);
        const R8 en = fp::norm3(e1);
        e1 = fp::v3<R8>(e1.x / en, e1.y / en, e1.z / en);
        const V e2 = fp::cross(n, e1);
        R8* E = S.E + 6 * c;
        E[0] = e1.x, E[1] = e2.x, E[2] = e1.y, E[3] = e2.y, E[4] = e1.z, E[5] = e2.z;
    }
    // the blocks of E^T B E: every ordered pair of incidences on one segment, segments ascending, incidences in the
    // order of concatenate([a, b]) (np.add.at in FrictionSystem's order)
    for (long long n = 0; n <= M; ++n) S.seg_start[n] = 0;
    for (long long e = 0; e < 2 * C; ++e) ++S.seg_start[(e < C ? S.a[e] : S.b[e - C]) + 1];
    for (long long n = 0; n < M; ++n) S.seg_start[n + 1] += S.seg_start[n], S.seg_fill[n] = S.seg_start[n];
    for (long long e = 0; e < 2 * C; ++e) S.inc[S.seg_fill[e < C ? S.a[e] : S.b[e - C]]++] = e;
    for (long long s = 0; s < M; ++s) {
        if (S.seg_start[s + 1] == S.seg_start[s]) continue;
        const V ps = ld(p, s);
        const fp::M3 Ai = fp::ti_matrix(P.tm_perp, P.tm_par - P.tm_perp, ps), Ci = fp::ti_matrix(P.rm_perp, P.rm_par - P.rm_perp, ps);
        for (long long x = S.seg_start[s]; x < S.seg_start[s + 1]; ++x)
            for (long long y = S.seg_start[s]; y < S.seg_start[s + 1]; ++y) {
                const long long e1 = S.inc[x], e2 = S.inc[y];
                const long long c1 = e1 % C, c2 = e2 % C;
                const R8 sg = (e1 < C ? 1.0 : -1.0) * (e2 < C ? 1.0 : -1.0);
                fp::M3 G1 = skew(e1 < C ? ld(S.Ga, c1) : ld(S.Gb, c1));
                for (int k = 0; k < 9; ++k) G1.a[k] = P.c1 * G1.a[k];
                const fp::M3 G2 = skew(e2 < C ? ld(S.Ga, c2) : ld(S.Gb, c2));
                const fp::M3 T = fp::m_mul(fp::m_mul(G1, Ci), G2);
                fp::M3 K;
                for (int k = 0; k < 9; ++k) K.a[k] = (Ai.a[k] - T.a[k]) * sg;
                const R8 *E1 = S.E + 6 * c1, *E2 = S.E + 6 * c2;
                if (S.B >= S.block_cap) return false;
                R8* v = S.bv + 4 * S.B;
                for (int i = 0; i < 2; ++i)
                    for (int j = 0; j < 2; ++j) {
                        v[2 * i + j] = 0.0;
                        for (int k = 0; k < 3; ++k)
                            for (int l = 0; l < 3; ++l) v[2 * i + j] += E1[2 * k + i] * K.a[3 * k + l] * E2[2 * l + j];
                    }
                S.bc1[S.B] = c1, S.bc2[S.B] = c2;
                ++S.B;
            }
    }
    return true;
}

// FrictionSystem.rhs of every contact from the segment velocities u, omega (FlexibleModel.contact_velocity)
FP_HD void friction_rhs(FrictionWork& S, const R8* u, const R8* w) {
    for (long long c = 0; c < S.C; ++c) {
        const V Ga = ld(S.Ga, c), Gb = ld(S.Gb, c);
        V ub = ld(u, S.b[c]);
        ub.x -= S.image[c];
        const V du = fp::sub(fp::sub(fp::add(ld(u, S.a[c]), fp::cross(ld(w, S.a[c]), Ga)), ub), fp::cross(ld(w, S.b[c]), Gb));
        const R8* E = S.E + 6 * c;
        for (int i = 0; i < 2; ++i) S.rhs[2 * c + i] = -((E[i] * du.x + E[2 + i] * du.y) + E[4 + i] * du.z);
    }
}

// FrictionSystem.solve for the active contacts, group by group: each connected group's part of E^T B E is an
// independent block, assembled from its blocks in their order (the entries get NumPy's sums) and solved densely.
FP_HD bool solve_active(const Params& P, FrictionWork& S) {
    const long long C = S.C, M = P.M;
    label_groups(S);
    for (long long e = 0; e < 3 * C; ++e) S.F[e] = 0.0;
    // the active contacts by group (label ascending), ascending within a group: a counting sort over the labels
    for (long long n = 0; n <= M; ++n) S.seg_start[n] = 0;
    for (long long c = 0; c < C; ++c)
        if (S.active[c]) ++S.seg_start[S.label[c] + 1];
    for (long long n = 0; n < M; ++n) S.seg_start[n + 1] += S.seg_start[n], S.seg_fill[n] = S.seg_start[n];
    for (long long c = 0; c < C; ++c)
        if (S.active[c]) S.order[S.seg_fill[S.label[c]]++] = c;
    const long long active = S.seg_start[M];
    long long G = 0;
    for (long long m = 0; m < active; ++m) {
        if (m == 0 || S.label[S.order[m]] != S.label[S.order[m - 1]]) S.gstart[G++] = m;
        S.group_of[S.order[m]] = G - 1;
        S.gpos[S.order[m]] = m - S.gstart[G - 1];
    }
    S.gstart[G] = active;
    // the blocks of each group, in block order (a counting sort over the groups)
    for (long long g = 0; g <= G; ++g) S.bstart[g] = 0;
    for (long long k = 0; k < S.B; ++k)
        if (S.active[S.bc1[k]] && S.active[S.bc2[k]]) ++S.bstart[S.group_of[S.bc1[k]] + 1];
    for (long long g = 0; g < G; ++g) S.bstart[g + 1] += S.bstart[g];
    for (long long g = 0; g < G; ++g) S.gpos[C + g] = S.bstart[g];  // fill cursors (gpos has room: 2 contact_cap)
    for (long long k = 0; k < S.B; ++k)
        if (S.active[S.bc1[k]] && S.active[S.bc2[k]]) S.border[S.gpos[C + S.group_of[S.bc1[k]]]++] = k;
    for (long long g = 0; g < G; ++g) {
        const int n = (int)(2 * (S.gstart[g + 1] - S.gstart[g]));
        if ((long long)n * n > S.dense_cap) return false;
        for (long long e = 0; e < (long long)n * n; ++e) S.A[e] = 0.0;
        for (long long m = S.bstart[g]; m < S.bstart[g + 1]; ++m) {  // c1 and c2 share a segment: one group
            const long long k = S.border[m], r0 = 2 * S.gpos[S.bc1[k]], c0 = 2 * S.gpos[S.bc2[k]];
            for (int i = 0; i < 2; ++i)
                for (int j = 0; j < 2; ++j) S.A[(r0 + i) * n + c0 + j] += S.bv[4 * k + 2 * i + j];
        }
        for (int r = 0; r < n; ++r) S.y[r] = S.rhs[2 * S.order[S.gstart[g] + r / 2] + r % 2];
        for (long long e = 0; e < (long long)n * n; ++e) S.K0[e] = S.A[e];
        for (int r = 0; r < n; ++r) S.y0[r] = S.y[r];
        if (!lu_solve(S.A, S.y, n)) {  // redundant constraints: the minimum-norm friction (as numpy.linalg.lstsq)
            for (int r = 0; r < n; ++r) S.y[r] = S.y0[r];
            for (long long e = 0; e < (long long)n * n; ++e) S.A[e] = S.K0[e];
            min_norm_solve(S.A, S.V, S.x, S.y, n);
        }
        for (int m = 0; m < n / 2; ++m) {
            const long long c = S.order[S.gstart[g] + m];
            const R8* E = S.E + 6 * c;  // rows k, columns (e1, e2)
            for (int i = 0; i < 3; ++i) S.F[3 * c + i] = E[2 * i] * S.y[2 * m] + E[2 * i + 1] * S.y[2 * m + 1];
        }
    }
    return true;
}

// static_friction: solve, then break the largest violator of each group, until none violates; the broken contacts'
// forces zeroed. passes and held get the counts; false if a group does not fit the dense scratch.
FP_HD bool coulomb_passes(const Params& P, FrictionWork& S, int* passes, int* held) {
    const long long C = S.C;
    for (long long c = 0; c < C; ++c) S.active[c] = 1;
    *passes = 0;
    while (true) {
        if (!solve_active(P, S)) return false;
        ++*passes;
        bool any = false;
        for (long long c = 0; c < C; ++c) {
            S.mag[c] = fp::norm3(ld(S.F, c));
            any |= S.active[c] && S.mag[c] > P.mu * fabs(S.fn[c]);
        }
        if (!any) break;
        label_groups(S);
        for (long long c = 0; c < C; ++c)
            if (S.active[c]) S.worst[S.label[c]] = -1;
        for (long long c = 0; c < C; ++c)
            if (S.active[c] && S.mag[c] > P.mu * fabs(S.fn[c])) {
                long long& wc = S.worst[S.label[c]];
                if (wc < 0 || S.mag[c] > S.mag[wc]) wc = c;
            }
        for (long long c = 0; c < C; ++c)
            if (S.active[c] && S.worst[S.label[c]] == c) S.active[c] = 0;
    }
    *held = 0;
    for (long long c = 0; c < C; ++c) {
        if (!S.active[c]) S.F[3 * c] = S.F[3 * c + 1] = S.F[3 * c + 2] = 0.0;
        *held += (int)S.active[c];
    }
    return true;
}

// contact_loads in np.bincount's order (every contact's a side, then every b side): force ff, torque tf (M, 3),
// zeroed by the caller
FP_HD void friction_loads(const FrictionWork& S, R8* ff, R8* tf) {
    for (long long c = 0; c < S.C; ++c) {
        const V Fc = ld(S.F, c);
        st(ff, S.a[c], fp::add(ld(ff, S.a[c]), Fc));
        st(tf, S.a[c], fp::add(ld(tf, S.a[c]), fp::cross(ld(S.Ga, c), Fc)));
    }
    for (long long c = 0; c < S.C; ++c) {
        const V Fc = fp::neg(ld(S.F, c));
        st(ff, S.b[c], fp::add(ld(ff, S.b[c]), Fc));
        st(tf, S.b[c], fp::add(ld(tf, S.b[c]), fp::cross(ld(S.Gb, c), Fc)));
    }
}

// + stress.pair_virial of the friction forces, summed on its own first
FP_HD void friction_virial(const FrictionWork& S, const R8* rec, R8* vir) {
    R8 fv[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    for (long long c = 0; c < S.C; ++c) {
        const R8* o = rec + PAIR_STRIDE * S.k[c];
        for (int x = 0; x < 3; ++x)
            for (int y = 0; y < 3; ++y) fv[3 * x + y] += o[PAIR_S + x] * S.F[3 * c + y];
    }
    for (int k = 0; k < 9; ++k) vir[k] = vir[k] + fv[k];
}
}  // namespace fpf
