#!/usr/bin/python3
"""The scenes index insitu_scenes.json (docs/formats.md), written by rank 0 in
output.dir, against what the configs ask and what the files hold:

- impact (2 ranks, 60 steps, its default config: scenes `impact` every 2 steps
  and `impact_stills` every 10, both `fit` cameras looking along
  (1, -1.6, 0.9) with up z and a 28 degree view angle, coloured by
  plastic_strain over [0, 1] with viridis and a 0.1 cutoff): every field, the
  step and time of the last key frame (58 and 50), the focal point at the
  centre of the skin's bounding box at the first frame (read with VTK), the
  eye along the configured direction from it;
- flow (1 rank, 41 steps; `range: running` and `range: [0, 1.6]`): the
  running range used holds the pressure ranges of the steps that were both
  key frames and output steps (0, 20, 40; read with VTK), the fixed one is
  [0, 1.6];
- a config without scenes writes no index; the file is the same at 1 and 2
  ranks for the impact run (up to rounding of the camera).

  test_scenes_index.py MOCK_SOLVER      (run with /usr/bin/python3: VTK)"""
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

import vtk

SOLVER = sys.argv[1]
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        failures.append(what)


def run(np, out, *args):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    subprocess.run(["mpirun", "--oversubscribe", "-np", str(np), SOLVER, "--quiet", "--out", out, *args],
                   check=True, env=env, stdout=subprocess.DEVNULL)


def read_pvtp(path):
    r = vtk.vtkXMLPPolyDataReader()
    r.SetFileName(path)
    r.Update()
    return r.GetOutput()


def near(a, b, tol=1e-9):
    return all(abs(x - y) <= tol * (1 + abs(y)) for x, y in zip(a, b))


def unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return [x / n for x in v]


def main():
    tmp = tempfile.mkdtemp(prefix="scenes_index_")
    try:
        out = os.path.join(tmp, "impact2")
        run(2, out, "--problem", "impact", "--steps", "60")
        path = os.path.join(out, "insitu_scenes.json")
        check(os.path.isfile(path), "impact: insitu_scenes.json written")
        idx = json.load(open(path))
        check(idx.get("version") == 1, "version 1")
        by = {s["name"]: s for s in idx["scenes"]}
        check(sorted(by) == ["impact", "impact_stills"], f"both scenes listed ({sorted(by)})")
        pd0 = read_pvtp(os.path.join(out, "skin", "skin_s00000000.pvtp"))
        b = pd0.GetBounds()
        centre = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2]
        for name, last in (("impact", 58), ("impact_stills", 50)):
            s = by.get(name, {})
            cam = s.get("camera") or {}
            col = s.get("color_by") or {}
            check(s.get("extracts") == ["skin"], f"{name}: extracts [skin]")
            check(s.get("step") == last and abs(s.get("time", -1) - last * 0.005) < 1e-12,
                  f"{name}: the last key frame, step {last} (step {s.get('step')}, time {s.get('time')})")
            check(cam.get("view_angle") == 28, f"{name}: view angle 28")
            check(near(cam.get("focal_point", [0, 0, 0]), centre, 1e-9),
                  f"{name}: focal point = the skin's bounding-box centre at the first frame {centre}")
            d = unit([p - f for p, f in zip(cam.get("position", [0, 0, 1]), cam.get("focal_point", [0, 0, 0]))])
            check(near(d, unit([1.0, -1.6, 0.9]), 1e-9), f"{name}: eye along (1, -1.6, 0.9) from it ({d})")
            up = unit(cam.get("up", [1, 0, 0]))
            check(up[2] > 0.5 and abs(up[0] * d[1] - up[1] * d[0]) < 1e-9,
                  f"{name}: up in the plane of z and the view direction ({up})")
            check(col == {"field": "plastic_strain", "component": "magnitude", "colormap": "viridis",
                          "range": [0, 1], "range_used": [0, 1], "cutoff": 0.1}, f"{name}: color_by {col}")
        # the same at 1 rank
        out1 = os.path.join(tmp, "impact1")
        run(1, out1, "--problem", "impact", "--steps", "60")
        one = json.load(open(os.path.join(out1, "insitu_scenes.json")))
        same = len(one["scenes"]) == len(idx["scenes"]) and all(
            a["name"] == b["name"] and a["step"] == b["step"] and a["color_by"] == b["color_by"] and
            near(a["camera"]["position"] + a["camera"]["focal_point"],
                 b["camera"]["position"] + b["camera"]["focal_point"], 1e-9)
            for a, b in zip(one["scenes"], idx["scenes"]))
        check(same, "impact: the index at 1 rank equals the one at 2 ranks")

        # flow: the running range
        outf = os.path.join(tmp, "flow")
        run(1, outf, "--problem", "flow", "--steps", "41")  # steps 0..40: key frames every 4
        fl = {s["name"]: s for s in json.load(open(os.path.join(outf, "insitu_scenes.json")))["scenes"]}
        main_scene = [s for s in fl.values() if (s.get("color_by") or {}).get("range") == "running"]
        check(len(main_scene) == 1, f"flow: one scene with a running range ({sorted(fl)})")
        if main_scene:
            s = main_scene[0]
            ru = s["color_by"]["range_used"]
            # the running range holds every key frame's own range: those of the steps that are
            # both key frames (every 4) and output steps (every 10), read from the files
            lo, hi, seen = math.inf, -math.inf, 0
            for step in range(0, s["step"] + 1, 20):
                for ex in s["extracts"]:
                    f = os.path.join(outf, ex, f"{ex}_s{step:08d}.pvtp")
                    if not os.path.isfile(f):
                        continue
                    a = read_pvtp(f).GetPointData().GetArray(s["color_by"]["field"])
                    if a is not None and a.GetNumberOfTuples():
                        r = a.GetRange()
                        lo, hi, seen = min(lo, r[0]), max(hi, r[1]), seen + 1
            check(s["step"] == 40, f"flow: the last key frame is step 40 ({s['step']})")
            check(all(isinstance(x, float) and math.isfinite(x) for x in ru) and ru[0] < ru[1] and
                  seen >= 3 and ru[0] <= lo + 1e-6 * abs(lo) and ru[1] >= hi - 1e-6 * abs(hi),
                  f"flow: running range used {ru} holds the key frames' ranges read from {seen} files {[lo, hi]}")
            check(s["color_by"]["cutoff"] is None, "flow: no cutoff: null")
        fixed = [s for s in fl.values() if isinstance((s.get("color_by") or {}).get("range"), list)]
        check(len(fixed) == 1 and fixed[0]["color_by"]["range"] == [0, 1.6] and fixed[0]["color_by"]["range_used"] == [0, 1.6],
              "flow: the fixed range [0, 1.6] scene")
        # no scenes: no index
        cfg = os.path.join(tmp, "noscene.yaml")
        with open(cfg, "w") as f:
            f.write("output: {dir: out, every: 5}\nextracts:\n  skin: {type: surface}\n")
        outn = os.path.join(tmp, "noscene")
        run(1, outn, "--problem", "impact", "--steps", "10", "--config", cfg)
        check(os.path.isfile(os.path.join(outn, "skin.pvd")) and not os.path.exists(os.path.join(outn, "insitu_scenes.json")),
              "a config without scenes writes no index")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
