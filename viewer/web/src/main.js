// The insitu-view page: lists the extract database (GET /api/index), reads each step's
// pieces (one .vtp per rank, /data/...) and draws them with three.js.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import * as cm from './colormap.js';
import { fieldArray, thetaOf, arrayRange } from './geom.js';
import { closedSurface } from './closure.js';

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get('token') || '';
// States read ahead while one is shown: 3 for states under 3e5 triangles, else 1; kept per
// extract: those, the shown one and the one before.
const AHEAD_SMALL = 3, SMALL_TRIS = 300000;
let ahead = 1;
const cacheStates = () => ahead + 2;
// Geometry shared between states when its stored bytes are the same (&share=0 turns it off:
// every piece read and uploaded whole, as for a mesh that moves).
const SHARE = new URLSearchParams(location.search).get('share') !== '0';

// ---------------------------------------------------------------- fetching

async function get(path, kind) {
  const headers = token ? { Authorization: `Bearer ${token}` } : {};
  const r = await fetch(path, { headers, cache: 'no-store' });
  if (!r.ok) throw new Error(`${path}: HTTP ${r.status}`);
  return kind === 'json' ? r.json() : kind === 'text' ? r.text() : r.arrayBuffer();
}
const dataUrl = (rel) => '/data/' + rel.split('/').map(encodeURIComponent).join('/');

// Time spent per stage (ms, summed over pieces; fetches overlap), for the benchmark.
const T = { fetch: 0, build: 0, color: 0, render: 0, pieces: 0, sharedPieces: 0 }; // fetch: fetch + read (workers)

// The workers that fetch and read the pieces (worker.js), as many as the machine has cores
// (2 to 4), each with up to 2 jobs at once (one fetching while the other is read: a fetch
// mostly waits); jobs wait in a queue for a free one.  A piece's job may carry a reference
// geometry (the stored bytes of the last piece read of its extract and rank, e.geoRef): each
// worker keeps the last one it was sent per key (extract and rank), so the bytes are posted
// (copied) to a worker only when its copy is not that reference; a job goes preferably to a
// worker that has its reference.
const NWORKERS = Math.max(2, Math.min(4, navigator.hardwareConcurrency || 2));
const PER_WORKER = 2;
const pool = [];
const jobs = [];
let jobId = 0;
function assign(w, j) {
  const msg = j.msg;
  if (j.ref) {
    msg.refKey = j.ref.key; msg.refId = j.ref.id;
    if (w.refs.get(j.ref.key) !== j.ref.id) { msg.ref = j.ref.raw; w.refs.set(j.ref.key, j.ref.id); } else msg.ref = null;
  }
  w.jobs.set(msg.id, j);
  w.postMessage(msg, j.transfer || []);
}
function pump() {
  for (let round = 0; round < PER_WORKER; round++) {
    for (const w of pool) {
      if (w.jobs.size > round || !jobs.length) continue;
      // the first job whose reference this worker has (or that has none), else the first
      let k = jobs.findIndex((j) => !j.ref || w.refs.get(j.ref.key) === j.ref.id);
      if (k < 0) k = 0;
      assign(w, jobs.splice(k, 1)[0]);
    }
  }
}
for (let i = 0; i < NWORKERS; i++) {
  const w = new Worker('worker.js');
  w.jobs = new Map();
  w.refs = new Map(); // key -> id of the reference geometry this worker holds
  w.onmessage = (ev) => {
    if (ev.data.closure !== undefined) { closureArrived(ev.data.id, ev.data.closure); return; }
    if (ev.data.error && !w.jobs.has(ev.data.id)) closureWait.delete(ev.data.id); // the piece's closure failed
    const j = w.jobs.get(ev.data.id);
    w.jobs.delete(ev.data.id);
    if (j) { if (ev.data.error) j.reject(new Error(ev.data.error)); else j.resolve(ev.data); }
    pump();
  };
  w.onerror = (ev) => {
    const failed = [...w.jobs.values()];
    w.jobs.clear();
    for (const j of failed) j.reject(new Error(ev.message || 'worker error'));
    pump();
  };
  pool.push(w);
}
// ref: {key, id, raw} (a reference geometry, see above) or null
function work(msg, transfer, ref = null) {
  return new Promise((resolve, reject) => {
    jobs.push({ msg: { ...msg, id: ++jobId, token }, resolve, reject, transfer, ref });
    pump();
  });
}

// ---------------------------------------------------------------- state

const S = {
  index: null,
  extracts: [], // {name, steps, pointArrays, cellArrays, visible, states: Map, shown, stepAt}
  times: [],
  ti: 0,
  field: '', // '' (material colours) | 'p:NAME' | 'c:NAME'
  component: 'mag',
  cmap: 'viridis',
  rangeMode: 'step',
  range: [0, 1],
  allRanges: new Map(), // field|component -> [lo, hi] over all steps
  cutoffOn: false,
  cutoff: 0.1,
  materials: new Set(),
  ranks: new Set(),
  hiddenMaterials: new Set(),
  hiddenRanks: new Set(),
  playing: false,
  rate: 5,
  pending: new Set(),
  scenes: [],
  fitted: false,
  shownCount: 0, // states shown (for tests and benchmarks)
};

// ---------------------------------------------------------------- three.js

