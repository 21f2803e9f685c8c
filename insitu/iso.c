/*
 * iso.c -- isosurfaces and cut planes on hex8 elements, and the plane clip of
 * a polydata.
 *
 * Why no marching-cubes table: the 256-case table needs a face decider that
 * both hexes sharing a face agree on, and the degenerate hexes solvers write
 * (wedges and tets as hexes with repeated nodes) fall outside the table's
 * assumptions.  Instead each intersected hex is cut by the construction the
 * table encodes:
 *   1. every hex edge whose end values lie on both sides of the level carries
 *      a vertex; the vertex is keyed by the mesh edge (the pair of local node
 *      indices), so neighbouring hexes share it and a repeated edge of a
 *      degenerate hex is one vertex;
 *   2. on each face the crossings are joined into segments oriented with the
 *      positive side (value >= level) on a fixed hand of the outward face
 *      order; a face with alternating signs is resolved by the sign of its
 *      centre average, summed as (v0 + v2) + (v1 + v3) so that both hexes
 *      sharing the face get the same bits and the same answer;
 *   3. the segments of the hex close into loops (each vertex has one incoming
 *      and one outgoing segment); each loop is fan-triangulated.
 * A segment on a shared face appears in the two hexes with opposite
 * directions, so the triangulated surface is closed and consistently oriented
 * wherever the level set is closed.  Hexes are rejected quickly by the per-node
 * sign bits (one byte per node, so the 8 lookups per hex hit cache), and one
 * pass handles up to 7 levels at once.
 *
 * Vertex normals are the gradient of the element's trilinear interpolant at
 * the vertex, summed over the hexes sharing the vertex's edge.
 */
#include "volume.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#ifdef __SSE2__
#include <emmintrin.h>
#endif
#ifdef _OPENMP
#include <omp.h>
#define OMP(x) _Pragma(#x)
#else
#define OMP(x)
#endif

/* The 12 hex edges (local nodes), and the edge between consecutive corners of
 * each face of ins_hex_face. */
static const int hex_edge[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                                    {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
static const double hex_xi[8][3] = {{-1, -1, -1}, {1, -1, -1}, {1, 1, -1}, {-1, 1, -1},
                                    {-1, -1, 1},  {1, -1, 1},  {1, 1, 1},  {-1, 1, 1}};

static int edge_of(int a, int b) {
  for (int k = 0; k < 12; k++)
    if ((hex_edge[k][0] == a && hex_edge[k][1] == b) || (hex_edge[k][0] == b && hex_edge[k][1] == a))
      return k;
  return -1;
}

void ins_iso_reset(ins_iso *iso) {
  iso->nv = 0;
  iso->nt = 0;
  iso->ncen = 0;
}

void ins_iso_free(ins_iso *iso) {
  ins_free(iso->v);
  ins_free(iso->t);
  ins_free(iso->hash);
  ins_free(iso->sign);
  ins_free(iso->bits);
  ins_free(iso->cen);
  for (int c = 0; c < INS_ISO_MAX_THREADS; c++) ins_free(iso->hit[c]);
  if (iso->loc)
    for (int c = 0; c < INS_ISO_MAX_THREADS; c++) ins_iso_free(&iso->loc[c]);
  ins_free(iso->loc);
  ins_free(iso->map);
  ins_free(iso->gacc);
  memset(iso, 0, sizeof *iso);
}

/* Threads for the per-vertex and per-triangle loops after a cut: those of
 * the last ins_iso_levels, one for small outputs. */
static int out_threads(const ins_iso *iso, int64_t n) {
  return n < 65536 || iso->threads < 1 ? 1 : iso->threads;
}

static inline uint64_t hash3(int64_t a, int64_t b, int32_t tag) {
  uint64_t k = (uint64_t)a * 0x9E3779B97F4A7C15ull ^ (uint64_t)b ^ ((uint64_t)(uint32_t)tag << 40);
  k ^= k >> 30; /* splitmix64 finaliser */
  k *= 0xBF58476D1CE4E5B9ull;
  k ^= k >> 27;
  k *= 0x94D049BB133111EBull;
  return k ^ (k >> 31);
}

/* Clear the hash table and size it for `want` vertices (load <= 1/2). */
static ins_status hash_init(ins_err *e, ins_iso *iso, int64_t want) {
  int64_t cap = 1024;
  while (cap < 2 * want) cap *= 2;
  if (cap > iso->hcap) {
    ins_free(iso->hash);
    iso->hcap = 0;
    iso->hash = ins_malloc((size_t)cap * sizeof *iso->hash);
    INS_CHECK(e, iso->hash, INS_ERR_NOMEM, "isosurface: out of memory for a %lld-entry table",
              (long long)cap);
    iso->hcap = cap;
  }
  memset(iso->hash, 0, (size_t)iso->hcap * sizeof *iso->hash);
  return INS_OK;
}

/* Per-pass state: the vertices of this pass start at `first`. */
typedef struct pass {
  ins_iso *iso;
  int64_t first;
  ins_err *e;
  int64_t used; /* table entries in use */
  const ins_mesh *m;
  const uint64_t *seam; /* cutting a chunk of the hex index: its seam nodes (else NULL) */
  int64_t nseam;        /* vertices made with seam = 1 */
} pass;

/* Bit n of a packed bit array (node signs, seam nodes). */
static inline uint8_t bit_at(const uint64_t *bits, int64_t n) {
  return (uint8_t)((bits[n >> 6] >> (n & 63)) & 1);
}

static inline uint64_t key_hash(uint64_t key, int32_t tag) {
  uint64_t k = key * 0x9E3779B97F4A7C15ull + (uint64_t)(uint32_t)tag * 0xD6E8FEB86659FD93ull;
  k ^= k >> 32;
  k *= 0xBF58476D1CE4E5B9ull;
  return k ^ (k >> 29);
}

/* Insert vertex i (known absent) into the table. */
static void hash_put(ins_iso *iso, int64_t i) {
  const ins_iso_vert *v = &iso->v[i];
  uint64_t key = (uint64_t)v->a << 32 | (uint64_t)v->b;
  uint64_t mask = (uint64_t)iso->hcap - 1, h = key_hash(key, v->tag) & mask;
  while (iso->hash[h].id) h = (h + 1) & mask;
  iso->hash[h] = (ins_iso_key){key, (int32_t)(i + 1), v->tag};
}

/* Append a zeroed vertex (and its zeroed gradient sum). */
static ins_status vnew(ins_err *e, ins_iso *iso, int64_t *id) {
  INS_CHECK(e, iso->nv < INT32_MAX - 1, INS_ERR_ARG,
            "isosurface: more than 2^31 vertices on one rank");
  if (iso->nv >= iso->vcap)
    INS_TRY(ins_reserve(e, (void **)&iso->v, &iso->vcap, iso->nv + 1, sizeof *iso->v));
  if (iso->nv >= iso->gacc_cap)
    INS_TRY(ins_reserve(e, (void **)&iso->gacc, &iso->gacc_cap, iso->nv + 1, 3 * sizeof(double)));
  *id = iso->nv++;
  memset(&iso->v[*id], 0, sizeof *iso->v);
  memset(&iso->gacc[3 * *id], 0, 3 * sizeof(double));
  return INS_OK;
}

/* Vertex on mesh edge (a, b) at level tag: found or appended (*isnew).  A
 * slot is 16 bytes, so the table of a pass stays in cache. */
static ins_status vertex(pass *ps, int64_t a, int64_t b, int32_t tag, int64_t *id, bool *isnew) {
  ins_iso *iso = ps->iso;
  uint64_t key = (uint64_t)a << 32 | (uint64_t)b;
  uint64_t mask = (uint64_t)iso->hcap - 1;
  uint64_t h = key_hash(key, tag) & mask;
  for (;;) {
    const ins_iso_key *sl = &iso->hash[h];
    if (!sl->id) break;
    if (sl->key == key && sl->tag == tag) {
      *id = sl->id - 1;
      *isnew = false;
      return INS_OK;
    }
    h = (h + 1) & mask;
  }
  INS_TRY(vnew(ps->e, iso, id));
  ins_iso_vert *v = &iso->v[*id];
  v->a = a;
  v->b = b;
  v->tag = tag;
  v->seam = !ps->seam || (bit_at(ps->seam, a) & bit_at(ps->seam, b));
  ps->nseam += v->seam;
  iso->hash[h] = (ins_iso_key){key, (int32_t)(*id + 1), tag};
  *isnew = true;
  if (2 * ++ps->used > iso->hcap) {
    int64_t cap = iso->hcap * 2;
    ins_iso_key *nh = ins_calloc((size_t)cap, sizeof *nh);
    INS_CHECK(ps->e, nh, INS_ERR_NOMEM, "isosurface: out of memory growing the vertex table");
    ins_free(iso->hash);
    iso->hash = nh;
    iso->hcap = cap;
    for (int64_t i = ps->first; i < iso->nv; i++)
      if (iso->v[i].a >= 0 && (ps->seam || iso->v[i].seam)) hash_put(iso, i);
  }
  return INS_OK;
}

/* Jacobian determinant of a hex at its centre (dN_k/dxi_d = xi_k[d] / 8 there). */
static double centre_det(const double x[8][3]) {
  double J[3][3] = {{0}};
  for (int k = 0; k < 8; k++)
    for (int r = 0; r < 3; r++)
      for (int c = 0; c < 3; c++) J[r][c] += 0.125 * hex_xi[k][r] * x[k][c];
  return J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
         J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
         J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
}

/* Gradient g solving J g = gxi (Cramer); false when J is (nearly) singular. */
static bool solve3(const double J[3][3], double det, const double b[3], double g[3]) {
  double s = 0;
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++) s = fabs(J[r][c]) > s ? fabs(J[r][c]) : s; /* fmax, inline */
  if (!(fabs(det) > 1e-12 * s * s * s)) return false;
  for (int c = 0; c < 3; c++) {
    double M[3][3];
    memcpy(M, J, sizeof M);
    for (int r = 0; r < 3; r++) M[r][c] = b[r];
    g[c] = (M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) -
            M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
            M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])) /
           det;
  }
  return true;
}

typedef struct hexcut {
  int face_edge[6][4]; /* hex edge between corner k and k+1 of face f */
  int edge_faces[12];  /* bit f: the edge lies on face f */
} hexcut;

static void hexcut_init(hexcut *hc) {
  memset(hc->edge_faces, 0, sizeof hc->edge_faces);
  for (int f = 0; f < 6; f++)
    for (int k = 0; k < 4; k++) {
      hc->face_edge[f][k] = edge_of(ins_hex_face[f][k], ins_hex_face[f][(k + 1) & 3]);
      hc->edge_faces[hc->face_edge[f][k]] |= 1 << f;
    }
}

static ins_status add_tri(pass *ps, const int64_t v[3], int block, int64_t elem, int32_t tag) {
  ins_iso *iso = ps->iso;
  if (iso->nt >= iso->tcap)
    INS_TRY(ins_reserve(ps->e, (void **)&iso->t, &iso->tcap, iso->nt + 1, sizeof *iso->t));
  ins_iso_tri *t = &iso->t[iso->nt++];
  t->v[0] = v[0];
  t->v[1] = v[1];
  t->v[2] = v[2];
  t->block = block;
  t->elem = elem;
  t->tag = tag;
  return INS_OK;
}

/* A vertex at the centroid of the loop's nl vertices (a = -1, the loop listed
 * in iso->cen from offset b: see ins_iso_vert). */
static ins_status centroid(pass *ps, const int64_t *loop, int nl, int32_t tag, int64_t *out) {
  ins_iso *iso = ps->iso;
  if (iso->ncen + nl + 1 > iso->cen_cap)
    INS_TRY(ins_reserve(ps->e, (void **)&iso->cen, &iso->cen_cap, iso->ncen + nl + 1,
                        sizeof *iso->cen));
  int64_t c;
  INS_TRY(vnew(ps->e, iso, &c));
  ins_iso_vert *v = &iso->v[c];
  v->a = -1;
  v->b = iso->ncen;
  v->tag = tag;
  iso->cen[iso->ncen++] = nl;
  for (int k = 0; k < nl; k++) {
    iso->cen[iso->ncen++] = loop[k];
    for (int d = 0; d < 3; d++) v->p[d] += iso->v[loop[k]].p[d] / nl;
  }
  *out = c;
  return INS_OK;
}

/* Triangulate a closed loop of a hex.  A fan diagonal joining two vertices
 * that lie on one hex face would be a chord of that face, and the hex across
 * the face may draw the same chord: the edge would then have four triangles.
 * So the fan starts at a vertex none of whose diagonals is a face chord; when
 * there is none, the loop is fanned around its centroid (centroid()). */
