/* Tests of insitu/vtkio.c: .vtp files read back by VTK's own reader (through
 * tests/read_vtk.py) raw and compressed, empty, multi-block; the parallel
 * .vtp/.pvtp/.pvd series at 1, 2 and 4 ranks, including a failing rank. */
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

#include "pool.h"
#include "clock.h"
#include "alloc.h"
#include "io.h"
#include "context.h"
#include "vtk.h"

static char dir[256];
static int rank, size;

/* ------------------------------------------------------------- helpers */

typedef struct sbuf {
  char *s;
  size_t n, cap;
} sbuf;

static void sb_add(sbuf *b, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(NULL, 0, fmt, ap);
  va_end(ap);
  if (b->n + (size_t)n + 1 > b->cap) {
    b->cap = 2 * (b->n + (size_t)n + 1);
    b->s = realloc(b->s, b->cap);
  }
  va_start(ap, fmt);
  vsnprintf(b->s + b->n, (size_t)n + 1, fmt, ap);
  va_end(ap);
  b->n += (size_t)n;
}

static const char *script(void) {
  static char path[1024];
  const char *root = getenv("INS_SOURCE_ROOT");
  if (root)
    snprintf(path, sizeof path, "%s/tests/read_vtk.py", root);
  else
    snprintf(path, sizeof path, "%s/../tests/read_vtk.py", getenv("PWD") ? getenv("PWD") : ".");
  return path;
}

/* Checks are queued (one line per file: the file and read_vtk.py options)
 * and run together in one Python process by check_run(); 0 = all met. */
static sbuf queue;

static void check(const char *file, const char *args) {
  sb_add(&queue, "'%s' --quiet %s\n", file, args);
}

static int check_run(void) {
  char list[300];
  snprintf(list, sizeof list, "%s/checks.txt", dir);
  FILE *f = fopen(list, "w");
  if (!f) return -1;
  fputs(queue.s ? queue.s : "", f);
  fclose(f);
  sbuf cmd = {0};
  sb_add(&cmd, "/usr/bin/python3 '%s' --batch '%s'", script(), list);
  int rc = system(cmd.s);
  if (rc != 0) fprintf(stderr, "failed: %s:\n%s", cmd.s, queue.s ? queue.s : "");
  free(cmd.s);
  free(queue.s);
  queue = (sbuf){0};
  unlink(list);
  return rc;
}

static int64_t file_size(const char *path) {
  struct stat sb;
  return stat(path, &sb) == 0 ? (int64_t)sb.st_size : -1;
}

static char *slurp(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *b = malloc((size_t)n + 1);
  size_t got = fread(b, 1, (size_t)n, f);
  b[got] = '\0';
  fclose(f);
  return b;
}

/* Files in d whose name contains "tmp" (leftover temporaries). */
static int temporaries(const char *d) {
  DIR *dp = opendir(d);
  if (!dp) return -1;
  int n = 0;
  struct dirent *de;
  while ((de = readdir(dp)))
    if (strstr(de->d_name, ".tmp.")) n++;
  closedir(dp);
  return n;
}

/* ------------------------------------------------------------- the box */

/* A 2 x 3 x 4 box at an awkward origin: 8 corners, 6 outward quads (area 52),
 * a 2-point line and a 3-point polyline, 3 vertex cells: 11 cells.
 *
 *      7 ------ 6
 *     /|       /|      z
 *    4 ------ 5 |      |  y
 *    | 3 -----|-2      | /
 *    |/       |/       |/___ x
 *    0 ------ 1
 */
static const double O[3] = {0.1, -0.7, 1e-3};
static const double L[3] = {2, 3, 4};
static const int64_t quads[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                    {2, 3, 7, 6}, {0, 4, 7, 3}, {1, 2, 6, 5}};

