/* Partition seams at 1, 2 and 4 ranks (seva_mpi.c shared nodes, surface.c
 * seams()): a box bent into a quarter of a thick cylinder shell, with a shell
 * skin on its outer side and beams along one edge, split in slabs across the
 * bend so that every seam crosses curved and sharp parts of the surface.  The
 * surface extract's corners -- (position, vertex normal) of every polygon
 * corner, gathered over the ranks -- must equal those of the whole mesh on
 * one rank, intact and after element failures; and the hex faces under the
 * shells are drawn once, whichever rank holds shell and hex.  Before the
 * seam exchange a node on a seam averaged only its own rank's faces: on the
 * bend that tilts its normal by up to half the angle between two faces
 * (24 of 368 corners differ at 2 ranks).  The same for the gradient
 * quantities (derive.c, ins_derive_prepare) of a velocity whose gradient
 * varies: vorticity and Q-criterion at the surface nodes (40 of 368 corners
 * differ at 2 ranks without the exchange). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <unistd.h>

#include "harden_util.h"

static int rank, size;
static char root[256];

/* Bend x in [0, 2] to an angle of 0..90 degrees and z in [0, 1] to radius
 * 1..2 (orientation kept). */
static void bend(hm *m) {
  for (int64_t n = 0; n < m->nn; n++) {
    double *p = m->xyz + 3 * n, th = p[0] / 2.0 * (M_PI / 2), r = 1.0 + p[2];
    p[0] = r * sin(th);
    p[2] = r * cos(th);
  }
}

typedef struct corners {
  int64_t n;
  double *v; /* 6 per corner: x y z nx ny nz */
} corners;

static int cmp6(const void *a, const void *b) {
  const double *x = a, *y = b;
  for (int d = 0; d < 6; d++) {
    const double tol = d < 3 ? 1e-9 : 1e-6;
    if (fabs(x[d] - y[d]) > tol) return x[d] < y[d] ? -1 : 1;
  }
  return 0;
}

/* Corners of pd gathered on rank 0 of comm, sorted: position and the point
 * array `name` (1 or 3 float components). */
static corners gather_array(const ins_polydata *pd, MPI_Comm comm, const char *name) {
  ins_polydata *q = (ins_polydata *)pd;
  ins_array *nrm = ins_pd_find_point_array(q, name);
  assert_non_null(nrm);
  assert_true(nrm->type == INS_FLOAT32 && (nrm->ncomp == 3 || nrm->ncomp == 1));
  const float *nv = nrm->data;
  const int k = nrm->ncomp;
  int64_t nc = pd->poly_off[pd->npolys];
  double *loc = malloc((size_t)(6 * nc + 6) * sizeof *loc);
  for (int64_t c = 0; c < nc; c++) {
    const int64_t p = pd->poly_conn[c];
    for (int d = 0; d < 3; d++) {
      loc[6 * c + d] = pd->pts[3 * p + d];
      loc[6 * c + 3 + d] = d < k ? nv[k * p + d] : 0.0;
    }
  }
  int me, np;
  MPI_Comm_rank(comm, &me);
  MPI_Comm_size(comm, &np);
  int cnt = (int)(6 * nc), *all = malloc((size_t)np * sizeof *all), *disp = malloc((size_t)np * sizeof *disp);
  MPI_Gather(&cnt, 1, MPI_INT, all, 1, MPI_INT, 0, comm);
  corners out = {0, NULL};
  int tot = 0;
  if (me == 0)
    for (int r = 0; r < np; r++) {
      disp[r] = tot;
      tot += all[r];
    }
  out.v = malloc((size_t)(tot + 6) * sizeof(double));
  MPI_Gatherv(loc, cnt, MPI_DOUBLE, out.v, all, disp, MPI_DOUBLE, 0, comm);
  out.n = tot / 6;
  if (me == 0) qsort(out.v, (size_t)out.n, 6 * sizeof(double), cmp6);
  free(loc);
  free(all);
  free(disp);
  return out;
}

typedef struct run {
  hm m;
  ins_context ctx;
} run;

static void run_make(run *r, MPI_Comm comm, int parts, int part, const char *sub) {
  hm_make(&r->m, 8, 3, 2, parts, part, 17u + (unsigned)part);
  bend(&r->m);
  /* a velocity whose gradient varies (element gradients differ on the two
   * sides of a seam) */
  for (int64_t n = 0; n < r->m.nn; n++) {
    const double *x = r->m.xyz + 3 * n;
    double *v = r->m.vel + 3 * n;
    v[0] = x[1] * x[2] + x[0] * x[0];
    v[1] = sin(2 * x[0]) + x[2] * x[2];
    v[2] = x[0] * x[1] * x[2];
  }
  char dir[512], cfg[1024];
  snprintf(dir, sizeof dir, "%s/%s", root, sub);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, every: 1, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p, velocity_vorticity, velocity_q_criterion],\n"
           "         feature_angle: 30}\n",
           dir);
  ins_options o = {0};
  o.config_text = cfg;
  if (ins_context_create_ext(comm, &o, &r->ctx) != INS_OK) fail_msg("context: %s", ins_last_error(r->ctx));
  if (hm_describe(r->ctx, &r->m) != INS_OK) fail_msg("describe: %s", ins_last_error(r->ctx));
}

