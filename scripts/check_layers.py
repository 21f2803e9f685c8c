#!/usr/bin/env python3
"""Checks that the library's layers depend downwards only (docs/architecture.md).

    scripts/check_layers.py [BUILD_DIR]

The layers, lowest first, are the folders under insitu/:

    core < comm < mesh < seva < kernels < output < extracts < render < runtime

Three rules, each a failure when broken:
  1. includes: a file includes private headers of its own layer or of lower
     ones only;
  2. calls: an object file of a layer references no symbol defined by an object
     of a higher layer (read from `nm` of the objects in BUILD_DIR, so it is
     what the linker sees, not what the text suggests);
  3. MPI: only comm/ calls MPI functions (types and constants may appear
     elsewhere, e.g. an MPI_Comm held in a struct).
The folders below kernels/ (core, comm, mesh, seva, kernels) must not see the
context at all (no runtime/context.h, no `ctx->`).

KNOWN lists the upward dependencies that are still there, each to be removed;
the check fails both on a new one and on a listed one that is gone (so the
list can only shrink).  Exit status 0 when all rules hold, 1 otherwise.
"""
import glob
import os
import re
import subprocess
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
LIB = os.path.join(ROOT, "insitu")
LAYERS = ["core", "comm", "mesh", "seva", "kernels", "output", "extracts", "render", "runtime"]
CONTEXT_FREE = {"core", "comm", "mesh", "seva", "kernels"}

# Upward dependencies still present: (kind, from file, to file).  Each is a
# debt: the lower module still reads the context's state.
KNOWN = set(
    tuple(line.split())
    for line in """
call extracts/particles.c runtime/pipeline.c:ins_pipeline_need
call extracts/probes.c runtime/pipeline.c:ins_pipeline_enter
call extracts/vector_grid.c runtime/pipeline.c:ins_pipeline_need
call mesh/derive.c seva/partition_match.c:ins_shared_sum
call mesh/field.c runtime/pipeline.c:ins_pipeline_enter
call mesh/mesh.c runtime/pipeline.c:ins_pipeline_enter
context mesh/derive.c runtime/context.h
context mesh/field.c runtime/context.h
context mesh/mesh.c runtime/context.h
context seva/partition_match.c runtime/context.h
context seva/partition_match.h runtime/context.h
include core/plane_clip.c kernels/hex_cut.h
include extracts/cutplane.c runtime/context.h
include extracts/edges.c runtime/context.h
include extracts/extract.c runtime/context.h
include extracts/isosurface.c runtime/context.h
include extracts/particles.c runtime/context.h
include extracts/particles.c runtime/pipeline.h
include extracts/probes.c runtime/context.h
include extracts/probes.c runtime/pipeline.h
include extracts/reference.c runtime/context.h
include extracts/seams.c runtime/context.h
include extracts/surface.c runtime/context.h
include extracts/threshold.c runtime/context.h
include extracts/vector_grid.c runtime/context.h
include extracts/vector_grid.c runtime/pipeline.h
include mesh/derive.c runtime/context.h
include mesh/derive.c seva/partition_match.h
include mesh/field.c runtime/context.h
include mesh/field.c runtime/pipeline.h
include mesh/mesh.c runtime/context.h
include mesh/mesh.c runtime/pipeline.h
include output/series.c runtime/context.h
include output/vtk.h extracts/extract.h
include render/scene.c runtime/context.h
include render/scene_config.c runtime/context.h
include render/tween.c runtime/context.h
include seva/partition_match.c runtime/context.h
mpi output/series.c MPI_Op_create
mpi output/series.c MPI_Op_free
mpi output/series.c MPI_Type_commit
mpi output/series.c MPI_Type_contiguous
mpi output/series.c MPI_Type_free
mpi render/composite.c MPI_Comm_rank
mpi render/composite.c MPI_Comm_size
mpi render/composite.c MPI_Irecv
mpi render/composite.c MPI_Isend
mpi runtime/context.c MPI_Comm_dup
mpi runtime/context.c MPI_Comm_free
mpi runtime/context.c MPI_Comm_rank
mpi runtime/context.c MPI_Comm_set_errhandler
mpi runtime/context.c MPI_Comm_size
mpi runtime/context.c MPI_Comm_split_type
mpi runtime/pipeline.c MPI_Query_thread
mpi seva/partition_match.c MPI_Irecv
mpi seva/partition_match.c MPI_Isend
""".strip().splitlines()
    if line.strip()
)


