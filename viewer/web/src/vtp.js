// A reader of the VTK XML PolyData pieces that insitu writes (docs/formats.md): appended raw
// binary, UInt32/UInt64 headers, optionally vtkZLibDataCompressor blocks (fflate).  Also reads
// uncompressed files and inline binary/ascii arrays as VTK writes them.  Little-endian only
// (the byte order is checked).
import { unzlibSync } from 'fflate';

const TYPES = {
  Int8: [Int8Array, 1], UInt8: [Uint8Array, 1], Int16: [Int16Array, 2], UInt16: [Uint16Array, 2],
  Int32: [Int32Array, 4], UInt32: [Uint32Array, 4], Int64: [BigInt64Array, 8],
  UInt64: [BigUint64Array, 8], Float32: [Float32Array, 4], Float64: [Float64Array, 8],
};

function attrs(tag) {
  const a = {};
  for (const m of tag.matchAll(/([A-Za-z_][\w.-]*)\s*=\s*"([^"]*)"/g)) a[m[1]] = m[2];
  return a;
}

function readHeaderWord(dv, off, h64) {
  return h64 ? Number(dv.getBigUint64(off, true)) : dv.getUint32(off, true);
}

// zlib streams inflated by fflate, into out (the exact-size destination).  The browser's own
// DecompressionStream (native = true) was measured 2.5 times slower on these 64 KiB blocks (one
// stream per block) in chromium's workers, so it is left off.
const native = false;
async function inflateInto(src, out) {
  if (!native) { unzlibSync(src, { out }); return; }
  const ab = await new Response(new Blob([src]).stream().pipeThrough(new DecompressionStream('deflate'))).arrayBuffer();
  out.set(new Uint8Array(ab));
}

// Bytes of one appended array starting at byte `off` of `bin` (a Uint8Array); compressed
// blocks are queued on `pending` (promises) and filled in when they resolve.
function arrayBytes(bin, off, h64, zlib, pending) {
  const dv = new DataView(bin.buffer, bin.byteOffset, bin.byteLength);
  const w = h64 ? 8 : 4;
  if (!zlib) {
    const n = readHeaderWord(dv, off, h64);
    return bin.subarray(off + w, off + w + n);
  }
  const nb = readHeaderWord(dv, off, h64);
  const bs = readHeaderWord(dv, off + w, h64);
  const last = readHeaderWord(dv, off + 2 * w, h64);
  const total = nb === 0 ? 0 : (last ? (nb - 1) * bs + last : nb * bs);
  const out = new Uint8Array(total);
  let src = off + (3 + nb) * w, dst = 0;
  for (let i = 0; i < nb; i++) {
    const cs = readHeaderWord(dv, off + (3 + i) * w, h64);
    const raw = i === nb - 1 && last ? last : bs;
    const dest = out.subarray(dst, dst + raw), blk = bin.subarray(src, src + cs);
    if (pending) pending.push(inflateInto(blk, dest)); else unzlibSync(blk, { out: dest });
    src += cs;
    dst += raw;
  }
  return out;
}

// The bytes of one appended array as stored (header and compressed blocks), for comparing
// two files' arrays without inflating them.
function rawBytes(bin, off, h64, zlib) {
  const dv = new DataView(bin.buffer, bin.byteOffset, bin.byteLength);
  const w = h64 ? 8 : 4;
  if (!zlib) return bin.subarray(off, off + w + readHeaderWord(dv, off, h64));
  const nb = readHeaderWord(dv, off, h64);
  let end = off + (3 + nb) * w;
  for (let i = 0; i < nb; i++) end += readHeaderWord(dv, off + (3 + i) * w, h64);
  return bin.subarray(off, end);
}

