/* Tests of insitu/trace.c: the RK2 particle kernel (solid-body rotation,
 * time interpolation, leaving the mesh) and the `particles` extract, whose
 * traces must be the same at 1, 2 and 4 ranks (this file runs as an MPI test);
 * also the vector grid (vgrid.c) next to failed elements at partition seams,
 * which needs the same partitioned meshes. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>
#include <math.h>
#include <unistd.h>

#include "context.h"
#include "particles.h"
#include "particle.h"
#include "testutil.h"

/* ---------------------------------------------------------------- kernel */

/* A box [-1,1]x[-1,1]x[0,0.25] of nx x nx x 1 hexes (permuted numbering). */
typedef struct kmesh {
  tu_box b;
  ins_mesh m;
  ins_block blk;
  ins_seva s;
  ins_locator L;
  double *u;        /* nodal velocity, 3 per node */
  ins_field f;
} kmesh;

static void kmesh_make(kmesh *k, int nx) {
  memset(k, 0, sizeof *k);
  tu_box_make(&k->b, nx, nx, 1, 2.0, 2.0, 0.25, 77);
  for (int64_t i = 0; i < k->b.n_nodes; i++) {
    k->b.xyz[3 * i] -= 1.0;
    k->b.xyz[3 * i + 1] -= 1.0;
  }
  k->m.n_nodes = k->b.n_nodes;
  k->m.x = (ins_view){k->b.xyz, INS_FLOAT64, 24};
  k->m.y = (ins_view){k->b.xyz + 1, INS_FLOAT64, 24};
  k->m.z = (ins_view){k->b.xyz + 2, INS_FLOAT64, 24};
  k->blk = (ins_block){.id = 1, .type = INS_HEX8, .npe = 8, .n = k->b.n_hex,
                       .conn = {k->b.conn, INS_INT64, 8}};
  k->m.n_blocks = 1;
  k->m.blocks = &k->blk;
  k->m.n_hex = k->b.n_hex;
  ins_err e = {0};
  assert_int_equal(ins_seva_build(&e, &k->m, &k->s), INS_OK);
  assert_int_equal(ins_loc_build(&e, &k->m, &k->L), INS_OK);
  k->u = malloc((size_t)(3 * k->b.n_nodes) * sizeof *k->u);
  k->f.assoc = INS_NODAL;
  k->f.ncomp = 3;
  for (int c = 0; c < 3; c++) k->f.comp[c] = (ins_view){k->u + c, INS_FLOAT64, 24};
}

static void kmesh_free(kmesh *k) {
  free(k->u);
  ins_loc_free(&k->L);
  ins_seva_free(&k->s);
  tu_box_free(&k->b);
}

static ins_flowfield kflow(kmesh *k) {
  ins_flowfield f = {&k->m, &k->L, k->s.nbr, NULL, &k->f, NULL, 0.0, 0.0, NULL, NULL, NULL};
  return f;
}

static void start(kmesh *k, ins_particle *p, const double x[3]) {
  memset(p, 0, sizeof *p);
  memcpy(p->x, x, 3 * sizeof *x);
  assert_true(ins_loc_find(&k->L, &k->m, NULL, p->x, &p->h, p->xi));
}

/* Distance from the start after one period of u = w (-y, x, 0) with n steps. */
static double rotation_error(kmesh *k, int n) {
  const double w = 2.0, T = 2 * M_PI / w;
  for (int64_t i = 0; i < k->b.n_nodes; i++) {
    k->u[3 * i] = -w * k->b.xyz[3 * i + 1];
    k->u[3 * i + 1] = w * k->b.xyz[3 * i];
    k->u[3 * i + 2] = 0.0;
  }
  ins_flowfield f = kflow(k);
  ins_particle p;
  double x0[3] = {0.6, 0.0, 0.1};
  start(k, &p, x0);
  int64_t slot;
  assert_int_equal(ins_particle_advance(&f, &p, T, T / n, &slot, NULL, NULL), INS_PT_DONE);
  assert_int_equal(p.nsteps, n);
  assert_true(fabs(p.t - T) < 1e-12);
  return sqrt((p.x[0] - x0[0]) * (p.x[0] - x0[0]) + (p.x[1] - x0[1]) * (p.x[1] - x0[1]) +
              (p.x[2] - x0[2]) * (p.x[2] - x0[2]));
}

/* Solid-body rotation: the particle comes back after one period with the
 * error of a second-order method (halving the step quarters the error). */
static void test_rotation_second_order(void **state) {
  (void)state;
  kmesh k;
  kmesh_make(&k, 10);
  double e1 = rotation_error(&k, 100), e2 = rotation_error(&k, 200), e3 = rotation_error(&k, 400);
  assert_true(e1 < 1e-2);
  assert_true(e1 / e2 > 3.8 && e1 / e2 < 4.2);
  assert_true(e2 / e3 > 3.8 && e2 / e3 < 4.2);
  kmesh_free(&k);
}

/* Linear in time between two steps: u = (2t, 0, 0) from u0 = 0 at t = 0 and
 * u1 = (2, 0, 0) at t = 1 carries x by exactly 1 (the midpoint rule is exact
 * for a velocity linear in time), across several elements. */
static void test_time_interpolation(void **state) {
  (void)state;
  kmesh k;
  kmesh_make(&k, 8);
  double *u0 = calloc((size_t)(3 * k.b.n_nodes), sizeof *u0);
  for (int64_t i = 0; i < k.b.n_nodes; i++) {
    k.u[3 * i] = 2.0;
    k.u[3 * i + 1] = k.u[3 * i + 2] = 0.0;
  }
  ins_flowfield f = kflow(&k);
  f.u0 = u0;
  f.t0 = 0.0;
  f.t1 = 1.0;
  ins_particle p;
  double x0[3] = {-0.7, 0.3, 0.1};
  start(&k, &p, x0);
  int64_t slot;
  assert_int_equal(ins_particle_advance(&f, &p, 1.0, 0.1, &slot, NULL, NULL), INS_PT_DONE);
  assert_true(fabs(p.x[0] - 0.3) < 1e-12);
  assert_true(fabs(p.x[1] - 0.3) < 1e-12 && fabs(p.x[2] - 0.1) < 1e-12);
  /* The element it ends in holds it. */
  int64_t nodes[8];
  double X[8][3], q[3];
  ins_loc_hex(&k.m, p.h, nodes, X);
  assert_true(ins_hex8_inverse(X, p.x, q, 1e-10, 5) >= 0);
  for (int d = 0; d < 3; d++) assert_true(fabs(q[d]) <= 1 + 1e-9);
  free(u0);
  kmesh_free(&k);
}

