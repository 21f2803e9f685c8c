#!/usr/bin/env python3
"""Kill the mock solver with SIGKILL at random moments while it writes, then
check what it left on disk (issue 7, item 4).

Every .pvd must parse and list only .pvtp files that exist and are complete;
every .pvtp must list only .vtp pieces that exist and are complete; and no
file under a final name (.vtp, .pvtp, .pvd) may be torn.  A file is complete
when its XML header parses and it ends with </VTKFile>; with --vtk (the system
python with VTK) the newest step of every series is also read back with VTK's
own readers.  Temporary files (*.tmp.<pid>) left by the kill are counted (they
never carry a final name).

    scripts/kill_test.py build/mock_solver/mock_solver --kills 200
    scripts/kill_test.py MOCK --kills 20 --quick          # the test-suite version

Prints "corrupt/total" and exits 1 if anything was corrupt.
"""
import argparse
import os
import glob
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

CONFIG = """output: {dir: out, every: 1, compress: true, threads: 1}
extracts:
  skin: {type: surface, fields: [displacement, velocity, plastic_strain]}
  cut: {type: cutplane, point: [0, 0, 0], normal: [0, 1, 0], fields: [velocity]}
  edges: {type: edges}
  thr: {type: threshold, field: plastic_strain, range: [0.05, 10]}
"""


