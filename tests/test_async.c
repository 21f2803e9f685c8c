/* The asynchronous writer (output.async) and the reuse of unchanged files, at
 * 1, 2 and 4 ranks, through the public API on a slab-partitioned hex box:
 *  - async and sync runs of the same steps write byte-identical trees (every
 *    .vtp, .pvtp and .pvd; the .pvd of async is complete after destroy);
 *  - the `edges` extract of the fixed mesh (coordinates declared static, no
 *    fields) writes its files once: the .pvd lists every step with the files
 *    of step 0, and a change of activity writes new files;
 *  - an I/O failure of one step on one rank in async mode is reported by the
 *    next ins_execute (INS_ERR_IO naming the file there, INS_ERR_REMOTE
 *    elsewhere), the step is left out of the series, nothing half-written
 *    remains, and the other steps are listed;
 *  - output.overlap (the output steps on a library thread, on a copy of the
 *    solver's arrays): the same trees as synchronous runs although the test
 *    scribbles over every array the moment ins_execute returns, as a solver
 *    computing its next step in place would (a missing copy shows as NaN
 *    fields and vanished elements); a failure inside an overlapped step on one
 *    rank comes back from the next ins_execute on every rank, naming the step,
 *    and the step after is fine; a failure in the last step comes back from
 *    ins_context_destroy. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <sys/stat.h>
#include <unistd.h>

#include "alloc.h"
#include "io.h"
#include "render.h"

static int rank, size;
static char root[256];

enum { NX = 8, NY = 3, NZ = 2, STEPS = 6 };

typedef struct slab {
  int64_t nn, ne;
  double *xyz;
  int64_t *conn, *gid, *egid;
  double *p;
  double *vel; /* nodal vector "velocity", interleaved */
  int32_t *act;
} slab;

enum { SYNC = 0, ASYNC = 1, OVERLAP = 2, SYNC_EXTRAS = 3 /* synchronous, overlap's extracts */ };

/* Rank r owns the hexes with x index in [r*NX/size, (r+1)*NX/size). */
static void slab_make(slab *s) {
  int x0 = rank * NX / size, x1 = (rank + 1) * NX / size;
  int nx = x1 - x0;
  s->nn = (int64_t)(nx + 1) * (NY + 1) * (NZ + 1);
  s->ne = (int64_t)nx * NY * NZ;
  s->xyz = calloc((size_t)(3 * s->nn), sizeof *s->xyz);
  s->gid = calloc((size_t)s->nn, sizeof *s->gid);
  s->p = calloc((size_t)s->nn, sizeof *s->p);
  s->vel = calloc((size_t)(3 * s->nn), sizeof *s->vel);
  s->conn = calloc((size_t)(8 * s->ne + 1), sizeof *s->conn);
  s->egid = calloc((size_t)s->ne + 1, sizeof *s->egid);
  s->act = calloc((size_t)s->ne + 1, sizeof *s->act);
  int64_t n = 0;
  for (int k = 0; k <= NZ; k++)
    for (int j = 0; j <= NY; j++)
      for (int i = x0; i <= x1; i++, n++) {
        s->xyz[3 * n] = i, s->xyz[3 * n + 1] = j, s->xyz[3 * n + 2] = k;
        s->gid[n] = ((int64_t)k * (NY + 1) + j) * (NX + 1) + i;
      }
#define LN(i, j, k) ((((int64_t)(k) * (NY + 1) + (j)) * (nx + 1)) + ((i) - x0))
  int64_t e = 0;
  for (int k = 0; k < NZ; k++)
    for (int j = 0; j < NY; j++)
      for (int i = x0; i < x1; i++, e++) {
        int64_t *c = s->conn + 8 * e;
        c[0] = LN(i, j, k), c[1] = LN(i + 1, j, k), c[2] = LN(i + 1, j + 1, k);
        c[3] = LN(i, j + 1, k), c[4] = LN(i, j, k + 1), c[5] = LN(i + 1, j, k + 1);
        c[6] = LN(i + 1, j + 1, k + 1), c[7] = LN(i, j + 1, k + 1);
        s->egid[e] = ((int64_t)k * NY + j) * NX + i + 1;
        s->act[e] = 1;
      }
#undef LN
}

