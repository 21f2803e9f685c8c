/* The context under MPI: the surface of a mesh split over ranks (one of them
 * possibly empty) is exactly the 1-rank surface, before and after random
 * element failures and revivals; errors on one rank reach every rank; bad
 * meshes are rejected with a clear message. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdlib.h>
#include "context.h"
#include "testutil.h"

static int rank, size;

/* A structured nx*ny*nz box whose elements are split in x-slabs over `parts`
 * ranks (part `part` kept), with a local node numbering in order of first use
 * and global node ids = structured node index.  Elements are permuted. */
typedef struct part_mesh {
  int64_t nn, ne;
  double *xyz;
  int64_t *conn, *gid, *egid;
  uint8_t *act;
} part_mesh;

static void make_part(part_mesh *p, int nx, int ny, int nz, int parts, int part, unsigned seed) {
  tu_box b;
  tu_box_make(&b, nx, ny, nz, 2.0, 1.0, 0.5, seed);
  int64_t *g2l = malloc((size_t)b.n_nodes * sizeof(int64_t));
  for (int64_t i = 0; i < b.n_nodes; i++) g2l[i] = -1;
  p->xyz = malloc((size_t)(3 * b.n_nodes + 3) * sizeof(double));
  p->conn = malloc((size_t)(8 * b.n_hex + 8) * sizeof(int64_t));
  p->gid = malloc((size_t)(b.n_nodes + 1) * sizeof(int64_t));
  p->egid = malloc((size_t)(b.n_hex + 1) * sizeof(int64_t));
  p->act = malloc((size_t)(b.n_hex + 1));
  p->nn = p->ne = 0;
  for (int64_t e = 0; e < b.n_hex; e++) {
    int64_t s = b.egid[e] - 1; /* structured element index */
    int i = (int)(s % nx);
    int lo = nx * part / parts, hi = nx * (part + 1) / parts;
    if (i < lo || i >= hi) continue;
    for (int j = 0; j < 8; j++) {
      int64_t l = b.conn[8 * e + j];
      if (g2l[l] < 0) {
        g2l[l] = p->nn;
        memcpy(p->xyz + 3 * p->nn, b.xyz + 3 * l, 3 * sizeof(double));
        p->gid[p->nn++] = b.gid[l];
      }
      p->conn[8 * p->ne + j] = g2l[l];
    }
    p->egid[p->ne] = b.egid[e];
    p->act[p->ne] = 1;
    p->ne++;
  }
  free(g2l);
  tu_box_free(&b);
}

static void free_part(part_mesh *p) {
  free(p->xyz);
  free(p->conn);
  free(p->gid);
  free(p->egid);
  free(p->act);
}

static const char *cfg = "output: {dir: /tmp/insitu_test_context_out, every: 1000000}\n"
                         "extracts: {skin: {type: surface}}\n";

static ins_context make_ctx(MPI_Comm comm, part_mesh *p) {
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(comm, &o, &ctx), INS_OK);
  int blk;
  assert_int_equal(ins_mesh_set_coords(ctx, p->nn, INS_FLOAT64, p->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(ctx, INS_INT64, p->gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, p->ne, INS_INT64, p->conn, 0, &blk), INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(ctx, blk, INS_INT64, p->egid), INS_OK);
  assert_int_equal(ins_block_set_activity(ctx, blk, INS_UINT8, p->act), INS_OK);
  return ctx;
}

/* Global figures of a surface: polygons, area, and an order-free checksum of
 * the faces' sorted global node ids. */
typedef struct figures {
  double polys, area, hash;
} figures;

static double face_hash(const ins_context ctx, const ins_polydata *pd, int64_t c) {
  (void)ctx;
  int64_t a = pd->poly_off[c], n = pd->poly_off[c + 1] - a;
  double q[4];
  for (int j = 0; j < n; j++) {
    const double *x = pd->pts + 3 * pd->poly_conn[a + j];
    q[j] = x[0] * 1000003.0 + x[1] * 1009.0 + x[2] * 7.0;
  }
  for (int i = 1; i < n; i++)
    for (int j = i; j > 0 && q[j - 1] > q[j]; j--) {
      double t = q[j];
      q[j] = q[j - 1];
      q[j - 1] = t;
    }
  double h = 0;
  for (int j = 0; j < n; j++) h = h * 0.618 + sin(q[j]);
  return h;
}

