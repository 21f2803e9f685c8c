/* kernels/hex_cut.h -- the isosurface kernel: hexes cut at levels of a nodal scalar (see hex_cut.c). */
#ifndef INSITU_HEX_CUT_H
#define INSITU_HEX_CUT_H

#include "polydata.h"
#include "hex_index.h"
#include "field.h"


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
  int64_t *seam_list;  /* a partial cut of a chunk of the hex index: its vertices on the
                          chunk seam (seam = 1), in order */
  int64_t nseam_list, seam_list_cap;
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

/* Threads for the per-vertex and per-triangle loops after a cut: those of
 * the last ins_iso_levels, one for small outputs. */
static inline int ins_iso_out_threads(const ins_iso *iso, int64_t n) {
  return n < 65536 || iso->threads < 1 ? 1 : iso->threads;
}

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

/* ins_pd_clip_plane() (core/plane_clip.h) keeps the part
 * of a polydata on the side (x - p).n >= 0 of a plane: polygons are clipped
 * (Sutherland-Hodgman on each polygon, new points shared between neighbouring
 * polygons through their edge), lines cut, vertices kept or dropped.  Point
 * arrays are interpolated on new points (integer arrays take the value of the
 * kept endpoint; "Normals" are renormalised), cell arrays are copied. */

#endif
