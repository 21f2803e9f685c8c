/* The context: creation from the config, mesh commit, and the per-step
 * schedule.  Every collective phase ends in ins_agree() so that a failure on
 * one rank becomes the same status on all ranks, and no rank is left waiting
 * in a collective that another rank skipped. */
#include "alloc.h"
#include "clock.h"
#include "context.h"
#include "pool.h"
#include "derive.h"
#include "fields.h"
#include "planar.h"
#include "probes.h"
#include "worker.h"
#include "vtk.h"
#include "render.h"
#include "pipeline.h"
#include "queries.h"
#include "reload.h"
#include "live.h"
#include <sys/stat.h>
#include "render.h" /* scene hooks: ins_scenes_parse/execute/finish/free */
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <unistd.h>

long ins__match_allocs[2];

/* FNV-1a over the parsed config: kinds, keys and values in order, leaving
 * out output.dir (the effective directory is hashed instead: ins_options may
 * override it) and output.threads (a per-node choice). */
static uint64_t fnv(uint64_t h, const void *p, size_t n) {
  const unsigned char *c = p;
  for (size_t i = 0; i < n; i++) h = (h ^ c[i]) * 1099511628211ull;
  return h;
}

static uint64_t cfg_hash(uint64_t h, const ins_cfg_node *n, int depth) {
  int k = (int)n->kind;
  h = fnv(h, &k, sizeof k);
  if (n->key) h = fnv(h, n->key, strlen(n->key) + 1);
  if (n->value) h = fnv(h, n->value, strlen(n->value) + 1);
  h = fnv(h, &n->n, sizeof n->n);
  for (int i = 0; i < n->n; i++) {
    const ins_cfg_node *c = n->child[i];
    if (depth == 1 && n->key && strcmp(n->key, "output") == 0 && c->key &&
        (strcmp(c->key, "dir") == 0 || strcmp(c->key, "threads") == 0))
      continue;
    h = cfg_hash(h, c, depth + 1);
  }
  return h;
}

/* Every rank must run the same extracts and scenes, or the collective ones
 * wait for each other for ever: the ranks compare a hash of the parsed
 * config (collective; after a creation that succeeded everywhere). */
static ins_status agree_config(ins_context ctx) {
  uint64_t h = ctx->have_cfg && ctx->cfg.root ? cfg_hash(14695981039346656037ull, ctx->cfg.root, 0)
                                              : 0;
  h = fnv(h, ctx->out_dir, strlen(ctx->out_dir) + 1);
  if (ctx->size == 1) return INS_OK;
  uint64_t *all = ins_malloc((size_t)ctx->size * sizeof *all);
  bool every = false;
  INS_TRY(ins_comm_all(ctx->comm, &ctx->err, all != NULL, &every, "comparing the configs"));
  if (!every) {
    ins_free(all);
    return INS_CTX_ERR(ctx, all ? INS_ERR_REMOTE : INS_ERR_NOMEM,
                       "context creation: out of memory comparing the configs of the ranks");
  }
  if (ins_mpi_allgather(&h, 1, MPI_UINT64_T, all, 1, MPI_UINT64_T, ctx->comm) != MPI_SUCCESS) {
    ins_free(all);
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "context creation: MPI_Allgather of the config hashes failed");
  }
  int other = -1;
  for (int r = 1; r < ctx->size && other < 0; r++)
    if (all[r] != all[0]) other = r;
  ins_free(all);
  if (other < 0) return INS_OK;
  return INS_CTX_ERR(ctx, INS_ERR_CONFIG,
                     "the config differs between ranks (rank 0 and rank %d were given different "
                     "extracts, scenes or output settings, e.g. another file or output "
                     "directory): every rank must be given the same config",
                     other);
}

/* ------------------------------------------------------------- config */

static ins_status parse_config(ins_context ctx, const ins_options *o) {
  ins_err *e = &ctx->err;
  if (o->config_path)
    INS_TRY(ins_cfg_parse_file(e, o->config_path, &ctx->cfg));
  else if (o->config_text)
    INS_TRY(ins_cfg_parse_text(e, o->config_text, "<config>", &ctx->cfg));
  else
    INS_TRY(ins_cfg_parse_text(e, "{}", "<no config>", &ctx->cfg));
  ctx->have_cfg = true;
  const ins_cfg *cfg = &ctx->cfg;
  ins_cfg_node *root = cfg->root;
  ins_cfg_node *out = ins_cfg_get(root, "output");
  const char *dir = "insitu_out";
  long every = 1, maxf = 3, threads = 0;
  bool compress = true, async = false, overlap = false, release = true, fsync = true, reload = false;
  bool keep_heap = true;
  if (out) {
    if (out->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, out, "expected a map");
    INS_TRY(ins_cfg_string(e, cfg, out, "dir", dir, &dir));
    INS_TRY(ins_cfg_int(e, cfg, out, "every", 1, 1, 1000000000, &every));
    INS_TRY(ins_cfg_bool(e, cfg, out, "compress", true, &compress));
    INS_TRY(ins_cfg_bool(e, cfg, out, "async", false, &async));
    INS_TRY(ins_cfg_bool(e, cfg, out, "overlap", false, &overlap));
    INS_TRY(ins_cfg_int(e, cfg, out, "max_failures", 3, 1, 1000000, &maxf));
    INS_TRY(ins_cfg_int(e, cfg, out, "threads", 0, 0, 1024, &threads));
    INS_TRY(ins_cfg_bool(e, cfg, out, "release_threads", true, &release));
    INS_TRY(ins_cfg_bool(e, cfg, out, "fsync", true, &fsync));
    INS_TRY(ins_cfg_bool(e, cfg, out, "keep_heap", true, &keep_heap));
    INS_TRY(ins_cfg_bool(e, cfg, out, "reload", false, &reload));
  }
  INS_TRY(ins_live_parse(ctx, cfg, out)); /* output/live.c: output.live */
  if (ctx->live_cfg.edit && ctx->rank == 0 && o->config_text) { /* what a page's editor starts from */
    ctx->live_cfg.text = ins_strdup(o->config_text);
    INS_CHECK(e, ctx->live_cfg.text, INS_ERR_NOMEM, "out of memory");
  }
  if (reload && !o->config_path)
    return ins_cfg_error(e, cfg, ins_cfg_get(out, "reload"),
                         "output.reload needs a config file (the config was given as text)");
  ctx->reload = reload;
  if (o->config_path) {
    ctx->config_path = ins_strdup(o->config_path);
    INS_CHECK(e, ctx->config_path, INS_ERR_NOMEM, "out of memory");
    struct stat sb;
    if (reload && stat(o->config_path, &sb) == 0)
      ctx->config_mtime = (int64_t)sb.st_mtim.tv_sec * 1000000000 + sb.st_mtim.tv_nsec;
  }
  if (o->output_dir) dir = o->output_dir;
  if (!(strlen(dir) > 0 && strlen(dir) < sizeof ctx->out_dir - 80)) {
    ins_cfg_node *dn = !o->output_dir && out ? ins_cfg_get(out, "dir") : NULL;
    if (dn)
      return ins_cfg_error(e, cfg, dn, "the directory name must be 1..%d characters",
                           (int)sizeof ctx->out_dir - 81);
    return INS_ERR(e, INS_ERR_CONFIG, "output.dir: the directory name must be 1..%d characters",
                   (int)sizeof ctx->out_dir - 81);
  }
  snprintf(ctx->out_dir, sizeof ctx->out_dir, "%s", dir);
  ctx->every = every;
  ctx->compress = compress;
  ctx->overlap = overlap;
  ctx->async = async || overlap; /* the output thread hands its files to the writer */
  ctx->max_failures = (int)maxf;
  ctx->release_threads = release;
  ctx->keep_heap = keep_heap;
  ctx->fsync = fsync;
  ctx->threads = o->threads > 0 ? o->threads : (int)threads;
  if (ctx->threads <= 0) {
    /* cores of this node shared by the ranks on it */
    int on_node = ins_comm_ranks_on_node(ctx->comm);
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    ctx->threads = cores > on_node ? (int)(cores / on_node) : 1;
  }
  ins_threads_set(ctx->threads);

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
      ctx->extracts[i].backoff = 1;
      ctx->extracts[i].suspended_since = -1;
    }
  }
  INS_TRY(ins_scenes_parse(ctx, root)); /* scene.c: after the extracts it names */
  INS_TRY(ins_queries_parse(ctx, root)); /* queries.c, triggers.c: after extracts and scenes */
  INS_TRY(ins_cfg_check_unused(e, cfg, root));
  if (ctx->declared_fields)
    for (int i = 0; i < ctx->n_extracts; i++)
      INS_TRY(ins__extract_check_fields(ctx, &ctx->extracts[i]));
  return INS_OK;
}

