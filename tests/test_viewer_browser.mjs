// insitu-view's page in a real browser: Debian's chromium, headless, driven by playwright-core,
// against insitu-view serving databases written by the mock solver at 2 ranks (flow: five
// extracts; impact: four materials).  What the page draws is checked against the files, read here by a reader of its own
// (node:zlib), not the page's:
//  - every extract listed; the cells drawn equal the files' (verts + lines + polys) per extract;
//  - hiding an extract, a material or a rank removes exactly its cells (counted in the files);
//  - choosing a colour field changes the pixels; the range per step and over all steps equal
//    the field's min/max in the files; the time slider changes the state (cells of that step,
//    pixels, label); pieces of a mesh that does not move share their geometry; as many
//    geometries on the GPU after two passes through the states as after one; play advances
//    and draws every state; the screenshot button gives a PNG;
//  - back faces left out only where that changes nothing: for the closed outer skin (flow,
//    impact), not for the open cut plane and isosurfaces, nor with a rank or a material
//    hidden or the camera inside; the pixels the same as with both sides drawn;
//  - no token: 401; `..`: 403/404.
// Screenshots: viewer_*.png into $INS_BUILD_ROOT/viewer_screenshots, and into docs/images when
// INS_VIEWER_DOC_IMAGES=1.
//
//   node test_viewer_browser.mjs INSITU_VIEW MOCK_SOLVER      (INS_VIEWER_NPM: the npm dir)
// Exits 77 (skipped) when there is no /usr/bin/chromium.
import { spawn, spawnSync } from 'node:child_process';
import { CHROMIUM, chromium, check, T } from './browser_util.mjs';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, readdirSync, rmSync, writeFileSync, statSync } from 'node:fs';
import { connect } from 'node:net';
import { tmpdir } from 'node:os';
import { join, relative, resolve } from 'node:path';
import { inflateSync } from 'node:zlib';

const [VIEW, SOLVER] = process.argv.slice(2);

// ---------------------------------------------------------------- the files, read here

