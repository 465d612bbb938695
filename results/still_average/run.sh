#!/usr/bin/env bash
# Regenerates results/still_average (after scripts/build.sh), about 14 min on 2 cores.
# Usage: bash results/still_average/run.sh [OUT]   (OUT: results/still_average unless given)
# Per ring: 100 simulated recordings of a still bin (binpick dataset --still:
# 5 frames each of the paper's piles, seed 1), posed by the pipeline with the
# shipped YOLO detector three ways, each scored by binpick eval, all poses
# (estimates.csv: DIR) and the verified ones (estimates_verified.csv: DIR_verified):
#   image0  image 0 alone (the paper's one frame)
#   fuse5   the per-pixel median of images 0-4 (run --fuse 5)
#   avg5    image 0's poses averaged with images 1-4's (run --average 5)
set -euo pipefail
cd "$(dirname "$0")/../.."
B=build/bench/binpick
OUT=${1:-results/still_average}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
for ring in hex circular; do
  cfg=assets/experiments/paper_$ring.yaml
  run=(run --source file:"$WORK/$ring" --config "$cfg" --detector "yolo:assets/detectors/${ring}_ring" --overlays 0)
  $B dataset --config "$cfg" --scenes 100 --frames-per-scene 5 --still --format bop --no-progress --out "$WORK/$ring"
  $B "${run[@]}" --out "$WORK/${ring}_one"
  $B "${run[@]}" --fuse 5 --out "$WORK/${ring}_fuse5"
  $B "${run[@]}" --average 5 --out "$WORK/${ring}_avg5"
  mkdir "$WORK/${ring}_image0"
  for f in estimates estimates_verified; do
    awk -F, 'NR == 1 || $2 == 0' "$WORK/${ring}_one/$f.csv" > "$WORK/${ring}_image0/$f.csv"
  done
  for way in image0 fuse5 avg5; do
    for kind in "" _verified; do
      rm -rf "${OUT:?}/${ring}_$way$kind"
      $B eval --dataset "$WORK/$ring" --estimates "$WORK/${ring}_$way/estimates$kind.csv" --out "$OUT/${ring}_$way$kind"
    done
  done
done
