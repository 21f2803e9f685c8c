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
#include "render.h"
#include "writer.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

/* ---------------------------------------------------------------- kernels */

void ins_lerp(double *out, const double *a, const double *b, int64_t n, double s) {
  if (s == 0.0) {
    memmove(out, a, (size_t)n * sizeof(double));
  } else if (s == 1.0) {
    memmove(out, b, (size_t)n * sizeof(double));
  } else {
    for (int64_t i = 0; i < n; i++) out[i] = a[i] + s * (b[i] - a[i]);
  }
}

bool ins_alias_check(double f, double dt_key, double min_samples, double *samples,
                     double *dt_needed) {
  *samples = f > 0 && dt_key > 0 ? 1.0 / (f * dt_key) : INFINITY;
  *dt_needed = f > 0 && min_samples > 0 ? 1.0 / (f * min_samples) : INFINITY;
  return *samples < min_samples;
}

/* ---------------------------------------------------------------- state */

typedef struct window {
  double t0, t1;
} window;

typedef struct mat_cfg {
  ins_material m;
  int nhold, ninterp;
  window *hold, *interp;
} mat_cfg;

typedef struct field_copy {
  ins_field *f;
  double *v;          /* nodal: n_nodes*ncomp; element: total elements*ncomp */
  int64_t cap;
  uint8_t *present;   /* element fields: per block, has values */
  int64_t present_cap;
} field_copy;

typedef struct key_state {
  bool valid;
  int64_t step;
  double time;
  double *xyz;
  int64_t xyz_cap;
  int nf, nf_cap;
  field_copy *fc;
  ins_seva_state st;
  int64_t st_hex, st_shell, st_remote; /* sizes of the copies */
} key_state;

typedef struct scene {
  char name[INS_NAME_MAX];
  ins_cfg_node *node;
  int nex;
  int *ex;
  int rep;
  /* colour */
  bool color;
  char field[INS_NAME_MAX];
  int comp;           /* -1: magnitude */
  int range_mode;     /* 0 fixed, 1 running, 2 per_step */
  ins_colorby cb;
  bool colorbar;
  bool run_valid;
  double run_lo, run_hi;
  bool missing_reported;
  /* camera */
  bool fit, refit, fitted;
  double pos[3], at[3], up[3], dir[3], view_angle, zoom;
  double orbit;
  bool orbit_time;
  bool origin_set;
  double orbit_t0;
  int64_t orbit_s0;
  ins_camera base;
  int nlights;
  ins_light lights[INS_MAX_LIGHTS];
  int nmat;
  mat_cfg *mats;
  ins_material *mat_flat;
  /* image */
  int width, height;
  float bg[4], fg[3];
  const char *font_path;
  long font_size;
  const char *title;
  bool annotate;
  /* cadence and recorders */
  long every, inbetween;
  int nrec;
  ins_recorder *rec;
  bool rec_reported;
  /* aliasing */
  bool alias;
  double freq, min_samples;
  const char *freq_src;
  double last_dt;
  int alias_warnings;
  int64_t nonfinite_last;  /* non-finite colour values in the last frame (max over ranks) */
  int64_t nonfinite_frames; /* frames that had any */
  char alias_msg[1024];
  /* in-betweening */
  key_state prev;
  uint8_t *node_mat_held;  /* scratch: node held in this frame */
  int64_t held_cap;
  /* per frame scratch */
  ins_polydata *scratch;   /* nex polydatas for in-between runs */
  ins_drawable *draw;
  uint8_t **colors;
  int64_t *colors_cap;
  ins_image img;
  float *zbuf;
  int64_t zbuf_cap;
  ins_font *font;
  int64_t frame_index;
  /* figures */
  int64_t frames;
  double t_prepare, t_render, t_composite, t_record;
  double t_render1; /* the first frame's render (the GL context, first uploads) */
  /* output.async: finished frames go to the writer thread (rank 0), which
   * draws the overlays and runs the recorders; fields below under its lock */
  struct fjob *fpool;
  double t_async;      /* overlay+record seconds on the writer thread */
  bool async_failed;
  ins_err async_err;
} scene;

/* A finished frame handed to the writer thread. */
typedef struct fjob {
  ins_job base;
  ins_context ctx;
  scene *s;
  struct fjob *next_free;
  ins_image img;       /* copy of the composited frame */
  float *zbuf;
  int64_t zbuf_cap;
  ins_camera cam;
  ins_colorby cb;
  bool has_cb;
  char ann[160];
  int64_t index, step;
  double time;
  bool key;
  int64_t bytes_out;
} fjob;

struct ins_scenes {
  int n;
  scene *s;
  ins_renderer *r;
  struct ins_writer *writer; /* the context's, when output.async (rank 0 uses it) */
  int64_t async_bytes;       /* frame bytes written by the writer (its lock) */
};

/* ---------------------------------------------------------------- config */

static const float palette[8][3] = {{0.80f, 0.80f, 0.82f}, {0.85f, 0.45f, 0.25f},
                                    {0.30f, 0.55f, 0.85f}, {0.45f, 0.75f, 0.40f},
                                    {0.90f, 0.75f, 0.30f}, {0.65f, 0.45f, 0.80f},
                                    {0.40f, 0.80f, 0.80f}, {0.85f, 0.40f, 0.55f}};

