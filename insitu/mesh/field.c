/* Field registry: named views onto the solver's nodal and element arrays. */
#include "alloc.h"
#include "derive.h"
#include "context.h"
#include "pipeline.h"
#include <math.h>

static ins_field *find(ins_context ctx, const char *name) {
  for (int i = 0; i < ctx->n_fields; i++)
    if (strcmp(ctx->fields[i]->name, name) == 0) return ctx->fields[i];
  return NULL;
}

static ins_status check_args(ins_context ctx, const char *fn, const char *name, int kind,
                             ins_dtype type) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx); /* public entry: the step in flight finishes first */
  INS_CHECK(&ctx->err, name && name[0], INS_ERR_ARG, "%s: empty field name", fn);
  INS_CHECK(&ctx->err, strlen(name) < INS_NAME_MAX, INS_ERR_ARG,
            "%s: field name '%.40s...' is longer than %d characters", fn, name, INS_NAME_MAX - 1);
  INS_CHECK(&ctx->err, kind == INS_SCALAR || kind == INS_VECTOR || kind == INS_SYMTENSOR,
            INS_ERR_ARG, "%s: field '%s': kind must be INS_SCALAR, INS_VECTOR or INS_SYMTENSOR",
            fn, name);
  INS_CHECK(&ctx->err, type == INS_FLOAT32 || type == INS_FLOAT64, INS_ERR_ARG,
            "%s: field '%s': values must be INS_FLOAT32 or INS_FLOAT64", fn, name);
  return INS_OK;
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

ins_status ins_field_nodal(ins_context ctx, const char *name, ins_field_kind kind, ins_dtype type,
                           const void *data) {
  INS_TRY(check_args(ctx, "ins_field_nodal", name, kind, type));
  INS_CHECK(&ctx->err, data || ctx->mesh.n_nodes == 0, INS_ERR_ARG,
            "ins_field_nodal: field '%s': NULL array", name);
  ins_field *f;
  INS_TRY(ins__field_get_or_add(ctx, "ins_field_nodal", name, INS_NODAL, kind, false, &f));
  size_t sz = ins_dtype_size(type);
  for (int c = 0; c < (int)kind; c++)
    f->comp[c] = (ins_view){data ? (const char *)data + c * sz : NULL, type, (int64_t)(kind * sz)};
  f->fn = NULL;
  return INS_OK;
}

ins_status ins_field_nodal_components(ins_context ctx, const char *name, ins_field_kind kind,
                                      ins_dtype type, const void *const *components) {
  INS_TRY(check_args(ctx, "ins_field_nodal_components", name, kind, type));
  INS_CHECK(&ctx->err, components, INS_ERR_ARG,
            "ins_field_nodal_components: field '%s': NULL component list", name);
  for (int c = 0; c < (int)kind; c++)
    INS_CHECK(&ctx->err, components[c] || ctx->mesh.n_nodes == 0, INS_ERR_ARG,
              "ins_field_nodal_components: field '%s': component %d is NULL", name, c);
  ins_field *f;
  INS_TRY(ins__field_get_or_add(ctx, "ins_field_nodal_components", name, INS_NODAL, kind, false,
                                &f));
  for (int c = 0; c < (int)kind; c++)
    f->comp[c] = (ins_view){components[c], type, (int64_t)ins_dtype_size(type)};
  f->fn = NULL;
  return INS_OK;
}

ins_status ins_field_element(ins_context ctx, const char *name, int block, ins_field_kind kind,
                             ins_dtype type, const void *data) {
  INS_TRY(check_args(ctx, "ins_field_element", name, kind, type));
  INS_CHECK(&ctx->err, block >= 0 && block < ctx->mesh.n_blocks, INS_ERR_ARG,
            "ins_field_element: field '%s': no block with handle %d", name, block);
  INS_CHECK(&ctx->err, data || ctx->mesh.blocks[block].n == 0, INS_ERR_ARG,
            "ins_field_element: field '%s': NULL array", name);
  ins_field *f;
  INS_TRY(ins__field_get_or_add(ctx, "ins_field_element", name, INS_ELEMENT, kind, false, &f));
  size_t sz = ins_dtype_size(type);
  static const char dummy = 0;
  for (int c = 0; c < (int)kind; c++)
    f->blk[block * 6 + c] =
        (ins_view){data ? (const char *)data + c * sz : &dummy, type, (int64_t)(kind * sz)};
  return INS_OK;
}

ins_status ins_field_nodal_callback(ins_context ctx, const char *name, ins_field_kind kind,
                                    ins_nodal_fn fn, void *user) {
  INS_TRY(check_args(ctx, "ins_field_nodal_callback", name, kind, INS_FLOAT64));
  INS_CHECK(&ctx->err, fn, INS_ERR_ARG, "ins_field_nodal_callback: field '%s': NULL callback",
            name);
  ins_field *f;
  INS_TRY(ins__field_get_or_add(ctx, "ins_field_nodal_callback", name, INS_NODAL, kind, false,
                                &f));
  f->fn = fn;
  f->fn_user = user;
  f->cache_step = -1;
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