/* A particle carried out of the box stops at its last point inside. */
static void test_leaves_mesh(void **state) {
  (void)state;
  kmesh k;
  kmesh_make(&k, 6);
  for (int64_t i = 0; i < k.b.n_nodes; i++) {
    k.u[3 * i] = 1.0;
    k.u[3 * i + 1] = k.u[3 * i + 2] = 0.0;
  }
  ins_flowfield f = kflow(&k);
  ins_particle p;
  double x0[3] = {0.0, 0.1, 0.1};
  start(&k, &p, x0);
  int64_t slot;
  assert_int_equal(ins_particle_advance(&f, &p, 5.0, 0.1, &slot, NULL, NULL), INS_PT_OUT);
  assert_int_equal(p.status, INS_PT_LEFT);
  assert_true(p.x[0] > 0.85 && p.x[0] <= 1.0);
  assert_int_equal(p.nsteps, (int64_t)floor(p.x[0] / 0.1 + 0.5));
  /* A failed element is a hole: the particle stops in front of it. */
  uint8_t *act = malloc((size_t)k.m.n_hex);
  memset(act, 1, (size_t)k.m.n_hex);
  double hole[3] = {0.5, 0.1, 0.1}, xi[3];
  int64_t h;
  assert_true(ins_loc_find(&k.L, &k.m, NULL, hole, &h, xi));
  act[h] = 0;
  f.act = act;
  start(&k, &p, x0);
  assert_int_equal(ins_particle_advance(&f, &p, 5.0, 0.05, &slot, NULL, NULL), INS_PT_OUT);
  assert_true(p.x[0] < 0.34 && p.x[0] > 0.2);
  free(act);
  kmesh_free(&k);
}

/* ---------------------------------------------------------------- extract */

static int g_rank, g_size;
static char out_dir[256];

enum { NX = 8, NY = 6, NZ = 8 };
#define LX 2.0
#define LY 1.5
#define LZ 2.0

static void vel(const double *x, double t, double *u) {
  u[0] = 0.3 + 0.1 * sin(t + x[1]);
  u[1] = 0.15 * cos(x[0] + 0.5 * t);
  u[2] = 0.25 + 0.1 * sin(2 * x[0]);
}

/* Layers k0..k1-1 of the box (the whole box when parts == 1), coordinates
 * computed from the global node number exactly as for the whole box. */
typedef struct part {
  tu_box b;
  double *u, *p;
  ins_context ctx;
} part;

static void part_make(part *s, MPI_Comm comm, int rank, int parts, const char *extracts) {
  int nr = parts > 2 ? parts - 1 : parts; /* at 4 ranks the last one is empty */
  int k0 = rank < nr ? NZ * rank / nr : NZ, k1 = rank < nr ? NZ * (rank + 1) / nr : NZ;
  memset(s, 0, sizeof *s);
  if (k1 > k0) {
    tu_box_make(&s->b, NX, NY, k1 - k0, LX, LY, 1.0, 300 + (unsigned)rank);
    for (int64_t i = 0; i < s->b.n_nodes; i++) {
      int64_t g = s->b.gid[i] + (int64_t)k0 * (NX + 1) * (NY + 1);
      s->b.gid[i] = g;
      int64_t ii = g % (NX + 1), jj = (g / (NX + 1)) % (NY + 1), kk = g / ((NX + 1) * (NY + 1));
      s->b.xyz[3 * i] = LX * (double)ii / NX;
      s->b.xyz[3 * i + 1] = LY * (double)jj / NY;
      s->b.xyz[3 * i + 2] = LZ * (double)kk / NZ;
    }
    for (int64_t e = 0; e < s->b.n_hex; e++) s->b.egid[e] += (int64_t)k0 * NX * NY;
  }
  int64_t nn = s->b.n_nodes;
  s->u = malloc((size_t)(3 * nn + 3) * sizeof *s->u);
  s->p = malloc((size_t)(nn + 1) * sizeof *s->p);
  char cfg[4096];
  snprintf(cfg, sizeof cfg, "output: {dir: %s/%d, every: 10}\nextracts:\n%s", out_dir, parts,
           extracts);
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(comm, &o, &s->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(s->ctx));
  int blk;
  assert_int_equal(ins_mesh_set_coords(s->ctx, nn, INS_FLOAT64, s->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(s->ctx, INS_INT64, s->b.gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 1, INS_HEX8, s->b.n_hex, INS_INT64, s->b.conn, 0, &blk),
                   INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(s->ctx, blk, INS_INT64, s->b.egid), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "velocity", INS_VECTOR, INS_FLOAT64, s->u), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "pressure", INS_SCALAR, INS_FLOAT64, s->p), INS_OK);
}

static void part_run(part *s, int steps) {
  for (int k = 0; k <= steps; k++) {
    double t = 0.1 * k;
    for (int64_t i = 0; i < s->b.n_nodes; i++) {
      vel(s->b.xyz + 3 * i, t, s->u + 3 * i);
      s->p[i] = s->b.xyz[3 * i] - t * s->b.xyz[3 * i + 2];
    }
    ins_status st = ins_execute(s->ctx, k, t);
    if (st != INS_OK) fail_msg("execute step %d: %s", k, ins_last_error(s->ctx));
  }
}

static void part_free(part *s) {
  assert_int_equal(ins_context_destroy(&s->ctx), INS_OK);
  free(s->u);
  free(s->p);
  if (s->b.n_hex) tu_box_free(&s->b);
}

/* The traces of an extract as records (id, n, x y z t pressure ...) sorted by
 * id, gathered on rank 0 of comm; time-line cells counted. */
typedef struct traces {
  double *d;
  int64_t n;      /* doubles */
  int64_t lines, time_lines, verts;
} traces;

