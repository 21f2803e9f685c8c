/*
 * volume.h -- kernels of the volumetric extracts (iso.c, threshold.c,
 * edges.c).  Private, like internal.h: kernels take plain structures, have no
 * MPI and no global state, and are tested alone (tests/test_iso.c ...).
 */
#ifndef INSITU_VOLUME_H
#define INSITU_VOLUME_H

#include "internal.h"

/* ---------------------------------------------------------------- iso.c */
/* Node position for a kernel (e.g. deformed x + s*u); NULL = mesh coordinates. */
typedef void (*ins_xyz_fn)(void *user, int64_t node, double p[3]);

/* An isosurface vertex: it lies on the mesh edge (a, b) (local node indices,
 * a the end with the lower global id), at p = x_a + t (x_b - x_a).  g accumulates the field gradient over
 * the hexes that share the edge (normalised by ins_iso_normals()).  A vertex
 * with a = -1 is the centroid of a loop inside one hex: the loop's vertex
 * count and indices are iso->cen[b], iso->cen[b+1 ...]. */
typedef struct ins_iso_vert {
  int64_t a, b;
  double t;
  double p[3];
  double g[3];
  int32_t tag;   /* which level / plane */
  int32_t seam;  /* while cutting a chunk of the hex index: the edge may also be cut in
                    another chunk (both ends on the chunk seam); else 1 */
} ins_iso_vert;

typedef struct ins_iso_tri {
  int64_t v[3];
  int32_t block; /* mesh block of the hex that made it */
  int32_t tag;
  int64_t elem;  /* element index within the block */
} ins_iso_tri;

typedef struct ins_iso_slot {
  int64_t a, b;
  int64_t tag;
  int64_t id; /* vertex index + 1, 0 = empty */
} ins_iso_slot;

/* A slot of the kernel's vertex table: key = a << 32 | b (local node
 * indices, so a rank holds fewer than 2^32 nodes), the level tag, and the
 * vertex index + 1 (0 = empty). */
typedef struct ins_iso_key {
  uint64_t key;
  int32_t id;
  int32_t tag;
} ins_iso_key;

/* An intersected hex found by the scan: block, element, levels crossed. */
typedef struct ins_iso_hit {
  int64_t elem;
  int32_t block;
  int32_t cross; /* bit j: level j of the pass */
  uint32_t nd[8]; /* its local nodes (the cut does not read the connectivity again) */
  uint8_t sg[8];  /* their sign bits (bit j: level j of the pass) */
} ins_iso_hit;

#define INS_ISO_MAX_THREADS 64

/* A per-mesh index of the hexes for the scan of the isosurface and cut-plane
 * kernels, built once (the connectivity cannot change after the commit) and
 * shared by every extract of a context.  The hexes of each block are put in
 * Morton order of their centres (at build time; any order is correct, this
 * one is fast) and grouped into clusters of at most 64 hexes with at most 256
 * distinct nodes.  A cluster lists its distinct nodes once (32-bit local
 * indices) and each hex its 8 nodes as one-byte positions in that list, so
 * the scan tests a cluster's ~125 nodes instead of its 512 node references
 * and skips it whole when they all lie on one side of every level; only the
 * hexes of mixed clusters are tested one by one.  The crossed hexes then come
 * in spatial order, so neighbouring hexes share their nodes' and vertices'
 * cache lines.  The clusters are split into a fixed number of chunks (a
 * function of the mesh only), cut in parallel and merged in order: the output
 * does not depend on the thread count.  Only the vertices of edges whose two
 * ends are on the seam between chunks are looked up when merging; the others
 * are appended as they are. */
typedef struct ins_hexidx {
  int64_t n_hex;      /* hexes indexed (every hex8 block) */
  int64_t nclu;
  int64_t *clu_slot;  /* nclu + 1: cluster q holds slots clu_slot[q] .. clu_slot[q+1]-1 */
  int64_t *clu_node;  /* nclu + 1: its distinct nodes are node[clu_node[q] .. clu_node[q+1]-1] */
  int32_t *clu_block; /* the block of cluster q */
  uint32_t *node;     /* the clusters' node lists (local node indices) */
  int64_t node_cap;
  uint8_t *lnd;       /* 8 per slot: the hex's nodes as positions in its cluster's list */
  uint32_t *elem;     /* per slot: element index within the block */
  int nchunk;
  int64_t chunk[INS_ISO_MAX_THREADS + 1]; /* chunk c: clusters chunk[c] .. chunk[c+1]-1 */
  uint64_t *seam;     /* bit per node: referenced by hexes of two or more chunks (an edge
                         with an end off the seam lies in one chunk only) */
  int64_t bytes;      /* memory held */
  double seconds;     /* time the build took */
} ins_hexidx;

