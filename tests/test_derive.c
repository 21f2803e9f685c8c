/* Derived quantities (insitu/derive.c) against analytic answers: solid-body
 * rotation has vorticity 2w, a linear field's gradient is exact (also on
 * wedges written as degenerate hexes), von Mises / pressure of a known
 * tensor, chained names, errors. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdlib.h>
#include <unistd.h>

#include "alloc.h"
#include "context.h"
#include "fields.h"
#include "testutil.h"

static char out_dir[256];

static const double W[3] = {0.3, -0.2, 0.5};
static const double A[3][3] = {{0.5, -1.0, 2.0}, {0.25, 1.5, -0.5}, {3.0, 0.75, -1.25}};
static const double S[6] = {100, 20, -30, 10, 5, -8};

typedef struct scene {
  tu_box b;
  int64_t nh;
  int64_t *conn;
  double *rot, *lin, *stress_n, *stress_e;
  ins_context ctx;
  int blk;
} scene;

/* An n^3 permuted box over [0,1]x[0,2]x[0,1.5], as hexes or as wedges. */
static void scene_make(scene *s, int n, bool wedges, const char *extracts) {
  tu_box_make(&s->b, n, n, n, 1, 2, 1.5, 13);
  s->nh = wedges ? 2 * s->b.n_hex : s->b.n_hex;
  s->conn = malloc((size_t)(8 * s->nh) * sizeof *s->conn);
  for (int64_t h = 0; h < s->b.n_hex; h++) {
    const int64_t *c = s->b.conn + 8 * h;
    if (!wedges) {
      memcpy(s->conn + 8 * h, c, 8 * sizeof *c);
      continue;
    }
    int64_t w[16] = {c[0], c[1], c[2], c[2], c[4], c[5], c[6], c[6],
                     c[0], c[2], c[3], c[3], c[4], c[6], c[7], c[7]};
    memcpy(s->conn + 16 * h, w, sizeof w);
  }
  int64_t nn = s->b.n_nodes;
  s->rot = malloc((size_t)(3 * nn) * sizeof(double));
  s->lin = malloc((size_t)(3 * nn) * sizeof(double));
  s->stress_n = malloc((size_t)(6 * nn) * sizeof(double));
  s->stress_e = malloc((size_t)(6 * s->nh) * sizeof(double));
  for (int64_t i = 0; i < nn; i++) {
    const double *x = s->b.xyz + 3 * i;
    double r[3] = {x[0] - 0.4, x[1] - 1.1, x[2] - 0.7};
    s->rot[3 * i] = W[1] * r[2] - W[2] * r[1];
    s->rot[3 * i + 1] = W[2] * r[0] - W[0] * r[2];
    s->rot[3 * i + 2] = W[0] * r[1] - W[1] * r[0];
    for (int a = 0; a < 3; a++)
      s->lin[3 * i + a] = A[a][0] * x[0] + A[a][1] * x[1] + A[a][2] * x[2] + 0.5 * a;
    memcpy(s->stress_n + 6 * i, S, sizeof S);
  }
  for (int64_t e = 0; e < s->nh; e++) memcpy(s->stress_e + 6 * e, S, sizeof S);
  char cfg[1024];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", out_dir,
           extracts ? extracts : "  {}\n");
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &s->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(s->ctx));
  assert_int_equal(ins_mesh_set_coords(s->ctx, nn, INS_FLOAT64, s->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 1, INS_HEX8, s->nh, INS_INT64, s->conn, 0, &s->blk),
                   INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "velocity", INS_VECTOR, INS_FLOAT64, s->rot), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "lin", INS_VECTOR, INS_FLOAT64, s->lin), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "sn", INS_SYMTENSOR, INS_FLOAT64, s->stress_n), INS_OK);
  assert_int_equal(ins_field_element(s->ctx, "stress", s->blk, INS_SYMTENSOR, INS_FLOAT64,
                                     s->stress_e),
                   INS_OK);
  st = ins_execute(s->ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s->ctx));
}

static void scene_free(scene *s) {
  assert_int_equal(ins_context_destroy(&s->ctx), INS_OK);
  free(s->conn);
  free(s->rot);
  free(s->lin);
  free(s->stress_n);
  free(s->stress_e);
  tu_box_free(&s->b);
}

