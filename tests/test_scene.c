/* Tests of insitu/scene.c through the context, at 1, 2 and 4 ranks (a box
 * split in x-slabs, the last rank empty when there are several): in-between
 * frames of a linear motion land exactly where linear interpolation puts them
 * (coordinates and fields), a held material stays in its previous key state,
 * the aliasing check fires on an under-sampled cadence and stays quiet on a
 * sufficient one, frames reach PNG and EXR files, a failing recorder is
 * reported once while the solver goes on, and config errors name the key. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <unistd.h>

#include "context.h"
#include "periodogram.h"
#include "render.h"
#include "render_util.h"
#include "testutil.h"

static int rank, size;
static char dir[256];

typedef struct part_mesh {
  int64_t nn, ne;
  double *xyz, *xyz0;
  int64_t *conn, *gid, *egid;
  double *pres;
} part_mesh;

/* nx*ny*nz box over [0,2]x[0,1]x[0,1] (grid spacings are binary fractions, so
 * the interpolated coordinates below are exact), elements in x-slabs over the
 * first `parts` ranks. */
static void make_part(part_mesh *p, int nx, int ny, int nz, int parts, int part) {
  tu_box b;
  tu_box_make(&b, nx, ny, nz, 2.0, 1.0, 1.0, 7);
  int64_t *g2l = malloc((size_t)b.n_nodes * sizeof(int64_t));
  for (int64_t i = 0; i < b.n_nodes; i++) g2l[i] = -1;
  p->xyz = malloc((size_t)(3 * b.n_nodes + 3) * sizeof(double));
  p->xyz0 = malloc((size_t)(3 * b.n_nodes + 3) * sizeof(double));
  p->pres = calloc((size_t)b.n_nodes + 1, sizeof(double));
  p->conn = malloc((size_t)(8 * b.n_hex + 8) * sizeof(int64_t));
  p->gid = malloc((size_t)(b.n_nodes + 1) * sizeof(int64_t));
  p->egid = malloc((size_t)(b.n_hex + 1) * sizeof(int64_t));
  p->nn = p->ne = 0;
  for (int64_t e = 0; e < b.n_hex && part < parts; e++) {
    int64_t s = b.egid[e] - 1;
    int i = (int)(s % nx);
    if (i < nx * part / parts || i >= nx * (part + 1) / parts) continue;
    for (int j = 0; j < 8; j++) {
      int64_t l = b.conn[8 * e + j];
      if (g2l[l] < 0) {
        g2l[l] = p->nn;
        memcpy(p->xyz + 3 * p->nn, b.xyz + 3 * l, 3 * sizeof(double));
        p->gid[p->nn++] = b.gid[l];
      }
      p->conn[8 * p->ne + j] = g2l[l];
    }
    p->egid[p->ne++] = b.egid[e];
  }
  memcpy(p->xyz0, p->xyz, (size_t)(3 * p->nn) * sizeof(double));
  free(g2l);
  tu_box_free(&b);
}

static void free_part(part_mesh *p) {
  free(p->xyz);
  free(p->xyz0);
  free(p->pres);
  free(p->conn);
  free(p->gid);
  free(p->egid);
}