ins_status ins_context_create(MPI_Comm comm, const char *config_path, ins_context *ctx) {
  ins_options o = {0};
  o.config_path = config_path;
  o.verbose = 1;
  return ins_context_create_ext(comm, &o, ctx);
}

static ins_status copy_declared(ins_context ctx, const char *const *names) {
  int n = 0;
  while (names[n]) n++;
  const char **d = ins_calloc((size_t)n + 1, sizeof *d);
  INS_CHECK(&ctx->err, d, INS_ERR_NOMEM, "out of memory copying the field list");
  ctx->declared_fields = d;
  for (int i = 0; i < n; i++) {
    d[i] = ins_strdup(names[i]);
    INS_CHECK(&ctx->err, d[i], INS_ERR_NOMEM, "out of memory copying the field list");
  }
  return INS_OK;
}

/* A context that only carries a message (no communicator): creation refused
 * before MPI could be used.  NULL when even that cannot be allocated. */
static ins_context refused(ins_status st, const char *msg) {
  ins_context ctx = ins_calloc(1, sizeof *ctx);
  if (!ctx) return NULL;
  ctx->comm = MPI_COMM_NULL;
  INS_CTX_ERR(ctx, st, "%s", msg);
  return ctx;
}

ins_status ins_context_create_ext(MPI_Comm comm, const ins_options *opts, ins_context *out) {
  if (!out) return INS_ERR_ARG;
  *out = NULL;
  ins_options o = {0};
  if (opts) o = *opts;
  if (o.allocator) ins_alloc_set(o.allocator);
  /* Nothing touches MPI before these checks: an MPI call before MPI_Init,
   * after MPI_Finalize or on MPI_COMM_NULL (with the caller's communicator's
   * error handler, usually MPI_ERRORS_ARE_FATAL) would end the process. */
  if (!ins_mpi_usable()) {
    *out = refused(INS_ERR_STATE,
                   "ins_context_create: MPI is not initialised or already finalised (call it "
                   "between MPI_Init and MPI_Finalize)");
    return INS_ERR_STATE;
  }
  if (comm == MPI_COMM_NULL) {
    *out = refused(INS_ERR_ARG, "ins_context_create: the communicator is MPI_COMM_NULL");
    return INS_ERR_ARG;
  }
  MPI_Comm dup;
  if (ins_comm_dup(comm, &dup) != MPI_SUCCESS) return INS_ERR_MPI;
  ins_context ctx = ins_calloc(1, sizeof *ctx);
  if (!ins_comm_agree_flag(dup, ctx != NULL)) {
    ins_free(ctx);
    ins_comm_free(&dup);
    return INS_ERR_NOMEM;
  }
  ctx->comm = dup;
  ins_pool_hold(); /* the kernels' helper threads, started on first use */
  ctx->pool_held = true;
  ins_comm_rank_size(dup, &ctx->rank, &ctx->size);
  ctx->verbose = o.verbose;
  ctx->max_failures = 3;
  ctx->fsync = true;
  ctx->release_threads = true;
  ctx->keep_heap = true;
  ctx->every = 1;
  *out = ctx;
  ins_status st = INS_OK;
  if (o.fields) st = copy_declared(ctx, o.fields);
  if (st == INS_OK) st = parse_config(ctx, &o);
  if (st == INS_OK && ctx->overlap) st = ins_pipeline_create(ctx);
  /* the writer thread (output.async): encodes and writes finished geometry,
   * frames and index files; no MPI on it; 16 jobs or 512 MiB of queued
   * geometry at most */
  static const ins_worker_opts writer_opts = {
      .what = "asynchronous writer", .key = "output.async", .max_jobs = 16,
      .max_bytes = (int64_t)512 << 20};
  if (st == INS_OK && ctx->async) st = ins_worker_create(&ctx->err, &writer_opts, &ctx->writer);
  INS_TRY(ins_agree(ctx, st, "context creation"));
  INS_TRY(ins_agree(ctx, agree_config(ctx), "context creation"));
  return ins_live_start(ctx); /* output.live, rank 0: a server that cannot start is a warning */
}

