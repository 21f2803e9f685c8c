/* Offscreen rendering of one rank's primitives with OSMesa (Mesa's llvmpipe
 * software rasteriser, no display needed) through the fixed-function OpenGL
 * pipeline: per-material batches of triangles with per-vertex colours, up to
 * eight lights, two-sided lighting (isosurfaces and cut planes have no
 * preferred side), then colour and depth are read back for compositing.
 * The camera helpers at the top need no GL and are always built. */
#include "alloc.h"
#include "render.h"
#include <math.h>

const char *const ins_rep_names[] = {"solid", "wireframe", "solid_edges", "points", NULL};

static void sub3(const double a[3], const double b[3], double o[3]) {
  o[0] = a[0] - b[0];
  o[1] = a[1] - b[1];
  o[2] = a[2] - b[2];
}
static double dot3(const double a[3], const double b[3]) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
static void cross3(const double a[3], const double b[3], double o[3]) {
  o[0] = a[1] * b[2] - a[2] * b[1];
  o[1] = a[2] * b[0] - a[0] * b[2];
  o[2] = a[0] * b[1] - a[1] * b[0];
}
static bool norm3(double v[3]) {
  double l = sqrt(dot3(v, v));
  if (!(l > 0)) return false;
  v[0] /= l;
  v[1] /= l;
  v[2] /= l;
  return true;
}

void ins_camera_fit(ins_camera *cam, const double center[3], double radius, const double dir[3],
                    const double up[3], double view_angle, double aspect) {
  double d[3] = {dir[0], dir[1], dir[2]};
  if (!norm3(d)) d[0] = 0, d[1] = 0, d[2] = 1;
  if (!(radius > 0)) radius = 1;
  double half_v = view_angle * M_PI / 360.0;
  double half_h = atan(tan(half_v) * (aspect > 0 ? aspect : 1));
  double half = half_v < half_h ? half_v : half_h;
  double dist = radius / sin(half);
  for (int i = 0; i < 3; i++) {
    cam->at[i] = center[i];
    cam->eye[i] = center[i] + d[i] * dist;
    cam->up[i] = up[i];
  }
  cam->view_angle = view_angle;
  cam->znear = dist - radius > 0 ? (dist - radius) * 0.5 : dist * 0.01;
  cam->zfar = dist + 2 * radius;
}

void ins_camera_clip(ins_camera *cam, const double lo[3], const double hi[3]) {
  double v[3];
  sub3(cam->at, cam->eye, v);
  if (!norm3(v) || !(lo[0] <= hi[0] && lo[1] <= hi[1] && lo[2] <= hi[2])) {
    cam->znear = 0.01;
    cam->zfar = 1000;
    return;
  }
  double zmin = INFINITY, zmax = -INFINITY;
  for (int c = 0; c < 8; c++) {
    double p[3] = {c & 1 ? hi[0] : lo[0], c & 2 ? hi[1] : lo[1], c & 4 ? hi[2] : lo[2]}, q[3];
    sub3(p, cam->eye, q);
    double z = dot3(q, v);
    if (z < zmin) zmin = z;
    if (z > zmax) zmax = z;
  }
  double span = zmax - zmin > 0 ? zmax - zmin : (fabs(zmax) > 0 ? fabs(zmax) : 1);
  cam->zfar = zmax + 0.02 * span;
  if (!(cam->zfar > 0)) cam->zfar = 1;
  cam->znear = zmin - 0.02 * span;
  if (cam->znear < cam->zfar * 1e-4) cam->znear = cam->zfar * 1e-4;
}

void ins_camera_orbit(ins_camera *cam, double deg) {
  double k[3] = {cam->up[0], cam->up[1], cam->up[2]}, v[3], kv[3];
  if (!norm3(k)) return;
  sub3(cam->eye, cam->at, v);
  cross3(k, v, kv);
  double c = cos(deg * M_PI / 180.0), s = sin(deg * M_PI / 180.0), kd = dot3(k, v);
  for (int i = 0; i < 3; i++) cam->eye[i] = cam->at[i] + v[i] * c + kv[i] * s + k[i] * kd * (1 - c);
}

float ins_depth_to_distance(const ins_camera *cam, float d) {
  if (d >= 1.0f) return INFINITY;
  double n = cam->znear, f = cam->zfar, z = 2.0 * d - 1.0;
  return (float)(2.0 * n * f / ((f + n) - z * (f - n)));
}

#ifdef INS_HAVE_OSMESA
#define GL_GLEXT_PROTOTYPES 1
#include "clock.h"
#include "view.h"
#include <time.h>
#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>

/* GL-side buffers are kept between frames (issue 15): every draw call of a
 * drawable (one per material batch and primitive kind: a "gather") has its
 * positions, normals, colours and indices in buffer objects.  At the next
 * frame the drawable's inputs are compared with a copy of what was drawn:
 * geometry (points, cells, normals, materials) and colours separately, byte
 * for byte.  Unchanged geometry is drawn from the kept buffers; when only the
 * colours changed only the colour buffers are rewritten (each vertex knows
 * the point or cell its colour comes from).  The same vertices and triangles
 * in the same order reach GL either way, so the pixels do not depend on what
 * was kept. */

/* A byte copy of one input array. */
typedef struct snap {
  void *p;
  int64_t n, cap; /* bytes */
} snap;

enum { SN_PTS, SN_VERT, SN_LOFF, SN_LCONN, SN_POFF, SN_PCONN, SN_NRM, SN_MAT, SN_COUNT };

/* What a drawable's gathers depend on besides its arrays. */
typedef struct geo_head {
  int64_t npts, nverts, nlines, npolys;
  int rep, colour_kind; /* colour_kind: 0 none, 1 per point, 2 per cell */
  int nrm_type, mat_type; /* -1: absent */
  bool hide_verts;
} geo_head;