static void collect(ins_context ctx, MPI_Comm comm, const char *name, traces *out) {
  ins_extract *ex = NULL;
  for (int i = 0; i < ctx->n_extracts; i++)
    if (strcmp(ctx->extracts[i].name, name) == 0) ex = &ctx->extracts[i];
  assert_non_null(ex);
  ins_polydata *pd = &ex->pd;
  ins_array *pid = ins_pd_find_cell_array(pd, "particle_id");
  ins_array *tm = ins_pd_find_point_array(pd, "time");
  ins_array *pr = ins_pd_find_point_array(pd, "pressure");
  int64_t cap = 16, n = 0, lines = 0, tls = 0;
  double *mine = malloc((size_t)cap * sizeof *mine);
  for (int64_t c = 0; c < pd->nlines; c++) {
    int64_t id = pid ? ((const int64_t *)pid->data)[pd->nverts + c] : -2;
    if (id < 0) {
      tls++;
      continue;
    }
    lines++;
    int64_t a = pd->line_off[c], b = pd->line_off[c + 1];
    while (n + 2 + 5 * (b - a) > cap) cap *= 2, mine = realloc(mine, (size_t)cap * sizeof *mine);
    mine[n++] = (double)id;
    mine[n++] = (double)(b - a);
    for (int64_t k = a; k < b; k++) {
      int64_t q = pd->line_conn[k];
      for (int d = 0; d < 3; d++) mine[n++] = pd->pts[3 * q + d];
      mine[n++] = ((const double *)tm->data)[q];
      mine[n++] = pr ? ((const double *)pr->data)[q] : 0.0;
    }
  }
  int rank, size;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  int cnt = (int)n, *rc = calloc((size_t)size, sizeof(int)), *rd = calloc((size_t)size, sizeof(int));
  MPI_Gather(&cnt, 1, MPI_INT, rc, 1, MPI_INT, 0, comm);
  int64_t tot = 0;
  for (int r = 0; r < size; r++) {
    rd[r] = (int)tot;
    tot += rc[r];
  }
  double *all = malloc((size_t)(tot + 1) * sizeof *all);
  MPI_Gatherv(mine, cnt, MPI_DOUBLE, all, rc, rd, MPI_DOUBLE, 0, comm);
  int64_t v = pd->nverts, sums[3] = {lines, tls, v}, tsum[3];
  MPI_Reduce(sums, tsum, 3, MPI_INT64_T, MPI_SUM, 0, comm);
  free(mine);
  free(rc);
  free(rd);
  if (rank != 0) {
    free(all);
    return;
  }
  /* Sort records by id (insertion through an index). */
  int64_t nrec = tsum[0], *off = malloc((size_t)(nrec + 1) * sizeof *off), k = 0;
  for (int64_t p = 0; p < tot; p += 2 + 5 * (int64_t)all[p + 1]) off[k++] = p;
  for (int64_t i = 1; i < nrec; i++)
    for (int64_t j = i; j > 0 && all[off[j - 1]] > all[off[j]]; j--) {
      int64_t t = off[j];
      off[j] = off[j - 1];
      off[j - 1] = t;
    }
  out->d = malloc((size_t)(tot + 1) * sizeof *out->d);
  out->n = 0;
  for (int64_t i = 0; i < nrec; i++) {
    int64_t len = 2 + 5 * (int64_t)all[off[i] + 1];
    memcpy(out->d + out->n, all + off[i], (size_t)len * sizeof *all);
    out->n += len;
  }
  out->lines = tsum[0];
  out->time_lines = tsum[1];
  out->verts = tsum[2];
  free(off);
  free(all);
}

static const char *trace_cfg = "  rake:\n"
                               "    type: particles\n"
                               "    seeds: {line: {from: [0.2, 0.3, 0.2], to: [0.2, 1.2, 0.6], "
                               "count: 7}}\n"
                               "    release_every: 1.0\n"
                               "    substeps: 3\n"
                               "    time_lines: true\n"
                               "    fields: [pressure]\n"
                               "  stream:\n"
                               "    type: particles\n"
                               "    mode: streamlines\n"
                               "    seeds: {points: [[0.1, 0.7, 0.3], [0.5, 0.2, 0.45], "
                               "[1.0, 1.0, 0.9]]}\n"
                               "    step: 0.05\n"
                               "    max_steps: 60\n"
                               "    every: 20\n";

/* Paths and streamlines at 1, 2 and 4 ranks are bit for bit those of one
 * process on the whole mesh (the velocity at a point is evaluated in the same
 * element whichever rank holds it); particles really cross partitions. */
static void test_ranks_identical(void **state) {
  (void)state;
  traces ref = {0}, par = {0}, sref = {0};
  if (g_rank == 0) {
    part whole;
    part_make(&whole, MPI_COMM_SELF, 0, 1, trace_cfg);
    part_run(&whole, 40);
    collect(whole.ctx, MPI_COMM_SELF, "rake", &ref);
    collect(whole.ctx, MPI_COMM_SELF, "stream", &sref);
    part_free(&whole);
  }
  MPI_Barrier(MPI_COMM_WORLD);
  part s;
  part_make(&s, MPI_COMM_WORLD, g_rank, g_size, trace_cfg);
  part_run(&s, 40);
  collect(s.ctx, MPI_COMM_WORLD, "rake", &par);
  traces sp = {0};
  collect(s.ctx, MPI_COMM_WORLD, "stream", &sp);
  part_free(&s);
  if (g_rank == 0) {
    /* 5 releases (t = 0..4) x 7 seeds; the last release has one point only. */
    assert_int_equal(ref.lines, 28);
    assert_int_equal(ref.verts, 35);
    assert_int_equal(ref.time_lines, 5);
    assert_int_equal(par.lines, ref.lines);
    assert_int_equal(par.verts, ref.verts);
    assert_int_equal(par.time_lines, ref.time_lines);
    assert_int_equal(par.n, ref.n);
    double dmax = 0;
    for (int64_t k = 0; k < ref.n; k++) dmax = fmax(dmax, fabs(par.d[k] - ref.d[k]));
    if (!(dmax <= 0)) fail_msg("traces differ by %g between 1 and %d ranks", dmax, g_size);
    /* Some path crosses the first partition boundary (z = LZ * k1 / NZ). */
    int nr = g_size > 2 ? g_size - 1 : g_size;
    double zb = LZ * (double)(NZ / nr) / NZ;
    int crossing = 0;
    for (int64_t p = 0; p < ref.n; p += 2 + 5 * (int64_t)ref.d[p + 1]) {
      double z0 = ref.d[p + 4], z1 = ref.d[p + 2 + 5 * ((int64_t)ref.d[p + 1] - 1) + 2];
      crossing += z0 < zb && z1 > zb;
    }
    if (g_size > 1) assert_true(crossing >= 3);
  }
  if (g_rank == 0) {
    assert_int_equal(sref.lines, 3);
    assert_int_equal(sp.lines, 3);
    assert_int_equal(sp.n, sref.n);
    double dmax = 0;
    for (int64_t k = 0; k < sref.n; k++) dmax = fmax(dmax, fabs(sp.d[k] - sref.d[k]));
    if (!(dmax <= 0)) fail_msg("streamlines differ by %g at %d ranks", dmax, g_size);
  }
  free(ref.d);
  free(par.d);
  free(sp.d);
  free(sref.d);
}


