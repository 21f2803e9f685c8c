/* Tests of insitu/composite.c: the depth-compositing kernel (nearest wins,
 * ties to the lower rank), and binary-swap compositing at 1, 2 and 4 ranks:
 * the faces of three overlapping boxes are dealt out to the ranks (the last
 * rank gets none when there are several), each rank renders its own, and the
 * composited frame on rank 0 must match rank 0's render of all faces; and
 * synthetic frames composited byte for byte as the nearest of all ranks. */
#include "render.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "render_util.h"

static int rank, size;

static void test_span(void **state) {
  (void)state;
  uint8_t d[3 * 4] = {1, 1, 1, 255, 2, 2, 2, 255, 3, 3, 3, 255};
  float dz[3] = {0.5f, 0.5f, 1.0f};
  const uint8_t s[3 * 4] = {9, 9, 9, 255, 8, 8, 8, 255, 7, 7, 7, 255};
  const float sz[3] = {0.4f, 0.5f, 1.0f};
  ins_composite_span(d, dz, s, sz, 3, false);
  assert_int_equal(d[0], 9); /* nearer */
  assert_int_equal(d[4], 2); /* tie: dst (lower rank) keeps it */
  assert_int_equal(d[8], 3); /* both background */
  assert_true(dz[0] == 0.4f);
  uint8_t d2[4] = {2, 2, 2, 255};
  float dz2[1] = {0.5f};
  ins_composite_span(d2, dz2, s + 4, sz + 1, 1, true);
  assert_int_equal(d2[0], 8); /* tie: src from lower ranks wins */
}

static const double box_lo[3][3] = {{-1, -1, -1}, {-0.3, -0.5, -0.2}, {0.2, -1.2, -0.8}};
static const double box_hi[3][3] = {{0.4, 0.5, 0.3}, {1, 1, 1}, {1.1, -0.6, 0.9}};

/* The faces g (0..17) with keep(g) of the three boxes. */
static void build(ins_polydata *pd, int part, int nparts) {
  for (int g = 0; g < 18; g++)
    if (nparts == 0 || g % nparts == part)
      ru_box(pd, box_lo[g / 6], box_hi[g / 6], 1, 2, 1u << (g % 6));
}

static void render(ins_renderer *r, ins_polydata *pd, ins_image *img, int w, int h) {
  ins_err e;
  uint8_t *rgba = malloc((size_t)(pd->npts > 0 ? pd->npts : 1) * 4);
  if (pd->npts) ru_colors(pd, rgba, INS_CMAP_PLASMA);
  ins_drawable d = {.pd = pd, .point_rgba = rgba, .rep = INS_REP_SOLID_EDGES};
  ins_render_scene sc;
  ru_scene(&sc, w, h, &d, 1);
  assert_int_equal(ins_render(&e, r, &sc, img), INS_OK);
  free(rgba);
}

static void test_binary_swap(void **state) {
  (void)state;
  if (!ins_render_available()) skip();
  ins_err e;
  ins_renderer *r;
  assert_int_equal(ins_renderer_create(&e, &r), INS_OK);
  const int w = 161, h = 97; /* odd sizes: uneven halves in every stage */
  int nonempty = size > 1 ? size - 1 : 1;
  ins_polydata mine = {0};
  if (rank < nonempty) build(&mine, rank, nonempty);
  ins_image img = {0};
  render(r, &mine, &img, w, h);
  assert_int_equal(ins_composite(&e, MPI_COMM_WORLD, &img), INS_OK);
  if (rank == 0) {
    ins_polydata all = {0};
    build(&all, 0, 0);
    ins_image ref = {0};
    render(r, &all, &ref, w, h);
    int64_t n = (int64_t)w * h, bad = ru_diff(ref.rgba, img.rgba, n, 2), zbad = 0, drawn = 0;
    for (int64_t i = 0; i < n; i++) {
      zbad += ref.depth[i] != img.depth[i];
      drawn += ref.depth[i] < 1.0f;
    }
    assert_true(drawn > n / 5); /* the boxes fill a good part of the frame */
    /* edges drawn over faces from another rank may differ by a pixel or so */
    if (bad * 2000 > n || zbad * 2000 > n)
      fail_msg("%d ranks: %lld colour and %lld depth pixels of %lld differ from 1 rank", size,
               (long long)bad, (long long)zbad, (long long)n);
#ifdef INS_HAVE_PNG
    if (getenv("INS_KEEP_IMAGES")) {
      char p[64];
      snprintf(p, sizeof p, "composite_np%d.png", size);
      ru_png_write(p, &img);
    }
#endif
    ins_image_free(&ref);
    ins_pd_free(&all);
  }
  ins_image_free(&img);
  ins_pd_free(&mine);
  ins_renderer_destroy(&r);
}

