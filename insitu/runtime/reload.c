/*
 * reload.c -- a new config during the run: ins_context_reconfigure() and
 * output.reload (rank 0 watches the config file's modification time).
 *
 * The new text is validated in full first, on every rank, against the live
 * mesh and fields: parsed, its extracts, scenes, queries and triggers read,
 * unknown keys refused, the extracts' fields checked and the new extracts
 * prepared.  Any error (file:line:col) leaves the old config in place.  On
 * success an extract whose definition did not change keeps its state (its
 * series, caches, particle and probe histories, the SEVA and the hex index are
 * the context's and stay); a new extract starts a series; a changed one starts
 * afresh but its .pvd goes on listing the files written before; a removed one
 * has its last files and .pvd complete (the writer is drained first) and is
 * freed.  Scenes are taken over by name (render/scene.c: ins_scenes_adopt):
 * unchanged ones stay, changed ones keep their recorders and files, new ones
 * start, removed ones are closed.  The sections queries:, plots:, triggers:
 * and the output keys other than `every` and `reload` cannot change during a
 * run.
 */
#include "alloc.h"
#include "context.h"
#include "live.h"
#include "pipeline.h"
#include "queries.h"
#include "reload.h"
#include "render.h"
#include "vtk.h"
#include <errno.h>
#include <stdlib.h>
#include <sys/stat.h>

static void mark_used(ins_cfg_node *n) {
  n->used = true;
  for (int i = 0; i < n->n; i++) mark_used(n->child[i]);
}

/* Output keys other than every/reload must be as before. */
static bool output_equal(const ins_cfg_node *a, const ins_cfg_node *b) {
  static const char *const keys[] = {"dir", "compress", "async", "overlap", "max_failures",
                                     "threads", "live", NULL};
  for (int k = 0; keys[k]; k++)
    if (!ins_cfg_node_equal(ins_cfg_peek(a, keys[k]), ins_cfg_peek(b, keys[k]))) return false;
  return true;
}

typedef struct saved {
  ins_cfg cfg;
  ins_extract *extracts;
  int n_extracts;
  struct ins_scenes *scenes;
  struct ins_queries *queries;
  long every;
} saved;

static void free_fresh(ins_context ctx) {
  ins_queries_free(ctx);
  ins_scenes_free(ctx);
  for (int i = 0; i < ctx->n_extracts; i++) ins__extract_free(&ctx->extracts[i]);
  ins_free(ctx->extracts);
  ctx->extracts = NULL;
  ctx->n_extracts = 0;
}

/* Parse and check the new config into ctx (the old parts saved in sv);
 * keep[i] = index of the old extract fresh extract i replaces unchanged (-1). */