static ins_extract *find_extract(ins_context ctx, const char *name) {
  for (int i = 0; i < ctx->n_extracts; i++)
    if (strcmp(ctx->extracts[i].name, name) == 0) return &ctx->extracts[i];
  return NULL;
}

/* The rake of trace_cfg alone, with its previous velocity kept as pv. */
#define RAKE_CFG(pv)                                                                             \
  "  rake:\n"                                                                                    \
  "    type: particles\n"                                                                        \
  "    seeds: {line: {from: [0.2, 0.3, 0.2], to: [0.2, 1.2, 0.6], count: 7}}\n"                  \
  "    release_every: 1.0\n"                                                                     \
  "    substeps: 3\n"                                                                            \
  "    time_lines: true\n"                                                                       \
  "    previous_velocity: " pv "\n"                                                              \
  "    fields: [pressure]\n"

/* The reference traces of RAKE_CFG("full") over 40 steps: every step keeps
 * the full previous velocity (counters 0 and 1). */
static void full_reference(MPI_Comm comm, int rank, int size, traces *ref) {
  part a;
  part_make(&a, comm, rank, size, RAKE_CFG("full"));
  part_run(&a, 40);
  collect(a.ctx, comm, "rake", ref);
  int64_t c[INS_TRACE_NCOUNTERS];
  ins_trace_counters(find_extract(a.ctx, "rake"), c);
  assert_int_equal(c[0], 0);
  assert_int_equal(c[1], 41);
  part_free(&a);
}

/* The previous step's velocity kept only near the particles (the default on
 * one rank) gives traces bit for bit equal to a full copy, with the mesh
 * declared static or not; the sparse copy really is sparse. */
static void test_sparse_previous_velocity(void **state) {
  (void)state;
  if (g_rank != 0) return;
  traces ref = {0};
  full_reference(MPI_COMM_SELF, 0, 1, &ref);
  int64_t c[INS_TRACE_NCOUNTERS];
  assert_int_equal(ref.lines, 28);
  for (int fixed = 0; fixed < 2; fixed++) {
    part b;
    part_make(&b, MPI_COMM_SELF, 0, 1, trace_cfg);
    if (fixed) assert_int_equal(ins_mesh_set_coords_static(b.ctx, 1), INS_OK);
    part_run(&b, 40);
    traces sp = {0};
    collect(b.ctx, MPI_COMM_SELF, "rake", &sp);
    ins_trace_counters(find_extract(b.ctx, "rake"), c);
    /* Every step sparse, nothing missed. */
    print_message("sparse steps %lld, full %lld, misses %lld, lazy index checks %lld\n",
                  (long long)c[0], (long long)c[1], (long long)c[2], (long long)c[4]);
    assert_int_equal(c[0], 41);
    assert_int_equal(c[1], 0);
    assert_int_equal(c[2], 0);
    assert_true(c[3] > 0 && c[3] < b.b.n_nodes);
    /* a mesh that may move checks the index lazily, when a global search
     * needs it: never here (the seeds are walked from their element of the
     * last release and no particle leaves the mesh; test_moving_mesh has
     * checks), not at each of the 40 steps nor at each release */
    assert_int_equal(c[4], 0);
    part_free(&b);
    assert_int_equal(sp.n, ref.n);
    assert_int_equal(sp.lines, ref.lines);
    double dmax = 0;
    for (int64_t k = 0; k < ref.n; k++) dmax = fmax(dmax, fabs(sp.d[k] - ref.d[k]));
    if (!(dmax <= 0)) fail_msg("sparse previous velocity changes the traces by %g", dmax);
    free(sp.d);
  }
  free(ref.d);
}

/* Under MPI the previous velocity is kept near the particles too: each rank
 * keeps the nodes within reach of its own particles and seeds and, through
 * the exchange of the neighbourhoods that cross a partition face, of those
 * of the other ranks, so a particle that crosses finds its previous velocity
 * on the far side.  At 1, 2 and 4 ranks the traces are bit for bit those of
 * full copies, every step is sparse on every rank, nothing is missed, and far
 * fewer nodes are kept than the ranks hold (printed: the memory saved).
 * Without the exchange the particles that cross would miss (counted) and
 * the traces would differ. */
static void test_sparse_ranks(void **state) {
  (void)state;
  traces ref = {0}, sp = {0};
  int64_t c[INS_TRACE_NCOUNTERS];
  full_reference(MPI_COMM_WORLD, g_rank, g_size, &ref);
  for (int fixed = 0; fixed < 2; fixed++) {
    part b;
    part_make(&b, MPI_COMM_WORLD, g_rank, g_size, RAKE_CFG("sparse"));
    if (fixed) assert_int_equal(ins_mesh_set_coords_static(b.ctx, 1), INS_OK);
    part_run(&b, 40);
    collect(b.ctx, MPI_COMM_WORLD, "rake", &sp);
    ins_trace_counters(find_extract(b.ctx, "rake"), c);
    int64_t mine[4] = {c[2], c[3], b.b.n_nodes, c[6]}, tot[4];
    MPI_Allreduce(mine, tot, 4, MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD);
    if (g_rank == 0)
      print_message("%d ranks (mesh %s): nodes kept %lld of %lld (%.1f%%), %lld neighbourhoods "
                    "continued across partitions, %lld misses\n",
                    g_size, fixed ? "static" : "may move", (long long)tot[1], (long long)tot[2],
                    100.0 * (double)tot[1] / (double)tot[2], (long long)tot[3], (long long)tot[0]);
    assert_int_equal(c[0], 41); /* every step sparse on every rank */
    assert_int_equal(c[1], 0);
    assert_int_equal(tot[0], 0); /* no lookup fell outside the kept nodes anywhere */
    assert_true(tot[1] > 0 && tot[1] < tot[2]); /* a small mesh: about half of it is in reach */
    if (g_size > 1) assert_true(tot[3] > 0); /* the exchange was needed */
    part_free(&b);
    if (g_rank == 0) {
      assert_int_equal(ref.lines, 28);
      assert_int_equal(sp.n, ref.n);
      assert_int_equal(sp.lines, ref.lines);
      assert_int_equal(sp.time_lines, ref.time_lines);
      double dmax = 0;
      for (int64_t k = 0; k < ref.n; k++) dmax = fmax(dmax, fabs(sp.d[k] - ref.d[k]));
      if (!(dmax <= 0))
        fail_msg("sparse previous velocity changes the traces by %g at %d ranks", dmax, g_size);
    }
    free(sp.d);
    sp.d = NULL;
  }
  free(ref.d);
}