static ins_status triangulate(pass *ps, const int64_t *loop, const int *lmask, int nl, int block,
                              int64_t elem, int32_t tag) {
  for (int s0 = 0; s0 < nl; s0++) {
    bool ok = true;
    for (int k = 2; k + 1 < nl && ok; k++) ok = !(lmask[s0] & lmask[(s0 + k) % nl]);
    if (!ok) continue;
    for (int k = 1; k + 1 < nl; k++) {
      int64_t tv[3] = {loop[s0], loop[(s0 + k) % nl], loop[(s0 + k + 1) % nl]};
      if (tv[0] == tv[1] || tv[1] == tv[2] || tv[0] == tv[2]) continue;
      INS_TRY(add_tri(ps, tv, block, elem, tag));
    }
    return INS_OK;
  }
  int64_t c;
  INS_TRY(centroid(ps, loop, nl, tag, &c));
  for (int k = 0; k < nl; k++) {
    int64_t tv[3] = {c, loop[k], loop[(k + 1) % nl]};
    if (tv[1] != tv[2]) INS_TRY(add_tri(ps, tv, block, elem, tag));
  }
  return INS_OK;
}

/* Step 2 of the construction, shared by cut_hex and the case table: the
 * oriented segments joining the crossings of each face, from[i] -> to[i]
 * between the vertices eid[k] of the crossed hex edges k (s: corner signs).  A
 * face with four crossings is joined as its centre's side says (bit f of
 * pos).  Returns the number of segments (at most 24). */
static int face_segments(const hexcut *hc, const int s[8], const int64_t eid[12], int pos,
                         int64_t from[24], int64_t to[24]) {
  int ns = 0;
  for (int f = 0; f < 6; f++) {
    const int *c = ins_hex_face[f];
    int64_t xv[4];
    int start[4], nx = 0;
    for (int k = 0; k < 4; k++) {
      int a = c[k], b = c[(k + 1) & 3];
      if (s[a] == s[b]) continue;
      xv[nx] = eid[hc->face_edge[f][k]];
      start[nx] = s[a];
      nx++;
    }
    if (nx == 2) {
      from[ns] = start[0] ? xv[0] : xv[1];
      to[ns] = start[0] ? xv[1] : xv[0];
      ns++;
    } else if (nx == 4) {
      bool p = (pos >> f) & 1;
      for (int i = 0; i < 4; i++) {
        if (!start[i]) continue;
        from[ns] = xv[i];
        to[ns] = xv[p ? (i + 1) & 3 : (i + 3) & 3];
        ns++;
      }
    }
  }
  return ns;
}

/* Cut one hex at one level.  nd: local node indices; d: value - level at the
 * 8 corners; s: sign bits (1 = d >= 0, from the shared classification). */
static ins_status cut_hex(pass *ps, const hexcut *hc, const int64_t nd[8], const double d[8],
                          const int s[8], const double x[8][3], int32_t tag, int block,
                          int64_t elem, const double *grad) {
  /* The interpolant of x, y, z and the value in monomial form, once per hex:
   * f = a0 + a1 xi + a2 eta + a3 zeta + a4 xi eta + a5 eta zeta + a6 xi zeta
   *     + a7 xi eta zeta, so each vertex's Jacobian costs a few products. */
  double a[8][4] = {{0}};
  if (!grad)
    for (int k = 0; k < 8; k++) {
      double sx = hex_xi[k][0], sy = hex_xi[k][1], sz = hex_xi[k][2];
      double w[8] = {1, sx, sy, sz, sx * sy, sy * sz, sx * sz, sx * sy * sz};
      double f[4] = {x[k][0], x[k][1], x[k][2], d[k]};
      for (int q = 0; q < 8; q++)
        for (int c = 0; c < 4; c++) a[q][c] += 0.125 * w[q] * f[c];
    }
  int64_t eid[12];
  for (int k = 0; k < 12; k++) {
    eid[k] = -1;
    int la = hex_edge[k][0], lb = hex_edge[k][1];
    if (s[la] == s[lb]) continue;
    /* An edge's vertex is computed from its end with the lower global id, so
     * that ranks sharing the edge get the same bits. */
    if (ins_node_gid(ps->m, nd[la]) > ins_node_gid(ps->m, nd[lb])) {
      int t = la;
      la = lb;
      lb = t;
    }
    bool isnew;
    INS_TRY(vertex(ps, nd[la], nd[lb], tag, &eid[k], &isnew));
    ins_iso_vert *v = &ps->iso->v[eid[k]];
    double *vg = &ps->iso->gacc[3 * eid[k]];
    double xi[3], t = d[la] / (d[la] - d[lb]);
    if (isnew) {
      v->t = t;
      for (int c = 0; c < 3; c++) v->p[c] = x[la][c] + t * (x[lb][c] - x[la][c]);
    }
    if (grad) { /* a known constant gradient (cut planes): no Jacobian solve */
      for (int c = 0; c < 3; c++) vg[c] += grad[c];
      continue;
    }
    for (int c = 0; c < 3; c++) xi[c] = hex_xi[la][c] + t * (hex_xi[lb][c] - hex_xi[la][c]);
    double J[3][3], gxi[3], g[3];
    for (int c = 0; c < 4; c++) {
      double *o[3] = {c < 3 ? &J[0][c] : &gxi[0], c < 3 ? &J[1][c] : &gxi[1],
                      c < 3 ? &J[2][c] : &gxi[2]};
      *o[0] = a[1][c] + a[4][c] * xi[1] + a[6][c] * xi[2] + a[7][c] * xi[1] * xi[2];
      *o[1] = a[2][c] + a[4][c] * xi[0] + a[5][c] * xi[2] + a[7][c] * xi[0] * xi[2];
      *o[2] = a[3][c] + a[5][c] * xi[1] + a[6][c] * xi[0] + a[7][c] * xi[0] * xi[1];
    }
    double det = J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
                 J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
                 J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
    if (solve3(J, det, gxi, g))
      for (int c = 0; c < 3; c++) vg[c] += g[c];
  }
  /* Orientation of the hex: an inverted (mirrored) hex reverses its loops. */
  bool flip = centre_det(x) < 0;

  int pos = 0; /* the side of each face's centre (used for faces with four crossings) */
  for (int f = 0; f < 6; f++) {
    const int *c = ins_hex_face[f];
    pos |= ((d[c[0]] + d[c[2]]) + (d[c[1]] + d[c[3]]) >= 0) << f;
  }
  int64_t from[24], to[24];
  int ns = face_segments(hc, s, eid, pos, from, to);
  /* Faces each vertex lies on (a repeated edge of a degenerate hex: the union). */
  int64_t mid[12];
  int mmask[12], nm = 0;
  for (int k = 0; k < 12; k++) {
    if (eid[k] < 0) continue;
    int j = 0;
    while (j < nm && mid[j] != eid[k]) j++;
    if (j == nm) {
      mid[nm] = eid[k];
      mmask[nm++] = 0;
    }
    mmask[j] |= hc->edge_faces[k];
  }
  bool used[24] = {false};
  for (int i = 0; i < ns; i++) {
    if (used[i] || from[i] == to[i]) continue;
    int64_t loop[24];
    int lmask[24];
    int nl = 0;
    loop[nl++] = from[i];
    used[i] = true;
    int64_t cur = to[i];
    bool closed = false;
    while (nl < 24) {
      if (cur == loop[0]) {
        closed = true;
        break;
      }
      int j = -1;
      for (int k = 0; k < ns; k++)
        if (!used[k] && from[k] == cur && to[k] != cur) {
          j = k;
          break;
        }
      if (j < 0) break;
      used[j] = true;
      loop[nl++] = cur;
      cur = to[j];
    }
    if (!closed || nl < 3) continue;
    if (flip)
      for (int k = 0; k < nl / 2; k++) {
        int64_t t = loop[k];
        loop[k] = loop[nl - 1 - k];
        loop[nl - 1 - k] = t;
      }
    for (int k = 0; k < nl; k++) {
      lmask[k] = 0;
      for (int j = 0; j < nm; j++)
        if (mid[j] == loop[k]) lmask[k] = mmask[j];
    }
    INS_TRY(triangulate(ps, loop, lmask, nl, block, elem, tag));
  }
  return INS_OK;
}

/* ---------------------------------------------------------------- case table */
/* For a hex whose 8 nodes are distinct, the construction of cut_hex depends
 * only on the corner signs, the decision of each face with four crossings and
 * the hex's orientation.  Those 656 x 2 outcomes are built once, by the same
 * construction run on the hex edge numbers, into a table: a crossing hex then
 * costs its vertices, gradients and a table lookup.  Hexes with repeated nodes
 * (wedges, tets, collapsed hexes) keep the general path, whose output the
 * table reproduces exactly for the others. */
typedef struct topo {
  uint16_t emask;     /* crossing hex edges */
  uint8_t ntri, ncen;
  uint8_t tri[12][3]; /* codes: 0..11 the vertex of hex edge k, 12 + j centroid j */
  uint8_t cen_n[4];   /* loop length of centroid j */
  uint8_t cen[12];    /* the centroids' loops (edge codes), one after the other */
} topo;

#define TOPO_N 1312
static topo topo_tab[TOPO_N];
static int topo_base[256];     /* first entry of a case; -1: not tabulated */
static uint8_t topo_amb[256];  /* bit f: face f has four crossings in the case */
static pthread_once_t topo_once = PTHREAD_ONCE_INIT;
static bool topo_ok;

/* The construction of cut_hex on hex edge numbers: case cs, face decisions
 * pos (bit f: the centre of face f is on the positive side), orientation. */
static bool topo_make(const hexcut *hc, int cs, int pos, bool flip, topo *tp) {
  int s[8];
  for (int k = 0; k < 8; k++) s[k] = (cs >> k) & 1;
  memset(tp, 0, sizeof *tp);
  int eid[12];
  for (int k = 0; k < 12; k++) {
    eid[k] = s[hex_edge[k][0]] != s[hex_edge[k][1]] ? k : -1;
    if (eid[k] >= 0) tp->emask |= (uint16_t)(1u << k);
  }
  int64_t eid64[12], from[24], to[24];
  for (int k = 0; k < 12; k++) eid64[k] = eid[k];
  int ns = face_segments(hc, s, eid64, pos, from, to); /* the same step as cut_hex's */
  bool used[24] = {false};
  for (int i = 0; i < ns; i++) {
    if (used[i]) continue;
    int loop[24], lmask[24], nl = 0;
    loop[nl++] = (int)from[i];
    used[i] = true;
    int cur = (int)to[i];
    bool closed = false;
    while (nl < 24) {
      if (cur == loop[0]) {
        closed = true;
        break;
      }
      int j = -1;
      for (int k = 0; k < ns; k++)
        if (!used[k] && from[k] == cur) {
          j = k;
          break;
        }
      if (j < 0) break;
      used[j] = true;
      loop[nl++] = cur;
      cur = (int)to[j];
    }
    if (!closed || nl < 3) return false; /* cannot happen with distinct nodes */
    if (flip)
      for (int k = 0; k < nl / 2; k++) {
        int t = loop[k];
        loop[k] = loop[nl - 1 - k];
        loop[nl - 1 - k] = t;
      }
    for (int k = 0; k < nl; k++) lmask[k] = hc->edge_faces[loop[k]];
    bool done = false;
    for (int s0 = 0; s0 < nl && !done; s0++) {
      bool ok = true;
      for (int k = 2; k + 1 < nl && ok; k++) ok = !(lmask[s0] & lmask[(s0 + k) % nl]);
      if (!ok) continue;
      for (int k = 1; k + 1 < nl; k++) {
        if (tp->ntri >= 12) return false;
        uint8_t *t = tp->tri[tp->ntri++];
        t[0] = (uint8_t)loop[s0];
        t[1] = (uint8_t)loop[(s0 + k) % nl];
        t[2] = (uint8_t)loop[(s0 + k + 1) % nl];
      }
      done = true;
    }
    if (done) continue;
    int nc0 = 0;
    for (int j = 0; j < tp->ncen; j++) nc0 += tp->cen_n[j];
    if (tp->ncen >= 4 || nc0 + nl > 12) return false;
    int code = 12 + tp->ncen;
    tp->cen_n[tp->ncen++] = (uint8_t)nl;
    for (int k = 0; k < nl; k++) tp->cen[nc0 + k] = (uint8_t)loop[k];
    for (int k = 0; k < nl; k++) {
      if (tp->ntri >= 12) return false;
      uint8_t *t = tp->tri[tp->ntri++];
      t[0] = (uint8_t)code;
      t[1] = (uint8_t)loop[k];
      t[2] = (uint8_t)loop[(k + 1) % nl];
    }
  }
  return true;
}