def header_ok(path):
    """The XML part of a VTK file parses and the file ends with </VTKFile>."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        return False, "unreadable: %s" % e
    if not data.rstrip().endswith(b"</VTKFile>"):
        return False, "does not end with </VTKFile>"
    cut = data.find(b"<AppendedData")
    head = data[:cut] + b"</VTKFile>" if cut >= 0 else data  # the XML before the raw block
    try:
        ET.fromstring(head)
    except ET.ParseError as e:
        return False, "XML: %s" % e
    return True, ""


def check_dir(out, use_vtk):
    """Returns (problems, series, temporaries)."""
    problems = []
    nseries = 0
    for root, _dirs, files in os.walk(out):
        for name in files:
            p = os.path.join(root, name)
            if ".tmp." in name:
                continue
            if name.endswith((".vtp", ".pvtp")):
                ok, why = header_ok(p)
                if not ok:
                    problems.append("%s: %s" % (p, why))
    for name in sorted(os.listdir(out)) if os.path.isdir(out) else []:
        if not name.endswith(".pvd"):
            continue
        nseries += 1
        pvd = os.path.join(out, name)
        try:
            tree = ET.parse(pvd)
        except ET.ParseError as e:
            problems.append("%s: does not parse: %s" % (pvd, e))
            continue
        last = None
        for ds in tree.getroot().iter("DataSet"):
            f = os.path.join(out, ds.get("file"))
            if not os.path.isfile(f):
                problems.append("%s lists %s, which does not exist" % (pvd, f))
                continue
            try:
                pt = ET.parse(f)
            except ET.ParseError as e:
                problems.append("%s lists %s, which does not parse: %s" % (pvd, f, e))
                continue
            for piece in pt.getroot().iter("Piece"):
                src = os.path.join(os.path.dirname(f), piece.get("Source"))
                if not os.path.isfile(src):
                    problems.append("%s lists %s, which does not exist" % (f, src))
                    continue
                ok, why = header_ok(src)
                if not ok:
                    problems.append("%s: %s" % (src, why))
            last = f
        if use_vtk and last:
            import vtk  # noqa: the system python's VTK
            r = vtk.vtkXMLPPolyDataReader()
            r.SetFileName(last)
            r.Update()
            if r.GetErrorCode() != 0 or r.GetOutput() is None:
                problems.append("%s: VTK cannot read it" % last)
    temps = sum(1 for _r, _d, fs in os.walk(out) for n in fs if ".tmp." in n) if os.path.isdir(out) else 0
    return problems, nseries, temps


def self_test():
    """The checker catches a torn piece, a missing piece and a torn .pvd."""
    d = tempfile.mkdtemp(prefix="kill_self_")
    try:
        os.makedirs(os.path.join(d, "a"))
        good = ('<VTKFile type="PolyData"><PolyData><Piece NumberOfPoints="0"/></PolyData>'
                '<AppendedData encoding="raw">_\x00\x01</AppendedData></VTKFile>\n')
        with open(os.path.join(d, "a", "a_s0_r0.vtp"), "w") as f:
            f.write(good)
        with open(os.path.join(d, "a", "a_s1_r0.vtp"), "w") as f:
            f.write(good[:40])
        for s_ in (0, 1, 2):
            with open(os.path.join(d, "a", "a_s%d.pvtp" % s_), "w") as f:
                f.write('<VTKFile><PPolyData><Piece Source="a_s%d_r0.vtp"/></PPolyData></VTKFile>\n' % s_)
        with open(os.path.join(d, "a.pvd"), "w") as f:
            f.write('<VTKFile><Collection><DataSet file="a/a_s0.pvtp"/><DataSet file="a/a_s1.pvtp"/>'
                    '<DataSet file="a/a_s2.pvtp"/></Collection></VTKFile>\n')
        with open(os.path.join(d, "b.pvd"), "w") as f:
            f.write('<VTKFile><Collection><DataSet file="a/a_s0.pv')
        problems, _n, _t = check_dir(d, False)
        want = ["a_s1_r0.vtp: does not end", "a_s2_r0.vtp, which does not exist", "b.pvd: does not parse"]
        missing = [w for w in want if not any(w in p for p in problems)]
        if missing:
            print("self-test: the checker missed %s (found %s)" % (missing, problems))
            return 1
        return 0
    finally:
        shutil.rmtree(d, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mock", help="path of the mock_solver executable")
    ap.add_argument("--kills", type=int, default=200)
    ap.add_argument("--elements", type=int, default=3000)
    ap.add_argument("--np", type=int, default=1, help="ranks (mpirun) per run")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--vtk", action="store_true", help="also read the newest step of each series with VTK")
    ap.add_argument("--quick", action="store_true", help="short runs (test suite)")
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    a = ap.parse_args()
    a.mock = os.path.abspath(a.mock)
    if self_test():
        return 1
    rng = random.Random(a.seed)
    work = tempfile.mkdtemp(prefix="kill_test_", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
    cfg = os.path.join(work, "kill.yaml")
    with open(cfg, "w") as f:
        f.write(CONFIG)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = [a.mock, "--problem", "impact", "--elements", str(a.elements), "--steps", "100000",
           "--config", cfg, "--quiet", "--verbose", "0"]
    if a.np > 1:
        cmd = ["mpirun", "--oversubscribe", "-np", str(a.np)] + cmd
    corrupt = total = temps = series = 0
    t_start = time.time()
    # How long the solver takes to write its first series on this machine now
    # (start-up and the first steps vary with the load): the kills fall after
    # that, while it writes, not before it has written anything.
    first = os.path.join(work, "first")
    p = subprocess.Popen(cmd + ["--out", first], cwd=work, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.time()
    while time.time() - t0 < 120 and not glob.glob(os.path.join(first, "*.pvd")):
        time.sleep(0.05)
    t_first = time.time() - t0
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait()
    shutil.rmtree(first, ignore_errors=True)
    for k in range(a.kills):
        out = os.path.join(work, "out")  # the same directory every time: a restart overwrites it
        if k % 10 == 0:
            shutil.rmtree(out, ignore_errors=True)
        delay = t_first + rng.uniform(0.0, 1.2 if a.quick else 3.7)
        p = subprocess.Popen(cmd + ["--out", out], cwd=work, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
        time.sleep(delay)
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()
        problems, ns, nt = check_dir(out, a.vtk)
        total += 1
        series += ns
        temps += nt
        if problems:
            corrupt += 1
            print("kill %d after %.2f s:" % (k, delay))
            for pr in problems[:10]:
                print("  " + pr)
    dt = time.time() - t_start
    print("kill test: %d/%d corrupt (%d runs of %s, %d series checked, %d temporary files left by "
          "kills, %.0f s)" % (corrupt, total, total, os.path.basename(a.mock), series, temps, dt))
    if not a.keep:
        shutil.rmtree(work, ignore_errors=True)
    if series == 0:
        print("no series were written: the kills came too early")
        return 1
    return 1 if corrupt else 0


if __name__ == "__main__":
    sys.exit(main())