/* One draw call's buffers and the parameters of the gather that filled them. */
typedef struct gl_item {
  bool valid;
  GLuint buf[4];   /* positions, normals, colours, indices */
  int64_t cap[4];  /* bytes allocated to each */
  int64_t nv, ni;
  int mat_id, kind;
  uint8_t alpha;
  bool edges, poly_points, has_edge_rgb;
  float edge_rgb[3];
  int32_t *src;    /* per vertex: the point (or cell) whose colour it takes */
  int64_t src_cap;
} gl_item;

/* The kept state of one drawable (ins_drawable.key). */
typedef struct gl_slot {
  const void *key;
  uint64_t used;   /* ins_render call that last drew it */
  bool valid;
  geo_head head;
  snap geo[SN_COUNT];
  snap rgba;
  gl_item *items;
  int nitems, items_cap, next;
} gl_slot;

struct ins_renderer {
  OSMesaContext gl;
  /* batch scratch */
  float *pos, *nrm;
  uint8_t *col;
  int32_t *src;
  int64_t vcap;      /* vertices */
  uint32_t *idx;
  int64_t icap;
  int32_t *remap;
  int64_t remap_cap;
  float *fnrm;       /* computed normals when the data has none */
  int64_t fnrm_cap;
  /* kept GL-side state */
  gl_slot *slots;
  int nslots, slots_cap;
  gl_slot tmp;       /* drawables without a key: nothing kept */
  uint64_t calls;
  ins_render_times t; /* of the last ins_render */
};

/* Slots not drawn for this many ins_render calls are freed. */
#define SLOT_IDLE_CALLS 64

bool ins_render_available(void) { return true; }

ins_status ins_renderer_create(ins_err *e, ins_renderer **out) {
  *out = NULL;
  ins_renderer *r = ins_calloc(1, sizeof *r);
  INS_CHECK(e, r, INS_ERR_NOMEM, "out of memory creating the renderer");
  const int attribs[] = {OSMESA_FORMAT,      OSMESA_RGBA,  OSMESA_DEPTH_BITS,
                         24,                 OSMESA_PROFILE, OSMESA_COMPAT_PROFILE,
                         0};
  r->gl = OSMesaCreateContextAttribs(attribs, NULL);
  if (!r->gl) {
    ins_free(r);
    return INS_ERR(e, INS_ERR_UNSUPPORTED, "OSMesa could not create an offscreen GL context");
  }
  *out = r;
  return INS_OK;
}

/* gl: the context is current (buffers are deleted), else it is being
 * destroyed with them. */
static void item_free(gl_item *it, bool gl) {
  if (gl)
    for (int k = 0; k < 4; k++)
      if (it->buf[k]) glDeleteBuffers(1, &it->buf[k]);
  ins_free(it->src);
  memset(it, 0, sizeof *it);
}

static void slot_free(gl_slot *sl, bool gl) {
  for (int i = 0; i < sl->nitems; i++) item_free(&sl->items[i], gl);
  ins_free(sl->items);
  for (int k = 0; k < SN_COUNT; k++) ins_free(sl->geo[k].p);
  ins_free(sl->rgba.p);
  memset(sl, 0, sizeof *sl);
}

void ins_renderer_destroy(ins_renderer **pr) {
  if (!pr || !*pr) return;
  ins_renderer *r = *pr;
  for (int i = 0; i < r->nslots; i++) slot_free(&r->slots[i], false);
  ins_free(r->slots);
  slot_free(&r->tmp, false);
  if (r->gl) OSMesaDestroyContext(r->gl); /* with its buffer objects */
  ins_free(r->pos);
  ins_free(r->nrm);
  ins_free(r->col);
  ins_free(r->src);
  ins_free(r->idx);
  ins_free(r->remap);
  ins_free(r->fnrm);
  ins_free(r);
  *pr = NULL;
}

void ins_renderer_times(const ins_renderer *r, ins_render_times *t) {
  if (r) *t = r->t;
  else memset(t, 0, sizeof *t);
}

/* Column-major matrices for glLoadMatrixd. */
static void look_at(const ins_camera *c, double m[16]) {
  double f[3], s[3], u[3];
  sub3(c->at, c->eye, f);
  if (!norm3(f)) f[0] = 0, f[1] = 0, f[2] = -1;
  cross3(f, c->up, s);
  if (!norm3(s)) {
    double alt[3] = {fabs(f[1]) < 0.9 ? 0 : 1, fabs(f[1]) < 0.9 ? 1 : 0, 0};
    cross3(f, alt, s);
    norm3(s);
  }
  cross3(s, f, u);
  double mm[16] = {s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
                   -dot3(s, c->eye), -dot3(u, c->eye), dot3(f, c->eye), 1};
  memcpy(m, mm, sizeof mm);
}

static void perspective(double fovy, double aspect, double n, double f, double m[16]) {
  double t = 1.0 / tan(fovy * M_PI / 360.0);
  memset(m, 0, 16 * sizeof(double));
  m[0] = t / aspect;
  m[5] = t;
  m[10] = (f + n) / (n - f);
  m[11] = -1;
  m[14] = 2 * f * n / (n - f);
}

static const ins_material *find_mat(const ins_render_scene *sc, int id) {
  for (int i = 0; i < sc->nmat; i++)
    if (sc->mat[i].id == id) return &sc->mat[i];
  return &sc->dflt;
}

