/* Partition seams at 1, 2 and 4 ranks (seva_mpi.c shared nodes, surface.c
 * seams()): a box bent into a quarter of a thick cylinder shell, with a shell
 * skin on its outer side and beams along one edge, split in slabs across the
 * bend so that every seam crosses curved and sharp parts of the surface.  The
 * surface extract's corners -- (position, vertex normal) of every polygon
 * corner, gathered over the ranks -- must equal those of the whole mesh on
 * one rank, intact and after element failures; and the hex faces under the
 * shells are drawn once, whichever rank holds shell and hex (test_shells_apart).  Before the
 * seam exchange a node on a seam averaged only its own rank's faces: on the
 * bend that tilts its normal by up to half the angle between two faces
 * (24 of 368 corners differ at 2 ranks).  The same for the gradient
 * quantities (derive.c, ins_derive_prepare) of a velocity whose gradient
 * varies: vorticity and Q-criterion at the surface nodes (40 of 368 corners
 * differ at 2 ranks without the exchange). */
#include "alloc.h"
#include "context.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <unistd.h>

#include "harden_util.h"

static int rank, size;
static char root[256];
static const char *extra_cfg = ""; /* more extracts for run_make */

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

/* Part holding hex column i of nx split in `parts` x-slabs. */
static int column_part(int i, int nx, int parts) {
  int q = 0;
  while (q + 1 < parts && nx * (q + 1) / parts <= i) q++;
  return q;
}

/* Replace the shells of part `part` by ones that mostly lie on other parts'
 * hexes: every shell has a home column i and goes to the part after the one
 * holding column i (shift 1; all of them at 1 part).  Shells: the top skin
 * (over hex (i,j,nz-1)), horizontal ones inside the block between layers 0
 * and 1 where i+j is even (both hexes on one part, the shell elsewhere), and
 * vertical ones on the planes x = i0 for even i0 in 1..nx-1 (on a seam at 2
 * and 4 parts: the two hexes on two parts, the shell on one of them or on a
 * third).  Global ids differ per family; nodes a part did not have are
 * added. */
static void reshell(hm *m, int parts, int part) {
  const int nx = m->nx, ny = m->ny, nz = m->nz;
  int64_t nodes_all = (int64_t)(nx + 1) * (ny + 1) * (nz + 1);
  int64_t *g2l = malloc((size_t)nodes_all * sizeof *g2l);
  for (int64_t i = 0; i < nodes_all; i++) g2l[i] = -1;
  for (int64_t n = 0; n < m->nn; n++) g2l[m->gid[n]] = n;
  int64_t cap = (int64_t)nx * ny * (nz + 2);
  free(m->sconn), free(m->sgid), free(m->sact);
  m->sconn = malloc((size_t)(4 * cap) * sizeof(int32_t));
  m->sgid = malloc((size_t)cap * sizeof(int32_t));
  m->sact = malloc((size_t)cap * sizeof(int32_t));
  m->nshell = 0;
  for (int fam = 0; fam < 3; fam++)
    for (int a = 0; a <= nx; a++)
      for (int j = 0; j < ny; j++)
        for (int k = 0; k < nz; k++) {
          int pos[4][3], home = a, id;
          if (fam == 0) { /* top: a = i, k unused */
            if (a == nx || k > 0) continue;
            int q[4][3] = {{a, j, nz}, {a + 1, j, nz}, {a + 1, j + 1, nz}, {a, j + 1, nz}};
            memcpy(pos, q, sizeof pos);
            id = HM_SHELL0 + j * nx + a;
          } else if (fam == 1) { /* between layers 0 and 1 */
            if (a == nx || k > 0 || nz < 2 || (a + j) % 2) continue;
            int q[4][3] = {{a, j, 1}, {a + 1, j, 1}, {a + 1, j + 1, 1}, {a, j + 1, 1}};
            memcpy(pos, q, sizeof pos);
            id = HM_SHELL0 + 100000 + j * nx + a;
          } else { /* plane x = a */
            if (a == 0 || a == nx || a % 2) continue;
            int q[4][3] = {{a, j, k}, {a, j + 1, k}, {a, j + 1, k + 1}, {a, j, k + 1}};
            memcpy(pos, q, sizeof pos);
            id = HM_SHELL0 + 200000 + (a * ny + j) * nz + k;
          }
          if ((column_part(home, nx, parts) + 1) % parts != part) continue;
          for (int v = 0; v < 4; v++) {
            int64_t g = hm_node_gid(m, pos[v][0], pos[v][1], pos[v][2]);
            if (g2l[g] < 0) {
              g2l[g] = m->nn;
              m->xyz[3 * m->nn] = m->lx * pos[v][0] / nx;
              m->xyz[3 * m->nn + 1] = m->ly * pos[v][1] / ny;
              m->xyz[3 * m->nn + 2] = m->lz * pos[v][2] / nz;
              m->gid[m->nn++] = g;
            }
            m->sconn[4 * m->nshell + v] = (int32_t)g2l[g] + 1;
          }
          m->sgid[m->nshell] = id;
          m->sact[m->nshell++] = 1;
        }
  free(g2l);
  free(m->p), free(m->vel);
  m->p = malloc((size_t)(m->nn + 1) * sizeof(double));
  m->vel = malloc((size_t)(3 * m->nn + 3) * sizeof(double));
  for (int64_t n = 0; n < m->nn; n++) m->p[n] = m->xyz[3 * n] + 0.1 * m->xyz[3 * n + 1];
}

