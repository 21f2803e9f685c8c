#include "config.h"
#include "polydata.h"
/* core/plane_clip.h -- the plane clip of a polydata, and a plane from a config map. */
#ifndef INSITU_PLANE_CLIP_H
#define INSITU_PLANE_CLIP_H


/* A plane from a config map with `point` and `normal` (normal made
 * unit); and the plane clip of a polydata, keeping (x - p).n >= 0 (in != out). */
ins_status ins_cfg_plane(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, double pt[3],
                         double nrm[3]);
ins_status ins_pd_clip_plane(ins_err *e, const ins_polydata *in, const double p[3],
                             const double n[3], ins_polydata *out);
/* The same; with cap, the cut of a closed surface is closed: the edges of the
 * kept polygons that lie on the plane and are shared by no other kept
 * polygon form the rim, and each closed loop of it becomes one polygon
 * (wound to face -n, out of the kept side) taking the cell arrays of a
 * polygon along it, so the result is closed again (every edge shared by two
 * faces).  A rim point where other than two rim edges meet leaves its chain
 * open.  The cell array `cap` (uint8) is 1 on the caps. */
ins_status ins_pd_clip_plane_cap(ins_err *e, const ins_polydata *in, const double p[3],
                                 const double n[3], bool cap, ins_polydata *out);

#endif