export function sameBytes(a, b) {
  if (!a || !b || a.length !== b.length) return false;
  let i = 0;
  const n = a.length;
  if ((a.byteOffset & 3) === (b.byteOffset & 3)) {
    // four bytes at a time where both are aligned alike
    while (i < n && ((a.byteOffset + i) & 3)) { if (a[i] !== b[i]) return false; i++; }
    const w = (n - i) >> 2;
    const wa = new Uint32Array(a.buffer, a.byteOffset + i, w), wb = new Uint32Array(b.buffer, b.byteOffset + i, w);
    for (let k = 0; k < w; k++) if (wa[k] !== wb[k]) return false;
    i += 4 * w;
  }
  for (; i < n; i++) if (a[i] !== b[i]) return false;
  return true;
}

function typed(bytes, type) {
  const t = TYPES[type];
  if (!t) throw new Error(`unsupported array type ${type}`);
  const [T, size] = t;
  const n = Math.floor(bytes.byteLength / size);
  if (bytes.byteOffset % size === 0) return new T(bytes.buffer, bytes.byteOffset, n);
  // copy into an aligned buffer
  const copy = new Uint8Array(n * size);
  copy.set(bytes.subarray(0, n * size));
  return new T(copy.buffer);
}

// To a plain JS typed array usable by WebGL: Int64 -> Int32 (cell indices, the low words: the
// library's indices are < 2^31) or Float64 (other integers).
function narrow(a, kind) {
  if (a instanceof BigInt64Array || a instanceof BigUint64Array) {
    const n = a.length;
    const w = new Int32Array(a.buffer, a.byteOffset, 2 * n);
    if (kind === 'index') {
      const o = new Int32Array(n);
      for (let i = 0; i < n; i++) o[i] = w[2 * i];
      return o;
    }
    const uw = new Uint32Array(a.buffer, a.byteOffset, 2 * n);
    const o = new Float64Array(n);
    for (let i = 0; i < n; i++) o[i] = uw[2 * i] + w[2 * i + 1] * 4294967296;
    return o;
  }
  return a;
}

const asInt32 = (a) => (a instanceof Int32Array ? a : Int32Array.from(a));

// First index at or after `from` of the ASCII string s in the bytes u8, or -1.
function indexOfAscii(u8, s, from) {
  const c0 = s.charCodeAt(0), n = s.length;
  for (let i = u8.indexOf(c0, from); i >= 0 && i + n <= u8.length; i = u8.indexOf(c0, i + 1)) {
    let k = 1;
    while (k < n && u8[i + k] === s.charCodeAt(k)) k++;
    if (k === n) return i;
  }
  return -1;
}