static ins_status get_rgb(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                          float *rgb, int ncomp) {
  ins_cfg_node *n = ins_cfg_get(map, key);
  if (!n) return INS_OK;
  double v[4];
  int k = 0;
  INS_TRY(ins_cfg_doubles(e, cfg, map, key, 3, ncomp, v, &k));
  for (int i = 0; i < k; i++) {
    if (!(v[i] >= 0 && v[i] <= 1))
      return ins_cfg_error(e, cfg, n, "colour components must lie in [0,1]");
    rgb[i] = (float)v[i];
  }
  return INS_OK;
}

static ins_status get_vec3(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                           double *v, bool *given) {
  int k = 0;
  if (given) *given = ins_cfg_get(map, key) != NULL;
  if (!ins_cfg_get(map, key)) return INS_OK;
  return ins_cfg_doubles(e, cfg, map, key, 3, 3, v, &k);
}

static ins_status scalar_double(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, double *v) {
  if (n->kind != INS_CFG_SCALAR) return ins_cfg_error(e, cfg, n, "expected a number");
  char *end;
  *v = strtod(n->value, &end);
  if (end == n->value || *end || !isfinite(*v)) return ins_cfg_error(e, cfg, n, "expected a number");
  return INS_OK;
}

/* A list of [t0, t1] time windows. */
static ins_status get_windows(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                              window **out, int *nout) {
  ins_cfg_node *n = ins_cfg_get(map, key);
  if (!n) return INS_OK;
  if (n->kind != INS_CFG_SEQ)
    return ins_cfg_error(e, cfg, n, "expected a list of [t0, t1] time windows");
  bool single = n->n == 2 && n->child[0]->kind == INS_CFG_SCALAR; /* one window written flat */
  int count = single ? 1 : n->n;
  *out = ins_calloc((size_t)(count > 0 ? count : 1), sizeof **out);
  INS_CHECK(e, *out, INS_ERR_NOMEM, "out of memory reading time windows");
  *nout = count;
  for (int i = 0; i < count; i++) {
    const ins_cfg_node *w = single ? n : n->child[i];
    if (w->kind != INS_CFG_SEQ || w->n != 2)
      return ins_cfg_error(e, cfg, w, "a time window is a list [t0, t1]");
    INS_TRY(scalar_double(e, cfg, w->child[0], &(*out)[i].t0));
    INS_TRY(scalar_double(e, cfg, w->child[1], &(*out)[i].t1));
    if (!((*out)[i].t1 >= (*out)[i].t0))
      return ins_cfg_error(e, cfg, w, "a time window [t0, t1] needs t1 >= t0");
  }
  return INS_OK;
}

static ins_status parse_color_by(ins_context ctx, scene *s, ins_cfg_node *cb) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (cb->kind == INS_CFG_SCALAR) { /* color_by: pressure */
    snprintf(s->field, sizeof s->field, "%s", cb->value);
  } else {
    if (cb->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, cb, "expected a map or a field name");
    const char *field = NULL, *comp = "magnitude";
    INS_TRY(ins_cfg_string(e, cfg, cb, "field", NULL, &field));
    if (!field) return ins_cfg_error(e, cfg, cb, "color_by needs a 'field'");
    snprintf(s->field, sizeof s->field, "%s", field);
    INS_TRY(ins_cfg_string(e, cfg, cb, "component", "magnitude", &comp));
    static const char *const comps[] = {"x", "y", "z", "0", "1", "2", "3", "4", "5"};
    s->comp = -2;
    if (strcmp(comp, "magnitude") == 0) s->comp = -1;
    for (int i = 0; i < 9; i++)
      if (strcmp(comp, comps[i]) == 0) s->comp = i < 3 ? i : i - 3;
    if (s->comp == -2)
      return ins_cfg_error(e, cfg, ins_cfg_get(cb, "component"),
                           "component must be magnitude, x, y, z or 0..5");
    ins_cfg_node *rn = ins_cfg_get(cb, "range");
    if (rn && rn->kind == INS_CFG_SEQ) {
      double v[2];
      int k;
      INS_TRY(ins_cfg_doubles(e, cfg, cb, "range", 2, 2, v, &k));
      if (!(v[1] > v[0])) return ins_cfg_error(e, cfg, rn, "a fixed range [lo, hi] needs hi > lo");
      s->range_mode = 0;
      s->cb.lo = v[0];
      s->cb.hi = v[1];
    } else {
      static const char *const modes[] = {"running", "per_step", NULL};
      int m = 0;
      INS_TRY(ins_cfg_enum(e, cfg, cb, "range", modes, 0, &m));
      s->range_mode = m + 1;
    }
    int cm = 0;
    INS_TRY(ins_cfg_enum(e, cfg, cb, "colormap", ins_cmap_names, INS_CMAP_VIRIDIS, &cm));
    s->cb.cmap = cm;
    if (ins_cfg_get(cb, "cutoff")) {
      s->cb.has_cutoff = true;
      INS_TRY(ins_cfg_double(e, cfg, cb, "cutoff", 0, -INFINITY, INFINITY, &s->cb.cutoff));
    }
    INS_TRY(get_rgb(e, cfg, cb, "neutral_color", s->cb.neutral, 3));
    INS_TRY(get_rgb(e, cfg, cb, "nan_color", s->cb.nan_rgb, 3));
    INS_TRY(ins_cfg_bool(e, cfg, cb, "colorbar", true, &s->colorbar));
  }
  s->color = true;
  return INS_OK;
}

