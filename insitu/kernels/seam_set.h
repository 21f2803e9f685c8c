/* kernels/seam_set.h -- a set of mesh edges by the coordinates of their ends (the seams). */
#ifndef INSITU_SEAM_SET_H
#define INSITU_SEAM_SET_H

#include "status.h"
#include <stdbool.h>
#include <stdint.h>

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

void ins_seam_free(ins_seam *s);
bool ins_seam_has(const ins_seam *s, const double *p, const double *q);
/* Index of the seam edge p-q, -1 if it is not on the seam. */
int64_t ins_seam_find(const ins_seam *s, const double *p, const double *q);
/* Build the hash table over s->xyz (s->n edges). */
ins_status ins_seam_index(ins_err *e, ins_seam *s);
/* p, q in lexicographic order into out[6]. */
void ins_seam_order_pair(const double *p, const double *q, double *out);

#endif
