#!/usr/bin/env bash
# Build the libFuzzer targets of tests/fuzz with clang and run each for a
# bounded time (issue 7, item 8).
#
#   scripts/fuzz.sh [--time SECONDS] [--seed N] [--build DIR] [--keep-crashes] [TARGET...]
#
# TARGET: config, mesh, exodus, viewer (default: all four).  Each target runs on a
# scratch copy of its seed corpus (tests/fuzz/corpus_NAME, plus
# tests/fuzz/regress_NAME), so the repository is not changed; with
# --keep-crashes an input that breaks a rule is copied to
# tests/fuzz/regress_NAME/ (where the fuzz_NAME_replay test runs it from then
# on).  Prints per target: seconds, executions, libFuzzer's cov: (edges) and
# ft: (features) at the end, corpus size, and crashes; exits 1 if any target
# found a crash, 77 (skipped) when clang is not installed.
#
# The build: CC=clang meson setup DIR -Dfuzzing=true -Db_sanitize=address,undefined
# (every object carries -fsanitize=fuzzer-no-link; UBSan findings are fatal).
# --seed N fixes libFuzzer's random seed: the run then tries the same inputs in
# the same order every time, and a shorter run tries a prefix of a longer one.
# scripts/test.sh runs this with --time 20 --seed 1 after the test suite, so CI
# is reproducible (a clean 60 s run here at seed 1 covers CI's 20 s); runs
# without --seed take a new seed each time and are how new inputs are found.
set -u
cd "$(dirname "$0")/.."
root=$PWD
secs=60
build=build-fuzz
keep=0
seed=
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --time) secs=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --keep-crashes) keep=1; shift ;;
    config|mesh|exodus|viewer) targets+=("$1"); shift ;;
    *) echo "unknown argument $1"; exit 2 ;;
  esac
done
[ ${#targets[@]} -eq 0 ] && targets=(config mesh exodus viewer)
if ! command -v clang > /dev/null; then
  echo "fuzz: clang not installed (Debian package clang): fuzzing skipped"
  exit 77
fi
if [ ! -f "$build/build.ninja" ]; then
  CC=clang meson setup "$build" -Dfuzzing=true -Db_sanitize=address,undefined -Db_lundef=false \
    -Dtests=disabled -Dviewer=disabled -Dopenmp=disabled -Dfortran=disabled -Dbuildtype=debugoptimized \
    > "$build.setup.log" 2>&1 || { cat "$build.setup.log"; echo "fuzz: meson setup failed"; exit 1; }
  rm -f "$build.setup.log"
fi
build_targets=()
for t in "${targets[@]}"; do
  if [ "$t" = exodus ] && ! grep -q "fuzz_exodus" "$build/build.ninja"; then
    echo "fuzz: no Exodus library (libexodusii-dev): exodus target skipped"
    continue
  fi
  build_targets+=("tests/fuzz/fuzz_$t")
done
ninja -C "$build" "${build_targets[@]}" > /dev/null || { echo "fuzz: build failed"; exit 1; }

export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_btl=self,vader
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
base=$( [ -d /dev/shm ] && echo /dev/shm || echo /tmp )
work=$(mktemp -d "$base/fuzz_XXXXXX")
trap 'rm -rf "$work"' EXIT
rc=0
printf "%-8s %6s %9s %7s %7s %8s %s\n" target seconds execs cov ft corpus crashes
for t in "${targets[@]}"; do
  exe="$build/tests/fuzz/fuzz_$t"
  [ -x "$exe" ] || continue
  mkdir -p "$work/$t/corpus" "$work/$t/crash"
  seeds=("$root/tests/fuzz/corpus_$t")
  [ -d "$root/tests/fuzz/regress_$t" ] && seeds+=("$root/tests/fuzz/regress_$t")
  # -timeout: an input running longer than 120 s is a hang (an input takes
  # well under a second on an idle machine; 30 s was hit on a loaded one).
  opts=(-max_total_time="$secs" -timeout=120 -report_slow_units=100000 -rss_limit_mb=4096 -print_final_stats=1
        -artifact_prefix="$work/$t/crash/")
  [ -f "$root/tests/fuzz/$t.dict" ] && opts+=(-dict="$root/tests/fuzz/$t.dict")
  [ -n "$seed" ] && opts+=(-seed="$seed")
  case $t in
    # The mesh target renders through OSMesa and runs MPI: their own
    # allocations are not ours; the target checks the library's memory itself
    # (allocator seam back to its baseline after every input).
    mesh) asan=detect_leaks=0 ;;
    *) asan=detect_leaks=1 ;;
  esac
  start=$(date +%s)
  ASAN_OPTIONS=$asan nice -n 5 "$exe" "${opts[@]}" "$work/$t/corpus" "${seeds[@]}" \
    > "$work/$t/log" 2>&1
  frc=$?
  took=$(( $(date +%s) - start ))
  execs=$(grep -o "stat::number_of_executed_units: *[0-9]*" "$work/$t/log" | grep -o "[0-9]*$" | tail -1)
  last=$(grep -E "^#[0-9]+" "$work/$t/log" | grep -E "cov: [0-9]+" | tail -1)
  cov=$(echo "$last" | grep -o "cov: [0-9]*" | grep -o "[0-9]*")
  ft=$(echo "$last" | grep -o "ft: [0-9]*" | grep -o "[0-9]*")
  ncorp=$(ls "$work/$t/corpus" | wc -l)
  crashes=$(ls "$work/$t/crash" | grep -c -E "^(crash|leak|timeout|oom)-")
  printf "%-8s %6s %9s %7s %7s %8s %s\n" "$t" "$took" "${execs:-?}" "${cov:-?}" "${ft:-?}" "$ncorp" "$crashes"
  if [ "$crashes" -gt 0 ] || [ $frc -ne 0 ]; then
    rc=1
    echo "fuzz: $t broke a rule (exit $frc); the report:"
    grep -E -A25 "ERROR: |runtime error|deadly signal|Test unit written" "$work/$t/log" | head -60
    if [ $keep -eq 1 ]; then
      mkdir -p "$root/tests/fuzz/regress_$t"
      for f in "$work/$t/crash"/*; do
        [ -f "$f" ] && cp "$f" "$root/tests/fuzz/regress_$t/" && echo "  kept tests/fuzz/regress_$t/$(basename "$f")"
      done
    fi
  fi
done
exit $rc
