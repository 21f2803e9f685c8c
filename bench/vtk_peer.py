#!/usr/bin/python3
"""Times VTK 9.1 filters on a mesh the C benchmarks exported, and prints one JSON
object: for each filter the best of `--repeat` runs, with figures of the output
(cell counts, areas, sums) so the C side can check both tools computed the same
thing.  Pure VTK, no numpy (the system python has vtk only).

Ops (comma-separated in --ops):
  surface, geometry       vtkDataSetSurfaceFilter / vtkGeometryFilter
  contour3d               vtkContour3DLinearGrid of point array 'f' at --iso, merged
                          points, normals and interpolated 'f2' (what our extract makes)
  contour3d_bare          the same filter with its defaults (no merging, no normals,
                          no attributes): its fastest path
  contour                 vtkContourFilter (normals on, 'f2' carried)
  cutter, planecutter     vtkCutter / vtkPlaneCutter with the plane --plane, 'f2' carried
  threshold               vtkThreshold of cell array 'g' in --threshold, then
                          vtkDataSetSurfaceFilter
  probe                   vtkProbeFilter with vtkStaticCellLocator, --probe box and dims,
                          point array 'U'; also vtkStaticCellLocator build alone
  stream                  vtkStreamTracer, RK2, fixed step --stream, in 'Us'
  particles               vtkParticleTracer, RK2, --particles, 'Ua'/'Ub' alternating
"""
import argparse, json, math, sys, time
import vtk

ap = argparse.ArgumentParser()
ap.add_argument("vtu")
ap.add_argument("--repeat", type=int, default=3)
ap.add_argument("--ops", default="surface,geometry")
ap.add_argument("--iso", type=float, default=None, help="isovalue of point array 'f'")
ap.add_argument("--plane", default=None, help="px,py,pz,nx,ny,nz for the cutters")
ap.add_argument("--threshold", default=None, help="lo,hi on cell array 'g'")
ap.add_argument("--probe", default=None, help="x0,y0,z0,x1,y1,z1,nx,ny,nz: grid of probe points")
ap.add_argument("--seeds", default=None, help="ax,ay,az,bx,by,bz,n: seeds on a line")
ap.add_argument("--stream", default=None, help="step,max_steps: streamlines in 'Us'")
ap.add_argument("--particles", default=None, help="dt,nsteps: pathlines in 'Ua'/'Ub'")
a = ap.parse_args()

vtk.vtkObject.GlobalWarningDisplayOff()
r = vtk.vtkXMLUnstructuredGridReader()
r.SetFileName(a.vtu)
r.Update()
grid = r.GetOutput()
out = {"cells": grid.GetNumberOfCells(), "threads": vtk.vtkSMPTools.GetEstimatedNumberOfThreads(),
       "backend": vtk.vtkSMPTools.GetBackend()}


def only_arrays(point_names, cell_names):
    """A shallow copy of the grid carrying just the named arrays (VTK filters
    interpolate every array they find; ours carry only what is asked)."""
    g = vtk.vtkUnstructuredGrid()
    g.ShallowCopy(grid)
    for pd, keep in ((g.GetPointData(), point_names), (g.GetCellData(), cell_names)):
        names = [pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())]
        for n in names:
            if n not in keep:
                pd.RemoveArray(n)
    if "f" in point_names:
        g.GetPointData().SetActiveScalars("f")
    if "g" in cell_names:
        g.GetCellData().SetActiveScalars("g")
    return g


def best(make, repeat=None):
    ts = []
    res = None
    for _ in range(repeat or a.repeat):
        f = make()
        t0 = time.perf_counter()
        f.Update()
        ts.append(time.perf_counter() - t0)
        res = f.GetOutputDataObject(0)
    return min(ts), res


def as_polydata(obj):
    """vtkPlaneCutter returns a composite dataset: merge its pieces."""
    if obj.IsA("vtkPolyData"):
        return obj
    app = vtk.vtkAppendPolyData()
    it = obj.NewIterator()
    it.InitTraversal()
    while not it.IsDoneWithTraversal():
        d = it.GetCurrentDataObject()
        if d is not None and d.IsA("vtkPolyData"):
            app.AddInputData(d)
        it.GoToNextItem()
    app.Update()
    return app.GetOutput()


