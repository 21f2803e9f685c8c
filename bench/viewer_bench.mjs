// Speed of insitu-view's page in Debian's headless chromium (software WebGL: SwiftShader, through
// ANGLE's Vulkan back end, software compositing), on box databases written by the mock solver
// at 2 ranks (a flat NX x NY x 1 hex block, its surface quads drawn as two triangles each):
//  - time to first picture: page opened -> every piece fetched, read, built and drawn once,
//    the frame finished (gl.readPixels), for 1e5, 1e6, 1e7 triangles; with the page's own
//    marks (listing read, first piece built, state complete) and the workers' stage times;
//  - orbit frames per second of a 1e6-triangle state, in material colours and coloured by a
//    point field: the camera turned 3 degrees a frame, each frame drawn at an animation frame
//    (composited into the page) and finished before the next (`finished`), and one frame per
//    animation frame without waiting (`raf`); with the full geometry (what is drawn when the mouse stops) and with the
//    coarse one drawn while the mouse moves the camera (vertex clustering to about LOD_TRIS
//    triangles, at half resolution);
//  - states per second stepping through a 20-state 1e5-triangle database coloured by a point
//    field, every triangle of every state drawn: each state shown, drawn at an animation
//    frame and its frame finished, twice through the states (`finished`), and the page's own play button at 60/s, each state drawn at an animation
//    frame before the next is shown (`play`); both with the geometry shared between states
//    (the box does not move: only the colours change) and with it read and uploaded whole for
//    every state (&share=0, as for a mesh that moves).
// With each frame figure, the CPU time the browser's GPU process (SwiftShader) spent per
// frame (from /proc: what a loaded machine does not change much, unlike the wall clock).
//
//   node bench/viewer_bench.mjs INSITU_VIEW MOCK_SOLVER [--sizes 1e5,1e6,1e7] [--keep DIR]
//        [--only first,orbit,step] [--pages NAME=DIR,NAME=DIR] [--repeat N]
// (bench/viewer_bench.sh builds a release tree and runs this.)  Prints a table and one JSON
// line per measurement.  --only: the measurements to make (default all; orbit needs 1e6 in
// --sizes); --pages: the pages to compare (each a directory of index.html, app.js, ...,
// served with insitu-view --assets), measured in turn, --repeat times each, alternated, so
// that an A/B comparison sees the same load; default: the page beside INSITU_VIEW.
// With the frame figures, the CPU time per frame of chromium's processes by kind (gpu:
// SwiftShader and the display compositor; renderer: the page and its workers; browser;
// utility: the network service) and of the server.
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, readdirSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve, dirname } from 'node:path';

const args = process.argv.slice(2);
const [VIEW, SOLVER] = args;
const opt = (name, def) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : def; };
const sizes = opt('--sizes', '1e5,1e6,1e7').split(',').map(Number);
const keep = opt('--keep', null);
const only = new Set(opt('--only', 'first,orbit,step').split(','));
const repeat = Math.max(1, +opt('--repeat', '1'));
const pages = opt('--pages', '') ? opt('--pages').split(',').map((x) => { const k = x.indexOf('='); return { name: x.slice(0, k), dir: resolve(x.slice(k + 1)) }; }) : [{ name: 'page', dir: null }];
const require = createRequire(resolve(process.env.INS_VIEWER_NPM || join(dirname(VIEW), 'npm'), 'node_modules') + '/');
const { chromium } = require('playwright-core');

const work = keep || mkdtempSync(join(tmpdir(), 'viewer_bench_'));
mkdirSync(work, { recursive: true });
const cfg = join(work, 'box.yaml');
writeFileSync(cfg, 'output: {dir: out, every: 1, compress: true}\nextracts:\n  skin: {type: surface, fields: [pressure, velocity]}\n');
const env = { ...process.env, OMPI_ALLOW_RUN_AS_ROOT: '1', OMPI_ALLOW_RUN_AS_ROOT_CONFIRM: '1' };

