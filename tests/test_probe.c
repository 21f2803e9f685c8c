/* Tests of insitu/probe.c: the periodogram kernel (uneven sampling), the
 * `probes` extract through the public API (CSV rows written as the run goes,
 * values at nodes, elements and points, the measured frequency, the aliasing
 * warning), and the Strouhal number of the mock solver's `flow` problem. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>
#include <math.h>
#include <unistd.h>

#include "context.h"
#include "probes.h"
#include "periodogram.h"
#include "testutil.h"

static char out_dir[256];

/* ---------------------------------------------------------------- kernel */

/* A sine of frequency 0.21 sampled at uneven steps over 10 periods, with a
 * mean, a trend and a weaker second tone: the peak is found to 0.1%. */
static void test_frequency_uneven(void **state) {
  (void)state;
  uint64_t st = 9;
  enum { N = 480 };
  double t[N], y[N], tt = 0.0;
  for (int i = 0; i < N; i++) {
    t[i] = tt;
    y[i] = 3.0 + 0.05 * tt + sin(2 * M_PI * 0.21 * tt + 0.4) + 0.3 * sin(2 * M_PI * 0.55 * tt);
    tt += 0.1 * (0.5 + tu_rand01(&st));
  }
  double f, p;
  ins_err e = {0};
  assert_int_equal(ins_probe_frequency(&e, t, y, N, &f, &p), INS_OK);
  assert_true(fabs(f - 0.21) < 0.21e-3);
  assert_true(p > 0.5);
  /* Few periods (2.5) still give the frequency to 1%. */
  for (int i = 0; i < N; i++) {
    t[i] = 12.0 * i / N;
    y[i] = cos(2 * M_PI * 0.21 * t[i]);
  }
  assert_int_equal(ins_probe_frequency(&e, t, y, N, &f, &p), INS_OK);
  assert_true(fabs(f - 0.21) < 0.21e-2);
  /* Too few samples, constant signals: errors, not garbage. */
  assert_int_equal(ins_probe_frequency(&e, t, y, 5, &f, &p), INS_ERR_STATE);
  for (int i = 0; i < N; i++) y[i] = 1.0;
  assert_int_equal(ins_probe_frequency(&e, t, y, N, &f, &p), INS_ERR_STATE);
}

/* ---------------------------------------------------------------- extract */

#define FREQ 0.25

typedef struct run {
  tu_box b;
  double *p, *u, *ef;
  ins_context ctx;
  int blk;
} run;

/* Nodal p = (1 + x) sin(2 pi f t), nodal u = (x, t, 0), element e = 10 * gid. */
static void fill(run *r, double t) {
  for (int64_t i = 0; i < r->b.n_nodes; i++) {
    const double *x = r->b.xyz + 3 * i;
    r->p[i] = (1 + x[0]) * sin(2 * M_PI * FREQ * t);
    r->u[3 * i] = x[0];
    r->u[3 * i + 1] = t;
    r->u[3 * i + 2] = 0;
  }
}

static void run_make(run *r, const char *extract) {
  tu_box_make(&r->b, 4, 3, 2, 4.0, 3.0, 2.0, 5);
  r->p = malloc((size_t)r->b.n_nodes * sizeof *r->p);
  r->u = malloc((size_t)(3 * r->b.n_nodes) * sizeof *r->u);
  r->ef = malloc((size_t)r->b.n_hex * sizeof *r->ef);
  for (int64_t e = 0; e < r->b.n_hex; e++) r->ef[e] = 10.0 * (double)r->b.egid[e];
  fill(r, 0);
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", out_dir, extract);
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &r->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(r->ctx));
  ins_context c = r->ctx;
  assert_int_equal(ins_mesh_set_coords(c, r->b.n_nodes, INS_FLOAT64, r->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(c, INS_INT64, r->b.gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_HEX8, r->b.n_hex, INS_INT64, r->b.conn, 0, &r->blk),
                   INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(c, r->blk, INS_INT64, r->b.egid), INS_OK);
  assert_int_equal(ins_field_nodal(c, "p", INS_SCALAR, INS_FLOAT64, r->p), INS_OK);
  assert_int_equal(ins_field_nodal(c, "u", INS_VECTOR, INS_FLOAT64, r->u), INS_OK);
  assert_int_equal(ins_field_element(c, "e", r->blk, INS_SCALAR, INS_FLOAT64, r->ef), INS_OK);
}

