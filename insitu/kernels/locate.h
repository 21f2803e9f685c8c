/*
 * locate.h -- point location inside finite elements (internal).
 *
 * Kernels shared by the vector grid, particle trace and probe extracts: the
 * hex8 / quad4 shape functions, the inverse isoparametric map (Newton started
 * from the linear Cramer's-rule estimate, the paper's Eqs. 10-14), the face a
 * point outside +-1 left through, a uniform-grid index over element bounding
 * boxes, and the element-to-element walk through the SEVA adjacency.  No MPI,
 * no global state.  Hexes are numbered over all hex blocks (as SEVA slots are).
 */
#ifndef INSITU_LOCATE_H
#define INSITU_LOCATE_H

#include "field.h"
#include "mesh.h"

#include <stdatomic.h>

/* Tolerance of the inverse map on the natural coordinates (Newton step). */
#define INS_LOC_TOL 1e-10
/* A point is inside an element when every |xi| <= 1 + INS_LOC_INSIDE. */
#define INS_LOC_INSIDE 1e-9

/* ---------------------------------------------------------------- hex8 */
/* Trilinear shape functions at natural coordinates xi (Exodus node order:
 * nodes 0-3 at zeta=-1 counter-clockwise from (-1,-1), 4-7 above them). */
void ins_hex8_shape(const double xi[3], double N[8]);
/* Natural coordinates of hex node j (each -1 or +1). */
extern const signed char ins_hex8_node_xi[8][3];

/* Inverse map: natural coordinates of point p in the hex with nodes X.  Newton
 * from the linear estimate, stopping when the step is below tol (at most maxit
 * steps).  Returns the number of Newton steps (>= 0) when converged, -1 when
 * it did not converge or the Jacobian is singular; xi holds the last iterate
 * either way (the linear estimate when not converged).  A parallelepiped is
 * inverted exactly by the linear estimate: 0 steps. */
int ins_hex8_inverse(const double X[8][3], const double p[3], double xi[3], double tol, int maxit);
/* The same in two halves: the coefficients of the map x(xi) (c[d][0..7] for
 * 1, xi, eta, zeta, eta zeta, xi zeta, xi eta, xi eta zeta), and the inverse
 * from them (bit for bit ins_hex8_inverse). */
void ins_hex8_coef(const double X[8][3], double c[3][8]);
int ins_hex8_inverse_coef(const double c[3][8], const double p[3], double xi[3], double tol,
                          int maxit);
/* The part of the inverse that depends on the element only: the inverse ai
 * of the linear part [c1 c2 c3] and the kind of element.  An affine element
 * (a parallelepiped: the bilinear and trilinear terms move no point by more
 * than 1e-13 in natural coordinates) is inverted exactly by ai, without
 * Newton; a general one starts Newton from ai's estimate. */
enum { INS_HEX8_SINGULAR = 0, INS_HEX8_AFFINE = 1, INS_HEX8_GENERAL = 2 };
int ins_hex8_prep(const double c[3][8], double ai[3][3]);
/* The inverse from c and ins_hex8_prep's answer (what ins_hex8_inverse_coef
 * does, bit for bit): 0 Newton steps for an affine element. */
int ins_hex8_inverse_prep(const double c[3][8], int kind, const double ai[3][3], const double p[3],
                          double xi[3], double tol, int maxit);

/* Gradient at the centre of the hex with nodes X of the trilinear
 * interpolant of the nodal vectors v: L[3 a + b] = d v_a / d x_b (exact for a
 * linear field).  Returns false (L untouched) when the Jacobian there is
 * singular. */
bool ins_hex8_center_gradient(const double X[8][3], const double v[8][3], double L[9],
                              double *det_out); /* det_out (may be NULL): the Jacobian at the centre */

/* Face (0..5 of ins_hex_face) a point at natural coordinates xi lies beyond,
 * the most violated bound first: order[0..n-1] lists the faces whose bound is
 * exceeded by more than slack, sorted by decreasing violation.  Returns n
 * (0 = inside).  Face of each bound: eta=-1: 0, xi=+1: 1, eta=+1: 2, xi=-1: 3,
 * zeta=-1: 4, zeta=+1: 5. */