static figures surface_figures(ins_context ctx, MPI_Comm comm) {
  ins_polydata pd = {0};
  assert_int_equal(ins_surface_build(ctx, &ctx->extracts[0], &ctx->st, NULL, &pd, 30.0), INS_OK);
  double loc[3] = {(double)pd.npolys, ins_pd_area(&pd), 0}, glob[3];
  for (int64_t c = 0; c < pd.npolys; c++) loc[2] += face_hash(ctx, &pd, c);
  MPI_Allreduce(loc, glob, 3, MPI_DOUBLE, MPI_SUM, comm);
  ins_pd_free(&pd);
  return (figures){glob[0], glob[1], glob[2]};
}

static void split_surface_equals_one_rank(void **state) {
  (void)state;
  const int nx = 3, ny = 4, nz = 5; /* 4 ranks over 3 slabs: one rank is empty */
  part_mesh mine, whole;
  make_part(&mine, nx, ny, nz, size, rank, 7u);
  make_part(&whole, nx, ny, nz, 1, 0, 7u);
  ins_context ctx = make_ctx(MPI_COMM_WORLD, &mine);
  ins_context ref = make_ctx(MPI_COMM_SELF, &whole);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  assert_int_equal(ins_execute(ref, 0, 0.0), INS_OK);
  figures a = surface_figures(ctx, MPI_COMM_WORLD), b = surface_figures(ref, MPI_COMM_SELF);
  assert_true(a.polys == 2.0 * (nx * ny + ny * nz + nz * nx));
  assert_true(fabs(a.area - 2.0 * (2.0 * 1.0 + 1.0 * 0.5 + 0.5 * 2.0)) < 1e-12);
  assert_true(a.polys == b.polys);
  assert_true(fabs(a.hash - b.hash) < 1e-9);
  /* Random failures and revivals, the same on every rank (chosen by global
   * element id); after each batch the split surface equals the whole one. */
  uint64_t rs = 2024;
  int64_t ntot = (int64_t)nx * ny * nz;
  for (int round = 1; round <= 40; round++) {
    int k = 1 + (int)(tu_rand(&rs) % 4);
    for (int i = 0; i < k; i++) {
      int64_t g = 1 + (int64_t)(tu_rand(&rs) % (uint64_t)ntot);
      for (int64_t e = 0; e < mine.ne; e++)
        if (mine.egid[e] == g) mine.act[e] ^= 1;
      for (int64_t e = 0; e < whole.ne; e++)
        if (whole.egid[e] == g) whole.act[e] ^= 1;
    }
    assert_int_equal(ins_execute(ctx, round, round * 0.1), INS_OK);
    assert_int_equal(ins_execute(ref, round, round * 0.1), INS_OK);
    a = surface_figures(ctx, MPI_COMM_WORLD);
    b = surface_figures(ref, MPI_COMM_SELF);
    if (a.polys != b.polys || fabs(a.area - b.area) > 1e-9 || fabs(a.hash - b.hash) > 1e-9)
      fail_msg("round %d: %g faces / area %g on %d ranks, %g / %g on one", round, a.polys, a.area,
               size, b.polys, b.area);
  }
  ins_context_destroy(&ctx);
  ins_context_destroy(&ref);
  assert_null(ctx);
  free_part(&mine);
  free_part(&whole);
}