function vtpHead(buf) {
  const s = buf.subarray(0, Math.min(buf.length, 1 << 20)).toString('latin1');
  const i = s.indexOf('<AppendedData');
  return { head: i >= 0 ? s.slice(0, i) : s, bin: i >= 0 ? buf.subarray(s.indexOf('_', s.indexOf('>', i)) + 1) : null };
}
function attrs(tag) { const a = {}; for (const m of tag.matchAll(/(\w+)="([^"]*)"/g)) a[m[1]] = m[2]; return a; }
function counts(file) {
  const p = attrs(vtpHead(readFileSync(file)).head.match(/<Piece\b[^>]*>/)[0]);
  return { verts: +p.NumberOfVerts, lines: +p.NumberOfLines, polys: +p.NumberOfPolys, cells: +p.NumberOfVerts + +p.NumberOfLines + +p.NumberOfPolys };
}
// One named array of a piece (CellData or PointData), as numbers (tuples of comps).
function readArray(file, section, name) {
  const buf = readFileSync(file);
  const { head, bin } = vtpHead(buf);
  const root = attrs(head.match(/<VTKFile\b[^>]*>/)[0]);
  const sec = head.match(new RegExp(`<${section}\\b[^>]*>([\\s\\S]*?)</${section}>`));
  if (!sec) return null;
  const da = [...sec[1].matchAll(/<DataArray\b([^>]*)>/g)].map((m) => attrs(m[1])).find((a) => a.Name === name);
  if (!da) return null;
  const h8 = root.header_type === 'UInt64';
  const w = h8 ? 8 : 4;
  const word = (o) => (h8 ? Number(bin.readBigUInt64LE(o)) : bin.readUInt32LE(o));
  let off = +da.offset, bytes;
  if (root.compressor) {
    const nb = word(off), parts = [];
    let src = off + (3 + nb) * w;
    for (let i = 0; i < nb; i++) { const cs = word(off + (3 + i) * w); parts.push(inflateSync(bin.subarray(src, src + cs))); src += cs; }
    bytes = Buffer.concat(parts);
  } else bytes = bin.subarray(off + w, off + w + word(off));
  const rd = { Float32: [4, 'readFloatLE'], Float64: [8, 'readDoubleLE'], Int32: [4, 'readInt32LE'], Int64: [8, 'readBigInt64LE'], UInt8: [1, 'readUInt8'] }[da.type];
  const n = bytes.length / rd[0], out = new Array(n);
  for (let i = 0; i < n; i++) out[i] = Number(bytes[rd[1]](i * rd[0]));
  return { data: out, comps: +(da.NumberOfComponents || 1) };
}
function magRange(arrs) {
  let lo = Infinity, hi = -Infinity;
  for (const a of arrs) {
    if (!a) continue;
    for (let i = 0; i < a.data.length / a.comps; i++) {
      let s = 0;
      for (let k = 0; k < a.comps; k++) s += a.data[i * a.comps + k] ** 2;
      const v = a.comps === 1 ? a.data[i] : Math.sqrt(s);
      if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    }
  }
  return [lo, hi];
}
// The database as the files say: extracts -> steps [{time, pieces: [{rank, file}]}]
function readDb(db) {
  const out = {};
  const walk = (d) => {
    for (const f of readdirSync(d)) {
      const p = join(d, f);
      if (statSync(p).isDirectory()) walk(p);
      else if (f.endsWith('.pvd')) {
        const name = relative(db, p).slice(0, -4);
        const dir = join(p, '..');
        out[name] = [...readFileSync(p, 'utf8').matchAll(/<DataSet\b[^>]*>/g)].map((m) => {
          const a = attrs(m[0]);
          const pvtp = join(dir, a.file);
          const pieces = [...readFileSync(pvtp, 'utf8').matchAll(/<Piece Source="([^"]+)"/g)].map((x, rank) => ({ rank, file: join(pvtp, '..', x[1]) }));
          return { time: +a.timestep, pieces };
        });
      }
    }
  };
  walk(db);
  return out;
}
// step index shown at time t: the last with time <= t (the latest written of equal times), else
// the earliest
function stepAt(steps, t) {
  let best = -1;
  steps.forEach((s, i) => { if (s.time <= t && (best < 0 || s.time >= steps[best].time)) best = i; });
  if (best < 0) steps.forEach((s, i) => { if (best < 0 || s.time < steps[best].time) best = i; });
  return best;
}
const stepNumber = (entry) => +entry.pieces[0].file.match(/_s(\d+)_r\d+\.vtp$/)[1];

// ---------------------------------------------------------------- server

function startServer(db) {
  const p = spawn(VIEW, [db, '--port', '0'], { stdio: ['ignore', 'pipe', 'inherit'] });
  return new Promise((resolve, reject) => {
    let out = '';
    const t = setTimeout(() => reject(new Error('insitu-view printed no address')), 20000);
    p.stdout.on('data', (b) => {
      out += b;
      const m = out.match(/http:\/\/127\.0\.0\.1:(\d+)\/\?token=([\w-]+)/);
      if (m) { clearTimeout(t); resolve({ proc: p, port: +m[1], token: m[2], url: m[0] }); }
    });
    p.on('exit', (c) => reject(new Error(`insitu-view exited ${c}`)));
  });
}
function rawGet(port, path) {
  return new Promise((resolve) => {
    const s = connect(port, '127.0.0.1');
    let data = '';
    s.on('connect', () => s.write(`GET ${path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n`));
    s.on('data', (b) => { data += b.toString('latin1'); });
    s.on('close', () => resolve(data));
    s.on('error', () => resolve(data));
    s.setTimeout(5000, () => s.destroy());
  });
}

function diffFraction(a, b) {
  let n = 0;
  for (let i = 0; i < a.length; i += 3) if (Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]) > 24) n++;
  return n / (a.length / 3);
}

// ---------------------------------------------------------------- main