def polys_measure(pd, field=None):
    """Area, number of polygons and triangles, and the integral of a point
    field (linear on the fan triangles of each polygon)."""
    pts = pd.GetPoints()
    fa = pd.GetPointData().GetArray(field) if field else None
    polys = pd.GetPolys()
    ids = vtk.vtkIdList()
    polys.InitTraversal()
    area = integral = 0.0
    ntri = 0
    while polys.GetNextCell(ids):
        n = ids.GetNumberOfIds()
        p0 = pts.GetPoint(ids.GetId(0))
        f0 = fa.GetValue(ids.GetId(0)) if fa else 0.0
        for k in range(1, n - 1):
            i1, i2 = ids.GetId(k), ids.GetId(k + 1)
            p1, p2 = pts.GetPoint(i1), pts.GetPoint(i2)
            u = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
            v = (p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2])
            c = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
            ar = 0.5 * math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
            area += ar
            if fa:
                integral += ar * (f0 + fa.GetValue(i1) + fa.GetValue(i2)) / 3.0
            ntri += 1
    return {"polys": pd.GetNumberOfPolys(), "triangles": ntri, "points": pd.GetNumberOfPoints(),
            "area": area, "integral_f2": integral}


ops = a.ops.split(",")
if "surface" in ops or "geometry" in ops:
    def area_mp(pd):
        m = vtk.vtkMassProperties()
        t = vtk.vtkTriangleFilter()
        t.SetInputData(pd)
        m.SetInputConnection(t.GetOutputPort())
        m.Update()
        return m.GetSurfaceArea()
if "surface" in ops:
    def mk():
        f = vtk.vtkDataSetSurfaceFilter(); f.SetInputData(grid); return f
    t, pd = best(mk)
    out["vtkDataSetSurfaceFilter"] = {"seconds": t, "polys": pd.GetNumberOfCells(), "area": area_mp(pd)}
if "geometry" in ops:
    def mk():
        f = vtk.vtkGeometryFilter(); f.SetInputData(grid); return f
    t, pd = best(mk)
    out["vtkGeometryFilter"] = {"seconds": t, "polys": pd.GetNumberOfCells()}

if a.iso is not None:
    giso = only_arrays(["f", "f2"], [])
    if "contour3d" in ops:
        def mk():
            f = vtk.vtkContour3DLinearGrid()
            f.SetInputData(giso)
            f.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "f")
            f.SetValue(0, a.iso)
            f.MergePointsOn()
            f.InterpolateAttributesOn()
            f.ComputeNormalsOn()
            return f
        t, pd = best(mk)
        out["vtkContour3DLinearGrid"] = dict(seconds=t, **polys_measure(pd, "f2"))
    if "contour3d_bare" in ops:
        def mk():
            f = vtk.vtkContour3DLinearGrid()
            f.SetInputData(giso)
            f.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "f")
            f.SetValue(0, a.iso)
            return f
        t, pd = best(mk)
        out["vtkContour3DLinearGrid_bare"] = {"seconds": t, "polys": pd.GetNumberOfPolys(),
                                              "points": pd.GetNumberOfPoints()}
    if "contour" in ops:
        def mk():
            f = vtk.vtkContourFilter()
            f.SetInputData(giso)
            f.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "f")
            f.SetValue(0, a.iso)
            f.ComputeNormalsOn()
            f.ComputeScalarsOff()
            return f
        t, pd = best(mk)
        out["vtkContourFilter"] = dict(seconds=t, **polys_measure(pd, "f2"))

if a.plane is not None:
    pv = [float(x) for x in a.plane.split(",")]
    plane = vtk.vtkPlane()
    plane.SetOrigin(pv[0:3])
    plane.SetNormal(pv[3:6])
    gcut = only_arrays(["f2"], [])
    if "cutter" in ops:
        def mk():
            f = vtk.vtkCutter()
            f.SetInputData(gcut)
            f.SetCutFunction(plane)
            f.GenerateCutScalarsOff()
            return f
        t, pd = best(mk)
        out["vtkCutter"] = dict(seconds=t, **polys_measure(pd, "f2"))
    if "planecutter" in ops:
        def mk():
            f = vtk.vtkPlaneCutter()
            f.SetInputData(gcut)
            f.SetPlane(plane)
            f.InterpolateAttributesOn()
            return f
        t, obj = best(mk)
        out["vtkPlaneCutter"] = dict(seconds=t, **polys_measure(as_polydata(obj), "f2"))