int ins_hex8_exit_faces(const double xi[3], double slack, int order[3]);
/* Local face of the hex face table for natural-coordinate axis a (0..2) and
 * side s (-1 or +1). */
int ins_hex8_face_of(int axis, int side);

/* ---------------------------------------------------------------- quad4 */
/* Bilinear shape functions (nodes 0-3 counter-clockwise from (-1,-1)). */
void ins_quad4_shape(const double xi[2], double N[4]);
/* Inverse map in the plane (x, y): as ins_hex8_inverse. */
int ins_quad4_inverse(const double X[4][2], const double p[2], double xi[2], double tol, int maxit);
/* Edge (0: n0-n1 at eta=-1, 1: n1-n2 at xi=+1, 2: n2-n3 at eta=+1, 3: n3-n0 at
 * xi=-1) a point lies beyond, most violated first; returns the count. */
int ins_quad4_exit_edges(const double xi[2], double slack, int order[2]);

/* ---------------------------------------------------------------- mesh access */
/* Nodes and coordinates of hex h (over all hex blocks). Returns false if h is
 * out of range. */
bool ins_loc_hex(const ins_mesh *m, int64_t h, int64_t nodes[8], double X[8][3]);
/* Nodes of hex h only. */
bool ins_loc_hex_nodes(const ins_mesh *m, int64_t h, int64_t nodes[8]);
/* Block and local index of hex h (-1 if out of range). */
int ins_loc_hex_block(const ins_mesh *m, int64_t h, int64_t *local);

/* Value of field f at natural coordinates (shape values N) in hex h with the
 * given nodes: nodal fields by the shape functions, element fields as the
 * element's value.  out receives f->ncomp values. */
void ins_loc_sample(const ins_mesh *m, const ins_field *f, int64_t h, const int64_t nodes[8],
                    const double N[8], double *out);

/* ---------------------------------------------------------------- index */
/* Uniform grid over element bounding boxes (about four elements per cell).
 * Boxes are grown by `margin` (5% of the mean element size), and
 * a snapshot of the node coordinates is kept, so a Lagrangian mesh can move by
 * up to the margin before the index must be rebuilt (ins_loc_refresh). */
typedef struct ins_locator {
  int64_t n_elem;        /* hexes indexed (0: empty index) */
  int64_t n_nodes;
  float *box;            /* 6 per hex: lo x y z, hi x y z, grown by margin */
  double lo[3], hi[3];   /* grid bounds */
  int dim[3];
  double inv_cell[3];
  int64_t *cell_start;   /* dim[0]*dim[1]*dim[2] + 1 */
  int32_t *cell_elem;
  double *x0;            /* node coordinates at build time, 3 per node */
  double margin;         /* box growth (a fraction of the mean element size) */
  double h_mean;         /* mean of the largest box extent of the elements */
  int64_t n_builds;
  double build_seconds;  /* last build */
  /* Lazy refresh (ins_loc_invalidate): the mesh may have moved since the last
   * check; the next global search (ins_loc_find, also a walk's fallback)
   * compares the coordinates with the snapshot first, rebuilding if needed.
   * A failure there (out of memory) makes that search find nothing and is
   * kept in status (with the message in *err) for the caller.  Walks on
   * several threads may fall back to the global search: the check runs in
   * the first thread that needs it while the others wait for it (busy), and
   * a rebuild keeps this state. */
  _Atomic bool stale;
  _Atomic int busy;
  ins_err *err;
  ins_status status;
  int64_t n_refreshes;   /* lazy checks actually run */
} ins_locator;

/* Build the index over all hexes of the mesh (any activity). */
ins_status ins_loc_build(ins_err *e, const ins_mesh *m, ins_locator *L);
void ins_loc_free(ins_locator *L);
/* Compare the current node coordinates with the snapshot: *moved is set when
 * any node moved at all; the index is rebuilt (and *rebuilt set) when some node
 * moved by more than the margin the boxes were grown by. */
