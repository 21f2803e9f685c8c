/*
 * mesh_gen.c -- global meshes and their partition over ranks.
 *
 * Every rank generates the same global mesh (cheap at the sizes the mock
 * runs), splits its elements into `size` parts and keeps its own part with a
 * local node numbering in order of first use.  Global node ids are the global
 * node indices; global element ids are numbered over all blocks.
 */
#include "mock.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int npe_of(ins_elem_type t) { return t == INS_HEX8 ? 8 : t == INS_QUAD4 ? 4 : 2; }

void *mg_alloc(size_t n) {
  void *p = calloc(n ? n : 1, 1);
  if (!p) {
    fprintf(stderr, "mock_solver: out of memory (%zu bytes)\n", n);
    exit(1);
  }
  return p;
}

uint64_t mg_rand(uint64_t *s) {
  uint64_t x = *s ? *s : 88172645463325252ull;
  x ^= x << 13;
  x ^= x >> 7;
  x ^= x << 17;
  *s = x;
  return x;
}

int mg_add_block(mg_mesh *m, int id, int material, ins_elem_type type, int64_t n) {
  if (m->n_blocks >= MG_MAX_BLOCKS) {
    fprintf(stderr, "mock_solver: too many blocks\n");
    exit(1);
  }
  mg_block *b = &m->blocks[m->n_blocks];
  b->id = id;
  b->material = material;
  b->type = type;
  b->npe = npe_of(type);
  b->n = n;
  b->conn = mg_alloc((size_t)(b->npe * n) * sizeof(int64_t));
  b->egid = mg_alloc((size_t)n * sizeof(int64_t));
  return m->n_blocks++;
}

void mg_number_elements(mg_mesh *m) {
  int64_t next = 1;
  for (int b = 0; b < m->n_blocks; b++)
    for (int64_t e = 0; e < m->blocks[b].n; e++) m->blocks[b].egid[e] = next++;
}

static int64_t *random_perm(int64_t n, uint64_t *st) {
  int64_t *p = mg_alloc((size_t)n * sizeof *p);
  for (int64_t i = 0; i < n; i++) p[i] = i;
  for (int64_t i = n - 1; i > 0; i--) {
    int64_t j = (int64_t)(mg_rand(st) % (uint64_t)(i + 1)), t = p[i];
    p[i] = p[j];
    p[j] = t;
  }
  return p;
}

void mg_permute(mg_mesh *m, uint64_t seed) {
  if (!seed) return;
  uint64_t st = seed * 0x9E3779B97F4A7C15ull;
  /* Nodes: old index i becomes np[i]. */
  int64_t *np = random_perm(m->n_nodes, &st);
  double *xyz = mg_alloc((size_t)(3 * m->n_nodes) * sizeof(double));
  for (int64_t i = 0; i < m->n_nodes; i++)
    for (int d = 0; d < 3; d++) xyz[3 * np[i] + d] = m->xyz[3 * i + d];
  free(m->xyz);
  m->xyz = xyz;
  for (int b = 0; b < m->n_blocks; b++) {
    mg_block *bl = &m->blocks[b];
    for (int64_t k = 0; k < bl->n * bl->npe; k++) bl->conn[k] = np[bl->conn[k]];
    /* Elements: old element e moves to position ep[e], and ids are shuffled. */
    int64_t *ep = random_perm(bl->n, &st);
    int64_t *conn = mg_alloc((size_t)(bl->n * bl->npe) * sizeof(int64_t));
    int64_t *egid = mg_alloc((size_t)bl->n * sizeof(int64_t));
    int64_t *ip = random_perm(bl->n, &st);
    for (int64_t e = 0; e < bl->n; e++) {
      memcpy(conn + bl->npe * ep[e], bl->conn + bl->npe * e, (size_t)bl->npe * sizeof(int64_t));
      egid[ep[e]] = bl->egid[ip[e]];
    }
    free(bl->conn);
    free(bl->egid);
    free(ep);
    free(ip);
    bl->conn = conn;
    bl->egid = egid;
  }
  free(np);
}

int64_t mg_count_inverted(const mg_mesh *m) {
  static const int sx[8] = {-1, 1, 1, -1, -1, 1, 1, -1};
  static const int sy[8] = {-1, -1, 1, 1, -1, -1, 1, 1};
  static const int sz[8] = {-1, -1, -1, -1, 1, 1, 1, 1};
  int64_t bad = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    const mg_block *bl = &m->blocks[b];
    if (bl->type != INS_HEX8) continue;
    for (int64_t e = 0; e < bl->n; e++) {
      const int64_t *c = bl->conn + 8 * e;
      int ok = 1;
      for (int i = 0; i < 8 && ok; i++) {
        /* Edge vectors from corner i along +xi, +eta, +zeta (partner corners). */
        double v[3][3];
        for (int a = 0; a < 3; a++) {
          int j = 0;
          for (; j < 8; j++) {
            int dx = sx[j] != sx[i], dy = sy[j] != sy[i], dz = sz[j] != sz[i];
            if (dx + dy + dz == 1 && ((a == 0 && dx) || (a == 1 && dy) || (a == 2 && dz))) break;
          }
          int sgn = a == 0 ? sx[j] : a == 1 ? sy[j] : sz[j];
          for (int d = 0; d < 3; d++)
            v[a][d] = sgn * (m->xyz[3 * c[j] + d] - m->xyz[3 * c[i] + d]);
        }
        double det = v[0][0] * (v[1][1] * v[2][2] - v[1][2] * v[2][1]) -
                     v[0][1] * (v[1][0] * v[2][2] - v[1][2] * v[2][0]) +
                     v[0][2] * (v[1][0] * v[2][1] - v[1][1] * v[2][0]);
        ok = det > 0.0;
      }
      bad += !ok;
    }
  }
  return bad;
}