static ins_status parse_camera(ins_context ctx, scene *s, ins_cfg_node *cam) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (cam->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, cam, "expected a map");
  bool has_pos = false, has_at = false;
  INS_TRY(get_vec3(e, cfg, cam, "position", s->pos, &has_pos));
  INS_TRY(get_vec3(e, cfg, cam, "look_at", s->at, &has_at));
  INS_TRY(get_vec3(e, cfg, cam, "up", s->up, NULL));
  INS_TRY(get_vec3(e, cfg, cam, "direction", s->dir, NULL));
  INS_TRY(ins_cfg_double(e, cfg, cam, "view_angle", 30, 1, 170, &s->view_angle));
  INS_TRY(ins_cfg_double(e, cfg, cam, "zoom", 1, 0.01, 100, &s->zoom));
  INS_TRY(ins_cfg_bool(e, cfg, cam, "fit", !(has_pos && has_at), &s->fit));
  INS_TRY(ins_cfg_bool(e, cfg, cam, "refit", false, &s->refit));
  INS_TRY(ins_cfg_double(e, cfg, cam, "orbit", 0, -360, 360, &s->orbit));
  static const char *const per[] = {"step", "time", NULL};
  int p = 0;
  INS_TRY(ins_cfg_enum(e, cfg, cam, "orbit_per", per, 0, &p));
  s->orbit_time = p == 1;
  if (!s->fit && !(has_pos && has_at))
    return ins_cfg_error(e, cfg, cam, "a camera without fit needs position and look_at");
  if (has_pos && has_at && !s->fit) {
    double d[3] = {s->pos[0] - s->at[0], s->pos[1] - s->at[1], s->pos[2] - s->at[2]};
    if (!(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > 0))
      return ins_cfg_error(e, cfg, cam, "position and look_at must differ");
  }
  if (has_pos && has_at && s->fit && !ins_cfg_get(cam, "direction"))
    for (int i = 0; i < 3; i++) s->dir[i] = s->pos[i] - s->at[i];
  return INS_OK;
}

static ins_status parse_lights(ins_context ctx, scene *s, ins_cfg_node *ln) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (ln->kind != INS_CFG_SEQ) return ins_cfg_error(e, cfg, ln, "expected a list of lights");
  if (ln->n > INS_MAX_LIGHTS)
    return ins_cfg_error(e, cfg, ln, "at most %d lights (got %d)", INS_MAX_LIGHTS, ln->n);
  s->nlights = ln->n;
  for (int i = 0; i < ln->n; i++) {
    ins_cfg_node *l = ln->child[i];
    if (l->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, l, "a light is a map");
    ins_light *L = &s->lights[i];
    L->rgb[0] = L->rgb[1] = L->rgb[2] = 1;
    bool has_pos = false;
    INS_TRY(get_vec3(e, cfg, l, "position", L->pos, &has_pos));
    INS_TRY(get_rgb(e, cfg, l, "color", L->rgb, 3));
    INS_TRY(ins_cfg_bool(e, cfg, l, "directional", false, &L->directional));
    INS_TRY(ins_cfg_bool(e, cfg, l, "headlight", !has_pos, &L->headlight));
  }
  return INS_OK;
}

static ins_status parse_materials(ins_context ctx, scene *s, ins_cfg_node *mn) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (mn->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, mn, "expected a map number -> material");
  s->mats = ins_calloc((size_t)(mn->n > 0 ? mn->n : 1), sizeof *s->mats);
  s->mat_flat = ins_calloc((size_t)(mn->n > 0 ? mn->n : 1), sizeof *s->mat_flat);
  INS_CHECK(e, s->mats && s->mat_flat, INS_ERR_NOMEM, "out of memory reading materials");
  for (int i = 0; i < mn->n; i++) {
    ins_cfg_node *m = mn->child[i];
    m->used = true;
    char *end;
    long id = strtol(m->key, &end, 10);
    if (end == m->key || *end) return ins_cfg_error(e, cfg, m, "a material key is its number");
    if (m->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, m, "a material is a map");
    s->nmat = i + 1;
    mat_cfg *mc = &s->mats[i];
    mc->m.id = (int)id;
    memcpy(mc->m.rgb, palette[((id % 8) + 8) % 8], sizeof mc->m.rgb);
    double d, sp, sh, op;
    INS_TRY(get_rgb(e, cfg, m, "color", mc->m.rgb, 3));
    INS_TRY(ins_cfg_double(e, cfg, m, "diffuse", 1, 0, 1, &d));
    INS_TRY(ins_cfg_double(e, cfg, m, "specular", 0.3, 0, 1, &sp));
    INS_TRY(ins_cfg_double(e, cfg, m, "shininess", 30, 0, 128, &sh));
    INS_TRY(ins_cfg_double(e, cfg, m, "opacity", 1, 0, 1, &op));
    mc->m.diffuse = (float)d;
    mc->m.specular = (float)sp;
    mc->m.shininess = (float)sh;
    mc->m.opacity = (float)op;
    INS_TRY(get_windows(e, cfg, m, "hold", &mc->hold, &mc->nhold));
    INS_TRY(get_windows(e, cfg, m, "interpolate", &mc->interp, &mc->ninterp));
    s->mat_flat[i] = mc->m;
  }
  return INS_OK;
}

