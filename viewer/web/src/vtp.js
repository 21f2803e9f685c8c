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

// Parses one .vtp (ArrayBuffer).  Returns {nPoints, points: Float32Array (x,y,z), bounds,
// normals: Float32Array|null, pointData: {name: {data, comps, type}}, cellData: {...},
// verts, lines, polys: {offsets: Int32Array, conn: Int32Array, n}}.
export async function parseVtp(buffer) {
  const u8 = new Uint8Array(buffer);
  // The XML head: everything before the appended data's '_' marker.
  const limit = Math.min(u8.length, 1 << 20);
  let headEnd = u8.length;
  const probe = new TextDecoder('latin1').decode(u8.subarray(0, limit));
  const ad = probe.indexOf('<AppendedData');
  let bin = null;
  if (ad >= 0) {
    const us = probe.indexOf('_', probe.indexOf('>', ad));
    if (us < 0) throw new Error('AppendedData without its "_" marker');
    headEnd = ad;
    bin = u8.subarray(us + 1);
  }
  const head = ad >= 0 ? probe.slice(0, headEnd) : new TextDecoder('latin1').decode(u8);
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
  const readArrays = async (body) => {
    const out = [];
    const pending = [];
    const later = [];
    for (const m of body.matchAll(/<DataArray\b([^>]*?)(\/>|>([\s\S]*?)<\/DataArray>)/g)) {
      const a = attrs(m[1]);
      let bytes;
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
  const res = { counts, nPoints: counts.points, normals: null, pointData: {}, cellData: {} };
  const pts = section('Points');
  const pArr = pts ? await readArrays(pts.body) : [];
  const P = pArr.length ? narrow(pArr[0].data) : new Float64Array(0);
  res.points = Float32Array.from(P);
  const bounds = [Infinity, -Infinity, Infinity, -Infinity, Infinity, -Infinity];
  for (let i = 0; i < P.length; i += 3) {
    for (let k = 0; k < 3; k++) {
      const v = P[i + k];
      if (v < bounds[2 * k]) bounds[2 * k] = v;
      if (v > bounds[2 * k + 1]) bounds[2 * k + 1] = v;
    }
  }
  res.bounds = bounds;
  const pd = section('PointData');
  if (pd) {
    const na = attrs(pd.open).Normals;
    for (const a of await readArrays(pd.body)) {
      const d = narrow(a.data);
      if (a.name === na && a.comps === 3) res.normals = d instanceof Float32Array ? d : Float32Array.from(d);
      res.pointData[a.name] = { data: d, comps: a.comps, type: a.type };
    }
  }
  const cd = section('CellData');
  if (cd) for (const a of await readArrays(cd.body)) res.cellData[a.name] = { data: narrow(a.data), comps: a.comps, type: a.type };
  for (const kind of ['Verts', 'Lines', 'Polys']) {
    const s = section(kind);
    const key = kind.toLowerCase();
    res[key] = { offsets: new Int32Array(0), conn: new Int32Array(0), n: 0 };
    if (!s) continue;
    const arrs = await readArrays(s.body);
    const conn = arrs.find((a) => a.name === 'connectivity');
    const offs = arrs.find((a) => a.name === 'offsets');
    if (!conn || !offs) continue;
    res[key] = { offsets: asInt32(narrow(offs.data, 'index')), conn: asInt32(narrow(conn.data, 'index')), n: offs.data.length };
  }
  return res;
}
