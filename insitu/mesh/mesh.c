/* mesh/mesh.c -- the mesh the solver described: element lookup by index, and
 * validation of the views (connectivity range, coordinates, inverted hexes). */
#include "alloc.h"
#include "clock.h"
#include "mesh.h"
#include <math.h>
#include <stdatomic.h>
#include <string.h>
#include "pool.h"
#ifdef INS_HAVE_LIBDEFLATE
#include <libdeflate.h>
#else
#include <zlib.h>
#endif

int ins_mesh_find_elem(const ins_mesh *m, ins_elem_type t, int64_t k, int64_t *local) {
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type == t && k >= bk->first && k < bk->first + bk->n) {
      *local = k - bk->first;
      return b;
    }
  }
  *local = -1;
  return -1;
}

/* Jacobian determinant of a hex at its centre: the sign tells inversion. */
static double hex_center_jac(const ins_mesh *m, const ins_block *b, int64_t e) {
  static const int sx[8] = {-1, 1, 1, -1, -1, 1, 1, -1}, sy[8] = {-1, -1, 1, 1, -1, -1, 1, 1},
                   sz[8] = {-1, -1, -1, -1, 1, 1, 1, 1};
  double J[3][3] = {{0}};
  for (int j = 0; j < 8; j++) {
    double p[3];
    ins_node_xyz(m, ins_block_node(b, e, j), p);
    for (int d = 0; d < 3; d++) {
      J[d][0] += sx[j] * p[d] * 0.125;
      J[d][1] += sy[j] * p[d] * 0.125;
      J[d][2] += sz[j] * p[d] * 0.125;
    }
  }
  return J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
         J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
         J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
}

/* Fast range scan of a block's connectivity; the slow path below names the
 * first bad entry only when this finds one. */
static bool conn_in_range(const ins_block *b, int64_t n_nodes) {
  int64_t cnt = b->n * b->npe, lo = b->base, hi = n_nodes - 1 + b->base;
  bool ok = true;
  if (b->conn.type == INS_INT32 && b->conn.stride == 4) {
    const int32_t *c = b->conn.data;
#pragma omp parallel for reduction(&& : ok) num_threads(ins_threads_get()) if (cnt > 100000)
    for (int64_t i = 0; i < cnt; i++) ok = ok && c[i] >= lo && c[i] <= hi;
  } else if (b->conn.type == INS_INT64 && b->conn.stride == 8) {
    const int64_t *c = b->conn.data;
#pragma omp parallel for reduction(&& : ok) num_threads(ins_threads_get()) if (cnt > 100000)
    for (int64_t i = 0; i < cnt; i++) ok = ok && c[i] >= lo && c[i] <= hi;
  } else {
    for (int64_t i = 0; i < cnt && ok; i++) {
      int64_t v = ins_view_geti(&b->conn, i);
      ok = v >= lo && v <= hi;
    }
  }
  return ok;
}

typedef struct finite_job {
  const ins_mesh *m;
  atomic_int bad;
} finite_job;

/* Not finite: all exponent bits set (an integer test the compiler vectorises). */
static inline bool not_finite_bits(uint64_t u) {
  return (u & 0x7ff0000000000000ull) == 0x7ff0000000000000ull;
}

static void finite_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  finite_job *j = arg;
  const ins_mesh *m = j->m;
  bool bad = false;
  if (m->x.type == INS_FLOAT64 && m->y.type == INS_FLOAT64 && m->z.type == INS_FLOAT64) {
    const ins_view *v[3] = {&m->x, &m->y, &m->z};
    for (int d = 0; d < 3 && !bad; d++) {
      const char *p = (const char *)v[d]->data;
      int64_t st = v[d]->stride;
      uint64_t acc = 0;
      if (st == 8) {
        const uint64_t *q = (const uint64_t *)(const void *)p;
        for (int64_t i = lo; i < hi; i++) acc |= not_finite_bits(q[i]);
      } else {
        for (int64_t i = lo; i < hi; i++) {
          uint64_t u;
          memcpy(&u, p + i * st, 8);
          acc |= not_finite_bits(u);
        }
      }
      bad = acc != 0;
    }
  } else {
    for (int64_t i = lo; i < hi && !bad; i++) {
      double p[3];
      ins_node_xyz(m, i, p);
      bad = !isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]);
    }
  }
  if (bad) atomic_store_explicit(&j->bad, 1, memory_order_relaxed);
}