ins_status ins_loc_refresh(ins_err *e, const ins_mesh *m, ins_locator *L, bool *moved,
                           bool *rebuilt);

/* Mark the index as possibly out of date (the nodes may have moved): the
 * moved-node check runs only when a global search is next needed.  Messages
 * of a failed lazy rebuild go to e. */
void ins_loc_invalidate(ins_locator *L, ins_err *e);

/* Global search: the hex containing p.  act (n_hex bytes or NULL) excludes
 * failed hexes.  Returns true and fills *h, xi when found.  Runs the pending
 * moved-node check of an invalidated index first. */
bool ins_loc_find(ins_locator *L, const ins_mesh *m, const uint8_t *act, const double p[3],
                  int64_t *h, double xi[3]);

/* Every hex (any activity) containing p, at most max of them, in the order
 * the index lists them: hs[k] and natural coordinates xis[3k..3k+2].  Returns
 * the number found. */
int ins_loc_find_all(ins_locator *L, const ins_mesh *m, const double p[3], int64_t *hs,
                     double *xis, int max);

/* What the walks learnt about the hexes they visited, kept across steps: each
 * hex's nodes (connectivity only, valid until the next commit) and its
 * inverse-map coefficients and kind (ins_hex8_prep), which hold only while
 * the coordinates do not change.  On a mesh declared static a miss takes
 * all of it; on a mesh that may move it takes the nodes and computes the
 * geometry from the current coordinates.  The entries are kept densely in
 * the order the walks first reached them, with an open-addressing index over
 * them: a walk that goes the way it went before meets them in that order, so
 * the rows of the entries INS_HEXGEOM_LEAD further on are requested from
 * memory while it crosses this one (coordinates too on a mesh that may
 * move).  The table is filled after each step from the hex caches' pending
 * lists (so it is read-only while threads walk), bounded in size.  Its owner
 * clears it whenever the mesh was committed again or its activity changed. */
typedef struct ins_hexgeom_entry {
  int64_t h;
  int64_t nodes[8];
  double c[3][8];
  double ai[3][3];
  int32_t kind, pad_;
} ins_hexgeom_entry;
typedef struct ins_hexgeom {
  ins_hexgeom_entry *e;  /* used entries, dense */
  int64_t used, cap;
  int32_t *slot;         /* n slots: index into e, -1 empty */
  int64_t n;             /* a power of two (0: empty table) */
  int64_t clears;        /* times emptied (for tests) */
} ins_hexgeom;
/* Most slots the index grows to; entries are kept in at most half of them. */
#define INS_HEXGEOM_MAX_SLOTS (1 << 15)
/* Entries ahead of the walk whose rows are requested (in the table's order). */
#define INS_HEXGEOM_LEAD 8
static inline uint64_t ins_hexgeom_slot(const ins_hexgeom *g, int64_t h) {
  return ((uint64_t)h * 0x9E3779B97F4A7C15ull) >> 20 & ((uint64_t)g->n - 1);
}
static inline const ins_hexgeom_entry *ins_hexgeom_find(const ins_hexgeom *g, int64_t h) {
  if (!g || g->used == 0) return NULL;
  uint64_t mask = (uint64_t)g->n - 1, i = ins_hexgeom_slot(g, h);
  for (;; i = (i + 1) & mask) {
    int32_t k = g->slot[i];
    if (k < 0) return NULL;
    if (g->e[k].h == h) return &g->e[k];
  }
}
/* Whether the table can take more entries. */
static inline bool ins_hexgeom_room(const ins_hexgeom *g) {
  return 2 * (g->used + 1) <= INS_HEXGEOM_MAX_SLOTS;
}
void ins_hexgeom_clear(ins_hexgeom *g);
void ins_hexgeom_free(ins_hexgeom *g);

/* A small direct-mapped cache of per-hex data for the particle kernels:
 * nodes, inverse-map coefficients and, once a velocity was evaluated there,
 * the nodal velocities (current and previous step).  Valid while neither the
 * mesh nor the fields change: reset it (ins_hexcache_reset) at every step.
 * One per thread. */
