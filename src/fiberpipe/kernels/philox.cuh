// Counter-based Brownian noise on the device: Philox4x32-10 and the Box-Muller transform.
//
// Mirrors fiberpipe/physics/noise.py word for word: key (seed, replica), counter (fiber, step mod 2^32,
// step div 2^32, block), ten rounds with the Weyl key schedule, uniforms (w + 0.5) / 2^32 and Box-Muller in
// float64 whatever the state's precision. The 32-bit words are bit-identical to the NumPy stream; the
// normals differ from NumPy's at most in the last bits of log/sin/cos (CUDA's libdevice vs the host libm).
#pragma once

#ifndef FP_HD
#define FP_HD __host__ __device__ __forceinline__
#endif

namespace fp {

FP_HD unsigned int mulhi32(unsigned int a, unsigned int b) {
#ifdef __CUDA_ARCH__
    return __umulhi(a, b);
#else
    return (unsigned int)(((unsigned long long)a * (unsigned long long)b) >> 32);
#endif
}

struct Words4 {
    unsigned int w0, w1, w2, w3;
};

FP_HD Words4 philox4x32_10(unsigned int c0, unsigned int c1, unsigned int c2, unsigned int c3,
                                                unsigned int k0, unsigned int k1) {
    const unsigned int M0 = 0xD2511F53u, M1 = 0xCD9E8D57u;
    const unsigned int W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
#pragma unroll
    for (int r = 0; r < 10; ++r) {
        const unsigned int hi0 = mulhi32(M0, c0), lo0 = M0 * c0;
        const unsigned int hi1 = mulhi32(M1, c2), lo1 = M1 * c2;
        const unsigned int n0 = hi1 ^ c1 ^ k0;
        const unsigned int n2 = hi0 ^ c3 ^ k1;
        c0 = n0;
        c1 = lo1;
        c2 = n2;
        c3 = lo0;
        k0 += W0;  // the key after the last round is never used
        k1 += W1;
    }
    return Words4{c0, c1, c2, c3};
}

FP_HD double philox_uniform(unsigned int w) {
    return ((double)w + 0.5) * (1.0 / 4294967296.0);
}

// Two N(0,1) numbers from two words (the pair (0,1) or (2,3) of noise.box_muller).
FP_HD void box_muller_pair(unsigned int wa, unsigned int wb, double& z0, double& z1) {
    const double TWO_PI = 6.283185307179586;  // 2.0 * np.pi
    const double ua = philox_uniform(wa);
    const double ub = philox_uniform(wb);
    const double radius = sqrt(-2.0 * log(ua));
    const double angle = TWO_PI * ub;
    z0 = radius * cos(angle);
    z1 = radius * sin(angle);
}

// The first six normals of brownian_normals(seed, replica, step, .)[fiber]: sigma_F (0:3), sigma_T (3:6).
FP_HD void brownian_six(unsigned int seed, unsigned int replica, long long step, unsigned int fiber,
                                             double out[6]) {
    const unsigned int lo = (unsigned int)((unsigned long long)step & 0xFFFFFFFFull);
    const unsigned int hi = (unsigned int)(((unsigned long long)step >> 32) & 0xFFFFFFFFull);
    const Words4 a = philox4x32_10(fiber, lo, hi, 0u, seed, replica);
    const Words4 b = philox4x32_10(fiber, lo, hi, 1u, seed, replica);
    box_muller_pair(a.w0, a.w1, out[0], out[1]);
    box_muller_pair(a.w2, a.w3, out[2], out[3]);
    box_muller_pair(b.w0, b.w1, out[4], out[5]);
}

// All 4 * blocks normals of brownian_normals(seed, replica, step, ., n_blocks=blocks)[fiber] (the inertial model: 3)
FP_HD void brownian_blocks(unsigned int seed, unsigned int replica, long long step, unsigned int fiber, int blocks, double* out) {
    const unsigned int lo = (unsigned int)((unsigned long long)step & 0xFFFFFFFFull);
    const unsigned int hi = (unsigned int)(((unsigned long long)step >> 32) & 0xFFFFFFFFull);
    for (int k = 0; k < blocks; ++k) {
        const Words4 w = philox4x32_10(fiber, lo, hi, (unsigned int)k, seed, replica);
        box_muller_pair(w.w0, w.w1, out[4 * k], out[4 * k + 1]);
        box_muller_pair(w.w2, w.w3, out[4 * k + 2], out[4 * k + 3]);
    }
}

}  // namespace fp
