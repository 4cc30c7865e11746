#!/usr/bin/env bash
# Before/after on a drifting VM: alternate two commits and compare per stage, each pair scaled
# by the speed of the stages both commits share unchanged.
#   bash benchmarks/alternate.sh REV_BEFORE REV_AFTER [PAIRS=3] [PRESET=d435] [STABLE]
# STABLE: comma list of stages whose code is the same at both commits (default: points,
# floor, band, voxels, clusters, face_ransac); their time ratio gauges the VM's speed during
# each pair. Prints each stage's raw and scaled ratio after/before per pair, and their median.
# Run it alone; each run is `palletpose bench` (200 frames, no Open3D, no start-up, no stream)
# with the commit's own code from a temporary worktree.
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
before="$1"
after="$2"
pairs="${3:-3}"
preset="${4:-d435}"
stable="${5:-points,floor,band,voxels,clusters,face_ransac}"
tmp=$(mktemp -d)
trap 'git worktree remove --force "$tmp/a" 2>/dev/null || true; git worktree remove --force "$tmp/b" 2>/dev/null || true; rm -rf "$tmp"' EXIT
git worktree add -f -q "$tmp/a" "$before"
git worktree add -f -q "$tmp/b" "$after"
for i in $(seq "$pairs"); do
  for side in a b; do
    PYTHONPATH="$tmp/$side/src" python -c "from palletpose.cli import main; main()" bench \
      --preset "$preset" --frames 200 --stream 0 --no-open3d --no-startup \
      --json "$tmp/$side$i.json" >/dev/null 2>&1
  done
done
python - "$tmp" "$pairs" "$preset" "$stable" "$before" "$after" <<'PY'
import json
import statistics
import sys

tmp, pairs, preset, stable = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4].split(",")
before, after = sys.argv[5], sys.argv[6]


def medians(path):
    t = json.load(open(path))["presets"][preset]["timings_ms"]
    return {k: v["median"] for k, v in t.items()}


runs = [(medians(f"{tmp}/a{i}.json"), medians(f"{tmp}/b{i}.json")) for i in range(1, pairs + 1)]
stages = [k for k in runs[0][0] if k != "common_stages"]
print(f"{preset}: {after} / {before}, {pairs} alternated pairs of 200 frames")
print("VM speed (stable stages after/before):", end=" ")
vm = []
for a, b in runs:
    vm.append(sum(b[k] for k in stable) / sum(a[k] for k in stable))
print(" ".join(f"{x:.3f}" for x in vm))
for k in stages:
    raw = [b[k] / a[k] if a[k] > 0 else float("nan") for a, b in runs]
    scaled = [r / v for r, v in zip(raw, vm, strict=True)]
    print(
        f"{k:12s} before {statistics.median(a[k] for a, _ in runs):7.2f} ms"
        f"  after {statistics.median(b[k] for _, b in runs):7.2f} ms"
        f"  raw {' '.join(f'{r:.3f}' for r in raw)}"
        f"  scaled {' '.join(f'{s:.3f}' for s in scaled)}  median {statistics.median(scaled):.3f}"
    )
PY