/* ------------------------------------------------------------- commit */

static void free_seva(ins_context ctx) {
  ins_seva_state_free(&ctx->st);
  ins_seva_free(&ctx->seva);
  ins_free(ctx->seam_fp);
  ctx->seam_fp = NULL;
  ins_seva_free(&ctx->planar_seva);
  ctx->seam_nfp = 0;
  ctx->seam_fp_gen = 0;
  ctx->seva_built = false;
}

static ins_status copy_activity(ins_context ctx) {
  ins_mesh *m = &ctx->mesh;
  for (int b = 0; b < m->n_blocks; b++) {
    ins_block *bk = &m->blocks[b];
    ins_free(ctx->act_copy[b]);
    ctx->act_copy[b] = NULL;
    if (!bk->act.data || bk->n == 0) continue;
    size_t bytes = (size_t)bk->n * ins_dtype_size(bk->act.type);
    ctx->act_copy[b] = ins_malloc(bytes);
    INS_CHECK(&ctx->err, ctx->act_copy[b], INS_ERR_NOMEM,
              "out of memory copying the activity of block %d", bk->id);
    memcpy(ctx->act_copy[b], bk->act.data, bytes);
  }
  return INS_OK;
}

static void fill_state_activity(ins_context ctx) {
  ins_mesh *m = &ctx->mesh;
  for (int b = 0; b < m->n_blocks; b++) {
    ins_block *bk = &m->blocks[b];
    uint8_t *dst = bk->type == INS_HEX8 ? ctx->st.act : bk->type == INS_QUAD4 ? ctx->st.shell_act : NULL;
    if (!dst) continue;
    if (!bk->act.data) {
      memset(dst + bk->first, 1, (size_t)bk->n);
      continue;
    }
    for (int64_t k = 0; k < bk->n; k++) dst[bk->first + k] = (uint8_t)ins_block_active(bk, k);
  }
}

static ins_status commit_local_mesh(ins_context ctx) {
  ins_mesh *m = &ctx->mesh;
  m->n_hex = m->n_shell = m->n_beam = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    ins_block *bk = &m->blocks[b];
    int64_t *cnt = bk->type == INS_HEX8 ? &m->n_hex : bk->type == INS_QUAD4 ? &m->n_shell : &m->n_beam;
    bk->first = *cnt;
    *cnt += bk->n;
  }
  INS_CHECK(&ctx->err, m->n_hex < INT32_MAX / 6, INS_ERR_MESH,
            "mesh: %lld hexes on one rank; at most %d are supported per rank (split the mesh over "
            "more ranks)",
            (long long)m->n_hex, INT32_MAX / 6);
  INS_TRY(ins_mesh_validate(&ctx->err, m, &ctx->n_inverted));
  return ins_mesh_conn_snapshot(&ctx->err, m);
}

/* The same block id must have the same element type on every rank (faces are
 * matched, and extracts select, by block): the ranks' (id, type) pairs are
 * gathered and compared.  Collective; every rank reaches the same verdict. */
static ins_status agree_blocks(ins_context ctx) {
  if (ctx->size == 1) return INS_OK;
  const ins_mesh *m = &ctx->mesh;
  int nb = m->n_blocks, *counts = ins_malloc((size_t)ctx->size * 2 * sizeof(int));
  bool every = false;
  INS_TRY(ins_comm_all(ctx->comm, &ctx->err, counts != NULL, &every, "comparing the blocks"));
  if (!every) {
    ins_free(counts);
    return INS_CTX_ERR(ctx, counts ? INS_ERR_REMOTE : INS_ERR_NOMEM,
                       "mesh: out of memory comparing the blocks of the ranks");
  }
  int *displs = counts + ctx->size, *mine = NULL, *all = NULL;
  ins_status st = INS_OK;
  if (ins_mpi_allgather(&nb, 1, MPI_INT, counts, 1, MPI_INT, ctx->comm) != MPI_SUCCESS) {
    st = INS_CTX_ERR(ctx, INS_ERR_MPI, "mesh: MPI_Allgather of the block counts failed");
    goto done;
  }
  long total = 0;
  for (int r = 0; r < ctx->size; r++) {
    displs[r] = (int)(2 * total);
    total += counts[r];
    counts[r] *= 2;
  }
  mine = ins_malloc((size_t)(2 * nb + 1) * sizeof(int));
  all = ins_malloc((size_t)(2 * total + 1) * sizeof(int));
  st = ins_comm_all(ctx->comm, &ctx->err, mine && all, &every, "comparing the blocks");
  if (st == INS_OK && !every)
    st = INS_CTX_ERR(ctx, mine && all ? INS_ERR_REMOTE : INS_ERR_NOMEM,
                     "mesh: out of memory comparing the blocks of the ranks");
  if (st != INS_OK) goto done;
  for (int b = 0; b < nb; b++) mine[2 * b] = m->blocks[b].id, mine[2 * b + 1] = (int)m->blocks[b].type;
  if (ins_mpi_allgatherv(mine, 2 * nb, MPI_INT, all, counts, displs, MPI_INT, ctx->comm) !=
      MPI_SUCCESS) {
    st = INS_CTX_ERR(ctx, INS_ERR_MPI, "mesh: MPI_Allgatherv of the blocks failed");
    goto done;
  }
  static const char *const tname[] = {"hex8", "quad4", "beam2"};
  for (int r = 0, at = 0; r < ctx->size && st == INS_OK; at += counts[r], r++)
    for (int i = 0; i < counts[r] && st == INS_OK; i += 2)
      for (int q = 0, at2 = 0; q < r && st == INS_OK; at2 += counts[q], q++)
        for (int j = 0; j < counts[q]; j += 2)
          if (all[at2 + j] == all[at + i] && all[at2 + j + 1] != all[at + i + 1]) {
            int t1 = all[at2 + j + 1], t2 = all[at + i + 1];
            st = INS_CTX_ERR(ctx, INS_ERR_MESH,
                             "mesh: block %d is %s on rank %d but %s on rank %d (a block id "
                             "must name the same block, of one element type, on every rank)",
                             all[at + i], t1 >= 0 && t1 < 3 ? tname[t1] : "?", q,
                             t2 >= 0 && t2 < 3 ? tname[t2] : "?", r);
            break;
          }
done:
  ins_free(mine);
  ins_free(all);
  ins_free(counts);
  return st;
}