static void topo_init(void) {
  hexcut hc;
  hexcut_init(&hc);
  int n = 0;
  bool ok = true;
  for (int cs = 0; cs < 256; cs++) {
    uint8_t am = 0;
    for (int f = 0; f < 6; f++) {
      const int *c = ins_hex_face[f];
      int s0 = (cs >> c[0]) & 1, s1 = (cs >> c[1]) & 1, s2 = (cs >> c[2]) & 1, s3 = (cs >> c[3]) & 1;
      if (s0 == s2 && s1 == s3 && s0 != s1) am |= (uint8_t)(1u << f);
    }
    topo_amb[cs] = am;
    int na = __builtin_popcount(am);
    if (n + (2 << na) > TOPO_N) {
      ok = false;
      break;
    }
    topo_base[cs] = n;
    /* entry 2 * ai + flip, ai: the decisions of the ambiguous faces in face
     * order, the first one the most significant bit */
    for (int ai = 0; ai < (1 << na); ai++) {
      int pos = 0, q = na - 1;
      for (int f = 0; f < 6; f++)
        if ((am >> f) & 1) pos |= ((ai >> q--) & 1) << f;
      for (int fl = 0; fl < 2; fl++) ok = ok && topo_make(&hc, cs, pos, fl, &topo_tab[n + 2 * ai + fl]);
    }
    n += 2 << na;
  }
  topo_ok = ok;
}

/* Monomial coefficients of the trilinear interpolant of x, y, z and the value
 * over the hex (see cut_hex): a[q][c], q = 1, xi, eta, zeta, xi eta, eta zeta,
 * xi zeta, xi eta zeta, by butterflies over the corners. */
static void monomials(const double x[8][3], const double val[8], double a[8][4]) {
  for (int c = 0; c < 4; c++) {
    double f[8];
    for (int k = 0; k < 8; k++) f[k] = 0.125 * (c < 3 ? x[k][c] : val[k]);
    /* corners: 0 (-,-,-) 1 (+,-,-) 2 (+,+,-) 3 (-,+,-), 4..7 the same at zeta = +1 */
    double s01 = f[1] + f[0], d01 = f[1] - f[0], s32 = f[2] + f[3], d32 = f[2] - f[3];
    double s45 = f[5] + f[4], d45 = f[5] - f[4], s76 = f[6] + f[7], d76 = f[6] - f[7];
    double b0 = s01 + s32, bx = d01 + d32, by = s32 - s01, bxy = d32 - d01; /* zeta = -1 */
    double t0 = s45 + s76, tx = d45 + d76, ty = s76 - s45, txy = d76 - d45; /* zeta = +1 */
    a[0][c] = b0 + t0;
    a[1][c] = bx + tx;
    a[2][c] = by + ty;
    a[3][c] = t0 - b0;
    a[4][c] = bxy + txy;
    a[5][c] = ty - by;
    a[6][c] = tx - bx;
    a[7][c] = txy - bxy;
  }
}

/* Cut one hex with distinct nodes by its table entry (the same vertices, in
 * the same order, and the same triangles as cut_hex). */
static ins_status cut_hex_table(pass *ps, const topo *tp, const int64_t nd[8], const double d[8],
                                const double x[8][3], const double a[8][4], int32_t tag,
                                int block, int64_t elem, const double *grad) {
  ins_iso *iso = ps->iso;
  int64_t vid[16];
  for (unsigned em = tp->emask; em; em &= em - 1) {
    int k = __builtin_ctz(em);
    int la = hex_edge[k][0], lb = hex_edge[k][1];
    if (ins_node_gid(ps->m, nd[la]) > ins_node_gid(ps->m, nd[lb])) {
      int t = la;
      la = lb;
      lb = t;
    }
    bool isnew;
    INS_TRY(vertex(ps, nd[la], nd[lb], tag, &vid[k], &isnew));
    double *vg = &iso->gacc[3 * vid[k]];
    double t = d[la] / (d[la] - d[lb]);
    if (isnew) {
      ins_iso_vert *v = &iso->v[vid[k]];
      v->t = t;
      for (int c = 0; c < 3; c++) v->p[c] = x[la][c] + t * (x[lb][c] - x[la][c]);
    }
    if (grad) {
      for (int c = 0; c < 3; c++) vg[c] += grad[c];
      continue;
    }
    double xi[3];
    for (int c = 0; c < 3; c++) xi[c] = hex_xi[la][c] + t * (hex_xi[lb][c] - hex_xi[la][c]);
    /* J[r][c] = d x_c / d xi_r, gxi[r] = d value / d xi_r */
    double J[3][4];
    for (int c = 0; c < 4; c++) {
      J[0][c] = a[1][c] + a[4][c] * xi[1] + a[6][c] * xi[2] + a[7][c] * xi[1] * xi[2];
      J[1][c] = a[2][c] + a[4][c] * xi[0] + a[5][c] * xi[2] + a[7][c] * xi[0] * xi[2];
      J[2][c] = a[3][c] + a[5][c] * xi[1] + a[6][c] * xi[0] + a[7][c] * xi[0] * xi[1];
    }
    double c00 = J[1][1] * J[2][2] - J[1][2] * J[2][1], c01 = J[1][2] * J[2][0] - J[1][0] * J[2][2],
           c02 = J[1][0] * J[2][1] - J[1][1] * J[2][0];
    double det = J[0][0] * c00 + J[0][1] * c01 + J[0][2] * c02;
    double sc = 0;
    for (int r = 0; r < 3; r++)
      for (int c = 0; c < 3; c++) sc = fabs(J[r][c]) > sc ? fabs(J[r][c]) : sc; /* fmax, inline */
    if (!(fabs(det) > 1e-12 * sc * sc * sc)) continue;
    /* g = J^-1 gxi by the adjugate */
    double c10 = J[0][2] * J[2][1] - J[0][1] * J[2][2], c11 = J[0][0] * J[2][2] - J[0][2] * J[2][0],
           c12 = J[0][1] * J[2][0] - J[0][0] * J[2][1];
    double c20 = J[0][1] * J[1][2] - J[0][2] * J[1][1], c21 = J[0][2] * J[1][0] - J[0][0] * J[1][2],
           c22 = J[0][0] * J[1][1] - J[0][1] * J[1][0];
    double inv = 1.0 / det, g0 = J[0][3], g1 = J[1][3], g2 = J[2][3];
    vg[0] += (c00 * g0 + c10 * g1 + c20 * g2) * inv;
    vg[1] += (c01 * g0 + c11 * g1 + c21 * g2) * inv;
    vg[2] += (c02 * g0 + c12 * g1 + c22 * g2) * inv;
  }
  int64_t cid[4];
  if (tp->ncen) {
    const uint8_t *cl = tp->cen;
    for (int j = 0; j < tp->ncen; j++) {
      int nl = tp->cen_n[j];
      int64_t loop[12];
      for (int k = 0; k < nl; k++) loop[k] = vid[cl[k]];
      INS_TRY(centroid(ps, loop, nl, tag, &cid[j]));
      cl += nl;
    }
  }
  if (iso->nt + 12 > iso->tcap)
    INS_TRY(ins_reserve(ps->e, (void **)&iso->t, &iso->tcap, iso->nt + 12, sizeof *iso->t));
  for (int q = 0; q < tp->ntri; q++) {
    ins_iso_tri *t = &iso->t[iso->nt++];
    for (int k = 0; k < 3; k++) {
      int code = tp->tri[q][k];
      t->v[k] = code < 12 ? vid[code] : cid[code - 12];
    }
    t->block = block;
    t->elem = elem;
    t->tag = tag;
  }
  return INS_OK;
}

/* Load the 8 local node indices of hex e of block b. */
static inline void hex_nodes(const ins_block *b, int64_t e, int64_t nd[8]) {
  const ins_view *v = &b->conn;
  if (v->type == INS_INT32 && v->stride == 4) {
    const int32_t *c = (const int32_t *)v->data + 8 * e;
    for (int j = 0; j < 8; j++) nd[j] = (int64_t)c[j] - b->base;
  } else if (v->type == INS_INT64 && v->stride == 8) {
    const int64_t *c = (const int64_t *)v->data + 8 * e;
    for (int j = 0; j < 8; j++) nd[j] = c[j] - b->base;
  } else {
    for (int j = 0; j < 8; j++) nd[j] = ins_block_node(b, e, j);
  }
}

/* ---------------------------------------------------------------- hex index */
/* See ins_hexidx in volume.h. */

#define HEXIDX_CLU_HEX 64
#define HEXIDX_CLU_NODE 256
#define HEXIDX_CHUNKS 32

void ins_hexidx_free(ins_hexidx *ix) {
  ins_free(ix->clu_slot);
  ins_free(ix->clu_node);
  ins_free(ix->clu_block);
  ins_free(ix->node);
  ins_free(ix->lnd);
  ins_free(ix->elem);
  ins_free(ix->seam);
  memset(ix, 0, sizeof *ix);
}

/* 10 bits spread to every third bit. */
static inline uint32_t spread3(uint32_t v) {
  v &= 0x3ff;
  v = (v | v << 16) & 0x030000ff;
  v = (v | v << 8) & 0x0300f00f;
  v = (v | v << 4) & 0x030c30c3;
  v = (v | v << 2) & 0x09249249;
  return v;
}

/* Stable sort of keys by their high 32 bits (LSD radix, 4 passes of 8 bits). */
static void sort_hi32(uint64_t *key, uint64_t *tmp, int64_t n) {
  for (int pass = 0; pass < 4; pass++) {
    int sh = 32 + 8 * pass;
    int64_t cnt[257] = {0};
    for (int64_t i = 0; i < n; i++) cnt[((key[i] >> sh) & 255) + 1]++;
    for (int d = 0; d < 256; d++) cnt[d + 1] += cnt[d];
    for (int64_t i = 0; i < n; i++) tmp[cnt[(key[i] >> sh) & 255]++] = key[i];
    uint64_t *t = key;
    key = tmp;
    tmp = t;
  }
  /* four passes: the sorted keys are back in the caller's `key` array */
}