static ins_status parse_recorder(ins_context ctx, scene *s, ins_cfg_node *rn, ins_recorder *r,
                                 long *every, long *inbetween) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (rn->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, rn, "a recorder is a map");
  const char *type = NULL;
  INS_TRY(ins_cfg_string(e, cfg, rn, "type", NULL, &type));
  if (!type) return ins_cfg_error(e, cfg, rn, "a recorder needs a 'type' (null, png, exr, video)");
  const ins_recorder_ops *ops = ins_recorder_find(type);
  if (!ops)
    return ins_cfg_error(e, cfg, ins_cfg_get(rn, "type"),
                         "unknown recorder type '%s' (null, png, exr, video)", type);
  ins_recorder_init(r, ops);
  char dflt[512];
  snprintf(dflt, sizeof dflt, ops->default_path, s->name);
  const char *path = dflt;
  INS_TRY(ins_cfg_string(e, cfg, rn, "path", dflt, &path));
  int n = path[0] == '/' ? snprintf(r->path, sizeof r->path, "%s", path)
                         : snprintf(r->path, sizeof r->path, "%s/%s", ctx->out_dir, path);
  if (n < 0 || (size_t)n >= sizeof r->path) return ins_cfg_error(e, cfg, rn, "path too long");
  if ((ops == &ins_rec_png_ops || ops == &ins_rec_exr_ops) && !ins_recorder_pattern_ok(r->path))
    return ins_cfg_error(e, cfg, ins_cfg_get(rn, "path"),
                         "an image-sequence path needs exactly one %%d or %%0Nd (the frame number)");
  INS_TRY(ins_cfg_double(e, cfg, rn, "fps", 30, 0.1, 1000, &r->fps));
  INS_TRY(ins_cfg_int(e, cfg, rn, "every", *every, 1, 1000000000, every));
  INS_TRY(ins_cfg_int(e, cfg, rn, "inbetween", *inbetween, 0, 1000, inbetween));
  if (ops == &ins_rec_video_ops) {
    char dcodec[32], dpreset[32]; /* defaults, copied: r->codec is overwritten below */
    snprintf(dcodec, sizeof dcodec, "%s", r->codec);
    snprintf(dpreset, sizeof dpreset, "%s", r->preset);
    const char *codec = dcodec, *preset = dpreset;
    long crf = r->crf, rate = (long)r->bitrate;
    INS_TRY(ins_cfg_string(e, cfg, rn, "codec", codec, &codec));
    INS_TRY(ins_cfg_string(e, cfg, rn, "preset", preset, &preset));
    INS_TRY(ins_cfg_int(e, cfg, rn, "crf", crf, 0, 51, &crf));
    INS_TRY(ins_cfg_int(e, cfg, rn, "bitrate", rate, 10000, 1000000000, &rate));
    if (strlen(codec) >= sizeof r->codec || strlen(preset) >= sizeof r->preset)
      return ins_cfg_error(e, cfg, rn, "codec and preset names are at most %d characters",
                           (int)sizeof r->codec - 1);
    snprintf(r->codec, sizeof r->codec, "%s", codec);
    snprintf(r->preset, sizeof r->preset, "%s", preset);
    r->crf = (int)crf;
    r->bitrate = rate;
    if (s->width % 2 || s->height % 2)
      return ins_cfg_error(e, cfg, rn, "a video needs an even image width and height (%dx%d)",
                           s->width, s->height);
  }
  if (ops == &ins_rec_exr_ops) {
    INS_TRY(ins_cfg_bool(e, cfg, rn, "depth", true, &r->depth));
    static const char *const px[] = {"half", "float", NULL};
    int p = 0;
    INS_TRY(ins_cfg_enum(e, cfg, rn, "pixel", px, 0, &p));
    r->half = p == 0;
    static const char *const comp[] = {"none", "rle", "zips", "zip", "piz", NULL};
    int c = 3;
    INS_TRY(ins_cfg_enum(e, cfg, rn, "compression", comp, 3, &c));
    r->compression = c;
  }
  if (ops->parse) INS_TRY(ops->parse(e, cfg, rn, r));
  return INS_OK;
}

