/* 2-D (planar) meshes: probes, vector grids, particle paths and streamlines on
 * a quad4-only mesh in the plane z = 0.5 (kernels/planar.c, locate.c).
 *
 * The mesh: 8 x 6 quads of edge 0.5 over [0,4] x [0,3], interior nodes moved
 * by up to 0.1 (general quads: the inverse map needs Newton), nodes and quads
 * numbered in a shuffled order.  The fields: a uniform flow u = (U, V, 0) and
 * p = 1 + 2x + 3y.  Isoparametric quads reproduce linear fields exactly, so
 * every value below is known by hand: a probe reads p and u at its point, a
 * vector grid point carries u and p of its point, a particle released at x0
 * is at x0 + u (t - t0), and a streamline is the straight line from its seed
 * along u, with points step |u| apart. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <math.h>
#include <unistd.h>

#include "context.h"
#include "derive.h"
#include "testutil.h"

#define NX 8
#define NY 6
#define H 0.5
#define Z0 0.5
#define U 0.7
#define V 0.3

static char out_dir[256];

typedef struct quads {
  int64_t n_nodes, n_quad;
  double *xyz, *p, *u;
  int64_t *conn, *gid;
} quads;

static void quads_make(quads *q, unsigned seed) {
  int64_t nn = (NX + 1) * (NY + 1), ne = NX * NY;
  uint64_t st = seed;
  int64_t *perm = malloc((size_t)nn * sizeof *perm), *eperm = malloc((size_t)ne * sizeof *eperm);
  for (int64_t i = 0; i < nn; i++) perm[i] = i;
  for (int64_t i = 0; i < ne; i++) eperm[i] = i;
  for (int64_t i = nn - 1; i > 0; i--) {
    int64_t j = (int64_t)(tu_rand(&st) % (uint64_t)(i + 1)), t = perm[i];
    perm[i] = perm[j], perm[j] = t;
  }
  for (int64_t i = ne - 1; i > 0; i--) {
    int64_t j = (int64_t)(tu_rand(&st) % (uint64_t)(i + 1)), t = eperm[i];
    eperm[i] = eperm[j], eperm[j] = t;
  }
  q->n_nodes = nn, q->n_quad = ne;
  q->xyz = malloc((size_t)(3 * nn) * sizeof *q->xyz);
  q->p = malloc((size_t)nn * sizeof *q->p);
  q->u = malloc((size_t)(3 * nn) * sizeof *q->u);
  q->gid = malloc((size_t)nn * sizeof *q->gid);
  q->conn = malloc((size_t)(4 * ne) * sizeof *q->conn);
  for (int j = 0; j <= NY; j++)
    for (int i = 0; i <= NX; i++) {
      int64_t s = j * (NX + 1) + i, n = perm[s];
      double dx = 0, dy = 0;
      if (i > 0 && i < NX && j > 0 && j < NY) {
        dx = 0.2 * (tu_rand01(&st) - 0.5);
        dy = 0.2 * (tu_rand01(&st) - 0.5);
      }
      double *x = q->xyz + 3 * n;
      x[0] = H * i + dx, x[1] = H * j + dy, x[2] = Z0;
      q->gid[n] = s;
      q->p[n] = 1 + 2 * x[0] + 3 * x[1];
      q->u[3 * n] = U, q->u[3 * n + 1] = V, q->u[3 * n + 2] = 0;
    }
  for (int j = 0; j < NY; j++)
    for (int i = 0; i < NX; i++) {
      int64_t e = eperm[j * NX + i], s = j * (NX + 1) + i;
      int64_t c[4] = {s, s + 1, s + NX + 2, s + NX + 1}; /* counter-clockwise */
      for (int k = 0; k < 4; k++) q->conn[4 * e + k] = perm[c[k]];
    }
  free(perm);
  free(eperm);
}

static void quads_free(quads *q) {
  free(q->xyz), free(q->p), free(q->u), free(q->conn), free(q->gid);
}

