/* Scenes: the `scenes:` part of the config and the frames made from it.
 *
 * At a key step of a scene (every `every` solver steps) each rank maps the
 * colour field of its share of the scene's extracts (Eq. 16, with a fixed,
 * running or per-step range agreed over the ranks), renders it with depth,
 * the images are depth-composited to rank 0, which draws the colour bar and
 * the annotation and hands the frame to the scene's recorders.
 *
 * In-betweening (the paper's TWEENER): a scene asking for N in-between frames
 * keeps the previous key state in memory (node coordinates, every registered
 * field, the SEVA visibility state).  Before the key frame of step K it renders
 * N frames at s = k/(N+1) of the way from the previous key: the context's
 * coordinate and field views are pointed at interpolated copies, derived
 * fields are invalidated, and the scene's extracts are re-run on that state,
 * so isosurfaces, cut planes and thresholds move smoothly.  Element failures
 * between the keys take effect half way (the previous key's visibility state
 * is used for s < 1/2).  A material may be held (drawn in its previous key
 * state until the next key) inside or outside configured time windows, for
 * events such as an impact falling between two keys.
 *
 * Temporal aliasing (Eq. 17): with a characteristic frequency f (given, or
 * St*U/L), key frames every dt_key time units give 1/(f dt_key) samples per
 * period; fewer than the configured minimum is warned about when the step size
 * is first seen and whenever it changes, naming the cadence that would do. */
#include "alloc.h"
#include "clock.h"
#include "context.h"
#include "periodogram.h"
#include "scene_priv.h"
#include "scenes_index.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* Material colours when a scene names none: by material id modulo 8. */
const float ins_scene_palette[8][3] = {{0.80f, 0.80f, 0.82f}, {0.85f, 0.45f, 0.25f},
                                    {0.30f, 0.55f, 0.85f}, {0.45f, 0.75f, 0.40f},
                                    {0.90f, 0.75f, 0.30f}, {0.65f, 0.45f, 0.80f},
                                    {0.40f, 0.80f, 0.80f}, {0.85f, 0.40f, 0.55f}};

/* ---------------------------------------------------------------- helpers */

/* The scalar the scene colours by, for tuple i of array a. */
static double scalar_c(int comp, const ins_array *a, int64_t i) {
  if (a->ncomp == 1) return ins_array_get(a, i);
  if (comp >= 0) return comp < a->ncomp ? ins_array_get(a, i * a->ncomp + comp) : NAN;
  double q = 0;
  for (int c = 0; c < a->ncomp; c++) {
    double v = ins_array_get(a, i * a->ncomp + c);
    q += v * v;
  }
  return sqrt(q);
}

double ins_scene_scalar(const scene *s, const ins_array *a, int64_t i) {
  return scalar_c(s->comp, a, i);
}

static const ins_polydata *scene_pd(ins_context ctx, scene *s, int i, bool tween) {
  return tween ? &s->scratch[i] : &ctx->extracts[s->ex[i]].pd;
}

static ins_status mpi_check(ins_context ctx, int rc, const char *what) {
  if (rc == MPI_SUCCESS) return INS_OK;
  return INS_CTX_ERR(ctx, INS_ERR_MPI, "scene: %s failed (%d)", what, rc);
}

/* Global bounding box of the scene's geometry (lo > hi when empty). */
static ins_status scene_bounds(ins_context ctx, scene *s, bool tween, double lo[3], double hi[3]) {
  double b[6] = {INFINITY, INFINITY, INFINITY, INFINITY, INFINITY, INFINITY}, g[6];
  for (int i = 0; i < s->nex; i++) {
    const ins_polydata *pd = scene_pd(ctx, s, i, tween);
    for (int64_t p = 0; p < pd->npts; p++)
      for (int d = 0; d < 3; d++) {
        double v = pd->pts[3 * p + d];
        if (v < b[d]) b[d] = v;
        if (-v < b[3 + d]) b[3 + d] = -v;
      }
  }
  INS_TRY(mpi_check(ctx, ins_mpi_allreduce(b, g, 6, MPI_DOUBLE, MPI_MIN, ctx->comm), "bounds"));
  for (int d = 0; d < 3; d++) {
    lo[d] = g[d];
    hi[d] = -g[3 + d];
  }
  return INS_OK;
}

/* Colour arrays of the drawables; range agreed across ranks.  *found says
 * whether any rank has the colour field. */
