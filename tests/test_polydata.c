/* Tests of insitu/polydata.c: points, cells, arrays, reset keeping memory,
 * polygon area. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include <math.h>

#include "alloc.h"
#include "polydata.h"

/*  3 ---- 2
 *  |      |     unit square, points 0..3 counter-clockwise
 *  0 ---- 1 */
static void unit_square_points(ins_polydata *pd) {
  static const double p[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  ins_err e = {0};
  for (int i = 0; i < 4; i++) {
    int64_t id = -1;
    assert_int_equal(ins_pd_add_point(&e, pd, p[i], &id), INS_OK);
    assert_int_equal(id, i);
  }
}

static void test_cells(void **state) {
  (void)state;
  ins_polydata pd = {0};
  ins_err e = {0};
  unit_square_points(&pd);
  assert_int_equal(pd.npts, 4);
  assert_true(pd.pts[3 * 2 + 0] == 1.0 && pd.pts[3 * 2 + 1] == 1.0);
  assert_int_equal(ins_pd_add_vert(&e, &pd, 3), INS_OK);
  const int64_t line[3] = {0, 1, 2}, quad[4] = {0, 1, 2, 3}, tri[3] = {0, 2, 3};
  assert_int_equal(ins_pd_add_line(&e, &pd, line, 3), INS_OK);
  assert_int_equal(ins_pd_add_line(&e, &pd, line, 2), INS_OK);
  assert_int_equal(ins_pd_add_poly(&e, &pd, quad, 4), INS_OK);
  assert_int_equal(ins_pd_add_poly(&e, &pd, tri, 3), INS_OK);
  assert_int_equal(pd.nverts, 1);
  assert_int_equal(pd.vert_conn[0], 3);
  assert_int_equal(pd.nlines, 2);
  assert_int_equal(pd.line_off[0], 0);
  assert_int_equal(pd.line_off[1], 3);
  assert_int_equal(pd.line_off[2], 5);
  assert_int_equal(pd.line_conn[4], 1);
  assert_int_equal(pd.npolys, 2);
  assert_int_equal(pd.poly_off[2], 7);
  assert_int_equal(pd.poly_conn[5], 2);
  assert_int_equal(ins_pd_ncells(&pd), 5);

  /* Bad cells are refused and change nothing. */
  const int64_t bad[3] = {0, 1, 4};
  assert_int_equal(ins_pd_add_poly(&e, &pd, bad, 3), INS_ERR_INTERNAL);
  assert_non_null(strstr(e.msg, "point 4 of 4"));
  assert_int_equal(ins_pd_add_poly(&e, &pd, quad, 2), INS_ERR_INTERNAL);
  assert_int_equal(ins_pd_add_line(&e, &pd, quad, 1), INS_ERR_INTERNAL);
  assert_int_equal(ins_pd_add_vert(&e, &pd, -1), INS_ERR_INTERNAL);
  assert_int_equal(ins_pd_ncells(&pd), 5);
  assert_int_equal(pd.poly_off[2], 7);
  ins_pd_free(&pd);
  assert_null(pd.pts);
  assert_int_equal(pd.npts, 0);
}

static void test_arrays(void **state) {
  (void)state;
  ins_polydata pd = {0};
  ins_err e = {0};
  unit_square_points(&pd);
  void *d = NULL;
  assert_int_equal(ins_pd_point_array(&e, &pd, "Normals", 3, INS_FLOAT32, 4, &d), INS_OK);
  float *nrm = d;
  for (int i = 0; i < 12; i++) nrm[i] = (float)i;
  assert_int_equal(ins_pd_cell_array(&e, &pd, "material", 1, INS_INT32, 1, &d), INS_OK);
  ((int32_t *)d)[0] = 7;
  assert_int_equal(pd.npa, 1);
  assert_int_equal(pd.nca, 1);
  ins_array *a = ins_pd_find_point_array(&pd, "Normals");
  assert_non_null(a);
  assert_int_equal(a->ncomp, 3);
  assert_int_equal(a->type, INS_FLOAT32);
  assert_int_equal(a->n, 4);
  assert_true(((float *)a->data)[11] == 11.0f);
  assert_null(ins_pd_find_point_array(&pd, "material"));
  assert_non_null(ins_pd_find_cell_array(&pd, "material"));

  /* Found again by name: same slot, resized, other type. */
  assert_int_equal(ins_pd_point_array(&e, &pd, "Normals", 3, INS_FLOAT64, 100, &d), INS_OK);
  assert_int_equal(pd.npa, 1);
  a = ins_pd_find_point_array(&pd, "Normals");
  assert_ptr_equal(a->data, d);
  assert_int_equal(a->n, 100);
  assert_int_equal(a->type, INS_FLOAT64);
  assert_true(a->cap >= 100 * 3 * 8);
  for (int i = 0; i < 300; i++) ((double *)d)[i] = i;

  /* Limits: 32 arrays, names shorter than INS_NAME_MAX, sane shapes. */
  for (int i = 1; i < 32; i++) {
    char name[16];
    snprintf(name, sizeof name, "f%d", i);
    assert_int_equal(ins_pd_cell_array(&e, &pd, name, 1, INS_FLOAT32, 1, NULL), INS_OK);
  }
  assert_int_equal(pd.nca, 32);
  assert_int_equal(ins_pd_cell_array(&e, &pd, "one_more", 1, INS_FLOAT32, 1, NULL),
                   INS_ERR_INTERNAL);
  char longname[INS_NAME_MAX + 1];
  memset(longname, 'x', INS_NAME_MAX);
  longname[INS_NAME_MAX] = '\0';
  assert_int_equal(ins_pd_point_array(&e, &pd, longname, 1, INS_FLOAT32, 1, NULL), INS_ERR_ARG);
  assert_int_equal(ins_pd_point_array(&e, &pd, "neg", 1, INS_FLOAT32, -1, NULL), INS_ERR_ARG);
  assert_int_equal(ins_pd_point_array(&e, &pd, "zero", 0, INS_FLOAT32, 1, NULL), INS_ERR_ARG);
  assert_int_equal(pd.npa, 1);
  ins_pd_free(&pd);
}

/* Reset forgets counts and declarations but keeps every buffer, so the same
 * step repeated allocates nothing. */
static void test_reset_keeps_capacity(void **state) {
  (void)state;
  ins_polydata pd = {0};
  ins_err e = {0};
  int64_t live0 = ins__alloc_live_bytes();
  void *d = NULL;
  double *pts = NULL;
  void *arr = NULL;
  int64_t caps[4] = {0}, live = 0;
  for (int rep = 0; rep < 3; rep++) {
    ins_pd_reset(&pd);
    assert_int_equal(pd.npts + ins_pd_ncells(&pd) + pd.npa + pd.nca, 0);
    for (int k = 0; k < 50; k++) {
      int64_t q[4];
      for (int i = 0; i < 4; i++) {
        const double p[3] = {k, i, 0};
        assert_int_equal(ins_pd_add_point(&e, &pd, p, &q[i]), INS_OK);
      }
      assert_int_equal(ins_pd_add_poly(&e, &pd, q, 4), INS_OK);
      assert_int_equal(ins_pd_add_line(&e, &pd, q, 2), INS_OK);
      assert_int_equal(ins_pd_add_vert(&e, &pd, q[0]), INS_OK);
    }
    assert_int_equal(ins_pd_point_array(&e, &pd, "Normals", 3, INS_FLOAT32, pd.npts, &d), INS_OK);
    assert_int_equal(ins_pd_cell_array(&e, &pd, "element_id", 1, INS_INT64, 150, &d), INS_OK);
    assert_int_equal(pd.npts, 200);
    assert_int_equal(ins_pd_ncells(&pd), 150);
    if (rep == 0) {
      pts = pd.pts;
      arr = pd.pa[0].data;
      caps[0] = pd.pts_cap;
      caps[1] = pd.poly_conn_cap;
      caps[2] = pd.line_off_cap;
      caps[3] = pd.vert_cap;
      live = ins__alloc_live_bytes();
    } else {
      assert_ptr_equal(pd.pts, pts);
      assert_ptr_equal(pd.pa[0].data, arr);
      assert_int_equal(pd.pts_cap, caps[0]);
      assert_int_equal(pd.poly_conn_cap, caps[1]);
      assert_int_equal(pd.line_off_cap, caps[2]);
      assert_int_equal(pd.vert_cap, caps[3]);
      assert_int_equal(ins__alloc_live_bytes(), live);
    }
  }
  assert_int_equal(ins_pd_reserve_points(&e, &pd, 1000), INS_OK);
  assert_true(pd.pts_cap >= 3000);
  ins_pd_free(&pd);
  assert_int_equal(ins__alloc_live_bytes(), live0);
}

static void test_area(void **state) {
  (void)state;
  ins_polydata pd = {0};
  ins_err e = {0};
  unit_square_points(&pd);
  assert_true(ins_pd_area(&pd) == 0.0);
  const int64_t quad[4] = {0, 1, 2, 3};
  assert_int_equal(ins_pd_add_poly(&e, &pd, quad, 4), INS_OK);
  assert_true(fabs(ins_pd_area(&pd) - 1.0) < 1e-15);
  /* Lines and verts have no area. */
  assert_int_equal(ins_pd_add_line(&e, &pd, quad, 4), INS_OK);
  assert_int_equal(ins_pd_add_vert(&e, &pd, 1), INS_OK);
  assert_true(fabs(ins_pd_area(&pd) - 1.0) < 1e-15);

  /* The same square as two triangles. */
  ins_pd_reset(&pd);
  unit_square_points(&pd);
  const int64_t t0[3] = {0, 1, 2}, t1[3] = {0, 2, 3};
  assert_int_equal(ins_pd_add_poly(&e, &pd, t0, 3), INS_OK);
  assert_int_equal(ins_pd_add_poly(&e, &pd, t1, 3), INS_OK);
  assert_true(fabs(ins_pd_area(&pd) - 1.0) < 1e-15);

  /* A 2 x 3 rectangle standing in the x-z plane, clockwise: area 6. */
  ins_pd_reset(&pd);
  static const double r[4][3] = {{0, 5, 0}, {0, 5, 3}, {2, 5, 3}, {2, 5, 0}};
  for (int i = 0; i < 4; i++) assert_int_equal(ins_pd_add_point(&e, &pd, r[i], NULL), INS_OK);
  assert_int_equal(ins_pd_add_poly(&e, &pd, quad, 4), INS_OK);
  assert_true(fabs(ins_pd_area(&pd) - 6.0) < 1e-14);
  ins_pd_free(&pd);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_cells),
      cmocka_unit_test(test_arrays),
      cmocka_unit_test(test_reset_keeps_capacity),
      cmocka_unit_test(test_area),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
