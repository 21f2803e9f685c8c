/* extracts/threshold.h -- the selection of a threshold extract. */
#ifndef INSITU_THRESHOLD_H
#define INSITU_THRESHOLD_H

#include "field.h"
#include "mesh.h"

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

#endif