// Parses one .vtp (ArrayBuffer).  Returns {nPoints, points: Float32Array (x,y,z), bounds,
// normals: Float32Array|null, pointData: {name: {data, comps, type}}, cellData: {...},
// verts, lines, polys: {offsets: Int32Array, conn: Int32Array, n}, geomRaw}.
// The geometry is the points, the normals, the `material` cell array and the cells'
// connectivity and offsets; geomRaw holds their bytes as stored (copies; null unless all are
// appended).  Options:
//  - ref: the geomRaw of another piece; when this file's geometry has the same bytes it is not
//    read: the result has sameGeometry = true and points, normals, material and cells left out
//    (a mesh that does not move between states is read once);
//  - fieldsOnly: the points, normals and cells are not read (for a field's range);
//  - fields: the point and cell arrays to read now ('p:NAME', 'c:NAME'); the others keep their
//    stored bytes (a copy) and are read when first asked for (arrayData).  Default: all.
export async function parseVtp(buffer, { ref = null, fieldsOnly = false, fields = null } = {}) {
  const u8 = new Uint8Array(buffer);
  // The XML head: everything before the appended data's '_' marker, found in the bytes (the
  // binary after it is never decoded as text).
  const ad = indexOfAscii(u8, '<AppendedData', 0);
  let bin = null;
  if (ad >= 0) {
    const gt = indexOfAscii(u8, '>', ad);
    const us = gt < 0 ? -1 : indexOfAscii(u8, '_', gt);
    if (us < 0) throw new Error('AppendedData without its "_" marker');
    bin = u8.subarray(us + 1);
  }
  const head = new TextDecoder('latin1').decode(ad >= 0 ? u8.subarray(0, ad) : u8);
  const vf = head.match(/<VTKFile\b[^>]*>/);
  if (!vf) throw new Error('not a VTK XML file');
  const fa = attrs(vf[0]);
  if (fa.type !== 'PolyData') throw new Error(`not PolyData: ${fa.type}`);
  if (fa.byte_order && fa.byte_order !== 'LittleEndian') throw new Error('big-endian files are not read');
  const h64 = (fa.header_type || 'UInt32') === 'UInt64';
  const zlib = fa.compressor === 'vtkZLibDataCompressor';
  if (fa.compressor && !zlib) throw new Error(`unsupported compressor ${fa.compressor}`);
  const pm = head.match(/<Piece\b[^>]*>/);
  if (!pm) throw new Error('no Piece');
  const pa = attrs(pm[0]);
  const counts = {
    points: +pa.NumberOfPoints || 0, verts: +pa.NumberOfVerts || 0, lines: +pa.NumberOfLines || 0,
    strips: +pa.NumberOfStrips || 0, polys: +pa.NumberOfPolys || 0,
  };
  // Each section's DataArrays.
  const section = (name) => {
    const m = head.match(new RegExp(`<${name}\\b[^>]*?(/>|>([\\s\\S]*?)</${name}>)`));
    return m ? { open: m[0], body: m[2] || '' } : null;
  };
  const arraysOf = (name) => {
    const s = section(name);
    if (!s) return { s: null, list: [] };
    const list = [...s.body.matchAll(/<DataArray\b([^>]*?)(\/>|>([\s\S]*?)<\/DataArray>)/g)].map((m) => ({ m, a: attrs(m[1]) }));
    return { s, list };
  };
  const SECTIONS = ['Points', 'PointData', 'CellData', 'Verts', 'Lines', 'Polys'];
  const sec = {};
  for (const n of SECTIONS) sec[n] = arraysOf(n);
  const normalsName = sec.PointData.s ? attrs(sec.PointData.s.open).Normals : undefined;
  // the geometry's arrays, by key
  const geom = new Map();
  sec.Points.list.slice(0, 1).forEach((x) => geom.set('Points', x));
  for (const x of sec.PointData.list) if (x.a.Name === normalsName && +(x.a.NumberOfComponents || 1) === 3) geom.set('Normals', x);
  for (const x of sec.CellData.list) if (x.a.Name === 'material') geom.set('material', x);
  for (const n of ['Verts', 'Lines', 'Polys']) for (const x of sec[n].list) if (x.a.Name === 'connectivity' || x.a.Name === 'offsets') geom.set(`${n}.${x.a.Name}`, x);
  let geomRaw = bin && [...geom.values()].every((x) => x.a.format === 'appended') ? {} : null;
  if (geomRaw) for (const [k, x] of geom) geomRaw[k] = rawBytes(bin, +x.a.offset, h64, zlib);
  const same = !!(geomRaw && ref && Object.keys(ref).length === geom.size && [...geom.keys()].every((k) => sameBytes(geomRaw[k], ref[k])));
  const skip = new Set(same ? geom.values() : fieldsOnly ? [...geom].filter(([k]) => k !== 'material').map(([, x]) => x) : []);
  const geomSet = new Set(geom.values());
  const readArrays = async (list, prefix) => {
    const out = [];
    const pending = [];
    const later = [];
    for (const x of list) {
      if (skip.has(x)) continue;
      const { m, a } = x;
      let bytes;
      if (a.format === 'appended' && fields && prefix && !geomSet.has(x) && !fields.includes(prefix + a.Name)) {
        // read when asked for
        if (!bin) throw new Error('appended array without AppendedData');
        out.push({ name: a.Name, type: a.type, comps: +(a.NumberOfComponents || 1), data: null, lazy: { raw: rawBytes(bin, +a.offset, h64, zlib).slice(), h64, zlib } });
        continue;
      }
      if (a.format === 'appended') {
        if (!bin) throw new Error('appended array without AppendedData');
        bytes = arrayBytes(bin, +a.offset, h64, zlib, pending);
      } else if (a.format === 'binary') {
        const raw = Uint8Array.from(atob((m[3] || '').trim()), (c) => c.charCodeAt(0));
        bytes = arrayBytes(raw, 0, h64, zlib);
      } else {
        const vals = (m[3] || '').trim().split(/\s+/).filter((s) => s.length).map(Number);
        const T = TYPES[a.type] ? TYPES[a.type][0] : Float64Array;
        const arr = T === BigInt64Array || T === BigUint64Array ? Float64Array.from(vals) : T.from(vals);
        out.push({ name: a.Name, type: a.type, comps: +(a.NumberOfComponents || 1), data: arr });
        continue;
      }
      const entry = { name: a.Name, type: a.type, comps: +(a.NumberOfComponents || 1), data: null };
      later.push([entry, bytes]);
      out.push(entry);
    }
    await Promise.all(pending);
    for (const [entry, bytes] of later) entry.data = typed(bytes, entry.type);
    return out;
  };
  const res = { counts, nPoints: counts.points, normals: null, pointData: {}, cellData: {}, sameGeometry: same, geomRaw: null };
  for (const a of await readArrays(sec.PointData.list, 'p:')) {
    if (a.lazy) { res.pointData[a.name] = a; continue; }
    const d = narrow(a.data);
    if (a.name === normalsName && a.comps === 3) res.normals = d instanceof Float32Array ? d : Float32Array.from(d);
    res.pointData[a.name] = { data: d, comps: a.comps, type: a.type };
  }
  for (const a of await readArrays(sec.CellData.list, 'c:')) res.cellData[a.name] = a.lazy ? a : { data: narrow(a.data), comps: a.comps, type: a.type };
  if (same || fieldsOnly) return res;
  // copies of the geometry's stored bytes (the file's buffer is dropped)
  if (geomRaw) for (const k of Object.keys(geomRaw)) geomRaw[k] = geomRaw[k].slice();
  res.geomRaw = geomRaw;
  const pArr = await readArrays(sec.Points.list.slice(0, 1));
  const P = pArr.length ? narrow(pArr[0].data) : new Float64Array(0);
  res.points = Float32Array.from(P);
  res.filePoints = P; // as in the file (for the surface's closure, in the worker)
  const bounds = [Infinity, -Infinity, Infinity, -Infinity, Infinity, -Infinity];
  for (let i = 0; i < P.length; i += 3) {
    for (let k = 0; k < 3; k++) {
      const v = P[i + k];
      if (v < bounds[2 * k]) bounds[2 * k] = v;
      if (v > bounds[2 * k + 1]) bounds[2 * k + 1] = v;
    }
  }
  res.bounds = bounds;
  for (const kind of ['Verts', 'Lines', 'Polys']) {
    const key = kind.toLowerCase();
    res[key] = { offsets: new Int32Array(0), conn: new Int32Array(0), n: 0 };
    const arrs = await readArrays(sec[kind].list);
    const conn = arrs.find((a) => a.name === 'connectivity');
    const offs = arrs.find((a) => a.name === 'offsets');
    if (!conn || !offs) continue;
    res[key] = { offsets: asInt32(narrow(offs.data, 'index')), conn: asInt32(narrow(conn.data, 'index')), n: offs.data.length };
  }
  return res;
}

// The values of a point or cell array of parseVtp's result, read from its stored bytes the
// first time when parseVtp left it for later.
export function arrayData(entry) {
  if (entry.data === null && entry.lazy) {
    const { raw, h64, zlib } = entry.lazy;
    entry.data = narrow(typed(arrayBytes(raw, 0, h64, zlib, null), entry.type));
    entry.lazy = null;
  }
  return entry.data;
}
