#!/usr/bin/env bash
# d435 median detect time at each of the given commits (default: every commit since REV):
#   bash benchmarks/history.sh ff4b921            # ff4b921 and every later commit
#   bash benchmarks/history.sh ff4b921 8300cc6    # just these
# Each commit is checked out in a temporary worktree and benchmarked with its own code
# (200 d435 frames, no Open3D, no start-up probe, no stream); prints commit, median, p99.
# Run it alone: the VM drifts by ±1–2 ms between runs, so small steps are within noise.
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
if [ "$#" -eq 1 ]; then
  commits="$1 $(git log --format=%h "$1"..HEAD --reverse)"
else
  commits="$*"
fi
tmp=$(mktemp -d)
trap 'git worktree remove --force "$tmp/wt" 2>/dev/null || true; rm -rf "$tmp"' EXIT
for c in $commits; do
  git worktree add -f -q "$tmp/wt" "$c"
  PYTHONPATH="$tmp/wt/src" python -c "from palletpose.cli import main; main()" bench \
    --preset d435 --frames 200 --stream 0 --no-open3d --no-startup --json "$tmp/r.json" \
    >/dev/null 2>&1
  python - "$c" "$tmp/r.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[2]))["presets"]["d435"]["timings_ms"]["wall"]
print(f"{sys.argv[1]} median {r['median']:.2f} ms p99 {r['p99']:.2f} ms")
PY
  git worktree remove --force "$tmp/wt"
done
