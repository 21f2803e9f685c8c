#!/usr/bin/python3
"""Exodus II replay (adaptors/exodus_replay) on the real files of
../shared/data/real/exodus, checked against an independent reader: VTK's
vtkExodusIIReader, its blocks merged by global node id into one grid, and
vtkDataSetSurfaceFilter.  That filter passes 2D cells (shells) through as
polygons and 1D cells (beams) as lines, which is what the library draws, so
the counts compare directly (no file here has a shell lying on a hex face,
the one case where the two conventions differ).

Checks:
  - every file replays; its surface has VTK's number of polygons and lines
    (files without time steps replay the mesh once);
  - the LCM erosion files with --death cell_death: at every step the surface
    has the cell count of VTK's surface of the live cells, the count changes
    only at steps where cells die, no dead element id is in the output, and
    points and field ranges stay inside those of the live cells;
  - replays at 1, 2 and 4 ranks give the same cells (by coordinates, element
    id, material) with the same point values, and the same vertex normals at
    every corner (to 1e-5, see corner_normals);
  - truncated, empty, garbage and randomly damaged files, bad options: a
    clear message and exit status 1 or 2, never a crash.
Prints only on failure.  Exit 77 (skip) when exodus_replay was not built.
Run with /usr/bin/python3 (the interpreter with vtk).
"""
import glob
import os
import random
import shutil
import subprocess
import sys
import tempfile

import vtk

BUILD = os.environ.get("INS_BUILD_ROOT", os.path.join(os.path.dirname(__file__), "..", "build"))
SHARED = os.environ.get("INS_SHARED_DIR", os.path.join(os.path.dirname(__file__), "..", "..", "shared"))
REPLAY = os.path.join(BUILD, "adaptors", "exodus_replay")
DATA = os.path.join(SHARED, "data", "real", "exodus")
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
DEATH_FILES = ["lcm__MiniErosion_mechanical_denudation_gold.e",
               "lcm__MiniErosionClean_denudation_gold.e"]
# Steps replayed per file in the rank comparison (None: all).
RANK_STEPS = {"mastodon__non_reflecting_bc_test_out.e": "1:12",
              "mastodon__seismic_force_test_z_out.e": "1:6",
              "blackbear__EqualValueEmbeddedConstraint_out.e": None}

failures = []


def fail(msg):
    failures.append(msg)


def run(args, np=1):
    cmd = [REPLAY] + args
    if np > 1:
        cmd = ["mpirun", "-np", str(np), "--oversubscribe"] + cmd
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV,
                       universal_newlines=True, timeout=600)
    return p.returncode, p.stdout, p.stderr


# ------------------------------------------------------------------ VTK side

def vtk_grid(path, step=None, death=None):
    """Merged grid of the live cells; returns (grid, element ids, dead ids)."""
    r = vtk.vtkExodusIIReader()
    r.SetFileName(path)
    r.UpdateInformation()
    r.GenerateGlobalNodeIdArrayOn()
    r.GenerateGlobalElementIdArrayOn()
    r.ApplyDisplacementsOff()  # the replay draws the undeformed mesh
    if death:
        r.SetObjectArrayStatus(r.ELEM_BLOCK, death, 1)
    if step is not None:
        r.SetTimeStep(step)
    for i in range(r.GetNumberOfObjectArrays(r.NODAL)):
        r.SetObjectArrayStatus(r.NODAL, r.GetObjectArrayName(r.NODAL, i), 1)
    r.Update()
    it = r.GetOutput().NewIterator()
    it.InitTraversal()
    pts = vtk.vtkPoints()
    ug = vtk.vtkUnstructuredGrid()
    ug.SetPoints(pts)
    ug.Allocate(1000)
    index, live, dead = {}, [], set()
    node_values = {}
    while not it.IsDoneWithTraversal():
        b = it.GetCurrentDataObject()
        gn = b.GetPointData().GetArray("GlobalNodeId")
        ge = b.GetCellData().GetArray("GlobalElementId")
        dv = b.GetCellData().GetArray(death) if death else None
        pd = b.GetPointData()
        for c in range(b.GetNumberOfCells()):
            eid = int(ge.GetValue(c))
            if dv is not None and dv.GetValue(c) >= 0.5:
                dead.add(eid)
                continue
            cell = b.GetCell(c)
            ids = vtk.vtkIdList()
            for k in range(cell.GetNumberOfPoints()):
                p = cell.GetPointId(k)
                g = int(gn.GetValue(p))
                if g not in index:
                    index[g] = pts.InsertNextPoint(b.GetPoint(p))
                    node_values[g] = {pd.GetArrayName(a): pd.GetArray(a).GetTuple(p)
                                      for a in range(pd.GetNumberOfArrays())}
                ids.InsertNextId(index[g])
            ug.InsertNextCell(cell.GetCellType(), ids)
            live.append(eid)
        it.GoToNextItem()
    return ug, live, dead, node_values, r.GetNumberOfTimeSteps()