typedef struct ins_hexcache_entry {
  int64_t h;             /* -1: empty */
  int64_t nodes[8];
  double c[3][8];
  double ai[3][3];       /* inverse of the linear part (ins_hex8_prep) */
  int kind;              /* INS_HEX8_AFFINE, _GENERAL or _SINGULAR */
  int vel;               /* 0: none, 1: u1, 2: u1 and u0 */
  double u1[8][3], u0[8][3];
} ins_hexcache_entry;
typedef struct ins_hexcache {
  ins_hexcache_entry *e;
  int n;                 /* entries, a power of two */
  int64_t hits, misses;
  /* Prefetch hints (may be NULL): the velocity read after a miss, the face
   * adjacency the walk continues through. */
  const ins_field *pf_u;
  const int32_t *pf_nbr;
  const uint8_t *pf_act;  /* hex activity the walk checks */
  /* What was kept across steps (may be NULL): a miss takes the hex's nodes
   * from it when there, and its geometry too when geo_fixed (the mesh is
   * static); otherwise it lists what it computed in pend (when keep_geo is
   * set) for the owner to add after the step (ins_hexgeom_take). */
  const ins_hexgeom *geo;
  bool geo_fixed;
  bool keep_geo;
  ins_hexgeom_entry *pend;
  int64_t npend, pend_cap;
  int64_t geo_hits;       /* misses served from geo */
  /* The furthest entry of geo the current walk reached (-1: none yet; set
   * to -1 when a particle starts moving): rows are requested ahead of it. */
  int64_t cursor;
} ins_hexcache;
ins_status ins_hexcache_init(ins_err *e, ins_hexcache *c, int n);
void ins_hexcache_reset(ins_hexcache *c);
void ins_hexcache_free(ins_hexcache *c);
/* The entry of hex h (filled on a miss); NULL if h is not a hex. */
ins_hexcache_entry *ins_hexcache_fill(ins_hexcache *c, const ins_mesh *m, int64_t h);
static inline ins_hexcache_entry *ins_hexcache_get(ins_hexcache *c, const ins_mesh *m, int64_t h) {
  ins_hexcache_entry *en = &c->e[(uint64_t)h & (uint64_t)(c->n - 1)];
  if (en->h == h) {
    c->hits++;
    return en;
  }
  return ins_hexcache_fill(c, m, h);
}
/* After a step: the table takes the hexes cache c listed (unknown ones
 * only, while there is room; the list of an empty table is adopted as its
 * storage rather than copied) and empties the list.  Never fails (a table
 * that cannot grow keeps what it has). */
void ins_hexgeom_take(ins_hexgeom *g, ins_hexcache *c);

typedef enum ins_walk_result {
  INS_WALK_FOUND = 0,   /* *h, xi hold the containing hex */
  INS_WALK_OUTSIDE,     /* p is in no (active) local hex and did not leave through a remote face */
  INS_WALK_REMOTE       /* p left the partition through the remote face *slot */
} ins_walk_result;

/* Walk from hex h0 towards p through the face adjacency nbr (6 per hex, SEVA
 * slots), taking the face the natural coordinates say p lies beyond.  When the
 * walk cannot continue (a boundary face, a failed or singular element, a
 * cycle, too many steps) it falls back to the global search.  A point beyond a
 * remote face and in no local hex gives INS_WALK_REMOTE with that slot.
 * *steps (may be NULL) receives the number of elements visited. */
ins_walk_result ins_loc_walk(ins_locator *L, const ins_mesh *m, const int32_t *nbr,
                             const uint8_t *act, const double p[3], int64_t h0, int64_t *h,
                             double xi[3], int64_t *slot, int *steps);
/* The same through a hex cache (may be NULL); the same answers. */
ins_walk_result ins_loc_walk_cached(ins_locator *L, ins_hexcache *hc, const ins_mesh *m,
                                    const int32_t *nbr, const uint8_t *act, const double p[3],
                                    int64_t h0, int64_t *h, double xi[3], int64_t *slot,
                                    int *steps);

#endif