static void compare_array(run *par, run *ref, const char *what0, const char *name) {
  char what[128];
  snprintf(what, sizeof what, "%s, %s", what0, name);
  corners a = gather_array(&hm_extract(par->ctx, "skin")->pd, MPI_COMM_WORLD, name);
  corners b = gather_array(&hm_extract(ref->ctx, "skin")->pd, MPI_COMM_SELF, name);
  /* every rank fails together (a rank left behind would wait in a collective) */
  int same = rank != 0 || a.n == b.n;
  for (int64_t c = 0; rank == 0 && same && c < a.n; c++) same = cmp6(a.v + 6 * c, b.v + 6 * c) == 0;
  MPI_Bcast(&same, 1, MPI_INT, 0, MPI_COMM_WORLD);
  if (!same && rank != 0) fail_msg("%s: rank 0 found differences", what);
  if (rank == 0) {
    if (a.n != b.n) fail_msg("%s: %lld corners at %d ranks, %lld at 1", what, (long long)a.n, size, (long long)b.n);
    int64_t bad = 0, first = -1;
    for (int64_t c = 0; c < a.n; c++)
      if (cmp6(a.v + 6 * c, b.v + 6 * c) != 0) {
        bad++;
        if (first < 0) first = c;
      }
    if (bad)
      fail_msg("%s: %lld of %lld corners differ at %d ranks, first at (%g %g %g): (%g %g %g), 1 rank (%g %g %g) at (%g %g %g)",
               what, (long long)bad, (long long)a.n, size, a.v[6 * first], a.v[6 * first + 1],
               a.v[6 * first + 2], a.v[6 * first + 3], a.v[6 * first + 4], a.v[6 * first + 5],
               b.v[6 * first + 3], b.v[6 * first + 4], b.v[6 * first + 5], b.v[6 * first],
               b.v[6 * first + 1], b.v[6 * first + 2]);
  }
  free(a.v);
  free(b.v);
}

static void compare(run *par, run *ref, const char *what) {
  compare_array(par, ref, what, "Normals");
  compare_array(par, ref, what, "velocity_vorticity");
  compare_array(par, ref, what, "velocity_q_criterion");
}

static void test_seam_normals(void **state) {
  (void)state;
  run par, ref;
  run_make(&par, MPI_COMM_WORLD, size, rank, "par");
  char sub[32];
  snprintf(sub, sizeof sub, "ref%d", rank);
  run_make(&ref, MPI_COMM_SELF, 1, 0, sub);
  for (int64_t step = 1; step <= 3; step++) {
    if (step > 1) { /* failures: the same elements by global id on both */
      hm_activity(&par.m, step);
      hm_activity(&ref.m, step);
    }
    if (ins_execute(par.ctx, step, 0.1 * (double)step) != INS_OK)
      fail_msg("step %lld at %d ranks: %s", (long long)step, size, ins_last_error(par.ctx));
    if (ins_execute(ref.ctx, step, 0.1 * (double)step) != INS_OK)
      fail_msg("step %lld at 1 rank: %s", (long long)step, ins_last_error(ref.ctx));
    char what[64];
    snprintf(what, sizeof what, "step %lld", (long long)step);
    compare(&par, &ref, what);
    /* the faces: 2(8*3 + 3*2 + 2*8) hex faces less the 24 under the shells,
     * plus the 24 shells (intact) */
    hm_figs fa = hm_figures(&hm_extract(par.ctx, "skin")->pd, MPI_COMM_WORLD);
    hm_figs fb = hm_figures(&hm_extract(ref.ctx, "skin")->pd, MPI_COMM_SELF);
    if (step == 1) assert_int_equal((int64_t)fb.polys, 2 * (24 + 6 + 16));
    if (!hm_figs_equal(fa, fb))
      fail_msg("step %lld: %g polygons, %g lines, area %.12g, length %.12g at %d ranks; "
               "%g, %g, %.12g, %.12g at 1",
               (long long)step, fa.polys, fa.lines, fa.area, fa.length, size, fb.polys, fb.lines,
               fb.area, fb.length);
  }
  assert_int_equal(ins_context_destroy(&par.ctx), INS_OK);
  assert_int_equal(ins_context_destroy(&ref.ctx), INS_OK);
  hm_free(&par.m);
  hm_free(&ref.m);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  snprintf(root, sizeof root, "/tmp/insitu_test_seams_%d_%d", size, (int)getpid());
  int pid = (int)getpid();
  MPI_Bcast(&pid, 1, MPI_INT, 0, MPI_COMM_WORLD);
  snprintf(root, sizeof root, "/tmp/insitu_test_seams_%d_%d", size, pid);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_seam_normals),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) hm_rmtree(root);
  MPI_Finalize();
  return rc;
}
