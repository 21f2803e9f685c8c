/* The extract registry and the keys every extract type shares. */
#include "alloc.h"
#include "context.h"
#include "fields.h"
#include "plane_clip.h"

const ins_extract_ops *const ins_extract_types[] = {
    &ins_extract_surface_ops,
    &ins_extract_isosurface_ops,
    &ins_extract_cutplane_ops,
    &ins_extract_threshold_ops,
    &ins_extract_edges_ops,
    &ins_extract_reference_ops,
    &ins_extract_vector_grid_ops,
    &ins_extract_particles_ops,
    &ins_extract_probes_ops,
    NULL,
};

static const ins_extract_ops *find_type(const char *name) {
  for (int i = 0; ins_extract_types[i]; i++)
    if (strcmp(ins_extract_types[i]->type, name) == 0) return ins_extract_types[i];
  return NULL;
}

/* Parse one entry of `extracts:`; the generic keys first, then the type's own. */
ins_status ins__extract_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (node->kind != INS_CFG_MAP)
    return ins_cfg_error(e, cfg, node, "an extract must be a map with at least a 'type' key");
  INS_CHECK(e, strlen(node->key) < INS_NAME_MAX, INS_ERR_CONFIG,
            "%s:%d:%d: extracts.%s: name longer than %d characters", cfg->file, node->key_line,
            node->key_col, node->key, INS_NAME_MAX - 1);
  for (const char *p = node->key; *p; p++)
    if (!((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
          *p == '_' || *p == '-'))
      return INS_ERR(e, INS_ERR_CONFIG,
                     "%s:%d:%d: extracts.%s: an extract name may hold only letters, digits, '_' "
                     "and '-' (it names files)",
                     cfg->file, node->key_line, node->key_col, node->key);
  snprintf(ex->name, sizeof ex->name, "%s", node->key);
  ex->node = node;
  const char *type;
  ins_cfg_node *tn = ins_cfg_get(node, "type");
  if (!tn) return ins_cfg_error(e, cfg, node, "missing key 'type'");
  INS_TRY(ins_cfg_string(e, cfg, node, "type", NULL, &type));
  ex->ops = find_type(type);
  if (!ex->ops) {
    char list[256] = "";
    for (int i = 0; ins_extract_types[i]; i++) {
      strncat(list, i ? ", " : "", sizeof list - strlen(list) - 1);
      strncat(list, ins_extract_types[i]->type, sizeof list - strlen(list) - 1);
    }
    return ins_cfg_error(e, cfg, tn, "unknown extract type '%s' (known: %s)", type, list);
  }
  long every;
  INS_TRY(ins_cfg_int(e, cfg, node, "every", 0, 0, 1000000000, &every));
  ex->every = every;
  ex->fields_node = ins_cfg_get(node, "fields");
  if (ex->fields_node) INS_TRY(ins_cfg_strings(e, cfg, node, "fields", &ex->fields, &ex->nfields));
  INS_TRY(ins_cfg_double(e, cfg, node, "displacement_scale", 1.0, -1e12, 1e12,
                         &ex->displacement_scale));
  INS_TRY(ins_cfg_string(e, cfg, node, "displacement_field", NULL, &ex->displacement_field));
  ins_cfg_node *clip = ins_cfg_get(node, "clip");
  if (clip && ex->ops != &ins_extract_surface_ops) { /* (a surface clips its own) */
    if (ex->ops == &ins_extract_probes_ops)
      return ins_cfg_error(e, cfg, clip, "probes have no geometry to clip");
    if (clip->kind != INS_CFG_MAP)
      return ins_cfg_error(e, cfg, clip, "expected a map with 'point' and 'normal'");
    INS_TRY(ins_cfg_plane(e, cfg, clip, ex->clip_pt, ex->clip_n));
    INS_TRY(ins_cfg_bool(e, cfg, clip, "cap", false, &ex->clip_cap));
    ex->clip = true;
  }
  if (ex->ops->parse) INS_TRY(ex->ops->parse(ctx, ex, node));
  return INS_OK;
}

/* Check the field names of an extract against what the solver provides. */
ins_status ins__extract_check_fields(ins_context ctx, ins_extract *ex) {
  for (int i = 0; i < ex->nfields; i++)
    if (!ins_field_known(ctx, ex->fields[i]))
      return ins_cfg_error(&ctx->err, &ctx->cfg,
                           ex->fields_node->kind == INS_CFG_SEQ ? ex->fields_node->child[i]
                                                                : ex->fields_node,
                           "unknown field '%s' (not registered by the solver and not derivable)",
                           ex->fields[i]);
  if (ex->displacement_field && !ins_field_known(ctx, ex->displacement_field))
    return ins_cfg_error(&ctx->err, &ctx->cfg, ins_cfg_get(ex->node, "displacement_field"),
                         "unknown displacement field '%s'", ex->displacement_field);
  return INS_OK;
}

void ins__extract_free(ins_extract *ex) {
  if (ex->ops && ex->ops->destroy) ex->ops->destroy(ex);
  ex->priv = NULL;
  ins_free(ex->fields);
  ins_free(ex->out_step);
  ins_free(ex->out_time);
  ins_free(ex->out_file);
  ins_pd_free(&ex->pd);
  ins_pd_free(&ex->unclipped);
  memset(ex, 0, sizeof *ex);
}

void ins_extract_node_xyz(ins_context ctx, const ins_extract *ex, const ins_field *disp, int64_t i,
                          double p[3]) {
  ins_node_xyz(&ctx->mesh, i, p);
  if (disp && disp->assoc == INS_NODAL && disp->ncomp == 3) {
    double s = ex ? ex->displacement_scale : 1.0;
    for (int d = 0; d < 3; d++) p[d] += s * ins_field_nodal_get(disp, i, d);
  }
}

