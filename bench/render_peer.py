"""ParaView peer of bench/bench_render.c: renders the extracts the library wrote
(.pvtp/.vtp) with pvbatch, offscreen, the same picture as ours: 1920x1080,
the same camera (eye, look-at, up, 30 degree view angle) orbiting about the up
axis by the same angle per frame, colour by f2 with ParaView's "Viridis
(matplotlib)" preset over [0, 4], one white headlight (light kit off),
specular 0.3 / power 30 like our default material, the same background, a
colour bar and a text annotation.

Times per frame, excluding start-up, file reading and the first (warm-up)
render: `render` = Render(view) (under mpirun this includes IceT's parallel
compositing), `readback` = the finished image copied out of the render window
(vtkWindowToImageFilter), `screenshot` = SaveScreenshot() of a PNG (readback,
PNG encode and write) for comparison with our recorders.

Run by bench/render_bench.py:
  xvfb-run -a [mpirun -np P] pvbatch bench/render_peer.py RESULTS.jsonl OUT FRAMES [PNGDIR]
RESULTS.jsonl: bench_render's lines (camera, pictures, extract names).
Prints one JSON line per picture."""
import json
import math
import os
import sys
import time

from paraview.simple import (AddLight, ColorBy, CreateView, GetColorTransferFunction, GetScalarBar,
                             OpenDataFile, Render, SaveScreenshot, Show, Text)
from paraview import servermanager
from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter


def orbit(eye, at, up, deg):
    """Rotate eye about the axis `up` through `at` (Rodrigues), like ins_camera_orbit."""
    k = up
    kl = math.sqrt(sum(c * c for c in k))
    k = [c / kl for c in k]
    v = [eye[i] - at[i] for i in range(3)]
    kv = [k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0]]
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    kd = sum(k[i] * v[i] for i in range(3))
    return [at[i] + v[i] * c + kv[i] * s + k[i] * kd * (1 - c) for i in range(3)]


def main():
    results, out, frames = sys.argv[1], sys.argv[2], int(sys.argv[3])
    pngdir = sys.argv[4] if len(sys.argv) > 4 else None
    pics = [json.loads(line) for line in open(results) if line.strip().startswith("{")]
    seen = set()
    nranks = servermanager.ActiveConnection.GetNumberOfDataPartitions()
    for p in pics:
        if p["picture"] in seen:
            continue
        seen.add(p["picture"])
        ex = p["extract"]
        path = os.path.join(out, ex, "%s_s00000000.pvtp" % ex)
        t0 = time.perf_counter()
        reader = OpenDataFile(path)
        reader.UpdatePipeline()
        t_read = time.perf_counter() - t0
        view = CreateView("RenderView")
        view.ViewSize = [p["width"], p["height"]]
        view.OrientationAxesVisibility = 0
        try:
            view.UseColorPaletteForBackground = 0
        except AttributeError:
            pass
        view.Background = p["background"]
        view.UseLight = 0          # no light kit
        light = AddLight(view=view)  # one white headlight
        light.Coords = "Headlight"
        light.Intensity = 1.0
        light.DiffuseColor = [1, 1, 1]
        disp = Show(reader, view)
        disp.Representation = "Surface"
        ColorBy(disp, ("POINTS", "f2"))
        lut = GetColorTransferFunction("f2")
        lut.ApplyPreset("Viridis (matplotlib)", True)
        lut.RescaleTransferFunction(p["range"][0], p["range"][1])
        lut.AutomaticRescaleRangeMode = "Never"
        disp.Specular = 0.3
        disp.SpecularPower = 30.0
        disp.Ambient = 0.18
        disp.Diffuse = 1.0
        disp.SetScalarBarVisibility(view, True)
        bar = GetScalarBar(lut, view)
        bar.Title = "f2"
        bar.ComponentTitle = ""
        txt = Text(Text="t = 0   step 0")
        tdisp = Show(txt, view)
        tdisp.WindowLocation = "Upper Left Corner"
        cam = p["camera"]
        c = view.GetActiveCamera()
        c.SetFocalPoint(*cam["at"])
        c.SetViewUp(*cam["up"])
        c.SetViewAngle(cam["view_angle"])
        c.SetPosition(*cam["eye"])
        t0 = time.perf_counter()
        Render(view)  # warm-up: shader compilation, data upload
        t_first = time.perf_counter() - t0
        # the first Render() of a view resets the camera to the data: set ours again
        c.SetFocalPoint(*cam["at"])
        c.SetViewUp(*cam["up"])
        c.SetViewAngle(cam["view_angle"])
        c.SetPosition(*cam["eye"])
        Render(view)
        if pngdir:
            SaveScreenshot(os.path.join(pngdir, "pvbatch_%s.png" % p["picture"]), view,
                           ImageResolution=[p["width"], p["height"]])
        w2i = vtkWindowToImageFilter()
        w2i.SetInput(view.GetRenderWindow())
        w2i.ReadFrontBufferOff()
        w2i.ShouldRerenderOff()
        t_render = t_read_back = 0.0
        for k in range(1, frames + 1):
            c.SetPosition(*orbit(cam["eye"], cam["at"], cam["up"], cam["orbit"] * k))
            c.SetFocalPoint(*cam["at"])
            c.SetViewUp(*cam["up"])
            txt.Text = "t = %.4g   step %d" % (0.01 * k, k)
            t0 = time.perf_counter()
            Render(view)
            t1 = time.perf_counter()
            w2i.Modified()
            w2i.Update()
            t2 = time.perf_counter()
            t_render += t1 - t0
            t_read_back += t2 - t1
        shots = max(1, frames // 3)
        tmp = os.path.join(out, "pvbatch_tmp.png")
        t0 = time.perf_counter()
        for k in range(shots):
            c.SetPosition(*orbit(cam["eye"], cam["at"], cam["up"], cam["orbit"] * (frames + k + 1)))
            SaveScreenshot(tmp, view, ImageResolution=[p["width"], p["height"]])
        t_shot = (time.perf_counter() - t0) / shots
        os.remove(tmp)
        print(json.dumps({"picture": p["picture"], "peer": "pvbatch", "ranks": nranks,
                          "frames": frames, "render": t_render / frames,
                          "readback": t_read_back / frames,
                          "frame": (t_render + t_read_back) / frames,
                          "screenshot": t_shot, "first_render": t_first, "read": t_read}),
              flush=True)


main()
