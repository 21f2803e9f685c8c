#!/bin/sh
# The example of a recorder of the solver's own (adaptors/checksum_recorder.c)
# at 2 ranks: rank 0 receives every frame -- 3 key frames (steps 0, 5, 10) and
# 2 in-betweens -- and writes one line per frame, with the body covering
# pixels (finite depth) in each, and different pixels at each time.
set -eu
exe=$1
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
mpirun -np 2 --oversubscribe "$exe" 4 4 4 11 "$out" > "$out/log" 2>&1 || { cat "$out/log"; exit 1; }
f="$out/frames.txt"
cat "$f"
[ "$(grep -c '^frame ' "$f")" -eq 5 ] || { echo "expected 5 frame lines"; exit 1; }
[ "$(grep -c ' key 1 ' "$f")" -eq 3 ] || { echo "expected 3 key frames"; exit 1; }
if grep '^frame ' "$f" | grep -q ' drawn 0$'; then echo "a frame without the body"; exit 1; fi
[ "$(grep '^frame ' "$f" | awk '{print $12}' | sort -u | wc -l)" -eq 5 ] || { echo "frames repeat"; exit 1; }
echo "1 passed, 0 failed"
