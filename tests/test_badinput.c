/* Bad input never crashes, hangs or silently draws a wrong picture (issue 7,
 * item 7): out-of-range and negative connectivity, inverted and zero-volume
 * hexes, duplicate elements, NaN and +-Inf in coordinates (rejected, named)
 * and in fields (excluded from colour ranges, drawn in the NaN colour, never
 * a blank image), and configs with every kind of mistake (each named with
 * file:line:col and key path). */
#include "context.h"
#include "render.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <sys/stat.h>
#include <unistd.h>

#include "harden_util.h"
#include "render_util.h"

static char root[256];

static ins_context ctx_box(tu_box *b, const char *cfg_extra, int *blk) {
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: %s/bad, threads: 1}\nextracts:\n  skin: {type: surface}\n%s",
           root, cfg_extra);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx;
  ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(ctx));
  assert_int_equal(ins_mesh_set_coords(ctx, b->n_nodes, INS_FLOAT64, b->xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, b->n_hex, INS_INT64, b->conn, 0, blk), INS_OK);
  return ctx;
}

static int64_t polys(ins_context ctx) { return hm_extract(ctx, "skin")->pd.npolys; }

/* Connectivity outside 0..n_nodes-1 (too large, negative) is an error naming
 * the block and element; once the solver fixes it the next step commits. */
static void bad_connectivity(void **state) {
  (void)state;
  const int64_t bad[] = {1000, -1, -1000000000000LL};
  for (int k = 0; k < 3; k++) {
    tu_box b;
    tu_box_make(&b, 2, 2, 2, 1, 1, 1, 5u);
    int blk;
    ins_context ctx = ctx_box(&b, "", &blk);
    int64_t keep = b.conn[8 * 3 + 5];
    b.conn[8 * 3 + 5] = bad[k];
    assert_int_equal(ins_execute(ctx, 0, 0.0), INS_ERR_MESH);
    const char *msg = ins_last_error(ctx);
    if (!strstr(msg, "block 1") || !strstr(msg, "element"))
      fail_msg("node %lld: message '%s' does not name the element", (long long)bad[k], msg);
    b.conn[8 * 3 + 5] = keep;
    assert_int_equal(ins_execute(ctx, 1, 0.1), INS_OK);
    assert_int_equal(polys(ctx), 24);
    ins_context_destroy(&ctx);
    tu_box_free(&b);
  }
  /* 1-based connectivity holding a 0 is negative too. */
  int32_t conn[8] = {1, 2, 4, 3, 5, 6, 8, 0};
  double xyz[24] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 1, 1, 0, 1, 0, 1, 1, 1, 1, 1};
  ins_context ctx;
  ins_options o = {0};
  assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &ctx), INS_OK);
  int blk;
  assert_int_equal(ins_mesh_set_coords(ctx, 8, INS_FLOAT64, xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 7, INS_HEX8, 1, INS_INT32, conn, 1, &blk), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_ERR_MESH);
  assert_non_null(strstr(ins_last_error(ctx), "block 7"));
  ins_context_destroy(&ctx);
}

/* Inverted (mirrored node order) and zero-volume (collapsed) hexes are
 * counted as a warning and drawn as given: the box surface is unchanged. */
static void inverted_and_zero_volume_hexes(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 3, 2, 2, 3, 2, 2, 0u);
  /* Hex 0 mirrored: swap bottom and top quads (negative Jacobian). */
  for (int j = 0; j < 4; j++) {
    int64_t t = b.conn[j];
    b.conn[j] = b.conn[4 + j];
    b.conn[4 + j] = t;
  }
  int blk;
  ins_context ctx = ctx_box(&b, "", &blk);
  /* A zero-volume hex added as a second block: all eight nodes of one face. */
  int64_t flat[8];
  for (int j = 0; j < 4; j++) flat[j] = flat[4 + j] = b.conn[8 * 5 + j];
  int blk2;
  assert_int_equal(ins_mesh_add_block(ctx, 2, INS_HEX8, 1, INS_INT64, flat, 0, &blk2), INS_OK);
  ins_status st = ins_execute(ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("%s", ins_last_error(ctx));
  assert_int_equal(ctx->n_inverted, 2);
  hm_figs f = hm_figures(&hm_extract(ctx, "skin")->pd, MPI_COMM_SELF);
  assert_true(fabs(f.area - 2 * (3 * 2 + 2 * 2 + 2 * 3)) < 1e-12); /* faces drawn as given */
  ins_context_destroy(&ctx);
  tu_box_free(&b);
}