static ins_status make_ctx(const char *cfg, part_mesh *p, int material, ins_context *ctx) {
  ins_options o = {0};
  o.config_text = cfg;
  o.output_dir = dir;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, ctx);
  if (st != INS_OK) return st;
  int blk;
  assert_int_equal(ins_mesh_set_coords(*ctx, p->nn, INS_FLOAT64, p->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(*ctx, INS_INT64, p->gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(*ctx, 1, INS_HEX8, p->ne, INS_INT64, p->conn, 0, &blk),
                   INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(*ctx, blk, INS_INT64, p->egid), INS_OK);
  assert_int_equal(ins_block_set_material(*ctx, blk, material), INS_OK);
  assert_int_equal(ins_field_nodal(*ctx, "pressure", INS_SCALAR, INS_FLOAT64, p->pres), INS_OK);
  return INS_OK;
}

/* Move the solver state to time t: translation by v*t, pressure = 10 t. */
static const double V[3] = {0.5, 0.25, -0.125};
static void move(part_mesh *p, double t) {
  for (int64_t i = 0; i < p->nn; i++) {
    for (int d = 0; d < 3; d++) p->xyz[3 * i + d] = p->xyz0[3 * i + d] + V[d] * t;
    p->pres[i] = 10 * t;
  }
}

static int cmp3(const void *a, const void *b) {
  const double *x = a, *y = b;
  for (int d = 0; d < 3; d++)
    if (x[d] != y[d]) return x[d] < y[d] ? -1 : 1;
  return 0;
}

static const char *tween_cfg =
    "output: {every: 1000}\n"
    "extracts: {skin: {type: surface, fields: [pressure], every: 1000}}\n"
    "scenes:\n"
    "  moving:\n"
    "    extracts: [skin]\n"
    "    color_by: {field: pressure, range: [0, 10]}\n"
    "    image: {width: 64, height: 48}\n"
    "    recorder: {type: null, every: 1, inbetween: 3}\n"
    "    materials:\n"
    "      5: {color: [0.5, 0.5, 0.5], hold: [[100, 200]]}\n"
    "      6: {color: [0.5, 0.5, 0.5], hold: [[0, 1]]}\n";

/* Check that the last in-between frame (s = 3/4 between t = 0 and t = 1) has
 * the key-0 surface moved by exactly s*V, with pressure s*10 (or, when held,
 * the key-0 surface and pressure 0). */
static double parts_lo_x;
static void tween_case(int material, bool held) {
  int parts = size > 1 ? size - 1 : 1;
  parts_lo_x = (double)(4 * rank / parts) / 4.0; /* first slab of this rank, in units of lx */
  part_mesh p;
  make_part(&p, 4, 2, 2, parts, rank);
  ins_context ctx;
  assert_int_equal(make_ctx(tween_cfg, &p, material, &ctx), INS_OK);
  move(&p, 0);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  const ins_polydata *key = &ctx->extracts[0].pd;
  int64_t n = key->npts;
  double *k0 = malloc((size_t)(3 * n + 3) * sizeof(double));
  memcpy(k0, key->pts, (size_t)(3 * n) * sizeof(double));
  move(&p, 1);
  assert_int_equal(ins_execute(ctx, 1, 1.0), INS_OK);
  assert_int_equal(ins_scenes_frames(ctx, 0), 1 + 3 + 1);
  const ins_polydata *tw = ins_scenes_tween_pd(ctx, 0, 0);
  assert_non_null(tw);
  assert_int_equal(tw->npts, n);
  double s = 0.75;
  for (int64_t i = 0; i < n; i++)
    for (int d = 0; d < 3; d++) {
      double a = k0[3 * i + d], b = a + V[d]; /* the key-1 position */
      k0[3 * i + d] = held ? a : a + s * (b - a);
    }
  double *got = malloc((size_t)(3 * n + 3) * sizeof(double));
  memcpy(got, tw->pts, (size_t)(3 * n) * sizeof(double));
  qsort(k0, (size_t)n, 3 * sizeof(double), cmp3);
  qsort(got, (size_t)n, 3 * sizeof(double), cmp3);
  for (int64_t i = 0; i < 3 * n; i++) assert_true(got[i] == k0[i]); /* exact */
  ins_array *pr = ins_pd_find_point_array((ins_polydata *)tw, "pressure");
  if (n > 0) {
    assert_non_null(pr);
    for (int64_t i = 0; i < n; i++) {
      double v = pr->type == INS_FLOAT32 ? ((float *)pr->data)[i] : ((double *)pr->data)[i];
      assert_true(v == (held ? 0.0 : 7.5));
    }
  }
  /* the extract's own geometry is the key-1 state again: key 0 moved by V */
  const ins_polydata *k1 = &ctx->extracts[0].pd;
  assert_int_equal(k1->npts, n);
  double xmin = INFINITY;
  for (int64_t i = 0; i < k1->npts; i++) xmin = fmin(xmin, k1->pts[3 * i]);
  if (n > 0) assert_true(xmin == V[0] + 2.0 * parts_lo_x);
  free(k0);
  free(got);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  free_part(&p);
}

static void test_tween_linear(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  tween_case(5, false); /* hold window [100, 200] does not cover t in (0,1) */
}

static void test_tween_held(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  tween_case(6, true); /* held during [0, 1] */
}

static void test_alias_kernel(void **state) {
  (void)state;
  double samples, need;
  assert_true(ins_alias_check(1.0, 0.2, 10, &samples, &need)); /* 5 per period */
  assert_true(fabs(samples - 5) < 1e-12 && fabs(need - 0.1) < 1e-12);
  assert_false(ins_alias_check(1.0, 0.1, 10, &samples, &need)); /* exactly 10 */
  assert_false(ins_alias_check(0.21, 0.1, 20, &samples, &need)); /* St = 0.21, 47.6 per period */
  /* lerp is exact at the ends */
  double a[3] = {0.1, -3, 1e300}, b[3] = {0.7, 5, -1e300}, o[3];
  ins_lerp(o, a, b, 3, 0.0);
  assert_memory_equal(o, a, sizeof a);
  ins_lerp(o, a, b, 3, 1.0);
  assert_memory_equal(o, b, sizeof b);
  ins_lerp(o, a, b, 2, 0.25);
  assert_true(o[0] == 0.1 + 0.25 * (0.7 - 0.1) && o[1] == -1.0);
}

static const char *alias_cfg =
    "output: {every: 1000}\n"
    "extracts: {skin: {type: surface, every: 1000}}\n"
    "scenes:\n"
    "  coarse:\n"
    "    extracts: [skin]\n"
    "    every: 2\n"
    "    image: {width: 32, height: 32}\n"
    "    recorder: {type: null}\n"
    "    aliasing: {frequency: 1.0}\n"
    "  fine:\n"
    "    extracts: [skin]\n"
    "    every: 2\n"
    "    image: {width: 32, height: 32}\n"
    "    recorder: {type: null}\n"
    "    aliasing: {strouhal: 0.21, velocity: 2, length: 4, min_samples: 20}\n";

static void test_alias_context(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  int parts = size > 1 ? size - 1 : 1;
  part_mesh p;
  make_part(&p, 2, 1, 1, parts, rank);
  ins_context ctx;
  assert_int_equal(make_ctx(alias_cfg, &p, 1, &ctx), INS_OK);
  /* dt = 0.1, key frames every 2 steps = 0.2: 5 samples per period of f = 1
   * (coarse fires); fine: f = 0.21*2/4 = 0.105, 47.6 samples (quiet) */
  double t = 0;
  for (int s = 0; s < 6; s++, t += 0.1) assert_int_equal(ins_execute(ctx, s, t), INS_OK);
  const char *msg;
  assert_int_equal(ins_scenes_alias_warnings(ctx, 0, &msg), 1);
  assert_non_null(strstr(msg, "coarse"));
  assert_non_null(strstr(msg, "every: 1")); /* the cadence that suffices */
  assert_int_equal(ins_scenes_alias_warnings(ctx, 1, NULL), 0);
  /* the step size changes: coarse is checked again (dt = 0.01: quiet) */
  for (int s = 6; s < 10; s++, t += 0.01) assert_int_equal(ins_execute(ctx, s, t), INS_OK);
  assert_int_equal(ins_scenes_alias_warnings(ctx, 0, NULL), 1);
  /* ... and back to a coarse step: fires again */
  for (int s = 10; s < 14; s++, t += 0.5) assert_int_equal(ins_execute(ctx, s, t), INS_OK);
  assert_int_equal(ins_scenes_alias_warnings(ctx, 0, NULL), 2);
  assert_int_equal(ins_scenes_alias_warnings(ctx, 1, NULL), 1); /* 0.5*2*0.105: ~9.5 < 20 */
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  free_part(&p);
}

static const char *files_cfg =
    "output: {every: 1000}\n"
    "extracts: {skin: {type: surface, fields: [pressure], every: 1000}}\n"
    "scenes:\n"
    "  pics:\n"
    "    extracts: [skin]\n"
    "    representation: solid_edges\n"
    "    every: 1\n"
    "    color_by: {field: pressure, range: per_step, colormap: cool_warm}\n"
    "    image: {width: 64, height: 48}\n"
    "    recorders:\n"
    "      - {type: png, path: 'pics/p_%03d.png'}\n"
    "      - {type: exr, path: 'pics/e_%03d.exr'}\n"
    "  broken:\n"
    "    extracts: [skin]\n"
    "    image: {width: 32, height: 32}\n"
    "    every: 1\n"
    "    recorder: {type: png, path: 'blocker/sub/f_%d.png'}\n";

static void test_files_and_failure(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  int parts = size > 1 ? size - 1 : 1;
  part_mesh p;
  make_part(&p, 2, 2, 1, parts, rank);
  if (rank == 0) {
    char b[400];
    snprintf(b, sizeof b, "%s/blocker", dir);
    FILE *f = fopen(b, "w");
    assert_non_null(f);
    fclose(f);
  }
  MPI_Barrier(MPI_COMM_WORLD);
  ins_context ctx;
  assert_int_equal(make_ctx(files_cfg, &p, 1, &ctx), INS_OK);
  int errors = 0;
  for (int s = 0; s < 3; s++) {
    move(&p, 0.1 * s);
    ins_status st = ins_execute(ctx, s, 0.1 * s);
    if (st != INS_OK) {
      errors++;
      assert_non_null(strstr(ins_last_error(ctx), "blocker"));
    }
  }
  assert_int_equal(errors, 1); /* reported once, on every rank; the solver went on */
  assert_int_equal(ins_scenes_frames(ctx, 0), 3);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0)
    for (int k = 0; k < 3; k++) {
      char path[400];
      struct stat sb;
      snprintf(path, sizeof path, "%s/pics/p_%03d.png", dir, k);
      assert_int_equal(stat(path, &sb), 0);
      snprintf(path, sizeof path, "%s/pics/e_%03d.exr", dir, k);
      assert_int_equal(stat(path, &sb), 0);
      assert_true(sb.st_size > 64 * 48 * 2);
    }
  free_part(&p);
}