def live_vector(values, base):
    """A nodal vector from VTK's arrays: "base_" (3 components) or base_1..3."""
    if base + "_" in values and len(values[base + "_"]) == 3:
        return values[base + "_"]
    for sfx in (("_1", "_2", "_3"), ("_x", "_y", "_z")):
        if all(base + c in values for c in sfx):
            return tuple(values[base + c][0] for c in sfx)
    return None


def vtk_surface_counts(ug):
    sf = vtk.vtkDataSetSurfaceFilter()
    sf.SetInputData(ug)
    sf.Update()
    o = sf.GetOutput()
    return o.GetNumberOfPolys(), o.GetNumberOfLines()


# ------------------------------------------------------------------ our side

def read_step(out, step, extract="surface"):
    path = os.path.join(out, extract, "%s_s%08d.pvtp" % (extract, step))
    if not os.path.exists(path):
        return None
    r = vtk.vtkXMLPPolyDataReader()
    r.SetFileName(path)
    r.Update()
    return r.GetOutput()


def canon(pd, skip=("Normals",)):
    """Cells as sortable tuples: type, element id, material, and per point
    (coordinates, point values) sorted; independent of point numbering and of
    how the cells are split over pieces.  Normals are compared apart
    (corner_normals), to a tolerance."""
    cd = pd.GetCellData()
    eid, mat = cd.GetArray("element_id"), cd.GetArray("material")
    ptd = pd.GetPointData()
    arrays = sorted((ptd.GetArrayName(a), ptd.GetArray(a)) for a in range(ptd.GetNumberOfArrays())
                    if ptd.GetArrayName(a) not in skip)
    out = []
    for c in range(pd.GetNumberOfCells()):
        cell = pd.GetCell(c)
        verts = []
        for k in range(cell.GetNumberOfPoints()):
            p = cell.GetPointId(k)
            verts.append((pd.GetPoint(p), tuple(a.GetTuple(p) for _, a in arrays)))
        out.append((cell.GetCellType(), int(eid.GetValue(c)) if eid else -1,
                    int(mat.GetValue(c)) if mat else -1, tuple(sorted(verts))))
    out.sort()
    return out


def corner_normals(pd):
    """Vertex normal at every polygon corner, keyed by the cell (element id,
    type, its point coordinates) and the corner's coordinates.  At partition
    seams the normal sums are added over the ranks holding the node
    (seva_mpi.c shared nodes): the same normals as on one rank, up to the
    order of the additions (a float32 ulp)."""
    eid = pd.GetCellData().GetArray("element_id")
    nrm = pd.GetPointData().GetArray("Normals")
    out = {}
    for c in range(pd.GetNumberOfCells()):
        cell = pd.GetCell(c)
        pts = [tuple(round(x, 9) for x in pd.GetPoint(cell.GetPointId(k)))
               for k in range(cell.GetNumberOfPoints())]
        key = (int(eid.GetValue(c)) if eid else -1, cell.GetCellType(), tuple(sorted(pts)))
        for k in range(cell.GetNumberOfPoints()):
            out[key + (pts[k],)] = nrm.GetTuple(cell.GetPointId(k)) if nrm else ()
    return out


def normals_differ(a, b, tol=1e-5):
    """Corners whose normals differ by more than tol (or that only one has)."""
    bad = len(set(a) ^ set(b))
    for k in set(a) & set(b):
        if any(abs(x - y) > tol for x, y in zip(a[k], b[k])):
            bad += 1
    return bad


def counts(pd):
    return pd.GetNumberOfPolys(), pd.GetNumberOfLines()


def steps_in(out):
    d = os.path.join(out, "surface")
    if not os.path.isdir(d):
        return []
    return sorted(int(f[len("surface_s"):-len(".pvtp")]) for f in os.listdir(d)
                  if f.endswith(".pvtp"))


# ------------------------------------------------------------------ checks

