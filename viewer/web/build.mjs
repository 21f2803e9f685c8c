// Bundles the page into OUTDIR: index.html, app.js, app.css (no network at run time).
//   node build.mjs OUTDIR [NODE_MODULES_DIR [SOURCE_DIR]]
// (build.sh runs a copy placed beside node_modules, so that `esbuild` resolves
// from there; SOURCE_DIR then names the page's sources.)
import { build } from 'esbuild';
import { copyFileSync, mkdirSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = process.argv[4] ? resolve(process.argv[4]) : dirname(fileURLToPath(import.meta.url));
const out = resolve(process.argv[2] || join(here, 'dist'));
const nodePaths = process.argv[3] ? [resolve(process.argv[3])] : [];
mkdirSync(out, { recursive: true });
await build({
  entryPoints: [join(here, 'src', 'main.js')],
  bundle: true,
  format: 'esm',
  target: ['es2020'],
  minify: true,
  sourcemap: false,
  legalComments: 'eof',
  nodePaths,
  outfile: join(out, 'app.js'),
  logLevel: 'warning',
});
await build({
  entryPoints: [join(here, 'src', 'worker.js')],
  bundle: true,
  format: 'iife',
  target: ['es2020'],
  minify: true,
  legalComments: 'eof',
  nodePaths,
  outfile: join(out, 'worker.js'),
  logLevel: 'warning',
});
for (const f of ['index.html', 'app.css']) copyFileSync(join(here, 'src', f), join(out, f));
