#!/usr/bin/python3
"""End-to-end tests of the mock solver driving the library, read back with VTK.

  test_mock_solver.py MOCK_SOLVER_EXE

- --help (exit 0, names every option and problem) and bad arguments (exit 2 with usage);
- box (permuted numbering): the surface has exactly 2(nx ny + ny nz + nz nx) quads and area 6
  at 1, 2 and 4 ranks (also with slabs that leave ranks empty), its fields are present and the
  pressure at every surface point is the analytic value;
- impact: the number of surface cells changes as elements fail and is the same at 1/2/4 ranks
  (and at 3 ranks in slabs);
- flow: at a wake point on the centre line the velocity is periodic with the shedding period
  (v flips sign every half period), so a probe measures St = 0.21;
- flow2d (its built-in config): a planar quad mesh in z = 0; the stream function on the plane
  is constant along the cylinder wall (a streamline, to 2% of its range over the domain, which
  is about U * 10) and grows with y across the far field; the PNG stills are written.
Prints only on failure.  Must run with /usr/bin/python3 (the interpreter that has vtk).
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
TMP = tempfile.mkdtemp(prefix="test_mock_solver_")
FAILURES = []

ENV = dict(os.environ)
ENV.update({"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
            "OMPI_MCA_rmaps_base_oversubscribe": "1"})


def check(cond, msg):
    if not cond:
        FAILURES.append(msg)
    return cond


def run(args, np=1, expect_rc=0):
    cmd = [EXE] + args
    if np > 1:
        cmd = ["mpirun", "--oversubscribe", "-np", str(np)] + cmd
    p = subprocess.run(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       universal_newlines=True, timeout=240)
    if p.returncode != expect_rc:
        FAILURES.append("%s: exit %d, expected %d\nstdout:\n%s\nstderr:\n%s"
                        % (" ".join(cmd), p.returncode, expect_rc, p.stdout[-3000:],
                           p.stderr[-3000:]))
    return p


def config(name, text):
    path = os.path.join(TMP, name + ".yaml")
    with open(path, "w") as f:
        f.write(text)
    return path


def series(out, extract):
    """[(time, vtkPolyData)] of an extract's .pvd series."""
    pvd = os.path.join(out, extract + ".pvd")
    if not check(os.path.exists(pvd), "%s missing" % pvd):
        return []
    res = []
    for ds in ET.parse(pvd).getroot().find("Collection").findall("DataSet"):
        r = vtk.vtkXMLPPolyDataReader()
        r.SetFileName(os.path.join(out, ds.get("file")))
        r.Update()
        res.append((float(ds.get("timestep")), r.GetOutput()))
    return res


def points(pd):
    return [pd.GetPoint(i) for i in range(pd.GetNumberOfPoints())]


def area(pd):
    pts = points(pd)
    total = 0.0
    ids = vtk.vtkIdList()
    polys = pd.GetPolys()
    polys.InitTraversal()
    while polys.GetNextCell(ids):
        p = [pts[ids.GetId(i)] for i in range(ids.GetNumberOfIds())]
        for i in range(1, len(p) - 1):
            a = [p[i][k] - p[0][k] for k in range(3)]
            b = [p[i + 1][k] - p[0][k] for k in range(3)]
            c = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
            total += 0.5 * math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2)
    return total


def point_array(pd, name):
    """The tuples of a point array, or None."""
    a = pd.GetPointData().GetArray(name)
    return None if a is None else [a.GetTuple(i) for i in range(a.GetNumberOfTuples())]


def test_cli():
    p = run(["--help"])
    for word in ("--problem", "--elements", "--dims", "--steps", "--dt", "--config", "--out",
                 "--seed", "--quiet", "--help", "box", "impact", "flow"):
        check(word in p.stdout, "--help does not mention %s" % word)
    for bad in (["--problem", "nope"], ["--elements", "-3"], ["--dims", "2,2"],
                ["--frobnicate"], ["--steps", "x"], ["--problem", "impact", "--dims", "2,2,2"],
                ["--dt", "0"], ["stray"]):
        p = run(bad, expect_rc=2)
        check("usage:" in p.stderr, "%s: no usage on stderr" % bad)
    # A config the library refuses: the solver reports it and runs to the end (exit 3).
    missing = os.path.join(TMP, "no_such.yaml")
    p = run(["--problem", "box", "--dims", "2,2,2", "--steps", "2", "--config", missing,
             "--out", os.path.join(TMP, "cfgfail")], expect_rc=3)
    check("ins_context_create_ext failed" in p.stderr and "no_such.yaml" in p.stderr,
          "a missing config is not reported: %s" % p.stderr)
    check("step      1" in p.stdout, "the solver did not run on without the library")


