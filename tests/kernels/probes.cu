// Probe kernels of the tests and validation programs (not part of the installed package): each evaluates one
// formula of rigid.cu's device code on given inputs, so that tests/test_gpu_backend.py and
// validation/gpu_validation.py compare it with physics/*.py, plus the FMA-chain roofline kernel k_flops.
// Compiled appended to kernel_source("rigid.cu") (tests/gpu_probes.py), never on their own.
namespace fp {

template <typename T>
__global__ void k_test_contact(const double* s, const double* pi, const double* pj, double l, int P, double* out) {
    const int k = blockIdx.x * blockDim.x + threadIdx.x;
    if (k >= P) return;
    const V3<T> sv = v3<T>((T)s[3 * k], (T)s[3 * k + 1], (T)s[3 * k + 2]);
    const V3<T> a = v3<T>((T)pi[3 * k], (T)pi[3 * k + 1], (T)pi[3 * k + 2]);
    const V3<T> b = v3<T>((T)pj[3 * k], (T)pj[3 * k + 1], (T)pj[3 * k + 2]);
    const Contact<T> c = segment_contact<T>(sv, a, b, (T)l);
    double* o = out + 9 * k;
    o[0] = c.u; o[1] = c.t; o[2] = c.g;
    o[3] = c.n.x; o[4] = c.n.y; o[5] = c.n.z;
    o[6] = c.d.x; o[7] = c.d.y; o[8] = c.d.z;
}

template <typename T>
__global__ void k_test_force(const double* h, int P, double f_rep, double a_rep, double f_att, double a_att, double* out) {
    const int k = blockIdx.x * blockDim.x + threadIdx.x;
    if (k >= P) return;
    out[k] = normal_force_magnitude<T>((T)h[k], (T)f_rep, (T)a_rep, (T)f_att, (T)a_att);
}

template <typename T>
__global__ void k_test_minimum_image(const double* s, int P, double Lx, double Ly, double Lz, double offset, double* out) {
    const int k = blockIdx.x * blockDim.x + threadIdx.x;
    if (k >= P) return;
    const V3<T> v = minimum_image<T>(v3<T>((T)s[3 * k], (T)s[3 * k + 1], (T)s[3 * k + 2]), (T)Lx, (T)Ly, (T)Lz, (T)offset);
    out[3 * k] = v.x; out[3 * k + 1] = v.y; out[3 * k + 2] = v.z;
}

template <typename T>
__global__ void k_flops(T* out, int iters, T seed) {
    // 8 independent FMA chains per thread (2 flops per FMA)
    const int t = blockIdx.x * blockDim.x + threadIdx.x;
    T a[8];
#pragma unroll
    for (int k = 0; k < 8; ++k) a[k] = seed + T(t % 7) * T(1e-3) + T(k);
    const T b = T(0.999999), c = T(1e-7);
    for (int i = 0; i < iters; ++i) {
#pragma unroll
        for (int k = 0; k < 8; ++k) a[k] = fma(a[k], b, c);
    }
    T s = 0;
#pragma unroll
    for (int k = 0; k < 8; ++k) s += a[k];
    if (s == T(-1)) out[t] = s;  // never true; keeps the chains alive
}

}  // namespace fp

extern "C" __global__ void k_test_philox(const unsigned int* counter, unsigned int k0, unsigned int k1, int P, unsigned int* out) {
    const int k = blockIdx.x * blockDim.x + threadIdx.x;
    if (k >= P) return;
    const fp::Words4 w = fp::philox4x32_10(counter[4 * k], counter[4 * k + 1], counter[4 * k + 2], counter[4 * k + 3], k0, k1);
    out[4 * k] = w.w0; out[4 * k + 1] = w.w1; out[4 * k + 2] = w.w2; out[4 * k + 3] = w.w3;
}

extern "C" __global__ void k_test_normals(unsigned int seed, unsigned int replica, long long step, int n_fibers, double* out) {
    const int k = blockIdx.x * blockDim.x + threadIdx.x;
    if (k >= n_fibers) return;
    double z[6];
    fp::brownian_six(seed, replica, step, (unsigned int)k, z);
    for (int i = 0; i < 6; ++i) out[6 * k + i] = z[i];
}