/* A duplicated element (the same hex twice) is reported (faces shared by
 * more than two hexes: a warning) and the run goes on; the outer surface is
 * intact and the third copy of each face stays a boundary face (seva.c pairs
 * the two smallest slots), so the duplicate shows in the picture too. */
static void duplicate_elements(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 3, 3, 3, 1, 1, 1, 9u);
  int64_t *conn = malloc((size_t)(8 * (b.n_hex + 1)) * sizeof *conn);
  memcpy(conn, b.conn, (size_t)(8 * b.n_hex) * sizeof *conn);
  /* the centre hex (all faces interior) once more */
  int64_t centre = -1;
  for (int64_t e = 0; e < b.n_hex; e++)
    if (b.egid[e] == 14) centre = e;
  memcpy(conn + 8 * b.n_hex, b.conn + 8 * centre, 8 * sizeof *conn);
  ins_context ctx;
  ins_options o = {0};
  char cfg[512];
  snprintf(cfg, sizeof cfg, "output: {dir: %s/dup}\nextracts: {skin: {type: surface}}\n", root);
  o.config_text = cfg;
  assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &ctx), INS_OK);
  int blk;
  assert_int_equal(ins_mesh_set_coords(ctx, b.n_nodes, INS_FLOAT64, b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, b.n_hex + 1, INS_INT64, conn, 0, &blk), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  assert_int_equal(ctx->seva.n_dup_faces, 6);
  assert_int_equal(polys(ctx), 6 * 9 + 6); /* outer surface + the duplicate's 6 faces */
  ins_context_destroy(&ctx);
  free(conn);
  tu_box_free(&b);
}

/* NaN and +-Inf coordinates (double and float) are rejected at the commit
 * with the node named; fixing them lets the next step commit. */
static void nonfinite_coordinates(void **state) {
  (void)state;
  const double bad[] = {NAN, INFINITY, -INFINITY};
  for (int k = 0; k < 3; k++)
    for (int flt = 0; flt < 2; flt++) {
      tu_box b;
      tu_box_make(&b, 2, 2, 2, 1, 1, 1, 3u);
      float *xf = malloc((size_t)(3 * b.n_nodes) * sizeof *xf);
      for (int64_t i = 0; i < 3 * b.n_nodes; i++) xf[i] = (float)b.xyz[i];
      b.xyz[3 * 7 + 2] = bad[k];
      xf[3 * 7 + 2] = (float)bad[k];
      ins_context ctx;
      ins_options o = {0};
      assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &ctx), INS_OK);
      int blk;
      assert_int_equal(ins_mesh_set_coords(ctx, b.n_nodes, flt ? INS_FLOAT32 : INS_FLOAT64,
                                           flt ? (void *)xf : (void *)b.xyz),
                       INS_OK);
      assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, b.n_hex, INS_INT64, b.conn, 0, &blk), INS_OK);
      assert_int_equal(ins_execute(ctx, 0, 0.0), INS_ERR_MESH);
      assert_non_null(strstr(ins_last_error(ctx), "non-finite"));
      b.xyz[3 * 7 + 2] = 0.5;
      xf[3 * 7 + 2] = 0.5f;
      assert_int_equal(ins_execute(ctx, 1, 0.0), INS_OK);
      ins_context_destroy(&ctx);
      free(xf);
      tu_box_free(&b);
    }
}

#ifdef INS_HAVE_OSMESA
/* Pixels of one colour (within tol) in an RGBA image. */
static int64_t count_color(const uint8_t *px, int64_t n, const uint8_t rgb[3], int tol) {
  int64_t c = 0;
  for (int64_t i = 0; i < n; i++)
    if (abs(px[4 * i] - rgb[0]) <= tol && abs(px[4 * i + 1] - rgb[1]) <= tol &&
        abs(px[4 * i + 2] - rgb[2]) <= tol)
      c++;
  return c;
}
#endif

/* A field with NaN, +Inf and -Inf at some nodes: the step works, the colour
 * range comes from the finite values only (so the frame shows the whole
 * colour map, not one end of it), and the bad nodes are drawn in the NaN
 * colour (magenta by default).  A field that is NaN everywhere still gives a
 * picture (all NaN colour), not a blank one. */