/* Config errors name the file position and the key. */
static void expect_error(const char *scenes, const char *needle) {
  char cfg[2048];
  snprintf(cfg, sizeof cfg,
           "extracts: {skin: {type: surface}}\n"
           "scenes:\n"
           "  s:\n"
           "%s",
           scenes);
  ins_options o = {0};
  o.config_text = cfg;
  o.output_dir = dir;
  ins_context ctx;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st == INS_OK) fail_msg("config accepted: %s", scenes);
  assert_int_equal(st, INS_ERR_CONFIG);
  if (!strstr(ins_last_error(ctx), needle))
    fail_msg("message '%s' lacks '%s'", ins_last_error(ctx), needle);
  assert_non_null(strstr(ins_last_error(ctx), "<config>:"));
  ins_context_destroy(&ctx);
}

static void test_config_errors(void **state) {
  (void)state;
  expect_error("    extracts: [nope]\n", "no extract named 'nope'");
  expect_error("    extracts: [skin]\n    image: {width: 33, height: 32}\n    recorder: {type: "
               "video}\n",
               "even");
  expect_error("    extracts: [skin]\n    color_by: {field: p, colormap: jet}\n", "colormap");
  expect_error("    extracts: [skin]\n    recorder: {type: png, path: frames.png}\n", "%d");
  expect_error("    extracts: [skin]\n    lights: [{}, {}, {}, {}, {}, {}, {}, {}, {}]\n",
               "at most 8 lights");
  expect_error("    extracts: [skin]\n    representation: voxels\n", "representation");
  expect_error("    extracts: [skin]\n    aliasing: {strouhal: 0.2}\n", "velocity");
  expect_error("    extracts: [skin]\n    materials: {1: {hold: [[2, 1]]}}\n", "t1 >= t0");
  expect_error("    extracts: [skin]\n    camera: {fit: false}\n", "position and look_at");
  expect_error("    extracts: [skin]\n    color_by: {field: p, colormap: {points: [[0, 1, 0, 0]]}}\n",
               "2 to 1024 control points");
  expect_error("    extracts: [skin]\n    color_by: {field: p, colormap: {points: [[1, 1, 0, 0], "
               "[0, 0, 0, 1]]}}\n",
               "must increase");
  expect_error("    extracts: [skin]\n    color_by: {field: p, colormap: {file: /nonexistent.json}}\n",
               "cannot be read");
  expect_error("    extracts: [{color_by: p}]\n", "needs 'extract'");
  expect_error("    extracts: [skin]\n    camera: {keys: [{time: 1, position: [0, 0, 1], look_at: "
               "[0, 0, 0]}, {time: 1, position: [0, 0, 2], look_at: [0, 0, 0]}]}\n",
               "must increase");
  expect_error("    extracts: [skin]\n    camera: {keys: [{time: 0, look_at: [0, 0, 0]}]}\n",
               "needs position and look_at");
  expect_error("    extracts: [skin]\n    colour_by: {field: p}\n", "colour_by");
}