static void box_make(ins_polydata *pd) {
  ins_err e = {0};
  for (int i = 0; i < 8; i++) {
    const double p[3] = {O[0] + L[0] * ((i & 1) ^ ((i >> 1) & 1)), O[1] + L[1] * ((i >> 1) & 1),
                         O[2] + L[2] * ((i >> 2) & 1)};
    assert_int_equal(ins_pd_add_point(&e, pd, p, NULL), INS_OK);
  }
  for (int v = 0; v < 3; v++) assert_int_equal(ins_pd_add_vert(&e, pd, 2 * v), INS_OK);
  const int64_t l0[2] = {0, 6}, l1[3] = {1, 7, 3};
  assert_int_equal(ins_pd_add_line(&e, pd, l0, 2), INS_OK);
  assert_int_equal(ins_pd_add_line(&e, pd, l1, 3), INS_OK);
  for (int q = 0; q < 6; q++) assert_int_equal(ins_pd_add_poly(&e, pd, quads[q], 4), INS_OK);

  void *d;
  assert_int_equal(ins_pd_point_array(&e, pd, "Normals", 3, INS_FLOAT32, 8, &d), INS_OK);
  float *nrm = d;
  for (int i = 0; i < 8; i++)
    for (int c = 0; c < 3; c++) {
      double x = pd->pts[3 * i + c] - O[c] - 0.5 * L[c];
      nrm[3 * i + c] = (float)(x / fabs(x) / sqrt(3.0));
    }
  assert_int_equal(ins_pd_point_array(&e, pd, "temperature", 1, INS_FLOAT64, 8, &d), INS_OK);
  for (int i = 0; i < 8; i++) ((double *)d)[i] = 1.5 * i + 0.1;
  assert_int_equal(ins_pd_point_array(&e, pd, "node_id", 1, INS_INT32, 8, &d), INS_OK);
  for (int i = 0; i < 8; i++) ((int32_t *)d)[i] = -3 * i + 7;
  assert_int_equal(ins_pd_point_array(&e, pd, "big", 1, INS_INT64, 8, &d), INS_OK);
  for (int i = 0; i < 8; i++) ((int64_t *)d)[i] = ((int64_t)1 << 40) + i;
  assert_int_equal(ins_pd_point_array(&e, pd, "stress", 6, INS_FLOAT64, 8, &d), INS_OK);
  for (int i = 0; i < 48; i++) ((double *)d)[i] = 0.01 * i - 0.2;
  assert_int_equal(ins_pd_cell_array(&e, pd, "material", 1, INS_INT32, 11, &d), INS_OK);
  for (int i = 0; i < 11; i++) ((int32_t *)d)[i] = i + 1;
  assert_int_equal(ins_pd_cell_array(&e, pd, "element_id", 1, INS_INT64, 11, &d), INS_OK);
  for (int i = 0; i < 11; i++) ((int64_t *)d)[i] = 1000 + i;
  assert_int_equal(ins_pd_cell_array(&e, pd, "pressure", 1, INS_FLOAT32, 11, &d), INS_OK);
  for (int i = 0; i < 11; i++) ((float *)d)[i] = 0.5f * (float)i - 1.0f;
  assert_int_equal(ins_pd_cell_array(&e, pd, "velocity", 3, INS_FLOAT64, 11, &d), INS_OK);
  for (int i = 0; i < 33; i++) ((double *)d)[i] = 1.0 / (i + 1);
}

/* "--expect-values NAME=v0,v1,..." for an array (or the points) of pd. */
static void add_values(sbuf *b, const char *name, const ins_array *a, const double *pts,
                       int64_t npts) {
  sb_add(b, " --expect-values %s=", name);
  int64_t n = a ? a->n * a->ncomp : 3 * npts;
  for (int64_t i = 0; i < n; i++) {
    double v = pts ? pts[i] : 0.0;
    if (a) {
      ins_view view = {a->data, a->type, (int64_t)ins_dtype_size(a->type)};
      v = ins_view_get(&view, i);
    }
    sb_add(b, "%s%.17g", i ? "," : "", v);
  }
}

