// Speed of insitu-view's page in Debian's headless chromium (software WebGL: SwiftShader),
// on box databases written by the mock solver at 2 ranks (a flat NX x NY x 1 hex block, its
// surface quads drawn as two triangles each):
//  - time to first picture: page opened -> every piece fetched, read, built and drawn once
//    (gl.readPixels forces the frame to finish), for 1e5, 1e6, 1e7 triangles;
//  - orbit frames per second of a 1e6-triangle state (camera turned 3 degrees, frame drawn and
//    finished, 40 times), solid and coloured by a point field: the full geometry (what is drawn
//    when the mouse stops) and the coarse one drawn while the mouse moves it (LOD_TRIS);
//  - states per second stepping through a 20-state 1e5-triangle database coloured by a point
//    field, each state fetched, read, built, coloured and drawn (the page prefetches the next).
//
//   node bench/viewer_bench.mjs INSITU_VIEW MOCK_SOLVER [--sizes 1e5,1e6,1e7] [--keep DIR]
// (bench/viewer_bench.sh builds a release tree and runs this.)  Prints a table and one JSON
// line per measurement.
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import { existsSync, mkdirSync, mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve, dirname } from 'node:path';

const args = process.argv.slice(2);
const [VIEW, SOLVER] = args;
const opt = (name, def) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : def; };
const sizes = opt('--sizes', '1e5,1e6,1e7').split(',').map(Number);
const keep = opt('--keep', null);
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

function serve(dir) {
  const p = spawn(VIEW, [dir, '--port', '0'], { stdio: ['ignore', 'pipe', 'inherit'] });
  return new Promise((res, rej) => {
    let out = '';
    p.stdout.on('data', (b) => { out += b; const m = out.match(/http:\/\/127\.0\.0\.1:\d+\/\?token=[\w-]+/); if (m) res({ p, url: m[0] }); });
    p.on('exit', (c) => rej(new Error(`insitu-view exited ${c}`)));
  });
}

const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium', headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader', '--use-angle=swiftshader'],
});
const results = [];
function report(r) { results.push(r); console.log(JSON.stringify(r)); }

async function openPage(dir) {
  const s = await serve(dir);
  const ctx = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await ctx.newPage();
  const t0 = Date.now();
  await page.goto(s.url);
  await page.evaluate(() => window.insituView.ready);
  const st = await page.evaluate(async () => { const x = await window.insituView.idle(); window.insituView.renderSync(); return x; });
  const ms = Date.now() - t0;
  return { s, ctx, page, ms, st };
}

try {
  for (const tris of sizes) {
    const dir = database(tris, 1);
    const o = await openPage(dir);
    const tm = await o.page.evaluate(() => window.insituView.timings());
    report({ bench: 'viewer_first_picture', triangles: o.st.triangles, ms: o.ms, worker_fetch_ms: Math.round(tm.wFetch), worker_read_ms: Math.round(tm.wParse), worker_group_ms: Math.round(tm.wGroup), draw_ms: Math.round(tm.render) });
    if (tris === 1e6) {
      for (const field of ['', 'p:pressure']) {
        if (field) { await o.page.selectOption('#field', field); await o.page.evaluate(() => window.insituView.idle()); }
        const fps = await o.page.evaluate(async () => {
          const v = window.insituView;
          v.renderSync();
          const t0 = performance.now();
          for (let i = 0; i < 40; i++) { v.orbit(3); v.renderSync(); }
          return 40 / ((performance.now() - t0) / 1000);
        });
        report({ bench: 'viewer_orbit_fps', triangles: o.st.triangles, colour: field || 'material', fps: +fps.toFixed(2) });
        // as the browser shows them: a frame per animation frame, not waited for (pipelined)
        const rafFps = await o.page.evaluate(() => new Promise((res) => {
          const v = window.insituView;
          let n = 0;
          const t0 = performance.now();
          const tick = () => {
            v.orbit(3); v.renderNow(); n++;
            if (performance.now() - t0 < 5000) requestAnimationFrame(tick);
            else { v.renderSync(); res(n / ((performance.now() - t0) / 1000)); }
          };
          requestAnimationFrame(tick);
        }));
        report({ bench: 'viewer_orbit_fps_raf', triangles: o.st.triangles, colour: field || 'material', fps: +rafFps.toFixed(2) });
        // the same while the mouse moves the camera: the coarse geometry at half resolution
        const lod = await o.page.evaluate(async () => {
          const v = window.insituView;
          const tris = v.setLod(true);
          v.renderSync();
          const t0 = performance.now();
          for (let i = 0; i < 40; i++) { v.orbit(3); v.renderSync(); }
          const fps = 40 / ((performance.now() - t0) / 1000);
          v.setLod(false);
          return { tris, fps };
        });
        report({ bench: 'viewer_orbit_fps_moving', triangles: o.st.triangles, drawn: lod.tris, colour: field || 'material', fps: +lod.fps.toFixed(2) });
      }
    }
    await o.ctx.close();
    o.s.p.kill('SIGTERM');
  }
  // stepping through 20 states of 1e5 triangles, coloured by pressure
  const dir = database(1e5, 20);
  const o = await openPage(dir);
  await o.page.selectOption('#field', 'p:pressure');
  await o.page.evaluate(() => window.insituView.idle());
  const sps = await o.page.evaluate(async () => {
    const v = window.insituView;
    const n = v.state().times;
    const t0 = performance.now();
    for (let i = 1; i < n; i++) { await v.showTime(i); v.renderSync(); }
    const t1 = performance.now();
    // as the browser shows them: each state drawn at the next animation frame (pipelined)
    for (let i = 0; i < n; i++) { await v.showTime((n - 1 + i) % n); await new Promise((r) => requestAnimationFrame(() => r())); }
    v.renderSync();
    return { states: n - 1, perSecond: (n - 1) / ((t1 - t0) / 1000), rafPerSecond: n / ((performance.now() - t1) / 1000) };
  });
  report({ bench: 'viewer_states_per_second', triangles: o.st.triangles, states: sps.states, per_second: +sps.perSecond.toFixed(2) });
  report({ bench: 'viewer_states_per_second_raf', triangles: o.st.triangles, states: sps.states + 1, per_second: +sps.rafPerSecond.toFixed(2) });
  await o.ctx.close();
  o.s.p.kill('SIGTERM');
} finally {
  await browser.close();
  if (!keep) rmSync(work, { recursive: true, force: true });
}
console.log('\nbenchmark                          triangles      value');
for (const r of results) {
  const v = r.ms !== undefined ? `${(r.ms / 1000).toFixed(2)} s to first picture`
    : r.bench === 'viewer_states_per_second_raf' ? `${r.per_second} states/s (${r.states} states, each drawn at the next animation frame, pipelined)`
    : r.fps !== undefined ? `${r.fps} frames/s orbiting (${r.colour}${r.drawn ? `, moving: ${r.drawn} triangles drawn at half resolution` : ''}${r.bench.endsWith('_raf') ? ', one per animation frame, pipelined' : ''})` : `${r.per_second} states/s (${r.states} states)`;
  console.log(`${r.bench.padEnd(34)} ${String(r.triangles).padStart(9)}      ${v}`);
}