static ins_status grow(ins_err *e, ins_renderer *r, int64_t nv, int64_t ni) {
  if (nv > r->vcap) {
    int64_t cap = nv + nv / 2 + 1024;
    float *p = ins_realloc(r->pos, (size_t)cap * 3 * sizeof(float));
    if (p) r->pos = p;
    float *q = p ? ins_realloc(r->nrm, (size_t)cap * 3 * sizeof(float)) : NULL;
    if (q) r->nrm = q;
    uint8_t *c = q ? ins_realloc(r->col, (size_t)cap * 4) : NULL;
    if (c) r->col = c;
    int32_t *w = c ? ins_realloc(r->src, (size_t)cap * sizeof(int32_t)) : NULL;
    INS_CHECK(e, w, INS_ERR_NOMEM, "out of memory for %lld render vertices", (long long)cap);
    r->src = w;
    r->vcap = cap;
  }
  if (ni > r->icap) {
    int64_t cap = ni + ni / 2 + 1024;
    uint32_t *p = ins_realloc(r->idx, (size_t)cap * sizeof(uint32_t));
    INS_CHECK(e, p, INS_ERR_NOMEM, "out of memory for %lld render indices", (long long)cap);
    r->idx = p;
    r->icap = cap;
  }
  return INS_OK;
}

/* Area-weighted vertex normals of the polygons, for data without "Normals". */
static ins_status face_normals(ins_err *e, ins_renderer *r, const ins_polydata *pd) {
  INS_TRY(ins_reserve(e, (void **)&r->fnrm, &r->fnrm_cap, 3 * pd->npts + 1, sizeof(float)));
  memset(r->fnrm, 0, (size_t)(3 * pd->npts) * sizeof(float));
  for (int64_t p = 0; p < pd->npolys; p++) {
    const int64_t *c = pd->poly_conn + pd->poly_off[p];
    int n = (int)(pd->poly_off[p + 1] - pd->poly_off[p]);
    double nn[3] = {0, 0, 0};
    for (int k = 0; k < n; k++) { /* Newell's method */
      const double *a = pd->pts + 3 * c[k], *b = pd->pts + 3 * c[(k + 1) % n];
      nn[0] += (a[1] - b[1]) * (a[2] + b[2]);
      nn[1] += (a[2] - b[2]) * (a[0] + b[0]);
      nn[2] += (a[0] - b[0]) * (a[1] + b[1]);
    }
    for (int k = 0; k < n; k++)
      for (int d = 0; d < 3; d++) r->fnrm[3 * c[k] + d] += (float)nn[d];
  }
  return INS_OK;
}

typedef enum { PRIM_TRI, PRIM_LINE, PRIM_POINT } prim;

/* Gather the primitives of one kind and material into the vertex arrays.
 * kind: PRIM_TRI = polygons as triangle fans, PRIM_LINE = line cells (and the
 * polygon edges when `edges`), PRIM_POINT = vertex cells (and polygon
 * vertices when `poly_points`). */
typedef struct gather_in {
  const ins_drawable *d;
  const ins_array *mat;   /* cell array "material" or NULL */
  const ins_array *nrm;   /* point array "Normals" or NULL */
  int mat_id;             /* batch material, or INT32_MIN for all */
  uint8_t alpha;
  prim kind;
  bool edges, poly_points;
  const float *edge_rgb;  /* override colour, or NULL */
  const float *fnrm;      /* computed normals of the polydata (no "Normals"), or NULL */
} gather_in;

/* The colour of a vertex taking its colour from point or cell `src` (which
 * one: per_point); the same for a gather and for a later recolouring. */
static inline void vertex_colour(const gather_in *g, bool per_point, int64_t src, uint8_t *c) {
  if (g->edge_rgb) {
    for (int d = 0; d < 3; d++) c[d] = (uint8_t)lrintf(g->edge_rgb[d] * 255.0f);
  } else if (per_point) {
    memcpy(c, g->d->point_rgba + 4 * src, 3);
  } else if (g->d->cell_rgba) {
    memcpy(c, g->d->cell_rgba + 4 * src, 3);
  } else {
    c[0] = c[1] = c[2] = 200;
  }
  c[3] = g->alpha;
}

static int cell_mat(const gather_in *g, int64_t cell) {
  return g->mat ? (int)ins_array_get(g->mat, cell) : 0;
}