/* ---------------------------------------------------------------- registered recorders */

/* A recorder of the test's own (ins_recorder_register): keeps a copy of every
 * frame it is handed, and what it was told at open. */
typedef struct grab {
  int opens, closes, frames, fail_at;
  char path[512], tag[64], scene[64];
  int w, h;
  uint8_t *rgba[8];
  int64_t finite_depth[8], index[8];
  double time[8];
  int key[8];
} grab;

static int grab_open(void *user, const ins_recorder_info *info, void **state, char *msg,
                     size_t len) {
  (void)msg, (void)len;
  grab *g = user;
  g->opens++;
  snprintf(g->path, sizeof g->path, "%s", info->path);
  snprintf(g->scene, sizeof g->scene, "%s", info->scene);
  g->w = info->width, g->h = info->height;
  for (int i = 0; info->options[i]; i += 2)
    if (strcmp(info->options[i], "tag") == 0) snprintf(g->tag, sizeof g->tag, "%s", info->options[i + 1]);
  *state = g;
  return 0;
}

static int grab_frame(void *user, void *state, const ins_frame *f, char *msg, size_t len) {
  grab *g = user;
  assert_ptr_equal(state, g);
  if (g->frames == g->fail_at) {
    snprintf(msg, len, "no room for frame %lld", (long long)f->index);
    g->frames++;
    return 1;
  }
  int k = g->frames++;
  if (k >= 8) return 0;
  g->rgba[k] = malloc((size_t)f->width * f->height * 4);
  memcpy(g->rgba[k], f->rgba, (size_t)f->width * f->height * 4);
  g->finite_depth[k] = 0;
  for (int64_t i = 0; f->depth && i < (int64_t)f->width * f->height; i++)
    g->finite_depth[k] += isfinite(f->depth[i]) ? 1 : 0;
  g->index[k] = f->index;
  g->time[k] = f->time;
  g->key[k] = f->key;
  return 0;
}

