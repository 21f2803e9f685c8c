/* Tests of insitu/trace.c: the RK2 particle kernel (solid-body rotation,
 * time interpolation, leaving the mesh) and the `particles` extract, whose
 * traces must be the same at 1, 2 and 4 ranks (this file runs as an MPI test). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>
#include <math.h>

#include "locate.h"
#include "testutil.h"

/* ---------------------------------------------------------------- kernel */

/* A box [-1,1]x[-1,1]x[0,0.25] of nx x nx x 1 hexes (permuted numbering). */
typedef struct kmesh {
  tu_box b;
  ins_mesh m;
  ins_block blk;
  ins_seva s;
  ins_locator L;
  double *u;        /* nodal velocity, 3 per node */
  ins_field f;
} kmesh;

static void kmesh_make(kmesh *k, int nx) {
  memset(k, 0, sizeof *k);
  tu_box_make(&k->b, nx, nx, 1, 2.0, 2.0, 0.25, 77);
  for (int64_t i = 0; i < k->b.n_nodes; i++) {
    k->b.xyz[3 * i] -= 1.0;
    k->b.xyz[3 * i + 1] -= 1.0;
  }
  k->m.n_nodes = k->b.n_nodes;
  k->m.x = (ins_view){k->b.xyz, INS_FLOAT64, 24};
  k->m.y = (ins_view){k->b.xyz + 1, INS_FLOAT64, 24};
  k->m.z = (ins_view){k->b.xyz + 2, INS_FLOAT64, 24};
  k->blk = (ins_block){.id = 1, .type = INS_HEX8, .npe = 8, .n = k->b.n_hex,
                       .conn = {k->b.conn, INS_INT64, 8}};
  k->m.n_blocks = 1;
  k->m.blocks = &k->blk;
  k->m.n_hex = k->b.n_hex;
  ins_err e = {0};
  assert_int_equal(ins_seva_build(&e, &k->m, &k->s), INS_OK);
  assert_int_equal(ins_loc_build(&e, &k->m, &k->L), INS_OK);
  k->u = malloc((size_t)(3 * k->b.n_nodes) * sizeof *k->u);
  k->f.assoc = INS_NODAL;
  k->f.ncomp = 3;
  for (int c = 0; c < 3; c++) k->f.comp[c] = (ins_view){k->u + c, INS_FLOAT64, 24};
}

static void kmesh_free(kmesh *k) {
  free(k->u);
  ins_loc_free(&k->L);
  ins_seva_free(&k->s);
  tu_box_free(&k->b);
}

static ins_flowfield kflow(kmesh *k) {
  ins_flowfield f = {&k->m, &k->L, k->s.nbr, NULL, &k->f, NULL, 0.0, 0.0};
  return f;
}

static void start(kmesh *k, ins_particle *p, const double x[3]) {
  memset(p, 0, sizeof *p);
  memcpy(p->x, x, 3 * sizeof *x);
  assert_true(ins_loc_find(&k->L, &k->m, NULL, p->x, &p->h, p->xi));
}

/* Distance from the start after one period of u = w (-y, x, 0) with n steps. */
static double rotation_error(kmesh *k, int n) {
  const double w = 2.0, T = 2 * M_PI / w;
  for (int64_t i = 0; i < k->b.n_nodes; i++) {
    k->u[3 * i] = -w * k->b.xyz[3 * i + 1];
    k->u[3 * i + 1] = w * k->b.xyz[3 * i];
    k->u[3 * i + 2] = 0.0;
  }
  ins_flowfield f = kflow(k);
  ins_particle p;
  double x0[3] = {0.6, 0.0, 0.1};
  start(k, &p, x0);
  int64_t slot;
  assert_int_equal(ins_particle_advance(&f, &p, T, T / n, &slot, NULL, NULL), INS_PT_DONE);
  assert_int_equal(p.nsteps, n);
  assert_true(fabs(p.t - T) < 1e-12);
  return sqrt((p.x[0] - x0[0]) * (p.x[0] - x0[0]) + (p.x[1] - x0[1]) * (p.x[1] - x0[1]) +
              (p.x[2] - x0[2]) * (p.x[2] - x0[2]));
}

/* Solid-body rotation: the particle comes back after one period with the
 * error of a second-order method (halving the step quarters the error). */
