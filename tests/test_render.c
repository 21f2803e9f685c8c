/* Tests of insitu/render_osmesa.c and insitu/text.c: pixel counts of a square
 * seen face on, the lighting of its centre, camera helpers, fonts, and golden
 * images (lighting, colour mapping, wireframe, edges, colour bar and text)
 * compared per pixel.  INS_UPDATE_GOLDEN=1 rewrites the golden files; on a
 * mismatch the rendered image is left in the build directory. */
#include "render.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "render_util.h"

static ins_renderer *R;

static int setup(void **state) {
  (void)state;
  if (!ins_render_available()) return 0;
  ins_err e;
  return ins_renderer_create(&e, &R) == INS_OK ? 0 : -1;
}
static int teardown(void **state) {
  (void)state;
  ins_renderer_destroy(&R);
  return 0;
}

static void test_camera(void **state) {
  (void)state;
  ins_camera c = {.eye = {4, 0, 0}, .at = {0, 0, 0}, .up = {0, 0, 1}, .view_angle = 30};
  ins_camera_orbit(&c, 90);
  assert_true(fabs(c.eye[0]) < 1e-12 && fabs(c.eye[1] - 4) < 1e-12 && fabs(c.eye[2]) < 1e-12);
  /* fit: a sphere of radius 1 at view angle 60 (square image) needs distance 2 */
  double ctr[3] = {1, 2, 3}, dir[3] = {0, 0, 5}, up[3] = {0, 1, 0};
  ins_camera_fit(&c, ctr, 1, dir, up, 60, 1);
  assert_true(fabs(c.eye[2] - 5) < 1e-12 && c.eye[0] == 1 && c.eye[1] == 2);
  /* clip planes bracket the box; window depth 0 maps to the near plane */
  double lo[3] = {0, 1, 2}, hi[3] = {2, 3, 4};
  ins_camera_clip(&c, lo, hi);
  assert_true(c.znear <= 1 && c.znear > 0 && c.zfar >= 3);
  assert_true(fabs(ins_depth_to_distance(&c, 0.0f) - c.znear) < 1e-5 * c.zfar);
  assert_true(fabs(ins_depth_to_distance(&c, 1.0f - 1e-7f) - c.zfar) < 1e-3 * c.zfar);
  assert_true(isinf(ins_depth_to_distance(&c, 1.0f)));
}

/*   camera at z = 2 looking down -z, 90 degree view: the plane z = 0 shows
 *   [-2,2]^2, so the square [-1,1]^2 covers the central 50x50 of 100x100. */
static void test_square(void **state) {
  (void)state;
  if (!R) skip();
  ins_err e;
  ins_polydata pd = {0};
  double lo[3] = {-1, -1, 0}, hi[3] = {1, 1, 0};
  ru_box(&pd, lo, hi, 1, 1, 1u << 1); /* the top face only, normal +z */
  ins_material grey = {.id = 1, .rgb = {0.5f, 0.5f, 0.5f}, .diffuse = 1, .specular = 0, .opacity = 1};
  uint8_t cell[4] = {128, 128, 128, 255};
  ins_drawable d = {.pd = &pd, .cell_rgba = cell, .rep = INS_REP_SOLID};
  ins_render_scene sc = {.width = 100, .height = 100, .bg = {0, 0, 0, 1},
                         .cam = {.eye = {0, 0, 2}, .at = {0, 0, 0}, .up = {0, 1, 0},
                                 .view_angle = 90, .znear = 0.5, .zfar = 10},
                         .nlights = 1, .lights = {{.rgb = {0.9f, 0.9f, 0.9f}, .headlight = true}},
                         .nmat = 1, .mat = &grey, .dflt = grey, .ndraw = 1, .draw = &d};
  ins_image img = {0};
  assert_int_equal(ins_render(&e, R, &sc, &img), INS_OK);
  int64_t covered = 0;
  for (int y = 0; y < 100; y++)
    for (int x = 0; x < 100; x++) {
      bool in = x >= 25 && x < 75 && y >= 25 && y < 75;
      bool drawn = img.depth[y * 100 + x] < 1.0f;
      assert_int_equal(in, drawn);
      covered += drawn;
    }
  assert_int_equal(covered, 2500);
  /* centre: ambient 0.18 + diffuse 0.9 (headlight along the normal) of 128/255 */
  const uint8_t *p = img.rgba + 4 * (50 * 100 + 50);
  int expect = (int)lrint(255 * (0.18 + 0.9) * 128 / 255.0);
  assert_true(abs(p[0] - expect) <= 2 && p[0] == p[1] && p[1] == p[2]);
  assert_true(fabs(ins_depth_to_distance(&sc.cam, img.depth[50 * 100 + 50]) - 2.0) < 1e-3);
  ins_image_free(&img);
  ins_pd_free(&pd);
}

