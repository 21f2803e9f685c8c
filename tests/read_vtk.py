#!/usr/bin/python3
"""Read an insitu extract (.vtp, .pvtp or .pvd) with VTK's own XML readers,
print a JSON summary and check expectations.  Exits 1 on a mismatch, 2 when
the file cannot be read.

  read_vtk.py FILE.(vtp|pvtp|pvd) [--step I] [--expect-steps N]
      [--expect-points N] [--expect-cells N] [--expect-verts N]
      [--expect-lines N] [--expect-polys N]
      [--expect-point-array NAME[:NCOMP]]... [--expect-cell-array NAME[:NCOMP]]...
      [--expect-values NAME=v0,v1,...]... [--expect-area A] [--tol T]
      [--expect-pieces N] [--expect-normals] [--quiet]
  read_vtk.py --batch LISTFILE
  read_vtk.py --self-test

--batch runs one check per line of LISTFILE (a file and its options, shell
quoting) in one process, and exits with the worst status.

--self-test writes a cube with VTK's own writers (.vtp raw and zlib, .pvtp,
.pvd) and checks that right expectations pass and wrong ones fail.

For a .pvd the dataset at --step (an index into the series, default the last)
is read.  --expect-values compares every component of every tuple of a point
or cell array (or "Points") with the given list, within --tol.  --tol is an
absolute tolerance (default 1e-6) for --expect-area and --expect-values.
Must run with /usr/bin/python3 (the interpreter that has vtk).
"""
import argparse
import json
import math
import os
import sys
import xml.etree.ElementTree as ET

import vtk


def fail(code, msg):
    print("read_vtk.py: " + msg, file=sys.stderr)
    sys.exit(code)


def parse_pvd(path):
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        fail(2, "%s: cannot parse: %s" % (path, exc))
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        fail(2, "%s: not a VTK Collection file" % path)
    coll = root.find("Collection")
    if coll is None:
        fail(2, "%s: no <Collection> element" % path)
    sets = []
    for ds in coll.findall("DataSet"):
        f = ds.get("file")
        if f is None or ds.get("timestep") is None:
            fail(2, "%s: DataSet without file or timestep" % path)
        sets.append((float(ds.get("timestep")), f))
    return sets


def pieces_of(pvtp):
    try:
        root = ET.parse(pvtp).getroot()
    except (ET.ParseError, OSError) as exc:
        fail(2, "%s: cannot parse: %s" % (pvtp, exc))
    ppd = root.find("PPolyData")
    if ppd is None:
        fail(2, "%s: no <PPolyData> element" % pvtp)
    return [p.get("Source") for p in ppd.findall("Piece")]


def read_polydata(path):
    # Messages are collected (and reported on failure), not printed by VTK.
    vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_OFF)
    out = vtk.vtkStringOutputWindow()
    vtk.vtkOutputWindow.SetInstance(out)
    if path.endswith(".pvtp"):
        reader = vtk.vtkXMLPPolyDataReader()
    elif path.endswith(".vtp"):
        reader = vtk.vtkXMLPolyDataReader()
    else:
        fail(2, "%s: expected .vtp, .pvtp or .pvd" % path)
    if not os.path.exists(path):
        fail(2, "%s: no such file" % path)
    reader.SetFileName(path)
    reader.Update()
    text = out.GetOutput()
    if reader.GetErrorCode() != 0 or "ERROR" in text:
        fail(2, "%s: VTK reader failed: %s" % (path, text.strip()))
    return reader.GetOutput(), text.strip()


def arrays(attr):
    res = {}
    for i in range(attr.GetNumberOfArrays()):
        a = attr.GetAbstractArray(i)
        d = {"components": a.GetNumberOfComponents(), "tuples": a.GetNumberOfTuples(),
             "type": a.GetDataTypeAsString()}
        if a.IsNumeric() and a.GetNumberOfTuples() > 0:
            r = [a.GetRange(c) for c in range(a.GetNumberOfComponents())]
            d["range"] = [[float(x[0]), float(x[1])] for x in r]
        res[a.GetName()] = d
    return res


def polygon_area(pd):
    polys = pd.GetPolys()
    if polys.GetNumberOfCells() == 0:
        return 0.0
    pts = pd.GetPoints()
    ids = vtk.vtkIdList()
    it = polys.NewIterator()
    area = 0.0
    it.GoToFirstCell()
    while not it.IsDoneWithTraversal():
        it.GetCurrentCell(ids)
        p0 = pts.GetPoint(ids.GetId(0))
        for i in range(1, ids.GetNumberOfIds() - 1):
            p1 = pts.GetPoint(ids.GetId(i))
            p2 = pts.GetPoint(ids.GetId(i + 1))
            a = [p1[k] - p0[k] for k in range(3)]
            b = [p2[k] - p0[k] for k in range(3)]
            cx = a[1] * b[2] - a[2] * b[1]
            cy = a[2] * b[0] - a[0] * b[2]
            cz = a[0] * b[1] - a[1] * b[0]
            area += 0.5 * math.sqrt(cx * cx + cy * cy + cz * cz)
        it.GoToNextCell()
    return area