static ins_status gather(ins_err *e, ins_renderer *r, const gather_in *g, int64_t *nv_out,
                         int64_t *ni_out) {
  const ins_polydata *pd = g->d->pd;
  bool per_point = g->d->point_rgba != NULL && !g->edge_rgb;
  int64_t nv = 0, ni = 0;
  *nv_out = *ni_out = 0;
  const int64_t nverts = pd->hide_verts ? 0 : pd->nverts; /* vertex cells drawn */
  if ((g->kind == PRIM_TRI && pd->npolys == 0) ||
      (g->kind == PRIM_LINE && pd->nlines == 0 && !(g->edges && pd->npolys > 0)) ||
      (g->kind == PRIM_POINT && nverts == 0 && !(g->poly_points && pd->npolys > 0)))
    return INS_OK;
  if (per_point) {
    INS_TRY(ins_reserve(e, (void **)&r->remap, &r->remap_cap, pd->npts + 1, sizeof(int32_t)));
    for (int64_t i = 0; i < pd->npts; i++) r->remap[i] = -1;
  }
  const int64_t poly0 = pd->nverts + pd->nlines;
  /* emit vertex for point p of cell `cell` */
#define EMIT(p, cell)                                                                              \
  do {                                                                                             \
    int64_t p_ = (p);                                                                              \
    uint32_t v_;                                                                                   \
    if (per_point && r->remap[p_] >= 0) {                                                          \
      v_ = (uint32_t)r->remap[p_];                                                                 \
    } else {                                                                                       \
      INS_TRY(grow(e, r, nv + 1, ni + 1));                                                         \
      v_ = (uint32_t)nv++;                                                                         \
      for (int d_ = 0; d_ < 3; d_++) r->pos[3 * v_ + d_] = (float)pd->pts[3 * p_ + d_];           \
      if (g->nrm) {                                                                                \
        for (int d_ = 0; d_ < 3; d_++)                                                             \
          r->nrm[3 * v_ + d_] = g->nrm->type == INS_FLOAT32                                       \
                                    ? ((const float *)g->nrm->data)[3 * p_ + d_]                   \
                                    : (float)((const double *)g->nrm->data)[3 * p_ + d_];          \
      } else {                                                                                     \
        for (int d_ = 0; d_ < 3; d_++) r->nrm[3 * v_ + d_] = g->fnrm ? g->fnrm[3 * p_ + d_] : 0; \
      }                                                                                            \
      r->src[v_] = (int32_t)(per_point ? p_ : (cell));                                             \
      vertex_colour(g, per_point, r->src[v_], r->col + 4 * v_);                                    \
      if (per_point) r->remap[p_] = (int32_t)v_;                                                   \
    }                                                                                              \
    INS_TRY(grow(e, r, nv, ni + 1));                                                               \
    r->idx[ni++] = v_;                                                                             \
  } while (0)
#define IN_BATCH(cell) (g->mat_id == INT32_MIN || cell_mat(g, (cell)) == g->mat_id)
  if (g->kind == PRIM_TRI) {
    for (int64_t p = 0; p < pd->npolys; p++) {
      if (!IN_BATCH(poly0 + p)) continue;
      const int64_t *c = pd->poly_conn + pd->poly_off[p];
      int n = (int)(pd->poly_off[p + 1] - pd->poly_off[p]);
      for (int k = 1; k + 1 < n; k++) {
        EMIT(c[0], poly0 + p);
        EMIT(c[k], poly0 + p);
        EMIT(c[k + 1], poly0 + p);
      }
    }
  } else if (g->kind == PRIM_LINE) {
    for (int64_t l = 0; l < pd->nlines; l++) {
      if (!IN_BATCH(pd->nverts + l)) continue;
      const int64_t *c = pd->line_conn + pd->line_off[l];
      int n = (int)(pd->line_off[l + 1] - pd->line_off[l]);
      for (int k = 0; k + 1 < n; k++) {
        EMIT(c[k], pd->nverts + l);
        EMIT(c[k + 1], pd->nverts + l);
      }
    }
    if (g->edges) {
      for (int64_t p = 0; p < pd->npolys; p++) {
        if (!IN_BATCH(poly0 + p)) continue;
        const int64_t *c = pd->poly_conn + pd->poly_off[p];
        int n = (int)(pd->poly_off[p + 1] - pd->poly_off[p]);
        for (int k = 0; k < n; k++) {
          EMIT(c[k], poly0 + p);
          EMIT(c[(k + 1) % n], poly0 + p);
        }
      }
    }
  } else {
    for (int64_t v = 0; v < nverts; v++) {
      if (!IN_BATCH(v)) continue;
      EMIT(pd->vert_conn[v], v);
    }
    if (g->poly_points) {
      for (int64_t p = 0; p < pd->npolys; p++) {
        if (!IN_BATCH(poly0 + p)) continue;
        const int64_t *c = pd->poly_conn + pd->poly_off[p];
        int n = (int)(pd->poly_off[p + 1] - pd->poly_off[p]);
        for (int k = 0; k < n; k++) EMIT(c[k], poly0 + p);
      }
    }
  }
#undef IN_BATCH
#undef EMIT
  *nv_out = nv;
  *ni_out = ni;
  return INS_OK;
}

static void set_material(const ins_render_scene *sc, const ins_material *m) {
  for (int i = 0; i < sc->nlights; i++) {
    const ins_light *l = &sc->lights[i];
    GLfloat dif[4] = {l->rgb[0] * m->diffuse, l->rgb[1] * m->diffuse, l->rgb[2] * m->diffuse, 1};
    GLfloat spe[4] = {l->rgb[0], l->rgb[1], l->rgb[2], 1};
    glLightfv(GL_LIGHT0 + i, GL_DIFFUSE, dif);
    glLightfv(GL_LIGHT0 + i, GL_SPECULAR, spe);
  }
  GLfloat ks[4] = {m->specular, m->specular, m->specular, 1};
  glMaterialfv(GL_FRONT_AND_BACK, GL_SPECULAR, ks);
  GLfloat sh = m->shininess < 0 ? 0 : m->shininess > 128 ? 128 : m->shininess;
  glMaterialf(GL_FRONT_AND_BACK, GL_SHININESS, sh);
}

/* Distinct material ids among the cells of a drawable (few in practice). */
static ins_status material_ids(ins_err *e, const ins_array *mat, int64_t ncells, int **ids,
                               int *nids, int *cap) {
  *nids = 0;
  int last = INT32_MIN;
  for (int64_t c = 0; c < (mat ? ncells : 1); c++) {
    int id = mat ? (int)ins_array_get(mat, c) : 0;
    if (id == last) continue;
    last = id;
    int k = 0;
    while (k < *nids && (*ids)[k] != id) k++;
    if (k < *nids) continue;
    if (*nids == *cap) {
      int nc = *cap ? 2 * *cap : 16;
      int *p = ins_realloc(*ids, (size_t)nc * sizeof(int));
      INS_CHECK(e, p, INS_ERR_NOMEM, "out of memory listing materials");
      *ids = p;
      *cap = nc;
    }
    (*ids)[(*nids)++] = id;
  }
  return INS_OK;
}