ins_status ins_hexidx_build(ins_err *e, const ins_mesh *m, ins_hexidx *ix) {
  double t0 = ins_now();
  ins_hexidx_free(ix);
  INS_CHECK(e, (uint64_t)m->n_nodes <= UINT32_MAX, INS_ERR_ARG,
            "hex index: more than 2^32 nodes on one rank (%lld)", (long long)m->n_nodes);
  int64_t nh = 0, maxn = 0;
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->type != INS_HEX8) continue;
    INS_CHECK(e, (uint64_t)b->n <= UINT32_MAX, INS_ERR_ARG,
              "hex index: more than 2^32 hexes in block %d", b->id);
    nh += b->n;
    if (b->n > maxn) maxn = b->n;
  }
  /* bounding box of the nodes */
  double lo0 = INFINITY, lo1 = INFINITY, lo2 = INFINITY, hi0 = -INFINITY, hi1 = -INFINITY,
         hi2 = -INFINITY;
  OMP(omp parallel for schedule(static) reduction(min : lo0, lo1, lo2) reduction(max : hi0, hi1, hi2))
  for (int64_t i = 0; i < m->n_nodes; i++) {
    double p[3];
    ins_node_xyz(m, i, p);
    lo0 = fmin(lo0, p[0]);
    lo1 = fmin(lo1, p[1]);
    lo2 = fmin(lo2, p[2]);
    hi0 = fmax(hi0, p[0]);
    hi1 = fmax(hi1, p[1]);
    hi2 = fmax(hi2, p[2]);
  }
  double lo[3] = {lo0, lo1, lo2}, hi[3] = {hi0, hi1, hi2};
  double sc[3];
  for (int d = 0; d < 3; d++) sc[d] = hi[d] > lo[d] ? 1023.999 / (hi[d] - lo[d]) : 0.0;
  /* upper bounds: a cluster has at least one hex, so at most nh clusters */
  uint64_t *key = ins_malloc((size_t)(maxn > 0 ? maxn : 1) * sizeof *key);
  uint64_t *tmp = ins_malloc((size_t)(maxn > 0 ? maxn : 1) * sizeof *tmp);
  uint32_t *stamp = ins_calloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1), sizeof *stamp);
  uint8_t *pos = ins_malloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1));
  ix->clu_slot = ins_malloc((size_t)(nh + 2) * sizeof *ix->clu_slot);
  ix->clu_node = ins_malloc((size_t)(nh + 2) * sizeof *ix->clu_node);
  ix->clu_block = ins_malloc((size_t)(nh + 1) * sizeof *ix->clu_block);
  ix->lnd = ins_malloc((size_t)(nh > 0 ? nh : 1) * 8);
  ix->elem = ins_malloc((size_t)(nh > 0 ? nh : 1) * sizeof *ix->elem);
  ins_status st = INS_OK;
  if (!key || !tmp || !stamp || !pos || !ix->clu_slot || !ix->clu_node || !ix->clu_block ||
      !ix->lnd || !ix->elem)
    st = INS_ERR(e, INS_ERR_NOMEM, "hex index: out of memory for %lld hexes", (long long)nh);
  int64_t slot = 0, nclu = 0, nnode = 0;
  for (int bi = 0; bi < m->n_blocks && st == INS_OK; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->type != INS_HEX8 || b->n == 0) continue;
    /* the hex's place: its first node (as good as the centre for an order,
     * and one random read per hex instead of eight) */
    OMP(omp parallel for schedule(static))
    for (int64_t k = 0; k < b->n; k++) {
      if (k + 16 < b->n) {
        int64_t ahead = ins_block_node(b, k + 16, 0);
        __builtin_prefetch((const char *)m->x.data + ahead * m->x.stride);
      }
      double c[3];
      ins_node_xyz(m, ins_block_node(b, k, 0), c);
      uint32_t q[3];
      for (int d = 0; d < 3; d++) {
        double u = (c[d] - lo[d]) * sc[d];
        q[d] = u > 0 && u < 1024 ? (uint32_t)u : 0; /* NaN or out of the box: corner */
      }
      uint64_t code = spread3(q[0]) | spread3(q[1]) << 1 | spread3(q[2]) << 2;
      key[k] = code << 32 | (uint64_t)k;
    }
    sort_hi32(key, tmp, b->n);
    int64_t cnode = 0, chex = 0; /* the open cluster's nodes and hexes (chex 0: none open) */
    for (int64_t r = 0; r < b->n && st == INS_OK; r++) {
      int64_t k = (int64_t)(key[r] & 0xffffffffu), nd[8];
      if (r + 16 < b->n) /* random rows of the connectivity, and their nodes' marks */
        __builtin_prefetch((const char *)b->conn.data +
                           (int64_t)(key[r + 16] & 0xffffffffu) * 8 * b->conn.stride);
      if (r + 6 < b->n) {
        int64_t ahead[8];
        hex_nodes(b, (int64_t)(key[r + 6] & 0xffffffffu), ahead);
        for (int j = 0; j < 8; j++) {
          __builtin_prefetch(&stamp[ahead[j]]);
          __builtin_prefetch(&pos[ahead[j]]);
        }
      }
      hex_nodes(b, k, nd);
      int fresh = 0;
      for (int j = 0; j < 8; j++) {
        if (chex && stamp[nd[j]] == (uint32_t)nclu + 1) continue;
        bool dup = false;
        for (int i = 0; i < j && !dup; i++) dup = nd[i] == nd[j];
        fresh += !dup;
      }
      if (!chex || chex == HEXIDX_CLU_HEX || cnode + fresh > HEXIDX_CLU_NODE) {
        /* open cluster nclu + 1 (stamps hold the cluster number + 1) */
        if (chex) nclu++;
        ix->clu_slot[nclu] = slot;
        ix->clu_node[nclu] = nnode;
        ix->clu_block[nclu] = bi;
        cnode = chex = 0;
      }
      uint32_t mark = (uint32_t)nclu + 1;
      if (nnode + 8 > ix->node_cap &&
          (st = ins_reserve(e, (void **)&ix->node, &ix->node_cap, nnode + 8, sizeof *ix->node)))
        break;
      for (int j = 0; j < 8; j++) {
        if (stamp[nd[j]] != mark) {
          stamp[nd[j]] = mark;
          pos[nd[j]] = (uint8_t)cnode++;
          ix->node[nnode++] = (uint32_t)nd[j];
        }
        ix->lnd[8 * slot + j] = pos[nd[j]];
      }
      ix->elem[slot++] = (uint32_t)k;
      chex++;
    }
    if (chex) nclu++; /* close the block's last cluster */
    /* a new block starts a new cluster, and stamps of the next one differ */
  }
  ins_free(key);
  ins_free(tmp);
  ins_free(pos);
  if (st != INS_OK) {
    ins_free(stamp);
    ins_hexidx_free(ix);
    return st;
  }
  ix->clu_slot[nclu] = slot;
  ix->clu_node[nclu] = nnode;
  int nch = (int)(nclu / 64);
  nch = nch < 1 ? 1 : nch > HEXIDX_CHUNKS ? HEXIDX_CHUNKS : nch;
  ix->nchunk = nch;
  for (int c = 0; c <= nch; c++) ix->chunk[c] = nclu * c / nch;
  /* seam nodes: stamp = first chunk + 1 that references the node */
  int64_t nw = (m->n_nodes + 63) / 64;
  ix->seam = ins_calloc((size_t)(nw > 0 ? nw : 1), sizeof *ix->seam);
  if (!ix->seam) {
    ins_free(stamp);
    ins_hexidx_free(ix);
    return INS_ERR(e, INS_ERR_NOMEM, "hex index: out of memory for %lld nodes",
                   (long long)m->n_nodes);
  }
  memset(stamp, 0, (size_t)(m->n_nodes > 0 ? m->n_nodes : 1) * sizeof *stamp);
  for (int c = 0; c < nch; c++)
    for (int64_t i = ix->clu_node[ix->chunk[c]]; i < ix->clu_node[ix->chunk[c + 1]]; i++) {
      uint32_t v = ix->node[i];
      if (i + 16 < nnode) __builtin_prefetch(&stamp[ix->node[i + 16]]);
      if (!stamp[v])
        stamp[v] = (uint32_t)c + 1;
      else if (stamp[v] != (uint32_t)c + 1)
        ix->seam[v >> 6] |= 1ull << (v & 63);
    }
  ins_free(stamp);
  if (nnode > 0 && nnode < ix->node_cap) { /* give back the growth slack */
    uint32_t *q = ins_realloc(ix->node, (size_t)nnode * sizeof *q);
    if (q) {
      ix->node = q;
      ix->node_cap = nnode;
    }
  }
  ix->n_hex = nh;
  ix->nclu = nclu;
  ix->bytes = (int64_t)((nclu + 1) * (2 * sizeof(int64_t) + sizeof(int32_t)) +
                        ix->node_cap * sizeof(uint32_t) + nh * (8 + sizeof(uint32_t)) +
                        nw * sizeof(uint64_t));
  ix->seconds = ins_now() - t0;
  return INS_OK;
}

static inline uint8_t sign_of(double v, const double *lev, int n) {
  if (!isfinite(v)) return 0x80;
  uint8_t s = 0;
  for (int j = 0; j < n; j++) s |= (uint8_t)((v >= lev[j]) << j);
  return s;
}

/* Sign bits of nodes for levels lev[0..n-1] (n <= 7). */
static void classify(const ins_view *sv, int64_t nn, const double *lev, int n, uint8_t *sign,
                     int threads) {
  (void)threads;
  if (sv->type == INS_FLOAT64) {
    const char *base = sv->data;
    int64_t st = sv->stride;
    OMP(omp parallel for num_threads(threads) schedule(static))
    for (int64_t i = 0; i < nn; i++) sign[i] = sign_of(*(const double *)(base + i * st), lev, n);
  } else {
    OMP(omp parallel for num_threads(threads) schedule(static))
    for (int64_t i = 0; i < nn; i++) sign[i] = sign_of(ins_view_get(sv, i), lev, n);
  }
}

/* Signed distance to the plane pl (point pl[0..2], unit normal pl[3..5]): the
 * scan's signs and the cut's values come from this one expression. */
static inline double plane_dist(const double *pl, double x, double y, double z) {
  return (x - pl[0]) * pl[3] + (y - pl[1]) * pl[4] + (z - pl[2]) * pl[5];
}

/* 64 values into bits (d >= 0); *bad set when one is not finite. */
static inline uint64_t pack_bits(const double *d, int n, int *bad) {
  uint64_t v = 0;
#ifdef __SSE2__
  if (n == 64) {
    __m128d z = _mm_setzero_pd(), acc = _mm_setzero_pd();
    for (int i = 0; i < 64; i += 2) {
      __m128d x = _mm_loadu_pd(d + i), t = _mm_sub_pd(x, x); /* NaN unless finite */
      v |= (uint64_t)_mm_movemask_pd(_mm_cmpge_pd(x, z)) << i;
      acc = _mm_or_pd(acc, _mm_cmpunord_pd(t, t));
    }
    *bad |= _mm_movemask_pd(acc) != 0;
    return v;
  }
#endif
  for (int i = 0; i < n; i++) {
    v |= (uint64_t)(d[i] >= 0) << i;
    *bad |= !isfinite(d[i]);
  }
  return v;
}

/* One level straight into bits (value >= level, or the plane's distance >= 0
 * from the coordinates when pl is set); false when a value is not finite
 * (the bits are then not usable: the caller classifies into bytes). */
static bool classify_bits(const ins_mesh *m, const ins_view *sv, double lev, const double *pl,
                          int64_t nn, uint64_t *bits, int threads) {
  (void)threads;
  int64_t nw = (nn + 63) / 64;
  int bad = 0;
  bool fast = pl ? m->x.type == INS_FLOAT64 && m->y.type == INS_FLOAT64 && m->z.type == INS_FLOAT64
                 : sv->type == INS_FLOAT64;
  int mode = pl ? (fast ? 0 : 1) : (fast ? 2 : 3);
  OMP(omp parallel for num_threads(threads) schedule(static) reduction(| : bad))
  for (int64_t w = 0; w < nw; w++) {
    double d[64];
    int64_t i0 = 64 * w;
    int n = i0 + 64 < nn ? 64 : (int)(nn - i0);
    switch (mode) {
    case 0: {
      const char *xp = (const char *)m->x.data + i0 * m->x.stride,
                 *yp = (const char *)m->y.data + i0 * m->y.stride,
                 *zp = (const char *)m->z.data + i0 * m->z.stride;
      for (int i = 0; i < n; i++)
        d[i] = plane_dist(pl, *(const double *)(xp + i * m->x.stride),
                          *(const double *)(yp + i * m->y.stride),
                          *(const double *)(zp + i * m->z.stride));
      break;
    }
    case 1:
      for (int i = 0; i < n; i++)
        d[i] = plane_dist(pl, ins_view_get(&m->x, i0 + i), ins_view_get(&m->y, i0 + i),
                          ins_view_get(&m->z, i0 + i));
      break;
    case 2: {
      const char *vp = (const char *)sv->data + i0 * sv->stride;
      for (int i = 0; i < n; i++) d[i] = *(const double *)(vp + i * sv->stride) - lev;
      break;
    }
    default:
      for (int i = 0; i < n; i++) d[i] = ins_view_get(sv, i0 + i) - lev;
    }
    bits[w] = pack_bits(d, n, &bad);
  }
  return !bad;
}

/* Sign bytes of the plane's distance (non-finite: 0x80). */
static void classify_plane(const ins_mesh *m, const double *pl, int64_t nn, uint8_t *sign,
                           int threads) {
  (void)threads;
  OMP(omp parallel for num_threads(threads) schedule(static))
  for (int64_t i = 0; i < nn; i++)
    sign[i] = sign_of(plane_dist(pl, ins_view_get(&m->x, i), ins_view_get(&m->y, i),
                                 ins_view_get(&m->z, i)), (const double[]){0.0}, 1);
}