static void nonfinite_fields(void **state) {
  (void)state;
#ifndef INS_HAVE_OSMESA
  skip();
#else
  tu_box b;
  tu_box_make(&b, 4, 4, 4, 1, 1, 1, 0u);
  double *p = malloc((size_t)b.n_nodes * sizeof *p);
  for (int64_t i = 0; i < b.n_nodes; i++) p[i] = b.xyz[3 * i] + b.xyz[3 * i + 1];
  int nbad = 0;
  for (int64_t i = 0; i < b.n_nodes; i++) { /* a few nodes on the x = 0 face, seen by the camera */
    if (b.xyz[3 * i] != 0.0 || b.xyz[3 * i + 1] < 0.2 || b.xyz[3 * i + 1] > 0.8) continue;
    p[i] = nbad % 3 == 0 ? NAN : nbad % 3 == 1 ? INFINITY : -INFINITY;
    nbad++;
  }
  assert_true(nbad >= 6);
  char extra[512];
  snprintf(extra, sizeof extra,
           "scenes:\n"
           "  v:\n"
           "    extracts: [skin]\n"
           "    color_by: {field: p, range: per_step, colormap: grayscale, colorbar: false}\n"
           "    camera: {direction: [-1, -0.3, 0.2]}\n"
           "    image: {width: 96, height: 96}\n"
           "    annotation: false\n"
           "    recorder: {type: png, path: 'f_%%03d.png'}\n");
  char cfg[2048];
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s/nan, threads: 1}\nextracts:\n  skin: {type: surface, fields: [p]}\n%s",
           root, extra);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx;
  ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(ctx));
  int blk;
  assert_int_equal(ins_mesh_set_coords(ctx, b.n_nodes, INS_FLOAT64, b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, b.n_hex, INS_INT64, b.conn, 0, &blk), INS_OK);
  assert_int_equal(ins_field_nodal(ctx, "p", INS_SCALAR, INS_FLOAT64, p), INS_OK);
  st = ins_execute(ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("step: %s", ins_last_error(ctx));
  /* Reported: each bad node is a surface point once, or twice where it lies
   * on a box edge (split at the sharp corner). */
  int64_t frames = -1, nf = ins_scenes_nonfinite(ctx, 0, &frames);
  if (nf < nbad || nf > 2 * nbad) fail_msg("%lld non-finite values reported for %d bad nodes", (long long)nf, nbad);
  assert_int_equal(frames, 1);
  for (int64_t i = 0; i < b.n_nodes; i++) p[i] = NAN;
  st = ins_execute(ctx, 1, 0.1);
  if (st != INS_OK) fail_msg("step: %s", ins_last_error(ctx));
  assert_true(ins_scenes_nonfinite(ctx, 0, &frames) > nbad);
  assert_int_equal(frames, 2);
  char path[600];
  uint8_t *img = NULL;
  int w = 0, h = 0;
  static const uint8_t magenta[3] = {255, 0, 255};
  snprintf(path, sizeof path, "%s/nan/f_000.png", root);
  assert_int_equal(ru_png_read(path, &img, &w, &h), 0);
  int64_t n = (int64_t)w * h, nan_px = count_color(img, n, magenta, 40);
  /* With a gray map, a range spoiled by +-Inf would make every finite pixel
   * one end of the ramp; the finite range spreads them: count distinct
   * gray levels on the object. */
  int levels[256] = {0}, distinct = 0;
  for (int64_t i = 0; i < n; i++)
    if (img[4 * i] == img[4 * i + 1] && img[4 * i + 1] == img[4 * i + 2]) levels[img[4 * i]]++;
  for (int l = 0; l < 256; l++) distinct += levels[l] > 3;
  free(img);
  if (nan_px < 20) fail_msg("only %lld pixels in the NaN colour", (long long)nan_px);
  if (distinct < 20) fail_msg("only %d gray levels: the colour range is spoiled", distinct);
  snprintf(path, sizeof path, "%s/nan/f_001.png", root);
  assert_int_equal(ru_png_read(path, &img, &w, &h), 0);
  int64_t all_nan = count_color(img, n, magenta, 60);
  free(img);
  if (all_nan < n / 10) fail_msg("an all-NaN field drew %lld NaN-colour pixels", (long long)all_nan);
  ins_context_destroy(&ctx);
  free(p);
  tu_box_free(&b);
#endif
}

/* Every kind of config mistake is an INS_ERR_CONFIG at creation naming the
 * place (line:col) and the key path or the problem. */