static int grab_close(void *user, void *state, char *msg, size_t len) {
  (void)state, (void)msg, (void)len;
  ((grab *)user)->closes++;
  return 0;
}

static const ins_recorder_ops grab_ops = {.open = grab_open, .frame = grab_frame,
                                          .close = grab_close, .wants_depth = 1};

static const char *user_cfg =
    "output: {every: 1000}\n"
    "extracts: {skin: {type: surface, fields: [pressure], every: 1000}}\n"
    "scenes:\n"
    "  shot:\n"
    "    extracts: [skin]\n"
    "    color_by: {field: pressure, range: [0, 10]}\n"
    "    image: {width: 64, height: 48}\n"
    "    every: 1\n"
    "    inbetween: 1\n"
    "    recorders:\n"
    "      - {type: png, path: 'ur/p_%03d.png'}\n"
    "      - {type: grab, path: ur/mine, tag: hello}\n";

/* The frames a registered recorder receives are the PNG recorder's frames,
 * pixel for pixel; in-between frames reach it too; close is called once. */
static void test_user_recorder(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  int parts = size > 1 ? size - 1 : 1;
  part_mesh p;
  make_part(&p, 4, 2, 2, parts, rank);
  ins_context ctx;
  assert_int_equal(make_ctx(user_cfg, &p, 1, &ctx), INS_OK);
  grab g = {.fail_at = -1};
  assert_int_equal(ins_recorder_register(ctx, "png", &grab_ops, &g), INS_ERR_ARG);
  assert_int_equal(ins_recorder_register(ctx, "a b", &grab_ops, &g), INS_ERR_ARG);
  assert_int_equal(ins_recorder_register(ctx, "grab", &grab_ops, &g), INS_OK);
  assert_int_equal(ins_recorder_register(ctx, "grab", &grab_ops, &g), INS_ERR_ARG);
  assert_non_null(strstr(ins_last_error(ctx), "twice"));
  for (int s = 0; s < 3; s++) {
    move(&p, 0.1 * s);
    assert_int_equal(ins_execute(ctx, s, 0.1 * s), INS_OK);
  }
  assert_int_equal(ins_recorder_register(ctx, "late", &grab_ops, &g), INS_ERR_STATE);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    assert_int_equal(g.opens, 1);
    assert_int_equal(g.closes, 1);
    assert_int_equal(g.frames, 5); /* 3 keys and 2 in-betweens */
    assert_string_equal(g.tag, "hello");
    assert_string_equal(g.scene, "shot");
    assert_non_null(strstr(g.path, "/ur/mine"));
    assert_int_equal(g.w, 64);
    assert_int_equal(g.h, 48);
    for (int k = 0; k < 5; k++) {
      assert_int_equal(g.index[k], k);
      assert_int_equal(g.key[k], k % 2 == 0);
    }
    assert_true(fabs(g.time[1] - 0.05) < 1e-12); /* half way between the keys 0 and 0.1 */
#ifdef INS_HAVE_PNG
    for (int k = 0; k < 5; k++) {
      char path[400];
      snprintf(path, sizeof path, "%s/ur/p_%03d.png", dir, k);
      uint8_t *png = NULL;
      int w = 0, h = 0;
      assert_int_equal(ru_png_read(path, &png, &w, &h), 0);
      assert_int_equal(w, 64);
      assert_int_equal(h, 48);
      assert_int_equal(ru_diff(png, g.rgba[k], (int64_t)w * h, 0), 0); /* exactly equal */
      /* not a blank picture: the background colour (0.10, 0.11, 0.13) is
       * (26, 28, 33); the box covers some pixels, with depth there only */
      int64_t drawn = 0;
      for (int64_t i = 0; i < (int64_t)w * h; i++)
        drawn += !(png[4 * i] == 26 && png[4 * i + 1] == 28 && png[4 * i + 2] == 33);
      assert_true(drawn > 100);
      assert_true(g.finite_depth[k] > 100 && g.finite_depth[k] < (int64_t)w * h);
      free(png);
    }
#endif
  } else {
    assert_int_equal(g.opens + g.frames + g.closes, 0); /* rank 0 only */
  }
  for (int k = 0; k < 8; k++) free(g.rgba[k]);
  free_part(&p);
}