static void check_box(const char *path, ins_polydata *pd) {
  sbuf a = {0};
  sb_add(&a, "--expect-points 8 --expect-cells 11 --expect-verts 3 --expect-lines 2 "
             "--expect-polys 6 --expect-area 52 --tol 0 --expect-normals");
  for (int i = 0; i < pd->npa; i++)
    sb_add(&a, " --expect-point-array %s:%d", pd->pa[i].name, pd->pa[i].ncomp);
  for (int i = 0; i < pd->nca; i++)
    sb_add(&a, " --expect-cell-array %s:%d", pd->ca[i].name, pd->ca[i].ncomp);
  for (int i = 0; i < pd->npa; i++) add_values(&a, pd->pa[i].name, &pd->pa[i], NULL, 0);
  for (int i = 0; i < pd->nca; i++) add_values(&a, pd->ca[i].name, &pd->ca[i], NULL, 0);
  add_values(&a, "Points", NULL, pd->pts, pd->npts);
  check(path, a.s);
  free(a.s);
}

/* ------------------------------------------------------------- serial */

static void test_box(void **state) {
  (void)state;
  if (rank != 0) return;
  ins_polydata pd = {0};
  box_make(&pd);
  ins_err e = {0};
  char path[512];
  for (int z = 0; z < 2; z++) {
    snprintf(path, sizeof path, "%s/box%d.vtp", dir, z);
    int64_t bytes = 0;
    assert_int_equal(ins_vtp_write(&e, path, &pd, z, &bytes), INS_OK);
    assert_int_equal(bytes, file_size(path));
    char *text = slurp(path);
    assert_non_null(strstr(text, "<VTKFile type=\"PolyData\" version=\"1.0\" "
                                 "byte_order=\"LittleEndian\" header_type=\"UInt64\""));
    assert_int_equal(strstr(text, "compressor=\"vtkZLibDataCompressor\"") != NULL, z);
    assert_non_null(strstr(text, "<AppendedData encoding=\"raw\">"));
    assert_non_null(strstr(text, "<PointData Normals=\"Normals\">"));
    free(text);
    check_box(path, &pd);
  }
  assert_int_equal(check_run(), 0);
  ins_pd_free(&pd);
}

/* Empty geometry with declared arrays: a valid file with 0 tuples. */
static void test_empty(void **state) {
  (void)state;
  if (rank != 0) return;
  ins_polydata pd = {0};
  ins_err e = {0};
  assert_int_equal(ins_pd_point_array(&e, &pd, "Normals", 3, INS_FLOAT32, 0, NULL), INS_OK);
  assert_int_equal(ins_pd_cell_array(&e, &pd, "material", 1, INS_INT32, 0, NULL), INS_OK);
  assert_int_equal(ins_pd_cell_array(&e, &pd, "element_id", 1, INS_INT64, 0, NULL), INS_OK);
  char path[512];
  for (int z = 0; z < 2; z++) {
    snprintf(path, sizeof path, "%s/empty%d.vtp", dir, z);
    assert_int_equal(ins_vtp_write(&e, path, &pd, z, NULL), INS_OK);
    check(path, "--expect-points 0 --expect-cells 0 --expect-area 0 "
                "--expect-point-array Normals:3 --expect-cell-array material:1 "
                "--expect-cell-array element_id:1");
  }
  /* Nothing at all, not even arrays. */
  ins_pd_free(&pd);
  snprintf(path, sizeof path, "%s/nothing.vtp", dir);
  assert_int_equal(ins_vtp_write(&e, path, &pd, true, NULL), INS_OK);
  check(path, "--expect-points 0 --expect-cells 0");
  assert_int_equal(check_run(), 0);
  ins_pd_free(&pd);
}

/* A 100 x 100 grid of unit-area quads with a vertex cell per point: arrays
 * longer than one zlib block (64 KiB), generated vertex offsets included. */
