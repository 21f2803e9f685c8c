/* render/tween.c -- in-betweening (the paper's TWEENER): the previous key state
 * of a scene kept in memory and the frames between two key states rendered from
 * linearly interpolated coordinates and fields (see render/scene.c). */
#include "alloc.h"
#include "context.h"
#include "derive.h"
#include "fields.h"
#include "vtk.h"
#include "scene_priv.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

void ins_lerp(double *out, const double *a, const double *b, int64_t n, double s) {
  if (s == 0.0) {
    memmove(out, a, (size_t)n * sizeof(double));
  } else if (s == 1.0) {
    memmove(out, b, (size_t)n * sizeof(double));
  } else {
    for (int64_t i = 0; i < n; i++) out[i] = a[i] + s * (b[i] - a[i]);
  }
}

/* ---------------------------------------------------------------- in-betweening */

static int64_t total_elems(const ins_mesh *m) {
  int64_t n = 0;
  for (int b = 0; b < m->n_blocks; b++) n += m->blocks[b].n;
  return n;
}

static ins_status copy_bytes(ins_err *e, uint8_t **dst, const uint8_t *src, int64_t n) {
  ins_free(*dst);
  *dst = NULL;
  if (n <= 0 || !src) return INS_OK;
  *dst = ins_malloc((size_t)n);
  INS_CHECK(e, *dst, INS_ERR_NOMEM, "out of memory keeping the previous key state");
  memcpy(*dst, src, (size_t)n);
  return INS_OK;
}

/* Keep the current (live) state as the previous key state. */
ins_status ins_tween_capture(ins_context ctx, scene *s) {
  ins_err *e = &ctx->err;
  const ins_mesh *m = &ctx->mesh;
  key_state *k = &s->prev;
  k->valid = false;
  INS_TRY(ins_reserve(e, (void **)&k->xyz, &k->xyz_cap, 3 * m->n_nodes + 3, sizeof(double)));
  for (int64_t i = 0; i < m->n_nodes; i++) ins_node_xyz(m, i, k->xyz + 3 * i);
  int nf = 0;
  for (int i = 0; i < ctx->n_fields; i++) nf += !ctx->fields[i]->derived;
  if (nf > k->nf_cap) {
    field_copy *fc = ins_realloc(k->fc, (size_t)nf * sizeof *fc);
    INS_CHECK(e, fc, INS_ERR_NOMEM, "out of memory keeping the previous key state");
    memset(fc + k->nf_cap, 0, (size_t)(nf - k->nf_cap) * sizeof *fc);
    k->fc = fc;
    k->nf_cap = nf;
  }
  k->nf = 0;
  int64_t ne = total_elems(m);
  for (int i = 0; i < ctx->n_fields; i++) {
    ins_field *f = ctx->fields[i];
    if (f->derived) continue;
    ins_field *rf;
    INS_TRY(ins_field_resolve(ctx, f->name, &rf)); /* fills callback caches */
    field_copy *fc = &k->fc[k->nf++];
    fc->f = f;
    if (f->assoc == INS_NODAL) {
      INS_TRY(ins_reserve(e, (void **)&fc->v, &fc->cap, m->n_nodes * f->ncomp + 1, sizeof(double)));
      for (int64_t n = 0; n < m->n_nodes; n++)
        for (int c = 0; c < f->ncomp; c++) fc->v[n * f->ncomp + c] = ins_field_nodal_get(f, n, c);
    } else {
      INS_TRY(ins_reserve(e, (void **)&fc->v, &fc->cap, ne * f->ncomp + 1, sizeof(double)));
      INS_TRY(ins_reserve(e, (void **)&fc->present, &fc->present_cap, m->n_blocks + 1, 1));
      int64_t off = 0;
      for (int b = 0; b < m->n_blocks; b++) {
        fc->present[b] = f->blk[b * 6].data != NULL;
        for (int64_t q = 0; q < m->blocks[b].n; q++)
          for (int c = 0; c < f->ncomp; c++)
            fc->v[(off + q) * f->ncomp + c] = ins_field_elem_get(f, b, q, c);
        off += m->blocks[b].n;
      }
    }
  }
  /* the visibility state, for element failures between the keys */
  const ins_seva *sv = &ctx->seva;
  k->st_hex = sv->n_hex;
  k->st_shell = sv->n_shell;
  k->st_remote = ins_seva_n_remote_act(sv);
  INS_TRY(copy_bytes(e, &k->st.act, ctx->st.act, sv->n_hex));
  INS_TRY(copy_bytes(e, &k->st.shell_act, ctx->st.shell_act, sv->n_shell));
  INS_TRY(copy_bytes(e, &k->st.remote_act, ctx->st.remote_act, ins_seva_n_remote_act(sv)));
  INS_TRY(copy_bytes(e, &k->st.vis, ctx->st.vis, sv->n_hex));
  k->st.n_visible = ctx->st.n_visible;
  k->step = ctx->step;
  k->time = ctx->time;
  k->valid = true;
  return INS_OK;
}