def check_face_counts(tmp):
    files = sorted(glob.glob(os.path.join(DATA, "*")))
    names = [os.path.basename(f) for f in files if not f.endswith(".md")]
    if len(names) != 8:
        fail("expected the 8 real Exodus files in %s, found %d" % (DATA, len(names)))
    for name in names:
        path = os.path.join(DATA, name)
        out = os.path.join(tmp, "count_" + name)
        rc, so, se = run([path, "--out", out, "--quiet"])
        if rc != 0:
            fail("%s: replay failed (exit %d): %s" % (name, rc, se.strip()))
            continue
        ug, _, _, _, nsteps = vtk_grid(path)
        want = vtk_surface_counts(ug)
        got_steps = steps_in(out)
        expect_steps = list(range(1, nsteps + 1)) if nsteps else [0]
        if got_steps != expect_steps:
            fail("%s: output steps %s, expected %s" % (name, got_steps[:5], expect_steps[:5]))
            continue
        pd = read_step(out, expect_steps[0])
        if counts(pd) != want:
            fail("%s: surface has %d polygons and %d lines, VTK says %d and %d"
                 % ((name,) + counts(pd) + want))
        if nsteps:
            # default config: every nodal field is on the surface
            r = vtk.vtkExodusIIReader()
            r.SetFileName(path)
            r.UpdateInformation()
            have = {pd.GetPointData().GetArrayName(i) for i in range(pd.GetPointData().GetNumberOfArrays())}
            nod = [r.GetObjectArrayName(r.NODAL, i) for i in range(r.GetNumberOfObjectArrays(r.NODAL))]
            # VTK names a vector from disp_x.. "disp_" and keeps displacement_1.. apart.
            missing = [n for n in nod if n.rstrip("_") not in have
                       and not any(n.startswith(h + "_") for h in have)]
            if missing:
                fail("%s: nodal fields missing from the default surface: %s (have %s)"
                     % (name, missing[:4], sorted(have)[:8]))
            last = read_step(out, expect_steps[-1])
            if counts(last) != want:
                fail("%s: last step surface %s, expected %s" % (name, counts(last), want))


def check_death(tmp):
    for name in DEATH_FILES:
        path = os.path.join(DATA, name)
        out = os.path.join(tmp, "death_" + name)
        rc, so, se = run([path, "--out", out, "--death", "cell_death", "--quiet"])
        if rc != 0:
            fail("%s --death: replay failed (exit %d): %s" % (name, rc, se.strip()))
            continue
        _, _, _, _, nsteps = vtk_grid(path)
        prev_dead, prev_cells = None, None
        for s in range(1, nsteps + 1):
            ug, live, dead, values, _ = vtk_grid(path, s - 1, "cell_death")
            want = vtk_surface_counts(ug)
            pd = read_step(out, s)
            if pd is None:
                fail("%s: no output at step %d" % (name, s))
                break
            got = counts(pd)
            if got != want:
                fail("%s step %d: surface %s, VTK's surface of the live cells %s (%d dead)"
                     % (name, s, got, want, len(dead)))
            cells = pd.GetNumberOfCells()
            if prev_cells is not None and cells != prev_cells and dead == prev_dead:
                fail("%s step %d: surface changed (%d -> %d) with no new dead cell"
                     % (name, s, prev_cells, cells))
            prev_dead, prev_cells = dead, cells
            eid = pd.GetCellData().GetArray("element_id")
            if eid is None:
                fail("%s: no element_id cell array" % name)
                break
            shown = {int(eid.GetValue(c)) for c in range(pd.GetNumberOfCells())}
            if shown & dead:
                fail("%s step %d: dead elements on the surface: %s"
                     % (name, s, sorted(shown & dead)[:5]))
            # Bounds and ranges: only values of nodes of live cells.
            b_live = ug.GetBounds()
            b = pd.GetBounds()
            if pd.GetNumberOfPoints() and any(
                    b[2 * i] < b_live[2 * i] - 1e-9 or b[2 * i + 1] > b_live[2 * i + 1] + 1e-9
                    for i in range(3)):
                fail("%s step %d: surface bounds %s outside the live cells' %s" % (name, s, b, b_live))
            a = pd.GetPointData().GetArray("displacement")
            live_disp = [live_vector(v, "displacement") for v in values.values()]
            live_disp = [d for d in live_disp if d is not None]
            if a is None or not live_disp:
                fail("%s step %d: no displacement on the surface or in VTK's reader" % (name, s))
                break
            for comp in range(3):
                lo = min(d[comp] for d in live_disp)
                hi = max(d[comp] for d in live_disp)
                r = a.GetRange(comp)
                tol = 1e-9 * max(1.0, abs(lo), abs(hi))
                if pd.GetNumberOfPoints() and (r[0] < lo - tol or r[1] > hi + tol):
                    fail("%s step %d: displacement[%d] range %s outside the live nodes' [%g, %g]"
                         % (name, s, comp, r, lo, hi))
        if prev_dead is not None and not prev_dead:
            fail("%s: no cell ever died" % name)


