#!/usr/bin/python3
"""Overhead of the library inside a real explicit solver step (issue: acoustic
fluid-structure problem), and the data reduction table.

Runs the mock solver's `acoustic` problem (a real leapfrog integrator on hex8)
at several sizes and rank counts with its default config (isosurfaces, cut
plane, edges, the magnified body, and the movie scene when the build renders),
once with extracts every step and once at the paper's sampling of 20 states per
wave period, and reports the library's time per step as a percentage of the
solver's, per extract, and the bytes written against the raw state.

Usage: bench/overhead.py BUILD_DIR [--sizes 100000,1000000] [--ranks 1,2] [--steps N]
Prints a table and one JSON object per line and measurement to --json FILE."""
import argparse, json, os, re, subprocess, sys, tempfile

ap = argparse.ArgumentParser()
ap.add_argument("build")
ap.add_argument("--sizes", default="100000,1000000")
ap.add_argument("--ranks", default="1,2")
ap.add_argument("--steps", type=int, default=60)
ap.add_argument("--json", default="bench/overhead.jsonl")
a = ap.parse_args()
exe = os.path.join(a.build, "mock_solver", "mock_solver")
src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "mock_solver", "configs", "acoustic.yaml")
base_cfg = open(src).read()
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")

def run(n, np_, every, tmp):
    cfg = re.sub(r"(?m)^  every: \d+.*$", "  every: %d" % every, base_cfg)
    path = os.path.join(tmp, "cfg_%d.yaml" % every)
    open(path, "w").write(cfg)
    out = os.path.join(tmp, "out_%d_%d_%d" % (n, np_, every))
    cmd = ["mpirun", "--oversubscribe", "-np", str(np_), exe, "--problem", "acoustic",
           "--elements", str(n), "--steps", str(a.steps), "--config", path, "--out", out, "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=3000)
    txt = r.stdout
    if r.returncode not in (0, 3):
        sys.exit("mock_solver failed:\n" + txt + r.stderr)
    g = lambda pat: float(re.search(pat, txt).group(1))
    res = {"later_lib": g(r"later steps mean ([0-9.eE+-]+) s"),
           "solver_total": g(r"solver time ([0-9.eE+-]+) s"),
           "bytes": g(r"bytes written: (\d+)"),
           "raw_step": g(r"raw state: (\d+) bytes per step"),
           "outputs": g(r"at (\d+) output steps")}
    res["extracts"] = {m.group(1): float(m.group(2)) for m in
                       re.finditer(r"(?m)^  (\S+)\s+([0-9.]+)\s+\d+\s+\d+\s*$", txt)}
    # nodes of the grid: 2k x k x k cells
    k = round((n / 2) ** (1 / 3))
    res["nodes"] = (2 * k + 1) * (k + 1) ** 2
    res["steps_per_period"] = g(r"([0-9.]+) steps per period") if "steps per period" in txt else None
    subprocess.run(["rm", "-rf", out])
    return res

# The stable step depends on the grid: steps per period = 1/dt.
def steps_per_period(n):
    k = round((n / 2) ** (1 / 3))
    h = 2.0 / k
    return 1.0 / (0.8 * h / (3 ** 0.5))

jf = open(a.json, "w")
print("%9s %9s %5s %6s %12s %12s %8s  %s" % ("elements", "nodes", "ranks", "every", "solver s/st",
                                            "library s/st", "percent", "per extract (s per output)"))
rows = []
with tempfile.TemporaryDirectory() as tmp:
    for n in map(int, a.sizes.split(",")):
        spp = steps_per_period(n)
        for np_ in map(int, a.ranks.split(",")):
            for label, every in (("every step", 1), ("20/period", max(1, round(spp / 20)))):
                r = run(n, np_, every, tmp)
                solver = r["solver_total"] / a.steps
                # library time per step averaged over all steps after the first
                lib = r["later_lib"]
                pct = 100.0 * lib / solver
                per_ex = {k: v / max(r["outputs"], 1) for k, v in r["extracts"].items()}
                print("%9d %9d %5d %6d %12.5f %12.5f %7.1f%%  %s" % (
                    n, r["nodes"], np_, every, solver, lib, pct,
                    " ".join("%s=%.4f" % kv for kv in per_ex.items())))
                rec = {"operation": "acoustic_overhead_" + label.replace(" ", "_").replace("/", "_per_"),
                       "elements": n, "nodes": r["nodes"], "ranks": np_, "every": every,
                       "solver_seconds_per_step": solver, "library_seconds_per_step": lib,
                       "percent": pct, "per_extract_seconds_per_output": per_ex,
                       "bytes_written": r["bytes"], "outputs": r["outputs"],
                       "raw_state_bytes_per_step": r["raw_step"]}
                jf.write(json.dumps(rec) + "\n")
                rows.append(rec)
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
