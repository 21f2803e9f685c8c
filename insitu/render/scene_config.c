/* render/scene_config.c -- the `scenes:` part of the config: colour, camera,
 * lights, materials, recorders and cadence of each scene. */
#include "alloc.h"
#include "context.h"
#include "scene_priv.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

/* ---------------------------------------------------------------- config */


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

/* Control points [x, r, g, b] (flat, n of them) into a table: x strictly
 * increasing, colours in [0, 1].  `what` names the source for messages. */
static ins_status ctable_fill(ins_err *e, ins_ctable *t, const double *v, int n, const char *what) {
  INS_CHECK(e, n >= 2 && n <= INS_CTABLE_MAX, INS_ERR_CONFIG,
            "%s: a colour table needs 2 to %d control points (got %d)", what, INS_CTABLE_MAX, n);
  t->n = n;
  for (int i = 0; i < n; i++) {
    t->x[i] = v[4 * i];
    INS_CHECK(e, isfinite(t->x[i]) && (i == 0 || t->x[i] > t->x[i - 1]), INS_ERR_CONFIG,
              "%s: control point %d: the positions must increase", what, i);
    for (int c = 0; c < 3; c++) {
      double x = v[4 * i + 1 + c];
      INS_CHECK(e, x >= 0 && x <= 1, INS_ERR_CONFIG,
                "%s: control point %d: colour components must lie in [0,1]", what, i);
      t->rgb[i][c] = (float)x;
    }
  }
  return INS_OK;
}

/* colormap: {points: [[x, r, g, b], ...]} or {file: map.json, name: NAME}
 * (a ParaView colour map file: a list of maps with Name and RGBPoints, a flat
 * list x, r, g, b, ...; JSON is read by the YAML parser, of which it is a
 * subset; without `name` the file's first map). */
