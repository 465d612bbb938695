#!/usr/bin/env bash
# The main job on its defaults: installs, builds, drops the paper's
# hexagonal-ring pile (30 rings), then renders it as a Kinect v2 frame with
# exact ground truth, and runs the paper's pipeline (geometric detector, no
# training needed) on three frames of a pick sequence.
# Output: out/demo/paper_hex/{scene.json, topview.png, summary.txt}
#         out/demo/paper_hex_frame/{depth.png, ir.png, mask.png, gt.json}
#         out/demo/paper_hex_run/{estimates.csv, detections.jsonl, frames.jsonl, overlays/}
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
out=out/demo/paper_hex
mkdir -p out/demo
build/bench/binpick scene --config assets/experiments/paper_hex.yaml --out "$out" | tee out/demo/.summary.txt
mv out/demo/.summary.txt "$out/summary.txt"
build/bench/binpick render --config assets/experiments/paper_hex.yaml --out out/demo/paper_hex_frame | tee -a "$out/summary.txt"
rm -rf out/demo/paper_hex_run  # binpick run refuses a non-empty folder
build/bench/binpick run --source sim:assets/experiments/paper_hex.yaml --detector geometric --frames 3 \
  --out out/demo/paper_hex_run | tee -a "$out/summary.txt"