def check_ranks(tmp):
    names = sorted(os.path.basename(f) for f in glob.glob(os.path.join(DATA, "*.[eg]")))
    for name in names:
        path = os.path.join(DATA, name)
        extra = ["--death", "cell_death"] if name in DEATH_FILES else []
        steps = RANK_STEPS.get(name)
        if steps:
            extra += ["--steps", steps]
        ref = None
        for np in (1, 2, 4):
            out = os.path.join(tmp, "np%d_%s" % (np, name))
            rc, so, se = run([path, "--out", out, "--quiet"] + extra, np)
            if rc != 0:
                fail("%s at %d ranks: replay failed (exit %d): %s" % (name, np, rc, se.strip()))
                break
            sts = steps_in(out)
            # Compare the first, a middle and the last output step.
            pick = sorted({sts[0], sts[len(sts) // 2], sts[-1]}) if sts else []
            got = {}
            for s in pick:
                pd = read_step(out, s)
                got[s] = (canon(pd), corner_normals(pd))
            if ref is None:
                ref = (sts, got)
                continue
            if sts != ref[0]:
                fail("%s: %d ranks wrote steps %s, 1 rank %s" % (name, np, sts[:4], ref[0][:4]))
                continue
            for s in pick:
                (a, na), (b, nb) = ref[1][s], got[s]
                if a != b:
                    diff = len(set(a) ^ set(b))
                    fail("%s step %d: %d ranks differ from 1 rank (%d vs %d cells, %d differ)"
                         % (name, s, np, len(b), len(a), diff))
                nd = normals_differ(na, nb)
                if nd:
                    fail("%s step %d: %d ranks: normals differ from 1 rank at %d of %d corners"
                         % (name, s, np, nd, len(na)))
            shutil.rmtree(out, ignore_errors=True)


def check_errors(tmp):
    src = os.path.join(DATA, "mastodon__seismic_force_test_z_out.e")
    size = os.path.getsize(src)
    with open(src, "rb") as f:
        data = f.read()
    cases = {}
    for n in (size // 2, size - 8, 3000, 60):
        p = os.path.join(tmp, "truncated_%d.e" % n)
        with open(p, "wb") as f:
            f.write(data[:n])
        cases[p] = "truncated" if n > 3000 else ""
    p = os.path.join(tmp, "garbage.e")
    with open(p, "wb") as f:
        f.write(b"this is not a netCDF file\n" * 10)
    cases[p] = "not a readable Exodus II file"
    p = os.path.join(tmp, "empty.e")
    open(p, "wb").close()
    cases[p] = "not a readable Exodus II file"
    cases[os.path.join(tmp, "missing.e")] = "No such file"
    for i, (path, words) in enumerate(cases.items()):
        for np in ((1, 2) if i < 2 else (1,)):
            rc, so, se = run([path, "--out", os.path.join(tmp, "err_out")], np)
            if rc != 1:
                fail("%s at %d ranks: exit status %d (expected 1); stderr: %s"
                     % (os.path.basename(path), np, rc, se.strip()[-300:]))
            elif "exodus_replay:" not in se or words not in se:
                fail("%s: unclear message: %r" % (os.path.basename(path), se.strip()[-300:]))
            elif se.count("exodus_replay:") != 1:
                fail("%s at %d ranks: message printed %d times"
                     % (os.path.basename(path), np, se.count("exodus_replay:")))
    usage_cases = [([], 2), ([src, "--steps", "5:2"], 2), ([src, "--bogus"], 2),
                   ([src, "--steps", "1:999", "--out", os.path.join(tmp, "e2")], 2),
                   ([src, "--death", "no_such_var", "--out", os.path.join(tmp, "e3")], 1),
                   ([src, "--config", os.path.join(tmp, "no.yaml")], 1),
                   (["--help"], 0)]
    for args, want in usage_cases:
        rc, so, se = run(args)
        if rc != want:
            fail("exodus_replay %s: exit %d, expected %d (%s)" % (" ".join(args[1:] or args), rc, want,
                                                               se.strip()[-200:]))
        if want == 0 and "usage: exodus_replay" not in so:
            fail("--help prints no usage")
        if want != 0 and "exodus_replay:" not in se:
            fail("exodus_replay %s: no message" % " ".join(args))


def check_config(tmp):
    """A user config (cadence, deformed surface, derived field) is honoured."""
    src = os.path.join(DATA, "mastodon__seismic_force_test_z_out.e")
    cfg = os.path.join(tmp, "replay.yaml")
    with open(cfg, "w") as f:
        f.write("output:\n  every: 5\nextracts:\n  skin:\n    type: surface\n"
                "    fields: [disp, stress_zx]\n    displacement_field: disp\n")
    out = os.path.join(tmp, "cfg_out")
    rc, so, se = run([src, "--config", cfg, "--out", out, "--steps", "3:12"])
    if rc != 0:
        fail("config replay failed (exit %d): %s" % (rc, se.strip()))
        return
    d = os.path.join(out, "skin")
    got = sorted(int(f[len("skin_s"):-len(".pvtp")]) for f in os.listdir(d) if f.endswith(".pvtp"))
    if got != [5, 10]:
        fail("every: 5 over steps 3..12 wrote steps %s, expected [5, 10]" % got)
    lines = [l for l in so.splitlines() if l.startswith("step ")]
    if len(lines) != 10 or not lines[0].startswith("step 3 time 0.2") or " skin 672" not in lines[-1]:
        fail("per-step lines: %s" % lines[:2] + lines[-1:])


def check_corrupt(tmp):
    """Bytes overwritten at random (fixed seed) in the header and data of two
    small files: the replay succeeds or says why, never crashes."""
    rnd = random.Random(20240611)
    for name in ("mastodon__STR_2D_3.e", "blackbear__EqualValueEmbeddedConstraint_out.e"):
        with open(os.path.join(DATA, name), "rb") as f:
            data = f.read()
        for i in range(6):
            b = bytearray(data)
            for _ in range(rnd.randint(1, 8)):
                b[rnd.randrange(min(len(b), 12000)) if rnd.random() < 0.7 else rnd.randrange(len(b))] = \
                    rnd.randrange(256)
            path = os.path.join(tmp, "corrupt_%d_%s" % (i, name))
            with open(path, "wb") as f:
                f.write(b)
            rc, so, se = run([path, "--out", os.path.join(tmp, "corrupt_out"), "--quiet"])
            if rc not in (0, 1) or (rc == 1 and "exodus_replay:" not in se):
                fail("%s: exit status %d, stderr %r" % (os.path.basename(path), rc, se[-300:]))


def check_list(tmp):
    """--list shows how variables become fields."""
    expect = {
        "lcm__MiniErosion_mechanical_denudation_gold.e": [
            "block 1 'bottom_block': 64 x HEX8", "displacement vector from displacement_1",
            "Cauchy_Stress symtensor (mean of 8 integration points)",
            "eqps scalar (mean of 8 integration points)", "cell_death scalar from cell_death"],
        "blackbear__EqualValueEmbeddedConstraint_out.e": [
            "block 2 '': 8 x EDGE2", "disp vector from disp_x disp_y disp_z",
            "stress symtensor from stress_xx", "on blocks 1 2 3"],
        "mastodon__seismic_force_test_z_out.e": ["block 0 '': 640 x HEX8", "time steps 27"],
        "mastodon__STR_2D_3.e": ["75 x SHELL4", "5 x BAR2"],
    }
    for name, words in expect.items():
        rc, so, se = run([os.path.join(DATA, name), "--list"])
        text = " ".join(so.split())
        for w in words:
            if rc != 0 or w not in text:
                fail("%s --list: %r not in the listing (exit %d)" % (name, w, rc))


def main():
    if not os.access(REPLAY, os.X_OK):
        print("exodus_replay not built (%s)" % REPLAY)
        return 77
    if not os.path.isdir(DATA):
        print("the real Exodus meshes are not here (%s; set INS_SHARED_DIR): skipped" % DATA)
        return 77
    tmp = tempfile.mkdtemp(prefix="test_exodus_")
    try:
        for check in (check_errors, check_corrupt, check_list, check_face_counts, check_death, check_config, check_ranks):
            check(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for f in failures:
        print("FAIL: " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