BOX_CFG = """output:
  every: 1
  compress: %s
extracts:
  skin:
    type: surface
    fields: [pressure, velocity, temperature, density]
"""


def test_box():
    for np, dims, extra, comp in ((1, (3, 4, 5), [], "false"), (2, (3, 4, 5), [], "true"),
                                  (4, (3, 4, 5), [], "false"),
                                  (4, (2, 3, 2), ["--partition", "slab"], "false")):
        nx, ny, nz = dims
        out = os.path.join(TMP, "box_np%d_%d%d%d" % (np, nx, ny, nz))
        cfg = config("box_%s" % comp, BOX_CFG % comp)
        run(["--problem", "box", "--dims", "%d,%d,%d" % dims, "--steps", "3", "--config", cfg,
             "--out", out, "--quiet"] + extra, np=np)
        s = series(out, "skin")
        what = "box %s np %d %s" % (dims, np, " ".join(extra))
        if not check(len(s) == 3, "%s: %d outputs, expected 3" % (what, len(s))):
            continue
        quads = 2 * (nx * ny + ny * nz + nz * nx)
        for t, pd in s:
            check(pd.GetNumberOfPolys() == quads,
                  "%s t=%g: %d polys, expected %d" % (what, t, pd.GetNumberOfPolys(), quads))
            a = area(pd)
            check(abs(a - 6.0) < 1e-9, "%s t=%g: area %.12g, expected 6" % (what, t, a))
            for name, nc in (("pressure", 1), ("velocity", 3), ("temperature", 1)):
                arr = point_array(pd, name)
                if check(arr is not None, "%s: point array %s missing" % (what, name)):
                    check(len(arr) == pd.GetNumberOfPoints() and all(len(x) == nc for x in arr),
                          "%s: %s has the wrong shape" % (what, name))
            check(pd.GetCellData().GetArray("density") is not None,
                  "%s: cell array density missing" % what)
            xyz = points(pd)
            p = point_array(pd, "pressure")
            if p is not None and xyz:
                want = [math.sin(2 * math.pi * (x - 0.5 * t)) * math.cos(math.pi * y) *
                        math.cos(0.5 * math.pi * z) for x, y, z in xyz]
                err = max(abs(a[0] - b) for a, b in zip(p, want))
                check(err < 1e-5, "%s t=%g: pressure differs from the analytic value by %g"
                      % (what, t, err))


IMPACT_CFG = """output:
  every: 10
extracts:
  skin:
    type: surface
    fields: [displacement, velocity, plastic_strain]
"""


def test_impact():
    cfg = config("impact", IMPACT_CFG)
    counts = {}
    for np, part in ((1, "rcb"), (2, "rcb"), (4, "rcb"), (3, "slab")):
        out = os.path.join(TMP, "impact_np%d" % np)
        run(["--problem", "impact", "--elements", "3000", "--steps", "100", "--config", cfg,
             "--out", out, "--quiet", "--partition", part], np=np)
        s = series(out, "skin")
        check(len(s) == 10, "impact np %d: %d outputs, expected 10" % (np, len(s)))
        counts[np] = [(pd.GetNumberOfPolys(), pd.GetNumberOfLines()) for _, pd in s]
        for t, pd in s[-1:]:
            for name in ("displacement", "velocity"):
                check(point_array(pd, name) is not None,
                      "impact np %d: point array %s missing" % (np, name))
            check(pd.GetCellData().GetArray("plastic_strain") is not None,
                  "impact np %d: cell array plastic_strain missing" % np)
    c1 = counts.get(1, [])
    if check(len(c1) == 10, "impact: no serial series"):
        polys = [c[0] for c in c1]
        check(len(set(polys)) >= 3, "impact: the surface does not change as elements fail: %s"
              % polys)
        check(polys[0] == polys[1], "impact: the surface changed before contact: %s" % polys)
        check(len(set(c[1] for c in c1)) == 1 and c1[0][1] == 6 * 28,
              "impact: expected %d beam lines at every step: %s" % (6 * 28, c1))
    for np in (2, 4, 3):
        check(counts.get(np) == c1, "impact: cells at np %d %s differ from serial %s"
              % (np, counts.get(np), c1))