static ins_status default_elem_ids(ins_context ctx) {
  ins_mesh *m = &ctx->mesh;
  long long local = 0, before = 0;
  for (int b = 0; b < m->n_blocks; b++) local += m->blocks[b].n;
  if (ins_mpi_exscan(&local, &before, 1, MPI_LONG_LONG, MPI_SUM, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Exscan of element counts failed");
  if (ctx->rank == 0) before = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    m->blocks[b].gid_offset = before;
    before += m->blocks[b].n;
  }
  return INS_OK;
}

static int64_t raw_bytes(ins_context ctx) {
  const ins_mesh *m = &ctx->mesh;
  int64_t b = m->n_nodes * 3 * (int64_t)ins_dtype_size(m->x.type);
  for (int i = 0; i < ctx->n_fields; i++) {
    const ins_field *f = ctx->fields[i];
    if (f->derived) continue;
    if (f->assoc == INS_NODAL)
      b += m->n_nodes * f->ncomp * (int64_t)(f->fn ? 8 : ins_dtype_size(f->comp[0].type));
    else
      for (int k = 0; k < m->n_blocks; k++)
        if (f->blk[k * 6].data)
          b += m->blocks[k].n * f->ncomp * (int64_t)ins_dtype_size(f->blk[k * 6].type);
  }
  for (int k = 0; k < m->n_blocks; k++)
    if (m->blocks[k].act.data) b += m->blocks[k].n * (int64_t)ins_dtype_size(m->blocks[k].act.type);
  return b;
}

static ins_status commit(ins_context ctx) {
  double t0 = ins_now();
  free_seva(ctx);
  INS_TRY(ins_agree(ctx, commit_local_mesh(ctx), "mesh validation"));
  INS_TRY(agree_blocks(ctx)); /* the same verdict on every rank */
  INS_TRY(ins_agree(ctx, default_elem_ids(ctx), "element numbering"));
  INS_TRY(ins_agree(ctx, ins_seva_build(&ctx->err, &ctx->mesh, &ctx->seva), "SEVA build"));
  {
    double pv[INS_PLANAR_NSTATS];
    ins_planar_local(&ctx->mesh, pv);
    if (ctx->size > 1 &&
        ins_mpi_allreduce(MPI_IN_PLACE, pv, INS_PLANAR_NSTATS, MPI_DOUBLE, MPI_MAX, ctx->comm) !=
            MPI_SUCCESS)
      INS_TRY(ins_agree(ctx, INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed detecting a planar mesh"),
                        "planar mesh detection"));
    ins_planar_decide(&ctx->mesh, pv);
  }
  INS_TRY(ins_agree(ctx,
                    ctx->mesh.planar ? ins_planar_adjacency(&ctx->err, &ctx->mesh,
                                                            &ctx->planar_seva.nbr)
                                     : INS_OK,
                    "planar mesh adjacency"));
  ctx->seva_built = true;
  ctx->seva_gen++;
  ins__match_allocs[0] = ins__alloc_count();
  ins_status mst = ins_seva_match_remote(INS_PART(ctx));
  if (ctx->mesh.planar) { /* every rank: planar is agreed with the blocks */
    ctx->planar_seva.n_hex = ctx->mesh.n_shell;
    mst = ins_agree(ctx, mst, "partition face matching");
    if (mst == INS_OK)
      mst = ins_seva_match_planar(&(ins_part){ctx->comm, ctx->rank, ctx->size, &ctx->err,
                                              &ctx->planar_seva, &ctx->mesh});
  }
  ins__match_allocs[1] = ins__alloc_count();
  INS_TRY(ins_agree(ctx, mst, "partition face matching"));
  ins_status st = ins_seva_state_alloc(&ctx->err, &ctx->seva, &ctx->st);
  if (st == INS_OK) st = copy_activity(ctx);
  INS_TRY(ins_agree(ctx, st, "activity"));
  fill_state_activity(ctx);
  INS_TRY(ins_agree(ctx,
                    ins_seva_exchange_remote(INS_PART(ctx), ctx->st.act, ctx->st.shell_act,
                                             ctx->st.remote_act),
                    "partition activity exchange"));
  ins_seva_state_full(&ctx->seva, &ctx->st);
  ctx->act_version++;
  ctx->act_gversion++;
  st = INS_OK;
  for (int i = 0; i < ctx->n_extracts && st == INS_OK; i++) {
    ins_extract *ex = &ctx->extracts[i];
    st = ins__extract_check_fields(ctx, ex);
    if (st == INS_OK && ex->ops->prepare) st = ex->ops->prepare(ctx, ex);
  }
  if (st == INS_OK) st = ins_queries_prepare(ctx);
  INS_TRY(ins_agree(ctx, st, "extract setup"));
  if (ctx->n_inverted > 0)
    ins_warn(ctx,
             "%lld hex elements on rank 0 are inverted or have zero volume (negative Jacobian "
             "at the centre); their faces are drawn as given",
             (long long)ctx->n_inverted);
  if (ctx->seva.n_dup_faces > 0)
    ins_warn(ctx, "%lld faces on rank 0 are shared by more than two hexes (duplicate elements?)",
             (long long)ctx->seva.n_dup_faces);
  ctx->stats.raw_state_bytes = raw_bytes(ctx);
  ctx->mesh.committed = true;
  ctx->stats.seconds_setup += ins_now() - t0;
  return INS_OK;
}

/* ------------------------------------------------------------- activity */

/* Compare the solver's activity vectors with what the library last saw, in
 * chunks (memcmp is fast when little changed); collect the changed elements. */
static ins_status detect_changes(ins_context ctx, int64_t *nh, int64_t *ns) {
  ins_mesh *m = &ctx->mesh;
  *nh = *ns = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    ins_block *bk = &m->blocks[b];
    if (!bk->act.data || bk->type == INS_BEAM2 || bk->n == 0) continue;
    size_t es = ins_dtype_size(bk->act.type);
    const char *cur = bk->act.data;
    char *old = ctx->act_copy[b];
    const int64_t chunk = 512;
    for (int64_t s = 0; s < bk->n; s += chunk) {
      int64_t c = bk->n - s < chunk ? bk->n - s : chunk;
      if (memcmp(cur + s * es, old + s * es, (size_t)c * es) == 0) continue;
      /* A dirty chunk is compared 8 bytes at a time (element sizes 1, 2, 4
       * and 8 never straddle a word), so that only the elements of words that
       * differ are looked at one by one. */
      const size_t nbytes = (size_t)c * es;
      const char *pc = cur + s * es, *po = old + s * es;
      const int hexes = bk->type == INS_HEX8;
      uint8_t *dst = (hexes ? ctx->st.act : ctx->st.shell_act) + bk->first;
      /* room for every element of the chunk, so none is reserved one by one */
      int64_t *list;
      int64_t *cnt = hexes ? nh : ns;
      if (hexes) {
        INS_TRY(ins_reserve(&ctx->err, (void **)&ctx->changed_hex, &ctx->changed_hex_cap, *nh + c,
                            sizeof(int64_t)));
        list = ctx->changed_hex;
      } else {
        INS_TRY(ins_reserve(&ctx->err, (void **)&ctx->changed_shell, &ctx->changed_shell_cap,
                            *ns + c, sizeof(int64_t)));
        list = ctx->changed_shell;
      }
      const int bytes = es == 1 && bk->act.type == INS_UINT8;
      for (size_t off = 0; off < nbytes; off += 8) {
        const size_t len = nbytes - off < 8 ? nbytes - off : 8;
        uint64_t wa = 0, wb = 0;
        memcpy(&wa, pc + off, len);
        memcpy(&wb, po + off, len);
        if (wa == wb) continue;
        if (bytes) {
          /* uint8 activity: the differing bytes of the word, lowest first */
          for (uint64_t d = wa ^ wb; d;) {
            const int byte = __builtin_ctzll(d) >> 3;
            d &= ~((uint64_t)0xff << (8 * byte));
            const int64_t k = s + (int64_t)off + byte;
            const uint8_t a = (uint8_t)(pc[off + (size_t)byte] != 0);
            if (dst[k] == a) continue;
            dst[k] = a;
            list[(*cnt)++] = bk->first + k;
          }
          continue;
        }
        const int64_t k0 = s + (int64_t)(off / es), k1 = s + (int64_t)((off + len) / es);
        for (int64_t k = k0; k < k1; k++) {
          if (memcmp(cur + k * es, old + k * es, es) == 0) continue;
          uint8_t a = (uint8_t)ins_block_active(bk, k);
          if (dst[k] == a) continue;
          dst[k] = a;
          list[(*cnt)++] = bk->first + k;
        }
      }
      memcpy(old + s * es, cur + s * es, (size_t)c * es);
    }
  }
  return INS_OK;
}