const container = $('view3d');
// Colours go to the screen as they are computed (as in the library's frames): no colour
// management, so a colour map's bytes are the bytes shown.
THREE.ColorManagement.enabled = false;
// Multisampling costs much in software GL (no GPU): off unless the address asks (&aa=1).
const antialias = new URLSearchParams(location.search).get('aa') === '1';
// The drawing buffer is not preserved (a copy per frame); pixels are read right after a render.
const renderer = new THREE.WebGLRenderer({ antialias, preserveDrawingBuffer: false });
renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
renderer.setPixelRatio(1);
renderer.setClearColor(new THREE.Color(0.1, 0.11, 0.13), 1);
container.appendChild(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(28, 1, 0.01, 1000);
camera.up.set(0, 0, 1);
camera.position.set(1, -1.6, 0.9);
scene.add(camera);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = false;
controls.screenSpacePanning = true;
controls.addEventListener('change', () => requestRender());

// ---------------------------------------------------------------- level of detail
// While the camera moves, a state of more than LOD_TRIS triangles is drawn coarser: vertex
// clustering (points snapped to a grid, triangles whose corners fall into fewer than three
// cells dropped), each cell represented by one of its own points, so the coarse index reuses
// the piece's points, normals and colours; and at half the resolution.  The full geometry is
// drawn again when the mouse is released.
const LOD_TRIS = Math.max(1000, +new URLSearchParams(location.search).get('lod') || 30000);
let lodOn = false;
function visibleTris() {
  let n = 0;
  for (const e of S.extracts) {
    if (!e.visible || !e.shownState) continue;
    for (const p of e.shownState.pieces) if (p && !S.hiddenRanks.has(p.rank)) for (const m of p.meshes) if (m.kind === 'tri' && !S.hiddenMaterials.has(m.material)) n += m.prims;
  }
  return n;
}
function lodGeometry(p, m, h, org) {
  const gr = m.g;
  if (gr.lod && gr.lod.h === h) return gr.lod.geom;
  const P = p.d.points, idx = gr.index;
  const cell = new Map();
  const rep = new Int32Array(p.d.nPoints).fill(-1);
  const out = new Uint32Array(idx.length);
  let o = 0;
  const cl = (v) => {
    if (rep[v] >= 0) return rep[v];
    // cells counted from the visible box's corner: at most sqrt(LOD_TRIS) + 1 along each axis
    const key = (Math.floor((P[3 * v] - org.x) / h) * 4096 + Math.floor((P[3 * v + 1] - org.y) / h)) * 4096 + Math.floor((P[3 * v + 2] - org.z) / h);
    let r = cell.get(key);
    if (r === undefined) { r = v; cell.set(key, v); }
    rep[v] = r;
    return r;
  };
  for (let i = 0; i < idx.length; i += 3) {
    const a = cl(idx[i]), b = cl(idx[i + 1]), c = cl(idx[i + 2]);
    if (a === b || b === c || a === c) continue;
    out[o++] = a; out[o++] = b; out[o++] = c;
  }
  const g = new THREE.BufferGeometry();
  for (const name of ['position', 'normal']) g.setAttribute(name, gr.geom.getAttribute(name));
  g.setIndex(new THREE.BufferAttribute(out.slice(0, o), 1));
  if (gr.lod) gr.lod.geom.dispose();
  gr.lod = { h, geom: g, prims: o / 3 };
  return g;
}
function setLod(on) {
  if (on === lodOn) return;
  lodOn = on;
  const n = on ? visibleTris() : 0;
  if (on && n <= LOD_TRIS) { lodOn = false; return; }
  const box = visibleBox();
  const diag = box.isEmpty() ? 1 : box.getSize(new THREE.Vector3()).length();
  const h = diag / Math.sqrt(LOD_TRIS);
  renderer.setPixelRatio(on ? 0.5 : 1);
  resize();
  for (const e of S.extracts) {
    if (!e.shownState) continue;
    for (const p of e.shownState.pieces) {
      if (!p) continue;
      for (const m of p.meshes) {
        if (m.kind !== 'tri') continue;
        if (on && m.obj.geometry === m.g.geom && m.prims > 1000) {
          const g = lodGeometry(p, m, h, box.min);
          const col = m.g.geom.getAttribute('color');
          if (col) g.setAttribute('color', col); else g.deleteAttribute('color');
          m.obj.geometry = g;
        } else if (!on && m.g.lod && m.obj.geometry === m.g.lod.geom) {
          m.obj.geometry = m.g.geom;
        }
      }
    }
  }
  requestRender();
}
controls.addEventListener('start', () => setLod(true));
controls.addEventListener('end', () => setLod(false));

// ---------------------------------------------------------------- back faces
// A closed surface seen from outside shows only its front faces: the back faces of an
// extract are left out (culled) when its polygons shown are closed and outward (closure.js:
// every piece's closure known, no material of its polygons hidden, no piece missing or hidden
// but whole parts), the camera is outside their bounding box and the near plane in front of
// it; else (open surfaces: cut planes, isosurfaces ending at the boundary, a rank or
// material hidden; the camera inside) both sides are drawn.  Not for the coarse geometry drawn
// while the camera moves.  &cull=0 draws both sides always.
let cullOn = new URLSearchParams(location.search).get('cull') !== '0';
const closureWait = new Map(); // worker job id -> the base whose closure it computes
function closureArrived(id, c) {
  const b = closureWait.get(id);
  if (!b) return;
  closureWait.delete(id);
  b.closure = c;
  requestRender();
}
// the twin of a polygon material with the other side setting
function sided(mat, cull) {
  const want = cull ? THREE.FrontSide : THREE.DoubleSide;
  if (mat.side === want) return mat;
  if (!mat.userData.twin) {
    const t = mat.clone();
    t.side = want;
    t.userData = { twin: mat };
    mat.userData.twin = t;
  }
  return mat.userData.twin;
}
function extractClosed(e) {
  const st = e.shownState;
  if (!cullOn || !e.visible || !st || !st.complete) return false;
  const cs = [];
  for (const p of st.pieces) {
    if (!p || S.hiddenRanks.has(p.rank)) continue;
    let tri = false;
    for (const m of p.meshes) if (m.kind === 'tri') { tri = true; if (S.hiddenMaterials.has(m.material)) return false; }
    if (!tri) continue;
    if (!p.base.closure) return false; // not known yet, or too large to look at
    cs.push(p.base.closure);
  }
  if (!cs.length) return false;
  const memo = e.closedMemo;
  if (memo && memo.list.length === cs.length && memo.list.every((c, i) => c === cs[i])) return memo.closed;
  e.closedMemo = { list: cs, closed: closedSurface(cs) };
  return e.closedMemo.closed;
}
const corner = new THREE.Vector3();
function cameraOutside(e) {
  const box = new THREE.Box3();
  for (const p of e.shownState.pieces) {
    if (!p || S.hiddenRanks.has(p.rank) || !(p.d.bounds[0] <= p.d.bounds[1])) continue;
    box.expandByPoint(corner.set(p.d.bounds[0], p.d.bounds[2], p.d.bounds[4]));
    box.expandByPoint(corner.set(p.d.bounds[1], p.d.bounds[3], p.d.bounds[5]));
  }
  if (box.isEmpty() || box.containsPoint(camera.position)) return false;
  camera.updateMatrixWorld();
  for (let k = 0; k < 8; k++) {
    corner.set(k & 1 ? box.max.x : box.min.x, k & 2 ? box.max.y : box.min.y, k & 4 ? box.max.z : box.min.z).applyMatrix4(camera.matrixWorldInverse);
    if (-corner.z <= camera.near) return false;
  }
  return true;
}
function applySides() {
  for (const e of S.extracts) {
    const st = e.shownState;
    if (!st) continue;
    const cull = extractClosed(e) && cameraOutside(e);
    for (const p of st.pieces) {
      if (!p) continue;
      for (const m of p.meshes) {
        if (m.kind !== 'tri') continue;
        const coarse = m.g.lod && m.obj.geometry === m.g.lod.geom;
        m.obj.material = sided(m.obj.material, cull && !coarse);
      }
    }
  }
}

// Frames are drawn on demand only: at the next animation frame after something changed, once
// however many changes came before it (and not again if drawn meanwhile).
let renderQueued = false;
let frames = 0;
let drawnStates = 0, lastDrawn = ''; // states drawn (each counted at its first frame)
let frameWaiters = [];
function renderNow() {
  renderQueued = false;
  const t0 = performance.now();
  updateClip();
  applySides();
  renderer.render(scene, camera);
  T.render += performance.now() - t0;
  frames++;
  const sig = S.ti + ':' + S.extracts.map((e) => (e.visible ? e.shown : -1)).join(',');
  if (sig !== lastDrawn) { lastDrawn = sig; drawnStates++; }
  const w = frameWaiters;
  frameWaiters = [];
  for (const f of w) f();
}
function requestRender() {
  if (renderQueued) return;
  renderQueued = true;
  requestAnimationFrame(() => { if (renderQueued) renderNow(); });
}
// Resolves after the next frame is drawn (one is requested).
function nextFrame() {
  return new Promise((res) => { frameWaiters.push(res); requestRender(); });
}
function resize() {
  const w = container.clientWidth, h = container.clientHeight;
  renderer.setSize(w, h, true);
  camera.aspect = w / Math.max(1, h);
  camera.updateProjectionMatrix();
  requestRender();
}
window.addEventListener('resize', resize);

// Near/far from the visible bounds, so large and small models both draw.
let sceneSphere = new THREE.Sphere(new THREE.Vector3(), 1);
function updateClip() {
  const d = camera.position.distanceTo(sceneSphere.center);
  const r = Math.max(sceneSphere.radius, 1e-9);
  camera.near = Math.max(d - r * 1.5, r * 1e-3);
  camera.far = d + r * 1.5;
  camera.updateProjectionMatrix();
}

// ---------------------------------------------------------------- building pieces

// Polygons are lit per vertex (Gouraud) by a headlight along the view axis, both sides alike:
// ambient 0.2 + diffuse 0.8 |n.z| (n in eye space), the library's default light; the fragment
// shader only writes the interpolated colour, which keeps software GL (no GPU) fast.
const LIT_VS = `
uniform vec3 uColor;
varying vec3 vColor;
void main() {
  vec3 n = normalize(normalMatrix * normal);
#ifdef USE_COLOR
  vec3 base = color;
#else
  vec3 base = uColor;
#endif
  vColor = base * (0.2 + 0.8 * abs(n.z));
  gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
}`;
const LIT_FS = `
varying vec3 vColor;
void main() { gl_FragColor = vec4(vColor, 1.0); }`;
function litMaterial(color, vertexColors) {
  return new THREE.ShaderMaterial({ vertexShader: LIT_VS, fragmentShader: LIT_FS, vertexColors, side: THREE.DoubleSide,
    uniforms: { uColor: { value: color || new THREE.Color(1, 1, 1) } } });
}

const SOLID_MAT = new Map(); // material id -> three material (no vertex colours)
function solidMaterial(kind, id) {
  const key = `${kind}:${id}`;
  if (!SOLID_MAT.has(key)) {
    const c = cm.materialColor(id);
    const color = new THREE.Color(c[0], c[1], c[2]);
    SOLID_MAT.set(key, kind === 'tri' ? litMaterial(color, false)
      : kind === 'line' ? new THREE.LineBasicMaterial({ color })
        : new THREE.PointsMaterial({ color, size: 4, sizeAttenuation: false }));
  }
  return SOLID_MAT.get(key);
}
const VC_MAT = {
  tri: litMaterial(null, true),
  line: new THREE.LineBasicMaterial({ vertexColors: true }),
  point: new THREE.PointsMaterial({ vertexColors: true, size: 4, sizeAttenuation: false }),
};

// A piece's geometry, shared by the states whose pieces of the same rank have the same stored
// geometry bytes (a mesh that does not move): the points and normals, and per group of cells
// (kind and material, grouped by the worker) one BufferGeometry over them, with the colour
// attribute of the state shown and, made when first needed, the per-cell (flat) and coarse
// (LOD) geometries.  So the next state of a fixed mesh uploads only its colours and builds no
// geometry.  Counted references: the pieces that use it and the extract's reference for the
// next pieces' comparison (e.geoRef).
function buildBase(d) {
  const position = new THREE.BufferAttribute(d.points, 3);
  let normal = d.normals ? new THREE.BufferAttribute(d.normals, 3) : null;
  const groups = [];
  for (const f of d.groups) {
    const geom = new THREE.BufferGeometry();
    geom.setAttribute('position', position);
    geom.setIndex(new THREE.BufferAttribute(f.index, 1));
    if (f.kind === 'tri') {
      if (!normal) {
        // no written normals: computed once from these triangles
        geom.computeVertexNormals();
        normal = geom.getAttribute('normal');
      }
      geom.setAttribute('normal', normal);
    }
    groups.push({ kind: f.kind, material: f.material, cells: f.cells, prims: f.prims, geom, index: f.index, cellOf: f.cellOf, flat: null, lod: null });
  }
  const g = { d: { points: d.points, normals: d.normals, bounds: d.bounds, nPoints: d.nPoints, material: d.cellData.material || null }, groups, colorAttr: null, refs: 0 };
  return g;
}

function releaseBase(b) {
  if (--b.refs > 0) return;
  for (const g of b.groups) {
    g.geom.dispose();
    if (g.flat) g.flat.dispose();
    if (g.lod) g.lod.geom.dispose();
  }
}

// One three.js object per group of cells of the piece's (shared) geometry.
// The caller holds a reference to base for it.
function buildPiece(d, rank, base) {
  if (d.sameGeometry) {
    d.points = base.d.points; d.normals = base.d.normals; d.bounds = base.d.bounds;
    if (base.d.material) d.cellData.material = base.d.material;
  }
  const group = new THREE.Group();
  const meshes = [];
  for (const g of base.groups) {
    const kind = g.kind, m = g.material;
    const obj = kind === 'tri' ? new THREE.Mesh(g.geom, solidMaterial(kind, m))
      : kind === 'line' ? new THREE.LineSegments(g.geom, solidMaterial(kind, m))
        : new THREE.Points(g.geom, solidMaterial(kind, m));
    obj.frustumCulled = false;
    group.add(obj);
    meshes.push({ kind, material: m, cells: g.cells, prims: g.prims, obj, g });
    S.materials.add(m);
  }
  return { rank, d, group, meshes, base };
}

function disposePiece(p) { releaseBase(p.base); }

// ---------------------------------------------------------------- colouring

function stateRange(st, field, comp) {
  const key = `${field}|${comp}`;
  if (st.ranges.has(key)) return st.ranges.get(key);
  let lo = Infinity, hi = -Infinity;
  for (const p of st.pieces) {
    if (!p) continue;
    const a = fieldArray(p.d, field);
    if (!a) continue;
    const [l, h] = arrayRange(a, comp);
    lo = Math.min(lo, l); hi = Math.max(hi, h);
  }
  const r = [lo, hi];
  if (st.complete) st.ranges.set(key, r);
  return r;
}

function currentRange() {
  if (S.rangeMode === 'fixed') return [+$('range-lo').value, +$('range-hi').value];
  if (S.rangeMode === 'all') {
    const r = S.allRanges.get(`${S.field}|${S.component}`);
    if (r) return r;
  }
  let lo = Infinity, hi = -Infinity;
  for (const e of S.extracts) {
    const st = e.shownState;
    if (!e.visible || !st) continue;
    const [l, h] = stateRange(st, S.field, S.component);
    lo = Math.min(lo, l); hi = Math.max(hi, h);
  }
  return [lo, hi];
}

let lut = null, lutKey = '';
function colorOf(theta, lo, hi, out, o) {
  if (!Number.isFinite(theta)) {
    out[o] = 255 * cm.NAN_COLOR[0]; out[o + 1] = 255 * cm.NAN_COLOR[1]; out[o + 2] = 255 * cm.NAN_COLOR[2];
  } else if (S.cutoffOn && theta < S.cutoff) {
    out[o] = out[o + 1] = out[o + 2] = Math.round(255 * cm.NEUTRAL[0]);
  } else {
    const k = Math.round(cm.phiOf(theta, lo, hi) * 1023) * 3;
    out[o] = lut[k]; out[o + 1] = lut[k + 1]; out[o + 2] = lut[k + 2];
  }
}

// Flat (per-cell) geometry of a group: every primitive's corners of its own.
function flatGeometry(p, m) {
  const gr = m.g;
  if (gr.flat) return gr.flat;
  const n = gr.index.length;
  const pos = new Float32Array(3 * n);
  const P = p.d.points;
  for (let i = 0; i < n; i++) { const v = gr.index[i]; pos[3 * i] = P[3 * v]; pos[3 * i + 1] = P[3 * v + 1]; pos[3 * i + 2] = P[3 * v + 2]; }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
  if (m.kind === 'tri') {
    const src = gr.geom.getAttribute('normal').array;
    const nr = new Float32Array(3 * n);
    for (let i = 0; i < n; i++) { const v = gr.index[i]; nr[3 * i] = src[3 * v]; nr[3 * i + 1] = src[3 * v + 1]; nr[3 * i + 2] = src[3 * v + 2]; }
    g.setAttribute('normal', new THREE.BufferAttribute(nr, 3));
  }
  g.setAttribute('color', new THREE.BufferAttribute(new Uint8Array(3 * n), 3, true));
  gr.flat = g;
  return g;
}

function colorizeState(st, range) {
  const [lo, hi] = range;
  const key = `${S.cmap}|${lo}|${hi}`;
  if (key !== lutKey) { lut = cm.makeLut(S.cmap, lo, hi); lutKey = key; }
  for (const p of st.pieces) if (p) colorizePiece(p, lo, hi);
}

function colorizePiece(p, lo, hi) {
  const a = fieldArray(p.d, S.field);
  for (const m of p.meshes) {
    if (!a) {
      m.obj.geometry = m.g.geom;
      m.obj.material = solidMaterial(m.kind, m.material);
      continue;
    }
    m.obj.material = VC_MAT[m.kind];
    if (S.field[0] === 'p') {
      if (!p.base.colorAttr) {
        p.base.colorAttr = new THREE.BufferAttribute(new Uint8Array(3 * p.d.nPoints), 3, true);
      }
      if (m.g.geom.getAttribute('color') !== p.base.colorAttr) m.g.geom.setAttribute('color', p.base.colorAttr);
      m.obj.geometry = m.g.geom;
    } else {
      const g = flatGeometry(p, m);
      const col = g.getAttribute('color');
      const out = col.array;
      const co = m.g.cellOf;
      for (let i = 0; i < co.length; i++) colorOf(thetaOf(a, co[i], S.component), lo, hi, out, 3 * i);
      col.needsUpdate = true;
      m.obj.geometry = g;
    }
  }
  if (a && S.field[0] === 'p' && p.base.colorAttr) {
    const out = p.base.colorAttr.array;
    if (a.comps === 1 && hi > lo) {
      // the common case, as colorOf does it, without a call per point
      const v = a.data, n = p.d.nPoints, span = hi - lo, cut = S.cutoffOn ? S.cutoff : -Infinity;
      const nan = cm.NAN_COLOR.map((c) => 255 * c), grey = Math.round(255 * cm.NEUTRAL[0]);
      for (let i = 0, o = 0; i < n; i++, o += 3) {
        const t = v[i];
        if (!Number.isFinite(t)) { out[o] = nan[0]; out[o + 1] = nan[1]; out[o + 2] = nan[2]; continue; }
        if (t < cut) { out[o] = out[o + 1] = out[o + 2] = grey; continue; }
        let phi = (t - lo) / span;
        if (phi < 0) phi = 0;
        if (phi > 1) phi = 1;
        const k = Math.round(phi * 1023) * 3;
        out[o] = lut[k]; out[o + 1] = lut[k + 1]; out[o + 2] = lut[k + 2];
      }
    } else {
      for (let i = 0; i < p.d.nPoints; i++) colorOf(thetaOf(a, i, S.component), lo, hi, out, 3 * i);
    }
    p.base.colorAttr.needsUpdate = true;
  }
}

function recolorAll() {
  const t0 = performance.now();
  const range = S.field ? currentRange() : [0, 1];
  S.range = range;
  for (const e of S.extracts) if (e.shownState) colorizeState(e.shownState, range);
  T.color += performance.now() - t0;
  drawColorbar();
  updateStatus();
  requestRender();
}

// ---------------------------------------------------------------- colour bar

function niceTicks(lo, hi, n) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((f) => f * mag).find((s) => s >= raw);
  const t = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) t.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return t;
}

