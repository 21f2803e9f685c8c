/* `clip: {point, normal}` on every extract with geometry (extract.c): the
 * extract's result cut by the plane, keeping (x - point).normal >= 0.
 *
 * A 4 x 3 x 2 hex box over [0,4] x [0,3] x [0,2] (shuffled numbering), p = x:
 *  - the isosurface p = 1.5 is the rectangle x = 1.5, 3 x 2 = 6; clipped by
 *    y >= 1.3 it keeps 1.7 x 2 = 3.4;
 *  - a threshold of every element is the box's surface, 52; clipped by
 *    y >= 1.3 (not capped) it keeps the faces x = 0 and 4 (2 x 1.7 x 2), z = 0
 *    and 2 (2 x 4 x 1.7) and y = 3 (4 x 2): 28.4;
 *  - a cut plane z = 1 (4 x 3 = 12) clipped by x + y >= 3 (normal (1, 1, 0)
 *    through (1.5, 1.5, 0)) keeps the part above the diagonal: 12 - 4.5 = 7.5;
 *  - a vector grid of 8 x 6 points at x = 0.25 + 0.5 i, y = 0.25 + 0.5 j on
 *    z = 1 keeps the 8 x 3 points with y >= 1.3;
 * every kept point on the kept side.  The same extracts unclipped keep their
 * full areas (the clip changes nothing else). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <math.h>
#include <unistd.h>

#include "context.h"
#include "testutil.h"

static char out_dir[256];

static double area(const ins_polydata *pd) {
  double a = 0;
  for (int64_t q = 0; q < pd->npolys; q++) {
    const int64_t o = pd->poly_off[q], n = pd->poly_off[q + 1] - o;
    const double *x0 = pd->pts + 3 * pd->poly_conn[o];
    for (int64_t k = 1; k + 1 < n; k++) {
      const double *x1 = pd->pts + 3 * pd->poly_conn[o + k], *x2 = pd->pts + 3 * pd->poly_conn[o + k + 1];
      double u[3], v[3];
      for (int d = 0; d < 3; d++) u[d] = x1[d] - x0[d], v[d] = x2[d] - x0[d];
      a += 0.5 * sqrt(pow(u[1] * v[2] - u[2] * v[1], 2) + pow(u[2] * v[0] - u[0] * v[2], 2) +
                      pow(u[0] * v[1] - u[1] * v[0], 2));
    }
  }
  return a;
}

static ins_polydata *pd_of(ins_context c, const char *name) {
  for (int i = 0; i < c->n_extracts; i++)
    if (strcmp(c->extracts[i].name, name) == 0) return &c->extracts[i].pd;
  fail_msg("no extract %s", name);
  return NULL;
}

/* Every point used by a cell of pd on the kept side of (p, n). */
static void all_kept(const ins_polydata *pd, const double p[3], const double n[3]) {
  for (int64_t k = 0; k < pd->npts; k++) {
    const double *x = pd->pts + 3 * k;
    double s = (x[0] - p[0]) * n[0] + (x[1] - p[1]) * n[1] + (x[2] - p[2]) * n[2];
    assert_true(s >= -1e-12);
  }
}

