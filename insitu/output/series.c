/*
 * output/series.c -- the index files of the extract database: rank 0's .pvtp
 * per output step and .pvd series per extract, synchronous or through the
 * asynchronous writer (output.async).  See docs/formats.md.
 */
#include "alloc.h"
#include "clock.h"
#include "io.h"
#include "context.h"
#include "worker.h"
#include "vtk.h"
#include "live.h"
#include "vtp_priv.h"

#include <mpi.h>
#include <stdlib.h>

/* ------------------------------------------------------------- parallel */

static void decl_merge(decls *d, const decl *x) {
  decl *list = x->cell ? d->c : d->p;
  int *n = x->cell ? &d->nc : &d->np;
  for (int i = 0; i < *n; i++)
    if (strcmp(list[i].name, x->name) == 0) return;
  if (*n < 32) list[(*n)++] = *x;
}

static void decl_add(decls *d, const ins_array *a, int n, int cell) {
  for (int i = 0; i < n; i++) {
    decl x;
    memset(&x, 0, sizeof x);
    snprintf(x.name, sizeof x.name, "%s", a[i].name);
    x.cell = cell;
    x.ncomp = a[i].ncomp;
    x.type = (int32_t)a[i].type;
    decl_merge(d, &x);
  }
}

/* MPI reduction "union in rank order" (not commutative: lower ranks first). */
static void decl_union(void *in, void *inout, int *len, MPI_Datatype *dt) {
  (void)dt;
  decls *a = in, *b = inout;
  for (int k = 0; k < *len; k++) {
    decls u = a[k];
    for (int i = 0; i < b[k].np; i++) decl_merge(&u, &b[k].p[i]);
    for (int i = 0; i < b[k].nc; i++) decl_merge(&u, &b[k].c[i]);
    b[k] = u;
  }
}

/* Collective: every rank receives in *out the union of all ranks' array
 * declarations, ordered by first appearance in rank order. */
static ins_status gather_decls(ins_context ctx, const ins_polydata *pd, decls *out) {
  decls mine;
  memset(&mine, 0, sizeof mine);
  decl_add(&mine, pd->pa, pd->npa, 0);
  decl_add(&mine, pd->ca, pd->nca, 1);
  *out = mine;
  INS_MPI(&ctx->err, ins_mpi_allreduce_bytes(&mine, out, (int)sizeof mine, decl_union, ctx->comm),
          "gathering array declarations");
  return INS_OK;
}

static ins_status put_pdecl(ins_err *e, ins_file *f, const decl *d) {
  char nb[6 * INS_NAME_MAX + 8];
  return ins_file_printf(e, f,
                         "      <PDataArray type=\"%s\" Name=\"%s\" NumberOfComponents=\"%d\"/>\n",
                         ins_vtk_type((ins_dtype)d->type), ins_xml_attr(nb, sizeof nb, d->name),
                         d->ncomp);
}


static ins_status pvtp_body(ins_err *e, ins_file *f, const decls *d, const char *name, int nranks,
                            int64_t step) {
  bool normals = false;
  for (int i = 0; i < d->np; i++)
    if (strcmp(d->p[i].name, "Normals") == 0 && d->p[i].ncomp == 3) normals = true;
  INS_TRY(ins_file_printf(e, f,
                          "<?xml version=\"1.0\"?>\n"
                          "<VTKFile type=\"PPolyData\" version=\"1.0\" byte_order=\"%s\" "
                          "header_type=\"UInt64\">\n"
                          "  <PPolyData GhostLevel=\"0\">\n"
                          "    <PPointData%s>\n",
                          INS_BYTE_ORDER, normals ? " Normals=\"Normals\"" : ""));
  for (int i = 0; i < d->np; i++) INS_TRY(put_pdecl(e, f, &d->p[i]));
  INS_TRY(ins_file_printf(e, f, "    </PPointData>\n    <PCellData>\n"));
  for (int i = 0; i < d->nc; i++) INS_TRY(put_pdecl(e, f, &d->c[i]));
  INS_TRY(ins_file_printf(e, f,
                          "    </PCellData>\n"
                          "    <PPoints>\n"
                          "      <PDataArray type=\"Float64\" Name=\"Points\" "
                          "NumberOfComponents=\"3\"/>\n"
                          "    </PPoints>\n"));
  char nb[6 * INS_NAME_MAX + 8];
  ins_xml_attr(nb, sizeof nb, name);
  for (int r = 0; r < nranks; r++)
    INS_TRY(ins_file_printf(e, f, "    <Piece Source=\"%s_s%08lld_r%04d.vtp\"/>\n", nb,
                            (long long)step, r));
  return ins_file_printf(e, f, "  </PPolyData>\n</VTKFile>\n");
}