static void run_make(run *r, MPI_Comm comm, int parts, int part, const char *sub, bool shells_apart) {
  hm_make(&r->m, 8, 3, 2, parts, part, 17u + (unsigned)part);
  if (shells_apart) reshell(&r->m, parts, part);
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
  char dir[512], cfg[2048];
  snprintf(dir, sizeof dir, "%s/%s", root, sub);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, every: 1, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface, %sfeature_angle: 30}\n"
           "%s",
           dir, !extra_cfg ? "" : "fields: [p, velocity_vorticity, velocity_q_criterion], ",
           !extra_cfg ? ""
                      : "  edges: {type: edges}\n"
                        "  thr: {type: threshold, field: p, range: [0.3, 1.6], fields: [p]}\n");
  if (extra_cfg) strncat(cfg, extra_cfg, sizeof cfg - strlen(cfg) - 1);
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
  run_make(&par, MPI_COMM_WORLD, size, rank, "par", false);
  char sub[32];
  snprintf(sub, sizeof sub, "ref%d", rank);
  run_make(&ref, MPI_COMM_SELF, 1, 0, sub, false);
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

static void run_free(run *r) {
  assert_int_equal(ins_context_destroy(&r->ctx), INS_OK);
  hm_free(&r->m);
}

/* The incrementally updated visibility equals a full recompute on the same
 * activity (local and exchanged). */
