#!/usr/bin/env bash
# Sets up, builds and runs the main job: the mock solver with its default
# config, writing extracts (and frames/movies when the build has the renderer)
# to ./out.
set -eu
cd "$(dirname "$0")/.."
bash scripts/deps.sh
[ -d build ] || meson setup build -Dbuildtype=release
ninja -C build
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
NP=${NP:-2}
mpirun --oversubscribe -np "$NP" ./build/mock_solver/mock_solver "$@"
echo "outputs in ./out (open out/*.pvd in ParaView)"