def layer_of(path):
    rel = os.path.relpath(path, LIB).split(os.sep)
    return rel[0] if rel[0] in LAYERS else None


def rank(layer):
    return LAYERS.index(layer)


def sources():
    return sorted(glob.glob(os.path.join(LIB, "*", "*.[ch]")) +
                  glob.glob(os.path.join(LIB, "*", "*", "*.[ch]")))


def headers():
    return {os.path.basename(p): p for p in sources() if p.endswith(".h")}


def rel(p):
    return os.path.relpath(p, LIB)


def check_includes(found):
    hdr = headers()
    for path in sources():
        me = layer_of(path)
        text = open(path, encoding="utf-8").read()
        for name in re.findall(r'^#include "([^"]+)"', text, re.M):
            if name == "insitu.h":
                continue
            target = hdr.get(name)
            if target is None:
                found.add(("unknown-include", rel(path), name))
                continue
            if rank(layer_of(target)) > rank(me):
                found.add(("include", rel(path), rel(target)))
        if me in CONTEXT_FREE and re.search(r"\bctx->|ins_context_s\b", text):
            found.add(("context", rel(path), "runtime/context.h"))


def check_mpi(found):
    call = re.compile(r"\bMPI_[A-Z][a-z]\w*\s*\(")
    for path in sources():
        if layer_of(path) == "comm":
            continue
        text = re.sub(r"/\*.*?\*/", "", open(path, encoding="utf-8").read(), flags=re.S)
        for m in sorted(set(call.findall(text))):
            found.add(("mpi", rel(path), m.rstrip("( ")))


def check_calls(found, build):
    objs = glob.glob(os.path.join(build, "insitu", "libinsitu.a.p", "*.o"))
    if not objs:
        objs = glob.glob(os.path.join(build, "insitu", "libinsitu.so.p", "*.o"))
    if not objs:
        print(f"check_layers: no object files under {build}/insitu (build first)")
        return False
    srcs = {rel(p).replace(os.sep, "_") + ".o": rel(p) for p in sources() if p.endswith(".c")}
    defined, used = {}, []
    for o in objs:
        src = srcs.get(os.path.basename(o))
        if src is None:
            continue
        out = subprocess.run(["nm", o], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[1] in "TDBR":
                defined[parts[2]] = src
            elif len(parts) == 2 and parts[0] == "U":
                used.append((src, parts[1]))
    for src, sym in used:
        tgt = defined.get(sym)
        if tgt and rank(tgt.split("/")[0]) > rank(src.split("/")[0]):
            found.add(("call", src, f"{tgt}:{sym}"))
    return True


def main():
    build = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "build")
    found = set()
    check_includes(found)
    check_mpi(found)
    ok = check_calls(found, build)
    new = sorted(found - KNOWN)
    gone = sorted(KNOWN - found)
    for kind, a, b in new:
        print(f"layering: {kind}: {a} -> {b}")
    for kind, a, b in gone:
        print(f"layering: fixed, remove from KNOWN: {kind} {a} {b}")
    known = len(found & KNOWN)
    print(f"layering: {len(sources())} files, {len(new)} new violations, "
          f"{known} known upward dependencies left, {len(gone)} fixed")
    return 0 if ok and not new and not gone else 1


if __name__ == "__main__":
    sys.exit(main())
