/* extracts/seams.h -- the seams of an extract along partition boundaries (collective). */
#ifndef INSITU_SEAMS_H
#define INSITU_SEAMS_H

#include "extract.h"
#include "seam_set.h"

ins_status ins_seam_build(ins_context ctx, const ins_extract *ex, const ins_field *disp,
                          ins_seam *s);
/* Collective (every rank calls it, also after a local failure `st`, which it
 * returns): the surface edges of `in` that lie on the seam exchange their
 * face normals with the other ranks, so that an edge whose faces are on two
 * ranks is drawn once (by the lowest rank) when it is a feature edge at
 * `angle`, a boundary edge (`boundary`) when no other rank has a face on it,
 * or a non-manifold edge. */
ins_status ins_seam_decide(ins_context ctx, const ins_polydata *in, double angle, bool boundary,
                           ins_seam *s, ins_status st);

#endif