/* ---------------------------------------------------------------- kept state */

static bool snap_same(const snap *sn, const void *src, int64_t bytes) {
  return sn->n == bytes && (bytes == 0 || memcmp(sn->p, src, (size_t)bytes) == 0);
}

static ins_status snap_set(ins_err *e, snap *sn, const void *src, int64_t bytes) {
  INS_TRY(ins_reserve(e, &sn->p, &sn->cap, bytes + 1, 1));
  if (bytes > 0) memcpy(sn->p, src, (size_t)bytes);
  sn->n = bytes;
  return INS_OK;
}

static int64_t array_bytes(const ins_array *a) {
  return a ? a->n * a->ncomp * (int64_t)ins_dtype_size(a->type) : 0;
}

/* This frame's view of one drawable. */
typedef struct dframe {
  const ins_drawable *d;
  const ins_array *mat, *nrm;
  gl_slot *sl;
  bool geo_same, col_same; /* as drawn from sl the last time */
  bool need_normals, fnrm_ready;
} dframe;

/* Compare the drawable's inputs with the slot's copies (and keep the new
 * ones): geo_same when points, cells, normals and materials are the same
 * bytes, col_same when the colours are too.  A slot without a key keeps
 * nothing. */
static ins_status slot_inputs(ins_err *e, dframe *f) {
  gl_slot *sl = f->sl;
  const ins_drawable *d = f->d;
  const ins_polydata *pd = d->pd;
  geo_head h;
  memset(&h, 0, sizeof h);
  h.npts = pd->npts, h.nverts = pd->nverts, h.nlines = pd->nlines, h.npolys = pd->npolys;
  h.rep = d->rep;
  h.colour_kind = d->point_rgba ? 1 : d->cell_rgba ? 2 : 0;
  h.nrm_type = f->nrm ? (int)f->nrm->type : -1;
  h.mat_type = f->mat ? (int)f->mat->type : -1;
  h.hide_verts = pd->hide_verts;
  const void *src[SN_COUNT] = {pd->pts,      pd->vert_conn, pd->line_off,
                               pd->line_conn, pd->poly_off,  pd->poly_conn,
                               f->nrm ? f->nrm->data : NULL, f->mat ? f->mat->data : NULL};
  int64_t n[SN_COUNT] = {
      3 * pd->npts * (int64_t)sizeof(double),
      pd->nverts * (int64_t)sizeof(int64_t),
      pd->nlines > 0 ? (pd->nlines + 1) * (int64_t)sizeof(int64_t) : 0,
      pd->nlines > 0 ? pd->line_off[pd->nlines] * (int64_t)sizeof(int64_t) : 0,
      pd->npolys > 0 ? (pd->npolys + 1) * (int64_t)sizeof(int64_t) : 0,
      pd->npolys > 0 ? pd->poly_off[pd->npolys] * (int64_t)sizeof(int64_t) : 0,
      array_bytes(f->nrm),
      array_bytes(f->mat)};
  const uint8_t *rgba = d->point_rgba ? d->point_rgba : d->cell_rgba;
  int64_t nrgba = d->point_rgba ? 4 * pd->npts : d->cell_rgba ? 4 * ins_pd_ncells(pd) : 0;
  f->geo_same = f->col_same = false;
  if (!sl->key) return INS_OK;
  bool same = sl->valid && memcmp(&h, &sl->head, sizeof h) == 0;
  sl->valid = false; /* until every copy is taken */
  sl->head = h;
  for (int k = 0; k < SN_COUNT; k++) {
    if (same && snap_same(&sl->geo[k], src[k], n[k])) continue;
    same = false;
    INS_TRY(snap_set(e, &sl->geo[k], src[k], n[k]));
  }
  f->geo_same = same;
  f->col_same = same && snap_same(&sl->rgba, rgba, nrgba);
  if (!f->col_same) INS_TRY(snap_set(e, &sl->rgba, rgba, nrgba));
  sl->valid = true;
  return INS_OK;
}

/* The slot of key (NULL: a new slot without key, freed after the frame). */
static ins_status find_slot(ins_err *e, ins_renderer *r, const void *key, int *out) {
  if (key)
    for (int i = 0; i < r->nslots; i++)
      if (r->slots[i].key == key) {
        *out = i;
        return INS_OK;
      }
  if (r->nslots == r->slots_cap) {
    int cap = r->slots_cap ? 2 * r->slots_cap : 8;
    gl_slot *p = ins_realloc(r->slots, (size_t)cap * sizeof *p);
    INS_CHECK(e, p, INS_ERR_NOMEM, "out of memory for the renderer's kept buffers");
    r->slots = p;
    r->slots_cap = cap;
  }
  memset(&r->slots[r->nslots], 0, sizeof r->slots[0]);
  r->slots[r->nslots].key = key;
  *out = r->nslots++;
  return INS_OK;
}

/* Free the slots without a key and those not drawn for SLOT_IDLE_CALLS
 * calls (the context is current). */
static void prune_slots(ins_renderer *r) {
  int k = 0;
  for (int i = 0; i < r->nslots; i++) {
    gl_slot *sl = &r->slots[i];
    if (!sl->key || r->calls - sl->used > SLOT_IDLE_CALLS) {
      slot_free(sl, true);
      continue;
    }
    if (k != i) r->slots[k] = *sl;
    k++;
  }
  r->nslots = k;
}