static void slab_free(slab *s) {
  free(s->xyz), free(s->gid), free(s->p), free(s->vel), free(s->conn), free(s->egid),
      free(s->act);
}

/* A travelling field: the isosurface p = 0 is the plane x = 1.5 + step. */
static void slab_field(slab *s, int64_t step) {
  for (int64_t n = 0; n < s->nn; n++) {
    s->p[n] = s->xyz[3 * n] - 1.5 - (double)step;
    s->vel[3 * n] = 1.0 + 0.1 * (double)step;
    s->vel[3 * n + 1] = 0.05 * s->xyz[3 * n + 2];
    s->vel[3 * n + 2] = 0.0;
  }
}

/* What a solver computing its next step in place does to the arrays the
 * library was given, the moment ins_execute returns. */
static void slab_scribble(slab *s) {
  for (int64_t n = 0; n < s->nn; n++) {
    s->p[n] = NAN;
    s->vel[3 * n] = s->vel[3 * n + 1] = s->vel[3 * n + 2] = NAN;
  }
  for (int64_t e = 0; e < s->ne; e++) s->act[e] = 0;
}

static int g_every = 1; /* output.every of make()'s config */

static ins_context make(slab *s, const char *dir, int mode) {
  char cfg[4096];
  /* overlap: more extract kinds, among them two that read "velocity" without
   * the config naming it (their default) */
  int n = snprintf(cfg, sizeof cfg,
                   "output: {dir: '%s', compress: true, async: %s, overlap: %s, every: %d}\n"
                   "extracts:\n"
                   "  skin: {type: surface, fields: [p]}\n"
                   "  iso: {type: isosurface, field: p, values: [0.25], fields: [p]}\n"
                   "  mesh_edges: {type: edges, feature_angle: 30}\n%s%s",
                   dir, mode == ASYNC ? "true" : "false", mode == OVERLAP ? "true" : "false",
                   g_every, mode != OVERLAP && mode != SYNC_EXTRAS
                       ? ""
                       : "  cut: {type: cutplane, point: [0, 1.5, 0], normal: [0, 1, 0], "
                         "fields: [p, velocity_magnitude]}\n"
                         "  sel: {type: threshold, field: p, range: [-1, 1]}\n"
                         "  arrows: {type: vector_grid, box: {min: [0.2, 0.2, 0.2], max: [7.8, "
                         "2.8, 1.8]}, dims: [5, 3, 2]}\n",
                   /* particles move at every step: every step is an output step */
                   (mode != OVERLAP && mode != SYNC_EXTRAS) || g_every > 1
                       ? ""
                       : "  trace: {type: particles, seeds: {points: [[0.3, 1.5, 1.0], [0.6, "
                         "0.5, 0.5]]}, release_every: 100}\n");
  /* frames too: overlays and the PNG recorder run on the writer thread */
  if (ins_render_available())
    snprintf(cfg + n, sizeof cfg - (size_t)n,
             "scenes:\n"
             "  view:\n"
             "    extracts: [skin, mesh_edges]\n"
             "    color_by: {field: p, range: [-6, 6]}\n"
             "    image: {width: 160, height: 90}\n"
             "    recorder: {type: png, path: 'frames/view_%%04d.png'}\n");
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx = NULL;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(ctx));
  assert_int_equal(ins_mesh_set_coords(ctx, s->nn, INS_FLOAT64, s->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_coords_static(ctx, 1), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(ctx, INS_INT64, s->gid), INS_OK);
  int b = -1;
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, s->ne, INS_INT64, s->conn, 0, &b),
                   INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(ctx, b, INS_INT64, s->egid), INS_OK);
  assert_int_equal(ins_block_set_activity(ctx, b, INS_INT32, s->act), INS_OK);
  assert_int_equal(ins_field_nodal(ctx, "p", INS_SCALAR, INS_FLOAT64, s->p), INS_OK);
  assert_int_equal(ins_field_nodal(ctx, "velocity", INS_VECTOR, INS_FLOAT64, s->vel), INS_OK);
  return ctx;
}

