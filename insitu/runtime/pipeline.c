/*
 * pipeline.c -- overlapped output steps (output.overlap: true).
 *
 * ins_execute() of an output step takes a copy of what the step's extracts
 * and scenes read from the solver's live arrays (the activity vectors, the
 * fields the config names, the coordinates unless they are declared static;
 * callback fields are pulled on the caller's thread) and hands the step to
 * one library thread, which runs exactly what the synchronous ins_execute()
 * runs -- the activity update, the extracts, the scenes, the writer poll --
 * on those copies while the solver goes on with its next step.  Connectivity,
 * materials and ids are read in place: they do not change after the commit.
 *
 * At most one step is in flight: the next call (ins_execute or any other call
 * on the context) first waits for it -- except an ins_execute() with nothing
 * due by the cadences, which returns at once, so a step of `every: 4` may run
 * over the solver's next three steps.  A step's failure is returned by the
 * next ins_execute() that waits (or ins_context_destroy()), its message naming
 * the step.
 * The thread calls MPI on the library's own communicator while the solver
 * calls MPI on its own, so the mode needs MPI_THREAD_MULTIPLE; with a lower
 * thread level it falls back to synchronous steps (with a warning).
 *
 * Every rank hands every due step to its thread, also after a failure to take
 * the copy, and the thread agrees on the copy's status before anything else,
 * so one rank's failure is every rank's error in the same step and no
 * collective is left waiting.
 */
#define _GNU_SOURCE /* RUSAGE_THREAD: page-fault counts in the verbose figures */
#include "alloc.h"
#include "clock.h"
#include "context.h"
#include "fields.h"
#include "pipeline.h"
#include "worker.h"

#include <sys/prctl.h>
#include <sys/resource.h>

/* Minor page faults of the calling thread so far (0 where unsupported). */
static long thread_faults(void) {
#ifdef RUSAGE_THREAD
  struct rusage ru;
  if (getrusage(RUSAGE_THREAD, &ru) == 0) return ru.ru_minflt;
#endif
  return 0;
}

typedef struct snapbuf {
  void *p;
  int64_t cap;
} snapbuf;

/* One registered field taken into the copy: its own views and the copy's. */
typedef struct snapfield {
  ins_field *f;
  ins_view comp[6];
  ins_view *blk; /* element fields: n_blocks*6 user views */
  snapbuf buf[6];
  snapbuf *bbuf; /* element fields: n_blocks*6 */
} snapfield;

struct ins_pipeline {
  ins_job job;            /* first: the step handed to the thread (one in flight at the most) */
  ins_worker *w;          /* the output thread */
  /* the step handed over */
  ins_status copy_status; /* of taking the copy on this rank */
  ins_status (*body)(ins_context);
  ins_context ctx;
  /* the last finished step's result, until it is returned */
  bool pending;
  ins_status pend_status;
  ins_err pend_err;
  /* what ins_last_error() shows after an overlapped ins_execute() */
  bool shown_valid;
  ins_err shown;
  /* saved user views and their copies */
  ins_view ux, uy, uz;
  snapbuf bxyz[3];
  ins_view *uact;
  snapbuf *bact;
  int nblocks;
  snapfield *sf;
  int nsf, sf_cap;
  /* calls with nothing due, not waited for (ins_pipeline_defer): how many,
   * and the last one's step and time, applied to ctx once the thread is idle */
  int64_t def_n, def_step;
  double def_time;
  /* figures */
  int64_t steps;
  double t_copy, t_wait, t_thread;
  double t_copy1, t_thread1; /* the first output step's (fresh buffers; run by the caller) */
  int64_t mpi_calls;         /* the output thread's MPI waits (comm/mpi.c) */
  double t_mpi;
  long f_copy, f_thread;     /* minor page faults, steps after the first */
  long f_copy1;              /* and the first copy's */
  /* the running step's figures, taken on the thread, added up by job_done */
  double j_dt, j_mpi;
  long j_faults;
  int64_t j_calls;
};

/* ------------------------------------------------------------- the thread */

static void restore_views(ins_context ctx);

/* A step on its copy, on whichever thread runs it: the copy's status agreed
 * first (a rank whose copy failed makes every rank skip the step), then the
 * body, then the solver's views put back. */
static ins_status run_step(ins_context ctx, ins_status copy_status,
                           ins_status (*body)(ins_context)) {
  ins_status st = ins_agree(ctx, copy_status, "taking the step's copy of the solver's arrays");
  if (st == INS_OK) st = body(ctx);
  restore_views(ctx);
  return st;
}