/* Shortest text that reads back as the same double (0.025, not 0.025000000000000001). */
static const char *fmt_time(char *buf, size_t len, double t) {
  for (int prec = 15; prec <= 17; prec++) {
    snprintf(buf, len, "%.*g", prec, t);
    if (strtod(buf, NULL) == t) break;
  }
  return buf;
}

/* The series: entry i at time[i] names the .pvtp of step file[i] (the step
 * itself, or an earlier step whose files hold the same geometry and fields). */
static ins_status pvd_body(ins_err *e, ins_file *f, const char *name, const double *time,
                           const int64_t *file, int64_t n) {
  char nb[6 * INS_NAME_MAX + 8];
  ins_xml_attr(nb, sizeof nb, name);
  INS_TRY(ins_file_printf(e, f,
                          "<?xml version=\"1.0\"?>\n"
                          "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"%s\">\n"
                          "  <Collection>\n",
                          INS_BYTE_ORDER));
  char tb[32];
  for (int64_t i = 0; i < n; i++)
    INS_TRY(ins_file_printf(e, f,
                            "    <DataSet timestep=\"%s\" group=\"\" part=\"0\" "
                            "file=\"%s/%s_s%08lld.pvtp\"/>\n",
                            fmt_time(tb, sizeof tb, time[i]), nb, nb, (long long)file[i]));
  return ins_file_printf(e, f, "  </Collection>\n</VTKFile>\n");
}

static ins_status write_pvtp(ins_err *e, const char *path, bool sync, const decls *d,
                             const char *name, int nranks, int64_t step, int64_t *bytes) {
  ins_file *f = NULL;
  INS_TRY(ins_file_open(e, path, &f));
  ins_file_set_sync(f, sync);
  ins_status st = pvtp_body(e, f, d, name, nranks, step);
  if (st != INS_OK) {
    ins_file_abort(&f);
    return st;
  }
  return ins_file_commit(e, &f, bytes);
}

static ins_status write_pvd(ins_err *e, const char *path, bool sync, const char *name,
                            const double *time, const int64_t *file, int64_t n, int64_t *bytes) {
  ins_file *f = NULL;
  INS_TRY(ins_file_open(e, path, &f));
  ins_file_set_sync(f, sync);
  ins_status st = pvd_body(e, f, name, time, file, n);
  if (st != INS_OK) {
    ins_file_abort(&f);
    return st;
  }
  return ins_file_commit(e, &f, bytes);
}

/* Make room for one more series entry (out_step, out_time and, once a step
 * names earlier files, out_file share out_cap; without out_file every entry
 * names its own step's files). */
static ins_status series_reserve(ins_err *e, ins_extract *ex, int64_t need) {
  int64_t c1 = ex->out_cap, c2 = ex->out_cap, c3 = ex->out_cap;
  INS_TRY(ins_reserve(e, (void **)&ex->out_step, &c1, need, sizeof *ex->out_step));
  INS_TRY(ins_reserve(e, (void **)&ex->out_time, &c2, need, sizeof *ex->out_time));
  if (ex->out_file)
    INS_TRY(ins_reserve(e, (void **)&ex->out_file, &c3, need, sizeof *ex->out_file));
  else
    c3 = c1;
  ex->out_cap = c1 < c2 ? (c1 < c3 ? c1 : c3) : (c2 < c3 ? c2 : c3);
  return INS_OK;
}

/* The file step of every entry (out_file, or out_step when none differs). */
static const int64_t *series_files(const ins_extract *ex) {
  return ex->out_file ? ex->out_file : ex->out_step;
}

/* Fill entry idx (reserved).  Fails only when the first entry naming earlier
 * files needs out_file and there is no memory; the entry is then unchanged. */
