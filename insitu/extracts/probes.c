/*
 * extracts/probes.c -- the `probes` extract: time histories (paper, Fig. 9d).
 *
 * Probes sit at nodes (global node id), elements (global element id) or
 * points (located once, at the first step, by the inverse isoparametric map;
 * on a moving mesh a point probe then follows its element).  At its cadence
 * the extract evaluates the chosen fields at every probe, collects the values
 * of all ranks (each probe is owned by the lowest rank that holds it) and rank
 * 0 appends one row to the probe set's CSV file, flushed at once, so a run
 * that is killed keeps every row it had.  (This file is appended to as it
 * grows, so it does not go through the write-then-rename seam of io.c.)
 *
 * The history is kept in memory on every rank.  The dominant frequency of a
 * signal is the peak of its Lomb-Scargle periodogram (Lomb 1976, Scargle
 * 1982), which handles uneven sampling (a solver's variable time step)
 * without resampling: mean and linear trend removed, a grid of 5 frequencies
 * per 1/T from 1/T up to the Nyquist frequency of the median step, then the
 * peak refined by golden-section search on the periodogram itself.  At the end
 * of the run (extract destroy) rank 0 writes the frequencies to
 * <name>_frequency.csv, and warns through the rendering issue's aliasing check
 * (Eq. 17) when the probe cadence or the extract output cadence samples a
 * measured frequency too coarsely.
 */
#include "alloc.h"
#include "io.h"
#include "context.h"
#include "fields.h"
#include "probes.h"
#include "locate.h"
#include "periodogram.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>

/* ---------------------------------------------------------------- extract */

enum { AT_POINT, AT_NODE, AT_ELEM };

typedef struct probe {
  int kind;
  double x[3];           /* point */
  int64_t gid;           /* node or element global id */
  /* location on this rank */
  bool here;
  int64_t node;          /* local node */
  int block;             /* element: block and local index */
  int64_t elem;
  int64_t h;             /* hex of a point probe */
  int64_t nodes[8];
  double N[8];
  int nnodes;
} probe;

typedef struct probes {
  probe *p;
  int np;
  int ncol;              /* values per row */
  char **label;          /* ncol column labels */
  double min_samples;
  double analyze_after;
  bool located;
  int32_t *owner;
  double *row;           /* ncol */
  /* history: times and rows */
  double *t, *v;
  int64_t n, t_cap, v_cap;
  ins_append *csv;       /* rows land whole or not at all (io.c) */
  char *line;            /* one formatted row */
  int64_t line_cap;
  bool reported;         /* the _frequency.csv was written (or tried) */
  bool warned_outside;
  char path[1024];
  int64_t rows_written;
  int64_t csv_bytes;      /* counted into the context's bytes written */
  ins_context ctx;
  ins_field **fl;
  int alias_warnings;
  char alias_msg[512];
} probes;

