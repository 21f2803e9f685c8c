/* kernels/planar.c -- planar meshes: detection and the quads' edge adjacency. */
#include "planar.h"

#include "alloc.h"
#include "seva.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

void ins_planar_local(const ins_mesh *m, double v[INS_PLANAR_NSTATS]) {
  for (int d = 0; d < 6; d++) v[d] = -DBL_MAX;
  v[6] = 0.0;
  v[7] = m->n_hex > 0;
  v[8] = 0.0;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_QUAD4) continue;
    for (int64_t k = 0; k < bk->n; k++) {
      double ql[2] = {DBL_MAX, DBL_MAX}, qh[2] = {-DBL_MAX, -DBL_MAX};
      for (int j = 0; j < 4; j++) {
        double p[3];
        ins_node_xyz(m, ins_block_node(bk, k, j), p);
        for (int d = 0; d < 3; d++) {
          v[2 * d] = fmax(v[2 * d], -p[d]);
          v[2 * d + 1] = fmax(v[2 * d + 1], p[d]);
        }
        for (int d = 0; d < 2; d++) {
          ql[d] = fmin(ql[d], p[d]);
          qh[d] = fmax(qh[d], p[d]);
        }
      }
      v[6] = fmax(v[6], fmax(qh[0] - ql[0], qh[1] - ql[1]));
      v[8] = 1.0;
    }
  }
}

void ins_planar_decide(ins_mesh *m, const double v[INS_PLANAR_NSTATS]) {
  m->planar = false;
  m->planar_z = 0.0;
  m->planar_half = 0.0;
  if (v[7] > 0 || !(v[8] > 0)) return;
  const double lo[3] = {-v[0], -v[2], -v[4]}, hi[3] = {v[1], v[3], v[5]};
  double ext = fmax(hi[0] - lo[0], hi[1] - lo[1]);
  if (!(ext > 0) || !(hi[2] - lo[2] <= 1e-9 * ext)) return;
  m->planar = true;
  m->planar_z = 0.5 * (lo[2] + hi[2]);
  m->planar_half = v[6] > 0 ? 0.5 * v[6] : 0.5 * ext;
}

void ins_planar_detect(ins_mesh *m) {
  double v[INS_PLANAR_NSTATS];
  ins_planar_local(m, v);
  ins_planar_decide(m, v);
}

typedef struct edge_key {
  int64_t a, b; /* node indices, a < b */
  int64_t slot; /* 6 q + f */
} edge_key;

static int cmp_edge(const void *x, const void *y) {
  const edge_key *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return p->slot < q->slot ? -1 : p->slot > q->slot;
}

ins_status ins_planar_adjacency(ins_err *e, const ins_mesh *m, int32_t **nbr) {
  const int64_t nq = m->n_shell;
  INS_CHECK(e, 6 * nq < INT32_MAX, INS_ERR_UNSUPPORTED,
            "planar mesh: %lld quads are more than the adjacency's 32-bit slots hold",
            (long long)nq);
  int32_t *s = ins_malloc((size_t)(nq > 0 ? 6 * nq : 1) * sizeof *s);
  edge_key *k = ins_malloc((size_t)(nq > 0 ? 4 * nq : 1) * sizeof *k);
  if (!s || !k) {
    ins_free(s);
    ins_free(k);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory for the edge adjacency of %lld quads",
                   (long long)nq);
  }
  int64_t n = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_QUAD4) continue;
    for (int64_t q = 0; q < bk->n; q++) {
      int64_t nd[4], h = bk->first + q;
      for (int j = 0; j < 4; j++) nd[j] = ins_block_node(bk, q, j);
      for (int f = 0; f < 4; f++) {
        int64_t a = nd[f], c = nd[(f + 1) & 3];
        if (a == c) {
          s[6 * h + f] = INS_NBR_DEGENERATE;
          continue;
        }
        s[6 * h + f] = INS_NBR_BOUNDARY;
        k[n++] = (edge_key){a < c ? a : c, a < c ? c : a, 6 * h + f};
      }
      s[6 * h + 4] = s[6 * h + 5] = INS_NBR_BOUNDARY;
    }
  }
  qsort(k, (size_t)n, sizeof *k, cmp_edge);
  /* Pairs of equal edges; an edge of more than two quads pairs its first two. */
  for (int64_t i = 0; i + 1 < n; i++) {
    if (k[i].a != k[i + 1].a || k[i].b != k[i + 1].b) continue;
    s[k[i].slot] = (int32_t)k[i + 1].slot;
    s[k[i + 1].slot] = (int32_t)k[i].slot;
    int64_t j = i + 2;
    while (j < n && k[j].a == k[i].a && k[j].b == k[i].b) j++;
    i = j - 1;
  }
  ins_free(k);
  *nbr = s;
  return INS_OK;
}

typedef struct node_key {
  int64_t gid, node;
} node_key;

static int cmp_node_key(const void *x, const void *y) {
  const node_key *p = x, *q = y;
  if (p->gid != q->gid) return p->gid < q->gid ? -1 : 1;
  return p->node < q->node ? -1 : p->node > q->node;
}

