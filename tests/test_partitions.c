/* Empty and degenerate partitions (issue 7, item 6), at 1, 2 and 4 ranks.
 * Every extract type runs on a box split in x-slabs; each case finishes on
 * every rank and every extract equals the 1-rank result (cells, area, line
 * length; probes: the same values), computed on each rank over MPI_COMM_SELF:
 *  - a rank with no elements (empty blocks and zero-length fields); a rank
 *    that describes nothing at all fails the commit cleanly on every rank;
 *  - all elements failed;
 *  - an isosurface value outside the field's range, a threshold that selects
 *    nothing;
 *  - a field missing on one rank that has elements: every rank gets the error
 *    in that step, and once the field is there the next step is right;
 *  - more ranks than elements (2 hexes). */
#include "extract.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <sys/stat.h>
#include <unistd.h>

#include "harden_util.h"

static int rank, size;
static char root[256];
static bool strict = true; /* compare edges and grid (glyphs too) at every step;
                             PARTITIONS_STRICT=0: only while no element has failed */

/* Compared at every step, also after elements failed (strict).  Next to
 * failed elements the feature edges along partition seams used to depend on
 * the rank count (84 or 86 lines against 88 here: edges.c now exchanges the
 * seam edges' face normals, ins_seam_decide), and so did the grid points on
 * faces between a failed and a live element and the glyph size (vgrid.c now
 * shows such a point from the live hex with the smallest global id and
 * sizes arrows by the global maximum).  PARTITIONS_STRICT=0 compares edges
 * and grid only while no element has failed. */
static const char *const compared[] = {"skin", "iso",   "cut",    "thr", "ref",
                                       "mat",  "trace", "stream", NULL};
static const char *const compared_intact[] = {"edges", "grid", NULL};

typedef struct run {
  hm m;
  ins_context ctx;
  char dir[512];
} run;

typedef enum { DESCRIBE_ALL, DESCRIBE_NOTHING } how;

static void run_make(run *r, MPI_Comm comm, int nx, int ny, int nz, int parts, int part,
                     const char *sub, const char *iso, const char *thr, how h) {
  hm_make(&r->m, nx, ny, nz, parts, part, 31u + (unsigned)part);
  int me;
  MPI_Comm_rank(comm, &me);
  snprintf(r->dir, sizeof r->dir, "%s/%s", root, sub);
  char cfg[4096];
  hm_config_ext(cfg, sizeof cfg, r->dir, 3, false, iso, thr);
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(comm, &o, &r->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(r->ctx));
  if (h == DESCRIBE_ALL) {
    st = hm_describe(r->ctx, &r->m);
    if (st != INS_OK) fail_msg("describe: %s", ins_last_error(r->ctx));
  }
}

static void run_free(run *r) {
  assert_int_equal(ins_context_destroy(&r->ctx), INS_OK);
  hm_free(&r->m);
}

static void all_failed(hm *m) {
  memset(m->hact, 0, (size_t)m->nhex);
  for (int64_t e = 0; e < m->nshell; e++) m->sact[e] = 0;
}

/* Last CSV row of a probes extract (rank 0 writes it): values after step,time. */
static int probe_row(const char *dir, double *v, int max) {
  char path[700];
  snprintf(path, sizeof path, "%s/probe.csv", dir);
  FILE *f = fopen(path, "r");
  if (!f) return -1;
  char line[4096], last[4096] = "";
  while (fgets(line, sizeof line, f)) memcpy(last, line, sizeof last);
  fclose(f);
  int n = 0;
  char *p = strchr(last, ',');
  p = p ? strchr(p + 1, ',') : NULL;
  while (p && n < max) {
    v[n++] = strtod(p + 1, NULL);
    p = strchr(p + 1, ',');
  }
  return n;
}

