#!/usr/bin/env bash
# Runs the default runs of the four mock problems (at 1 and 2 ranks) and an
# Exodus replay of a real third-party file, and prints the SHA-256 of every
# extract file, frame and CSV they write (sorted by path), so that two builds
# can be compared byte for byte:
#   bash scripts/output_hashes.sh BUILD > a.txt   (on one commit)
#   bash scripts/output_hashes.sh BUILD > b.txt   (on another)
#   diff a.txt b.txt
# Logs and the run summary (which hold timings) are left out, and so is the scenes index
# insitu_scenes.json (added after the recorded list was taken).  With --check
# FILE it compares against a recorded list instead and exits 1 on a difference.
set -eu
cd "$(dirname "$0")/.."
BUILD=${1:-build}
shift || true
check=""
if [ "${1:-}" = "--check" ]; then check=$2; fi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ms=$BUILD/mock_solver/mock_solver
for np in 1 2; do
  r() { mpirun --oversubscribe -np $np "$ms" --quiet "$@" >/dev/null; }
  r --problem impact --steps 60 --out "$tmp/np$np/impact"
  r --problem box --steps 20 --out "$tmp/np$np/box"
  r --problem flow --steps 60 --out "$tmp/np$np/flow"
  r --problem acoustic --steps 40 --out "$tmp/np$np/acoustic"
done
exo=${EXO_FILE:-../shared/data/real/exodus/lcm__MiniErosion_mechanical_denudation_gold.e}
if [ -f "$exo" ]; then
  mpirun -np 1 "$BUILD/adaptors/exodus_replay" "$exo" --death cell_death --quiet --out "$tmp/exodus" >/dev/null
fi
# insitu_scenes.json (the scenes' cameras for viewers, docs/formats.md) is newer than the
# recorded list tests/golden/outputs.sha256 and left out of it.
( cd "$tmp" && find . -type f ! -name '*.log' ! -name '*summary*' ! -name 'insitu_scenes.json' -print0 | sort -z | xargs -0 sha256sum ) > "$tmp/hashes"
if [ -n "$check" ]; then
  if diff "$check" "$tmp/hashes" > "$tmp/diff"; then
    echo "outputs identical: $(wc -l < "$tmp/hashes") files"
  else
    echo "outputs differ:"; cat "$tmp/diff"; exit 1
  fi
else
  cat "$tmp/hashes"
fi
