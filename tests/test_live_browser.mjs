// insitu-view's page in live mode, in Debian's headless chromium driven by playwright-core:
// the mock solver (2 ranks) runs with output.live and serves the page itself; the page
// opened at the printed address connects to the WebSocket and draws the states as they
// arrive (the impact problem: elements fail, so the surface changes from state to state).
// Checked: states arrive and are shown; the cells drawn per extract equal the cells
// of the files of the shown state's step (read here from the .vtp files, not by the page's
// reader); the label shows the state's step; after the connection is dropped the page
// connects again by itself and states go on arriving; nothing is loaded from elsewhere; no
// page error; when the run ends the page says so.
//
//   node test_live_browser.mjs MOCK_SOLVER PAGE_DIR     (INS_VIEWER_NPM: the npm dir)
// Exits 77 (skipped) when there is no /usr/bin/chromium or node is older than 20.
import { spawn } from 'node:child_process';
import { CHROMIUM, chromium, check, T } from './browser_util.mjs';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';

const [SOLVER, PAGE] = process.argv.slice(2);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// cells of a .vtp file, from its Piece element
function cells(file) {
  const s = readFileSync(file).subarray(0, 4096).toString('latin1');
  const p = {};
  for (const m of s.match(/<Piece\b[^>]*>/)[0].matchAll(/(\w+)="([^"]*)"/g)) p[m[1]] = +m[2];
  return p.NumberOfVerts + p.NumberOfLines + p.NumberOfPolys;
}

const CONFIG = `output:
  dir: out
  every: 2
  async: true
  live: {port: 0, queue: 4, edit: true}
extracts:
  skin:
    type: surface
    fields: [plastic_strain]
  edges:
    type: edges
    every: 4
`;

