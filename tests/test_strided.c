/* Views with any byte stride (insitu.h: ins_mesh_set_coords_strided,
 * ins_field_nodal_strided): the node coordinates and fields of an array of
 * structs (x, y, z, p, T and a velocity per node), read in place, give extract
 * files byte-identical to those of packed copies -- forwards, and with a
 * negative stride over the records stored in reverse order.  Bad strides are
 * refused with a message. */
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

#include "insitu.h"
#include "testutil.h"

static char out_dir[256];

typedef struct node {
  double x, y, z, p, T;
  double u[3];
  int32_t tag; /* something else in the record */
} node;

static const char *extracts =
    "  skin: {type: surface, fields: [p, T, u]}\n"
    "  iso: {type: isosurface, field: p, values: [1.5], fields: [T, u]}\n"
    "  cut: {type: cutplane, point: [1.3, 0, 0], normal: [1, 0.2, 0], fields: [p, u]}\n"
    "  arrows: {type: vector_grid, vector: u, plane: {origin: [0.1, 0.1, 0.5], u: [3.8, 0, 0],"
    " v: [0, 2.8, 0]}, dims: [7, 5], fields: [T]}\n"
    "  probe: {type: probes, fields: [p, T, u], points: [[1.5, 0.5, 1.25], [3.1, 2.2, 0.3]]}\n";

static void values(const double *x, double t, double *p, double *T, double u[3]) {
  *p = x[0] + 0.5 * x[1] * x[2] + t;
  *T = 300 + x[1] * x[1] - t;
  u[0] = x[1];
  u[1] = -x[0] + t;
  u[2] = 0.1 * x[2];
}

/* mode 0: packed copies; 1: records forwards; 2: records in reverse order
 * (negative stride). */
static void run(const tu_box *b, int mode, const char *dir) {
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context c = NULL;
  if (ins_context_create_ext(MPI_COMM_WORLD, &o, &c) != INS_OK)
    fail_msg("context: %s", ins_last_error(c));
  int64_t n = b->n_nodes;
  double *xyz = malloc((size_t)n * 3 * sizeof *xyz), *p = malloc((size_t)n * sizeof *p),
         *T = malloc((size_t)n * sizeof *T), *u = malloc((size_t)n * 3 * sizeof *u);
  node *rec = calloc((size_t)n, sizeof *rec);
  node *first = mode == 2 ? &rec[n - 1] : &rec[0]; /* record of node 0 */
  int64_t st = mode == 2 ? -(int64_t)sizeof(node) : (int64_t)sizeof(node);
  for (int64_t i = 0; i < n; i++) {
    node *r = (node *)((char *)first + i * st);
    memcpy(xyz + 3 * i, b->xyz + 3 * i, 3 * sizeof(double));
    r->x = b->xyz[3 * i], r->y = b->xyz[3 * i + 1], r->z = b->xyz[3 * i + 2];
    r->tag = -1;
  }
  if (mode == 0)
    assert_int_equal(ins_mesh_set_coords(c, n, INS_FLOAT64, xyz), INS_OK);
  else
    assert_int_equal(ins_mesh_set_coords_strided(c, n, INS_FLOAT64, &first->x, st), INS_OK);
  int blk;
  assert_int_equal(ins_mesh_set_global_node_ids(c, INS_INT64, b->gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_HEX8, b->n_hex, INS_INT64, b->conn, 0, &blk),
                   INS_OK);
  if (mode == 0) {
    assert_int_equal(ins_field_nodal(c, "p", INS_SCALAR, INS_FLOAT64, p), INS_OK);
    assert_int_equal(ins_field_nodal(c, "T", INS_SCALAR, INS_FLOAT64, T), INS_OK);
    assert_int_equal(ins_field_nodal(c, "u", INS_VECTOR, INS_FLOAT64, u), INS_OK);
  } else {
    assert_int_equal(ins_field_nodal_strided(c, "p", INS_SCALAR, INS_FLOAT64, &first->p, st),
                     INS_OK);
    assert_int_equal(ins_field_nodal_strided(c, "T", INS_SCALAR, INS_FLOAT64, &first->T, st),
                     INS_OK);
    assert_int_equal(ins_field_nodal_strided(c, "u", INS_VECTOR, INS_FLOAT64, first->u, st),
                     INS_OK);
  }
  for (int s = 0; s < 3; s++) {
    double t = 0.25 * s;
    for (int64_t i = 0; i < n; i++) {
      node *r = (node *)((char *)first + i * st);
      values(b->xyz + 3 * i, t, &p[i], &T[i], u + 3 * i);
      r->p = p[i], r->T = T[i];
      memcpy(r->u, u + 3 * i, sizeof r->u);
    }
    if (ins_execute(c, s, t) != INS_OK) fail_msg("execute: %s", ins_last_error(c));
  }
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  free(xyz), free(p), free(T), free(u), free(rec);
}

