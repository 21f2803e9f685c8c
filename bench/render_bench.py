#!/usr/bin/env python3
"""Frame-time benchmark of the picture path against ParaView's pvbatch (issue 4).

For each rank count: bench_render (mpirun) renders N frames of an orbit of
(a) the external surface and (b) a gyroid isosurface of a 10^6-hex box at
1920x1080, once with the null recorder and once recording an MP4, and writes
the two extracts as .pvtp/.vtp; then pvbatch (ParaView 5.11, under xvfb-run,
at the same rank count) renders the same files with the same camera orbit,
size, colour map and light (bench/render_peer.py).  Prints a table on stdout
and one JSON object per row on stderr.

ParaView is installed here, not by scripts/deps.sh (CI does not need it):
`apt-get install --no-install-recommends paraview xvfb xauth`; pvbatch renders
through GLX, so the script starts its own Xvfb for it; Debian's
python3-paraview conflicts with python3-vtk9 (both own the vtkmodules
folder), so it is unpacked into a private prefix (build-bench/pvpython) and
given to pvbatch through PYTHONPATH; /usr/bin/python3's VTK is left alone.

bench/osmesa_floor (a bare OSMesa program, built with the benchmarks) draws the same
pieces in the same way, as the floor of what a renderer can do on this machine.

Usage: bench/render_bench.py BUILD_DIR [--ranks 1,2] [--n 100] [--frames 10]
                             [--images DIR]   (save ours and pvbatch's frame 0 as PNG)
"""
import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MPI_ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


