#!/usr/bin/python3
"""The volumetric extracts on the mock solver's problems, read back with VTK.

impact (elements failing as it runs, 1 and 2 ranks): a threshold of the
element field plastic_strain over every value draws exactly the external
surface's polygons (same count, same area; beams carry no plastic_strain, so
no lines); a threshold on [0.02, inf) draws only cells in range, and its
polygons close: with the points shared (feature_angle 180) every edge is
used by an even number of polygons.

flow (the O-grid round a cylinder): a cut plane z = 0.5 lies in the plane,
carries pressure and has no edge with more than two triangles (pieces of the
ranks join exactly: seam vertices have the same bits on both ranks); on one
rank its outline (edges extract of the cut) is exactly its boundary edges;
vorticity isosurfaces have no edge with more than two triangles.

  test_volume_extracts.py MOCK_SOLVER_EXE
"""
import math
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import vtk

EXE = sys.argv[1]
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
vtk.vtkObject.GlobalWarningDisplayOff()
failures = 0


def check(cond, msg):
    global failures
    if not cond:
        failures += 1
        print("FAIL: " + msg, file=sys.stderr)


def run(args, np=1):
    cmd = ([EXE] if np == 1 else ["mpirun", "-np", str(np), "--oversubscribe", EXE]) + args
    p = subprocess.run(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                       timeout=600)
    if p.returncode != 0:
        print(p.stdout[-2000:], p.stderr[-2000:], file=sys.stderr)
    check(p.returncode == 0, "%s exited %d" % (" ".join(cmd), p.returncode))


def series(out, name):
    root = ET.parse(os.path.join(out, name + ".pvd")).getroot()
    files = [os.path.join(out, d.get("file")) for d in root.iter("DataSet")]
    check(len(files) > 0, name + ": empty series")
    return files


def read(path):
    r = vtk.vtkXMLPPolyDataReader()
    r.SetFileName(path)
    r.Update()
    return r.GetOutput()


def polys(pd):
    """Polygons as lists of point ids."""
    out = []
    cells = pd.GetPolys()
    cells.InitTraversal()
    ids = vtk.vtkIdList()
    while cells.GetNextCell(ids):
        out.append([ids.GetId(k) for k in range(ids.GetNumberOfIds())])
    return out


def area(pd):
    a = 0.0
    for q in polys(pd):
        p0 = pd.GetPoint(q[0])
        for k in range(1, len(q) - 1):
            p1, p2 = pd.GetPoint(q[k]), pd.GetPoint(q[k + 1])
            u = [p1[i] - p0[i] for i in range(3)]
            v = [p2[i] - p0[i] for i in range(3)]
            c = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
            a += 0.5 * math.sqrt(sum(x * x for x in c))
    return a


def edge_uses(pd):
    """Edges (by point coordinates, so pieces of several ranks join) -> uses."""
    uses = {}
    for q in polys(pd):
        for k in range(len(q)):
            a, b = pd.GetPoint(q[k]), pd.GetPoint(q[(k + 1) % len(q)])
            if a == b:
                continue
            key = (a, b) if a < b else (b, a)
            uses[key] = uses.get(key, 0) + 1
    return uses


