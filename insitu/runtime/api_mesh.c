/* runtime/api_mesh.c -- the public mesh calls (insitu.h): the mesh described as
 * views onto the solver's arrays.  Each waits for the step in flight first
 * (output.overlap).  Validation of the views is mesh/mesh.c's. */
#include "alloc.h"
#include "context.h"
#include "pipeline.h"
#include <math.h>

static ins_status check_ctx(ins_context ctx) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx);
  if (ctx->mesh.committed)
    return INS_CTX_ERR(ctx, INS_ERR_STATE,
                       "the mesh is committed at the first ins_execute(); it cannot change after");
  return INS_OK;
}

static bool is_real(ins_dtype t) { return t == INS_FLOAT32 || t == INS_FLOAT64; }
static bool is_int(ins_dtype t) { return t == INS_INT32 || t == INS_INT64; }

static ins_view view(const void *p, ins_dtype t, int64_t stride) {
  return (ins_view){p, t, stride ? stride : (int64_t)ins_dtype_size(t)};
}

ins_status ins_mesh_set_coords(ins_context ctx, int64_t n, ins_dtype type, const void *xyz) {
  INS_TRY(check_ctx(ctx));
  INS_CHECK(&ctx->err, n >= 0, INS_ERR_ARG, "ins_mesh_set_coords: negative node count %lld",
            (long long)n);
  INS_CHECK(&ctx->err, is_real(type), INS_ERR_ARG,
            "ins_mesh_set_coords: coordinates must be INS_FLOAT32 or INS_FLOAT64");
  INS_CHECK(&ctx->err, xyz || n == 0, INS_ERR_ARG, "ins_mesh_set_coords: NULL array");
  size_t sz = ins_dtype_size(type);
  INS_CHECK(&ctx->err, n <= INT64_MAX / (3 * (int64_t)sz), INS_ERR_ARG,
            "ins_mesh_set_coords: %lld nodes: the byte count of the coordinates (3 x %d bytes "
            "per node) overflows 64 bits",
            (long long)n, (int)sz);
  const char *p = xyz;
  ctx->mesh.n_nodes = n;
  ctx->mesh.x = view(p, type, 3 * (int64_t)sz);
  ctx->mesh.y = view(p ? p + sz : NULL, type, 3 * (int64_t)sz);
  ctx->mesh.z = view(p ? p + 2 * sz : NULL, type, 3 * (int64_t)sz);
  return INS_OK;
}

ins_status ins_mesh_set_coords_strided(ins_context ctx, int64_t n, ins_dtype type, const void *xyz,
                                       int64_t byte_stride) {
  const char *fn = "ins_mesh_set_coords_strided";
  INS_TRY(check_ctx(ctx));
  INS_CHECK(&ctx->err, n >= 0, INS_ERR_ARG, "%s: negative node count %lld", fn, (long long)n);
  INS_CHECK(&ctx->err, is_real(type), INS_ERR_ARG,
            "%s: coordinates must be INS_FLOAT32 or INS_FLOAT64", fn);
  INS_CHECK(&ctx->err, xyz || n == 0, INS_ERR_ARG, "%s: NULL array", fn);
  int64_t sz = (int64_t)ins_dtype_size(type);
  if (byte_stride == 0) byte_stride = 3 * sz;
  INS_CHECK(&ctx->err, byte_stride < 0 || byte_stride >= 3 * sz, INS_ERR_ARG,
            "%s: byte stride %lld is shorter than the 3 coordinates of a node (%lld bytes)", fn,
            (long long)byte_stride, (long long)(3 * sz));
  INS_CHECK(&ctx->err, byte_stride % sz == 0 && (uintptr_t)xyz % (uintptr_t)sz == 0, INS_ERR_ARG,
            "%s: the array and the byte stride %lld must be multiples of the value size (%lld "
            "bytes)",
            fn, (long long)byte_stride, (long long)sz);
  const char *p = xyz;
  ctx->mesh.n_nodes = n;
  ctx->mesh.x = view(p, type, byte_stride);
  ctx->mesh.y = view(p ? p + sz : NULL, type, byte_stride);
  ctx->mesh.z = view(p ? p + 2 * sz : NULL, type, byte_stride);
  return INS_OK;
}

ins_status ins_mesh_set_coords_xyz(ins_context ctx, int64_t n, ins_dtype type, const void *x,
                                   const void *y, const void *z) {
  INS_TRY(check_ctx(ctx));
  INS_CHECK(&ctx->err, n >= 0, INS_ERR_ARG, "ins_mesh_set_coords_xyz: negative node count");
  INS_CHECK(&ctx->err, is_real(type), INS_ERR_ARG,
            "ins_mesh_set_coords_xyz: coordinates must be INS_FLOAT32 or INS_FLOAT64");
  INS_CHECK(&ctx->err, (x && y && z) || n == 0, INS_ERR_ARG, "ins_mesh_set_coords_xyz: NULL array");
  INS_CHECK(&ctx->err, n <= INT64_MAX / (3 * (int64_t)ins_dtype_size(type)), INS_ERR_ARG,
            "ins_mesh_set_coords_xyz: %lld nodes: the byte count of the coordinates overflows "
            "64 bits",
            (long long)n);
  ctx->mesh.n_nodes = n;
  ctx->mesh.x = view(x, type, 0);
  ctx->mesh.y = view(y, type, 0);
  ctx->mesh.z = view(z, type, 0);
  return INS_OK;
}

