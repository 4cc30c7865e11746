#!/usr/bin/env bash
# Reproduce the numbers of the performance issue's closing note:
#   bash benchmarks/run_all.sh [OUT_DIR]        (default benchmarks/results; ~20 min)
#
# 1. all presets, 200 frames, 3 runs (every float is the median of the runs), Open3D included
# 2. the same with PALLETPOSE_NO_NUMBA=1 (one run)
# 3. streaming: 10 000 detect calls on d435, RSS every 500
# Run it alone: the runs must not compete with each other (or with anything else) for the
# two cores. `uptime` is recorded before and after every step.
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

load "start"
palletpose bench --preset all --frames 200 --repeat 3 --stream 0 \
  --json "$OUT/bench.json" --markdown "$OUT/bench.md" | tee "$OUT/bench.txt"
load "after the 3 timed runs"
palletpose bench --preset all --frames 200 --stream 0 --no-numba \
  --json "$OUT/bench_no_numba.json" --markdown "$OUT/bench_no_numba.md" | tee "$OUT/bench_no_numba.txt"
load "after the --no-numba run"
palletpose bench --preset d435 --frames 200 --stream 10000 --no-open3d --no-startup \
  --json "$OUT/stream.json" --markdown "$OUT/stream.md" | tee "$OUT/stream.txt"
load "after streaming"
echo "results in $OUT/"
