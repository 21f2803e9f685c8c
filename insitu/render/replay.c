/* insitu-render: the scenes of a config re-rendered from an extract database
 * the library wrote (the paper's TWEENER, after the run).
 *
 * Every extract a scene names is read from DIR/<name>.pvd -> the step's
 * .pvtp -> its .vtp pieces; rank r of P reads the pieces r, r+P, r+2P ...
 * (appended into one polydata), so each rank renders its share and the same
 * compositing, overlays and recorders as in situ make the frames.  A scene is
 * rendered at every database step that is a multiple of its `every`.
 *
 * In-betweens: between two key steps, an extract whose geometry has the same
 * points and cells at both keys (a surface without element failure between
 * them, a reference surface) is interpolated linearly, points and floating
 * point arrays; one whose topology changed (an isosurface, failing elements)
 * shows the previous key up to half way and the next after.  In situ the
 * extracts are re-run on the interpolated mesh state instead, so in-between
 * frames can differ from the in-situ ones; key frames do not.
 *
 * `range: whole_run`: a first pass reads every step and piece of the scene's
 * extracts and takes the min and max of the colour field over all of them
 * (Eq. 16 over the whole simulation), the range of every frame. */
#include "alloc.h"
#include "context.h"
#include "scene_priv.h"
#include "replay.h"
#include "vtp_read.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

typedef struct series {
  ins_series_entry *e;
  int n;
} series;

/* This rank's pieces of entry `at` of extract series sr into pd. */
static ins_status load_step(ins_context ctx, const char *dir, const char *name, const series *sr,
                            int at, ins_polydata *pd) {
  ins_err *e = &ctx->err;
  ins_pd_reset(pd);
  pd->npa = pd->nca = 0;
  char path[2300];
  snprintf(path, sizeof path, "%s/%s", dir, sr->e[at].file);
  char(*src)[1024] = NULL;
  int n = 0;
  INS_TRY(ins_pvtp_read(e, path, &src, &n));
  char *slash = strrchr(path, '/');
  ins_status st = INS_OK;
  for (int r = ctx->rank; r < n && st == INS_OK; r += ctx->size) {
    char piece[3400];
    snprintf(piece, sizeof piece, "%.*s/%s", (int)(slash - path), path, src[r]);
    st = ins_vtp_read(e, piece, pd);
  }
  ins_free(src);
  /* a vector grid drawn with arrows hides its anchor points, as in situ */
  const ins_extract *ex = NULL;
  for (int k = 0; k < ctx->n_extracts; k++)
    if (strcmp(ctx->extracts[k].name, name) == 0) ex = &ctx->extracts[k];
  if (ex && ex->ops && strcmp(ex->ops->type, "vector_grid") == 0) {
    ins_cfg_node *g = ex->node && ex->node->kind == INS_CFG_MAP ? ins_cfg_get(ex->node, "glyph") : NULL;
    pd->hide_verts = !(g && g->value && strcmp(g->value, "none") == 0);
  }
  return st;
}

/* The entry of series sr at step, or the latest before it (-1: none). */
static int entry_at(const series *sr, int64_t step) {
  int best = -1;
  for (int i = 0; i < sr->n; i++)
    if (sr->e[i].step <= step && (best < 0 || sr->e[i].step >= sr->e[best].step)) best = i;
  return best;
}

static int cmp64(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return x < y ? -1 : x > y;
}

/* An in-between of a and b at s into out (see the header comment). */
static ins_status tween_pd(ins_err *e, const ins_polydata *a, const ins_polydata *b, double s,
                           ins_polydata *out) {
  bool same = a->npts == b->npts && a->nverts == b->nverts && a->nlines == b->nlines &&
              a->npolys == b->npolys;
  if (!same) return ins_pd_copy(e, out, s < 0.5 ? a : b);
  INS_TRY(ins_pd_copy(e, out, b));
  ins_lerp(out->pts, a->pts, b->pts, 3 * a->npts, s);
  for (int i = 0; i < out->npa; i++) {
    ins_array *o = &out->pa[i];
    const ins_array *x = NULL;
    for (int j = 0; j < a->npa; j++)
      if (strcmp(a->pa[j].name, o->name) == 0) x = &a->pa[j];
    if (!x || x->type != o->type || x->ncomp != o->ncomp || x->n != o->n) continue;
    int64_t m = o->n * o->ncomp;
    if (o->type == INS_FLOAT64) {
      ins_lerp(o->data, x->data, o->data, m, s);
    } else if (o->type == INS_FLOAT32) {
      float *d = o->data;
      const float *p = x->data;
      for (int64_t k = 0; k < m; k++) d[k] = (float)(p[k] + s * ((double)d[k] - p[k]));
    }
  }
  return INS_OK;
}

