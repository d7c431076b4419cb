// The parts of the linked-fiber step shared by the compiled CPU engine (host_flexible.cpp) and the device step
// (flexible_step.cu): the parameter vector, one replica's view of the state and evaluation arrays, and the per-fiber
// and per-segment bodies of the step, in the NumPy backend's operation order (backends/numpy_flexible.py _step):
//
//   fiber_step        AB2 of a fiber's centre of mass (mean segment velocity, Eq. 2.124) and of its segments'
//                     quaternions, the new axes, the Lees-Edwards wrap with the new offset and the history shift,
//                     regrowth (Eqs. 2.123-2.126), the Verlet drift of its segments' end points
//   box_change        the protocol's box change of a step (Eq. 4.6 targets from Python): none, grow, or shrink
//   shrink_fiber      a fiber carried by a shrinking box (NumpyFlexibleBackend._change_box)
//   rebuild_due       engine/neighbours.VerletList.needs_rebuild from the largest end-point drift
//   CellGrid          the LE-aware cell list of VerletList.build: cells of side >= reach, the cells to search
//   listed_pair       the list's criterion: centre-line gap below contact_gap + skin
//   pair_summary_*    the pair virial, np.argmin of the gaps, the contacts; joint_virial_chunk, max_drift2: reductions
//                     in a fixed order of SUM_CHUNKS chunks, the same bits however many threads share them
//   segment_finite    the NaN part of NumpyFlexibleBackend._check
//   record_row        a series record's row of raw sums from the per-segment terms and per-fiber energies
//
// Everything is FP_HD over raw pointers, so that one text is compiled by g++ (the CPU engine) and by NVRTC / nvcc
// (the device and its host emulation) and both follow the same arithmetic.
#pragma once