/* Interleaved coordinates (x, y, z of a node side by side, one array): the
 * 3 n values as one flat array. */
static void finite_flat(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  finite_job *j = arg;
  const uint64_t *q = (const uint64_t *)j->m->x.data;
  uint64_t acc = 0;
  for (int64_t i = lo; i < hi; i++) acc |= not_finite_bits(q[i]);
  if (acc) atomic_store_explicit(&j->bad, 1, memory_order_relaxed);
}

ins_status ins_mesh_check_coords(ins_err *e, const ins_mesh *m) {
  finite_job j = {m, 0};
  const char *x = m->x.data;
  bool flat = m->x.type == INS_FLOAT64 && m->y.type == INS_FLOAT64 && m->z.type == INS_FLOAT64 &&
              m->x.stride == 24 && m->y.stride == 24 && m->z.stride == 24 &&
              (const char *)m->y.data == x + 8 && (const char *)m->z.data == x + 16 &&
              ((uintptr_t)x & 7) == 0;
  if (flat)
    ins_pool_range(ins_threads_get(), 3 * m->n_nodes, 3 * 65536, finite_flat, &j);
  else
    ins_pool_range(ins_threads_get(), m->n_nodes, 65536, finite_range, &j);
  bool finite = !atomic_load(&j.bad);
  for (int64_t i = 0; !finite && i < m->n_nodes; i++) {
    double p[3];
    ins_node_xyz(m, i, p);
    if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
      return INS_ERR(e, INS_ERR_MESH,
                     "mesh: node %lld (global id %lld) has a non-finite coordinate (%g, %g, %g)",
                     (long long)i, (long long)ins_node_gid(m, i), p[0], p[1], p[2]);
  }
  return INS_OK;
}

static int64_t conn_bytes(const ins_block *b) {
  return b->conn.data ? b->n * b->npe * (int64_t)ins_dtype_size(b->conn.type) : 0;
}

static uint32_t crc_bytes(const void *p, size_t n) {
#ifdef INS_HAVE_LIBDEFLATE
  return libdeflate_crc32(0, p, n);
#else
  return (uint32_t)crc32_z(0, p, n);
#endif
}

/* Block and byte range of mesh-wide chunk c. */
static const ins_block *chunk_of(const ins_mesh *m, int64_t c, const char **p, size_t *n) {
  for (int bi = m->n_blocks - 1; bi >= 0; bi--) {
    const ins_block *b = &m->blocks[bi];
    if (c < b->crc_first) continue;
    int64_t off = (c - b->crc_first) * INS_CONN_CHUNK, len = conn_bytes(b) - off;
    *p = (const char *)b->conn.data + off;
    *n = (size_t)(len < INS_CONN_CHUNK ? len : INS_CONN_CHUNK);
    return b;
  }
  *p = NULL; /* not reached: c < n_conn_chunks */
  *n = 0;
  return NULL;
}

typedef struct crc_job {
  const ins_mesh *m;
  int64_t first;     /* chunk of item 0 (mod n_conn_chunks) */
  uint32_t *out;     /* snapshot: the CRCs; check: NULL */
  atomic_llong bad;  /* check: smallest bad chunk + 1 (as item), else 0 */
} crc_job;

static void crc_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  crc_job *j = arg;
  for (int64_t i = lo; i < hi; i++) {
    int64_t c = (j->first + i) % j->m->n_conn_chunks;
    const char *p;
    size_t n;
    if (!chunk_of(j->m, c, &p, &n)) continue;
    uint32_t crc = crc_bytes(p, n);
    if (j->out)
      j->out[c] = crc;
    else if (crc != j->m->conn_crc[c]) {
      long long want = i + 1, cur = atomic_load(&j->bad);
      while ((cur == 0 || want < cur) && !atomic_compare_exchange_weak(&j->bad, &cur, want)) {
      }
    }
  }
}