const tmp = mkdtempSync(join(tmpdir(), 'viewer_browser_'));
const shots = [join(process.env.INS_BUILD_ROOT || tmp, 'viewer_screenshots')];
if (process.env.INS_VIEWER_DOC_IMAGES === '1' && process.env.INS_SOURCE_ROOT) shots.push(join(process.env.INS_SOURCE_ROOT, 'docs', 'images'));
for (const d of shots) mkdirSync(d, { recursive: true });
let server = null, context = null;
try {
  const db = join(tmp, 'db');
  const env = { ...process.env, OMPI_ALLOW_RUN_AS_ROOT: '1', OMPI_ALLOW_RUN_AS_ROOT_CONFIRM: '1' };
  for (const [prob, steps] of [['flow', 40], ['impact', 60]]) {
    const r = spawnSync('mpirun', ['--oversubscribe', '-np', '2', SOLVER, '--quiet', '--problem', prob, '--steps', String(steps), '--out', join(db, prob)], { env, stdio: ['ignore', 'ignore', 'inherit'] });
    if (r.status !== 0) throw new Error(`mock_solver ${prob}: exit ${r.status}`);
  }
  context = await chromium.launchPersistentContext(join(tmp, 'profile'), {
    executablePath: CHROMIUM, headless: true, viewport: { width: 1200, height: 750 }, acceptDownloads: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      // WebGL through SwiftShader (software) with the GPU off:
      '--enable-unsafe-swiftshader', '--use-angle=swiftshader'],
  });
  const page = context.pages()[0] || await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  const requests = [];
  page.on('request', (r) => requests.push(r.url()));
  const idle = () => page.evaluate(() => window.insituView.idle());
  const pixels = () => page.evaluate(() => window.insituView.pixels());
  const pstate = () => page.evaluate(() => window.insituView.state());
  const drawn = (s) => Object.fromEntries(Object.entries(s.byExtract).map(([k, v]) => [k, v.cells]));

  // Opens a database: its files as read here, the server, the page loaded.
  async function open(dir) {
    const files = readDb(dir);
    const names = Object.keys(files).sort();
    const times = [...new Set(Object.values(files).flatMap((x) => x.map((y) => y.time)))].sort((x, y) => x - y);
    if (server) server.proc.kill('SIGTERM');
    server = await startServer(dir);
    const t0 = Date.now();
    await page.goto(server.url);
    await page.evaluate(() => window.insituView.ready);
    const st = await idle();
    console.log(`${relative(db, dir)}: every extract drawn ${Date.now() - t0} ms after the page was opened`);
    const expectAt = (ti, opts = {}) => {
      const out = {};
      for (const n of names) {
        if (opts.only && !opts.only.includes(n)) continue;
        const e = files[n][stepAt(files[n], times[ti])];
        out[n] = e.pieces.filter((pc) => opts.rank === undefined || pc.rank === opts.rank).reduce((acc, pc) => acc + counts(pc.file).cells, 0);
      }
      return out;
    };
    return { dir, files, names, times, st, expectAt, base: `http://127.0.0.1:${server.port}` };
  }

  // Steps through every state of D twice (the cells drawn checked against the files' at each):
  // as many geometries on the GPU after the second pass as after the first.
  async function twoPasses(D, only) {
    const pass = async () => {
      for (let i = 0; i < D.times.length; i++) {
        await page.locator('#slider').fill(String(i));
        const s = await idle();
        if (JSON.stringify(drawn(s)) !== JSON.stringify(D.expectAt(i, { only }))) return null;
      }
      return (await pstate()).gpu;
    };
    const g1 = await pass(), g2 = await pass();
    const name = relative(db, D.dir);
    check(g1 && g2, `${name}: at every state of two passes the cells drawn equal the files'`);
    check(g1 && g2 && g2.geometries === g1.geometries && g1.geometries > 0, `${name}: GPU geometries after one and two passes through the ${D.times.length} states: ${g1 && g1.geometries}, ${g2 && g2.geometries}`);
    return { tm: await page.evaluate(() => window.insituView.timings()) };
  }

  // ================= the flow database: five extracts
  let D = await open(join(db, 'flow'));
  await context.clearCookies(); // the page set the token cookie: a browser without it
  const r401 = await page.goto(D.base + '/');
  check(r401.status() === 401, `the page without the token: ${r401.status()}`);
  const bad = await page.goto(D.base + '/?token=' + '0'.repeat(32));
  check(bad.status() === 401, `the page with a wrong token: ${bad.status()}`);
  const rdot = await rawGet(server.port, `/data/../../../etc/passwd?token=${server.token}`);
  const sdot = +(rdot.match(/^HTTP\/1\.1 (\d+)/) || [0, 0])[1];
  check((sdot === 403 || sdot === 404) && !rdot.includes('root:'), `../ outside DIR: ${sdot}`);
  requests.length = 0;
  D = await open(join(db, 'flow'));
  let st = D.st;
  const listed = await page.$$eval('#extracts input', (l) => l.map((x) => x.dataset.extract).sort());
  check(JSON.stringify(listed) === JSON.stringify(D.names) && D.names.length === 5, `every extract listed (${D.names.join(', ')})`);
  let exp = D.expectAt(0);
  check(JSON.stringify(drawn(st)) === JSON.stringify(exp), `cells drawn per extract equal the files' at the first state: ${JSON.stringify(drawn(st))}`);
  check(requests.every((u) => u.startsWith(D.base)) && requests.length > 10, `nothing fetched from another origin (${requests.length} requests)`);
  // back faces: left out of the closed skin only (the pieces' closures come after them)
  const culledNow = () => page.evaluate(async () => { await window.insituView.drawn(); return window.insituView.culled(); });
  const culledAs = async (want) => {
    for (let i = 0; i < 100; i++) { if (JSON.stringify(await culledNow()) === JSON.stringify(want)) return true; await new Promise((r) => setTimeout(r, 100)); }
    return false;
  };
  check(await culledAs(['skin']), `flow: back faces left out of the closed skin only, not of the cut plane, the isosurfaces (${await culledNow()})`);
  const pxCull = await pixels();
  await page.evaluate(() => window.insituView.setCull(false));
  check(JSON.stringify(await culledNow()) === '[]' && diffFraction(pxCull, await pixels()) < 0.002, 'flow: the same pixels with both sides of every polygon drawn');
  await page.evaluate(() => window.insituView.setCull(true));
  await page.click('#extracts input[data-extract="skin"]');
  st = await idle();
  check(!('skin' in st.byExtract) && st.cells === Object.values(exp).reduce((x, y) => x + y) - exp.skin, `hiding the extract skin removes its ${exp.skin} cells`);
  await page.selectOption('#field', 'p:pressure');
  await page.selectOption('#cmap', 'cool_warm');
  const lastF = D.times.length - 1;
  await page.locator('#slider').fill(String(lastF));
  st = await idle();
  exp = D.expectAt(lastF, { only: D.names.filter((n) => n !== 'skin') });
  check(JSON.stringify(drawn(st)) === JSON.stringify(exp), `at the last state the cells drawn equal the files' ${JSON.stringify(drawn(st))}`);
  // a mesh that does not move is read once (a piece with the same stored geometry as the last
  // piece of its rank shares it); memory flat over passes through the states
  const flowPasses = await twoPasses(D, D.names.filter((n) => n !== 'skin'));
  check(flowPasses.tm.sharedPieces > 0, `flow: pieces whose geometry did not change share it (${flowPasses.tm.sharedPieces} of ${flowPasses.tm.pieces} read)`);
  await page.selectOption('#view', 'iso');
  await idle();
  for (const d of shots) await page.screenshot({ path: join(d, 'viewer_flow.png') });

  // ================= the impact database: materials, fields, time
  D = await open(join(db, 'impact'));
  const skin = D.files.skin;
  exp = D.expectAt(0);
  check(D.st.cells === exp.skin, `impact: cells drawn equal the files' (${D.st.cells})`);
  const before = await pixels();
  await page.selectOption('#field', 'p:velocity');
  await idle();
  const coloured = await pixels();
  const fcol = diffFraction(before, coloured);
  check(fcol > 0.05, `colouring by velocity changes ${(100 * fcol).toFixed(1)}% of the pixels`);
  await page.selectOption('#cmap', 'cool_warm');
  await idle();
  check(diffFraction(coloured, await pixels()) > 0.05, 'another colour map changes the pixels');
  await page.selectOption('#cmap', 'viridis');

  // the ranges, on |displacement| (zero at the first step, growing): per step, over all steps
  const near = (x, y) => Math.abs(x[0] - y[0]) <= 1e-6 * (1 + Math.abs(y[0])) && Math.abs(x[1] - y[1]) <= 1e-6 * (1 + Math.abs(y[1]));
  await page.selectOption('#field', 'p:displacement');
  await page.locator('#slider').fill('2');
  await idle();
  const stepRange = magRange(skin[stepAt(skin, D.times[2])].pieces.map((pc) => readArray(pc.file, 'PointData', 'displacement')));
  let pr = (await pstate()).range;
  check(near(pr, stepRange), `range per step = the files' min/max of |displacement| at that step (${pr} vs ${stepRange})`);
  await page.selectOption('#range-mode', 'all');
  await idle();
  const allRange = magRange(skin.flatMap((e) => e.pieces.map((pc) => readArray(pc.file, 'PointData', 'displacement'))));
  pr = (await pstate()).range;
  check(near(pr, allRange) && allRange[1] > stepRange[1], `range over all steps = the files' min/max over every step (${pr} vs ${allRange})`);

  // the time slider
  await page.selectOption('#field', 'p:velocity');
  await page.selectOption('#range-mode', 'step');
  await page.locator('#slider').fill('0');
  await idle();
  const last = D.times.length - 1;
  const pxBefore = await pixels();
  const labelBefore = await page.textContent('#step-label');
  await page.locator('#slider').fill(String(last));
  st = await idle();
  exp = D.expectAt(last);
  const labelAfter = await page.textContent('#step-label');
  const wantStep = stepNumber(skin[stepAt(skin, D.times[last])]);
  check(st.byExtract.skin.step === wantStep && wantStep > 0, `the slider shows step ${wantStep} (${st.byExtract.skin.step}; label "${labelAfter}")`);
  check(labelAfter !== labelBefore, 'the step and time shown change');
  check(st.cells === exp.skin, `cells drawn equal the files' at the last state (${st.cells} vs ${exp.skin})`);
  const fsl = diffFraction(pxBefore, await pixels());
  check(fsl > 0.005, `the slider changes ${(100 * fsl).toFixed(2)}% of the pixels`);
  await twoPasses(D, null);

  // per material and per rank
  const lastPieces = skin[stepAt(skin, D.times[last])].pieces;
  const mats = lastPieces.flatMap((pc) => readArray(pc.file, 'CellData', 'material').data);
  const matIds = [...new Set(mats)].sort((x, y) => x - y);
  const listedMats = await page.$$eval('#materials input', (l) => l.map((x) => +x.dataset.material));
  check(JSON.stringify(listedMats) === JSON.stringify(matIds), `materials listed: ${listedMats}`);
  const m = matIds.reduce((x, y) => (mats.filter((v) => v === y).length > mats.filter((v) => v === x).length ? y : x));
  const nm = mats.filter((v) => v === m).length;
  await page.selectOption('#field', 'c:plastic_strain');
  await page.selectOption('#range-mode', 'fixed');
  await page.fill('#range-lo', '0');
  await page.fill('#range-hi', '1');
  await page.dispatchEvent('#range-hi', 'change');
  await page.check('#cutoff-on');
  await idle();
  for (const d of shots) await page.screenshot({ path: join(d, 'viewer_impact.png') });
  check(await culledAs(['skin']), `impact: back faces left out of the closed skin (${await culledNow()})`);
  const ctr = (await pstate()).target;
  await page.evaluate((t) => window.insituView.setCamera([t[0] + 1e-3, t[1], t[2]], t), ctr);
  check(JSON.stringify(await culledNow()) === '[]', 'impact: with the camera inside the bounding box of the skin both sides drawn');
  await page.click('#reset');
  check(await culledAs(['skin']), 'impact: and left out again from outside');
  await page.click(`#materials input[data-material="${m}"]`);
  st = await idle();
  check(st.cells === exp.skin - nm, `hiding material ${m} removes its ${nm} cells (${st.cells} left)`);
  check(JSON.stringify(await culledNow()) === '[]', 'impact: with a material hidden (the skin open) both sides drawn');
  await page.click(`#materials input[data-material="${m}"]`);
  await page.click('#ranks input[data-rank="1"]');
  st = await idle();
  const r0 = counts(lastPieces[0].file).cells;
  check(st.cells === r0, `hiding rank 1 leaves rank 0's ${r0} cells (${st.cells})`);
  check(JSON.stringify(await culledNow()) === '[]', 'impact: with rank 1 hidden (rank 0\'s skin open at the partition) both sides drawn');
  await page.click('#reset');
  await idle();
  for (const d of shots) await page.screenshot({ path: join(d, 'viewer_rank0.png') });
  await page.click('#ranks input[data-rank="1"]');
  st = await idle();
  check(st.cells === exp.skin, 'showing rank 1 again restores every cell');

  // play: the state advances by itself
  await page.locator('#slider').fill('0');
  await idle();
  await page.fill('#rate', '20');
  await page.dispatchEvent('#rate', 'change');
  const p0 = await pstate();
  await page.click('#play');
  // (however slow the machine: each state is drawn before the next is shown)
  const advanced = await page.waitForFunction((n) => window.insituView.state().shownCount >= n + 5, p0.shownCount, { timeout: 60000 }).then(() => true, () => false);
  await page.click('#play');
  await idle();
  const p1 = await pstate();
  check(advanced && p1.shownCount - p0.shownCount >= 5, `play at 20/s shows states by itself (${p1.shownCount - p0.shownCount})`);
  check(p1.drawnStates - p0.drawnStates >= 5, `play draws every state it shows (${p1.drawnStates - p0.drawnStates} drawn)`);

  // the scenes of the config as view presets (insitu_scenes.json)
  const sj = JSON.parse(readFileSync(join(db, 'impact', 'insitu_scenes.json'), 'utf8'));
  const presets = await page.$$eval('#view option', (l) => l.map((o) => [o.value, o.textContent]));
  const sc0 = presets.find((x) => x[0] === 'scene:0');
  check(sc0 && sc0[1] === `scene ${sj.scenes[0].name}`, `the scene '${sj.scenes[0].name}' is a view preset (${presets.map((x) => x[1]).join(', ')})`);
  await page.selectOption('#field', 'p:velocity');
  await page.uncheck('#cutoff-on');
  await page.selectOption('#view', 'scene:0');
  await idle();
  const ps = await pstate();
  const cam = sj.scenes[0].camera;
  check(near(ps.camera.slice(0, 2), cam.position.slice(0, 2)) && Math.abs(ps.camera[2] - cam.position[2]) < 1e-6 * (1 + Math.abs(cam.position[2])) &&
    near(ps.target.slice(0, 2), cam.focal_point.slice(0, 2)) && ps.fov === cam.view_angle, `the preset puts the camera where the scene's last frame had it (${ps.camera.map((x) => x.toFixed(3))})`);
  check(ps.field === 'c:plastic_strain' && ps.rangeMode === 'fixed' && near(ps.range, [0, 1]) && ps.cutoffOn && ps.cutoff === 0.1 && ps.cmap === 'viridis',
    `the preset colours as the scene: ${ps.field} ${ps.cmap} ${ps.rangeMode} [${ps.range}] cutoff ${ps.cutoffOn ? ps.cutoff : 'off'}`);
  const near58 = D.times.reduce((b, t, i) => (Math.abs(t - sj.scenes[0].time) < Math.abs(D.times[b] - sj.scenes[0].time) ? i : b), 0);
  check(ps.ti === near58, `the preset shows the state nearest the scene's last frame (t = ${sj.scenes[0].time}: state ${ps.ti + 1})`);
  for (const d of shots) await page.screenshot({ path: join(d, 'viewer_scene.png') });

  // the screenshot button
  const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#screenshot')]);
  const png = readFileSync(await dl.path());
  check(png.subarray(0, 8).equals(Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a])) && png.length > 5000, `the screenshot button gives a PNG (${png.length} bytes, ${dl.suggestedFilename()})`);
  check(errors.length === 0, `no error in the page ${errors.slice(0, 3)}`);
} catch (err) {
  console.log(`FAIL ${err.stack || err}`);
  T.failures++;
} finally {
  if (context) await context.close().catch(() => {});
  if (server) server.proc.kill('SIGTERM');
  rmSync(tmp, { recursive: true, force: true });
}
console.log(`${T.failures} failure(s)`);
process.exit(T.failures ? 1 : 0);