/* First thing on the output thread. */
static void pipe_thread_start(void) {
  ins_mpi_polite(true); /* comm/mpi.c: waits for late ranks sleep, leaving the core to the solver */
#ifdef PR_SET_TIMERSLACK
  /* those sleeps are 10-100 us: the default 50 us timer slack would double them */
  (void)prctl(PR_SET_TIMERSLACK, 1000UL, 0UL, 0UL, 0UL);
#endif
}

/* The step handed over, on the output thread; a failure's message names it. */
static ins_status pipe_job_run(ins_job *j) {
  ins_pipeline *P = (ins_pipeline *)j;
  ins_context ctx = P->ctx;
  double t0 = ins_now();
  long f0 = thread_faults();
  int64_t c0;
  double m0;
  ins_mpi_polite_stats(&c0, &m0);
  ins_status st = run_step(ctx, P->copy_status, P->body);
  if (st != INS_OK) {
    char pre[64];
    int n = snprintf(pre, sizeof pre, "step %lld (overlapped): ", (long long)ctx->step);
    if (n < 0 || n >= (int)sizeof pre) n = 0;
    char *msg = ctx->err.msg;
    size_t ml = strnlen(msg, sizeof ctx->err.msg - 1);
    if ((size_t)n + ml >= sizeof ctx->err.msg) ml = sizeof ctx->err.msg - 1 - (size_t)n;
    memmove(msg + n, msg, ml);
    memcpy(msg, pre, (size_t)n);
    msg[(size_t)n + ml] = 0;
  }
  P->j_dt = ins_now() - t0;
  int64_t c1;
  double m1;
  ins_mpi_polite_stats(&c1, &m1);
  P->j_faults = thread_faults() - f0;
  P->j_calls = c1 - c0;
  P->j_mpi = m1 - m0;
  return st;
}

/* The step's end, on the output thread with the worker's lock held. */
static void pipe_job_done(ins_job *j) {
  ins_pipeline *P = (ins_pipeline *)j;
  P->t_thread += P->j_dt; /* the thread runs the output steps after the first (ins_pipeline_step) */
  P->f_thread += P->j_faults;
  P->mpi_calls += P->j_calls;
  P->t_mpi += P->j_mpi;
  if (j->status != INS_OK && !P->pending) { /* the first unreported failure is kept */
    P->pending = true;
    P->pend_status = j->status;
    P->pend_err = P->ctx->err;
  }
}

/* ------------------------------------------------------------- the copy */

/* Grow a copy buffer.  A fresh buffer of many MB costs one page fault per
 * 4 kB page at the first copy (0.05-0.1 s per 8 MB on the VM measured in
 * docs/performance.md); transparent huge pages, where the kernel offers them
 * on request (madvise mode), take 512 times fewer.  Advice only: no effect on
 * the contents, and ignored where unsupported. */
static ins_status snap_reserve(ins_err *e, snapbuf *b, int64_t bytes) {
  int64_t cap0 = b->cap;
  INS_TRY(ins_reserve(e, &b->p, &b->cap, bytes, 1));
  if (b->cap != cap0) ins_advise_huge(b->p, (size_t)b->cap);
  return INS_OK;
}

static ins_status snap_views(ins_err *e, ins_view *v, snapbuf *b, int k, int64_t n) {
  if (n <= 0) return INS_OK;
  for (int c = 0; c < k; c++)
    if (!v[c].data) return INS_OK; /* absent (all-or-nothing per group) */
  size_t sz = ins_dtype_size(v[0].type);
  /* Interleaved components of one array (xyzxyz...): copy the block once. */
  bool inter = k > 1;
  for (int c = 0; c < k && inter; c++)
    inter = v[c].type == v[0].type && v[c].stride == (int64_t)(k * sz) &&
            (const char *)v[c].data == (const char *)v[0].data + c * sz;
  if (inter) {
    INS_TRY(snap_reserve(e, &b[0], n * k * (int64_t)sz));
    memcpy(b[0].p, v[0].data, (size_t)n * k * sz);
    for (int c = 0; c < k; c++) v[c].data = (const char *)b[0].p + c * sz;
    return INS_OK;
  }
  for (int c = 0; c < k; c++) {
    INS_TRY(snap_reserve(e, &b[c], n * (int64_t)sz));
    if (v[c].stride == (int64_t)sz) {
      memcpy(b[c].p, v[c].data, (size_t)n * sz);
    } else {
      const char *s = v[c].data;
      char *d = b[c].p;
      for (int64_t i = 0; i < n; i++) memcpy(d + i * sz, s + i * v[c].stride, sz);
    }
    v[c].data = b[c].p;
    v[c].stride = (int64_t)sz;
  }
  return INS_OK;
}