// A flat n x n x 1 block has 2 n^2 + 4 n surface quads, 4 n^2 + 8 n triangles.
function database(tris, steps) {
  const n = Math.round((-8 + Math.sqrt(64 + 16 * tris)) / 8);
  const dir = join(work, `box_${tris.toExponential(0)}_${steps}`);
  if (!existsSync(join(dir, 'skin.pvd'))) {
    const t0 = Date.now();
    const r = spawnSync('mpirun', ['--oversubscribe', '-np', '2', SOLVER, '--quiet', '--problem', 'box', '--dims', `${n},${n},1`,
      '--steps', String(steps), '--config', cfg, '--out', dir], { env, stdio: ['ignore', 'ignore', 'inherit'] });
    if (r.status !== 0) throw new Error(`mock_solver: exit ${r.status}`);
    console.error(`# wrote ${dir} (${n}x${n}x1, ${steps} steps) in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
  }
  return dir;
}

let server = null; // the insitu-view process serving the page measured
function serve(dir, assets) {
  const p = spawn(VIEW, [dir, '--port', '0', ...(assets ? ['--assets', assets] : [])], { stdio: ['ignore', 'pipe', 'inherit'] });
  server = p.pid;
  return new Promise((res, rej) => {
    let out = '';
    p.stdout.on('data', (b) => { out += b; const m = out.match(/http:\/\/127\.0\.0\.1:\d+\/\?token=[\w-]+/); if (m) res({ p, url: m[0] }); });
    p.on('exit', (c) => rej(new Error(`insitu-view exited ${c}`)));
  });
}

// CPU milliseconds used so far by this node process's chromium processes, by kind (the
// --type= of their command line: gpu-process, renderer, utility, ...; browser without one),
// and by the server (Linux /proc, clock ticks of USER_HZ 100).
function cpuMs() {
  const t = { gpu: 0, renderer: 0, browser: 0, utility: 0, server: 0 };
  const stat = (p) => { const st = readFileSync(`/proc/${p}/stat`, 'latin1'); return st.slice(st.lastIndexOf(')') + 2).split(' '); };
  for (const p of readdirSync('/proc')) {
    if (!/^\d+$/.test(p)) continue;
    try {
      const f = stat(p);
      const ms = (+f[11] + +f[12]) * 10;
      if (+p === server) { t.server += ms; continue; }
      let q = +f[1], mine = false; // a descendant of this node process?
      for (let k = 0; k < 8 && q > 1; k++) {
        if (q === process.pid) { mine = true; break; }
        q = +stat(q)[1];
      }
      if (!mine) continue;
      const cmd = readFileSync(`/proc/${p}/cmdline`, 'latin1');
      if (!cmd.includes('chrom')) continue;
      const m = cmd.match(/--type=([\w-]+)/);
      const kind = !m ? 'browser' : m[1] === 'gpu-process' ? 'gpu' : m[1] === 'renderer' ? 'renderer' : m[1] === 'utility' ? 'utility' : 'browser';
      t[kind] += ms;
    } catch { /* gone */ }
  }
  return t;
}
// runs f() (which returns the number of frames it drew) and adds the CPU ms per frame of the
// GPU process (gpu_cpu_ms_per_frame) and of every kind of process (cpu_ms_per_frame)
async function perFrame(f) {
  const c0 = cpuMs();
  const r = await f();
  const c1 = cpuMs();
  r.gpu_cpu_ms_per_frame = r.frames ? Math.round((c1.gpu - c0.gpu) / r.frames) : null;
  r.cpu_ms_per_frame = {};
  for (const k of Object.keys(c0)) r.cpu_ms_per_frame[k] = r.frames ? Math.round((c1[k] - c0[k]) / r.frames) : null;
  return r;
}

const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium', headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader', '--use-angle=swiftshader'],
});
const results = [];
function report(r) { results.push(r); console.log(JSON.stringify(r)); }

async function openPage(dir, query = '', assets = null) {
  const s = await serve(dir, assets);
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await ctx.newPage();
  const t0 = Date.now();
  await page.goto(s.url + query);
  await page.evaluate(() => window.insituView.ready);
  const st = await page.evaluate(async () => { await window.insituView.drawn(); return window.insituView.stats(); });
  const ms = Date.now() - t0;
  return { s, ctx, page, ms, st };
}
async function closePage(o) { await o.ctx.close(); o.s.p.kill('SIGTERM'); }

// orbit: 20 frames, each drawn at an animation frame (so shown on the page, as when the mouse
// moves the camera) and finished before the next; or as many as the animation frames give in
// 5 s without waiting
const orbitFinished = (page) => perFrame(() => page.evaluate(async () => {
  const v = window.insituView;
  // the frames issued so far finished: a pixel of the view's WebGL context read back
  const gl = document.querySelector('#view3d canvas').getContext('webgl2');
  const finish = () => gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
  await v.drawn();
  const t0 = performance.now();
  for (let i = 0; i < 20; i++) { v.orbit(3); await v.nextFrame(); finish(); }
  return { frames: 20, fps: 20 / ((performance.now() - t0) / 1000) };
}));
const orbitRaf = (page) => perFrame(() => page.evaluate(() => new Promise((res) => {
  const v = window.insituView;
  let n = 0;
  const t0 = performance.now();
  const tick = () => {
    v.orbit(3); v.renderNow(); n++;
    if (performance.now() - t0 < 5000) requestAnimationFrame(tick);
    else { v.renderSync(); res({ frames: n, fps: n / ((performance.now() - t0) / 1000) }); }
  };
  requestAnimationFrame(tick);
})));

const tag = (pg) => (pages.length > 1 ? { page: pg.name } : {});
const cpuOf = (r) => ({ gpu_cpu_ms_per_frame: r.gpu_cpu_ms_per_frame, cpu_ms_per_frame: r.cpu_ms_per_frame });
try {
  for (const tris of sizes) {
    if (!only.has('first') && !(only.has('orbit') && tris === 1e6)) continue;
    const dir = database(tris, 1);
    for (let rep = 0; rep < repeat; rep++) for (const pg of pages) {
      const o = await openPage(dir, '', pg.dir);
      const tm = await o.page.evaluate(() => window.insituView.timings());
      const nav = await o.page.evaluate(() => performance.getEntriesByType('navigation')[0].startTime);
      const at = (x) => (x === undefined ? null : Math.round(x - nav));
      if (only.has('first')) report({ bench: 'viewer_first_picture', ...tag(pg), triangles: o.st.triangles, ms: o.ms, listing_at_ms: at(tm.indexAt), first_piece_at_ms: at(tm.pieceAt), state_at_ms: at(tm.state0At), worker_fetch_ms: Math.round(tm.wFetch), worker_read_ms: Math.round(tm.wParse), worker_group_ms: Math.round(tm.wGroup) });
      if (tris === 1e6 && only.has('orbit')) {
        for (const field of ['', 'p:pressure']) {
          if (field) { await o.page.selectOption('#field', field); await o.page.evaluate(() => window.insituView.drawn()); }
          const colour = field || 'material';
          for (const [how, f] of [['finished', orbitFinished], ['raf', orbitRaf]]) {
            const r = await f(o.page);
            report({ bench: 'viewer_orbit_fps', ...tag(pg), triangles: o.st.triangles, drawn: o.st.triangles, colour, how, fps: +r.fps.toFixed(2), ...cpuOf(r) });
          }
          // the same while the mouse moves the camera: the coarse geometry at half resolution
          const drawn = await o.page.evaluate(async () => { const n = window.insituView.setLod(true); await window.insituView.drawn(); return n; });
          for (const [how, f] of [['finished', orbitFinished], ['raf', orbitRaf]]) {
            const r = await f(o.page);
            report({ bench: 'viewer_orbit_fps_moving', ...tag(pg), triangles: o.st.triangles, drawn, colour, how, fps: +r.fps.toFixed(2), ...cpuOf(r) });
          }
          await o.page.evaluate(() => window.insituView.setLod(false));
        }
      }
      await closePage(o);
    }
  }
  // stepping through 20 states of 1e5 triangles, coloured by pressure: shared geometry (the
  // box does not move) and, with &share=0, every piece read and uploaded whole
  if (only.has('step')) {
    const dir = database(1e5, 20);
    for (let rep = 0; rep < repeat; rep++) for (const query of ['', '&share=0']) for (const pg of pages) {
      const o = await openPage(dir, query, pg.dir);
      await o.page.selectOption('#field', 'p:pressure');
      await o.page.evaluate(() => window.insituView.drawn());
      const geometry = query ? 'read whole every state' : 'shared';
      // each state shown (its pieces read, as the slider or the play button would: the reads
      // ahead go on meanwhile), drawn at an animation frame (so shown on the page) and the
      // frame finished (a pixel read back) before the next is shown; twice through the
      // states (the first pass reads ahead from the start)
      const fin = await perFrame(() => o.page.evaluate(async () => {
        const v = window.insituView;
        const gl = document.querySelector('#view3d canvas').getContext('webgl2');
        const finish = () => gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
        const n = v.state().times;
        const t0 = performance.now();
        for (let i = 1; i < 2 * n; i++) { await v.showTime(i % n); await v.nextFrame(); finish(); }
        return { frames: 2 * n - 1, perSecond: (2 * n - 1) / ((performance.now() - t0) / 1000) };
      }));
      report({ bench: 'viewer_states_per_second', ...tag(pg), triangles: o.st.triangles, geometry, how: 'finished', states: fin.frames, per_second: +fin.perSecond.toFixed(2), ...cpuOf(fin) });
      // the play button at 60/s for 8 s (from state 1: the states ahead are not read yet)
      await o.page.evaluate(async () => { await window.insituView.showTime(0); await window.insituView.drawn(); });
      const play = await perFrame(() => o.page.evaluate(async () => {
        const v = window.insituView;
        const a = v.state();
        const t0 = performance.now();
        v.play(true, 60);
        await new Promise((r) => setTimeout(r, 8000));
        v.play(false);
        const b = v.state();
        const dt = (performance.now() - t0) / 1000;
        await v.drawn();
        return { frames: b.drawnStates - a.drawnStates, allFrames: b.frames - a.frames, states: b.drawnStates - a.drawnStates, perSecond: (b.drawnStates - a.drawnStates) / dt };
      }));
      report({ bench: 'viewer_states_per_second', ...tag(pg), triangles: o.st.triangles, geometry, how: 'play', states: play.states, frames: play.allFrames, per_second: +play.perSecond.toFixed(2), ...cpuOf(play) });
      await closePage(o);
    }
  }
} finally {
  await browser.close();
  if (!keep) rmSync(work, { recursive: true, force: true });
}
console.log('\nbenchmark                    triangles  value');
for (const r of results) {
  const c = r.cpu_ms_per_frame;
  const cpu = c ? `; CPU a frame: GPU process ${c.gpu}, renderer ${c.renderer}, browser ${c.browser}, network ${c.utility}, server ${c.server} ms` : '';
  const how = r.how === 'raf' ? 'one per animation frame' : r.how === 'play' ? 'play button, each drawn at an animation frame' : 'each frame finished';
  const v = r.bench === 'viewer_first_picture'
    ? `${(r.ms / 1000).toFixed(2)} s to first picture (listing ${r.listing_at_ms} ms, first piece ${r.first_piece_at_ms} ms, state ${r.state_at_ms} ms after navigation; workers: fetch ${r.worker_fetch_ms}, read ${r.worker_read_ms}, group ${r.worker_group_ms} ms summed)`
    : r.bench === 'viewer_states_per_second'
      ? `${r.per_second} states/s (${r.states} states, geometry ${r.geometry}, ${how}${cpu})`
      : `${r.fps} frames/s orbiting (${r.colour}, ${r.bench.endsWith('moving') ? `moving: ${r.drawn} triangles at half resolution` : 'full geometry'}, ${how}${cpu})`;
  console.log(`${r.bench.padEnd(28)} ${String(r.triangles).padStart(9)}  ${r.page ? r.page + ': ' : ''}${v}`);
}
