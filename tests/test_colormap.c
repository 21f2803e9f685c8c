/* Tests of insitu/colormap.c: Eq. 16 normalisation, map end points, the
 * threshold cutoff, NaN colour and the zero-emphasis band. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <math.h>
#include <stdlib.h>

#include "render.h"

static void test_phi(void **state) {
  (void)state;
  assert_true(ins_cmap_phi(5, 0, 10) == 0.5);
  assert_true(ins_cmap_phi(0, 0, 10) == 0.0);
  assert_true(ins_cmap_phi(10, 0, 10) == 1.0);
  assert_true(ins_cmap_phi(-3, -4, 0) == 0.25);
  assert_true(ins_cmap_phi(20, 0, 10) == 1.0); /* clamped */
  assert_true(ins_cmap_phi(-1, 0, 10) == 0.0);
  assert_true(ins_cmap_phi(3, 2, 2) == 0.5);   /* degenerate range */
}

static void rgb8(int cmap, double phi, double zp, int out[3]) {
  float c[3];
  ins_cmap_eval(cmap, phi, zp, c);
  for (int i = 0; i < 3; i++) out[i] = (int)lrintf(c[i] * 255);
}

static void test_endpoints(void **state) {
  (void)state;
  int c[3];
  rgb8(INS_CMAP_VIRIDIS, 0, 0.5, c);
  assert_int_equal(c[0], 68), assert_int_equal(c[1], 1), assert_int_equal(c[2], 84);
  rgb8(INS_CMAP_VIRIDIS, 1, 0.5, c);
  assert_int_equal(c[0], 253), assert_int_equal(c[1], 231), assert_int_equal(c[2], 37);
  rgb8(INS_CMAP_COOL_WARM, 0.5, 0.5, c); /* diverging: neutral grey in the middle */
  assert_int_equal(c[0], 221), assert_int_equal(c[1], 221), assert_int_equal(c[2], 221);
  rgb8(INS_CMAP_COOL_WARM, 0, 0.5, c);
  assert_true(c[2] > c[0]); /* blue end */
  rgb8(INS_CMAP_COOL_WARM, 1, 0.5, c);
  assert_true(c[0] > c[2]); /* red end */
  rgb8(INS_CMAP_GRAY, 0.5, 0.5, c);
  assert_true(abs(c[0] - 128) <= 1 && c[0] == c[1] && c[1] == c[2]);
  /* viridis luminance grows monotonically (perceptual ordering) */
  double last = -1;
  for (int i = 0; i <= 64; i++) {
    float f[3];
    ins_cmap_eval(INS_CMAP_VIRIDIS, i / 64.0, 0.5, f);
    double y = 0.2126 * f[0] + 0.7152 * f[1] + 0.0722 * f[2];
    assert_true(y > last);
    last = y;
  }
  /* names */
  assert_string_equal(ins_cmap_names[INS_CMAP_ZERO_EMPHASIS], "zero_emphasis");
  assert_null(ins_cmap_names[INS_CMAP_COUNT]);
}

static void test_colorby(void **state) {
  (void)state;
  ins_colorby cb = {.cmap = INS_CMAP_VIRIDIS, .lo = 0, .hi = 1, .has_cutoff = true,
                    .cutoff = 0.1, .neutral = {0.5f, 0.5f, 0.5f}, .nan_rgb = {1, 0, 1}};
  uint8_t c[4];
  ins_colorby_map(&cb, NAN, c);
  assert_int_equal(c[0], 255), assert_int_equal(c[1], 0), assert_int_equal(c[2], 255);
  assert_int_equal(c[3], 255);
  ins_colorby_map(&cb, 0.05, c); /* below the cutoff: neutral, not the map */
  assert_int_equal(c[0], 128), assert_int_equal(c[1], 128), assert_int_equal(c[2], 128);
  ins_colorby_map(&cb, 0.1, c); /* at the cutoff: mapped */
  int v[3];
  rgb8(INS_CMAP_VIRIDIS, 0.1, 0.5, v);
  assert_int_equal(c[0], v[0]), assert_int_equal(c[1], v[1]), assert_int_equal(c[2], v[2]);
  ins_colorby_map(&cb, 7.0, c); /* above the range: the top colour */
  assert_int_equal(c[0], 253), assert_int_equal(c[1], 231), assert_int_equal(c[2], 37);
}

static void test_zero_emphasis(void **state) {
  (void)state;
  /* range [-1, 3]: zero sits at phi = 0.25 and is drawn dark */
  ins_colorby cb = {.cmap = INS_CMAP_ZERO_EMPHASIS, .lo = -1, .hi = 3};
  uint8_t z[4], neg[4], pos[4];
  ins_colorby_map(&cb, 0.0, z);
  ins_colorby_map(&cb, -0.5, neg);
  ins_colorby_map(&cb, 1.0, pos);
  assert_true(z[0] < 30 && z[1] < 30 && z[2] < 30);
  assert_true(neg[2] > neg[0]); /* negative side blue */
  assert_true(pos[0] > pos[2]); /* positive side orange/red */
  ins_colorby_map(&cb, 0.2, pos); /* just outside the band: not dark */
  assert_true(pos[0] > 100);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_phi),
      cmocka_unit_test(test_endpoints),
      cmocka_unit_test(test_colorby),
      cmocka_unit_test(test_zero_emphasis),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