/* A particle that outruns the kept neighbourhood is detected, and the
 * extract keeps the full previous velocity from then on.  At rest for two
 * steps (the neighbourhood kept is a quarter element around the seed), then
 * 10 along x: the second RK2 substep's midpoint lands in the next element
 * (x = 0.35, elements 0.25 wide), whose previous velocity was not kept. */
static void test_sparse_miss_detected(void **state) {
  (void)state;
  if (g_rank != 0) return;
  static const char *cfg = "  fast:\n"
                           "    type: particles\n"
                           "    seeds: {points: [[0.1, 0.7, 0.9]]}\n"
                           "    substeps: 2\n";
  part s;
  part_make(&s, MPI_COMM_SELF, 0, 1, cfg);
  for (int k = 0; k <= 4; k++) {
    double t = 0.1 * k;
    for (int64_t i = 0; i < s.b.n_nodes; i++) {
      s.u[3 * i] = k < 2 ? 0.0 : 10.0;
      s.u[3 * i + 1] = s.u[3 * i + 2] = 0.0;
      s.p[i] = 0.0;
    }
    assert_int_equal(ins_execute(s.ctx, k, t), INS_OK);
    int64_t c[INS_TRACE_NCOUNTERS];
    ins_trace_counters(find_extract(s.ctx, "fast"), c);
    if (k < 2) {
      assert_int_equal(c[0], k + 1); /* kept near the particle */
      assert_int_equal(c[2], 0);
    } else {
      assert_int_equal(c[0], 2);
      assert_true(c[2] > 0);         /* the step off rest missed */
      assert_int_equal(c[1], k - 1); /* full copies since */
    }
  }
  part_free(&s);
}

/* ---------------------------------------------------------------- geometry kept across steps */

/* Streamlines (every step) and pathlines of a declared-static mesh keep the
 * geometry of the hexes they visited from step to step (the inverse-map
 * coefficients of ins_hex8_prep); the traces are bit for bit those of the
 * same mesh not declared static, which keeps the hexes' nodes and links only
 * and computes their geometry again (the same misses are served from its
 * table).  When elements fail or come back (activity changes) the table is
 * dropped, and the lines stop at the failed elements as they do without it. */
static void geo_cfg(char *buf, size_t n, const char *tag) {
  snprintf(buf, n,
           "  s%s:\n"
           "    type: particles\n"
           "    mode: streamlines\n"
           "    seeds: {line: {from: [0.1, 0.2, 0.3], to: [0.3, 1.3, 1.5], count: 9}}\n"
           "    step: 0.05\n"
           "    max_steps: 60\n"
           "    every: 1\n"
           "  r%s:\n"
           "    type: particles\n"
           "    seeds: {line: {from: [0.2, 0.3, 0.2], to: [0.2, 1.2, 0.6], count: 7}}\n"
           "    substeps: 3\n"
           "    every: 1\n"
           "    fields: [pressure]\n",
           tag, tag);
}

/* A finer box than part_make's (6,000 hexes: more than the element cache
 * holds, so hexes come back to it from the kept table in other slots). */
static void geo_make(part *s, const char *extracts, double *xyz_src) {
  memset(s, 0, sizeof *s);
  tu_box_make(&s->b, 20, 15, 20, LX, LY, LZ, 77u);
  if (xyz_src) memcpy(s->b.xyz, xyz_src, (size_t)s->b.n_nodes * 3 * sizeof(double));
  int64_t nn = s->b.n_nodes;
  s->u = malloc((size_t)(3 * nn + 3) * sizeof *s->u);
  s->p = malloc((size_t)(nn + 1) * sizeof *s->p);
  char cfg[4096];
  snprintf(cfg, sizeof cfg, "output: {dir: %s/geo, every: 10}\nextracts:\n%s", out_dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  if (ins_context_create_ext(MPI_COMM_SELF, &o, &s->ctx) != INS_OK)
    fail_msg("context: %s", ins_last_error(s->ctx));
  int blk;
  assert_int_equal(ins_mesh_set_coords(s->ctx, nn, INS_FLOAT64, s->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 1, INS_HEX8, s->b.n_hex, INS_INT64, s->b.conn, 0, &blk),
                   INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "velocity", INS_VECTOR, INS_FLOAT64, s->u), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "pressure", INS_SCALAR, INS_FLOAT64, s->p), INS_OK);
}

