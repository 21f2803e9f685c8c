#!/usr/bin/python3
"""output.live: the mock solver streams its extract states over a WebSocket while
it runs (1 rank synchronous, 2 ranks with output.async).  Clients connect mid-run
and check that every state's pieces are byte for byte the .vtp files written for
that step; disconnect and reconnect; a slow client that never reads gets states
dropped (counted in the run's summary) while the run finishes; requests without
the token get 401 (page and WebSocket upgrade); garbage, oversized messages and
raw bytes drop the client and the run goes on; one viewer more than max_viewers
gets 503; the token file is mode 0600; a port already in use is a warning and
the run completes.

  test_live.py MOCK_SOLVER
Needs python3-websockets (scripts/deps.sh); exit 77 (skipped) without it."""
import asyncio
import json
import os
import re
import socket
import stat
import struct
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

try:
    import websockets
except ImportError:
    print("python3-websockets is not installed: skipped")
    sys.exit(77)

SOLVER = os.path.abspath(sys.argv[1])
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1")
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        failures.append(what)


CONFIG = """output:
  dir: out
  every: 2
  async: {async_}
  live: {{port: {port}, queue: 2, max_viewers: 3}}
extracts:
  skin:
    type: surface
    fields: [pressure]
  cut:
    type: cutplane
    every: 6
    point: [0.5, 0.5, 0.5]
    normal: [0, 0, 1]
    fields: [pressure]
"""