static const char *fail_cfg =
    "output: {every: 1000}\n"
    "extracts: {skin: {type: surface, every: 1000}}\n"
    "scenes:\n"
    "  a: {extracts: [skin], every: 1, image: {width: 32, height: 32}, recorder: {type: grab}}\n"
    "  b: {extracts: [skin], every: 1, image: {width: 32, height: 32}, recorder: {type: gif}}\n";

/* A failing registered recorder is reported once (INS_ERR_IO on every rank,
 * its message), switched off, closed once; an unregistered type is a config
 * error at the first ins_execute, naming the line; the solver goes on. */
static void test_user_recorder_failure(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  int parts = size > 1 ? size - 1 : 1;
  part_mesh p;
  make_part(&p, 2, 2, 1, parts, rank);
  ins_context ctx;
  assert_int_equal(make_ctx(fail_cfg, &p, 1, &ctx), INS_OK);
  grab g = {.fail_at = 1};
  assert_int_equal(ins_recorder_register(ctx, "grab", &grab_ops, &g), INS_OK);
  ins_status st = ins_execute(ctx, 0, 0.0);
  assert_int_equal(st, INS_ERR_CONFIG);
  assert_non_null(strstr(ins_last_error(ctx), "unknown recorder type 'gif'"));
  assert_non_null(strstr(ins_last_error(ctx), "<config>:5"));
  st = ins_execute(ctx, 1, 0.1);
  assert_int_equal(st, rank == 0 ? INS_ERR_IO : INS_ERR_REMOTE);
  assert_non_null(strstr(ins_last_error(ctx), "no room for frame 1"));
  assert_non_null(strstr(ins_last_error(ctx), "scene 'a': recorder grab"));
  for (int s = 2; s < 5; s++) assert_int_equal(ins_execute(ctx, s, 0.1 * s), INS_OK);
  assert_int_equal(ins_scenes_frames(ctx, 0), 5);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    assert_int_equal(g.frames, 2); /* switched off after the failing one */
    assert_int_equal(g.closes, 1);
  }
  for (int k = 0; k < 8; k++) free(g.rgba[k]);
  free_part(&p);
}

/* ---------------------------------------------------------------- camera path */

static const char *path_cfg =
    "output: {every: 1000}\n"
    "extracts: {skin: {type: surface, every: 1000}}\n"
    "scenes:\n"
    "  fly:\n"
    "    extracts: [skin]\n"
    "    every: 1\n"
    "    inbetween: 1\n"
    "    annotation: false\n"
    "    image: {width: 64, height: 48}\n"
    "    camera:\n"
    "      up: [0, 0, 1]\n"
    "      view_angle: 30\n"
    "      keys:\n"
    "        - {time: 0, position: [1, -6, 0.5], look_at: [1, 0.5, 0.5]}\n"
    "        - {time: 1, position: [1.5, -6, 0.5], look_at: [1.5, 0.5, 0.5]}\n"
    "    recorder: {type: grab}\n";