let colorbarKey = null;
function drawColorbar() {
  const c = $('colorbar'), g = c.getContext('2d');
  // drawn again only when what it shows changed (not at every state of a fixed range)
  const key = [S.field, S.component, S.cmap, S.range[0], S.range[1], S.cutoffOn, S.cutoff, c.width, c.height].join('|');
  if (key === colorbarKey) return;
  colorbarKey = key;
  g.clearRect(0, 0, c.width, c.height);
  c.style.display = S.field ? 'block' : 'none';
  if (!S.field) return;
  const [lo, hi] = S.range;
  const x = 8, y0 = 26, w = 20, h = c.height - 40;
  const rgb = [0, 0, 0];
  const zp = hi > lo ? cm.phiOf(0, lo, hi) : 0.5;
  for (let j = 0; j < h; j++) {
    const phi = 1 - j / (h - 1);
    const theta = lo + phi * (hi - lo);
    if (S.cutoffOn && theta < S.cutoff) g.fillStyle = `rgb(${cm.NEUTRAL.map((v) => Math.round(255 * v)).join(',')})`;
    else { cm.evalMap(S.cmap, phi, zp, rgb); g.fillStyle = `rgb(${rgb.map((v) => Math.round(255 * v)).join(',')})`; }
    g.fillRect(x, y0 + j, w, 1);
  }
  g.strokeStyle = '#ddd';
  g.strokeRect(x - 0.5, y0 - 0.5, w + 1, h + 1);
  g.fillStyle = '#eee';
  g.font = '12px "DejaVu Sans", sans-serif';
  g.fillText(S.field.slice(2) + (S.component !== 'mag' ? `[${S.component}]` : ''), 2, 14);
  if (Number.isFinite(lo) && Number.isFinite(hi)) {
    for (const v of niceTicks(lo, hi, 5)) {
      const yy = y0 + (hi > lo ? (1 - (v - lo) / (hi - lo)) * (h - 1) : h / 2);
      g.fillRect(x + w, yy, 4, 1);
      g.fillText(Number(v.toPrecision(4)).toString(), x + w + 7, yy + 4);
    }
  }
}

