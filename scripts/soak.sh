#!/usr/bin/env bash
# Soak (issue 7, item 5): the mock solver's impact problem with every extract
# type and a scene, at 1 and 2 ranks, for many steps.  While it runs, the
# resident memory (VmRSS of /proc/PID/status, every rank) and the open file
# descriptors (/proc/PID/fd) are sampled at every step the solver prints.
# Passes when, after step 100, RSS grows by less than 1 MB on every rank and
# the descriptor count never changes.
#
#   scripts/soak.sh [--steps N] [--ranks "1 2"] [--elements N] [--mock PATH] [--valgrind N]
#
# Defaults: 10000 steps at 1 and 2 ranks with build-soak/mock_solver/mock_solver
# (configure it without sanitizers: meson setup build-soak; ninja -C build-soak).
# --valgrind N: also N steps at 1 rank under valgrind memcheck (leaks of the
# library and errors must be zero; Open MPI's and OSMesa's own are suppressed
# by tests/valgrind.supp, valgrind's defaults and Open MPI's file when
# installed); the report is kept as BUILD/soak_valgrind.log.
# The CI version: scripts/soak.sh --steps 500 --elements 2000.
# Valgrind 3.19 stops with SIGILL in the static initialiser of libhwy (pulled
# in by libavcodec -> libjxl: an rdtscp instruction it does not decode), so
# the valgrind run needs a build without the video recorder:
#   meson setup build-soak -Dvideo=disabled -Dtests=disabled; ninja -C build-soak
#   scripts/soak.sh --steps 0 --ranks "" --valgrind 1000
set -u
cd "$(dirname "$0")/.."
steps=10000
ranks="1 2"
elements=3000
mock=build-soak/mock_solver/mock_solver
vg=0
while [ $# -gt 0 ]; do
  case "$1" in
    --steps) steps=$2; shift 2 ;;
    --ranks) ranks=$2; shift 2 ;;
    --elements) elements=$2; shift 2 ;;
    --mock) mock=$2; shift 2 ;;
    --valgrind) vg=$2; shift 2 ;;
    *) echo "unknown option $1"; exit 2 ;;
  esac
done
[ -x "$mock" ] || { echo "no mock solver at $mock"; exit 2; }
base=$( [ -d /dev/shm ] && echo /dev/shm || echo /tmp )
work=$(mktemp -d "$base/soak_XXXXXX")
trap 'rm -rf "$work"' EXIT
cat > "$work/soak.yaml" <<'EOF'
output: {dir: out, every: 10, compress: true, threads: 1}
extracts:
  skin: {type: surface, fields: [displacement, velocity, plastic_strain]}
  iso: {type: isosurface, field: velocity_magnitude, values: [0.5]}
  cut: {type: cutplane, point: [0, 0, 0], normal: [0, 1, 0], fields: [velocity]}
  thr: {type: threshold, field: plastic_strain, range: [0.05, 10]}
  edges: {type: edges}
  plate: {type: reference, block: [2]}
  grid: {type: vector_grid, vector: velocity,
         box: {min: [-0.9, -0.9, -0.15], max: [0.9, 0.9, 0.5]}, dims: [6, 6, 4]}
  trace:
    type: particles
    seeds: {line: {from: [-0.2, 0, 0.3], to: [0.2, 0, 0.3], count: 5}}
    release_every: 0.5
    releases: 4
    max_points: 200
  stream:
    type: particles
    mode: streamlines
    seeds: {points: [[0, 0.1, 0.3], [0.1, 0, 0.4]]}
    step: 0.01
    max_steps: 50
  probe: {type: probes, fields: [velocity], points: [[0, 0, -0.1]], every: 10}
scenes:
  view:
    extracts: [skin, cut]
    color_by: {field: plastic_strain}
    image: {width: 160, height: 120}
    every: 10
    recorder: {type: png, path: 'frames/view_%05d.png'}
EOF
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
rc=0
for np in $ranks; do
  cmd=(stdbuf -oL "$mock" --problem impact --elements "$elements" --steps "$steps"
       --config "$work/soak.yaml" --out "$work/out_np$np" --verbose 0 --progress 10)
  [ "$np" -gt 1 ] && cmd=(mpirun --oversubscribe -np "$np" "${cmd[@]}")
  /usr/bin/python3 - "$np" "$steps" "${cmd[@]}" <<'PY' || rc=1
import os, re, subprocess, sys, time
np_, steps, cmd = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
mock = os.path.basename([c for c in cmd if c.endswith("mock_solver")][0])
p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, start_new_session=True)