static ins_status pb_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  probes *P = ins_calloc(1, sizeof *P);
  INS_CHECK(e, P, INS_ERR_NOMEM, "out of memory for probes '%s'", ex->name);
  ex->priv = P;
  P->ctx = ctx;
  if (ex->every == 0) ex->every = 1; /* time histories sample every step unless told */
  if (ex->nfields == 0)
    return ins_cfg_error(e, cfg, node, "probes need 'fields' (the fields to record)");
  if (ex->displacement_field)
    return ins_cfg_error(e, cfg, ins_cfg_get(node, "displacement_field"),
                         "displacement_field is not supported for probes");
  INS_TRY(ins_cfg_double(e, cfg, node, "min_samples", 10.0, 2.0, 1e9, &P->min_samples));
  INS_TRY(ins_cfg_double(e, cfg, node, "analyze_after", -INFINITY, -1e300, 1e300,
                         &P->analyze_after));
  ins_cfg_node *pts = ins_cfg_get(node, "points"), *nds = ins_cfg_get(node, "nodes"),
               *els = ins_cfg_get(node, "elements");
  int n = (pts ? pts->n : 0) + (nds ? nds->n : 0) + (els ? els->n : 0);
  if (n == 0)
    return ins_cfg_error(e, cfg, node, "probes need 'points', 'nodes' or 'elements'");
  P->p = ins_calloc((size_t)n, sizeof *P->p);
  INS_CHECK(e, P->p, INS_ERR_NOMEM, "out of memory for probes '%s'", ex->name);
  /* Probes are numbered in the order the lists appear in the file. */
  ins_cfg_node *all[3] = {pts, nds, els}, *lists[3];
  int kinds[3], nl = 0;
  for (int l = 0; l < 3; l++) {
    if (!all[l]) continue;
    int k = nl++;
    while (k > 0 && (lists[k - 1]->key_line > all[l]->key_line ||
                     (lists[k - 1]->key_line == all[l]->key_line &&
                      lists[k - 1]->key_col > all[l]->key_col))) {
      lists[k] = lists[k - 1];
      kinds[k] = kinds[k - 1];
      k--;
    }
    lists[k] = all[l];
    kinds[k] = l;
  }
  for (int o = 0; o < nl; o++) {
    int l = kinds[o];
    ins_cfg_node *L = lists[o];
    if (L->kind != INS_CFG_SEQ)
      return ins_cfg_error(e, cfg, L, l == 0 ? "expected a list of points [[x, y, z], ...]"
                                             : "expected a list of global ids");
    L->used = true;
    for (int i = 0; i < L->n; i++) {
      ins_cfg_node *c = L->child[i];
      probe *q = &P->p[P->np++];
      q->kind = l == 0 ? AT_POINT : l == 1 ? AT_NODE : AT_ELEM;
      if (l == 0) {
        if (c->kind != INS_CFG_SEQ || c->n != 3)
          return ins_cfg_error(e, cfg, c, "expected a point [x, y, z]");
        c->used = true;
        for (int d = 0; d < 3; d++) {
          char *end;
          ins_cfg_node *v = c->child[d];
          if (v->kind != INS_CFG_SCALAR || !v->value || !*v->value)
            return ins_cfg_error(e, cfg, v, "expected a number");
          q->x[d] = strtod(v->value, &end);
          if (*end || !isfinite(q->x[d]))
            return ins_cfg_error(e, cfg, v, "expected a finite number, got '%s'", v->value);
          v->used = true;
        }
      } else {
        char *end;
        if (c->kind != INS_CFG_SCALAR || !c->value || !*c->value)
          return ins_cfg_error(e, cfg, c, "expected a global id (an integer)");
        errno = 0;
        long long id = strtoll(c->value, &end, 10);
        if (*end || errno || id < 0)
          return ins_cfg_error(e, cfg, c, "expected a global id (an integer >= 0), got '%s'",
                               c->value);
        q->gid = id;
        c->used = true;
      }
    }
  }
  return INS_OK;
}

static const char *comp_suffix(int ncomp, int c) {
  static const char *v[3] = {"_x", "_y", "_z"};
  static const char *t[6] = {"_xx", "_yy", "_zz", "_xy", "_yz", "_xz"};
  return ncomp == 1 ? "" : ncomp == 3 ? v[c] : t[c];
}

static ins_status pb_prepare(ins_context ctx, ins_extract *ex) {
  probes *P = ex->priv;
  ins_err *e = &ctx->err;
  /* A commit retried after a failure prepares again: drop the earlier buffers. */
  if (P->label)
    for (int k = 0; k < P->ncol; k++) ins_free(P->label[k]);
  ins_free(P->label);
  ins_free(P->row);
  ins_free(P->owner);
  ins_free(P->fl);
  P->label = NULL;
  P->row = NULL;
  P->owner = NULL;
  P->ncol = 0;
  /* Column labels need the field shapes. */
  P->fl = ins_calloc((size_t)ex->nfields, sizeof *P->fl);
  INS_CHECK(e, P->fl, INS_ERR_NOMEM, "out of memory for probes '%s'", ex->name);
  int per = 0;
  for (int f = 0; f < ex->nfields; f++) {
    INS_TRY(ins_field_resolve(ctx, ex->fields[f], &P->fl[f]));
    per += P->fl[f]->ncomp;
  }
  P->ncol = per * P->np;
  P->label = ins_calloc((size_t)P->ncol, sizeof *P->label);
  P->row = ins_calloc((size_t)P->ncol + 1, sizeof *P->row);
  P->owner = ins_calloc((size_t)P->np, sizeof *P->owner);
  INS_CHECK(e, P->label && P->row && P->owner, INS_ERR_NOMEM, "out of memory for probes '%s'",
            ex->name);
  int k = 0;
  for (int i = 0; i < P->np; i++)
    for (int f = 0; f < ex->nfields; f++)
      for (int c = 0; c < P->fl[f]->ncomp; c++) {
        char buf[160];
        snprintf(buf, sizeof buf, "p%d_%s%s", i, ex->fields[f], comp_suffix(P->fl[f]->ncomp, c));
        P->label[k] = ins_strdup(buf);
        INS_CHECK(e, P->label[k], INS_ERR_NOMEM, "out of memory for probes '%s'", ex->name);
        k++;
      }
  P->located = false;
  return INS_OK;
}