static ins_status series_set(ins_err *e, ins_extract *ex, int64_t idx, int64_t step, double time,
                             int64_t file) {
  if (file != step && !ex->out_file) {
    int64_t cap = 0;
    INS_TRY(ins_reserve(e, (void **)&ex->out_file, &cap, ex->out_cap, sizeof *ex->out_file));
    memcpy(ex->out_file, ex->out_step, (size_t)ex->out_cap * sizeof *ex->out_file);
  }
  ex->out_step[idx] = step;
  ex->out_time[idx] = time;
  if (ex->out_file) ex->out_file[idx] = file;
  return INS_OK;
}

/* Index of the entry for `step` (a step executed again replaces its entry), or
 * a new one at the end; *n becomes the count with it.  The entry is not filled. */
static ins_status series_slot(ins_err *e, ins_extract *ex, int64_t step, int64_t *idx,
                              int64_t *n) {
  *idx = -1;
  *n = ex->n_out;
  for (int64_t i = 0; i < ex->n_out; i++)
    if (ex->out_step[i] == step) *idx = i;
  if (*idx >= 0) return INS_OK;
  INS_TRY(series_reserve(e, ex, ex->n_out + 1));
  *idx = (*n)++;
  return INS_OK;
}

static ins_status extract_dirs(ins_context ctx, ins_extract *ex, char *dir, size_t len) {
  if (snprintf(dir, len, "%s/%s", ctx->out_dir[0] ? ctx->out_dir : ".", ex->name) >= (int)len)
    return INS_ERR(&ctx->err, INS_ERR_ARG, "output directory name too long: %s/%s",
                   ctx->out_dir, ex->name);
  return INS_OK;
}

static void pvd_path(ins_context ctx, const ins_extract *ex, char *path, size_t len) {
  snprintf(path, len, "%s/%s.pvd", ctx->out_dir[0] ? ctx->out_dir : ".", ex->name);
}

/* Reuse the files of ex->file_step for this step?  Every rank must agree
 * (the .pvtp names one file per rank, all of the same step). */
static ins_status agree_reuse(ins_context ctx, ins_extract *ex, bool *reuse) {
  int mine = ex->unchanged && ex->have_files && ex->file_version == ex->pd_version;
  return ins_comm_all(ctx->comm, &ctx->err, mine, reuse, "agreeing on file reuse");
}

static ins_status write_step_async(ins_context ctx, ins_extract *ex, const char *dir, bool reuse);

/* Order of a step: rank 0 makes the directory; agree; the ranks share their
 * array declarations; every rank writes its piece; agree; rank 0 writes the .pvtp
 * and only then the .pvd naming it; agree.  A reader that follows the .pvd
 * therefore always finds complete files.  When every rank's geometry and
 * fields are those of the files last written (ex->unchanged), no piece or
 * .pvtp is written: the .pvd lists this step with the earlier files.  Bytes go
 * to ctx->stats.bytes_written; the caller (context.c) credits the difference
 * to ex->bytes. */
ins_status ins_vtk_write_step(ins_context ctx, ins_extract *ex) {
  ins_err *e = &ctx->err;
  ins_status st = INS_OK;
  long long step = (long long)ctx->step;
  char dir[1024], path[1280];
  st = extract_dirs(ctx, ex, dir, sizeof dir);
  if (st == INS_OK && ctx->rank == 0) st = ins_mkdir_p(e, dir);
  INS_TRY(ins_agree(ctx, st, "mkdir"));
  bool reuse = false;
  INS_TRY(agree_reuse(ctx, ex, &reuse));
  if (ctx->writer) return write_step_async(ctx, ex, dir, reuse);

  decls d;
  int64_t b = 0;
  double t0 = ins_now(), tenc = 0;
  if (!reuse) {
    ex->have_files = false; /* until this step's files are complete */
    st = gather_decls(ctx, &ex->pd, &d);
    snprintf(path, sizeof path, "%s/%s_s%08lld_r%04d.vtp", dir, ex->name, step, ctx->rank);
    if (st == INS_OK) st = ins_vtp_write_decl(e, path, &ex->pd, ctx->fsync, &d, ctx->compress, &b, &tenc);
    ctx->stats.bytes_written += b;
    INS_TRY(ins_agree(ctx, st, "write"));
  }

  int64_t idx = -1, n = ex->n_out;
  st = series_slot(e, ex, ctx->step, &idx, &n);
  double old_time = 0.0;
  int64_t old_file = 0;
  if (st == INS_OK) {
    if (idx < ex->n_out) old_time = ex->out_time[idx], old_file = series_files(ex)[idx];
    st = series_set(e, ex, idx, ctx->step, ctx->time, reuse ? ex->file_step : ctx->step);
  }
  if (st == INS_OK && ctx->rank == 0) {
    b = 0;
    if (!reuse) {
      snprintf(path, sizeof path, "%s/%s_s%08lld.pvtp", dir, ex->name, step);
      st = write_pvtp(e, path, ctx->fsync, &d, ex->name, ctx->size, ctx->step, &b);
    }
    if (st == INS_OK) {
      pvd_path(ctx, ex, path, sizeof path);
      st = write_pvd(e, path, ctx->fsync, ex->name, ex->out_time, series_files(ex), n, &b);
    }
    ctx->stats.bytes_written += b;
  }
  st = ins_agree(ctx, st, "index");
  if (st == INS_OK) {
    if (ctx->rank == 0) /* output.live: complete on every rank */
      ins_live_note(ctx, ex->name, ctx->step, ctx->time, reuse ? ex->file_step : ctx->step);
    ex->n_out = n;
    if (reuse) {
      ex->n_reused++;
    } else {
      ex->n_written++;
      ex->have_files = true;
      ex->file_step = ctx->step;
      ex->file_version = ex->pd_version;
      ex->t_encode += tenc;
      ex->t_io += ins_now() - t0 - tenc;
    }
  } else if (idx >= 0 && idx < ex->n_out) {
    ex->out_time[idx] = old_time;
    if (ex->out_file) ex->out_file[idx] = old_file;
  }
  return st;
}

