/*
 * queries.c -- per-step queries: reductions over the elements of the mesh, a
 * material or a box, or the latest sample of a probe signal; their time
 * history as <output.dir>/queries.csv and as plots (PNG).
 *
 * A field's value on an element is the element's value (element fields) or
 * the mean of its nodes' values (nodal fields), so every element counts once
 * whatever the partition.  Only active elements enter min/max/mean/sum/
 * integral/counts; failed_count and failed_fraction count the inactive ones
 * among all elements of the domain.  integral weighs each element by its
 * measure in the current coordinates: volume of a hex, area of a shell,
 * length of a beam (name a material to integrate over one kind).
 *
 * The ranks' partial results are combined by two reductions per step (sums
 * and counts; minima and maxima) and rank 0's result is broadcast, so every
 * rank holds the very same doubles and triggers decide the same everywhere.
 */
#include "alloc.h"
#include "io.h"
#include "fields.h"
#include "mesh.h"
#include "probes.h"
#include "queries.h"
#include "render.h"
#include <errno.h>
#include <math.h>
#include <stdlib.h>

static const char *const REDUCE_WORDS[] = {"min",          "max",         "mean",
                                           "sum",          "integral",    "count_above",
                                           "count_below",  "failed_count", "failed_fraction",
                                           "probe",        NULL};

bool ins_queries_active(ins_context ctx) {
  return ctx->queries && (ctx->queries->nq > 0 || ctx->queries->nt > 0);
}

ins_status ins_queries_add(ins_context ctx, const ins_query *q, int *index) {
  ins_queries *Q = ctx->queries;
  for (int i = 0; i < Q->nq; i++)
    if (strcmp(Q->q[i].name, q->name) == 0) {
      *index = i;
      return INS_OK;
    }
  if (Q->nq == Q->qcap) {
    int cap = Q->qcap ? 2 * Q->qcap : 8;
    ins_query *n = ins_realloc(Q->q, (size_t)cap * sizeof *n);
    INS_CHECK(&ctx->err, n, INS_ERR_NOMEM, "out of memory for the queries");
    Q->q = n;
    Q->qcap = cap;
  }
  Q->q[Q->nq] = *q;
  Q->q[Q->nq].hist = NULL;
  *index = Q->nq++;
  return INS_OK;
}