ins_status ins_planar_stream_function(ins_err *e, const ins_mesh *m, const uint8_t *act,
                                      const ins_field *u, double *psi, int32_t *part,
                                      int64_t *nparts, int64_t **ref) {
  const int64_t nn = m->n_nodes;
  for (int64_t i = 0; i < nn; i++) psi[i] = NAN;
  if (part)
    for (int64_t i = 0; i < nn; i++) part[i] = -1;
  if (nparts) *nparts = 0;
  if (ref) *ref = NULL;
  /* node adjacency through the edges of the active quads (CSR, both ways) */
  int64_t *deg = ins_calloc((size_t)nn + 1, sizeof *deg);
  if (!deg) return INS_ERR(e, INS_ERR_NOMEM, "out of memory for the stream function");
  int64_t ne = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_QUAD4) continue;
    for (int64_t q = 0; q < bk->n; q++) {
      if (act && !act[bk->first + q]) continue;
      for (int f = 0; f < 4; f++) {
        int64_t a = ins_block_node(bk, q, f), c = ins_block_node(bk, q, (f + 1) & 3);
        if (a == c) continue;
        deg[a + 1]++, deg[c + 1]++;
      }
    }
  }
  for (int64_t i = 0; i < nn; i++) deg[i + 1] += deg[i];
  ne = deg[nn];
  int64_t *adj = ins_malloc((size_t)(ne > 0 ? ne : 1) * sizeof *adj);
  int64_t *fill = ins_malloc((size_t)(nn > 0 ? nn : 1) * sizeof *fill);
  int64_t *queue = ins_malloc((size_t)(nn > 0 ? nn : 1) * sizeof *queue);
  node_key *keys = ins_malloc((size_t)(nn > 0 ? nn : 1) * sizeof *keys);
  if (!adj || !fill || !queue || !keys) {
    ins_free(deg), ins_free(adj), ins_free(fill), ins_free(queue), ins_free(keys);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory for the stream function");
  }
  memcpy(fill, deg, (size_t)nn * sizeof *fill);
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_QUAD4) continue;
    for (int64_t q = 0; q < bk->n; q++) {
      if (act && !act[bk->first + q]) continue;
      for (int f = 0; f < 4; f++) {
        int64_t a = ins_block_node(bk, q, f), c = ins_block_node(bk, q, (f + 1) & 3);
        if (a == c) continue;
        adj[fill[a]++] = c;
        adj[fill[c]++] = a;
      }
    }
  }
  /* reference nodes in global id order: the first unreached one starts a part */
  int64_t nk = 0;
  for (int64_t i = 0; i < nn; i++)
    if (deg[i + 1] > deg[i]) keys[nk++] = (node_key){ins_node_gid(m, i), i};
  qsort(keys, (size_t)nk, sizeof *keys, cmp_node_key);
  int64_t np = 0;
  for (int64_t r = 0; r < nk; r++) {
    int64_t s = keys[r].node;
    if (!isnan(psi[s])) continue;
    psi[s] = 0.0;
    keys[np++].node = s; /* the reference nodes, in part order (r >= np: read already) */
    int64_t head = 0, tail = 0;
    queue[tail++] = s;
    while (head < tail) {
      int64_t a = queue[head++];
      if (part) part[a] = (int32_t)(np - 1);
      double pa[3], ua = ins_field_nodal_get(u, a, 0), va = ins_field_nodal_get(u, a, 1);
      ins_node_xyz(m, a, pa);
      for (int64_t k = deg[a]; k < deg[a + 1]; k++) {
        int64_t c = adj[k];
        if (!isnan(psi[c])) continue;
        double pc[3], uc = ins_field_nodal_get(u, c, 0), vc = ins_field_nodal_get(u, c, 1);
        ins_node_xyz(m, c, pc);
        psi[c] = psi[a] + 0.5 * (ua + uc) * (pc[1] - pa[1]) - 0.5 * (va + vc) * (pc[0] - pa[0]);
        if (isnan(psi[c])) psi[c] = INFINITY; /* a bad velocity: reached, not a number */
        queue[tail++] = c;
      }
    }
  }
  for (int64_t i = 0; i < nn; i++)
    if (isinf(psi[i])) psi[i] = NAN;
  ins_free(deg), ins_free(adj), ins_free(fill), ins_free(queue);
  if (ref) {
    int64_t *rf = ins_malloc((size_t)(np > 0 ? np : 1) * sizeof *rf);
    if (!rf) {
      ins_free(keys);
      return INS_ERR(e, INS_ERR_NOMEM, "out of memory for the stream function");
    }
    for (int64_t k = 0; k < np; k++) rf[k] = keys[k].node;
    *ref = rf;
  }
  if (nparts) *nparts = np;
  ins_free(keys);
  return INS_OK;
}

/* ---------------------------------------------------------------- contour lines */

void ins_contour_free(ins_contour *c) {
  ins_free(c->v);
  ins_free(c->s);
  memset(c, 0, sizeof *c);
}