/* A frame; a colour field no extract carries is warned about (once, by the
 * scene) and the frame drawn in material colours, as in situ. */
static ins_status frame(ins_context ctx, scene *s, bool tween, int64_t step, double fs, double t) {
  ins_status st = ins_scene_render_frame(ctx, s, tween, step, fs, t);
  if (st == INS_ERR_FIELD) {
    if (ctx->rank == 0) fprintf(stderr, "insitu-render: warning: %s\n", ctx->err.msg);
    st = INS_OK;
  }
  return st;
}

ins_status ins_replay_run(ins_context ctx, const char *dir, const ins_replay_opts *opt) {
  ins_err *e = &ctx->err;
  ins_scenes *sc = ctx->scenes;
  INS_CHECK(e, sc && sc->n > 0, INS_ERR_CONFIG, "the config has no scenes: to render");
  sc->writer = NULL;
  int nex = ctx->n_extracts;
  series *sr = ins_calloc((size_t)(nex > 0 ? nex : 1), sizeof *sr);
  bool *used = ins_calloc((size_t)(nex > 0 ? nex : 1), sizeof *used);
  int64_t *steps = NULL;
  int nsteps = 0;
  ins_status st = sr && used ? INS_OK : INS_ERR(e, INS_ERR_NOMEM, "out of memory");
  for (int i = 0; st == INS_OK && i < sc->n; i++) {
    scene *s = &sc->s[i];
    if (opt && opt->inbetween >= 0) s->inbetween = opt->inbetween;
    for (int j = 0; j < s->nex; j++) used[s->ex[j]] = true;
    if (!s->rprev) {
      s->rprev = ins_calloc((size_t)(s->nex > 0 ? s->nex : 1), sizeof *s->rprev);
      if (!s->rprev) st = INS_ERR(e, INS_ERR_NOMEM, "out of memory");
    }
  }
  int total = 0;
  for (int k = 0; st == INS_OK && k < nex; k++) {
    if (!used[k]) continue;
    char path[1200];
    snprintf(path, sizeof path, "%s/%s.pvd", dir, ctx->extracts[k].name);
    st = ins_pvd_read(e, path, &sr[k].e, &sr[k].n);
    total += sr[k].n;
    /* An unchanged step is listed with the files of an earlier one (its step
     * number is not in the file name then): it follows the previous entry by
     * the extract's cadence. */
    const ins_extract *ex = &ctx->extracts[k];
    long cad = ex->every > 0 ? ex->every : ctx->every > 0 ? ctx->every : 1;
    for (int i = 1; st == INS_OK && i < sr[k].n; i++)
      if (sr[k].e[i].step <= sr[k].e[i - 1].step) sr[k].e[i].step = sr[k].e[i - 1].step + cad;
  }
  st = ins_agree(ctx, st, "reading the series");
  if (st == INS_OK) {
    steps = ins_calloc((size_t)(total > 0 ? total : 1), sizeof *steps);
    if (!steps) st = INS_ERR(e, INS_ERR_NOMEM, "out of memory");
    for (int k = 0; st == INS_OK && k < nex; k++)
      for (int i = 0; used[k] && i < sr[k].n; i++) steps[nsteps++] = sr[k].e[i].step;
    if (steps) qsort(steps, (size_t)nsteps, sizeof *steps, cmp64);
    int u = 0;
    for (int i = 0; i < nsteps; i++)
      if (u == 0 || steps[i] != steps[u - 1]) steps[u++] = steps[i];
    nsteps = u;
  }
  st = ins_agree(ctx, st, "the steps");
  /* first pass: the whole run's range of each scene asking for it */
  for (int i = 0; st == INS_OK && i < sc->n; i++) {
    scene *s = &sc->s[i];
    if (!s->color || s->range_mode != 3) continue;
    double mm[2] = {INFINITY, INFINITY}, g[2];
    ins_polydata pd = {0};
    for (int j = 0; st == INS_OK && j < s->nex; j++) {
      int k = s->ex[j];
      for (int q = 0; st == INS_OK && q < sr[k].n; q++) {
        st = load_step(ctx, dir, ctx->extracts[k].name, &sr[k], q, &pd);
        if (st != INS_OK) break;
        const ins_array *a = ins_pd_find_point_array(&pd, s->field);
        int64_t n = a ? pd.npts : 0;
        if (!a && (a = ins_pd_find_cell_array(&pd, s->field))) n = ins_pd_ncells(&pd);
        for (int64_t c = 0; a && c < n; c++) {
          double v = ins_scene_scalar(s, a, c);
          if (!isfinite(v)) continue;
          if (v < mm[0]) mm[0] = v;
          if (-v < mm[1]) mm[1] = -v;
        }
      }
    }
    ins_pd_free(&pd);
    st = ins_agree(ctx, st, "the whole run's range");
    if (st != INS_OK) break;
    if (ins_mpi_allreduce(mm, g, 2, MPI_DOUBLE, MPI_MIN, ctx->comm) != MPI_SUCCESS)
      st = INS_CTX_ERR(ctx, INS_ERR_MPI, "the whole run's range: MPI_Allreduce failed");
    if (st == INS_OK && g[0] <= -g[1]) {
      s->cb.lo = g[0];
      s->cb.hi = -g[1];
      s->range_mode = 0;
      if (ctx->rank == 0 && ctx->verbose >= 1)
        fprintf(stderr, "insitu-render: scene '%s': %s over the whole run: [%.6g, %.6g]\n",
                s->name, s->field, s->cb.lo, s->cb.hi);
    }
  }
  /* the frames */
  sc->started = true;
  for (int t = 0; st == INS_OK && t < nsteps; t++) {
    int64_t step = steps[t];
    double time = 0;
    for (int k = 0; k < nex; k++) {
      if (!used[k]) continue;
      int at = entry_at(&sr[k], step);
      if (at >= 0 && sr[k].e[at].step == step) time = sr[k].e[at].time;
      if (at >= 0) st = load_step(ctx, dir, ctx->extracts[k].name, &sr[k], at, &ctx->extracts[k].pd);
      else ins_pd_reset(&ctx->extracts[k].pd);
      if (st != INS_OK) break;
    }
    st = ins_agree(ctx, st, "reading a step");
    ctx->step = step;
    ctx->time = time;
    for (int i = 0; st == INS_OK && i < sc->n; i++) {
      scene *s = &sc->s[i];
      if (step % s->every != 0) continue;
      if (s->inbetween > 0 && s->rprev_valid && s->rprev_step < step) {
        for (long j = 1; j <= s->inbetween && st == INS_OK; j++) {
          double f = (double)j / (double)(s->inbetween + 1);
          double tt = s->rprev_time + f * (time - s->rprev_time);
          double fs = (double)s->rprev_step + f * (double)(step - s->rprev_step);
          for (int q = 0; st == INS_OK && q < s->nex; q++)
            st = tween_pd(e, &s->rprev[q], &ctx->extracts[s->ex[q]].pd, f, &s->scratch[q]);
          st = ins_agree(ctx, st, "in-between geometry");
          if (st == INS_OK) st = frame(ctx, s, true, step, fs, tt);
        }
      }
      if (st == INS_OK) st = frame(ctx, s, false, step, (double)step, time);
      if (st == INS_OK && s->inbetween > 0) {
        ins_status cs = INS_OK;
        for (int q = 0; cs == INS_OK && q < s->nex; q++)
          cs = ins_pd_copy(e, &s->rprev[q], &ctx->extracts[s->ex[q]].pd);
        st = ins_agree(ctx, cs, "keeping the key geometry");
        s->rprev_valid = true;
        s->rprev_step = step;
        s->rprev_time = time;
      }
    }
  }
  for (int k = 0; sr && k < nex; k++) ins_free(sr[k].e);
  ins_free(sr);
  ins_free(used);
  ins_free(steps);
  ins_status fin = ins_scenes_finish(ctx);
  return st != INS_OK ? st : fin;
}