static ins_status update_remote(ins_context ctx) {
  int64_t n = ins_seva_n_remote_act(&ctx->seva);
  /* Agreed before the exchange: a rank that cannot take part must not leave
   * its peers waiting for it. */
  INS_TRY(ins_agree(ctx,
                    ins_reserve(&ctx->err, (void **)&ctx->remote_tmp, &ctx->remote_tmp_cap,
                                n > 0 ? n : 1, 1),
                    "partition activity"));
  INS_TRY(ins_seva_exchange_remote(INS_PART(ctx), ctx->st.act, ctx->st.shell_act, ctx->remote_tmp));
  int64_t nc = 0;
  for (int64_t k = 0; k < n; k++)
    if (ctx->remote_tmp[k] != ctx->st.remote_act[k]) {
      INS_TRY(ins_reserve(&ctx->err, (void **)&ctx->changed_remote, &ctx->changed_remote_cap,
                          nc + 1, sizeof(int64_t)));
      ctx->changed_remote[nc++] = k;
      ctx->st.remote_act[k] = ctx->remote_tmp[k];
    }
  if (nc) {
    ins_seva_state_update_remote(&ctx->seva, &ctx->st, ctx->changed_remote, nc);
    ctx->act_version++;
  }
  return INS_OK;
}

/* After an activity update that failed part-way (out of memory), the copies,
 * the state and the partners' activity may disagree: rebuild them from the
 * solver's vectors as the commit does.  Collective. */
static ins_status resync_activity(ins_context ctx) {
  ins_mesh *m = &ctx->mesh;
  for (int b = 0; b < m->n_blocks; b++)
    if (ctx->act_copy[b])
      memcpy(ctx->act_copy[b], m->blocks[b].act.data,
             (size_t)m->blocks[b].n * ins_dtype_size(m->blocks[b].act.type));
  fill_state_activity(ctx);
  INS_TRY(ins_agree(ctx,
                    ins_seva_exchange_remote(INS_PART(ctx), ctx->st.act, ctx->st.shell_act,
                                             ctx->st.remote_act),
                    "partition activity exchange"));
  ins_seva_state_full(&ctx->seva, &ctx->st);
  ctx->act_version++;
  return INS_OK;
}

