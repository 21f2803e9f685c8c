#!/bin/sh
# Builds the page for meson: installs the npm packages of package-lock.json
# (npm ci) into the build directory once per lock file, then bundles.
#   build.sh SRCDIR OUTDIR
set -eu
src=$1
out=$2
npmdir=$out/../npm
mkdir -p "$npmdir" "$out"
if ! cmp -s "$src/package-lock.json" "$npmdir/package-lock.json" || [ ! -d "$npmdir/node_modules" ]; then
  cp "$src/package.json" "$src/package-lock.json" "$npmdir/"
  (cd "$npmdir" && npm ci --no-audit --no-fund --loglevel=error) >&2
fi
cp "$src/build.mjs" "$npmdir/build.mjs"
node "$npmdir/build.mjs" "$out" "$npmdir/node_modules" "$src"

