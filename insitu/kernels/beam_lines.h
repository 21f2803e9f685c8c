/* kernels/beam_lines.h -- beam2 elements selected as the lines of a polydata. */
#ifndef INSITU_BEAM_LINES_H
#define INSITU_BEAM_LINES_H

#include "polydata.h"
#include "mesh.h"

/* Keep the lines of a surface built by ins_surface_build (one per active
 * beam, beam blocks in order) whose beam has beam_keep[first + k] set (over
 * all beams; NULL drops every line); points left unused are removed and the
 * cell arrays follow. */
ins_status ins_pd_keep_lines(ins_err *e, const ins_mesh *m, const uint8_t *beam_keep,
                             ins_polydata *pd);

#endif
