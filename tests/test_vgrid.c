/* Tests of insitu/vgrid.c: the `vector_grid` extract through the public API.
 *
 * Box mesh 6 x 5 x 4 hexes of edge 0.5 over [0,3] x [0,2.5] x [0,2] (permuted
 * numbering).  The grid box [-0.45,3.55] x [-0.45,3.05] x [-0.45,2.55] with
 * dims 9 x 8 x 7 has its points at -0.45 + 0.5 i: 6 x 5 x 4 = 120 of them fall
 * inside the mesh, one strictly inside each hex; the other 384 are outside. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>
#include <math.h>
#include <unistd.h>

#include "alloc.h"
#include "context.h"
#include "testutil.h"

static char out_dir[256];

static void lin_u(const double *x, double u[3]) {
  u[0] = 1 + 2 * x[0] - x[1];
  u[1] = 3 * x[2] - x[0];
  u[2] = x[0] + x[1] + x[2];
}

typedef struct run {
  tu_box b;
  double *u, *p;
  uint8_t *act;
  ins_context ctx;
  int blk;
} run;

static void run_make(run *r, const char *extract) {
  tu_box_make(&r->b, 6, 5, 4, 3.0, 2.5, 2.0, 41);
  r->u = malloc((size_t)(3 * r->b.n_nodes) * sizeof *r->u);
  r->p = malloc((size_t)r->b.n_nodes * sizeof *r->p);
  r->act = malloc((size_t)r->b.n_hex);
  memset(r->act, 1, (size_t)r->b.n_hex);
  for (int64_t i = 0; i < r->b.n_nodes; i++) {
    const double *x = r->b.xyz + 3 * i;
    lin_u(x, r->u + 3 * i);
    r->p[i] = 2 * x[0] - x[2];
  }
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", out_dir, extract);
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &r->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(r->ctx));
  ins_context c = r->ctx;
  assert_int_equal(ins_mesh_set_coords(c, r->b.n_nodes, INS_FLOAT64, r->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_HEX8, r->b.n_hex, INS_INT64, r->b.conn, 0, &r->blk),
                   INS_OK);
  assert_int_equal(ins_block_set_activity(c, r->blk, INS_UINT8, r->act), INS_OK);
  assert_int_equal(ins_field_nodal(c, "velocity", INS_VECTOR, INS_FLOAT64, r->u), INS_OK);
  assert_int_equal(ins_field_nodal(c, "pressure", INS_SCALAR, INS_FLOAT64, r->p), INS_OK);
}

static void run_free(run *r) {
  assert_int_equal(ins_context_destroy(&r->ctx), INS_OK);
  free(r->u);
  free(r->p);
  free(r->act);
  tu_box_free(&r->b);
}

static void step(run *r, int64_t s) {
  ins_status st = ins_execute(r->ctx, s, 0.1 * (double)s);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(r->ctx));
}

static const char *box_cfg = "  arrows:\n"
                             "    type: vector_grid\n"
                             "    vector: velocity\n"
                             "    fields: [pressure]\n"
                             "    color_by: velocity\n"
                             "    box: {min: [-0.45, -0.45, -0.45], max: [3.55, 3.05, 2.55]}\n"
                             "    dims: [9, 8, 7]\n";

/* Every found point carries the exact linear field; outside points are absent. */
static void check_exact(ins_polydata *pd, int64_t expect_points) {
  assert_int_equal(pd->nverts, expect_points);
  ins_array *v = ins_pd_find_point_array(pd, "velocity");
  ins_array *p = ins_pd_find_point_array(pd, "pressure");
  ins_array *mag = ins_pd_find_point_array(pd, "magnitude");
  ins_array *col = ins_pd_find_point_array(pd, "color");
  assert_non_null(v);
  assert_non_null(p);
  assert_non_null(mag);
  assert_non_null(col);
  const double *vd = v->data, *pdd = p->data, *cd = col->data;
  for (int64_t k = 0; k < pd->nverts; k++) {
    int64_t q = pd->vert_conn[k];
    const double *x = pd->pts + 3 * q;
    for (int d = 0; d < 3; d++) {
      assert_true(x[d] > 0 && x[d] < (d == 0 ? 3.0 : d == 1 ? 2.5 : 2.0));
    }
    double u[3];
    lin_u(x, u);
    for (int d = 0; d < 3; d++) assert_true(fabs(vd[3 * q + d] - u[d]) < 1e-12);
    assert_true(fabs(pdd[q] - (2 * x[0] - x[2])) < 1e-12);
    assert_true(fabs(cd[q] - sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])) < 1e-12);
  }
}

