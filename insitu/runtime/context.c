/* The context: creation from the config, mesh commit, and the per-step
 * schedule.  Every collective phase ends in ins_agree() so that a failure on
 * one rank becomes the same status on all ranks, and no rank is left waiting
 * in a collective that another rank skipped. */
#include "alloc.h"
#include "clock.h"
#include "context.h"
#include "derive.h"
#include "fields.h"
#include "planar.h"
#include "probes.h"
#include "worker.h"
#include "vtk.h"
#include "render.h"
#include "pipeline.h"
#include "render.h" /* scene hooks: ins_scenes_parse/execute/finish/free */
#include <limits.h>
#include <stdlib.h>
#include <unistd.h>

long ins__match_allocs[2];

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
  bool compress = true, async = false, overlap = false, release = true, fsync = true;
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
    }
  }
  INS_TRY(ins_scenes_parse(ctx, root)); /* scene.c: after the extracts it names */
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

ins_status ins_context_create_ext(MPI_Comm comm, const ins_options *opts, ins_context *out) {
  if (!out) return INS_ERR_ARG;
  *out = NULL;
  ins_options o = {0};
  if (opts) o = *opts;
  if (o.allocator) ins_alloc_set(o.allocator);
  MPI_Comm dup;
  if (ins_comm_dup(comm, &dup) != MPI_SUCCESS) return INS_ERR_MPI;
  ins_context ctx = ins_calloc(1, sizeof *ctx);
  if (!ins_comm_agree_flag(dup, ctx != NULL)) {
    ins_free(ctx);
    ins_comm_free(&dup);
    return INS_ERR_NOMEM;
  }
  ctx->comm = dup;
  ins_comm_rank_size(dup, &ctx->rank, &ctx->size);
  ctx->verbose = o.verbose;
  ctx->max_failures = 3;
  ctx->fsync = true;
  ctx->release_threads = true;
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
  return ins_agree(ctx, st, "context creation");
}

/* ------------------------------------------------------------- commit */

static void free_seva(ins_context ctx) {
  ins_seva_state_free(&ctx->st);
  ins_seva_free(&ctx->seva);
  ins_free(ctx->seam_fp);
  ctx->seam_fp = NULL;
  ins_free(ctx->planar_nbr);
  ctx->planar_nbr = NULL;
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
  return INS_OK;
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
  INS_TRY(ins_agree(ctx, default_elem_ids(ctx), "element numbering"));
  INS_TRY(ins_agree(ctx, ins_seva_build(&ctx->err, &ctx->mesh, &ctx->seva), "SEVA build"));
  ins_planar_detect(&ctx->mesh);
  INS_TRY(ins_agree(ctx,
                    ctx->mesh.planar ? ins_planar_adjacency(&ctx->err, &ctx->mesh, &ctx->planar_nbr)
                                     : INS_OK,
                    "planar mesh adjacency"));
  ctx->seva_built = true;
  ctx->seva_gen++;
  ins__match_allocs[0] = ins__alloc_count();
  ins_status mst = ins_seva_match_remote(INS_PART(ctx));
  ins__match_allocs[1] = ins__alloc_count();
  INS_TRY(ins_agree(ctx, mst, "partition face matching"));
  ins_status st = ins_seva_state_init(&ctx->err, &ctx->seva, &ctx->st);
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
   * an extract off for the rest of the run once it works again. */
  if (st == INS_OK && !(ctx->writer && ex->ops->writes_vtk)) ex->failures = 0; /* async: at the poll */
  if (st != INS_OK) {
    ex->failures++;
    if (ex->failures >= ctx->max_failures) {
      ex->disabled = true;
      size_t n = strlen(ctx->err.msg);
      snprintf(ctx->err.msg + n, sizeof ctx->err.msg - n,
               " [extract '%s' failed %d times in a row and is switched off]", ex->name,
               ex->failures);
      ins_warn(ctx, "%s", ctx->err.msg);
    }
  }
  return st;
}

