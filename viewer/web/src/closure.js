// Whether a surface is closed, so that its back faces can be left out when drawn (a closed
// surface seen from outside shows only its front faces).  Per piece (in the workers):
// surfaceClosure() pairs the polygons' edges by point index; what is left unpaired (the
// piece's boundary: where the partition cut the surface, and where the library split the
// points at feature edges) is returned as positions, with the part (connected by shared
// points) of each edge and each part's signed volume (divergence theorem: sum over the fan
// triangles of det(a, b, c) / 6).  The page then pairs the boundary edges of the pieces shown
// by position (closedSurface): the surface is closed and outward when every directed edge a->b
// has its b->a, and every connected part encloses a positive volume.

// Polygons of up to this many point references per piece are looked at (the transient hash
// table is about 12 bytes per reference); larger pieces are drawn with both sides.
export const CLOSURE_MAX = 4e6;

// P: the points (x, y, z; Float64Array or Float32Array); polys: {offsets, conn, n}.
// Returns {volumes: Float64Array per part, edges: Float64Array (ax, ay, az, bx, by, bz) per
// boundary edge, parts: Int32Array (the part of each boundary edge), topo} or null (too
// large); topo (what depends on the polygons only: the boundary edges' point indices, each
// polygon's part) lets closureAgain() redo it for the same polygons over moved points.
export function surfaceClosure(P, polys) {
  const { offsets, conn, n } = polys;
  const E = conn.length;
  if (!n || E > CLOSURE_MAX) return null;
  const np = P.length / 3;
  // parts: union-find over the points of each polygon
  const parent = new Int32Array(np);
  for (let i = 0; i < np; i++) parent[i] = i;
  const find = (x) => { while (parent[x] !== x) { parent[x] = parent[parent[x]]; x = parent[x]; } return x; };
  // edges keyed by (min, max) with a signed count: +1 for min->max, -1 for max->min
  let size = 1024, bits = 10;
  while (size < 2 * E) { size *= 2; bits++; }
  const mask = size - 1, shift = 32 - bits;
  const ka = new Int32Array(size).fill(-1), kb = new Int32Array(size), cnt = new Int32Array(size);
  let start = 0;
  for (let c = 0; c < n; c++) {
    const end = offsets[c];
    const r0 = find(conn[start]);
    for (let k = start; k < end; k++) {
      const a = conn[k], b = conn[k + 1 < end ? k + 1 : start];
      const ra = find(a);
      if (ra !== r0) parent[ra] = r0;
      if (a === b) continue;
      const lo = a < b ? a : b, hi = a < b ? b : a;
      let h = Math.imul(lo, 0x9e3779b1) + hi;
      h = Math.imul(h ^ (h >>> 16), 0x85ebca6b);
      h = (h ^ (h >>> 13)) >>> shift; // the high bits: well mixed
      while (ka[h] !== -1 && (ka[h] !== lo || kb[h] !== hi)) h = (h + 1) & mask;
      if (ka[h] === -1) { ka[h] = lo; kb[h] = hi; }
      cnt[h] += a < b ? 1 : -1;
    }
    start = end;
  }
  // parts numbered 0.., their signed volumes
  const part = new Int32Array(np).fill(-1);
  let nparts = 0;
  const partOf = (x) => { const r = find(x); if (part[r] < 0) part[r] = nparts++; return part[r]; };
  const vol = [];
  start = 0;
  for (let c = 0; c < n; c++) {
    const end = offsets[c];
    if (end - start >= 3) {
      const a = conn[start], q = partOf(a);
      const ax = P[3 * a], ay = P[3 * a + 1], az = P[3 * a + 2];
      let v = 0;
      for (let k = start + 1; k + 1 < end; k++) {
        const b = conn[k], d = conn[k + 1];
        const bx = P[3 * b], by = P[3 * b + 1], bz = P[3 * b + 2], dx = P[3 * d], dy = P[3 * d + 1], dz = P[3 * d + 2];
        v += ax * (by * dz - bz * dy) - ay * (bx * dz - bz * dx) + az * (bx * dy - by * dx);
      }
      while (vol.length <= q) vol.push(0);
      vol[q] += v / 6;
    }
    start = end;
  }
  const ea = [], eb = [], parts = [];
  for (let h = 0; h < size; h++) {
    if (ka[h] === -1 || cnt[h] === 0) continue;
    const a = cnt[h] > 0 ? ka[h] : kb[h], b = cnt[h] > 0 ? kb[h] : ka[h];
    for (let m = Math.abs(cnt[h]); m > 0; m--) { ea.push(a); eb.push(b); parts.push(partOf(a)); }
  }
  const polyPart = new Int32Array(n);
  start = 0;
  for (let c = 0; c < n; c++) { polyPart[c] = offsets[c] - start >= 3 ? partOf(conn[start]) : -1; start = offsets[c]; }
  while (vol.length < nparts) vol.push(0);
  const topo = { nparts, a: Int32Array.from(ea), b: Int32Array.from(eb), parts: Int32Array.from(parts), polyPart };
  return { volumes: Float64Array.from(vol), edges: edgesAt(P, topo), parts: topo.parts.slice(), topo };
}