/* Hexes k0..k1-1 of block bi whose corner signs differ, appended to one list. */
static ins_status scan(ins_err *e, ins_iso *iso, int slot, const ins_block *b, int bi,
                       int64_t k0, int64_t k1, const uint8_t *hex_act, const uint64_t *bits) {
  const uint8_t *sign = iso->sign;
  for (int64_t k = k0; k < k1; k++) {
    if (hex_act && !hex_act[b->first + k]) continue;
    int64_t nd[8];
    hex_nodes(b, k, nd);
    uint8_t sg[8], an = 0xff, orr = 0;
    if (bits) {
      for (int j = 0; j < 8; j++) {
        sg[j] = bit_at(bits, nd[j]);
        an &= sg[j];
        orr |= sg[j];
      }
    } else {
      for (int j = 0; j < 8; j++) {
        sg[j] = sign[nd[j]];
        an &= sg[j];
        orr |= sg[j];
      }
    }
    uint8_t cross = (uint8_t)(an ^ orr);
    if (!cross || (orr & 0x80)) continue;
    if (iso->nhit[slot] == iso->hit_cap[slot])
      INS_TRY(ins_reserve(e, (void **)&iso->hit[slot], &iso->hit_cap[slot], iso->nhit[slot] + 1,
                          sizeof **iso->hit));
    ins_iso_hit *h = &iso->hit[slot][iso->nhit[slot]++];
    h->elem = k;
    h->block = bi;
    h->cross = cross;
    for (int j = 0; j < 8; j++) {
      h->nd[j] = (uint32_t)nd[j];
      h->sg[j] = sg[j];
    }
  }
  return INS_OK;
}

/* The hexes of chunk c of the index whose corner signs differ, in slot order,
 * appended to hit list c.  A cluster whose distinct nodes all have the same
 * signs is skipped whole.  The hex activity is left to the cut. */
static ins_status scan_idx(ins_err *e, ins_iso *iso, int c, const ins_hexidx *ix,
                           const uint64_t *bits) {
  const uint8_t *sign = iso->sign;
  for (int64_t q = ix->chunk[c]; q < ix->chunk[c + 1]; q++) {
    const uint32_t *nl = ix->node + ix->clu_node[q];
    int nn = (int)(ix->clu_node[q + 1] - ix->clu_node[q]);
    uint8_t ls[HEXIDX_CLU_NODE];
    uint8_t an = 0xff, orr = 0;
    if (bits) {
      for (int i = 0; i < nn; i++) {
        uint8_t sj = bit_at(bits, nl[i]);
        ls[i] = sj;
        an &= sj;
        orr |= sj;
      }
    } else {
      for (int i = 0; i < nn; i++) {
        uint8_t sj = sign[nl[i]];
        ls[i] = sj;
        an &= sj;
        orr |= sj;
      }
    }
    if (!(an ^ orr)) continue; /* one side of every level (or every node not finite) */
    int bi = ix->clu_block[q];
    for (int64_t sl = ix->clu_slot[q]; sl < ix->clu_slot[q + 1]; sl++) {
      const uint8_t *l = ix->lnd + 8 * sl;
      uint8_t a2 = 0xff, o2 = 0;
      for (int j = 0; j < 8; j++) {
        a2 &= ls[l[j]];
        o2 |= ls[l[j]];
      }
      uint8_t cross = (uint8_t)(a2 ^ o2);
      if (!cross || (o2 & 0x80)) continue;
      int64_t k = ix->elem[sl]; /* the hex activity is checked by the cut (prefetched) */
      if (iso->nhit[c] == iso->hit_cap[c])
        INS_TRY(ins_reserve(e, (void **)&iso->hit[c], &iso->hit_cap[c], iso->nhit[c] + 1,
                            sizeof **iso->hit));
      ins_iso_hit *h = &iso->hit[c][iso->nhit[c]++];
      h->elem = k;
      h->block = bi;
      h->cross = cross;
      for (int j = 0; j < 8; j++) {
        h->nd[j] = nl[l[j]];
        h->sg[j] = ls[l[j]];
      }
    }
  }
  return INS_OK;
}

/* What one pass over a block needs to cut its hits. */
typedef struct cutjob {
  const ins_mesh *m;
  const ins_block *b;
  int bi;
  const ins_view *scalar;
  const double *lev; /* the pass's levels */
  int nl, tag;       /* tag of the pass's first level */
  ins_xyz_fn xyz;
  void *xyz_user;
  const hexcut *hc;
  const uint8_t *sign;
  const uint64_t *bits; /* one level: the signs as bits (then sign is not read) */
  const double *grad;   /* ins_iso.grad */
  const double *plane;  /* ins_iso.plane: values from the coordinates */
  const uint8_t *act;   /* hex activity still to check (the index's scan leaves it to the
                           cut, which prefetches it: a random read per crossed hex) */
} cutjob;

/* Cut the hexes of one hit list into the vertices/triangles of ps->iso. */
static ins_status cut_hits(pass *ps, const cutjob *j, const ins_iso_hit *hits, int64_t nhit) {
  const ins_mesh *m = j->m;
  const ins_view *scalar = j->scalar;
  for (int64_t q = 0; q < nhit; q++) {
    const ins_iso_hit *hit = &hits[q];
    int64_t nd[8];
    if (j->act) {
      if (q + 8 < nhit) __builtin_prefetch(&j->act[m->blocks[hits[q + 8].block].first + hits[q + 8].elem]);
      if (!j->act[m->blocks[hit->block].first + hit->elem]) continue;
    }
    if (q + 8 < nhit) { /* the corners of a later hex: random nodes, far apart */
      const uint32_t *pn = hits[q + 8].nd;
      for (int k = 0; k < 8; k++) {
        __builtin_prefetch((const char *)m->x.data + (int64_t)pn[k] * m->x.stride);
        if (!j->plane)
          __builtin_prefetch((const char *)scalar->data + (int64_t)pn[k] * scalar->stride);
      }
    }
    for (int k = 0; k < 8; k++) nd[k] = hit->nd[k];
    double x[8][3], val[8];
    if (j->xyz)
      for (int k = 0; k < 8; k++) j->xyz(j->xyz_user, nd[k], x[k]);
    else
      for (int k = 0; k < 8; k++) ins_node_xyz(m, nd[k], x[k]);
    if (j->plane)
      for (int k = 0; k < 8; k++) val[k] = plane_dist(j->plane, x[k][0], x[k][1], x[k][2]);
    else if (scalar->type == INS_FLOAT64)
      for (int k = 0; k < 8; k++)
        val[k] = *(const double *)((const char *)scalar->data + nd[k] * scalar->stride);
    else
      for (int k = 0; k < 8; k++) val[k] = ins_view_get(scalar, nd[k]);
    bool distinct = topo_ok;
    for (int p = 0; p < 8 && distinct; p++)
      for (int q = p + 1; q < 8; q++) distinct = distinct && nd[p] != nd[q];
    double a[8][4] = {{0}}; /* set below for distinct nodes (zeroed: -Wmaybe-uninitialized) */
    bool flip = false;
    if (distinct) {
      monomials((const double(*)[3])x, val, a);
      /* orientation: the Jacobian determinant at the centre (rows a[1..3]) */
      flip = a[1][0] * (a[2][1] * a[3][2] - a[2][2] * a[3][1]) -
                 a[1][1] * (a[2][0] * a[3][2] - a[2][2] * a[3][0]) +
                 a[1][2] * (a[2][0] * a[3][1] - a[2][1] * a[3][0]) <
             0;
    }
    for (int l = 0; l < j->nl; l++) {
      if (!((hit->cross >> l) & 1)) continue;
      double d[8];
      int sg[8], cs = 0;
      for (int k = 0; k < 8; k++) {
        d[k] = val[k] - j->lev[l];
        sg[k] = (hit->sg[k] >> l) & 1;
        cs |= sg[k] << k;
      }
      if (!distinct) {
        INS_TRY(cut_hex(ps, j->hc, nd, d, sg, (const double(*)[3])x, j->tag + l, hit->block,
                        hit->elem, j->grad));
        continue;
      }
      int ai = 0;
      for (unsigned am = topo_amb[cs]; am; am &= am - 1) {
        const int *c = ins_hex_face[__builtin_ctz(am)];
        ai = 2 * ai + ((d[c[0]] + d[c[2]]) + (d[c[1]] + d[c[3]]) >= 0);
      }
      INS_TRY(cut_hex_table(ps, &topo_tab[topo_base[cs] + 2 * ai + flip], nd, d,
                            (const double(*)[3])x, (const double(*)[4])a, j->tag + l, hit->block,
                            hit->elem, j->grad));
    }
  }
  return INS_OK;
}

/* Append a thread's local cut to the global one: vertices are looked up by
 * their edge key (chunks in order, so the vertex order is the serial one),
 * gradients summed, triangles and centroid lists renumbered. */
static ins_status merge_local(pass *ps, ins_iso *loc) {
  ins_iso *iso = ps->iso;
  INS_TRY(ins_reserve(ps->e, (void **)&loc->map, &loc->map_cap, loc->nv, sizeof *loc->map));
  INS_TRY(ins_reserve(ps->e, (void **)&iso->v, &iso->vcap, iso->nv + loc->nv, sizeof *iso->v));
  INS_TRY(ins_reserve(ps->e, (void **)&iso->gacc, &iso->gacc_cap, iso->nv + loc->nv,
                      3 * sizeof(double)));
  for (int64_t i = 0; i < loc->nv; i++) {
    const ins_iso_vert *lv = &loc->v[i];
    int64_t id;
    if (lv->a >= 0 && !lv->seam) { /* its edge is cut in this chunk only */
      id = iso->nv++;
      iso->v[id] = *lv;
      memcpy(&iso->gacc[3 * id], &loc->gacc[3 * i], 3 * sizeof(double));
    } else if (lv->a >= 0) {
      bool isnew;
      INS_TRY(vertex(ps, lv->a, lv->b, lv->tag, &id, &isnew));
      ins_iso_vert *v = &iso->v[id];
      if (isnew) {
        v->t = lv->t;
        memcpy(v->p, lv->p, sizeof v->p);
      }
      for (int c = 0; c < 3; c++) iso->gacc[3 * id + c] += loc->gacc[3 * i + c];
    } else {
      const int64_t *cl = loc->cen + lv->b;
      INS_TRY(ins_reserve(ps->e, (void **)&iso->cen, &iso->cen_cap, iso->ncen + cl[0] + 1,
                          sizeof *iso->cen));
      INS_TRY(vnew(ps->e, iso, &id));
      iso->v[id] = *lv;
      iso->v[id].b = iso->ncen;
      iso->cen[iso->ncen++] = cl[0];
      for (int64_t k = 1; k <= cl[0]; k++) iso->cen[iso->ncen++] = loc->map[cl[k]];
    }
    loc->map[i] = id;
  }
  INS_TRY(ins_reserve(ps->e, (void **)&iso->t, &iso->tcap, iso->nt + loc->nt, sizeof *iso->t));
  for (int64_t t = 0; t < loc->nt; t++) {
    ins_iso_tri *o = &iso->t[iso->nt++];
    *o = loc->t[t];
    for (int k = 0; k < 3; k++) o->v[k] = loc->map[o->v[k]];
  }
  return INS_OK;
}