/* ------------------------------------------------------------- asynchronous */


/* Steps of one extract handed to the writer and not yet known to be complete
 * on every rank; at most MAX_PENDING (a full list waits for the writer). */
#define MAX_PENDING 8

typedef struct pend {
  int64_t seq;        /* job sequence number */
  int64_t step, file; /* series entry: step and the step whose files it names */
  double time;
  bool reuse;         /* no job: names earlier files */
  int state;          /* 0 queued, 1 written, 2 failed (set by the writer) */
  ins_err err;
} pend;

typedef struct vjob {
  ins_job base;       /* first: the writer sees an ins_job */
  struct ins_series_async *sa;
  struct vjob *next_free;
  int64_t seq;        /* -1: a .pvd */
  bool compress;
  bool sync;            /* output.fsync of the context */
  char path[1280];    /* piece (.vtp), or the .pvd */
  ins_polydata pd;    /* the library's copy of the piece */
  decls d;
  bool pvtp;          /* rank 0: the step's .pvtp after the piece */
  char pvtp_path[1280];
  char name[INS_NAME_MAX];
  int nranks;
  int64_t step;
  double *time;       /* .pvd snapshot */
  int64_t *file, n, cap_t, cap_f;
  int64_t bytes_out;
  double t_encode, t_io;
} vjob;

struct ins_series_async {
  ins_extract *ex;
  int np;
  pend p[MAX_PENDING];
  int64_t seq;
  int64_t last_ok_file; /* main thread: latest real write confirmed everywhere (-1: none) */
  vjob *pool;           /* recycled jobs (writer lock) */
  int live_jobs;
  bool pvd_failed;      /* writer lock */
  ins_err pvd_err;
  bool pvd_stale;       /* rank 0: confirmed entries not in the .pvd on disk yet */
  double pvd_time;      /* when the last .pvd was queued */
};

/* While running, the .pvd of an extract is rewritten at most this often (each
 * rewrite is a file and an fsync); destroy writes the complete one. */
#define PVD_INTERVAL 1.0

static ins_status vjob_run(ins_job *j) {
  vjob *v = (vjob *)j;
  ins_err *e = &j->err;
  double t0 = ins_now();
  v->bytes_out = 0;
  v->t_encode = 0;
  ins_status st = INS_OK;
  if (v->seq >= 0) {
    int64_t b = 0;
    st = ins_vtp_write_decl(e, v->path, &v->pd, v->sync, &v->d, v->compress, &b, &v->t_encode);
    v->bytes_out += b;
    if (st == INS_OK && v->pvtp) {
      b = 0;
      st = write_pvtp(e, v->pvtp_path, v->sync, &v->d, v->name, v->nranks, v->step, &b);
      v->bytes_out += b;
    }
  } else {
    int64_t b = 0;
    st = write_pvd(e, v->path, v->sync, v->name, v->time, v->file, v->n, &b);
    v->bytes_out += b;
  }
  v->t_io = ins_now() - t0 - v->t_encode;
  return st;
}