static ins_status parse_ctable(ins_context ctx, scene *s, ins_cfg_node *cm) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  if (cm->kind != INS_CFG_MAP)
    return ins_cfg_error(e, cfg, cm, "colormap is a name, {points: [[x, r, g, b], ...]} or "
                                     "{file: paraview.json, name: NAME}");
  ins_ctable *t = ins_calloc(1, sizeof *t);
  INS_CHECK(e, t, INS_ERR_NOMEM, "out of memory (colour table)");
  s->table = t;
  s->cb.table = t;
  double *v = ins_calloc(4 * INS_CTABLE_MAX, sizeof *v);
  INS_CHECK(e, v, INS_ERR_NOMEM, "out of memory (colour table)");
  ins_status st = INS_OK;
  ins_cfg_node *pts = ins_cfg_get(cm, "points"), *file = ins_cfg_get(cm, "file");
  char what[600];
  if (!!pts == !!file) {
    st = ins_cfg_error(e, cfg, cm, "a colour table has either 'points' or 'file'");
  } else if (pts) {
    ins_cfg_path(pts, what, sizeof what);
    int n = 0;
    if (pts->kind != INS_CFG_SEQ) st = ins_cfg_error(e, cfg, pts, "expected a list of [x, r, g, b]");
    for (int i = 0; st == INS_OK && i < pts->n; i++) {
      ins_cfg_node *p = pts->child[i];
      if (i >= INS_CTABLE_MAX) {
        st = ins_cfg_error(e, cfg, pts, "at most %d control points", INS_CTABLE_MAX);
        break;
      }
      if (p->kind != INS_CFG_SEQ || p->n != 4) {
        st = ins_cfg_error(e, cfg, p, "a control point is [x, r, g, b]");
        break;
      }
      for (int c = 0; c < 4 && st == INS_OK; c++) {
        char *end;
        v[4 * i + c] = strtod(p->child[c]->value ? p->child[c]->value : "", &end);
        if (!p->child[c]->value || end == p->child[c]->value || *end)
          st = ins_cfg_error(e, cfg, p->child[c], "expected a number");
      }
      n = i + 1;
    }
    if (st == INS_OK) {
      ins_err tmp = {0};
      if (ctable_fill(&tmp, t, v, n, what) != INS_OK) st = ins_cfg_error(e, cfg, pts, "%s", tmp.msg);
    }
  } else {
    const char *path = NULL, *name = NULL;
    st = ins_cfg_string(e, cfg, cm, "file", NULL, &path);
    if (st == INS_OK) st = ins_cfg_string(e, cfg, cm, "name", NULL, &name);
    ins_cfg jf = {0};
    ins_err je = {0};
    /* the file is a JSON list (or one map): parsed as the value of a key */
    char *text = NULL;
    if (st == INS_OK) {
      FILE *f = fopen(path, "rb");
      long len = -1;
      if (f && fseek(f, 0, SEEK_END) == 0) len = ftell(f);
      if (f && len >= 0 && len < (16L << 20) && fseek(f, 0, SEEK_SET) == 0 &&
          (text = ins_malloc((size_t)len + 16))) {
        memcpy(text, "maps: ", 6);
        size_t got = fread(text + 6, 1, (size_t)len, f);
        text[6 + got] = 0;
      }
      if (f) fclose(f);
      if (!text) st = ins_cfg_error(e, cfg, file, "colour map file %s cannot be read", path);
    }
    if (st == INS_OK && ins_cfg_parse_text(&je, text, path, &jf) != INS_OK)
      st = ins_cfg_error(e, cfg, file, "colour map file: %s", je.msg);
    ins_free(text);
    ins_cfg_node *root = st == INS_OK ? ins_cfg_get(jf.root, "maps") : NULL, *map = NULL;
    /* a list of maps, or one map */
    if (st == INS_OK && root && root->kind == INS_CFG_SEQ) {
      for (int i = 0; i < root->n && !map; i++) {
        ins_cfg_node *m = root->child[i], *nm;
        if (m->kind != INS_CFG_MAP || !ins_cfg_get(m, "RGBPoints")) continue;
        if (!name || ((nm = ins_cfg_get(m, "Name")) && nm->value && strcmp(nm->value, name) == 0))
          map = m;
      }
    } else if (st == INS_OK && root && ins_cfg_get(root, "RGBPoints")) {
      map = root;
    }
    if (st == INS_OK && !map)
      st = ins_cfg_error(e, cfg, file, "%s has no colour map %s%s%swith RGBPoints", path,
                         name ? "named '" : "", name ? name : "", name ? "' " : "");
    ins_cfg_node *rp = map ? ins_cfg_get(map, "RGBPoints") : NULL;
    int n = 0;
    if (st == INS_OK && (rp->kind != INS_CFG_SEQ || rp->n % 4 || rp->n / 4 > INS_CTABLE_MAX))
      st = ins_cfg_error(e, cfg, file, "%s: RGBPoints is not a list of x, r, g, b (at most %d)",
                         path, INS_CTABLE_MAX);
    for (int i = 0; st == INS_OK && i < rp->n; i++) {
      char *end;
      const char *val = rp->child[i]->value;
      v[i] = strtod(val ? val : "", &end);
      if (!val || end == val || *end)
        st = ins_cfg_error(e, cfg, file, "%s: RGBPoints[%d] is not a number", path, i);
    }
    if (st == INS_OK) n = rp->n / 4;
    if (st == INS_OK) {
      ins_err tmp = {0};
      if (ctable_fill(&tmp, t, v, n, path) != INS_OK) st = ins_cfg_error(e, cfg, file, "%s", tmp.msg);
    }
    ins_cfg_free(&jf);
  }
  ins_free(v);
  return st;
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
      static const char *const modes[] = {"running", "per_step", "whole_run", NULL};
      int m = 0;
      INS_TRY(ins_cfg_enum(e, cfg, cb, "range", modes, 0, &m));
      s->range_mode = m + 1;
    }
    ins_cfg_node *cmn = ins_cfg_get(cb, "colormap");
    if (cmn && cmn->kind != INS_CFG_SCALAR) {
      INS_TRY(parse_ctable(ctx, s, cmn));
    } else {
      int cm = 0;
      INS_TRY(ins_cfg_enum(e, cfg, cb, "colormap", ins_cmap_names, INS_CMAP_VIRIDIS, &cm));
      s->cb.cmap = cm;
    }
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
  ins_cfg_node *kn = ins_cfg_get(cam, "keys");
  if (kn) {
    if (kn->kind != INS_CFG_SEQ || kn->n < 1)
      return ins_cfg_error(e, cfg, kn, "camera keys are a list of {time, position, look_at, up, "
                                       "view_angle}");
    if (ins_cfg_get(cam, "fit") && s->fit)
      return ins_cfg_error(e, cfg, ins_cfg_get(cam, "fit"), "a camera path (keys) is not fitted");
    s->fit = false;
    s->keys = ins_calloc((size_t)kn->n, sizeof *s->keys);
    INS_CHECK(e, s->keys, INS_ERR_NOMEM, "out of memory reading camera keys");
    for (int i = 0; i < kn->n; i++) {
      ins_cfg_node *k = kn->child[i];
      if (k->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, k, "a camera key is a map");
      cam_key *ck = &s->keys[i];
      bool hp = false, ha = false;
      if (!ins_cfg_get(k, "time")) return ins_cfg_error(e, cfg, k, "a camera key needs a 'time'");
      INS_TRY(ins_cfg_double(e, cfg, k, "time", 0, -INFINITY, INFINITY, &ck->t));
      INS_TRY(get_vec3(e, cfg, k, "position", ck->pos, &hp));
      INS_TRY(get_vec3(e, cfg, k, "look_at", ck->at, &ha));
      memcpy(ck->up, s->up, sizeof ck->up);
      INS_TRY(get_vec3(e, cfg, k, "up", ck->up, NULL));
      INS_TRY(ins_cfg_double(e, cfg, k, "view_angle", s->view_angle, 1, 170, &ck->view_angle));
      if (!hp || !ha) return ins_cfg_error(e, cfg, k, "a camera key needs position and look_at");
      double d[3] = {ck->pos[0] - ck->at[0], ck->pos[1] - ck->at[1], ck->pos[2] - ck->at[2]};
      if (!(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > 0))
        return ins_cfg_error(e, cfg, k, "position and look_at must differ");
      if (i > 0 && !(ck->t > s->keys[i - 1].t))
        return ins_cfg_error(e, cfg, ins_cfg_get(k, "time"),
                             "camera key times must increase (%g after %g)", ck->t,
                             s->keys[i - 1].t);
      s->nkeys = i + 1;
    }
    return INS_OK;
  }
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
    memcpy(mc->m.rgb, ins_scene_palette[((id % 8) + 8) % 8], sizeof mc->m.rgb);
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
  const ins_rec_driver *ops = ins_recorder_find(type);
  bool registered = !ops;
  if (registered) {
    /* not built in: a type the solver registers (ins_recorder_register)
     * before its first ins_execute, which checks that it did */
    if (strlen(type) >= sizeof r->type)
      return ins_cfg_error(e, cfg, ins_cfg_get(rn, "type"), "recorder type name too long");
    ops = &ins_rec_user_driver;
  }
  ins_recorder_init(r, ops);
  r->scene = s->name;
  r->node = rn;
  if (registered) {
    snprintf(r->type, sizeof r->type, "%s", type);
    r->unresolved = true;
    ins_err tmp = {0};
    ins_cfg_error(&tmp, cfg, ins_cfg_get(rn, "type"),
                  "unknown recorder type '%s' (null, png, exr, video, or one registered with "
                  "ins_recorder_register before the first ins_execute)",
                  type);
    snprintf(r->unresolved_msg, sizeof r->unresolved_msg, "%s", tmp.msg);
    for (int i = 0; i < rn->n; i++) rn->child[i]->used = true; /* its options */
  } else {
    snprintf(r->type, sizeof r->type, "%s", type);
  }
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