// ---------------------------------------------------------------- states

function applyVisibility() {
  for (const e of S.extracts) {
    for (const st of e.states.values()) {
      st.group.visible = e.visible && st === e.shownState;
      for (const p of st.pieces) {
        if (!p) continue;
        p.group.visible = !S.hiddenRanks.has(p.rank);
        for (const m of p.meshes) m.obj.visible = !S.hiddenMaterials.has(m.material);
      }
    }
  }
  updateStatus();
  requestRender();
}

function track(promise) {
  S.pending.add(promise);
  promise.finally(() => S.pending.delete(promise));
  return promise;
}

// Loads (or returns the cached) state of extract e at step index si.  Pieces are added to the
// state's group as they arrive; onPiece is called for each.
function loadState(e, si, onPiece) {
  if (e.states.has(si)) return e.states.get(si);
  const step = e.steps[si];
  const st = { e, si, step, pieces: new Array(step.pieces.length).fill(null), group: new THREE.Group(), complete: false, ranges: new Map(), loaded: 0, error: null };
  st.group.visible = false;
  scene.add(st.group);
  e.states.set(si, st);
  st.promise = track(Promise.all(step.pieces.map((pc, k) => pc.missing ? null : (async () => {
    const t0 = performance.now();
    // the geometry of the last piece of this rank read: not read again if the same
    const ref = (SHARE && e.geoRef.get(pc.rank)) || null;
    if (ref) ref.base.refs++;
    let d, jid;
    try {
      // only the field coloured by is read now; the others when first asked for (fieldArray)
      ({ piece: d, id: jid } = await work({ op: 'piece', url: dataUrl(pc.file), key: `${e.name}|${pc.rank}`, fields: S.field ? [S.field] : [] }, [], ref && { key: `${e.name}|${pc.rank}`, id: ref.id, raw: ref.raw }));
    } catch (err) { if (ref) releaseBase(ref.base); throw err; }
    const t1 = performance.now();
    // base: the piece's geometry, with one reference held here (for the piece)
    let base;
    if (d.sameGeometry) { base = ref.base; T.sharedPieces++; } // the reference taken above
    else {
      if (ref) releaseBase(ref.base);
      base = buildBase(d);
      base.refs++;
      if (d.closureNext) closureWait.set(jid, base);
      if (d.geomRaw) {
        // the reference for the next pieces of this rank
        const old = e.geoRef.get(pc.rank);
        base.refs++;
        e.geoRef.set(pc.rank, { raw: d.geomRaw, base, id: ++refSeq });
        if (old) releaseBase(old.base);
      }
      d.geomRaw = null;
    }
    if (!e.states.has(si)) { releaseBase(base); return; } // evicted meanwhile
    const p = buildPiece(d, pc.rank, base);
    T.fetch += t1 - t0; T.build += performance.now() - t1; T.pieces++;
    if (d.timing) { T.wFetch = (T.wFetch || 0) + d.timing.fetch; T.wParse = (T.wParse || 0) + d.timing.parse; T.wGroup = (T.wGroup || 0) + d.timing.group; }
    st.pieces[k] = p;
    st.loaded++;
    if (!T.pieceAt) T.pieceAt = performance.now();
    st.group.add(p.group);
    if (st.onPiece) st.onPiece(p);
  })())).then(() => { st.complete = true; }, (err) => { st.error = err; st.complete = true; setStatus(`error: ${err.message}`); }));
  st.onPiece = onPiece || null;
  evict(e);
  return st;
}

let refSeq = 0; // ids of the reference geometries (e.geoRef)

function evict(e) {
  if (e.states.size <= cacheStates()) return;
  const keep = new Set([e.shown]);
  for (let k = 0; k <= ahead; k++) keep.add(e.stepAt[(S.ti + k) % S.times.length]);
  for (const [si, st] of e.states) {
    if (e.states.size <= cacheStates()) break;
    if (keep.has(si) || !st.complete) continue;
    scene.remove(st.group);
    for (const p of st.pieces) if (p) disposePiece(p);
    e.states.delete(si);
  }
}

