/* mesh/mesh.c -- the mesh the solver described: element lookup by index, and
 * validation of the views (connectivity range, coordinates, inverted hexes). */
#include "clock.h"
#include "mesh.h"
#include <math.h>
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

ins_status ins_mesh_check_coords(ins_err *e, const ins_mesh *m) {
  bool finite = true;
#pragma omp parallel for reduction(&& : finite) num_threads(ins_threads_get()) if (m->n_nodes > 100000)
  for (int64_t i = 0; i < m->n_nodes; i++) {
    double p[3];
    ins_node_xyz(m, i, p);
    finite = finite && isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2]);
  }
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

/* CRC-32 of a block's connectivity bytes (libdeflate's, else zlib's). */
uint32_t ins_block_conn_crc(const ins_block *b) {
  size_t n = (size_t)b->n * (size_t)b->npe * ins_dtype_size(b->conn.type);
  if (!b->conn.data || n == 0) return 0;
#ifdef INS_HAVE_LIBDEFLATE
  return libdeflate_crc32(0, b->conn.data, n);
#else
  return (uint32_t)crc32_z(0, b->conn.data, n);
#endif
}

ins_status ins_mesh_check_conn(ins_err *e, const ins_mesh *m) {
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (ins_block_conn_crc(b) != b->conn_crc)
      return INS_ERR(e, INS_ERR_MESH,
                     "mesh: the connectivity of block %d changed after the commit (it is read in "
                     "place at every step and must not change; a new mesh needs a new context); "
                     "the step is refused",
                     b->id);
  }
  return INS_OK;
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
      int64_t bad = 0;
#pragma omp parallel for reduction(+ : bad) num_threads(ins_threads_get()) if (b->n > 20000)
      for (int64_t k = 0; k < b->n; k++) bad += !(hex_center_jac(m, b, k) > 0);
      *n_inverted += bad;
    }
  }
  return INS_OK;
}
