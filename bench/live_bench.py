#!/usr/bin/python3
"""output.live: the solver's step time with a viewer connected against no viewer.

Runs the mock solver's impact problem with output.live on, alternately with no viewer and
with one viewer (a WebSocket client here that reads every state), several times, and prints
the library's time per step (the mean of the steps after the first, slowest rank, from the
run's summary) and the wall time per step of each run, the best of each mode and the
difference.  The viewer's work is on rank 0's server thread (reading the state's files,
sending them), beside the solver.

  bench/live_bench.py MOCK_SOLVER [--np N] [--runs N] [--steps N] [--elements N] [--pace S]

e.g. (a release build)  /usr/bin/python3 bench/live_bench.py build/mock_solver/mock_solver
The viewer is a raw WebSocket reader on this machine (see viewer())."""
import argparse
import os
import re
import resource
import socket
import subprocess
import tempfile
import threading
import time

ap = argparse.ArgumentParser()
ap.add_argument("solver")
ap.add_argument("--np", type=int, default=1)
ap.add_argument("--runs", type=int, default=4)
ap.add_argument("--steps", type=int, default=200)
ap.add_argument("--elements", type=int, default=20000)
ap.add_argument("--pace", type=float, default=0.0, help="seconds of emulated solver work per step")
a = ap.parse_args()
SOLVER = os.path.abspath(a.solver)
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
CONFIG = """output:
  dir: out
  every: 2
  live: {port: 0, queue: 4}
extracts:
  skin:
    type: surface
    fields: [displacement, velocity, plastic_strain]
"""


def viewer(port, token, stats, stop):
    """A viewer that takes every byte as fast as it comes and does nothing with it (a page on
    another machine costs this one nothing; here the client shares the cores, so it is kept
    as cheap as can be: the WebSocket upgrade, then plain recv())."""
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.sendall((f"GET /live?token={token} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
               "Upgrade: websocket\r\nConnection: Upgrade\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
              .encode())
    s.settimeout(1.0)
    buf = bytearray(1 << 20)
    while not stop.is_set():
        try:
            n = s.recv_into(buf)
        except socket.timeout:
            continue
        except OSError:
            break
        if n == 0:
            break
        stats["bytes"] += n
    s.close()


def one(with_viewer):
    with tempfile.TemporaryDirectory() as root:
        open(os.path.join(root, "live.yaml"), "w").write(CONFIG)
        cmd = [SOLVER, "--problem", "impact", "--elements", str(a.elements), "--steps",
               str(a.steps), "--pace", str(a.pace), "--config", "live.yaml", "--out", "out",
               "--quiet"]
        if a.np > 1:
            cmd = ["mpirun", "-np", str(a.np)] + cmd
        p = subprocess.Popen(cmd, cwd=root, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
        stats = {"bytes": 0}
        stop = threading.Event()
        t = None
        if with_viewer:
            tok = os.path.join(root, "out", "live.token")
            while not os.path.exists(tok) and p.poll() is None:
                time.sleep(0.002)
            m = re.match(r"http://127\.0\.0\.1:(\d+)/\?token=(\w+)", open(tok).read())
            t = threading.Thread(target=viewer, args=(int(m.group(1)), m.group(2), stats, stop))
            t.start()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        out, err = p.communicate()
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
        stop.set()
        if t:
            t.join(10)
        if p.returncode != 0:
            raise SystemExit(f"mock_solver failed ({p.returncode}): {err[-2000:]}")
        lib = float(re.search(r"later steps mean ([0-9.]+) s", out).group(1))
        wall = float(re.search(r"wall time ([0-9.]+) s", out).group(1)) / a.steps
        live = re.search(r"live \(port \d+\): (\d+) viewer connections, (\d+) states sent, (\d+) dropped",
                         out)
        return lib, wall, cpu, stats, live.group(0) if live else "no live line"


res = {False: [], True: []}
for i in range(a.runs):
    for mode in ((False, True) if i % 2 == 0 else (True, False)):
        lib, wall, cpu, st, live = one(mode)
        res[mode].append((lib, wall, cpu))
        print(f"run {i + 1} {'viewer   ' if mode else 'no viewer'}: library {lib * 1e3:8.3f} ms/step, "
              f"wall {wall * 1e3:8.3f} ms/step, solver process CPU {cpu:.3f} s" +
              (f", viewer received {st['bytes'] / 1e6:.1f} MB; {live}" if mode else ""),
              flush=True)
best = {m: min(x[0] for x in res[m]) for m in res}
bestw = {m: min(x[1] for x in res[m]) for m in res}
med = {m: sorted(x[0] for x in res[m])[len(res[m]) // 2] for m in res}
print(f"\nimpact, {a.elements} elements, {a.np} rank(s), {a.steps} steps, every 2, pace {a.pace} s")
print(f"library time per step, best of {a.runs}: no viewer {best[False] * 1e3:.3f} ms, viewer "
      f"{best[True] * 1e3:.3f} ms: {100 * (best[True] / best[False] - 1):+.1f}%")
print(f"library time per step, median:     no viewer {med[False] * 1e3:.3f} ms, viewer "
      f"{med[True] * 1e3:.3f} ms: {100 * (med[True] / med[False] - 1):+.1f}%")
cpu = {m: min(x[2] for x in res[m]) for m in res}
print(f"solver process CPU time, best:     no viewer {cpu[False]:.3f} s, viewer {cpu[True]:.3f} s: "
      f"{1e3 * (cpu[True] - cpu[False]) / (a.steps / 2):+.3f} ms per state sent (the server thread)")
print(f"wall time per step, best:          no viewer {bestw[False] * 1e3:.3f} ms, viewer "
      f"{bestw[True] * 1e3:.3f} ms: {100 * (bestw[True] / bestw[False] - 1):+.1f}%")
