/* extracts/fields.h -- the field registry of a context. */
#ifndef INSITU_FIELDS_H
#define INSITU_FIELDS_H

#include "field.h"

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