static ins_status parse_query(ins_context ctx, ins_cfg_node *n, ins_query *q) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (n->kind != INS_CFG_MAP)
    return ins_cfg_error(e, cfg, n, "expected a map (reduce:, field:, material:, box:, probe:)");
  memset(q, 0, sizeof *q);
  q->node = n;
  q->material = -1;
  q->probe = -1;
  if (strlen(n->key) >= sizeof q->name)
    return ins_cfg_error(e, cfg, n, "query name longer than %d characters", INS_NAME_MAX - 1);
  snprintf(q->name, sizeof q->name, "%s", n->key);
  const char *probe = NULL;
  INS_TRY(ins_cfg_string(e, cfg, n, "probe", NULL, &probe));
  INS_TRY(ins_cfg_enum(e, cfg, n, "reduce", REDUCE_WORDS, probe ? Q_PROBE : -1, &q->reduce));
  if (q->reduce < 0) return ins_cfg_error(e, cfg, n, "a query needs 'reduce' (or 'probe')");
  if (q->reduce == Q_PROBE) {
    if (!probe) return ins_cfg_error(e, cfg, ins_cfg_get(n, "reduce"), "reduce: probe needs 'probe: NAME'");
    for (int i = 0; i < ctx->n_extracts; i++)
      if (strcmp(ctx->extracts[i].name, probe) == 0) q->probe = i;
    ins_cfg_node *pn = ins_cfg_get(n, "probe");
    if (q->probe < 0 || ctx->extracts[q->probe].ops != &ins_extract_probes_ops)
      return ins_cfg_error(e, cfg, pn, "no probes extract named '%s'", probe);
    const char *sig = NULL;
    INS_TRY(ins_cfg_string(e, cfg, n, "signal", NULL, &sig));
    if (!sig || strlen(sig) >= sizeof q->signal)
      return ins_cfg_error(e, cfg, n,
                           "a probe query needs 'signal': a column of the probe set's CSV "
                           "(e.g. p0_velocity_y)");
    snprintf(q->signal, sizeof q->signal, "%s", sig);
  } else if (probe) {
    return ins_cfg_error(e, cfg, ins_cfg_get(n, "probe"), "'probe' goes with reduce: probe");
  }
  if (q->reduce <= Q_COUNT_BELOW) {
    const char *f = NULL;
    INS_TRY(ins_cfg_string(e, cfg, n, "field", NULL, &f));
    if (!f || !f[0] || strlen(f) >= sizeof q->field)
      return ins_cfg_error(e, cfg, n, "reduce: %s needs 'field' (a scalar, e.g. velocity_magnitude)",
                           REDUCE_WORDS[q->reduce]);
    snprintf(q->field, sizeof q->field, "%s", f);
  }
  if (q->reduce == Q_COUNT_ABOVE || q->reduce == Q_COUNT_BELOW) {
    if (!ins_cfg_get(n, "value"))
      return ins_cfg_error(e, cfg, n, "reduce: %s needs 'value'", REDUCE_WORDS[q->reduce]);
    INS_TRY(ins_cfg_double(e, cfg, n, "value", 0, -1e300, 1e300, &q->value_above));
  }
  if (q->reduce != Q_PROBE) {
    long mat = -1;
    INS_TRY(ins_cfg_int(e, cfg, n, "material", -1, -1, 2147483647L, &mat));
    q->material = (int)mat;
    ins_cfg_node *box = ins_cfg_get(n, "box");
    if (box) {
      if (box->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, box, "expected {min: [x,y,z], max: [x,y,z]}");
      int k = 0;
      if (!ins_cfg_get(box, "min") || !ins_cfg_get(box, "max"))
        return ins_cfg_error(e, cfg, box, "a box needs 'min' and 'max'");
      INS_TRY(ins_cfg_doubles(e, cfg, box, "min", 3, 3, q->lo, &k));
      INS_TRY(ins_cfg_doubles(e, cfg, box, "max", 3, 3, q->hi, &k));
      for (int c = 0; c < 3; c++)
        if (!(q->lo[c] <= q->hi[c])) return ins_cfg_error(e, cfg, box, "box: min must not exceed max");
      q->box = true;
    }
  }
  return INS_OK;
}

