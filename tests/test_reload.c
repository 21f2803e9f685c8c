/* Reloading the config during a run, at 1, 2 and 4 ranks: ins_context_reconfigure
 * (valid, then invalid, then valid) and output.reload (the config file
 * rewritten mid-run) change the outputs at the right steps, the invalid one is
 * refused with file:line:col and changes nothing, and the unchanged extract's
 * series goes on without a gap. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include "context.h"
#include "testutil.h"

static int rank, size;

typedef struct part_mesh {
  int64_t nn, ne;
  double *xyz;
  int64_t *conn, *gid;
} part_mesh;

/* An nx*ny*nz box split in x-slabs over the ranks. */
static void make_part(part_mesh *p, int nx, int ny, int nz) {
  tu_box b;
  tu_box_make(&b, nx, ny, nz, 2.0, 1.0, 0.5, 0);
  int64_t *g2l = malloc((size_t)b.n_nodes * sizeof *g2l);
  for (int64_t i = 0; i < b.n_nodes; i++) g2l[i] = -1;
  p->xyz = malloc((size_t)(3 * b.n_nodes) * sizeof(double));
  p->conn = malloc((size_t)(8 * b.n_hex + 8) * sizeof(int64_t));
  p->gid = malloc((size_t)(b.n_nodes + 1) * sizeof(int64_t));
  p->nn = p->ne = 0;
  for (int64_t e = 0; e < b.n_hex; e++) {
    int i = (int)((b.egid[e] - 1) % nx);
    if (i < nx * rank / size || i >= nx * (rank + 1) / size) continue;
    for (int j = 0; j < 8; j++) {
      int64_t l = b.conn[8 * e + j];
      if (g2l[l] < 0) {
        g2l[l] = p->nn;
        memcpy(p->xyz + 3 * p->nn, b.xyz + 3 * l, 3 * sizeof(double));
        p->gid[p->nn++] = b.gid[l];
      }
      p->conn[8 * p->ne + j] = g2l[l];
    }
    p->ne++;
  }
  free(g2l);
  tu_box_free(&b);
}

static void setup_mesh(ins_context ctx, part_mesh *p) {
  int blk;
  assert_int_equal(ins_mesh_set_coords(ctx, p->nn, INS_FLOAT64, p->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(ctx, INS_INT64, p->gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, p->ne, INS_INT64, p->conn, 0, &blk),
                   INS_OK);
}

/* Steps listed in DIR/NAME.pvd (rank 0), in order; returns the count. */
static int pvd_steps(const char *dir, const char *name, int64_t *steps, int max) {
  char path[512];
  snprintf(path, sizeof path, "%s/%s.pvd", dir, name);
  FILE *f = fopen(path, "r");
  if (!f) return -1;
  char line[1024];
  int n = 0;
  while (fgets(line, sizeof line, f)) {
    char *s = strstr(line, "_s");
    char *q = strstr(line, ".pvtp");
    if (!s || !q || n == max) continue;
    steps[n++] = strtoll(s + 2, NULL, 10);
  }
  fclose(f);
  return n;
}

static const char *A = "output: {dir: DIR, every: 1}\n"
                       "extracts:\n"
                       "  skin: {type: surface}\n";
static const char *B = "output: {dir: DIR, every: 1}\n"
                       "extracts:\n"
                       "  skin: {type: surface}\n"
                       "  skin2: {type: surface, every: 2}\n";
static const char *BAD = "output: {dir: DIR, every: 1}\n"
                         "extracts:\n"
                         "  skin: {type: surface}\n"
                         "  skin2: {type: surface, colour: red}\n";

static char *with_dir(const char *t, const char *dir) {
  static char buf[4][1024];
  static int k;
  char *out = buf[k++ % 4];
  const char *at = strstr(t, "DIR");
  snprintf(out, 1024, "%.*s%s%s", (int)(at - t), t, dir, at + 3);
  return out;
}

static void reconfigure_mid_run(void **state) {
  (void)state;
  const char *dir = "reload_test_api";
  part_mesh p;
  make_part(&p, 8, 3, 2);
  ins_options o = {0};
  o.config_text = with_dir(A, dir);
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  setup_mesh(ctx, &p);
  for (int s = 0; s < 30; s++) {
    if (s == 10) assert_int_equal(ins_context_reconfigure(ctx, with_dir(B, dir)), INS_OK);
    if (s == 15) {
      assert_int_equal(ins_context_reconfigure(ctx, with_dir(BAD, dir)), INS_ERR_CONFIG);
      const char *m = ins_last_error(ctx);
      assert_non_null(strstr(m, "<reconfigure>:4:26: extracts.skin2.colour: unknown key"));
      assert_int_equal(ctx->n_extracts, 2); /* the old config stays */
    }
    if (s == 20) assert_int_equal(ins_context_reconfigure(ctx, with_dir(A, dir)), INS_OK);
    assert_int_equal(ins_execute(ctx, s, 0.1 * s), INS_OK);
  }
  ins_stats st;
  assert_int_equal(ins_get_stats(ctx, &st), INS_OK);
  assert_int_equal(st.reloads, 2);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    int64_t steps[64];
    assert_int_equal(pvd_steps(dir, "skin", steps, 64), 30);
    for (int s = 0; s < 30; s++) assert_int_equal(steps[s], s); /* continuous */
    assert_int_equal(pvd_steps(dir, "skin2", steps, 64), 5);
    for (int k = 0; k < 5; k++) assert_int_equal(steps[k], 10 + 2 * k);
  }
  free(p.xyz);
  free(p.conn);
  free(p.gid);
}