static bool in_windows(const window *w, int n, double t) {
  for (int i = 0; i < n; i++)
    if (t >= w[i].t0 && t <= w[i].t1) return true;
  return false;
}

/* Is material id held (not interpolated) at time t? */
static bool mat_held(const scene *s, int id, double t) {
  for (int i = 0; i < s->nmat; i++) {
    const mat_cfg *m = &s->mats[i];
    if (m->m.id != id) continue;
    if (in_windows(m->hold, m->nhold, t)) return true;
    if (m->ninterp > 0 && !in_windows(m->interp, m->ninterp, t)) return true;
  }
  return false;
}

/* The override: interpolated copies the context's views point to. */
typedef struct tween_buf {
  double *xyz;
  int64_t xyz_cap;
  double **fv;
  int64_t *fv_cap;
  int nf;
  /* saved views */
  ins_view x, y, z;
  ins_view *saved;      /* per field: comp[6] then blk[n_blocks*6] */
  int64_t saved_cap;
  ins_nodal_fn *saved_fn;
  int64_t saved_fn_cap;
  ins_seva_state st;
  bool swapped;         /* ctx->st holds the previous key's visibility state */
} tween_buf;

static ins_status tween_build(ins_context ctx, scene *s, tween_buf *tb, double sfrac, double t) {
  ins_err *e = &ctx->err;
  const ins_mesh *m = &ctx->mesh;
  key_state *k = &s->prev;
  int64_t nn = m->n_nodes;
  bool any_hold = false;
  for (int i = 0; i < s->nmat; i++) any_hold |= s->mats[i].nhold > 0 || s->mats[i].ninterp > 0;
  uint8_t *held = NULL;
  if (any_hold) {
    INS_TRY(ins_reserve(e, (void **)&s->node_mat_held, &s->held_cap, nn + 1, 1));
    held = s->node_mat_held;
    memset(held, 0, (size_t)nn);
    for (int b = 0; b < m->n_blocks; b++) {
      const ins_block *bk = &m->blocks[b];
      for (int64_t q = 0; q < bk->n; q++) {
        if (!mat_held(s, ins_block_material(bk, q), t)) continue;
        for (int j = 0; j < bk->npe; j++) {
          int64_t nd = ins_block_node(bk, q, j);
          if (nd >= 0 && nd < nn) held[nd] = 1;
        }
      }
    }
  }
  INS_TRY(ins_reserve(e, (void **)&tb->xyz, &tb->xyz_cap, 3 * nn + 3, sizeof(double)));
  for (int64_t i = 0; i < nn; i++) {
    double c[3];
    ins_node_xyz(m, i, c);
    ins_lerp(tb->xyz + 3 * i, k->xyz + 3 * i, c, 3, held && held[i] ? 0.0 : sfrac);
  }
  if (k->nf > tb->nf) {
    double **fv = ins_realloc(tb->fv, (size_t)k->nf * sizeof *fv);
    if (fv) tb->fv = fv;
    int64_t *cap = fv ? ins_realloc(tb->fv_cap, (size_t)k->nf * sizeof *cap) : NULL;
    INS_CHECK(e, cap, INS_ERR_NOMEM, "out of memory for in-between frames");
    tb->fv_cap = cap;
    for (int i = tb->nf; i < k->nf; i++) tb->fv[i] = NULL, tb->fv_cap[i] = 0;
    tb->nf = k->nf;
  }
  int64_t ne = total_elems(m);
  for (int i = 0; i < k->nf; i++) {
    const field_copy *fc = &k->fc[i];
    const ins_field *f = fc->f;
    int nc = f->ncomp;
    if (f->assoc == INS_NODAL) {
      INS_TRY(ins_reserve(e, (void **)&tb->fv[i], &tb->fv_cap[i], nn * nc + 1, sizeof(double)));
      for (int64_t n = 0; n < nn; n++)
        for (int c = 0; c < nc; c++) {
          double cur = ins_field_nodal_get(f, n, c), pv = fc->v[n * nc + c];
          ins_lerp(&tb->fv[i][n * nc + c], &pv, &cur, 1, held && held[n] ? 0.0 : sfrac);
        }
    } else {
      INS_TRY(ins_reserve(e, (void **)&tb->fv[i], &tb->fv_cap[i], ne * nc + 1, sizeof(double)));
      int64_t off = 0;
      for (int b = 0; b < m->n_blocks; b++) {
        const ins_block *bk = &m->blocks[b];
        for (int64_t q = 0; q < bk->n; q++) {
          double sq = any_hold && mat_held(s, ins_block_material(bk, q), t) ? 0.0 : sfrac;
          for (int c = 0; c < nc; c++) {
            double cur = ins_field_elem_get(f, b, q, c), pv = fc->v[(off + q) * nc + c];
            ins_lerp(&tb->fv[i][(off + q) * nc + c], &pv, &cur, 1, sq);
          }
        }
        off += bk->n;
      }
    }
  }
  return INS_OK;
}