/* Find the probes in this rank's part of the mesh.  Out of memory for the
 * search index is an error (the probes are located again next step), not a
 * probe outside the mesh. */
static ins_status locate_probes(ins_context ctx, probes *P) {
  const ins_mesh *m = &ctx->mesh;
  ins_locator L = {0};
  bool have_index = false;
  for (int i = 0; i < P->np; i++) {
    probe *q = &P->p[i];
    q->here = false;
    if (q->kind == AT_NODE) {
      for (int64_t n = 0; n < m->n_nodes && !q->here; n++)
        if (ins_node_gid(m, n) == q->gid) {
          q->here = true;
          q->node = n;
        }
    } else if (q->kind == AT_ELEM) {
      for (int b = 0; b < m->n_blocks && !q->here; b++)
        for (int64_t k = 0; k < m->blocks[b].n; k++)
          if (ins_block_gid(&m->blocks[b], k) == q->gid) {
            q->here = true;
            q->block = b;
            q->elem = k;
            q->nnodes = m->blocks[b].npe;
            for (int j = 0; j < q->nnodes; j++) {
              q->nodes[j] = ins_block_node(&m->blocks[b], k, j);
              q->N[j] = 1.0 / q->nnodes;
            }
            break;
          }
    } else {
      if (!have_index) {
        if (ins_loc_build(&ctx->err, m, &L) != INS_OK) {
          ins_loc_free(&L);
          return ctx->err.status;
        }
        have_index = true;
      }
      double xi[3];
      if (have_index && ins_loc_find(&L, m, NULL, q->x, &q->h, xi)) {
        double X[8][3];
        q->here = true;
        ins_loc_hex(m, q->h, q->nodes, X);
        ins_hex8_shape(xi, q->N);
        q->nnodes = 8;
        q->block = ins_loc_hex_block(m, q->h, &q->elem);
      }
    }
  }
  ins_loc_free(&L);
  return INS_OK;
}

static void sample(const probes *P, ins_extract *ex, const probe *q, double *out) {
  int k = 0;
  for (int f = 0; f < ex->nfields; f++) {
    const ins_field *fl = P->fl[f];
    for (int c = 0; c < fl->ncomp; c++, k++) {
      double v = NAN;
      if (fl->assoc == INS_NODAL) {
        if (q->kind == AT_NODE)
          v = ins_field_nodal_get(fl, q->node, c);
        else {
          v = 0;
          for (int j = 0; j < q->nnodes; j++) v += q->N[j] * ins_field_nodal_get(fl, q->nodes[j], c);
        }
      } else if (q->kind != AT_NODE) {
        v = ins_field_elem_get(fl, q->block, q->elem, c);
      }
      out[k] = v;
    }
  }
}

/* Append one formatted line to the CSV (whole or not at all). */
static ins_status csv_line(ins_context ctx, ins_extract *ex, probes *P, size_t n) {
  ins_err *e = &ctx->err;
  if (ins_append_write(e, P->csv, P->line, n) != INS_OK) {
    char why[sizeof e->msg];
    snprintf(why, sizeof why, "%s", e->msg);
    return INS_ERR(e, INS_ERR_IO, "probes '%s': %s (the row of step %lld is not in the file; "
                   "the next rows are tried)", ex->name, why, (long long)ctx->step);
  }
  return INS_OK;
}

