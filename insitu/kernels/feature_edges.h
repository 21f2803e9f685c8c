/* kernels/feature_edges.h -- feature, boundary and non-manifold edges of a polydata. */
#ifndef INSITU_FEATURE_EDGES_H
#define INSITU_FEATURE_EDGES_H

#include "polydata.h"
#include "seam_set.h"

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