static ins_status map_colors(ins_context ctx, scene *s, bool tween, bool *found) {
  ins_err *e = &ctx->err;
  double mm[4] = {INFINITY, INFINITY, 0, 0}, g[4]; /* min, -max, have, -non-finite count */
  int64_t nonfinite = 0;
  int own = 0; /* extracts coloured by a color_by of their own */
  for (int i = 0; s->exc && i < s->nex; i++) own += s->exc[i].set;
  if (s->exc && own == s->nex) mm[2] = 1; /* the scene's colour field is not asked for */
  for (int i = 0; i < s->nex && s->color; i++) {
    if (s->exc && s->exc[i].set) continue; /* coloured by its own color_by */
    ins_polydata *pd = (ins_polydata *)scene_pd(ctx, s, i, tween);
    const ins_array *a = ins_pd_find_point_array(pd, s->field);
    int64_t n = a ? pd->npts : 0;
    if (!a && (a = ins_pd_find_cell_array(pd, s->field))) n = ins_pd_ncells(pd);
    if (!a) continue;
    mm[2] = 1;
    for (int64_t k = 0; k < n; k++) {
      double v = ins_scene_scalar(s, a, k);
      if (!isfinite(v)) { /* NaN and +-Inf are drawn in the NaN colour */
        nonfinite++;
        continue;
      }
      if (v < mm[0]) mm[0] = v;
      if (-v < mm[1]) mm[1] = -v;
    }
  }
  mm[2] = -mm[2];
  mm[3] = -(double)nonfinite;
  INS_TRY(mpi_check(ctx, ins_mpi_allreduce(mm, g, 4, MPI_DOUBLE, MPI_MIN, ctx->comm), "colour range"));
  *found = g[2] < 0;
  s->nonfinite_last = (int64_t)-g[3];
  if (s->nonfinite_last > 0) {
    /* Reported the first time and then every 100th frame that has them, so a
     * long run's log names the problem without being flooded. */
    if (s->run.nonfinite_frames % 100 == 0)
      ins_warn(ctx,
               "scene '%s': colour field '%s' has %lld non-finite values (NaN or +-Inf) on a rank "
               "at step %lld (frame %lld with such values); they are drawn in the NaN colour and "
               "left out of the colour range",
               s->name, s->field, (long long)s->nonfinite_last, (long long)ctx->step,
               (long long)s->run.nonfinite_frames + 1);
    s->run.nonfinite_frames++;
  }
  double lo = g[0], hi = -g[1];
  if (s->color && *found && lo <= hi) {
    if (s->range_mode == 1 || s->range_mode == 3) { /* whole_run in situ: running */
      if (!s->run_valid) s->run_lo = lo, s->run_hi = hi, s->run_valid = true;
      if (lo < s->run_lo) s->run_lo = lo;
      if (hi > s->run_hi) s->run_hi = hi;
      s->cb.lo = s->run_lo;
      s->cb.hi = s->run_hi;
    } else if (s->range_mode == 2) {
      s->cb.lo = lo;
      s->cb.hi = hi;
    }
  }
  /* extracts with a color_by of their own: their range, agreed over the ranks */
  for (int i = 0; s->exc && i < s->nex; i++) {
    ex_color *x = &s->exc[i];
    if (!x->set) continue;
    ins_polydata *pd = (ins_polydata *)scene_pd(ctx, s, i, tween);
    double m[2] = {INFINITY, INFINITY}, gm[2];
    const ins_array *a = ins_pd_find_point_array(pd, x->field);
    int64_t n = a ? pd->npts : 0;
    if (!a && (a = ins_pd_find_cell_array(pd, x->field))) n = ins_pd_ncells(pd);
    for (int64_t k = 0; a && k < n; k++) {
      double v = scalar_c(x->comp, a, k);
      if (!isfinite(v)) continue;
      if (v < m[0]) m[0] = v;
      if (-v < m[1]) m[1] = -v;
    }
    INS_TRY(mpi_check(ctx, ins_mpi_allreduce(m, gm, 2, MPI_DOUBLE, MPI_MIN, ctx->comm),
                      "colour range"));
    double xlo = gm[0], xhi = -gm[1];
    if (xlo <= xhi && x->range_mode != 0) {
      if (x->range_mode == 2) {
        x->cb.lo = xlo, x->cb.hi = xhi;
      } else {
        if (!x->run_valid) x->run_lo = xlo, x->run_hi = xhi, x->run_valid = true;
        if (xlo < x->run_lo) x->run_lo = xlo;
        if (xhi > x->run_hi) x->run_hi = xhi;
        x->cb.lo = x->run_lo, x->cb.hi = x->run_hi;
      }
    }
  }
  for (int i = 0; i < s->nex; i++) {
    ins_polydata *pd = (ins_polydata *)scene_pd(ctx, s, i, tween);
    ins_drawable *d = &s->draw[i];
    memset(d, 0, sizeof *d);
    d->key = d; /* the same slot from frame to frame: the renderer keeps its buffers */
    d->pd = pd;
    d->rep = s->rep;
    const ex_color *xc = s->exc && s->exc[i].set ? &s->exc[i] : NULL;
    bool color = xc || s->color;
    const char *field = xc ? xc->field : s->field;
    const ins_colorby *cby = xc ? &xc->cb : &s->cb;
    int comp = xc ? xc->comp : s->comp;
    const ins_array *a = color ? ins_pd_find_point_array(pd, field) : NULL;
    bool per_point = a && a->n == pd->npts;
    if (!per_point) a = color ? ins_pd_find_cell_array(pd, field) : NULL;
    if (a && !per_point && a->n != ins_pd_ncells(pd)) a = NULL;
    int64_t n = per_point ? pd->npts : ins_pd_ncells(pd);
    INS_TRY(ins_reserve(e, (void **)&s->colors[i], &s->colors_cap[i], 4 * n + 4, 1));
    uint8_t *c = s->colors[i];
    if (a) {
      for (int64_t k = 0; k < n; k++) ins_colorby_map(cby, scalar_c(comp, a, k), c + 4 * k);
    } else { /* material colours */
      const ins_array *mat = ins_pd_find_cell_array(pd, "material");
      for (int64_t k = 0; k < n; k++) {
        int id = mat && mat->n == n ? (int)ins_array_get(mat, k) : 0;
        const float *rgb = ins_scene_palette[((id % 8) + 8) % 8];
        for (int m = 0; m < s->nmat; m++)
          if (s->mats[m].m.id == id) rgb = s->mats[m].m.rgb;
        for (int q = 0; q < 3; q++) c[4 * k + q] = (uint8_t)lrintf(rgb[q] * 255.0f);
        c[4 * k + 3] = 255;
      }
    }
    if (per_point) d->point_rgba = c;
    else d->cell_rgba = c;
  }
  return INS_OK;
}