static void bad_connectivity_on_one_rank_fails_everywhere(void **state) {
  (void)state;
  part_mesh p;
  make_part(&p, 4, 2, 2, size, rank, 0u);
  if (rank == size - 1 && p.ne > 0) p.conn[8 * (p.ne - 1) + 3] = p.nn + 5; /* out of range */
  if (rank == size - 1 && p.ne == 0) { /* make sure the last rank has a bad element */
    p.ne = 1;
    for (int j = 0; j < 8; j++) p.conn[j] = j;
    p.nn = 0;
  }
  ins_context ctx = make_ctx(MPI_COMM_WORLD, &p);
  ins_status st = ins_execute(ctx, 0, 0.0);
  if (rank == size - 1) {
    assert_int_equal(st, INS_ERR_MESH);
    assert_non_null(strstr(ins_last_error(ctx), "block 1 element"));
  } else {
    assert_int_equal(st, size > 1 ? INS_ERR_REMOTE : INS_ERR_MESH);
    assert_non_null(strstr(ins_last_error(ctx), "outside"));
  }
  ins_context_destroy(&ctx);
  free_part(&p);
}

static void nan_coordinates_are_rejected(void **state) {
  (void)state;
  part_mesh p;
  make_part(&p, 2, 2, 2, 1, 0, 0u);
  p.xyz[3 * 4 + 1] = NAN;
  ins_context ctx = make_ctx(MPI_COMM_WORLD, &p);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_ERR_MESH);
  assert_non_null(strstr(ins_last_error(ctx), "non-finite coordinate"));
  /* The solver can fix its data and go on: the next step commits. */
  p.xyz[3 * 4 + 1] = 0.5;
  assert_int_equal(ins_execute(ctx, 1, 0.0), INS_OK);
  ins_context_destroy(&ctx);
  free_part(&p);
}

static void config_errors_at_creation(void **state) {
  (void)state;
  const char *names[] = {"pressure", NULL};
  ins_options o = {0};
  o.fields = names;
  o.config_text = "extracts:\n  skin:\n    type: surface\n    fields: [pressure, velocity]\n";
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_ERR_CONFIG);
  assert_non_null(strstr(ins_last_error(ctx), "4:"));
  assert_non_null(strstr(ins_last_error(ctx), "velocity"));
  ins_context_destroy(&ctx);
  o.config_text = "extracts:\n  skin:\n    type: surfce\n";
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_ERR_CONFIG);
  assert_non_null(strstr(ins_last_error(ctx), "unknown extract type 'surfce'"));
  ins_context_destroy(&ctx);
  o.config_text = "output: {every: 0}\n";
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_ERR_CONFIG);
  assert_non_null(strstr(ins_last_error(ctx), "output.every"));
  ins_context_destroy(&ctx);
  ins_context_destroy(&ctx); /* NULL is fine */
}

static void bad_arguments_are_statuses(void **state) {
  (void)state;
  ins_context ctx;
  ins_options o = {0};
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  int blk;
  int32_t conn[8] = {0};
  assert_int_equal(ins_mesh_add_block(ctx, 1, (ins_elem_type)9, 1, INS_INT32, conn, 0, &blk), INS_ERR_ARG);
  assert_non_null(strstr(ins_last_error(ctx), "unknown element type"));
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, 1, INS_INT32, conn, 2, &blk), INS_ERR_ARG);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, 1, INS_FLOAT64, conn, 0, &blk), INS_ERR_ARG);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, 1, INS_INT32, conn, 0, &blk), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, 1, INS_INT32, conn, 0, &blk), INS_ERR_ARG);
  assert_int_equal(ins_field_nodal(ctx, "p", (ins_field_kind)2, INS_FLOAT64, conn), INS_ERR_ARG);
  assert_int_equal(ins_block_set_activity(ctx, 7, INS_UINT8, conn), INS_ERR_ARG);
  assert_int_equal(ins_execute(NULL, 0, 0), INS_ERR_ARG);
  assert_string_equal(ins_status_string(INS_ERR_REMOTE), "another rank failed");
  ins_context_destroy(&ctx);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(split_surface_equals_one_rank),
      cmocka_unit_test(bad_connectivity_on_one_rank_fails_everywhere),
      cmocka_unit_test(nan_coordinates_are_rejected),
      cmocka_unit_test(config_errors_at_creation),
      cmocka_unit_test(bad_arguments_are_statuses),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Finalize();
  return rc;
}