namespace fpf {
using fp::R8;
typedef fp::V3<R8> V;

// the parameter vector of backends/cpu_flexible.py (keep in sync)
enum Param {
    P_N = 0, P_F, P_L, P_KB, P_KT, P_REQ, P_FREP = P_REQ + 9, P_AREP, P_FATT, P_AATT, P_HNOR, P_HFRIC, P_MU, P_FITER,
    P_C1, P_C0, P_SHAPE, P_TM_PERP, P_TM_DIFF, P_RM_PERP, P_RM_DIFF, P_C2, P_INV_YA, P_INV_XA, P_DT, P_CONTACT_GAP,
    P_SKIN, P_MAX_OVERLAP, P_NEEDS_PAIRS, P_BOX_STEPS, P_TM_PAR, P_RM_PAR, P_HMIN, P_TEAM, P_COUNT
};
// per-replica results of an evaluation (info row)
enum Info { I_MIN_GAP = 0, I_WORST_I, I_WORST_J, I_CONTACTS, I_CANDIDATES, I_HELD, I_PASSES, I_OVERLAPS, I_CAPPED, I_STRIDE = 10 };
// per-replica outcome of an advance
enum Outcome { O_STEPS = 0, O_BAD, O_BUILDS, O_STRIDE = 4 };
// BAD_CAPACITY: the device step's scratch was too small; the caller grows it and replays the chunk
enum Bad { BAD_NONE = 0, BAD_NAN = 1, BAD_OVERLAP = 2, BAD_CAPACITY = 3 };
constexpr R8 JOINT_TIE = 1e-9;  // engine/friction.py JOINT_TIE

FP_HD R8 positive_infinity() {
#ifdef __CUDA_ARCH__
    return __longlong_as_double(0x7ff0000000000000LL);  // NVRTC has no infinity macro
#else
    return __builtin_inf();
#endif
}

struct Params {
    int N, F, M, J;
    R8 l, k_b, k_t, r_eq[9], f_rep, a_rep, f_att, a_att, h_min, h_nor, h_fric, mu, c1, c0, shape, tm_perp, tm_diff, rm_perp,
        rm_diff, tm_par, rm_par, c2, inv_ya, inv_xa, dt, contact_gap, skin, max_overlap;
    int iterations, box_steps;
    long long team_contacts;  // friction groups of this many contacts or more: solved by a team (friction.cuh)
    bool needs_pairs;
    FP_HD explicit Params(const double* p) {
        N = (int)p[P_N];
        F = (int)p[P_F];
        M = N * F;
        J = N - 1;
        l = p[P_L];
        k_b = p[P_KB];
        k_t = p[P_KT];
        for (int k = 0; k < 9; ++k) r_eq[k] = p[P_REQ + k];
        f_rep = p[P_FREP];
        a_rep = p[P_AREP];
        f_att = p[P_FATT];
        a_att = p[P_AATT];
        h_min = p[P_HMIN];
        team_contacts = (long long)p[P_TEAM];
        h_nor = p[P_HNOR];
        h_fric = p[P_HFRIC];
        mu = p[P_MU];
        iterations = (int)p[P_FITER];
        c1 = p[P_C1];
        c0 = p[P_C0];
        shape = p[P_SHAPE];
        tm_perp = p[P_TM_PERP];
        tm_diff = p[P_TM_DIFF];
        rm_perp = p[P_RM_PERP];
        rm_diff = p[P_RM_DIFF];
        tm_par = p[P_TM_PAR];
        rm_par = p[P_RM_PAR];
        c2 = p[P_C2];
        inv_ya = p[P_INV_YA];
        inv_xa = p[P_INV_XA];
        dt = p[P_DT];
        contact_gap = p[P_CONTACT_GAP];
        skin = p[P_SKIN];
        max_overlap = p[P_MAX_OVERLAP];
        needs_pairs = p[P_NEEDS_PAIRS] != 0.0;
        box_steps = (int)p[P_BOX_STEPS];
    }
};

FP_HD V ld(const R8* a, long long k) { return fp::v3<R8>(a[3 * k], a[3 * k + 1], a[3 * k + 2]); }
FP_HD void st(R8* a, long long k, const V& v) {
    a[3 * k] = v.x;
    a[3 * k + 1] = v.y;
    a[3 * k + 2] = v.z;
}
FP_HD R8 comp(const V& v, int k) { return k == 0 ? v.x : (k == 1 ? v.y : v.z); }

// One replica's view of the caller's arrays (state and current evaluation).
struct Rep {
    R8 *pos, *q, *vprev, *qrprev, *shift, *box, *off, *strain, *com, *X;  // FlexibleState fields
    R8 *u, *w, *Xn, *Y, *theta, *phi, *fn, *ff, *vir, *info;            // Evaluation fields
};

// replica r of the 20 arrays (R-stacked) of backends/cpu_flexible.py: position, quaternion, velocity_prev,
// quaternion_rate_prev, unwrap_shift, box, le_offset, strain, center_of_mass, joint_force (the FlexibleState),
// then u, omega, X, Y, theta, phi, normal_force, friction_force, virial (R, 9), info (R, I_STRIDE) (the Evaluation)
FP_HD Rep replica_view(const Params& P, R8* const* a, int r) {
    const long long M = P.M, F = P.F, FJ = (long long)P.F * P.J;
    Rep v;
    v.pos = a[0] + 3 * M * r, v.q = a[1] + 4 * M * r, v.vprev = a[2] + 3 * F * r, v.qrprev = a[3] + 4 * M * r;
    v.shift = a[4] + 3 * M * r, v.box = a[5] + 3 * r, v.off = a[6] + r, v.strain = a[7] + r, v.com = a[8] + 3 * F * r;
    v.X = a[9] + 3 * FJ * r;
    v.u = a[10] + 3 * M * r, v.w = a[11] + 3 * M * r, v.Xn = a[12] + 3 * FJ * r, v.Y = a[13] + 3 * FJ * r;
    v.theta = a[14] + FJ * r, v.phi = a[15] + FJ * r, v.fn = a[16] + 3 * M * r, v.ff = a[17] + 3 * M * r;
    v.vir = a[18] + 9 * r, v.info = a[19] + I_STRIDE * r;
    return v;
}

// regrow (Eqs. 2.123-2.126) of fiber f: centres r_i = com + d_i - mean(d), d_0 = 0, d_i = d_(i-1) + l (p_(i-1) + p_i);
// d: scratch of 3 N
FP_HD void regrow_fiber(const Params& P, long long f, const R8* com, const R8* p, R8* out, R8* d) {
    const int N = P.N;
    const long long s0 = f * N;
    d[0] = d[1] = d[2] = 0.0;
    for (int i = 1; i < N; ++i)
        for (int k = 0; k < 3; ++k) d[3 * i + k] = d[3 * (i - 1) + k] + P.l * (p[3 * (s0 + i - 1) + k] + p[3 * (s0 + i) + k]);
    for (int k = 0; k < 3; ++k) {
        R8 m = d[k];
        for (int i = 1; i < N; ++i) m += d[3 * i + k];
        m = m / N;
        for (int i = 0; i < N; ++i) out[3 * (s0 + i) + k] = com[3 * f + k] + (d[3 * i + k] - m);
    }
}

// One fiber of a step (NumpyFlexibleBackend._step): AB2 of its centre of mass and its quaternions (advance_replica),
// the new frames and axes (frame, p_new), the wrap with the new offset off_new and the history shift, regrowth, the
// Verlet drift (VerletList.record_motion with the old centres and axes p_old), the new centres and shifts.
// d, seg: scratch of 3 N each.
FP_HD void fiber_step(const Params& P, const Rep& R, long long f, R8 rate, R8 off_new, bool history, const R8* p_old, R8* frame,
                      R8* p_new, R8* drift, R8* d, R8* seg) {
    const int N = P.N;
    const R8 dt = P.dt, l = P.l, Lx = R.box[0], Ly = R.box[1], Lz = R.box[2];
    const long long s0 = f * N;
    R8 ucm[3], unw[3];
    for (int k = 0; k < 3; ++k) {
        R8 m = R.u[3 * s0 + k];
        for (int i = 1; i < N; ++i) m += R.u[3 * (s0 + i) + k];
        ucm[k] = m / N;
        const R8 dx = history ? dt * (1.5 * ucm[k] - 0.5 * R.vprev[3 * f + k]) : dt * ucm[k];
        unw[k] = R.com[3 * f + k] + dx;
    }
    for (long long n = s0; n < s0 + N; ++n) {  // quaternion.rate, AB2, normalise
        const R8 q0 = R.q[4 * n], q1 = R.q[4 * n + 1], q2 = R.q[4 * n + 2], q3 = R.q[4 * n + 3];
        const R8 wx = R.w[3 * n], wy = R.w[3 * n + 1], wz = R.w[3 * n + 2];
        R8 qr[4];
        qr[0] = 0.5 * ((-q1 * wx - q2 * wy) - q3 * wz);
        qr[1] = 0.5 * ((q0 * wx + q3 * wy) - q2 * wz);
        qr[2] = 0.5 * ((-q3 * wx + q0 * wy) + q1 * wz);
        qr[3] = 0.5 * ((q2 * wx - q1 * wy) + q0 * wz);
        R8 qn[4];
        for (int k = 0; k < 4; ++k) {
            const R8 dq = history ? dt * (1.5 * qr[k] - 0.5 * R.qrprev[4 * n + k]) : dt * qr[k];
            qn[k] = R.q[4 * n + k] + dq;
        }
        const R8 nrm = sqrt(((qn[0] * qn[0] + qn[1] * qn[1]) + qn[2] * qn[2]) + qn[3] * qn[3]);
        for (int k = 0; k < 4; ++k) R.q[4 * n + k] = qn[k] / nrm, R.qrprev[4 * n + k] = qr[k];
        frames_item(n, R.q, frame, p_new);  // quaternion.axis
    }
    const V r = fp::v3<R8>(unw[0], unw[1], unw[2]);
    const V wr = fp::minimum_image(r, Lx, Ly, Lz, off_new);
    const R8 crossings = rint(r.z / Lz);
    const V sh = fp::sub(wr, r);
    st(R.com, f, wr);
    for (int k = 0; k < 3; ++k) R.vprev[3 * f + k] = ucm[k];
    if (rate != 0.0) R.vprev[3 * f] -= crossings * rate * Lz;
    const R8 com_unw[3] = {unw[0], unw[1], unw[2]};
    regrow_fiber(P, 0, com_unw, p_new + 3 * s0, seg, d);
    for (int i = 0; i < N; ++i) {
        const long long n = s0 + i;
        if (P.needs_pairs)
            for (int e = 0; e < 2; ++e) {
                const R8 sg = e == 0 ? -1.0 : 1.0;
                const R8 old_z = R.pos[3 * n + 2] + sg * l * p_old[3 * n + 2];
                for (int k = 0; k < 3; ++k) {
                    const R8 old_end = R.pos[3 * n + k] + sg * l * p_old[3 * n + k];
                    const R8 new_end = seg[3 * i + k] + sg * l * p_new[3 * n + k];
                    drift[6 * n + 3 * e + k] += k == 0 ? (new_end - old_end) - rate * old_z * dt : new_end - old_end;
                }
            }
        for (int k = 0; k < 3; ++k) {
            const R8 s_ = comp(sh, k);
            R.pos[3 * n + k] = seg[3 * i + k] + s_;
            R.shift[3 * n + k] = R.shift[3 * n + k] + s_;
        }
    }
}

enum BoxChange { BOX_NONE = 0, BOX_GROW = 1, BOX_SHRINK = 2 };

// The protocol's box after step ``step`` (NumpyFlexibleBackend._change_box): target (3; NaN: no change at this
// step); factor gets target / box.
FP_HD int box_change(const Params& P, long long step, const R8* target, const R8* box, R8* factor) {
    if (!P.box_steps || step % P.box_steps != 0 || target[0] != target[0]) return BOX_NONE;
    bool close = true, shrink = true;
    for (int k = 0; k < 3; ++k) {
        close &= fabs(target[k] - box[k]) <= 1e-14 * fabs(box[k]);
        factor[k] = target[k] / box[k];
        shrink &= factor[k] < 1.0;
    }
    return close ? BOX_NONE : (shrink ? BOX_SHRINK : BOX_GROW);
}

// drying: fiber f moves with the box (centre of mass and unwrap shifts scaled, segments regrown on the axes p)
FP_HD void shrink_fiber(const Params& P, const Rep& R, long long f, const R8* factor, const R8* p, R8* d) {
    for (int k = 0; k < 3; ++k) R.com[3 * f + k] *= factor[k];
    for (long long n = f * P.N; n < (f + 1) * P.N; ++n)
        for (int k = 0; k < 3; ++k) R.shift[3 * n + k] *= factor[k];
    regrow_fiber(P, f, R.com, p, R.pos, d);
}

// VerletList.needs_rebuild from the largest end-point drift d_max since the build, elapsed time and shear rate
FP_HD bool rebuild_due(const Params& P, R8 d_max, R8 shear, R8 elapsed) {
    const R8 affine = fabs(shear) * elapsed * (P.contact_gap + 2.0 * d_max);
    return 2.0 * d_max + affine >= P.skin;
}

constexpr int NEIGHBOUR_CELLS = 27;  // the most cells CellGrid::neighbours returns

// VerletList.build's cells: side >= reach = 2 l + contact_gap + skin on the wrapped centres, at most ``cap`` cells
// (cells larger than reach find the same pairs); across a z face the x cells are those of x -+ offset
struct CellGrid {
    int nc[3];
    R8 L[3];
    FP_HD long long count() const { return (long long)nc[0] * nc[1] * nc[2]; }
    FP_HD int cell_of(R8 x, int d) const {
        long long c = (long long)floor((x / L[d] + 0.5) * nc[d]);
        c %= nc[d];
        if (c < 0) c += nc[d];
        return (int)c;
    }
    FP_HD long long index(const R8* r) const { return ((long long)cell_of(r[2], 2) * nc[1] + cell_of(r[1], 1)) * nc[0] + cell_of(r[0], 0); }
    // the distinct cells to search for the partners of a segment at r (wrapped): z layers cz - 1 .. cz + 1 (the
    // partner's image across a z face moves with the offset), or every layer when there are fewer than three, and
    // then every x cell as well; returns their number, or -1 where that would be more than NEIGHBOUR_CELLS (a box of
    // fewer than three cells along z and many along x: then every segment is a candidate)
    FP_HD int neighbours(const R8* r, R8 off, long long* cells) const {
        const int cz = cell_of(r[2], 2), cy = cell_of(r[1], 1);
        const bool all_z = nc[2] < 3, all_x = all_z || nc[0] < 3, all_y = nc[1] < 3;
        const bool distinct = !all_x && !all_y && !all_z;  // 3 x 3 x 3 different cells: nothing to deduplicate
        const int z_lo = all_z ? 0 : cz - 1, z_hi = all_z ? nc[2] - 1 : cz + 1;
        if ((z_hi - z_lo + 1) * (all_x ? nc[0] : 3) * (all_y ? nc[1] : 3) > NEIGHBOUR_CELLS) return -1;
        int n = 0;
        for (int zz = z_lo; zz <= z_hi; ++zz) {
            R8 xs = r[0];
            if (zz >= nc[2]) xs = r[0] - off;  // partner in the bottom layer, seen through the top face
            if (zz < 0) xs = r[0] + off;       // partner in the top layer, seen through the bottom face
            const int z = ((zz % nc[2]) + nc[2]) % nc[2];
            const int cx = cell_of(xs, 0);
            const int x_lo = all_x ? 0 : cx - 1, x_hi = all_x ? nc[0] - 1 : cx + 1;
            const int y_lo = all_y ? 0 : cy - 1, y_hi = all_y ? nc[1] - 1 : cy + 1;
            for (int yy = y_lo; yy <= y_hi; ++yy)
                for (int xx = x_lo; xx <= x_hi; ++xx) {
                    const int y = ((yy % nc[1]) + nc[1]) % nc[1], x = ((xx % nc[0]) + nc[0]) % nc[0];
                    const long long c = ((long long)z * nc[1] + y) * nc[0] + x;
                    bool seen = false;
                    for (int m = 0; m < n && !distinct; ++m) seen |= cells[m] == c;
                    if (!seen) cells[n++] = c;
                }
        }
        return n;
    }
};

FP_HD CellGrid cell_grid(const Params& P, const R8* box, long long cap) {
    CellGrid g;
    const R8 reach = 2.0 * P.l + P.contact_gap + P.skin;
    for (int d = 0; d < 3; ++d) {
        g.L[d] = box[d];
        g.nc[d] = (int)floor(box[d] / reach);
        if (g.nc[d] < 1) g.nc[d] = 1;
    }
    while (g.count() > cap) {  // coarser along the finest-divided side
        int d = 0;
        for (int e = 1; e < 3; ++e)
            if (g.nc[e] > g.nc[d]) d = e;
        g.nc[d] = g.nc[d] > 3 ? g.nc[d] - 1 : 1;
    }
    return g;
}

// VerletList.build's criterion for segments i < j at wrapped centres and axes p: the centre-line gap below
// contact_gap + skin (a far pair is skipped before the closest points)
FP_HD bool listed_pair(const Params& P, const R8* wrapped, const R8* p, long long i, long long j, const R8* box, R8 off) {
    const R8 gap = P.contact_gap + P.skin, reach = 2.0 * P.l + gap;
    const V s = fp::minimum_image(fp::sub(ld(wrapped, j), ld(wrapped, i)), box[0], box[1], box[2], off);
    if (fp::dot(s, s) >= reach * reach) return false;
    return fp::segment_contact(s, ld(p, i), ld(p, j), P.l).g < gap;
}

// ---- atomics of a block: the device's; the emulation's host threads (FP_EMULATED_THREADS): the compiler's builtins;
// one thread (the CPU engine, the plain emulation): plain operations -----------------------------------------------
FP_HD long long fetch_add(long long* a, long long v) {  // the value before
#if defined(__CUDA_ARCH__)
    return (long long)atomicAdd((unsigned long long*)a, (unsigned long long)v);
#elif defined(FP_EMULATED_THREADS)
    return __atomic_fetch_add(a, v, __ATOMIC_RELAXED);
#else
    const long long before = *a;
    *a += v;
    return before;
#endif
}

FP_HD long long compare_swap(long long* a, long long expected, long long desired) {  // the value before
#if defined(__CUDA_ARCH__)
    return (long long)atomicCAS((unsigned long long*)a, (unsigned long long)expected, (unsigned long long)desired);
#elif defined(FP_EMULATED_THREADS)
    __atomic_compare_exchange_n(a, &expected, desired, false, __ATOMIC_RELAXED, __ATOMIC_RELAXED);
    return expected;
#else
    const long long before = *a;
    if (before == expected) *a = desired;
    return before;
#endif
}

FP_HD long long load_shared(const long long* a) {  // a load that sees the other threads' writes of this phase
#if defined(__CUDA_ARCH__)
    return *(const volatile long long*)a;
#elif defined(FP_EMULATED_THREADS)
    return __atomic_load_n(a, __ATOMIC_RELAXED);
#else
    return *a;
#endif
}

FP_HD void store_shared(long long* a, long long v) {
#if defined(__CUDA_ARCH__)
    *(volatile long long*)a = v;
#elif defined(FP_EMULATED_THREADS)
    __atomic_store_n(a, v, __ATOMIC_RELAXED);
#else
    *a = v;
#endif
}

// x[0, n) sorted ascending in place (insertion sort: the lists a block sorts, a segment's incidences or a friction
// group's contacts, are short)
FP_HD void sort_ascending(long long* x, long long n) {
    for (long long q = 1; q < n; ++q) {
        const long long v = x[q];
        long long r = q;
        while (r > 0 && x[r - 1] > v) x[r] = x[r - 1], --r;
        x[r] = v;
    }
}

// ---- fixed-order reductions: SUM_CHUNKS chunks of the items, each reduced in item order, then the chunks in order,
// whatever the number of threads (the device reduces the chunks side by side), so both engines get the same bits
constexpr int SUM_CHUNKS = 64;
enum Part { PART_VIR = 0, PART_MIN_GAP = 9, PART_WORST, PART_CONTACTS, PART_OVERLAPS, PART_CAPPED, PART_STRIDE };
FP_HD long long chunk_start(long long n, long long c) { return n * c / SUM_CHUNKS; }

// chunk c of the np_ pair records: stress.pair_virial, np.argmin of the gaps (the first NaN, else the first least),
// the contacts (h < h_nor), the overlaps (h < 0) and those deeper than the cap (h < h_min), into part (PART_STRIDE)
FP_HD void pair_summary_chunk(const Params& P, const R8* rec, long long np_, long long c, R8* part) {
    for (int k = 0; k < 9; ++k) part[PART_VIR + k] = 0.0;
    R8 min_gap = positive_infinity();
    long long worst = -1, contacts = 0, overlaps = 0, capped = 0;
    for (long long k = chunk_start(np_, c); k < chunk_start(np_, c + 1); ++k) {
        const R8* o = rec + PAIR_STRIDE * k;
        for (int x = 0; x < 3; ++x)
            for (int y = 0; y < 3; ++y) part[PART_VIR + 3 * x + y] += o[PAIR_S + x] * o[PAIR_F + y];
        const R8 h = o[PAIR_H];
        if (worst < 0 || (min_gap == min_gap && (h < min_gap || h != h))) min_gap = h, worst = k;
        contacts += h < P.h_nor, overlaps += h < 0.0, capped += h < P.h_min;
    }
    part[PART_MIN_GAP] = min_gap, part[PART_WORST] = (R8)worst, part[PART_CONTACTS] = (R8)contacts;
    part[PART_OVERLAPS] = (R8)overlaps, part[PART_CAPPED] = (R8)capped;
}

// the chunks combined: vir (from zero) and the info row's gap, worst pair (-1 for none), contacts and overlaps
FP_HD void pair_summary_combine(const R8* parts, const long long* pi, const long long* pj, R8* vir, R8* info) {
    for (int k = 0; k < 9; ++k) vir[k] = 0.0;
    R8 min_gap = positive_infinity();
    long long worst = -1, contacts = 0, overlaps = 0, capped = 0;
    for (int c = 0; c < SUM_CHUNKS; ++c) {
        const R8* part = parts + PART_STRIDE * c;
        for (int k = 0; k < 9; ++k) vir[k] += part[PART_VIR + k];
        const R8 h = part[PART_MIN_GAP];
        if (part[PART_WORST] >= 0 && (worst < 0 || (min_gap == min_gap && (h < min_gap || h != h)))) min_gap = h, worst = (long long)part[PART_WORST];
        contacts += (long long)part[PART_CONTACTS];
        overlaps += (long long)part[PART_OVERLAPS], capped += (long long)part[PART_CAPPED];
    }
    info[I_MIN_GAP] = min_gap;
    info[I_WORST_I] = worst >= 0 ? (R8)pi[worst] : -1.0;
    info[I_WORST_J] = worst >= 0 ? (R8)pj[worst] : -1.0;
    info[I_CONTACTS] = (R8)contacts;
    info[I_OVERLAPS] = (R8)overlaps, info[I_CAPPED] = (R8)capped;
}

// chunk c of joint_virial: sum (r_k - r_(k-1)) X_k over the joints (axes p, joint forces X), into part (9)
FP_HD void joint_virial_chunk(const Params& P, const R8* p, const R8* X, long long c, R8* part) {
    for (int k = 0; k < 9; ++k) part[k] = 0.0;
    const long long joints = (long long)P.F * P.J;
    for (long long g = chunk_start(joints, c); g < chunk_start(joints, c + 1); ++g) {
        const long long f = g / P.J, k = g % P.J;
        const V d = fp::scale(P.l, fp::add(ld(p, f * P.N + k), ld(p, f * P.N + k + 1)));
        const V x = ld(X, g);
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b) part[3 * a + b] += comp(d, a) * comp(x, b);
    }
}