ins_status ins_mesh_set_global_node_ids(ins_context ctx, ins_dtype type, const void *ids) {
  INS_TRY(check_ctx(ctx));
  INS_CHECK(&ctx->err, is_int(type), INS_ERR_ARG,
            "ins_mesh_set_global_node_ids: ids must be INS_INT32 or INS_INT64");
  ctx->mesh.node_gid = view(ids, type, 0);
  return INS_OK;
}

ins_status ins_mesh_set_coords_static(ins_context ctx, int is_static) {
  INS_TRY(check_ctx(ctx));
  ctx->mesh.coords_static = is_static != 0;
  return INS_OK;
}

static ins_status grow_elem_fields(ins_context ctx, int nb) {
  for (int i = 0; i < ctx->n_fields; i++) {
    ins_field *f = ctx->fields[i];
    if (f->assoc != INS_ELEMENT || f->derived) continue;
    ins_view *b = ins_realloc(f->blk, (size_t)nb * 6 * sizeof *b);
    if (!b) return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory adding a block");
    memset(b + (size_t)(nb - 1) * 6, 0, 6 * sizeof *b);
    f->blk = b;
  }
  return INS_OK;
}

ins_status ins_mesh_add_block(ins_context ctx, int block_id, ins_elem_type type, int64_t n,
                              ins_dtype conn_type, const void *conn, int base, int *block) {
  INS_TRY(check_ctx(ctx));
  ins_err *e = &ctx->err;
  INS_CHECK(e, block, INS_ERR_ARG, "ins_mesh_add_block: NULL block handle pointer");
  INS_CHECK(e, type == INS_HEX8 || type == INS_QUAD4 || type == INS_BEAM2, INS_ERR_ARG,
            "ins_mesh_add_block %d: unknown element type %d", block_id, (int)type);
  INS_CHECK(e, n >= 0, INS_ERR_ARG, "ins_mesh_add_block %d: negative element count", block_id);
  INS_CHECK(e, is_int(conn_type), INS_ERR_ARG,
            "ins_mesh_add_block %d: connectivity must be INS_INT32 or INS_INT64", block_id);
  INS_CHECK(e, base == 0 || base == 1, INS_ERR_ARG,
            "ins_mesh_add_block %d: base must be 0 or 1, got %d", block_id, base);
  INS_CHECK(e, conn || n == 0, INS_ERR_ARG, "ins_mesh_add_block %d: NULL connectivity", block_id);
  {
    const int64_t npe = type == INS_HEX8 ? 8 : type == INS_QUAD4 ? 4 : 2;
    INS_CHECK(e, n <= INT64_MAX / (npe * 8), INS_ERR_ARG,
              "ins_mesh_add_block %d: %lld elements: the byte count of the connectivity (%d "
              "nodes of 8 bytes per element) overflows 64 bits",
              block_id, (long long)n, (int)npe);
  }
  for (int i = 0; i < ctx->mesh.n_blocks; i++)
    INS_CHECK(e, ctx->mesh.blocks[i].id != block_id, INS_ERR_ARG,
              "ins_mesh_add_block: block id %d added twice", block_id);
  int nb = ctx->mesh.n_blocks + 1;
  ins_block *b = ins_realloc(ctx->mesh.blocks, (size_t)nb * sizeof *b);
  INS_CHECK(e, b, INS_ERR_NOMEM, "out of memory adding block %d", block_id);
  ctx->mesh.blocks = b;
  void **ac = ins_realloc(ctx->act_copy, (size_t)nb * sizeof *ac);
  INS_CHECK(e, ac, INS_ERR_NOMEM, "out of memory adding block %d", block_id);
  ctx->act_copy = ac;
  ac[nb - 1] = NULL;
  INS_TRY(grow_elem_fields(ctx, nb));
  ins_block *nbk = &b[nb - 1];
  memset(nbk, 0, sizeof *nbk);
  nbk->id = block_id;
  nbk->type = type;
  nbk->npe = type == INS_HEX8 ? 8 : type == INS_QUAD4 ? 4 : 2;
  nbk->n = n;
  nbk->conn = view(conn, conn_type, 0);
  nbk->base = base;
  nbk->material = block_id;
  ctx->mesh.n_blocks = nb;
  *block = nb - 1;
  return INS_OK;
}