typedef struct ct_end {
  int64_t a, b; /* the edge's nodes, a of the smaller global id */
  int64_t ga, gb;
  int32_t tag;
  int64_t seg2; /* 2 s + end */
} ct_end;

static int cmp_ct_end(const void *x, const void *y) {
  const ct_end *p = x, *q = y;
  if (p->tag != q->tag) return p->tag < q->tag ? -1 : 1;
  if (p->ga != q->ga) return p->ga < q->ga ? -1 : 1;
  if (p->gb != q->gb) return p->gb < q->gb ? -1 : 1;
  return p->seg2 < q->seg2 ? -1 : p->seg2 > q->seg2;
}

ins_status ins_planar_contour(ins_err *e, const ins_mesh *m, const ins_view *f, const double *lev,
                              int nlev, const uint8_t *act,
                              void (*xyz)(void *user, int64_t node, double p[3]), void *user,
                              ins_contour *c) {
  c->nv = c->ns = 0;
  ct_end *ends = NULL;
  int64_t nends = 0, ends_cap = 0;
  ins_status st = INS_OK;
  for (int b = 0; b < m->n_blocks && st == INS_OK; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_QUAD4) continue;
    for (int64_t q = 0; q < bk->n && st == INS_OK; q++) {
      if (act && !act[bk->first + q]) continue;
      int64_t nd[4];
      double v[4];
      bool finite = true;
      for (int j = 0; j < 4; j++) {
        nd[j] = ins_block_node(bk, q, j);
        v[j] = ins_view_get(f, nd[j]);
        finite &= isfinite(v[j]) != 0;
      }
      if (!finite) continue;
      for (int l = 0; l < nlev && st == INS_OK; l++) {
        int bit[4], nx = 0;
        for (int j = 0; j < 4; j++) bit[j] = v[j] >= lev[l];
        int cut[4]; /* the crossed edges, j from node j to node j + 1 */
        for (int j = 0; j < 4; j++)
          if (bit[j] != bit[(j + 1) & 3]) cut[nx++] = j;
        if (nx == 0) continue;
        int pairs[2][2], np = 0;
        if (nx == 2) {
          pairs[0][0] = cut[0], pairs[0][1] = cut[1];
          np = 1;
        } else { /* a saddle: the centre (the mean) decides which corners are cut off */
          const int centre = 0.25 * (v[0] + v[1] + v[2] + v[3]) >= lev[l];
          for (int j = 0; j < 4; j++)
            if (bit[j] != centre) {
              pairs[np][0] = (j + 3) & 3, pairs[np][1] = j;
              np++;
            }
        }
        st = ins_reserve(e, (void **)&c->s, &c->s_cap, c->ns + np, sizeof *c->s);
        if (st == INS_OK) st = ins_reserve(e, (void **)&ends, &ends_cap, nends + 2 * np, sizeof *ends);
        if (st != INS_OK) break;
        for (int k = 0; k < np; k++) {
          const int64_t s = c->ns++;
          c->s[s] = (ins_contour_seg){{-1, -1}, b, q, l};
          for (int h = 0; h < 2; h++) {
            const int j = pairs[k][h];
            int64_t a = nd[j], z = nd[(j + 1) & 3], ga = ins_node_gid(m, a), gz = ins_node_gid(m, z);
            if (gz < ga || (gz == ga && z < a)) {
              int64_t t = a;
              a = z, z = t, t = ga, ga = gz, gz = t;
            }
            ends[nends++] = (ct_end){a, z, ga, gz, l, 2 * s + h};
          }
        }
      }
    }
  }
  if (st == INS_OK && nends > 0) {
    qsort(ends, (size_t)nends, sizeof *ends, cmp_ct_end);
    for (int64_t i = 0; i < nends && st == INS_OK; i++) {
      const ct_end *x = &ends[i];
      const bool same = i > 0 && ends[i - 1].tag == x->tag && ends[i - 1].ga == x->ga &&
                        ends[i - 1].gb == x->gb && ends[i - 1].a == x->a && ends[i - 1].b == x->b;
      if (!same) {
        st = ins_reserve(e, (void **)&c->v, &c->v_cap, c->nv + 1, sizeof *c->v);
        if (st != INS_OK) break;
        const double fa = ins_view_get(f, x->a), fb = ins_view_get(f, x->b);
        const double t = fb != fa ? (lev[x->tag] - fa) / (fb - fa) : 0.0;
        ins_contour_pt *p = &c->v[c->nv++];
        p->a = x->a, p->b = x->b, p->t = t, p->tag = x->tag;
        double pa[3], pb[3];
        if (xyz) {
          xyz(user, x->a, pa);
          xyz(user, x->b, pb);
        } else {
          ins_node_xyz(m, x->a, pa);
          ins_node_xyz(m, x->b, pb);
        }
        for (int d = 0; d < 3; d++) p->p[d] = pa[d] + t * (pb[d] - pa[d]);
      }
      c->s[x->seg2 / 2].v[x->seg2 % 2] = c->nv - 1;
    }
  }
  ins_free(ends);
  if (st != INS_OK) c->nv = c->ns = 0;
  return st;
}