// vir += a virial from its SUM_CHUNKS chunks (PART_STRIDE apart: joint_virial_chunk, friction_virial_chunk), summed
// on its own first
FP_HD void add_virial_parts(const R8* parts, R8* vir) {
    R8 jv[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    for (int c = 0; c < SUM_CHUNKS; ++c)
        for (int k = 0; k < 9; ++k) jv[k] += parts[PART_STRIDE * c + k];
    for (int k = 0; k < 9; ++k) vir[k] = vir[k] + jv[k];
}

// the largest squared end-point drift of end points [lo, hi) (-1 for none; a NaN is passed over)
FP_HD R8 max_drift2(const R8* drift, long long lo, long long hi) {
    R8 m = -1.0;
    for (long long e = lo; e < hi; ++e) {
        const R8 d2 = fp::dot_np(ld(drift, e), ld(drift, e));
        m = d2 > m ? d2 : m;
    }
    return m;
}

// a series record row (backends/cpu_flexible.py; keep in sync): the step, the evaluation's virial (3 x 3), the sum
// over segments of the stresslet bracket (3 x 3) and of p p (6), the sum over fibers of E_elas (np.mean's order),
// the evaluation's minimum gap and contact counts, the box and the shear rate of the step
enum Record {
    REC_STEP = 0, REC_VIRIAL = 1, REC_BRACKET = 10, REC_PP = 19, REC_ENERGY = 25, REC_MIN_GAP, REC_CONTACTS, REC_HELD, REC_BOX,
    REC_RATE = REC_BOX + 3, REC_OVERLAPS, REC_CAPPED, REC_STRIDE = 36
};
constexpr int RECORD_TERMS = 15;  // record_terms_item per segment: bracket (9), p p (6)

// The record row of the current state (step, its shear rate ``rate``) from its per-segment terms (M, RECORD_TERMS)
// and per-fiber energies (F): the sums of NumpyFlexibleBackend._record in its order (segments in sequence for the
// stresslet, as np.sum over axis 0; fibers in np.mean's pairwise order)
FP_HD void record_row(const Params& P, const R8* terms, const R8* energy, const Rep& R, long long step, R8 rate, R8* row) {
    R8 sums[RECORD_TERMS] = {0};
    for (long long n = 0; n < P.M; ++n)
        for (int k = 0; k < RECORD_TERMS; ++k) sums[k] += terms[(long long)RECORD_TERMS * n + k];
    row[REC_STEP] = (R8)step;
    for (int k = 0; k < 9; ++k) row[REC_VIRIAL + k] = R.vir[k];
    for (int k = 0; k < RECORD_TERMS; ++k) row[REC_BRACKET + k] = sums[k];
    row[REC_ENERGY] = fp::np_sum([energy](long long f) { return energy[f]; }, 0, P.F);
    row[REC_MIN_GAP] = R.info[I_MIN_GAP];
    row[REC_CONTACTS] = R.info[I_CONTACTS];
    row[REC_HELD] = R.info[I_HELD];
    for (int k = 0; k < 3; ++k) row[REC_BOX + k] = R.box[k];
    row[REC_RATE] = rate;
    row[REC_OVERLAPS] = R.info[I_OVERLAPS], row[REC_CAPPED] = R.info[I_CAPPED];
}

FP_HD bool adjacent(const Params& P, long long i, long long j) { return j == i + 1 && i / P.N == j / P.N; }

// the NaN part of NumpyFlexibleBackend._check for segment n
FP_HD bool segment_finite(const Rep& R, long long n) {
    bool ok = true;
    for (int k = 0; k < 3; ++k) ok &= isfinite(R.pos[3 * n + k]) && isfinite(R.u[3 * n + k]);
    for (int k = 0; k < 4; ++k) ok &= isfinite(R.q[4 * n + k]);
    return ok;
}
}  // namespace fpf
