/* mesh/mesh.h -- the solver's mesh as views: blocks, connectivity, activity, coordinates. */
#ifndef INSITU_MESH_H
#define INSITU_MESH_H

#include "view.h"

/* Hex face table (Exodus II side order), 0-based local nodes, outward normal by
 * the right-hand rule for a positively oriented hex. */
extern const int ins_hex_face[6][4];

typedef struct ins_block {
  int id;               /* solver's block id */
  ins_elem_type type;
  int npe;              /* nodes per element: 8, 4, 2 */
  int64_t n;            /* elements */
  ins_view conn;        /* n*npe entries (stride = dtype size) */
  int base;             /* 0 or 1 */
  int material;         /* per-block material (used when mat.data == NULL) */
  ins_view mat;         /* per-element material or absent */
  ins_view gid;         /* global element ids or absent */
  int64_t gid_offset;   /* default global ids: gid_offset + local index + 1 */
  ins_view act;         /* activity or absent (all active) */
  int64_t first;        /* index of the block's first element among elements of its type */
  int64_t crc_first;    /* index of the block's first chunk in ins_mesh.conn_crc */
} ins_block;

typedef struct ins_side_set {
  char name[64];
  int block;
  int64_t n;
  const int64_t *pairs; /* (elem, face) */
} ins_side_set;

typedef struct ins_mesh {
  int64_t n_nodes;
  ins_view x, y, z;
  ins_view node_gid;      /* absent: identity (local index) */
  int n_blocks;
  ins_block *blocks;
  int64_t n_hex, n_shell, n_beam; /* totals per type over blocks */
  int n_side_sets;
  ins_side_set *side_sets;
  bool committed;
  bool coords_static; /* ins_mesh_set_coords_static: coordinates never move */
  /* A planar mesh (kernels/planar.c, set at commit): quad4 elements only, all
   * their nodes at z = planar_z.  Point location (locate.h) then works on the
   * quads, each seen as the hex it sweeps from z - planar_half to
   * z + planar_half (nodes 4-7 are nodes 0-3 again): the trilinear shape
   * functions of that hex are the quad's bilinear ones at any zeta, and its
   * inverse map is the quad's 2-D Newton inverse with zeta = (z - planar_z) /
   * planar_half. */
  bool planar;
  double planar_z, planar_half;
  /* CRC-32 of every INS_CONN_CHUNK bytes of the connectivity, taken at the
   * commit (ins_mesh_conn_snapshot), and the chunk the next check starts at. */
  uint32_t *conn_crc;
  int64_t n_conn_chunks, conn_cursor;
} ins_mesh;

/* Elements point location works on: the hexes, or a planar mesh's quads. */
static inline int64_t ins_mesh_n_cells(const ins_mesh *m) {
  return m->planar ? m->n_shell : m->n_hex;
}
static inline ins_elem_type ins_mesh_cell_type(const ins_mesh *m) {
  return m->planar ? INS_QUAD4 : INS_HEX8;
}

/* Local node index (0-based) of node j of element e of block b. */
static inline int64_t ins_block_node(const ins_block *b, int64_t e, int j) {
  return ins_view_geti(&b->conn, e * b->npe + j) - b->base;
}
static inline int ins_block_active(const ins_block *b, int64_t e) {
  if (b->act.data == NULL) return 1;
  if (b->act.type == INS_UINT8) return ((const uint8_t *)b->act.data)[e * b->act.stride] != 0;
  return ins_view_get(&b->act, e) != 0.0;
}
static inline int ins_block_material(const ins_block *b, int64_t e) {
  return b->mat.data ? (int)ins_view_geti(&b->mat, e) : b->material;
}
static inline int64_t ins_block_gid(const ins_block *b, int64_t e) {
  return b->gid.data ? ins_view_geti(&b->gid, e) : b->gid_offset + e + 1;
}
static inline int64_t ins_node_gid(const ins_mesh *m, int64_t i) {
  return m->node_gid.data ? ins_view_geti(&m->node_gid, i) : i;
}
static inline void ins_node_xyz(const ins_mesh *m, int64_t i, double p[3]) {
  p[0] = ins_view_get(&m->x, i);
  p[1] = ins_view_get(&m->y, i);
  p[2] = ins_view_get(&m->z, i);
}
/* Node j (0..7) of element e of block b as a located cell: a hex's node j,
 * a planar quad's node j % 4 (the swept hex's nodes). */
static inline int64_t ins_cell_node(const ins_block *b, int64_t e, int j) {
  return ins_block_node(b, e, b->type == INS_QUAD4 ? (j & 3) : j);
}
/* Coordinates of node j (0..7) of a located cell whose node is n: on a planar
 * mesh, nodes 0-3 at z - planar_half and 4-7 at z + planar_half. */
static inline void ins_cell_xyz(const ins_mesh *m, int64_t n, int j, double p[3]) {
  ins_node_xyz(m, n, p);
  if (m->planar) p[2] += j < 4 ? -m->planar_half : m->planar_half;
}
/* Load the 8 local node indices of hex e of block b. */
static inline void ins_hex_nodes(const ins_block *b, int64_t e, int64_t nd[8]) {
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
/* Block holding the k-th element of a type (binary search over blocks of that
 * type); *local receives the index within the block.  Returns block index. */
int ins_mesh_find_elem(const ins_mesh *m, ins_elem_type t, int64_t k, int64_t *local);

/* Validate connectivity range, NaN/Inf coordinates; count inverted/zero-volume
 * hexes into *n_inverted (a warning, not an error). */
ins_status ins_mesh_validate(ins_err *e, const ins_mesh *m, int64_t *n_inverted);
/* Coordinates all finite (else INS_ERR_MESH naming the first bad node and its
 * global id). */
ins_status ins_mesh_check_coords(ins_err *e, const ins_mesh *m);
/* The connectivity is read in place at every step and must not change after
 * the commit.  ins_mesh_conn_snapshot (at the commit) takes the CRC-32 of
 * every INS_CONN_CHUNK bytes of every block's connectivity;
 * ins_mesh_check_conn compares at most INS_CONN_CHECK_BYTES of them per call
 * (all of them on a smaller mesh), going round the mesh from call to call,
 * so a change is found within ceil(bytes / INS_CONN_CHECK_BYTES) calls at a
 * cost that does not grow with the mesh.  ins_mesh_conn_free frees the CRCs. */
#define INS_CONN_CHUNK ((int64_t)1 << 18)
#define INS_CONN_CHECK_BYTES ((int64_t)1 << 22)
ins_status ins_mesh_conn_snapshot(ins_err *e, ins_mesh *m);
ins_status ins_mesh_check_conn(ins_err *e, ins_mesh *m);
void ins_mesh_conn_free(ins_mesh *m);

#endif