static void slab_activity(slab *s, int64_t st, int kill_at) {
  for (int64_t e = 0; e < s->ne; e++) s->act[e] = 1;
  /* at step 4 the last hex of rank 0 goes: the mesh's edges change */
  s->act[s->ne - 1] = !(kill_at >= 0 && st >= kill_at && rank == 0);
}

static void run_mode(slab *s, const char *dir, int mode, int kill_at, bool scribble) {
  int64_t base = ins__alloc_live_bytes();
  ins_context ctx = make(s, dir, mode);
  for (int64_t st = 0; st < STEPS; st++) {
    slab_field(s, st);
    slab_activity(s, st, kill_at);
    ins_status r = ins_execute(ctx, st, 0.5 * (double)st);
    if (r != INS_OK) fail_msg("step %lld: %s", (long long)st, ins_last_error(ctx));
    if (scribble) slab_scribble(s);
  }
  /* every call counted, also those that did not wait for an overlapped step */
  ins_stats stats;
  assert_int_equal(ins_get_stats(ctx, &stats), INS_OK);
  assert_int_equal(stats.steps, STEPS);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  assert_int_equal(ins__alloc_live_bytes(), base); /* the writer's copies are gone too */
}

static void run(slab *s, const char *dir, bool async, int kill_at) {
  run_mode(s, dir, async ? ASYNC : SYNC, kill_at, false);
}

static char *slurp(const char *path, long *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  *len = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *b = malloc((size_t)*len + 1);
  if (fread(b, 1, (size_t)*len, f) != (size_t)*len) *len = -1;
  b[*len > 0 ? *len : 0] = 0;
  fclose(f);
  return b;
}

/* Every regular file under a (relative names) is in b with the same bytes,
 * and b has no others; returns the number of files compared. */
static int compare_trees(const char *a, const char *b, const char *sub) {
  char pa[1024], pb[1024];
  snprintf(pa, sizeof pa, "%s%s", a, sub);
  snprintf(pb, sizeof pb, "%s%s", b, sub);
  int na = 0, nb = 0, n = 0;
  DIR *d = opendir(pa);
  assert_non_null(d);
  struct dirent *de;
  while ((de = readdir(d))) {
    if (de->d_name[0] == '.') continue;
    char fa[1400], fb[1400], s2[1200];
    snprintf(fa, sizeof fa, "%s/%s", pa, de->d_name);
    snprintf(fb, sizeof fb, "%s/%s", pb, de->d_name);
    struct stat sa;
    assert_int_equal(stat(fa, &sa), 0);
    na++;
    if (S_ISDIR(sa.st_mode)) {
      snprintf(s2, sizeof s2, "%s/%s", sub, de->d_name);
      n += compare_trees(a, b, s2);
      continue;
    }
    long la = 0, lb = 0;
    char *ca = slurp(fa, &la), *cb = slurp(fb, &lb);
    if (!cb) fail_msg("%s is missing", fb);
    if (la != lb || memcmp(ca, cb, (size_t)la) != 0) fail_msg("%s and %s differ", fa, fb);
    free(ca), free(cb);
    n++;
  }
  closedir(d);
  d = opendir(pb);
  assert_non_null(d);
  while ((de = readdir(d)))
    if (de->d_name[0] != '.') nb++;
  closedir(d);
  if (na != nb) fail_msg("%s has %d entries, %s has %d", pa, na, pb, nb);
  return n;
}