static void test_box_linear_exact(void **state) {
  (void)state;
  run r;
  run_make(&r, box_cfg);
  step(&r, 0);
  ins_polydata *pd = &r.ctx->extracts[0].pd;
  check_exact(pd, 120);
  /* One arrow per point with a non-zero vector: 9 polygons, 13 points. */
  int64_t nz = 0;
  const double *vd = ins_pd_find_point_array(pd, "velocity")->data;
  for (int64_t k = 0; k < pd->nverts; k++) {
    const double *u = vd + 3 * pd->vert_conn[k];
    nz += u[0] != 0 || u[1] != 0 || u[2] != 0;
  }
  assert_int_equal(pd->npolys, 9 * nz);
  assert_int_equal(pd->npts, 120 + 13 * nz);
  /* Glyph points repeat their grid point's values; each grid point once. */
  ins_array *gi = ins_pd_find_cell_array(pd, "grid_index");
  assert_non_null(gi);
  assert_int_equal(gi->n, pd->nverts + pd->npolys);
  const int64_t *g = gi->data;
  for (int64_t k = 1; k < pd->nverts; k++) assert_true(g[k] > g[k - 1]);
  /* The first arrow's tip sits at x + s u with s = 0.9 h / max|u| (h = 0.5, the
   * grid spacing). */
  double vmax = 0;
  int64_t first = -1;
  for (int64_t k = 0; k < pd->nverts; k++) {
    const double *u = vd + 3 * pd->vert_conn[k];
    double m = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    if (m > 0 && first < 0) first = k;
    vmax = fmax(vmax, m);
  }
  assert_true(first >= 0);
  const double *x0 = pd->pts + 3 * pd->vert_conn[first], *u0 = vd + 3 * pd->vert_conn[first];
  const double *tip = pd->pts + 3 * (pd->nverts + 12);
  for (int d = 0; d < 3; d++) assert_true(fabs(tip[d] - (x0[d] + 0.45 / vmax * u0[d])) < 1e-12);
  /* A failed element drops exactly its point; the revived element brings it back. */
  double xin[3] = {1.55, 1.05, 0.55};
  int64_t failed = -1;
  for (int64_t e = 0; e < r.b.n_hex; e++) {
    const double *a = r.b.xyz + 3 * r.b.conn[8 * e], *b = r.b.xyz + 3 * r.b.conn[8 * e + 6];
    if (a[0] < xin[0] && xin[0] < b[0] && a[1] < xin[1] && xin[1] < b[1] && a[2] < xin[2] &&
        xin[2] < b[2])
      failed = e;
  }
  assert_true(failed >= 0);
  r.act[failed] = 0;
  step(&r, 1);
  check_exact(pd, 119);
  for (int64_t k = 0; k < pd->nverts; k++) {
    const double *x = pd->pts + 3 * pd->vert_conn[k];
    assert_false(fabs(x[0] - xin[0]) < 1e-9 && fabs(x[1] - xin[1]) < 1e-9 &&
                 fabs(x[2] - xin[2]) < 1e-9);
  }
  r.act[failed] = 1;
  step(&r, 2);
  check_exact(pd, 120);
  run_free(&r);
}

/* A moving mesh is located again: shift every node by +0.2 in x (more than
 * the index margin), so the column of points at x = 3.05 comes inside and the
 * one at x = 0.05 falls out; the field moves with the nodes. */
static void test_moving_mesh(void **state) {
  (void)state;
  run r;
  run_make(&r, box_cfg);
  step(&r, 0);
  for (int64_t i = 0; i < r.b.n_nodes; i++) r.b.xyz[3 * i] += 0.2;
  for (int64_t i = 0; i < r.b.n_nodes; i++) lin_u(r.b.xyz + 3 * i, r.u + 3 * i);
  step(&r, 1);
  ins_polydata *pd = &r.ctx->extracts[0].pd;
  assert_int_equal(pd->nverts, 120);
  assert_true(pd->hide_verts); /* arrows drawn, not the points under them */
  const double *vd = ins_pd_find_point_array(pd, "velocity")->data;
  int at_right = 0;
  for (int64_t k = 0; k < pd->nverts; k++) {
    const double *x = pd->pts + 3 * pd->vert_conn[k];
    assert_true(x[0] > 0.2);
    at_right += fabs(x[0] - 3.05) < 1e-12;
    double u[3];
    lin_u(x, u);
    for (int d = 0; d < 3; d++) assert_true(fabs(vd[3 * pd->vert_conn[k] + d] - u[d]) < 1e-12);
  }
  assert_int_equal(at_right, 20);
  run_free(&r);
}

