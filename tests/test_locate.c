/* Tests of insitu/locate.c: the inverse isoparametric map, the face a point
 * leaves through, the bounding-box index and the walk through SEVA adjacency. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>
#include <math.h>

#include "locate.h"
#include "seva.h"
#include "testutil.h"

/* A random distorted hex: the reference cube [-1,1]^3 with every node moved
 * by up to `d` in each direction, then rotated, scaled and shifted. */
static void distorted_hex(uint64_t *st, double d, double X[8][3]) {
  double a = 6.28 * tu_rand01(st), b = 6.28 * tu_rand01(st), s = 0.1 + 3 * tu_rand01(st);
  double R[3][3] = {{cos(a), -sin(a), 0}, {sin(a), cos(a), 0}, {0, 0, 1}};
  double Q[3][3] = {{1, 0, 0}, {0, cos(b), -sin(b)}, {0, sin(b), cos(b)}};
  double t[3] = {10 * tu_rand01(st) - 5, 10 * tu_rand01(st) - 5, 10 * tu_rand01(st) - 5};
  for (int j = 0; j < 8; j++) {
    double p[3], q[3];
    for (int k = 0; k < 3; k++) p[k] = ins_hex8_node_xi[j][k] + d * (2 * tu_rand01(st) - 1);
    for (int r = 0; r < 3; r++) q[r] = R[r][0] * p[0] + R[r][1] * p[1] + R[r][2] * p[2];
    for (int r = 0; r < 3; r++)
      X[j][r] = s * (Q[r][0] * q[0] + Q[r][1] * q[1] + Q[r][2] * q[2]) + t[r];
  }
}

static void forward(const double X[8][3], const double xi[3], double p[3]) {
  double N[8];
  ins_hex8_shape(xi, N);
  for (int d = 0; d < 3; d++) {
    p[d] = 0;
    for (int j = 0; j < 8; j++) p[d] += N[j] * X[j][d];
  }
}

/* Newton from the Cramer's-rule estimate recovers natural coordinates of
 * points inside random distorted hexes (every node moved by up to 17.5% of
 * the edge length in each direction) to 1e-10 in at most 5 steps. */
static void test_newton_distorted(void **state) {
  (void)state;
  uint64_t st = 12345;
  int worst = 0;
  for (int t = 0; t < 2000; t++) {
    double X[8][3];
    distorted_hex(&st, 0.35, X);
    for (int k = 0; k < 10; k++) {
      double xi[3], p[3], q[3];
      for (int d = 0; d < 3; d++) xi[d] = 2 * tu_rand01(&st) - 1;
      forward(X, xi, p);
      int it = ins_hex8_inverse(X, p, q, 1e-10, 5);
      assert_true(it >= 0 && it <= 5);
      if (it > worst) worst = it;
      for (int d = 0; d < 3; d++) assert_true(fabs(q[d] - xi[d]) < 1e-10);
    }
  }
  assert_true(worst >= 3); /* the elements really are distorted */
}

/* A parallelepiped is found by the linear estimate alone, which is exact
 * there: no Newton step (ins_hex8_prep recognises the affine element). */
static void test_newton_affine(void **state) {
  (void)state;
  uint64_t st = 7;
  double X[8][3];
  distorted_hex(&st, 0.0, X);
  double xi[3] = {0.3, -0.7, 0.9}, p[3], q[3];
  forward(X, xi, p);
  assert_int_equal(ins_hex8_inverse(X, p, q, 1e-10, 5), 0);
  for (int d = 0; d < 3; d++) assert_true(fabs(q[d] - xi[d]) < 1e-12);
  double c[3][8], ai[3][3];
  ins_hex8_coef(X, c);
  assert_int_equal(ins_hex8_prep(c, ai), INS_HEX8_AFFINE);
  /* Moving one node makes it general: Newton from the same estimate. */
  X[6][0] += 0.05;
  ins_hex8_coef(X, c);
  assert_int_equal(ins_hex8_prep(c, ai), INS_HEX8_GENERAL);
  forward(X, xi, p);
  int it = ins_hex8_inverse(X, p, q, 1e-10, 5);
  assert_true(it >= 1 && it <= 5);
  for (int d = 0; d < 3; d++) assert_true(fabs(q[d] - xi[d]) < 1e-10);
}

/* Fields trilinear in the natural coordinates are reproduced exactly at any
 * point; on an axis-aligned brick that includes x*y*z; a field linear in x, y,
 * z is exact on any hex. */