static void run_free(run *r) {
  assert_int_equal(ins_context_destroy(&r->ctx), INS_OK);
  free(r->p);
  free(r->u);
  free(r->ef);
  tu_box_free(&r->b);
}

static int count_lines(const char *path) {
  FILE *f = fopen(path, "r");
  if (!f) return -1;
  int n = 0, c;
  while ((c = fgetc(f)) != EOF) n += c == '\n';
  fclose(f);
  return n;
}

/* Node 7 of the structured box (i = 2, j = 1, k = 0: x = 2), element gid 6
 * (i = 1, j = 1, k = 0), point (1.5, 0.5, 1.25).  Rows appear as the run goes,
 * with the exact values; the frequency of p is FREQ. */
static void test_probe_extract(void **state) {
  (void)state;
  run r;
  run_make(&r, "  wake:\n"
               "    type: probes\n"
               "    fields: [p, u, e]\n"
               "    nodes: [7]\n"
               "    elements: [6]\n"
               "    points: [[1.5, 0.5, 1.25]]\n");
  char path[512];
  snprintf(path, sizeof path, "%s/wake.csv", out_dir);
  const double dt = 0.1;
  for (int s = 0; s < 200; s++) {
    double t = dt * s;
    fill(&r, t);
    ins_status st = ins_execute(r.ctx, s, t);
    if (st != INS_OK) fail_msg("execute: %s", ins_last_error(r.ctx));
    if (s == 9) assert_int_equal(count_lines(path), 11); /* header + 10 rows, already on disk */
  }
  assert_int_equal(count_lines(path), 201);
  /* Last row: step 199, t = 19.9. Columns: per probe p, u_x, u_y, u_z, e. */
  FILE *f = fopen(path, "r");
  assert_non_null(f);
  char line[4096], last[4096] = "";
  assert_non_null(fgets(line, sizeof line, f));
  assert_string_equal(line, "step,time,p0_p,p0_u_x,p0_u_y,p0_u_z,p0_e,p1_p,p1_u_x,p1_u_y,p1_u_z,"
                            "p1_e,p2_p,p2_u_x,p2_u_y,p2_u_z,p2_e\n");
  while (fgets(line, sizeof line, f)) snprintf(last, sizeof last, "%s", line);
  fclose(f);
  double v[17];
  char *q = last;
  for (int k = 0; k < 17; k++) {
    v[k] = strtod(q, &q);
    if (*q == ',') q++;
  }
  double t = 19.9, s = sin(2 * M_PI * FREQ * t);
  assert_true(v[0] == 199 && fabs(v[1] - t) < 1e-12);
  /* node at x = 2 */
  assert_true(fabs(v[2] - 3 * s) < 1e-12 && fabs(v[3] - 2) < 1e-12 && fabs(v[4] - t) < 1e-12);
  assert_true(isnan(v[6])); /* an element field has no value at a node */
  /* element 6: centre x = 1.5 */
  assert_true(fabs(v[7] - 2.5 * s) < 1e-12 && fabs(v[8] - 1.5) < 1e-12 && fabs(v[11] - 60) < 1e-12);
  /* point (1.5, 0.5, 1.25): element gid 1 + 1 + 4*0 + 12*1 = 14 */
  assert_true(fabs(v[12] - 2.5 * s) < 1e-12 && fabs(v[13] - 1.5) < 1e-12 &&
              fabs(v[16] - 140) < 1e-12);
  double hz;
  assert_int_equal(ins_get_probe_frequency(r.ctx, "wake", 0, &hz), INS_OK);
  assert_true(fabs(hz - FREQ) < 1e-3 * FREQ);
  assert_int_equal(ins_get_probe_frequency(r.ctx, "wake", 10, &hz), INS_OK);
  assert_true(fabs(hz - FREQ) < 1e-3 * FREQ);
  assert_int_equal(ins_get_probe_frequency(r.ctx, "wake", 15, &hz), INS_ERR_ARG);
  assert_int_equal(ins_get_probe_frequency(r.ctx, "nope", 0, &hz), INS_ERR_ARG);
  ins_extract *ex = &r.ctx->extracts[0];
  assert_int_equal(ins_probe_check_aliasing(ex), 0); /* 40 samples per period */
  run_free(&r);
  snprintf(path, sizeof path, "%s/wake_frequency.csv", out_dir);
  assert_int_equal(count_lines(path), 1 + 3); /* only p oscillates: the rest has no frequency */
}