/* Build the index of m's hexes (coordinates: node positions for the order only). */
ins_status ins_hexidx_build(ins_err *e, const ins_mesh *m, ins_hexidx *ix);
void ins_hexidx_free(ins_hexidx *ix);
/* The context's index (built on the first call after the commit; NULL with a
 * message in ctx->err when it cannot be built). */
ins_status ins_ctx_hexidx(ins_context ctx, const ins_hexidx **ix);

/* Accumulated output and scratch of the isosurface kernel; kept across steps
 * (ins_iso_reset keeps memory). */
typedef struct ins_iso {
  int64_t nv, vcap;
  ins_iso_vert *v;
  int64_t nt, tcap;
  ins_iso_tri *t;
  ins_iso_key *hash; /* open addressing on (a, b, tag) */
  int64_t hcap;   /* power of two */
  ins_iso_hit *hit[INS_ISO_MAX_THREADS]; /* per-thread scan results */
  int64_t nhit[INS_ISO_MAX_THREADS], hit_cap[INS_ISO_MAX_THREADS];
  uint8_t *sign;  /* per node: bit j = value >= level j; bit 7 = not finite */
  int64_t sign_cap;
  uint64_t *bits; /* one level: bit i = node i's value >= the level */
  int64_t bits_cap;
  int64_t *cen;   /* centroid vertex lists (see ins_iso_vert) */
  int64_t ncen, cen_cap;
  struct ins_iso *loc; /* per-thread partial cuts (INS_ISO_MAX_THREADS), or NULL */
  double *gacc;        /* 3 per vertex: the gradient sums while cutting (copied to v[].g at
                          the end of a pass: a small hot array instead of the records) */
  int64_t gacc_cap;
  int64_t *map;        /* local -> global vertex, while merging a partial cut */
  int64_t map_cap;
  const double *grad;  /* set by the caller when the scalar's gradient is this constant
                          vector (a plane's signed distance): used as is, not computed */
  int threads;           /* of the last ins_iso_levels: also used by ins_iso_normals,
                            ins_iso_interp and ins_iso_to_polydata */
  const ins_hexidx *idx; /* set by the caller: the mesh's hex index (NULL: scan the
                            connectivity views) */
  const double *plane; /* set by the caller: one level of the signed distance
                          (x - plane[0..2]) . plane[3..5] to a plane (unit normal),
                          computed from the mesh coordinates (the scalar view is not read;
                          ignored with an xyz function: pass the distances then) */
} ins_iso;

/* Maximum number of levels handled by one pass over the mesh. */
#define INS_ISO_PASS 7

/*
 * Isosurfaces of a nodal scalar at `nlev` levels, appended to iso (vertices of
 * level j carry tag tag0 + j and are shared between the hexes of that level).
 * Each active hex (hex_act: one byte per hex over all hex blocks, NULL = all)
 * is cut on its element-local nodal values.  The cut is consistent across
 * shared faces by construction: a face's crossings are joined into oriented
 * segments, an ambiguous face by the sign of its centre average, which both
 * hexes sharing the face compute from the same four values; the segments of a
 * hex close into loops that are fan-triangulated.  A closed level set thus
 * gives a watertight surface, every edge shared by two triangles, wound so
 * that the triangle normal points towards increasing values.  Nodes whose
 * value is not finite exclude their hexes.  The scan for intersected hexes
 * runs on `threads` OpenMP threads (0: the OpenMP default); the output does
 * not depend on the thread count.  Kernel: no MPI.
 */
ins_status ins_iso_levels(ins_err *e, ins_iso *iso, const ins_mesh *m, const ins_view *scalar,
                          const double *lev, int nlev, int tag0, const uint8_t *hex_act,
                          ins_xyz_fn xyz, void *xyz_user, int threads);
void ins_iso_reset(ins_iso *iso);
void ins_iso_free(ins_iso *iso);
/* Unit vertex normals: the accumulated field gradient, or (where the gradient
 * vanished, e.g. at a collapsed hex corner) the area-weighted triangle normals.
 * Writes 3*nv floats. */
void ins_iso_normals(const ins_iso *iso, float *nrm);
/* A nodal field (f->ncomp components) at the vertices: nv*ncomp floats. */
void ins_iso_interp(const ins_iso *iso, const ins_field *f, float *out);
/* Geometry of iso into pd (after ins_pd_reset): points, triangles and the
 * point array "Normals".  Fields are added by the caller. */
ins_status ins_iso_to_polydata(ins_err *e, const ins_iso *iso, ins_polydata *pd);