static ins_status validate(ins_context ctx, const saved *sv, int **keep_out) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  ins_cfg_node *root = cfg->root;
  ins_cfg_node *out = ins_cfg_get(root, "output");
  ins_cfg_node *old_out = ins_cfg_peek(sv->cfg.root, "output");
  if (!output_equal(old_out, out))
    return ins_cfg_error(e, cfg, out ? out : root,
                         "reload: only output.every and output.reload can change during a run");
  long every = 1;
  if (out) {
    mark_used(out); /* as before (checked) */
    out->used = true;
    INS_TRY(ins_cfg_int(e, cfg, out, "every", 1, 1, 1000000000, &every));
    bool reload = false;
    INS_TRY(ins_cfg_bool(e, cfg, out, "reload", false, &reload));
  }
  static const char *const fixed[] = {"queries", "plots", "triggers", NULL};
  for (int k = 0; fixed[k]; k++)
    if (!ins_cfg_node_equal(ins_cfg_peek(sv->cfg.root, fixed[k]), ins_cfg_peek(root, fixed[k]))) {
      ins_cfg_node *n = ins_cfg_peek(root, fixed[k]);
      return ins_cfg_error(e, cfg, n ? n : root,
                           "reload: the %s: section cannot change during a run", fixed[k]);
    }
  ctx->every = every;
  ins_cfg_node *exs = ins_cfg_get(root, "extracts");
  if (exs) {
    if (exs->kind != INS_CFG_MAP)
      return ins_cfg_error(e, cfg, exs, "expected a map of extract name -> extract");
    ctx->extracts = ins_calloc((size_t)(exs->n > 0 ? exs->n : 1), sizeof *ctx->extracts);
    INS_CHECK(e, ctx->extracts, INS_ERR_NOMEM, "out of memory reading the extracts");
    for (int i = 0; i < exs->n; i++) {
      ctx->n_extracts = i + 1;
      INS_TRY(ins__extract_parse(ctx, &ctx->extracts[i], exs->child[i]));
      if (ctx->extracts[i].every == 0) ctx->extracts[i].every = ctx->every;
    }
  }
  INS_TRY(ins_scenes_parse(ctx, root));
  INS_TRY(ins_queries_parse(ctx, root));
  INS_TRY(ins_cfg_check_unused(e, cfg, root));
  INS_TRY(ins_scenes_reload_check(ctx, sv->scenes));
  /* keep[n_extracts], then the reload's renumberings of the old extracts and
   * scenes (allocated here so that running out of memory refuses the reload
   * on every rank alike) */
  int *keep = ins_calloc((size_t)ctx->n_extracts + (size_t)sv->n_extracts +
                             (size_t)ins_scenes_count(sv->scenes) + 1,
                         sizeof *keep);
  INS_CHECK(e, keep, INS_ERR_NOMEM, "out of memory");
  *keep_out = keep;
  for (int i = 0; i < ctx->n_extracts; i++) {
    keep[i] = -1;
    for (int j = 0; j < sv->n_extracts; j++)
      if (!strcmp(sv->extracts[j].name, ctx->extracts[i].name) &&
          ins_cfg_node_equal(sv->extracts[j].node, ctx->extracts[i].node) &&
          ctx->extracts[i].every == sv->extracts[j].every)
        keep[i] = j;
  }
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_extract *ex = &ctx->extracts[i];
    if (keep[i] >= 0) continue;
    if (ctx->declared_fields || ctx->mesh.committed) INS_TRY(ins__extract_check_fields(ctx, ex));
    if (ctx->mesh.committed && ex->ops->prepare) INS_TRY(ex->ops->prepare(ctx, ex));
  }
  return INS_OK;
}

static void retire_cfg(ins_context ctx, ins_cfg *old) {
  ins_cfg *n = ins_realloc(ctx->old_cfgs, (size_t)(ctx->n_old_cfgs + 1) * sizeof *n);
  if (!n) { /* keep it anyway: nodes may be referenced; leak is better than a dangling pointer */
    return;
  }
  ctx->old_cfgs = n;
  ctx->old_cfgs[ctx->n_old_cfgs++] = *old;
}