static void shared_dir(const char *sub, char *dir, size_t n) {
  snprintf(dir, n, "%s/%s", root, sub);
}

static void test_async_identical(void **state) {
  (void)state;
  slab s;
  slab_make(&s);
  char da[512], db[512];
  shared_dir("sync", da, sizeof da);
  shared_dir("async", db, sizeof db);
  run(&s, da, false, 4);
  run(&s, db, true, 4);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    int n = compare_trees(da, db, "");
    /* per extract: a .pvd; skin and iso: STEPS pvtp + STEPS*size vtp; edges: steps 0 and 4;
     * and a frame per step, and the scenes index (insitu_scenes.json) */
    assert_int_equal(n, 2 * (1 + STEPS * (1 + size)) + 1 + 2 * (1 + size) +
                            (ins_render_available() ? STEPS + 1 : 0));
    char path[700];
    long len;
    snprintf(path, sizeof path, "%s/mesh_edges.pvd", db);
    char *pvd = slurp(path, &len);
    assert_non_null(pvd);
    /* steps 0-3 name the files of step 0, steps 4-5 those of step 4 */
    int n0 = 0, n4 = 0;
    for (char *q = pvd; (q = strstr(q, "mesh_edges_s00000000.pvtp")); q++) n0++;
    for (char *q = pvd; (q = strstr(q, "mesh_edges_s00000004.pvtp")); q++) n4++;
    assert_int_equal(n0, 4);
    assert_int_equal(n4, 2);
    assert_non_null(strstr(pvd, "timestep=\"2.5\" group=\"\" part=\"0\" "
                                "file=\"mesh_edges/mesh_edges_s00000004.pvtp\""));
    free(pvd);
    snprintf(path, sizeof path, "%s/mesh_edges/mesh_edges_s00000001.pvtp", db);
    assert_int_equal(access(path, F_OK), -1);
  }
  slab_free(&s);
}

static const char *g_fail_path; /* fail opens of files whose name has this */
static int fail_named(void *user, const char *op, const char *path, long nth) {
  (void)user;
  (void)nth;
  if (g_fail_path && strcmp(op, "open") == 0 && strstr(path, g_fail_path)) {
    errno = ENOSPC;
    return -1;
  }
  return 0;
}

static int temporaries(const char *dir) {
  int n = 0;
  DIR *d = opendir(dir);
  if (!d) return 0;
  struct dirent *de;
  while ((de = readdir(d)))
    if (strstr(de->d_name, ".tmp.")) n++;
  closedir(d);
  return n;
}

static void test_async_failure(void **state) {
  (void)state;
  slab s;
  slab_make(&s);
  char dir[512];
  shared_dir("fail", dir, sizeof dir);
  ins_context ctx = make(&s, dir, ASYNC);
  int bad = size - 1;
  for (int64_t st = 0; st < STEPS; st++) {
    slab_field(&s, st);
    if (st == 3 && rank == bad) {
      g_fail_path = "skin_s00000003";
      ins__io_set_hooks(&(ins_io_hooks){fail_named, NULL});
    }
    ins_status r = ins_execute(ctx, st, 0.5 * (double)st);
    if (st == 3) {
      /* the failure happens on the writer thread: not known yet */
      assert_int_equal(r, INS_OK);
      ins_stats stats;
      assert_int_equal(ins_get_stats(ctx, &stats), INS_OK); /* waits for the writer */
      ins__io_set_hooks(NULL);
    } else if (st == 4) {
      assert_int_equal(r, rank == bad ? INS_ERR_IO : INS_ERR_REMOTE);
      assert_non_null(strstr(ins_last_error(ctx), "skin_s00000003_r"));
      assert_non_null(strstr(ins_last_error(ctx), "open failed"));
    } else if (r != INS_OK) {
      fail_msg("step %lld: %s", (long long)st, ins_last_error(ctx));
    }
  }
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    char path[700];
    long len;
    snprintf(path, sizeof path, "%s/skin.pvd", dir);
    char *pvd = slurp(path, &len);
    assert_non_null(pvd);
    int n = 0;
    for (char *q = pvd; (q = strstr(q, "<DataSet")); q++) n++;
    assert_int_equal(n, STEPS - 1);
    assert_null(strstr(pvd, "skin_s00000003.pvtp"));
    assert_non_null(strstr(pvd, "skin_s00000004.pvtp"));
    free(pvd);
    snprintf(path, sizeof path, "%s/skin/skin_s00000003_r%04d.vtp", dir, bad);
    assert_int_equal(access(path, F_OK), -1);
    snprintf(path, sizeof path, "%s/skin", dir);
    assert_int_equal(temporaries(path), 0);
    /* the other extracts of step 3 are complete and listed */
    snprintf(path, sizeof path, "%s/iso.pvd", dir);
    pvd = slurp(path, &len);
    assert_non_null(pvd);
    assert_non_null(strstr(pvd, "iso_s00000003.pvtp"));
    free(pvd);
  }
  slab_free(&s);
}

