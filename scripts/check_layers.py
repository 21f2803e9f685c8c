#!/usr/bin/env python3
"""Checks that the library's layers depend downwards only (docs/architecture.md).

    scripts/check_layers.py [BUILD_DIR]

The layers, lowest first, are the folders under insitu/:

    core < comm < mesh < seva < kernels < extracts < output < render < runtime

Three rules, each a failure when broken:
  1. includes: a file includes private headers of its own layer or of lower
     ones only;
  2. calls: an object file of a layer references no symbol defined by an object
     of a higher layer (read from `nm` of the objects in BUILD_DIR, so it is
     what the linker sees, not what the text suggests);
  3. MPI: only comm/ calls MPI functions (types and constants may appear
     elsewhere, e.g. an MPI_Comm held in a struct).
The folders below kernels/ (core, comm, mesh, seva, kernels) must not see the
context at all (no extracts/context.h, no `ctx->`).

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
LAYERS = ["core", "comm", "mesh", "seva", "kernels", "extracts", "output", "render", "runtime"]
CONTEXT_FREE = {"core", "comm", "mesh", "seva", "kernels"}

# Upward dependencies still present: (kind, from file, to file).  Each is a
# debt: the lower module still reads the context's state.
KNOWN = set(
    tuple(line.split())
    for line in """
""".strip().splitlines()
    if line.strip()
)


# Headers from outside insitu/ that any layer may include: they know nothing of
# the library (no context, no MPI).  viewer/ivhttp.h: insitu-view's server,
# built into the library for output.live (output/live.c).
EXTERNAL_HEADERS = {"ivhttp.h"}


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
            if name == "insitu.h" or name in EXTERNAL_HEADERS:
                continue
            target = hdr.get(name)
            if target is None:
                found.add(("unknown-include", rel(path), name))
                continue
            if rank(layer_of(target)) > rank(me):
                found.add(("include", rel(path), rel(target)))
        if me in CONTEXT_FREE and re.search(r"\bctx->|ins_context_s\b", text):
            found.add(("context", rel(path), "the context (ctx->)"))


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


def self_test():
    """The check catches what it is meant to: in a copy of the tree, a kernel
    that includes the context, a core file that calls MPI and a mesh file that
    reads ctx-> must each be reported."""
    import shutil
    import tempfile
    global LIB
    real = LIB
    with tempfile.TemporaryDirectory() as tmp:
        LIB = os.path.join(tmp, "insitu")
        shutil.copytree(real, LIB)
        with open(os.path.join(LIB, "kernels", "locate.c"), "a") as f:
            f.write('\n#include "context.h"\n')
        with open(os.path.join(LIB, "core", "clock.c"), "a") as f:
            f.write("\nstatic void f(void) { MPI_Barrier(MPI_COMM_WORLD); }\n")
        with open(os.path.join(LIB, "mesh", "mesh.c"), "a") as f:
            f.write("\nstatic int g(ins_context ctx) { return ctx->rank; }\n")
        found = set()
        check_includes(found)
        check_mpi(found)
        LIB = real
    want = {("include", "kernels/locate.c", "extracts/context.h"),
            ("mpi", "core/clock.c", "MPI_Barrier"),
            ("context", "mesh/mesh.c", "the context (ctx->)")}
    missed = want - found
    for m in sorted(missed):
        print("layering self-test: not caught:", *m)
    return not missed


def main():
    if not self_test():
        return 1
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
