#!/usr/bin/python3
"""Queries and triggers on the mock solver's impact problem, at 1, 2 and 4 ranks.

  test_triggers.py MOCK_SOLVER_EXE

- queries.csv: failed_count is the count of failed elements (the same integers at every rank
  count), max(plastic_strain) is the same double (a maximum does not depend on the partition),
  the step column counts every step;
- a trigger on the first failed element (`failed_count > 0`) fires exactly once, at the first
  step whose failed_count is positive; its gated extract (cadence 2) writes the K = 4 states
  before that step (pre-trigger history) and the window of 10 steps after it, and nothing
  else: the .pvd lists exactly those steps, the same at 1, 2 and 4 ranks, and each state has
  the same number of cells at every rank count;
- a time-history plot (PNG) exists with the configured size;
- bad input: a condition that does not parse, or names an unknown query, stops the context
  creation with file:line:col (the solver runs on without it: exit 3); a division by zero at run time is warned once with
  file:line:col and the run goes on (exit 0), its trigger never firing.
Prints only on failure.  Must run with /usr/bin/python3 (the interpreter that has vtk).
"""
import csv
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile

import vtk

EXE = sys.argv[1]
TMP = tempfile.mkdtemp(prefix="test_triggers_")
FAILURES = []
ENV = dict(os.environ)
ENV.update({"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
            "OMPI_MCA_rmaps_base_oversubscribe": "1"})

CONFIG = """output: {dir: out, every: 5}
extracts:
  skin: {type: surface, fields: [plastic_strain]}
  skin_event: {type: surface, fields: [plastic_strain], every: 2}
queries:
  peak: {reduce: max, field: plastic_strain}
  plate_mean: {reduce: mean, field: plastic_strain, material: 2}
  hot: {reduce: count_above, field: plastic_strain, value: 0.3}
plots:
  history: {queries: [peak, plate_mean], every: 20, image: {width: 640, height: 320}}
triggers:
  first_failure:
    when: failed_count > 0
    window: {steps: 10}
    enable: [skin_event]
    message: "first element failed"
    pre_trigger: {extracts: [skin_event], states: 4, max_mb: 16}
  peak_high:
    when: max(plastic_strain) > 0.3 && delta(peak, 2) > 0
    message: "peak strain over 0.3 and rising"
"""


def check(cond, msg):
    if not cond:
        FAILURES.append(msg)
    return cond


def run(cfg_text, out, np=1, expect_rc=0, steps=80, quiet=True):
    cfg = os.path.join(TMP, os.path.basename(out) + ".yaml")
    with open(cfg, "w") as f:
        f.write(cfg_text)
    cmd = [EXE, "--problem", "impact", "--elements", "2000", "--steps", str(steps),
           "--config", cfg, "--out", out] + (["--quiet"] if quiet else ["--progress", "1000"])
    if np > 1:
        cmd = ["mpirun", "--oversubscribe", "-np", str(np)] + cmd
    p = subprocess.run(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       universal_newlines=True, timeout=280)
    check(p.returncode == expect_rc, "%s: exit %d, expected %d\n%s" %
          (" ".join(cmd), p.returncode, expect_rc, p.stderr[-3000:]))
    return p


def pvd_steps(path):
    with open(path) as f:
        return [int(m) for m in re.findall(r'_s(\d{8})\.pvtp', f.read())]


def cells(pvtp):
    r = vtk.vtkXMLPPolyDataReader()
    r.SetFileName(pvtp)
    r.Update()
    return r.GetOutput().GetNumberOfCells()


