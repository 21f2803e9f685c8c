/*
 * kernels/hex_cut.c -- the cut of hex8 elements at levels of a nodal scalar (the
 * kernel of isosurfaces and cut planes; the plane clip of a polydata is core/plane_clip.c);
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
#include "alloc.h"
#include "hex_cut.h"
#include "pool.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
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
  iso->nseam_list = 0;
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
  ins_free(iso->seam_list);
  ins_free(iso->gacc);
  memset(iso, 0, sizeof *iso);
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
  double *g = &iso->gacc[3 * *id];
  g[0] = g[1] = g[2] = 0.0;
  return INS_OK;
}

/* A vertex of mesh edge (a, b) at level tag not in the table: appended at
 * slot h (the empty slot its probe ended on).  Kept out of line: most
 * lookups find their vertex. */
static __attribute__((noinline)) ins_status vertex_add(pass *ps, int64_t a, int64_t b, int32_t tag,
                                                       uint64_t key, uint64_t h, int64_t *id) {
  ins_iso *iso = ps->iso;
  INS_TRY(vnew(ps->e, iso, id));
  ins_iso_vert *v = &iso->v[*id];
  v->a = a;
  v->b = b;
  v->tag = tag;
  v->seam = !ps->seam || (bit_at(ps->seam, a) & bit_at(ps->seam, b));
  ps->nseam += v->seam;
  if (ps->seam && v->seam) {
    if (iso->nseam_list == iso->seam_list_cap)
      INS_TRY(ins_reserve(ps->e, (void **)&iso->seam_list, &iso->seam_list_cap,
                          iso->nseam_list + 1, sizeof *iso->seam_list));
    iso->seam_list[iso->nseam_list++] = *id;
  }
  iso->hash[h] = (ins_iso_key){key, (int32_t)(*id + 1), tag};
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

/* Vertex on mesh edge (a, b) at level tag: found or appended (*isnew).  A
 * slot is 16 bytes, so the table of a pass stays in cache. */
static inline ins_status vertex(pass *ps, int64_t a, int64_t b, int32_t tag, int64_t *id,
                                bool *isnew) {
  const ins_iso *iso = ps->iso;
  const ins_iso_key *hash = iso->hash;
  uint64_t key = (uint64_t)a << 32 | (uint64_t)b;
  uint64_t mask = (uint64_t)iso->hcap - 1;
  uint64_t h = key_hash(key, tag) & mask;
  for (;;) {
    const ins_iso_key *sl = &hash[h];
    if (!sl->id) break;
    if (sl->key == key && sl->tag == tag) {
      *id = sl->id - 1;
      *isnew = false;
      return INS_OK;
    }
    h = (h + 1) & mask;
  }
  *isnew = true;
  return vertex_add(ps, a, b, tag, key, h, id);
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

/* Chains the unused segments from[k] -> to[k] (k < ns) into one closed loop,
 * starting with segment i (marked used, as is every segment it takes), into
 * loop[] (reversed when flip).  Returns the loop's length, or 0 when the chain
 * does not close or closes with fewer than 3 vertices. */
static int close_loop(const int64_t *from, const int64_t *to, int ns, bool used[24], int i,
                      bool flip, int64_t loop[24]) {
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
  if (!closed || nl < 3) return 0;
  if (flip)
    for (int k = 0; k < nl / 2; k++) {
      int64_t t = loop[k];
      loop[k] = loop[nl - 1 - k];
      loop[nl - 1 - k] = t;
    }
  return nl;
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
    int nl = close_loop(from, to, ns, used, i, flip, loop);
    if (nl == 0) continue;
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
    if (used[i]) continue; /* (no segment of distinct nodes starts where it ends) */
    int64_t loop[24];
    int lmask[24];
    int nl = close_loop(from, to, ns, used, i, flip, loop);
    if (nl == 0) return false; /* cannot happen with distinct nodes */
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

/* Gradient of the value at n points xi[.][i] of a hex (monomials a, see
 * monomials()): J[r][c] = d x_c / d xi_r and gxi[r] = d value / d xi_r, then
 * g = J^-1 gxi by the adjugate; ok[i] = 0 where J is (nearly) singular.  One
 * point per lane, no branch. */
static void grad_lanes(const double a[8][4], int n, const double xi[3][12], double g[3][12],
                       int64_t ok[12]) {
  int i = 0;
#ifdef __SSE2__
  /* two lanes per step on SSE2 (IEEE double, no fused multiply-add: the bits of
   * the scalar loop below) */
#define ADD _mm_add_pd
#define SUB _mm_sub_pd
#define MUL _mm_mul_pd
#define A(q, c) _mm_set1_pd(a[q][c])
#define VROW0(c) ADD(ADD(ADD(A(1, c), MUL(A(4, c), x1)), MUL(A(6, c), x2)), MUL(MUL(A(7, c), x1), x2))
#define VROW1(c) ADD(ADD(ADD(A(2, c), MUL(A(4, c), x0)), MUL(A(5, c), x2)), MUL(MUL(A(7, c), x0), x2))
#define VROW2(c) ADD(ADD(ADD(A(3, c), MUL(A(5, c), x1)), MUL(A(6, c), x0)), MUL(MUL(A(7, c), x0), x1))
#define VCOF(p, q, r, s) SUB(MUL(p, q), MUL(r, s))
  const __m128d sgn = _mm_set1_pd(-0.0);
  for (; i + 1 < n; i += 2) {
    __m128d x0 = _mm_loadu_pd(&xi[0][i]), x1 = _mm_loadu_pd(&xi[1][i]), x2 = _mm_loadu_pd(&xi[2][i]);
    __m128d J00 = VROW0(0), J01 = VROW0(1), J02 = VROW0(2), J03 = VROW0(3);
    __m128d J10 = VROW1(0), J11 = VROW1(1), J12 = VROW1(2), J13 = VROW1(3);
    __m128d J20 = VROW2(0), J21 = VROW2(1), J22 = VROW2(2), J23 = VROW2(3);
    __m128d c00 = VCOF(J11, J22, J12, J21), c01 = VCOF(J12, J20, J10, J22),
            c02 = VCOF(J10, J21, J11, J20);
    __m128d det = ADD(ADD(MUL(J00, c00), MUL(J01, c01)), MUL(J02, c02));
    __m128d sc = _mm_setzero_pd();
    /* max(f, sc) = f > sc ? f : sc, as the scalar loop */
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J00), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J01), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J02), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J10), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J11), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J12), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J20), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J21), sc);
    sc = _mm_max_pd(_mm_andnot_pd(sgn, J22), sc);
    __m128d lim = MUL(MUL(MUL(_mm_set1_pd(1e-12), sc), sc), sc);
    int okm = _mm_movemask_pd(_mm_cmpgt_pd(_mm_andnot_pd(sgn, det), lim));
    ok[i] = okm & 1;
    ok[i + 1] = (okm >> 1) & 1;
    __m128d c10 = VCOF(J02, J21, J01, J22), c11 = VCOF(J00, J22, J02, J20),
            c12 = VCOF(J01, J20, J00, J21);
    __m128d c20 = VCOF(J01, J12, J02, J11), c21 = VCOF(J02, J10, J00, J12),
            c22 = VCOF(J00, J11, J01, J10);
    __m128d inv = _mm_div_pd(_mm_set1_pd(1.0), det);
    _mm_storeu_pd(&g[0][i], MUL(ADD(ADD(MUL(c00, J03), MUL(c10, J13)), MUL(c20, J23)), inv));
    _mm_storeu_pd(&g[1][i], MUL(ADD(ADD(MUL(c01, J03), MUL(c11, J13)), MUL(c21, J23)), inv));
    _mm_storeu_pd(&g[2][i], MUL(ADD(ADD(MUL(c02, J03), MUL(c12, J13)), MUL(c22, J23)), inv));
  }
