// Replays one k_flexible_advance launch, dumped by tests/test_gpu_flexible_races.py, in the host emulation of a
// four-thread block (-DFP_EMULATED_THREADS=4), built with ThreadSanitizer: a phase that reads what another thread
// of the block writes in the same phase (a missing FP_SYNC, a shared slot written twice) is reported.
// g++ -x c++ with the CUDA qualifiers defined away (no device code, no CUDA runtime); "k.cu" is the kernel source as
// NVRTC sees it (backends/kernel_source.py). Arguments: DUMP_DIR R STEP0 N HISTORY MODE EVERY MAX_ROWS ROWS OUTCOMES ARRAYS.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>
using std::isfinite;
#include "k.cu"

static std::vector<char> load(const std::string& path) {
    FILE* f = fopen(path.c_str(), "rb");
    if (!f) {
        perror(path.c_str());
        exit(2);
    }
    fseek(f, 0, SEEK_END);
    const long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    std::vector<char> v(n > 0 ? n : 8);
    if (n > 0 && fread(v.data(), 1, n, f) != (size_t)n) exit(3);
    fclose(f);
    return v;
}

int main(int argc, char** argv) {
    if (argc != 12) return 4;
    const std::string d = argv[1];
    const int R = atoi(argv[2]), history = atoi(argv[5]), mode = atoi(argv[6]), n_arrays = atoi(argv[11]);
    const long long step0 = atoll(argv[3]), n = atoll(argv[4]), every = atoll(argv[7]), max_rows = atoll(argv[8]);
    std::vector<double> rows(atoll(argv[9]), 0.0);
    std::vector<long long> outcome(atoll(argv[10]), 0);
    std::vector<char> params = load(d + "/params.bin"), rs = load(d + "/rscratch.bin"), is = load(d + "/iscratch.bin"),
                      cap = load(d + "/capacity.bin"), rates = load(d + "/rates.bin"), boxes = load(d + "/boxes.bin");
    std::vector<std::vector<char>> arrays;
    for (int k = 0; k < n_arrays; ++k) arrays.push_back(load(d + "/array" + std::to_string(k) + ".bin"));
    std::vector<double*> table;
    for (std::vector<char>& a : arrays) table.push_back((double*)a.data());
    k_flexible_advance(R, (const double*)params.data(), table.data(), (double*)rs.data(), (long long*)is.data(), (const long long*)cap.data(),
                       step0, n, history, mode, (const double*)rates.data(), (const double*)boxes.data(), every, rows.data(), max_rows,
                       outcome.data());
    printf("steps");
    for (size_t k = 0; k < outcome.size(); k += O_STRIDE) printf(" %lld", outcome[k + O_STEPS]);
    printf("\n");
    return 0;
}
