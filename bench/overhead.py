#!/usr/bin/python3
"""Overhead of the library inside a real explicit solver step (issue 8), and the
data reduction table.

Runs the mock solver's `acoustic` problem (a real leapfrog integrator on hex8)
at several sizes and rank counts with its default config (isosurfaces, cut
plane, edges, the magnified body, and the 800x450 movie scene when the build
renders), once with extracts and frames every step and once at the paper's
sampling of 20 states per wave period, and once with no extract and no scene
(the solver alone, the library called but with nothing to do).  Reported:

  * lib/step: time inside ins_execute per step (slowest rank, steps after the
    first = the mesh commit) and as a percentage of the solver's step;
  * wall increase: (wall time per step with the library - without) / solver
    step without: what the solver really loses, including the work of the
    asynchronous writer thread competing for the cores;
  * per output, for each extract: compute and write (or hand-off) on the main
    thread, and encode+compress / file output (on the writer thread when
    output.async); for the scene: render, composite, overlay+record.

Usage: bench/overhead.py BUILD_DIR [--sizes 100000,1000000] [--ranks 1,2] [--steps N]
       [--mode overlap|async|sync]   (default overlap: output.overlap: true, the output
       steps run on a library thread on a copy of the arrays; async: only the file writing
       is on a thread; sync: everything on the solver's thread.  --sync = --mode sync)
Prints a table and one JSON object per line and measurement to --json FILE."""
import argparse, json, os, re, subprocess, sys, tempfile

ap = argparse.ArgumentParser()
ap.add_argument("build")
ap.add_argument("--sizes", default="100000,1000000")
ap.add_argument("--ranks", default="1,2")
ap.add_argument("--steps", type=int, default=40)
ap.add_argument("--sync", action="store_true", help="--mode sync")
ap.add_argument("--mode", choices=["overlap", "async", "sync"], default="overlap")
ap.add_argument("--json", default="bench/overhead.jsonl")
a = ap.parse_args()
exe = os.path.join(a.build, "mock_solver", "mock_solver")
src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "mock_solver", "configs", "acoustic.yaml")
base_cfg = open(src).read()
if a.sync:
    a.mode = "sync"
base_cfg = re.sub(r"(?m)^  overlap: .*\n", "", base_cfg)  # set below, per mode
if a.mode == "sync":
    base_cfg = re.sub(r"(?m)^  async: true.*$", "  async: false", base_cfg)
elif a.mode == "overlap":
    base_cfg = re.sub(r"(?m)^  async: true.*$", "  async: true\n  overlap: true", base_cfg)
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
BARE = "output: {dir: out}\n"  # the solver alone: no extract, no scene


def config(every):
    if every is None:
        return BARE
    cfg = re.sub(r"(?m)^  every: \d+.*$", "  every: %d" % every, base_cfg)       # output.every
    return re.sub(r"(?m)^    every: \d+.*$", "    every: %d" % every, cfg)      # the scene's


