/* output.fsync and output.release_threads: counted, not timed.
 *  - fsync: the fsyncs of a step's extract files, seen through the io seam's
 *    hooks, are there by default and absent with `fsync: false`; the files
 *    are complete either way.
 *  - release_threads: after a step that ran parallel work with 2 threads, the
 *    process has no more threads than before the context existed but the
 *    library's one sleeping helper (the OpenMP workers were joined; the helper
 *    is joined with the context); with `release_threads: false` the OpenMP
 *    worker is still there.  A step with nothing due leaves the caller's team
 *    alone.
 *  - keep_heap: true by default, false when the config says so, and a value
 *    that is not a bool is a config error naming the key. */
#include <dirent.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "alloc.h"
#include "context.h"
#include "io.h"
#include "pool.h"
#include "testutil.h"

static char out_dir[256];

static int n_tasks(void) {
  DIR *d = opendir("/proc/self/task");
  int n = 0;
  if (!d) return -1;
  struct dirent *de;
  while ((de = readdir(d)))
    if (de->d_name[0] != '.') n++;
  closedir(d);
  return n;
}

static long g_fsyncs;
static int count_fsync(void *user, const char *op, const char *path, long nth) {
  (void)user;
  (void)path;
  (void)nth;
  if (!strcmp(op, "fsync")) g_fsyncs++;
  return 0;
}

static ins_context make(tu_box *b, double *f, const char *output_extra, const char *extracts) {
  char cfg[1024];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1, compress: false%s}\nextracts:\n%s",
           out_dir, output_extra, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  o.threads = 2;
  ins_context ctx = NULL;
  int blk;
  assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &ctx), INS_OK);
  assert_int_equal(ins_mesh_set_coords(ctx, b->n_nodes, INS_FLOAT64, b->xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, b->n_hex, INS_INT64, b->conn, 0, &blk),
                   INS_OK);
  assert_int_equal(ins_field_nodal(ctx, "f", INS_SCALAR, INS_FLOAT64, f), INS_OK);
  return ctx;
}

static void test_fsync(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 4, 4, 4, 1, 1, 1, 5);
  double *f = calloc((size_t)b.n_nodes, sizeof *f);
  for (int off = 0; off < 2; off++) {
    ins_context ctx = make(&b, f, off ? ", fsync: false" : "", "  skin: {type: surface}\n");
    ins_io_hooks h = {count_fsync, NULL};
    ins__io_set_hooks(&h);
    g_fsyncs = 0;
    assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
    assert_int_equal(ins_execute(ctx, 1, 0.1), INS_OK);
    ins__io_set_hooks(NULL);
    if (off)
      assert_int_equal(g_fsyncs, 0);
    else
      assert_true(g_fsyncs >= 6); /* .vtp, .pvtp, .pvd of two steps */
    char path[512];
    struct stat sb;
    snprintf(path, sizeof path, "%s/skin_s00000001_r0000.vtp", out_dir);
    if (stat(path, &sb) != 0) { /* the layout may put pieces in a folder of their own */
      snprintf(path, sizeof path, "%s/skin/skin_s00000001_r0000.vtp", out_dir);
      assert_int_equal(stat(path, &sb), 0);
    }
    assert_true(sb.st_size > 1000);
    assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  }
  free(f);
  tu_box_free(&b);
}

static void test_release_threads(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 50, 50, 50, 1, 1, 1, 7); /* big enough for every kernel to go parallel */
  double *f = malloc((size_t)b.n_nodes * sizeof *f);
  for (int64_t i = 0; i < b.n_nodes; i++) f[i] = b.xyz[3 * i] + b.xyz[3 * i + 1];
  for (int keep = 0; keep < 2; keep++) {
    int base = n_tasks();
    ins_context ctx = make(&b, f, keep ? ", release_threads: false" : "",
                           "  iso: {type: isosurface, field: f, values: [0.7], every: 2}\n");
    assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK); /* commit + iso */
    int after_commit = n_tasks();
    assert_int_equal(ins_execute(ctx, 1, 0.1), INS_OK); /* nothing due */
    int after_idle = n_tasks();
    assert_int_equal(ins_execute(ctx, 2, 0.2), INS_OK); /* iso */
    int after_step = n_tasks();
    /* the library's own helper threads (core/pool.c) stay, asleep, while the context
     * exists: the isosurface ran on them (one, at 2 threads) */
    int helpers = ins_pool_helpers();
    assert_true(helpers >= 1);
    if (!keep) {
      assert_int_equal(after_commit, base + helpers);
      assert_int_equal(after_idle, base + helpers);
      assert_int_equal(after_step, base + helpers);
    } else {
      assert_true(after_step > base + helpers); /* the OpenMP worker is still there */
    }
    assert_int_equal(ins_context_destroy(&ctx), INS_OK);
    assert_int_equal(ins_pool_helpers(), 0); /* joined with the last context */
    if (!keep) assert_int_equal(n_tasks(), base);
  }
  free(f);
  tu_box_free(&b);
}

static void test_keep_heap_key(void **state) {
  (void)state;
  char cfg[512];
  const char *extra[3] = {"", ", keep_heap: false", ", keep_heap: 3"};
  for (int k = 0; k < 3; k++) {
    snprintf(cfg, sizeof cfg, "output: {dir: %s%s}\n", out_dir, extra[k]);
    ins_options o = {0};
    o.config_text = cfg;
    ins_context ctx = NULL;
    ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &ctx);
    if (k < 2) {
      assert_int_equal(st, INS_OK);
      assert_int_equal(ctx->keep_heap, k == 0);
    } else {
      assert_int_equal(st, INS_ERR_CONFIG);
      assert_non_null(strstr(ins_last_error(ctx), "keep_heap"));
    }
    ins_context_destroy(&ctx);
  }
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_fsync),
      cmocka_unit_test(test_release_threads),
      cmocka_unit_test(test_keep_heap_key),
  };
  return TU_MPI_MAIN("/tmp/ins_policies_XXXXXX", out_dir, tests, NULL);
}
