// Shared by the page and its workers: the cells of a piece grouped by kind and material, and
// the scalar of an array (component or magnitude).
import { arrayData } from './vtp.js';

// Groups the cells of a parsed piece: for each kind ('point' verts, 'line' segments of the
// polylines, 'tri' fans of the polygons) and material number, the primitives' point indices and
// the cell (VTK cell order: verts, lines, polys) of each index.
export function groupCells(d) {
  const mat = d.cellData.material ? d.cellData.material.data : null;
  const nv = d.verts.n, nl = d.lines.n;
  const out = [];
  const kinds = [
    ['point', d.verts, 0, 1, (n) => n],
    ['line', d.lines, nv, 2, (n) => 2 * Math.max(0, n - 1)],
    ['tri', d.polys, nv + nl, 3, (n) => 3 * Math.max(0, n - 2)],
  ];
  for (const [kind, cells, base, per, size] of kinds) {
    if (!cells.n) continue;
    const sizes = new Map();
    let start = 0;
    for (let c = 0; c < cells.n; c++) {
      const end = cells.offsets[c];
      const m = mat ? mat[base + c] : 0;
      let e = sizes.get(m);
      if (!e) { e = { idx: 0, cells: 0 }; sizes.set(m, e); }
      e.idx += size(end - start);
      e.cells++;
      start = end;
    }
    const fill = new Map();
    for (const [m, e] of sizes) fill.set(m, { kind, material: m, cells: e.cells, index: new Uint32Array(e.idx), cellOf: new Int32Array(e.idx), o: 0 });
    start = 0;
    const conn = cells.conn;
    for (let c = 0; c < cells.n; c++) {
      const end = cells.offsets[c];
      const f = fill.get(mat ? mat[base + c] : 0);
      const idx = f.index, co = f.cellOf, cell = base + c;
      let o = f.o;
      if (per === 1) {
        for (let k = start; k < end; k++) { idx[o] = conn[k]; co[o++] = cell; }
      } else if (per === 2) {
        for (let k = start; k + 1 < end; k++) { idx[o] = conn[k]; co[o++] = cell; idx[o] = conn[k + 1]; co[o++] = cell; }
      } else {
        for (let k = start + 1; k + 1 < end; k++) {
          idx[o] = conn[start]; co[o++] = cell; idx[o] = conn[k]; co[o++] = cell; idx[o] = conn[k + 1]; co[o++] = cell;
        }
      }
      f.o = o;
      start = end;
    }
    for (const f of fill.values()) { delete f.o; f.prims = f.index.length / per; out.push(f); }
  }
  return out;
}

// The array of a field ('p:NAME' or 'c:NAME') of a piece, read now if it was left for later.
export function fieldArray(d, field) {
  if (!field) return null;
  const name = field.slice(2);
  const a = field[0] === 'p' ? d.pointData[name] : d.cellData[name];
  if (a) arrayData(a);
  return a;
}

// theta of tuple i of an array (one component, or the magnitude)
export function thetaOf(a, i, comp) {
  if (a.comps === 1) return a.data[i];
  if (comp === 'mag') {
    let s = 0;
    for (let k = 0; k < a.comps; k++) { const v = a.data[i * a.comps + k]; s += v * v; }
    return Math.sqrt(s);
  }
  return a.data[i * a.comps + Math.min(+comp, a.comps - 1)];
}

// min and max of theta over the finite values
export function arrayRange(a, comp) {
  let lo = Infinity, hi = -Infinity;
  const n = a.data.length / a.comps;
  for (let i = 0; i < n; i++) {
    const t = thetaOf(a, i, comp);
    if (Number.isFinite(t)) { if (t < lo) lo = t; if (t > hi) hi = t; }
  }
  return [lo, hi];
}