static ins_status reconfigure(ins_context ctx, const char *text, const char *name) {
  ins_err *e = &ctx->err;
  ins_cfg ncfg = {0};
  ins_status st = ins_cfg_parse_text(e, text, name, &ncfg);
  st = ins_agree(ctx, st, "reload: parsing the config");
  if (st != INS_OK) return st;
  saved sv = {ctx->cfg, ctx->extracts, ctx->n_extracts, ctx->scenes, ctx->queries, ctx->every};
  ctx->cfg = ncfg;
  ctx->extracts = NULL;
  ctx->n_extracts = 0;
  ctx->scenes = NULL;
  ctx->queries = NULL;
  int *keep = NULL;
  st = ins_agree(ctx, validate(ctx, &sv, &keep), "reload: checking the config");
  if (st != INS_OK) {
    ins_err kept = ctx->err;
    free_fresh(ctx);
    ins_cfg_free(&ctx->cfg);
    ctx->cfg = sv.cfg;
    ctx->extracts = sv.extracts;
    ctx->n_extracts = sv.n_extracts;
    ctx->scenes = sv.scenes;
    ctx->queries = sv.queries;
    ctx->every = sv.every;
    ins_free(keep);
    ctx->err = kept;
    if (ctx->rank == 0)
      fprintf(stderr, "insitu: reload refused, the previous config stays: %s\n", ctx->err.msg);
    return st;
  }
  /* Success.  The writer's pending steps are finished first, so that every
   * series' .pvd is complete before extracts move, change or go. */
  ins_status wst = INS_OK;
  ins_extract *fresh = ctx->extracts;
  int nfresh = ctx->n_extracts;
  if (ctx->writer) {
    ctx->extracts = sv.extracts;
    ctx->n_extracts = sv.n_extracts;
    wst = ins_vtk_async_poll(ctx, true);
    ctx->extracts = fresh;
    ctx->n_extracts = nfresh;
  }
  /* the fresh queries were for checking: the old ones stay (their sections
   * are equal), their extract and scene indices remapped; the fresh scenes
   * take over the old ones (ins_scenes_adopt) */
  ins_queries_free(ctx);
  int *map = keep + nfresh, *scmap = map + sv.n_extracts; /* see validate() */
  for (int j = 0; j < sv.n_extracts; j++) map[j] = -1;
  for (int i = 0; i < nfresh; i++) {
    ins_extract *nx = &fresh[i];
    int j = keep[i];
    int same = -1;
    for (int k = 0; k < sv.n_extracts; k++)
      if (!strcmp(sv.extracts[k].name, nx->name)) same = k;
    if (j >= 0) { /* unchanged: the old one, state and all */
      ins__extract_free(nx);
      *nx = sv.extracts[j];
      memset(&sv.extracts[j], 0, sizeof sv.extracts[j]);
      ins_vtk_async_moved(nx); /* the writer is idle: drained above */
    } else if (same >= 0) { /* changed: new state, the series goes on */
      ins_extract *ox = &sv.extracts[same];
      if (ctx->writer) ins_vtk_async_free(ox);
      ins_free(nx->out_step);
      ins_free(nx->out_time);
      ins_free(nx->out_file);
      nx->n_out = ox->n_out;
      nx->out_cap = ox->out_cap;
      nx->out_step = ox->out_step;
      nx->out_time = ox->out_time;
      nx->out_file = ox->out_file;
      ox->out_step = NULL;
      ox->out_time = NULL;
      ox->out_file = NULL;
      nx->gated = ox->gated;
      nx->pre = ox->pre; /* the triggers are the old ones; the history of the old definition goes */
      ox->pre = NULL;
      ins_prering_clear(nx->pre);
    }
    if (same >= 0) map[same] = i;
  }
  /* removed (and replaced) old extracts */
  for (int j = 0; j < sv.n_extracts; j++) {
    ins_extract *ox = &sv.extracts[j];
    if (!ox->ops) continue; /* moved */
    if (ctx->writer) ins_vtk_async_free(ox);
    ins_prering_free(&ox->pre);
    ins__extract_free(ox);
  }
  ins_free(sv.extracts);
  ctx->queries = sv.queries;
  ins_queries_remap(ctx, map);
  ins_status sst = ins_scenes_adopt(ctx, sv.scenes, map, scmap);
  ins_queries_remap_scenes(ctx, scmap);
  if (wst == INS_OK) wst = sst;
  ins_free(keep);
  retire_cfg(ctx, &sv.cfg); /* kept extracts, scenes and triggers point into it */
  ctx->act_gversion++;
  ctx->stats.reloads++;
  if (ctx->rank == 0) ins_live_set_config(ctx, text); /* what a page's editor starts from */
  if (ctx->rank == 0 && ctx->verbose >= 1)
    fprintf(stderr, "insitu: config reloaded from %s (%d extracts)\n", name, ctx->n_extracts);
  return ins_agree(ctx, wst, "reload: finishing the writes");
}

ins_status ins_context_reconfigure(ins_context ctx, const char *config_text) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx); /* an overlapped step in flight finishes first */
  ctx->err.status = INS_OK;
  ctx->err.msg[0] = 0;
  int ok = config_text != NULL, all = 0;
  if (ins_mpi_allreduce(&ok, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "ins_context_reconfigure: MPI_Allreduce failed");
  if (!all) return INS_CTX_ERR(ctx, INS_ERR_ARG, "ins_context_reconfigure: NULL config text");
  return reconfigure(ctx, config_text, "<reconfigure>");
}