static void test_grid_multiblock(void **state) {
  (void)state;
  if (rank != 0) return;
  const int n = 100;
  ins_polydata pd = {0};
  ins_err e = {0};
  for (int j = 0; j <= n; j++)
    for (int i = 0; i <= n; i++) {
      const double p[3] = {(double)i / n, (double)j / n, 0.0};
      int64_t id;
      assert_int_equal(ins_pd_add_point(&e, &pd, p, &id), INS_OK);
      assert_int_equal(ins_pd_add_vert(&e, &pd, id), INS_OK);
    }
  for (int j = 0; j < n; j++)
    for (int i = 0; i < n; i++) {
      const int64_t q[4] = {j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1,
                            (j + 1) * (n + 1) + i};
      assert_int_equal(ins_pd_add_poly(&e, &pd, q, 4), INS_OK);
    }
  void *d;
  int64_t nc = ins_pd_ncells(&pd);
  assert_int_equal(ins_pd_cell_array(&e, &pd, "element_id", 1, INS_INT64, nc, &d), INS_OK);
  for (int64_t c = 0; c < nc; c++) ((int64_t *)d)[c] = c + 1;
  char path[512];
  int64_t size[2];
  for (int z = 0; z < 2; z++) {
    snprintf(path, sizeof path, "%s/grid%d.vtp", dir, z);
    size[z] = 0;
    assert_int_equal(ins_vtp_write(&e, path, &pd, z, &size[z]), INS_OK);
    char args[256];
    snprintf(args, sizeof args,
             "--expect-points 10201 --expect-verts 10201 --expect-polys 10000 --expect-area 1 "
             "--tol 1e-9 --expect-cell-array element_id:1");
    check(path, args);
  }
  assert_int_equal(check_run(), 0);
  /* Raw: the exact sum of the blocks; zlib shrinks this regular data. */
  int64_t raw = (int64_t)(10201 * 24 + 10201 * 16 + 10000 * 40 + 20201 * 8);
  assert_true(size[0] > raw && size[0] < raw + 4096);
  assert_true(size[1] < raw / 2);
  /* Compressed on 1 and on 3 threads (the blocks side by side on the pool):
   * the same bytes, and a file the reader takes. */
  int64_t zs[2] = {0, 0};
  char *zb[2];
  ins_pool_hold();
  for (int t = 0; t < 2; t++) {
    ins_threads_set(t ? 3 : 1);
    snprintf(path, sizeof path, "%s/grid_z%d.vtp", dir, t);
    assert_int_equal(ins_vtp_write(&e, path, &pd, true, &zs[t]), INS_OK);
    zb[t] = slurp(path);
    assert_non_null(zb[t]);
  }
  ins_threads_set(1);
  ins_pool_drop();
  assert_int_equal(zs[0], size[1]);
  assert_int_equal(zs[1], size[1]);
  assert_memory_equal(zb[0], zb[1], (size_t)zs[0]);
  free(zb[0]);
  free(zb[1]);
  check(path, "--expect-points 10201 --expect-verts 10201 --expect-polys 10000 --expect-area 1 "
              "--tol 1e-9 --expect-cell-array element_id:1");
  assert_int_equal(check_run(), 0);
  ins_pd_free(&pd);
}

static int fail_write(void *user, const char *op, const char *path, long nth) {
  (void)user;
  (void)path;
  if (strcmp(op, "write") == 0 && nth == 1) {
    errno = ENOSPC;
    return -1;
  }
  return 0;
}

/* Bad polydata and I/O failure: an error naming the problem, the earlier file
 * untouched, no temporaries left. */