ins_status ins_mesh_conn_snapshot(ins_err *e, ins_mesh *m) {
  ins_mesh_conn_free(m);
  int64_t n = 0;
  for (int bi = 0; bi < m->n_blocks; bi++) {
    m->blocks[bi].crc_first = n;
    n += (conn_bytes(&m->blocks[bi]) + INS_CONN_CHUNK - 1) / INS_CONN_CHUNK;
  }
  if (n == 0) return INS_OK;
  m->conn_crc = ins_malloc((size_t)n * sizeof *m->conn_crc);
  INS_CHECK(e, m->conn_crc, INS_ERR_NOMEM, "mesh: out of memory for the connectivity's CRCs");
  m->n_conn_chunks = n;
  crc_job j = {m, 0, m->conn_crc, 0};
  ins_pool_range(ins_threads_get(), n, 4, crc_range, &j);
  return INS_OK;
}

ins_status ins_mesh_check_conn(ins_err *e, ins_mesh *m) {
  if (m->n_conn_chunks == 0) return INS_OK;
  int64_t want = INS_CONN_CHECK_BYTES / INS_CONN_CHUNK;
  int64_t n = m->n_conn_chunks < want ? m->n_conn_chunks : want;
  crc_job j = {m, m->conn_cursor % m->n_conn_chunks, NULL, 0};
  ins_pool_range(ins_threads_get(), n, 4, crc_range, &j);
  m->conn_cursor = (j.first + n) % m->n_conn_chunks;
  long long bad = atomic_load(&j.bad);
  if (bad) {
    const char *p;
    size_t len;
    const ins_block *b = chunk_of(m, (j.first + bad - 1) % m->n_conn_chunks, &p, &len);
    /* the next check starts here again, so the step after a restore is checked whole */
    m->conn_cursor = (j.first + bad - 1) % m->n_conn_chunks;
    return INS_ERR(e, INS_ERR_MESH,
                   "mesh: the connectivity of block %d changed after the commit (it is read in "
                   "place at every step and must not change; a new mesh needs a new context); "
                   "the step is refused",
                   b->id);
  }
  return INS_OK;
}

void ins_mesh_conn_free(ins_mesh *m) {
  ins_free(m->conn_crc);
  m->conn_crc = NULL;
  m->n_conn_chunks = m->conn_cursor = 0;
}

typedef struct inverted_job {
  const ins_mesh *m;
  const ins_block *b;
  atomic_llong bad;
} inverted_job;

static void inverted_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  inverted_job *j = arg;
  long long bad = 0;
  for (int64_t k = lo; k < hi; k++) {
    if (k + 8 < hi) /* the corners of a later hex: random nodes on a permuted mesh */
      for (int c = 0; c < 8; c++)
        __builtin_prefetch((const char *)j->m->x.data +
                           ins_block_node(j->b, k + 8, c) * j->m->x.stride);
    bad += !(hex_center_jac(j->m, j->b, k) > 0);
  }
  atomic_fetch_add_explicit(&j->bad, bad, memory_order_relaxed);
}

ins_status ins_mesh_validate(ins_err *e, const ins_mesh *m, int64_t *n_inverted) {
  *n_inverted = 0;
  if (m->n_nodes > 0)
    INS_CHECK(e, m->x.data && m->y.data && m->z.data, INS_ERR_MESH,
              "mesh: %lld nodes but no coordinates (ins_mesh_set_coords)", (long long)m->n_nodes);
  INS_TRY(ins_mesh_check_coords(e, m));
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (!conn_in_range(b, m->n_nodes))
      for (int64_t k = 0; k < b->n; k++)
        for (int j = 0; j < b->npe; j++) {
          int64_t v = ins_block_node(b, k, j);
          if (v < 0 || v >= m->n_nodes)
            return INS_ERR(e, INS_ERR_MESH,
                           "mesh: block %d element %lld node %d is %lld (numbered from %d), "
                           "outside %d..%lld",
                           b->id, (long long)k, j, (long long)(v + b->base), b->base, b->base,
                           (long long)(m->n_nodes - 1 + b->base));
        }
    if (b->type == INS_HEX8) {
      inverted_job j = {m, b, 0};
      ins_pool_range(ins_threads_get(), b->n, 16384, inverted_range, &j);
      *n_inverted += atomic_load(&j.bad);
    }
  }
  return INS_OK;
}