static void upload(GLenum target, gl_item *it, int k, const void *data, int64_t bytes) {
  if (!it->buf[k]) glGenBuffers(1, &it->buf[k]);
  glBindBuffer(target, it->buf[k]);
  /* a new store when it grows or is far too large, else overwritten in place */
  if (bytes > it->cap[k] || bytes < it->cap[k] / 4) {
    glBufferData(target, (GLsizeiptr)bytes, data, GL_DYNAMIC_DRAW);
    it->cap[k] = bytes;
  } else {
    glBufferSubData(target, 0, (GLsizeiptr)bytes, data);
  }
}

/* One draw call: gathered and uploaded when the drawable's geometry or the
 * gather's parameters changed, recoloured when only the colours did, else
 * drawn from the kept buffers. */
static ins_status draw_item(ins_err *e, ins_renderer *r, dframe *f, gather_in *g, GLenum mode,
                            bool lit) {
  double t0 = ins_now();
  gl_slot *sl = f->sl;
  if (sl->next == sl->items_cap) {
    int cap = sl->items_cap ? 2 * sl->items_cap : 4;
    gl_item *p = ins_realloc(sl->items, (size_t)cap * sizeof *p);
    INS_CHECK(e, p, INS_ERR_NOMEM, "out of memory for the renderer's kept buffers");
    memset(p + sl->items_cap, 0, (size_t)(cap - sl->items_cap) * sizeof *p);
    sl->items = p;
    sl->items_cap = cap;
  }
  gl_item *it = &sl->items[sl->next++];
  if (sl->next > sl->nitems) sl->nitems = sl->next;
  bool params = it->valid && it->mat_id == g->mat_id && it->kind == (int)g->kind &&
                it->alpha == g->alpha && it->edges == g->edges &&
                it->poly_points == g->poly_points && it->has_edge_rgb == (g->edge_rgb != NULL) &&
                (!g->edge_rgb || memcmp(it->edge_rgb, g->edge_rgb, sizeof it->edge_rgb) == 0);
  if (f->geo_same && params) {
    if (!f->col_same && it->nv > 0) {
      INS_TRY(grow(e, r, it->nv, 0));
      bool per_point = f->d->point_rgba != NULL && !g->edge_rgb;
      for (int64_t v = 0; v < it->nv; v++) vertex_colour(g, per_point, it->src[v], r->col + 4 * v);
      upload(GL_ARRAY_BUFFER, it, 2, r->col, 4 * it->nv);
    }
  } else {
    it->valid = false;
    if (f->need_normals && !f->fnrm_ready) {
      INS_TRY(face_normals(e, r, f->d->pd));
      f->fnrm_ready = true;
    }
    g->fnrm = f->fnrm_ready ? r->fnrm : NULL;
    int64_t nv, ni;
    INS_TRY(gather(e, r, g, &nv, &ni));
    if (ni > 0) {
      upload(GL_ARRAY_BUFFER, it, 0, r->pos, 12 * nv);
      upload(GL_ARRAY_BUFFER, it, 1, r->nrm, 12 * nv);
      upload(GL_ARRAY_BUFFER, it, 2, r->col, 4 * nv);
      upload(GL_ELEMENT_ARRAY_BUFFER, it, 3, r->idx, 4 * ni);
      INS_TRY(ins_reserve(e, (void **)&it->src, &it->src_cap, nv + 1, sizeof(int32_t)));
      memcpy(it->src, r->src, (size_t)nv * sizeof(int32_t));
    } else {
      nv = 0;
    }
    it->nv = nv;
    it->ni = ni;
    it->mat_id = g->mat_id;
    it->kind = (int)g->kind;
    it->alpha = g->alpha;
    it->edges = g->edges;
    it->poly_points = g->poly_points;
    it->has_edge_rgb = g->edge_rgb != NULL;
    if (g->edge_rgb) memcpy(it->edge_rgb, g->edge_rgb, sizeof it->edge_rgb);
    it->valid = true;
  }
  double t1 = ins_now();
  r->t.upload += t1 - t0;
  if (it->ni > 0) {
    glBindBuffer(GL_ARRAY_BUFFER, it->buf[0]);
    glVertexPointer(3, GL_FLOAT, 0, NULL);
    glBindBuffer(GL_ARRAY_BUFFER, it->buf[2]);
    glColorPointer(4, GL_UNSIGNED_BYTE, 0, NULL);
    if (lit) {
      glEnableClientState(GL_NORMAL_ARRAY);
      glBindBuffer(GL_ARRAY_BUFFER, it->buf[1]);
      glNormalPointer(GL_FLOAT, 0, NULL);
      glEnable(GL_LIGHTING);
    } else {
      glDisableClientState(GL_NORMAL_ARRAY);
      glDisable(GL_LIGHTING);
    }
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, it->buf[3]);
    glDrawElements(mode, (GLsizei)it->ni, GL_UNSIGNED_INT, NULL);
  }
  r->t.draw += ins_now() - t1;
  return INS_OK;
}