static void test_errors(void **state) {
  (void)state;
  if (rank != 0) return;
  ins_polydata pd = {0};
  box_make(&pd);
  ins_err e = {0};
  char path[512];
  snprintf(path, sizeof path, "%s/err.vtp", dir);
  assert_int_equal(ins_vtp_write(&e, path, &pd, false, NULL), INS_OK);
  char *before = slurp(path);

  ins__io_set_hooks(&(ins_io_hooks){fail_write, NULL});
  assert_int_equal(ins_vtp_write(&e, path, &pd, true, NULL), INS_ERR_IO);
  ins__io_set_hooks(NULL);
  assert_non_null(strstr(e.msg, path));
  assert_non_null(strstr(e.msg, "write failed"));
  char *after = slurp(path);
  assert_string_equal(before, after);
  free(after);

  pd.ca[1].n = 10; /* element_id: one tuple short */
  assert_int_equal(ins_vtp_write(&e, path, &pd, false, NULL), INS_ERR_INTERNAL);
  assert_non_null(strstr(e.msg, "element_id"));
  after = slurp(path);
  assert_string_equal(before, after);
  free(after);
  free(before);
  assert_int_equal(temporaries(dir), 0);
  ins_pd_free(&pd);
}

/* Every allocation of a compressed write failing in turn: out of memory is a
 * status, the earlier file stays, nothing leaks, no temporaries. */
static void test_nomem(void **state) {
  (void)state;
  if (rank != 0) return;
  ins_polydata pd = {0};
  box_make(&pd);
  ins_err e = {0};
  char path[512];
  snprintf(path, sizeof path, "%s/nomem.vtp", dir);
  assert_int_equal(ins_vtp_write(&e, path, &pd, false, NULL), INS_OK);
  char *before = slurp(path);
  int64_t live = ins__alloc_live_bytes();
  int failed = 0;
  ins_status st = INS_ERR_NOMEM;
  for (int n = 1; n < 200 && st != INS_OK; n++) {
    ins__alloc_fail_at(n);
    st = ins_vtp_write(&e, path, &pd, true, NULL);
    ins__alloc_fail_at(0);
    assert_true(st == INS_OK || st == INS_ERR_NOMEM);
    assert_int_equal(ins__alloc_live_bytes(), live);
    assert_int_equal(temporaries(dir), 0);
    if (st != INS_OK) {
      failed++;
      char *now = slurp(path);
      assert_string_equal(now, before);
      free(now);
    }
  }
  assert_int_equal(st, INS_OK);
  assert_true(failed >= 5);
  free(before);
  ins_pd_free(&pd);
}

/* ------------------------------------------------------------- parallel */

/* Rank r holds the unit square [r, r+1] x [0, 1] with "Normals" and
 * "material" = r + 1, except that rank 0 of several is empty and declares
 * nothing, so the .pvtp must take its declarations from the other ranks. */
static void rank_square(ins_polydata *pd) {
  ins_err e = {0};
  ins_pd_reset(pd);
  if (size > 1 && rank == 0) return;
  for (int i = 0; i < 4; i++) {
    const double p[3] = {rank + (double)((i & 1) ^ (i >> 1)), (double)(i >> 1), 0};
    assert_int_equal(ins_pd_add_point(&e, pd, p, NULL), INS_OK);
  }
  const int64_t q[4] = {0, 1, 2, 3};
  assert_int_equal(ins_pd_add_poly(&e, pd, q, 4), INS_OK);
  void *d;
  assert_int_equal(ins_pd_point_array(&e, pd, "Normals", 3, INS_FLOAT32, 4, &d), INS_OK);
  for (int i = 0; i < 12; i++) ((float *)d)[i] = i % 3 == 2 ? 1.0f : 0.0f;
  assert_int_equal(ins_pd_cell_array(&e, pd, "material", 1, INS_INT32, 1, &d), INS_OK);
  ((int32_t *)d)[0] = rank + 1;
}