static void config_mistakes(void **state) {
  (void)state;
  static const struct {
    const char *text, *needle;
  } cases[] = {
      {"output:\n  dir: out\n every: 3\n", "2:"},                          /* indentation */
      {"output: {dir: out\n", "1:"},                                      /* unclosed flow map */
      {"output: {dir: a, dir: b}\n", "duplicate key"},                     /* duplicate key */
      {"outptu: {dir: a}\n", "outptu"},                                    /* unknown top key */
      {"output: {evry: 3}\n", "output.evry"},                               /* unknown key */
      {"output: {every: three}\n", "output.every"},                         /* wrong type */
      {"output: {every: 0}\n", "output.every"},                             /* out of range */
      {"output: {every: 1e400}\n", "output.every"},                         /* overflow */
      {"output: {compress: maybe}\n", "output.compress"},                   /* bad bool */
      {"output: [a, b]\n", "output"},                                       /* map expected */
      {"- a\n- b\n", "1:1"},                                                /* root not a map */
      {"extracts: {s: {type: surfce}}\n", "surfce"},                        /* unknown type */
      {"extracts: {s: {fields: [p]}}\n", "type"},                           /* missing type */
      {"extracts: {s: {type: surface, feature_angle: 270}}\n", "feature_angle"},
      {"extracts: {s: {type: surface, feature_angl: 30}}\n", "feature_angl"}, /* typo */
      {"extracts: {i: {type: isosurface, field: p}}\n", "values"},          /* missing key */
      {"extracts: {i: {type: isosurface, field: p, values: [.nan]}}\n", "values"},
      {"extracts: {c: {type: cutplane, point: [0, 0], normal: [0, 0, 1]}}\n", "point"},
      {"extracts: {c: {type: cutplane, point: [0, 0, 0], normal: [0, 0, 0]}}\n", "normal"},
      {"extracts: {t: {type: threshold, field: p, range: [2, 1]}}\n", "range"},
      {"extracts: {\"a b\": {type: surface}}\n", "a b"},                   /* bad name */
      {"extracts: {s: {type: surface}}\nscenes: {v: {extracts: [nope]}}\n", "nope"},
      {"extracts: {s: {type: surface}}\nscenes: {v: {extracts: [s], representation: blobs}}\n",
       "representation"},
      /* an unknown recorder type is a config error at the first ins_execute
       * (a solver may register it after creating the context; test_scene.c) */
      {"extracts: {s: {type: surface}}\nscenes: {v: {extracts: [s], recorder: {fps: 5}}}\n",
       "needs a 'type'"},
      {"extracts: {s: {type: surface}}\nscenes: {v: {extracts: [s], image: {width: 5}}}\n",
       "width"},
      {"extracts: {s: {type: surface}}\nscenes: {v: {extracts: [s], color_by: {field: p, "
       "colormap: jet}}}\n",
       "colormap"},
      {"extracts: {s: {type: surface, every: -1}}\n", "every"},
      {"extracts: {p: {type: probes, fields: [p], points: [[1, 2]]}}\n", "[x, y, z]"},
      {"output: {dir: \"\"}\n", "output.dir"},
      {"\t output: {}\n", "1:"},                                              /* tab */
      {"output: &a {dir: x}\nextracts: *a\n", "anchors"},                   /* anchors */
      {"output: {dir: x}\n...\n---\noutput: {dir: y}\n", ""},               /* two documents */
      {"\x01\x02\xff\xfe garbage", ""},                                     /* binary */
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    ins_options o = {0};
    o.config_text = cases[i].text;
    ins_context ctx = NULL;
    ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &ctx);
    if (st != INS_ERR_CONFIG)
      fail_msg("case %zu (%s): %s '%s'", i, cases[i].text, ins_status_string(st),
               ctx ? ins_last_error(ctx) : "");
    const char *msg = ins_last_error(ctx);
    if (!strstr(msg, cases[i].needle) || !strstr(msg, "<config>:"))
      fail_msg("case %zu: message '%s' lacks '%s' or the position", i, msg, cases[i].needle);
    ins_context_destroy(&ctx);
  }
  /* One file with many mistakes: the first one is reported, with its line. */
  ins_options o = {0};
  o.config_text = "output: {dir: out, every: 0}\n"
                  "extracts:\n"
                  "  skin: {type: surfce, feature_angle: 400}\n"
                  "  iso: {type: isosurface}\n"
                  "scenes: {v: {extracts: [nothing]}}\n"
                  "bogus: 1\n";
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &ctx), INS_ERR_CONFIG);
  assert_non_null(strstr(ins_last_error(ctx), "<config>:1:"));
  ins_context_destroy(&ctx);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  struct stat sb;
  const char *base = stat("/dev/shm", &sb) == 0 && S_ISDIR(sb.st_mode) && access("/dev/shm", W_OK) == 0
                         ? "/dev/shm/"
                         : "";
  snprintf(root, sizeof root, "%stest_badinput_out_%ld", base, (long)getpid());
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(bad_connectivity),
      cmocka_unit_test(inverted_and_zero_volume_hexes),
      cmocka_unit_test(duplicate_elements),
      cmocka_unit_test(nonfinite_coordinates),
      cmocka_unit_test(nonfinite_fields),
      cmocka_unit_test(config_mistakes),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  if (rc == 0) hm_rmtree(root);
  MPI_Finalize();
  return rc;
}