if a.threshold is not None and "threshold" in ops:
    lo, hi = [float(x) for x in a.threshold.split(",")]
    gthr = only_arrays([], ["g"])
    ts, tt = [], []
    for _ in range(a.repeat):
        th = vtk.vtkThreshold()
        th.SetInputData(gthr)
        th.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_CELLS, "g")
        th.SetLowerThreshold(lo)
        th.SetUpperThreshold(hi)
        th.SetThresholdFunction(vtk.vtkThreshold.THRESHOLD_BETWEEN)
        sf = vtk.vtkDataSetSurfaceFilter()
        sf.SetInputConnection(th.GetOutputPort())
        t0 = time.perf_counter()
        th.Update()
        t1 = time.perf_counter()
        sf.Update()
        t2 = time.perf_counter()
        ts.append(t2 - t0)
        tt.append(t1 - t0)
        pd = sf.GetOutput()
        nsel = th.GetOutput().GetNumberOfCells()
    m = polys_measure(pd)
    out["vtkThreshold+vtkDataSetSurfaceFilter"] = {"seconds": min(ts), "threshold_seconds": min(tt),
                                                   "selected": nsel, "polys": m["polys"],
                                                   "area": m["area"]}


def line_seeds(spec):
    v = [float(x) for x in spec.split(",")]
    n = int(v[6])
    pts = vtk.vtkPoints()
    for i in range(n):
        pts.InsertNextPoint([v[d] + (v[3 + d] - v[d]) * i / (n - 1) for d in range(3)])
    s = vtk.vtkPolyData()
    s.SetPoints(pts)
    verts = vtk.vtkCellArray()
    for i in range(n):
        verts.InsertNextCell(1)
        verts.InsertCellPoint(i)
    s.SetVerts(verts)
    return s


if a.probe is not None and "probe" in ops:
    v = [float(x) for x in a.probe.split(",")]
    dims = [int(v[6]), int(v[7]), int(v[8])]
    img = vtk.vtkImageData()
    img.SetDimensions(dims)
    img.SetOrigin(v[0:3])
    img.SetSpacing([(v[3 + d] - v[d]) / (dims[d] - 1) for d in range(3)])
    gpr = only_arrays(["U"], [])

    def mk():
        f = vtk.vtkProbeFilter()
        f.SetInputData(img)
        f.SetSourceData(gpr)
        f.SetCellLocatorPrototype(vtk.vtkStaticCellLocator())
        return f
    t, res = best(mk)
    tl = []  # after the probe: the grid's lazily built structures exist by now
    for _ in range(a.repeat):
        loc = vtk.vtkStaticCellLocator()
        loc.SetDataSet(gpr)
        t0 = time.perf_counter()
        loc.BuildLocator()
        tl.append(time.perf_counter() - t0)
    mask = res.GetPointData().GetArray("vtkValidPointMask")
    u = res.GetPointData().GetArray("U")
    found, s = 0, 0.0
    for i in range(res.GetNumberOfPoints()):
        if mask.GetValue(i):
            found += 1
            x = u.GetTuple3(i)
            s += x[0] + x[1] + x[2]
    out["vtkProbeFilter"] = {"seconds": t, "locator_seconds": min(tl), "found": found, "sum_u": s}