/* solid_edges: the square of test_square with its four edges on top in the
 * scene's edge colour.  Lines are unlit, so an edge pixel carries that colour
 * exactly; the square's own (lit, red) colour stays inside.  The edges run
 * along x = 25 and 75, y = 25 and 75 (pixel edges) with width 2: each side
 * covers about 50 pixels along its length, well over 150 in all. */
static void test_solid_edges_colour(void **state) {
  (void)state;
  if (!R) skip();
  ins_err e;
  ins_polydata pd = {0};
  double lo[3] = {-1, -1, 0}, hi[3] = {1, 1, 0};
  ru_box(&pd, lo, hi, 1, 1, 1u << 1);
  ins_material m = {.id = 1, .rgb = {1, 1, 1}, .diffuse = 1, .specular = 0, .opacity = 1};
  uint8_t cell[4] = {200, 40, 40, 255};
  ins_drawable d = {.pd = &pd, .cell_rgba = cell, .rep = INS_REP_SOLID_EDGES};
  ins_render_scene sc = {.width = 100, .height = 100, .bg = {0, 0, 0, 1},
                         .cam = {.eye = {0, 0, 2}, .at = {0, 0, 0}, .up = {0, 1, 0},
                                 .view_angle = 90, .znear = 0.5, .zfar = 10},
                         .nlights = 1, .lights = {{.rgb = {0.9f, 0.9f, 0.9f}, .headlight = true}},
                         .nmat = 1, .mat = &m, .dflt = m, .ndraw = 1, .draw = &d,
                         .edge_rgb = {0, 1, 0}, .line_width = 2};
  ins_image img = {0};
  for (int pass = 0; pass < 2; pass++) { /* drawn, then from the kept buffers */
    assert_int_equal(ins_render(&e, R, &sc, &img), INS_OK);
    int64_t edge = 0, face = 0, covered = 0;
    for (int y = 0; y < 100; y++)
      for (int x = 0; x < 100; x++) {
        const uint8_t *p = img.rgba + 4 * (y * 100 + x);
        bool is_edge = p[0] == 0 && p[1] == 255 && p[2] == 0;
        covered += img.depth[y * 100 + x] < 1.0f;
        if (is_edge) { /* only near the square's border */
          bool near_x = abs(2 * x + 1 - 50) <= 6 || abs(2 * x + 1 - 150) <= 6;
          bool near_y = abs(2 * y + 1 - 50) <= 6 || abs(2 * y + 1 - 150) <= 6;
          assert_true(near_x || near_y);
          edge++;
        }
        face += p[0] > 150 && p[1] < 60 && p[2] < 60;
      }
    assert_true(edge >= 150);
    assert_true(face >= 40 * 40); /* the inside keeps the face colour */
    assert_true(covered >= 2500);
  }
  ins_image_free(&img);
  ins_pd_free(&pd);
}