/* Every extract of the distributed run equals the 1-rank reference. */
static void compare_list(run *par, run *ref, const char *what, int64_t step,
                         const char *const *list) {
  for (int i = 0; list[i]; i++) {
    ins_extract *a = hm_extract(par->ctx, list[i]), *b = hm_extract(ref->ctx, list[i]);
    assert_non_null(a);
    assert_non_null(b);
    hm_figs fa = hm_figures(&a->pd, MPI_COMM_WORLD), fb = hm_figures(&b->pd, MPI_COMM_SELF);
    if (!strict && strcmp(list[i], "grid") == 0) fa.polys = fb.polys, fa.area = fb.area;
    if (!hm_figs_equal(fa, fb))
      fail_msg("%s step %lld, %d ranks: %s has %g/%g/%g cells, area %g, length %g; one rank: "
               "%g/%g/%g, %g, %g",
               what, (long long)step, size, list[i], fa.verts, fa.lines, fa.polys, fa.area,
               fa.length, fb.verts, fb.lines, fb.polys, fb.area, fb.length);
  }
}

static void compare(run *par, run *ref, const char *what, int64_t step, bool intact) {
  compare_list(par, ref, what, step, compared);
  if (intact || strict) compare_list(par, ref, what, step, compared_intact);
  if (rank != 0) return;
  double va[16], vb[16];
  int na = probe_row(par->dir, va, 16), nb = probe_row(ref->dir, vb, 16);
  if (na != nb || na < 0) fail_msg("%s: probe rows of %d and %d values", what, na, nb);
  for (int k = 0; k < na; k++)
    if (!(fabs(va[k] - vb[k]) <= 1e-12 * (1 + fabs(vb[k]))) && !(isnan(va[k]) && isnan(vb[k])))
      fail_msg("%s: probe value %d is %.17g on %d ranks, %.17g on one", what, k, va[k], size, vb[k]);
}

static void step_both(run *par, run *ref, int64_t s, bool change_activity) {
  if (change_activity) {
    hm_activity(&par->m, s);
    hm_activity(&ref->m, s);
  }
  ins_status st = ins_execute(par->ctx, s, 0.1 * (double)s);
  if (st != INS_OK) fail_msg("step %lld: %s", (long long)s, ins_last_error(par->ctx));
  st = ins_execute(ref->ctx, s, 0.1 * (double)s);
  if (st != INS_OK) fail_msg("reference step %lld: %s", (long long)s, ins_last_error(ref->ctx));
}

/* The reference directory is per rank (every rank computes it). */
static void sub_ref(char *buf, size_t n, const char *name) {
  snprintf(buf, n, "%s_ref_r%d", name, rank);
}

static void one_case(const char *name, int nx, int ny, int nz, int parts, const char *iso,
                     const char *thr, how empty_how, bool fail_all) {
  run par, ref;
  char rsub[128];
  sub_ref(rsub, sizeof rsub, name);
  how h = rank < parts ? DESCRIBE_ALL : empty_how;
  run_make(&par, MPI_COMM_WORLD, nx, ny, nz, parts, rank, name, iso, thr, h);
  run_make(&ref, MPI_COMM_SELF, nx, ny, nz, 1, 0, rsub, iso, thr, DESCRIBE_ALL);
  if (fail_all) {
    all_failed(&par.m);
    all_failed(&ref.m);
  }
  for (int64_t s = 0; s < 3; s++) { /* step 0 with every element, then failures */
    step_both(&par, &ref, s, !fail_all && s > 0);
    compare(&par, &ref, name, s, s == 0 && !fail_all);
  }
  run_free(&par);
  run_free(&ref);
}

/* At 2 and 4 ranks the last rank has no elements; at 1 rank the case is the
 * plain one-rank run. */
static int parts_with_empty(void) { return size > 1 ? size - 1 : 1; }

static void empty_rank(void **state) {
  (void)state;
  one_case("empty", 6, 3, 2, parts_with_empty(), "[0.77, 1.3]", "[0.5, 1.2]", DESCRIBE_ALL,
           false);
}

/* A rank that describes nothing at all (no coordinates, blocks or fields)
 * does not register the fields the config names: the commit fails on every
 * rank in the same step with that rank's message (the library does not
 * assume what the fields would be); nobody hangs, and the solver can go on.
 * A rank without elements must register its fields with zero-length arrays
 * (empty_rank above). */
