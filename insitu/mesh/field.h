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


/* Find a field by name for the current step: registered fields first, then
 * derived quantities (derive.c: "<vec>_magnitude", "<vec>_x|y|z", ...).  The
 * result is valid until the next ins_execute().  INS_ERR_FIELD if unknown. */
ins_status ins_field_resolve(ins_context ctx, const char *name, ins_field **f);
/* True if `name` is known or derivable (used to validate the config). */
bool ins_field_known(ins_context ctx, const char *name);

/* Registry internals (field.c), for derive.c: find or create a field entry. */
ins_status ins__field_get_or_add(ins_context ctx, const char *fn, const char *name,
                                 ins_assoc assoc, int ncomp, bool derived, ins_field **out);
ins_field *ins__field_find(ins_context ctx, const char *name);
void ins__fields_free(ins_context ctx);

#endif
