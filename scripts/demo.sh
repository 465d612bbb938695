#!/usr/bin/env bash
# The main job on its defaults: installs, builds, drops the paper's
# hexagonal-ring pile (30 rings), then renders it as a Kinect v2 frame with
# exact ground truth, and runs the paper's pipeline (geometric detector, no
# training needed) on three frames of a pick sequence; then the paper's full
# benchmark (section 4.1) for both rings with the shipped YOLO detectors, and
# prints Tables 2-3 beside the paper's.
# Output: out/demo/paper_hex/{scene.json, topview.png, summary.txt}
#         out/demo/paper_hex_frame/{depth.png, ir.png, mask.png, gt.json}
#         out/demo/paper_hex_run/{estimates.csv, estimates_verified.csv, detections.jsonl, frames.jsonl, overlays/}
#         out/demo/paper_reproduction/{report.md, per_pick.csv, summary.json, *.png, overlays/}
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
out=out/demo/paper_hex
# The demo's own folders, from a run before: binpick refuses to write into a
# folder holding files it did not write (summary.txt is the demo's).
rm -rf "$out" out/demo/paper_hex_frame
mkdir -p out/demo
build/bench/binpick scene --config assets/experiments/paper_hex.yaml --out "$out" | tee out/demo/.summary.txt
mv out/demo/.summary.txt "$out/summary.txt"
build/bench/binpick render --config assets/experiments/paper_hex.yaml --out out/demo/paper_hex_frame | tee -a "$out/summary.txt"
rm -rf out/demo/paper_hex_run  # binpick run refuses a non-empty folder
build/bench/binpick run --source sim:assets/experiments/paper_hex.yaml --detector geometric --frames 3 \
  --out out/demo/paper_hex_run | tee -a "$out/summary.txt"
rm -rf out/demo/paper_reproduction
build/bench/binpick bench --config assets/experiments/paper_hex.yaml --config assets/experiments/paper_circular.yaml \
  --out out/demo/paper_reproduction --no-progress | tee -a "$out/summary.txt"
# Tables 2-3 (and what the paper lacks) as the report gives them.
sed -n '/^## /,/^| detector runs/p' out/demo/paper_reproduction/report.md