static ins_status parse_scene(ins_context ctx, scene *s, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  node->used = true;
  s->node = node;
  if (node->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, node, "a scene is a map");
  if (strlen(node->key) >= INS_NAME_MAX)
    return ins_cfg_error(e, cfg, node, "scene name longer than %d characters", INS_NAME_MAX - 1);
  snprintf(s->name, sizeof s->name, "%s", node->key);
  /* defaults */
  s->comp = -1;
  s->range_mode = 1;
  s->cb.cmap = INS_CMAP_VIRIDIS;
  s->cb.neutral[0] = s->cb.neutral[1] = s->cb.neutral[2] = 0.72f;
  s->cb.nan_rgb[0] = 1.0f, s->cb.nan_rgb[1] = 0.0f, s->cb.nan_rgb[2] = 1.0f;
  s->colorbar = true;
  s->fit = true;
  s->up[2] = 1;
  s->dir[0] = 1, s->dir[1] = -1.4, s->dir[2] = 0.9;
  s->view_angle = 30;
  s->zoom = 1;
  s->bg[0] = 0.10f, s->bg[1] = 0.11f, s->bg[2] = 0.13f, s->bg[3] = 1;
  s->fg[0] = s->fg[1] = s->fg[2] = 0.95f;
  s->annotate = true;
  s->every = ctx->every;
  s->min_samples = 10;

  const char **names = NULL;
  int nn = 0;
  ins_cfg_node *exn = ins_cfg_get(node, "extracts");
  if (!exn) return ins_cfg_error(e, cfg, node, "a scene needs 'extracts' (a list of extract names)");
  INS_TRY(ins_cfg_strings(e, cfg, node, "extracts", &names, &nn));
  s->ex = ins_calloc((size_t)(nn > 0 ? nn : 1), sizeof *s->ex);
  if (!s->ex) {
    ins_free(names);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory reading scene '%s'", s->name);
  }
  for (int i = 0; i < nn; i++) {
    int k = -1;
    for (int j = 0; j < ctx->n_extracts; j++)
      if (strcmp(ctx->extracts[j].name, names[i]) == 0) k = j;
    if (k < 0) {
      ins_status st = ins_cfg_error(e, cfg, exn->kind == INS_CFG_SEQ ? exn->child[i] : exn,
                                    "no extract named '%s'", names[i]);
      ins_free(names);
      return st;
    }
    s->ex[s->nex++] = k;
  }
  ins_free(names);
  int rep = 0;
  INS_TRY(ins_cfg_enum(e, cfg, node, "representation", ins_rep_names, 0, &rep));
  s->rep = rep;
  INS_TRY(ins_cfg_int(e, cfg, node, "every", s->every, 1, 1000000000, &s->every));
  INS_TRY(ins_cfg_int(e, cfg, node, "inbetween", 0, 0, 1000, &s->inbetween));
  ins_cfg_node *n;
  if ((n = ins_cfg_get(node, "color_by"))) INS_TRY(parse_color_by(ctx, s, n));
  if ((n = ins_cfg_get(node, "camera"))) INS_TRY(parse_camera(ctx, s, n));
  if ((n = ins_cfg_get(node, "lights"))) INS_TRY(parse_lights(ctx, s, n));
  else {
    s->nlights = 1;
    s->lights[0] = (ins_light){.rgb = {0.9f, 0.9f, 0.9f}, .headlight = true};
  }
  if ((n = ins_cfg_get(node, "materials"))) INS_TRY(parse_materials(ctx, s, n));
  long w = 800, h = 600;
  if ((n = ins_cfg_get(node, "image"))) {
    if (n->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, n, "expected a map");
    INS_TRY(ins_cfg_int(e, cfg, n, "width", 800, 16, 16384, &w));
    INS_TRY(ins_cfg_int(e, cfg, n, "height", 600, 16, 16384, &h));
    INS_TRY(get_rgb(e, cfg, n, "background", s->bg, 3));
    INS_TRY(get_rgb(e, cfg, n, "foreground", s->fg, 3));
    INS_TRY(ins_cfg_string(e, cfg, n, "font", NULL, &s->font_path));
    INS_TRY(ins_cfg_int(e, cfg, n, "font_size", 0, 0, 512, &s->font_size));
  }
  s->width = (int)w;
  s->height = (int)h;
  INS_TRY(ins_cfg_string(e, cfg, node, "title", NULL, &s->title));
  INS_TRY(ins_cfg_bool(e, cfg, node, "annotation", true, &s->annotate));

  ins_cfg_node *one = ins_cfg_get(node, "recorder"), *many = ins_cfg_get(node, "recorders");
  if (one && many) return ins_cfg_error(e, cfg, many, "give either 'recorder' or 'recorders'");
  ins_cfg_node *rl = one ? one : many;
  if (rl && rl->kind == INS_CFG_SEQ && rl->n == 0)
    return ins_cfg_error(e, cfg, rl, "an empty list of recorders");
  int nrec = !rl ? 0 : rl->kind == INS_CFG_SEQ ? rl->n : 1;
  s->rec = ins_calloc((size_t)(nrec > 0 ? nrec : 1), sizeof *s->rec);
  INS_CHECK(e, s->rec, INS_ERR_NOMEM, "out of memory reading recorders");
  /* every/inbetween may be given on a recorder (they apply to the whole scene);
   * two recorders giving different values is an error */
  bool ev_given = false, ib_given = false;
  for (int i = 0; i < nrec; i++) {
    ins_cfg_node *rn = rl->kind == INS_CFG_SEQ ? rl->child[i] : rl;
    long ev = s->every, ib = s->inbetween;
    bool has_ev = rn->kind == INS_CFG_MAP && ins_cfg_get(rn, "every");
    bool has_ib = rn->kind == INS_CFG_MAP && ins_cfg_get(rn, "inbetween");
    INS_TRY(parse_recorder(ctx, s, rn, &s->rec[i], &ev, &ib));
    s->nrec = i + 1;
    if ((has_ev && ev_given && ev != s->every) || (has_ib && ib_given && ib != s->inbetween))
      return ins_cfg_error(e, cfg, rn,
                           "the recorders of one scene share 'every' and 'inbetween' (put them "
                           "on the scene)");
    if (has_ev) s->every = ev, ev_given = true;
    if (has_ib) s->inbetween = ib, ib_given = true;
  }
  if ((n = ins_cfg_get(node, "aliasing"))) {
    if (n->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, n, "expected a map");
    double f = 0, st = 0, u = 0, len = 0;
    INS_TRY(ins_cfg_double(e, cfg, n, "frequency", 0, 0, INFINITY, &f));
    INS_TRY(ins_cfg_double(e, cfg, n, "strouhal", 0, 0, INFINITY, &st));
    INS_TRY(ins_cfg_double(e, cfg, n, "velocity", 0, 0, INFINITY, &u));
    INS_TRY(ins_cfg_double(e, cfg, n, "length", 0, 0, INFINITY, &len));
    INS_TRY(ins_cfg_double(e, cfg, n, "min_samples", 10, 2, 1e6, &s->min_samples));
    if (f > 0 && st > 0)
      return ins_cfg_error(e, cfg, n, "give either frequency or strouhal (with velocity, length)");
    if (st > 0) {
      if (!(u > 0 && len > 0))
        return ins_cfg_error(e, cfg, n, "strouhal needs a velocity and a length (f = St U / L)");
      f = st * u / len;
      s->freq_src = "St U / L";
    } else {
      s->freq_src = "frequency";
    }
    if (!(f > 0)) return ins_cfg_error(e, cfg, n, "needs a frequency or a strouhal number");
    s->alias = true;
    s->freq = f;
    double dt = 0;
    INS_TRY(ins_cfg_double(e, cfg, n, "dt", 0, 0, INFINITY, &dt));
    if (dt > 0) s->last_dt = -dt; /* checked at the first step (negative: from the config) */
  }
  return INS_OK;
}