static bool step_due(ins_context ctx);

/* The step after the commit: activity, extracts, scenes.  Runs on the
 * caller's thread, or on the output thread with output.overlap. */
static ins_status step_work(ins_context ctx) {
  double t0 = ins_now();
  ins_status result = activity_phase(ctx);
  if (result != INS_OK) return result;
  ins_derive_prepare(ctx); /* derive.c: gradients at partition nodes, collective */
  bool wrote = false;
  ins_err first = {0};
  if (ctx->writer) { /* writes of earlier steps that finished (or failed) meanwhile */
    result = ins_vtk_async_poll(ctx, false);
    if (result != INS_OK) first = ctx->err;
  }
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_extract *ex = &ctx->extracts[i];
    if (ex->disabled || ex->every <= 0 || ctx->step % ex->every != 0) continue;
    ins_status st = run_extract(ctx, ex);
    if (st == INS_OK) wrote = true;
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
  if (ctx->release_threads && ctx->threads > 1 && (due || ctx->act_gversion != gv))
    ins_threads_release();
  return result;
}

/* Is anything to be done at this step?  The same answer on every rank (the
 * cadences are the config's, and extracts are switched off by agreement). */
static bool step_due(ins_context ctx) {
  for (int i = 0; i < ctx->n_extracts; i++) {
    const ins_extract *ex = &ctx->extracts[i];
    if (!ex->disabled && ex->every > 0 && ctx->step % ex->every == 0) return true;
  }
  return ins_scenes_due(ctx);
}

/* Could anything be due at `step`?  From the cadences alone (they do not
 * change after the setup; an extract switched off still counts), so it can
 * be asked while an overlapped step runs. */
static bool step_maybe_due(ins_context ctx, int64_t step) {
  for (int i = 0; i < ctx->n_extracts; i++) {
    const ins_extract *ex = &ctx->extracts[i];
    if (ex->every > 0 && step % ex->every == 0) return true;
  }
  return ins_scenes_due_at(ctx, step);
}

ins_status ins_execute(ins_context ctx, int64_t step, double time) {
  if (!ctx) return INS_ERR_ARG;
  double t0 = ins_now();
  /* output.overlap: a step with nothing due does not wait for the step in
   * flight (pipeline.h); any other waits for it first */
  if (ctx->pipe && !step_maybe_due(ctx, step) && ins_pipeline_defer(ctx, step, time)) {
    ctx->stats.seconds_total += ins_now() - t0;
    return INS_OK;
  }
  ins_pipeline_enter(ctx);
  ctx->err.status = INS_OK;
  ctx->err.msg[0] = 0;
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

ins_status ins_context_destroy(ins_context *pctx) {
  if (!pctx || !*pctx) return INS_OK;
  ins_context ctx = *pctx;
  ins_status result = ins_pipeline_finish(ctx); /* output.overlap: the last step and its error */
  ins_pipeline_destroy(ctx);
  if (ctx->writer) { /* the last steps: wait for them, list them, report their errors */
    ins_status pst = ins_vtk_async_poll(ctx, true);
    if (result == INS_OK) result = pst;
  }
  ins_worker_destroy(&ctx->writer);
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
  ins_status sst = ins_scenes_finish(ctx); /* scene.c: close recorders (rank 0) */
  if (result == INS_OK) result = sst;
  /* Collective: every rank returns the same status (a recorder that failed to
   * close on rank 0 is every rank's failure). */
  result = ins_agree(ctx, result, "context destruction");
  ins_scenes_free(ctx);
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
  ins_comm_free(&ctx->comm);
  ins_free(ctx);
  *pctx = NULL;
  return result;
}

ins_status ins_get_probe_frequency(ins_context ctx, const char *probe_set, int index, double *hz) {
  if (!ctx) return INS_ERR_ARG;
  ins_pipeline_enter(ctx);
  return ins_probes_frequency(ctx, probe_set, index, hz);
}
