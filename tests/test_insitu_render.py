#!/usr/bin/python3
"""insitu-render against the library's own in-situ frames (mock solver, impact).

1. Pixel test: the impact problem run in situ (1 and 2 ranks) writes PNG
   stills of a scene and its extract database (zlib-compressed); insitu-render
   with the same config re-renders the same frames from the database, at 1, 2
   and 3 ranks (each rank reading its share of the pieces).  The PNG pixels are
   compared exactly: the geometry is read back bit for bit (Float64 points, the
   arrays in their own types), so the renderer gets the same input.
2. A change made after the run shows: another colour map changes the frames.
3. range: whole_run (raw, uncompressed database): the range insitu-render
   reports is the min and max of plastic_strain over every step and piece, as
   VTK's own reader finds them.
4. A damaged piece is an error naming the file (exit status 1), no crash.
5. In-between frames (inbetween: 2): while the surface keeps its points and
   cells (steps 0 to 20, before elements fail), the frames insitu-render
   interpolates from the database equal the in-situ ones (which re-run the
   extract on the interpolated state) pixel for pixel.

  test_insitu_render.py MOCK_SOLVER_EXE INSITU_RENDER_EXE
"""
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

import vtk

MOCK, RENDER = sys.argv[1], sys.argv[2]
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
failures = passes = 0


def check(ok, what):
    global failures, passes
    print(("ok   " if ok else "FAIL ") + what)
    if ok:
        passes += 1
    else:
        failures += 1


def run(np, args):
    cmd = (["mpirun", "-np", str(np), "--oversubscribe"] if np > 1 else []) + args
    return subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)


def png_pixels(path):
    """(w, h, RGB bytes) of an 8-bit RGB or RGBA PNG (the recorder's)."""
    d = open(path, "rb").read()
    i, idat = 8, b""
    while i < len(d):
        n, = struct.unpack(">I", d[i:i + 4])
        t = d[i + 4:i + 8]
        if t == b"IHDR":
            w, h, bd, ct = struct.unpack(">IIBB", d[i + 8:i + 18])
        elif t == b"IDAT":
            idat += d[i + 8:i + 8 + n]
        i += 12 + n
    raw = zlib.decompress(idat)
    bpp = {2: 3, 6: 4}[ct]
    stride = w * bpp
    prev = bytearray(stride)
    rows = []
    p = 0
    for _ in range(h):
        f = raw[p]
        line = bytearray(raw[p + 1:p + 1 + stride])
        p += 1 + stride
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 1:
                line[x] = (line[x] + a) & 255
            elif f == 2:
                line[x] = (line[x] + b) & 255
            elif f == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                pp = a + b - c
                pa, pb, pc = abs(pp - a), abs(pp - b), abs(pp - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line[k] for k in range(stride) if k % bpp < 3))
        prev = line
    return w, h, b"".join(rows)


CONFIG = """output: {{dir: out, every: 5, compress: {compress}}}
extracts:
  skin:
    type: surface
    fields: [displacement, velocity, plastic_strain]
    feature_angle: 30
scenes:
  stills:
    extracts: [skin]
    every: 10
    title: "impact: effective plastic strain"
    color_by: {{field: plastic_strain, range: {range}, colormap: {cmap}, cutoff: 0.1}}
    camera: {{fit: true, direction: [1.0, -1.6, 0.9], up: [0, 0, 1], view_angle: 28}}
    image: {{width: 240, height: 180}}
    recorder: {{type: png, path: 'stills/frame_%04d.png'}}
"""