// Shows time index ti: every visible extract's state at that time, swapped in when complete
// (the first one shows progressively, piece by piece).
async function showTime(ti) {
  S.ti = ti;
  $('slider').value = String(ti);
  updateLabel();
  const waits = [];
  for (const e of S.extracts) {
    const si = e.stepAt[ti];
    if (si === e.shown) continue;
    if (e.shown < 0) {
      // nothing shown yet: progressive
      const st = loadState(e, si, (p) => {
        if (e.shownState !== st) return;
        const r = S.field ? currentRange() : [0, 1];
        S.range = r;
        colorizePiece(p, ...(lutFor(r)));
        applyVisibility();
        const box = visibleBox();
        if (!box.isEmpty()) box.getBoundingSphere(sceneSphere);
      });
      e.shown = si;
      e.shownState = st;
      for (const p of st.pieces) if (p) colorizePiece(p, ...lutFor(S.range));
      waits.push(st.promise);
    } else {
      const st = loadState(e, si);
      waits.push(st.promise.then(() => {
        if (S.ti !== ti) return; // moved on
        e.shown = si;
        e.shownState = st;
      }));
    }
  }
  await Promise.all(waits);
  if (S.ti !== ti) return;
  if (S.rangeMode === 'all' && S.field && !S.allRanges.has(`${S.field}|${S.component}`)) computeAllRange();
  recolorAll();
  applyVisibility();
  maybeFit();
  updateLabel();
  S.shownCount++;
  // read the next states ahead
  ahead = visibleTris() < SMALL_TRIS ? AHEAD_SMALL : 1;
  for (let k = 1; k <= ahead && k < S.times.length; k++) {
    const nt = (ti + k) % S.times.length;
    for (const e of S.extracts) if (e.visible) loadState(e, e.stepAt[nt]);
  }
}

function lutFor(r) {
  const key = `${S.cmap}|${r[0]}|${r[1]}`;
  if (key !== lutKey) { lut = cm.makeLut(S.cmap, r[0], r[1]); lutKey = key; }
  return r;
}

// Range over every step of every visible extract that has the field (the paper's Eq. 16
// over the whole database): each piece is read and dropped, only its range is kept.
let allRangeJob = null;
function computeAllRange() {
  const key = `${S.field}|${S.component}`;
  if (allRangeJob === key) return;
  allRangeJob = key;
  const field = S.field, comp = S.component;
  const rjobs = [];
  let lo = Infinity, hi = -Infinity, done = 0, total = 0;
  for (const e of S.extracts) {
    if (!e.visible) continue;
    for (const step of e.steps) for (const pc of step.pieces) {
      if (pc.missing) continue;
      total++;
      rjobs.push(work({ op: 'range', url: dataUrl(pc.file), field, comp }).then(({ range: r }) => {
        if (r) { lo = Math.min(lo, r[0]); hi = Math.max(hi, r[1]); }
        done++;
        if (done % 8 === 0) setStatus(`range over all steps: ${done}/${total} pieces`);
      }));
    }
  }
  track(Promise.all(rjobs).then(() => {
    S.allRanges.set(key, [lo, hi]);
    allRangeJob = null;
    if (S.rangeMode === 'all' && S.field === field && S.component === comp) recolorAll();
    updateStatus();
  }));
}

// ---------------------------------------------------------------- camera

function visibleBox() {
  const box = new THREE.Box3();
  for (const e of S.extracts) {
    const st = e.shownState;
    if (!e.visible || !st) continue;
    for (const p of st.pieces) {
      if (!p || S.hiddenRanks.has(p.rank) || !(p.d.bounds[0] <= p.d.bounds[1])) continue;
      box.expandByPoint(new THREE.Vector3(p.d.bounds[0], p.d.bounds[2], p.d.bounds[4]));
      box.expandByPoint(new THREE.Vector3(p.d.bounds[1], p.d.bounds[3], p.d.bounds[5]));
    }
  }
  return box;
}

function maybeFit() {
  const box = visibleBox();
  if (box.isEmpty()) return;
  box.getBoundingSphere(sceneSphere);
  if (!S.fitted) { S.fitted = true; fit(); }
}

const PRESETS = {
  iso: { dir: [1, -1.6, 0.9], up: [0, 0, 1] },
  '+x': { dir: [1, 0, 0], up: [0, 0, 1] }, '-x': { dir: [-1, 0, 0], up: [0, 0, 1] },
  '+y': { dir: [0, 1, 0], up: [0, 0, 1] }, '-y': { dir: [0, -1, 0], up: [0, 0, 1] },
  '+z': { dir: [0, 0, 1], up: [0, 1, 0] }, '-z': { dir: [0, 0, -1], up: [0, 1, 0] },
};

// Frames the visible bounding sphere, looking along -dir (dir: from the centre to the eye).
function fit(dir, up, viewAngle) {
  const box = visibleBox();
  if (box.isEmpty()) return;
  box.getBoundingSphere(sceneSphere);
  const c = sceneSphere.center, r = Math.max(sceneSphere.radius, 1e-9);
  const d = dir ? new THREE.Vector3(...dir).normalize() : camera.position.clone().sub(controls.target).normalize();
  if (up) camera.up.set(...up).normalize();
  if (viewAngle) camera.fov = viewAngle;
  const fov = THREE.MathUtils.degToRad(camera.fov);
  const dist = r / Math.sin(Math.min(fov, fov * camera.aspect) / 2);
  camera.position.copy(c).addScaledVector(d, dist);
  controls.target.copy(c);
  camera.lookAt(c);
  controls.update();
  requestRender();
}

function applyPreset(name) {
  if (name.startsWith('scene:')) {
    const sc = S.scenes[+name.slice(6)];
    if (!sc) return;
    const cam = sc.camera;
    if (Array.isArray(cam.up)) camera.up.set(...cam.up);
    camera.fov = cam.view_angle || camera.fov;
    camera.position.set(...cam.position);
    controls.target.set(...cam.focal_point);
    camera.lookAt(controls.target);
    controls.update();
    // the scene's extracts and colouring
    if (sc.extractPaths && sc.extractPaths.length) for (const e of S.extracts) {
      e.visible = sc.extractPaths.includes(e.name);
      const cb = document.querySelector(`#extracts input[data-extract="${CSS.escape(e.name)}"]`);
      if (cb) cb.checked = e.visible;
    }
    const col = sc.color_by;
    if (col && col.field) {
      const opt = [...$('field').options].find((o) => o.value.slice(2) === col.field);
      if (opt) {
        $('field').value = opt.value; S.field = opt.value; fillComponents();
        const c = { magnitude: 'mag', x: '0', y: '1', z: '2' }[col.component] ?? (col.component !== undefined ? String(col.component) : 'mag');
        if ([...$('component').options].some((o) => o.value === c)) { $('component').value = c; S.component = c; }
      }
      if (col.colormap && cm.colormapNames.includes(col.colormap)) { S.cmap = col.colormap; $('cmap').value = col.colormap; }
      // fixed: the scene's range; running: the range of the scene's last frame; per_step
      const fixed = Array.isArray(col.range) ? col.range : (col.range === 'running' && Array.isArray(col.range_used) ? col.range_used : null);
      if (fixed) {
        S.rangeMode = 'fixed'; $('range-mode').value = 'fixed';
        $('range-lo').value = fixed[0]; $('range-hi').value = fixed[1];
      } else if (col.range === 'per_step') { S.rangeMode = 'step'; $('range-mode').value = 'step'; }
      S.cutoffOn = typeof col.cutoff === 'number';
      $('cutoff-on').checked = S.cutoffOn;
      if (S.cutoffOn) { S.cutoff = col.cutoff; $('cutoff').value = col.cutoff; }
    }
    // the state of the scene's last frame (the nearest output time)
    let ti = S.ti;
    if (typeof sc.time === 'number' && S.times.length) {
      ti = 0;
      S.times.forEach((t, i) => { if (Math.abs(t - sc.time) < Math.abs(S.times[ti] - sc.time)) ti = i; });
    }
    showTime(ti).then(() => { recolorAll(); applyVisibility(); });
    requestRender();
    return;
  }
  const p = PRESETS[name];
  if (p) fit(p.dir, p.up);
}

// ---------------------------------------------------------------- UI

// (text set only when it changed: no layout of the side panel at every state for nothing)
function setText(id, text) { const el = $(id); if (el.textContent !== text) el.textContent = text; }
function setStatus(text) { setText('status', text); }