static ins_status scene_camera(ins_context ctx, scene *s, bool tween, double frac_step,
                               double time, ins_camera *cam) {
  double lo[3], hi[3];
  INS_TRY(scene_bounds(ctx, s, tween, lo, hi));
  bool empty = !(lo[0] <= hi[0]);
  if (s->fit && (!s->fitted || s->refit) && !empty) {
    double c[3], r = 0;
    for (int d = 0; d < 3; d++) {
      c[d] = 0.5 * (lo[d] + hi[d]);
      r += 0.25 * (hi[d] - lo[d]) * (hi[d] - lo[d]);
    }
    r = sqrt(r) / s->zoom;
    ins_camera_fit(&s->base, c, r, s->dir, s->up, s->view_angle, (double)s->width / s->height);
    s->fitted = true;
  } else if (!s->fit && !s->fitted) {
    memcpy(s->base.eye, s->pos, sizeof s->pos);
    memcpy(s->base.at, s->at, sizeof s->at);
    memcpy(s->base.up, s->up, sizeof s->up);
    s->base.view_angle = s->view_angle;
    s->fitted = true;
  }
  if (s->nkeys > 0) { /* a camera path: the key views interpolated at the frame's time */
    const cam_key *a = &s->keys[0], *b = a;
    double f = 0;
    if (time >= s->keys[s->nkeys - 1].t) {
      a = b = &s->keys[s->nkeys - 1];
    } else if (time > s->keys[0].t) {
      int i = 0;
      while (i + 1 < s->nkeys && s->keys[i + 1].t <= time) i++;
      a = &s->keys[i];
      b = &s->keys[i + 1];
      f = (time - a->t) / (b->t - a->t);
    }
    ins_lerp(s->base.eye, a->pos, b->pos, 3, f);
    ins_lerp(s->base.at, a->at, b->at, 3, f);
    ins_lerp(s->base.up, a->up, b->up, 3, f);
    ins_lerp(&s->base.view_angle, &a->view_angle, &b->view_angle, 1, f);
    s->fitted = true;
  }
  if (!s->fitted) { /* nothing to fit yet: a default view */
    double c[3] = {0, 0, 0};
    ins_camera_fit(&s->base, c, 1, s->dir, s->up, s->view_angle, (double)s->width / s->height);
  }
  *cam = s->base;
  if (s->orbit != 0) {
    if (!s->origin_set) {
      s->origin_set = true;
      s->orbit_t0 = time;
      s->orbit_s0 = (int64_t)frac_step;
    }
    double amount = s->orbit_time ? time - s->orbit_t0 : frac_step - (double)s->orbit_s0;
    ins_camera_orbit(cam, s->orbit * amount);
  }
  if (!empty) ins_camera_clip(cam, lo, hi);
  s->last_cam = *cam;
  return INS_OK;
}

/* ---------------------------------------------------------------- frames */

static ins_status ensure_frame_buffers(ins_context ctx, scene *s) {
  ins_err *e = &ctx->err;
  if (!s->draw) {
    s->draw = ins_calloc((size_t)(s->nex > 0 ? s->nex : 1), sizeof *s->draw);
    s->colors = ins_calloc((size_t)(s->nex > 0 ? s->nex : 1), sizeof *s->colors);
    s->colors_cap = ins_calloc((size_t)(s->nex > 0 ? s->nex : 1), sizeof *s->colors_cap);
    s->scratch = ins_calloc((size_t)(s->nex > 0 ? s->nex : 1), sizeof *s->scratch);
    if (!s->draw || !s->colors || !s->colors_cap || !s->scratch) {
      /* all or none: the next frame tries again */
      ins_free(s->draw), ins_free(s->colors), ins_free(s->colors_cap), ins_free(s->scratch);
      s->draw = NULL, s->colors = NULL, s->colors_cap = NULL, s->scratch = NULL;
      return INS_ERR(e, INS_ERR_NOMEM, "out of memory for scene '%s'", s->name);
    }
  }
  if (!s->font && ctx->rank == 0) {
    int px = s->font_size > 0 ? (int)s->font_size : s->height / 30 < 11 ? 11 : s->height / 30;
    INS_TRY(ins_font_open(e, s->font_path, px, &s->font));
  }
  return INS_OK;
}

/* Rank 0: overlays on the composited image, eye-space depth, the recorders.
 * Runs on the main thread, or on the writer thread for output.async (then
 * only the writer uses the font and the recorders). */
static ins_status finish_frame(ins_context ctx, scene *s, ins_image *img, float **zbuf,
                               int64_t *zbuf_cap, const ins_camera *cam, const ins_colorby *cb,
                               const char *ann, int64_t index, int64_t key_step, double time,
                               bool key, ins_err *e, int64_t *bytes) {
  ins_overlay ov = {.cb = cb,
                    .bar_title = s->field,
                    .annotation = s->annotate ? ann : NULL,
                    .title = s->title};
  memcpy(ov.fg, s->fg, sizeof ov.fg);
  ins_status st = ins_overlay_draw(e, s->font, img, &ov);
  int64_t np = (int64_t)img->w * img->h;
  /* eye-space depth only when a recorder uses it (the built-in video, png
   * and null drivers and exr with depth: false do not) */
  bool need_depth = false;
  for (int r = 0; r < s->nrec; r++)
    if (ins_recorder_uses_depth(&s->rec[r])) need_depth = true;
  if (st == INS_OK && need_depth) st = ins_reserve(e, (void **)zbuf, zbuf_cap, np, sizeof(float));
  if (st != INS_OK) return st;
  for (int64_t i = 0; need_depth && i < np; i++)
    (*zbuf)[i] = ins_depth_to_distance(cam, img->depth[i]);
  ins_frame f = {.width = img->w, .height = img->h, .rgba = img->rgba,
                 .depth = need_depth ? *zbuf : NULL, .index = index, .step = key_step,
                 .time = time, .key = key};
  for (int r = 0; r < s->nrec; r++) {
    ins_recorder *rec = &s->rec[r];
    bool was_open = rec->opened;
    int64_t b0 = rec->bytes;
    ins_err before = *e; /* an earlier recorder's failure of this frame */
    ins_status rst = ins_recorder_frame(e, rec, &f);
    *bytes += rec->bytes - b0;
    if (!was_open && rec->warning[0]) ins_warn(ctx, "%s", rec->warning);
    if (rst != INS_OK && st == INS_OK) {
      st = rst;
      ins_warn(ctx, "scene '%s': %s", s->name, e->msg);
    } else if (rst != INS_OK) { /* a second recorder failed in the same frame: both are said */
      char second[sizeof e->msg];
      snprintf(second, sizeof second, "%s", e->msg);
      *e = before;
      size_t n = strlen(e->msg);
      snprintf(e->msg + n, sizeof e->msg - n, "; and %s", second);
      ins_warn(ctx, "scene '%s': %s", s->name, second);
    }
  }
  return st;
}