static ins_status parse_plot(ins_context ctx, ins_cfg_node *n, ins_plot *p) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  ins_queries *Q = ctx->queries;
  if (n->kind != INS_CFG_MAP)
    return ins_cfg_error(e, cfg, n, "expected a map (queries:, every:, path:, title:, image:)");
  snprintf(p->name, sizeof p->name, "%.*s", INS_NAME_MAX - 1, n->key);
  const char **names = NULL;
  int nn = 0;
  INS_TRY(ins_cfg_strings(e, cfg, n, "queries", &names, &nn));
  ins_cfg_node *qn = ins_cfg_get(n, "queries");
  if (nn == 0) {
    ins_free(names);
    return ins_cfg_error(e, cfg, qn ? qn : n, "a plot needs 'queries' (the query names to draw)");
  }
  p->q = ins_calloc((size_t)nn, sizeof *p->q);
  if (!p->q) ins_free(names);
  INS_CHECK(e, p->q, INS_ERR_NOMEM, "out of memory for plot '%s'", p->name);
  for (int i = 0; i < nn; i++) {
    p->q[i] = -1;
    for (int k = 0; k < Q->nq; k++)
      if (strcmp(Q->q[k].name, names[i]) == 0) p->q[i] = k;
    if (p->q[i] < 0) {
      ins_status st = ins_cfg_error(e, cfg, qn->kind == INS_CFG_SEQ ? qn->child[i] : qn,
                                    "no query named '%s'", names[i]);
      ins_free(names);
      return st;
    }
  }
  p->nq = nn;
  ins_free(names);
  INS_TRY(ins_cfg_int(e, cfg, n, "every", 0, 0, 1000000000, &p->every));
  const char *path = NULL, *title = NULL;
  INS_TRY(ins_cfg_string(e, cfg, n, "path", NULL, &path));
  INS_TRY(ins_cfg_string(e, cfg, n, "title", NULL, &title));
  if (path && (strlen(path) == 0 || strlen(path) > 400 || path[0] == '/' || strstr(path, "..")))
    return ins_cfg_error(e, cfg, ins_cfg_get(n, "path"),
                         "a plot path is a file name under output.dir (no '..', 1..400 characters)");
  if (path) snprintf(p->path, sizeof p->path, "%s/%s", ctx->out_dir, path);
  else snprintf(p->path, sizeof p->path, "%s/%s.png", ctx->out_dir, p->name);
  snprintf(p->title, sizeof p->title, "%s", title ? title : p->name);
  long w = 800, h = 400;
  ins_cfg_node *img = ins_cfg_get(n, "image");
  if (img) {
    if (img->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, img, "expected {width: W, height: H}");
    INS_TRY(ins_cfg_int(e, cfg, img, "width", 800, 160, 8192, &w));
    INS_TRY(ins_cfg_int(e, cfg, img, "height", 400, 120, 8192, &h));
  }
  p->width = (int)w;
  p->height = (int)h;
  return INS_OK;
}

ins_status ins_queries_parse(ins_context ctx, ins_cfg_node *root) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  ins_cfg_node *qs = ins_cfg_get(root, "queries"), *ps = ins_cfg_get(root, "plots"),
               *ts = ins_cfg_get(root, "triggers");
  if (!qs && !ps && !ts) return INS_OK;
  ctx->queries = ins_calloc(1, sizeof *ctx->queries);
  INS_CHECK(e, ctx->queries, INS_ERR_NOMEM, "out of memory for the queries");
  ins_queries *Q = ctx->queries;
  if (qs) {
    if (qs->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, qs, "expected a map of query name -> query");
    for (int i = 0; i < qs->n; i++) {
      ins_query q;
      INS_TRY(parse_query(ctx, qs->child[i], &q));
      int idx;
      INS_TRY(ins_queries_add(ctx, &q, &idx));
    }
  }
  INS_TRY(ins_triggers_parse(ctx, root)); /* may add queries named in conditions */
  if (ps) {
    if (ps->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, ps, "expected a map of plot name -> plot");
    Q->p = ins_calloc((size_t)(ps->n ? ps->n : 1), sizeof *Q->p);
    INS_CHECK(e, Q->p, INS_ERR_NOMEM, "out of memory for the plots");
    for (int i = 0; i < ps->n; i++) {
      Q->np = i + 1;
      INS_TRY(parse_plot(ctx, ps->child[i], &Q->p[i]));
    }
  }
  Q->values = ins_calloc((size_t)Q->nq + 2, sizeof *Q->values);
  INS_CHECK(e, Q->values, INS_ERR_NOMEM, "out of memory for the queries");
  return INS_OK;
}

ins_status ins_queries_prepare(ins_context ctx) {
  ins_queries *Q = ctx->queries;
  if (!Q || Q->prepared) return INS_OK;
  Q->prepared = true;
  for (int i = 0; i < Q->nq; i++) {
    ins_query *q = &Q->q[i];
    ins_err tmp = {0};
    char where[1100] = "";
    if (q->field[0]) {
      if (!ins_field_known(ctx, q->field)) {
        q->broken = true;
        if (q->node)
          ins_cfg_error(&tmp, &ctx->cfg, ins_cfg_get(q->node, "field") ? ins_cfg_get(q->node, "field") : q->node,
                        "no field '%s' (registered or derived); query '%s' is NaN", q->field, q->name);
        else
          snprintf(tmp.msg, sizeof tmp.msg, "%s: no field '%s' (registered or derived); it is NaN",
                   q->name, q->field);
        snprintf(where, sizeof where, "%s", tmp.msg);
      } else {
        ins_status st = ins_extract_need_field(ctx, q->field);
        if (st != INS_OK) return st;
      }
    }
    if (where[0]) ins_warn(ctx, "%s", where);
  }
  return INS_OK;
}