function stats() {
  const s = { cells: 0, verts: 0, lines: 0, polys: 0, triangles: 0, pieces: 0, extracts: 0, byExtract: {} };
  for (const e of S.extracts) {
    const st = e.shownState;
    if (!e.visible || !st) continue;
    s.extracts++;
    const before = s.cells;
    for (const p of st.pieces) {
      if (!p || S.hiddenRanks.has(p.rank)) continue;
      s.pieces++;
      for (const m of p.meshes) {
        if (S.hiddenMaterials.has(m.material)) continue;
        s.cells += m.cells;
        if (m.kind === 'tri') { s.polys += m.cells; s.triangles += m.prims; }
        else if (m.kind === 'line') s.lines += m.cells;
        else s.verts += m.cells;
      }
    }
    s.byExtract[e.name] = { step: st.step.step, cells: s.cells - before };
  }
  return s;
}

function updateStatus() {
  const s = stats();
  let loading = 0, total = 0;
  for (const e of S.extracts) if (e.shownState) { loading += e.shownState.loaded; total += e.shownState.pieces.length; }
  const r = S.field && Number.isFinite(S.range[0]) ? `\nrange ${S.range[0].toPrecision(4)} .. ${S.range[1].toPrecision(4)}` : '';
  const pre = S.live ? (L.connected ? `live: connected, ${L.received} states received\n` : 'live: the connection is lost (the run ended, or the network); trying again ...\n') : '';
  setStatus(`${pre}pieces ${loading}/${total} loaded\ncells drawn ${s.cells} (polygons ${s.polys}, lines ${s.lines}, vertices ${s.verts})\ntriangles ${s.triangles}${r}`);
}

function updateLabel() {
  const t0 = S.times[S.ti];
  const t = t0 === undefined || t0 === null ? null : Number(Number(t0).toPrecision(6));
  const steps = S.extracts.filter((e) => e.visible).map((e) => e.steps[e.stepAt[S.ti]].step);
  const step = steps.length ? steps[0] : '';
  setText('step-label', `state ${S.ti + 1}/${S.times.length}  step ${step}  t = ${t === null ? '?' : t}`);
  setText('label', `t = ${t === null ? '?' : t}   step ${step}`);
}

function checkbox(parent, text, attrs, checked, onChange, swatch) {
  const l = document.createElement('label');
  const cb = document.createElement('input');
  cb.type = 'checkbox';
  cb.checked = checked;
  for (const [k, v] of Object.entries(attrs)) cb.setAttribute(k, v);
  cb.addEventListener('change', () => onChange(cb.checked));
  l.appendChild(cb);
  if (swatch) {
    const s = document.createElement('span');
    s.className = 'swatch';
    s.style.background = `rgb(${swatch.map((v) => Math.round(255 * v)).join(',')})`;
    l.appendChild(s);
  }
  l.appendChild(document.createTextNode(' ' + text));
  parent.appendChild(l);
  return cb;
}

function fillMaterialsRanks() {
  const mats = [...S.materials].sort((a, b) => a - b);
  const md = $('materials');
  if (md.childElementCount !== mats.length) {
    md.textContent = '';
    for (const m of mats) checkbox(md, `material ${m}`, { 'data-material': String(m) }, !S.hiddenMaterials.has(m), (on) => {
      if (on) S.hiddenMaterials.delete(m); else S.hiddenMaterials.add(m);
      applyVisibility();
    }, cm.materialColor(m));
  }
  const rd = $('ranks');
  const ranks = [...S.ranks].sort((a, b) => a - b);
  if (rd.childElementCount !== ranks.length) {
    rd.textContent = '';
    for (const r of ranks) checkbox(rd, `rank ${r}`, { 'data-rank': String(r) }, !S.hiddenRanks.has(r), (on) => {
      if (on) S.hiddenRanks.delete(r); else S.hiddenRanks.add(r);
      applyVisibility();
    });
  }
}

function fillComponents() {
  const sel = $('component');
  const prev = sel.value;
  sel.textContent = '';
  let comps = 1;
  for (const e of S.extracts) {
    const list = S.field[0] === 'p' ? e.pointArrays : e.cellArrays;
    const a = (list || []).find((x) => x.name === S.field.slice(2));
    if (a) comps = Math.max(comps, a.components);
  }
  const opts = comps === 1 ? [['mag', 'value']] : [['mag', 'magnitude'], ...Array.from({ length: comps }, (_, k) => [String(k), comps === 3 ? 'xyz'[k] : String(k)])];
  for (const [v, t] of opts) { const o = document.createElement('option'); o.value = v; o.textContent = t; sel.appendChild(o); }
  sel.value = opts.some((o) => o[0] === prev) ? prev : 'mag';
  S.component = sel.value;
}

function buildUi() {
  const ed = $('extracts');
  ed.textContent = '';
  for (const e of S.extracts) {
    checkbox(ed, S.live ? e.name : `${e.name} (${e.steps.length} steps)`, { 'data-extract': e.name }, e.visible, (on) => {
      e.visible = on;
      if (on && !S.live) showTime(S.ti); else applyVisibility();
    });
  }
  // fields: union of arrays (Normals left out)
  const fsel = $('field');
  fsel.textContent = '';
  const add = (v, t) => { const o = document.createElement('option'); o.value = v; o.textContent = t; fsel.appendChild(o); };
  add('', 'material colours');
  const seen = new Set();
  for (const e of S.extracts) {
    for (const a of e.pointArrays) if (a.name !== 'Normals' && !seen.has('p:' + a.name)) { seen.add('p:' + a.name); add('p:' + a.name, `${a.name} (points)`); }
    for (const a of e.cellArrays) if (!seen.has('c:' + a.name)) { seen.add('c:' + a.name); add('c:' + a.name, `${a.name} (cells)`); }
  }
  const csel = $('cmap');
  csel.textContent = '';
  for (const n of cm.colormapNames) { const o = document.createElement('option'); o.value = n; o.textContent = n; csel.appendChild(o); }
  const vsel = $('view');
  vsel.textContent = '';
  const addv = (v, t) => { const o = document.createElement('option'); o.value = v; o.textContent = t; vsel.appendChild(o); };
  addv('', '(choose)');
  for (const k of Object.keys(PRESETS)) addv(k, k === 'iso' ? 'isometric' : `from ${k}`);
  S.scenes.forEach((sc, i) => addv(`scene:${i}`, `scene ${sc.label}`));
  $('slider').max = String(Math.max(0, S.times.length - 1));
}

function wireUi() {
  $('field').addEventListener('change', () => { S.field = $('field').value; fillComponents(); if (S.rangeMode === 'all' && S.field) computeAllRange(); recolorAll(); });
  $('component').addEventListener('change', () => { S.component = $('component').value; if (S.rangeMode === 'all' && S.field) computeAllRange(); recolorAll(); });
  $('cmap').addEventListener('change', () => { S.cmap = $('cmap').value; recolorAll(); });
  $('range-mode').addEventListener('change', () => {
    S.rangeMode = $('range-mode').value;
    if (S.rangeMode === 'fixed' && Number.isFinite(S.range[0])) { $('range-lo').value = S.range[0]; $('range-hi').value = S.range[1]; }
    if (S.rangeMode === 'all' && S.field) computeAllRange();
    recolorAll();
  });
  for (const id of ['range-lo', 'range-hi']) $(id).addEventListener('change', () => { if (S.rangeMode === 'fixed') recolorAll(); });
  $('cutoff-on').addEventListener('change', () => { S.cutoffOn = $('cutoff-on').checked; recolorAll(); });
  $('cutoff').addEventListener('change', () => { S.cutoff = +$('cutoff').value; recolorAll(); });
  $('slider').addEventListener('input', () => showTime(+$('slider').value));
  $('rate').addEventListener('change', () => { S.rate = Math.max(0.5, Math.min(60, +$('rate').value || 5)); });
  $('play').addEventListener('click', () => { S.playing = !S.playing; $('play').innerHTML = S.playing ? '&#10074;&#10074;' : '&#9654;'; if (S.playing) playLoop(); });
  $('reset').addEventListener('click', () => fit());
  $('view').addEventListener('change', () => { const v = $('view').value; if (v) applyPreset(v); });
  $('screenshot').addEventListener('click', screenshot);
}