ins_status ins_scenes_parse(ins_context ctx, ins_cfg_node *root) {
  ins_cfg_node *sn = ins_cfg_get(root, "scenes");
  if (!sn) return INS_OK;
  ins_err *e = &ctx->err;
  if (sn->kind != INS_CFG_MAP)
    return ins_cfg_error(e, &ctx->cfg, sn, "expected a map of scene name -> scene");
  ins_scenes *sc = ins_calloc(1, sizeof *sc);
  INS_CHECK(e, sc, INS_ERR_NOMEM, "out of memory reading the scenes");
  ctx->scenes = sc;
  sc->s = ins_calloc((size_t)(sn->n > 0 ? sn->n : 1), sizeof *sc->s);
  INS_CHECK(e, sc->s, INS_ERR_NOMEM, "out of memory reading the scenes");
  for (int i = 0; i < sn->n; i++) {
    sc->n = i + 1;
    INS_TRY(parse_scene(ctx, &sc->s[i], sn->child[i]));
  }
  return INS_OK;
}

/* ---------------------------------------------------------------- helpers */

/* The scalar the scene colours by, for tuple i of array a. */
static double scalar_of(const scene *s, const ins_array *a, int64_t i) {
  if (a->ncomp == 1) return ins_array_get(a, i);
  if (s->comp >= 0) return s->comp < a->ncomp ? ins_array_get(a, i * a->ncomp + s->comp) : NAN;
  double q = 0;
  for (int c = 0; c < a->ncomp; c++) {
    double v = ins_array_get(a, i * a->ncomp + c);
    q += v * v;
  }
  return sqrt(q);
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
  for (int i = 0; i < s->nex && s->color; i++) {
    ins_polydata *pd = (ins_polydata *)scene_pd(ctx, s, i, tween);
    const ins_array *a = ins_pd_find_point_array(pd, s->field);
    int64_t n = a ? pd->npts : 0;
    if (!a && (a = ins_pd_find_cell_array(pd, s->field))) n = ins_pd_ncells(pd);
    if (!a) continue;
    mm[2] = 1;
    for (int64_t k = 0; k < n; k++) {
      double v = scalar_of(s, a, k);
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
    if (s->nonfinite_frames % 100 == 0)
      ins_warn(ctx,
               "scene '%s': colour field '%s' has %lld non-finite values (NaN or +-Inf) on a rank "
               "at step %lld (frame %lld with such values); they are drawn in the NaN colour and "
               "left out of the colour range",
               s->name, s->field, (long long)s->nonfinite_last, (long long)ctx->step,
               (long long)s->nonfinite_frames + 1);
    s->nonfinite_frames++;
  }
  double lo = g[0], hi = -g[1];
  if (s->color && *found && lo <= hi) {
    if (s->range_mode == 1) {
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
  for (int i = 0; i < s->nex; i++) {
    ins_polydata *pd = (ins_polydata *)scene_pd(ctx, s, i, tween);
    ins_drawable *d = &s->draw[i];
    memset(d, 0, sizeof *d);
    d->pd = pd;
    d->rep = s->rep;
    const ins_array *a = s->color ? ins_pd_find_point_array(pd, s->field) : NULL;
    bool per_point = a && a->n == pd->npts;
    if (!per_point) a = s->color ? ins_pd_find_cell_array(pd, s->field) : NULL;
    if (a && !per_point && a->n != ins_pd_ncells(pd)) a = NULL;
    int64_t n = per_point ? pd->npts : ins_pd_ncells(pd);
    INS_TRY(ins_reserve(e, (void **)&s->colors[i], &s->colors_cap[i], 4 * n + 4, 1));
    uint8_t *c = s->colors[i];
    if (a) {
      for (int64_t k = 0; k < n; k++) ins_colorby_map(&s->cb, scalar_of(s, a, k), c + 4 * k);
    } else { /* material colours */
      const ins_array *mat = ins_pd_find_cell_array(pd, "material");
      for (int64_t k = 0; k < n; k++) {
        int id = mat && mat->n == n ? (int)ins_array_get(mat, k) : 0;
        const float *rgb = palette[((id % 8) + 8) % 8];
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
  for (int r = 0; r < s->nrec; r++) {
    const ins_recorder_ops *o = s->rec[r].ops;
    if (o != &ins_rec_video_ops && o != &ins_rec_png_ops && o != &ins_rec_null_ops &&
        !(o == &ins_rec_exr_ops && !s->rec[r].depth))
      need_depth = true;
  }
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
    ins_status rst = ins_recorder_frame(e, rec, &f);
    *bytes += rec->bytes - b0;
    if (!was_open && rec->warning[0]) ins_warn(ctx, "%s", rec->warning);
    if (rst != INS_OK && st == INS_OK) {
      st = rst;
      ins_warn(ctx, "scene '%s': %s", s->name, e->msg);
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
  f->s->t_async += ins_now() - t0; /* writer only; read after it drained */
  return st;
}

/* Writer thread, queue lock held. */
static void fjob_done(ins_job *j) {
  fjob *f = (fjob *)j;
  scene *s = f->s;
  f->ctx->scenes->async_bytes += f->bytes_out;
  if (j->status != INS_OK && !s->async_failed) {
    s->async_failed = true;
    s->async_err = j->err;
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
  ins_writer_lock(sc->writer);
  fjob *f = s->fpool;
  if (f) s->fpool = f->next_free;
  ins_status prev = INS_OK;
  if (s->async_failed) {
    s->async_failed = false;
    ctx->err = s->async_err;
    prev = s->async_err.status;
  }
  ins_writer_unlock(sc->writer);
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
    ins_writer_lock(sc->writer);
    f->next_free = s->fpool;
    s->fpool = f;
    ins_writer_unlock(sc->writer);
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
  f->index = s->frame_index;
  f->step = key_step;
  f->time = time;
  f->key = key;
  f->base.run = fjob_run;
  f->base.done = fjob_done;
  f->base.bytes = (int64_t)sizeof *f + 12 * np;
  ins_writer_submit(sc->writer, &f->base);
  return prev;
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
    if (!sc->r) st = ins_renderer_create(e, &sc->r);
    if (st == INS_OK) st = ins_render(e, sc->r, &rs, &s->img);
    if (st != INS_OK && s->img.rgba) ins_image_clear(&s->img, s->bg);
  }
  INS_TRY(ins_agree(ctx, st, "scene rendering"));
  double t2 = ins_now();
  INS_TRY(ins_agree(ctx, ins_composite(e, ctx->comm, &s->img), "compositing"));
  double t3 = ins_now();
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
                        ann, s->frame_index, key_step, time, !tween, e, &ctx->stats.bytes_written);
  }
  s->frame_index++;
  s->frames++;
  double t4 = ins_now();
  s->t_prepare += t1 - t0;
  if (s->frames == 1) s->t_render1 = t2 - t1;
  s->t_render += t2 - t1;
  s->t_composite += t3 - t2;
  s->t_record += t4 - t3;
  INS_TRY(ins_agree(ctx, st, "recording"));
  return missing;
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
static ins_status capture(ins_context ctx, scene *s) {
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
static ins_status run_extracts(ins_context ctx, scene *s, bool tween) {
  ins_status first = INS_OK;
  for (int i = 0; i < s->nex; i++) {
    ins_extract *ex = &ctx->extracts[s->ex[i]];
    if (ex->disabled) continue;
    if (!tween && ex->every > 0 && ctx->step % ex->every == 0) continue; /* the context ran it */
    ins_polydata keep = ex->pd;
    if (tween) ex->pd = s->scratch[i];
    ins_status st = ex->ops->collective ? ex->ops->run(ctx, ex)
                                        : ins_agree(ctx, ex->ops->run(ctx, ex), ex->name);
    if (ex->ops->collective) st = ins_agree(ctx, st, ex->name);
    if (tween) {
      s->scratch[i] = ex->pd;
      ex->pd = keep;
    }
    if (st != INS_OK && first == INS_OK) first = st;
  }
  return first;
}

static ins_status tween_frames(ins_context ctx, scene *s) {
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
    result = run_extracts(ctx, s, true);
    ctx->time = saved_time;
    tween_restore(ctx, s, &tb);
    if (result == INS_OK) result = render_frame(ctx, s, true, s_cur, fs, t);
  }
  tween_free(&tb);
  return result;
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
  s->alias_warnings++;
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

bool ins_scenes_due_at(ins_context ctx, int64_t step) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return false;
  for (int i = 0; i < sc->n; i++)
    if (step % sc->s[i].every == 0) return true;
  return false;
}

bool ins_scenes_due(ins_context ctx) { return ins_scenes_due_at(ctx, ctx->step); }

ins_status ins_scenes_execute(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return INS_OK;
  sc->writer = ctx->rank == 0 ? ctx->writer : NULL;
  check_cadence(ctx);
  ins_status result = INS_OK;
  ins_err first = {0};
  for (int i = 0; i < sc->n; i++) {
    scene *s = &sc->s[i];
    if (ctx->step % s->every != 0) continue;
    ins_status st = ins_agree(ctx, run_extracts(ctx, s, false), "scene extracts");
    if (st == INS_OK && s->inbetween > 0 && s->prev.valid && s->prev.step < ctx->step)
      st = tween_frames(ctx, s);
    if (st == INS_OK) st = render_frame(ctx, s, false, ctx->step, (double)ctx->step, ctx->time);
    if (s->inbetween > 0) {
      ins_status cs = ins_agree(ctx, capture(ctx, s), "keeping the key state");
      if (st == INS_OK) st = cs;
    }
    if (st != INS_OK && result == INS_OK) {
      result = st;
      first = ctx->err;
    }
  }
  if (result != INS_OK) ctx->err = first;
  return result;
}

ins_status ins_scenes_finish(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return INS_OK;
  ins_status result = INS_OK;
  ins_writer_drain(ctx->writer);
  for (int i = 0; i < sc->n; i++) {
    scene *s = &sc->s[i];
    if (s->async_failed) { /* the last frames' failure, not reported yet */
      s->async_failed = false;
      ctx->err = s->async_err;
      if (result == INS_OK) result = s->async_err.status;
    }
    for (int r = 0; r < s->nrec; r++) {
      ins_status st = ins_recorder_close(&ctx->err, &s->rec[r]);
      if (st != INS_OK && result == INS_OK) result = st;
    }
    if (ctx->verbose >= 2 && ctx->rank == 0 && s->frames > 0)
      fprintf(stderr,
              "insitu: scene '%s': %lld frames, per frame %.4f s prepare, %.4f s render, %.4f s "
              "composite, %.4f s overlay+record%s; render of the first frame %.4f s, of later "
              "ones %.4f s\n",
              s->name, (long long)s->frames, s->t_prepare / s->frames, s->t_render / s->frames,
              s->t_composite / s->frames,
              (ctx->async ? s->t_async : s->t_record) / s->frames,
              ctx->async ? " on the writer thread (hand-off on the main thread: see below)" : "",
              s->t_render1,
              s->frames > 1 ? (s->t_render - s->t_render1) / (double)(s->frames - 1) : 0.0);
    if (ctx->verbose >= 2 && ctx->rank == 0 && s->frames > 0 && ctx->async)
      fprintf(stderr, "insitu: scene '%s': per frame %.4f s handing the frame to the writer\n",
              s->name, s->t_record / s->frames);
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

void ins_scenes_free(ins_context ctx) {
  ins_scenes *sc = ctx->scenes;
  if (!sc) return;
  for (int i = 0; i < sc->n; i++) {
    scene *s = &sc->s[i];
    for (int r = 0; r < s->nrec; r++) ins_recorder_close(&ctx->err, &s->rec[r]);
    ins_free(s->rec);
    ins_free(s->ex);
    for (int m = 0; m < s->nmat; m++) {
      ins_free(s->mats[m].hold);
      ins_free(s->mats[m].interp);
    }
    ins_free(s->mats);
    ins_free(s->mat_flat);
    key_free(&s->prev);
    ins_free(s->node_mat_held);
    while (s->fpool) {
      fjob *f = s->fpool;
      s->fpool = f->next_free;
      ins_image_free(&f->img);
      ins_free(f->zbuf);
      ins_free(f);
    }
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
  ins_free(sc->s);
  ins_renderer_destroy(&sc->r);
  ins_free(sc);
  ctx->scenes = NULL;
}

int64_t ins_scenes_nonfinite(ins_context ctx, int scene_index, int64_t *frames) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return -1;
  if (frames) *frames = sc->s[scene_index].nonfinite_frames;
  return sc->s[scene_index].nonfinite_last;
}

int ins_scenes_alias_warnings(ins_context ctx, int scene_index, const char **msg) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return -1;
  if (msg) *msg = sc->s[scene_index].alias_msg;
  return sc->s[scene_index].alias_warnings;
}

int64_t ins_scenes_frames(ins_context ctx, int scene_index) {
  ins_scenes *sc = ctx->scenes;
  if (!sc || scene_index < 0 || scene_index >= sc->n) return -1;
  return sc->s[scene_index].frames;
}

bool ins_scenes_times(ins_context ctx, int scene_index, ins_scene_times *out) {
  ins_scenes *sc = ctx->scenes;
  memset(out, 0, sizeof *out);
  if (!sc || scene_index < 0 || scene_index >= sc->n) return false;
  ins_writer_drain(ctx->writer); /* output.async: the recorders' figures are complete */
  const scene *s = &sc->s[scene_index];
  out->frames = s->frames;
  out->prepare = s->t_prepare;
  out->render = s->t_render;
  out->composite = s->t_composite;
  out->record = s->t_record + s->t_async; /* hand-off + writer thread when async */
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
  ins_writer_drain(ctx->writer);
  ins_writer_lock(ctx->writer);
  int64_t b = sc->async_bytes;
  ins_writer_unlock(ctx->writer);
  return b;
}