/* ---------------------------------------------------------------- evaluation */

static double hex_volume(const ins_mesh *m, const int64_t nd[8]) {
  /* six tetrahedra around the diagonal 0-6 */
  static const int T[6][4] = {{0, 1, 2, 6}, {0, 2, 3, 6}, {0, 3, 7, 6},
                              {0, 7, 4, 6}, {0, 4, 5, 6}, {0, 5, 1, 6}};
  double p[8][3], v = 0;
  for (int j = 0; j < 8; j++) ins_node_xyz(m, nd[j], p[j]);
  for (int t = 0; t < 6; t++) {
    const double *a = p[T[t][0]], *b = p[T[t][1]], *c = p[T[t][2]], *d = p[T[t][3]];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double z[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
    v += (u[0] * (w[1] * z[2] - w[2] * z[1]) - u[1] * (w[0] * z[2] - w[2] * z[0]) +
          u[2] * (w[0] * z[1] - w[1] * z[0])) / 6.0;
  }
  return fabs(v);
}

static double tri_area(const double *a, const double *b, const double *c) {
  double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  double x = u[1] * w[2] - u[2] * w[1], y = u[2] * w[0] - u[0] * w[2], z = u[0] * w[1] - u[1] * w[0];
  return 0.5 * sqrt(x * x + y * y + z * z);
}

static double measure(const ins_mesh *m, const ins_block *bk, int64_t k) {
  int64_t nd[8];
  for (int j = 0; j < bk->npe; j++) nd[j] = ins_block_node(bk, k, j);
  if (bk->type == INS_HEX8) return hex_volume(m, nd);
  double p[4][3];
  for (int j = 0; j < bk->npe; j++) ins_node_xyz(m, nd[j], p[j]);
  if (bk->type == INS_QUAD4) return tri_area(p[0], p[1], p[2]) + tri_area(p[0], p[2], p[3]);
  double d[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
  return sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

static bool in_box(const ins_mesh *m, const ins_block *bk, int64_t k, const ins_query *q) {
  double c[3] = {0, 0, 0};
  for (int j = 0; j < bk->npe; j++) {
    double p[3];
    ins_node_xyz(m, ins_block_node(bk, k, j), p);
    for (int d = 0; d < 3; d++) c[d] += p[d] / bk->npe;
  }
  for (int d = 0; d < 3; d++)
    if (c[d] < q->lo[d] || c[d] > q->hi[d]) return false;
  return true;
}

/* This rank's part: sums[4] = {sum, count, failed, total}, mm[2] = {min, -max}. */
static void local_part(ins_context ctx, const ins_query *q, const ins_field *f, double sums[4],
                       double mm[2]) {
  const ins_mesh *m = &ctx->mesh;
  sums[0] = sums[1] = sums[2] = sums[3] = 0;
  mm[0] = mm[1] = INFINITY;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    for (int64_t k = 0; k < bk->n; k++) {
      if (q->material >= 0 && ins_block_material(bk, k) != q->material) continue;
      if (q->box && !in_box(m, bk, k, q)) continue;
      bool active = ins_block_active(bk, k);
      sums[3] += 1;
      if (!active) sums[2] += 1;
      if (!f || !active) continue;
      double v;
      if (f->assoc == INS_ELEMENT) {
        v = ins_field_elem_get(f, b, k, 0);
      } else {
        v = 0;
        for (int j = 0; j < bk->npe; j++) v += ins_field_nodal_get(f, ins_block_node(bk, k, j), 0);
        v /= bk->npe;
      }
      if (!isfinite(v)) continue;
      switch (q->reduce) {
      case Q_MIN: case Q_MAX: case Q_MEAN: case Q_SUM:
        sums[0] += v;
        sums[1] += 1;
        if (v < mm[0]) mm[0] = v;
        if (-v < mm[1]) mm[1] = -v;
        break;
      case Q_INTEGRAL:
        sums[0] += v * measure(m, bk, k);
        sums[1] += 1;
        break;
      case Q_COUNT_ABOVE: if (v > q->value_above) sums[0] += 1; break;
      case Q_COUNT_BELOW: if (v < q->value_above) sums[0] += 1; break;
      default: break;
      }
    }
  }
}

static ins_status write_plot(ins_context ctx, const ins_plot *p) {
  ins_queries *Q = ctx->queries;
  ins_err *e = &ctx->err;
  ins_plot_series s[16];
  int ns = p->nq < 16 ? p->nq : 16;
  for (int i = 0; i < ns; i++)
    s[i] = (ins_plot_series){Q->q[p->q[i]].name, Q->hist_t, Q->q[p->q[i]].hist, Q->nhist};
  ins_font *font = NULL;
  ins_image img = {0};
  int px = p->height / 28 > 11 ? p->height / 28 : 11;
  ins_status st = ins_font_open(e, NULL, px, &font);
  if (st == INS_OK) st = ins_image_resize(e, &img, p->width, p->height);
  if (st == INS_OK) st = ins_plot_draw(e, font, &img, p->title, "time", s, ns);
  int64_t bytes = 0;
  if (st == INS_OK) st = ins_recorder_mkdir_for(e, p->path);
  if (st == INS_OK) st = ins_png_write(e, p->path, &img, &bytes);
  ctx->stats.bytes_written += bytes;
  ins_image_free(&img);
  ins_font_close(&font);
  return st;
}

static ins_status write_csv_row(ins_context ctx) {
  ins_queries *Q = ctx->queries;
  ins_err *e = &ctx->err;
  if (!Q->csv) {
    char path[1100];
    snprintf(path, sizeof path, "%s/queries.csv", ctx->out_dir);
    INS_TRY(ins_mkdir_p(e, ctx->out_dir));
    Q->csv = fopen(path, "w");
    INS_CHECK(e, Q->csv, INS_ERR_IO, "queries: cannot create %s: %s", path, strerror(errno));
    fprintf(Q->csv, "step,time");
    for (int i = 0; i < Q->nq; i++) {
      /* a name made from a trigger's condition, e.g. max(plastic_strain), is quoted */
      bool quote = strpbrk(Q->q[i].name, ",\"() ") != NULL;
      fprintf(Q->csv, quote ? ",\"%s\"" : ",%s", Q->q[i].name);
    }
    fprintf(Q->csv, "\n");
  }
  int r = fprintf(Q->csv, "%lld,%.17g", (long long)ctx->step, ctx->time);
  for (int i = 0; i < Q->nq && r >= 0; i++) r = fprintf(Q->csv, ",%.17g", Q->q[i].value);
  if (r >= 0) r = fprintf(Q->csv, "\n");
  if (r < 0 || fflush(Q->csv) != 0)
    return INS_ERR(e, INS_ERR_IO, "queries: writing queries.csv: %s", strerror(errno));
  long pos = ftell(Q->csv);
  if (pos > Q->csv_bytes) {
    ctx->stats.bytes_written += pos - Q->csv_bytes;
    Q->csv_bytes = pos;
  }
  return INS_OK;
}

ins_status ins_queries_evaluate(ins_context ctx) {
  ins_queries *Q = ctx->queries;
  if (!Q || Q->nq == 0) {
    if (Q) {
      Q->values[0] = (double)ctx->step;
      Q->values[1] = ctx->time;
    }
    return INS_OK;
  }
  ins_err *e = &ctx->err;
  int nq = Q->nq;
  double *buf = ins_malloc((size_t)nq * 6 * sizeof *buf);
  int ok = buf != NULL, all_ok = 0;
  if (ins_mpi_allreduce(&ok, &all_ok, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS) {
    ins_free(buf);
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "queries: MPI_Allreduce failed");
  }
  if (!all_ok) {
    ins_free(buf);
    return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "queries: out of memory on a rank");
  }
  double *sums = buf, *mm = buf + 4 * nq;
  for (int i = 0; i < nq; i++) {
    ins_query *q = &Q->q[i];
    ins_field *f = NULL;
    sums[4 * i] = sums[4 * i + 1] = sums[4 * i + 2] = sums[4 * i + 3] = 0;
    mm[2 * i] = mm[2 * i + 1] = INFINITY;
    if (q->reduce == Q_PROBE || q->broken) continue;
    if (q->field[0] && (ins_field_resolve(ctx, q->field, &f) != INS_OK || f->ncomp != 1)) {
      f = NULL; /* every rank knows the same fields: the same decision */
      q->broken = true;
      ins_warn(ctx, "query '%s': field '%s' %s; the query is NaN from now on", q->name, q->field,
               f ? "is not a scalar (name a component, e.g. velocity_x or velocity_magnitude)"
                 : "cannot be read");
      continue;
    }
    local_part(ctx, q, f, sums + 4 * i, mm + 2 * i);
  }
  ins_status st = INS_OK;
  if (ctx->size > 1 &&
      (ins_mpi_allreduce(MPI_IN_PLACE, sums, 4 * nq, MPI_DOUBLE, MPI_SUM, ctx->comm) != MPI_SUCCESS ||
       ins_mpi_allreduce(MPI_IN_PLACE, mm, 2 * nq, MPI_DOUBLE, MPI_MIN, ctx->comm) != MPI_SUCCESS))
    st = INS_CTX_ERR(ctx, INS_ERR_MPI, "queries: MPI_Allreduce of the reductions failed");
  if (st == INS_OK) {
    for (int i = 0; i < nq; i++) {
      ins_query *q = &Q->q[i];
      const double *s = sums + 4 * i;
      double v = NAN;
      switch (q->reduce) {
      case Q_MIN: v = s[1] > 0 ? mm[2 * i] : NAN; break;
      case Q_MAX: v = s[1] > 0 ? -mm[2 * i + 1] : NAN; break;
      case Q_MEAN: v = s[1] > 0 ? s[0] / s[1] : NAN; break;
      case Q_SUM: case Q_INTEGRAL: case Q_COUNT_ABOVE: case Q_COUNT_BELOW: v = s[0]; break;
      case Q_FAILED_COUNT: v = s[2]; break;
      case Q_FAILED_FRACTION: v = s[3] > 0 ? s[2] / s[3] : NAN; break;
      case Q_PROBE:
        /* every rank keeps the probe history (probes.c): the same value everywhere */
        if (ins_probes_signal(&ctx->extracts[q->probe], q->signal, &v) != INS_OK && !q->broken) {
          q->broken = true;
          ins_err tmp = {0};
          ins_cfg_error(&tmp, &ctx->cfg, ins_cfg_get(q->node, "signal"),
                        "probe set '%s' has no signal '%s' (the column names of %s.csv); "
                        "query '%s' is NaN",
                        ctx->extracts[q->probe].name, q->signal, ctx->extracts[q->probe].name,
                        q->name);
          ins_warn(ctx, "%s", tmp.msg);
        }
        break;
      }
      if (q->broken) v = NAN;
      q->value = v;
    }
    /* rank 0's doubles on every rank: the triggers decide the same everywhere */
    for (int i = 0; i < nq; i++) buf[i] = Q->q[i].value;
    if (ctx->size > 1 && ins_mpi_bcast(buf, nq, MPI_DOUBLE, 0, ctx->comm) != MPI_SUCCESS)
      st = INS_CTX_ERR(ctx, INS_ERR_MPI, "queries: MPI_Bcast failed");
    for (int i = 0; i < nq && st == INS_OK; i++) Q->q[i].value = buf[i];
  }
  ins_free(buf);
  if (st != INS_OK) return st;
  Q->values[0] = (double)ctx->step;
  Q->values[1] = ctx->time;
  for (int i = 0; i < nq; i++) Q->values[2 + i] = Q->q[i].value;
  /* history for the plots (rank 0 only draws, but it is small: 8 bytes a query a step) */
  if (ctx->rank == 0 && Q->np > 0) {
    int64_t cap = Q->hist_cap;
    INS_TRY(ins_reserve(e, (void **)&Q->hist_t, &cap, Q->nhist + 1, sizeof(double)));
    for (int i = 0; i < nq; i++) {
      int64_t c = Q->hist_cap;
      INS_TRY(ins_reserve(e, (void **)&Q->q[i].hist, &c, Q->nhist + 1, sizeof(double)));
    }
    Q->hist_cap = cap;
    Q->hist_t[Q->nhist] = ctx->time;
    for (int i = 0; i < nq; i++) Q->q[i].hist[Q->nhist] = Q->q[i].value;
    Q->nhist++;
  }
  st = INS_OK;
  if (ctx->rank == 0) {
    st = write_csv_row(ctx);
    for (int i = 0; i < Q->np && st == INS_OK; i++)
      if (Q->p[i].every > 0 && ctx->step % Q->p[i].every == 0) st = write_plot(ctx, &Q->p[i]);
  }
  return ins_agree(ctx, st, "queries output");
}

ins_status ins_queries_finish(ins_context ctx) {
  ins_queries *Q = ctx->queries;
  if (!Q || ctx->rank != 0) return INS_OK;
  ins_status result = INS_OK;
  for (int i = 0; i < Q->np; i++) {
    if (Q->nhist == 0) break;
    ins_status st = write_plot(ctx, &Q->p[i]);
    if (st != INS_OK && result == INS_OK) result = st;
  }
  return result;
}

void ins_queries_remap(ins_context ctx, const int *map) {
  ins_queries *Q = ctx->queries;
  if (!Q) return;
  for (int i = 0; i < Q->nq; i++)
    if (Q->q[i].probe >= 0) Q->q[i].probe = map[Q->q[i].probe];
  for (int i = 0; i < Q->nt; i++) {
    ins_trigger *t = &Q->t[i];
    for (int k = 0; k < t->n_enable_ex; k++) t->enable_ex[k] = map[t->enable_ex[k]];
    for (int k = 0; k < t->n_snap_ex; k++) t->snap_ex[k] = map[t->snap_ex[k]];
    for (int k = 0; k < t->n_pre_ex; k++) t->pre_ex[k] = map[t->pre_ex[k]];
  }
}

void ins_queries_remap_scenes(ins_context ctx, const int *map) {
  ins_queries *Q = ctx->queries;
  if (!Q) return;
  for (int i = 0; i < Q->nt; i++)
    for (int k = 0; k < Q->t[i].n_enable_sc; k++) Q->t[i].enable_sc[k] = map[Q->t[i].enable_sc[k]];
}

void ins_queries_free(ins_context ctx) {
  ins_queries *Q = ctx->queries;
  if (!Q) return;
  ins_triggers_free(ctx);
  if (Q->csv) fclose(Q->csv);
  if (Q->tcsv) fclose(Q->tcsv);
  for (int i = 0; i < Q->nq; i++) ins_free(Q->q[i].hist);
  ins_free(Q->q);
  for (int i = 0; i < Q->np; i++) ins_free(Q->p[i].q);
  ins_free(Q->p);
  ins_free(Q->values);
  ins_free(Q->hist_t);
  ins_free(Q);
  ctx->queries = NULL;
}