static void test_trilinear_exact(void **state) {
  (void)state;
  uint64_t st = 99;
  for (int t = 0; t < 200; t++) {
    double X[8][3], g[8], lin[8];
    distorted_hex(&st, 0.25, X);
    for (int j = 0; j < 8; j++) {
      const signed char *n = ins_hex8_node_xi[j];
      g[j] = 1 + 2 * n[0] - n[1] + 0.5 * n[2] + 3 * n[0] * n[1] - n[1] * n[2] + n[0] * n[2] +
             4 * n[0] * n[1] * n[2];
      lin[j] = 2 - X[j][0] + 3 * X[j][1] - 0.5 * X[j][2];
    }
    double xi[3], p[3], q[3], N[8];
    for (int d = 0; d < 3; d++) xi[d] = 2 * tu_rand01(&st) - 1;
    forward(X, xi, p);
    assert_true(ins_hex8_inverse(X, p, q, 1e-10, 5) >= 0);
    ins_hex8_shape(q, N);
    double v = 0, w = 0;
    for (int j = 0; j < 8; j++) {
      v += N[j] * g[j];
      w += N[j] * lin[j];
    }
    double ex = 1 + 2 * xi[0] - xi[1] + 0.5 * xi[2] + 3 * xi[0] * xi[1] - xi[1] * xi[2] +
                xi[0] * xi[2] + 4 * xi[0] * xi[1] * xi[2];
    assert_true(fabs(v - ex) < 1e-9);
    assert_true(fabs(w - (2 - p[0] + 3 * p[1] - 0.5 * p[2])) < 1e-9);
  }
  /* Brick [1,3]x[0,1]x[-2,2]: f = x*y*z + x*y is trilinear in x, y, z. */
  double B[8][3];
  for (int j = 0; j < 8; j++) {
    B[j][0] = ins_hex8_node_xi[j][0] > 0 ? 3 : 1;
    B[j][1] = ins_hex8_node_xi[j][1] > 0 ? 1 : 0;
    B[j][2] = ins_hex8_node_xi[j][2] > 0 ? 2 : -2;
  }
  double p[3] = {2.3, 0.17, -0.9}, q[3], N[8], v = 0;
  assert_true(ins_hex8_inverse(B, p, q, 1e-10, 5) >= 0);
  ins_hex8_shape(q, N);
  for (int j = 0; j < 8; j++) v += N[j] * (B[j][0] * B[j][1] * B[j][2] + B[j][0] * B[j][1]);
  assert_true(fabs(v - (p[0] * p[1] * p[2] + p[0] * p[1])) < 1e-12);
}

/* The face named for each natural-coordinate bound is the face of the
 * Exodus face table whose four nodes lie on that bound. */
static void test_face_table(void **state) {
  (void)state;
  for (int f = 0; f < 6; f++) {
    double c[3] = {0, 0, 0};
    for (int k = 0; k < 4; k++)
      for (int d = 0; d < 3; d++) c[d] += 0.25 * ins_hex8_node_xi[ins_hex_face[f][k]][d];
    int axis = -1;
    for (int d = 0; d < 3; d++)
      if (fabs(c[d]) == 1.0) axis = d;
    assert_true(axis >= 0);
    assert_int_equal(ins_hex8_face_of(axis, c[axis] > 0 ? 1 : -1), f);
    /* A point just beyond the face centre exits through it. */
    double xi[3] = {1.5 * c[0], 1.5 * c[1], 1.5 * c[2]};
    int order[3];
    assert_int_equal(ins_hex8_exit_faces(xi, 1e-9, order), 1);
    assert_int_equal(order[0], f);
  }
  /* Most violated first: xi = 1.2 (face 1), zeta = -1.5 (face 4), eta inside. */
  double xi[3] = {1.2, 0.5, -1.5};
  int order[3];
  assert_int_equal(ins_hex8_exit_faces(xi, 1e-9, order), 2);
  assert_int_equal(order[0], 4);
  assert_int_equal(order[1], 1);
}

/* A point far outside a hex does not come back as inside. */
static void test_newton_outside(void **state) {
  (void)state;
  uint64_t st = 3;
  double X[8][3];
  distorted_hex(&st, 0.2, X);
  double xi[3] = {2.5, 0.1, -0.3}, p[3], q[3];
  forward(X, xi, p);
  int it = ins_hex8_inverse(X, p, q, 1e-10, 12);
  int order[3];
  assert_true(it < 0 || ins_hex8_exit_faces(q, 1e-9, order) > 0);
  /* A collapsed hex (all nodes on a plane) is singular. */
  double F[8][3];
  for (int j = 0; j < 8; j++) {
    F[j][0] = ins_hex8_node_xi[j][0];
    F[j][1] = ins_hex8_node_xi[j][1];
    F[j][2] = 0;
  }
  double o[3] = {0, 0, 0};
  assert_int_equal(ins_hex8_inverse(F, o, q, 1e-10, 5), -1);
}