#include <time.h>
ins_status ins_iso_levels(ins_err *e, ins_iso *iso, const ins_mesh *m, const ins_view *scalar,
                          const double *lev, int nlev, int tag0, const uint8_t *hex_act,
                          ins_xyz_fn xyz, void *xyz_user, int threads) {
  INS_CHECK(e, nlev >= 0 && (nlev == 0 || lev), INS_ERR_ARG, "isosurface: bad level list");
  if (nlev == 0 || m->n_nodes == 0 || m->n_hex == 0) return INS_OK;
  INS_CHECK(e, (uint64_t)m->n_nodes <= UINT32_MAX, INS_ERR_ARG,
            "isosurface: more than 2^32 nodes on one rank (%lld)", (long long)m->n_nodes);
  int nth = 1;
  (void)threads;
#ifdef _OPENMP
  nth = threads > 0 ? threads : omp_get_max_threads();
#endif
  if (nth > INS_ISO_MAX_THREADS) nth = INS_ISO_MAX_THREADS;
  if (nth < 1) nth = 1;
  iso->threads = nth;
  if (nth > 1 && !iso->loc) {
    iso->loc = ins_calloc(INS_ISO_MAX_THREADS, sizeof *iso->loc);
    INS_CHECK(e, iso->loc, INS_ERR_NOMEM, "isosurface: out of memory");
  }
  hexcut hc;
  hexcut_init(&hc);
  pthread_once(&topo_once, topo_init);
  for (int l0 = 0; l0 < nlev; l0 += INS_ISO_PASS) {
    int nl = nlev - l0 < INS_ISO_PASS ? nlev - l0 : INS_ISO_PASS;
    const uint64_t *bits = NULL;
    const double *plane = iso->plane && nlev == 1 && !xyz ? iso->plane : NULL;
    if (nl == 1) {
      INS_TRY(ins_reserve(e, (void **)&iso->bits, &iso->bits_cap, (m->n_nodes + 63) / 64,
                          sizeof *iso->bits));
      if (classify_bits(m, scalar, lev[l0], plane, m->n_nodes, iso->bits, nth)) bits = iso->bits;
    }
    if (!bits) {
      INS_TRY(ins_reserve(e, (void **)&iso->sign, &iso->sign_cap, m->n_nodes, 1));
      if (plane)
        classify_plane(m, plane, m->n_nodes, iso->sign, nth);
      else
        classify(scalar, m->n_nodes, lev + l0, nl, iso->sign, nth);
    }
    pass ps = {iso, iso->nv, e, 0, m, NULL, 0};
    const ins_hexidx *ix = iso->idx && iso->idx->n_hex == m->n_hex ? iso->idx : NULL;
    /* A surface crosses O(n^(2/3)) of n hexes; start the table there. */
    double side = cbrt((double)m->n_hex);
    if (!ix) INS_TRY(hash_init(e, iso, (int64_t)(side * side)));
    if (ix) {
      /* The index's fixed chunks: scanned and cut in parallel (any thread
       * takes the next chunk), merged in chunk order. */
      ins_status st[INS_ISO_MAX_THREADS];
      ins_err te[INS_ISO_MAX_THREADS];
      int64_t nseam[INS_ISO_MAX_THREADS];
      int nch = ix->nchunk;
      cutjob job = {m,   NULL,     0,   scalar,    lev + l0, nl,   tag0 + l0,
                    xyz, xyz_user, &hc, iso->sign, bits,     plane ? plane + 3 : iso->grad,
                    plane, hex_act};
      if (!iso->loc) {
        iso->loc = ins_calloc(INS_ISO_MAX_THREADS, sizeof *iso->loc);
        INS_CHECK(e, iso->loc, INS_ERR_NOMEM, "isosurface: out of memory");
      }
      OMP(omp parallel for num_threads(nth) schedule(dynamic, 1))
      for (int c = 0; c < nch; c++) {
        iso->nhit[c] = 0;
        st[c] = scan_idx(&te[c], iso, c, ix, bits);
        if (st[c] != INS_OK) continue;
        ins_iso *loc = &iso->loc[c];
        ins_iso_reset(loc);
        st[c] = hash_init(&te[c], loc, iso->nhit[c]);
        pass pl = {loc, 0, &te[c], 0, m, ix->seam, 0};
        if (st[c] == INS_OK) st[c] = cut_hits(&pl, &job, iso->hit[c], iso->nhit[c]);
        nseam[c] = pl.nseam;
      }
      for (int c = 0; c < nch; c++)
        if (st[c] != INS_OK) {
          *e = te[c];
          return st[c];
        }
      int64_t ns = 0;
      for (int c = 0; c < nch; c++) ns += nseam[c];
      INS_TRY(hash_init(e, iso, ns));
      for (int c = 0; c < nch; c++) INS_TRY(merge_local(&ps, &iso->loc[c]));
    }
    for (int bi = 0; bi < m->n_blocks && !ix; bi++) {
      const ins_block *b = &m->blocks[bi];
      if (b->type != INS_HEX8 || b->n == 0) continue;
      /* Scan in nc contiguous chunks, cut each chunk into its own local
       * buffers (in parallel), then merge the chunks in order: the geometry
       * does not depend on the thread count. */
      ins_status st[INS_ISO_MAX_THREADS];
      ins_err te[INS_ISO_MAX_THREADS];
      int nc = b->n < 4096 ? 1 : nth;
      cutjob job = {m,   b,        bi,  scalar,    lev + l0, nl,   tag0 + l0,
                    xyz, xyz_user, &hc, iso->sign, bits,     plane ? plane + 3 : iso->grad,
                    plane, NULL};
      OMP(omp parallel for num_threads(nc) schedule(static, 1))
      for (int c = 0; c < nc; c++) {
        iso->nhit[c] = 0;
        st[c] = scan(&te[c], iso, c, b, bi, b->n * c / nc, b->n * (c + 1) / nc, hex_act, bits);
        if (st[c] != INS_OK || nc == 1) continue;
        ins_iso *loc = &iso->loc[c];
        ins_iso_reset(loc);
        st[c] = hash_init(&te[c], loc, iso->nhit[c]);
        pass pl = {loc, 0, &te[c], 0, m, NULL, 0};
        if (st[c] == INS_OK) st[c] = cut_hits(&pl, &job, iso->hit[c], iso->nhit[c]);
      }
      for (int c = 0; c < nc; c++)
        if (st[c] != INS_OK) {
          *e = te[c];
          return st[c];
        }
      if (nc == 1)
        INS_TRY(cut_hits(&ps, &job, iso->hit[0], iso->nhit[0]));
      else
        for (int c = 0; c < nc; c++) INS_TRY(merge_local(&ps, &iso->loc[c]));
    }
    OMP(omp parallel for num_threads(out_threads(iso, iso->nv - ps.first)) schedule(static))
    for (int64_t i = ps.first; i < iso->nv; i++) memcpy(iso->v[i].g, &iso->gacc[3 * i], 3 * sizeof(double));
  }
  return INS_OK;
}

ins_status ins_ctx_hexidx(ins_context ctx, const ins_hexidx **ix) {
  *ix = NULL;
  if (!ctx->hexidx) {
    ins_hexidx *h = ins_calloc(1, sizeof *h);
    INS_CHECK(&ctx->err, h, INS_ERR_NOMEM, "hex index: out of memory");
    ins_status st = ins_hexidx_build(&ctx->err, &ctx->mesh, h);
    if (st != INS_OK) {
      ins_free(h);
      return st;
    }
    ctx->hexidx = h;
  }
  *ix = ctx->hexidx;
  return INS_OK;
}

void ins_ctx_hexidx_free(ins_context ctx) {
  if (!ctx->hexidx) return;
  ins_hexidx_free(ctx->hexidx);
  ins_free(ctx->hexidx);
  ctx->hexidx = NULL;
}

/* Effective gradient of vertex i: its own sum, or the sum over a centroid's loop. */
static void vert_grad(const ins_iso *iso, int64_t i, double g[3]) {
  const ins_iso_vert *v = &iso->v[i];
  if (v->a >= 0) {
    memcpy(g, v->g, 3 * sizeof *g);
    return;
  }
  g[0] = g[1] = g[2] = 0;
  const int64_t *c = iso->cen + v->b;
  for (int64_t k = 1; k <= c[0]; k++)
    for (int d = 0; d < 3; d++) g[d] += iso->v[c[k]].g[d];
}

