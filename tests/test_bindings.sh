#!/bin/sh
# Fortran and C++ bindings and the installed tree.
#  1. insitu.h compiles as C++ (-Wall -Wextra -pedantic -Werror) and as C.
#  2. adaptors/fortran_example (Fortran, module insitu) at 1 and 2 ranks and
#     adaptors/cxx_example (C++) write the same surface as the C mock solver's
#     box problem on the same mesh: same polygon count, same area, same field
#     ranges (the analytic box fields at the same times); the Fortran example
#     with its arrays as non-contiguous sections writes the same bytes.
#  3. `meson install --destdir` puts the library, insitu.h, insitu.mod and
#     insitu.pc in place, and a C and a Fortran program build against the
#     installed tree with pkg-config and run.
# Prints only on failure; exit 77 (skip) when the examples were not built.
set -u
B=${INS_BUILD_ROOT:?INS_BUILD_ROOT}
S=${INS_SOURCE_ROOT:?INS_SOURCE_ROOT}
PY=/usr/bin/python3
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
FEX=$B/adaptors/fortran_example
CEX=$B/adaptors/cxx_example
MOCK=$B/mock_solver/mock_solver
for x in "$FEX" "$CEX" "$MOCK"; do
  [ -x "$x" ] || { echo "not built: $x"; exit 77; }
done
T=$(mktemp -d /tmp/test_bindings.XXXXXX)
trap 'rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
quiet() { # run a command, show its output only when it fails
  "$@" >"$T/log" 2>&1 || { fail "$* (exit $?)"; sed 's/^/    /' "$T/log" | tail -20; return 1; }
}

# 1. the header as C++ and as C
MPI_CFLAGS=$(pkg-config --cflags ompi-c 2>/dev/null)
printf '#include "insitu.h"\nint main(void) { return ins_version() == 0; }\n' >"$T/h.cpp"
quiet c++ -std=c++11 -Wall -Wextra -pedantic -Werror -DOMPI_SKIP_MPICXX=1 $MPI_CFLAGS \
  -I"$S/insitu" -fsyntax-only "$T/h.cpp"
cp "$T/h.cpp" "$T/h.c"
quiet cc -std=c99 -Wall -Wextra -pedantic -Werror $MPI_CFLAGS -I"$S/insitu" -fsyntax-only "$T/h.c"

# 2. the examples against the mock solver's box, 6 x 5 x 4 hexes, 12 steps
cat >"$T/box.yaml" <<'EOF'
output:
  every: 11
extracts:
  skin:
    type: surface
    fields: [pressure, velocity, temperature, density]
EOF
quiet "$MOCK" --problem box --dims 6,5,4 --steps 12 --config "$T/box.yaml" --out "$T/mock" --quiet
quiet "$FEX" 6 5 4 12 "$T/box.yaml" "$T/f1"
quiet mpirun -np 2 "$FEX" 6 5 4 12 "$T/box.yaml" "$T/f2"
# the same with coordinates and fields as non-contiguous array sections
# (ins_mesh_set_coords_strided, ins_field_nodal_strided): the same bytes
quiet "$FEX" 6 5 4 12 "$T/box.yaml" "$T/fs1" strided
quiet mpirun -np 2 "$FEX" 6 5 4 12 "$T/box.yaml" "$T/fs2" strided
for r in 1 2; do
  [ -n "$(ls "$T/f$r")" ] || fail "fortran_example at $r ranks wrote nothing"
  diff -r "$T/f$r" "$T/fs$r" >/dev/null || fail "fortran_example strided at $r ranks: other extract files"