#undef ADD
#undef SUB
#undef MUL
#undef A
#undef VROW0
#undef VROW1
#undef VROW2
#undef VCOF
#endif
#define JROW0(c) (a[1][c] + a[4][c] * x1 + a[6][c] * x2 + a[7][c] * x1 * x2)
#define JROW1(c) (a[2][c] + a[4][c] * x0 + a[5][c] * x2 + a[7][c] * x0 * x2)
#define JROW2(c) (a[3][c] + a[5][c] * x1 + a[6][c] * x0 + a[7][c] * x0 * x1)
  for (; i < n; i++) {
    double x0 = xi[0][i], x1 = xi[1][i], x2 = xi[2][i];
    double J00 = JROW0(0), J01 = JROW0(1), J02 = JROW0(2), J03 = JROW0(3);
    double J10 = JROW1(0), J11 = JROW1(1), J12 = JROW1(2), J13 = JROW1(3);
    double J20 = JROW2(0), J21 = JROW2(1), J22 = JROW2(2), J23 = JROW2(3);
    double c00 = J11 * J22 - J12 * J21, c01 = J12 * J20 - J10 * J22, c02 = J10 * J21 - J11 * J20;
    double det = J00 * c00 + J01 * c01 + J02 * c02;
    double sc = 0, f;
    /* fmax, inline, in the order of the rows */
    f = fabs(J00); sc = f > sc ? f : sc;
    f = fabs(J01); sc = f > sc ? f : sc;
    f = fabs(J02); sc = f > sc ? f : sc;
    f = fabs(J10); sc = f > sc ? f : sc;
    f = fabs(J11); sc = f > sc ? f : sc;
    f = fabs(J12); sc = f > sc ? f : sc;
    f = fabs(J20); sc = f > sc ? f : sc;
    f = fabs(J21); sc = f > sc ? f : sc;
    f = fabs(J22); sc = f > sc ? f : sc;
    ok[i] = fabs(det) > 1e-12 * sc * sc * sc;
    double c10 = J02 * J21 - J01 * J22, c11 = J00 * J22 - J02 * J20, c12 = J01 * J20 - J00 * J21;
    double c20 = J01 * J12 - J02 * J11, c21 = J02 * J10 - J00 * J12, c22 = J00 * J11 - J01 * J10;
    double inv = 1.0 / det, g0 = J03, g1 = J13, g2 = J23;
    g[0][i] = (c00 * g0 + c10 * g1 + c20 * g2) * inv;
    g[1][i] = (c01 * g0 + c11 * g1 + c21 * g2) * inv;
    g[2][i] = (c02 * g0 + c12 * g1 + c22 * g2) * inv;
  }
