/* kernels/planar.h -- planar (2-D) meshes: quad4 elements in a plane z = const
 * (the paper's planar flows, Eqs. 6-9).  Point location, probes, vector grids
 * and particle traces work on their quads as on hexes (mesh.h: ins_mesh.planar):
 * each quad is seen as the hex it sweeps through its plane, and the walk goes
 * from quad to quad through their shared edges (ins_planar_adjacency). */
#ifndef INSITU_PLANAR_H
#define INSITU_PLANAR_H

#include "field.h"
#include "mesh.h"

/* Decide whether m is planar (quad4 elements and no hexes, every quad node at
 * the same z to 1e-9 of the mesh's extent) and set m->planar, planar_z and
 * planar_half (half the largest quad size).  Never fails.  Under MPI the
 * verdict is the whole mesh's: each rank's ins_planar_local values, reduced
 * by MPI_MAX over the ranks (exact in any order, so planar_z and planar_half
 * are the same bits at any rank count), go to ins_planar_decide; a rank
 * without elements takes part with values that change nothing. */
#define INS_PLANAR_NSTATS 9
void ins_planar_local(const ins_mesh *m, double v[INS_PLANAR_NSTATS]);
void ins_planar_decide(ins_mesh *m, const double v[INS_PLANAR_NSTATS]);
void ins_planar_detect(ins_mesh *m);

/* The edge adjacency of the quads, in the layout of the SEVA face adjacency
 * (seva.h): 6 slots per quad (over all quad blocks), slot 6 q + f for the
 * swept hex's face f -- faces 0-3 are the quad's edges n0-n1, n1-n2, n2-n3,
 * n3-n0, faces 4-5 its two sides in z (always INS_NBR_BOUNDARY).  A slot holds
 * 6 q' + f' of the other quad's edge through the same two nodes,
 * INS_NBR_BOUNDARY when no other quad has it (also an edge between ranks) and
 * INS_NBR_DEGENERATE when its two nodes are one.  *nbr is allocated
 * (ins_free). */
ins_status ins_planar_adjacency(ins_err *e, const ins_mesh *m, int32_t **nbr);



/* The stream function psi of a planar flow u = (u, v) at the nodes of the
 * quads: dpsi/dy = u, dpsi/dx = -v, so psi_b - psi_a = integral of
 * u dy - v dx along the path from a to b, integrated edge by edge (trapezoid
 * rule) along a breadth-first tree of the quads' edges from a reference node
 * (psi = 0 there): the node of smallest global id of each connected part of
 * the active quads.  Exact for linear velocity fields; path-independent when
 * the discrete flux through every quad's edges adds up to zero (an
 * incompressible flow resolved by the mesh).  act (n_shell bytes, may be
 * NULL) excludes failed quads; nodes of no active quad read NaN.  u: a nodal
 * vector (the z component is ignored).  psi: n_nodes values.  The parts
 * (may be NULL each): part[i] (n_nodes) the part of node i, numbered in the
 * order of their reference nodes' global ids (-1: no active quad), *nparts
 * their count, *ref (allocated, ins_free) the local index of each part's
 * reference node.  Under MPI each rank integrates its own nodes; the
 * constants of the parts are fixed over the ranks by the caller
 * (extracts/derive.c). */
ins_status ins_planar_stream_function(ins_err *e, const ins_mesh *m, const uint8_t *act,
                                      const ins_field *u, double *psi, int32_t *part,
                                      int64_t *nparts, int64_t **ref);

/* Contour lines of a nodal scalar on the quads (marching squares): for each
 * level and each active quad4 whose corner values straddle it, one segment
 * (two in a saddle, where the mean of the four values decides which pair of
 * corners is cut off) between points on its crossed edges, linear in the
 * values along each edge.  A point is shared by the segments of the quads on
 * both sides of its edge; its position is computed from the edge's node of
 * smaller global id, so ranks holding the same edge compute the same bits.
 * Quads with a non-finite value are left out.  f: n_nodes values; act
 * (n_shell bytes, may be NULL); xyz (may be NULL: the mesh's coordinates)
 * gives node positions, e.g. displaced. */
typedef struct ins_contour_pt {
  int64_t a, b;   /* the edge's nodes: p = x_a + t (x_b - x_a) */
  double t;
  int32_t tag;    /* the level's index */
  double p[3];
} ins_contour_pt;
typedef struct ins_contour_seg {
  int64_t v[2];   /* indices into v */
  int block;      /* the quad: block, element within the block */
  int64_t elem;
  int32_t tag;
} ins_contour_seg;
typedef struct ins_contour {
  ins_contour_pt *v;
  int64_t nv, v_cap;
  ins_contour_seg *s;
  int64_t ns, s_cap;
} ins_contour;
ins_status ins_planar_contour(ins_err *e, const ins_mesh *m, const ins_view *f, const double *lev,
                              int nlev, const uint8_t *act,
                              void (*xyz)(void *user, int64_t node, double p[3]), void *user,
                              ins_contour *c);
void ins_contour_free(ins_contour *c);

#endif