static ins_status fjob_run(ins_job *j) {
  fjob *f = (fjob *)j;
  double t0 = ins_now();
  f->bytes_out = 0;
  ins_status st = finish_frame(f->ctx, f->s, &f->img, &f->zbuf, &f->zbuf_cap, &f->cam,
                               f->has_cb ? &f->cb : NULL, f->ann, f->index, f->step, f->time,
                               f->key, &j->err, &f->bytes_out);
  f->s->run.t_async += ins_now() - t0; /* writer only; read after it drained */
  return st;
}

/* Writer thread, queue lock held. */
static void fjob_done(ins_job *j) {
  fjob *f = (fjob *)j;
  scene *s = f->s;
  f->ctx->scenes->async_bytes += f->bytes_out;
  if (j->status != INS_OK && !s->run.async_failed) {
    s->run.async_failed = true;
    s->run.async_err = j->err;
  }
  f->next_free = s->fpool;
  s->fpool = f;
}

/* Rank 0, output.async: copy the composited frame and queue it.  Returns the
 * failure of an earlier frame found since the last call (reported once). */
static ins_status queue_frame(ins_context ctx, scene *s, const ins_camera *cam, bool has_cb,
                              const char *ann, int64_t key_step, double time, bool key) {
  ins_scenes *sc = ctx->scenes;
  ins_err *e = &ctx->err;
  ins_worker_lock(sc->writer);
  fjob *f = s->fpool;
  if (f) s->fpool = f->next_free;
  ins_status prev = INS_OK;
  if (s->run.async_failed) {
    s->run.async_failed = false;
    ctx->err = s->run.async_err;
    prev = s->run.async_err.status;
  }
  ins_worker_unlock(sc->writer);
  if (prev != INS_OK) {
    size_t n = strlen(e->msg);
    snprintf(e->msg + n, sizeof e->msg - n, " (an earlier frame, written asynchronously)");
  }
  if (!f) {
    f = ins_calloc(1, sizeof *f);
    if (!f) return prev != INS_OK ? prev : INS_ERR(e, INS_ERR_NOMEM, "out of memory (frame)");
    f->ctx = ctx;
    f->s = s;
  }
  ins_err tmp = {0};
  ins_status st = ins_image_resize(&tmp, &f->img, s->img.w, s->img.h);
  if (st != INS_OK) {
    ins_worker_lock(sc->writer);
    f->next_free = s->fpool;
    s->fpool = f;
    ins_worker_unlock(sc->writer);
    if (prev == INS_OK) ctx->err = tmp;
    return prev != INS_OK ? prev : st;
  }
  int64_t np = (int64_t)s->img.w * s->img.h;
  memcpy(f->img.rgba, s->img.rgba, (size_t)np * 4);
  memcpy(f->img.depth, s->img.depth, (size_t)np * sizeof *f->img.depth);
  f->cam = *cam;
  f->cb = s->cb;
  f->has_cb = has_cb;
  snprintf(f->ann, sizeof f->ann, "%s", ann);
  f->index = s->run.frame_index;
  f->step = key_step;
  f->time = time;
  f->key = key;
  f->base.run = fjob_run;
  f->base.done = fjob_done;
  f->base.bytes = (int64_t)sizeof *f + 12 * np;
  ins_worker_submit(sc->writer, &f->base);
  return prev;
}

/* CPU seconds of the calling thread. */
static double thread_cpu(void) {
  struct timespec ts;
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) return 0;
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* One frame: colours, camera, local render, composite, overlays and recorders
 * on rank 0.  Collective; every rank reaches every collective call even after
 * a local failure. */
static ins_status render_frame(ins_context ctx, scene *s, bool tween, int64_t key_step,
                               double frac_step, double time) {
  ins_scenes *sc = ctx->scenes;
  ins_err *e = &ctx->err;
  double t0 = ins_now();
  ins_status st = ensure_frame_buffers(ctx, s);
  INS_TRY(ins_agree(ctx, st, "scene setup"));
  bool found = false;
  INS_TRY(ins_agree(ctx, map_colors(ctx, s, tween, &found), "scene colours"));
  ins_status missing = INS_OK;
  if (s->color && !found && !s->missing_reported) {
    s->missing_reported = true;
    missing = INS_CTX_ERR(ctx, INS_ERR_FIELD,
                          "scene '%s': no extract of the scene carries the colour field '%s' (add "
                          "it to the extracts' fields); drawing material colours",
                          s->name, s->field);
  }
  ins_render_scene rs = {.width = s->width, .height = s->height, .nlights = s->nlights,
                         .nmat = s->nmat, .mat = s->mat_flat, .line_width = 1.5f,
                         .point_size = 3, .ndraw = s->nex, .draw = s->draw};
  memcpy(rs.bg, s->bg, sizeof rs.bg);
  memcpy(rs.lights, s->lights, sizeof rs.lights);
  rs.dflt = (ins_material){.id = 0, .rgb = {0.8f, 0.8f, 0.8f}, .diffuse = 1, .specular = 0.3f,
                           .shininess = 30, .opacity = 1};
  rs.edge_rgb[0] = rs.edge_rgb[1] = rs.edge_rgb[2] = 0.08f;
  INS_TRY(ins_agree(ctx, scene_camera(ctx, s, tween, frac_step, time, &rs.cam), "scene camera"));
  double t1 = ins_now();
  st = ins_image_resize(e, &s->img, s->width, s->height);
  if (st == INS_OK) {
    if (!sc->r) {
      /* llvmpipe's per-frame memory: kept by malloc rather than faulted in again
       * at every frame (docs/performance.md, "Pictures") */
      if (ctx->keep_heap) ins_malloc_keep_freed();
      st = ins_renderer_create(e, &sc->r);
    }
    if (st == INS_OK) st = ins_render(e, sc->r, &rs, &s->img);
    if (st != INS_OK && s->img.rgba) ins_image_clear(&s->img, s->bg);
    ins_render_times rt;
    ins_renderer_times(sc->r, &rt);
    s->run.t_upload += rt.upload;
    s->run.t_draw += rt.draw;
    s->run.t_read += rt.read;
    s->run.t_render_cpu += rt.cpu;
  }
  INS_TRY(ins_agree(ctx, st, "scene rendering"));
  double t2 = ins_now(), c2 = thread_cpu();
  INS_TRY(ins_agree(ctx, ins_composite(e, ctx->comm, &s->img), "compositing"));
  double t3 = ins_now();
  s->run.t_composite_cpu += thread_cpu() - c2;
  st = INS_OK;
  if (ctx->rank == 0) {
    char ann[160];
    if (tween)
      snprintf(ann, sizeof ann, "t = %.4g   step %.2f", time, frac_step);
    else
      snprintf(ann, sizeof ann, "t = %.4g   step %lld", time, (long long)key_step);
    bool has_cb = s->color && s->colorbar && found;
    if (sc->writer)
      st = queue_frame(ctx, s, &rs.cam, has_cb, ann, key_step, time, !tween);
    else
      st = finish_frame(ctx, s, &s->img, &s->zbuf, &s->zbuf_cap, &rs.cam, has_cb ? &s->cb : NULL,
                        ann, s->run.frame_index, key_step, time, !tween, e, &ctx->stats.bytes_written);
  }
  if (!tween) { /* the view of this key frame, for the scenes index */
    s->have_view = true;
    s->view_cam = rs.cam;
    s->view_lo = s->cb.lo;
    s->view_hi = s->cb.hi;
    s->view_step = key_step;
    s->view_time = time;
  }
  s->run.frame_index++;
  s->run.frames++;
  double t4 = ins_now();
  s->run.t_prepare += t1 - t0;
  if (s->run.frames == 1) s->run.t_render1 = t2 - t1;
  s->run.t_render += t2 - t1;
  s->run.t_composite += t3 - t2;
  s->run.t_record += t4 - t3;
  INS_TRY(ins_agree(ctx, st, "recording"));
  return missing;
}