static ins_field *get(scene *s, const char *name, int ncomp) {
  ins_field *f = NULL;
  ins_status st = ins_field_resolve(s->ctx, name, &f);
  if (st != INS_OK) fail_msg("%s: %s", name, ins_last_error(s->ctx));
  assert_int_equal(f->ncomp, ncomp);
  return f;
}

static void check_nodal(scene *s, const char *name, int c, double (*fn)(const scene *, int64_t),
                        double tol) {
  ins_field *f = get(s, name, c < 0 ? 1 : 3);
  for (int64_t i = 0; i < s->b.n_nodes; i++) {
    double v = ins_field_nodal_get(f, i, c < 0 ? 0 : c), ex = fn(s, i);
    if (!(fabs(v - ex) <= tol * (1 + fabs(ex)))) fail_msg("%s at node %lld: %.15g, exact %.15g",
                                                          name, (long long)i, v, ex);
  }
}

static double two_wx(const scene *s, int64_t i) { (void)s; (void)i; return 2 * W[0]; }
static double two_wy(const scene *s, int64_t i) { (void)s; (void)i; return 2 * W[1]; }
static double two_wz(const scene *s, int64_t i) { (void)s; (void)i; return 2 * W[2]; }
static double two_wmag(const scene *s, int64_t i) {
  (void)s;
  (void)i;
  return 2 * sqrt(W[0] * W[0] + W[1] * W[1] + W[2] * W[2]);
}
static double helicity(const scene *s, int64_t i) {
  const double *u = s->rot + 3 * i;
  return 2 * (u[0] * W[0] + u[1] * W[1] + u[2] * W[2]);
}
static double q_rot(const scene *s, int64_t i) {
  (void)s;
  (void)i;
  return W[0] * W[0] + W[1] * W[1] + W[2] * W[2];
}
static double zero(const scene *s, int64_t i) { (void)s; (void)i; return 0; }
static double lin_div(const scene *s, int64_t i) { (void)s; (void)i; return A[0][0] + A[1][1] + A[2][2]; }
static double lin_q(const scene *s, int64_t i) {
  (void)s;
  (void)i;
  double t = 0;
  for (int a = 0; a < 3; a++)
    for (int b = 0; b < 3; b++) t += A[a][b] * A[b][a];
  return -0.5 * t;
}
static double lin_wx(const scene *s, int64_t i) { (void)s; (void)i; return A[2][1] - A[1][2]; }
static double lin_wy(const scene *s, int64_t i) { (void)s; (void)i; return A[0][2] - A[2][0]; }
static double lin_wz(const scene *s, int64_t i) { (void)s; (void)i; return A[1][0] - A[0][1]; }

static void check_gradients(scene *s) {
  check_nodal(s, "velocity_vorticity", 0, two_wx, 1e-12);
  check_nodal(s, "velocity_vorticity", 1, two_wy, 1e-12);
  check_nodal(s, "velocity_vorticity", 2, two_wz, 1e-12);
  check_nodal(s, "velocity_vorticity_magnitude", -1, two_wmag, 1e-12);
  check_nodal(s, "velocity_vorticity_z", -1, two_wz, 1e-12);
  check_nodal(s, "velocity_helicity", -1, helicity, 1e-12);
  check_nodal(s, "velocity_q_criterion", -1, q_rot, 1e-12);
  check_nodal(s, "velocity_divergence", -1, zero, 1e-12);
  check_nodal(s, "lin_divergence", -1, lin_div, 1e-12);
  check_nodal(s, "lin_q_criterion", -1, lin_q, 1e-12);
  check_nodal(s, "lin_vorticity", 0, lin_wx, 1e-12);
  check_nodal(s, "lin_vorticity", 1, lin_wy, 1e-12);
  check_nodal(s, "lin_vorticity", 2, lin_wz, 1e-12);
}

static void test_gradients_hex(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 5, false, NULL);
  check_gradients(&s);
  scene_free(&s);
}

static void test_gradients_wedges(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 4, true, NULL);
  check_gradients(&s);
  scene_free(&s);
}