static void ctx_make(struct ins_context_s *ctx) {
  memset(ctx, 0, sizeof *ctx);
  MPI_Comm_dup(MPI_COMM_WORLD, &ctx->comm);
  MPI_Comm_set_errhandler(ctx->comm, MPI_ERRORS_RETURN);
  ctx->rank = rank;
  ctx->size = size;
  snprintf(ctx->out_dir, sizeof ctx->out_dir, "%s/out", dir);
  ctx->compress = true;
}

static int fail_open(void *user, const char *op, const char *path, long nth) {
  (void)user;
  (void)path;
  (void)nth;
  if (strcmp(op, "open") == 0) {
    errno = ENOSPC;
    return -1;
  }
  return 0;
}

static void test_series(void **state) {
  (void)state;
  struct ins_context_s ctx;
  ctx_make(&ctx);
  ins_extract ex;
  memset(&ex, 0, sizeof ex);
  snprintf(ex.name, sizeof ex.name, "skin");
  rank_square(&ex.pd);
  const int64_t steps[3] = {5, 10, 10};
  const double times[3] = {0.5, 1.25, 1.5};
  int64_t live = 0;
  for (int k = 0; k < 3; k++) {
    ctx.step = steps[k];
    ctx.time = times[k];
    assert_int_equal(ins_vtk_write_step(&ctx, &ex), INS_OK);
    /* Rewriting a step allocates nothing that stays. */
    if (k == 1) live = ins__alloc_live_bytes();
  }
  assert_int_equal(ins__alloc_live_bytes(), live);
  /* Step 10 written twice: one entry, with the later time. */
  assert_int_equal(ex.n_out, 2);
  assert_int_equal(ex.out_step[1], 10);
  assert_true(ex.out_time[1] == 1.5);
  assert_true(ctx.stats.bytes_written > 0);

  char path[1024], args[512];
  snprintf(path, sizeof path, "%s/out/skin/skin_s00000010_r%04d.vtp", dir, rank);
  int64_t mine = file_size(path);
  assert_true(mine > 0);
  int nonempty = size > 1 ? size - 1 : 1;
  if (rank == 0) {
    snprintf(path, sizeof path, "%s/out/skin.pvd", dir);
    char *pvd = slurp(path);
    assert_non_null(strstr(pvd, "timestep=\"0.5\" group=\"\" part=\"0\" "
                                "file=\"skin/skin_s00000005.pvtp\""));
    assert_non_null(strstr(pvd, "timestep=\"1.5\" group=\"\" part=\"0\" "
                                "file=\"skin/skin_s00000010.pvtp\""));
    free(pvd);
    snprintf(args, sizeof args,
             "--expect-steps 2 --expect-pieces %d --expect-polys %d --expect-points %d "
             "--expect-area %d --expect-cell-array material:1 --expect-point-array Normals:3 "
             "--expect-normals",
             size, nonempty, 4 * nonempty, nonempty);
    check(path, args);
    char a0[600];
    snprintf(a0, sizeof a0, "--step 0 %s", args);
    check(path, a0);
    /* Rank 0's pvtp and pvd bytes are counted too. */
    assert_true(ctx.stats.bytes_written > 3 * mine);
  } else {
    assert_int_equal(ctx.stats.bytes_written, 3 * mine);
  }

  /* The last rank cannot open its file at step 15: everybody fails, the
   * series keeps its two steps, no step-15 index, no temporaries. */
  int bad = size - 1;
  if (rank == bad) ins__io_set_hooks(&(ins_io_hooks){fail_open, NULL});
  ctx.step = 15;
  ctx.time = 2.0;
  ins_status st = ins_vtk_write_step(&ctx, &ex);
  ins__io_set_hooks(NULL);
  assert_int_equal(st, rank == bad ? INS_ERR_IO : INS_ERR_REMOTE);
  assert_non_null(strstr(ctx.err.msg, "skin_s00000015_r"));
  assert_non_null(strstr(ctx.err.msg, "open failed"));
  assert_int_equal(ex.n_out, 2);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    snprintf(path, sizeof path, "%s/out/skin/skin_s00000015.pvtp", dir);
    assert_int_equal(access(path, F_OK), -1);
    snprintf(path, sizeof path, "%s/out/skin/skin_s%08d_r%04d.vtp", dir, 15, bad);
    assert_int_equal(access(path, F_OK), -1);
    snprintf(path, sizeof path, "%s/out/skin", dir);
    assert_int_equal(temporaries(path), 0);
    snprintf(path, sizeof path, "%s/out/skin.pvd", dir);
    check(path, "--expect-steps 2");
    assert_int_equal(check_run(), 0);
  }

  /* And the next step works again.  Only the last rank has "extra": the
   * other pieces must carry it too (filled), or VTK's reader refuses them. */
  ctx.step = 20;
  ctx.time = 3.0;
  if (rank == size - 1) {
    void *d;
    ins_err e = {0};
    assert_int_equal(ins_pd_point_array(&e, &ex.pd, "extra", 2, INS_FLOAT64, ex.pd.npts, &d),
                     INS_OK);
    memset(d, 0, (size_t)ex.pd.npts * 16);
  }
  assert_int_equal(ins_vtk_write_step(&ctx, &ex), INS_OK);
  assert_int_equal(ex.n_out, 3);
  if (rank == 0) {
    snprintf(args, sizeof args,
             "--expect-steps 3 --expect-pieces %d --expect-area %d --expect-point-array extra:2 "
             "--expect-cell-array material:1",
             size, nonempty);
    check(path, args);
    assert_int_equal(check_run(), 0);
  }
  ins_pd_free(&ex.pd);
  ins_free(ex.out_step);
  ins_free(ex.out_time);
  ins_free(ex.out_file);
  MPI_Comm_free(&ctx.comm);
}