static void test_quad4(void **state) {
  (void)state;
  uint64_t st = 5;
  for (int t = 0; t < 500; t++) {
    double X[4][2];
    static const int qn[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
    double s = 0.5 + tu_rand01(&st), a = 6.28 * tu_rand01(&st);
    for (int j = 0; j < 4; j++) {
      double u = qn[j][0] + 0.25 * (2 * tu_rand01(&st) - 1);
      double v = qn[j][1] + 0.25 * (2 * tu_rand01(&st) - 1);
      X[j][0] = s * (cos(a) * u - sin(a) * v) + 1;
      X[j][1] = s * (sin(a) * u + cos(a) * v) - 2;
    }
    double xi[2] = {2 * tu_rand01(&st) - 1, 2 * tu_rand01(&st) - 1}, N[4], p[2] = {0, 0}, q[2];
    ins_quad4_shape(xi, N);
    for (int j = 0; j < 4; j++) {
      p[0] += N[j] * X[j][0];
      p[1] += N[j] * X[j][1];
    }
    int it = ins_quad4_inverse(X, p, q, 1e-10, 5);
    assert_true(it >= 0 && it <= 5);
    assert_true(fabs(q[0] - xi[0]) < 1e-10 && fabs(q[1] - xi[1]) < 1e-10);
  }
  int order[2];
  double out[2] = {0.2, 1.3};
  assert_int_equal(ins_quad4_exit_edges(out, 1e-9, order), 1);
  assert_int_equal(order[0], 2);
  double out2[2] = {-1.6, -1.3};
  assert_int_equal(ins_quad4_exit_edges(out2, 1e-9, order), 2);
  assert_int_equal(order[0], 3);
  assert_int_equal(order[1], 0);
}

/* ---------------------------------------------------------------- meshes */

typedef struct tmesh {
  tu_box b;
  ins_mesh m;
  ins_block blk;
  ins_seva s;
  int nx, ny, nz;
} tmesh;

static void tmesh_make(tmesh *t, int nx, int ny, int nz, unsigned seed) {
  memset(t, 0, sizeof *t);
  t->nx = nx;
  t->ny = ny;
  t->nz = nz;
  tu_box_make(&t->b, nx, ny, nz, nx, ny, nz, seed);
  t->m.n_nodes = t->b.n_nodes;
  t->m.x = (ins_view){t->b.xyz, INS_FLOAT64, 24};
  t->m.y = (ins_view){t->b.xyz + 1, INS_FLOAT64, 24};
  t->m.z = (ins_view){t->b.xyz + 2, INS_FLOAT64, 24};
  t->blk.id = 1;
  t->blk.type = INS_HEX8;
  t->blk.npe = 8;
  t->blk.n = t->b.n_hex;
  t->blk.conn = (ins_view){t->b.conn, INS_INT64, 8};
  t->m.n_blocks = 1;
  t->m.blocks = &t->blk;
  t->m.n_hex = t->b.n_hex;
  ins_err e = {0};
  assert_int_equal(ins_seva_build(&e, &t->m, &t->s), INS_OK);
}

static void tmesh_free(tmesh *t) {
  ins_seva_free(&t->s);
  tu_box_free(&t->b);
}

/* Structured cell of the unit-cube box holding p (what the search must find). */
static int64_t cell_of(const tmesh *t, const double p[3]) {
  int i = (int)floor(p[0]), j = (int)floor(p[1]), k = (int)floor(p[2]);
  return ((int64_t)k * t->ny + j) * t->nx + i + 1;
}

static void test_index_find(void **state) {
  (void)state;
  tmesh t;
  tmesh_make(&t, 5, 4, 3, 17);
  ins_locator L = {0};
  ins_err e = {0};
  assert_int_equal(ins_loc_build(&e, &t.m, &L), INS_OK);
  uint64_t st = 11;
  for (int k = 0; k < 1000; k++) {
    double p[3] = {5 * tu_rand01(&st), 4 * tu_rand01(&st), 3 * tu_rand01(&st)}, xi[3];
    int64_t h;
    assert_true(ins_loc_find(&L, &t.m, NULL, p, &h, xi));
    assert_int_equal(t.b.egid[h], cell_of(&t, p));
    int64_t nodes[8];
    double X[8][3], q[3];
    ins_loc_hex(&t.m, h, nodes, X);
    forward(X, xi, q);
    for (int d = 0; d < 3; d++) assert_true(fabs(q[d] - p[d]) < 1e-12);
  }
  double out[4][3] = {{-0.01, 1, 1}, {5.2, 1, 1}, {1, 1, 3.0001}, {1e9, 0, 0}};
  for (int k = 0; k < 4; k++) {
    int64_t h;
    double xi[3];
    assert_false(ins_loc_find(&L, &t.m, NULL, out[k], &h, xi));
  }
  /* A failed element is not found. */
  double p[3] = {2.5, 1.5, 0.5}, xi[3];
  int64_t h;
  assert_true(ins_loc_find(&L, &t.m, NULL, p, &h, xi));
  uint8_t *act = malloc((size_t)t.m.n_hex);
  memset(act, 1, (size_t)t.m.n_hex);
  act[h] = 0;
  int64_t h2;
  assert_false(ins_loc_find(&L, &t.m, act, p, &h2, xi));
  free(act);
  ins_loc_free(&L);
  tmesh_free(&t);
}

/* A moving mesh keeps its index until a node moves further than the margin. */
static void test_index_refresh(void **state) {
  (void)state;
  tmesh t;
  tmesh_make(&t, 4, 4, 4, 3);
  ins_locator L = {0};
  ins_err e = {0};
  assert_int_equal(ins_loc_build(&e, &t.m, &L), INS_OK);
  bool moved, rebuilt;
  assert_int_equal(ins_loc_refresh(&e, &t.m, &L, &moved, &rebuilt), INS_OK);
  assert_false(moved);
  assert_false(rebuilt);
  for (int64_t i = 0; i < t.m.n_nodes; i++) t.b.xyz[3 * i] += 0.5 * L.margin;
  assert_int_equal(ins_loc_refresh(&e, &t.m, &L, &moved, &rebuilt), INS_OK);
  assert_true(moved);
  assert_false(rebuilt);
  assert_int_equal(L.n_builds, 1);
  /* Still finds points of the shifted mesh. */
  double p[3] = {3.999 + 0.5 * L.margin, 0.5, 0.5}, xi[3];
  int64_t h;
  assert_true(ins_loc_find(&L, &t.m, NULL, p, &h, xi));
  for (int64_t i = 0; i < t.m.n_nodes; i++) t.b.xyz[3 * i] += 2 * L.margin;
  assert_int_equal(ins_loc_refresh(&e, &t.m, &L, &moved, &rebuilt), INS_OK);
  assert_true(moved);
  assert_true(rebuilt);
  assert_int_equal(L.n_builds, 2);
  ins_loc_free(&L);
  tmesh_free(&t);
}

/* The walk crosses the box element by element through SEVA adjacency and
 * ends in the same element as the global search; leaving the box is OUTSIDE. */
static void test_walk(void **state) {
  (void)state;
  tmesh t;
  tmesh_make(&t, 6, 5, 4, 29);
  ins_locator L = {0};
  ins_err e = {0};
  assert_int_equal(ins_loc_build(&e, &t.m, &L), INS_OK);
  double a[3] = {0.5, 0.5, 0.5}, xi[3];
  int64_t h0, h, slot;
  assert_true(ins_loc_find(&L, &t.m, NULL, a, &h0, xi));
  /* Straight to the far corner cell: 5 + 4 + 3 = 12 face crossings at most. */
  double b[3] = {5.5, 4.5, 3.5};
  int steps = 0;
  assert_int_equal(ins_loc_walk(&L, &t.m, t.s.nbr, NULL, b, h0, &h, xi, &slot, &steps),
                   INS_WALK_FOUND);
  assert_int_equal(t.b.egid[h], cell_of(&t, b));
  assert_true(steps <= 13);
  uint64_t st = 4;
  for (int k = 0; k < 300; k++) {
    double p[3] = {6 * tu_rand01(&st), 5 * tu_rand01(&st), 4 * tu_rand01(&st)};
    assert_int_equal(ins_loc_walk(&L, &t.m, t.s.nbr, NULL, p, h0, &h, xi, &slot, NULL),
                     INS_WALK_FOUND);
    assert_int_equal(t.b.egid[h], cell_of(&t, p));
  }
  double out[3] = {6.3, 2.5, 2.5};
  assert_int_equal(ins_loc_walk(&L, &t.m, t.s.nbr, NULL, out, h0, &h, xi, &slot, NULL),
                   INS_WALK_OUTSIDE);
  ins_loc_free(&L);
  tmesh_free(&t);
}

/* An empty mesh gives an empty index that finds nothing. */
static void test_empty(void **state) {
  (void)state;
  ins_mesh m;
  memset(&m, 0, sizeof m);
  ins_locator L = {0};
  ins_err e = {0};
  assert_int_equal(ins_loc_build(&e, &m, &L), INS_OK);
  double p[3] = {0, 0, 0}, xi[3];
  int64_t h;
  assert_false(ins_loc_find(&L, &m, NULL, p, &h, xi));
  ins_loc_free(&L);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_newton_distorted), cmocka_unit_test(test_newton_affine),
      cmocka_unit_test(test_trilinear_exact),  cmocka_unit_test(test_face_table),
      cmocka_unit_test(test_newton_outside),   cmocka_unit_test(test_quad4),
      cmocka_unit_test(test_index_find),       cmocka_unit_test(test_index_refresh),
      cmocka_unit_test(test_walk),             cmocka_unit_test(test_empty),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