/* Does the config (or an extract's default) name field `name`, alone or as
 * the base of a derived quantity ("<name>_magnitude", ...)? */
static bool names_field(const ins_cfg_node *n, const char *name, size_t len) {
  if (!n) return false;
  if (n->kind == INS_CFG_SCALAR && n->value) {
    if (strncmp(n->value, name, len) == 0 && (n->value[len] == 0 || n->value[len] == '_'))
      return true;
    return false;
  }
  for (int i = 0; i < n->n; i++)
    if (names_field(n->child[i], name, len)) return true;
  return false;
}

/* Decided once per field (the config and the declared names do not change). */
static bool field_needed(ins_context ctx, ins_field *f) {
  if (f->overlap_copy) return f->overlap_copy == 1;
  f->overlap_copy = 2;
  size_t len = strlen(f->name);
  for (int i = 0; i < ctx->n_need_names; i++) {
    const char *n = ctx->need_names[i];
    if (strncmp(n, f->name, len) == 0 && (n[len] == 0 || n[len] == '_')) f->overlap_copy = 1;
  }
  if (f->overlap_copy == 2 && names_field(ctx->cfg.root, f->name, len)) f->overlap_copy = 1;
  return f->overlap_copy == 1;
}

/* Take the copy: activity, coordinates (unless static), the needed fields.
 * Caller's thread, nothing in flight. */
static ins_status take_copy(ins_context ctx) {
  ins_pipeline *P = ctx->pipe;
  ins_mesh *m = &ctx->mesh;
  ins_err *e = &ctx->err;
  /* Saved views first: whatever fails below, restore_views puts them back. */
  P->ux = m->x, P->uy = m->y, P->uz = m->z;
  P->nsf = 0;
  if (!P->uact) { /* the blocks are fixed at the commit */
    P->uact = ins_calloc((size_t)(m->n_blocks > 0 ? m->n_blocks : 1), sizeof *P->uact);
    P->bact = ins_calloc((size_t)(m->n_blocks > 0 ? m->n_blocks : 1), sizeof *P->bact);
    INS_CHECK(e, P->uact && P->bact, INS_ERR_NOMEM, "out of memory for the step's copy");
    P->nblocks = m->n_blocks;
  }
  for (int b = 0; b < m->n_blocks; b++) P->uact[b] = m->blocks[b].act;
  for (int i = 0; i < ctx->n_fields; i++) {
    ins_field *f = ctx->fields[i];
    if (f->derived || !field_needed(ctx, f)) continue;
    if (f->fn) { /* the solver's callback runs here, on its own thread */
      ins_field *dummy;
      INS_TRY(ins_field_resolve(ctx, f->name, &dummy));
      continue;
    }
    if (P->nsf == P->sf_cap) {
      int nc = P->sf_cap ? 2 * P->sf_cap : 8;
      snapfield *s = ins_realloc(P->sf, (size_t)nc * sizeof *s);
      INS_CHECK(e, s, INS_ERR_NOMEM, "out of memory for the step's copy");
      memset(s + P->sf_cap, 0, (size_t)(nc - P->sf_cap) * sizeof *s);
      P->sf = s;
      P->sf_cap = nc;
    }
    snapfield *s = &P->sf[P->nsf];
    s->f = f; /* a slot's buffers grow to whichever field takes it */
    memcpy(s->comp, f->comp, sizeof s->comp);
    if (f->assoc == INS_ELEMENT && f->blk) {
      if (!s->blk) {
        s->blk = ins_calloc((size_t)m->n_blocks * 6, sizeof *s->blk);
        s->bbuf = ins_calloc((size_t)m->n_blocks * 6, sizeof *s->bbuf);
        if (!s->blk || !s->bbuf) {
          ins_free(s->blk), ins_free(s->bbuf);
          s->blk = NULL, s->bbuf = NULL;
          return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the step's copy");
        }
      }
      memcpy(s->blk, f->blk, (size_t)m->n_blocks * 6 * sizeof *s->blk);
    }
    P->nsf++; /* saved: restored from here on */
    if (f->assoc == INS_NODAL) {
      INS_TRY(snap_views(e, f->comp, s->buf, f->ncomp, m->n_nodes));
    } else if (f->blk) {
      for (int b = 0; b < m->n_blocks; b++)
        INS_TRY(snap_views(e, f->blk + b * 6, s->bbuf + b * 6, f->ncomp, m->blocks[b].n));
    }
  }
  for (int b = 0; b < m->n_blocks; b++)
    INS_TRY(snap_views(e, &m->blocks[b].act, &P->bact[b], 1, m->blocks[b].n));
  if (!m->coords_static) {
    ins_view v[3] = {m->x, m->y, m->z};
    INS_TRY(snap_views(e, v, P->bxyz, 3, m->n_nodes));
    m->x = v[0], m->y = v[1], m->z = v[2];
  }
  return INS_OK;
}

