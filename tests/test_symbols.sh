#!/bin/sh
# The built shared library never ends the host's process: no undefined
# reference to abort, exit, _exit, _Exit, quick_exit, __assert_fail or
# MPI_Abort (issue 7).  Also checks that the probe would catch one: a tiny
# library that calls abort() must be flagged.
# Usage: test_symbols.sh path/to/libinsitu.so
set -u
lib=${1:?usage: test_symbols.sh libinsitu.so}
forbidden='^(abort|exit|_exit|_Exit|quick_exit|__assert_fail|__assert_perror_fail|MPI_Abort|PMPI_Abort)$'
check() {
  nm -D --undefined-only "$1" | awk '{print $NF}' | sed 's/@.*//' | grep -E "$forbidden"
}
[ -f "$lib" ] || { echo "no such library: $lib"; exit 1; }
bad=$(check "$lib")
if [ -n "$bad" ]; then
  echo "$lib has undefined references that can end the host process:"
  echo "$bad"
  exit 1
fi
# The check itself works: a library calling abort() is caught.
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '#include <stdlib.h>\nvoid f(void) { abort(); }\n' > "$tmp/a.c"
if cc -shared -fPIC -o "$tmp/liba.so" "$tmp/a.c" 2>/dev/null; then
  [ -n "$(check "$tmp/liba.so")" ] || { echo "the symbol check misses abort()"; exit 1; }
fi
exit 0