def test_impact(np):
    out = tempfile.mkdtemp(prefix="ins_vol_impact_")
    cfg = os.path.join(out, "cfg.yaml")
    with open(cfg, "w") as f:
        f.write("output: {dir: %s, every: 10}\n"
                "extracts:\n"
                "  skin: {type: surface, feature_angle: 180}\n"
                "  all: {type: threshold, field: plastic_strain, range: [-1e300, 1e300],\n"
                "        feature_angle: 180}\n"
                "  yielded: {type: threshold, field: plastic_strain, range: [0.02, 1e300],\n"
                "            fields: [plastic_strain], feature_angle: 180}\n" % out)
    run(["--problem", "impact", "--elements", "6000", "--steps", "60", "--config", cfg,
         "--out", out, "--quiet"], np)
    skin, allf, yf = series(out, "skin"), series(out, "all"), series(out, "yielded")
    check(len(skin) == len(allf) == len(yf), "impact: series lengths differ")
    some = False
    for s, t, y in zip(skin, allf, yf):
        ps, pt, py = read(s), read(t), read(y)
        check(pt.GetNumberOfPolys() == ps.GetNumberOfPolys(),
              "impact np%d %s: threshold of everything has %d polygons, the surface %d"
              % (np, t, pt.GetNumberOfPolys(), ps.GetNumberOfPolys()))
        check(pt.GetNumberOfLines() == 0, "impact: beams have no plastic_strain, yet lines")
        a, b = area(pt), area(ps)
        check(abs(a - b) <= 1e-9 * b, "impact np%d: areas %.12g vs %.12g" % (np, a, b))
        arr = py.GetCellData().GetArray("plastic_strain")
        n = py.GetNumberOfCells()
        some |= n > 0
        if n:
            check(arr is not None and arr.GetNumberOfTuples() == n, "yielded: no plastic_strain")
            if arr is not None:
                lo = min(arr.GetValue(i) for i in range(n))
                check(lo >= 0.02 * (1 - 1e-6), "yielded: a cell with plastic_strain %g" % lo)
        odd = [k for k, u in edge_uses(py).items() if u % 2]
        check(not odd, "impact np%d %s: %d edges of the yielded surface are open" % (np, y, len(odd)))
    check(some, "impact: nothing yielded (the test needs plastic strain above 0.02)")
    shutil.rmtree(out, ignore_errors=True)


def test_flow(np):
    out = tempfile.mkdtemp(prefix="ins_vol_flow_")
    cfg = os.path.join(out, "cfg.yaml")
    with open(cfg, "w") as f:
        f.write("output: {dir: %s, every: 5}\n"
                "extracts:\n"
                "  mid: {type: cutplane, point: [0, 0, 0.5], normal: [0, 0, 1], fields: [pressure]}\n"
                "  mid_outline: {type: edges, of: mid, feature_angle: 180}\n"
                "  vort: {type: isosurface, field: velocity_vorticity_z, values: [-0.3, 0.3]}\n"
                % out)
    run(["--problem", "flow", "--elements", "8000", "--steps", "10", "--config", cfg,
         "--out", out, "--quiet"], np)
    for m in series(out, "mid"):
        pd = read(m)
        check(pd.GetNumberOfPolys() > 0, "flow: empty cut")
        check(pd.GetPointData().GetArray("pressure") is not None, "flow: cut without pressure")
        odd = [k for k, u in edge_uses(pd).items() if u > 2]
        check(not odd, "flow: cut plane edges used by more than two triangles")
        b = pd.GetBounds()
        for i in range(pd.GetNumberOfPoints()):
            if abs(pd.GetPoint(i)[2] - 0.5) > 1e-9:
                check(False, "flow: cut point off the plane z = 0.5")
                break
        check(b[4] >= 0.5 - 1e-9 and b[5] <= 0.5 + 1e-9, "flow: cut bounds")
    if np == 1:
        for m, o in zip(series(out, "mid"), series(out, "mid_outline")):
            rim = sum(1 for u in edge_uses(read(m)).values() if u == 1)
            lines = read(o).GetNumberOfLines()
            check(rim > 0 and lines == rim, "flow: outline has %d lines, the cut %d boundary edges"
                  % (lines, rim))
    for v in series(out, "vort"):
        pd = read(v)
        bad = [k for k, u in edge_uses(pd).items() if u > 2]
        check(not bad, "flow np%d: %d isosurface edges have more than two triangles" % (np, len(bad)))
    shutil.rmtree(out, ignore_errors=True)


def main():
    for np in (1, 2):
        test_impact(np)
        test_flow(np)
    if failures:
        print("%d failures" % failures, file=sys.stderr)
        sys.exit(1)


main()