// Plays at S.rate states per second at most: each state is drawn (its frame issued) before the
// next is shown, so a state that comes late is late, never skipped.
async function playLoop() {
  while (S.playing && S.times.length > 1) {
    const t0 = performance.now();
    await showTime((S.ti + 1) % S.times.length);
    await nextFrame();
    const wait = 1000 / S.rate - (performance.now() - t0);
    if (wait > 0) await new Promise((r) => setTimeout(r, wait));
  }
}

function screenshotCanvas() {
  renderNow();
  const gl = renderer.domElement;
  const out = document.createElement('canvas');
  out.width = gl.width; out.height = gl.height;
  const g = out.getContext('2d');
  g.drawImage(gl, 0, 0);
  if (S.field) { const cb = $('colorbar'); g.drawImage(cb, out.width - cb.width - 12, 40); }
  g.fillStyle = '#eee';
  g.font = '15px "DejaVu Sans", sans-serif';
  g.fillText($('label').textContent, 12, 22);
  return out;
}

function screenshot() {
  screenshotCanvas().toBlob((blob) => {
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    const step = S.extracts.length ? S.extracts[0].steps[S.extracts[0].stepAt[S.ti]].step : 0;
    a.download = `insitu_view_step${step}.png`;
    document.body.appendChild(a);
    a.click();
    setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  }, 'image/png');
}

// ---------------------------------------------------------------- start

// The shader programs of every material kind, compiled (by the GPU process, in parallel) while
// the listing and the first pieces are read, instead of at the first frame.
function warmUp() {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(9), 3));
  g.setAttribute('normal', new THREE.BufferAttribute(new Float32Array(9), 3));
  g.setAttribute('color', new THREE.BufferAttribute(new Uint8Array(9), 3, true));
  const sc = new THREE.Scene();
  for (const kind of ['tri', 'line', 'point']) {
    const O = kind === 'tri' ? THREE.Mesh : kind === 'line' ? THREE.LineSegments : THREE.Points;
    sc.add(new O(g, VC_MAT[kind]), new O(g, solidMaterial(kind, 1)));
  }
  sc.add(new THREE.Mesh(g, sided(VC_MAT.tri, true)), new THREE.Mesh(g, sided(solidMaterial('tri', 1), true)));
  renderer.compile(sc, camera);
}

async function start() {
  resize();
  warmUp();
  setStatus('reading the database listing ...');
  const idx = await get('/api/index', 'json');
  T.indexAt = performance.now();
  S.index = idx;
  if (idx.live) return startLive(idx);
  const times = new Set();
  for (const x of idx.extracts) {
    if (!x.steps.length) continue;
    for (const s of x.steps) { times.add(s.time); for (const p of s.pieces) if (!p.missing) S.ranks.add(p.rank); }
    S.extracts.push({ name: x.name, steps: x.steps, pointArrays: x.point_arrays, cellArrays: x.cell_arrays, visible: true, states: new Map(), shown: -1, shownState: null, stepAt: [], geoRef: new Map() });
  }
  S.times = [...times].sort((a, b) => a - b);
  for (const e of S.extracts) {
    let si = 0;
    const order = e.steps.map((s, i) => [s.time, i]).sort((a, b) => a[0] - b[0]);
    e.stepAt = S.times.map((t) => { while (si + 1 < order.length && order[si + 1][0] <= t) si++; return order[si][1]; });
  }
  for (const f of idx.scenes || []) {
    try {
      const sj = await get(dataUrl(f), 'json');
      // the scenes' extracts are named relative to the sidecar's directory
      const dir = f.includes('/') ? f.slice(0, f.lastIndexOf('/') + 1) : '';
      for (const sc of sj.scenes || []) {
        if (!sc.camera || !Array.isArray(sc.camera.position) || !Array.isArray(sc.camera.focal_point)) continue;
        sc.extractPaths = (sc.extracts || []).map((n) => dir + n);
        sc.label = dir + sc.name;
        S.scenes.push(sc);
      }
    } catch (err) { console.warn(err); }
  }
  buildUi();
  wireUi();
  if (!S.extracts.length) { setStatus('no extract (.pvd) in this directory'); return; }
  const poll = setInterval(() => { fillMaterialsRanks(); updateStatus(); }, 250);
  await showTime(0);
  T.state0At = performance.now();
  fillMaterialsRanks();
  updateStatus();
  clearInterval(poll);
  setInterval(fillMaterialsRanks, 1000);
}

// The frames issued so far finished (a pixel read back: the GPU side has drawn them).
function finish() { const gl = renderer.getContext(); const px = new Uint8Array(4); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); }

// ---------------------------------------------------------------- live mode
// The page served by a running simulation (output.live, docs/viewer.md): /api/index says
// {live: true, ws: '/live'}; the states arrive over that WebSocket, each one binary message:
// u32 (little-endian) n, n bytes of JSON header {seq, step, time, extracts: [{name, step,
// file_step, time, pieces: [{rank, bytes}]}]}, then the pieces' .vtp bytes in that order (the
// files as written).  The newest state is drawn; one that arrives while another is being read
// waits, replaced by any newer one.  A lost connection is tried again, every 0.5 s to 5 s.

const L = { replies: [], ws: null, url: '', connected: false, received: 0, shown: 0, seq: -1, step: null, time: null, pending: null, busy: false, retry: 500, connects: 0, closes: 0, lastHead: null };

function liveLabel() {
  const t = L.time === null ? '?' : Number(Number(L.time).toPrecision(6));
  const state = L.connected ? 'live' : 'live (reconnecting)';
  $('step-label').textContent = `${state}  step ${L.step === null ? '?' : L.step}  t = ${t}  (${L.shown} states shown)`;
  $('label').textContent = `t = ${t}   step ${L.step === null ? '?' : L.step}   ${L.connected ? 'live' : 'reconnecting ...'}`;
}

function liveArrays(e, d) {
  const add = (list, obj) => {
    for (const [name, a] of Object.entries(obj)) if (!list.some((x) => x.name === name)) { list.push({ name, components: a.comps }); S.arraysChanged = true; }
  };
  add(e.pointArrays, d.pointData);
  add(e.cellArrays, d.cellData);
}

// One state: every extract whose files changed is read (its pieces in the workers) and swapped
// in when all its pieces are read; the others keep what they show.
async function liveShow(buf) {
  const dv = new DataView(buf);
  const n = dv.getUint32(0, true);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  L.lastHead = head;
  let off = 4 + n;
  const loads = [];
  for (const x of head.extracts) {
    let e = S.extracts.find((q) => q.name === x.name);
    if (!e) {
      e = { name: x.name, steps: [], pointArrays: [], cellArrays: [], visible: true, states: new Map(), shown: -1, shownState: null, stepAt: [], liveFile: null };
      S.extracts.push(e);
      S.arraysChanged = true;
    }
    const pieces = x.pieces.map((p) => { const b = p.bytes; const r = { rank: p.rank, buf: b > 0 ? buf.slice(off, off + b) : null, missing: b <= 0 }; if (b > 0) off += b; return r; });
    e.liveStep = x.step;
    if (e.liveFile === x.file_step && e.shownState) continue; // the same files as shown
    e.liveFile = x.file_step;
    for (const p of pieces) if (!p.missing) S.ranks.add(p.rank);
    const st = { e, si: x.file_step, step: { step: x.step, time: x.time, pieces }, pieces: new Array(pieces.length).fill(null), group: new THREE.Group(), complete: false, ranges: new Map(), loaded: 0, error: null };
    st.group.visible = false;
    scene.add(st.group);
    loads.push(Promise.all(pieces.map((pc, k) => pc.missing ? null : work({ op: 'parse', buf: pc.buf }, [pc.buf]).then(({ piece: d, id: jid }) => {
      const base = buildBase(d); // a piece's own geometry (one reference, for the piece)
      base.refs++;
      if (d.closureNext) closureWait.set(jid, base);
      d.geomRaw = null;
      const p = buildPiece(d, pc.rank, base);
      liveArrays(e, d);
      st.pieces[k] = p;
      st.loaded++;
      st.group.add(p.group);
    }))).then(() => {
      st.complete = true;
      const old = e.shownState;
      e.shownState = st;
      e.shown = st.si;
      e.states = new Map([[st.si, st]]);
      if (old) { scene.remove(old.group); for (const p of old.pieces) if (p) disposePiece(p); }
    }, (err) => { scene.remove(st.group); setStatus(`error: ${err.message}`); }));
  }
  await Promise.all(loads);
  L.seq = head.seq; L.step = head.step; L.time = head.time;
  if (S.arraysChanged) {
    S.arraysChanged = false;
    const field = S.field;
    buildUi();
    if ([...$('field').options].some((o) => o.value === field)) $('field').value = field; else S.field = '';
    fillComponents();
  }
  fillMaterialsRanks();
  recolorAll();
  applyVisibility();
  maybeFit();
  L.shown++;
  S.shownCount++;
  liveLabel();
}