static ins_status get_block(ins_context ctx, int block, const char *fn, ins_block **b) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx);
  /* the activity vector may be re-pointed after the commit (same length) */
  INS_CHECK(&ctx->err, !ctx->mesh.committed || strcmp(fn, "ins_block_set_activity") == 0,
            INS_ERR_STATE,
            "%s: the mesh is committed at the first ins_execute(); it cannot change after", fn);
  INS_CHECK(&ctx->err, block >= 0 && block < ctx->mesh.n_blocks, INS_ERR_ARG,
            "%s: no block with handle %d (%d blocks)", fn, block, ctx->mesh.n_blocks);
  *b = &ctx->mesh.blocks[block];
  return INS_OK;
}

ins_status ins_block_set_material(ins_context ctx, int block, int material) {
  ins_block *b = NULL;
  INS_TRY(get_block(ctx, block, "ins_block_set_material", &b));
  b->material = material;
  b->mat.data = NULL;
  return INS_OK;
}

ins_status ins_block_set_materials(ins_context ctx, int block, ins_dtype type, const void *mat) {
  ins_block *b = NULL;
  INS_TRY(get_block(ctx, block, "ins_block_set_materials", &b));
  INS_CHECK(&ctx->err, is_int(type), INS_ERR_ARG,
            "ins_block_set_materials: materials must be INS_INT32 or INS_INT64");
  b->mat = view(mat, type, 0);
  return INS_OK;
}

ins_status ins_block_set_global_elem_ids(ins_context ctx, int block, ins_dtype type,
                                         const void *ids) {
  ins_block *b = NULL;
  INS_TRY(check_ctx(ctx));
  INS_TRY(get_block(ctx, block, "ins_block_set_global_elem_ids", &b));
  INS_CHECK(&ctx->err, is_int(type), INS_ERR_ARG,
            "ins_block_set_global_elem_ids: ids must be INS_INT32 or INS_INT64");
  b->gid = view(ids, type, 0);
  return INS_OK;
}

ins_status ins_block_set_activity(ins_context ctx, int block, ins_dtype type, const void *act) {
  ins_block *b = NULL;
  INS_TRY(get_block(ctx, block, "ins_block_set_activity", &b));
  INS_CHECK(&ctx->err, type != INS_FLOAT32, INS_ERR_ARG,
            "ins_block_set_activity: activity must be INS_UINT8, INS_INT32, INS_INT64 or INS_FLOAT64");
  INS_CHECK(&ctx->err, act || b->n == 0, INS_ERR_ARG, "ins_block_set_activity: NULL array");
  if (ctx->mesh.committed && b->act.type != type && b->act.data) {
    return INS_CTX_ERR(ctx, INS_ERR_STATE,
                       "ins_block_set_activity: the activity type of block %d cannot change after "
                       "the first step",
                       b->id);
  }
  if (ctx->mesh.committed && !b->act.data)
    return INS_CTX_ERR(ctx, INS_ERR_STATE,
                       "ins_block_set_activity: block %d had no activity vector at the first step; "
                       "give it before the first ins_execute()",
                       b->id);
  b->act = view(act, type, 0);
  return INS_OK;
}

ins_status ins_mesh_add_side_set(ins_context ctx, const char *name, int block, int64_t n,
                                 const int64_t *pairs) {
  ins_block *b = NULL;
  INS_TRY(check_ctx(ctx));
  INS_TRY(get_block(ctx, block, "ins_mesh_add_side_set", &b));
  INS_CHECK(&ctx->err, name && name[0] && strlen(name) < INS_NAME_MAX, INS_ERR_ARG,
            "ins_mesh_add_side_set: name must be 1..%d characters", INS_NAME_MAX - 1);
  INS_CHECK(&ctx->err, n >= 0 && (pairs || n == 0), INS_ERR_ARG,
            "ins_mesh_add_side_set %s: bad count or NULL pairs", name);
  INS_CHECK(&ctx->err, b->type == INS_HEX8, INS_ERR_ARG,
            "ins_mesh_add_side_set %s: side sets are defined on hex blocks", name);
  for (int64_t i = 0; i < n; i++)
    INS_CHECK(&ctx->err, pairs[2 * i] >= 0 && pairs[2 * i] < b->n && pairs[2 * i + 1] >= 0 &&
                             pairs[2 * i + 1] < 6,
              INS_ERR_ARG, "ins_mesh_add_side_set %s: entry %lld (element %lld, face %lld) is out of range",
              name, (long long)i, (long long)pairs[2 * i], (long long)pairs[2 * i + 1]);
  int ns = ctx->mesh.n_side_sets + 1;
  ins_side_set *s = ins_realloc(ctx->mesh.side_sets, (size_t)ns * sizeof *s);
  INS_CHECK(&ctx->err, s, INS_ERR_NOMEM, "out of memory adding side set %s", name);
  ctx->mesh.side_sets = s;
  ins_side_set *d = &s[ns - 1];
  snprintf(d->name, sizeof d->name, "%s", name);
  d->block = block;
  d->n = n;
  d->pairs = pairs;
  ctx->mesh.n_side_sets = ns;
  return INS_OK;
}

