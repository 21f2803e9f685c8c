// What the browser tests (test_viewer_browser.mjs, test_live_browser.mjs) share: Debian's
// chromium and playwright-core from the build's npm tree (INS_VIEWER_NPM), both tests
// skipped (exit 77) without chromium or with node older than 20 (playwright-core needs it),
// and the check/failure count every test ends with.
import { createRequire } from 'node:module';
import { existsSync } from 'node:fs';
import { resolve } from 'node:path';

export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
if (!existsSync(CHROMIUM)) { console.log(`no ${CHROMIUM}: skipped`); process.exit(77); }
// playwright-core 1.65 needs node 20 (Debian 12's own nodejs is 18)
if (+process.versions.node.split('.')[0] < 20) { console.log(`node ${process.versions.node} < 20 (playwright-core): skipped`); process.exit(77); }
const require = createRequire(resolve(process.env.INS_VIEWER_NPM || '.', 'node_modules') + '/');
export const { chromium } = require('playwright-core');

export const T = { failures: 0 };
export function check(cond, what) {
  console.log(`${cond ? 'ok  ' : 'FAIL'} ${what}`);
  if (!cond) T.failures++;
}