def run(n, np_, every, tmp):
    path = os.path.join(tmp, "cfg_%s.yaml" % every)
    open(path, "w").write(config(every))
    out = os.path.join(tmp, "out_%d_%d_%s" % (n, np_, every))
    cmd = ["mpirun", "--oversubscribe", "-np", str(np_), exe, "--problem", "acoustic",
           "--elements", str(n), "--steps", str(a.steps), "--config", path, "--out", out,
           "--verbose", "2"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=6000)
    txt, err = r.stdout, r.stderr
    if r.returncode not in (0, 3):
        sys.exit("mock_solver failed:\n" + txt + err)
    g = lambda pat: float(re.search(pat, txt).group(1))
    res = {"later_lib": g(r"later steps mean ([0-9.eE+-]+) s"),
           "solver_total": g(r"solver time ([0-9.eE+-]+) s"),
           "wall_total": g(r"wall time ([0-9.eE+-]+) s"),
           "bytes": g(r"bytes written: (\d+)"),
           "raw_step": g(r"raw state: (\d+) bytes per step"),
           "nodes": int(g(r"(\d+) nodes")),
           "outputs": g(r"at (\d+) output steps") if "output steps" in txt else 0}
    res["extracts"] = {}
    for m in re.finditer(r"extract '(\S+)': (\d+) outputs \((\d+) reusing earlier files\), per "
                         r"output ([0-9.]+) s compute \(first ([0-9.]+) s, later ones ([0-9.]+) s\), "
                         r"([0-9.]+) s write.*?; per file written "
                         r"([0-9.]+) s encode\+compress, ([0-9.]+) s file output", err):
        res["extracts"][m.group(1)] = {"outputs": int(m.group(2)), "reused": int(m.group(3)),
                                       "compute": float(m.group(4)), "compute_first": float(m.group(5)),
                                       "compute_later": float(m.group(6)), "write": float(m.group(7)),
                                       "encode": float(m.group(8)), "file": float(m.group(9))}
    m = re.search(r"scene '(\S+)': (\d+) frames, per frame ([0-9.]+) s prepare, ([0-9.]+) s render, "
                  r"([0-9.]+) s composite, ([0-9.]+) s overlay\+record", err)
    res["scene"] = None
    if m:
        res["scene"] = {"frames": int(m.group(2)), "prepare": float(m.group(3)),
                        "render": float(m.group(4)), "composite": float(m.group(5)),
                        "record": float(m.group(6))}
        f = re.search(r"render of the first frame ([0-9.]+) s, of later ones ([0-9.]+) s", err)
        if f:
            res["scene"]["render_first"] = float(f.group(1))
            res["scene"]["render_later"] = float(f.group(2))
        h = re.search(r"per frame ([0-9.]+) s handing the frame to the writer", err)
        res["scene"]["handoff"] = float(h.group(1)) if h else None
    m = re.search(r"overlap: (\d+) output steps; per step ([0-9.]+) s copying the solver's arrays and "
                  r"([0-9.]+) s waiting for the previous step on the caller's thread, ([0-9.]+) s on "
                  r"the output thread", err)
    res["overlap"] = None
    if m:
        res["overlap"] = {"steps": int(m.group(1)), "copy": float(m.group(2)),
                          "wait": float(m.group(3)), "thread": float(m.group(4))}
        f = re.search(r"the first output step ([0-9.]+) s copying \(\d+ page faults\), ([0-9.]+) s on the "
                      r"caller's thread; "
                      r"later ones ([0-9.]+) s copying \((\d+) page faults\), ([0-9.]+) s on the "
                      r"output thread \((\d+) page faults\)", err)
        if f:
            res["overlap"].update({"copy_first": float(f.group(1)), "thread_first": float(f.group(2)),
                                   "copy_later": float(f.group(3)), "copy_faults": int(f.group(4)),
                                   "thread_later": float(f.group(5)), "thread_faults": int(f.group(6))})
    subprocess.run(["rm", "-rf", out])
    return res




jf = open(a.json, "w")
load = open("/proc/loadavg").read().split()[:3]
print("load average at start: %s  (mode: %s)" % (" ".join(load), a.mode))
print("%9s %9s %5s %6s %11s %11s %8s %11s %9s" % ("elements", "nodes", "ranks", "every", "solver s/st",
                                                 "lib s/st", "lib/solv", "wall s/st", "wall +%"))