/* The context's hex index, shared by its isosurfaces and cut planes: built on
 * first use (at the commit, by their prepare), freed with the context. */
ins_status ins_ctx_hexidx(ins_context ctx, const ins_hexidx **ix) {
  *ix = NULL;
  if (!ctx->hexidx) {
    ins_hexidx *h = ins_calloc(1, sizeof *h);
    INS_CHECK(&ctx->err, h, INS_ERR_NOMEM, "hex index: out of memory");
    ins_status st = ins_hexidx_build(&ctx->err, &ctx->mesh, h);
    if (st != INS_OK) {
      ins_free(h);
      return st;
    }
    ctx->hexidx = h;
  }
  *ix = ctx->hexidx;
  return INS_OK;
}

void ins_ctx_hexidx_free(ins_context ctx) {
  if (!ctx->hexidx) return;
  ins_hexidx_free(ctx->hexidx);
  ins_free(ctx->hexidx);
  ctx->hexidx = NULL;
}

/* A field an extract reads that its config does not name (output.overlap copies
 * the fields the extracts read before the solver goes on; runtime/pipeline.c). */
ins_status ins_extract_need_field(ins_context ctx, const char *name) {
  if (!name) return INS_OK;
  char **nn = ins_realloc(ctx->need_names, (size_t)(ctx->n_need_names + 1) * sizeof *nn);
  INS_CHECK(&ctx->err, nn, INS_ERR_NOMEM, "out of memory");
  ctx->need_names = nn;
  nn[ctx->n_need_names] = ins_strdup(name);
  INS_CHECK(&ctx->err, nn[ctx->n_need_names], INS_ERR_NOMEM, "out of memory");
  ctx->n_need_names++;
  return INS_OK;
}

static void pd_swap(ins_polydata *a, ins_polydata *b) {
  ins_polydata t = *a;
  *a = *b;
  *b = t;
}

/* The run, and the plane clip of its result when the extract has one. */
static ins_status run_clipped(ins_context ctx, ins_extract *ex) {
  if (!ex->clip) return ex->ops->run(ctx, ex);
  pd_swap(&ex->pd, &ex->unclipped); /* the extract builds on its own last result */
  ins_status st = ex->ops->run(ctx, ex);
  pd_swap(&ex->pd, &ex->unclipped);
  if (st == INS_OK) {
    st = ins_pd_clip_plane_cap(&ctx->err, &ex->unclipped, ex->clip_pt, ex->clip_n, ex->clip_cap,
                               &ex->pd);
    ex->pd.hide_verts = ex->unclipped.hide_verts;
  }
  return st;
}

/* The run itself (clipped), on this rank: a failed run leaves no half-filled
 * geometry behind (ex->pd and the run's unclipped result are reset, and the
 * type's on_failure hook drops what else the run had begun to keep). */
static ins_status run_local(ins_context ctx, ins_extract *ex) {
  ins_status st = run_clipped(ctx, ex);
  if (st != INS_OK) {
    ins_pd_reset(&ex->pd);
    if (ex->clip) ins_pd_reset(&ex->unclipped);
    if (ex->ops->on_failure) ex->ops->on_failure(ex);
  }
  return st;
}

ins_status ins_extract_run(ins_context ctx, ins_extract *ex) {
  ins_status st = ex->ops->collective ? run_local(ctx, ex)
                                      : ins_agree(ctx, run_local(ctx, ex), ex->name);
  if (ex->ops->collective) st = ins_agree(ctx, st, ex->name);
  return st;
}

/* ------------------------------------------------------------ failure policy */

#define INS_BACKOFF_MAX 32

bool ins_extract_runs(ins_context ctx, const ins_extract *ex) {
  return !ex->disabled && ex->resume_at <= ctx->stats.steps;
}

void ins_extract_failed(ins_context ctx, ins_extract *ex, bool transient, const char *cause) {
  ex->failures++;
  if (ex->suspended_since < 0 || ex->failures == 1) ex->suspended_since = ctx->stats.steps;
  if (ex->failures < ctx->max_failures) return;
  char note[200];
  if (!transient) {
    ex->disabled = true;
    snprintf(note, sizeof note, " [extract '%s' failed %d times in a row and is switched off]",
             ex->name, ex->failures);
  } else {
    if (ex->backoff < 1) ex->backoff = 1;
    ex->resume_at = ctx->stats.steps + 1 + ex->backoff;
    ex->backoff = ex->backoff * 2 > INS_BACKOFF_MAX ? INS_BACKOFF_MAX : ex->backoff * 2;
    if (ex->said_suspended) return;
    ex->said_suspended = true;
    snprintf(note, sizeof note,
             " [extract '%s' failed %d times in a row: suspended, retried after 1, 2, 4 ... at "
             "most %d steps while it fails; said once]",
             ex->name, ex->failures, INS_BACKOFF_MAX);
  }
  if (cause == ctx->err.msg) { /* the step's own message: the note goes with it */
    size_t n = strlen(ctx->err.msg);
    snprintf(ctx->err.msg + n, sizeof ctx->err.msg - n, "%s", note);
    ins_warn(ctx, "%s", ctx->err.msg);
  } else {
    ins_warn(ctx, "%s%s", cause, note);
  }
}

void ins_extract_succeeded(ins_context ctx, ins_extract *ex) {
  if (ex->said_suspended)
    ins_warn(ctx, "extract '%s' writes again (after %lld steps)", ex->name,
             (long long)(ctx->stats.steps - ex->suspended_since));
  ex->failures = 0;
  ex->backoff = 1;
  ex->resume_at = 0;
  ex->said_suspended = false;
  ex->suspended_since = -1;
}
