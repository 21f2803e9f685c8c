#!/usr/bin/python3
"""The VTK 9.1 side of bench/bench_real_mesh.c: reads the .vtu it wrote (the
cylinder-in-a-channel mesh with point arrays f1, f10, f30, f2 and cell array g)
and prints one JSON object with, for each filter, the best of --repeat warm runs
(the grid is read once; each run builds a new filter) and figures of its output.

  vtkDataSetSurfaceFilter                  the external surface (f2 passed through)
  vtkContour3DLinearGrid_f1/_f10/_f30      zero isosurface of f1/f10/f30, merged points,
                                           normals, f2 interpolated
  vtkCutter                                the plane --plane, f2 interpolated
  vtkThreshold+vtkDataSetSurfaceFilter     cell array g in --threshold, then its surface

With --serve it reads filter names from stdin and answers each with one JSON line,
so that the C side can time VTK and ours case by case in the same minute.
SMP threads: --threads (vtkSMPTools, TBB backend on Debian).  Pure VTK, no numpy.
"""
import argparse, json, sys, time
import vtk

ap = argparse.ArgumentParser()
ap.add_argument("vtu")
ap.add_argument("--repeat", type=int, default=3)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--plane", required=True, help="px,py,pz,nx,ny,nz")
ap.add_argument("--threshold", required=True, help="lo,hi on cell array g")
ap.add_argument("--levels", default="f1,f10,f30")
ap.add_argument("--serve", action="store_true",
                help="answer filter names read from stdin, one JSON line each")
a = ap.parse_args()

vtk.vtkObject.GlobalWarningDisplayOff()
vtk.vtkSMPTools.Initialize(a.threads)
r = vtk.vtkXMLUnstructuredGridReader()
r.SetFileName(a.vtu)
r.Update()
grid = r.GetOutput()
out = {"cells": grid.GetNumberOfCells(), "points": grid.GetNumberOfPoints(),
       "threads": vtk.vtkSMPTools.GetEstimatedNumberOfThreads(),
       "backend": vtk.vtkSMPTools.GetBackend()}


def only_arrays(point_names, cell_names, scalars=None):
    g = vtk.vtkUnstructuredGrid()
    g.ShallowCopy(grid)
    for d, keep in ((g.GetPointData(), point_names), (g.GetCellData(), cell_names)):
        for n in [d.GetArrayName(i) for i in range(d.GetNumberOfArrays())]:
            if n not in keep:
                d.RemoveArray(n)
    if scalars:
        g.GetPointData().SetActiveScalars(scalars)
    return g


def best(make):
    ts, res = [], None
    for _ in range(a.repeat):
        f = make()
        t0 = time.perf_counter()
        f.Update()
        ts.append(time.perf_counter() - t0)
        res = f.GetOutputDataObject(0)
    return min(ts), res


gs = only_arrays(["f2"], [])
plane = vtk.vtkPlane()
pv = [float(x) for x in a.plane.split(",")]
plane.SetOrigin(pv[0:3])
plane.SetNormal(pv[3:6])
lo, hi = [float(x) for x in a.threshold.split(",")]
gt = only_arrays([], ["g"])
giso = {}


def op_surface():
    def mk():
        f = vtk.vtkDataSetSurfaceFilter()
        f.SetInputData(gs)
        return f
    t, pd = best(mk)
    return {"seconds": t, "polys": pd.GetNumberOfPolys(), "points": pd.GetNumberOfPoints()}


def op_contour(name):
    if name not in giso:
        giso[name] = only_arrays([name, "f2"], [], name)
    gi = giso[name]

    def mk():
        f = vtk.vtkContour3DLinearGrid()
        f.SetInputData(gi)
        f.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, name)
        f.SetValue(0, 0.0)
        f.MergePointsOn()
        f.InterpolateAttributesOn()
        f.ComputeNormalsOn()
        return f
    t, pd = best(mk)
    return {"seconds": t, "polys": pd.GetNumberOfPolys(), "points": pd.GetNumberOfPoints()}


def op_cutter():
    def mk():
        f = vtk.vtkCutter()
        f.SetInputData(gs)
        f.SetCutFunction(plane)
        f.GenerateCutScalarsOff()
        return f
    t, pd = best(mk)
    return {"seconds": t, "polys": pd.GetNumberOfPolys(), "points": pd.GetNumberOfPoints()}


def op_threshold():
    ts = []
    for _ in range(a.repeat):
        th = vtk.vtkThreshold()
        th.SetInputData(gt)
        th.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_CELLS, "g")
        th.SetLowerThreshold(lo)
        th.SetUpperThreshold(hi)
        th.SetThresholdFunction(vtk.vtkThreshold.THRESHOLD_BETWEEN)
        sf = vtk.vtkDataSetSurfaceFilter()
        sf.SetInputConnection(th.GetOutputPort())
        t0 = time.perf_counter()
        sf.Update()
        ts.append(time.perf_counter() - t0)
        pd = sf.GetOutput()
        nsel = th.GetOutput().GetNumberOfCells()
    return {"seconds": min(ts), "selected": nsel, "polys": pd.GetNumberOfPolys()}


def run(op):
    if op == "vtkDataSetSurfaceFilter":
        return op_surface()
    if op.startswith("vtkContour3DLinearGrid_"):
        return op_contour(op[len("vtkContour3DLinearGrid_"):])
    if op == "vtkCutter":
        return op_cutter()
    if op == "vtkThreshold+vtkDataSetSurfaceFilter":
        return op_threshold()
    return {"error": "unknown op " + op}


if a.serve:
    # one filter name per line on stdin, one JSON line per answer (the C side times each
    # case right after VTK's, so that both see the same load of a shared machine)
    print(json.dumps(out), flush=True)
    for line in sys.stdin:
        op = line.strip()
        if not op:
            continue
        print(json.dumps({op: run(op)}), flush=True)
else:
    for op in ["vtkDataSetSurfaceFilter"] + ["vtkContour3DLinearGrid_" + n for n in
               a.levels.split(",")] + ["vtkCutter", "vtkThreshold+vtkDataSetSurfaceFilter"]:
        out[op] = run(op)
    print(json.dumps(out))