/* Put the solver's views back (the thread, at the end of every step handed
 * over, also when the copy failed part-way). */
static void restore_views(ins_context ctx) {
  ins_pipeline *P = ctx->pipe;
  ins_mesh *m = &ctx->mesh;
  for (int b = 0; b < m->n_blocks && b < P->nblocks; b++) m->blocks[b].act = P->uact[b];
  m->x = P->ux, m->y = P->uy, m->z = P->uz;
  for (int i = 0; i < P->nsf; i++) {
    snapfield *s = &P->sf[i];
    memcpy(s->f->comp, s->comp, sizeof s->comp);
    if (s->f->assoc == INS_ELEMENT && s->f->blk && s->blk)
      memcpy(s->f->blk, s->blk, (size_t)m->n_blocks * 6 * sizeof *s->blk);
  }
}

/* ------------------------------------------------------------- interface */

ins_status ins_pipeline_create(ins_context ctx) {
  int level = ins_mpi_thread_level();
  if (level < MPI_THREAD_MULTIPLE) {
    if (ctx->verbose >= 1 && ctx->rank == 0)
      fprintf(stderr,
              "insitu: warning: output.overlap needs MPI initialised with MPI_THREAD_MULTIPLE "
              "(MPI_Init_thread); this run has thread level %d: output steps run synchronously\n",
              level);
    return INS_OK;
  }
  ins_pipeline *P = ins_calloc(1, sizeof *P);
  INS_CHECK(&ctx->err, P, INS_ERR_NOMEM, "out of memory creating the output thread");
  P->ctx = ctx;
  P->job.run = pipe_job_run;
  P->job.done = pipe_job_done;
  /* at most one step in flight: the caller waits for the thread to be idle
   * before it hands over the next (ins_pipeline_enter) */
  static const ins_worker_opts opts = {
      .what = "output", .key = "output.overlap", .max_jobs = 1, .on_start = pipe_thread_start};
  ins_status st = ins_worker_create(&ctx->err, &opts, &P->w);
  if (st != INS_OK) {
    ins_free(P);
    return st;
  }
  ctx->pipe = P;
  return INS_OK;
}


void ins_pipeline_enter(ins_context ctx) {
  if (!ctx || !ctx->pipe) return;
  ins_pipeline *P = ctx->pipe;
  double t0 = ins_now();
  ins_worker_drain(P->w);
  P->t_wait += ins_now() - t0;
  P->shown_valid = false;
  if (P->def_n > 0) { /* the calls that did not wait: as if they had run here */
    ctx->stats.steps += P->def_n;
    ctx->step = P->def_step;
    ctx->time = P->def_time;
    ctx->last_call_time = P->def_time;
    P->def_n = 0;
  }
}

bool ins_pipeline_defer(ins_context ctx, int64_t step, double time) {
  ins_pipeline *P = ctx->pipe;
  if (!P || !ctx->mesh.committed) return false;
  P->def_n++;
  P->def_step = step;
  P->def_time = time;
  memset(&P->shown, 0, sizeof P->shown); /* ins_last_error: nothing failed in this call */
  P->shown_valid = true;
  return true;
}

const char *ins_pipeline_shown_error(ins_context ctx) {
  return ctx->pipe && ctx->pipe->shown_valid ? ctx->pipe->shown.msg : NULL;
}

/* Take (and clear) the unreported failure of an earlier step: INS_OK if none. */
static ins_status take_pending(ins_pipeline *P, ins_err *out) {
  ins_worker_lock(P->w);
  ins_status st = INS_OK;
  if (P->pending) {
    st = P->pend_status;
    *out = P->pend_err;
    P->pending = false;
  }
  ins_worker_unlock(P->w);
  return st;
}

