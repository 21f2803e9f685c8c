// A worker of the page: fetches one piece (.vtp), reads it and groups its cells by kind and
// material into index arrays, off the page's thread (several run in parallel); or computes a
// field's range over a piece.  Messages: {id, op: 'piece'|'range', url, token, field, comp, ref}:
// with ref (the stored bytes of another piece's geometry, parseVtp's geomRaw) a piece whose
// geometry has the same bytes comes back with sameGeometry and only its fields; fields: the
// arrays to read now (the others are read by the page when it needs them).
// The page sends a reference once per worker: {refKey, refId, ref} with ref the bytes when this
// worker does not hold that reference yet (kept, replacing the one of that key), null when it
// does.
// A piece with polygons is followed by a second message {id, closure} (closure.js), when
// its closureNext is set.
// live mode: {id, op: 'parse', buf} (a piece received over the WebSocket, read as 'piece').
import { parseVtp, sameBytes } from './vtp.js';
import { groupCells, fieldArray, arrayRange } from './geom.js';
import { surfaceClosure, closureAgain, CLOSURE_MAX } from './closure.js';

// per key (extract and rank, msg.key): the polygons' stored bytes and the topo of the last
// closure computed here, so that a mesh whose points move but whose polygons stay the same
// has its closure redone from the topo (closure.js)
const topos = new Map();

async function load(url, token) {
  const r = await fetch(url, { headers: token ? { Authorization: `Bearer ${token}` } : {}, cache: 'no-store' });
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return r.arrayBuffer();
}

const refs = new Map(); // refKey -> {id, raw}

self.onmessage = async (ev) => {
  const { id, op, url, token, field, comp, fields, refKey, refId, key } = ev.data;
  let ref = null;
  try {
    if (refKey !== undefined) {
      if (ev.data.ref) refs.set(refKey, { id: refId, raw: ev.data.ref });
      const r = refs.get(refKey);
      if (!r || r.id !== refId) throw new Error('reference geometry missing in the worker');
      ref = r.raw;
    }
    const t0 = performance.now();
    const buf = op === 'parse' ? ev.data.buf : await load(url, token);
    const t1 = performance.now();
    const d = op === 'range' ? await parseVtp(buf, { fieldsOnly: true, fields: [field] })
      : await parseVtp(buf, { ref: ref || null, fields: fields || null });
    const t2 = performance.now();
    if (op === 'range') {
      const a = fieldArray(d, field);
      self.postMessage({ id, range: a ? arrayRange(a, comp) : null });
      return;
    }
    d.groups = d.sameGeometry ? null : groupCells(d);
    d.timing = { fetch: t1 - t0, parse: t2 - t1, group: performance.now() - t2 };
    const bufs = new Set();
    const add = (x) => { if (x && x.buffer) bufs.add(x.buffer); };
    add(d.points); add(d.normals);
    for (const a of [...Object.values(d.pointData), ...Object.values(d.cellData)]) { add(a.data); if (a.lazy) add(a.lazy.raw); }
    for (const g of d.groups || []) { add(g.index); add(g.cellOf); }
    for (const r of Object.values(d.geomRaw || {})) add(r);
    const polys = d.polys, P = d.filePoints;
    delete d.verts; delete d.lines; delete d.polys; delete d.filePoints; // grouped: not needed by the page
    // whether the polygons close (closure.js), sent after the piece: {id, closure}
    d.closureNext = !d.sameGeometry && !!polys && polys.n > 0 && polys.conn.length <= CLOSURE_MAX;
    // (the polygons' stored bytes compared, or copied, before they are sent with the piece)
    let t = null, keep = null;
    if (d.closureNext && key !== undefined && d.geomRaw && d.geomRaw['Polys.connectivity'] && d.geomRaw['Polys.offsets']) {
      const conn = d.geomRaw['Polys.connectivity'], offs = d.geomRaw['Polys.offsets'];
      t = topos.get(key);
      if (!(t && sameBytes(conn, t.conn) && sameBytes(offs, t.offs))) { t = null; keep = { conn: conn.slice(), offs: offs.slice() }; }
    }
    self.postMessage({ id, piece: d }, [...bufs]);
    if (d.closureNext) {
      const c = t ? closureAgain(P, polys, t.topo) : surfaceClosure(P, polys);
      if (c && keep) topos.set(key, { ...keep, topo: c.topo });
      if (c) delete c.topo;
      self.postMessage({ id, closure: c }, c ? [c.volumes.buffer, c.edges.buffer, c.parts.buffer] : []);
    }
  } catch (err) {
    self.postMessage({ id, error: err.message || String(err) });
  }
};