def ensure_paraview(build):
    """pvbatch, xvfb-run, and a private prefix holding ParaView's Python package."""
    if not shutil.which("pvbatch") or not shutil.which("Xvfb"):
        subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", "paraview", "xvfb",
                        "xauth"], check=True, stdout=subprocess.DEVNULL,
                       env=dict(os.environ, DEBIAN_FRONTEND="noninteractive"))
    prefix = os.path.join(build, "pvpython")
    site = os.path.join(prefix, "usr", "lib", "python3", "dist-packages")
    if not os.path.isdir(os.path.join(site, "paraview")):
        os.makedirs(prefix, exist_ok=True)
        subprocess.run(["apt-get", "download", "python3-paraview"], cwd=prefix, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deb = sorted(glob.glob(os.path.join(prefix, "python3-paraview_*.deb")))[-1]
        subprocess.run(["dpkg-deb", "-x", deb, prefix], check=True)
    return site


def run_ours(build, out, ranks, n, frames, recorder):
    shutil.rmtree(out, ignore_errors=True)
    cmd = ["mpirun", "--oversubscribe", "-np", str(ranks),
           os.path.join(build, "bench", "bench_render"), out, str(n), str(frames), recorder]
    res = subprocess.run(cmd, env=MPI_ENV, check=True, stdout=subprocess.PIPE, text=True)
    return {d["picture"]: d for d in map(json.loads, res.stdout.splitlines()) if d}


def run_floor(build, out, ranks, frames, pic):
    """bench/osmesa_floor on the pieces bench_render wrote for this picture, one process
    per rank's piece, all at once and started by mpirun as ours are (so that they run
    bound to the same cores: Open MPI binds each of 1 or 2 processes to a core, and
    llvmpipe then rasterises on the drawing thread); per phase the slowest piece, and
    frame_sync: the processes start each frame together and each frame counts the
    slowest one's time (ours waits for its slowest rank at every frame, so that is the
    like-for-like floor at P > 1; the same as frame at 1 rank).  None when the floor is
    not built (no OSMesa)."""
    exe = os.path.join(build, "bench", "osmesa_floor")
    if not os.path.exists(exe):
        return None
    ex = {"surface": "skin", "isosurface": "iso"}[pic]
    pieces = sorted(glob.glob(os.path.join(out, ex, "%s_s00000000_r*.vtp" % ex)))
    if len(pieces) != ranks:
        return None
    res = {}
    for case in ("kept", "upload"):
        cmd = ["mpirun", "--oversubscribe"]
        for k, piece in enumerate(pieces):
            cmd += ([":"] if k else []) + ["-np", "1", exe, piece, str(frames), case]
        res_ = subprocess.run(cmd, env=MPI_ENV, stdout=subprocess.PIPE, text=True)
        rows = [json.loads(l) for l in res_.stdout.splitlines() if l.startswith("{")]
        if len(rows) != ranks:
            return None
        res[case] = {k: max(r[k] for r in rows) for k in rows[0] if isinstance(rows[0][k], float)}
    return res


def start_xvfb():
    """An X server of our own for pvbatch (Debian's ParaView renders through GLX
    only).  xvfb-run -a started from this script lost its display now and then
    ("bad X server connection"), so the script starts Xvfb itself."""
    for num in range(200 + os.getpid() % 300, 800):
        if os.path.exists("/tmp/.X%d-lock" % num) or os.path.exists("/tmp/.X11-unix/X%d" % num):
            continue
        proc = subprocess.Popen(["Xvfb", ":%d" % num, "-screen", "0", "1920x1200x24",
                                 "-nolisten", "tcp"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        for _ in range(100):
            if os.path.exists("/tmp/.X11-unix/X%d" % num):
                return proc, ":%d" % num
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        if proc.poll() is None:
            proc.terminate()
            proc.wait()
    raise RuntimeError("could not start Xvfb")


def run_peer(site, results, out, ranks, frames, pngdir=None, tries=3):
    """pvbatch under its own Xvfb; tried again (a new Xvfb) when it fails, as it does now
    and then on a loaded machine when it cannot open its window."""
    for k in range(tries):
        peer = run_peer_once(site, results, out, ranks, frames, pngdir, last=k == tries - 1)
        if peer:
            return peer
    return {}


def run_peer_once(site, results, out, ranks, frames, pngdir, last):
    xvfb, display = start_xvfb()
    env = dict(MPI_ENV, PYTHONPATH=site, DISPLAY=display)
    cmd = ["mpirun", "--oversubscribe", "-np", str(ranks), "-x", "DISPLAY", "-x", "PYTHONPATH",
           "pvbatch", os.path.join(ROOT, "bench", "render_peer.py"), results, out, str(frames)]
    if pngdir:
        cmd.append(pngdir)
    try:
        res = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    finally:
        xvfb.terminate()
        xvfb.wait()
    peer = {}
    for line in res.stdout.splitlines():
        if line.startswith("{"):
            d = json.loads(line)
            peer[d["picture"]] = d
    if not peer:
        sys.stderr.write("render_bench: pvbatch failed (rc %d)%s:\n%s\n" %
                         (res.returncode, "" if last else ", trying again",
                          res.stderr[:1500] + " ... " + res.stderr[-1500:]))
    return peer


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("build")
    ap.add_argument("--ranks", default="1,2")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--images")
    a = ap.parse_args()
    build = os.path.abspath(a.build)
    site = ensure_paraview(build)
    work = os.path.join("/tmp", "insitu_render_bench")
    os.makedirs(work, exist_ok=True)
    hdr = ("%-10s %2s %8s | %7s %7s %7s %7s %7s | %7s %7s %6s %7s %6s | %7s %7s %6s" %
           ("picture", "P", "tris", "prep", "render", "comp", "overlay", "frame", "rec", "encthr",
            "frame+v", "video%", "", "pv rend", "pv frm", "ratio"))
    print("per frame, seconds; ours: prepare, render (OSMesa + readback), composite, overlay, "
          "frame = their sum (null recorder);")
    print("video: rec = time in the video recorder on the caller's path, encthr = its encoder "
          "thread (conversion, x264, writing; overlaps the next steps), frame+v = frame with "
          "video (a separate run), video% = rec / (frame+v - rec), i.e. what recording adds to "
          "the frame on the caller's path;")
    print("pvbatch: render = Render(view) (IceT compositing at P > 1), frame = render + "
          "readback; ratio = pvbatch frame / our frame (null recorder)")
    print("floor: bench/osmesa_floor on the same pieces (one process per rank's piece, at "
          "the same time, under mpirun as ours), geometry kept / uploaded every frame; x floor = our frame / floor "
          "frame (kept), x floor in step = against the floor whose processes start every "
          "frame together (the slowest one's frame each time, as ours waits for its slowest rank); "
          "our render split into upload (compare, gather, upload), draw (GL up "
          "to glFinish), read (depth), cpu = process CPU seconds during the render, the "
          "floor's cpu likewise; slowest rank's frame = the largest over the ranks of a rank's "
          "own prepare + render + composite, plus the overlay (frame above sums each phase's "
          "largest, counting a wait for another rank twice)")
    print(hdr)
    for ranks in [int(r) for r in a.ranks.split(",")]:
        out = os.path.join(work, "p%d" % ranks)
        null = run_ours(build, out + "_null", ranks, a.n, a.frames, "null")
        video = run_ours(build, out, ranks, a.n, a.frames, "video")
        results = os.path.join(work, "p%d.jsonl" % ranks)
        with open(results, "w") as f:
            for d in video.values():
                f.write(json.dumps(d) + "\n")
        pngdir = None
        if a.images and ranks == 1:
            pngdir = os.path.join(work, "png")
            os.makedirs(pngdir, exist_ok=True)
        peer = run_peer(site, results, out, ranks, a.frames, pngdir)
        floors = {pic: run_floor(build, out + "_null", ranks, a.frames, pic)
                  for pic in ("surface", "isosurface")}
        for pic in ("surface", "isosurface"):
            o, v, p = null[pic], video[pic], peer.get(pic, {})
            share = v["record"] / (v["frame"] - v["record"])
            pvf = p.get("frame", float("nan"))
            print("%-10s %2d %8d | %7.4f %7.4f %7.4f %7.4f %7.4f | %7.4f %7.4f %6.4f %6.1f%% %6s | "
                  "%7.4f %7.4f %5.1fx" %
                  (pic, ranks, o["triangles"], o["prepare"], o["render"], o["composite"],
                   o["overlay"], o["frame"], v["record"], v["encoder_thread"], v["frame"],
                   100 * share, "", p.get("render", float("nan")), pvf, pvf / o["frame"]))
            fl = floors[pic]
            if fl:
                fr = o.get("frame_rank", o["frame"])
                kept = fl["kept"]
                fsync = kept.get("frame_sync", kept["frame"])
                print("%-10s %2d   render: upload %.4f draw %.4f read %.4f cpu %.4f | floor kept: "
                      "frame %.4f (best %.4f, frames in step %.4f) cpu %.4f; upload every frame: "
                      "frame %.4f cpu %.4f | x floor %.2f (render alone %.2f) | slowest rank's "
                      "frame %.4f: x floor %.2f, x floor in step %.2f, pvbatch / it %.1fx" %
                      ("", ranks, o.get("render_upload", float("nan")),
                       o.get("render_draw", float("nan")), o.get("render_read", float("nan")),
                       o.get("render_cpu", float("nan")), kept["frame"],
                       kept["frame_best"], fsync, kept["cpu"], fl["upload"]["frame"],
                       fl["upload"]["cpu"], o["frame"] / kept["frame"],
                       o["render"] / kept["frame"], fr, fr / kept["frame"], fr / fsync, pvf / fr))
            sys.stderr.write(json.dumps({"bench": "render", "picture": pic, "ranks": ranks,
                                         "ours_null": o, "ours_video": v, "pvbatch": p,
                                         "video_share": share, "floor": floors[pic],
                                         "ratio_pvbatch_over_ours": pvf / o["frame"]}) + "\n")
        if pngdir:
            shutil.rmtree(out + "_png", ignore_errors=True)
            run_ours(build, out + "_png", 1, a.n, 1, "png")
            os.makedirs(a.images, exist_ok=True)
            for pic in ("surface", "isosurface"):
                shutil.copy(os.path.join(out + "_png", "frames_%s" % pic, "frame_0000.png"),
                            os.path.join(a.images, "render_bench_%s_ours.png" % pic))
                src = os.path.join(pngdir, "pvbatch_%s.png" % pic)
                if os.path.exists(src):
                    shutil.copy(src, os.path.join(a.images, "render_bench_%s_pvbatch.png" % pic))


main()