static void test_tensor(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 2, false, NULL);
  double vm = sqrt(13467.0), p = -30.0;
  double mag = sqrt(100.0 * 100 + 20 * 20 + 30 * 30 + 2 * (100 + 25 + 64));
  struct {
    const char *name;
    double v;
  } nodal[] = {{"sn_von_mises", vm}, {"sn_pressure", p}, {"sn_magnitude", mag}, {"sn_xy", 10},
               {"sn_zz", -30}, {"sn_xz", -8}};
  for (size_t k = 0; k < sizeof nodal / sizeof nodal[0]; k++) {
    ins_field *f = get(&s, nodal[k].name, 1);
    assert_int_equal(f->assoc, INS_NODAL);
    for (int64_t i = 0; i < s.b.n_nodes; i++)
      assert_true(fabs(ins_field_nodal_get(f, i, 0) - nodal[k].v) < 1e-12 * fabs(nodal[k].v));
  }
  ins_field *f = get(&s, "stress_von_mises", 1);
  assert_int_equal(f->assoc, INS_ELEMENT);
  for (int64_t e = 0; e < s.nh; e++) assert_true(fabs(ins_field_elem_get(f, 0, e, 0) - vm) < 1e-12 * vm);
  f = get(&s, "stress_pressure", 1);
  for (int64_t e = 0; e < s.nh; e++) assert_true(fabs(ins_field_elem_get(f, 0, e, 0) - p) < 1e-12);
  scene_free(&s);
}

/* Derived values follow the solver's arrays from step to step. */
static void test_cached_per_step(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 3, false, NULL);
  ins_field *f = get(&s, "velocity_magnitude", 1);
  double v0 = ins_field_nodal_get(f, 5, 0);
  for (int64_t i = 0; i < 3 * s.b.n_nodes; i++) s.rot[i] *= 2;
  assert_int_equal(ins_execute(s.ctx, 1, 1.0), INS_OK);
  f = get(&s, "velocity_magnitude", 1);
  assert_true(fabs(ins_field_nodal_get(f, 5, 0) - 2 * v0) < 1e-12);
  f = get(&s, "velocity_vorticity_magnitude", 1);
  assert_true(fabs(ins_field_nodal_get(f, 0, 0) - 2 * two_wmag(&s, 0)) < 1e-12);
  scene_free(&s);
}

static void test_errors(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 2, false, NULL);
  const char *bad[] = {"velocity_von_mises", "stress_vorticity", "sn_x", "nothing_magnitude",
                       "velocity_foo"};
  for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
    ins_field *f;
    assert_int_not_equal(ins_field_resolve(s.ctx, bad[k], &f), INS_OK);
    assert_non_null(strstr(ins_last_error(s.ctx), k == 3 ? "nothing" : bad[k]));
  }
  assert_false(ins_field_known(s.ctx, "velocity_foo"));
  assert_false(ins_field_known(s.ctx, "nothing_q_criterion"));
  assert_true(ins_field_known(s.ctx, "velocity_vorticity_magnitude"));
  scene_free(&s);
}

/* Through the extracts: an isosurface of a derived scalar with derived fields
 * carried.  |u| of the rotation is the distance to the axis times |w|, so the
 * level set is a cylinder; every vertex has the level value. */
static void test_in_extract(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 6, false,
             "  iso: {type: isosurface, field: velocity_magnitude, values: [0.15],\n"
             "        fields: [velocity_vorticity, velocity_helicity]}\n");
  ins_extract *ex = &s.ctx->extracts[0];
  assert_true(ex->pd.npolys > 0);
  ins_array *va = ins_pd_find_point_array(&ex->pd, "velocity_vorticity");
  assert_non_null(va);
  assert_int_equal(va->ncomp, 3);
  for (int64_t i = 0; i < ex->pd.npts; i++)
    for (int c = 0; c < 3; c++) assert_true(fabs(((float *)va->data)[3 * i + c] - 2 * W[c]) < 1e-6);
  assert_non_null(ins_pd_find_point_array(&ex->pd, "velocity_helicity"));
  scene_free(&s);
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_gradients_hex),    cmocka_unit_test(test_gradients_wedges),
      cmocka_unit_test(test_tensor),           cmocka_unit_test(test_cached_per_step),
      cmocka_unit_test(test_errors),           cmocka_unit_test(test_in_extract),
  };
  return TU_MPI_MAIN("/tmp/ins_derive_XXXXXX", out_dir, tests, NULL);
}