/* Sampled every 3 steps of 0.5 (a period of 4 gets 2.7 samples): the
 * aliasing check fires; every step of 0.1 it stays quiet (above). */
static void test_aliasing(void **state) {
  (void)state;
  run r;
  run_make(&r, "  slow:\n"
               "    type: probes\n"
               "    every: 3\n"
               "    fields: [p]\n"
               "    nodes: [7]\n");
  for (int s = 0; s < 300; s++) {
    double t = 0.5 * s;
    fill(&r, t);
    assert_int_equal(ins_execute(r.ctx, s, t), INS_OK);
  }
  assert_int_equal(ins_probe_check_aliasing(&r.ctx->extracts[0]), 1);
  run_free(&r);
}

static void test_config_errors(void **state) {
  (void)state;
  static const char *bad[][2] = {
      {"  a: {type: probes, nodes: [1]}\n", "need 'fields'"},
      {"  a: {type: probes, fields: [p]}\n", "'points', 'nodes' or 'elements'"},
      {"  a: {type: probes, fields: [p], nodes: [x1]}\n", "global id"},
      {"  a: {type: probes, fields: [p], points: [[1, 2]]}\n", "[x, y, z]"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    char cfg[1024];
    snprintf(cfg, sizeof cfg, "extracts:\n%s", bad[i][0]);
    char label[32];
    snprintf(label, sizeof label, "%zu", i);
    TU_CONFIG_REFUSED(MPI_COMM_WORLD, cfg, bad[i][1], label);
  }
}

/* ---------------------------------------------------------------- flow */

/* The mock solver's `flow` problem is built with St = 0.21 (U = D = 1): a
 * probe on the wake centre line measures the cross-stream velocity's
 * frequency; it must be 0.21 within 2%. */
static void test_flow_strouhal(void **state) {
  (void)state;
  const char *build = getenv("INS_BUILD_ROOT");
  char exe[512], cfgp[512], cmd[2048], path[600];
  snprintf(exe, sizeof exe, "%s/mock_solver/mock_solver", build ? build : ".");
  if (access(exe, X_OK) != 0) skip();
  snprintf(cfgp, sizeof cfgp, "%s/flow_probe.yaml", out_dir);
  FILE *f = fopen(cfgp, "w");
  assert_non_null(f);
  fprintf(f, "output: {dir: %s/flow, every: 1000}\n"
             "extracts:\n"
             "  wake:\n"
             "    type: probes\n"
             "    fields: [velocity]\n"
             "    points: [[4.0, 0.0, 1.0]]\n",
          out_dir);
  fclose(f);
  snprintf(cmd, sizeof cmd,
           "%s --problem flow --elements 6000 --steps 400 --config %s --out %s/flow --quiet "
           "> %s/flow.log 2>&1",
           exe, cfgp, out_dir, out_dir);
  if (system(cmd) != 0) fail_msg("mock_solver failed: %s", cmd);
  snprintf(path, sizeof path, "%s/flow/wake_frequency.csv", out_dir);
  f = fopen(path, "r");
  if (!f) fail_msg("no %s", path);
  char line[512];
  double st = -1;
  while (fgets(line, sizeof line, f))
    if (strncmp(line, "p0_velocity_y,", 14) == 0) st = strtod(line + 14, NULL);
  fclose(f);
  if (!(fabs(st - 0.21) < 0.02 * 0.21)) fail_msg("measured St = %g, built with 0.21", st);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_probe_%d", (int)getpid());
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_frequency_uneven), cmocka_unit_test(test_probe_extract),
      cmocka_unit_test(test_aliasing),         cmocka_unit_test(test_config_errors),
      cmocka_unit_test(test_flow_strouhal),
  };
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
  if (system(cmd) != 0) r++;
  MPI_Finalize();
  return r;
}
