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

/* One pass over a block's connectivity, on the pool's threads: every node
 * index in range (the first bad element is remembered, and named afterwards),
 * and for a hex block the sign of the Jacobian at the centre of every hex
 * whose nodes are in range.  The fast path reads 32- or 64-bit connectivity
 * and double coordinates in place; anything else goes through the views. */
typedef struct conn_job {
  const ins_mesh *m;
  const ins_block *b;
  bool hex, fast_conn, fast_xyz;
  bool pf_y, pf_z; /* y, z not on x's cache line (not interleaved) */
  atomic_llong first_bad; /* INT64_MAX: none */
  atomic_llong inverted;
} conn_job;

/* Prefetch distance (hexes ahead) of the corners' coordinates: random nodes on
 * a permuted mesh, so many cache misses should be in flight at once. */
enum { CONN_AHEAD = 12 };

static inline void conn_row(const conn_job *j, int64_t k, int64_t nd[8]) {
  const ins_block *b = j->b;
  if (j->fast_conn) {
    if (b->conn.type == INS_INT32) {
      const int32_t *c = (const int32_t *)b->conn.data + (int64_t)b->npe * k;
      for (int q = 0; q < b->npe; q++) nd[q] = (int64_t)c[q] - b->base;
    } else {
      const int64_t *c = (const int64_t *)b->conn.data + (int64_t)b->npe * k;
      for (int q = 0; q < b->npe; q++) nd[q] = c[q] - b->base;
    }
  } else {
    for (int q = 0; q < b->npe; q++) nd[q] = ins_block_node(b, k, q);
  }
}

/* Jacobian determinant of a hex at its centre (the sign tells inversion),
 * from its corners' nodes; `fast`: double coordinates read in place, else
 * through the views (the same arithmetic either way). */
static inline double hex_center_jac(const ins_mesh *m, const int64_t nd[8], bool fast) {
  static const int sx[8] = {-1, 1, 1, -1, -1, 1, 1, -1}, sy[8] = {-1, -1, 1, 1, -1, -1, 1, 1},
                   sz[8] = {-1, -1, -1, -1, 1, 1, 1, 1};
  const char *xs = m->x.data, *ys = m->y.data, *zs = m->z.data;
  const int64_t sx_ = m->x.stride, sy_ = m->y.stride, sz_ = m->z.stride;
  double J[3][3] = {{0}};
  for (int q = 0; q < 8; q++) {
    double p[3];
    if (fast) {
      memcpy(&p[0], xs + nd[q] * sx_, 8);
      memcpy(&p[1], ys + nd[q] * sy_, 8);
      memcpy(&p[2], zs + nd[q] * sz_, 8);
    } else {
      ins_node_xyz(m, nd[q], p);
    }
    for (int d = 0; d < 3; d++) {
      J[d][0] += sx[q] * p[d] * 0.125;
      J[d][1] += sy[q] * p[d] * 0.125;
      J[d][2] += sz[q] * p[d] * 0.125;
    }
  }
  return J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
         J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
         J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
}

static void conn_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  conn_job *j = arg;
  const ins_mesh *m = j->m;
  const ins_block *b = j->b;
  const int64_t nn = m->n_nodes;
  long long inv = 0;
  int64_t bad = INT64_MAX;
  for (int64_t k = lo; k < hi; k++) {
    int64_t nd[8];
    if (j->hex && j->fast_xyz && k + CONN_AHEAD < hi) {
      int64_t pf[8];
      conn_row(j, k + CONN_AHEAD, pf);
      for (int c = 0; c < 8; c++)
        if ((uint64_t)pf[c] < (uint64_t)nn) {
          __builtin_prefetch((const char *)m->x.data + pf[c] * m->x.stride);
          if (j->pf_y) __builtin_prefetch((const char *)m->y.data + pf[c] * m->y.stride);
          if (j->pf_z) __builtin_prefetch((const char *)m->z.data + pf[c] * m->z.stride);
        }
    }
    conn_row(j, k, nd);
    bool ok = true;
    for (int q = 0; q < b->npe; q++) ok &= (uint64_t)nd[q] < (uint64_t)nn;
    if (!ok) {
      if (k < bad) bad = k;
      continue;
    }
    if (j->hex) {
      const double jac = hex_center_jac(m, nd, j->fast_xyz);
      inv += !(jac > 0);
    }
  }
  atomic_fetch_add_explicit(&j->inverted, inv, memory_order_relaxed);
  if (bad != INT64_MAX) {
    long long cur = atomic_load_explicit(&j->first_bad, memory_order_relaxed);
    while (bad < cur &&
           !atomic_compare_exchange_weak_explicit(&j->first_bad, &cur, bad, memory_order_relaxed,
                                                  memory_order_relaxed)) {
    }
  }
}

ins_status ins_mesh_validate(ins_err *e, const ins_mesh *m, int64_t *n_inverted) {
  *n_inverted = 0;
  if (m->n_nodes > 0)
    INS_CHECK(e, m->x.data && m->y.data && m->z.data, INS_ERR_MESH,
              "mesh: %lld nodes but no coordinates (ins_mesh_set_coords)", (long long)m->n_nodes);
  INS_TRY(ins_mesh_check_coords(e, m));
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->n <= 0) continue;
    conn_job j = {.m = m, .b = b, .hex = b->type == INS_HEX8 && b->npe == 8};
    j.fast_conn = (b->conn.type == INS_INT32 && b->conn.stride == 4) ||
                  (b->conn.type == INS_INT64 && b->conn.stride == 8);
    j.fast_xyz = m->x.data && m->x.type == INS_FLOAT64 && m->y.type == INS_FLOAT64 &&
                 m->z.type == INS_FLOAT64;
    j.pf_y = j.fast_xyz && !((const char *)m->y.data == (const char *)m->x.data + 8 &&
               m->y.stride == m->x.stride);
    j.pf_z = j.fast_xyz && !((const char *)m->z.data == (const char *)m->x.data + 16 &&
               m->z.stride == m->x.stride);
    atomic_init(&j.first_bad, INT64_MAX);
    atomic_init(&j.inverted, 0);
    ins_pool_range(ins_threads_get(), b->n, 16384, conn_range, &j);
    const int64_t k = atomic_load(&j.first_bad);
    if (k != INT64_MAX)
      for (int q = 0; q < b->npe; q++) {
        int64_t v = ins_block_node(b, k, q);
        if (v < 0 || v >= m->n_nodes)
          return INS_ERR(e, INS_ERR_MESH,
                         "mesh: block %d element %lld node %d is %lld (numbered from %d), "
                         "outside %d..%lld",
                         b->id, (long long)k, q, (long long)(v + b->base), b->base, b->base,
                         (long long)(m->n_nodes - 1 + b->base));
      }
    *n_inverted += atomic_load(&j.inverted);
  }
  return INS_OK;
}