/* ------------------------------------------------------------ partitioning */
typedef struct item {
  double c[3];
  int64_t key; /* global order: block offset + element */
} item;

static int sort_axis;
static int cmp_item(const void *a, const void *b) {
  const item *p = a, *q = b;
  double u = p->c[sort_axis], v = q->c[sort_axis];
  if (u < v) return -1;
  if (u > v) return 1;
  return (p->key > q->key) - (p->key < q->key);
}

/* Recursive coordinate bisection: items[0..n) go to parts [p0, p0+np). */
static void rcb(item *it, int64_t n, int p0, int np, int *owner_of_key) {
  if (np == 1 || n == 0) {
    for (int64_t i = 0; i < n; i++) owner_of_key[it[i].key] = p0;
    return;
  }
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (int64_t i = 0; i < n; i++)
    for (int d = 0; d < 3; d++) {
      if (it[i].c[d] < lo[d]) lo[d] = it[i].c[d];
      if (it[i].c[d] > hi[d]) hi[d] = it[i].c[d];
    }
  int ax = 0;
  for (int d = 1; d < 3; d++)
    if (hi[d] - lo[d] > hi[ax] - lo[ax]) ax = d;
  sort_axis = ax;
  qsort(it, (size_t)n, sizeof *it, cmp_item);
  int nl = np / 2;
  int64_t cut = n * nl / np;
  rcb(it, cut, p0, nl, owner_of_key);
  rcb(it + cut, n - cut, p0 + nl, np - nl, owner_of_key);
}

void mg_partition(const mg_mesh *m, int parts, int part, int slab, mg_local *out) {
  memset(out, 0, sizeof *out);
  int64_t total = 0, off[MG_MAX_BLOCKS];
  for (int b = 0; b < m->n_blocks; b++) {
    off[b] = total;
    total += m->blocks[b].n;
  }
  item *it = mg_alloc((size_t)total * sizeof *it);
  for (int b = 0; b < m->n_blocks; b++) {
    const mg_block *bl = &m->blocks[b];
    for (int64_t e = 0; e < bl->n; e++) {
      item *x = &it[off[b] + e];
      x->key = off[b] + e;
      for (int k = 0; k < bl->npe; k++)
        for (int d = 0; d < 3; d++) x->c[d] += m->xyz[3 * bl->conn[bl->npe * e + k] + d] / bl->npe;
    }
  }
  int *owner = mg_alloc((size_t)total * sizeof(int));
  if (slab) {
    double lo = INFINITY, hi = -INFINITY;
    for (int64_t i = 0; i < total; i++) {
      if (it[i].c[0] < lo) lo = it[i].c[0];
      if (it[i].c[0] > hi) hi = it[i].c[0];
    }
    double w = (hi - lo) / parts;
    for (int64_t i = 0; i < total; i++) {
      int p = w > 0 ? (int)floor((it[i].c[0] - lo + 1e-9 * (hi - lo)) / w) : 0;
      owner[i] = p < 0 ? 0 : p >= parts ? parts - 1 : p;
    }
  } else {
    rcb(it, total, 0, parts, owner);
  }
  free(it);

  int64_t *g2l = mg_alloc((size_t)m->n_nodes * sizeof(int64_t));
  for (int64_t i = 0; i < m->n_nodes; i++) g2l[i] = -1;
  int64_t nl = 0;
  out->gnode = mg_alloc((size_t)m->n_nodes * sizeof(int64_t));
  out->n_blocks = m->n_blocks;
  for (int b = 0; b < m->n_blocks; b++) {
    const mg_block *bl = &m->blocks[b];
    mg_local_block *lb = &out->blocks[b];
    int64_t n = 0;
    for (int64_t e = 0; e < bl->n; e++) n += owner[off[b] + e] == part;
    lb->id = bl->id;
    lb->material = bl->material;
    lb->type = bl->type;
    lb->npe = bl->npe;
    lb->n = n;
    lb->conn = mg_alloc((size_t)(n * bl->npe) * sizeof(int64_t));
    lb->egid = mg_alloc((size_t)n * sizeof(int64_t));
    lb->gelem = mg_alloc((size_t)n * sizeof(int64_t));
    int64_t k = 0;
    for (int64_t e = 0; e < bl->n; e++) {
      if (owner[off[b] + e] != part) continue;
      for (int j = 0; j < bl->npe; j++) {
        int64_t g = bl->conn[bl->npe * e + j];
        if (g2l[g] < 0) {
          g2l[g] = nl;
          out->gnode[nl++] = g;
        }
        lb->conn[bl->npe * k + j] = g2l[g];
      }
      lb->egid[k] = bl->egid[e];
      lb->gelem[k] = e;
      k++;
    }
  }
  out->n_nodes = nl;
  out->X = mg_alloc((size_t)(3 * nl) * sizeof(double));
  for (int64_t l = 0; l < nl; l++)
    for (int d = 0; d < 3; d++) out->X[3 * l + d] = m->xyz[3 * out->gnode[l] + d];
  free(g2l);
  free(owner);
}

void mg_mesh_free(mg_mesh *m) {
  free(m->xyz);
  for (int b = 0; b < m->n_blocks; b++) {
    free(m->blocks[b].conn);
    free(m->blocks[b].egid);
  }
  memset(m, 0, sizeof *m);
}

void mg_local_free(mg_local *l) {
  free(l->gnode);
  free(l->X);
  for (int b = 0; b < l->n_blocks; b++) {
    free(l->blocks[b].conn);
    free(l->blocks[b].egid);
    free(l->blocks[b].gelem);
  }
  memset(l, 0, sizeof *l);
}