/* The frame with the thread's MPI waits sleeping instead of polling
 * (comm/mpi.c): the ranks wait for each other's renders in the agreements and
 * in the composite, and at several ranks a core the waiting rank polls is a
 * core taken from a rank still drawing. */
ins_status ins_scene_render_frame(ins_context ctx, scene *s, bool tween, int64_t key_step,
                                  double frac_step, double time) {
  bool was = ins_mpi_polite(true);
  ins_status st = render_frame(ctx, s, tween, key_step, frac_step, time);
  ins_mpi_polite(was);
  return st;
}

/* ---------------------------------------------------------------- schedule */

static void alias_check(ins_context ctx, scene *s, double dt) {
  double samples, need;
  double dt_key = dt * (double)s->every;
  if (!ins_alias_check(s->freq, dt_key, s->min_samples, &samples, &need)) return;
  long ok_every = (long)floor(need / dt);
  char cad[128];
  if (ok_every >= 1)
    snprintf(cad, sizeof cad, "every: %ld (or less) at dt = %.4g", ok_every, dt);
  else
    snprintf(cad, sizeof cad, "a solver step below %.4g (even every: 1 is too coarse)", need);
  snprintf(s->alias_msg, sizeof s->alias_msg,
           "scene '%s': temporal aliasing: key frames every %.4g time units (every %ld steps of "
           "dt = %.4g) give %.3g samples per period of the characteristic frequency %.4g (%s); "
           "at least %.3g are needed: a key-frame interval of %.4g or less, i.e. %s; "
           "N_samp = tau N_per f = %.4g key frames per unit time (Eq. 17)",
           s->name, dt_key, s->every, dt, samples, s->freq, s->freq_src, s->min_samples, need, cad,
           s->min_samples * s->freq);
  s->run.alias_warnings++;
  ins_warn(ctx, "%s", s->alias_msg);
}

static void check_cadence(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  /* the solver's step: time since the previous ins_execute (context.c), also
   * when output.overlap hands over only the steps with something due */
  double dt = ctx->step_dt > 0 ? ctx->step_dt : 0;
  for (int i = 0; i < sc->n; i++) {
    scene *s = &sc->s[i];
    if (!s->alias) continue;
    if (s->last_dt < 0) { /* the config's dt, at start-up */
      alias_check(ctx, s, -s->last_dt);
      s->last_dt = -s->last_dt;
    }
    if (!(dt > 0)) continue;
    if (s->last_dt > 0 && fabs(dt - s->last_dt) <= 1e-6 * s->last_dt) continue;
    s->last_dt = dt;
    alias_check(ctx, s, dt);
  }
}

/* Rank 0: insitu_scenes.json in output.dir, every scene's extracts, the camera of its last key
 * frame and its colouring (output/scenes_index.c).  Other ranks: nothing. */
static ins_status write_scenes_index(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  if (ctx->rank != 0 || sc->n == 0) return INS_OK;
  ins_scene_view *v = ins_calloc((size_t)sc->n, sizeof *v);
  int total = 0;
  for (int i = 0; i < sc->n; i++) total += sc->s[i].nex;
  const char **names = ins_calloc((size_t)(total > 0 ? total : 1), sizeof *names);
  if (!v || !names) {
    ins_free(v);
    ins_free(names);
    return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the scenes index");
  }
  int k = 0;
  for (int i = 0; i < sc->n; i++) {
    scene *s = &sc->s[i];
    ins_scene_view *w = &v[i];
    w->name = s->name;
    w->nex = s->nex;
    w->ex = names + k;
    for (int j = 0; j < s->nex; j++) names[k++] = ctx->extracts[s->ex[j]].name;
    w->have_frame = s->have_view;
    if (!s->have_view) continue;
    w->step = s->view_step;
    w->time = s->view_time;
    memcpy(w->eye, s->view_cam.eye, sizeof w->eye);
    memcpy(w->at, s->view_cam.at, sizeof w->at);
    memcpy(w->up, s->view_cam.up, sizeof w->up);
    w->view_angle = s->view_cam.view_angle;
    w->color = s->color;
    w->field = s->field;
    w->comp = s->comp;
    w->colormap = ins_cmap_names[s->cb.cmap];
    w->range_mode = s->range_mode;
    w->lo = s->view_lo;
    w->hi = s->view_hi;
    w->has_cutoff = s->cb.has_cutoff;
    w->cutoff = s->cb.cutoff;
  }
  ins_status st = ins_scenes_index_write(&ctx->err, ctx->out_dir, v, sc->n, &ctx->stats.bytes_written);
  ins_free(v);
  ins_free(names);
  return st;
}

