#!/usr/bin/env bash
# Sets up, builds and runs the whole test suite; ends with "N passed, N failed".
set -u
cd "$(dirname "$0")/.."
bash scripts/deps.sh || { echo "dependency installation failed"; echo "0 passed, 1 failed"; exit 1; }
BUILD=${BUILD:-build-test}
if [ ! -d "$BUILD" ]; then
  meson setup "$BUILD" -Db_sanitize=address -Db_lundef=false || { echo "0 passed, 1 failed"; exit 1; }
fi
ninja -C "$BUILD" || { echo "build failed"; echo "0 passed, 1 failed"; exit 1; }
# ASAN_OPTIONS/LSAN_OPTIONS are set per test in tests/meson.build.
meson test -C "$BUILD" --print-errorlogs --num-processes 2 "$@"
rc=$?
# Fuzzing, short and bounded: each libFuzzer target (tests/fuzz) for 20 s when
# clang is installed (a separate clang build, build-fuzz); counts as one test.
# The seed is fixed (FUZZ_SEED, default 1) so that the result is reproducible;
# scripts/fuzz.sh without --seed is the exploratory run.
# FUZZ_SECONDS=0 leaves it out.
fuzz=skip
if [ "${FUZZ_SECONDS:-20}" -gt 0 ] && [ $# -eq 0 ]; then
  bash scripts/fuzz.sh --time "${FUZZ_SECONDS:-20}" --seed "${FUZZ_SEED:-1}"
  case $? in 0) fuzz=ok ;; 77) fuzz=skip ;; *) fuzz=fail ;; esac
fi
/usr/bin/python3 - "$BUILD/meson-logs/testlog.json" "$fuzz" <<'PY'
import json, sys
p = f = s = 0
p, f, s = {"ok": (1, 0, 0), "fail": (0, 1, 0), "skip": (0, 0, 1)}[sys.argv[2]]
try:
    for line in open(sys.argv[1]):
        r = json.loads(line).get("result", "")
        if r in ("OK", "EXPECTEDFAIL"): p += 1
        elif r == "SKIP": s += 1
        else: f += 1
except OSError:
    f = 1
if s:
    print(f"{s} skipped (not counted)")
print(f"{p} passed, {f} failed")
sys.exit(1 if f else 0)
PY
prc=$?
[ $rc -ne 0 ] && exit 1
exit $prc