static void test_geometry_kept(void **state) {
  (void)state;
  if (g_rank != 0) return;
  char ca[1024], cb[1024];
  geo_cfg(ca, sizeof ca, "a");
  geo_cfg(cb, sizeof cb, "b");
  part a, b;
  geo_make(&a, ca, NULL);
  geo_make(&b, cb, a.b.xyz);
  assert_int_equal(memcmp(a.b.conn, b.b.conn, (size_t)a.b.n_hex * 8 * sizeof *a.b.conn), 0);
  assert_int_equal(ins_mesh_set_coords_static(a.ctx, 1), INS_OK);
  /* distorted elements (each its own inverse map), the same in both */
  for (int64_t i = 0; i < a.b.n_nodes; i++) {
    double *x = a.b.xyz + 3 * i;
    if (x[0] > 0 && x[0] < LX && x[1] > 0 && x[1] < LY && x[2] > 0 && x[2] < LZ) {
      double x0 = x[0], x1 = x[1], x2 = x[2];
      x[0] += 0.012 * sin(3 * x1 + x2);
      x[1] += 0.01 * cos(2 * x0 + x2);
      x[2] += 0.01 * sin(x0 + 2 * x1);
    }
    memcpy(b.b.xyz + 3 * i, x, sizeof(double[3]));
  }
  int64_t nh = a.b.n_hex;
  uint8_t *act_a = malloc((size_t)nh), *act_b = malloc((size_t)nh);
  memset(act_a, 1, (size_t)nh);
  memset(act_b, 1, (size_t)nh);
  assert_int_equal(ins_block_set_activity(a.ctx, 0, INS_UINT8, act_a), INS_OK);
  assert_int_equal(ins_block_set_activity(b.ctx, 0, INS_UINT8, act_b), INS_OK);
  int64_t served = 0, served_b = 0, pts_before = 0;
  for (int k = 0; k <= 7; k++) {
    double t = 0.1 * k;
    if (k == 3) /* a slab of failed elements across the lines' way (x in [1, 1.25]) */
      for (int64_t e = 0; e < nh; e++) {
        double cx = 0;
        for (int j = 0; j < 8; j++) cx += a.b.xyz[3 * a.b.conn[8 * e + j]] / 8;
        if (cx > 1.0 && cx < 1.25) act_a[e] = act_b[e] = 0;
      }
    if (k == 5) /* and back to life */
      for (int64_t e = 0; e < nh; e++) act_a[e] = act_b[e] = 1;
    part *ps[2] = {&a, &b};
    for (int q = 0; q < 2; q++)
      for (int64_t i = 0; i < ps[q]->b.n_nodes; i++) {
        vel(ps[q]->b.xyz + 3 * i, t, ps[q]->u + 3 * i);
        ps[q]->p[i] = ps[q]->b.xyz[3 * i] - t * ps[q]->b.xyz[3 * i + 2];
      }
    assert_int_equal(ins_execute(a.ctx, k, t), INS_OK);
    assert_int_equal(ins_execute(b.ctx, k, t), INS_OK);
    const char *names[2][2] = {{"sa", "sb"}, {"ra", "rb"}};
    for (int x = 0; x < 2; x++) {
      traces ta = {0}, tb = {0};
      collect(a.ctx, MPI_COMM_SELF, names[x][0], &ta);
      collect(b.ctx, MPI_COMM_SELF, names[x][1], &tb);
      assert_int_equal(ta.n, tb.n);
      if (!(ta.lines > 0 || (x == 1 && k == 0))) /* paths have one point at the release */
        fail_msg("step %d, %s: no lines", k, names[x][0]);
      for (int64_t i = 0; i < ta.n; i++)
        if (ta.d[i] != tb.d[i])
          fail_msg("step %d, %s: traces differ from the mesh without kept geometry (%.17g, %.17g)",
                   k, names[x][0], ta.d[i], tb.d[i]);
      if (x == 0 && k == 2) pts_before = ta.n;
      if (x == 0 && k == 3) assert_true(ta.n < pts_before); /* the lines stop at the failed slab */
      free(ta.d);
      free(tb.d);
    }
    int64_t c[INS_TRACE_NCOUNTERS], cr[INS_TRACE_NCOUNTERS], d[INS_TRACE_NCOUNTERS],
        dr[INS_TRACE_NCOUNTERS];
    ins_trace_counters(find_extract(a.ctx, "sa"), c);
    ins_trace_counters(find_extract(a.ctx, "ra"), cr);
    ins_trace_counters(find_extract(b.ctx, "sb"), d);
    ins_trace_counters(find_extract(b.ctx, "rb"), dr);
    /* the first step and those after an activity change compute every hex;
     * the others take the hexes visited before from the table (the geometry
     * too on the static mesh, the nodes only on the other; how many depends
     * on how the lines were shared between the two threads) */
    const bool dropped = k == 0 || k == 3 || k == 5;
    if (dropped) assert_int_equal(c[7], served);
    if (dropped) assert_int_equal(d[7], served_b);
    if (!dropped && !(c[7] > served && cr[7] > 0 && d[7] > served_b && dr[7] > 0))
      fail_msg("step %d: kept geometry served %lld (before %lld), pathlines %lld; not static %lld "
               "(before %lld), pathlines %lld", k, (long long)c[7], (long long)served,
               (long long)cr[7], (long long)d[7], (long long)served_b, (long long)dr[7]);
    assert_int_equal(c[8], k < 3 ? 0 : k < 5 ? 1 : 2);
    assert_int_equal(d[8], c[8]);
    served = c[7];
    served_b = d[7];
  }
  part_free(&a);
  part_free(&b);
  free(act_a);
  free(act_b);
}

/* A mesh that really moves (not declared static): every step its nodes are
 * translated by more than the index's margin and deformed (each element's
 * map changes), and the streamlines of the running context, which keeps
 * the visited hexes' nodes and links and its seeds' elements across steps
 * and checks the index lazily, are bit for bit those of a new context made
 * on the moved mesh at that step (nothing kept: seeds by the global search,
 * every hex computed).  Lines leave the mesh (the global search of a walk
 * that left needs the index: checked and rebuilt). */
static void moved_xyz(const double *x0, int64_t n, int k, double *x) {
  for (int64_t i = 0; i < n; i++) {
    const double *p = x0 + 3 * i;
    x[3 * i] = p[0] - 0.09 * k + 0.004 * k * sin(2 * p[1] + p[2]);
    x[3 * i + 1] = p[1] + 0.02 * k + 0.003 * k * cos(p[0] + p[2]);
    x[3 * i + 2] = p[2] - 0.015 * k + 0.003 * k * sin(p[0] + 2 * p[1]);
  }
}

