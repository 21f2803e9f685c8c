/* Planar (2-D) meshes under MPI (run at 1, 2 and 4 ranks): particle paths,
 * streamlines and streaklines cross the partition edges of a quad mesh
 * (kernels/planar.h, seva/partition_match.c: ins_seva_match_planar), the
 * stream function is one continuous field over the ranks
 * (extracts/derive.c), and an isosurface of a quad mesh is its contour
 * lines (kernels/planar.c: ins_planar_contour).
 *
 * The mesh: NX x NY quads of edge H over [0, 3] x [0, 2] in z = Z0, interior
 * nodes moved by up to 0.04 (a function of the global id, so every rank
 * moves a node alike), partitioned in strips of columns: rank r of P holds
 * columns [r NX / P, (r + 1) NX / P).  Rank 0 also runs the whole mesh alone
 * (MPI_COMM_SELF): the reference every partitioned run must reproduce.
 * Linear velocity fields are reproduced exactly by the bilinear quads, so
 * the answers are known by hand: a particle in a uniform flow is at
 * x0 + u t (midpoint RK2 is exact there), one in a solid-body rotation on
 * its circle to the RK2 error, and the stream functions of u = (U, V),
 * u = (x, -y) and u = (-y, x) are U y - V x, x y and -(x^2 + y^2) / 2 with
 * psi = 0 at the corner (0, 0) (global id 0), exact for the trapezoid rule
 * along straight edges. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <math.h>
#include <sys/stat.h>
#include <unistd.h>

#include "alloc.h"
#include "context.h"
#include "derive.h"
#include "render.h"
#include "testutil.h"

#define NX 12
#define NY 8
#define H 0.25
#define Z0 0.5
#define U 0.7
#define V 0.1

static char out_dir[256];
static int g_rank, g_size;

typedef struct pmesh {
  int i0, i1;               /* columns of quads held */
  int64_t n_nodes, n_quad;
  double *xyz, *u, *r2;
  int64_t *conn, *gid, *egid;
  ins_context ctx;
} pmesh;

static void node_xy(int i, int j, double x[2]) {
  x[0] = H * i, x[1] = H * j;
  if (i > 0 && i < NX && j > 0 && j < NY) {
    uint64_t st = (uint64_t)(j * (NX + 1) + i) * 0x9e3779b97f4a7c15ull + 1;
    x[0] += 0.08 * (tu_rand01(&st) - 0.5);
    x[1] += 0.08 * (tu_rand01(&st) - 0.5);
  }
}

/* Velocity kinds: 0 uniform, 1 rotation about (1.5, 1), 2 u = (x, -y), 3 u = (-y, x). */
static void velocity(int kind, const double *x, double *u) {
  switch (kind) {
  case 0: u[0] = U, u[1] = V; break;
  case 1: u[0] = -(x[1] - 1.0), u[1] = x[0] - 1.5; break;
  case 2: u[0] = x[0], u[1] = -x[1]; break;
  default: u[0] = -x[1], u[1] = x[0]; break;
  }
  u[2] = 0.0;
}

static void set_velocity(pmesh *m, int kind) {
  for (int64_t n = 0; n < m->n_nodes; n++) velocity(kind, m->xyz + 3 * n, m->u + 3 * n);
}

/* Columns [i0, i1) of the mesh; local node numbers column by column, from
 * the top of each column down (not the global order). */