static ins_status activity_phase(ins_context ctx) {
  double t0 = ins_now();
  int64_t nh = 0, ns = 0;
  ins_status st = detect_changes(ctx, &nh, &ns);
  if (nh || ns) ctx->act_version++; /* also after a partial failure: caches must not trust it */
  if (st == INS_OK && (nh || ns))
    ins_seva_state_update(&ctx->seva, &ctx->st, ctx->changed_hex, nh, ctx->changed_shell, ns);
  /* One reduction tells every rank whether all went well, whether any rank's
   * hexes changed (then partition faces may have opened or closed) and
   * whether an earlier failure left the state to be rebuilt. */
  int v[4] = {st == INS_OK ? 0 : 1, nh > 0, ctx->activity_resync, ns > 0}, all[4] = {0, 0, 0, 0};
  if (ins_mpi_allreduce(v, all, 4, MPI_INT, MPI_MAX, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed in the activity update");
  if (all[0] || all[1] || all[2] || all[3]) ctx->act_gversion++;
  if (all[0]) {
    ctx->activity_resync = true;
    return ins_agree(ctx, st, "activity update");
  }
  if (all[2]) {
    INS_TRY(resync_activity(ctx));
    ctx->activity_resync = false;
  } else if ((all[1] || all[3]) && ctx->size > 1) { /* hexes, or shells on other ranks' faces */
    st = ins_agree(ctx, update_remote(ctx), "partition activity");
    if (st != INS_OK) {
      ctx->activity_resync = true;
      return st;
    }
  }
  ctx->stats.seconds_activity += ins_now() - t0;
  return INS_OK;
}

/* ------------------------------------------------------------- execute */

static ins_status run_extract(ins_context ctx, ins_extract *ex) {
  double t0 = ins_now();
  int64_t b0 = ctx->stats.bytes_written;
  ex->unchanged = false;
  ex->write_now = false;
  ins_status st = ins_extract_run(ctx, ex);
  double t1 = ins_now();
  if (st == INS_OK && (ex->ops->writes_vtk || ex->write_now)) st = ins_vtk_write_step(ctx, ex);
  double t2 = ins_now();
  if (ex->t_compute == 0) ex->t_compute1 = t1 - t0;
  ex->t_compute += t1 - t0;
  ex->t_write += t2 - t1;
  ex->seconds += t2 - t0;
  ex->bytes += ctx->stats.bytes_written - b0;
  ex->cells = ins_pd_ncells(&ex->pd);
  /* Failures in a row count: a disk that was full for a while does not switch
   * an extract off for the rest of the run once it works again (extract.h). */
  if (st == INS_OK && !(ctx->writer && ex->ops->writes_vtk))
    ins_extract_succeeded(ctx, ex); /* async: at the poll */
  if (st != INS_OK) {
    ins_status why = st == INS_ERR_REMOTE ? ins_comm_agreed_status() : st; /* as on every rank */
    ins_extract_failed(ctx, ex, why == INS_ERR_IO || why == INS_ERR_NOMEM, ctx->err.msg);
  }
  return st;
}

static bool step_due(ins_context ctx);
/* Extracts switched by triggers: those whose window is open and whose
 * cadence names the step are written; outside their windows, those with a
 * pre-trigger history are computed and kept in memory; a snapshot writes an
 * extract once whatever its cadence.  The same choices on every rank. */
static ins_status gated_extracts(ins_context ctx, bool *wrote) {
  ins_status result = INS_OK;
  ins_err first = {0};
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_extract *ex = &ctx->extracts[i];
    bool snap = ex->snap;
    ex->snap = false;
    if (!ins_extract_runs(ctx, ex) || ex->ran) continue;
    bool due = ex->every > 0 && ctx->step % ex->every == 0;
    ins_status st;
    if ((ex->gated && ex->gate_open && due) || snap) {
      st = run_extract(ctx, ex);
      ex->ran = true;
      if (st == INS_OK) *wrote = true;
    } else if (ex->gated && ex->pre && due) {
      st = ins_extract_run(ctx, ex); /* kept in memory, not written */
      if (st == INS_OK) st = ins_prering_push(ctx, ex);
    } else {
      continue;
    }
    if (st != INS_OK && result == INS_OK) {
      result = st;
      first = ctx->err;
    }
  }
  if (result != INS_OK) ctx->err = first;
  return result;
}

/* The step after the commit: activity, extracts, scenes.  Runs on the
 * caller's thread, or on the output thread with output.overlap. */
static ins_status step_work(ins_context ctx) {
  double t0 = ins_now();
  ins_status result = activity_phase(ctx);
  if (result != INS_OK) return result;
  /* derive.c: gradients at partition nodes and stream functions, collective */
  ins_derive_prepare(ctx, ins_scenes_due(ctx));
  bool wrote = false;
  ins_err first = {0};
  if (ctx->writer) { /* writes of earlier steps that finished (or failed) meanwhile */
    result = ins_vtk_async_poll(ctx, false);
    if (result != INS_OK) first = ctx->err;
  }
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_extract *ex = &ctx->extracts[i];
    ex->ran = false;
    if (!ins_extract_runs(ctx, ex) || ex->every <= 0 || ctx->step % ex->every != 0 || ex->gated)
      continue;
    ins_status st = run_extract(ctx, ex);
    ex->ran = true;
    if (st == INS_OK) wrote = true;
    if (st != INS_OK && result == INS_OK) {
      result = st;
      first = ctx->err;
    }
  }
  if (ctx->queries) { /* queries.c, triggers.c: after the extracts they read (probes) */
    ins_status st = ins_queries_evaluate(ctx);
    if (st == INS_OK) st = ins_triggers_evaluate(ctx);
    if (st != INS_OK && result == INS_OK) {
      result = st;
      first = ctx->err;
    }
    st = gated_extracts(ctx, &wrote);
    if (st != INS_OK && result == INS_OK) {
      result = st;
      first = ctx->err;
    }
  }
  if (result != INS_OK) ctx->err = first;
  {
    ins_status sst = ins_scenes_execute(ctx); /* scene.c: frames, collective */
    if (sst != INS_OK && result == INS_OK) result = sst;
    else if (sst != INS_OK) ctx->err = first;
  }
  if (wrote) ctx->stats.output_steps++;
  if (ctx->pipe) ctx->stats.seconds_background += ins_now() - t0;
  return result;
}

/* The step on whichever thread runs it.  When it ran the library's parallel
 * work (anything due, or an activity change), that thread's OpenMP team is
 * ended afterwards, so that no worker of it spins or holds a core until the
 * next such step.  A step with nothing due and no activity change leaves the
 * team alone (on the caller's thread it may be the solver's own). */
static ins_status step_body(ins_context ctx) {
  const uint64_t gv = ctx->act_gversion;
  const bool due = step_due(ctx);
  ins_status result = step_work(ctx);
  ins_live_publish(ctx); /* output.live (rank 0): the files completed by this step, to the viewers */
  if (ctx->release_threads && ctx->threads > 1 && (due || ctx->act_gversion != gv))
    ins_threads_release();
  return result;
}

/* Is anything to be done at this step?  The same answer on every rank (the
 * cadences are the config's, and extracts are switched off by agreement). */
static bool step_due(ins_context ctx) {
  for (int i = 0; i < ctx->n_extracts; i++) {
    const ins_extract *ex = &ctx->extracts[i];
    if (ins_extract_runs(ctx, ex) && ex->every > 0 && ctx->step % ex->every == 0) return true;
  }
  return ins_queries_active(ctx) || ins_scenes_due(ctx);
}

/* Could anything be due at `step`?  From the cadences alone (they do not
 * change after the setup; an extract switched off still counts), so it can
 * be asked while an overlapped step runs. */
static bool step_maybe_due(ins_context ctx, int64_t step) {
  for (int i = 0; i < ctx->n_extracts; i++) {
    const ins_extract *ex = &ctx->extracts[i];
    if (ex->every > 0 && step % ex->every == 0) return true;
  }
  return ins_queries_active(ctx) || ins_scenes_due_at(ctx, step);
}

/* Before anything else of a step: the ranks agree on the step number and
 * on finite times (one reduction), on whether any rank described a mesh
 * (before the commit), and after the commit that the connectivity is the
 * committed one and the coordinates are finite (at steps with something due:
 * only those read them).  Collective; refused on every rank. */
