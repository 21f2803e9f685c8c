/* The threshold extract (insitu/threshold.c): selections of a permuted box
 * counted by hand, combined with element failure, and followed incrementally
 * through random field changes. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdlib.h>
#include <unistd.h>

#include "testutil.h"
#include "alloc.h"
#include "context.h"
#include "fields.h"
#include "threshold.h"

static char out_dir[256];

enum { NX = 10, NY = 4, NZ = 5 };
static const double LX = 1.0, LY = 0.8, LZ = 1.5;

typedef struct scene {
  tu_box b;
  double *col;   /* element field: the element's column index i */
  double *xn;    /* nodal field: x */
  uint8_t *act;
  ins_context ctx;
  int blk;
} scene;

static void scene_make(scene *s, const char *extracts) {
  tu_box_make(&s->b, NX, NY, NZ, LX, LY, LZ, 21);
  s->col = malloc((size_t)s->b.n_hex * sizeof *s->col);
  s->xn = malloc((size_t)s->b.n_nodes * sizeof *s->xn);
  s->act = malloc((size_t)s->b.n_hex);
  memset(s->act, 1, (size_t)s->b.n_hex);
  for (int64_t e = 0; e < s->b.n_hex; e++) s->col[e] = (double)((s->b.egid[e] - 1) % NX);
  for (int64_t i = 0; i < s->b.n_nodes; i++) s->xn[i] = s->b.xyz[3 * i];
  char cfg[1024];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", out_dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &s->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(s->ctx));
  assert_int_equal(ins_mesh_set_coords(s->ctx, s->b.n_nodes, INS_FLOAT64, s->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 3, INS_HEX8, s->b.n_hex, INS_INT64, s->b.conn, 0,
                                      &s->blk),
                   INS_OK);
  assert_int_equal(ins_block_set_activity(s->ctx, s->blk, INS_UINT8, s->act), INS_OK);
  assert_int_equal(ins_field_element(s->ctx, "col", s->blk, INS_SCALAR, INS_FLOAT64, s->col),
                   INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "x", INS_SCALAR, INS_FLOAT64, s->xn), INS_OK);
}

static void scene_free(scene *s) {
  assert_int_equal(ins_context_destroy(&s->ctx), INS_OK);
  free(s->col);
  free(s->xn);
  free(s->act);
  tu_box_free(&s->b);
}

static ins_polydata *pd_of(scene *s, const char *name) {
  for (int i = 0; i < s->ctx->n_extracts; i++)
    if (strcmp(s->ctx->extracts[i].name, name) == 0) return &s->ctx->extracts[i].pd;
  fail_msg("no extract %s", name);
  return NULL;
}

static void execute(scene *s, int64_t step) {
  ins_status st = ins_execute(s->ctx, step, (double)step);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s->ctx));
}

/* Surface of an m-column slab of the box: 2(m NY + NY NZ + NZ m) quads. */
static void check_slab(ins_polydata *pd, int m, int extra_quads, double extra_area) {
  double hx = LX / NX, w = m * hx;
  assert_int_equal(pd->npolys, 2 * (m * NY + NY * NZ + NZ * m) + extra_quads);
  double area = 2 * (w * LY + LY * LZ + LZ * w) + extra_area;
  if (fabs(ins_pd_area(pd) - area) > 1e-12 * area)
    fail_msg("area %.15g, expected %.15g", ins_pd_area(pd), area);
}