#undef JROW0
#undef JROW1
#undef JROW2
}

/* Cut one hex with distinct nodes by its table entry (the same vertices, in
 * the same order, and the same triangles as cut_hex). */
static ins_status cut_hex_table(pass *ps, const topo *tp, const int64_t nd[8], const double d[8],
                                const double x[8][3], const double a[8][4], int32_t tag,
                                int block, int64_t elem, const double *grad) {
  ins_iso *iso = ps->iso;
  int64_t vid[16];
  double xi[3][12]; /* the element coordinates of the crossed edges' vertices */
  int64_t gv[12];
  int ng = 0;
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
    for (int c = 0; c < 3; c++) xi[c][ng] = hex_xi[la][c] + t * (hex_xi[lb][c] - hex_xi[la][c]);
    gv[ng++] = vid[k];
  }
  if (ng) {
    /* The gradients of the crossed edges side by side (one lane per edge, the
     * same operations as one edge at a time), then summed into their vertices
     * (distinct vertices: the order of the sums does not matter). */
    double g[3][12];
    int64_t ok[12];
    grad_lanes(a, ng, xi, g, ok);
    for (int i = 0; i < ng; i++) {
      if (!ok[i]) continue;
      double *vg = &iso->gacc[3 * gv[i]];
      for (int c = 0; c < 3; c++) vg[c] += g[c][i];
    }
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



static inline uint8_t sign_of(double v, const double *lev, int n) {
  if (!isfinite(v)) return 0x80;
  uint8_t s = 0;
  for (int j = 0; j < n; j++) s |= (uint8_t)((v >= lev[j]) << j);
  return s;
}

/* Grain of the kernels' element-wise loops on the pool (items per chunk). */
#define GRAIN 16384

typedef struct classify_job {
  const ins_view *sv;
  const double *lev;
  int n;
  uint8_t *sign;
} classify_job;

static void classify_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const classify_job *j = arg;
  const ins_view *sv = j->sv;
  if (sv->type == INS_FLOAT64) {
    const char *base = sv->data;
    int64_t st = sv->stride;
    for (int64_t i = lo; i < hi; i++)
      j->sign[i] = sign_of(*(const double *)(base + i * st), j->lev, j->n);
  } else {
    for (int64_t i = lo; i < hi; i++) j->sign[i] = sign_of(ins_view_get(sv, i), j->lev, j->n);
  }
}