function edgesAt(P, topo) {
  const { a, b } = topo, e = new Float64Array(6 * a.length);
  for (let k = 0; k < a.length; k++) {
    const i = 3 * a[k], j = 3 * b[k];
    e[6 * k] = P[i]; e[6 * k + 1] = P[i + 1]; e[6 * k + 2] = P[i + 2];
    e[6 * k + 3] = P[j]; e[6 * k + 4] = P[j + 1]; e[6 * k + 5] = P[j + 2];
  }
  return e;
}

// surfaceClosure() of the same polygons (topo: the topo of an earlier result for them) over
// other points: only the volumes and the boundary edges' positions are computed again.
export function closureAgain(P, polys, topo) {
  const { offsets, conn, n } = polys;
  const vol = new Float64Array(topo.nparts);
  let start = 0;
  for (let c = 0; c < n; c++) {
    const end = offsets[c], q = topo.polyPart[c];
    if (q >= 0) {
      const a = conn[start];
      const ax = P[3 * a], ay = P[3 * a + 1], az = P[3 * a + 2];
      let v = 0;
      for (let k = start + 1; k + 1 < end; k++) {
        const b = conn[k], d = conn[k + 1];
        const bx = P[3 * b], by = P[3 * b + 1], bz = P[3 * b + 2], dx = P[3 * d], dy = P[3 * d + 1], dz = P[3 * d + 2];
        v += ax * (by * dz - bz * dy) - ay * (bx * dz - bz * dx) + az * (bx * dy - by * dx);
      }
      vol[q] += v / 6;
    }
    start = end;
  }
  return { volumes: vol, edges: edgesAt(P, topo), parts: topo.parts.slice(), topo };
}

// closures: the surfaceClosure() of each piece drawn (all of them non-null).  True when their
// union is closed (every boundary edge a->b of a piece paired with an edge b->a of one of them,
// by position) and every connected part of it encloses a positive volume (outward).
export function closedSurface(closures) {
  const base = [];
  let nodes = 0;
  for (const c of closures) { base.push(nodes); nodes += c.volumes.length; }
  const parent = new Int32Array(nodes);
  for (let i = 0; i < nodes; i++) parent[i] = i;
  const find = (x) => { while (parent[x] !== x) { parent[x] = parent[parent[x]]; x = parent[x]; } return x; };
  const open = new Map(); // directed edge "a|b" -> the parts waiting for their b->a
  closures.forEach((c, i) => {
    const e = c.edges;
    for (let k = 0; k < c.parts.length; k++) {
      const a = `${e[6 * k]},${e[6 * k + 1]},${e[6 * k + 2]}`, b = `${e[6 * k + 3]},${e[6 * k + 4]},${e[6 * k + 5]}`;
      const node = base[i] + c.parts[k];
      const rev = open.get(b + '|' + a);
      if (rev && rev.length) {
        const o = rev.pop();
        if (!rev.length) open.delete(b + '|' + a);
        const x = find(o), y = find(node);
        if (x !== y) parent[x] = y;
      } else {
        const key = a + '|' + b;
        if (!open.has(key)) open.set(key, []);
        open.get(key).push(node);
      }
    }
  });
  if (open.size) return false;
  const vol = new Float64Array(nodes);
  closures.forEach((c, i) => { for (let q = 0; q < c.volumes.length; q++) vol[find(base[i] + q)] += c.volumes[q]; });
  // a part's volume must be clearly positive (not a flat or inside-out surface)
  let total = 0;
  for (let i = 0; i < nodes; i++) total += Math.abs(vol[i]);
  for (let i = 0; i < nodes; i++) if (find(i) === i && !(vol[i] > 1e-9 * total)) return false;
  return nodes > 0;
}