done
quiet "$CEX" 6 5 4 12 "$T/box.yaml" "$T/c1"
quiet mpirun -np 3 "$CEX" 6 5 4 12 "$T/box.yaml" "$T/c3"
grep -q "extract skin: 148 cells" "$T/log" || fail "cxx_example at 3 ranks: $(cat "$T/log")"
cat >"$T/compare.py" <<'EOF'
import sys, vtk
def summary(path):
    r = vtk.vtkXMLPPolyDataReader(); r.SetFileName(path); r.Update()
    pd = r.GetOutput()
    area = 0.0
    for c in range(pd.GetNumberOfCells()):
        cell = pd.GetCell(c)
        if cell.GetCellDimension() == 2:
            p = [pd.GetPoint(cell.GetPointId(k)) for k in range(cell.GetNumberOfPoints())]
            for k in range(1, len(p) - 1):
                u = [p[k][i] - p[0][i] for i in range(3)]; v = [p[k + 1][i] - p[0][i] for i in range(3)]
                n = (u[1]*v[2]-u[2]*v[1], u[2]*v[0]-u[0]*v[2], u[0]*v[1]-u[1]*v[0])
                area += 0.5 * sum(x * x for x in n) ** 0.5
    rng = {}
    for d in (pd.GetPointData(), pd.GetCellData()):
        for i in range(d.GetNumberOfArrays()):
            a = d.GetArray(i)
            if d.GetArrayName(i) in ("pressure", "velocity", "temperature", "density"):
                rng[d.GetArrayName(i)] = [a.GetRange(k) for k in range(a.GetNumberOfComponents())]
    return pd.GetNumberOfPolys(), pd.GetNumberOfLines(), area, rng
ref = summary(sys.argv[1])
want_polys = 2 * (6 * 5 + 5 * 4 + 6 * 4)
if ref[0] != want_polys or abs(ref[2] - 6.0) > 1e-9:
    print("mock solver surface: %d polygons, area %.12g; expected %d and 6" % (ref[0], ref[2], want_polys))
    sys.exit(1)
bad = 0
for path in sys.argv[2:]:
    got = summary(path)
    if got[:2] != ref[:2] or abs(got[2] - ref[2]) > 1e-9:
        print("%s: %d polygons, %d lines, area %.12g; mock solver %d, %d, %.12g" % ((path,) + got[:3] + ref[:3]))
        bad = 1
    for k, v in ref[3].items():
        g = got[3].get(k)
        if g is None or any(abs(a - b) > 1e-6 * max(1.0, abs(a)) for x, y in zip(v, g) for a, b in zip(x, y)):
            print("%s: range of %s %s; mock solver %s" % (path, k, g, v))
            bad = 1
sys.exit(bad)
EOF
for d in mock f1 f2 c1 c3; do
  [ -f "$T/$d/skin/skin_s00000011.pvtp" ] || fail "$d: no skin_s00000011.pvtp"
done
quiet $PY "$T/compare.py" "$T/mock/skin/skin_s00000011.pvtp" "$T/f1/skin/skin_s00000011.pvtp" \
  "$T/f2/skin/skin_s00000011.pvtp" "$T/c1/skin/skin_s00000011.pvtp" "$T/c3/skin/skin_s00000011.pvtp"
# A library error reaches the Fortran caller with its message.
"$FEX" 2 2 2 1 "$T/missing.yaml" "$T/fm" >"$T/log" 2>&1 && fail "fortran_example accepted a missing config"
grep -q "fortran_example: ins_context_create_ext: INS_ERR_IO\|cannot open config" "$T/log" ||
  fail "fortran_example: unclear error for a missing config: $(cat "$T/log")"

# 3. install and build against the installed tree
quiet meson install -C "$B" --destdir "$T/dest" --no-rebuild
PREFIX=$(meson introspect "$B" --buildoptions | $PY -c \
  'import json,sys; print(next(o["value"] for o in json.load(sys.stdin) if o["name"]=="prefix"))')
LIBDIR=$(meson introspect "$B" --buildoptions | $PY -c \
  'import json,sys; print(next(o["value"] for o in json.load(sys.stdin) if o["name"]=="libdir"))')