/* Writer thread, queue lock held. */
static void vjob_done(ins_job *j) {
  vjob *v = (vjob *)j;
  struct ins_series_async *sa = v->sa;
  ins_extract *ex = sa->ex;
  ex->bytes_async += v->bytes_out;
  if (v->seq >= 0) {
    ex->t_encode += v->t_encode;
    ex->t_io += v->t_io;
    for (int i = 0; i < sa->np; i++)
      if (sa->p[i].seq == v->seq && !sa->p[i].reuse) {
        sa->p[i].state = j->status == INS_OK ? 1 : 2;
        if (j->status != INS_OK) sa->p[i].err = j->err;
      }
  } else if (j->status != INS_OK && !sa->pvd_failed) {
    sa->pvd_failed = true;
    sa->pvd_err = j->err;
  }
  v->next_free = sa->pool;
  sa->pool = v;
}

static struct ins_series_async *series_async(ins_context ctx, ins_extract *ex) {
  if (!ex->async) {
    ex->async = ins_calloc(1, sizeof *ex->async);
    if (!ex->async) return NULL;
    ex->async->ex = ex;
    ex->async->last_ok_file = -1;
  }
  (void)ctx;
  return ex->async;
}

static ins_status get_job(ins_context ctx, struct ins_series_async *sa, vjob **out) {
  ins_worker_lock(ctx->writer);
  vjob *v = sa->pool;
  if (v) sa->pool = v->next_free;
  ins_worker_unlock(ctx->writer);
  if (!v) {
    v = ins_calloc(1, sizeof *v);
    INS_CHECK(&ctx->err, v, INS_ERR_NOMEM, "extract %s: out of memory for a write job",
              sa->ex->name);
    v->sa = sa;
    sa->live_jobs++;
  }
  v->sync = ctx->fsync;
  v->base.run = vjob_run;
  v->base.done = vjob_done;
  v->base.status = INS_OK;
  *out = v;
  return INS_OK;
}

static void put_job(ins_context ctx, vjob *v) {
  ins_worker_lock(ctx->writer);
  v->next_free = v->sa->pool;
  v->sa->pool = v;
  ins_worker_unlock(ctx->writer);
}

static int64_t pd_bytes(const ins_polydata *pd) {
  int64_t b = 24 * pd->npts + 8 * (pd->nverts + 2 * pd->nlines + 2 * pd->npolys) +
              8 * ((pd->nlines ? pd->line_off[pd->nlines] : 0) +
                   (pd->npolys ? pd->poly_off[pd->npolys] : 0));
  for (int i = 0; i < pd->npa; i++)
    b += pd->pa[i].n * pd->pa[i].ncomp * (int64_t)ins_dtype_size(pd->pa[i].type);
  for (int i = 0; i < pd->nca; i++)
    b += pd->ca[i].n * pd->ca[i].ncomp * (int64_t)ins_dtype_size(pd->ca[i].type);
  return b + (int64_t)sizeof(vjob);
}

/* Queue the .pvd of the confirmed series (rank 0). */
static ins_status queue_pvd(ins_context ctx, ins_extract *ex) {
  struct ins_series_async *sa = ex->async;
  vjob *v = NULL;
  INS_TRY(get_job(ctx, sa, &v));
  ins_err *e = &ctx->err;
  ins_status st = ins_reserve(e, (void **)&v->time, &v->cap_t, ex->n_out > 0 ? ex->n_out : 1,
                              sizeof *v->time);
  if (st == INS_OK)
    st = ins_reserve(e, (void **)&v->file, &v->cap_f, ex->n_out > 0 ? ex->n_out : 1,
                     sizeof *v->file);
  if (st != INS_OK) {
    put_job(ctx, v);
    return st;
  }
  memcpy(v->time, ex->out_time, (size_t)ex->n_out * sizeof *v->time);
  memcpy(v->file, series_files(ex), (size_t)ex->n_out * sizeof *v->file);
  v->n = ex->n_out;
  v->seq = -1;
  snprintf(v->name, sizeof v->name, "%s", ex->name);
  pvd_path(ctx, ex, v->path, sizeof v->path);
  v->base.bytes = (int64_t)sizeof *v + 16 * v->n;
  ins_worker_submit(ctx->writer, &v->base);
  return INS_OK;
}