rows = []
with tempfile.TemporaryDirectory() as tmp:
    for n in map(int, a.sizes.split(",")):
        for np_ in map(int, a.ranks.split(",")):
            bare = run(n, np_, None, tmp)
            solver0 = bare["solver_total"] / a.steps
            wall0 = bare["wall_total"] / a.steps
            print("%9d %9d %5d %6s %11.5f %11.5f %8s %11.5f %9s" % (
                n, bare["nodes"], np_, "none", solver0, bare["later_lib"], "-", wall0, "-"))
            # the stable step: 1/dt steps per period (c = 1, f = 1); 20 states per period
            k = round((n / 2) ** (1 / 3))
            spp = 1.0 / (0.8 * (2.0 / k) / (3 ** 0.5))
            for label, every in (("every step", 1), ("20/period", max(1, round(spp / 20)))):
                r = run(n, np_, every, tmp)
                solver = r["solver_total"] / a.steps
                wall = r["wall_total"] / a.steps
                lib = r["later_lib"]
                pct = 100.0 * lib / solver
                wpct = 100.0 * (wall - wall0) / solver0
                print("%9d %9d %5d %6d %11.5f %11.5f %7.1f%% %11.5f %8.1f%%" % (
                    n, r["nodes"], np_, every, solver, lib, pct, wall, wpct))
                for name, x in r["extracts"].items():
                    print("%40s %-11s compute %.4f (first %.4f, later %.4f)  write %.4f  | encode %.4f  "
                          "file %.4f  (%d outputs, %d reusing files)" % (
                              "", name, x["compute"], x["compute_first"], x["compute_later"], x["write"],
                              x["encode"], x["file"], x["outputs"], x["reused"]))
                if r["overlap"]:
                    o = r["overlap"]
                    print("%40s %-11s caller: copy %.4f  wait %.4f  | output thread %.4f per output step" % (
                        "", "overlap", o["copy"], o["wait"], o["thread"]))
                    if "copy_later" in o:
                        print("%40s %-11s first output (on the caller's thread): copy %.4f, run %.4f; later ones: copy %.4f (%d faults), "
                              "thread %.4f (%d faults)" % ("", "", o["copy_first"], o["thread_first"],
                                                           o["copy_later"], o["copy_faults"],
                                                           o["thread_later"], o["thread_faults"]))
                if r["scene"]:
                    sc = r["scene"]
                    print("%40s %-11s prepare %.4f  render %.4f (first %.4f, later %.4f)  composite %.4f  "
                          "overlay+record %.4f%s" % (
                              "", "scene", sc["prepare"], sc["render"], sc.get("render_first", 0),
                              sc.get("render_later", 0), sc["composite"], sc["record"],
                              "  (hand-off %.4f)" % sc["handoff"] if sc["handoff"] is not None else ""))
                rec = {"operation": "acoustic_overhead_" + label.replace(" ", "_").replace("/", "_per_"),
                       "elements": n, "nodes": r["nodes"], "ranks": np_, "every": every,
                       "mode": a.mode, "async": a.mode != "sync", "overlap": r["overlap"],
                       "load_average": load,
                       "solver_seconds_per_step": solver, "library_seconds_per_step": lib,
                       "percent": pct, "wall_seconds_per_step": wall,
                       "solver_alone_seconds_per_step": solver0,
                       "wall_alone_seconds_per_step": wall0, "wall_increase_percent": wpct,
                       "extracts": r["extracts"], "scene": r["scene"],
                       "bytes_written": r["bytes"], "outputs": r["outputs"],
                       "raw_state_bytes_per_step": r["raw_step"]}
                jf.write(json.dumps(rec) + "\n")
                jf.flush()
                rows.append(rec)
print("load average at end: %s" % " ".join(open("/proc/loadavg").read().split()[:3]))
print()
print("Data reduction (per output state): raw pressure fields = 3 nodal float64 fields;")
print("%9s %9s %16s %16s %16s %10s %10s" % ("elements", "nodes", "raw p bytes", "raw state bytes",
                                           "written bytes", "ratio(p)", "ratio(all)"))
for r in rows:
    if r["ranks"] != 1 or r["every"] != 1:
        continue
    rawp = 3 * 8 * r["nodes"]
    w = r["bytes_written"] / max(r["outputs"], 1)
    print("%9d %9d %16d %16d %16d %10.1f %10.1f" % (r["elements"], r["nodes"], rawp,
                                                   r["raw_state_bytes_per_step"], w, rawp / w,
                                                   r["raw_state_bytes_per_step"] / w))
    jf.write(json.dumps({"operation": "data_reduction", "elements": r["elements"], "nodes": r["nodes"],
                         "raw_pressure_bytes": rawp, "raw_state_bytes": r["raw_state_bytes_per_step"],
                         "written_bytes_per_state": w, "ratio_pressure": rawp / w,
                         "ratio_state": r["raw_state_bytes_per_step"] / w}) + "\n")
