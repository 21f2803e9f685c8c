/* mesh/field.h -- the field registry: named views onto the solver's nodal and element arrays. */
#ifndef INSITU_FIELD_H
#define INSITU_FIELD_H

#include "view.h"

typedef struct ins_field {
  char name[INS_NAME_MAX];
  ins_assoc assoc;
  int ncomp;             /* 1, 3, 6 */
  /* nodal: comp[c] over nodes; element: per block, blk[b*6+c] (absent = NaN) */
  ins_view comp[6];
  ins_view *blk;         /* element fields: n_blocks*6 views */
  ins_nodal_fn fn;       /* callback nodal field */
  void *fn_user;
  double *cache;         /* callback/derived values, n*ncomp, valid for cache_step */
  int64_t cache_cap;
  int64_t cache_step;
  bool derived;          /* computed by derive.c */
  uint8_t overlap_copy;  /* pipeline.c: 0 not decided yet, 1 copied each step, 2 not read */
} ins_field;

/* A resolved field ready to read: value of component c at item i (node index,
 * or element k of block b).  NaN where absent. */
static inline double ins_field_nodal_get(const ins_field *f, int64_t i, int c) {
  return ins_view_get(&f->comp[c], i);
}
static inline double ins_field_elem_get(const ins_field *f, int b, int64_t k, int c) {
  const ins_view *v = &f->blk[b * 6 + c];
  return v->data ? ins_view_get(v, k) : __builtin_nan("");
}


#endif
