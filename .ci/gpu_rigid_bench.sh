#!/usr/bin/env bash
# Issue 20's table in one device call: the rigid cupy step (r_p = 10, phi = 0.05, Pe = 1, random start, and the
# phi = 0.5 lattice) for N = 1,600 ... 1.6e6 and batches of 16/64/256 x 3200, float32 and float64, beside the
# thesis's own program rebuilt from its text (../shared/thesis_code) at N = 1,600 / 6,400 / 25,600 in the same run.
# Prints one table last; every row is also in $OUT/bench.txt. Run it before and after a kernel change in one call
# where possible (timings are comparable only on the same card).
set -u
export PYTHONPATH=${PYTHONPATH:-$PWD/src} PYTHONUNBUFFERED=1 OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
deadline=$(( $(date +%s) + ${BENCH_SECONDS:-300} ))
left() { local s=$(( deadline - $(date +%s) )); (( s > 1 )) && echo "$s" || echo 1; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$OUT/bench_card.txt"
echo "git HEAD there: $(git rev-parse --short HEAD 2>/dev/null)" | tee -a "$OUT/bench_card.txt"
bench() { timeout "$(left)" python3 -m fiberpipe.cli bench --backend cupy --min-seconds 0.5 "$@" 2>&1 | grep -E "^ *cupy" | tee -a "$OUT/bench.txt"; }
for prec in float32 float64; do
  bench --precision $prec --sizes ${BENCH_SIZES:-1600,3200,6400,25600,102400,409600,1638400} --steps 200
  for r in ${BENCH_REPLICAS:-16 64 256}; do bench --precision $prec --sizes 3200 --replicas $r --steps 100; done
  bench --precision $prec --sizes 3200,102400 --volume-fraction 0.5 --init lattice --steps 200
done
# the layout A/B (cell_order off / on, same card, back to back), the roofline column and the two kernels timed apart on
# steps with and without a rebuild (issue 20 items 1-2; numpy + cupy only)
# (KERNEL_TIMES=0 skips it; it needs about 60-120 s more than the bench above, so give BENCH_SECONDS ~540)
if [ "${KERNEL_TIMES:-1}" = 1 ]; then
  for prec in float32 float64; do
    timeout "$(left)" python3 benchmarks/rigid_kernel_times.py --precision $prec --sizes ${KERNEL_SIZES:-3200,204800} \
      --replicas 1 2>&1 | tee -a "$OUT/kernel_times.txt"
    timeout "$(left)" python3 benchmarks/rigid_kernel_times.py --precision $prec --sizes 3200 --replicas ${KERNEL_REPLICAS:-64,256} \
      2>&1 | grep "^|" | tail -n +3 | tee -a "$OUT/kernel_times.txt"
  done
  # the split integrator's step: the rebuild in k_stiff_share (3 launches) against k_build_list before it (4)
  timeout "$(left)" python3 benchmarks/rigid_kernel_times.py --precision float32 --integrator split --compare merged --sizes 3200 \
    --replicas 1,4 2>&1 | tail -n +2 | tee -a "$OUT/kernel_times.txt"
fi
TC=${THESIS_CODE:-.thesis}  # a copy of ../shared/thesis_code and the thesis text, carried (git-ignored)
if [ -d "$TC/thesis_code" ] && [ "${THESIS_BASELINE:-1}" = 1 ]; then
  RUN_TIMEOUT=60 STEPS=1000 timeout "$(left)" bash "$TC/thesis_code/run_on_gpu.sh" "$TC/chen2020_thesis.txt" /tmp/thesis_run > "$OUT/thesis_code.txt" 2>&1
  echo "== thesis program rc=$?"; tail -5 "$OUT/thesis_code.txt"
fi
echo "== rigid cupy step (fiberpipe bench)"; cat "$OUT/bench.txt"
echo "== layout A/B, roofline, kernel times (benchmarks/rigid_kernel_times.py)"; cat "$OUT/kernel_times.txt"