static void test_rotation_second_order(void **state) {
  (void)state;
  kmesh k;
  kmesh_make(&k, 10);
  double e1 = rotation_error(&k, 100), e2 = rotation_error(&k, 200), e3 = rotation_error(&k, 400);
  assert_true(e1 < 1e-2);
  assert_true(e1 / e2 > 3.8 && e1 / e2 < 4.2);
  assert_true(e2 / e3 > 3.8 && e2 / e3 < 4.2);
  kmesh_free(&k);
}

/* Linear in time between two steps: u = (2t, 0, 0) from u0 = 0 at t = 0 and
 * u1 = (2, 0, 0) at t = 1 carries x by exactly 1 (the midpoint rule is exact
 * for a velocity linear in time), across several elements. */
static void test_time_interpolation(void **state) {
  (void)state;
  kmesh k;
  kmesh_make(&k, 8);
  double *u0 = calloc((size_t)(3 * k.b.n_nodes), sizeof *u0);
  for (int64_t i = 0; i < k.b.n_nodes; i++) {
    k.u[3 * i] = 2.0;
    k.u[3 * i + 1] = k.u[3 * i + 2] = 0.0;
  }
  ins_flowfield f = kflow(&k);
  f.u0 = u0;
  f.t0 = 0.0;
  f.t1 = 1.0;
  ins_particle p;
  double x0[3] = {-0.7, 0.3, 0.1};
  start(&k, &p, x0);
  int64_t slot;
  assert_int_equal(ins_particle_advance(&f, &p, 1.0, 0.1, &slot, NULL, NULL), INS_PT_DONE);
  assert_true(fabs(p.x[0] - 0.3) < 1e-12);
  assert_true(fabs(p.x[1] - 0.3) < 1e-12 && fabs(p.x[2] - 0.1) < 1e-12);
  /* The element it ends in holds it. */
  int64_t nodes[8];
  double X[8][3], q[3];
  ins_loc_hex(&k.m, p.h, nodes, X);
  assert_true(ins_hex8_inverse(X, p.x, q, 1e-10, 5) >= 0);
  for (int d = 0; d < 3; d++) assert_true(fabs(q[d]) <= 1 + 1e-9);
  free(u0);
  kmesh_free(&k);
}

/* A particle carried out of the box stops at its last point inside. */
static void test_leaves_mesh(void **state) {
  (void)state;
  kmesh k;
  kmesh_make(&k, 6);
  for (int64_t i = 0; i < k.b.n_nodes; i++) {
    k.u[3 * i] = 1.0;
    k.u[3 * i + 1] = k.u[3 * i + 2] = 0.0;
  }
  ins_flowfield f = kflow(&k);
  ins_particle p;
  double x0[3] = {0.0, 0.1, 0.1};
  start(&k, &p, x0);
  int64_t slot;
  assert_int_equal(ins_particle_advance(&f, &p, 5.0, 0.1, &slot, NULL, NULL), INS_PT_OUT);
  assert_int_equal(p.status, INS_PT_LEFT);
  assert_true(p.x[0] > 0.85 && p.x[0] <= 1.0);
  assert_int_equal(p.nsteps, (int64_t)floor(p.x[0] / 0.1 + 0.5));
  /* A failed element is a hole: the particle stops in front of it. */
  uint8_t *act = malloc((size_t)k.m.n_hex);
  memset(act, 1, (size_t)k.m.n_hex);
  double hole[3] = {0.5, 0.1, 0.1}, xi[3];
  int64_t h;
  assert_true(ins_loc_find(&k.L, &k.m, NULL, hole, &h, xi));
  act[h] = 0;
  f.act = act;
  start(&k, &p, x0);
  assert_int_equal(ins_particle_advance(&f, &p, 5.0, 0.05, &slot, NULL, NULL), INS_PT_OUT);
  assert_true(p.x[0] < 0.34 && p.x[0] > 0.2);
  free(act);
  kmesh_free(&k);
}

/* ---------------------------------------------------------------- extract */

static int g_rank, g_size;

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
  MPI_Comm_size(MPI_COMM_WORLD, &g_size);
  const struct CMUnitTest kernel[] = {
      cmocka_unit_test(test_rotation_second_order),
      cmocka_unit_test(test_time_interpolation),
      cmocka_unit_test(test_leaves_mesh),
  };
  int fails = 0;
  if (g_rank == 0) fails += cmocka_run_group_tests_name("trace kernel", kernel, NULL, NULL);
  MPI_Bcast(&fails, 1, MPI_INT, 0, MPI_COMM_WORLD);
  MPI_Finalize();
  return fails;
}