static ins_status draw_drawable(ins_err *e, ins_renderer *r, const ins_render_scene *sc,
                                dframe *f, bool translucent_pass) {
  const ins_drawable *d = f->d;
  const ins_polydata *pd = d->pd;
  ins_polydata *mpd = (ins_polydata *)pd; /* the find functions take non-const */
  const ins_array *mat = f->mat, *nrm = f->nrm;
  int *ids = NULL, nids = 0, cap = 0;
  ins_status st = material_ids(e, mat, ins_pd_ncells(pd), &ids, &nids, &cap);
  for (int b = 0; st == INS_OK && b < nids; b++) {
    const ins_material *m = find_mat(sc, ids[b]);
    bool translucent = m->opacity < 0.999f;
    if (translucent != translucent_pass) continue;
    float op = m->opacity < 0 ? 0 : m->opacity > 1 ? 1 : m->opacity;
    gather_in g = {.d = d, .mat = mat, .nrm = nrm, .mat_id = mat ? ids[b] : INT32_MIN,
                   .alpha = (uint8_t)lrintf(op * 255.0f)};
    set_material(sc, m);
    if (d->rep == INS_REP_SOLID || d->rep == INS_REP_SOLID_EDGES) {
      g.kind = PRIM_TRI;
      if (d->rep == INS_REP_SOLID_EDGES) {
        glEnable(GL_POLYGON_OFFSET_FILL);
        glPolygonOffset(1.0f, 1.0f);
      }
      st = draw_item(e, r, f, &g, GL_TRIANGLES, true);
      glDisable(GL_POLYGON_OFFSET_FILL);
      if (st != INS_OK) break;
    }
    /* the drawable's own lines in their colours, with the polygons' edges for
     * wireframe; solid_edges draws those edges below, in the edge colour only
     * (drawn here as well, in the face colours, they would win the depth test
     * against the same edges drawn again at the same depth) */
    g.kind = PRIM_LINE;
    g.edges = d->rep == INS_REP_WIREFRAME;
    if ((st = draw_item(e, r, f, &g, GL_LINES, false)) != INS_OK) break;
    if (d->rep == INS_REP_SOLID_EDGES) { /* the edges on top, in the edge colour */
      g.edges = true;
      g.edge_rgb = sc->edge_rgb;
      gather_in only_edges = g;
      int64_t nl = pd->nlines;
      mpd->nlines = 0; /* edges of polygons only: lines were drawn in colour above */
      st = draw_item(e, r, f, &only_edges, GL_LINES, false);
      mpd->nlines = nl;
      if (st != INS_OK) break;
      g.edge_rgb = NULL;
    }
    g.kind = PRIM_POINT;
    g.edges = false;
    g.poly_points = d->rep == INS_REP_POINTS;
    if ((st = draw_item(e, r, f, &g, GL_POINTS, false)) != INS_OK) break;
  }
  ins_free(ids);
  return st;
}

/* CPU seconds of the whole process (every thread: llvmpipe's, and any other
 * thread that runs meanwhile). */
static double cpu_now(void) {
  struct timespec ts;
  if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) != 0) return 0;
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