FLOW_CFG = """output:
  every: 1
extracts:
  skin:
    type: surface
    fields: [velocity, pressure]
"""


def test_flow():
    out = os.path.join(TMP, "flow")
    cfg = config("flow", FLOW_CFG)
    run(["--problem", "flow", "--elements", "2000", "--steps", "61", "--config", cfg,
         "--out", out, "--quiet"], np=2)
    s = series(out, "skin")
    if not check(len(s) == 61, "flow: %d outputs, expected 61" % len(s)):
        return
    u, v = [], []
    for _, pd in s:
        d = [(x - 3.0) ** 2 + y * y + z * z for x, y, z in points(pd)]
        if not check(d and min(d) < 0.5, "flow: no surface point near (3, 0, 0)"):
            return
        i = d.index(min(d))
        vel = pd.GetPointData().GetArray("velocity")
        if not check(vel is not None, "flow: point array velocity missing"):
            return
        u.append(vel.GetComponent(i, 0))
        v.append(vel.GetComponent(i, 1))
    amp = max(abs(x) for x in v)
    check(amp > 0.05, "flow: no cross-stream oscillation in the wake (amplitude %g)" % amp)
    # dt = T/40: one period is 40 steps, half a period 20.
    err_p = max(abs(v[k + 40] - v[k]) for k in range(21))
    err_h = max(abs(v[k + 20] + v[k]) for k in range(41))
    err_u = max(abs(u[k + 20] - u[k]) for k in range(41))
    check(err_p < 1e-4 * amp and err_h < 1e-4 * amp and err_u < 1e-4,
          "flow: wake velocity not periodic at f = 0.21: %g %g %g" % (err_p, err_h, err_u))


def test_flow2d():
    out = os.path.join(TMP, "flow2d")
    run(["--problem", "flow2d", "--elements", "1500", "--steps", "51", "--out", out, "--quiet"])
    s = series(out, "plane")
    if not check(len(s) == 6, "flow2d: %d outputs, expected 6" % len(s)):
        return
    _, pd = s[-1]
    pts = points(pd)
    check(all(z == 0.0 for _, _, z in pts), "flow2d: the plane is not z = 0")
    psi = point_array(pd, "velocity_stream_function")
    if not check(psi is not None, "flow2d: no velocity_stream_function on the plane"):
        return
    psi = [t[0] for t in psi]
    check(all(math.isfinite(v) for v in psi), "flow2d: stream function not finite everywhere")
    span = max(psi) - min(psi)
    wall = [psi[i] for i, (x, y, _) in enumerate(pts) if abs(math.hypot(x, y) - 0.5) < 1e-6]
    check(len(wall) > 8 and span > 8, "flow2d: %d wall points, psi range %g" % (len(wall), span))
    check(max(wall) - min(wall) < 0.02 * span,
          "flow2d: psi varies by %g along the cylinder wall (range %g)" % (max(wall) - min(wall), span))
    top = [psi[i] for i, (x, y, _) in enumerate(pts) if y > 4.9]
    bot = [psi[i] for i, (x, y, _) in enumerate(pts) if y < -4.9]
    check(top and bot and min(top) > max(bot) + 8, "flow2d: psi does not grow with y across the flow")
    for k in range(2):
        png = os.path.join(out, "stream", "frame_%04d.png" % k)
        check(os.path.exists(png) and os.path.getsize(png) > 10000, "flow2d: %s missing" % png)


def main():
    test_cli()
    test_box()
    test_impact()
    test_flow()
    test_flow2d()
    if FAILURES:
        print("test_mock_solver.py: %d failure(s):" % len(FAILURES))
        for f in FAILURES:
            print(" - " + f)
        print("(outputs kept in %s)" % TMP)
        sys.exit(1)
    shutil.rmtree(TMP, ignore_errors=True)


if __name__ == "__main__":
    main()