static ins_status agree_step(ins_context ctx, int64_t step, double time) {
  ins_mesh *m = &ctx->mesh;
  ins_status mst = INS_OK;
  if (m->committed && step_maybe_due(ctx, step)) {
    mst = ins_mesh_check_conn(&ctx->err, m);
    if (mst == INS_OK && !m->coords_static) mst = ins_mesh_check_coords(&ctx->err, m);
  }
  int64_t v[5] = {step, -step, !isfinite(time), m->n_blocks > 0 || m->x.data != NULL,
                  mst != INS_OK},
          all[5];
  if (ins_mpi_allreduce(v, all, 5, MPI_INT64_T, MPI_MAX, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "ins_execute: MPI_Allreduce of the step number failed");
  if (all[4]) return ins_agree(ctx, mst, "mesh check");
  if (all[0] != -all[1])
    return INS_CTX_ERR(ctx, INS_ERR_ARG,
                       "ins_execute: the ranks passed different step numbers (from %lld to %lld; "
                       "this rank %lld): every rank must pass the same step; the step is refused",
                       (long long)-all[1], (long long)all[0], (long long)step);
  if (all[2])
    return INS_CTX_ERR(ctx, INS_ERR_ARG,
                       "ins_execute: step %lld: the time is NaN or infinite on %s; the step is "
                       "refused",
                       (long long)step, v[2] ? "this rank" : "another rank");
  if (!m->committed && !all[3])
    return INS_CTX_ERR(ctx, INS_ERR_STATE,
                       "ins_execute: no mesh was described on any rank (ins_mesh_set_coords, "
                       "ins_mesh_add_block before the first step)");
  if (ctx->have_last_step && step == ctx->last_step && !ctx->warned_repeat) {
    ctx->warned_repeat = true;
    ins_warn(ctx,
             "ins_execute: step %lld repeated (the previous call passed it too): its files "
             "replace the earlier ones (said once)",
             (long long)step);
  } else if (ctx->have_last_step && step < ctx->last_step && !ctx->warned_back) {
    ctx->warned_back = true;
    ins_warn(ctx,
             "ins_execute: step %lld is earlier than the previous step %lld (a restart?): the "
             "series lists the steps in order, later files of a step replace earlier ones (said "
             "once)",
             (long long)step, (long long)ctx->last_step);
  }
  ctx->have_last_step = true;
  ctx->last_step = step;
  return INS_OK;
}

ins_status ins_execute(ins_context ctx, int64_t step, double time) {
  if (!ctx) return INS_ERR_ARG;
  if (ctx->comm == MPI_COMM_NULL || !ins_mpi_usable())
    return INS_CTX_ERR(ctx, INS_ERR_STATE, "ins_execute: %s",
                       ctx->comm == MPI_COMM_NULL ? "the context was not created"
                                                  : "MPI is finalised (or not initialised)");
  double t0 = ins_now();
  /* output.overlap: a step with nothing due does not wait for the step in
   * flight (pipeline.h); any other waits for it first */
  if (ctx->pipe && !ctx->reload && !step_maybe_due(ctx, step) &&
      ins_pipeline_defer(ctx, step, time)) {
    ctx->stats.seconds_total += ins_now() - t0;
    return INS_OK;
  }
  ins_pipeline_enter(ctx);
  ctx->err.status = INS_OK;
  ctx->err.msg[0] = 0;
  /* A step with work to do runs on the library's helper threads (core/pool.h):
   * end the caller's OpenMP team first, whose idle workers would otherwise spin
   * on the cores the step needs (output.release_threads; the team is ended
   * after such a step anyway).  Not with output.overlap: the caller goes back
   * to the solver at once. */
  if (ctx->release_threads && ctx->threads > 1 && !ctx->pipe && ctx->mesh.committed &&
      step_maybe_due(ctx, step))
    ins_threads_release();
  INS_TRY(agree_step(ctx, step, time));
  if (ctx->reload && ins_reload_check(ctx) != INS_OK) { /* reload.c: the old config stays */
    ctx->err.status = INS_OK;
    ctx->err.msg[0] = 0;
  }
  if (ctx->live_cfg.edit && ins_live_edit_check(ctx, step) != INS_OK) { /* a page's config: the same */
    ctx->err.status = INS_OK;
    ctx->err.msg[0] = 0;
  }
  ctx->stats.steps++;
  ctx->step = step;
  ctx->time = time;
  ctx->step_dt = ctx->stats.steps > 1 ? time - ctx->last_call_time : -1.0;
  ctx->last_call_time = time;
  ins_status result = INS_OK;
  if (!ctx->mesh.committed) {
    result = commit(ctx);
    if (ctx->release_threads && ctx->threads > 1) ins_threads_release(); /* as in step_body */
    if (result != INS_OK) {
      ctx->stats.seconds_total += ins_now() - t0;
      return result;
    }
  }
  if (ctx->pipe)
    result = ins_pipeline_step(ctx, step_due(ctx), step_body);
  else
    result = step_body(ctx);
  ctx->stats.seconds_total += ins_now() - t0;
  return result;
}

/* ------------------------------------------------------------- misc */

const char *ins_last_error(ins_context ctx) {
  if (!ctx) return "no context";
  const char *m = ins_pipeline_shown_error(ctx); /* output.overlap: the last ins_execute's */
  return m ? m : ctx->err.msg;
}

/* Bytes the writer thread wrote for extract ex so far (waits for it first, so
 * the figures are complete; local, no MPI). */
static int64_t async_bytes(ins_context ctx, const ins_extract *ex) {
  if (!ctx->writer) return 0;
  ins_worker_drain(ctx->writer);
  ins_worker_lock(ctx->writer);
  int64_t b = ex->bytes_async;
  ins_worker_unlock(ctx->writer);
  return b;
}

ins_status ins_get_stats(ins_context ctx, ins_stats *s) {
  if (!ctx || !s) return INS_ERR_ARG;
  ins_pipeline_enter(ctx);
  *s = ctx->stats;
  s->n_extracts = ctx->n_extracts;
  for (int i = 0; i < ctx->n_extracts; i++) s->bytes_written += async_bytes(ctx, &ctx->extracts[i]);
  s->bytes_written += ins_scenes_async_bytes(ctx);
  ins_live_stats(ctx, s);
  return INS_OK;
}

ins_status ins_get_extract_stats(ins_context ctx, int i, const char **name, double *seconds,
                                 int64_t *bytes, int64_t *cells) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx);
  INS_CHECK(&ctx->err, i >= 0 && i < ctx->n_extracts, INS_ERR_ARG,
            "ins_get_extract_stats: no extract %d (%d configured)", i, ctx->n_extracts);
  const ins_extract *ex = &ctx->extracts[i];
  if (name) *name = ex->name;
  if (seconds) *seconds = ex->seconds;
  if (bytes) *bytes = ex->bytes + async_bytes(ctx, ex);
  if (cells) *cells = ex->cells;
  return INS_OK;
}

