#!/usr/bin/python3
"""insitu-view's server against a database written by the mock solver (2 ranks):
the token on every request, GET only, files only from inside DIR (`..`, encoded
`..`, symlinks out of DIR, hidden files refused), the JSON listing checked
against VTK's own reader, the files served byte for byte, hundreds of malformed
requests over raw sockets (the server answers or closes, and serves normally
afterwards), oversized headers, many idle connections, and the command line.

  test_viewer_http.py INSITU_VIEW MOCK_SOLVER
Run with /usr/bin/python3 (VTK)."""
import json
import os
import random
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

import vtk

VIEW, SOLVER = sys.argv[1], sys.argv[2]
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        failures.append(what)


def make_db(root):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    for prob, steps in (("impact", 30), ("flow", 40)):
        subprocess.run(["mpirun", "--oversubscribe", "-np", "2", SOLVER, "--quiet", "--problem", prob,
                        "--steps", str(steps), "--out", os.path.join(root, prob)],
                       check=True, env=env, stdout=subprocess.DEVNULL)


def start(db, *extra):
    p = subprocess.Popen([VIEW, db, "--port", "0", *extra], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    line = ""
    t0 = time.time()
    while time.time() - t0 < 20:
        line = p.stdout.readline()
        m = re.search(r"http://([^:/]+|\[[^\]]+\]):(\d+)/\?token=([A-Za-z0-9_-]+)", line)
        if m:
            return p, int(m.group(2)), m.group(3)
        if p.poll() is not None:
            break
    raise SystemExit(f"insitu-view did not print its address: {line!r} {p.stderr.read()!r}")


def raw(port, data, timeout=5.0):
    """Sends bytes, returns everything the server sends back until it closes or times out."""
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    out = b""
    try:
        s.sendall(data)
        try:
            s.shutdown(socket.SHUT_WR)
        except OSError:
            pass
        while True:
            b = s.recv(65536)
            if not b:
                break
            out += b
    except (socket.timeout, ConnectionResetError, BrokenPipeError):
        pass
    finally:
        s.close()
    return out


def status_of(resp):
    m = re.match(rb"HTTP/1\.[01] (\d{3})", resp)
    return int(m.group(1)) if m else None


def get(port, path, headers=None):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as e:
        return e.code, e.read(), dict(e.headers)


def vtk_counts(path):
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(path)
    r.Update()
    o = r.GetOutput()
    return (o.GetNumberOfPoints(), o.GetNumberOfVerts(), o.GetNumberOfLines(), o.GetNumberOfPolys())


def main():
    tmp = tempfile.mkdtemp(prefix="viewer_http_")
    proc = None
    try:
        db = os.path.join(tmp, "db")
        make_db(db)
        outside = os.path.join(tmp, "outside")
        os.makedirs(outside)
        with open(os.path.join(outside, "secret.vtp"), "w") as f:
            f.write("SECRET-CONTENT")
        os.symlink(os.path.join(outside, "secret.vtp"), os.path.join(db, "evil.vtp"))
        os.symlink(outside, os.path.join(db, "outdir"))
        with open(os.path.join(db, ".hidden.json"), "w") as f:
            f.write("{}")
        proc, port, tok = start(db)
        T = "token=" + tok

        # -- idle, the server sleeps (its thread blocks in poll): no CPU time, no wake-ups
        def sched(pid):
            ticks = sum(int(x) for x in open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[11:13])
            sw = 0
            for t in os.listdir(f"/proc/{pid}/task"):
                for line in open(f"/proc/{pid}/task/{t}/status"):
                    if line.startswith(("voluntary_ctxt_switches", "nonvoluntary_ctxt_switches")):
                        sw += int(line.split()[1])
            return ticks, sw
        time.sleep(0.5)
        t0, s0 = sched(proc.pid)
        time.sleep(3)
        t1, s1 = sched(proc.pid)
        check(t1 - t0 <= 2 and s1 - s0 <= 10,
              f"idle for 3 s: {t1 - t0} CPU ticks, {s1 - s0} context switches (the thread sleeps in poll)")

        # -- the token
        check(get(port, "/")[0] == 401, "GET / without the token: 401")
        check(get(port, "/api/index")[0] == 401, "GET /api/index without the token: 401")
        check(get(port, "/data/impact/skin.pvd")[0] == 401, "a database file without the token: 401")
        check(get(port, "/nonexistent")[0] == 401, "a path that does not exist, without the token: 401")
        check(get(port, "/?token=" + tok[:-1] + ("0" if tok[-1] != "0" else "1"))[0] == 401,
              "a wrong token: 401")
        check(get(port, "/?token=" + tok[:-1])[0] == 401, "a token cut short: 401")
        check(get(port, "/?token=" + tok + "0")[0] == 401, "a token too long: 401")
        st, body, hdr = get(port, "/?" + T)
        check(st == 200 and b"<html" in body, "GET /?token=: the page")
        cookie = hdr.get("set-cookie", hdr.get("Set-Cookie", ""))
        check(f"insitu_view_{port}={tok}" in cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie,
              "the page sets the token cookie (HttpOnly, SameSite=Strict)")
        csp = hdr.get("content-security-policy", "")
        check("default-src 'self'" in csp, "the page has a Content-Security-Policy")
        st, body, _ = get(port, "/app.js", {"Cookie": f"insitu_view_{port}={tok}"})
        check(st == 200 and len(body) > 1000, "the page's script with the cookie")
        check(get(port, "/app.js", {"Cookie": f"insitu_view_{port + 1}={tok}"})[0] == 401,
              "the cookie of another port: 401")
        check(get(port, "/app.js", {"Authorization": "Bearer " + tok})[0] == 200, "Authorization: Bearer")
        check(get(port, "/app.js", {"Authorization": "Basic " + tok})[0] == 401, "Authorization: Basic: 401")

        # -- the listing against VTK's reader and the files on disk
        st, body, _ = get(port, "/api/index?" + T)
        check(st == 200, "GET /api/index: 200")
        idx = json.loads(body)
        pvds = sorted(os.path.relpath(os.path.join(d, f), db) for d, _, fs in os.walk(db)
                      for f in fs if f.endswith(".pvd"))
        check(sorted(e["pvd"] for e in idx["extracts"]) == pvds,
              f"every .pvd listed ({len(pvds)}: {', '.join(pvds)})")
        npieces = 0
        bad = []
        for e in idx["extracts"]:
            pvd = os.path.join(db, e["pvd"])
            times = [float(m) for m in re.findall(r'timestep="([^"]+)"', open(pvd).read())]
            if [s["time"] for s in e["steps"]] != times:
                bad.append(e["name"] + ": times")
            for s in e["steps"]:
                if len(s["pieces"]) != 2:
                    bad.append(f"{e['name']} step {s['step']}: {len(s['pieces'])} pieces")
                for pc in s["pieces"]:
                    npieces += 1
                    f = os.path.join(db, pc["file"])
                    got = (pc["points"], pc["verts"], pc["lines"], pc["polys"])
                    if vtk_counts(f) != got:
                        bad.append(f"{pc['file']}: {got} vs VTK {vtk_counts(f)}")
                    if pc["bytes"] != os.path.getsize(f):
                        bad.append(pc["file"] + ": bytes")
        check(not bad and npieces > 20, f"listing: times, pieces per rank and counts of {npieces} pieces "
              f"equal VTK's reader {bad[:3]}")
        check(idx.get("scenes") == ["flow/insitu_scenes.json", "impact/insitu_scenes.json"],
              f"listing: the scenes indexes ({idx.get('scenes')})")
        st, body, _ = get(port, "/data/impact/insitu_scenes.json?" + T)
        check(st == 200 and json.loads(body)["scenes"][0]["name"] == "impact", "the scenes index is served")
        names = {a["name"] for e in idx["extracts"] for a in e["cell_arrays"]}
        check({"material", "element_id"} <= names, "listing: cell arrays material and element_id")
        pc = idx["extracts"][0]["steps"][-1]["pieces"][1]
        st, body, _ = get(port, "/data/" + pc["file"] + "?" + T)
        check(st == 200 and body == open(os.path.join(db, pc["file"]), "rb").read(),
              "a piece served byte for byte")

        # -- only what is under DIR, only database files
        refused = {
            "/data/../outside/secret.vtp": "..",
            "/data/%2e%2e/outside/secret.vtp": "%2e%2e",
            "/data/impact/../../outside/secret.vtp": "../..",
            "/data/..%2foutside%2fsecret.vtp": "..%2f",
            "/data/evil.vtp": "a symlink to a file out of DIR",
            "/data/outdir/secret.vtp": "a symlink to a directory out of DIR",
            "/data/.hidden.json": "a hidden file",
            "/data//etc/passwd": "an absolute path",
            "/data/impact/skin%00.pvd": "a NUL",
            "/data/impact/impact.mp4": "a file that is not of the database",
            "/../../../../etc/passwd": "../ above the root",
            "/data/impact": "a directory",
            "/api/nope": "an unknown API",
        }
        for path, what in refused.items():
            resp = raw(port, f"GET {path}?{T} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".encode())
            s = status_of(resp)
            # a NUL makes libwebsockets drop the connection without an answer
            ok_codes = (None, 400, 403, 404) if "%00" in path else (400, 403, 404)
            check(s in ok_codes and b"SECRET" not in resp and b"root:" not in resp,
                  f"{what} ({path}): {s if s else 'closed'}")
        for m in ("POST", "PUT", "DELETE", "OPTIONS", "PATCH", "HEAD"):
            resp = raw(port, f"{m} /api/index?{T} HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n"
                       "Connection: close\r\n\r\n".encode())
            check(status_of(resp) != 200 and b'"extracts"' not in resp, f"{m}: refused ({status_of(resp)})")

        # -- bounded requests
        resp = raw(port, (f"GET /api/index?{T} HTTP/1.1\r\nHost: x\r\nX-Big: " + "a" * 20000 +
                          "\r\n\r\n").encode())
        check(b'"extracts"' not in resp, f"a 20 kB header is refused ({status_of(resp)})")
        resp = raw(port, (f"GET /data/{'a/' * 3000}x.vtp?{T} HTTP/1.1\r\nHost: x\r\n\r\n").encode())
        check(status_of(resp) != 200, f"a 6 kB URI is refused ({status_of(resp)})")

        # -- hundreds of malformed requests
        rng = random.Random(16)
        good = f"GET /api/index?{T} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".encode()
        kinds = []
        for i in range(400):
            k = i % 8
            if k == 0:
                d = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600)))
            elif k == 1:
                d = good[:rng.randrange(1, len(good))]
            elif k == 2:
                d = f"{rng.choice(['GET', 'GE', 'G', 'BREW', 'get', ''])} /{rng.randrange(10**6)} HTTP/{rng.choice(['1.1', '9', '', '1.1.1'])}\r\n\r\n".encode()
            elif k == 3:
                d = b"GET /?" + T.encode() + b" HTTP/1.1\r\n" + b"".join(b"H%d: v\r\n" % j for j in range(rng.randrange(50, 400))) + b"\r\n"
            elif k == 4:
                d = b"GET /%" + bytes(rng.choice(b"0123456789abcdefXYZ%") for _ in range(rng.randrange(1, 40))) + b"?" + T.encode() + b" HTTP/1.1\r\n\r\n"
            elif k == 5:
                d = good.replace(b"\r\n", rng.choice([b"\n", b"\r", b"\r\r\n", b"\x00"]))
            elif k == 6:
                d = (f"GET /data/{''.join(rng.choice('./%2e5c~') for _ in range(rng.randrange(1, 60)))}?{T} HTTP/1.1\r\nHost: x\r\n\r\n").encode()
            else:
                d = good[:-4] + b"\r\nTransfer-Encoding: chunked\r\n\r\n" + bytes(rng.randrange(256) for _ in range(100))
            resp = raw(port, d, timeout=3.0)
            s = status_of(resp)
            if k in (4, 6) and s == 200 and (b"SECRET" in resp or b"root:" in resp):
                kinds.append(f"{k}: leaked")
            if proc.poll() is not None:
                kinds.append(f"{k}: server died")
                break
        check(not kinds and proc.poll() is None, f"400 malformed requests: the server lives {kinds[:3]}")
        check(status_of(raw(port, good)) == 200, "after them a good request is served")

        # -- many idle connections at once, then a good request
        socks = []
        for _ in range(120):
            try:
                socks.append(socket.create_connection(("127.0.0.1", port), timeout=2))
            except OSError:
                break
        for s in socks:
            s.close()
        time.sleep(0.3)
        check(status_of(raw(port, good)) == 200, f"{len(socks)} idle connections opened and closed: still serving")

        # -- the command line
        r = subprocess.run([VIEW], capture_output=True, text=True)
        check(r.returncode == 2 and "usage" in r.stderr, "no DIR: usage, exit 2")
        r = subprocess.run([VIEW, os.path.join(tmp, "nope")], capture_output=True, text=True)
        check(r.returncode == 1 and "nope" in r.stderr, "a DIR that does not exist: exit 1")
        r = subprocess.run([VIEW, db, "--token", "short"], capture_output=True, text=True)
        check(r.returncode == 1 and "token" in r.stderr, "a short token: exit 1")
        r = subprocess.run([VIEW, db, "--port", "99999"], capture_output=True, text=True)
        check(r.returncode == 2, "--port 99999: exit 2")
        p2, port2, tok2 = start(db, "--bind", "0.0.0.0", "--token", "abcdefghijklmnop_1234")
        check(tok2 == "abcdefghijklmnop_1234", "--token is used")
        p2.terminate()
        err = p2.communicate(timeout=10)[1]
        check("WARNING" in err and "0.0.0.0" in err, "--bind 0.0.0.0 warns")
        check(p2.returncode == 0, "SIGTERM: clean exit")
        # the default bind is loopback only
        ss = subprocess.run(["ss", "-ltnH", f"sport = :{port}"], capture_output=True, text=True).stdout
        local = [ln.split()[3] for ln in ss.splitlines() if len(ln.split()) > 3]
        if local:
            check(all(a.startswith("127.0.0.1:") for a in local), f"listens on 127.0.0.1 only ({local})")
    finally:
        if proc:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
