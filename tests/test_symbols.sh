#!/usr/bin/env bash
# The built shared library never ends the host's process: no undefined
# reference to abort, exit, _exit, _Exit, quick_exit, __assert_fail or
# MPI_Abort (issue 7).  Also checks that the probe would catch one: a tiny
# library that calls abort() must be flagged.
# And that it exports exactly the public API: the functions declared with
# INS_EXPORT in insitu.h, nothing else (test hooks and internals are hidden;
# tests link the static library).
# Usage: test_symbols.sh path/to/libinsitu.so [path/to/insitu.h]
set -u
# bash: the comparison uses process substitution
lib=${1:?usage: test_symbols.sh libinsitu.so [insitu.h]}
hdr=${2:-}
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
if [ -n "$hdr" ]; then
  want=$(sed -n 's/^INS_EXPORT [^(]*[ *]\(ins_[a-z_0-9]*\)(.*/\1/p' "$hdr" | sort)
  have=$(nm -D --defined-only "$lib" | awk '$2 ~ /^[TDBRW]$/ {print $3}' | sed 's/@.*//' |
         grep -v '^_' | sort)
  [ -n "$want" ] || { echo "no INS_EXPORT declarations found in $hdr"; exit 1; }
  if [ "$want" != "$have" ]; then
    echo "exported symbols differ from the public API of $hdr:"
    diff <(echo "$want") <(echo "$have") 2>/dev/null || { echo "public:"; echo "$want"; echo "exported:"; echo "$have"; }
    exit 1
  fi
  echo "exports: $(echo "$have" | wc -l) symbols, the public API"
fi
# The check itself works: a library calling abort() is caught.
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '#include <stdlib.h>\nvoid f(void) { abort(); }\n' > "$tmp/a.c"
if cc -shared -fPIC -o "$tmp/liba.so" "$tmp/a.c" 2>/dev/null; then
  [ -n "$(check "$tmp/liba.so")" ] || { echo "the symbol check misses abort()"; exit 1; }
fi
exit 0