static void invalidate_derived(ins_context ctx) {
  for (int i = 0; i < ctx->n_fields; i++)
    if (ctx->fields[i]->derived) ctx->fields[i]->cache_step = -1;
}

/* Point the context at the interpolated state (and restore it). */
static ins_status tween_install(ins_context ctx, scene *s, tween_buf *tb, double sfrac) {
  ins_err *e = &ctx->err;
  ins_mesh *m = &ctx->mesh;
  key_state *k = &s->prev;
  int per = 6 + 6 * m->n_blocks;
  INS_TRY(ins_reserve(e, (void **)&tb->saved, &tb->saved_cap, (int64_t)per * k->nf + 1,
                      sizeof(ins_view)));
  INS_TRY(ins_reserve(e, (void **)&tb->saved_fn, &tb->saved_fn_cap, k->nf + 1, sizeof(ins_nodal_fn)));
  tb->x = m->x, tb->y = m->y, tb->z = m->z;
  m->x = (ins_view){tb->xyz, INS_FLOAT64, 3 * sizeof(double)};
  m->y = (ins_view){tb->xyz + 1, INS_FLOAT64, 3 * sizeof(double)};
  m->z = (ins_view){tb->xyz + 2, INS_FLOAT64, 3 * sizeof(double)};
  int64_t ne_off;
  for (int i = 0; i < k->nf; i++) {
    ins_field *f = k->fc[i].f;
    ins_view *sv = tb->saved + (int64_t)per * i;
    memcpy(sv, f->comp, sizeof f->comp);
    tb->saved_fn[i] = f->fn;
    int nc = f->ncomp;
    if (f->assoc == INS_NODAL) {
      f->fn = NULL;
      for (int c = 0; c < nc; c++)
        f->comp[c] = (ins_view){tb->fv[i] + c, INS_FLOAT64, (int64_t)(nc * sizeof(double))};
    } else {
      memcpy(sv + 6, f->blk, (size_t)(6 * m->n_blocks) * sizeof(ins_view));
      ne_off = 0;
      for (int b = 0; b < m->n_blocks; b++) {
        for (int c = 0; c < nc; c++)
          if (k->fc[i].present[b])
            f->blk[b * 6 + c] = (ins_view){tb->fv[i] + ne_off * nc + c, INS_FLOAT64,
                                           (int64_t)(nc * sizeof(double))};
        ne_off += m->blocks[b].n;
      }
    }
  }
  invalidate_derived(ctx);
  if (sfrac < 0.5 && k->st_hex == ctx->seva.n_hex && k->st_shell == ctx->seva.n_shell &&
      k->st_remote == ins_seva_n_remote_act(&ctx->seva)) {
    tb->st = ctx->st;
    ctx->st = k->st;
    tb->swapped = true;
  }
  return INS_OK;
}