bool ins_scenes_due_at(ins_context ctx, int64_t step) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return false;
  for (int i = 0; i < sc->n; i++)
    if (step % sc->s[i].every == 0) return true;
  return false;
}

bool ins_scenes_due(ins_context ctx) { return ins_scenes_due_at(ctx, ctx->step); }

/* ---------------------------------------------------------------- registered recorders */

ins_status ins_scenes_register_recorder(ins_context ctx, const char *name,
                                        const ins_recorder_ops *ops, void *user) {
  ins_err *e = &ctx->err;
  INS_CHECK(e, name && ops, INS_ERR_ARG, "ins_recorder_register: name and ops must not be NULL");
  size_t len = strlen(name);
  INS_CHECK(e, len > 0 && len < sizeof ((ins_user_rec *)0)->name, INS_ERR_ARG,
            "ins_recorder_register: a recorder name has 1 to 63 characters");
  for (size_t i = 0; i < len; i++) {
    char c = name[i];
    INS_CHECK(e, (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                     c == '_' || c == '-',
              INS_ERR_ARG,
              "ins_recorder_register: recorder name '%s' has a character other than letters, "
              "digits, '_' and '-'",
              name);
  }
  INS_CHECK(e, !ins_recorder_find(name), INS_ERR_ARG,
            "ins_recorder_register: '%s' is a built-in recorder", name);
  INS_CHECK(e, ops->frame, INS_ERR_ARG, "ins_recorder_register: recorder '%s' has no frame callback",
            name);
  ins_scenes *sc = ctx->scenes;
  if (!sc) return INS_OK; /* no scene: nothing records */
  INS_CHECK(e, !sc->started, INS_ERR_STATE,
            "ins_recorder_register: recorder '%s' registered after the first ins_execute", name);
  for (ins_user_rec *u = sc->users; u; u = u->next)
    INS_CHECK(e, strcmp(u->name, name) != 0, INS_ERR_ARG,
              "ins_recorder_register: recorder '%s' registered twice", name);
  ins_user_rec *u = ins_calloc(1, sizeof *u);
  INS_CHECK(e, u, INS_ERR_NOMEM, "ins_recorder_register: out of memory");
  snprintf(u->name, sizeof u->name, "%s", name);
  u->ops = *ops;
  u->user = user;
  u->next = sc->users;
  sc->users = u;
  for (int i = 0; i < sc->n; i++)
    for (int r = 0; r < sc->s[i].nrec; r++) {
      ins_recorder *rec = &sc->s[i].rec[r];
      if (rec->unresolved && strcmp(rec->type, name) == 0) {
        rec->user = u;
        rec->unresolved = false;
      }
    }
  return INS_OK;
}

/* At the first execute: a recorder whose type was never registered is a
 * config error (reported once, the recorder switched off).  Collective. */
static ins_status check_recorder_types(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  ins_status st = INS_OK;
  for (int i = 0; i < sc->n; i++)
    for (int r = 0; r < sc->s[i].nrec; r++) {
      ins_recorder *rec = &sc->s[i].rec[r];
      if (!rec->unresolved) continue;
      if (st == INS_OK) st = INS_CTX_ERR(ctx, INS_ERR_CONFIG, "%s", rec->unresolved_msg);
      rec->failed = true;
    }
  return ins_agree(ctx, st, "recorder types");
}

int ins_scenes_find(ins_context ctx, const char *name) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return -1;
  for (int i = 0; i < sc->n; i++)
    if (strcmp(sc->s[i].name, name) == 0) return i;
  return -1;
}

void ins_scenes_gate(ins_context ctx, int i, bool gated, bool open) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || i < 0 || i >= sc->n) return;
  sc->s[i].gated = gated;
  sc->s[i].open = open;
}

ins_status ins_scenes_execute(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return INS_OK;
  sc->writer = ctx->rank == 0 ? ctx->writer : NULL;
  check_cadence(ctx);
  ins_status result = INS_OK;
  ins_err first = {0};
  if (!sc->started) {
    sc->started = true;
    result = check_recorder_types(ctx);
    if (result != INS_OK) first = ctx->err;
  }
  bool rendered = false; /* a key frame was made (the same on every rank) */
  for (int i = 0; i < sc->n; i++) {
    scene *s = &sc->s[i];
    if (ctx->step % s->every != 0) continue;
    if (s->gated && !s->open) continue; /* a trigger's scene outside its windows */
    ins_status st = ins_agree(ctx, ins_tween_run_extracts(ctx, s, false), "scene extracts");
    if (st == INS_OK && s->inbetween > 0 && s->prev.valid && s->prev.step < ctx->step)
      st = ins_tween_frames(ctx, s);
    if (st == INS_OK) st = ins_scene_render_frame(ctx, s, false, ctx->step, (double)ctx->step, ctx->time);
    if (st == INS_OK) rendered = true; /* agreed: every rank has the same st */
    if (s->inbetween > 0) {
      ins_status cs = ins_agree(ctx, ins_tween_capture(ctx, s), "keeping the key state");
      if (st == INS_OK) st = cs;
    }
    if (st != INS_OK && result == INS_OK) {
      result = st;
      first = ctx->err;
    }
  }
  if (result != INS_OK) ctx->err = first;
  if (rendered) {
    ins_status st = ins_agree(ctx, write_scenes_index(ctx), "the scenes index");
    if (st != INS_OK && result == INS_OK) result = st;
  }
  return result;
}

