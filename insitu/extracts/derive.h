/* mesh/derive.h -- derived quantities (magnitudes, components, gradients, vorticity ...). */
#ifndef INSITU_DERIVE_H
#define INSITU_DERIVE_H

#include "field.h"

/* Derived fields (derive.c): compute `name` for the current step, or return
 * INS_ERR_FIELD naming it when it is not derivable. */
ins_status ins_derive(ins_context ctx, const char *name, ins_field **f);
bool ins_derive_known(ins_context ctx, const char *name);
/* Collective: before the extracts of an output step, compute every gradient
 * quantity the config names (vorticity, helicity, Q-criterion, divergence)
 * with the element sums at partition nodes added over the ranks, so those
 * equal the 1-rank values, and every stream function it names (planar
 * meshes) as one field over the ranks -- the stream functions also when
 * only a scene is due (scenes_due, the same on every rank); later lookups in
 * the step use the result. */
void ins_derive_prepare(ins_context ctx, bool scenes_due);
/* Collective: the stream functions the config names, over the ranks, for
 * the state installed now (an in-between frame's, render/tween.c). */
void ins_derive_prepare_stream(ins_context ctx);


/* Nodal gradient sums: L (9 per node, volume-weighted element gradients) and
 * w (the weights) += the other ranks' sums at shared nodes.  For any module
 * that averages element gradients at nodes (e.g. isosurface normals from a
 * field gradient).  Collective, as ins_shared_exchange (local: the caller's
 * status; L and w untouched unless INS_OK). */
ins_status ins_shared_node_gradient_sum(ins_context ctx, ins_status local, double *L, double *w);

#endif