static void scene_defaults(ins_context ctx, scene *s) {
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
}

/* `extracts:` -- the names of the scene's extracts, looked up. */
static ins_status parse_scene_extracts(ins_context ctx, scene *s, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  const char **names = NULL;
  int nn = 0;
  ins_cfg_node *exn = ins_cfg_get(node, "extracts");
  if (!exn) return ins_cfg_error(e, cfg, node, "a scene needs 'extracts' (a list of extract names)");
  /* items are names, or {extract: NAME, color_by: ...} for an extract with
   * a colouring of its own */
  bool any_map = false;
  for (int i = 0; exn->kind == INS_CFG_SEQ && i < exn->n; i++)
    if (exn->child[i]->kind == INS_CFG_MAP) any_map = true;
  if (any_map) {
    names = ins_calloc((size_t)exn->n, sizeof *names);
    s->exc = ins_calloc((size_t)exn->n, sizeof *s->exc);
    INS_CHECK(e, names && s->exc, INS_ERR_NOMEM, "out of memory reading scene '%s'", s->name);
    for (int i = 0; i < exn->n; i++) {
      ins_cfg_node *it = exn->child[i];
      it->used = true;
      if (it->kind == INS_CFG_SCALAR) {
        names[nn++] = it->value;
        continue;
      }
      ins_status st = INS_OK;
      const char *nm = NULL;
      if (it->kind != INS_CFG_MAP)
        st = ins_cfg_error(e, cfg, it, "an item of extracts is a name or {extract: NAME, color_by: ...}");
      if (st == INS_OK) st = ins_cfg_string(e, cfg, it, "extract", NULL, &nm);
      if (st == INS_OK && !nm) st = ins_cfg_error(e, cfg, it, "needs 'extract' (the extract's name)");
      ins_cfg_node *cbn = st == INS_OK ? ins_cfg_get(it, "color_by") : NULL;
      if (st == INS_OK && cbn) {
        scene *tmp = ins_calloc(1, sizeof *tmp);
        if (!tmp) st = INS_ERR(e, INS_ERR_NOMEM, "out of memory reading scene '%s'", s->name);
        if (tmp) {
          tmp->comp = -1;
          tmp->range_mode = 1;
          tmp->cb.cmap = INS_CMAP_VIRIDIS;
          tmp->cb.neutral[0] = tmp->cb.neutral[1] = tmp->cb.neutral[2] = 0.72f;
          tmp->cb.nan_rgb[0] = 1.0f, tmp->cb.nan_rgb[1] = 0.0f, tmp->cb.nan_rgb[2] = 1.0f;
          st = parse_color_by(ctx, tmp, cbn);
          ex_color *x = &s->exc[nn];
          x->set = true;
          snprintf(x->field, sizeof x->field, "%s", tmp->field);
          x->comp = tmp->comp;
          x->range_mode = tmp->range_mode;
          x->cb = tmp->cb;
          x->table = tmp->table;
          if (st == INS_OK && ins_cfg_get(cbn, "colorbar") && tmp->colorbar && cbn->kind == INS_CFG_MAP)
            st = ins_cfg_error(e, cfg, ins_cfg_get(cbn, "colorbar"),
                               "only the scene's own color_by has a colour bar");
          ins_free(tmp);
        }
      }
      if (st != INS_OK) {
        ins_free(names);
        return st;
      }
      names[nn++] = nm;
    }
  } else {
    INS_TRY(ins_cfg_strings(e, cfg, node, "extracts", &names, &nn));
  }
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
  return INS_OK;
}

