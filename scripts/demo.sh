#!/usr/bin/env bash
# Sets up, builds and runs the main job: the mock solver with its default
# configs -- the impact problem (the default run: MP4 movie, PNG and EXR
# stills, surface extracts), then the flow past a cylinder (movie, cut plane,
# PNG stills of the vector grid and the particle traces from above,
# isosurfaces, vector grid, particle traces, wake probe with the measured
# Strouhal number) and the acoustic scattering problem (movie, isosurfaces,
# cut plane, the body magnified 3000x) -- writing into ./out/<problem>.
set -eu
cd "$(dirname "$0")/.."
bash scripts/deps.sh
[ -d build ] || meson setup build -Dbuildtype=release
ninja -C build
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
NP=${NP:-2}
run() { mpirun --oversubscribe -np "$NP" ./build/mock_solver/mock_solver --quiet "$@"; }
run --out out/impact "$@"
# After the run: the impact movie re-rendered from its extract database with the
# plastic-strain range of the whole run (insitu-render, docs/rendering.md)
mpirun --oversubscribe -np "$NP" ./build/tools/insitu-render out/impact \
  --config mock_solver/configs/impact_whole_run.yaml --out out/impact/rendered
run --problem flow --steps 200 --out out/flow
run --problem acoustic --steps 120 --out out/acoustic
echo "outputs in ./out/{impact,flow,acoustic}: movies *.mp4; frames impact/impact/*.png|exr, flow/vectors/*.png; re-rendered: impact/rendered/impact_whole_run.mp4"
if [ -x build/viewer/insitu-view ]; then
  echo "to look at the extracts in a browser: ./build/viewer/insitu-view out   (then open the address it prints; docs/viewer.md)"
else
  echo "open the .pvd files in ParaView (insitu-view was not built: libwebsockets-dev, expat and node/npm are needed)"
fi