static ins_status write_step_async(ins_context ctx, ins_extract *ex, const char *dir, bool reuse) {
  ins_err *e = &ctx->err;
  struct ins_series_async *sa = series_async(ctx, ex);
  INS_TRY(ins_agree(ctx, sa ? INS_OK : INS_ERR(e, INS_ERR_NOMEM, "extract %s: out of memory",
                                                ex->name),
                    "write"));
  if (sa->np == MAX_PENDING) { /* the same on every rank: wait for the writer, then confirm */
    ins_worker_drain(ctx->writer);
    INS_TRY(ins_vtk_async_poll(ctx, false));
  }
  if (reuse) {
    pend *p = &sa->p[sa->np++];
    *p = (pend){.seq = -1, .step = ctx->step, .file = ex->file_step, .time = ctx->time,
                .reuse = true, .state = 1};
    ex->n_reused++;
    return INS_OK;
  }
  ex->have_files = false;
  decls d;
  ins_status st = gather_decls(ctx, &ex->pd, &d);
  vjob *v = NULL;
  if (st == INS_OK) st = get_job(ctx, sa, &v);
  if (st == INS_OK) st = ins_pd_copy(e, &v->pd, &ex->pd);
  if (st != INS_OK && v) {
    put_job(ctx, v);
    v = NULL;
  }
  INS_TRY(ins_agree(ctx, st, "write"));
  if (!v) return INS_CTX_ERR(ctx, INS_ERR_INTERNAL, "extract %s: no write job", ex->name);
  v->seq = sa->seq++;
  v->d = d;
  v->compress = ctx->compress;
  v->step = ctx->step;
  v->nranks = ctx->size;
  snprintf(v->name, sizeof v->name, "%s", ex->name);
  snprintf(v->path, sizeof v->path, "%s/%s_s%08lld_r%04d.vtp", dir, ex->name,
           (long long)ctx->step, ctx->rank);
  v->pvtp = ctx->rank == 0;
  snprintf(v->pvtp_path, sizeof v->pvtp_path, "%s/%s_s%08lld.pvtp", dir, ex->name,
           (long long)ctx->step);
  v->base.bytes = pd_bytes(&v->pd);
  ins_worker_lock(ctx->writer);
  sa->p[sa->np++] = (pend){.seq = v->seq, .step = ctx->step, .file = ctx->step,
                           .time = ctx->time, .reuse = false, .state = 0};
  ins_worker_unlock(ctx->writer);
  ins_worker_submit(ctx->writer, &v->base);
  ex->have_files = true; /* optimistic: a failure found by the poll clears it */
  ex->file_step = ctx->step;
  ex->file_version = ex->pd_version;
  ex->n_written++;
  return INS_OK;
}

