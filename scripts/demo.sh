#!/usr/bin/env bash
# The main job on its defaults: installs, builds, drops the paper's
# hexagonal-ring pile (30 rings), then renders it as a Kinect v2 frame with
# exact ground truth, and prints and writes the summary.
# Output: out/demo/paper_hex/{scene.json, topview.png, summary.txt}
#         out/demo/paper_hex_frame/{depth.png, ir.png, mask.png, gt.json}
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
out=out/demo/paper_hex
mkdir -p out/demo
build/bench/binpick scene --config assets/experiments/paper_hex.yaml --out "$out" | tee out/demo/.summary.txt
mv out/demo/.summary.txt "$out/summary.txt"
build/bench/binpick render --config assets/experiments/paper_hex.yaml --out out/demo/paper_hex_frame | tee -a "$out/summary.txt"