/* Compositing moves only covered pixels (runs of them, short gaps inside): on
 * synthetic frames whose covered runs and gaps have every length from 1 to 60
 * (so gaps shorter and longer than the one that splits a run), depths on a
 * coarse grid (many ties between ranks), the last rank's frame empty and rank
 * 0's bottom rows fully covered, the result must be exactly the nearest pixel
 * of all ranks with ties to the lower rank, and the background colour at depth 1
 * where no rank drew, byte for byte. */
static uint32_t lcg(uint32_t *x) {
  *x = *x * 1664525u + 1013904223u;
  return *x >> 8;
}

static void synth(ins_image *img, int r, int nranks, const uint8_t bg[4]) {
  int64_t n = (int64_t)img->w * img->h;
  uint32_t x = 12345u + 977u * (uint32_t)r;
  int64_t i = 0;
  bool on = r % 2 == 0;
  while (i < n) {
    int64_t len = 1 + lcg(&x) % 60;
    for (int64_t k = i; k < i + len && k < n; k++) {
      bool cov = on && !(nranks > 1 && r == nranks - 1);
      if (r == 0 && k >= n - 3 * img->w) cov = true;
      if (cov) {
        img->depth[k] = (float)(1 + lcg(&x) % 7) / 8.0f;
        uint32_t c = lcg(&x);
        img->rgba[4 * k] = (uint8_t)c, img->rgba[4 * k + 1] = (uint8_t)(c >> 8);
        img->rgba[4 * k + 2] = (uint8_t)r, img->rgba[4 * k + 3] = 255;
      } else {
        img->depth[k] = 1.0f;
        memcpy(img->rgba + 4 * k, bg, 4);
      }
    }
    i += len;
    on = !on;
  }
}

static void test_runs_exact(void **state) {
  (void)state;
  ins_err e;
  const int w = 203, h = 67;
  const int64_t n = (int64_t)w * h;
  const uint8_t bg[4] = {26, 28, 33, 255};
  ins_image img = {0};
  assert_int_equal(ins_image_resize(&e, &img, w, h), INS_OK);
  int64_t bad = 0, covered = 0; /* checked after both frames (a failure on rank 0 alone
                                   must not leave the others in the second composite) */
  for (int frame = 0; frame < 2; frame++) { /* twice: the kept scratch */
    synth(&img, rank, size, bg);
    assert_int_equal(ins_composite(&e, MPI_COMM_WORLD, &img), INS_OK);
    if (rank != 0) continue;
    ins_image one = {0};
    assert_int_equal(ins_image_resize(&e, &one, w, h), INS_OK);
    covered = 0;
    uint8_t *want = malloc((size_t)n * 4);
    float *wz = malloc((size_t)n * sizeof(float));
    assert_true(want && wz);
    for (int64_t k = 0; k < n; k++) wz[k] = 1.0f, memcpy(want + 4 * k, bg, 4);
    for (int r = 0; r < size; r++) {
      synth(&one, r, size, bg);
      for (int64_t k = 0; k < n; k++)
        if (one.depth[k] < wz[k]) { /* strictly nearer: ties stay with the lower rank */
          wz[k] = one.depth[k];
          memcpy(want + 4 * k, one.rgba + 4 * k, 4);
        }
    }
    for (int64_t k = 0; k < n; k++) {
      bad += memcmp(want + 4 * k, img.rgba + 4 * k, 4) != 0 || wz[k] != img.depth[k];
      covered += wz[k] < 1.0f;
    }
    free(want);
    free(wz);
    ins_image_free(&one);
  }
  ins_image_free(&img);
  if (rank != 0) return;
  assert_true(covered > n / 4 && covered < n);
  if (bad) fail_msg("%d ranks: %lld of %lld pixels differ", size, (long long)bad, (long long)n);
}

/* Ranks passing images of different sizes get an error, not a hang. */
static void test_size_mismatch(void **state) {
  (void)state;
  if (size == 1) skip();
  ins_err e;
  ins_image img = {0};
  assert_int_equal(ins_image_resize(&e, &img, 10 + rank, 10), INS_OK);
  float bg[4] = {0, 0, 0, 1};
  ins_image_clear(&img, bg);
  assert_int_equal(ins_composite(&e, MPI_COMM_WORLD, &img), INS_ERR_INTERNAL);
  assert_non_null(strstr(e.msg, "image size"));
  ins_image_free(&img);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_span),
      cmocka_unit_test(test_binary_swap),
      cmocka_unit_test(test_runs_exact),
      cmocka_unit_test(test_size_mismatch),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  int any = 0;
  MPI_Allreduce(&rc, &any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return any;
}
