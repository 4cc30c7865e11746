#!/usr/bin/env bash
# Reproduce the numbers of the performance issue's closing note:
#   bash benchmarks/run_all.sh [OUT_DIR]        (default benchmarks/results; ~30 min)
#
# 1. all presets, 200 frames, 3 runs (every float is the median of the runs), Open3D included
# 2. the same with PALLETPOSE_NO_NUMBA=1 (one run)
# 3. streaming: 10 000 detect calls on d435, RSS every 500
# 4. streams: 8 approach runs of 40 frames per preset, floor fitted and floor tracked
#    (floor.track), then 10 000 tracked calls on d435 approach runs
# 5. settings interleaved frame by frame (compare_configs.py): range caps, detection stride,
#    with and without a known mount (docs/detector.md's table)
# Run it alone: the runs must not compete with each other (or with anything else) for the
# two cores. `uptime` is recorded before and after every step. Every timed run is pinned to
# one CPU (PIN, default 1; PIN= leaves the scheduler free): the single-core targets measured
# on one core, with the system's own work left to the other one. Pinned, the d435 runs on
# this VM had a 3 % lower median and a 4 % lower p99 than unpinned ones, alternated (the
# Open3D reference runs in the same, pinned process).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-benchmarks/results}"
mkdir -p "$OUT"

# Single-threaded BLAS/OpenMP before numpy loads (palletpose bench also sets these in the
# child interpreter of every preset; exporting them here covers the parent too).
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1

python -c "import open3d" 2>/dev/null || echo "open3d not importable: the comparison is skipped" \
  "(pip install 'palletpose[bench]'; Debian needs apt-get install -y libusb-1.0-0)"

load() { echo "$(date -Is) $1: $(uptime)" | tee -a "$OUT/uptime.txt"; }
PIN="${PIN-1}"
PIN_ARGS=()
TASKSET=()
if [ -n "$PIN" ]; then
  PIN_ARGS=(--pin "$PIN")
  command -v taskset >/dev/null && TASKSET=(taskset -c "$PIN")
fi

load "start"
palletpose bench "${PIN_ARGS[@]}" --preset all --frames 200 --repeat 3 --stream 0 \
  --json "$OUT/bench.json" --markdown "$OUT/bench.md" | tee "$OUT/bench.txt"
load "after the 3 timed runs"
palletpose bench "${PIN_ARGS[@]}" --preset all --frames 200 --stream 0 --no-numba \
  --json "$OUT/bench_no_numba.json" --markdown "$OUT/bench_no_numba.md" | tee "$OUT/bench_no_numba.txt"
load "after the --no-numba run"
palletpose bench "${PIN_ARGS[@]}" --preset d435 --frames 200 --stream 10000 --no-open3d --no-startup \
  --json "$OUT/stream.json" --markdown "$OUT/stream.md" | tee "$OUT/stream.txt"
load "after streaming"
for p in d435 oakd_pro tof; do
  for t in no-track-floor track-floor; do
    palletpose bench "${PIN_ARGS[@]}" --preset "$p" --frames 320 --approach 8 "--$t" --stream 0 --no-open3d \
      --no-startup --json "$OUT/approach_${p}_$t.json" | tee "$OUT/approach_${p}_$t.txt"
  done
done
load "after the approach runs"
palletpose bench "${PIN_ARGS[@]}" --preset d435 --frames 200 --approach 5 --track-floor --stream 10000 \
  --no-open3d --no-startup --json "$OUT/stream_tracked.json" | tee "$OUT/stream_tracked.txt"
load "after the tracked stream"
"${TASKSET[@]}" python benchmarks/compare_configs.py --preset all --repeat 2 default= \
  range4.5=points.depth_max_m=4.5 range4.0=points.depth_max_m=4.0 \
  stride3=points.detect_stride=3 --json "$OUT/settings.json" | tee "$OUT/settings.md"
"${TASKSET[@]}" python benchmarks/compare_configs.py --preset all --repeat 2 --mount default= \
  range4.0=points.depth_max_m=4.0 --json "$OUT/settings_mount.json" | tee "$OUT/settings_mount.md"
load "after the settings comparisons"
echo "results in $OUT/"