/* output.overlap needs MPI_THREAD_MULTIPLE (otherwise it runs synchronously). */
static void skip_without_thread_multiple(void);

/* output.every: 2 -- the steps in between do not wait for the overlapped
 * step (pipeline.h), which so runs beside the solver's next step; the element
 * that goes at step 3 (a step with nothing due) is in step 4's output. */
static void test_overlap_cadence(void **state) {
  (void)state;
  skip_without_thread_multiple();
  slab s;
  slab_make(&s);
  char da[512], db[512];
  shared_dir("ov_every_sync", da, sizeof da);
  shared_dir("ov_every_overlap", db, sizeof db);
  g_every = 2;
  run_mode(&s, da, SYNC_EXTRAS, 3, true);
  run_mode(&s, db, OVERLAP, 3, true);
  g_every = 1;
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    int n = compare_trees(da, db, "");
    /* skin, iso, cut, sel, arrows (no particles: they would make every step
     * an output step): a .pvd, and at steps 0, 2, 4 a .pvtp and a .vtp per
     * rank; edges: steps 0 and 4; a frame per output step and the scenes index */
    int want = 5 * (1 + 3 * (1 + size)) + 1 + 2 * (1 + size) + (ins_render_available() ? 3 + 1 : 0);
    if (n != want) fail_msg("%d files compared, %d expected", n, want);
  }
  slab_free(&s);
}

static void skip_without_thread_multiple(void) {
  int level = 0;
  MPI_Query_thread(&level);
  if (level < MPI_THREAD_MULTIPLE) skip();
}

static void test_overlap_identical(void **state) {
  (void)state;
  skip_without_thread_multiple();
  slab s;
  slab_make(&s);
  char da[512], db[512];
  shared_dir("ov_sync", da, sizeof da);
  shared_dir("ov_overlap", db, sizeof db);
  /* reference: synchronous, the same extracts */
  run_mode(&s, da, SYNC_EXTRAS, 4, true);
  run_mode(&s, db, OVERLAP, 4, true);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    int n = compare_trees(da, db, "");
    /* per extract a .pvd; skin, iso, cut, sel, arrows, trace: every step's .pvtp
     * and a .vtp per rank; edges: steps 0 and 4; a frame per step and the scenes index */
    int want = 6 * (1 + STEPS * (1 + size)) + 1 + 2 * (1 + size) + (ins_render_available() ? STEPS + 1 : 0);
    if (n != want) fail_msg("%d files compared, %d expected", n, want);
    /* the scribbled NaN never reached a file: the cut carries finite p */
    char path[700];
    long len;
    snprintf(path, sizeof path, "%s/cut.pvd", db);
    char *pvd = slurp(path, &len);
    assert_non_null(pvd);
    int k = 0;
    for (char *q = pvd; (q = strstr(q, "<DataSet")); q++) k++;
    assert_int_equal(k, STEPS);
    free(pvd);
  }
  slab_free(&s);
}