static void tween_restore(ins_context ctx, scene *s, tween_buf *tb) {
  ins_mesh *m = &ctx->mesh;
  key_state *k = &s->prev;
  int per = 6 + 6 * m->n_blocks;
  m->x = tb->x, m->y = tb->y, m->z = tb->z;
  for (int i = 0; i < k->nf; i++) {
    ins_field *f = k->fc[i].f;
    const ins_view *sv = tb->saved + (int64_t)per * i;
    memcpy(f->comp, sv, sizeof f->comp);
    f->fn = tb->saved_fn[i];
    if (f->assoc == INS_ELEMENT) memcpy(f->blk, sv + 6, (size_t)(6 * m->n_blocks) * sizeof(ins_view));
  }
  invalidate_derived(ctx);
  if (tb->swapped) {
    k->st = ctx->st;
    ctx->st = tb->st;
    tb->swapped = false;
  }
}

static void tween_free(tween_buf *tb) {
  ins_free(tb->xyz);
  for (int i = 0; i < tb->nf; i++) ins_free(tb->fv[i]);
  ins_free(tb->fv);
  ins_free(tb->fv_cap);
  ins_free(tb->saved);
  ins_free(tb->saved_fn);
}

/* Run the scene's extracts (into ex->pd, or into the scene's scratch
 * polydata for in-between states).  Collective like the context's own runs. */
ins_status ins_tween_run_extracts(ins_context ctx, scene *s, bool tween) {
  ins_status first = INS_OK;
  for (int i = 0; i < s->nex; i++) {
    ins_extract *ex = &ctx->extracts[s->ex[i]];
    if (ex->disabled) continue;
    if (!tween && ex->every > 0 && ctx->step % ex->every == 0) continue; /* the context ran it */
    ins_polydata keep = ex->pd;
    if (tween) ex->pd = s->scratch[i];
    ex->write_now = false;
    ins_status st = ins_extract_run(ctx, ex);
    if (st == INS_OK && ex->write_now) st = ins_vtk_write_step(ctx, ex); /* particles */
    if (tween) {
      s->scratch[i] = ex->pd;
      ex->pd = keep;
    }
    if (st != INS_OK && first == INS_OK) first = st;
  }
  return first;
}

ins_status ins_tween_frames(ins_context ctx, scene *s) {
  tween_buf tb = {0};
  ins_status result = INS_OK;
  key_state *k = &s->prev;
  double t_prev = k->time, t_cur = ctx->time;
  int64_t s_prev = k->step, s_cur = ctx->step;
  double saved_time = ctx->time;
  for (long j = 1; j <= s->inbetween && result == INS_OK; j++) {
    double sfrac = (double)j / (double)(s->inbetween + 1);
    double t = t_prev + sfrac * (t_cur - t_prev);
    double fs = (double)s_prev + sfrac * (double)(s_cur - s_prev);
    ins_status st = tween_build(ctx, s, &tb, sfrac, t);
    if (st == INS_OK) st = tween_install(ctx, s, &tb, sfrac);
    /* installing can only fail before it changes anything */
    result = ins_agree(ctx, st, "in-between state");
    if (result != INS_OK) break;
    ctx->time = t;
    ins_derive_prepare_stream(ctx); /* a planar mesh's psi over the ranks (collective) */
    result = ins_tween_run_extracts(ctx, s, true);
    ctx->time = saved_time;
    tween_restore(ctx, s, &tb);
    if (result == INS_OK) result = ins_scene_render_frame(ctx, s, true, s_cur, fs, t);
  }
  tween_free(&tb);
  return result;
}