static void test_moving_mesh(void **state) {
  (void)state;
  if (g_rank != 0) return;
  static const char *cfg = "  s:\n"
                           "    type: particles\n"
                           "    mode: streamlines\n"
                           "    seeds: {line: {from: [0.35, 0.2, 0.3], to: [0.45, 1.3, 1.5], count: 9}}\n"
                           "    step: 0.05\n"
                           "    max_steps: 80\n"
                           "    every: 1\n"
                           "  e:\n"
                           "    type: particles\n"
                           "    mode: streamlines\n"
                           "    seeds: {points: [[-0.1, 0.7, 0.9], [-0.13, 1.0, 1.2]]}\n"
                           "    step: 0.05\n"
                           "    max_steps: 30\n"
                           "    every: 1\n";
  part a;
  geo_make(&a, cfg, NULL);
  int64_t nn = a.b.n_nodes;
  double *x0 = malloc((size_t)nn * 3 * sizeof *x0);
  memcpy(x0, a.b.xyz, (size_t)nn * 3 * sizeof *x0);
  int64_t served = 0, checks = 0, builds = 0, shorter = 0;
  for (int k = 0; k <= 6; k++) {
    double t = 0.1 * k;
    moved_xyz(x0, nn, k, a.b.xyz);
    for (int64_t i = 0; i < nn; i++) vel(a.b.xyz + 3 * i, t, a.u + 3 * i);
    assert_int_equal(ins_execute(a.ctx, k, t), INS_OK);
    part r; /* the same mesh where it is now, in a new context */
    geo_make(&r, cfg, a.b.xyz);
    memcpy(r.u, a.u, (size_t)nn * 3 * sizeof *r.u);
    assert_int_equal(ins_execute(r.ctx, k, t), INS_OK);
    for (int x = 0; x < 2; x++) {
      traces ta = {0}, tr = {0};
      collect(a.ctx, MPI_COMM_SELF, x ? "e" : "s", &ta);
      collect(r.ctx, MPI_COMM_SELF, x ? "e" : "s", &tr);
      /* the seeds at x < 0 enter the mesh at step 2 (found by the global
       * search in the index checked and rebuilt) */
      assert_int_equal(tr.lines, x ? (k < 2 ? 0 : 2) : 9);
      assert_int_equal(ta.lines, tr.lines);
      assert_int_equal(ta.n, tr.n);
      for (int64_t i = 0; i < ta.n; i++)
        if (ta.d[i] != tr.d[i])
          fail_msg("step %d, %s: streamlines on the moving mesh differ from a new context's "
                   "(%.17g, %.17g)", k, x ? "e" : "s", ta.d[i], tr.d[i]);
      /* lines that left the mesh before their last step */
      for (int64_t p = 0; !x && p < ta.n; p += 2 + 5 * (int64_t)ta.d[p + 1]) shorter += ta.d[p + 1] < 81;
      free(ta.d);
      free(tr.d);
    }
    int64_t c[INS_TRACE_NCOUNTERS];
    ins_trace_counters(find_extract(a.ctx, "s"), c);
    if (k > 0 && !(c[7] > served)) fail_msg("step %d: nothing served from the table", k);
    served = c[7];
    checks = c[4];
    builds = c[5];
    part_free(&r);
  }
  print_message("moving mesh: %lld misses served from the table, %lld lazy index checks, %lld "
                "index builds, %lld lines ended early\n",
                (long long)served, (long long)checks, (long long)builds, (long long)shorter);
  assert_true(shorter > 0);
  assert_true(checks > 0);
  assert_true(builds > 1); /* moved further than the index's margin */
  part_free(&a);
  free(x0);
}

/* ---------------------------------------------------------------- vector grid seams */

/* The vector grid's points on element faces, edges and corners (grid spacing
 * = element size), with a pattern of failed elements across the partition
 * seams: at 1, 2 and 4 ranks the same points are shown with the same values,
 * each evaluated in the live candidate element with the smallest global id
 * (checked through an element field holding that id), and the automatic
 * glyph scale is the same (the sum of all glyph point coordinates). */
typedef struct vgres {
  double *rec;    /* per shown grid point: index, eid, u0 u1 u2 */
  int64_t n;
  double glyph_sum;
  int64_t polys;
} vgres;

static int cmp_rec(const void *a, const void *b) {
  const double *x = a, *y = b;
  return x[0] < y[0] ? -1 : x[0] > y[0];
}

static void vgrid_run(MPI_Comm comm, int rank, int parts, vgres *out) {
  static const char *cfg = "  grid:\n"
                           "    type: vector_grid\n"
                           "    box: {min: [0, 0, 0], max: [2, 1.5, 2]}\n"
                           "    dims: [9, 7, 9]\n"
                           "    fields: [eid]\n";
  part s;
  part_make(&s, comm, rank, parts, cfg);
  int64_t ne = s.b.n_hex;
  uint8_t *act = malloc((size_t)ne + 1);
  double *eid = malloc((size_t)(ne + 1) * sizeof *eid);
  for (int64_t e = 0; e < ne; e++) {
    int64_t g = s.b.egid[e]; /* 1-based over the whole box */
    eid[e] = (double)g;
    act[e] = (g * 7) % 5 != 0; /* a fifth of the elements failed, on both sides of seams */
  }
  assert_int_equal(ins_block_set_activity(s.ctx, 0, INS_UINT8, act), INS_OK);
  assert_int_equal(ins_field_element(s.ctx, "eid", 0, INS_SCALAR, INS_FLOAT64, eid), INS_OK);
  for (int64_t i = 0; i < s.b.n_nodes; i++) {
    const double *x = s.b.xyz + 3 * i;
    s.u[3 * i] = 1 + x[0] - 2 * x[1];
    s.u[3 * i + 1] = 0.5 * x[2];
    s.u[3 * i + 2] = x[0] + x[1] + x[2];
    s.p[i] = 0;
  }
  /* The output cadence is 10: the extract runs at steps 0 and 10. */
  for (int k = 0; k <= 10; k++) {
    ins_status st = ins_execute(s.ctx, k, 0.1 * k);
    if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s.ctx));
    /* fail more elements after the first output: the choice follows */
    for (int64_t e = 0; k == 0 && e < ne; e++)
      if (s.b.egid[e] % 11 == 0) act[e] = 0;
  }
  ins_extract *ex = find_extract(s.ctx, "grid");
  ins_polydata *pd = &ex->pd;
  const ins_array *gi = ins_pd_find_cell_array(pd, "grid_index");
  const ins_array *ea = ins_pd_find_point_array(pd, "eid");
  const ins_array *ua = ins_pd_find_point_array(pd, "velocity");
  assert_non_null(gi);
  assert_non_null(ea);
  assert_non_null(ua);
  int64_t nv = pd->nverts;
  double *mine = malloc((size_t)(5 * nv + 1) * sizeof *mine), gsum = 0;
  for (int64_t c = 0; c < nv; c++) {
    int64_t q = pd->vert_conn[c];
    mine[5 * c] = (double)((const int64_t *)gi->data)[c];
    mine[5 * c + 1] = ((const double *)ea->data)[q];
    for (int d = 0; d < 3; d++) mine[5 * c + 2 + d] = ((const double *)ua->data)[3 * q + d];
  }
  for (int64_t q = nv; q < pd->npts; q++) gsum += pd->pts[3 * q] + pd->pts[3 * q + 1] + pd->pts[3 * q + 2];
  int me, np;
  MPI_Comm_rank(comm, &me);
  MPI_Comm_size(comm, &np);
  int cnt = (int)(5 * nv), *rc = calloc((size_t)np, sizeof(int)), *rd = calloc((size_t)np, sizeof(int));
  MPI_Gather(&cnt, 1, MPI_INT, rc, 1, MPI_INT, 0, comm);
  int64_t tot = 0;
  for (int r = 0; r < np; r++) {
    rd[r] = (int)tot;
    tot += rc[r];
  }
  double *all = malloc((size_t)(tot + 1) * sizeof *all);
  MPI_Gatherv(mine, cnt, MPI_DOUBLE, all, rc, rd, MPI_DOUBLE, 0, comm);
  double gs = 0;
  int64_t polys = (int64_t)pd->npolys, tpolys = 0;
  MPI_Reduce(&gsum, &gs, 1, MPI_DOUBLE, MPI_SUM, 0, comm);
  MPI_Reduce(&polys, &tpolys, 1, MPI_INT64_T, MPI_SUM, 0, comm);
  out->rec = all;
  out->n = tot / 5;
  out->glyph_sum = gs;
  out->polys = tpolys;
  if (me == 0) qsort(all, (size_t)out->n, 5 * sizeof *all, cmp_rec);
  free(mine);
  free(rc);
  free(rd);
  free(act);
  free(eid);
  part_free(&s);
}