def values_of(pd, name):
    if name == "Points":
        if pd.GetPoints() is None:
            return []
        data = pd.GetPoints().GetData()
    else:
        data = pd.GetPointData().GetAbstractArray(name)
        if data is None:
            data = pd.GetCellData().GetAbstractArray(name)
        if data is None:
            return None
    n = data.GetNumberOfTuples() * data.GetNumberOfComponents()
    return [float(data.GetVariantValue(i).ToDouble()) for i in range(n)]


def self_test():
    import contextlib
    import io
    import tempfile
    with tempfile.TemporaryDirectory(prefix="read_vtk_") as d:
        cube = vtk.vtkCubeSource()
        cube.SetXLength(2)
        cube.SetYLength(3)
        cube.SetZLength(4)
        cube.Update()
        for name, zlib in (("raw.vtp", False), ("zlib.vtp", True)):
            w = vtk.vtkXMLPolyDataWriter()
            w.SetFileName(os.path.join(d, name))
            w.SetInputData(cube.GetOutput())
            w.SetDataModeToAppended()
            w.SetHeaderTypeToUInt64()
            if zlib:
                w.SetCompressorTypeToZLib()
            else:
                w.SetCompressorTypeToNone()
            if not w.Write():
                fail(2, "self-test: vtkXMLPolyDataWriter failed")
        pw = vtk.vtkXMLPPolyDataWriter()
        pw.SetFileName(os.path.join(d, "cube.pvtp"))
        pw.SetInputData(cube.GetOutput())
        pw.SetNumberOfPieces(1)
        pw.Write()
        with open(os.path.join(d, "cube.pvd"), "w") as f:
            f.write('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                    '<Collection>\n<DataSet timestep="0" file="raw.vtp"/>\n'
                    '<DataSet timestep="1" file="cube.pvtp"/>\n</Collection>\n</VTKFile>\n')
        with open(os.path.join(d, "zlib.vtp"), "rb") as f:
            data = f.read()
        with open(os.path.join(d, "cut.vtp"), "wb") as f:
            f.write(data[:len(data) // 2])
        ok = "--expect-points 24 --expect-polys 6 --expect-area 52 --expect-normals " \
             "--expect-point-array Normals:3 --quiet"
        cases = [
            ("raw.vtp", ok, 0), ("zlib.vtp", ok, 0), ("cube.pvtp", ok + " --expect-pieces 1", 0),
            ("cube.pvd", ok + " --expect-steps 2", 0), ("cube.pvd", ok + " --step 0", 0),
            ("zlib.vtp", "--expect-points 23 --quiet", 1),
            ("zlib.vtp", "--expect-area 51 --tol 0.5 --quiet", 1),
            ("zlib.vtp", "--expect-cell-array material --quiet", 1),
            ("zlib.vtp", "--expect-point-array Normals:1 --quiet", 1),
            ("zlib.vtp", "--expect-values Normals=0,0,0 --quiet", 1),
            ("cube.pvd", "--expect-steps 3 --quiet", 1),
            ("cut.vtp", "--quiet", 2), ("missing.vtp", "--quiet", 2),
        ]
        with open(os.path.join(d, "list"), "w") as f:
            f.write("%s %s\n%s --expect-points 23 --quiet\n"
                    % (os.path.join(d, "raw.vtp"), ok, os.path.join(d, "zlib.vtp")))
        with open(os.path.join(d, "good"), "w") as f:
            f.write("%s %s\n%s %s\n" % (os.path.join(d, "raw.vtp"), ok,
                                        os.path.join(d, "cube.pvd"), ok))
        cases += [("--batch", os.path.join(d, "list"), 1), ("--batch", os.path.join(d, "good"), 0)]
        bad = 0
        for name, args, want in cases:
            sink = io.StringIO()
            code = 0
            with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                try:
                    main([name if name == "--batch" else os.path.join(d, name)] + args.split())
                except SystemExit as exc:
                    code = exc.code or 0
            if code != want:
                print("self-test: %s %s: exit %s, expected %d\n%s"
                      % (name, args, code, want, sink.getvalue()))
                bad += 1
        sys.exit(1 if bad else 0)


def batch(listfile):
    import shlex
    worst = 0
    with open(listfile) as f:
        lines = [ln for ln in f if ln.strip()]
    for ln in lines:
        try:
            main(shlex.split(ln))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
            if code:
                print("read_vtk.py: failed: %s" % ln.strip(), file=sys.stderr)
            worst = max(worst, code)
    sys.exit(worst)


def main(argv):
    if argv == ["--self-test"]:
        self_test()
    if len(argv) == 2 and argv[0] == "--batch":
        batch(argv[1])
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file")
    ap.add_argument("--step", type=int, default=-1)
    ap.add_argument("--expect-steps", type=int)
    ap.add_argument("--expect-points", type=int)
    ap.add_argument("--expect-cells", type=int)
    ap.add_argument("--expect-verts", type=int)
    ap.add_argument("--expect-lines", type=int)
    ap.add_argument("--expect-polys", type=int)
    ap.add_argument("--expect-pieces", type=int)
    ap.add_argument("--expect-point-array", action="append", default=[])
    ap.add_argument("--expect-cell-array", action="append", default=[])
    ap.add_argument("--expect-values", action="append", default=[])
    ap.add_argument("--expect-normals", action="store_true",
                    help="the point data must have its Normals attribute set")
    ap.add_argument("--expect-area", type=float)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)

    summary = {"file": args.file}
    errors = []
    path = args.file
    if path.endswith(".pvd"):
        sets = parse_pvd(path)
        summary["steps"] = len(sets)
        summary["times"] = [t for t, _ in sets]
        if args.expect_steps is not None and len(sets) != args.expect_steps:
            errors.append("steps: %d, expected %d" % (len(sets), args.expect_steps))
        if not sets:
            print(json.dumps(summary, indent=1))
            if errors:
                fail(1, "; ".join(errors))
            fail(1, "%s: empty series" % path)
        if not -len(sets) <= args.step < len(sets):
            fail(1, "--step %d out of range (%d steps)" % (args.step, len(sets)))
        summary["time"], rel = sets[args.step]
        path = os.path.join(os.path.dirname(path), rel)
        summary["dataset"] = path
    elif args.expect_steps is not None:
        errors.append("--expect-steps needs a .pvd")

    if path.endswith(".pvtp"):
        pieces = pieces_of(path)
        summary["pieces"] = len(pieces)
        for p in pieces:
            if p is None or not os.path.exists(os.path.join(os.path.dirname(path), p)):
                errors.append("piece %s of %s missing" % (p, path))
        if args.expect_pieces is not None and len(pieces) != args.expect_pieces:
            errors.append("pieces: %d, expected %d" % (len(pieces), args.expect_pieces))

    pd, messages = read_polydata(path)
    if messages:
        summary["vtk_messages"] = messages
    summary["points"] = pd.GetNumberOfPoints()
    summary["points_type"] = (pd.GetPoints().GetData().GetDataTypeAsString()
                              if pd.GetPoints() is not None else None)
    summary["cells"] = pd.GetNumberOfCells()
    summary["verts"] = pd.GetNumberOfVerts()
    summary["lines"] = pd.GetNumberOfLines()
    summary["polys"] = pd.GetNumberOfPolys()
    summary["strips"] = pd.GetNumberOfStrips()
    summary["bounds"] = list(pd.GetBounds()) if pd.GetNumberOfPoints() else None
    summary["area"] = polygon_area(pd)
    summary["point_arrays"] = arrays(pd.GetPointData())
    summary["cell_arrays"] = arrays(pd.GetCellData())
    normals = pd.GetPointData().GetNormals()
    summary["normals"] = normals.GetName() if normals is not None else None

    for key in ("points", "cells", "verts", "lines", "polys"):
        want = getattr(args, "expect_" + key)
        if want is not None and summary[key] != want:
            errors.append("%s: %d, expected %d" % (key, summary[key], want))
    if args.expect_normals and summary["normals"] is None:
        errors.append("no Normals attribute in the point data")
    for kind, wants in (("point", args.expect_point_array), ("cell", args.expect_cell_array)):
        have = summary[kind + "_arrays"]
        for w in wants:
            name, _, ncomp = w.partition(":")
            if name not in have:
                errors.append("%s array %s missing (have %s)" % (kind, name, sorted(have)))
            elif ncomp and have[name]["components"] != int(ncomp):
                errors.append("%s array %s: %d components, expected %s"
                              % (kind, name, have[name]["components"], ncomp))
            elif have[name]["tuples"] != summary["points" if kind == "point" else "cells"]:
                errors.append("%s array %s: %d tuples" % (kind, name, have[name]["tuples"]))
    for w in args.expect_values:
        name, _, vals = w.partition("=")
        want = [float(x) for x in vals.split(",")] if vals else []
        got = values_of(pd, name)
        if got is None:
            errors.append("values: no array %s" % name)
        elif len(got) != len(want):
            errors.append("values of %s: %d numbers, expected %d" % (name, len(got), len(want)))
        else:
            bad = [i for i, (g, v) in enumerate(zip(got, want)) if not abs(g - v) <= args.tol]
            if bad:
                i = bad[0]
                errors.append("values of %s: [%d] = %.17g, expected %.17g (%d differ)"
                              % (name, i, got[i], want[i], len(bad)))
    if args.expect_area is not None and not abs(summary["area"] - args.expect_area) <= args.tol:
        errors.append("area: %.17g, expected %.17g" % (summary["area"], args.expect_area))

    summary["ok"] = not errors
    if errors:
        summary["errors"] = errors
    if not args.quiet or errors:
        print(json.dumps(summary, indent=1))
    if errors:
        fail(1, "; ".join(errors))


if __name__ == "__main__":
    main(sys.argv[1:])