static void empty_rank_describes_nothing(void **state) {
  (void)state;
  int parts = parts_with_empty();
  run par;
  run_make(&par, MPI_COMM_WORLD, 6, 3, 2, parts, rank, "nothing", "[0.77, 1.3]", "[0.5, 1.2]",
           rank < parts ? DESCRIBE_ALL : DESCRIBE_NOTHING);
  for (int64_t s = 0; s < 2; s++) {
    ins_status st = ins_execute(par.ctx, s, 0.1 * (double)s);
    int mine = (int)st, all[64];
    MPI_Allgather(&mine, 1, MPI_INT, all, 1, MPI_INT, MPI_COMM_WORLD);
    for (int r = 0; r < size; r++) {
      ins_status want = size == 1 ? INS_OK : r == size - 1 ? INS_ERR_CONFIG : INS_ERR_REMOTE;
      if (all[r] != (int)want)
        fail_msg("step %lld: rank %d returned %s, expected %s", (long long)s, r,
                 ins_status_string((ins_status)all[r]), ins_status_string(want));
    }
    if (size > 1) assert_non_null(strstr(ins_last_error(par.ctx), "unknown field 'p'"));
  }
  run_free(&par);
}

static void all_elements_failed(void **state) {
  (void)state;
  one_case("failed", 6, 3, 2, size, "[0.77, 1.3]", "[0.5, 1.2]", DESCRIBE_ALL, true);
}

static void iso_outside_range_threshold_empty(void **state) {
  (void)state;
  one_case("outside", 6, 3, 2, size, "[100.0, -5.0]", "[50, 60]", DESCRIBE_ALL, false);
}

static void more_ranks_than_elements(void **state) {
  (void)state;
  one_case("tiny", 2, 1, 1, size < 2 ? size : 2, "[0.77, 1.3]", "[0.5, 1.2]", DESCRIBE_ALL,
           false);
}

/* A nodal field the config names is missing on one rank that has elements:
 * every rank returns an error in that step (INS_ERR_CONFIG there, naming the
 * field and its place in the config; INS_ERR_REMOTE elsewhere), no rank hangs; once the solver registers it, the
 * next step is complete and right. */