static void check_full(ins_context ctx, const char *what) {
  ins_seva_state t = ctx->st;
  t.vis = malloc((size_t)(ctx->seva.n_hex + 1));
  ins_seva_state_full(&ctx->seva, &t);
  int same = t.n_visible == ctx->st.n_visible &&
             memcmp(t.vis, ctx->st.vis, (size_t)ctx->seva.n_hex) == 0, all = 0;
  free(t.vis);
  MPI_Allreduce(&same, &all, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  if (!all) fail_msg("%s: incremental visibility differs from a full recompute (here: %s)", what,
                     same ? "same" : "differs");
}

static void figs_equal(run *par, run *ref, const char *name, const char *what) {
  hm_figs fa = hm_figures(&hm_extract(par->ctx, name)->pd, MPI_COMM_WORLD);
  hm_figs fb = hm_figures(&hm_extract(ref->ctx, name)->pd, MPI_COMM_SELF);
  if (!hm_figs_equal(fa, fb))
    fail_msg("%s, %s: %g polygons, %g lines, area %.12g, length %.12g at %d ranks; "
             "%g, %g, %.12g, %.12g at 1",
             what, name, fa.polys, fa.lines, fa.area, fa.length, size, fb.polys, fb.lines,
             fb.area, fb.length);
}

/* Activity of step s for the shells-apart test: a different pattern per step
 * (elements fail and come back), hexes and shells by global id. */
static void apart_activity(hm *m, int64_t s) {
  static const int hmod[] = {0, 3, 4, 2, 5, 1}, smod[] = {0, 1, 2, 3, 2, 7};
  for (int64_t e = 0; e < m->nhex; e++)
    m->hact[e] = (uint8_t)(s == 0 || hmod[s] == 0 || (m->hgid[e] * 7 + s) % hmod[s] != 0);
  for (int64_t e = 0; e < m->nshell; e++)
    m->sact[e] = s == 0 || smod[s] == 0 || (m->sgid[e] * 3 + s) % smod[s] != 0;
  if (s == 5) /* every shell off, hexes as in step 1 */
    for (int64_t e = 0; e < m->nshell; e++) m->sact[e] = 0;
}

/* Shells lying on hex faces held by other ranks (reshell): the surface is
 * the 1-rank one -- the hex face under an active shell is not drawn, and is
 * drawn when the shell fails, whichever ranks hold shell and hexes -- intact,
 * after failures of shells, of hexes and of both, and after they come back;
 * the incremental state equals a full recompute.  Before the remote covers
 * (seva_mpi.c match_covers) the hex faces under other ranks' shells were
 * drawn as well: 146 polygons (area 25.71) at 2 and 4 ranks against 122
 * (21.00) at step 0; the feature edges along those shells' rims need the
 * shells' edges in the seam set (edges.c ins_seam_build). */
static void test_shells_apart(void **state) {
  (void)state;
  run par, ref;
  run_make(&par, MPI_COMM_WORLD, size, rank, "apart", true);
  char sub[32];
  snprintf(sub, sizeof sub, "apart_ref%d", rank);
  run_make(&ref, MPI_COMM_SELF, 1, 0, sub, true);
  for (int64_t step = 0; step <= 5; step++) {
    apart_activity(&par.m, step);
    apart_activity(&ref.m, step);
    if (ins_execute(par.ctx, step, 0.1 * (double)step) != INS_OK)
      fail_msg("step %lld at %d ranks: %s", (long long)step, size, ins_last_error(par.ctx));
    if (ins_execute(ref.ctx, step, 0.1 * (double)step) != INS_OK)
      fail_msg("step %lld at 1 rank: %s", (long long)step, ins_last_error(ref.ctx));
    char what[64];
    snprintf(what, sizeof what, "shells apart, step %lld", (long long)step);
    if (step == 0) {
      /* counted: 2(24+6+16) = 92 hex faces, less the 24 under the top skin;
       * shells: 24 top, 12 inside, 3 planes of 3x2 = 18 */
      hm_figs fb = hm_figures(&hm_extract(ref.ctx, "skin")->pd, MPI_COMM_SELF);
      assert_int_equal((int64_t)fb.polys, 92 - 24 + 24 + 12 + 18);
    }
    figs_equal(&par, &ref, "skin", what);
    figs_equal(&par, &ref, "thr", what);
    figs_equal(&par, &ref, "edges", what);
    compare_array(&par, &ref, what, "Normals");
    check_full(par.ctx, what);
  }
  assert_int_equal(ins_context_destroy(&par.ctx), INS_OK);
  assert_int_equal(ins_context_destroy(&ref.ctx), INS_OK);
  hm_free(&par.m);
  hm_free(&ref.m);
}

/* Allocation failures in the partition matching of the shells-apart mesh
 * (faces, shells and nodes matched across ranks, seva_mpi.c): each
 * allocation of ins_seva_match_remote fails in turn, on each rank in turn
 * (ins__match_allocs gives the window of a clean commit; in the suite a
 * sample of 8 or 9 per rank, every one with SEAMS_ALLOC_FULL=1, each try is
 * a second or two under ASan); every rank returns
 * an error in that step (none waits in a collective), nothing leaks, and the
 * next step gives the 1-rank surface. */
static void test_shells_apart_alloc(void **state) {
  (void)state;
  extra_cfg = NULL; /* only the surface */
  run ref;
  char sub[32];
  snprintf(sub, sizeof sub, "alloc_ref%d", rank);
  run_make(&ref, MPI_COMM_SELF, 1, 0, sub, true);
  apart_activity(&ref.m, 2);
  assert_int_equal(ins_execute(ref.ctx, 1, 0.1), INS_OK);
  const bool full_alloc = getenv("SEAMS_ALLOC_FULL") != NULL;
  long win[2] = {0, 0}, *wins = malloc(2 * (size_t)size * sizeof *wins), tried = 0;
  {
    run par;
    run_make(&par, MPI_COMM_WORLD, size, rank, "alloc", true);
    apart_activity(&par.m, 2);
    long c0 = ins__alloc_count();
    assert_int_equal(ins_execute(par.ctx, 0, 0.0), INS_OK);
    win[0] = ins__match_allocs[0] - c0, win[1] = ins__match_allocs[1] - c0;
    run_free(&par);
  }
  MPI_Allgather(win, 2, MPI_LONG, wins, 2, MPI_LONG, MPI_COMM_WORLD);
  for (int target = size > 1 ? 0 : 1; target < size; target++)
    for (long n = wins[2 * target] + 1; n <= wins[2 * target + 1];
         n += full_alloc ? 1 : (wins[2 * target + 1] - wins[2 * target]) / 8 + 1) {
      int64_t base = ins__alloc_live_bytes();
      run par;
      run_make(&par, MPI_COMM_WORLD, size, rank, "alloc", true);
      apart_activity(&par.m, 2);
      long c0 = ins__alloc_count();
      if (rank == target) ins__alloc_fail_at(n);
      ins_status st = ins_execute(par.ctx, 0, 0.0);
      int fired = rank == target && ins__alloc_count() - c0 >= n, fired_any = 0, bad = 0,
          bad_any = 0;
      ins__alloc_fail_at(0);
      MPI_Allreduce(&fired, &fired_any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
      bad = !fired_any || st == INS_OK;
      MPI_Allreduce(&bad, &bad_any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
      if (bad_any)
        fail_msg("n=%ld (rank %d fails, fired %d): rank %d returned %s", n, target, fired_any, rank,
                 ins_status_string(st));
      if (ins_execute(par.ctx, 1, 0.1) != INS_OK)
        fail_msg("n=%ld: the next step failed: %s", n, ins_last_error(par.ctx));
      char what[96];
      snprintf(what, sizeof what, "after allocation failure %ld on rank %d", n, target);
      figs_equal(&par, &ref, "skin", what);
      run_free(&par);
      if (ins__alloc_live_bytes() != base)
        fail_msg("n=%ld: %lld bytes leaked", n, (long long)(ins__alloc_live_bytes() - base));
      tried++;
    }
  if (rank == 0)
    printf("REPORT shells_apart_alloc ranks=%d matching_allocations_failed=%ld\n", size, tried);
  if (size > 1) assert_true(tried > 0);
  free(wins);
  extra_cfg = "";
  run_free(&ref);
}

/* Edges of an isosurface and of a cut plane (`edges` with `of:`) at 1, 2
 * and 4 ranks: the same lines and length as on one rank, intact and after
 * failures.  Their points on partition faces are interpolated on mesh edges,
 * not nodes, so the seam was not recognised and every rank drew its part's
 * rim along the seam as boundary edges (edges.c iso_seam names such points
 * by the global ids of their mesh edge's two nodes; ins_seam_decide then
 * decides them over the ranks). */
static void test_iso_edges(void **state) {
  (void)state;
  extra_cfg = "  iso: {type: isosurface, field: velocity_x, values: [1.5, 3.0]}\n"
              "  isoedges: {type: edges, of: iso, feature_angle: 40}\n"
              "  cut: {type: cutplane, point: [1.0, 0.7, 1.0], normal: [0.2, 1, 0.3]}\n"
              "  cutedges: {type: edges, of: cut}\n"
              "  skinedges: {type: edges, of: skin}\n";
  run par, ref;
  run_make(&par, MPI_COMM_WORLD, size, rank, "isoe", false);
  char sub[32];
  snprintf(sub, sizeof sub, "isoe_ref%d", rank);
  run_make(&ref, MPI_COMM_SELF, 1, 0, sub, false);
  extra_cfg = "";
  for (int64_t step = 1; step <= 3; step++) {
    if (step > 1) {
      hm_activity(&par.m, step);
      hm_activity(&ref.m, step);
    }
    if (ins_execute(par.ctx, step, 0.1 * (double)step) != INS_OK)
      fail_msg("step %lld at %d ranks: %s", (long long)step, size, ins_last_error(par.ctx));
    if (ins_execute(ref.ctx, step, 0.1 * (double)step) != INS_OK)
      fail_msg("step %lld at 1 rank: %s", (long long)step, ins_last_error(ref.ctx));
    char what[64];
    snprintf(what, sizeof what, "iso edges, step %lld", (long long)step);
    hm_figs fi = hm_figures(&hm_extract(ref.ctx, "isoedges")->pd, MPI_COMM_SELF);
    hm_figs fc = hm_figures(&hm_extract(ref.ctx, "cutedges")->pd, MPI_COMM_SELF);
    assert_true(fi.lines > 20 && fc.lines > 10); /* something to compare */
    figs_equal(&par, &ref, "iso", what);
    figs_equal(&par, &ref, "isoedges", what);
    figs_equal(&par, &ref, "cut", what);
    figs_equal(&par, &ref, "cutedges", what);
    figs_equal(&par, &ref, "skinedges", what);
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
      cmocka_unit_test(test_shells_apart),
      cmocka_unit_test(test_shells_apart_alloc),
      cmocka_unit_test(test_iso_edges),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) hm_rmtree(root);
  MPI_Finalize();
  return rc;
}