ins_status ins_render(ins_err *e, ins_renderer *r, const ins_render_scene *sc, ins_image *out) {
  double t0 = ins_now(), c0 = cpu_now();
  memset(&r->t, 0, sizeof r->t);
  r->calls++;
  int w = sc->width, h = sc->height;
  INS_TRY(ins_image_resize(e, out, w, h));
  /* OSMesa renders into the image's own colour memory, top row first (it
   * copies its colour buffer there at glFinish) */
  if (!OSMesaMakeCurrent(r->gl, out->rgba, GL_UNSIGNED_BYTE, w, h))
    return INS_ERR(e, INS_ERR_UNSUPPORTED, "OSMesaMakeCurrent failed for a %dx%d image", w, h);
  OSMesaPixelStore(OSMESA_Y_UP, 0);
  /* the drawables' kept state: which slot, what changed since it was drawn */
  dframe *fr = ins_calloc((size_t)(sc->ndraw > 0 ? sc->ndraw : 1), sizeof *fr);
  INS_CHECK(e, fr, INS_ERR_NOMEM, "out of memory rendering %d drawables", sc->ndraw);
  int *slot = ins_calloc((size_t)(sc->ndraw > 0 ? sc->ndraw : 1), sizeof *slot);
  ins_status st = slot ? INS_OK : INS_ERR(e, INS_ERR_NOMEM, "out of memory rendering %d drawables", sc->ndraw);
  for (int i = 0; st == INS_OK && i < sc->ndraw; i++) {
    const ins_drawable *d = &sc->draw[i];
    slot[i] = -1;
    if (!d->pd || ins_pd_ncells(d->pd) == 0) continue;
    st = find_slot(e, r, d->key, &slot[i]);
    if (st == INS_OK && r->slots[slot[i]].used == r->calls) /* a key given twice: keep nothing */
      st = find_slot(e, r, NULL, &slot[i]);
    if (st == INS_OK) r->slots[slot[i]].used = r->calls;
  }
  for (int i = 0; st == INS_OK && i < sc->ndraw; i++) {
    dframe *f = &fr[i];
    f->d = &sc->draw[i];
    if (slot[i] < 0) continue;
    f->sl = &r->slots[slot[i]]; /* no slot is added after this */
    f->sl->next = 0;
    ins_polydata *mpd = (ins_polydata *)f->d->pd;
    f->mat = ins_pd_find_cell_array(mpd, "material");
    if (f->mat && f->mat->n != ins_pd_ncells(mpd)) f->mat = NULL;
    f->nrm = ins_pd_find_point_array(mpd, "Normals");
    if (f->nrm && (f->nrm->ncomp != 3 || f->nrm->n != mpd->npts ||
                   (f->nrm->type != INS_FLOAT32 && f->nrm->type != INS_FLOAT64)))
      f->nrm = NULL;
    f->need_normals = !f->nrm && mpd->npolys > 0 &&
                      (f->d->rep == INS_REP_SOLID || f->d->rep == INS_REP_SOLID_EDGES);
    double tu = ins_now();
    st = slot_inputs(e, f);
    r->t.upload += ins_now() - tu;
  }
  double t1 = ins_now();
  glViewport(0, 0, w, h);
  glClearColor(sc->bg[0], sc->bg[1], sc->bg[2], sc->bg[3]);
  glClearDepth(1.0);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDepthMask(GL_TRUE);
  glDisable(GL_BLEND);
  glDisable(GL_CULL_FACE);
  glShadeModel(GL_SMOOTH);
  glEnable(GL_NORMALIZE);
  glLineWidth(sc->line_width > 0 ? sc->line_width : 1);
  glPointSize(sc->point_size > 0 ? sc->point_size : 3);

  double m[16];
  glMatrixMode(GL_PROJECTION);
  perspective(sc->cam.view_angle, (double)w / h, sc->cam.znear, sc->cam.zfar, m);
  glLoadMatrixd(m);
  glMatrixMode(GL_MODELVIEW);
  glLoadIdentity();
  /* headlights are placed in eye space, the others in world space */
  GLfloat amb[4] = {0.18f, 0.18f, 0.18f, 1};
  glLightModelfv(GL_LIGHT_MODEL_AMBIENT, amb);
  glLightModeli(GL_LIGHT_MODEL_TWO_SIDE, GL_TRUE);
  glLightModeli(GL_LIGHT_MODEL_LOCAL_VIEWER, GL_FALSE);
  GLfloat zero[4] = {0, 0, 0, 1};
  for (int i = 0; i < INS_MAX_LIGHTS; i++) glDisable(GL_LIGHT0 + i);
  for (int i = 0; i < sc->nlights && i < INS_MAX_LIGHTS; i++) {
    if (!sc->lights[i].headlight) continue;
    GLfloat p[4] = {0, 0, 1, 0};
    glLightfv(GL_LIGHT0 + i, GL_POSITION, p);
    glLightfv(GL_LIGHT0 + i, GL_AMBIENT, zero);
    glEnable(GL_LIGHT0 + i);
  }
  look_at(&sc->cam, m);
  glLoadMatrixd(m);
  for (int i = 0; i < sc->nlights && i < INS_MAX_LIGHTS; i++) {
    const ins_light *l = &sc->lights[i];
    if (l->headlight) continue;
    GLfloat p[4] = {(float)l->pos[0], (float)l->pos[1], (float)l->pos[2], l->directional ? 0 : 1};
    glLightfv(GL_LIGHT0 + i, GL_POSITION, p);
    glLightfv(GL_LIGHT0 + i, GL_AMBIENT, zero);
    glEnable(GL_LIGHT0 + i);
  }
  glEnable(GL_COLOR_MATERIAL);
  glColorMaterial(GL_FRONT_AND_BACK, GL_AMBIENT_AND_DIFFUSE);
  glEnableClientState(GL_VERTEX_ARRAY);
  glEnableClientState(GL_COLOR_ARRAY);
  r->t.draw += ins_now() - t1;

  for (int pass = 0; pass < 2 && st == INS_OK; pass++) {
    if (pass == 1) { /* translucent materials over the opaque ones, not writing depth */
      glEnable(GL_BLEND);
      glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
      glDepthMask(GL_FALSE);
    }
    for (int i = 0; i < sc->ndraw && st == INS_OK; i++)
      if (fr[i].sl) st = draw_drawable(e, r, sc, &fr[i], pass == 1);
  }
  double t2 = ins_now();
  glDepthMask(GL_TRUE);
  glBindBuffer(GL_ARRAY_BUFFER, 0);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, 0);
  glDisableClientState(GL_VERTEX_ARRAY);
  glDisableClientState(GL_COLOR_ARRAY);
  glDisableClientState(GL_NORMAL_ARRAY);
  glFinish();
  GLenum gerr = glGetError();
  if (st == INS_OK && gerr != GL_NO_ERROR)
    st = INS_ERR(e, INS_ERR_INTERNAL, "OpenGL error 0x%x while rendering", (unsigned)gerr);
  /* items a drawable no longer has (fewer batches than before) */
  for (int i = 0; i < sc->ndraw; i++) {
    gl_slot *sl = fr[i].sl;
    if (!sl) continue;
    for (int k = sl->next; k < sl->nitems; k++) item_free(&sl->items[k], true);
    if (sl->nitems > sl->next) sl->nitems = sl->next;
    if (st != INS_OK) sl->valid = false; /* drawn only in part: compared again from scratch */
  }
  prune_slots(r);
  ins_free(fr);
  ins_free(slot);
  double t3 = ins_now();
  r->t.draw += t3 - t2;
  INS_TRY(st);
  /* depth read back, flipped to top row first (the colour is there already) */
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, w, h, GL_DEPTH_COMPONENT, GL_FLOAT, out->depth);
  for (int y = 0; y < h / 2; y++) {
    float *a = out->depth + (int64_t)y * w, *b = out->depth + (int64_t)(h - 1 - y) * w;
    for (int x = 0; x < w; x++) {
      float t = a[x];
      a[x] = b[x];
      b[x] = t;
    }
  }
  double t4 = ins_now();
  r->t.read = t4 - t3;
  r->t.total = t4 - t0;
  r->t.cpu = cpu_now() - c0;
  return INS_OK;
}

#else

struct ins_renderer {
  int unused;
};
bool ins_render_available(void) { return false; }
ins_status ins_renderer_create(ins_err *e, ins_renderer **r) {
  *r = NULL;
  return INS_ERR(e, INS_ERR_UNSUPPORTED,
                 "scenes need OSMesa: rebuild with the osmesa option (libosmesa6-dev)");
}
void ins_renderer_destroy(ins_renderer **r) {
  if (r) *r = NULL;
}
void ins_renderer_times(const ins_renderer *r, ins_render_times *t) {
  (void)r;
  memset(t, 0, sizeof *t);
}
ins_status ins_render(ins_err *e, ins_renderer *r, const ins_render_scene *sc, ins_image *out) {
  (void)r;
  (void)sc;
  (void)out;
  return INS_ERR(e, INS_ERR_UNSUPPORTED, "the library was built without OSMesa");
}
#endif