ins_status ins_vtk_async_poll(ins_context ctx, bool final) {
  if (!ctx->writer) return INS_OK;
  if (final) ins_worker_drain(ctx->writer);
  ins_err *e = &ctx->err;
  /* flags: per pending entry (not finished, failed), per extract (.pvd failed) */
  int nflags = 0;
  for (int i = 0; i < ctx->n_extracts; i++)
    nflags += 1 + (ctx->extracts[i].async ? 2 * ctx->extracts[i].async->np : 0);
  if (nflags == ctx->n_extracts && !final) {
    bool any = false;
    for (int i = 0; i < ctx->n_extracts; i++) any |= ctx->extracts[i].async != NULL;
    if (!any) return INS_OK;
  }
  int stack[256];
  int *fl = nflags <= 128 ? stack : ins_malloc((size_t)nflags * 2 * sizeof *fl);
  INS_TRY(ins_agree(ctx, fl ? INS_OK : INS_ERR(e, INS_ERR_NOMEM, "out of memory (poll)"),
                    "asynchronous write"));
  int *all = fl + nflags;
  ins_err mine = {0};
  ins_worker_lock(ctx->writer);
  int k = 0;
  for (int i = 0; i < ctx->n_extracts; i++) {
    struct ins_series_async *sa = ctx->extracts[i].async;
    fl[k++] = sa && sa->pvd_failed;
    if (sa && sa->pvd_failed && mine.status == INS_OK) mine = sa->pvd_err;
    if (sa && sa->pvd_failed) sa->pvd_stale = true; /* written again by a later poll */
    if (sa) sa->pvd_failed = false;
    for (int j = 0; sa && j < sa->np; j++) {
      fl[k++] = sa->p[j].state == 0;
      fl[k++] = sa->p[j].state == 2;
    }
  }
  ins_worker_unlock(ctx->writer);
  if (ins_mpi_allreduce(fl, all, nflags, MPI_INT, MPI_MAX, ctx->comm) != MPI_SUCCESS) {
    if (fl != stack) ins_free(fl);
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed collecting the writes");
  }
  bool any_failed = false;
  ins_status st = INS_OK;
  k = 0;
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_extract *ex = &ctx->extracts[i];
    struct ins_series_async *sa = ex->async;
    if (all[k++]) any_failed = true;
    if (!sa) continue;
    int done = 0;
    bool listed = false, failed_here = false;
    int last = 0; /* outcome of the last step confirmed: 1 written, 2 failed */
    ins_err cause = {.status = INS_ERR_IO, .msg = "a write failed on another rank"};
    ins_worker_lock(ctx->writer);
    for (; done < sa->np && !all[k + 2 * done]; done++) {
      pend *p = &sa->p[done];
      bool ok = !all[k + 2 * done + 1];
      if (p->reuse) ok = ok && p->file == sa->last_ok_file;
      else sa->last_ok_file = ok ? p->step : -1;
      if (!ok) {
        any_failed = true;
        if (p->state == 2 && mine.status == INS_OK) mine = p->err;
        if (!p->reuse && p->step == ex->file_step) ex->have_files = false;
        failed_here = true;
        last = 2;
        if (p->state == 2) cause = p->err;
        continue;
      }
      last = 1;
      int64_t idx, n;
      if (st == INS_OK) st = series_slot(e, ex, p->step, &idx, &n);
      if (st == INS_OK) st = series_set(e, ex, idx, p->step, p->time, p->file);
      if (st != INS_OK) continue;
      ex->n_out = n;
      listed = true;
      if (ctx->rank == 0) ins_live_note(ctx, ex->name, p->step, p->time, p->file); /* output.live */
    }
    /* one outcome per poll: the steps confirmed together count as one try */
    if (last == 2) ins_extract_failed(ctx, ex, true, cause.msg); /* a write: the disk's */
    if (last == 1) ins_extract_succeeded(ctx, ex);
    memmove(sa->p, sa->p + done, (size_t)(sa->np - done) * sizeof *sa->p);
    k += 2 * sa->np;
    sa->np -= done;
    ins_worker_unlock(ctx->writer);
    if (listed) sa->pvd_stale = true;
    /* A failed write (a disk filling up) has the .pvd written at once: it
     * lists every step complete so far while there may still be room. */
    if (sa->pvd_stale && ctx->rank == 0 && st == INS_OK &&
        (final || failed_here || ins_now() - sa->pvd_time >= PVD_INTERVAL)) {
      sa->pvd_stale = false;
      sa->pvd_time = ins_now();
      if (final) {
        char path[1280];
        int64_t b = 0;
        pvd_path(ctx, ex, path, sizeof path);
        st = write_pvd(e, path, ctx->fsync, ex->name, ex->out_time, series_files(ex), ex->n_out,
                       &b);
        ctx->stats.bytes_written += b;
        ex->bytes += b;
      } else {
        st = queue_pvd(ctx, ex);
      }
    }
  }
  if (fl != stack) ins_free(fl);
  if (st == INS_OK && mine.status != INS_OK) {
    ctx->err = mine;
    size_t n = strlen(ctx->err.msg);
    snprintf(ctx->err.msg + n, sizeof ctx->err.msg - n, " (asynchronous write)");
    st = mine.status;
  }
  if (any_failed || final || st != INS_OK) return ins_agree(ctx, st, "asynchronous write");
  return INS_OK;
}

void ins_vtk_async_moved(ins_extract *ex) {
  if (ex->async) ex->async->ex = ex;
}

void ins_vtk_async_free(ins_extract *ex) {
  struct ins_series_async *sa = ex->async;
  if (!sa) return;
  while (sa->pool) {
    vjob *v = sa->pool;
    sa->pool = v->next_free;
    ins_pd_free(&v->pd);
    ins_free(v->time);
    ins_free(v->file);
    ins_free(v);
  }
  ins_free(sa);
  ex->async = NULL;
}