if a.stream is not None and "stream" in ops:
    step, nmax = a.stream.split(",")
    step, nmax = float(step), int(nmax)
    seeds = line_seeds(a.seeds)
    gst = only_arrays(["Us"], [])
    gst.GetPointData().SetActiveVectors("Us")
    best_t, best_res, best_name = None, None, None
    for name, interp in (("point_locator", 0), ("cell_locator", 1)):
        def mk():
            f = vtk.vtkStreamTracer()
            f.SetInputData(gst)
            f.SetSourceData(seeds)
            f.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "Us")
            f.SetIntegratorTypeToRungeKutta2()
            f.SetIntegrationStepUnit(vtk.vtkStreamTracer.LENGTH_UNIT)
            f.SetInitialIntegrationStep(step)
            f.SetMinimumIntegrationStep(step)
            f.SetMaximumIntegrationStep(step)
            f.SetMaximumNumberOfSteps(nmax + 10)
            f.SetMaximumPropagation(step * nmax * (1 + 1e-9))
            f.SetIntegrationDirectionToForward()
            f.SetComputeVorticity(False)
            f.SetInterpolatorType(interp)
            return f
        t, res = best(mk)
        out["vtkStreamTracer_" + name] = {"seconds": t}
        if best_t is None or t < best_t:
            best_t, best_res, best_name = t, res, name
    pts = best_res.GetPoints()
    lines = best_res.GetLines()
    ids = vtk.vtkIdList()
    lines.InitTraversal()
    length, npts = 0.0, 0
    while lines.GetNextCell(ids):
        npts += ids.GetNumberOfIds()
        for k in range(ids.GetNumberOfIds() - 1):
            p, q = pts.GetPoint(ids.GetId(k)), pts.GetPoint(ids.GetId(k + 1))
            length += math.sqrt(sum((p[d] - q[d]) ** 2 for d in range(3)))
    out["vtkStreamTracer"] = {"seconds": best_t, "interpolator": best_name,
                              "lines": best_res.GetNumberOfLines(), "points": npts, "length": length}

if a.particles is not None and "particles" in ops:
    from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase
    dt, nsteps = a.particles.split(",")
    dt, nsteps = float(dt), int(nsteps)
    base = only_arrays([], [])
    arrays = []
    for name in ("Ua", "Ub"):
        arr = vtk.vtkDoubleArray()
        arr.DeepCopy(grid.GetPointData().GetArray(name))
        arr.SetName("vel")
        arrays.append(arr)
    times = [k * dt for k in range(nsteps + 1)]

    class Source(VTKPythonAlgorithmBase):
        """The solver's time steps: the same mesh, the velocity of step k is
        Ua for even k and Ub for odd k (linear in time in between)."""
        def __init__(self):
            VTKPythonAlgorithmBase.__init__(self, nInputPorts=0, nOutputPorts=1,
                                            outputType="vtkUnstructuredGrid")
            self.seconds = 0.0

        def RequestInformation(self, request, inInfo, outInfo):
            info = outInfo.GetInformationObject(0)
            info.Set(vtk.vtkStreamingDemandDrivenPipeline.TIME_STEPS(), times, len(times))
            info.Set(vtk.vtkStreamingDemandDrivenPipeline.TIME_RANGE(), [times[0], times[-1]], 2)
            return 1

        def RequestData(self, request, inInfo, outInfo):
            t0 = time.perf_counter()
            info = outInfo.GetInformationObject(0)
            t = info.Get(vtk.vtkStreamingDemandDrivenPipeline.UPDATE_TIME_STEP())
            k = int(round(t / dt))
            o = vtk.vtkUnstructuredGrid.GetData(outInfo)
            o.ShallowCopy(base)
            o.GetPointData().AddArray(arrays[k % 2])
            o.GetPointData().SetActiveVectors("vel")
            o.GetInformation().Set(vtk.vtkDataObject.DATA_TIME_STEP(), t)
            self.seconds += time.perf_counter() - t0
            return 1

    seeds = line_seeds(a.seeds)
    src = Source()
    pt = vtk.vtkParticleTracer()
    pt.SetInputConnection(0, src.GetOutputPort())
    pt.SetInputData(1, seeds)
    pt.SetInputArrayToProcess(0, 0, 0, vtk.vtkDataObject.FIELD_ASSOCIATION_POINTS, "vel")
    pt.SetIntegratorType(0)  # RUNGE_KUTTA2
    pt.SetStartTime(0.0)
    pt.SetTerminationTime(times[-1])
    pt.SetStaticMesh(1)
    pt.SetStaticSeeds(1)
    pt.SetComputeVorticity(0)
    t0 = time.perf_counter()
    pt.Update()
    t = time.perf_counter() - t0
    res = pt.GetOutput()
    sx = [0.0, 0.0, 0.0]
    for i in range(res.GetNumberOfPoints()):
        p = res.GetPoint(i)
        for d in range(3):
            sx[d] += p[d]
    out["vtkParticleTracer"] = {"seconds": t, "source_seconds": src.seconds,
                                "particles": res.GetNumberOfPoints(),
                                "sum_x": sx[0], "sum_y": sx[1], "sum_z": sx[2]}
print(json.dumps(out))
