/* The wall shear stress on a reference surface (`reference` extract,
 * `wall_shear: {velocity, viscosity}`): a Couette flow u = (U y / h, 0, 0)
 * between the walls y = 0 and y = h of a 4 x 3 x 2 hex box (h = 3, numbering
 * shuffled) has tau = mu U / h on both walls, in +x on the lower wall (the
 * fluid drags it along) and -x on the upper one.  The gradient of a linear
 * field is exact in every hex, so the only error is the float32 of the cell
 * array: a relative 1e-6 bounds it (float32 keeps 6e-8). */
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

#define UW 2.0
#define HH 3.0
#define MU 1.5e-3

static char out_dir[256];

static void test_couette(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 4, 3, 2, 4.0, HH, 2.0, 13);
  double *u = calloc((size_t)(3 * b.n_nodes), sizeof *u);
  for (int64_t i = 0; i < b.n_nodes; i++) u[3 * i] = UW * b.xyz[3 * i + 1] / HH;
  /* walls: face 0 (eta = -1, y = 0) of the hexes of the lowest layer, face 2
   * (eta = +1, y = h) of the highest */
  int64_t *pairs = malloc((size_t)(4 * b.n_hex) * sizeof *pairs), np = 0;
  for (int64_t e = 0; e < b.n_hex; e++) {
    double yc = 0;
    for (int j = 0; j < 8; j++) yc += b.xyz[3 * b.conn[8 * e + j] + 1] / 8;
    if (yc < 1) pairs[2 * np] = e, pairs[2 * np++ + 1] = 0;
    if (yc > 2) pairs[2 * np] = e, pairs[2 * np++ + 1] = 2;
  }
  assert_int_equal(np, 2 * 4 * 2);
  char cfg[1024];
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, every: 1}\nextracts:\n"
           "  walls:\n    type: reference\n    side_set: walls\n    fields: [velocity]\n"
           "    wall_shear: {velocity: velocity, viscosity: %.17g}\n",
           out_dir, MU);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context c = NULL;
  if (ins_context_create_ext(MPI_COMM_WORLD, &o, &c) != INS_OK)
    fail_msg("context: %s", ins_last_error(c));
  int blk;
  assert_int_equal(ins_mesh_set_coords(c, b.n_nodes, INS_FLOAT64, b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_HEX8, b.n_hex, INS_INT64, b.conn, 0, &blk), INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(c, blk, INS_INT64, b.egid), INS_OK);
  assert_int_equal(ins_mesh_add_side_set(c, "walls", blk, np, pairs), INS_OK);
  assert_int_equal(ins_field_nodal(c, "velocity", INS_VECTOR, INS_FLOAT64, u), INS_OK);
  if (ins_execute(c, 0, 0.0) != INS_OK) fail_msg("execute: %s", ins_last_error(c));
  ins_polydata *pd = &c->extracts[0].pd;
  assert_int_equal(pd->npolys, 16);
  const float *tw = ins_pd_find_cell_array(pd, "wall_shear")->data;
  const float *tm = ins_pd_find_cell_array(pd, "wall_shear_magnitude")->data;
  const double tau = MU * UW / HH;
  int lower = 0, upper = 0;
  for (int64_t q = 0; q < pd->npolys; q++) {
    int64_t k = pd->nverts + pd->nlines + q;
    double y = pd->pts[3 * pd->poly_conn[pd->poly_off[q]] + 1];
    double sign = y < 1 ? 1.0 : -1.0;
    lower += y < 1, upper += y > 2;
    assert_true(fabs(tm[k] - tau) < 1e-6 * tau);
    assert_true(fabs(tw[3 * k] - sign * tau) < 1e-6 * tau);
    assert_true(fabs(tw[3 * k + 1]) < 1e-6 * tau && fabs(tw[3 * k + 2]) < 1e-6 * tau);
  }
  assert_int_equal(lower, 8);
  assert_int_equal(upper, 8);
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  /* bad configs: no viscosity; not a map */
  const char *bad[] = {"    wall_shear: {velocity: velocity}\n", "    wall_shear: 3\n"};
  for (int i = 0; i < 2; i++) {
    snprintf(cfg, sizeof cfg,
             "output: {dir: %s}\nextracts:\n  walls:\n    type: reference\n    side_set: walls\n%s",
             out_dir, bad[i]);
    TU_CONFIG_REFUSED(MPI_COMM_WORLD, cfg, "wall_shear", bad[i]);
  }
  free(u);
  free(pairs);
  tu_box_free(&b);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_wall_shear_%d", (int)getpid());
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_couette)};
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
  if (system(cmd) != 0) r++;
  MPI_Finalize();
  return r;
}