def ranks():
    """PIDs of the mock solver's processes (the rank processes)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open("/proc/%s/cmdline" % d, "rb") as f:
                argv = f.read().split(b"\0")
            if os.path.basename(argv[0].decode()) == mock and os.getsid(int(d)) == p.pid:
                out.append(int(d))
        except (OSError, IndexError):
            pass
    return sorted(out)

def sample(pid):
    """(VmRSS kB, {fd: target}) of one process."""
    with open("/proc/%d/status" % pid) as f:
        rss = int(re.search(r"VmRSS:\s+(\d+)", f.read()).group(1))
    d = "/proc/%d/fd" % pid
    tg = {}
    for n in os.listdir(d):
        try:
            tg[int(n)] = os.readlink(os.path.join(d, n))
        except OSError:
            pass
    return rss, tg

# The samples are taken while the solver runs on, so the library may be in
# the middle of writing a file at that moment: its temporary (NAME.tmp.PID,
# open from creation to rename) or the directory it fsyncs after the rename
# is then open.  Those are counted apart ("writes in progress"); every other
# descriptor must stay the same, number and target, from step 100 to the end.
TMP = re.compile(r"\.tmp\.\d+$")
outdir = cmd[cmd.index("--out") + 1]

def transient(t):
    return bool(TMP.search(t)) or (t.startswith(outdir) and os.path.isdir(t))
base, peak, last, steady, inflight, changes, first = {}, {}, {}, {}, {}, {}, {}
pids = []
t0 = time.time()
for line in p.stdout:
    m = re.match(r"step\s+(\d+)", line)
    if not m:
        continue
    s = int(m.group(1))
    if s + 1 >= steps:
        continue  # printed after the last step: the solver is closing its outputs
    if len(pids) < np_:
        pids = ranks()
    for r, pid in enumerate(pids):
        try:
            rss, tg = sample(pid)
        except OSError:
            continue
        keep = {n: t for n, t in tg.items() if not transient(t)}
        ntmp = len(tg) - len(keep)
        last[r] = (s, rss, len(keep))
        if s < 100:
            continue
        if r not in base:
            base[r], first[r] = (s, rss), (s, keep)
        peak[r] = max(peak.get(r, 0), rss)
        steady.setdefault(r, set()).add(len(keep))
        inflight[r] = max(inflight.get(r, 0), ntmp)
        f0 = first[r][1]
        for n in set(keep) | set(f0):
            if keep.get(n) != f0.get(n):
                changes.setdefault(r, []).append((s, n, f0.get(n), keep.get(n)))
p.wait()
ok = p.returncode == 0
print("soak: %d rank(s), %d steps, %.0f s, exit %d" % (np_, steps, time.time() - t0, p.returncode))
for r in sorted(base):
    growth = peak[r] - base[r][1]
    print("  rank %d: RSS at step %d %d kB, peak after %d kB, growth %d kB; at step %d %d kB" %
          (r, base[r][0], base[r][1], peak[r], growth, last[r][0], last[r][1]))
    print("    open fds (writes in progress excluded) %s over %d samples; at most %d write(s) in "
          "progress at a sample" % (sorted(steady[r]), len(range(base[r][0], last[r][0] + 1, 10)),
                                    inflight[r]))
    print("    descriptors at step %d: %s" % (first[r][0],
          ", ".join("%d=%s" % kv for kv in sorted(first[r][1].items()))))
    for (st, n, a, b) in changes.get(r, [])[:20]:
        print("    changed at step %d: fd %d %s -> %s" % (st, n, a, b))
    if growth >= 1024 or len(steady[r]) != 1 or changes.get(r):
        ok = False
if len(base) != np_:
    print("  only %d of %d ranks sampled after step 100" % (len(base), np_))
    ok = False
print("  %s" % ("PASS" if ok else "FAIL"))
sys.exit(0 if ok else 1)
PY
done
if [ "$vg" -gt 0 ]; then
  supp=(--suppressions=tests/valgrind.supp)
  for f in /usr/share/openmpi/openmpi-valgrind.supp /usr/lib/x86_64-linux-gnu/openmpi/share/openmpi/openmpi-valgrind.supp; do
    [ -f "$f" ] && supp+=(--suppressions="$f")
  done
  log="$work/valgrind.log"
  valgrind --tool=memcheck --leak-check=full --errors-for-leak-kinds=definite \
    --error-exitcode=99 "${supp[@]}" --log-file="$log" \
    "$mock" --problem impact --elements "$elements" --steps "$vg" --config "$work/soak.yaml" \
    --out "$work/out_vg" --quiet --verbose 0 > /dev/null
  vrc=$?
  echo "valgrind memcheck, $vg steps at 1 rank: exit $vrc"
  grep -E "ERROR SUMMARY|definitely lost|indirectly lost|possibly lost|still reachable" "$log" | sed 's/^==[0-9]*==/ /'
  # Errors whose stack passes through the library are ours.
  ours=$(grep -c -E "ins_|insitu" "$log" || true)
  echo "  stack lines naming the library in the report: $ours"
  # Keep the report next to the build (the work directory is removed).
  cp "$log" "$(dirname "$mock")/../soak_valgrind.log" 2>/dev/null &&
    echo "  report: $(dirname "$mock")/../soak_valgrind.log"
  [ $vrc -ne 0 ] && rc=1
fi
exit $rc