static int count_files(const char *dir) {
  char cmd[600];
  snprintf(cmd, sizeof cmd, "find %s -type f | wc -l", dir);
  FILE *f = popen(cmd, "r");
  int n = -1;
  if (f) {
    if (fscanf(f, "%d", &n) != 1) n = -1;
    pclose(f);
  }
  return n;
}

static void test_same_files(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 4, 3, 2, 4.0, 3.0, 2.0, 7);
  char d0[300], d1[300], d2[300], cmd[1300];
  snprintf(d0, sizeof d0, "%s/packed", out_dir);
  snprintf(d1, sizeof d1, "%s/strided", out_dir);
  snprintf(d2, sizeof d2, "%s/reversed", out_dir);
  run(&b, 0, d0);
  run(&b, 1, d1);
  run(&b, 2, d2);
  /* 5 extracts: 4 series (.pvd + 3 steps, .vtp or .pvtp pieces) and a CSV */
  int nf = count_files(d0);
  assert_true(nf >= 4 * 4 + 1);
  assert_int_equal(count_files(d1), nf);
  assert_int_equal(count_files(d2), nf);
  snprintf(cmd, sizeof cmd, "diff -r %s %s && diff -r %s %s", d0, d1, d0, d2);
  assert_int_equal(system(cmd), 0);
  /* not an empty comparison: the probe CSV has a header and 3 rows */
  snprintf(cmd, sizeof cmd, "test $(wc -l < %s/probe.csv) -eq 4", d1);
  assert_int_equal(system(cmd), 0);
  tu_box_free(&b);
}

static void test_bad_strides(void **state) {
  (void)state;
  ins_context c = NULL;
  assert_int_equal(ins_context_create(MPI_COMM_WORLD, NULL, &c), INS_OK);
  node rec[4];
  memset(rec, 0, sizeof rec);
  assert_int_equal(ins_mesh_set_coords_strided(c, 4, INS_FLOAT64, &rec[0].x, 16), INS_ERR_ARG);
  assert_non_null(strstr(ins_last_error(c), "shorter than the 3 coordinates"));
  assert_int_equal(ins_mesh_set_coords_strided(c, 4, INS_FLOAT64, &rec[0].x, 44), INS_ERR_ARG);
  assert_non_null(strstr(ins_last_error(c), "multiples of the value size"));
  assert_int_equal(ins_mesh_set_coords_strided(c, 4, INS_INT32, &rec[0].x, 0), INS_ERR_ARG);
  assert_int_equal(ins_mesh_set_coords_strided(c, 4, INS_FLOAT64, &rec[0].x, 0), INS_OK);
  assert_int_equal(ins_mesh_set_coords_strided(c, 4, INS_FLOAT64, &rec[0].x, sizeof(node)),
                   INS_OK);
  assert_int_equal(ins_field_nodal_strided(c, "u", INS_VECTOR, INS_FLOAT64, rec[0].u, 16),
                   INS_ERR_ARG);
  assert_non_null(strstr(ins_last_error(c), "'u'"));
  assert_int_equal(
      ins_field_nodal_strided(c, "p", INS_SCALAR, INS_FLOAT64, (char *)&rec[0].p + 4, sizeof(node)),
      INS_ERR_ARG);
  assert_int_equal(ins_field_nodal_strided(c, "p", INS_SCALAR, INS_FLOAT64, NULL, sizeof(node)),
                   INS_ERR_ARG);
  assert_int_equal(ins_field_nodal_strided(c, "p", INS_SCALAR, INS_FLOAT64, &rec[0].p,
                                           sizeof(node)),
                   INS_OK);
  assert_int_equal(ins_context_destroy(&c), INS_OK);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_strided_%d", (int)getpid());
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_same_files),
      cmocka_unit_test(test_bad_strides),
  };
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
  if (system(cmd) != 0) r++;
  MPI_Finalize();
  return r;
}