static void test_fonts(void **state) {
  (void)state;
  ins_err e;
  ins_font *f = NULL;
  assert_int_equal(ins_font_open(&e, "builtin", 12, &f), INS_OK);
  assert_false(ins_font_is_freetype(f));
  assert_int_equal(ins_text_width(f, "abc"), 21); /* 7 px per character */
  ins_image img = {0};
  assert_int_equal(ins_image_resize(&e, &img, 40, 20), INS_OK);
  float bg[4] = {0, 0, 0, 1};
  ins_image_clear(&img, bg);
  uint8_t white[3] = {255, 255, 255};
  assert_int_equal(ins_text_draw(&e, f, &img, 2, 12, "I", white), INS_OK);
  /* the glyph lies in its 7x13 cell at x 2..8, rows 12-10 .. 12+2 */
  int64_t lit = 0;
  for (int y = 0; y < 20; y++)
    for (int x = 0; x < 40; x++) {
      bool on = img.rgba[4 * (y * 40 + x)] > 0;
      if (on) assert_true(x >= 2 && x < 9 && y >= 2 && y < 15);
      lit += on;
    }
  assert_true(lit >= 9); /* a vertical bar of 9 rows at least */
  ins_font_close(&f);
  assert_int_equal(ins_font_open(&e, "builtin", 36, &f), INS_OK);
  assert_int_equal(ins_text_width(f, "abc"), 63); /* scaled by 3 */
  ins_font_close(&f);
#ifdef INS_HAVE_FREETYPE
  assert_int_equal(ins_font_open(&e, NULL, 16, &f), INS_OK);
  assert_true(ins_font_is_freetype(f));
  assert_true(ins_font_ascent(f) > 8 && ins_font_ascent(f) < 20);
  assert_true(ins_text_width(f, "WWW") > ins_text_width(f, "iii"));
  ins_font_close(&f);
  assert_int_not_equal(ins_font_open(&e, "/nonexistent/font.ttf", 16, &f), INS_OK);
  assert_non_null(strstr(e.msg, "/nonexistent/font.ttf"));
#endif
  ins_image_free(&img);
}

/* Compare with tests/golden/<name>.png: at most 0.5% of the pixels may differ
 * by more than 12 levels in a channel (llvmpipe versions round differently). */
static void golden(const char *name, const ins_image *img) {
#ifdef INS_HAVE_PNG
  const char *src = getenv("INS_SOURCE_ROOT"), *bld = getenv("INS_BUILD_ROOT");
  char path[1024], out[1024];
  snprintf(path, sizeof path, "%s/tests/golden/%s.png", src ? src : ".", name);
  snprintf(out, sizeof out, "%s/%s.actual.png", bld ? bld : ".", name);
  if (getenv("INS_UPDATE_GOLDEN")) {
    assert_int_equal(ru_png_write(path, img), 0);
    return;
  }
  uint8_t *ref = NULL;
  int w = 0, h = 0;
  if (ru_png_read(path, &ref, &w, &h) != 0) {
    ru_png_write(out, img);
    fail_msg("golden image %s missing (rendered one is in %s)", path, out);
  }
  assert_int_equal(w, img->w);
  assert_int_equal(h, img->h);
  int64_t n = (int64_t)w * h, bad = ru_diff(ref, img->rgba, n, 12);
  free(ref);
  if (bad * 200 > n) {
    ru_png_write(out, img);
    fail_msg("%s: %lld of %lld pixels differ from the golden image (rendered one in %s)", name,
             (long long)bad, (long long)n, out);
  }
#else
  (void)name;
  (void)img;
#endif
}

/* Solid box coloured by z (viridis) with lighting, colour bar and annotation. */
static void test_golden_solid(void **state) {
  (void)state;
  if (!R) skip();
  ins_err e;
  ins_polydata pd = {0};
  double lo[3] = {-1, -1, -0.6}, hi[3] = {1, 0.8, 0.7};
  ru_box(&pd, lo, hi, 1, 2, 0x3f);
  uint8_t *rgba = malloc((size_t)pd.npts * 4);
  ru_colors(&pd, rgba, INS_CMAP_VIRIDIS);
  ins_drawable d = {.pd = &pd, .point_rgba = rgba, .rep = INS_REP_SOLID};
  ins_render_scene sc;
  ru_scene(&sc, 240, 180, &d, 1);
  ins_image img = {0};
  assert_int_equal(ins_render(&e, R, &sc, &img), INS_OK);
#ifdef INS_HAVE_FREETYPE
  ins_font *f;
  assert_int_equal(ins_font_open(&e, NULL, 12, &f), INS_OK);
  ins_colorby cb = {.cmap = INS_CMAP_VIRIDIS, .lo = -1, .hi = 1};
  ins_overlay ov = {.cb = &cb, .bar_title = "temp", .annotation = "t = 0.25   step 10",
                    .fg = {0.95f, 0.95f, 0.95f}};
  assert_int_equal(ins_overlay_draw(&e, f, &img, &ov), INS_OK);
  ins_font_close(&f);
  golden("solid_colorbar", &img);
#endif
  ins_image_free(&img);
  free(rgba);
  ins_pd_free(&pd);
}