/* The smallest global id of a live element containing grid point idx (dims
 * 9 x 7 x 9 over the 8 x 6 x 8 elements: every point on element boundaries),
 * 0 if none; the same activity rule as vgrid_run after its second step. */
static int64_t expected_eid(int64_t idx) {
  int i = (int)(idx % 9), j = (int)(idx / 9 % 7), k = (int)(idx / 63);
  int64_t best = 0;
  for (int dk = -1; dk <= 0; dk++)
    for (int dj = -1; dj <= 0; dj++)
      for (int di = -1; di <= 0; di++) {
        int a = i + di, b = j + dj, c = k + dk;
        if (a < 0 || b < 0 || c < 0 || a >= NX || b >= NY || c >= NZ) continue;
        int64_t g = 1 + a + (int64_t)NX * (b + (int64_t)NY * c);
        if ((g * 7) % 5 == 0 || g % 11 == 0) continue;
        if (best == 0 || g < best) best = g;
      }
  return best;
}

static void test_vgrid_seams(void **state) {
  (void)state;
  vgres ref = {0}, par = {0};
  if (g_rank == 0) vgrid_run(MPI_COMM_SELF, 0, 1, &ref);
  MPI_Barrier(MPI_COMM_WORLD);
  vgrid_run(MPI_COMM_WORLD, g_rank, g_size, &par);
  if (g_rank == 0) {
    /* the reference itself against the hand count */
    int64_t expect = 0;
    for (int64_t idx = 0; idx < 9 * 7 * 9; idx++) expect += expected_eid(idx) > 0;
    assert_int_equal(ref.n, expect);
    for (int64_t k = 0; k < ref.n; k++) {
      int64_t idx = (int64_t)ref.rec[5 * k];
      if ((int64_t)ref.rec[5 * k + 1] != expected_eid(idx))
        fail_msg("grid point %lld shown from element %g, expected %lld", (long long)idx,
                 ref.rec[5 * k + 1], (long long)expected_eid(idx));
    }
    if (par.n != ref.n)
      fail_msg("%lld grid points at %d ranks, %lld at one", (long long)par.n, g_size,
               (long long)ref.n);
    double dmax = 0;
    for (int64_t k = 0; k < 5 * ref.n; k++) dmax = fmax(dmax, fabs(par.rec[k] - ref.rec[k]));
    if (!(dmax <= 1e-12)) fail_msg("grid values differ by %g at %d ranks", dmax, g_size);
    assert_int_equal(par.polys, ref.polys);
    if (!(fabs(par.glyph_sum - ref.glyph_sum) <= 1e-9 * fabs(ref.glyph_sum)))
      fail_msg("glyphs differ: %.17g against %.17g", par.glyph_sum, ref.glyph_sum);
  }
  free(ref.rec);
  free(par.rec);
}

/* Config errors name the key (collective context creation on every rank). */
static void test_config_errors(void **state) {
  (void)state;
  static const char *bad[][2] = {
      {"  a: {type: particles}\n", "missing key 'seeds'"},
      {"  a: {type: particles, seeds: {circle: 3}}\n", "one of 'points', 'line' or 'plane'"},
      {"  a: {type: particles, seeds: {points: [[0, 0]]}}\n", "[x, y, z]"},
      {"  a: {type: particles, seeds: {line: {from: [0, 0, 0]}}}\n", "needs 'from' and 'to'"},
      {"  a: {type: particles, mode: streamlines, seeds: {points: [[0, 0, 0]]}}\n", "'step'"},
      {"  a: {type: particles, seeds: {points: [[0, 0, 0]]}, substeps: 0}\n", "substeps"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    char cfg[1024];
    snprintf(cfg, sizeof cfg, "extracts:\n%s", bad[i][0]);
    char label[32];
    snprintf(label, sizeof label, "%zu", i);
    TU_CONFIG_REFUSED(MPI_COMM_WORLD, cfg, bad[i][1], label);
  }
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
  MPI_Comm_size(MPI_COMM_WORLD, &g_size);
  const struct CMUnitTest kernel[] = {
      cmocka_unit_test(test_rotation_second_order),
      cmocka_unit_test(test_time_interpolation),
      cmocka_unit_test(test_leaves_mesh),
  };
  int fails = 0;
  const struct CMUnitTest extract[] = {
      cmocka_unit_test(test_ranks_identical),
      cmocka_unit_test(test_sparse_previous_velocity),
      cmocka_unit_test(test_sparse_ranks),
      cmocka_unit_test(test_sparse_miss_detected),
      cmocka_unit_test(test_geometry_kept),
      cmocka_unit_test(test_moving_mesh),
      cmocka_unit_test(test_vgrid_seams),
      cmocka_unit_test(test_config_errors),
  };
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_trace_%d", g_rank == 0 ? (int)getpid() : 0);
  {
    int pid = (int)getpid();
    MPI_Bcast(&pid, 1, MPI_INT, 0, MPI_COMM_WORLD);
    snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_trace_%d", pid);
  }
  if (g_rank == 0) fails += cmocka_run_group_tests_name("trace kernel", kernel, NULL, NULL);
  fails += cmocka_run_group_tests_name("particles extract", extract, NULL, NULL);
  MPI_Barrier(MPI_COMM_WORLD);
  if (g_rank == 0) {
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
    if (system(cmd) != 0) fails++;
  }
  MPI_Allreduce(MPI_IN_PLACE, &fails, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return fails;
}
