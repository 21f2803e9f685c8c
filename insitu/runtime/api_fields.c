/* runtime/api_fields.c -- the public field calls (insitu.h): named views onto the
 * solver's nodal and element arrays, registered in the context's field
 * registry (extracts/fields.c).  Each waits for the step in flight first. */
#include "context.h"
#include "fields.h"
#include "pipeline.h"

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

ins_status ins_field_nodal_strided(ins_context ctx, const char *name, ins_field_kind kind,
                                   ins_dtype type, const void *data, int64_t byte_stride) {
  const char *fn = "ins_field_nodal_strided";
  INS_TRY(check_args(ctx, fn, name, kind, type));
  INS_CHECK(&ctx->err, data || ctx->mesh.n_nodes == 0, INS_ERR_ARG, "%s: field '%s': NULL array",
            fn, name);
  int64_t sz = (int64_t)ins_dtype_size(type);
  if (byte_stride == 0) byte_stride = kind * sz;
  INS_CHECK(&ctx->err, byte_stride < 0 || byte_stride >= kind * sz, INS_ERR_ARG,
            "%s: field '%s': byte stride %lld is shorter than the %d values of a node (%lld bytes)",
            fn, name, (long long)byte_stride, (int)kind, (long long)(kind * sz));
  INS_CHECK(&ctx->err, byte_stride % sz == 0 && (uintptr_t)data % (uintptr_t)sz == 0,
            INS_ERR_ARG,
            "%s: field '%s': the array and the byte stride %lld must be multiples of the value "
            "size (%lld bytes)",
            fn, name, (long long)byte_stride, (long long)sz);
  ins_field *f;
  INS_TRY(ins__field_get_or_add(ctx, fn, name, INS_NODAL, kind, false, &f));
  for (int c = 0; c < (int)kind; c++)
    f->comp[c] = (ins_view){data ? (const char *)data + c * sz : NULL, type, byte_stride};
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

