#!/usr/bin/env bash
# insitu-view's page in headless chromium (software WebGL): time to first picture for 1e5, 1e6
# and 1e7 triangles, orbit frames per second at 1e6, states per second stepping 1e5 (see
# bench/viewer_bench.mjs).  Usage: bench/viewer_bench.sh [--sizes 1e5,1e6,1e7] [--keep DIR]
set -eu
cd "$(dirname "$0")/.."
bash scripts/deps.sh > /dev/null
[ -d build-bench ] || meson setup build-bench -Dbuildtype=release > /dev/null
ninja -C build-bench > /dev/null
exec node bench/viewer_bench.mjs build-bench/viewer/insitu-view build-bench/mock_solver/mock_solver "$@"
