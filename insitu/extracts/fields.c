/* extracts/fields.c -- the field registry of a context: the fields the solver
 * registered (views onto its arrays, or callbacks pulled once per step) and the
 * derived quantities made on request (derive.c), looked up by name. */
#include "alloc.h"
#include "context.h"
#include "derive.h"
#include "fields.h"
#include <math.h>

static ins_field *find(ins_context ctx, const char *name) {
  for (int i = 0; i < ctx->n_fields; i++)
    if (strcmp(ctx->fields[i]->name, name) == 0) return ctx->fields[i];
  return NULL;
}

/* Find or create a registered field; a field keeps its association and shape. */
ins_status ins__field_get_or_add(ins_context ctx, const char *fn, const char *name,
                                 ins_assoc assoc, int ncomp, bool derived, ins_field **out) {
  ins_field *f = find(ctx, name);
  if (f) {
    INS_CHECK(&ctx->err, f->derived == derived, INS_ERR_ARG,
              "%s: '%s' is already the name of a %s field", fn, name,
              f->derived ? "derived" : "registered");
    INS_CHECK(&ctx->err, f->assoc == assoc && f->ncomp == ncomp, INS_ERR_ARG,
              "%s: field '%s' was registered as %s with %d components; it cannot become %s with "
              "%d",
              fn, name, f->assoc == INS_NODAL ? "nodal" : "element", f->ncomp,
              assoc == INS_NODAL ? "nodal" : "element", ncomp);
    *out = f;
    return INS_OK;
  }
  INS_TRY(ins_reserve(&ctx->err, (void **)&ctx->fields, &ctx->fields_cap, ctx->n_fields + 1,
                      sizeof *ctx->fields));
  f = ins_calloc(1, sizeof *f);
  INS_CHECK(&ctx->err, f, INS_ERR_NOMEM, "out of memory registering field '%s'", name);
  snprintf(f->name, sizeof f->name, "%s", name);
  f->assoc = assoc;
  f->ncomp = ncomp;
  f->derived = derived;
  f->cache_step = -1;
  if (assoc == INS_ELEMENT) {
    int nb = ctx->mesh.n_blocks > 0 ? ctx->mesh.n_blocks : 1;
    f->blk = ins_calloc((size_t)nb * 6, sizeof *f->blk);
    if (!f->blk) {
      ins_free(f);
      return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory registering field '%s'", name);
    }
  }
  ctx->fields[ctx->n_fields++] = f;
  *out = f;
  return INS_OK;
}

/* Pull a callback field into its cache once per step. */
static ins_status fill_callback(ins_context ctx, ins_field *f) {
  int64_t n = ctx->mesh.n_nodes;
  if (f->cache_step == ctx->stats.steps) return INS_OK;
  INS_TRY(ins_reserve(&ctx->err, (void **)&f->cache, &f->cache_cap, n * f->ncomp > 0 ? n * f->ncomp : 1,
                      sizeof(double)));
  const int64_t chunk = 4096;
  for (int64_t s = 0; s < n; s += chunk) {
    int64_t c = n - s < chunk ? n - s : chunk;
    if (f->fn(f->fn_user, s, c, f->cache + s * f->ncomp) != 0)
      return INS_CTX_ERR(ctx, INS_ERR_FIELD,
                         "field '%s': the solver's callback failed for nodes %lld..%lld", f->name,
                         (long long)s, (long long)(s + c - 1));
  }
  for (int c = 0; c < f->ncomp; c++)
    f->comp[c] = (ins_view){f->cache + c, INS_FLOAT64, (int64_t)(f->ncomp * sizeof(double))};
  f->cache_step = ctx->stats.steps;
  return INS_OK;
}

ins_field *ins__field_find(ins_context ctx, const char *name) { return find(ctx, name); }

ins_status ins_field_resolve(ins_context ctx, const char *name, ins_field **out) {
  ins_field *f = find(ctx, name);
  if (f && !f->derived) {
    if (f->fn) INS_TRY(fill_callback(ctx, f));
    *out = f;
    return INS_OK;
  }
  return ins_derive(ctx, name, out);
}

bool ins_field_known(ins_context ctx, const char *name) {
  if (ctx->declared_fields) {
    for (const char *const *p = ctx->declared_fields; *p; p++)
      if (strcmp(*p, name) == 0) return true;
  }
  ins_field *f = find(ctx, name);
  if (f && !f->derived) return true;
  return ins_derive_known(ctx, name);
}

void ins__fields_free(ins_context ctx) {
  for (int i = 0; i < ctx->n_fields; i++) {
    ins_free(ctx->fields[i]->blk);
    ins_free(ctx->fields[i]->cache);
    ins_free(ctx->fields[i]);
  }
  ins_free(ctx->fields);
  ctx->fields = NULL;
  ctx->n_fields = 0;
  ctx->fields_cap = 0;
}