/* Rank 0's text (len bytes; len < 0: none, the other ranks' text is NULL)
 * broadcast and applied as ins_context_reconfigure.  Collective.  *taken: a
 * text was there (whatever became of it). */
static ins_status from_rank0(ins_context ctx, char *text, int64_t len, const char *name,
                             bool *taken) {
  if (ins_mpi_bcast(&len, 1, MPI_INT64_T, 0, ctx->comm) != MPI_SUCCESS) {
    ins_free(text);
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "reload: MPI_Bcast failed");
  }
  if (len < 0) {
    ins_free(text);
    return INS_OK;
  }
  if (ctx->rank != 0) text = ins_malloc((size_t)len + 1);
  int ok = text != NULL, all = 0;
  if (ins_mpi_allreduce(&ok, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS || !all) {
    ins_free(text);
    return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "reload: out of memory for the config text");
  }
  if (ins_mpi_bcast(text, (int)len + 1, MPI_CHAR, 0, ctx->comm) != MPI_SUCCESS) {
    ins_free(text);
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "reload: MPI_Bcast failed");
  }
  *taken = true;
  ins_status st = reconfigure(ctx, text, name);
  ins_free(text);
  return st;
}


/* output.reload: rank 0 looks at the file's modification time; a change is
 * read there and broadcast, then applied as ins_context_reconfigure.  Collective
 * (one broadcast per step while output.reload is on). */
ins_status ins_reload_check(ins_context ctx) {
  if (!ctx->reload || !ctx->config_path) return INS_OK;
  int64_t len = -1; /* -1: unchanged, -2: unreadable */
  char *text = NULL;
  if (ctx->rank == 0) {
    struct stat sb;
    if (stat(ctx->config_path, &sb) == 0) {
      int64_t m = (int64_t)sb.st_mtim.tv_sec * 1000000000 + sb.st_mtim.tv_nsec;
      if (m != ctx->config_mtime) {
        ctx->config_mtime = m;
        FILE *f = fopen(ctx->config_path, "rb");
        len = -2;
        if (f && sb.st_size >= 0 && sb.st_size < (1 << 24)) {
          text = ins_malloc((size_t)sb.st_size + 1);
          if (text && fread(text, 1, (size_t)sb.st_size, f) == (size_t)sb.st_size) {
            text[sb.st_size] = 0;
            len = sb.st_size;
          }
        }
        if (f) fclose(f);
        if (len < 0)
          ins_warn(ctx, "reload: cannot read %s: %s; the config stays", ctx->config_path,
                   strerror(errno));
      }
    }
  }
  bool taken = false;
  return from_rank0(ctx, text, len, ctx->config_path, &taken);
}

/* output.live.edit: a config a page sent (rank 0) goes the same way; the
 * outcome goes back to the pages.  Collective (one broadcast per step). */
ins_status ins_live_edit_check(ins_context ctx, int64_t step) {
  if (!ctx->live_cfg.on || !ctx->live_cfg.edit) return INS_OK;
  char *text = ctx->rank == 0 ? ins_live_take_config(ctx) : NULL;
  int64_t len = text ? (int64_t)strlen(text) : -1;
  bool taken = false;
  ins_status st = from_rank0(ctx, text, len, "<viewer>", &taken);
  if (taken && ctx->rank == 0) {
    char msg[sizeof ctx->err.msg + 64];
    if (st == INS_OK)
      snprintf(msg, sizeof msg, "config taken at step %lld (%d extracts)", (long long)step,
               ctx->n_extracts);
    else
      snprintf(msg, sizeof msg, "%s", ctx->err.msg);
    ins_live_config_result(ctx, step, st == INS_OK, msg);
  }
  return st;
}

void ins_reload_free(ins_context ctx) {
  for (int i = 0; i < ctx->n_old_cfgs; i++) ins_cfg_free(&ctx->old_cfgs[i]);
  ins_free(ctx->old_cfgs);
  ctx->old_cfgs = NULL;
  ctx->n_old_cfgs = 0;
  ins_free(ctx->config_path);
  ctx->config_path = NULL;
  ins_free(ctx->live_cfg.text);
  ctx->live_cfg.text = NULL;
}