ins_status ins_scenes_finish(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return INS_OK;
  ins_status result = INS_OK;
  ins_worker_drain(ctx->writer);
  for (int i = 0; i < sc->n; i++) {
    scene *s = &sc->s[i];
    if (s->run.async_failed) { /* the last frames' failure, not reported yet */
      s->run.async_failed = false;
      ctx->err = s->run.async_err;
      if (result == INS_OK) result = s->run.async_err.status;
    }
    for (int r = 0; r < s->nrec; r++) {
      ins_status st = ins_recorder_close(&ctx->err, &s->rec[r]);
      if (st != INS_OK && result == INS_OK) result = st;
    }
    if (ctx->verbose >= 2 && ctx->rank == 0 && s->run.frames > 0)
      fprintf(stderr,
              "insitu: scene '%s': %lld frames, per frame %.4f s prepare, %.4f s render, %.4f s "
              "composite, %.4f s overlay+record%s; render of the first frame %.4f s, of later "
              "ones %.4f s\n",
              s->name, (long long)s->run.frames, s->run.t_prepare / s->run.frames, s->run.t_render / s->run.frames,
              s->run.t_composite / s->run.frames,
              (ctx->async ? s->run.t_async : s->run.t_record) / s->run.frames,
              ctx->async ? " on the writer thread (hand-off on the main thread: see below)" : "",
              s->run.t_render1,
              s->run.frames > 1 ? (s->run.t_render - s->run.t_render1) / (double)(s->run.frames - 1) : 0.0);
    if (ctx->verbose >= 2 && ctx->rank == 0 && s->run.frames > 0 && ctx->async)
      fprintf(stderr, "insitu: scene '%s': per frame %.4f s handing the frame to the writer\n",
              s->name, s->run.t_record / s->run.frames);
    for (int r = 0; ctx->verbose >= 2 && ctx->rank == 0 && r < s->nrec; r++)
      if (s->rec[r].frames > 0)
        fprintf(stderr, "insitu: scene '%s': recorder %s: %lld frames, %.4f s and %lld bytes per frame\n",
                s->name, s->rec[r].ops->type, (long long)s->rec[r].frames,
                s->rec[r].seconds / s->rec[r].frames, (long long)(s->rec[r].bytes / s->rec[r].frames));
  }
  return result;
}

static void key_free(key_state *k) {
  ins_free(k->xyz);
  for (int i = 0; i < k->nf_cap; i++) {
    ins_free(k->fc[i].v);
    ins_free(k->fc[i].present);
  }
  ins_free(k->fc);
  ins_free(k->st.act);
  ins_free(k->st.shell_act);
  ins_free(k->st.remote_act);
  ins_free(k->st.vis);
}

/* Everything a scene owns (its recorders closed, errors not reported). */
static void scene_free(ins_context ctx, scene *s) {
  for (int r = 0; r < s->nrec; r++) ins_recorder_close(&ctx->err, &s->rec[r]);
  ins_free(s->rec);
  ins_free(s->ex);
  for (int m = 0; m < s->nmat; m++) {
    ins_free(s->mats[m].hold);
    ins_free(s->mats[m].interp);
  }
  ins_free(s->mats);
  ins_free(s->mat_flat);
  ins_free(s->keys);
  ins_free(s->table);
  for (int j = 0; s->exc && j < s->nex; j++) ins_free(s->exc[j].table);
  ins_free(s->exc);
  key_free(&s->prev);
  ins_free(s->node_mat_held);
  while (s->fpool) {
    fjob *f = s->fpool;
    s->fpool = f->next_free;
    ins_image_free(&f->img);
    ins_free(f->zbuf);
    ins_free(f);
  }
  for (int j = 0; s->rprev && j < s->nex; j++) ins_pd_free(&s->rprev[j]);
  ins_free(s->rprev);
  for (int j = 0; s->scratch && j < s->nex; j++) ins_pd_free(&s->scratch[j]);
  ins_free(s->scratch);
  for (int j = 0; s->colors && j < s->nex; j++) ins_free(s->colors[j]);
  ins_free(s->colors);
  ins_free(s->colors_cap);
  ins_free(s->draw);
  ins_image_free(&s->img);
  ins_free(s->zbuf);
  ins_font_close(&s->font);
}

static void scenes_free(ins_context ctx, ins_scenes *sc) {
  if (!sc) return;
  ins_renderer_destroy(&sc->r); /* first: its context last drew into the scenes' images */
  for (int i = 0; i < sc->n; i++) scene_free(ctx, &sc->s[i]);
  ins_free(sc->s);
  while (sc->users) {
    ins_user_rec *u = sc->users;
    sc->users = u->next;
    ins_free(u);
  }
  ins_free(sc);
}

void ins_scenes_free(ins_context ctx) {
  scenes_free(ctx, ctx->scenes);
  ctx->scenes = NULL;
}

int64_t ins_scenes_nonfinite(ins_context ctx, int scene_index, int64_t *frames) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return -1;
  if (frames) *frames = sc->s[scene_index].run.nonfinite_frames;
  return sc->s[scene_index].nonfinite_last;
}

int ins_scenes_alias_warnings(ins_context ctx, int scene_index, const char **msg) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return -1;
  if (msg) *msg = sc->s[scene_index].alias_msg;
  return sc->s[scene_index].run.alias_warnings;
}

int64_t ins_scenes_frames(ins_context ctx, int scene_index) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return -1;
  return sc->s[scene_index].run.frames;
}