static void write_file(const char *path, const char *text) {
  char tmp[600];
  snprintf(tmp, sizeof tmp, "%s.tmp", path);
  FILE *f = fopen(tmp, "w");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
  assert_int_equal(rename(tmp, path), 0);
}

/* output.reload: rank 0 rewrites the file at steps 5 (valid), 10 (invalid) and
 * 15 (valid); the change is seen at the next step. */
static void reload_file(void **state) {
  (void)state;
  const char *dir = "reload_test_file";
  char path[256];
  snprintf(path, sizeof path, "reload_test_%d.yaml", size);
  const char *a = "output: {dir: reload_test_file, every: 1, reload: true}\n"
                  "extracts: {skin: {type: surface}}\n";
  const char *b = "output: {dir: reload_test_file, every: 1, reload: true}\n"
                  "extracts: {skin: {type: surface}, skin3: {type: surface, every: 3}}\n";
  const char *bad = "output: {dir: reload_test_file, every: 1, reload: true}\n"
                    "extracts: {skin: {type: surface}, skin3: {type: surfac}}\n";
  if (rank == 0) write_file(path, a);
  MPI_Barrier(MPI_COMM_WORLD);
  part_mesh p;
  make_part(&p, 8, 3, 2);
  ins_options o = {0};
  o.config_path = path;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  setup_mesh(ctx, &p);
  for (int s = 0; s < 24; s++) {
    if (rank == 0 && (s == 5 || s == 10 || s == 15)) {
      struct timespec ts = {0, 20000000}; /* a later modification time */
      nanosleep(&ts, NULL);
      write_file(path, s == 5 ? b : s == 10 ? bad : a);
    }
    assert_int_equal(ins_execute(ctx, s, 0.1 * s), INS_OK);
    if (s == 5 || s == 10) assert_int_equal(ctx->n_extracts, 2);
    if (s == 15) assert_int_equal(ctx->n_extracts, 1);
  }
  ins_stats st;
  assert_int_equal(ins_get_stats(ctx, &st), INS_OK);
  assert_int_equal(st.reloads, 2);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    int64_t steps[64];
    assert_int_equal(pvd_steps(dir, "skin", steps, 64), 24);
    for (int s = 0; s < 24; s++) assert_int_equal(steps[s], s);
    /* skin3 from step 5 to 14 at its cadence: 6, 9, 12 */
    assert_int_equal(pvd_steps(dir, "skin3", steps, 64), 3);
    assert_int_equal(steps[0], 6);
    assert_int_equal(steps[1], 9);
    assert_int_equal(steps[2], 12);
    unlink(path);
  }
  free(p.xyz);
  free(p.conn);
  free(p.gid);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(reconfigure_mid_run),
      cmocka_unit_test(reload_file),
  };
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Finalize();
  return r;
}