static void pmesh_make(pmesh *m, MPI_Comm comm, int rank, int size, const char *sub,
                       const char *extracts) {
  memset(m, 0, sizeof *m);
  m->i0 = rank * NX / size, m->i1 = (rank + 1) * NX / size;
  const int nc = m->i1 - m->i0;
  m->n_nodes = (int64_t)(nc + 1) * (NY + 1);
  m->n_quad = (int64_t)nc * NY;
  m->xyz = malloc((size_t)(3 * m->n_nodes) * sizeof *m->xyz);
  m->u = malloc((size_t)(3 * m->n_nodes) * sizeof *m->u);
  m->r2 = malloc((size_t)m->n_nodes * sizeof *m->r2);
  m->gid = malloc((size_t)m->n_nodes * sizeof *m->gid);
  m->conn = malloc((size_t)(4 * m->n_quad) * sizeof *m->conn);
  m->egid = malloc((size_t)m->n_quad * sizeof *m->egid);
#define LOCAL(i, j) ((int64_t)((i) - m->i0) * (NY + 1) + (NY - (j)))
  for (int i = m->i0; i <= m->i1; i++)
    for (int j = 0; j <= NY; j++) {
      int64_t n = LOCAL(i, j);
      double x[2];
      node_xy(i, j, x);
      m->xyz[3 * n] = x[0], m->xyz[3 * n + 1] = x[1], m->xyz[3 * n + 2] = Z0;
      m->gid[n] = (int64_t)j * (NX + 1) + i;
      m->r2[n] = (x[0] - 1.5) * (x[0] - 1.5) + (x[1] - 1.0) * (x[1] - 1.0);
    }
  int64_t e = 0;
  for (int i = m->i0; i < m->i1; i++)
    for (int j = 0; j < NY; j++, e++) {
      int64_t c[4] = {LOCAL(i, j), LOCAL(i + 1, j), LOCAL(i + 1, j + 1), LOCAL(i, j + 1)};
      memcpy(m->conn + 4 * e, c, sizeof c);
      m->egid[e] = (int64_t)j * NX + i + 1;
    }
#undef LOCAL
  set_velocity(m, 0);
  char dir[400], cfg[4096];
  snprintf(dir, sizeof dir, "%s/%s", out_dir, sub);
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  if (ins_context_create_ext(comm, &o, &m->ctx) != INS_OK)
    fail_msg("context: %s", ins_last_error(m->ctx));
  int blk;
  assert_int_equal(ins_mesh_set_coords(m->ctx, m->n_nodes, INS_FLOAT64, m->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(m->ctx, INS_INT64, m->gid), INS_OK);
  assert_int_equal(
      ins_mesh_add_block(m->ctx, 1, INS_QUAD4, m->n_quad, INS_INT64, m->conn, 0, &blk), INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(m->ctx, blk, INS_INT64, m->egid), INS_OK);
  assert_int_equal(ins_field_nodal(m->ctx, "velocity", INS_VECTOR, INS_FLOAT64, m->u), INS_OK);
  assert_int_equal(ins_field_nodal(m->ctx, "r2", INS_SCALAR, INS_FLOAT64, m->r2), INS_OK);
}

static void pmesh_free(pmesh *m) {
  assert_int_equal(ins_context_destroy(&m->ctx), INS_OK);
  free(m->xyz), free(m->u), free(m->r2), free(m->gid), free(m->conn), free(m->egid);
}

static void exec(pmesh *m, int s, double t) {
  if (ins_execute(m->ctx, s, t) != INS_OK) fail_msg("step %d: %s", s, ins_last_error(m->ctx));
}

static ins_polydata *pd_of(ins_context c, const char *name) {
  for (int i = 0; i < c->n_extracts; i++)
    if (strcmp(c->extracts[i].name, name) == 0) return &c->extracts[i].pd;
  fail_msg("no extract %s", name);
  return NULL;
}

/* The lines of an extract gathered on rank 0 of comm as records
 * (particle_id, n, then x y z t per point), sorted by particle_id (the
 * streaklines' ids are negative and unique; time lines are not asked for). */
typedef struct lines {
  double *d;
  int64_t n, nlines;
} lines;

static void collect(ins_context ctx, MPI_Comm comm, const char *name, lines *out) {
  ins_polydata *pd = pd_of(ctx, name);
  const int64_t *pid = ins_pd_find_cell_array(pd, "particle_id")->data;
  const double *tm = ins_pd_find_point_array(pd, "time")->data;
  int64_t n = 0, cap = 16;
  double *mine = malloc((size_t)cap * sizeof *mine);
  for (int64_t c = 0; c < pd->nlines; c++) {
    const int64_t a = pd->line_off[c], b = pd->line_off[c + 1];
    while (n + 2 + 4 * (b - a) > cap) cap *= 2, mine = realloc(mine, (size_t)cap * sizeof *mine);
    mine[n++] = (double)pid[pd->nverts + c];
    mine[n++] = (double)(b - a);
    for (int64_t k = a; k < b; k++) {
      const int64_t q = pd->line_conn[k];
      for (int d = 0; d < 3; d++) mine[n++] = pd->pts[3 * q + d];
      mine[n++] = tm[q];
    }
  }
  int rank, size;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  int cnt = (int)n, *rc = calloc((size_t)size, sizeof(int)), *rd = calloc((size_t)size, sizeof(int));
  MPI_Gather(&cnt, 1, MPI_INT, rc, 1, MPI_INT, 0, comm);
  int64_t tot = 0;
  for (int r = 0; r < size; r++) rd[r] = (int)tot, tot += rc[r];
  double *all = malloc((size_t)(tot + 1) * sizeof *all);
  MPI_Gatherv(mine, cnt, MPI_DOUBLE, all, rc, rd, MPI_DOUBLE, 0, comm);
  free(mine), free(rc), free(rd);
  out->d = NULL, out->n = out->nlines = 0;
  if (rank != 0) {
    free(all);
    return;
  }
  int64_t nrec = 0;
  for (int64_t p = 0; p < tot; p += 2 + 4 * (int64_t)all[p + 1]) nrec++;
  int64_t *off = malloc((size_t)(nrec + 1) * sizeof *off), k = 0;
  for (int64_t p = 0; p < tot; p += 2 + 4 * (int64_t)all[p + 1]) off[k++] = p;
  for (int64_t i = 1; i < nrec; i++)
    for (int64_t j = i; j > 0 && all[off[j - 1]] > all[off[j]]; j--) {
      int64_t t = off[j];
      off[j] = off[j - 1], off[j - 1] = t;
    }
  out->d = malloc((size_t)(tot + 1) * sizeof *out->d);
  for (int64_t i = 0; i < nrec; i++) {
    const int64_t len = 2 + 4 * (int64_t)all[off[i] + 1];
    memcpy(out->d + out->n, all + off[i], (size_t)len * sizeof *all);
    out->n += len;
  }
  out->nlines = nrec;
  free(off);
  free(all);
}

/* Largest difference between two collections (INFINITY when their layout differs). */
static double lines_diff(const lines *a, const lines *b) {
  if (a->n != b->n || a->nlines != b->nlines) return INFINITY;
  double d = 0;
  for (int64_t k = 0; k < a->n; k++) d = fmax(d, fabs(a->d[k] - b->d[k]));
  return d;
}

/* Run the same config on the whole mesh (rank 0, alone) and on the
 * partitioned one, velocity kind vk, steps 0..nsteps of dt; gather the
 * named extracts' lines. */
static void run_both(const char *cfg, int vk, int nsteps, double dt, const char **names, int nn,
                     lines *ref, lines *par) {
  if (g_rank == 0) {
    pmesh w;
    pmesh_make(&w, MPI_COMM_SELF, 0, 1, "ref", cfg);
    set_velocity(&w, vk);
    for (int s = 0; s <= nsteps; s++) exec(&w, s, dt * s);
    for (int k = 0; k < nn; k++) collect(w.ctx, MPI_COMM_SELF, names[k], &ref[k]);
    pmesh_free(&w);
  }
  MPI_Barrier(MPI_COMM_WORLD);
  pmesh m;
  pmesh_make(&m, MPI_COMM_WORLD, g_rank, g_size, "par", cfg);
  set_velocity(&m, vk);
  for (int s = 0; s <= nsteps; s++) exec(&m, s, dt * s);
  assert_true(m.ctx->mesh.planar);
  if (g_size > 1) assert_true(m.ctx->planar_seva.n_remote >= NY); /* the strip's edges */
  for (int k = 0; k < nn; k++) collect(m.ctx, MPI_COMM_WORLD, names[k], &par[k]);
  pmesh_free(&m);
}

/* A uniform flow: two pathlines and a streamline across every strip, at
 * x0 + u t to 1e-12 (RK2 is exact for a uniform flow on quads that
 * reproduce it), the same at 1, 2 and 4 ranks to 1e-12 (bit for bit in
 * practice), until they leave through x = 3. */
static void test_uniform_paths(void **state) {
  (void)state;
  const char *cfg = "  path:\n    type: particles\n    seeds: {points: [[0.1, 0.9, 0.5], "
                    "[0.05, 0.3, 0.5]]}\n    release: 0\n"
                    "  stream:\n    type: particles\n    mode: streamlines\n    step: 0.05\n"
                    "    max_steps: 200\n    seeds: {points: [[0.1, 0.9, 0.5]]}\n";
  const char *names[2] = {"path", "stream"};
  lines ref[2] = {{0}}, par[2] = {{0}};
  run_both(cfg, 0, 45, 0.1, names, 2, ref, par);
  if (g_rank == 0) {
    assert_int_equal(ref[0].nlines, 2);
    assert_int_equal(ref[1].nlines, 1);
    const double seeds[3][2] = {{0.1, 0.9}, {0.05, 0.3}, {0.1, 0.9}};
    for (int x = 0; x < 2; x++) {
      int64_t p = 0;
      for (int l = 0; p < ref[x].n; l++) {
        const double *s = seeds[x == 0 ? l : 2];
        const int64_t np = (int64_t)ref[x].d[p + 1];
        const double *q = ref[x].d + p + 2;
        double xmax = 0;
        for (int64_t k = 0; k < np; k++, q += 4) {
          /* streamlines: time = the integration time from the seed */
          assert_true(fabs(q[0] - (s[0] + U * q[3])) < 1e-12);
          assert_true(fabs(q[1] - (s[1] + V * q[3])) < 1e-12);
          assert_true(q[2] == Z0);
          xmax = fmax(xmax, q[0]);
        }
        /* it went through every strip: the last point within one step of x = 3 */
        assert_true(xmax > 3.0 - U * 0.1 - 1e-9 && xmax <= 3.0 + 1e-12);
        p += 2 + 4 * np;
      }
      const double d = lines_diff(&ref[x], &par[x]);
      if (!(d <= 1e-12)) fail_msg("%s: %g between 1 and %d ranks", names[x], d, g_size);
      print_message("%s at %d ranks: largest difference from 1 rank %g\n", names[x], g_size, d);
    }
  }
  for (int x = 0; x < 2; x++) free(ref[x].d), free(par[x].d);
}

/* A solid-body rotation about (1.5, 1): pathlines on circles of radius 0.5
 * and 0.9 (through 2 and 4 strips) for more than a turn, each point on its
 * analytic position rotated by w t to the midpoint rule's phase error
 * (w h)^3 / 6 per substep h; a streamline and a streakline of a seed; all
 * the same at 1, 2 and 4 ranks. */
static void test_rotating_paths(void **state) {
  (void)state;
  const char *cfg = "  path:\n    type: particles\n    seeds: {points: [[2.0, 1.0, 0.5], "
                    "[1.5, 1.9, 0.5]]}\n    release: 0\n    substeps: 4\n"
                    "  stream:\n    type: particles\n    mode: streamlines\n    step: 0.05\n"
                    "    max_steps: 150\n    every: 10\n    seeds: {points: [[2.3, 1.0, 0.5]]}\n"
                    "  streak:\n    type: particles\n    seeds: {points: [[1.5, 0.3, 0.5]]}\n"
                    "    release: 0\n    release_every: 0.5\n    streaklines: true\n"
                    "    paths: false\n    every: 10\n";
  const char *names[3] = {"path", "stream", "streak"};
  lines ref[3] = {{0}}, par[3] = {{0}};
  const double dt = 0.1, h = dt / 4;
  run_both(cfg, 1, 70, dt, names, 3, ref, par);
  if (g_rank == 0) {
    assert_int_equal(ref[0].nlines, 2);
    const double seeds[2][2] = {{2.0, 1.0}, {1.5, 1.9}};
    int64_t p = 0;
    for (int l = 0; l < 2; l++) {
      const int64_t np = (int64_t)ref[0].d[p + 1];
      assert_int_equal(np, 71); /* steps 0 .. 70: it never leaves */
      const double *q = ref[0].d + p + 2;
      const double rx = seeds[l][0] - 1.5, ry = seeds[l][1] - 1.0, r = hypot(rx, ry);
      for (int64_t k = 0; k < np; k++, q += 4) {
        const double t = q[3], ex = 1.5 + rx * cos(t) - ry * sin(t),
                     ey = 1.0 + rx * sin(t) + ry * cos(t);
        const double bound = 1.1 * r * h * h * t / 6 + 1e-12;
        if (!(hypot(q[0] - ex, q[1] - ey) <= bound))
          fail_msg("path %d at t = %g: %g from the circle's point (bound %g)", l, t,
                   hypot(q[0] - ex, q[1] - ey), bound);
      }
      p += 2 + 4 * np;
    }
    assert_int_equal(ref[1].nlines, 1);
    assert_int_equal(ref[2].nlines, 1);
    assert_true(ref[2].d[0] == -2.0);          /* seed 0's streakline */
    assert_int_equal((int)ref[2].d[1], 15);    /* releases at 0, 0.5, .. 7.0 */
    for (int x = 0; x < 3; x++) {
      const double d = lines_diff(&ref[x], &par[x]);
      if (!(d <= 1e-12)) fail_msg("%s: %g between 1 and %d ranks", names[x], d, g_size);
      print_message("%s at %d ranks: largest difference from 1 rank %g\n", names[x], g_size, d);
    }
  }
  for (int x = 0; x < 3; x++) free(ref[x].d), free(par[x].d);
}

/* The stream function is one field over the ranks: for three linear flows
 * every node of every rank holds the analytic psi (psi = 0 at global node 0)
 * to 1e-12, so the ranks agree at their shared nodes; and the values equal
 * those of one rank on the whole mesh. */
static void test_stream_function(void **state) {
  (void)state;
  const char *cfg = "  skin:\n    type: surface\n    fields: [velocity_stream_function]\n";
  double *ref = NULL; /* rank 0: psi by global id, 3 flows */
  const int64_t ng = (NX + 1) * (NY + 1);
  if (g_rank == 0) {
    ref = malloc((size_t)(3 * ng) * sizeof *ref);
    pmesh w;
    pmesh_make(&w, MPI_COMM_SELF, 0, 1, "ref", cfg);
    for (int k = 0; k < 3; k++) {
      set_velocity(&w, k == 0 ? 0 : k + 1);
      exec(&w, k, 0.1 * k);
      ins_field *f = NULL;
      assert_int_equal(ins_derive(w.ctx, "velocity_stream_function", &f), INS_OK);
      for (int64_t n = 0; n < w.n_nodes; n++) ref[k * ng + w.gid[n]] = ins_field_nodal_get(f, n, 0);
    }
    pmesh_free(&w);
  }
  pmesh m;
  pmesh_make(&m, MPI_COMM_WORLD, g_rank, g_size, "par", cfg);
  double *mine = malloc((size_t)(3 * ng) * sizeof *mine), *all = malloc((size_t)(3 * ng) * sizeof *all);
  for (int64_t k = 0; k < 3 * ng; k++) mine[k] = -INFINITY;
  double worst = 0;
  for (int k = 0; k < 3; k++) {
    set_velocity(&m, k == 0 ? 0 : k + 1);
    exec(&m, k, 0.1 * k);
    ins_field *f = NULL;
    assert_int_equal(ins_derive(m.ctx, "velocity_stream_function", &f), INS_OK);
    for (int64_t n = 0; n < m.n_nodes; n++) {
      const double *x = m.xyz + 3 * n, psi = ins_field_nodal_get(f, n, 0);
      const double exact = k == 0 ? U * x[1] - V * x[0]
                         : k == 1 ? x[0] * x[1]
                                  : -0.5 * (x[0] * x[0] + x[1] * x[1]);
      worst = fmax(worst, fabs(psi - exact));
      mine[k * ng + m.gid[n]] = psi;
    }
  }
  if (!(worst <= 1e-12)) fail_msg("rank %d: stream function %g from psi (%d ranks)", g_rank, worst, g_size);
  /* shared nodes: every rank holding a node has the same value (max == min) */
  MPI_Allreduce(mine, all, (int)(3 * ng), MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
  for (int64_t k = 0; k < 3 * ng; k++)
    if (mine[k] == -INFINITY) mine[k] = INFINITY;
  double *lo = malloc((size_t)(3 * ng) * sizeof *lo);
  MPI_Allreduce(mine, lo, (int)(3 * ng), MPI_DOUBLE, MPI_MIN, MPI_COMM_WORLD);
  if (g_rank == 0) {
    double dj = 0, dr = 0;
    for (int64_t k = 0; k < 3 * ng; k++) {
      dj = fmax(dj, all[k] - lo[k]);
      dr = fmax(dr, fabs(all[k] - ref[k]));
    }
    print_message("stream function at %d ranks: jump at shared nodes %g, from 1 rank %g\n",
                  g_size, dj, dr);
    assert_true(dj <= 1e-12);
    assert_true(dr <= 1e-12);
  }
  free(mine), free(all), free(lo), free(ref);
  pmesh_free(&m);
}

/* Contour lines: the isosurface of r2 = |x - (1.5, 1)|^2 on the quads at
 * levels 0.49 and 0.09 is two circles of radius R = 0.7 and 0.3.  Counted
 * from the nodal values of each rank's quads: one segment per quad whose
 * corners straddle a level (two in a saddle), one point per crossed edge;
 * every point lies within the interpolation error of the circle (r2 is
 * convex, so linear interpolation along an edge of length L puts the point
 * inside, by at most L^2 / (8 R)); at one rank every point closes two
 * segments; the length is 2 pi R to the error of the chords; and the
 * totals over the ranks equal one rank's. */
static void contour_stats(pmesh *m, const double *lev, const double R[2], double len[2], int64_t nseg[2],
                          bool closed) {
  ins_polydata *pd = pd_of(m->ctx, "iso");
  const float *lv = ins_pd_find_point_array(pd, "r2")->data;
  const int64_t *eid = ins_pd_find_cell_array(pd, "element_id")->data;
  assert_int_equal(pd->npolys, 0);
  int64_t want_seg = 0, want_pts = 0;
  /* by hand: crossed edges (each counted from the quad below or left of it,
   * or from the quad that holds it alone) and crossings per quad */
  for (int l = 0; l < 2; l++) {
    for (int64_t q = 0; q < m->n_quad; q++) {
      const int64_t *c = m->conn + 4 * q;
      int nx = 0;
      for (int j = 0; j < 4; j++) nx += (m->r2[c[j]] >= lev[l]) != (m->r2[c[(j + 1) & 3]] >= lev[l]);
      assert_true(nx == 0 || nx == 2); /* no saddle on this mesh */
      want_seg += nx / 2;
      /* edges 0 (bottom) and 3 (left) are this quad's; 1 (right) and 2 (top)
       * when no quad of this rank lies beyond them */
      const int64_t i = (m->egid[q] - 1) % NX, j = (m->egid[q] - 1) / NX;
      for (int k = 0; k < 4; k++) {
        const bool own = k == 0 || k == 3 || (k == 1 && i + 1 == m->i1) || (k == 2 && j + 1 == NY);
        if (own && (m->r2[c[k]] >= lev[l]) != (m->r2[c[(k + 1) & 3]] >= lev[l])) want_pts++;
      }
    }
  }
  assert_int_equal(pd->nlines, want_seg);
  assert_int_equal(pd->npts, want_pts);
  int64_t *use = calloc((size_t)pd->npts + 1, sizeof *use);
  len[0] = len[1] = 0;
  nseg[0] = nseg[1] = 0;
  for (int64_t c = 0; c < pd->nlines; c++) {
    assert_int_equal(pd->line_off[c + 1] - pd->line_off[c], 2);
    const int64_t a = pd->line_conn[pd->line_off[c]], b = pd->line_conn[pd->line_off[c] + 1];
    const int l = lv[a] == (float)lev[0] ? 0 : 1;
    assert_true(lv[b] == lv[a]);
    len[l] += hypot(pd->pts[3 * a] - pd->pts[3 * b], pd->pts[3 * a + 1] - pd->pts[3 * b + 1]);
    nseg[l]++;
    use[a]++, use[b]++;
    /* the segment's quad straddles the level */
    int64_t q = 0;
    while (q < m->n_quad && m->egid[q] != eid[c]) q++;
    assert_true(q < m->n_quad);
    double lo = INFINITY, hi = -INFINITY;
    for (int j = 0; j < 4; j++) lo = fmin(lo, m->r2[m->conn[4 * q + j]]), hi = fmax(hi, m->r2[m->conn[4 * q + j]]);
    assert_true(lo < lev[l] && hi >= lev[l]);
  }
  const double L = H + 0.08; /* the longest edge */
  for (int64_t k = 0; k < pd->npts; k++) {
    const double *x = pd->pts + 3 * k;
    const int l = lv[k] == (float)lev[0] ? 0 : 1;
    const double r = hypot(x[0] - 1.5, x[1] - 1.0);
    assert_true(r <= R[l] + 1e-12 && r >= R[l] - L * L / (8 * R[l]));
    assert_true(x[2] == Z0);
    if (closed) assert_int_equal(use[k], 2);
  }
  free(use);
}

static void test_contour(void **state) {
  (void)state;
  const char *cfg = "  iso:\n    type: isosurface\n    field: r2\n    values: [0.49, 0.09]\n";
  const double lev[2] = {0.49, 0.09}, R[2] = {0.7, 0.3};
  double rlen[2] = {0}, rn[2] = {0};
  if (g_rank == 0) {
    pmesh w;
    pmesh_make(&w, MPI_COMM_SELF, 0, 1, "ref", cfg);
    exec(&w, 0, 0.0);
    int64_t ns[2];
    contour_stats(&w, lev, R, rlen, ns, true);
    rn[0] = (double)ns[0], rn[1] = (double)ns[1];
    for (int l = 0; l < 2; l++) {
      /* chords of a circle: each short of its arc by c^3 / (24 R^2); inside by up to L^2 / 8R */
      const double c = 2 * M_PI * R[l] / rn[l], L = H + 0.08;
      const double lo = 2 * M_PI * (R[l] - L * L / (8 * R[l])) - rn[l] * c * c * c / (24 * R[l] * R[l]);
      print_message("contour r = %g: %g segments, length %.6f (2 pi r = %.6f, bound %.6f)\n", R[l],
                    rn[l], rlen[l], 2 * M_PI * R[l], lo);
      assert_true(rlen[l] <= 2 * M_PI * R[l] && rlen[l] >= lo);
    }
    pmesh_free(&w);
  }
  pmesh m;
  pmesh_make(&m, MPI_COMM_WORLD, g_rank, g_size, "par", cfg);
  exec(&m, 0, 0.0);
  double len[2];
  int64_t ns[2];
  contour_stats(&m, lev, R, len, ns, g_size == 1);
  double v[4] = {len[0], len[1], (double)ns[0], (double)ns[1]}, tot[4];
  MPI_Reduce(v, tot, 4, MPI_DOUBLE, MPI_SUM, 0, MPI_COMM_WORLD);
  if (g_rank == 0)
    for (int l = 0; l < 2; l++) {
      assert_true(tot[2 + l] == rn[l]);
      assert_true(fabs(tot[l] - rlen[l]) <= 1e-12);
    }
  pmesh_free(&m);
}

/* The stream function is continuous over the ranks in what scenes draw
 * too: at a step where only the scene is due (its extract runs for it, not
 * at the extract's own cadence) and in an in-between frame (the extract
 * re-run on the interpolated state: a uniform flow (U, V) at step 0 and
 * 2 (U, V) at step 2, so 1.5 (U, V) half way).  Every point of every rank's
 * piece carries U y - V x times 2 and 1.5 (float32). */
static void check_psi(const ins_polydata *pd, double k, const char *what) {
  const ins_array *a = ins_pd_find_point_array((ins_polydata *)pd, "velocity_stream_function");
  assert_non_null(a);
  const float *v = a->data;
  double worst = 0;
  for (int64_t i = 0; i < pd->npts; i++) {
    const double *x = pd->pts + 3 * i;
    worst = fmax(worst, fabs(v[i] - k * (U * x[1] - V * x[0])));
  }
  if (!(worst < 1e-6)) fail_msg("%s, rank %d of %d: psi off by %g", what, g_rank, g_size, worst);
}

static void test_stream_scenes(void **state) {
  (void)state;
  const char *cfg = "  skin:\n    type: surface\n    every: 4\n    fields: [velocity_stream_function]\n"
                    "scenes:\n  psi:\n    extracts: [skin]\n    every: 2\n    inbetween: 1\n"
                    "    color_by: {field: velocity_stream_function, range: [-1, 3]}\n"
                    "    image: {width: 48, height: 32}\n";
  pmesh m;
  pmesh_make(&m, MPI_COMM_WORLD, g_rank, g_size, "scenes", cfg);
  exec(&m, 0, 0.0);
  exec(&m, 1, 0.1);
  for (int64_t n = 0; n < m.n_nodes; n++) m.u[3 * n] = 2 * U, m.u[3 * n + 1] = 2 * V;
  exec(&m, 2, 0.2);
  check_psi(pd_of(m.ctx, "skin"), 2.0, "scene-only step");
  const ins_polydata *tw = ins_scenes_tween_pd(m.ctx, 0, 0);
  assert_non_null(tw);
  assert_true(tw->npts > 0);
  check_psi(tw, 1.5, "in-between frame");
  pmesh_free(&m);
}

/* Allocation failures on the last rank, in the first step (the commit: the
 * planar detection and edge matching) and in later steps (the particles'
 * exchanges, the stream function's join, the contour lines, a capped clip):
 * every rank returns an error when one fired there (the failing rank
 * INS_ERR_NOMEM, the others that or INS_ERR_REMOTE), none hangs, nothing
 * leaks, and the next step succeeds with the stream function exact. */
static const char *fail_cfg =
    "  path:\n    type: particles\n    seeds: {points: [[0.1, 0.9, 0.5], [2.0, 1.0, 0.5]]}\n"
    "    release: 0\n    release_every: 0.3\n    streaklines: true\n"
    "  skin:\n    type: surface\n    fields: [velocity_stream_function]\n"
    "    clip: {point: [1.5, 0, 0], normal: [1, 0, 0], cap: true}\n"
    "  iso:\n    type: isosurface\n    field: r2\n    values: [0.49]\n";

static void agreed(ins_status st, bool fired_here, const char *what, long n) {
  int mine = st != INS_OK, lo, hi, f = fired_here, fa;
  MPI_Allreduce(&mine, &lo, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  MPI_Allreduce(&mine, &hi, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Allreduce(&f, &fa, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (lo != hi) fail_msg("%s n=%ld: the ranks disagree (rank %d: %s)", what, n, g_rank, ins_status_string(st));
  if (!fa && st != INS_OK) fail_msg("%s n=%ld: %s without a failure", what, n, ins_status_string(st));
  if (fired_here && st != INS_ERR_NOMEM && st != INS_OK)
    fail_msg("%s n=%ld: %s on the failing rank", what, n, ins_status_string(st));
  if (!fired_here && st != INS_OK && st != INS_ERR_REMOTE && st != INS_ERR_NOMEM)
    fail_msg("%s n=%ld: %s on another rank", what, n, ins_status_string(st));
}

static void psi_exact(pmesh *m) {
  ins_field *f = NULL;
  assert_int_equal(ins_derive(m->ctx, "velocity_stream_function", &f), INS_OK);
  for (int64_t n = 0; n < m->n_nodes; n++) {
    const double *x = m->xyz + 3 * n;
    assert_true(fabs(ins_field_nodal_get(f, n, 0) - (U * x[1] - V * x[0])) < 1e-12);
  }
}

static long sample_next(long n, long total) {
  long stride = total / 14 > 1 ? total / 14 : 1;
  return n < 4 ? n + 1 : n + stride;
}

static void test_alloc_failures(void **state) {
  (void)state;
  const int target = g_size - 1;
  int64_t base = ins__alloc_live_bytes();
  /* the first step's allocations on the target, for the sample */
  pmesh m;
  pmesh_make(&m, MPI_COMM_WORLD, g_rank, g_size, "fail", fail_cfg);
  long c0 = ins__alloc_count();
  exec(&m, 0, 0.0);
  long total = ins__alloc_count() - c0;
  MPI_Bcast(&total, 1, MPI_LONG, target, MPI_COMM_WORLD);
  pmesh_free(&m);
  long tried = 0;
  for (long n = 1; n <= total + 1; n = sample_next(n, total)) {
    pmesh_make(&m, MPI_COMM_WORLD, g_rank, g_size, "fail", fail_cfg);
    c0 = ins__alloc_count();
    if (g_rank == target) ins__alloc_fail_at(n);
    ins_status st = ins_execute(m.ctx, 0, 0.0);
    bool fired = g_rank == target && ins__alloc_count() - c0 >= n;
    ins__alloc_fail_at(0);
    agreed(st, fired, "first step", n);
    exec(&m, 1, 0.1);
    psi_exact(&m);
    pmesh_free(&m);
    tried++;
  }
  /* later steps, in one context */
  pmesh_make(&m, MPI_COMM_WORLD, g_rank, g_size, "fail", fail_cfg);
  exec(&m, 0, 0.0);
  exec(&m, 1, 0.1);
  c0 = ins__alloc_count();
  exec(&m, 2, 0.2);
  total = ins__alloc_count() - c0;
  MPI_Bcast(&total, 1, MPI_LONG, target, MPI_COMM_WORLD);
  int s = 3;
  for (long n = 1; n <= total + 1; n = sample_next(n, total), s += 2) {
    c0 = ins__alloc_count();
    if (g_rank == target) ins__alloc_fail_at(n);
    ins_status st = ins_execute(m.ctx, s, 0.1 * s);
    bool fired = g_rank == target && ins__alloc_count() - c0 >= n;
    ins__alloc_fail_at(0);
    agreed(st, fired, "later step", n);
    exec(&m, s + 1, 0.1 * (s + 1));
    psi_exact(&m);
    tried++;
  }
  pmesh_free(&m);
  if (ins__alloc_live_bytes() != base)
    fail_msg("%lld bytes leaked", (long long)(ins__alloc_live_bytes() - base));
  if (g_rank == 0) print_message("allocation failures: %ld points tried at %d ranks\n", tried, g_size);
}

static int setup(void **state) {
  (void)state;
  MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
  MPI_Comm_size(MPI_COMM_WORLD, &g_size);
  return 0;
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_uniform_paths),
      cmocka_unit_test(test_rotating_paths),
      cmocka_unit_test(test_stream_function),
      cmocka_unit_test(test_contour),
      cmocka_unit_test(test_stream_scenes),
      cmocka_unit_test(test_alloc_failures),
  };
  return TU_MPI_MAIN("/tmp/ins_planar_mpi_XXXXXX", out_dir, tests, setup);
}
