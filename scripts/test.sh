#!/usr/bin/env bash
# Installs what binpick needs, builds everything (tests and benchmarks
# included) and runs all tests with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh -DBINPICK_BUILD_TESTS=ON -DBINPICK_BUILD_BENCHMARKS=ON
ctest --test-dir build --output-on-failure -j "$(nproc)"