/* Columns [l, r) covered by anything but the background (26, 28, 33). */
static void covered_cols(const uint8_t *rgba, int w, int h, int *l, int *r) {
  *l = w, *r = 0;
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      const uint8_t *p = rgba + 4 * ((int64_t)y * w + x);
      if (p[0] == 26 && p[1] == 28 && p[2] == 33) continue;
      if (x < *l) *l = x;
      if (x + 1 > *r) *r = x + 1;
    }
}

/* A camera path of two key views: at a key time the camera is that key; half
 * way (the in-between frame at t = 0.5) it is the interpolation, seen on the
 * pixel columns of the box's front face [0, 2] at distance 6 from the eye:
 * edges at 32 + (x - cx) f / 6 with f = 24 / tan(15 deg) pixels; after the
 * last key the camera stays there. */
static void test_camera_path(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  int parts = size > 1 ? size - 1 : 1;
  part_mesh p;
  make_part(&p, 4, 2, 2, parts, rank);
  ins_context ctx;
  assert_int_equal(make_ctx(path_cfg, &p, 1, &ctx), INS_OK);
  grab g = {.fail_at = -1};
  assert_int_equal(ins_recorder_register(ctx, "grab", &grab_ops, &g), INS_OK);
  static const double times[3] = {0, 1, 1.5}, key_x[3] = {1, 1.5, 1.5};
  for (int st = 0; st < 3; st++) {
    assert_int_equal(ins_execute(ctx, st, times[st]), INS_OK);
    ins_camera cam;
    assert_true(ins_scenes_last_camera(ctx, 0, &cam));
    double want_eye[3] = {key_x[st], -6, 0.5}, want_at[3] = {key_x[st], 0.5, 0.5};
    for (int d = 0; d < 3; d++) {
      assert_true(cam.eye[d] == want_eye[d]); /* exactly the key */
      assert_true(cam.at[d] == want_at[d]);
    }
    assert_true(cam.view_angle == 30);
  }
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    /* frames: t = 0 (key), 0.5 (in-between), 1 (key), 1.25 (in-between), 1.5 (key) */
    static const double cx[5] = {1, 1.25, 1.5, 1.5, 1.5};
    assert_int_equal(g.frames, 5);
    double f = 24.0 / tan(15.0 * M_PI / 180.0);
    for (int k = 0; k < 5; k++) {
      int l, r;
      covered_cols(g.rgba[k], 64, 48, &l, &r);
      double el = 32 + (0 - cx[k]) * f / 6, er = 32 + (2 - cx[k]) * f / 6;
      if (fabs(l - el) > 1 || fabs(r - er) > 1)
        fail_msg("frame %d (camera x %.2f): columns [%d, %d), expected [%.2f, %.2f)", k, cx[k], l,
                 r, el, er);
    }
  }
  for (int k = 0; k < 8; k++) free(g.rgba[k]);
  free_part(&p);
}

/* ---------------------------------------------------------------- colour tables */

/* Covered pixels (not the background) whose largest channel is c, by a margin. */
static int64_t dominant(const uint8_t *rgba, int64_t n, int c, int64_t *covered) {
  int64_t k = 0;
  *covered = 0;
  for (int64_t i = 0; i < n; i++) {
    const uint8_t *p = rgba + 4 * i;
    if (p[0] == 26 && p[1] == 28 && p[2] == 33) continue;
    (*covered)++;
    int o1 = (c + 1) % 3, o2 = (c + 2) % 3;
    if (p[c] > 40 && p[c] > 3 * p[o1] && p[c] > 3 * p[o2]) k++;
  }
  return k;
}

/* A colour table from control points (pressure 0..5 red, 5..10 green) and a
 * ParaView .json colour map file (all blue) given to one extract of a scene
 * whose own color_by is the red/green table: at t = 0 (pressure 0) every
 * covered pixel of the first scene is red, at t = 0.9 (pressure 9) green; the
 * second scene's extract, coloured by its own color_by, is blue at both, on
 * the same pixels. */