/* A plane grid without glyphs: 4 x 3 points on z = 1, all inside. */
static void test_plane(void **state) {
  (void)state;
  run r;
  run_make(&r, "  arrows:\n"
               "    type: vector_grid\n"
               "    plane: {origin: [0.05, 0.05, 1.0], u: [2.9, 0, 0], v: [0, 2.4, 0]}\n"
               "    dims: [4, 3]\n"
               "    glyph: none\n");
  step(&r, 0);
  ins_polydata *pd = &r.ctx->extracts[0].pd;
  assert_int_equal(pd->nverts, 12);
  assert_int_equal(pd->npolys, 0);
  assert_int_equal(pd->npts, 12);
  assert_false(pd->hide_verts); /* no arrows: the points are what a scene draws */
  const double *vd = ins_pd_find_point_array(pd, "velocity")->data;
  for (int64_t k = 0; k < 12; k++) {
    const double *x = pd->pts + 3 * k;
    assert_true(fabs(x[2] - 1.0) < 1e-15);
    double u[3];
    lin_u(x, u);
    for (int d = 0; d < 3; d++) assert_true(fabs(vd[3 * k + d] - u[d]) < 1e-12);
  }
  run_free(&r);
}

/* Config errors name the key. */
static void test_config_errors(void **state) {
  (void)state;
  static const char *bad[][2] = {
      {"  a: {type: vector_grid, dims: [2, 2, 2]}\n", "exactly one of 'box' or 'plane'"},
      {"  a: {type: vector_grid, box: {min: [0, 0, 0], max: [1, 1, 1]}}\n", "missing key 'dims'"},
      {"  a: {type: vector_grid, box: {min: [0, 0, 0], max: [1, 1, 1]}, dims: [2, 2]}\n",
       "dims"},
      {"  a: {type: vector_grid, box: {min: [0, 0, 0], max: [1, -1, 1]}, dims: [2, 2, 2]}\n",
       "max must not be below min"},
      {"  a: {type: vector_grid, box: {min: [0, 0, 0], max: [1, 1, 1]}, dims: [2, 2, 2], glyph: "
       "cone}\n",
       "glyph"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    char cfg[1024];
    snprintf(cfg, sizeof cfg, "extracts:\n%s", bad[i][0]);
    char label[32];
    snprintf(label, sizeof label, "%zu", i);
    TU_CONFIG_REFUSED(MPI_COMM_WORLD, cfg, bad[i][1], label);
  }
}

/* Every allocation of the first step (commit, then a vector grid, particles
 * and probes on the same mesh) failing in turn: the step reports an error,
 * the next step works, and destroying the context frees everything. */
static void test_alloc_failures(void **state) {
  (void)state;
  const char *cfg = "  arrows:\n"
                    "    type: vector_grid\n"
                    "    fields: [pressure]\n"
                    "    box: {min: [0.1, 0.1, 0.1], max: [2.9, 2.4, 1.9]}\n"
                    "    dims: [3, 3, 3]\n"
                    "  rake:\n"
                    "    type: particles\n"
                    "    seeds: {line: {from: [0.2, 0.2, 0.2], to: [0.2, 2, 1.5], count: 4}}\n"
                    "    fields: [pressure]\n"
                    "    time_lines: true\n"
                    "  stream:\n"
                    "    type: particles\n"
                    "    mode: streamlines\n"
                    "    seeds: {points: [[0.3, 0.3, 0.3]]}\n"
                    "    step: 0.05\n"
                    "    max_steps: 20\n"
                    "  wake:\n"
                    "    type: probes\n"
                    "    fields: [velocity, pressure]\n"
                    "    points: [[1, 1, 1]]\n"
                    "    nodes: [3]\n";
  int64_t base = ins__alloc_live_bytes();
  int failed_runs = 0;
  for (long n = 1;; n++) {
    run r;
    run_make(&r, cfg);
    ins__alloc_fail_at(n);
    ins_status st = ins_execute(r.ctx, 0, 0.0);
    ins__alloc_fail_at(0);
    if (st == INS_OK) {
      run_free(&r);
      break;
    }
    assert_true(st == INS_ERR_NOMEM || st == INS_ERR_REMOTE);
    failed_runs++;
    for (int k = 1; k <= 2; k++) {
      st = ins_execute(r.ctx, k, 0.1 * k);
      if (st != INS_OK) fail_msg("allocation %ld failed; step %d then: %s", n, k,
                                 ins_last_error(r.ctx));
    }
    run_free(&r);
    assert_int_equal(ins__alloc_live_bytes(), base);
  }
  assert_true(failed_runs > 50);
  assert_int_equal(ins__alloc_live_bytes(), base);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_vgrid_%d", (int)getpid());
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_box_linear_exact),
      cmocka_unit_test(test_moving_mesh),
      cmocka_unit_test(test_plane),
      cmocka_unit_test(test_config_errors),
      cmocka_unit_test(test_alloc_failures),
  };
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
  if (system(cmd) != 0) r++;
  MPI_Finalize();
  return r;
}