tmp = tempfile.mkdtemp(prefix="ins_render_")
try:
    cfg = os.path.join(tmp, "insitu.yaml")
    open(cfg, "w").write(CONFIG.format(compress="true", range="[0, 1]", cmap="viridis"))
    frames = ["frame_%04d.png" % k for k in range(5)]  # steps 0, 10, 20, 30, 40
    for np_run in (1, 2):
        run_dir = os.path.join(tmp, "run%d" % np_run)
        r = run(np_run, [MOCK, "--quiet", "--elements", "3000", "--steps", "41", "--config", cfg,
                         "--out", run_dir])
        check(r.returncode == 0, "mock solver at %d ranks (%s)" % (np_run, r.stderr[-300:]))
        for np_re in ((1, 2, 3) if np_run == 1 else (2,)):
            out = os.path.join(tmp, "re%d_%d" % (np_run, np_re))
            r = run(np_re, [RENDER, run_dir, "--config", cfg, "--out", out, "-q"])
            check(r.returncode == 0, "insitu-render at %d ranks (%s)" % (np_re, r.stderr[-300:]))
            same = 0
            for f in frames:
                a = png_pixels(os.path.join(run_dir, "stills", f))
                b = png_pixels(os.path.join(out, "stills", f))
                same += a == b
            check(same == len(frames), "run at %d ranks, re-rendered at %d: %d of %d frames equal "
                  "pixel for pixel" % (np_run, np_re, same, len(frames)))
    # drawn, not blank: the last frame has pixels of the body and of the colour map
    w, h, px = png_pixels(os.path.join(tmp, "re1_1", "stills", frames[-1]))
    bg = px[0:3]
    drawn = sum(1 for i in range(0, len(px), 3) if px[i:i + 3] != bg)
    check(drawn > w * h // 10, "the re-rendered frame covers %d of %d pixels" % (drawn, w * h))

    # 2. another colour map after the run
    cfg2 = os.path.join(tmp, "plasma.yaml")
    open(cfg2, "w").write(CONFIG.format(compress="true", range="[0, 1]", cmap="plasma"))
    out = os.path.join(tmp, "plasma")
    r = run(1, [RENDER, os.path.join(tmp, "run1"), "--config", cfg2, "--out", out, "-q"])
    a = png_pixels(os.path.join(tmp, "run1", "stills", frames[-1]))
    b = png_pixels(os.path.join(out, "stills", frames[-1]))
    check(r.returncode == 0 and a != b, "colormap: plasma re-renders the frames differently")

    # 3. range: whole_run over a raw database
    cfg3 = os.path.join(tmp, "raw.yaml")
    open(cfg3, "w").write(CONFIG.format(compress="false", range="whole_run", cmap="viridis"))
    raw = os.path.join(tmp, "raw")
    r = run(2, [MOCK, "--quiet", "--elements", "3000", "--steps", "41", "--config", cfg3,
                "--out", raw])
    check(r.returncode == 0, "mock solver, raw database")
    r = run(2, [RENDER, raw, "--config", cfg3, "--out", os.path.join(tmp, "whole")])
    m = re.search(r"plastic_strain over the whole run: \[([^,]+), ([^\]]+)\]", r.stderr)
    check(r.returncode == 0 and m is not None, "insitu-render reports the whole run's range")
    lo, hi = math.inf, -math.inf
    skin = os.path.join(raw, "skin")
    nfiles = 0
    for f in sorted(os.listdir(skin)):
        if not f.endswith(".vtp"):
            continue
        rd = vtk.vtkXMLPolyDataReader()
        rd.SetFileName(os.path.join(skin, f))
        rd.Update()
        a = rd.GetOutput().GetCellData().GetArray("plastic_strain")
        nfiles += 1
        for i in range(a.GetNumberOfTuples() if a else 0):
            v = a.GetValue(i)
            if math.isfinite(v):
                lo, hi = min(lo, v), max(hi, v)
    if m:
        glo, ghi = float(m.group(1)), float(m.group(2))
        check(nfiles == 2 * 9 and abs(glo - lo) <= 1e-5 * max(1, abs(lo)) and
              abs(ghi - hi) <= 1e-5 * abs(hi) and hi > 0.1,
              "whole run over %d pieces: [%g, %g], VTK finds [%g, %g]" % (nfiles, glo, ghi, lo, hi))

    # 4. a damaged piece
    piece = os.path.join(skin, sorted(f for f in os.listdir(skin) if f.endswith(".vtp"))[-1])
    data = open(piece, "rb").read()
    open(piece, "wb").write(data[:len(data) // 2])
    r = run(1, [RENDER, raw, "--config", cfg3, "--out", os.path.join(tmp, "damaged"), "-q"])
    check(r.returncode == 1 and os.path.basename(piece) in r.stderr,
          "a truncated piece: exit 1 naming it (%s)" % r.stderr.strip()[-200:])

    # 5. in-betweens: the same pixels as in situ while the topology holds
    cfg5 = os.path.join(tmp, "tween.yaml")
    open(cfg5, "w").write(CONFIG.format(compress="true", range="[0, 1]", cmap="viridis")
                          .replace("    every: 10\n", "    every: 10\n    inbetween: 2\n"))
    tw = os.path.join(tmp, "tween")
    r = run(1, [MOCK, "--quiet", "--elements", "3000", "--steps", "41", "--config", cfg5,
                "--out", tw])
    check(r.returncode == 0, "mock solver with in-betweens")
    r = run(1, [RENDER, tw, "--config", cfg5, "--out", os.path.join(tmp, "tween_re"), "-q"])
    check(r.returncode == 0, "insitu-render with in-betweens")
    # keys at steps 0, 10, 20 are frames 0, 3, 6; frames 1-2 and 4-5 lie between them
    tframes = ["frame_%04d.png" % k for k in range(13)]
    same = [png_pixels(os.path.join(tw, "stills", f)) ==
            png_pixels(os.path.join(tmp, "tween_re", "stills", f)) for f in tframes]
    check(all(same[:7]), "in-betweens up to step 20: %d of 7 frames equal pixel for pixel" %
          sum(same[:7]))
    print("     (after elements fail: %d of 6 frames equal; the database has no node identity "
          "to carry a key's faces onto the interpolated positions)" % sum(same[7:]))
finally:
    shutil.rmtree(tmp, ignore_errors=True)

print("%d passed, %d failed" % (passes, failures))
sys.exit(1 if failures else 0)