ins_status ins_pipeline_step(ins_context ctx, bool due, ins_status (*body)(ins_context)) {
  ins_pipeline *P = ctx->pipe;
  /* The caller waited (ins_pipeline_enter) and committed the mesh. */
  ins_err prev = {0};
  ins_status prev_st = take_pending(P, &prev);
  if (due) {
    double t0 = ins_now();
    long f0 = thread_faults();
    ins_status cst = take_copy(ctx);
    double dt = ins_now() - t0;
    P->t_copy += dt;
    if (P->steps == 0) P->t_copy1 = dt, P->f_copy1 = thread_faults() - f0;
    else P->f_copy += thread_faults() - f0;
    P->steps++;
    if (P->steps == 1) {
      /* The first output step builds what the later ones keep (the edges, the
       * reference's state, the GL context, the first files): it runs here, on
       * the caller's thread, on the copy it just took (so the copy buffers
       * are faulted in now, not at a later step), and returns its own status;
       * the solver would wait for it at the next step anyway. */
      double t1 = ins_now();
      ins_status st = run_step(ctx, cst, body);
      P->t_thread1 = ins_now() - t1;
      P->shown_valid = false; /* ins_last_error: ctx->err */
      return prev_st != INS_OK ? prev_st : st;
    }
    P->copy_status = cst; /* the thread is idle: it reads them once the job is queued */
    P->body = body;
    ins_worker_submit(P->w, &P->job);
    /* On a failed copy the thread agrees on it, restores the views and
     * reports it: every rank handed the step over. */
  }
  P->shown = prev;
  P->shown_valid = true;
  return prev_st;
}

ins_status ins_pipeline_finish(ins_context ctx) {
  ins_pipeline *P = ctx->pipe;
  if (!P) return INS_OK;
  ins_pipeline_enter(ctx);
  ins_err prev = {0};
  ins_status st = take_pending(P, &prev);
  if (st != INS_OK) ctx->err = prev;
  return st;
}

void ins_pipeline_destroy(ins_context ctx) {
  ins_pipeline *P = ctx->pipe;
  if (!P) return;
  ins_worker_destroy(&P->w); /* the step in flight finishes first */
  if (ctx->verbose >= 2 && ctx->rank == 0 && P->steps > 0)
    fprintf(stderr,
            "insitu: overlap: %lld output steps; per step %.4f s copying the solver's arrays and "
            "%.4f s waiting for the previous step on the caller's thread, %.4f s on the output "
            "thread (the first step on the caller's)\n",
            (long long)P->steps, P->t_copy / (double)P->steps, P->t_wait / (double)P->steps,
            (P->t_thread + P->t_thread1) / (double)P->steps);
  if (ctx->verbose >= 2 && ctx->rank == 0 && P->steps > 1)
    fprintf(stderr,
            "insitu: overlap: the first output step %.4f s copying (%ld page faults), %.4f s on "
            "the caller's thread; later ones %.4f s copying (%.0f page faults), %.4f s on the "
            "output thread (%.0f page faults) per step\n",
            P->t_copy1, P->f_copy1, P->t_thread1, (P->t_copy - P->t_copy1) / (double)(P->steps - 1),
            (double)P->f_copy / (double)(P->steps - 1), P->t_thread / (double)(P->steps - 1),
            (double)P->f_thread / (double)(P->steps - 1));
  if (ctx->verbose >= 2 && ctx->rank == 0 && P->steps > 1 && ctx->size > 1)
    fprintf(stderr,
            "insitu: overlap: later output steps: %.1f MPI operations per step on the output "
            "thread, %.4f s per step in them (sleeping between tests)\n",
            (double)P->mpi_calls / (double)(P->steps - 1),
            P->t_mpi / (double)(P->steps - 1));
  for (int c = 0; c < 3; c++) ins_free(P->bxyz[c].p);
  for (int b = 0; b < P->nblocks; b++) ins_free(P->bact[b].p);
  ins_free(P->bact);
  ins_free(P->uact);
  for (int i = 0; i < P->sf_cap; i++) {
    snapfield *s = &P->sf[i];
    for (int c = 0; c < 6; c++) ins_free(s->buf[c].p);
    if (s->bbuf)
      for (int k = 0; k < ctx->mesh.n_blocks * 6; k++) ins_free(s->bbuf[k].p);
    ins_free(s->bbuf);
    ins_free(s->blk);
  }
  ins_free(P->sf);
  ins_free(P);
  ctx->pipe = NULL;
}