static void test_clip_counts(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 4, 3, 2, 4.0, 3.0, 2.0, 17);
  double *p = malloc((size_t)b.n_nodes * sizeof *p), *u = malloc((size_t)(3 * b.n_nodes) * sizeof *u);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    p[i] = b.xyz[3 * i];
    u[3 * i] = 1, u[3 * i + 1] = 0.5, u[3 * i + 2] = 0;
  }
  char cfg[4096];
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, every: 1}\nextracts:\n"
           "  iso: {type: isosurface, field: p, values: [1.5]}\n"
           "  iso_c: {type: isosurface, field: p, values: [1.5], clip: {point: [0, 1.3, 0], normal: [0, 1, 0]}}\n"
           "  thr: {type: threshold, field: p, range: [-1, 10]}\n"
           "  thr_c: {type: threshold, field: p, range: [-1, 10], clip: {point: [0, 1.3, 0], normal: [0, 2, 0]}}\n"
           "  cut: {type: cutplane, point: [0, 0, 1], normal: [0, 0, 1]}\n"
           "  cut_c: {type: cutplane, point: [0, 0, 1], normal: [0, 0, 1], clip: {point: [1.5, 1.5, 0], normal: [1, 1, 0]}}\n"
           "  vg_c: {type: vector_grid, vector: u, plane: {origin: [0.25, 0.25, 1], u: [3.5, 0, 0], v: [0, 2.5, 0]}, dims: [8, 6], clip: {point: [0, 1.3, 0], normal: [0, 1, 0]}}\n",
           out_dir);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context c = NULL;
  if (ins_context_create_ext(MPI_COMM_WORLD, &o, &c) != INS_OK)
    fail_msg("context: %s", ins_last_error(c));
  int blk;
  assert_int_equal(ins_mesh_set_coords(c, b.n_nodes, INS_FLOAT64, b.xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(c, INS_INT64, b.gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_HEX8, b.n_hex, INS_INT64, b.conn, 0, &blk), INS_OK);
  assert_int_equal(ins_field_nodal(c, "p", INS_SCALAR, INS_FLOAT64, p), INS_OK);
  assert_int_equal(ins_field_nodal(c, "u", INS_VECTOR, INS_FLOAT64, u), INS_OK);
  for (int s = 0; s < 2; s++) /* twice: the clip builds on the extract's own last result */
    if (ins_execute(c, s, 0.1 * s) != INS_OK) fail_msg("execute: %s", ins_last_error(c));
  const double py[3] = {0, 1.3, 0}, ny[3] = {0, 1, 0}, pd_[3] = {1.5, 1.5, 0}, nd[3] = {1, 1, 0};
  assert_true(fabs(area(pd_of(c, "iso")) - 6.0) < 1e-12);
  assert_true(fabs(area(pd_of(c, "iso_c")) - 3.4) < 1e-12);
  all_kept(pd_of(c, "iso_c"), py, ny);
  assert_true(fabs(area(pd_of(c, "thr")) - 52.0) < 1e-12);
  assert_true(fabs(area(pd_of(c, "thr_c")) - 28.4) < 1e-12);
  all_kept(pd_of(c, "thr_c"), py, ny);
  assert_true(fabs(area(pd_of(c, "cut")) - 12.0) < 1e-12);
  assert_true(fabs(area(pd_of(c, "cut_c")) - 7.5) < 1e-12);
  all_kept(pd_of(c, "cut_c"), pd_, nd);
  ins_polydata *vg = pd_of(c, "vg_c");
  assert_int_equal(vg->nverts, 8 * 3);
  for (int64_t k = 0; k < vg->nverts; k++) assert_true(vg->pts[3 * vg->vert_conn[k] + 1] > 1.3);
  assert_true(vg->hide_verts);
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  /* probes have nothing to clip; a clip that is not a map */
  const char *bad[] = {"  pr: {type: probes, fields: [p], points: [[1, 1, 1]], clip: {point: [0, 0, 0], normal: [1, 0, 0]}}\n",
                       "  iso: {type: isosurface, field: p, values: [1], clip: 3}\n"};
  for (int i = 0; i < 2; i++) {
    snprintf(cfg, sizeof cfg, "output: {dir: %s}\nextracts:\n%s", out_dir, bad[i]);
    o.config_text = cfg;
    assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &c), INS_ERR_CONFIG);
    assert_non_null(strstr(ins_last_error(c), "clip"));
    assert_int_equal(ins_context_destroy(&c), INS_OK);
  }
  free(p);
  free(u);
  tu_box_free(&b);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_clip_%d", (int)getpid());
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_clip_counts)};
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
  if (system(cmd) != 0) r++;
  MPI_Finalize();
  return r;
}
