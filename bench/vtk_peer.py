#!/usr/bin/python3
"""Times VTK 9.1 filters on a mesh the C benchmark exported, and prints one JSON
object: the best of `--repeat` runs of each filter, with the cell counts and area
of the output so the C side can check both tools drew the same surface."""
import argparse, json, sys, time
import vtk

ap = argparse.ArgumentParser()
ap.add_argument("vtu")
ap.add_argument("--repeat", type=int, default=3)
ap.add_argument("--ops", default="surface,geometry")
ap.add_argument("--iso", type=float, default=None, help="isovalue of point array 'f'")
ap.add_argument("--plane", default=None, help="px,py,pz,nx,ny,nz for cutters")
ap.add_argument("--threshold", default=None, help="lo,hi on cell array 'g'")
a = ap.parse_args()

r = vtk.vtkXMLUnstructuredGridReader()
r.SetFileName(a.vtu)
r.Update()
grid = r.GetOutput()
out = {"cells": grid.GetNumberOfCells(), "threads": vtk.vtkSMPTools.GetEstimatedNumberOfThreads()}

def area(pd):
    m = vtk.vtkMassProperties()
    t = vtk.vtkTriangleFilter()
    t.SetInputData(pd)
    m.SetInputConnection(t.GetOutputPort())
    m.Update()
    return m.GetSurfaceArea()

def best(make):
    ts = []
    res = None
    for _ in range(a.repeat):
        f = make()
        t0 = time.perf_counter()
        f.Update()
        ts.append(time.perf_counter() - t0)
        res = f.GetOutput()
    return min(ts), res

ops = a.ops.split(",")
if "surface" in ops:
    def mk():
        f = vtk.vtkDataSetSurfaceFilter(); f.SetInputData(grid); return f
    t, pd = best(mk)
    out["vtkDataSetSurfaceFilter"] = {"seconds": t, "polys": pd.GetNumberOfCells(), "area": area(pd)}
if "geometry" in ops:
    def mk():
        f = vtk.vtkGeometryFilter(); f.SetInputData(grid); return f
    t, pd = best(mk)
    out["vtkGeometryFilter"] = {"seconds": t, "polys": pd.GetNumberOfCells()}
print(json.dumps(out))