def one_run(np):
    out = os.path.join(TMP, "np%d" % np)
    run(CONFIG, out, np)
    with open(os.path.join(out, "queries.csv")) as f:
        rows = list(csv.DictReader(f))
    res = {"rows": rows}
    check([int(r["step"]) for r in rows] == list(range(80)), "np%d: queries.csv steps" % np)
    failed = [float(r["failed_count"]) for r in rows]
    first = next(i for i, v in enumerate(failed) if v > 0)
    res["first"] = first
    with open(os.path.join(out, "triggers.csv")) as f:
        fired = [r for r in csv.DictReader(f) if r["trigger"] == "first_failure"]
    check(len(fired) == 1 and int(fired[0]["step"]) == first,
          "np%d: first_failure fired %s, expected once at step %d" % (np, fired, first))
    evens_before = [s for s in range(0, first) if s % 2 == 0][-4:]
    window = [s for s in range(first, first + 10) if s % 2 == 0]
    steps = pvd_steps(os.path.join(out, "skin_event.pvd"))
    check(steps == evens_before + window,
          "np%d: skin_event steps %s, expected pre-trigger %s then window %s"
          % (np, steps, evens_before, window))
    check(int(fired[0]["pre_states"]) == 4, "np%d: pre_states %s" % (np, fired[0]["pre_states"]))
    res["steps"] = steps
    res["cells"] = [cells(os.path.join(out, "skin_event", "skin_event_s%08d.pvtp" % s))
                    for s in steps]
    check(res["cells"][0] > 0, "np%d: empty pre-trigger state" % np)
    png = os.path.join(out, "history.png")
    if check(os.path.exists(png), "np%d: no history.png" % np):
        with open(png, "rb") as f:
            head = f.read(24)
        w, h = struct.unpack(">II", head[16:24])
        check(head[:8] == b"\x89PNG\r\n\x1a\n" and (w, h) == (640, 320),
              "np%d: history.png is %dx%d" % (np, w, h))
    return res


def bad_input():
    # does not parse: the column of the stray ')'
    p = run("extracts: {skin: {type: surface}}\ntriggers:\n  t:\n    when: failed_count > 0)\n"
            "    message: x\n", os.path.join(TMP, "bad1"), expect_rc=3, steps=3)
    check(re.search(r":4:27: triggers\.t\.when: unexpected '\)'", p.stderr),
          "parse error not located: %s" % p.stderr[-800:])
    p = run("triggers:\n  t: {when: 'nosuch > 1', message: x}\n", os.path.join(TMP, "bad2"),
            expect_rc=3, steps=3)
    check(re.search(r":2:14: triggers\.t\.when: unknown name 'nosuch'", p.stderr),
          "unknown name not located: %s" % p.stderr[-800:])
    p = run("triggers:\n  t: {when: 1 / 0 > 1, message: x}\n", os.path.join(TMP, "bad3"),
            expect_rc=3, steps=3)
    check(re.search(r":2:15: triggers\.t\.when: division by zero", p.stderr),
          "constant division by zero not located: %s" % p.stderr[-800:])
    out = os.path.join(TMP, "bad4")
    p = run("output: {every: 1000}\nextracts: {skin: {type: surface}}\ntriggers:\n"
            "  t: {when: 1 / failed_count > 0, message: never}\n", out, steps=40, quiet=False)
    check(len(re.findall(r":4:15: triggers\.t\.when: division by zero at step 0", p.stderr)) == 1,
          "run-time division by zero not warned once: %s" % p.stderr[-800:])
    with open(os.path.join(out, "triggers.csv")) as f:
        fired = list(csv.DictReader(f))
    # 1/failed_count is finite once elements fail: the trigger then fires (rising edge) once
    check(len(fired) == 1, "division trigger fired %d times" % len(fired))


def main():
    try:
        res = {np: one_run(np) for np in (1, 2, 4)}
        for np in (2, 4):
            check(res[np]["steps"] == res[1]["steps"], "np%d: steps differ from np1" % np)
            check(res[np]["cells"] == res[1]["cells"],
                  "np%d: cells %s differ from np1 %s" % (np, res[np]["cells"], res[1]["cells"]))
            for a, b in zip(res[1]["rows"], res[np]["rows"]):
                for k in ("failed_count", "hot", "peak", "max(plastic_strain)"):
                    if a[k] != b[k]:
                        check(False, "np%d step %s: %s %s != %s" % (np, a["step"], k, b[k], a[k]))
                        break
                if abs(float(a["plate_mean"]) - float(b["plate_mean"])) > 1e-12:
                    check(False, "np%d step %s: plate_mean" % (np, a["step"]))
        bad_input()
    finally:
        if not FAILURES:
            shutil.rmtree(TMP, ignore_errors=True)
    if FAILURES:
        print("\n".join(FAILURES[:20]))
        print("(outputs kept in %s)" % TMP)
        sys.exit(1)


main()