/* Wireframe box coloured by material, a polyline (beam) and points. */
static void test_golden_wire(void **state) {
  (void)state;
  if (!R) skip();
  ins_err e;
  ins_polydata pd = {0};
  double p[4][3] = {{-1.2, -1.2, -1}, {1.2, -1.2, -1}, {1.2, 1.2, 1}, {0, 0, 1.3}};
  int64_t id[4];
  for (int i = 0; i < 4; i++) ins_pd_add_point(&e, &pd, p[i], &id[i]);
  ins_pd_add_vert(&e, &pd, id[3]);
  ins_pd_add_line(&e, &pd, id, 3);
  double lo[3] = {-0.7, -0.7, -0.7}, hi[3] = {0.7, 0.7, 0.7};
  /* verts/lines come first: add their material values after the box's */
  ru_box(&pd, lo, hi, 1, 2, 0x3f);
  ins_array *mat = ins_pd_find_cell_array(&pd, "material");
  ((int32_t *)mat->data)[0] = 2;
  ((int32_t *)mat->data)[1] = 2;
  int64_t nc = ins_pd_ncells(&pd);
  uint8_t *cell = malloc((size_t)nc * 4);
  for (int64_t c = 0; c < nc; c++) {
    int m = ((int32_t *)mat->data)[c];
    uint8_t col[4] = {(uint8_t)(m == 1 ? 120 : 250), (uint8_t)(m == 1 ? 200 : 140), 60, 255};
    memcpy(cell + 4 * c, col, 4);
  }
  ins_drawable d = {.pd = &pd, .cell_rgba = cell, .rep = INS_REP_WIREFRAME};
  ins_render_scene sc;
  ru_scene(&sc, 160, 120, &d, 1);
  ins_image img = {0};
  assert_int_equal(ins_render(&e, R, &sc, &img), INS_OK);
  /* lines are unlit: their pixels carry the exact cell colour */
  int64_t exact = 0;
  for (int64_t i = 0; i < 160 * 120; i++)
    exact += img.rgba[4 * i] == 250 && img.rgba[4 * i + 1] == 140 && img.rgba[4 * i + 2] == 60;
  assert_true(exact > 100);
  golden("wireframe_lines", &img);
  ins_image_free(&img);
  free(cell);
  ins_pd_free(&pd);
}

/* Solid with edges, two overlapping boxes, one translucent, coloured by z
 * with the cool-warm map. */
static void test_golden_edges(void **state) {
  (void)state;
  if (!R) skip();
  ins_err e;
  ins_polydata a = {0}, b = {0};
  double lo[3] = {-1, -1, -1}, hi[3] = {0.3, 0.3, 0.3};
  ru_box(&a, lo, hi, 1, 1, 0x3f);
  double lo2[3] = {-0.4, -0.4, -0.4}, hi2[3] = {1, 1, 1};
  ru_box(&b, lo2, hi2, 3, 3, 0x3f);
  uint8_t *ca = malloc((size_t)a.npts * 4), *cbb = malloc((size_t)b.npts * 4);
  ru_colors(&a, ca, INS_CMAP_COOL_WARM);
  ru_colors(&b, cbb, INS_CMAP_COOL_WARM);
  ins_drawable d[2] = {{.pd = &a, .point_rgba = ca, .rep = INS_REP_SOLID_EDGES},
                       {.pd = &b, .point_rgba = cbb, .rep = INS_REP_SOLID_EDGES}};
  ins_render_scene sc;
  ru_scene(&sc, 160, 120, d, 2);
  ins_material mats[3] = {ru_mats[0], ru_mats[1],
                          {.id = 3, .rgb = {1, 1, 1}, .diffuse = 1, .specular = 0.5f,
                           .shininess = 60, .opacity = 0.45f}};
  sc.nmat = 3;
  sc.mat = mats;
  ins_image img = {0};
  assert_int_equal(ins_render(&e, R, &sc, &img), INS_OK);
  golden("solid_edges_translucent", &img);
  ins_image_free(&img);
  free(ca);
  free(cbb);
  ins_pd_free(&a);
  ins_pd_free(&b);
}

