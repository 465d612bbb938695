#!/usr/bin/env bash
# Regenerates the paper's two ring models (section 4.1) from their dimensions.
# Run from the repository root after building: scripts/demo.sh or scripts/test.sh build bin.
set -euo pipefail
BINPICK=${BINPICK:-build/bench/binpick}
"$BINPICK" model ring --outer-mm 45 --inner-mm 30 --height-mm 5 --sides 6 --out assets/objects/hex_ring
"$BINPICK" model ring --outer-mm 70 --inner-mm 55 --height-mm 10 --sides 0 --out assets/objects/circular_ring