static void test_element_field_slab(void **state) {
  (void)state;
  scene s;
  scene_make(&s, "  thr: {type: threshold, field: col, range: [2, 4], fields: [col, x]}\n");
  execute(&s, 0);
  ins_polydata *pd = pd_of(&s, "thr");
  check_slab(pd, 3, 0, 0);
  /* the selected region's x range, and its fields */
  ins_array *ca = ins_pd_find_cell_array(pd, "col"), *xa = ins_pd_find_point_array(pd, "x");
  assert_non_null(ca);
  assert_non_null(xa);
  for (int64_t c = 0; c < pd->npolys; c++) {
    float v = ((const float *)ca->data)[c];
    assert_true(v >= 2 && v <= 4);
  }
  for (int64_t p = 0; p < pd->npts; p++) {
    assert_true(pd->pts[3 * p] > 0.2 - 1e-12 && pd->pts[3 * p] < 0.5 + 1e-12);
    assert_true(fabs(((const float *)xa->data)[p] - pd->pts[3 * p]) < 1e-6);
  }
  /* an interior element of the slab fails: a cavity of 6 inward faces */
  int64_t hole = -1;
  for (int64_t e = 0; e < s.b.n_hex; e++)
    if (s.b.egid[e] - 1 == 3 + NX * (1 + NY * 2)) hole = e; /* i=3, j=1, k=2 */
  s.act[hole] = 0;
  execute(&s, 1);
  double hx = LX / NX, hy = LY / NY, hz = LZ / NZ;
  check_slab(pd, 3, 6, 2 * (hx * hy + hy * hz + hz * hx));
  /* the field changes in place: the slab moves and widens (incrementally) */
  for (int64_t e = 0; e < s.b.n_hex; e++) s.col[e] /= 2; /* columns 4..8 now read 2..4 */
  s.act[hole] = 1;
  execute(&s, 2);
  check_slab(pd, 5, 0, 0);
  for (int64_t p = 0; p < pd->npts; p++)
    assert_true(pd->pts[3 * p] > 0.4 - 1e-12 && pd->pts[3 * p] < 0.9 + 1e-12);
  scene_free(&s);
}

static void test_nodal_all_any(void **state) {
  (void)state;
  scene s;
  scene_make(&s, "  all: {type: threshold, field: x, range: [0.25, 0.6]}\n"
                 "  any: {type: threshold, field: x, range: [0.25, 0.6], nodes: any}\n");
  execute(&s, 0);
  check_slab(pd_of(&s, "all"), 3, 0, 0); /* x in [0.3, 0.6] */
  check_slab(pd_of(&s, "any"), 5, 0, 0); /* [0.2, 0.7] */
  scene_free(&s);
}

/* Random field changes and failures: after every step the threshold surface
 * has exactly the faces of a fresh SEVA state on the combined activity. */
static void test_incremental_random(void **state) {
  (void)state;
  scene s;
  scene_make(&s, "  thr: {type: threshold, field: col, range: [0.5, 1.5]}\n");
  uint64_t rs = 99;
  ins_seva_state ref;
  for (int step = 0; step < 40; step++) {
    int nchange = step % 5 == 0 ? (int)s.b.n_hex / 2 : 1 + step % 4;
    for (int c = 0; c < nchange && step > 0; c++) {
      int64_t e = (int64_t)(tu_rand(&rs) % (uint64_t)s.b.n_hex);
      s.col[e] = (double)(tu_rand(&rs) % 3);
      if (tu_rand(&rs) % 4 == 0) s.act[e] = !s.act[e];
    }
    execute(&s, step);
    if (step == 0) assert_int_equal(ins_seva_state_init(&s.ctx->err, &s.ctx->seva, &ref), INS_OK);
    ins_field *f;
    assert_int_equal(ins_field_resolve(s.ctx, "col", &f), INS_OK);
    ins_threshold_select(&s.ctx->mesh, f, 0.5, 1.5, false, s.act, NULL, ref.act, ref.shell_act, NULL, NULL);
    ins_seva_state_full(&s.ctx->seva, &ref);
    assert_int_equal(pd_of(&s, "thr")->npolys, ref.n_visible);
  }
  ins_seva_state_free(&ref);
  scene_free(&s);
}

static void test_config_errors(void **state) {
  (void)state;
  const char *bad[] = {
      "  t: {type: threshold, range: [0, 1]}\n",
      "  t: {type: threshold, field: col}\n",
      "  t: {type: threshold, field: col, range: [2, 1]}\n",
      "  t: {type: threshold, field: col, range: [1]}\n",
      "  t: {type: threshold, field: col, range: [0, 1], nodes: some}\n",
  };
  const char *want[] = {"'field'", "'range'", "low <= high", "range", "nodes"};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    char cfg[512];
    snprintf(cfg, sizeof cfg, "output: {dir: %s}\nextracts:\n%s", out_dir, bad[i]);
    char label[32];
    snprintf(label, sizeof label, "%zu", i);
    TU_CONFIG_REFUSED(MPI_COMM_SELF, cfg, want[i], label);
  }
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_element_field_slab),
      cmocka_unit_test(test_nodal_all_any),
      cmocka_unit_test(test_incremental_random),
      cmocka_unit_test(test_config_errors),
  };
  return TU_MPI_MAIN("/tmp/ins_thr_XXXXXX", out_dir, tests, NULL);
}