INC=$(meson introspect "$B" --buildoptions | $PY -c \
  'import json,sys; print(next(o["value"] for o in json.load(sys.stdin) if o["name"]=="includedir"))')
R=$T/dest$PREFIX
for f in "$R/$INC/insitu.h" "$R/$INC/insitu.mod" "$R/$LIBDIR/pkgconfig/insitu.pc" \
         "$R/$LIBDIR/libinsitu.so" "$R/$LIBDIR/libinsitu_fortran.so"; do
  [ -f "$f" ] || fail "not installed: ${f#$T/dest}"
done
# The .pc files name the final prefix; point copies at the staged tree.
mkdir -p "$T/pc"
for f in "$R/$LIBDIR"/pkgconfig/insitu*.pc; do
  sed "s|^prefix=.*|prefix=$R|" "$f" >"$T/pc/${f##*/}"
done
export PKG_CONFIG_PATH="$T/pc"
PC="pkg-config"
# In an AddressSanitizer build the installed library needs the ASan runtime
# first in the programs built against it without -fsanitize.
ASAN_LIB=$(ldd "$R/$LIBDIR/libinsitu.so" 2>/dev/null | awk '/libasan/ {print $3}')
PRE=""
[ -n "$ASAN_LIB" ] && PRE="LD_PRELOAD=$ASAN_LIB"
cat >"$T/use.c" <<'EOF'
#include <insitu.h>
#include <stdio.h>
#include <string.h>
int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  ins_context ctx = NULL;
  ins_status st = ins_context_create(MPI_COMM_WORLD, NULL, &ctx);
  int ok = st == INS_OK && strcmp(ins_version(), INSITU_VERSION_STRING) == 0;
  if (ins_context_destroy(&ctx) != INS_OK) ok = 0;
  MPI_Finalize();
  if (!ok) printf("installed library: %s\n", ins_status_string(st));
  return !ok;
}
EOF
if quiet sh -c "cc -std=c11 \$($PC --cflags insitu) '$T/use.c' -o '$T/use_c' \$($PC --libs insitu)"; then
  quiet env $PRE LD_LIBRARY_PATH="$R/$LIBDIR" "$T/use_c"
fi
cat >"$T/use.f90" <<'EOF'
program use_insitu
  use, intrinsic :: iso_c_binding
  use mpi
  use insitu
  implicit none
  type(ins_context) :: ctx
  integer :: ierr, st
  real(c_double), target :: xyz(6, 4)
  call MPI_Init(ierr)
  xyz = 0
  st = ins_context_create(MPI_COMM_WORLD, '', ctx)
  if (st /= INS_OK) print '(a)', 'create: ' // ins_status_string(st)
  if (ins_version() /= '0.1.0') print '(a)', 'version ' // ins_version()
  ! A strided section would need a copy: refused, with a message.
  st = ins_mesh_set_coords(ctx, xyz(1:3, :))
  if (st /= INS_ERR_ARG) print '(a)', 'strided coords: ' // ins_status_string(st)
  if (index(ins_last_error(ctx), 'not contiguous') == 0) print '(a)', 'message: ' // ins_last_error(ctx)
  st = ins_mesh_set_coords(ctx, xyz(1:3, 1:1))
  if (st /= INS_OK) print '(a)', 'contiguous coords: ' // ins_status_string(st)
  st = ins_context_destroy(ctx)
  call MPI_Finalize(ierr)
end program use_insitu
EOF
if quiet sh -c "mpifort \$($PC --cflags insitu-fortran) '$T/use.f90' -o '$T/use_f' \$($PC --libs insitu-fortran)"; then
  env $PRE LD_LIBRARY_PATH="$R/$LIBDIR" "$T/use_f" >"$T/log" 2>&1 || fail "installed Fortran program failed"
  [ -s "$T/log" ] && fail "installed Fortran program: $(cat "$T/log")"
fi
[ $fails -eq 0 ]