/* Sign bits of nodes for levels lev[0..n-1] (n <= 7). */
static void classify(const ins_view *sv, int64_t nn, const double *lev, int n, uint8_t *sign,
                     int threads) {
  classify_job j = {sv, lev, n, sign};
  ins_pool_range(threads, nn, GRAIN, classify_range, &j);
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

typedef struct bits_job {
  const ins_mesh *m;
  const ins_view *sv;
  double lev;
  const double *pl;
  int64_t nn;
  uint64_t *bits;
  int mode;
  atomic_int bad;
} bits_job;

static void bits_range(void *arg, int64_t w0, int64_t w1, int slot) {
  (void)slot;
  bits_job *j = arg;
  const ins_mesh *m = j->m;
  const ins_view *sv = j->sv;
  const double *pl = j->pl;
  const double lev = j->lev;
  int64_t nn = j->nn;
  int bad = 0;
  for (int64_t w = w0; w < w1; w++) {
    double d[64];
    int64_t i0 = 64 * w;
    int n = i0 + 64 < nn ? 64 : (int)(nn - i0);
    switch (j->mode) {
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
    j->bits[w] = pack_bits(d, n, &bad);
  }
  if (bad) atomic_store_explicit(&j->bad, 1, memory_order_relaxed);
}

/* One level straight into bits (value >= level, or the plane's distance >= 0
 * from the coordinates when pl is set); false when a value is not finite
 * (the bits are then not usable: the caller classifies into bytes). */
static bool classify_bits(const ins_mesh *m, const ins_view *sv, double lev, const double *pl,
                          int64_t nn, uint64_t *bits, int threads) {
  int64_t nw = (nn + 63) / 64;
  bool fast = pl ? m->x.type == INS_FLOAT64 && m->y.type == INS_FLOAT64 && m->z.type == INS_FLOAT64
                 : sv->type == INS_FLOAT64;
  bits_job j = {m, sv, lev, pl, nn, bits, pl ? (fast ? 0 : 1) : (fast ? 2 : 3), 0};
  ins_pool_range(threads, nw, GRAIN / 64, bits_range, &j);
  return !atomic_load(&j.bad);
}

/* Sign bytes of the plane's distance (non-finite: 0x80). */
typedef struct plane_job {
  const ins_mesh *m;
  const double *pl;
  uint8_t *sign;
} plane_job;

static void plane_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const plane_job *j = arg;
  const ins_mesh *m = j->m;
  for (int64_t i = lo; i < hi; i++)
    j->sign[i] = sign_of(plane_dist(j->pl, ins_view_get(&m->x, i), ins_view_get(&m->y, i),
                                    ins_view_get(&m->z, i)), (const double[]){0.0}, 1);
}

static void classify_plane(const ins_mesh *m, const double *pl, int64_t nn, uint8_t *sign,
                           int threads) {
  plane_job j = {m, pl, sign};
  ins_pool_range(threads, nn, GRAIN, plane_range, &j);
}

/* Hexes k0..k1-1 of block bi whose corner signs differ, appended to one list. */
static ins_status scan(ins_err *e, ins_iso *iso, int slot, const ins_block *b, int bi,
                       int64_t k0, int64_t k1, const uint8_t *hex_act, const uint64_t *bits) {
  const uint8_t *sign = iso->sign;
  for (int64_t k = k0; k < k1; k++) {
    if (hex_act && !hex_act[b->first + k]) continue;
    int64_t nd[8];
    ins_hex_nodes(b, k, nd);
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
    int bi = ix->clu_block[q];
    if (bits) {
      /* one level, no value that is not finite: count the nodes on the positive
       * side first (no store), the signs of a mixed cluster then */
      int cnt = 0;
      for (int i = 0; i < nn; i++) cnt += bit_at(bits, nl[i]);
      if (cnt == 0 || cnt == nn) continue;
      for (int i = 0; i < nn; i++) ls[i] = bit_at(bits, nl[i]);
      for (int64_t sl = ix->clu_slot[q]; sl < ix->clu_slot[q + 1]; sl++) {
        const uint8_t *l = ix->lnd + 8 * sl;
        uint64_t w = 0; /* the 8 corner signs, one per byte */
        for (int j = 0; j < 8; j++) w |= (uint64_t)ls[l[j]] << (8 * j);
        if (w == 0 || w == 0x0101010101010101ull) continue;
        if (iso->nhit[c] == iso->hit_cap[c])
          INS_TRY(ins_reserve(e, (void **)&iso->hit[c], &iso->hit_cap[c], iso->nhit[c] + 1,
                              sizeof **iso->hit));
        ins_iso_hit *h = &iso->hit[c][iso->nhit[c]++];
        h->elem = ix->elem[sl];
        h->block = bi;
        h->cross = 1;
        for (int j = 0; j < 8; j++) h->sg[j] = (uint8_t)(w >> (8 * j));
        for (int j = 0; j < 8; j++) h->nd[j] = nl[l[j]];
      }
      continue;
    }
    uint8_t an = 0xff, orr = 0;
    for (int i = 0; i < nn; i++) {
      uint8_t sj = sign[nl[i]];
      ls[i] = sj;
      an &= sj;
      orr |= sj;
    }
    if (!(an ^ orr)) continue; /* one side of every level (or every node not finite) */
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
  /* the views' bases and strides once (the loop's stores may alias them for the compiler) */
  const char *const xb = m->x.data, *const yb = m->y.data, *const zb = m->z.data;
  const int64_t xs = m->x.stride, ys = m->y.stride, zs = m->z.stride;
  const bool fxyz = !j->xyz && m->x.type == INS_FLOAT64 && m->y.type == INS_FLOAT64 &&
                    m->z.type == INS_FLOAT64;
  const char *const sb = scalar->data;
  const int64_t ss = scalar->stride;
  const bool fval = !j->plane && scalar->type == INS_FLOAT64;
  const uint8_t *const act = j->act;
  const ins_block *const blocks = m->blocks;
  for (int64_t q = 0; q < nhit; q++) {
    const ins_iso_hit *hit = &hits[q];
    int64_t nd[8];
    if (act) {
      if (q + 8 < nhit) __builtin_prefetch(&act[blocks[hits[q + 8].block].first + hits[q + 8].elem]);
      if (!act[blocks[hit->block].first + hit->elem]) continue;
    }
    if (q + 8 < nhit) { /* the corners of a later hex: random nodes, far apart */
      const uint32_t *pn = hits[q + 8].nd;
      for (int k = 0; k < 8; k++) {
        __builtin_prefetch(xb + (int64_t)pn[k] * xs);
        /* z: the next cache line for a quarter of interleaved nodes */
        __builtin_prefetch(zb + (int64_t)pn[k] * zs);
        if (!j->plane) __builtin_prefetch(sb + (int64_t)pn[k] * ss);
      }
    }
    for (int k = 0; k < 8; k++) nd[k] = hit->nd[k];
    double x[8][3], val[8];
    if (fxyz)
      for (int k = 0; k < 8; k++) {
        x[k][0] = *(const double *)(xb + nd[k] * xs);
        x[k][1] = *(const double *)(yb + nd[k] * ys);
        x[k][2] = *(const double *)(zb + nd[k] * zs);
      }
    else if (j->xyz)
      for (int k = 0; k < 8; k++) j->xyz(j->xyz_user, nd[k], x[k]);
    else
      for (int k = 0; k < 8; k++) ins_node_xyz(m, nd[k], x[k]);
    if (j->plane)
      for (int k = 0; k < 8; k++) val[k] = plane_dist(j->plane, x[k][0], x[k][1], x[k][2]);
    else if (fval)
      for (int k = 0; k < 8; k++) val[k] = *(const double *)(sb + nd[k] * ss);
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

/* The partial cuts of the index's chunks appended to the global cut in chunk
 * order, with the result merge_local would give one chunk after the other, in
 * two phases: the vertices on chunk seams (few) are looked up in chunk order
 * on the calling thread, which fixes every chunk's place in the output; then
 * each chunk copies its own vertices, triangles and centroid lists there, in
 * parallel. */
typedef struct merge_job {
  ins_iso *iso;
  const int64_t *base_v, *base_t, *base_cen;
} merge_job;

static void merge_copy(void *arg, int64_t c, int slot) {
  (void)slot;
  const merge_job *j = arg;
  ins_iso *iso = j->iso, *loc = &iso->loc[c];
  int64_t next = j->base_v[c], first = j->base_v[c];
  for (int64_t i = 0; i < loc->nv; i++) {
    const ins_iso_vert *lv = &loc->v[i];
    if (lv->a >= 0 && lv->seam) {
      if (loc->map[i] >= first) next++; /* new here: written by the first phase */
      continue;
    }
    int64_t id = next++;
    iso->v[id] = *lv;
    if (lv->a >= 0) {
      memcpy(&iso->gacc[3 * id], &loc->gacc[3 * i], 3 * sizeof(double));
    } else {
      const int64_t *cl = loc->cen + lv->b;
      int64_t b = j->base_cen[c] + lv->b;
      iso->v[id].b = b;
      iso->cen[b] = cl[0];
      for (int64_t k = 1; k <= cl[0]; k++) iso->cen[b + k] = loc->map[cl[k]];
      memset(&iso->gacc[3 * id], 0, 3 * sizeof(double));
    }
    loc->map[i] = id;
  }
  for (int64_t t = 0; t < loc->nt; t++) {
    ins_iso_tri *o = &iso->t[j->base_t[c] + t];
    *o = loc->t[t];
    for (int k = 0; k < 3; k++) o->v[k] = loc->map[o->v[k]];
  }
}

static ins_status merge_chunks(pass *ps, int nch, int threads) {
  ins_iso *iso = ps->iso;
  int64_t base_v[INS_ISO_MAX_THREADS], base_t[INS_ISO_MAX_THREADS],
      base_cen[INS_ISO_MAX_THREADS];
  int64_t sv = 0, st = 0, sc = 0;
  for (int c = 0; c < nch; c++) {
    ins_iso *loc = &iso->loc[c];
    sv += loc->nv;
    st += loc->nt;
    sc += loc->ncen;
    INS_TRY(ins_reserve(ps->e, (void **)&loc->map, &loc->map_cap, loc->nv > 0 ? loc->nv : 1,
                        sizeof *loc->map));
  }
  INS_CHECK(ps->e, iso->nv + sv < INT32_MAX - 1, INS_ERR_ARG,
            "isosurface: more than 2^31 vertices on one rank");
  INS_TRY(ins_reserve(ps->e, (void **)&iso->v, &iso->vcap, iso->nv + sv + 1, sizeof *iso->v));
  INS_TRY(ins_reserve(ps->e, (void **)&iso->gacc, &iso->gacc_cap, iso->nv + sv + 1,
                      3 * sizeof(double)));
  INS_TRY(ins_reserve(ps->e, (void **)&iso->t, &iso->tcap, iso->nt + st + 1, sizeof *iso->t));
  INS_TRY(ins_reserve(ps->e, (void **)&iso->cen, &iso->cen_cap, iso->ncen + sc + 1,
                      sizeof *iso->cen));
  /* phase 1: the seam vertices in chunk order (the table, sized for all of
   * them, stays at most half full) */
  uint64_t mask = (uint64_t)iso->hcap - 1;
  int64_t nv = iso->nv;
  for (int c = 0; c < nch; c++) {
    ins_iso *loc = &iso->loc[c];
    base_v[c] = nv;
    base_t[c] = iso->nt;
    base_cen[c] = iso->ncen;
    int64_t dups = 0;
    for (int64_t q = 0; q < loc->nseam_list; q++) {
      int64_t i = loc->seam_list[q];
      const ins_iso_vert *lv = &loc->v[i];
      uint64_t key = (uint64_t)lv->a << 32 | (uint64_t)lv->b;
      uint64_t h = key_hash(key, lv->tag) & mask;
      int64_t id = -1;
      for (;;) {
        const ins_iso_key *sl = &iso->hash[h];
        if (!sl->id) break;
        if (sl->key == key && sl->tag == lv->tag) {
          id = sl->id - 1;
          break;
        }
        h = (h + 1) & mask;
      }
      if (id >= 0) { /* cut in an earlier chunk too: one vertex, the gradients summed */
        for (int d = 0; d < 3; d++) iso->gacc[3 * id + d] += loc->gacc[3 * i + d];
        dups++;
      } else {
        id = nv + i - dups;
        ins_iso_vert *v = &iso->v[id];
        memset(v, 0, sizeof *v);
        v->a = lv->a;
        v->b = lv->b;
        v->tag = lv->tag;
        v->seam = 1;
        v->t = lv->t;
        memcpy(v->p, lv->p, sizeof v->p);
        for (int d = 0; d < 3; d++) iso->gacc[3 * id + d] = 0.0 + loc->gacc[3 * i + d];
        iso->hash[h] = (ins_iso_key){key, (int32_t)(id + 1), lv->tag};
        ps->used++;
      }
      loc->map[i] = id;
    }
    nv += loc->nv - dups;
    iso->nt += loc->nt;
    iso->ncen += loc->ncen;
  }
  iso->nv = nv;
  /* phase 2: every chunk's own vertices, triangles and centroid lists */
  merge_job mj = {iso, base_v, base_t, base_cen};
  ins_pool_for(threads, nch, merge_copy, &mj);
  return INS_OK;
}

/* One chunk of the hex index: scanned and cut into its own partial output. */
typedef struct idx_job {
  ins_iso *iso;
  const ins_hexidx *ix;
  const uint64_t *bits;
  const cutjob *job;
  ins_status *st;
  ins_err *te;
  int64_t *nseam;
} idx_job;

static void idx_chunk(void *arg, int64_t c, int slot) {
  (void)slot;
  const idx_job *j = arg;
  ins_iso *iso = j->iso;
  iso->nhit[c] = 0;
  j->st[c] = scan_idx(&j->te[c], iso, (int)c, j->ix, j->bits);
  j->nseam[c] = 0;
  if (j->st[c] != INS_OK) return;
  ins_iso *loc = &iso->loc[c];
  ins_iso_reset(loc);
  j->st[c] = hash_init(&j->te[c], loc, iso->nhit[c]);
  pass pl = {loc, 0, &j->te[c], 0, j->job->m, j->ix->seam, 0};
  if (j->st[c] == INS_OK) j->st[c] = cut_hits(&pl, j->job, iso->hit[c], iso->nhit[c]);
  j->nseam[c] = pl.nseam;
}

/* One contiguous chunk of a block (no index). */
typedef struct blk_job {
  ins_iso *iso;
  const ins_block *b;
  int bi, nc;
  const uint8_t *hex_act;
  const uint64_t *bits;
  const cutjob *job;
  ins_status *st;
  ins_err *te;
} blk_job;

static void blk_chunk(void *arg, int64_t c, int slot) {
  (void)slot;
  const blk_job *j = arg;
  ins_iso *iso = j->iso;
  const ins_block *b = j->b;
  int nc = j->nc;
  iso->nhit[c] = 0;
  j->st[c] = scan(&j->te[c], iso, (int)c, b, j->bi, b->n * c / nc, b->n * (c + 1) / nc, j->hex_act,
                  j->bits);
  if (j->st[c] != INS_OK || nc == 1) return;
  ins_iso *loc = &iso->loc[c];
  ins_iso_reset(loc);
  j->st[c] = hash_init(&j->te[c], loc, iso->nhit[c]);
  pass pl = {loc, 0, &j->te[c], 0, j->job->m, NULL, 0};
  if (j->st[c] == INS_OK) j->st[c] = cut_hits(&pl, j->job, iso->hit[c], iso->nhit[c]);
}

typedef struct gcopy_job {
  ins_iso *iso;
  int64_t first;
} gcopy_job;

static void gcopy_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const gcopy_job *j = arg;
  for (int64_t i = j->first + lo; i < j->first + hi; i++)
    memcpy(j->iso->v[i].g, &j->iso->gacc[3 * i], 3 * sizeof(double));
}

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
      idx_job ij = {iso, ix, bits, &job, st, te, nseam};
      ins_pool_for(nth, nch, idx_chunk, &ij);
      for (int c = 0; c < nch; c++)
        if (st[c] != INS_OK) {
          *e = te[c];
          return st[c];
        }
      int64_t ns = 0;
      for (int c = 0; c < nch; c++) ns += nseam[c];
      INS_TRY(hash_init(e, iso, ns));
      INS_TRY(merge_chunks(&ps, nch, nth));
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
      blk_job bj = {iso, b, bi, nc, hex_act, bits, &job, st, te};
      ins_pool_for(nc, nc, blk_chunk, &bj);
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
    gcopy_job gj = {iso, ps.first};
    ins_pool_range(ins_iso_out_threads(iso, iso->nv - ps.first), iso->nv - ps.first, GRAIN,
                   gcopy_range, &gj);
  }
  return INS_OK;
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

typedef struct nrm_job {
  const ins_iso *iso;
  float *nrm;
  atomic_int any_zero;
} nrm_job;

static void nrm_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  nrm_job *j = arg;
  float *nrm = j->nrm;
  bool any_zero = false;
  for (int64_t i = lo; i < hi; i++) {
    double g[3];
    vert_grad(j->iso, i, g);
    double l = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    if (l > 0) {
      for (int c = 0; c < 3; c++) nrm[3 * i + c] = (float)(g[c] / l);
    } else {
      nrm[3 * i] = nrm[3 * i + 1] = nrm[3 * i + 2] = 0;
      any_zero = true;
    }
  }
  if (any_zero) atomic_store_explicit(&j->any_zero, 1, memory_order_relaxed);
}

void ins_iso_normals(const ins_iso *iso, float *nrm) {
  nrm_job nj = {iso, nrm, 0};
  ins_pool_range(ins_iso_out_threads(iso, iso->nv), iso->nv, GRAIN, nrm_range, &nj);
  if (!atomic_load(&nj.any_zero)) return;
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

typedef struct interp_job {
  const ins_iso *iso;
  const ins_field *f;
  float *out;
} interp_job;

static void interp_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const interp_job *j = arg;
  const ins_field *f = j->f;
  int nc = f->ncomp;
  const ins_view *v0 = &f->comp[0];
  if (nc == 1 && v0->type == INS_FLOAT64) { /* the common case, without the view's switch */
    const char *base = v0->data;
    int64_t st = v0->stride;
    for (int64_t i = lo; i < hi; i++) {
      const ins_iso_vert *v = &j->iso->v[i];
      if (i + 16 < hi) {
        const ins_iso_vert *w = &j->iso->v[i + 16];
        if (w->a >= 0) {
          __builtin_prefetch(base + w->a * st);
          __builtin_prefetch(base + w->b * st);
        }
      }
      if (v->a < 0) continue;
      double fa = *(const double *)(base + v->a * st), fb = *(const double *)(base + v->b * st);
      j->out[i] = (float)(fa + v->t * (fb - fa));
    }
    return;
  }
  for (int64_t i = lo; i < hi; i++) {
    const ins_iso_vert *v = &j->iso->v[i];
    float *o = j->out + (int64_t)nc * i;
    if (v->a >= 0)
      for (int c = 0; c < nc; c++) {
        double fa = ins_field_nodal_get(f, v->a, c), fb = ins_field_nodal_get(f, v->b, c);
        o[c] = (float)(fa + v->t * (fb - fa));
      }
  }
}

void ins_iso_interp(const ins_iso *iso, const ins_field *f, float *out) {
  int nc = f->ncomp;
  /* edge vertices in parallel, then the centroids (their loops' vertices come first) */
  interp_job ij = {iso, f, out};
  ins_pool_range(ins_iso_out_threads(iso, iso->nv), iso->nv, GRAIN, interp_range, &ij);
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

typedef struct topd_job {
  const ins_iso *iso;
  ins_polydata *pd;
} topd_job;

static void pts_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const topd_job *j = arg;
  for (int64_t i = lo; i < hi; i++) memcpy(j->pd->pts + 3 * i, j->iso->v[i].p, 3 * sizeof(double));
}

static void tris_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const topd_job *j = arg;
  for (int64_t t = lo; t < hi; t++) {
    j->pd->poly_off[t] = 3 * t;
    memcpy(j->pd->poly_conn + 3 * t, j->iso->t[t].v, 3 * sizeof(int64_t));
  }
}

ins_status ins_iso_to_polydata(ins_err *e, const ins_iso *iso, ins_polydata *pd) {
  INS_TRY(ins_pd_reserve_points(e, pd, iso->nv));
  topd_job j = {iso, pd};
  ins_pool_range(ins_iso_out_threads(iso, iso->nv), iso->nv, GRAIN, pts_range, &j);
  pd->npts = iso->nv;
  INS_TRY(ins_reserve(e, (void **)&pd->poly_off, &pd->poly_off_cap, iso->nt + 1,
                      sizeof *pd->poly_off));
  INS_TRY(ins_reserve(e, (void **)&pd->poly_conn, &pd->poly_conn_cap, 3 * iso->nt,
                      sizeof *pd->poly_conn));
  ins_pool_range(ins_iso_out_threads(iso, iso->nt), iso->nt, GRAIN, tris_range, &j);
  pd->poly_off[iso->nt] = 3 * iso->nt;
  pd->npolys = iso->nt;
  float *nrm;
  INS_TRY(ins_pd_point_array(e, pd, "Normals", 3, INS_FLOAT32, iso->nv, (void **)&nrm));
  ins_iso_normals(iso, nrm);
  return INS_OK;
}