static void field_missing_on_one_rank(void **state) {
  (void)state;
  run par, ref;
  char rsub[128];
  sub_ref(rsub, sizeof rsub, "missing");
  hm *m = &par.m;
  hm_make(m, 6, 3, 2, size, rank, 37u);
  snprintf(par.dir, sizeof par.dir, "%s/missing", root);
  char cfg[4096];
  hm_config(cfg, sizeof cfg, par.dir, 3, false);
  ins_options o = {0};
  o.config_text = cfg;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &par.ctx), INS_OK);
  int victim = size - 1;
  /* Everything but the nodal field p on the victim rank. */
  assert_int_equal(ins_mesh_set_coords(par.ctx, m->nn, INS_FLOAT64, m->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(par.ctx, INS_INT64, m->gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(par.ctx, 1, INS_HEX8, m->nhex, INS_INT64, m->hconn, 0, &m->hblk), INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(par.ctx, m->hblk, INS_INT64, m->hgid), INS_OK);
  assert_int_equal(ins_block_set_activity(par.ctx, m->hblk, INS_UINT8, m->hact), INS_OK);
  assert_int_equal(ins_mesh_add_block(par.ctx, 2, INS_QUAD4, m->nshell, INS_INT32, m->sconn, 1, &m->sblk), INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(par.ctx, m->sblk, INS_INT32, m->sgid), INS_OK);
  assert_int_equal(ins_block_set_activity(par.ctx, m->sblk, INS_INT32, m->sact), INS_OK);
  assert_int_equal(ins_mesh_add_block(par.ctx, 3, INS_BEAM2, m->nbeam, INS_INT64, m->bconn, 0, &m->bblk), INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(par.ctx, m->bblk, INS_INT64, m->bgid), INS_OK);
  assert_int_equal(ins_mesh_add_side_set(par.ctx, "bottom", m->hblk, m->nside, m->side), INS_OK);
  if (rank != victim) assert_int_equal(ins_field_nodal(par.ctx, "p", INS_SCALAR, INS_FLOAT64, m->p), INS_OK);
  assert_int_equal(ins_field_nodal(par.ctx, "velocity", INS_VECTOR, INS_FLOAT64, m->vel), INS_OK);
  assert_int_equal(ins_field_element(par.ctx, "strain", m->hblk, INS_SCALAR, INS_FLOAT32, m->strain), INS_OK);
  run_make(&ref, MPI_COMM_SELF, 6, 3, 2, 1, 0, rsub, "[0.77, 1.3]", "[0.5, 1.2]", DESCRIBE_ALL);
  for (int64_t s = 0; s < 2; s++) {
    hm_activity(m, s);
    ins_status st = ins_execute(par.ctx, s, 0.1 * (double)s);
    int mine = (int)st, all[64];
    MPI_Allgather(&mine, 1, MPI_INT, all, 1, MPI_INT, MPI_COMM_WORLD);
    for (int r = 0; r < size; r++)
      if (all[r] == INS_OK)
        fail_msg("step %lld: rank %d succeeded without field p on rank %d", (long long)s, r, victim);
    if (rank == victim) {
      /* found at the commit: the config names a field the solver does not give */
      assert_int_equal(st, INS_ERR_CONFIG);
      assert_non_null(strstr(ins_last_error(par.ctx), "'p'"));
    } else {
      assert_int_equal(st, INS_ERR_REMOTE);
    }
  }
  if (rank == victim) assert_int_equal(ins_field_nodal(par.ctx, "p", INS_SCALAR, INS_FLOAT64, m->p), INS_OK);
  for (int64_t s = 0; s < 3; s++) {
    hm_activity(m, s);
    hm_activity(&ref.m, s);
    ins_status st = ins_execute(par.ctx, 10 + s, 0.1 * (double)(10 + s));
    if (st != INS_OK) fail_msg("step %lld: %s", (long long)(10 + s), ins_last_error(par.ctx));
    st = ins_execute(ref.ctx, 10 + s, 0.1 * (double)(10 + s));
    assert_int_equal(st, INS_OK);
  }
  /* Particles and probes started late in the distributed run: compare the
   * extracts without history. */
  for (int i = 0; compared[i]; i++) {
    if (strcmp(compared[i], "trace") == 0) continue;
    hm_figs fa = hm_figures(&hm_extract(par.ctx, compared[i])->pd, MPI_COMM_WORLD);
    hm_figs fb = hm_figures(&hm_extract(ref.ctx, compared[i])->pd, MPI_COMM_SELF);
    if (!hm_figs_equal(fa, fb)) fail_msg("missing field, after: %s differs", compared[i]);
  }
  run_free(&par);
  run_free(&ref);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  strict = !(getenv("PARTITIONS_STRICT") && strcmp(getenv("PARTITIONS_STRICT"), "0") == 0);
  long pid = (long)getpid();
  MPI_Bcast(&pid, 1, MPI_LONG, 0, MPI_COMM_WORLD);
  struct stat sb;
  const char *base = stat("/dev/shm", &sb) == 0 && S_ISDIR(sb.st_mode) && access("/dev/shm", W_OK) == 0
                         ? "/dev/shm/"
                         : "";
  snprintf(root, sizeof root, "%stest_partitions_out_np%d_%ld", base, size, pid);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(empty_rank),
      cmocka_unit_test(empty_rank_describes_nothing),
      cmocka_unit_test(all_elements_failed),
      cmocka_unit_test(iso_outside_range_threshold_empty),
      cmocka_unit_test(more_ranks_than_elements),
      cmocka_unit_test(field_missing_on_one_rank),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rc == 0 && rank == 0) hm_rmtree(root);
  MPI_Finalize();
  return rc;
}