/* `image:` -- size, colours, font (n may be NULL: the defaults). */
static ins_status parse_image(ins_context ctx, scene *s, ins_cfg_node *n) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  long w = 800, h = 600;
  if (n) {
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
  return INS_OK;
}

/* `recorder:` or `recorders:`.  every/inbetween may be given on a recorder
 * (they apply to the whole scene); two recorders giving different values is
 * an error. */
static ins_status parse_recorders(ins_context ctx, scene *s, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  ins_cfg_node *one = ins_cfg_get(node, "recorder"), *many = ins_cfg_get(node, "recorders");
  if (one && many) return ins_cfg_error(e, cfg, many, "give either 'recorder' or 'recorders'");
  ins_cfg_node *rl = one ? one : many;
  if (rl && rl->kind == INS_CFG_SEQ && rl->n == 0)
    return ins_cfg_error(e, cfg, rl, "an empty list of recorders");
  int nrec = !rl ? 0 : rl->kind == INS_CFG_SEQ ? rl->n : 1;
  s->rec = ins_calloc((size_t)(nrec > 0 ? nrec : 1), sizeof *s->rec);
  INS_CHECK(e, s->rec, INS_ERR_NOMEM, "out of memory reading recorders");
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
  return INS_OK;
}

/* `aliasing:` -- the frequency of the phenomenon the frames must resolve. */
static ins_status parse_aliasing(ins_context ctx, scene *s, ins_cfg_node *n) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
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
  scene_defaults(ctx, s);
  INS_TRY(parse_scene_extracts(ctx, s, node));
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
  INS_TRY(parse_image(ctx, s, ins_cfg_get(node, "image")));
  INS_TRY(ins_cfg_string(e, cfg, node, "title", NULL, &s->title));
  INS_TRY(ins_cfg_bool(e, cfg, node, "annotation", true, &s->annotate));
  INS_TRY(parse_recorders(ctx, s, node));
  if ((n = ins_cfg_get(node, "aliasing"))) INS_TRY(parse_aliasing(ctx, s, n));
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
