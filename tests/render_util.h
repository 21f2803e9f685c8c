/* Small scenes shared by test_render.c and test_composite.c, and PNG helpers
 * (libpng's simplified API) for golden images. */
#ifndef INS_RENDER_UTIL_H
#define INS_RENDER_UTIL_H
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "render.h"

#ifdef INS_HAVE_PNG
#include <png.h>
#endif

/* A box [lo,hi] as 6 quads with 4 points each (flat "Normals"), point
 * array "temp" = z, cell array "material" = mat0 for the sides, mat1 for
 * top and bottom.  Only faces f with (mask >> f) & 1 are added. */
static inline void ru_box(ins_polydata *pd, const double lo[3], const double hi[3], int mat0,
                          int mat1, unsigned mask) {
  static const int fv[6][4][3] = {
      {{0, 0, 0}, {0, 1, 0}, {1, 1, 0}, {1, 0, 0}}, /* bottom, -z */
      {{0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}}, /* top, +z */
      {{0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}}, /* -y */
      {{1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}}, /* +x */
      {{1, 1, 0}, {0, 1, 0}, {0, 1, 1}, {1, 1, 1}}, /* +y */
      {{0, 1, 0}, {0, 0, 0}, {0, 0, 1}, {0, 1, 1}}, /* -x */
  };
  static const double fn[6][3] = {{0, 0, -1}, {0, 0, 1}, {0, -1, 0},
                                  {1, 0, 0},  {0, 1, 0}, {-1, 0, 0}};
  ins_err e;
  int64_t p0 = pd->npts;
  int64_t c0 = ins_pd_ncells(pd);
  for (int f = 0; f < 6; f++) {
    if (!((mask >> f) & 1)) continue;
    int64_t ids[4];
    for (int k = 0; k < 4; k++) {
      double p[3];
      for (int d = 0; d < 3; d++) p[d] = fv[f][k][d] ? hi[d] : lo[d];
      ins_pd_add_point(&e, pd, p, &ids[k]);
    }
    ins_pd_add_poly(&e, pd, ids, 4);
  }
  /* arrays sized for the whole polydata; fill only the new part */
  float *nrm, *temp;
  int32_t *mat;
  ins_pd_point_array(&e, pd, "Normals", 3, INS_FLOAT32, pd->npts, (void **)&nrm);
  ins_pd_point_array(&e, pd, "temp", 1, INS_FLOAT32, pd->npts, (void **)&temp);
  ins_pd_cell_array(&e, pd, "material", 1, INS_INT32, ins_pd_ncells(pd), (void **)&mat);
  int q = 0;
  for (int f = 0; f < 6; f++) {
    if (!((mask >> f) & 1)) continue;
    for (int k = 0; k < 4; k++) {
      int64_t p = p0 + 4 * q + k;
      for (int d = 0; d < 3; d++) nrm[3 * p + d] = (float)fn[f][d];
      temp[p] = (float)pd->pts[3 * p + 2];
    }
    mat[c0 + q] = f < 2 ? mat1 : mat0;
    q++;
  }
}

/* Standard test scene around a polydata list: camera fitted to the box
 * [-1,1]^3, a headlight and a warm side light, two materials. */
static const ins_material ru_mats[2] = {
    {.id = 1, .rgb = {0.8f, 0.8f, 0.8f}, .diffuse = 0.9f, .specular = 0.4f, .shininess = 40, .opacity = 1},
    {.id = 2, .rgb = {0.9f, 0.5f, 0.2f}, .diffuse = 1.0f, .specular = 0.1f, .shininess = 10, .opacity = 1}};

static inline void ru_scene(ins_render_scene *sc, int w, int h, const ins_drawable *draw, int nd) {
  memset(sc, 0, sizeof *sc);
  sc->width = w;
  sc->height = h;
  sc->bg[0] = 0.1f, sc->bg[1] = 0.11f, sc->bg[2] = 0.13f, sc->bg[3] = 1;
  double c[3] = {0, 0, 0}, dir[3] = {1, -1.4, 0.9}, up[3] = {0, 0, 1};
  ins_camera_fit(&sc->cam, c, sqrt(3.0), dir, up, 30, (double)w / h);
  double lo[3] = {-1.5, -1.5, -1.5}, hi[3] = {1.5, 1.5, 1.5};
  ins_camera_clip(&sc->cam, lo, hi);
  sc->nlights = 2;
  sc->lights[0] = (ins_light){.rgb = {0.75f, 0.75f, 0.75f}, .headlight = true};
  sc->lights[1] = (ins_light){.pos = {-3, -1, 4}, .rgb = {0.5f, 0.4f, 0.3f}};
  sc->nmat = 2;
  sc->mat = ru_mats;
  sc->dflt = ru_mats[0];
  sc->edge_rgb[0] = sc->edge_rgb[1] = sc->edge_rgb[2] = 0.05f;
  sc->line_width = 2;
  sc->point_size = 4;
  sc->ndraw = nd;
  sc->draw = draw;
}

/* Colours of pd's points by "temp" over [-1,1]. */
static inline void ru_colors(ins_polydata *pd, uint8_t *rgba, int cmap) {
  ins_colorby cb = {.cmap = cmap, .lo = -1, .hi = 1, .nan_rgb = {1, 0, 1}};
  ins_array *t = ins_pd_find_point_array(pd, "temp");
  for (int64_t i = 0; i < pd->npts; i++) ins_colorby_map(&cb, ((float *)t->data)[i], rgba + 4 * i);
}

#ifdef INS_HAVE_PNG
static inline int ru_png_write(const char *path, const ins_image *img) {
  png_image pi;
  memset(&pi, 0, sizeof pi);
  pi.version = PNG_IMAGE_VERSION;
  pi.width = (png_uint_32)img->w;
  pi.height = (png_uint_32)img->h;
  pi.format = PNG_FORMAT_RGBA;
  return png_image_write_to_file(&pi, path, 0, img->rgba, 0, NULL) ? 0 : -1;
}

/* Read an RGBA PNG; *out malloc'ed. */
static inline int ru_png_read(const char *path, uint8_t **out, int *w, int *h) {
  png_image pi;
  memset(&pi, 0, sizeof pi);
  pi.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&pi, path)) return -1;
  pi.format = PNG_FORMAT_RGBA;
  *out = malloc(PNG_IMAGE_SIZE(pi));
  if (!*out || !png_image_finish_read(&pi, NULL, *out, 0, NULL)) {
    png_image_free(&pi);
    return -1;
  }
  *w = (int)pi.width;
  *h = (int)pi.height;
  return 0;
}
#endif

/* Pixels whose largest channel difference exceeds tol. */
static inline int64_t ru_diff(const uint8_t *a, const uint8_t *b, int64_t n, int tol) {
  int64_t bad = 0;
  for (int64_t i = 0; i < n; i++) {
    int m = 0;
    for (int c = 0; c < 3; c++) {
      int d = abs((int)a[4 * i + c] - (int)b[4 * i + c]);
      if (d > m) m = d;
    }
    bad += m > tol;
  }
  return bad;
}
#endif
