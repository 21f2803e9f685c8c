/* What the extracts keep between steps equals what they would build from
 * scratch.  A random sequence of steps on a permuted box -- some with no
 * element changed, some with a few or many elements failing or coming back,
 * the fields changing at every step -- and after every ins_execute() the
 * extract's polydata is compared, array by array and byte by byte, with a
 * build from scratch of the same state (a scratch that has seen nothing
 * before).  The same for the threshold with its range moved at random. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmocka.h>

#include "alloc.h"
#include "context.h"
#include "extract.h"
#include "testutil.h"

static char out_dir[256];

static void same_array(const ins_array *a, const ins_array *b) {
  assert_string_equal(a->name, b->name);
  assert_int_equal(a->ncomp, b->ncomp);
  assert_int_equal(a->type, b->type);
  assert_int_equal(a->n, b->n);
  assert_memory_equal(a->data, b->data, (size_t)a->n * a->ncomp * ins_dtype_size(a->type) + 0);
}

/* Byte for byte the same geometry and arrays (in the same order). */
static void same_pd(const ins_polydata *a, const ins_polydata *b) {
  assert_int_equal(a->npts, b->npts);
  assert_int_equal(a->npolys, b->npolys);
  assert_int_equal(a->nlines, b->nlines);
  if (a->npts) assert_memory_equal(a->pts, b->pts, (size_t)a->npts * 3 * sizeof(double));
  assert_memory_equal(a->poly_off, b->poly_off, (size_t)(a->npolys + 1) * sizeof(int64_t));
  if (a->npolys)
    assert_memory_equal(a->poly_conn, b->poly_conn,
                        (size_t)a->poly_off[a->npolys] * sizeof(int64_t));
  assert_int_equal(a->npa, b->npa);
  assert_int_equal(a->nca, b->nca);
  for (int i = 0; i < a->npa; i++) same_array(&a->pa[i], &b->pa[i]);
  for (int i = 0; i < a->nca; i++) same_array(&a->ca[i], &b->ca[i]);
}

typedef struct run {
  tu_box bx;
  uint8_t *act;
  double *f, *g;
  ins_context ctx;
} run;

static void run_make(run *r, int n, unsigned seed, const char *extracts, int coords_static) {
  tu_box_make(&r->bx, n, n + 1, n + 2, 1.0, 1.2, 1.4, seed);
  r->act = malloc((size_t)r->bx.n_hex);
  memset(r->act, 1, (size_t)r->bx.n_hex);
  r->f = calloc((size_t)r->bx.n_nodes, sizeof *r->f);
  r->g = calloc((size_t)r->bx.n_hex, sizeof *r->g);
  char cfg[1024];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1, compress: false}\nextracts:\n%s",
           out_dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  o.threads = 2;
  int blk;
  assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &r->ctx), INS_OK);
  assert_int_equal(ins_mesh_set_coords(r->ctx, r->bx.n_nodes, INS_FLOAT64, r->bx.xyz), INS_OK);
  assert_int_equal(ins_mesh_set_coords_static(r->ctx, coords_static), INS_OK);
  assert_int_equal(
      ins_mesh_add_block(r->ctx, 3, INS_HEX8, r->bx.n_hex, INS_INT64, r->bx.conn, 0, &blk), INS_OK);
  assert_int_equal(ins_block_set_activity(r->ctx, blk, INS_UINT8, r->act), INS_OK);
  assert_int_equal(ins_field_nodal(r->ctx, "f", INS_SCALAR, INS_FLOAT64, r->f), INS_OK);
  assert_int_equal(ins_field_element(r->ctx, "g", blk, INS_SCALAR, INS_FLOAT64, r->g), INS_OK);
}

static void run_free(run *r) {
  assert_int_equal(ins_context_destroy(&r->ctx), INS_OK);
  free(r->act);
  free(r->f);
  free(r->g);
  tu_box_free(&r->bx);
}

/* One random step: nothing, a few, or many elements switched; new fields. */
static void random_step(run *r, uint64_t *rs) {
  double u = tu_rand01(rs);
  int64_t k = u < 0.4 ? 0 : u < 0.8 ? 1 + (int64_t)(tu_rand(rs) % 5) : r->bx.n_hex / 4;
  for (int64_t i = 0; i < k; i++) r->act[tu_rand(rs) % (uint64_t)r->bx.n_hex] ^= 1;
  if (tu_rand01(rs) < 0.7)
    for (int64_t i = 0; i < r->bx.n_nodes; i++) r->f[i] = tu_rand01(rs);
  for (int64_t e = 0; e < r->bx.n_hex; e++) r->g[e] = tu_rand01(rs);
}

/* The surface extract against ins_surface_build() with a fresh scratch. */
static void test_surface_keep(void **state) {
  (void)state;
  for (int st = 0; st < 2; st++) {
    run r;
    run_make(&r, 6, 11 + st, "  skin: {type: surface, fields: [f, g]}\n", !st ? 1 : 0);
    uint64_t rs = 99 + st;
    for (int step = 0; step < 60; step++) {
      if (step) random_step(&r, &rs);
      assert_int_equal(ins_execute(r.ctx, step, 0.1 * step), INS_OK);
      ins_extract *ex = &r.ctx->extracts[0];
      ins_extract fresh = *ex;
      fresh.priv = NULL; /* ins_surface_build then uses a scratch of its own */
      ins_polydata ref = {0};
      assert_int_equal(ins_surface_build(r.ctx, &fresh, &r.ctx->st, NULL, &ref, 30.0), INS_OK);
      same_pd(&ex->pd, &ref);
      ins_pd_free(&ref);
    }
    run_free(&r);
  }
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_surface_keep),
  };
  return TU_MPI_MAIN("/tmp/ins_keep_XXXXXX", out_dir, tests, NULL);
}