bool ins_scenes_times(ins_context ctx, int scene_index, ins_scene_times *out) {
  ins_scenes *sc = ctx->scenes;
  memset(out, 0, sizeof *out);
  if (!sc || scene_index < 0 || scene_index >= sc->n) return false;
  ins_worker_drain(ctx->writer); /* output.async: the recorders' figures are complete */
  const scene *s = &sc->s[scene_index];
  out->frames = s->run.frames;
  out->prepare = s->run.t_prepare;
  out->render = s->run.t_render;
  out->render_upload = s->run.t_upload;
  out->render_draw = s->run.t_draw;
  out->render_read = s->run.t_read;
  out->render_cpu = s->run.t_render_cpu;
  out->composite = s->run.t_composite;
  out->composite_cpu = s->run.t_composite_cpu;
  out->record = s->run.t_record + s->run.t_async; /* hand-off + writer thread when async */
  for (int r = 0; r < s->nrec; r++) {
    out->rec_seconds += s->rec[r].seconds;
    out->rec_write += s->rec[r].write_seconds;
    out->rec_background += s->rec[r].background_seconds;
    out->rec_bytes += s->rec[r].bytes;
  }
  return true;
}

const ins_polydata *ins_scenes_tween_pd(ins_context ctx, int scene_index, int j) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return NULL;
  scene *s = &sc->s[scene_index];
  return s->scratch && j >= 0 && j < s->nex ? &s->scratch[j] : NULL;
}

int64_t ins_scenes_async_bytes(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || !ctx->writer) return 0;
  ins_worker_drain(ctx->writer);
  ins_worker_lock(ctx->writer);
  int64_t b = sc->async_bytes;
  ins_worker_unlock(ctx->writer);
  return b;
}

bool ins_scenes_last_camera(ins_context ctx, int scene_index, ins_camera *cam) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return false;
  *cam = sc->s[scene_index].last_cam;
  return true;
}

/* ---- a new config during the run (runtime/reload.c) ---- */

int ins_scenes_count(const ins_scenes *sc) { return sc ? sc->n : 0; }

static int old_index(const ins_scenes *old, const char *name) {
  for (int j = 0; old && j < old->n; j++)
    if (strcmp(old->s[j].name, name) == 0) return j;
  return -1;
}

static ins_cfg_node *recorders_node(const scene *s) {
  ins_cfg_node *n = ins_cfg_peek(s->node, "recorders");
  return n ? n : ins_cfg_peek(s->node, "recorder");
}

ins_status ins_scenes_reload_check(ins_context ctx, const ins_scenes *old) {
  ins_scenes *sc = ctx->scenes;
  for (int i = 0; sc && i < sc->n; i++) {
    scene *s = &sc->s[i];
    int j = old_index(old, s->name);
    if (j >= 0 && !ins_cfg_node_equal(old->s[j].node, s->node)) {
      const scene *o = &old->s[j];
      if (s->width != o->width || s->height != o->height)
        return ins_cfg_error(&ctx->err, &ctx->cfg, s->node,
                             "reload: scene '%s': the image size cannot change during a run "
                             "(%dx%d; its recorders go on in the same files): give the new view "
                             "another scene name",
                             s->name, o->width, o->height);
      if (!ins_cfg_node_equal(recorders_node(o), recorders_node(s)))
        return ins_cfg_error(&ctx->err, &ctx->cfg, recorders_node(s) ? recorders_node(s) : s->node,
                             "reload: scene '%s': its recorders cannot change during a run (they "
                             "go on in the same files): give the new recorders another scene name",
                             s->name);
      continue; /* takes the old scene's recorders over */
    }
    if (j >= 0) continue; /* unchanged: the old scene stays */
    /* a new scene: its registered recorder types are the run's */
    for (int r = 0; r < s->nrec; r++) {
      ins_recorder *rec = &s->rec[r];
      if (!rec->unresolved) continue;
      for (const ins_user_rec *u = old ? old->users : NULL; u; u = u->next)
        if (strcmp(u->name, rec->type) == 0) {
          rec->user = u;
          rec->unresolved = false;
        }
      if (rec->unresolved && old && old->started)
        return ins_cfg_error(&ctx->err, &ctx->cfg, rec->node ? rec->node : s->node, "%s",
                             rec->unresolved_msg);
    }
  }
  return INS_OK;
}

ins_status ins_scenes_adopt(ins_context ctx, ins_scenes *old, const int *exmap, int *scmap) {
  ins_scenes *sc = ctx->scenes;
  ins_status result = INS_OK;
  ins_worker_drain(ctx->writer); /* frames in flight point at the old scenes */
  for (int j = 0; old && j < old->n; j++) scmap[j] = -1;
  if (old && sc) {
    sc->r = old->r; /* the GL context and its buffers */
    old->r = NULL;
    sc->users = old->users;
    old->users = NULL;
    sc->started = old->started;
    sc->async_bytes = old->async_bytes;
  }
  for (int i = 0; sc && i < sc->n; i++) {
    scene *s = &sc->s[i];
    int j = old_index(old, s->name);
    if (j < 0) continue; /* a new scene: starts now */
    scene *o = &old->s[j];
    scmap[j] = i;
    if (ins_cfg_node_equal(o->node, s->node)) { /* unchanged: the old scene, state and all */
      scene t = *s;
      *s = *o;
      *o = t;
      for (int k = 0; k < s->nex; k++) s->ex[k] = exmap[s->ex[k]];
      for (int r = 0; r < s->nrec; r++) s->rec[r].scene = s->name; /* it moved */
      for (fjob *f = s->fpool; f; f = f->next_free) f->s = s;
      continue;
    }
    /* changed: the new settings, the old recorders (the same files go on),
     * frame numbers and counters; the in-between state starts again */
    ins_recorder *rec = s->rec;
    int nrec = s->nrec;
    s->rec = o->rec;
    s->nrec = o->nrec;
    o->rec = rec;
    o->nrec = nrec;
    for (int r = 0; r < s->nrec; r++) s->rec[r].scene = s->name;
    s->run = o->run;
    s->open = o->open;
  }
  /* removed scenes: their recorders finish (the movie is complete) */
  for (int j = 0; old && j < old->n; j++) {
    if (scmap[j] >= 0) continue;
    for (int r = 0; r < old->s[j].nrec; r++) {
      ins_status st = ins_recorder_close(&ctx->err, &old->s[j].rec[r]);
      if (st != INS_OK && result == INS_OK) result = st;
    }
  }
  scenes_free(ctx, old);
  return result;
}