static void test_overlap_failure(void **state) {
  (void)state;
  skip_without_thread_multiple();
  slab s;
  slab_make(&s);
  char dir[512];
  shared_dir("ov_fail", dir, sizeof dir);
  int64_t base = ins__alloc_live_bytes();
  ins_context ctx = make(&s, dir, OVERLAP);
  /* a surface file of step 2 cannot be opened: written on the writer thread,
   * reported by the output thread's poll of the step after */
  int bad = size - 1;
  for (int64_t st = 0; st < STEPS; st++) {
    slab_field(&s, st);
    slab_activity(&s, st, -1);
    if (st == 2 && rank == bad) {
      g_fail_path = "skin_s00000002";
      ins__io_set_hooks(&(ins_io_hooks){fail_named, NULL});
    }
    if (st == STEPS - 1 && rank == bad) {
      g_fail_path = "iso_s00000005";
      ins__io_set_hooks(&(ins_io_hooks){fail_named, NULL});
    }
    ins_status r = ins_execute(ctx, st, 0.5 * (double)st);
    slab_scribble(&s);
    if (st == 2) {
      ins_stats stats;
      assert_int_equal(ins_get_stats(ctx, &stats), INS_OK); /* waits for both threads */
      ins__io_set_hooks(NULL);
    }
    /* step 2's write fails on the writer thread; step 3's output thread learns
     * it (its poll) and step 4's ins_execute returns it, naming step 3 */
    if (st == 4) {
      if (r != (rank == bad ? INS_ERR_IO : INS_ERR_REMOTE))
        fail_msg("step 4 returned %d: %s", (int)r, ins_last_error(ctx));
      assert_non_null(strstr(ins_last_error(ctx), "step 3 (overlapped)"));
      assert_non_null(strstr(ins_last_error(ctx), "skin_s00000002"));
    } else if (r != INS_OK) {
      fail_msg("step %lld: %s", (long long)st, ins_last_error(ctx));
    }
  }
  /* the last step's failure: reported by destroy, on every rank */
  ins_status d = ins_context_destroy(&ctx);
  ins__io_set_hooks(NULL);
  g_fail_path = NULL;
  if (d != (rank == bad ? INS_ERR_IO : INS_ERR_REMOTE)) fail_msg("destroy returned %d", (int)d);
  assert_int_equal(ins__alloc_live_bytes(), base);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    char path[700];
    long len;
    snprintf(path, sizeof path, "%s/skin.pvd", dir);
    char *pvd = slurp(path, &len);
    assert_non_null(pvd);
    assert_null(strstr(pvd, "skin_s00000002.pvtp"));
    assert_non_null(strstr(pvd, "skin_s00000003.pvtp"));
    free(pvd);
  }
  slab_free(&s);
}

static int setup(void **state) {
  (void)state;
  if (rank == 0) {
    snprintf(root, sizeof root, "/tmp/ins_test_async_XXXXXX");
    if (!mkdtemp(root)) return -1;
  }
  MPI_Bcast(root, sizeof root, MPI_CHAR, 0, MPI_COMM_WORLD);
  return 0;
}

static int teardown(void **state) {
  (void)state;
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", root);
    if (system(cmd) != 0) return -1;
  }
  return 0;
}

int main(int argc, char **argv) {
  int provided = 0;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_MULTIPLE, &provided);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_async_identical),
      cmocka_unit_test(test_async_failure),
      cmocka_unit_test(test_overlap_identical),
      cmocka_unit_test(test_overlap_failure),
      cmocka_unit_test(test_overlap_cadence),
  };
  int rc = cmocka_run_group_tests(tests, setup, teardown);
  MPI_Finalize();
  return rc;
}