static ins_context start(quads *q, const char *extracts) {
  char cfg[4096];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", out_dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context c = NULL;
  if (ins_context_create_ext(MPI_COMM_WORLD, &o, &c) != INS_OK)
    fail_msg("context: %s", ins_last_error(c));
  int blk;
  assert_int_equal(ins_mesh_set_coords(c, q->n_nodes, INS_FLOAT64, q->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(c, INS_INT64, q->gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_QUAD4, q->n_quad, INS_INT64, q->conn, 0, &blk),
                   INS_OK);
  assert_int_equal(ins_field_nodal(c, "p", INS_SCALAR, INS_FLOAT64, q->p), INS_OK);
  assert_int_equal(ins_field_nodal(c, "velocity", INS_VECTOR, INS_FLOAT64, q->u), INS_OK);
  return c;
}

static void exec(ins_context c, int s, double t) {
  if (ins_execute(c, s, t) != INS_OK) fail_msg("step %d: %s", s, ins_last_error(c));
}

static ins_polydata *pd_of(ins_context c, const char *name) {
  for (int i = 0; i < c->n_extracts; i++)
    if (strcmp(c->extracts[i].name, name) == 0) return &c->extracts[i].pd;
  fail_msg("no extract %s", name);
  return NULL;
}

/* The mesh is recognised as planar; probes read exact values (p, u) at points
 * inside quads, and NaN outside the mesh. */
static void test_probes(void **state) {
  (void)state;
  quads q;
  quads_make(&q, 3);
  ins_context c = start(&q, "  wake:\n    type: probes\n    fields: [p, velocity]\n"
                            "    points: [[1.3, 0.7, 0.5], [3.9, 2.2, 0.5], [0.61, 2.93, 0.5],"
                            " [5, 1, 0.5]]\n");
  exec(c, 0, 0.0);
  assert_true(c->mesh.planar);
  assert_true(fabs(c->mesh.planar_z - Z0) < 1e-15);
  char path[512], line[4096];
  snprintf(path, sizeof path, "%s/wake.csv", out_dir);
  FILE *f = fopen(path, "r");
  assert_non_null(f);
  assert_non_null(fgets(line, sizeof line, f)); /* header */
  assert_non_null(fgets(line, sizeof line, f));
  fclose(f);
  double v[2 + 4 * 4];
  char *s = line;
  for (int k = 0; k < 2 + 16; k++) {
    char *end;
    v[k] = strtod(s, &end);
    assert_true(end != s);
    s = end + (*end == ',');
  }
  const double pts[3][2] = {{1.3, 0.7}, {3.9, 2.2}, {0.61, 2.93}};
  for (int k = 0; k < 3; k++) {
    const double *r = v + 2 + 4 * k;
    assert_true(fabs(r[0] - (1 + 2 * pts[k][0] + 3 * pts[k][1])) < 1e-12);
    assert_true(fabs(r[1] - U) < 1e-14 && fabs(r[2] - V) < 1e-14 && fabs(r[3]) < 1e-14);
  }
  assert_true(isnan(v[2 + 12])); /* outside the mesh */
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  quads_free(&q);
}

/* A vector grid on the mesh's plane: 11 x 6 points at x = -0.45 + 0.5 i
 * (i = 0..10), y = 0.25 + 0.5 j; x = 0.05 .. 3.55 (i = 1..8) is inside:
 * 8 x 6 = 48 points, each with u and p exact. */
static void test_vector_grid(void **state) {
  (void)state;
  quads q;
  quads_make(&q, 5);
  ins_context c = start(&q, "  arrows:\n    type: vector_grid\n    vector: velocity\n"
                            "    fields: [p]\n"
                            "    plane: {origin: [-0.45, 0.25, 0.5], u: [5, 0, 0], v: [0, 2.5, 0]}\n"
                            "    dims: [11, 6]\n");
  exec(c, 0, 0.0);
  ins_polydata *pd = pd_of(c, "arrows");
  assert_int_equal(pd->nverts, 48);
  const double *vd = ins_pd_find_point_array(pd, "velocity")->data;
  const double *pp = ins_pd_find_point_array(pd, "p")->data;
  for (int64_t k = 0; k < pd->nverts; k++) {
    int64_t i = pd->vert_conn[k];
    const double *x = pd->pts + 3 * i;
    assert_true(x[0] > 0 && x[0] < 4 && x[1] > 0 && x[1] < 3 && x[2] == Z0);
    assert_true(fabs(vd[3 * i] - U) < 1e-14 && fabs(vd[3 * i + 1] - V) < 1e-14 &&
                fabs(vd[3 * i + 2]) < 1e-14);
    assert_true(fabs(pp[i] - (1 + 2 * x[0] + 3 * x[1])) < 1e-12);
  }
  /* an arrow (9 polygons) per point */
  assert_int_equal(pd->npolys, 9 * 48);
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  quads_free(&q);
}

/* A particle released at (0.3, 0.4) at t = 0 moves on the straight line
 * x0 + u t at speed |u| until it leaves the mesh; a streamline from the same
 * seed is the same line, its points `step` |u| apart. */
static void test_paths(void **state) {
  (void)state;
  quads q;
  quads_make(&q, 7);
  ins_context c =
      start(&q, "  path:\n    type: particles\n    seeds: {points: [[0.3, 0.4, 0.5]]}\n"
                "    release: 0\n"
                "  stream:\n    type: particles\n    mode: streamlines\n    step: 0.05\n"
                "    seeds: {points: [[0.3, 0.4, 0.5]]}\n");
  const double dt = 0.25;
  int npts_last = 0;
  for (int s = 0; s <= 24; s++) {
    exec(c, s, dt * s);
    ins_polydata *pd = pd_of(c, "path");
    if (s == 0) continue; /* one point at the release: no line yet */
    assert_int_equal(pd->nlines, 1);
    const double *tm = ins_pd_find_point_array(pd, "time")->data;
    int64_t a = pd->line_off[0], b = pd->line_off[1];
    /* the particle leaves at x = 4 - ... : t = (4 - 0.3) / U = 5.29 */
    for (int64_t k = a; k < b; k++) {
      int64_t i = pd->line_conn[k];
      const double *x = pd->pts + 3 * i;
      assert_true(fabs(x[0] - (0.3 + U * tm[i])) < 1e-12);
      assert_true(fabs(x[1] - (0.4 + V * tm[i])) < 1e-12);
      assert_true(fabs(x[2] - Z0) < 1e-15);
      assert_true(tm[i] <= 0.3 / U + (4 - 0.3) / U);
    }
    if (dt * s < (4 - 0.3) / U) { /* inside: the last point is at the current time */
      assert_true(fabs(tm[pd->line_conn[b - 1]] - dt * s) < 1e-12);
    }
    npts_last = (int)(b - a);
  }
  assert_true(npts_last >= 21); /* steps 0 .. 5.25 recorded, then it left */
  ins_polydata *sd = pd_of(c, "stream");
  assert_int_equal(sd->nlines, 1);
  int64_t a = sd->line_off[0], b = sd->line_off[1];
  /* From (0.3, 0.4) along (0.7, 0.3) the line leaves through y = 3 at
   * t = 2.6 / 0.3 = 8.67 or x = 4 at t = 5.29: 5.29 / 0.05 = 105 steps. */
  assert_true(b - a >= 100 && b - a <= 110);
  const double sp = 0.05 * sqrt(U * U + V * V);
  for (int64_t k = a; k < b; k++) {
    const double *x = sd->pts + 3 * sd->line_conn[k];
    double t = (x[0] - 0.3) / U;
    assert_true(fabs(x[1] - (0.4 + V * t)) < 1e-12);
    if (k > a && k < b - 1) {
      const double *y = sd->pts + 3 * sd->line_conn[k - 1];
      assert_true(fabs(hypot(x[0] - y[0], x[1] - y[1]) - sp) < 1e-12);
    }
  }
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  quads_free(&q);
}

/* Distance from point x to the polyline of cell c of pd. */
static double dist_to_line(const ins_polydata *pd, int64_t c, const double *x) {
  double best = INFINITY;
  for (int64_t k = pd->line_off[c]; k + 1 < pd->line_off[c + 1]; k++) {
    const double *a = pd->pts + 3 * pd->line_conn[k], *b = pd->pts + 3 * pd->line_conn[k + 1];
    double ab[2] = {b[0] - a[0], b[1] - a[1]}, ax[2] = {x[0] - a[0], x[1] - a[1]};
    double l2 = ab[0] * ab[0] + ab[1] * ab[1];
    double t = l2 > 0 ? (ax[0] * ab[0] + ax[1] * ab[1]) / l2 : 0;
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    best = fmin(best, hypot(ax[0] - t * ab[0], ax[1] - t * ab[1]));
  }
  return best;
}

/* Streaklines of a steady flow are its streamlines: a solid-body rotation
 * u = w (-(y - 1.5), x - 2) about (2, 1.5) (linear: exact on the quads), a
 * seed at radius 0.8 releasing a particle every 0.25 for 30 steps.  The
 * streakline joins the 30 particles, the newest (at the seed) first, and
 * every one lies on the streamline from the same seed (a circle, integrated
 * with step 0.02) to 1e-3: the particles' midpoint-RK2 steps (dt = 0.0625)
 * drift outwards by about (w dt)^4 / 8 r per step, 2e-4 over the run, and the
 * streamline's chords miss the circle by (0.016)^2 / (8 r) = 4e-5. */
static void test_streaklines(void **state) {
  (void)state;
  quads q;
  quads_make(&q, 13);
  const double w = 1.0;
  for (int64_t i = 0; i < q.n_nodes; i++) {
    q.u[3 * i] = -w * (q.xyz[3 * i + 1] - 1.5);
    q.u[3 * i + 1] = w * (q.xyz[3 * i] - 2.0);
  }
  ins_context c =
      start(&q, "  streak:\n    type: particles\n    seeds: {points: [[2.8, 1.5, 0.5]]}\n"
                "    release: 0\n    release_every: 0.25\n    streaklines: true\n    paths: false\n"
                "  stream:\n    type: particles\n    mode: streamlines\n    step: 0.02\n"
                "    max_steps: 400\n    seeds: {points: [[2.8, 1.5, 0.5]]}\n");
  for (int s = 0; s < 30; s++) exec(c, s, 0.25 * s);
  ins_polydata *sk = pd_of(c, "streak"), *sl = pd_of(c, "stream");
  assert_int_equal(sl->nlines, 1);
  assert_int_equal(sk->nlines, 1);
  const int64_t *pid = ins_pd_find_cell_array(sk, "particle_id")->data;
  assert_int_equal(pid[sk->nverts], -2); /* seed 0's streakline */
  int64_t a = sk->line_off[0], b = sk->line_off[1];
  assert_int_equal(b - a, 30);
  const double *x0 = sk->pts + 3 * sk->line_conn[a];
  assert_true(fabs(x0[0] - 2.8) < 1e-12 && fabs(x0[1] - 1.5) < 1e-12);
  for (int64_t k = a; k < b; k++) {
    const double *x = sk->pts + 3 * sk->line_conn[k];
    assert_true(dist_to_line(sl, 0, x) < 1e-3);
    /* older particles further round the circle (angle w (t - t_release)) */
    double ang = atan2(x[1] - 1.5, x[0] - 2.0);
    if (ang < -1e-9) ang += 2 * M_PI;
    double expect = w * 0.25 * (double)(k - a);
    while (expect >= 2 * M_PI) expect -= 2 * M_PI;
    /* the midpoint rule's phase error, (w dt)^3 / 6 per step of 0.0625, is 1.6e-4
     * per 0.25 of age (measured 1.63e-4) */
    const double tol = 2e-4 * (double)(k - a) + 1e-9;
    assert_true(fabs(ang - expect) < tol || fabs(fabs(ang - expect) - 2 * M_PI) < tol);
  }
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  quads_free(&q);
}

/* The stream function of a uniform flow is psi = U y - V x (+ 0 at the
 * reference node, the one of smallest global id: the corner (0, 0)), and of
 * the linear flow u = (x, -y) psi = x y: the trapezoid rule along straight
 * edges is exact for both, on the distorted quads too.  The gradient
 * quantities work on the quads as well: a solid-body rotation has vorticity
 * (0, 0, 2) and divergence 0 at every node. */
static void test_stream_function(void **state) {
  (void)state;
  quads q;
  quads_make(&q, 11);
  ins_context c = start(&q, "  skin:\n    type: surface\n    fields: [velocity_stream_function]\n");
  exec(c, 0, 0.0);
  ins_field *f = NULL;
  assert_int_equal(ins_derive(c, "velocity_stream_function", &f), INS_OK);
  for (int64_t i = 0; i < q.n_nodes; i++) {
    const double *x = q.xyz + 3 * i;
    assert_true(fabs(ins_field_nodal_get(f, i, 0) - (U * x[1] - V * x[0])) < 1e-13);
  }
  /* the surface carries it (float32) */
  ins_polydata *pd = pd_of(c, "skin");
  assert_int_equal(pd->npolys, NX * NY);
  const float *ps = ins_pd_find_point_array(pd, "velocity_stream_function")->data;
  for (int64_t k = 0; k < pd->npts; k++) {
    const double *x = pd->pts + 3 * k;
    assert_true(fabs(ps[k] - (U * x[1] - V * x[0])) < 1e-6);
  }
  for (int64_t i = 0; i < q.n_nodes; i++) {
    q.u[3 * i] = q.xyz[3 * i];
    q.u[3 * i + 1] = -q.xyz[3 * i + 1];
  }
  exec(c, 1, 0.1);
  assert_int_equal(ins_derive(c, "velocity_stream_function", &f), INS_OK);
  for (int64_t i = 0; i < q.n_nodes; i++) {
    const double *x = q.xyz + 3 * i;
    assert_true(fabs(ins_field_nodal_get(f, i, 0) - x[0] * x[1]) < 1e-13);
  }
  /* solid-body rotation u = (-y, x): vorticity (0, 0, 2), divergence 0, exact */
  for (int64_t i = 0; i < q.n_nodes; i++) {
    q.u[3 * i] = -q.xyz[3 * i + 1];
    q.u[3 * i + 1] = q.xyz[3 * i];
  }
  exec(c, 2, 0.2);
  ins_field *om = NULL, *dv = NULL;
  assert_int_equal(ins_derive(c, "velocity_vorticity", &om), INS_OK);
  assert_int_equal(ins_derive(c, "velocity_divergence", &dv), INS_OK);
  for (int64_t i = 0; i < q.n_nodes; i++) {
    assert_true(fabs(ins_field_nodal_get(om, i, 0)) < 1e-12);
    assert_true(fabs(ins_field_nodal_get(om, i, 1)) < 1e-12);
    assert_true(fabs(ins_field_nodal_get(om, i, 2) - 2.0) < 1e-12);
    assert_true(fabs(ins_field_nodal_get(dv, i, 0)) < 1e-12);
  }
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  quads_free(&q);
}

/* A quad mesh that is not planar (one node lifted) is not treated as 2-D:
 * nothing is located (the probe reads NaN), no failure. */
static void test_not_planar(void **state) {
  (void)state;
  quads q;
  quads_make(&q, 9);
  q.xyz[3 * 5 + 2] += 0.1;
  ins_context c = start(&q, "  wake:\n    type: probes\n    fields: [p]\n"
                            "    points: [[1.3, 0.7, 0.5]]\n");
  exec(c, 0, 0.0);
  assert_false(c->mesh.planar);
  ins_field *f = NULL;
  assert_int_equal(ins_derive(c, "velocity_stream_function", &f), INS_ERR_FIELD);
  assert_non_null(strstr(ins_last_error(c), "planar mesh"));
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  quads_free(&q);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_planar_%d", (int)getpid());
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_probes),
      cmocka_unit_test(test_vector_grid),
      cmocka_unit_test(test_paths),
      cmocka_unit_test(test_streaklines),
      cmocka_unit_test(test_stream_function),
      cmocka_unit_test(test_not_planar),
  };
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
  if (system(cmd) != 0) r++;
  MPI_Finalize();
  return r;
}