void ins_iso_normals(const ins_iso *iso, float *nrm) {
  bool any_zero = false;
  (void)out_threads;
  OMP(omp parallel for num_threads(out_threads(iso, iso->nv)) schedule(static) reduction(|| : any_zero))
  for (int64_t i = 0; i < iso->nv; i++) {
    double g[3];
    vert_grad(iso, i, g);
    double l = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    if (l > 0) {
      for (int c = 0; c < 3; c++) nrm[3 * i + c] = (float)(g[c] / l);
    } else {
      nrm[3 * i] = nrm[3 * i + 1] = nrm[3 * i + 2] = 0;
      any_zero = true;
    }
  }
  if (!any_zero) return;
  /* Where the gradient vanished (collapsed corners): area-weighted triangle
   * normals, which point the same way by the winding. */
  for (int64_t t = 0; t < iso->nt; t++) {
    const int64_t *v = iso->t[t].v;
    const double *p0 = iso->v[v[0]].p, *p1 = iso->v[v[1]].p, *p2 = iso->v[v[2]].p;
    double a[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
    double b[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
    double n[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    for (int k = 0; k < 3; k++) {
      double g[3];
      vert_grad(iso, v[k], g);
      if (g[0] == 0 && g[1] == 0 && g[2] == 0)
        for (int c = 0; c < 3; c++) nrm[3 * v[k] + c] += (float)n[c];
    }
  }
  for (int64_t i = 0; i < iso->nv; i++) {
    double g[3];
    vert_grad(iso, i, g);
    if (g[0] != 0 || g[1] != 0 || g[2] != 0) continue;
    float *q = nrm + 3 * i;
    double l = sqrt((double)q[0] * q[0] + (double)q[1] * q[1] + (double)q[2] * q[2]);
    if (l > 0)
      for (int c = 0; c < 3; c++) q[c] = (float)(q[c] / l);
  }
}

void ins_iso_interp(const ins_iso *iso, const ins_field *f, float *out) {
  int nc = f->ncomp;
  /* edge vertices in parallel, then the centroids (their loops' vertices come first) */
  OMP(omp parallel for num_threads(out_threads(iso, iso->nv)) schedule(static))
  for (int64_t i = 0; i < iso->nv; i++) {
    const ins_iso_vert *v = &iso->v[i];
    float *o = out + (int64_t)nc * i;
    if (v->a >= 0)
      for (int c = 0; c < nc; c++) {
        double fa = ins_field_nodal_get(f, v->a, c), fb = ins_field_nodal_get(f, v->b, c);
        o[c] = (float)(fa + v->t * (fb - fa));
      }
  }
  if (iso->ncen == 0) return;
  for (int64_t i = 0; i < iso->nv; i++) {
    const ins_iso_vert *v = &iso->v[i];
    float *o = out + (int64_t)nc * i;
    if (v->a >= 0) {
      continue;
    } else {
      const int64_t *cl = iso->cen + v->b;
      for (int c = 0; c < nc; c++) {
        double s = 0;
        for (int64_t k = 1; k <= cl[0]; k++) s += out[(int64_t)nc * cl[k] + c];
        o[c] = (float)(s / (double)cl[0]);
      }
    }
  }
}

ins_status ins_iso_to_polydata(ins_err *e, const ins_iso *iso, ins_polydata *pd) {
  INS_TRY(ins_pd_reserve_points(e, pd, iso->nv));
  OMP(omp parallel for num_threads(out_threads(iso, iso->nv)) schedule(static))
  for (int64_t i = 0; i < iso->nv; i++) memcpy(pd->pts + 3 * i, iso->v[i].p, 3 * sizeof(double));
  pd->npts = iso->nv;
  INS_TRY(ins_reserve(e, (void **)&pd->poly_off, &pd->poly_off_cap, iso->nt + 1,
                      sizeof *pd->poly_off));
  INS_TRY(ins_reserve(e, (void **)&pd->poly_conn, &pd->poly_conn_cap, 3 * iso->nt,
                      sizeof *pd->poly_conn));
  OMP(omp parallel for num_threads(out_threads(iso, iso->nt)) schedule(static))
  for (int64_t t = 0; t < iso->nt; t++) {
    pd->poly_off[t] = 3 * t;
    memcpy(pd->poly_conn + 3 * t, iso->t[t].v, 3 * sizeof(int64_t));
  }
  pd->poly_off[iso->nt] = 3 * iso->nt;
  pd->npolys = iso->nt;
  float *nrm;
  INS_TRY(ins_pd_point_array(e, pd, "Normals", 3, INS_FLOAT32, iso->nv, (void **)&nrm));
  ins_iso_normals(iso, nrm);
  return INS_OK;
}

/* ---------------------------------------------------------------- plane clip */

/* One output point of a clip: a copy of input point a (b < 0), or the cut of
 * edge (a, b) at a + t (b - a). */
typedef struct clip_src {
  int64_t a, b;
  double t;
} clip_src;

typedef struct clipper {
  ins_err *e;
  const ins_polydata *in;
  ins_polydata *out;
  const double *d;     /* signed distance per input point */
  int64_t *map;        /* input point -> output point + 1 */
  clip_src *src;
  int64_t nsrc, src_cap;
  ins_iso_slot *tab;   /* cut points by input edge */
  int64_t tcap, tused;
  int64_t *cell_src;   /* output cell -> input cell */
  int64_t ncell, cell_cap;
} clipper;

static ins_status clip_emit(clipper *c, int64_t a, int64_t b, double t, int64_t *id) {
  INS_TRY(ins_reserve(c->e, (void **)&c->src, &c->src_cap, c->nsrc + 1, sizeof *c->src));
  const double *pa = c->in->pts + 3 * a;
  double p[3] = {pa[0], pa[1], pa[2]};
  if (b >= 0) {
    const double *pb = c->in->pts + 3 * b;
    for (int k = 0; k < 3; k++) p[k] += t * (pb[k] - pa[k]);
  }
  INS_TRY(ins_pd_add_point(c->e, c->out, p, id));
  c->src[c->nsrc++] = (clip_src){a, b, t};
  return INS_OK;
}

static ins_status clip_keep(clipper *c, int64_t a, int64_t *id) {
  if (c->map[a]) {
    *id = c->map[a] - 1;
    return INS_OK;
  }
  INS_TRY(clip_emit(c, a, -1, 0, id));
  c->map[a] = *id + 1;
  return INS_OK;
}

/* The point where edge (a, b) meets the plane, shared by the cells of the edge. */
static ins_status clip_cut(clipper *c, int64_t a, int64_t b, int64_t *id) {
  if (c->d[a] == 0) return clip_keep(c, a, id); /* the plane through a kept point */
  if (c->d[b] == 0) return clip_keep(c, b, id);
  if (a > b) {
    int64_t t = a;
    a = b;
    b = t;
  }
  if (2 * (c->tused + 1) > c->tcap) {
    int64_t cap = c->tcap ? 2 * c->tcap : 1024;
    ins_iso_slot *nt = ins_calloc((size_t)cap, sizeof *nt);
    INS_CHECK(c->e, nt, INS_ERR_NOMEM, "clip: out of memory");
    for (int64_t i = 0; i < c->tcap; i++) {
      if (!c->tab[i].id) continue;
      uint64_t h = hash3(c->tab[i].a, c->tab[i].b, 0) & (uint64_t)(cap - 1);
      while (nt[h].id) h = (h + 1) & (uint64_t)(cap - 1);
      nt[h] = c->tab[i];
    }
    ins_free(c->tab);
    c->tab = nt;
    c->tcap = cap;
  }
  uint64_t mask = (uint64_t)c->tcap - 1, h = hash3(a, b, 0) & mask;
  while (c->tab[h].id) {
    if (c->tab[h].a == a && c->tab[h].b == b) {
      *id = c->tab[h].id - 1;
      return INS_OK;
    }
    h = (h + 1) & mask;
  }
  double da = c->d[a], db = c->d[b];
  INS_TRY(clip_emit(c, a, b, da / (da - db), id));
  c->tab[h] = (ins_iso_slot){a, b, 0, *id + 1};
  c->tused++;
  return INS_OK;
}

static ins_status clip_cell(clipper *c, int64_t in_cell) {
  INS_TRY(ins_reserve(c->e, (void **)&c->cell_src, &c->cell_cap, c->ncell + 1, sizeof *c->cell_src));
  c->cell_src[c->ncell++] = in_cell;
  return INS_OK;
}

static ins_status clip_run(clipper *c, int64_t **buf, int64_t *buf_cap) {
  const ins_polydata *in = c->in;
  for (int64_t v = 0; v < in->nverts; v++) {
    int64_t a = in->vert_conn[v], id;
    if (c->d[a] < 0) continue;
    INS_TRY(clip_keep(c, a, &id));
    INS_TRY(ins_pd_add_vert(c->e, c->out, id));
    INS_TRY(clip_cell(c, v));
  }
  for (int64_t l = 0; l < in->nlines; l++) {
    const int64_t *pt = in->line_conn + in->line_off[l];
    int n = (int)(in->line_off[l + 1] - in->line_off[l]), m = 0;
    INS_TRY(ins_reserve(c->e, (void **)buf, buf_cap, 2 * n + 2, sizeof **buf));
    for (int k = 0; k < n; k++) {
      bool in_k = c->d[pt[k]] >= 0;
      if (k > 0 && in_k != (c->d[pt[k - 1]] >= 0)) {
        INS_TRY(clip_cut(c, pt[k - 1], pt[k], &(*buf)[m]));
        if (m == 0 || (*buf)[m] != (*buf)[m - 1]) m++;
        if (!in_k) { /* the piece ends at the cut */
          if (m >= 2) {
            INS_TRY(ins_pd_add_line(c->e, c->out, *buf, m));
            INS_TRY(clip_cell(c, in->nverts + l));
          }
          m = 0;
        } else { /* a piece starts at the cut */
          (*buf)[0] = (*buf)[m - 1];
          m = 1;
        }
      }
      if (in_k) {
        INS_TRY(clip_keep(c, pt[k], &(*buf)[m]));
        if (m == 0 || (*buf)[m] != (*buf)[m - 1]) m++;
      }
    }
    if (m >= 2) {
      INS_TRY(ins_pd_add_line(c->e, c->out, *buf, m));
      INS_TRY(clip_cell(c, in->nverts + l));
    }
  }
  for (int64_t q = 0; q < in->npolys; q++) {
    const int64_t *pt = in->poly_conn + in->poly_off[q];
    int n = (int)(in->poly_off[q + 1] - in->poly_off[q]), m = 0;
    INS_TRY(ins_reserve(c->e, (void **)buf, buf_cap, 2 * n + 2, sizeof **buf));
    for (int k = 0; k < n; k++) { /* Sutherland-Hodgman against one plane */
      int64_t a = pt[k], b = pt[(k + 1) % n];
      bool ia = c->d[a] >= 0, ib = c->d[b] >= 0;
      if (ia) INS_TRY(clip_keep(c, a, &(*buf)[m++]));
      if (ia != ib) INS_TRY(clip_cut(c, a, b, &(*buf)[m++]));
    }
    /* a cut through a vertex makes the cut point coincide with it: drop repeats */
    int r = 0;
    for (int k = 0; k < m; k++)
      if (r == 0 || (*buf)[r - 1] != (*buf)[k]) (*buf)[r++] = (*buf)[k];
    while (r > 1 && (*buf)[r - 1] == (*buf)[0]) r--;
    if (r < 3) continue;
    INS_TRY(ins_pd_add_poly(c->e, c->out, *buf, r));
    INS_TRY(clip_cell(c, in->nverts + in->nlines + q));
  }
  return INS_OK;
}

static void arr_set(ins_array *a, int64_t i, double v) {
  switch (a->type) {
  case INS_FLOAT32: ((float *)a->data)[i] = (float)v; break;
  case INS_FLOAT64: ((double *)a->data)[i] = v; break;
  case INS_INT32: ((int32_t *)a->data)[i] = (int32_t)v; break;
  case INS_INT64: ((int64_t *)a->data)[i] = (int64_t)v; break;
  case INS_UINT8: ((uint8_t *)a->data)[i] = (uint8_t)v; break;
  }
}

static ins_status clip_arrays(clipper *c) {
  const ins_polydata *in = c->in;
  ins_polydata *out = c->out;
  for (int k = 0; k < in->npa; k++) {
    const ins_array *ia = &in->pa[k];
    void *data;
    INS_TRY(ins_pd_point_array(c->e, out, ia->name, ia->ncomp, ia->type, out->npts, &data));
    ins_array *oa = &out->pa[out->npa - 1];
    bool real = ia->type == INS_FLOAT32 || ia->type == INS_FLOAT64;
    int nc = ia->ncomp;
    for (int64_t i = 0; i < c->nsrc; i++) {
      const clip_src *s = &c->src[i];
      /* integers: the value of the endpoint on the kept side */
      int64_t from = s->b < 0 || real || c->d[s->a] >= 0 ? s->a : s->b;
      for (int q = 0; q < nc; q++) {
        double v = ins_array_get(ia, from * nc + q);
        if (s->b >= 0 && real) v += s->t * (ins_array_get(ia, s->b * nc + q) - v);
        arr_set(oa, i * nc + q, v);
      }
      if (s->b >= 0 && real && nc == 3 && strcmp(ia->name, "Normals") == 0) {
        double l = 0;
        for (int q = 0; q < 3; q++) l += ins_array_get(oa, i * 3 + q) * ins_array_get(oa, i * 3 + q);
        l = sqrt(l);
        if (l > 0)
          for (int q = 0; q < 3; q++) arr_set(oa, i * 3 + q, ins_array_get(oa, i * 3 + q) / l);
      }
    }
  }
  for (int k = 0; k < in->nca; k++) {
    const ins_array *ia = &in->ca[k];
    void *data;
    INS_TRY(ins_pd_cell_array(c->e, out, ia->name, ia->ncomp, ia->type, c->ncell, &data));
    size_t sz = ins_dtype_size(ia->type) * (size_t)ia->ncomp;
    for (int64_t i = 0; i < c->ncell; i++)
      memcpy((char *)data + (size_t)i * sz, (const char *)ia->data + (size_t)c->cell_src[i] * sz, sz);
  }
  return INS_OK;
}

ins_status ins_pd_clip_plane(ins_err *e, const ins_polydata *in, const double p[3],
                             const double n[3], ins_polydata *out) {
  INS_CHECK(e, in != out, INS_ERR_ARG, "clip: input and output polydata must differ");
  double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  INS_CHECK(e, l > 0 && isfinite(l), INS_ERR_ARG, "clip: the plane normal is zero");
  ins_pd_reset(out);
  clipper c = {0};
  c.e = e;
  c.in = in;
  c.out = out;
  int64_t np = in->npts > 0 ? in->npts : 1;
  double *d = ins_malloc((size_t)np * sizeof *d);
  c.map = ins_calloc((size_t)np, sizeof *c.map);
  int64_t *buf = NULL, buf_cap = 0;
  ins_status st = INS_OK;
  if (!d || !c.map) st = INS_ERR(e, INS_ERR_NOMEM, "clip: out of memory for %lld points",
                                 (long long)in->npts);
  if (st == INS_OK) {
    for (int64_t i = 0; i < in->npts; i++) {
      const double *x = in->pts + 3 * i;
      d[i] = ((x[0] - p[0]) * n[0] + (x[1] - p[1]) * n[1] + (x[2] - p[2]) * n[2]) / l;
    }
    c.d = d;
    st = clip_run(&c, &buf, &buf_cap);
  }
  if (st == INS_OK) st = clip_arrays(&c);
  ins_free(d);
  ins_free(c.map);
  ins_free(c.src);
  ins_free(c.tab);
  ins_free(c.cell_src);
  ins_free(buf);
  return st;
}

/* ---------------------------------------------------------------- extracts */

#define ISO_MAX_LEVELS 64
#define CUT_MAX_PLANES 16

typedef struct iso_priv {
  const char *field;          /* isosurface: the nodal scalar */
  ins_cfg_node *field_node;
  double lev[ISO_MAX_LEVELS];
  int nlev;
  int nplanes;                /* cutplane */
  double pt[CUT_MAX_PLANES][3], nrm[CUT_MAX_PLANES][3];
  ins_iso iso;
  double *dist;
  int64_t dist_cap;
  /* cutplane: the kept geometry (see cut_cache_valid) */
  bool cut_cached, cut_act_set;
  uint8_t *cut_act; /* the hex activity it was cut with */
  int64_t cut_act_cap;
  int64_t cut_reused; /* runs that reused it */
} iso_priv;

typedef struct xyz_user {
  ins_context ctx;
  const ins_extract *ex;
  const ins_field *disp;
} xyz_user;

static void xyz_deformed(void *user, int64_t i, double p[3]) {
  const xyz_user *u = user;
  ins_extract_node_xyz(u->ctx, u->ex, u->disp, i, p);
}

static ins_status priv_new(ins_context ctx, ins_extract *ex, iso_priv **p) {
  *p = ins_calloc(1, sizeof **p);
  INS_CHECK(&ctx->err, *p, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  ex->priv = *p;
  return INS_OK;
}

static void iso_destroy(ins_extract *ex) {
  iso_priv *p = ex->priv;
  if (!p) return;
  ins_iso_free(&p->iso);
  ins_free(p->dist);
  ins_free(p->cut_act);
  ins_free(p);
  ex->priv = NULL;
}

/* Resolve the displacement field an extract asks for (NULL: undeformed). */
static ins_status get_disp(ins_context ctx, const ins_extract *ex, ins_field **disp) {
  *disp = NULL;
  if (ex->displacement_field && ex->displacement_scale != 0.0) {
    INS_TRY(ins_field_resolve(ctx, ex->displacement_field, disp));
    INS_CHECK(&ctx->err, (*disp)->assoc == INS_NODAL && (*disp)->ncomp == 3, INS_ERR_FIELD,
              "extract %s: displacement field '%s' must be a nodal vector", ex->name,
              ex->displacement_field);
  }
  return INS_OK;
}

/* The kernel's output as the extract's polydata: geometry, normals, the
 * selected fields (nodal ones interpolated on the edges, element ones as cell
 * data of the hex that made each triangle), material and element id. */
static ins_status iso_fill(ins_context ctx, ins_extract *ex, const ins_iso *iso) {
  ins_err *e = &ctx->err;
  ins_polydata *pd = &ex->pd;
  ins_pd_reset(pd);
  INS_TRY(ins_iso_to_polydata(e, iso, pd));
  for (int i = 0; i < ex->nfields; i++) {
    ins_field *f;
    INS_TRY(ins_field_resolve(ctx, ex->fields[i], &f));
    float *out;
    if (f->assoc == INS_NODAL) {
      INS_TRY(ins_pd_point_array(e, pd, f->name, f->ncomp, INS_FLOAT32, iso->nv, (void **)&out));
      ins_iso_interp(iso, f, out);
    } else {
      INS_TRY(ins_pd_cell_array(e, pd, f->name, f->ncomp, INS_FLOAT32, iso->nt, (void **)&out));
      for (int64_t t = 0; t < iso->nt; t++)
        for (int c = 0; c < f->ncomp; c++)
          out[t * f->ncomp + c] = (float)ins_field_elem_get(f, iso->t[t].block, iso->t[t].elem, c);
    }
  }
  int32_t *mat;
  int64_t *gid;
  INS_TRY(ins_pd_cell_array(e, pd, "material", 1, INS_INT32, iso->nt, (void **)&mat));
  INS_TRY(ins_pd_cell_array(e, pd, "element_id", 1, INS_INT64, iso->nt, (void **)&gid));
  OMP(omp parallel for num_threads(out_threads(iso, iso->nt)) schedule(static))
  for (int64_t t = 0; t < iso->nt; t++) {
    const ins_block *b = &ctx->mesh.blocks[iso->t[t].block];
    mat[t] = ins_block_material(b, iso->t[t].elem);
    gid[t] = ins_block_gid(b, iso->t[t].elem);
  }
  return INS_OK;
}

/* A name given by a type key (`field:`) must be known like the `fields:`. */
static ins_status check_field_name(ins_context ctx, const ins_cfg_node *n, const char *name) {
  if (!ins_field_known(ctx, name))
    return ins_cfg_error(&ctx->err, &ctx->cfg, n,
                         "unknown field '%s' (not registered by the solver and not derivable)",
                         name);
  return INS_OK;
}

static ins_status isosurface_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  iso_priv *p;
  INS_TRY(priv_new(ctx, ex, &p));
  ins_err *e = &ctx->err;
  p->field_node = ins_cfg_get(node, "field");
  if (!p->field_node) return ins_cfg_error(e, &ctx->cfg, node, "missing key 'field'");
  INS_TRY(ins_cfg_string(e, &ctx->cfg, node, "field", NULL, &p->field));
  if (!ins_cfg_get(node, "values")) return ins_cfg_error(e, &ctx->cfg, node, "missing key 'values'");
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, node, "values", 1, ISO_MAX_LEVELS, p->lev, &p->nlev));
  for (int i = 0; i < p->nlev; i++)
    if (!isfinite(p->lev[i]))
      return ins_cfg_error(e, &ctx->cfg, ins_cfg_get(node, "values"), "values must be finite");
  if (ctx->declared_fields) INS_TRY(check_field_name(ctx, p->field_node, p->field));
  return INS_OK;
}

/* At the commit: the mesh's hex index, shared by the context's isosurfaces
 * and cut planes, is built once here rather than in a step. */
static ins_status isosurface_prepare(ins_context ctx, ins_extract *ex) {
  iso_priv *p = ex->priv;
  INS_TRY(check_field_name(ctx, p->field_node, p->field));
  const ins_hexidx *ix;
  return ins_ctx_hexidx(ctx, &ix);
}

static ins_status cutplane_prepare(ins_context ctx, ins_extract *ex) {
  (void)ex;
  const ins_hexidx *ix;
  return ins_ctx_hexidx(ctx, &ix);
}

static ins_status isosurface_run_body(ins_context ctx, ins_extract *ex) {
  iso_priv *p = ex->priv;
  ins_err *e = &ctx->err;
  ins_field *f, *disp;
  INS_TRY(ins_field_resolve(ctx, p->field, &f));
  INS_CHECK(e, f->assoc == INS_NODAL, INS_ERR_FIELD,
            "extract %s: isosurface field '%s' is an element field; it needs nodal values",
            ex->name, p->field);
  INS_CHECK(e, f->ncomp == 1, INS_ERR_FIELD,
            "extract %s: isosurface field '%s' has %d components; name a scalar such as "
            "'%s_magnitude' or '%s_x'",
            ex->name, p->field, f->ncomp, p->field, p->field);
  INS_TRY(get_disp(ctx, ex, &disp));
  xyz_user u = {ctx, ex, disp};
  ins_iso_reset(&p->iso);
  INS_TRY(ins_ctx_hexidx(ctx, &p->iso.idx));
  INS_TRY(ins_iso_levels(e, &p->iso, &ctx->mesh, &f->comp[0], p->lev, p->nlev, 0,
                         ctx->seva_built ? ctx->st.act : NULL, disp ? xyz_deformed : NULL, &u,
                         ctx->threads));
  INS_TRY(iso_fill(ctx, ex, &p->iso));
  float *lv;
  INS_TRY(ins_pd_point_array(e, &ex->pd, p->field, 1, INS_FLOAT32, p->iso.nv, (void **)&lv));
  for (int64_t i = 0; i < p->iso.nv; i++) lv[i] = (float)p->lev[p->iso.v[i].tag];
  return INS_OK;
}

/* A plane from a map with `point` and `normal`. */
static ins_status parse_plane(ins_context ctx, ins_cfg_node *map, double pt[3], double nrm[3]) {
  ins_err *e = &ctx->err;
  int n;
  if (!ins_cfg_get(map, "point")) return ins_cfg_error(e, &ctx->cfg, map, "missing key 'point'");
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, map, "point", 3, 3, pt, &n));
  if (!ins_cfg_get(map, "normal"))
    return ins_cfg_error(e, &ctx->cfg, map, "missing key 'normal'");
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, map, "normal", 3, 3, nrm, &n));
  double l = sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
  if (!(l > 0) || !isfinite(l) || !isfinite(pt[0] + pt[1] + pt[2]))
    return ins_cfg_error(e, &ctx->cfg, ins_cfg_get(map, "normal"),
                         "the plane needs a finite point and a nonzero normal");
  for (int k = 0; k < 3; k++) nrm[k] /= l;
  return INS_OK;
}