/* Points representation: every polygon vertex drawn as a point. */
static void test_points(void **state) {
  (void)state;
  if (!R) skip();
  ins_err e;
  ins_polydata pd = {0};
  double lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
  ru_box(&pd, lo, hi, 1, 1, 1u << 1); /* 4 corners of the top face */
  uint8_t cell[4] = {255, 0, 0, 255};
  ins_drawable d = {.pd = &pd, .cell_rgba = cell, .rep = INS_REP_POINTS};
  ins_render_scene sc;
  ru_scene(&sc, 100, 80, &d, 1);
  sc.point_size = 3;
  ins_image img = {0};
  assert_int_equal(ins_render(&e, R, &sc, &img), INS_OK);
  int64_t red = 0;
  for (int64_t i = 0; i < 100 * 80; i++) red += img.rgba[4 * i] == 255 && img.rgba[4 * i + 1] == 0;
  assert_int_equal(red, 4 * 9); /* four 3x3 points */
  ins_image_free(&img);
  ins_pd_free(&pd);
}

/* Vertex cells are drawn as points (three 3x3 squares), unless the polydata
 * hides them (the vector grid's anchor points under its arrows). */
static void test_hidden_verts(void **state) {
  (void)state;
  if (!R) skip();
  ins_err e;
  ins_polydata pd = {0};
  for (int k = 0; k < 3; k++) {
    double p[3] = {-0.5 + 0.5 * k, 0.25 * k, 0};
    int64_t id;
    assert_int_equal(ins_pd_add_point(&e, &pd, p, &id), INS_OK);
    assert_int_equal(ins_pd_add_vert(&e, &pd, id), INS_OK);
  }
  uint8_t cell[12] = {255, 0, 0, 255, 255, 0, 0, 255, 255, 0, 0, 255};
  ins_drawable d = {.pd = &pd, .cell_rgba = cell, .rep = INS_REP_SOLID};
  ins_render_scene sc;
  ru_scene(&sc, 100, 80, &d, 1);
  sc.point_size = 3;
  for (int hide = 0; hide < 2; hide++) {
    pd.hide_verts = hide;
    ins_image img = {0};
    assert_int_equal(ins_render(&e, R, &sc, &img), INS_OK);
    int64_t red = 0;
    for (int64_t i = 0; i < 100 * 80; i++) red += img.rgba[4 * i] == 255 && img.rgba[4 * i + 1] == 0;
    assert_int_equal(red, hide ? 0 : 3 * 9);
    ins_image_free(&img);
  }
  ins_pd_free(&pd);
}

/* The GL-side buffers kept between frames (ins_drawable.key): a keyed drawable
 * drawn again after nothing changed, after only its colours changed, after
 * its points moved in place (same arrays, same counts), after a face was
 * added, with another representation and with per-point colours, gives
 * exactly the pixels and depths of the same frame drawn without a key
 * (nothing kept), and the counts of a square seen face on. */
static int64_t covered_px(const ins_image *img) {
  int64_t n = 0;
  for (int64_t i = 0; i < (int64_t)img->w * img->h; i++) n += img->depth[i] < 1.0f;
  return n;
}

static void render_both(ins_render_scene *sc, ins_drawable *d, const void *key, ins_image *kept,
                        ins_image *fresh) {
  ins_err e;
  d->key = key;
  assert_int_equal(ins_render(&e, R, sc, kept), INS_OK);
  d->key = NULL;
  assert_int_equal(ins_render(&e, R, sc, fresh), INS_OK);
  int64_t np = (int64_t)kept->w * kept->h;
  assert_int_equal(kept->w, fresh->w);
  assert_memory_equal(kept->rgba, fresh->rgba, (size_t)np * 4);
  assert_memory_equal(kept->depth, fresh->depth, (size_t)np * sizeof(float));
}

