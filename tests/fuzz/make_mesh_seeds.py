#!/usr/bin/python3
"""Write the seed inputs of tests/fuzz/corpus_mesh in the byte format that
tests/fuzz/fuzz_mesh.c decodes (see its LLVMFuzzerTestOneInput):

  box.bin        2x2x1 hexes (18 nodes), quad4 shells on top, beams along an
                 edge, a bottom side set, global ids, activity, p, velocity,
                 strain; three steps with elements failing (every extract
                 has something to draw)
  box_f32_cb.bin the same in float32, xyz arrays, velocity by callback,
                 static coordinates, int32 ids, no scene (the others have one)
  bad_conn.bin   connectivity past the end and negative, a repeated block id
  nan.bin        NaN and -Inf in the nodal field p
  nan_xyz.bin    NaN and Inf in coordinates
  empty.bin      no nodes, no elements

    /usr/bin/python3 tests/fuzz/make_mesh_seeds.py tests/fuzz/corpus_mesh
"""
import math
import os
import sys

NAN, INF, NINF = 255, 254, 253


def val(v):
    if isinstance(v, int) and v in (NAN, INF, NINF) and False:
        return v
    if isinstance(v, float) and math.isnan(v):
        return NAN
    if v == math.inf:
        return INF
    if v == -math.inf:
        return NINF
    b = int(round(v * 8)) + 16
    assert 0 <= b <= 32, v
    return b


def box(nx=2, ny=2, nz=1):
    nodes, idx = [], {}
    for k in range(nz + 1):
        for j in range(ny + 1):
            for i in range(nx + 1):
                idx[(i, j, k)] = len(nodes)
                nodes.append((i - 1.0, 0.5 * j - 0.5, 1.0 * k))
    hexes = []
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                c = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
                hexes.append([idx[(i + a, j + b, k + d)] for a, b, d in c])
    shells = [h[4:] for h in hexes]
    beams = [[idx[(i, 0, 0)], idx[(i + 1, 0, 0)]] for i in range(nx)]
    return nodes, hexes, shells, beams


def encode(f32=False, arrays=False, static=False, cb=False, bad=False, nan=False, nan_xyz=False, scene=True, steps=3):
    nodes, hexes, shells, beams = box()
    nn = len(nodes)
    out = []
    flags = (1 if f32 else 0) | (2 if arrays else 0) | (4 if static else 0) | 8 | (16 if f32 else 0) | (0x40 if scene else 0)
    out += [flags, nn]
    xyz = [list(p) for p in nodes]
    if nan_xyz:
        xyz[3][1] = float("nan")
        xyz[5][2] = math.inf
    if arrays:
        for c in range(3):
            out += [val(p[c]) for p in xyz]
    else:
        for p in xyz:
            out += [val(x) for x in p]
    out += [0] * nn  # global node ids 100 + i
    blocks = [(0, hexes), (1, shells), (2, beams)]
    out += [len(blocks)]
    for b, (typ, conn) in enumerate(blocks):
        base = 1 if typ == 1 else 0
        bf = typ | (base << 2) | (8 if (typ == 1 or f32) else 0)
        if bad and b == 1:
            bf |= 0x40  # the same block id as block 0
        while bf % 3 != typ:
            bf += 16  # bits 4-5 are free: make bf % 3 the type
        assert bf % 3 == typ and (bf >> 2) & 1 == base
        out += [bf, len(conn)]
        for e, c in enumerate(conn):
            for k, n in enumerate(c):
                if bad and b == 0 and e == 1 and k == 2:
                    out += [254]  # nn + base: one past the end
                elif bad and b == 2 and e == 0 and k == 0:
                    out += [255]  # -1
                else:
                    out += [n]
        of = 1 | (2 if f32 else 0) | 16 | (0x80 if typ == 0 else 0) | (0x40 if f32 else 0)
        if typ == 2:
            of |= 4 | 8  # a material number, then per-element materials
        out += [of]
        out += [0] * len(conn)  # element ids 1000*(b+1) + k
        if typ == 2:
            out += [12] + [1] * len(conn)
        out += [1] * len(conn)  # activity: all alive
        if typ == 0:
            out += [val(0.25 * e - 0.5) for e in range(len(conn))]  # strain
    ns = len(hexes)
    out += [1 | (ns << 4)]
    for e in range(ns):
        out += [e, 4]  # bottom face
    ff = (1 if f32 else 0) | ((2 if cb else 0) << 2) | ((steps - 1) << 4)
    out += [ff]
    p = [x + 0.125 * y for (x, y, z) in xyz]
    if nan:
        p[0], p[7] = float("nan"), -math.inf
    out += [val(v) for v in p]
    if cb:
        out += [val(0.5), 0]  # scale, no failing call
    else:
        for (x, y, z) in nodes:
            out += [val(-y), val(x), val(0.125)]
    for s in range(1, steps):
        for typ, conn in blocks:
            out += [0 if (e + s) % 3 == 0 else 1 for e in range(len(conn))]
            if typ == 0:
                out += [val(0.25 * e - 0.5 + 0.125 * s) for e in range(len(conn))]
        out += [val(v + 0.125 * s) if not (isinstance(v, float) and (math.isnan(v) or math.isinf(v))) else val(v) for v in p]
    return bytes(out)


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "corpus_mesh")
    os.makedirs(out, exist_ok=True)
    seeds = {
        "box.bin": encode(),
        "box_f32_cb.bin": encode(f32=True, arrays=True, static=True, cb=True, scene=False),
        "bad_conn.bin": encode(bad=True, steps=2),
        "nan.bin": encode(nan=True, steps=2),
        "nan_xyz.bin": encode(nan_xyz=True, steps=2),
        "empty.bin": bytes([0, 0, 0, 0, 0]),
    }
    for name, data in seeds.items():
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)
        print(name, len(data))