def start(root, np, async_, port=0, steps=260, pace=0.03):
    with open(os.path.join(root, "live.yaml"), "w") as f:
        f.write(CONFIG.format(async_="true" if async_ else "false", port=port))
    cmd = [SOLVER, "--problem", "box", "--elements", "20000", "--steps", str(steps), "--pace",
           str(pace), "--config", "live.yaml", "--out", "out", "--progress", "1000000"]
    if np > 1:
        cmd = ["mpirun", "--oversubscribe", "-np", str(np)] + cmd
    return subprocess.Popen(cmd, cwd=root, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_token(root, proc, timeout=60):
    path = os.path.join(root, "out", "live.token")
    t0 = time.time()
    while time.time() - t0 < timeout and proc.poll() is None:
        if os.path.exists(path):
            url = open(path).read().strip()
            m = re.match(r"http://127\.0\.0\.1:(\d+)/\?token=([0-9a-f]{32,})$", url)
            if m:
                return path, int(m.group(1)), m.group(2)
        time.sleep(0.05)
    raise SystemExit(f"no token file {path} (solver exit {proc.poll()})")


def split_state(msg, nranks):
    """The state's header and its pieces: {(extract, rank): bytes}."""
    n = struct.unpack_from("<I", msg, 0)[0]
    head = json.loads(msg[4:4 + n].decode())
    off = 4 + n
    pieces = {}
    for ex in head["extracts"]:
        assert len(ex["pieces"]) == nranks, ex
        for p in ex["pieces"]:
            b = p["bytes"]
            if b < 0:
                pieces[(ex["name"], p["rank"])] = None
                continue
            pieces[(ex["name"], p["rank"])] = msg[off:off + b]
            off += b
    assert off == len(msg), (off, len(msg))
    return head, pieces


def same_as_files(root, head, pieces):
    """Every piece of the state equals the file of its extract's file step."""
    bad = []
    for ex in head["extracts"]:
        for p in ex["pieces"]:
            name, rank = ex["name"], p["rank"]
            f = os.path.join(root, "out", name, f"{name}_s{ex['file_step']:08d}_r{rank:04d}.vtp")
            data = pieces[(name, rank)]
            if data is None or not os.path.exists(f) or open(f, "rb").read() != data:
                bad.append(f)
    return bad


async def receive(url, n, nranks, root, timeout=30):
    """n states from a fresh connection: (headers, mismatching files, seconds to the first)."""
    heads, bad = [], []
    t0 = time.time()
    first = None
    async with websockets.connect(url, max_size=None, open_timeout=10) as ws:
        while len(heads) < n:
            msg = await asyncio.wait_for(ws.recv(), timeout)
            if first is None:
                first = time.time() - t0
            head, pieces = split_state(msg, nranks)
            bad += same_as_files(root, head, pieces)
            heads.append(head)
    return heads, bad, first


async def dropped_after(url, payload):
    """Sends payload on a good connection; True when the server then closes it."""
    async with websockets.connect(url, max_size=None, open_timeout=10) as ws:
        await ws.send(payload)
        try:
            while True:
                await asyncio.wait_for(ws.recv(), 10)
        except websockets.exceptions.ConnectionClosed:
            return True
        except asyncio.TimeoutError:
            return False


async def status_of(url):
    """The HTTP status of a WebSocket upgrade request for url (raw socket: the reply to a
    refused upgrade may be HTTP/1.0, which the websockets client does not parse)."""
    m = re.match(r"ws://([^:/]+):(\d+)(/.*)$", url)
    s = socket.create_connection((m.group(1), int(m.group(2))), timeout=10)
    try:
        s.sendall((f"GET {m.group(3)} HTTP/1.1\r\nHost: {m.group(1)}:{m.group(2)}\r\n"
                   "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                   "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
                  .encode())
        head = b""
        while b"\r\n" not in head:
            b = s.recv(1)
            if not b:
                break
            head += b
        line = head.split(b"\r\n")[0].decode(errors="replace")
        m2 = re.match(r"HTTP/1\.[01] (\d{3})", line)
        return int(m2.group(1)) if m2 else line
    finally:
        s.close()


def http_status(url):
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def slow_client(port, token):
    """A WebSocket client that completes the upgrade and then never reads."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    s.sendall((f"GET /live?token={token} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
               "Upgrade: websocket\r\nConnection: Upgrade\r\n"
               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
              .encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    return s, head.split(b"\r\n")[0]


def garbage_tcp(port):
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    try:
        s.sendall(b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + os.urandom(500) + b"\r\n\r\n")
        while s.recv(65536):
            pass
        return True
    except (ConnectionResetError, socket.timeout):
        return True
    finally:
        s.close()


def summary_live(out):
    m = re.search(r"live \(port (\d+)\): (\d+) viewer connections, (\d+) states sent, (\d+) dropped",
                  out)
    return tuple(int(x) for x in m.groups()) if m else None


def run_case(np, async_):
    tag = f"{np} rank{'s' if np > 1 else ''}{', async' if async_ else ''}"
    with tempfile.TemporaryDirectory() as root:
        proc = start(root, np, async_)
        tok_path, port, token = wait_token(root, proc)
        mode = stat.S_IMODE(os.stat(tok_path).st_mode)
        check(mode == 0o600, f"[{tag}] the token file is mode 0600 (got {oct(mode)})")
        check(len(token) >= 32, f"[{tag}] the token has 128 bits or more ({len(token)} hex)")
        base = f"127.0.0.1:{port}"
        url = f"ws://{base}/live?token={token}"
        # no token, a wrong token: 401 for the page and for the upgrade
        check(http_status(f"http://{base}/") == 401, f"[{tag}] GET / without the token: 401")
        check(http_status(f"http://{base}/api/index?token=" + "0" * 32) == 401,
              f"[{tag}] a wrong token: 401")
        check(asyncio.run(status_of(f"ws://{base}/live")) == 401,
              f"[{tag}] WebSocket upgrade without the token: 401")
        check(asyncio.run(status_of(f"ws://{base}/live?token=" + token[:-1] + "x")) == 401,
              f"[{tag}] WebSocket upgrade with a wrong token: 401")
        check(asyncio.run(status_of(f"ws://{base}/other?token={token}")) == 404,
              f"[{tag}] WebSocket upgrade of another path: 404")
        # the listing tells the page it is live
        with urllib.request.urlopen(f"http://{base}/api/index?token={token}", timeout=10) as r:
            idx = json.loads(r.read())
        check(idx.get("live") is True, f"[{tag}] /api/index says live")

        # a viewer mid-run: the states equal the files
        time.sleep(1.0)
        heads, bad, first = asyncio.run(receive(url, 6, np, root))
        check(not bad, f"[{tag}] 6 states received mid-run, every piece equal to its file "
                       f"({len(bad)} differ: {bad[:3]})")
        check(first is not None and first < 5, f"[{tag}] the first state at once ({first:.2f} s)")
        seqs = [h["seq"] for h in heads]
        check(seqs == sorted(seqs) and len(set(seqs)) == len(seqs),
              f"[{tag}] states in order, none twice: {seqs}")
        names = {e["name"] for e in heads[-1]["extracts"]}
        check(names == {"skin", "cut"}, f"[{tag}] a state holds every extract ({sorted(names)})")
        check(all(e["step"] % 2 == 0 for h in heads for e in h["extracts"]) and
              all(e["name"] != "cut" or e["step"] % 6 == 0 for h in heads for e in h["extracts"]),
              f"[{tag}] the entries are output steps of their extracts")
        # disconnect, reconnect (several times)
        last = seqs[-1]
        for k in range(3):
            h2, bad2, _ = asyncio.run(receive(url, 2, np, root))
            check(not bad2 and h2[-1]["seq"] > last,
                  f"[{tag}] reconnection {k + 1}: newer states (seq {h2[-1]['seq']} > {last}), "
                  "equal to the files")
            last = h2[-1]["seq"]

        # a slow client that never reads, kept open to the end of the run
        slow, line = slow_client(port, token)
        check(b"101" in line, f"[{tag}] the slow client's upgrade: {line!r}")
        # max_viewers 3: the slow one plus two more; the fourth is refused with 503
        async def crowd():
            a = await websockets.connect(url, max_size=None, open_timeout=10)
            b = await websockets.connect(url, max_size=None, open_timeout=10)
            st = await status_of(url)
            await a.close()
            await b.close()
            return st
        check(asyncio.run(crowd()) == 503, f"[{tag}] one viewer more than max_viewers: 503")

        # garbage: a text message, an oversized message, raw bytes: dropped, the run goes on
        check(asyncio.run(dropped_after(url, "hello")), f"[{tag}] a client that sends text is dropped")
        check(asyncio.run(dropped_after(url, os.urandom(200000))),
              f"[{tag}] a client that sends 200 kB is dropped")
        check(garbage_tcp(port), f"[{tag}] raw garbage bytes: the connection is closed")
        h3, bad3, _ = asyncio.run(receive(url, 2, np, root))
        check(not bad3 and len(h3) == 2, f"[{tag}] after the garbage a viewer still gets states")

        out, err = proc.communicate(timeout=300)
        slow.close()
        check(proc.returncode == 0, f"[{tag}] the run completes (exit {proc.returncode}) "
                                    f"{err[-400:] if proc.returncode else ''}")
        live = summary_live(out)
        check(live is not None, f"[{tag}] the summary has the live line")
        if live:
            p, viewers, sent, dropped = live
            check(p == port, f"[{tag}] the summary names the port")
            check(viewers >= 9, f"[{tag}] viewer connections counted ({viewers})")
            check(sent >= 14, f"[{tag}] states sent counted ({sent})")
            check(dropped > 0, f"[{tag}] the slow client's states dropped ({dropped})")
        check("live view: open http://127.0.0.1:" in err and err.count("live view: open") == 1,
              f"[{tag}] the address printed once")


def port_in_use():
    """A port already taken: a warning, and the run completes without the stream."""
    with tempfile.TemporaryDirectory() as root:
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        proc = start(root, 1, False, port=port, steps=10, pace=0)
        out, err = proc.communicate(timeout=120)
        s.close()
        check(proc.returncode == 0, f"port {port} in use: the run completes (exit {proc.returncode})")
        check("output.live" in err and "run goes on" in err, "port in use: a warning says so")
        check(not os.path.exists(os.path.join(root, "out", "live.token")),
              "port in use: no token file")
        check(os.path.exists(os.path.join(root, "out", "skin.pvd")), "port in use: the files are written")


def bad_configs():
    """output.live's keys are checked like any other: file:line:col, the run does not start."""
    cases = [("live: {port: 70000}", "live.yaml:3:16: output.live.port: 70000 is out of range"),
             ("live: {queu: 4}", "output.live.queu: unknown key (did you mean 'queue'?)"),
             ("live: {queue: 0}", "output.live.queue: 0 is out of range"),
             ("live: [1, 2]", "output.live: expected a map")]
    for text, want in cases:
        with tempfile.TemporaryDirectory() as root:
            open(os.path.join(root, "live.yaml"), "w").write(f"output:\n  dir: out\n  {text}\n")
            r = subprocess.run([SOLVER, "--problem", "box", "--elements", "1000", "--steps", "2",
                                "--config", "live.yaml", "--out", "out"], cwd=root, env=ENV,
                               capture_output=True, text=True, timeout=120)
            check(want in r.stderr, f"config `{text}`: {want!r} "
                                    f"({r.stderr.strip().splitlines()[-1:] if want not in r.stderr else 'ok'})")


EDIT_CONFIG = """output:
  dir: out
  every: 2
  live: {port: 0, queue: 2, max_viewers: 3, edit: true}
extracts:
  skin:
    type: surface
    fields: [pressure]
"""
EDIT_CUT = """  cut2:
    type: cutplane
    every: 2
    point: [0.5, 0.5, 0.5]
    normal: [0, 0, 1]
    fields: [pressure]
"""


async def config_reply(ws, timeout=30):
    """The next config reply on ws ({ok, step, message}); states before it are skipped, and
    the extracts named by the last state seen are returned too."""
    names = set()
    while True:
        msg = await asyncio.wait_for(ws.recv(), timeout)
        n = struct.unpack_from("<I", msg, 0)[0]
        head = json.loads(msg[4:4 + n].decode())
        if "config" in head:
            return head["config"], names
        names = {x["name"] for x in head["extracts"]}


def edit_case(np):
    """output.live.edit: a page sends a config over the WebSocket; a bad one is refused with
    <viewer>:line:col and changes nothing, a good one adds an extract from the next step, and
    GET /api/config gives the config in force; anything but "config\n..." drops the client."""
    tag = f"edit, {np} rank{'s' if np > 1 else ''}"
    with tempfile.TemporaryDirectory() as root:
        with open(os.path.join(root, "live.yaml"), "w") as f:
            f.write(EDIT_CONFIG)
        cmd = [SOLVER, "--problem", "box", "--elements", "20000", "--steps", "400", "--pace",
               "0.03", "--config", "live.yaml", "--out", "out", "--progress", "1000000"]
        if np > 1:
            cmd = ["mpirun", "--oversubscribe", "-np", str(np)] + cmd
        proc = subprocess.Popen(cmd, cwd=root, env=ENV, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            _, port, token = wait_token(root, proc)
            base = f"http://127.0.0.1:{port}"
            url = f"ws://127.0.0.1:{port}/live?token={token}"
            with urllib.request.urlopen(f"{base}/api/config?token={token}", timeout=10) as r:
                check(r.read().decode() == EDIT_CONFIG, f"{tag}: GET /api/config is the config file")
            check(http_status(f"{base}/api/config") == 401, f"{tag}: /api/config without the token: 401")

            async def edits():
                async with websockets.connect(url, max_size=None, open_timeout=10) as ws:
                    bad = EDIT_CONFIG + EDIT_CUT.replace("type: cutplane", "type: cutplan")
                    await ws.send(b"config\n" + bad.encode())
                    r1, _ = await config_reply(ws)
                    while True:  # the next state: what the refused config left
                        msg = await asyncio.wait_for(ws.recv(), 30)
                        n = struct.unpack_from("<I", msg, 0)[0]
                        head = json.loads(msg[4:4 + n].decode())
                        if "extracts" in head:
                            names1 = {x["name"] for x in head["extracts"]}
                            break
                    good = EDIT_CONFIG + EDIT_CUT
                    await ws.send(b"config\n" + good.encode())
                    r2, _ = await config_reply(ws)
                    # states after the change name the new extract
                    names2 = set()
                    for _ in range(40):
                        msg = await asyncio.wait_for(ws.recv(), 30)
                        n = struct.unpack_from("<I", msg, 0)[0]
                        names2 = {x["name"] for x in json.loads(msg[4:4 + n].decode())["extracts"]}
                        if "cut2" in names2:
                            break
                    return r1, names1, r2, names2
            r1, names1, r2, names2 = asyncio.run(edits())
            check(not r1["ok"] and "<viewer>:" in r1["message"] and "cutplan" in r1["message"],
                  f"{tag}: a bad config is refused with its place ({r1['message'][:90]!r})")
            check(names1 == {"skin"}, f"{tag}: the refused config changed nothing ({sorted(names1)})")
            check(r2["ok"], f"{tag}: a good config is taken ({r2['message']!r})")
            check("cut2" in names2, f"{tag}: the new extract arrives live ({sorted(names2)})")
            with urllib.request.urlopen(f"{base}/api/config?token={token}", timeout=10) as r:
                check("cut2:" in r.read().decode(), f"{tag}: GET /api/config is the config in force")
            check(asyncio.run(dropped_after(url, b"hello")), f"{tag}: a message that is not a config drops the client")
            out, err = proc.communicate(timeout=300)
            check(proc.returncode == 0, f"{tag}: the run completes (exit {proc.returncode})")
            pvd = os.path.join(root, "out", "cut2.pvd")
            steps = [int(m) for m in re.findall(r'timestep="[^"]*" group="" part="0" file="cut2/cut2_s(\d+)', open(pvd).read())] if os.path.exists(pvd) else []
            check(bool(steps) and steps[0] >= r2["step"] and all(b - a == 2 for a, b in zip(steps, steps[1:])),
                  f"{tag}: cut2's series starts at the step the config was taken ({r2['step']}) "
                  f"and goes on every 2 steps ({steps[:3]}...)")
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


bad_configs()
run_case(1, False)
run_case(2, True)
port_in_use()
edit_case(1)
edit_case(2)
print(f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)