static void test_color_tables(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  char json[400];
  snprintf(json, sizeof json, "%s/blue.json", dir);
  if (rank == 0) {
    FILE *f = fopen(json, "w");
    assert_non_null(f);
    fprintf(f, "[{\"ColorSpace\": \"RGB\", \"Name\": \"other\", \"RGBPoints\": [0, 1, 1, 1, 1, 1, 1, 1]},\n"
               " {\"ColorSpace\": \"RGB\", \"Name\": \"all blue\",\n"
               "  \"RGBPoints\": [-1, 0.0, 0.0, 0.9, 0.5, 0.0, 0.0, 1.0, 1, 0.0, 0.0, 0.8]}]\n");
    fclose(f);
  }
  MPI_Barrier(MPI_COMM_WORLD);
  char cfg[2400];
  snprintf(cfg, sizeof cfg,
           "output: {every: 1000}\n"
           "extracts: {skin: {type: surface, fields: [pressure], every: 1000}}\n"
           "scenes:\n"
           "  table:\n"
           "    extracts: [skin]\n"
           "    every: 1\n"
           "    annotation: false\n"
           "    image: {width: 64, height: 48}\n"
           "    color_by:\n"
           "      field: pressure\n"
           "      range: [0, 10]\n"
           "      colorbar: false\n"
           "      colormap: {points: [[0, 1, 0, 0], [0.5, 1, 0, 0], [0.5001, 0, 1, 0], [1, 0, 1, 0]]}\n"
           "    recorder: {type: grab_a}\n"
           "  own:\n"
           "    extracts:\n"
           "      - {extract: skin, color_by: {field: pressure, range: [0, 10],\n"
           "                                   colormap: {file: '%s', name: all blue}}}\n"
           "    every: 1\n"
           "    annotation: false\n"
           "    image: {width: 64, height: 48}\n"
           "    color_by:\n"
           "      field: pressure\n"
           "      range: [0, 10]\n"
           "      colorbar: false\n"
           "      colormap: {points: [[0, 1, 0, 0], [1, 1, 0, 0]]}\n"
           "    recorder: {type: grab_b}\n",
           json);
  int parts = size > 1 ? size - 1 : 1;
  part_mesh p;
  make_part(&p, 4, 2, 2, parts, rank);
  ins_context ctx;
  if (make_ctx(cfg, &p, 1, &ctx) != INS_OK) fail_msg("%s", ins_last_error(ctx));
  grab ga = {.fail_at = -1}, gb = {.fail_at = -1};
  assert_int_equal(ins_recorder_register(ctx, "grab_a", &grab_ops, &ga), INS_OK);
  assert_int_equal(ins_recorder_register(ctx, "grab_b", &grab_ops, &gb), INS_OK);
  move(&p, 0);
  if (ins_execute(ctx, 0, 0.0) != INS_OK) fail_msg("%s", ins_last_error(ctx));
  move(&p, 0.9);
  if (ins_execute(ctx, 1, 0.9) != INS_OK) fail_msg("%s", ins_last_error(ctx));
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    assert_int_equal(ga.frames, 2);
    assert_int_equal(gb.frames, 2);
    int64_t n = 64 * 48, cov_a, cov_b;
    for (int k = 0; k < 2; k++) {
      int64_t a = dominant(ga.rgba[k], n, k == 0 ? 0 : 1, &cov_a); /* red, then green */
      int64_t b = dominant(gb.rgba[k], n, 2, &cov_b);              /* blue */
      if (!(cov_a > 200 && a == cov_a && b == cov_b && cov_a == cov_b))
        fail_msg("frame %d: %lld of %lld pixels %s, %lld of %lld blue", k, (long long)a,
                 (long long)cov_a, k == 0 ? "red" : "green", (long long)b, (long long)cov_b);
    }
  }
  for (int k = 0; k < 8; k++) free(ga.rgba[k]), free(gb.rgba[k]);
  free_part(&p);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  if (rank == 0) {
    snprintf(dir, sizeof dir, "/tmp/ins_test_scene_XXXXXX");
    if (!mkdtemp(dir)) return 1;
  }
  MPI_Bcast(dir, sizeof dir, MPI_CHAR, 0, MPI_COMM_WORLD);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_alias_kernel),   cmocka_unit_test(test_tween_linear),
      cmocka_unit_test(test_tween_held),     cmocka_unit_test(test_alias_context),
      cmocka_unit_test(test_files_and_failure), cmocka_unit_test(test_config_errors),
      cmocka_unit_test(test_user_recorder),  cmocka_unit_test(test_user_recorder_failure),
      cmocka_unit_test(test_camera_path),    cmocka_unit_test(test_color_tables),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  int any = 0;
  MPI_Allreduce(&rc, &any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0) any = 1;
  }
  MPI_Finalize();
  return any;
}