/* ins_pd_clip_plane() (declared in internal.h for surface.c) keeps the part
 * of a polydata on the side (x - p).n >= 0 of a plane: polygons are clipped
 * (Sutherland-Hodgman on each polygon, new points shared between neighbouring
 * polygons through their edge), lines cut, vertices kept or dropped.  Point
 * arrays are interpolated on new points (integer arrays take the value of the
 * kept endpoint; "Normals" are renormalised), cell arrays are copied. */

/* Runs of a cutplane extract that reused its kept geometry (static
 * coordinates, unchanged activity; -1: not a cutplane extract). */
int64_t ins_cutplane_reused(const ins_extract *ex);
/* The kernel output behind an isosurface or cutplane extract (its polydata's
 * points and triangles in the same order), NULL for other extracts. */
const ins_iso *ins_iso_of(const ins_extract *ex);

/* ---------------------------------------------------------------- threshold.c */
/* Selection of a threshold: element k of a hex (quad4) block is selected when
 * it is active (hex_act / shell_act over all hexes / shells, NULL = all) and
 * its scalar lies in [lo, hi]: an element field's value, or for a nodal field
 * all of its nodes' values (any one, when `any`).  NaN is never in range.
 * Writes one byte per hex into hex_sel and per shell into shell_sel, and per
 * beam into beam_sel when not NULL (beams: the block's own activity).
 * node_in (n_nodes bytes of scratch, or NULL) speeds up nodal fields. */
void ins_threshold_select(const ins_mesh *m, const ins_field *f, double lo, double hi, bool any,
                          const uint8_t *hex_act, const uint8_t *shell_act, uint8_t *hex_sel,
                          uint8_t *shell_sel, uint8_t *beam_sel, uint8_t *node_in);

/* ---------------------------------------------------------------- edges.c */
/* Keep the lines of a surface built by ins_surface_build (one per active
 * beam, beam blocks in order) whose beam has beam_keep[first + k] set (over
 * all beams; NULL drops every line); points left unused are removed and the
 * cell arrays follow. */
ins_status ins_pd_keep_lines(ins_err *e, const ins_mesh *m, const uint8_t *beam_keep,
                             ins_polydata *pd);
/* The edges of the hex faces paired with a face on another rank, of the
 * faces under shells of other ranks and of the shells lying on other ranks'
 * faces, by the coordinates of their nodes (ins_extract_node_xyz with ex and
 * disp); for an isosurface or cutplane extract ex, its polygon edges lying on
 * faces paired with another rank (iso_seam). */
typedef struct ins_seam {
  int64_t n;
  double *xyz;     /* 6 per edge: the endpoints in lexicographic order */
  int64_t xyz_cap;
  int64_t *tab;    /* open addressing: edge index, -1 empty */
  int64_t cap;
  /* Per edge, after ins_seam_decide: -1 not drawn here (the default: the edge
   * continues on another rank), else the kind to draw it as (0 boundary,
   * 1 feature, 2 non-manifold). */
  int8_t *decision;
  int64_t decision_cap;
} ins_seam;
ins_status ins_seam_build(ins_context ctx, const ins_extract *ex, const ins_field *disp,
                          ins_seam *s);
bool ins_seam_has(const ins_seam *s, const double *p, const double *q);
/* Index of the seam edge p-q, -1 if it is not on the seam. */
int64_t ins_seam_find(const ins_seam *s, const double *p, const double *q);
/* Collective (every rank calls it, also after a local failure `st`, which it
 * returns): the surface edges of `in` that lie on the seam exchange their
 * face normals with the other ranks, so that an edge whose faces are on two
 * ranks is drawn once (by the lowest rank) when it is a feature edge at
 * `angle`, a boundary edge (`boundary`) when no other rank has a face on it,
 * or a non-manifold edge. */
ins_status ins_seam_decide(ins_context ctx, const ins_polydata *in, double angle, bool boundary,
                           ins_seam *s, ins_status st);
void ins_seam_free(ins_seam *s);
/* Edges of the polygons of `in` as 2-point lines (points that coincide
 * exactly are one): boundary edges (one polygon) when `boundary`, feature
 * edges (two polygons whose normals differ by more than `angle` degrees; 180:
 * none) and edges of three or more polygons.  Point arrays but "Normals" and
 * the cell arrays of the edge's first polygon are carried; cell array
 * "edge_kind" is 0 boundary, 1 feature, 2 non-manifold.  Boundary edges on
 * the seam (NULL: none) are left out.  out != in. */
ins_status ins_pd_edges(ins_err *e, const ins_polydata *in, double angle, bool boundary,
                        const ins_seam *seam, ins_polydata *out);

#endif