ins_status ins_cfg_plane(ins_context ctx, ins_cfg_node *map, double pt[3], double nrm[3]) {
  return parse_plane(ctx, map, pt, nrm);
}

static ins_status cutplane_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  iso_priv *p;
  INS_TRY(priv_new(ctx, ex, &p));
  ins_err *e = &ctx->err;
  ins_cfg_node *planes = ins_cfg_get(node, "planes");
  bool single = ins_cfg_get(node, "point") || ins_cfg_get(node, "normal");
  if (planes && single)
    return ins_cfg_error(e, &ctx->cfg, planes, "give either 'planes' or 'point' and 'normal'");
  if (!planes) {
    p->nplanes = 1;
    return parse_plane(ctx, node, p->pt[0], p->nrm[0]);
  }
  if (planes->kind != INS_CFG_SEQ || planes->n < 1 || planes->n > CUT_MAX_PLANES)
    return ins_cfg_error(e, &ctx->cfg, planes, "expected a list of 1 to %d planes, each a map "
                                                "with 'point' and 'normal'", CUT_MAX_PLANES);
  for (int i = 0; i < planes->n; i++) {
    ins_cfg_node *m = planes->child[i];
    m->used = true;
    if (m->kind != INS_CFG_MAP)
      return ins_cfg_error(e, &ctx->cfg, m, "a plane is a map with 'point' and 'normal'");
    INS_TRY(parse_plane(ctx, m, p->pt[i], p->nrm[i]));
  }
  p->nplanes = planes->n;
  return INS_OK;
}

/* The cut's geometry depends on the coordinates, the planes and the hex
 * activity only: with coordinates declared static (ins_mesh_set_coords_static)
 * and no displacement, it is kept while the activity the kernel saw is
 * unchanged, and a step only re-interpolates the fields onto it. */
static bool cut_cache_valid(ins_context ctx, const iso_priv *p, const ins_field *disp) {
  if (!p->cut_cached || disp || !ctx->mesh.coords_static) return false;
  const uint8_t *act = ctx->seva_built ? ctx->st.act : NULL;
  if ((act != NULL) != p->cut_act_set) return false;
  return !act || memcmp(act, p->cut_act, (size_t)ctx->mesh.n_hex) == 0;
}

static ins_status cutplane_run_body(ins_context ctx, ins_extract *ex) {
  iso_priv *p = ex->priv;
  ins_err *e = &ctx->err;
  const ins_mesh *m = &ctx->mesh;
  ins_field *disp;
  INS_TRY(get_disp(ctx, ex, &disp));
  if (cut_cache_valid(ctx, p, disp)) {
    p->cut_reused++;
  } else {
    p->cut_cached = false;
    xyz_user u = {ctx, ex, disp};
    const uint8_t *act = ctx->seva_built ? ctx->st.act : NULL;
    ins_iso_reset(&p->iso);
    INS_TRY(ins_ctx_hexidx(ctx, &p->iso.idx));
    ins_view dv = {p->dist, INS_FLOAT64, sizeof(double)};
    static const double zero = 0.0;
    for (int k = 0; k < p->nplanes; k++) {
      const double *q = p->pt[k], *n = p->nrm[k];
      double pl[6] = {q[0], q[1], q[2], n[0], n[1], n[2]};
      if (disp) { /* distances of the deformed nodes */
        INS_TRY(ins_reserve(e, (void **)&p->dist, &p->dist_cap, m->n_nodes > 0 ? m->n_nodes : 1,
                            sizeof *p->dist));
        dv.data = p->dist;
        for (int64_t i = 0; i < m->n_nodes; i++) {
          double x[3];
          ins_extract_node_xyz(ctx, ex, disp, i, x);
          p->dist[i] = (x[0] - q[0]) * n[0] + (x[1] - q[1]) * n[1] + (x[2] - q[2]) * n[2];
        }
      }
      /* undeformed: the kernel takes the distances from the coordinates */
      p->iso.plane = disp ? NULL : pl;
      p->iso.grad = n; /* the gradient of the signed distance is the unit normal */
      ins_status st = ins_iso_levels(e, &p->iso, m, &dv, &zero, 1, k, act,
                                     disp ? xyz_deformed : NULL, &u, ctx->threads);
      p->iso.plane = NULL;
      INS_TRY(st);
    }
    if (m->coords_static && !disp) {
      p->cut_act_set = act != NULL;
      if (act) {
        INS_TRY(ins_reserve(e, (void **)&p->cut_act, &p->cut_act_cap, m->n_hex > 0 ? m->n_hex : 1,
                            1));
        memcpy(p->cut_act, act, (size_t)m->n_hex);
      }
      p->cut_cached = true;
    }
  }
  INS_TRY(iso_fill(ctx, ex, &p->iso));
  int32_t *pl;
  INS_TRY(ins_pd_cell_array(e, &ex->pd, "plane", 1, INS_INT32, p->iso.nt, (void **)&pl));
  for (int64_t t = 0; t < p->iso.nt; t++) pl[t] = p->iso.t[t].tag;
  return INS_OK;
}

/* A failed run leaves no half-filled geometry behind. */
static ins_status isosurface_run(ins_context ctx, ins_extract *ex) {
  ins_status st = isosurface_run_body(ctx, ex);
  if (st != INS_OK) ins_pd_reset(&ex->pd);
  return st;
}

const ins_extract_ops ins_extract_isosurface_ops = {
    .type = "isosurface",
    .parse = isosurface_parse,
    .prepare = isosurface_prepare,
    .run = isosurface_run,
    .destroy = iso_destroy,
    .collective = false,
    .writes_vtk = true,
};

/* A failed run leaves no half-filled geometry behind. */
static ins_status cutplane_run(ins_context ctx, ins_extract *ex) {
  ins_status st = cutplane_run_body(ctx, ex);
  if (st != INS_OK) {
    ins_pd_reset(&ex->pd);
    ((iso_priv *)ex->priv)->cut_cached = false;
  }
  return st;
}

const ins_iso *ins_iso_of(const ins_extract *ex) {
  if ((ex->ops != &ins_extract_isosurface_ops && ex->ops != &ins_extract_cutplane_ops) || !ex->priv)
    return NULL;
  return &((const iso_priv *)ex->priv)->iso;
}

int64_t ins_cutplane_reused(const ins_extract *ex) {
  return ex->ops == &ins_extract_cutplane_ops && ex->priv ? ((const iso_priv *)ex->priv)->cut_reused
                                                          : -1;
}

const ins_extract_ops ins_extract_cutplane_ops = {
    .type = "cutplane",
    .parse = cutplane_parse,
    .prepare = cutplane_prepare,
    .run = cutplane_run,
    .destroy = iso_destroy,
    .collective = false,
    .writes_vtk = true,
};