const tmp = mkdtempSync(join(tmpdir(), 'live_browser_'));
let solver = null, context = null;
try {
  writeFileSync(join(tmp, 'live.yaml'), CONFIG);
  const env = { ...process.env, OMPI_ALLOW_RUN_AS_ROOT: '1', OMPI_ALLOW_RUN_AS_ROOT_CONFIRM: '1', INSITU_VIEW_ASSETS: resolve(PAGE) };
  solver = spawn('mpirun', ['--oversubscribe', '-np', '2', resolve(SOLVER), '--problem', 'impact', '--elements', '8000', '--steps', '500', '--dt', '0.0018', '--pace', '0.03', '--config', 'live.yaml', '--out', 'out', '--quiet'], { cwd: tmp, env, stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '', err = '';
  solver.stdout.on('data', (b) => { out += b; });
  solver.stderr.on('data', (b) => { err += b; });
  const exited = new Promise((r) => solver.on('exit', (c) => r(c)));
  const tokenFile = join(tmp, 'out', 'live.token');
  for (let i = 0; i < 600 && !existsSync(tokenFile); i++) await sleep(50);
  const url = readFileSync(tokenFile, 'utf8').trim();
  const origin = url.slice(0, url.indexOf('/', 8));
  check(/^http:\/\/127\.0\.0\.1:\d+\/\?token=[0-9a-f]{32}$/.test(url), `the token file holds the address (${url.replace(/token=.*/, 'token=...')})`);

  context = await chromium.launchPersistentContext(join(tmp, 'profile'), {
    executablePath: CHROMIUM, headless: true, viewport: { width: 1000, height: 650 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync',
      '--enable-unsafe-swiftshader', '--use-angle=swiftshader'],
  });
  const page = context.pages()[0] || await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  const requests = [];
  page.on('request', (r) => requests.push(r.url()));
  const live = () => page.evaluate(() => window.insituView.live());
  await page.goto(url);
  await page.evaluate(() => window.insituView.ready);
  const waitFor = async (pred, ms, what) => {
    const t0 = Date.now();
    let s = await live();
    while (!pred(s) && Date.now() - t0 < ms) { await sleep(100); s = await live(); }
    if (!pred(s)) console.log(`  (waited ${ms} ms for ${what}: ${JSON.stringify({ ...s, head: undefined })})`);
    return s;
  };
  let s = await waitFor((x) => x.shown >= 3, 60000, 'three states');
  check(s.live && s.connected && s.shown >= 3, `live mode: states arrive and are shown (${s.shown} shown, ${s.received} received)`);

  // A shown state against its files: wait for a moment when nothing is being read.
  async function compare(tag) {
    for (let k = 0; k < 100; k++) {
      const r = await page.evaluate(() => { const l = window.insituView.live(); return l.busy ? null : { head: l.head, stats: window.insituView.stats(), label: document.getElementById('step-label').textContent }; });
      if (!r) { await sleep(30); continue; }
      const want = {}, got = {};
      for (const x of r.head.extracts) {
        want[x.name] = x.pieces.reduce((a, p) => a + cells(join(tmp, 'out', x.name, `${x.name}_s${String(x.file_step).padStart(8, '0')}_r${String(p.rank).padStart(4, '0')}.vtp`)), 0);
        got[x.name] = r.stats.byExtract[x.name] ? r.stats.byExtract[x.name].cells : -1;
      }
      check(JSON.stringify(want) === JSON.stringify(got) && Object.keys(want).length >= 2, `${tag}: cells drawn per extract equal the files' of step ${r.head.step} (${JSON.stringify(got)} vs ${JSON.stringify(want)})`);
      check(r.label.includes(`step ${r.head.step}`) && r.label.startsWith('live'), `${tag}: the label shows the step (${r.label})`);
      return;
    }
    check(false, `${tag}: the page was never idle`);
  }
  await compare('first states');
  const firstCells = (await page.evaluate(() => window.insituView.stats())).byExtract;
  const shots = join(process.env.INS_BUILD_ROOT || tmp, 'viewer_screenshots');
  mkdirSync(shots, { recursive: true });
  await page.screenshot({ path: join(shots, 'viewer_live.png') });

  // drop the connection: the page connects again by itself and goes on
  for (let k = 1; k <= 2; k++) {
    const before = await live();
    await page.evaluate(() => window.insituView.liveDrop());
    s = await waitFor((x) => x.closes >= k && x.connects >= k + 1 && x.shown >= before.shown + 2, 30000, 'reconnection');
    check(s.closes >= k && s.connects >= k + 1 && s.shown >= before.shown + 2 && s.seq > before.seq,
      `drop ${k}: reconnected (${s.connects} connections) and newer states shown (seq ${before.seq} -> ${s.seq})`);
    await compare(`after drop ${k}`);
  }

  const lastCells = (await page.evaluate(() => window.insituView.stats())).byExtract;
  check(lastCells.skin.cells !== firstCells.skin.cells, `the surface changed while watched (${firstCells.skin.cells} -> ${lastCells.skin.cells} cells)`);

  // output.live.edit: the config box holds the config in force; a bad edit is refused with its
  // place, a good one (a cut plane added) is taken and its extract arrives in the page
  const shown = await page.inputValue('#config-text');
  check(shown === CONFIG, 'the config box shows the config in force');
  const result = async (ms) => {
    const t0 = Date.now();
    while (Date.now() - t0 < ms) {
      const c = await page.evaluate(() => { const e = document.getElementById('config-result'); return { cls: e.className, text: e.textContent }; });
      if (c.cls) return c;
      await sleep(100);
    }
    return { cls: '', text: 'no reply' };
  };
  await page.fill('#config-text', CONFIG + '  cut:\n    type: cutplane\n    point: [0, 0, 0]\n    normal: [1, 0, 0\n');
  await page.click('#config-apply');
  let r = await result(20000);
  check(r.cls === 'bad' && /<viewer>:\d+:\d+/.test(r.text), `a bad edit is refused with its place (${r.text.slice(0, 80)})`);
  await page.fill('#config-text', CONFIG + '  cut:\n    type: cutplane\n    every: 2\n    point: [0, 0, 0]\n    normal: [1, 0, 0]\n');
  await page.click('#config-apply');
  r = await result(20000);
  check(r.cls === 'ok' && /taken at step \d+/.test(r.text), `a good edit is taken (${r.text.slice(0, 80)})`);
  s = await waitFor((x) => x.head && x.head.extracts.some((e) => e.name === 'cut'), 30000, 'the new extract');
  check(s.head && s.head.extracts.some((e) => e.name === 'cut'), 'the extract added by the edit arrives live');
  await page.screenshot({ path: join(shots, 'viewer_live_edit.png') });
  // the end of the run: the page says the connection is lost
  const code = await exited;
  solver = null;
  check(code === 0, `the run completes (exit ${code})`);
  s = await waitFor((x) => !x.connected, 10000, 'the end');
  const status = await page.evaluate(() => document.getElementById('status').textContent);
  check(!s.connected && /connection is lost/.test(status), 'after the run: the page says the connection is lost');
  const m = out.match(/live \(port \d+\): (\d+) viewer connections, (\d+) states sent, (\d+) dropped/);
  // (the summary is printed before the context is destroyed: states sent after it are not in it)
  check(m && +m[1] >= 3 && +m[2] >= 10 && +m[2] + 20 >= s.received, `the summary counts the viewer's connections and states (${m ? m[0] : 'no live line'})`);
  const foreign = requests.filter((u) => !u.startsWith(origin) && !u.startsWith('data:') && !u.startsWith('blob:'));
  check(foreign.length === 0, `nothing loaded from elsewhere (${foreign.slice(0, 3)})`);
  check(errors.length === 0, `no page errors (${errors.slice(0, 3)})`);
  if (code !== 0) console.log(err.slice(-2000));
} catch (e) {
  console.log(`FAIL ${e.stack || e}`);
  T.failures++;
} finally {
  if (context) await context.close();
  if (solver) solver.kill('SIGTERM');
  rmSync(tmp, { recursive: true, force: true });
}
console.log(`${T.failures} failure(s)`);
process.exit(T.failures ? 1 : 0);