/* The first failure of destroy keeps its message (later stages may write
 * ctx->err again). */
static void keep_first(ins_context ctx, ins_status *result, ins_status st, char *msg, size_t len) {
  if (st == INS_OK || *result != INS_OK) return;
  *result = st;
  snprintf(msg, len, "%s", ctx->err.msg);
}

static ins_status destroy(ins_context *pctx, char *first, size_t flen) {
  ins_context ctx = *pctx;
  ins_status result = INS_OK;
  /* MPI finalised (or never usable for this context): local clean-up only,
   * no collective, the communicator is not freed. */
  const bool mpi = ctx->comm != MPI_COMM_NULL && ins_mpi_usable();
  if (!mpi && ctx->comm != MPI_COMM_NULL) {
    INS_CTX_ERR(ctx, INS_ERR_STATE,
                "ins_context_destroy: MPI was finalised before the context was destroyed: the "
                "outputs were not finished (steps still queued, the .pvd of output.async and "
                "the probes' _frequency.csv may be missing); memory is freed");
    keep_first(ctx, &result, INS_ERR_STATE, first, flen);
  }
  if (mpi) keep_first(ctx, &result, ins_pipeline_finish(ctx), first, flen); /* output.overlap */
  ins_pipeline_destroy(ctx);
  if (ctx->writer && mpi) /* the last steps: wait for them, list them, report their errors */
    keep_first(ctx, &result, ins_vtk_async_poll(ctx, true), first, flen);
  ins_worker_destroy(&ctx->writer);
  ins_live_stop(ctx); /* output.live: the viewers are closed */
  if (ctx->verbose >= 2 && ctx->rank == 0)
    for (int i = 0; i < ctx->n_extracts; i++) {
      const ins_extract *ex = &ctx->extracts[i];
      int64_t n = ex->n_written + ex->n_reused;
      if (n == 0) continue;
      fprintf(stderr,
              "insitu: extract '%s': %lld outputs (%lld reusing earlier files), per output %.4f s "
              "compute (first %.4f s, later ones %.4f s), %.4f s write%s; per file written %.4f s "
              "encode+compress, %.4f s file output%s\n",
              ex->name, (long long)n, (long long)ex->n_reused, ex->t_compute / (double)n,
              ex->t_compute1, n > 1 ? (ex->t_compute - ex->t_compute1) / (double)(n - 1) : 0.0,
              ex->t_write / (double)n, ctx->async ? " (hand-off to the writer thread)" : "",
              ex->n_written ? ex->t_encode / (double)ex->n_written : 0.0,
              ex->n_written ? ex->t_io / (double)ex->n_written : 0.0,
              ctx->async ? " (on the writer thread)" : "");
    }
  keep_first(ctx, &result, ins_scenes_finish(ctx), first, flen); /* close recorders (rank 0) */
  for (int i = 0; i < ctx->n_extracts; i++) /* probes: the _frequency.csv (rank 0) */
    keep_first(ctx, &result, ins_probe_report(ctx, &ctx->extracts[i]), first, flen);
  keep_first(ctx, &result, ins_queries_finish(ctx), first, flen); /* queries.c: the plots (rank 0) */
  /* Collective: every rank returns the same status (a recorder that failed to
   * close on rank 0 is every rank's failure). */
  if (mpi) {
    if (result != INS_OK) snprintf(ctx->err.msg, sizeof ctx->err.msg, "%s", first);
    ins_status ag = ins_agree(ctx, result, "context destruction");
    keep_first(ctx, &result, ag, first, flen);
  }
  ins_scenes_free(ctx);
  ins_queries_free(ctx);
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_vtk_async_free(&ctx->extracts[i]);
    ins__extract_free(&ctx->extracts[i]);
  }
  ins_free(ctx->extracts);
  ins_ctx_hexidx_free(ctx);
  free_seva(ctx);
  ins__fields_free(ctx);
  for (int b = 0; b < ctx->mesh.n_blocks; b++) ins_free(ctx->act_copy[b]);
  ins_free(ctx->act_copy);
  ins_mesh_conn_free(&ctx->mesh);
  ins_free(ctx->mesh.blocks);
  ins_free(ctx->mesh.side_sets);
  ins_free(ctx->changed_hex);
  ins_free(ctx->changed_shell);
  ins_free(ctx->changed_remote);
  ins_free(ctx->remote_tmp);
  if (ctx->declared_fields) {
    for (int i = 0; ctx->declared_fields[i]; i++) ins_free((void *)ctx->declared_fields[i]);
    ins_free(ctx->declared_fields);
  }
  for (int i = 0; i < ctx->n_need_names; i++) ins_free(ctx->need_names[i]);
  ins_free(ctx->need_names);
  if (ctx->have_cfg) ins_cfg_free(&ctx->cfg);
  ins_reload_free(ctx);
  if (mpi) ins_comm_free(&ctx->comm);
  if (ctx->pool_held) ins_pool_drop();
  ins_free(ctx);
  *pctx = NULL;
  return result;
}

ins_status ins_context_destroy(ins_context *pctx) {
  if (!pctx || !*pctx) return INS_OK;
  char first[sizeof((ins_err *)0)->msg];
  first[0] = 0;
  return destroy(pctx, first, sizeof first);
}

ins_status ins_context_destroy_ex(ins_context *pctx, char *msg, size_t len) {
  char first[sizeof((ins_err *)0)->msg];
  first[0] = 0;
  ins_status st = pctx && *pctx ? destroy(pctx, first, sizeof first) : INS_OK;
  if (msg && len > 0) snprintf(msg, len, "%s", st == INS_OK ? "" : first);
  return st;
}

ins_status ins_get_probe_frequency(ins_context ctx, const char *probe_set, int index, double *hz) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx);
  return ins_probes_frequency(ctx, probe_set, index, hz);
}

ins_status ins_recorder_register(ins_context ctx, const char *name, const ins_recorder_ops *ops,
                                 void *user) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx);
  return ins_scenes_register_recorder(ctx, name, ops, user);
}