/* An unwritable output directory fails on every rank with the same status. */
static void test_bad_dir(void **state) {
  (void)state;
  struct ins_context_s ctx;
  ctx_make(&ctx);
  snprintf(ctx.out_dir, sizeof ctx.out_dir, "%s/plainfile", dir);
  if (rank == 0) {
    FILE *f = fopen(ctx.out_dir, "w");
    assert_non_null(f);
    fclose(f);
  }
  MPI_Barrier(MPI_COMM_WORLD);
  ins_extract ex;
  memset(&ex, 0, sizeof ex);
  snprintf(ex.name, sizeof ex.name, "skin");
  rank_square(&ex.pd);
  ctx.step = 1;
  ins_status st = ins_vtk_write_step(&ctx, &ex);
  assert_int_equal(st, rank == 0 ? INS_ERR_IO : INS_ERR_REMOTE);
  assert_non_null(strstr(ctx.err.msg, "mkdir failed"));
  assert_int_equal(ex.n_out, 0);
  ins_pd_free(&ex.pd);
  MPI_Comm_free(&ctx.comm);
}

static int setup(void **state) {
  (void)state;
  if (rank == 0) {
    snprintf(dir, sizeof dir, "/tmp/ins_test_vtkio_XXXXXX");
    if (!mkdtemp(dir)) return -1;
  }
  MPI_Bcast(dir, sizeof dir, MPI_CHAR, 0, MPI_COMM_WORLD);
  return 0;
}

static int teardown(void **state) {
  (void)state;
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank != 0) return 0;
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  return system(cmd);
}

int main(int argc, char **argv) {
  /* Ranks waiting for rank 0's reader runs should not spin on the cores. */
  setenv("OMPI_MCA_mpi_yield_when_idle", "1", 0);
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_box),
      cmocka_unit_test(test_empty),
      cmocka_unit_test(test_grid_multiblock),
      cmocka_unit_test(test_errors),
      cmocka_unit_test(test_nomem),
      cmocka_unit_test(test_series),
      cmocka_unit_test(test_bad_dir),
  };
  int rc = cmocka_run_group_tests(tests, setup, teardown);
  MPI_Finalize();
  return rc;
}