static void test_kept_buffers(void **state) {
  (void)state;
  if (!R) skip();
  ins_polydata pd = {0};
  double lo[3] = {-1, -1, 0}, hi[3] = {1, 1, 0};
  ru_box(&pd, lo, hi, 1, 1, 1u << 1); /* the top face, normal +z */
  ins_material grey = {.id = 1, .rgb = {0.5f, 0.5f, 0.5f}, .diffuse = 1, .specular = 0, .opacity = 1};
  uint8_t cell[8] = {128, 128, 128, 255, 128, 128, 128, 255};
  ins_drawable d = {.pd = &pd, .cell_rgba = cell, .rep = INS_REP_SOLID};
  ins_render_scene sc = {.width = 100, .height = 100, .bg = {0, 0, 0, 1},
                         .cam = {.eye = {0, 0, 2}, .at = {0, 0, 0}, .up = {0, 1, 0},
                                 .view_angle = 90, .znear = 0.5, .zfar = 10},
                         .nlights = 1, .lights = {{.rgb = {0.9f, 0.9f, 0.9f}, .headlight = true}},
                         .nmat = 1, .mat = &grey, .dflt = grey, .ndraw = 1, .draw = &d};
  static const int key = 0;
  ins_image a = {0}, b = {0};
  for (int again = 0; again < 2; again++) { /* first upload, then drawn from the kept buffers */
    render_both(&sc, &d, &key, &a, &b);
    assert_int_equal(covered_px(&a), 2500);
    assert_true(a.rgba[4 * (50 * 100 + 50)] > 100);
  }
  /* only the colour changed: every covered pixel is red */
  cell[0] = 255, cell[1] = 0, cell[2] = 0;
  render_both(&sc, &d, &key, &a, &b);
  int64_t red = 0;
  for (int64_t i = 0; i < 100 * 100; i++)
    red += a.depth[i] < 1.0f && a.rgba[4 * i] > 200 && a.rgba[4 * i + 1] == 0 && a.rgba[4 * i + 2] == 0;
  assert_int_equal(red, 2500);
  /* the points moved in place (the same arrays): the square [-0.5, 0.5]^2 covers the central
   * 25x25 */
  for (int64_t i = 0; i < 3 * pd.npts; i++)
    if (i % 3 != 2) pd.pts[i] *= 0.5;
  render_both(&sc, &d, &key, &a, &b);
  assert_int_equal(covered_px(&a), 625);
  render_both(&sc, &d, &key, &a, &b); /* and kept again */
  assert_int_equal(covered_px(&a), 625);
  /* a face added (the bottom, seen edge on from below: hidden) and the top grown back */
  for (int64_t i = 0; i < 3 * pd.npts; i++)
    if (i % 3 != 2) pd.pts[i] *= 2;
  ru_box(&pd, lo, hi, 1, 1, 1u << 0);
  render_both(&sc, &d, &key, &a, &b);
  assert_int_equal(covered_px(&a), 2500);
  /* another representation (the edges over the faces), and the square shrunk to
   * [-0.9, 0.9]^2: pixels 27 to 72 (edges through their centres) */
  d.rep = INS_REP_SOLID_EDGES;
  for (int64_t i = 0; i < 3 * pd.npts; i++)
    if (i % 3 != 2) pd.pts[i] *= 0.9;
  render_both(&sc, &d, &key, &a, &b);
  render_both(&sc, &d, &key, &a, &b);
  assert_int_equal(covered_px(&a), 46 * 46);
  for (int64_t i = 0; i < 3 * pd.npts; i++)
    if (i % 3 != 2) pd.pts[i] /= 0.9;
  /* per-point colours, then only they change */
  uint8_t *rgba = malloc((size_t)pd.npts * 4);
  assert_non_null(rgba);
  for (int64_t i = 0; i < 4 * pd.npts; i++) rgba[i] = (uint8_t)(i % 4 == 3 ? 255 : 40 + i % 200);
  d.rep = INS_REP_SOLID;
  d.point_rgba = rgba;
  render_both(&sc, &d, &key, &a, &b);
  for (int64_t i = 0; i < 4 * pd.npts; i++)
    if (i % 4 == 1) rgba[i] = 250;
  render_both(&sc, &d, &key, &a, &b);
  int64_t green = 0;
  for (int64_t i = 0; i < 100 * 100; i++) green += a.depth[i] < 1.0f && a.rgba[4 * i + 1] > 200;
  assert_int_equal(green, 2500);
  free(rgba);
  ins_image_free(&a);
  ins_image_free(&b);
  ins_pd_free(&pd);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_camera),        cmocka_unit_test(test_square),
      cmocka_unit_test(test_fonts),         cmocka_unit_test(test_golden_solid),
      cmocka_unit_test(test_golden_wire),   cmocka_unit_test(test_golden_edges),
      cmocka_unit_test(test_points),        cmocka_unit_test(test_hidden_verts),
      cmocka_unit_test(test_kept_buffers),  cmocka_unit_test(test_solid_edges_colour),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