/* Format into P->line (grown as needed); returns the length or -1. */
static long line_printf(ins_err *e, probes *P, long at, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
static long line_printf(ins_err *e, probes *P, long at, const char *fmt, ...) {
  if (at < 0) return -1;
  for (;;) {
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(P->line ? P->line + at : NULL, P->line ? (size_t)(P->line_cap - at) : 0,
                      fmt, ap);
    va_end(ap);
    if (n < 0) return -1;
    if (P->line && at + n < P->line_cap) return at + n;
    if (ins_reserve(e, (void **)&P->line, &P->line_cap, 2 * (at + n + 64), 1) != INS_OK)
      return -1;
  }
}

static ins_status open_csv(ins_context ctx, ins_extract *ex, probes *P) {
  ins_err *e = &ctx->err;
  const char *dir = ctx->out_dir[0] ? ctx->out_dir : ".";
  INS_TRY(ins_mkdir_p(e, dir));
  INS_CHECK(e, snprintf(P->path, sizeof P->path, "%s/%s.csv", dir, ex->name) < (int)sizeof P->path,
            INS_ERR_ARG, "probe file name too long");
  long n = line_printf(e, P, 0, "step,time");
  for (int k = 0; k < P->ncol; k++) n = line_printf(e, P, n, ",%s", P->label[k]);
  n = line_printf(e, P, n, "\n");
  INS_CHECK(e, n >= 0, INS_ERR_NOMEM, "probes '%s': out of memory formatting the header", ex->name);
  INS_TRY(ins_append_open(e, P->path, &P->csv));
  ins_status st = csv_line(ctx, ex, P, (size_t)n);
  if (st != INS_OK) ins_append_close(&P->csv); /* the header first, next time */
  return st;
}

static ins_status pb_run(ins_context ctx, ins_extract *ex) {
  probes *P = ex->priv;
  ins_err *e = &ctx->err;
  P->ctx = ctx;
  ins_status st = INS_OK;
  for (int f = 0; f < ex->nfields && st == INS_OK; f++)
    st = ins_field_resolve(ctx, ex->fields[f], &P->fl[f]);
  /* Location once; every rank takes part in the ownership agreement. */
  bool locate = !P->located;
  if (locate) {
    if (st == INS_OK) st = locate_probes(ctx, P);
    for (int i = 0; i < P->np; i++)
      P->owner[i] = st == INS_OK && P->p[i].here ? ctx->rank : INT_MAX;
    if (ctx->size > 1 && ins_mpi_allreduce(MPI_IN_PLACE, P->owner, P->np, MPI_INT32_T, MPI_MIN,
                                       ctx->comm) != MPI_SUCCESS)
      return INS_CTX_ERR(ctx, INS_ERR_MPI, "probes '%s': MPI_Allreduce failed", ex->name);
  }
  int per = P->np > 0 ? P->ncol / P->np : 0;
  memset(P->row, 0, (size_t)P->ncol * sizeof *P->row);
  for (int i = 0; i < P->np && st == INS_OK; i++)
    if (P->owner[i] == ctx->rank) sample(P, ex, &P->p[i], P->row + i * per);
  int bad = st != INS_OK, any_bad = 0;
  if (ins_mpi_allreduce(&bad, &any_bad, 1, MPI_INT, MPI_MAX, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "probes '%s': MPI_Allreduce failed", ex->name);
  if (any_bad) return st;
  if (locate) P->located = true; /* only once every rank found its probes */
  if (locate && !P->warned_outside) {
    char list[400];
    int nout = 0;
    size_t at = 0;
    list[0] = 0;
    for (int i = 0; i < P->np; i++) {
      if (P->owner[i] != INT_MAX) continue;
      const probe *q = &P->p[i];
      if (at + 80 < sizeof list) {
        int w = q->kind == AT_POINT
                    ? snprintf(list + at, sizeof list - at, "%s%d at (%g, %g, %g)", nout ? ", " : "",
                               i + 1, q->x[0], q->x[1], q->x[2])
                    : snprintf(list + at, sizeof list - at, "%s%d (%s global id %lld)",
                               nout ? ", " : "", i + 1, q->kind == AT_NODE ? "node" : "element",
                               (long long)q->gid);
        at += w > 0 ? (size_t)w : 0;
      }
      nout++;
    }
    P->warned_outside = true;
    if (nout)
      ins_warn(ctx,
               "probes '%s': %d probe%s outside the mesh (found on no rank): %s; %s columns are NaN",
               ex->name, nout, nout > 1 ? "s" : "", list, nout > 1 ? "their" : "its");
  }
  if (ctx->size > 1 && ins_mpi_allreduce(MPI_IN_PLACE, P->row, P->ncol, MPI_DOUBLE, MPI_SUM,
                                     ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "probes '%s': MPI_Allreduce of values failed", ex->name);
  for (int i = 0; i < P->np; i++)
    if (P->owner[i] == INT_MAX)
      for (int k = 0; k < per; k++) P->row[i * per + k] = NAN;
  /* History (every rank), then the CSV row (rank 0). */
  if (P->n > 0 && !(ctx->time > P->t[P->n - 1])) {
    /* A repeated or earlier time (a restart): the history starts again. */
    P->n = 0;
  }
  INS_TRY(ins_reserve(e, (void **)&P->t, &P->t_cap, P->n + 1, sizeof *P->t));
  INS_TRY(ins_reserve(e, (void **)&P->v, &P->v_cap, (P->n + 1) * P->ncol, sizeof *P->v));
  P->t[P->n] = ctx->time;
  memcpy(P->v + P->n * P->ncol, P->row, (size_t)P->ncol * sizeof *P->row);
  P->n++;
  if (ctx->rank != 0) return INS_OK;
  if (!P->csv) INS_TRY(open_csv(ctx, ex, P));
  long len = line_printf(e, P, 0, "%lld,%.17g", (long long)ctx->step, ctx->time);
  for (int k = 0; k < P->ncol; k++) len = line_printf(e, P, len, ",%.17g", P->row[k]);
  len = line_printf(e, P, len, "\n");
  INS_CHECK(e, len >= 0, INS_ERR_NOMEM, "probes '%s': out of memory formatting a row", ex->name);
  INS_TRY(csv_line(ctx, ex, P, (size_t)len));
  int64_t pos = ins_append_size(P->csv);
  if (pos > P->csv_bytes) {
    ctx->stats.bytes_written += pos - P->csv_bytes;
    P->csv_bytes = pos;
  }
  P->rows_written++;
  return INS_OK;
}

/* Frequency of column k from the history (times after analyze_after). */
static ins_status column_frequency(ins_err *e, const probes *P, int k, double *hz, double *power) {
  int64_t first = 0;
  while (first < P->n && P->t[first] < P->analyze_after) first++;
  int64_t n = P->n - first;
  INS_CHECK(e, n >= 8, INS_ERR_STATE, "probe signal '%s' has %lld samples; at least 8 are needed",
            P->label[k], (long long)n);
  double *y = ins_malloc((size_t)n * sizeof *y);
  INS_CHECK(e, y, INS_ERR_NOMEM, "out of memory");
  for (int64_t j = 0; j < n; j++) y[j] = P->v[(first + j) * P->ncol + k];
  ins_status st = ins_probe_frequency(e, P->t + first, y, n, hz, power);
  ins_free(y);
  return st;
}

/* Signals whose dominant frequency (a strong peak: a noise peak says nothing
 * about aliasing) gets fewer than min_samples samples per period at the
 * probe's cadence -- the rendering issue's aliasing check (Eq. 17).  Warns
 * (rank 0, verbose >= 1) and, when f is not NULL, writes one CSV row per
 * signal.  Returns the number of under-sampled signals. */
static int scan_signals(probes *P, ins_extract *ex, ins_file *f, bool *ok) {
  ins_context ctx = P->ctx;
  if (P->n < 8) return 0;
  double dt = (P->t[P->n - 1] - P->t[0]) / (double)(P->n - 1);
  int n_alias = 0;
  ins_err e = {0};
  for (int k = 0; k < P->ncol; k++) {
    double hz, pw;
    if (column_frequency(&e, P, k, &hz, &pw) != INS_OK) continue;
    double samples, need;
    bool alias = ins_alias_check(hz, dt, P->min_samples, &samples, &need) && pw > 0.2;
    if (f && *ok)
      *ok = ins_file_printf(&e, f, "%s,%.10g,%.6g,%lld,%.4g\n", P->label[k], hz, pw,
                            (long long)P->n, samples) == INS_OK;
    if (ctx->verbose >= 2 && ctx->rank == 0 && f)
      fprintf(stderr, "insitu: probes '%s': %s: dominant frequency %.6g\n", ex->name,
              P->label[k], hz);
    if (!alias) continue;
    n_alias++;
    snprintf(P->alias_msg, sizeof P->alias_msg,
             "probes '%s': temporal aliasing: %s has a dominant frequency %.4g but is sampled "
             "every %.4g time units, %.3g samples per period; at least %.3g are needed, i.e. "
             "a sampling interval of %.4g or less (Eq. 17)",
             ex->name, P->label[k], hz, dt, samples, P->min_samples, need);
    ins_warn(ctx, "%s", P->alias_msg);
  }
  P->alias_warnings = n_alias;
  return n_alias;
}

int ins_probe_check_aliasing(ins_extract *ex) {
  if (!ex || ex->ops != &ins_extract_probes_ops || !ex->priv) return 0;
  probes *P = ex->priv;
  return scan_signals(P, ex, NULL, NULL);
}

/* End of run: <name>_frequency.csv on rank 0, aliasing warnings.  A file
 * that cannot be written is reported (INS_ERR_IO, in ctx->err). */
static ins_status report(ins_context ctx, probes *P, ins_extract *ex) {
  if (P->reported) return INS_OK;
  P->reported = true;
  if (!ctx || ctx->rank != 0 || P->n < 8) return INS_OK;
  P->ctx = ctx;
  char path[1100];
  const char *dir = ctx->out_dir[0] ? ctx->out_dir : ".";
  snprintf(path, sizeof path, "%s/%s_frequency.csv", dir, ex->name);
  ins_err e = {0};
  ins_file *f = NULL;
  bool ok = ins_mkdir_p(&e, dir) == INS_OK && ins_file_open(&e, path, &f) == INS_OK &&
            ins_file_printf(&e, f, "signal,frequency,power,samples,samples_per_period\n") == INS_OK;
  scan_signals(P, ex, f, &ok);
  if (f) {
    if (ok)
      ok = ins_file_commit(&e, &f, NULL) == INS_OK;
    else
      ins_file_abort(&f);
  }
  if (ok) return INS_OK;
  return INS_CTX_ERR(ctx, e.status == INS_OK ? INS_ERR_IO : e.status,
                     "probes '%s': %s could not be written: %s", ex->name, path,
                     e.msg[0] ? e.msg : "unknown error");
}

ins_status ins_probe_report(ins_context ctx, ins_extract *ex) {
  if (!ex || ex->ops != &ins_extract_probes_ops || !ex->priv) return INS_OK;
  return report(ctx, ex->priv, ex);
}

static void pb_destroy(ins_extract *ex) {
  probes *P = ex->priv;
  if (!P) return;
  report(P->ctx, P, ex); /* if destroy did not (an extract freed on its own) */
  ins_append_close(&P->csv);
  ins_free(P->line);
  if (P->label)
    for (int k = 0; k < P->ncol; k++) ins_free(P->label[k]);
  ins_free(P->label);
  ins_free(P->p);
  ins_free(P->owner);
  ins_free(P->row);
  ins_free(P->t);
  ins_free(P->v);
  ins_free(P->fl);
  ins_free(P);
  ex->priv = NULL;
}

const ins_extract_ops ins_extract_probes_ops = {
    .type = "probes",
    .parse = pb_parse,
    .prepare = pb_prepare,
    .run = pb_run,
    .destroy = pb_destroy,
    .collective = true,
    .writes_vtk = false,
};

/* The dominant frequency of signal `index` of probe set `probe_set` (the
 * public ins_get_probe_frequency, runtime/context.c). */
ins_status ins_probes_frequency(ins_context ctx, const char *probe_set, int index, double *hz) {
  INS_CHECK(&ctx->err, probe_set && hz, INS_ERR_ARG, "ins_get_probe_frequency: NULL argument");
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_extract *ex = &ctx->extracts[i];
    if (strcmp(ex->name, probe_set) != 0) continue;
    INS_CHECK(&ctx->err, ex->ops == &ins_extract_probes_ops && ex->priv, INS_ERR_ARG,
              "ins_get_probe_frequency: extract '%s' is not a probe set", probe_set);
    probes *P = ex->priv;
    INS_CHECK(&ctx->err, P->label && index >= 0 && index < P->ncol, INS_ERR_ARG,
              "ins_get_probe_frequency: probe set '%s' has %d signals, no signal %d", probe_set,
              P->ncol, index);
    return column_frequency(&ctx->err, P, index, hz, NULL);
  }
  return INS_CTX_ERR(ctx, INS_ERR_ARG, "ins_get_probe_frequency: no extract named '%s'",
                     probe_set);
}

/* The latest sample of the signal labelled `label` of a probe set (the CSV
 * column name): *v is NaN before the first sample.  INS_ERR_ARG: not a probe
 * set or no such signal (known after the mesh commit). */
ins_status ins_probes_signal(ins_extract *ex, const char *label, double *v) {
  *v = NAN;
  if (ex->ops != &ins_extract_probes_ops || !ex->priv) return INS_ERR_ARG;
  probes *P = ex->priv;
  if (!P->label) return INS_ERR_ARG;
  for (int k = 0; k < P->ncol; k++)
    if (strcmp(P->label[k], label) == 0) {
      if (P->n > 0) *v = P->v[(P->n - 1) * P->ncol + k];
      return INS_OK;
    }
  return INS_ERR_ARG;
}
