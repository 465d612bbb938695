#!/usr/bin/env bash
# The main job on its defaults: installs, builds, and drops the paper's
# hexagonal-ring pile (30 rings), then prints and writes its summary.
# Output: out/demo/paper_hex/{scene.json, topview.png, summary.txt}
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
out=out/demo/paper_hex
mkdir -p out/demo
build/bench/binpick scene --config assets/experiments/paper_hex.yaml --out "$out" | tee out/demo/.summary.txt
mv out/demo/.summary.txt "$out/summary.txt"
