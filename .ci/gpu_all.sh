#!/usr/bin/env bash
# Everything new on the card in one short call when device time is scarce, what has never run on a card first:
# 1. the linked-fiber device step's `-m gpu` tests and issue 18's thermal unit (as .ci/gpu_short.sh);
# 2. the device step's benchmark (.ci/gpu_flexible.sh's, fewer replica counts; with its 200-step bitwise check
#    against the CPU engine from each start);
# 3. every other `-m gpu` test;
# 4. issue 20's rigid table (fewer sizes);
# each under its share of ALL_SECONDS. Prints the tables last. Needs the netCDF4/cftime wheels in .whl.
set -u
PACK=gpu_all; . .ci/card_env.sh  # outputs packed into $OUT/gpu_all.tar.gz
FLOCCULATED=""; [ -f .states/ch4_nd_strain15.npz ] && FLOCCULATED="--flocculated .states/ch4_nd_strain15.npz"  # carry .states
total=${ALL_SECONDS:-400}
PYTEST="python3 -m pytest -q -m gpu -p no:cacheprovider -W ignore -rfEs --durations=5"
timeout $(( total * 3 / 10 )) $PYTEST tests/test_gpu_flexible_step.py tests/test_gpu_backend.py -k "flexible or thermal" \
  > "$OUT/pytest_new.txt" 2>&1
echo "== pytest (device step, thermal) rc=$?"
timeout $(( total * 3 / 10 )) python3 benchmarks/flexible_gpu.py --replicas 1,24,192 --threads 128,256 --team-contacts 8,1000000000 --steps 100 --cpu-steps 200 $FLOCCULATED \
  --out "$OUT/flexible_gpu.json" > "$OUT/flexible_gpu.txt" 2>&1
echo "== flexible device step rc=$?"
timeout $(( total * 2 / 10 )) $PYTEST tests/ --ignore=tests/test_io.py --ignore=tests/test_gpu_flexible_step.py -k "not thermal" \
  > "$OUT/pytest.txt" 2>&1
echo "== pytest (the rest) rc=$?"
KERNEL_TIMES=0 THESIS_BASELINE=0 BENCH_SIZES=3200,25600,204800,1638400 BENCH_REPLICAS="64 256" BENCH_SECONDS=$(( total * 2 / 10 )) \
  bash .ci/gpu_rigid_bench.sh > "$OUT/rigid_bench.txt" 2>&1
echo "== rigid bench done"
for f in pytest_new pytest; do
  echo "-- $f"; grep -E "passed|failed|error" "$OUT/$f.txt" | tail -2; grep -E "^(FAILED|ERROR)" "$OUT/$f.txt" | head -10
done
grep -A 40 "^   Phi" "$OUT/flexible_gpu.txt" || tail -12 "$OUT/flexible_gpu.txt"
grep -E "^ *cupy" "$OUT/rigid_bench.txt" | head -20