async function livePump() {
  if (L.busy) return;
  L.busy = true;
  try {
    while (L.pending) {
      const buf = L.pending;
      L.pending = null;
      try { await liveShow(buf); } catch (err) { setStatus(`error: ${err.message}`); }
    }
  } finally { L.busy = false; }
}

function liveConnect() {
  const ws = new WebSocket(L.url);
  ws.binaryType = 'arraybuffer';
  L.ws = ws;
  ws.onopen = () => { L.connected = true; L.connects++; L.retry = 500; liveLabel(); };
  ws.onmessage = (ev) => {
    if (!(ev.data instanceof ArrayBuffer)) return;
    if (liveReply(ev.data)) return;
    L.received++; L.pending = ev.data; livePump();
  };
  ws.onclose = () => {
    if (L.ws !== ws) return;
    L.connected = false; L.closes++;
    liveLabel();
    setStatus('live: the connection is lost (the run ended, or the network); trying again ...');
    setTimeout(liveConnect, L.retry);
    L.retry = Math.min(5000, L.retry * 2);
  };
}

// output.live.edit: the config editor.  The text is sent as one message "config\n" + YAML;
// the library takes it at its next step, through the same checks as a reload, and answers
// every page with a message whose header is {config: {ok, step, message}} (no pieces).
function liveReply(buf) {
  if (buf.byteLength < 4) return false;
  const n = new DataView(buf).getUint32(0, true);
  if (4 + n !== buf.byteLength || n > 65536) return false; // a state has pieces after its header
  let head;
  try { head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n))); } catch (e) { return false; }
  if (!head || !head.config) return false;
  L.replies.push(head.config);
  const r = $('config-result');
  r.className = head.config.ok ? 'ok' : 'bad';
  r.textContent = `${head.config.ok ? 'taken' : 'refused'} (step ${head.config.step}): ${head.config.message}`;
  if (head.config.ok) liveLoadConfig();
  return true;
}

async function liveLoadConfig() {
  try { $('config-text').value = await get('/api/config', 'text'); } catch (e) { $('config-result').textContent = `cannot read the config: ${e.message}`; }
}

function liveSendConfig(text) {
  if (!L.ws || L.ws.readyState !== WebSocket.OPEN) { $('config-result').textContent = 'not connected'; return false; }
  L.ws.send(new TextEncoder().encode('config\n' + text));
  const r = $('config-result');
  r.className = '';
  r.textContent = 'sent: taken at the next step ...';
  return true;
}

async function startLive(idx) {
  S.live = true;
  if (idx.edit) {
    $('config-box').hidden = false;
    $('config-apply').onclick = () => liveSendConfig($('config-text').value);
    $('config-reload').onclick = liveLoadConfig;
    liveLoadConfig();
  }
  $('timebar').classList.add('live');
  buildUi();
  wireUi();
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  L.url = `${proto}://${location.host}${idx.ws || '/live'}?token=${encodeURIComponent(token)}`;
  setStatus('live: waiting for the first state ...');
  liveLabel();
  setInterval(() => { if (S.extracts.length) updateStatus(); }, 500);
  liveConnect();
}

// For tests and benchmarks: what is drawn, and a way to wait until it is.
window.insituView = {
  stats,
  timings: () => ({ ...T }),
  // the extracts whose back faces are left out in the last frame
  setCull: (on) => { cullOn = on; requestRender(); },
  setCamera: (pos, target) => { camera.position.set(...pos); controls.target.set(...target); camera.lookAt(controls.target); controls.update(); requestRender(); },
  culled: () => S.extracts.filter((e) => e.shownState && e.shownState.pieces.some((p) => p && p.meshes.some((m) => m.kind === 'tri' && m.obj.material.side === THREE.FrontSide))).map((e) => e.name),
  state: () => ({ camera: camera.position.toArray(), target: controls.target.toArray(), fov: camera.fov, rangeMode: S.rangeMode, cutoffOn: S.cutoffOn, cutoff: S.cutoff, cmap: S.cmap, visible: S.extracts.filter((e) => e.visible).map((e) => e.name), shownCount: S.shownCount, ti: S.ti, times: S.times.length, field: S.field, range: S.range, shown: S.extracts.map((e) => e.shown), frames, drawnStates, playing: S.playing, gpu: { ...renderer.info.memory } }),
  nextFrame,
  play: (on, rate) => { if (rate) { S.rate = rate; $('rate').value = String(rate); } if (on !== S.playing) $('play').click(); },
  async idle() {
    while (S.pending.size) await Promise.allSettled([...S.pending]);
    renderNow();
    return stats();
  },
  renderNow,
  renderSync: () => { renderNow(); finish(); },
  // for benchmarks: waits for every pending read, draws the frame if anything changed since the
  // last one (as the next animation frame would) and waits until it is finished
  async drawn() {
    while (S.pending.size) await Promise.allSettled([...S.pending]);
    if (renderQueued) renderNow();
    finish();
  },
  orbit: (deg) => { const q = new THREE.Quaternion().setFromAxisAngle(camera.up, THREE.MathUtils.degToRad(deg)); camera.position.sub(controls.target).applyQuaternion(q).add(controls.target); camera.lookAt(controls.target); requestRender(); },
  showTime,
  setPixelRatio: (r) => { renderer.setPixelRatio(r); resize(); },
  // the coarse geometry drawn while the camera moves (see LOD_TRIS); returns the triangles drawn
  setLod: (on) => { setLod(on); let n = 0; for (const e of S.extracts) if (e.visible && e.shownState) for (const p of e.shownState.pieces) if (p && !S.hiddenRanks.has(p.rank)) for (const m of p.meshes) if (m.kind === 'tri' && !S.hiddenMaterials.has(m.material) && m.obj.visible) n += m.g.lod && m.obj.geometry === m.g.lod.geom ? m.g.lod.prims : m.prims; return n; },
  screenshotDataUrl: () => screenshotCanvas().toDataURL('image/png'),
  // The 3-D view's pixels, w x h RGB (nearest samples), for tests.
  pixels(w = 240, h = 160) {
    renderNow();
    const c = document.createElement('canvas');
    c.width = w; c.height = h;
    const g = c.getContext('2d');
    g.imageSmoothingEnabled = false;
    g.drawImage(renderer.domElement, 0, 0, w, h);
    const d = g.getImageData(0, 0, w, h).data;
    const out = new Array(w * h * 3);
    for (let i = 0; i < w * h; i++) { out[3 * i] = d[4 * i]; out[3 * i + 1] = d[4 * i + 1]; out[3 * i + 2] = d[4 * i + 2]; }
    return out;
  },
  // live mode: the connection and the states received and shown; drop() closes the socket
  // (the page connects again by itself)
  live: () => ({ live: !!S.live, connected: L.connected, received: L.received, shown: L.shown, seq: L.seq, step: L.step, time: L.time, connects: L.connects, closes: L.closes, head: L.lastHead, busy: L.busy || !!L.pending }),
  liveDrop: () => { if (L.ws) L.ws.close(); },
  // output.live.edit: send a config as the editor's button does; the replies received
  liveSendConfig: (text) => liveSendConfig(text),
  liveReplies: () => L.replies.slice(),
  ready: null,
};
window.insituView.ready = start().catch((err) => { setStatus(`error: ${err.message}`); throw err; });
