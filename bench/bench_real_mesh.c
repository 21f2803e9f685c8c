/* Per-step speed of ins_execute() on a mesh that is not a box (issue 15, item 6).
 *
 * The mesh: a cylinder in a channel.  A 2D multi-block grid -- an O-grid
 * around the cylinder (radius 0.5), blended from the circle to a square
 * [-1.5, 1.5]^2 and graded geometrically towards the cylinder wall, joined
 * node for node to a tensor grid of the channel [-4, 16] x [-3, 3] (graded
 * towards the channel walls and the square, stretched downstream) -- is
 * extruded over z in [0, 4] (graded towards both side walls).  The smallest
 * and largest hexes differ in volume by a factor of about 10^5.  Nodes and
 * elements are randomly permuted, and each hex's local node order is one of
 * the 24 rotations of the cube (positive volume kept), drawn at random.
 *
 * Fields: three nodal level sets fK = sin(k |x - c|) whose zero isosurface
 * (nested spheres around a point near the cylinder) crosses about 1%, 10% and
 * 30% of the hexes (k tuned by bisection; the fractions reached are printed),
 * a nodal field f2 carried onto every extract, and an element field g whose
 * threshold [0, 1e300] selects about half of the hexes; 0.1% of the elements,
 * drawn at random, change sign at every step (selected <-> not selected).
 *
 * Every case is its own context, with one extract due at every step and its
 * files written (output.compress false) under $BENCH_OUT_DIR (default
 * /dev/shm, a tmpfs): step 1 (the commit and the first output) is timed on its
 * own, then the median (and the best) of the later steps.  With "moving
 * coordinates" the mesh is not declared static and every node moves before
 * every step (a smooth deformation; untimed); with "static" it is declared
 * static and never moves.  1 and 2 threads (omp_set_num_threads and
 * ins_options.threads).
 *
 * The peer: VTK 9.1 (bench/real_mesh_peer.py under /usr/bin/python3, two SMP
 * threads) reads the same mesh and fields from a .vtu this program writes,
 * warm, best of 3: vtkDataSetSurfaceFilter, vtkContour3DLinearGrid (merged
 * points, normals, f2 interpolated), vtkCutter (f2), vtkThreshold +
 * vtkDataSetSurfaceFilter.  VTK keeps nothing between steps, so one time per
 * filter is its per-step cost, static or moving.
 *
 * Usage: bench_real_mesh [sizes, default 1000000] [peer script, default
 * bench/real_mesh_peer.py].  Env: BENCH_STEPS (later steps timed, default 5),
 * BENCH_OUT_DIR, BENCH_NO_PEER=1 (skip VTK), BENCH_CASES (comma list of case
 * names to run, default all), BENCH_THREADS (e.g. "2"; default "1,2"),
 * BENCH_PEER_REPEAT (VTK's warm runs per filter, best of; default 3; 1 at 10^7),
 * BENCH_KEEP_VTU=1, BENCH_KEEP_OUT=1 (the extracts' files stay), BENCH_FSYNC=0 (output.fsync:
 * false), BENCH_RELEASE=0 (output.release_threads: false), BENCH_VERBOSE=2.
 * Table on stdout (cpu_ms: the median CPU time of the whole process over a later step, every
 * thread included: less sensitive to a loaded machine than the wall time), one JSON object per
 * measurement on stderr. */
#include "bench_util.h"
#include "insitu.h"
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>
#include <time.h>
#ifdef _OPENMP
#include <omp.h>
#endif

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* CPU time of every thread of the process (the library's helpers included). */
static double cpu_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---------------------------------------------------------------- mesh -- */

typedef struct rm_mesh {
  int64_t nn, ne;
  double *xyz0; /* reference coordinates */
  double *xyz;  /* what the library reads (moved in place for moving cases) */
  int64_t *conn;
  double vmin, vmax; /* hex volumes (at the centre) */
} rm_mesh;

static const double R0 = 0.5, B = 1.5, XU = -4, XD = 16, H = 3, W = 4;

/* 1D distributions on [0,1] */
static double geom(double t, double a) { return a == 0 ? t : expm1(a * t) / expm1(a); }
static double ends(double t, double b) { return 0.5 + 0.5 * tanh(b * (2 * t - 1)) / tanh(b); }

static void fill(double *v, int n, double x0, double x1, int kind, double a) {
  for (int i = 0; i <= n; i++) {
    double t = (double)i / n, s;
    if (kind == 0) s = t;
    else if (kind == 1) s = geom(t, a);           /* fine at x0 */
    else if (kind == 2) s = 1 - geom(1 - t, a);   /* fine at x1 */
    else s = ends(t, a);                          /* fine at both ends */
    v[i] = x0 + (x1 - x0) * s;
  }
  v[0] = x0;
  v[n] = x1;
}

/* The 24 rotations of the cube as permutations of the hex's local nodes:
 * new node l is the old node at corner rot(l). */
static int g_rot[24][8];
static void make_rotations(void) {
  static const int cor[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
  static const int pm[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {0, 2, 1}, {2, 1, 0}, {1, 0, 2}};
  int n = 0;
  for (int p = 0; p < 6; p++)
    for (int s = 0; s < 8; s++) {
      int sg[3] = {s & 1 ? -1 : 1, s & 2 ? -1 : 1, s & 4 ? -1 : 1};
      int par = p < 3 ? 1 : -1;
      if (par * sg[0] * sg[1] * sg[2] != 1) continue; /* det +1 only */
      for (int l = 0; l < 8; l++) {
        int c[3];
        for (int d = 0; d < 3; d++) {
          int x = 2 * cor[l][pm[p][d]] - 1;
          c[d] = (sg[d] * x + 1) / 2;
        }
        int k = 0;
        while (!(cor[k][0] == c[0] && cor[k][1] == c[1] && cor[k][2] == c[2])) k++;
        g_rot[n][l] = k;
      }
      n++;
    }
}

static double hex_jac0(const double *xyz, const int64_t *c) {
  /* Jacobian at the centre (1/8 of the volume for a parallelepiped) */
  double a[3], b[3], d[3];
  for (int k = 0; k < 3; k++) {
    double p[8];
    for (int j = 0; j < 8; j++) p[j] = xyz[3 * c[j] + k];
    a[k] = (p[1] + p[2] + p[5] + p[6] - p[0] - p[3] - p[4] - p[7]) / 4;
    b[k] = (p[2] + p[3] + p[6] + p[7] - p[0] - p[1] - p[4] - p[5]) / 4;
    d[k] = (p[4] + p[5] + p[6] + p[7] - p[0] - p[1] - p[2] - p[3]) / 4;
  }
  return a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0]) +
         a[2] * (b[0] * d[1] - b[1] * d[0]);
}

/* m: cells along a side of the square (the O-grid has 4m x m cells), nz layers. */
static void mesh_make(rm_mesh *M, int m, int nz, uint64_t seed) {
  int nu = m, nd = 3 * m, nb = m, nt = m, nr = m;
  int NX = nu + m + nd, NY = nb + m + nt;
  double *xs = malloc((size_t)(NX + 1) * sizeof *xs), *ys = malloc((size_t)(NY + 1) * sizeof *ys),
         *zs = malloc((size_t)(nz + 1) * sizeof *zs);
  fill(xs, nu, XU, -B, 2, 2.0);
  fill(xs + nu, m, -B, B, 0, 0);
  fill(xs + nu + m, nd, B, XD, 1, 3.0);
  fill(ys, nb, -H, -B, 3, 1.5);
  fill(ys + nb, m, -B, B, 0, 0);
  fill(ys + nb + m, nt, B, H, 3, 1.5);
  fill(zs, nz, 0, W, 3, 2.0);
  int ia = nu, ib = nu + m, ja = nb, jb = nb + m;
  /* 2D nodes: tensor nodes not strictly inside the square, then O-grid rings 0..nr-1 */
  int64_t *tid = malloc((size_t)(NX + 1) * (NY + 1) * sizeof *tid);
  int64_t n2 = 0;
  for (int j = 0; j <= NY; j++)
    for (int i = 0; i <= NX; i++) {
      int inside = i > ia && i < ib && j > ja && j < jb;
      tid[(int64_t)j * (NX + 1) + i] = inside ? -1 : n2++;
    }
  int na = 4 * m;
  int64_t o0 = n2;
  n2 += (int64_t)na * nr;
  double *p2 = malloc((size_t)n2 * 2 * sizeof *p2);
  for (int j = 0; j <= NY; j++)
    for (int i = 0; i <= NX; i++) {
      int64_t t = tid[(int64_t)j * (NX + 1) + i];
      if (t >= 0) {
        p2[2 * t] = xs[i];
        p2[2 * t + 1] = ys[j];
      }
    }
  /* perimeter index -> tensor node */
  int64_t *per = malloc((size_t)na * sizeof *per);
  for (int q = 0; q < na; q++) {
    int i, j;
    if (q < m) i = ib, j = ja + q;
    else if (q < 2 * m) i = ib - (q - m), j = jb;
    else if (q < 3 * m) i = ia, j = jb - (q - 2 * m);
    else i = ia + (q - 3 * m), j = ja;
    per[q] = tid[(int64_t)j * (NX + 1) + i];
  }
  for (int q = 0; q < na; q++) {
    double px = p2[2 * per[q]], py = p2[2 * per[q] + 1];
    double th = atan2(py, px), cx = R0 * cos(th), cy = R0 * sin(th);
    for (int r = 0; r < nr; r++) {
      double s = geom((double)r / nr, 5.0);
      /* a slight swirl of the radial lines: curved, not straight, rays */
      double sw = 0.15 * sin(M_PI * s) , c = cos(sw), sn = sin(sw);
      double x = cx + s * (px - cx), y = cy + s * (py - cy);
      int64_t t = o0 + (int64_t)q * nr + r;
      p2[2 * t] = c * x - sn * y;
      p2[2 * t + 1] = sn * x + c * y;
    }
  }
  /* 2D quads */
  int64_t nq = (int64_t)NX * NY - (int64_t)m * m + (int64_t)na * nr;
  int64_t *q4 = malloc((size_t)nq * 4 * sizeof *q4);
  int64_t k = 0;
  for (int j = 0; j < NY; j++)
    for (int i = 0; i < NX; i++) {
      if (i >= ia && i < ib && j >= ja && j < jb) continue;
      int64_t *c = q4 + 4 * k++;
      c[0] = tid[(int64_t)j * (NX + 1) + i];
      c[1] = tid[(int64_t)j * (NX + 1) + i + 1];
      c[2] = tid[(int64_t)(j + 1) * (NX + 1) + i + 1];
      c[3] = tid[(int64_t)(j + 1) * (NX + 1) + i];
    }
#define ON(q, r) ((r) == nr ? per[(q) % na] : o0 + (int64_t)((q) % na) * nr + (r))
  for (int q = 0; q < na; q++)
    for (int r = 0; r < nr; r++) {
      int64_t *c = q4 + 4 * k++;
      c[0] = ON(q, r);
      c[1] = ON(q + 1, r);
      c[2] = ON(q + 1, r + 1);
      c[3] = ON(q, r + 1);
    }
#undef ON
  for (int64_t e = 0; e < nq; e++) { /* counter-clockwise in the xy plane */
    int64_t *c = q4 + 4 * e;
    double a = 0;
    for (int v = 0; v < 4; v++) {
      const double *P = p2 + 2 * c[v], *Q = p2 + 2 * c[(v + 1) % 4];
      a += P[0] * Q[1] - P[1] * Q[0];
    }
    if (a < 0) {
      int64_t t = c[1];
      c[1] = c[3];
      c[3] = t;
    }
  }
  /* extrude, permute, rotate */
  uint64_t st = seed;
  M->nn = n2 * (nz + 1);
  M->ne = nq * nz;
  int64_t *np = malloc((size_t)M->nn * sizeof *np), *ep = malloc((size_t)M->ne * sizeof *ep);
  for (int64_t i = 0; i < M->nn; i++) np[i] = i;
  for (int64_t i = 0; i < M->ne; i++) ep[i] = i;
  for (int64_t i = M->nn - 1; i > 0; i--) {
    int64_t j = (int64_t)(tu_rand(&st) % (uint64_t)(i + 1)), t = np[i];
    np[i] = np[j];
    np[j] = t;
  }
  for (int64_t i = M->ne - 1; i > 0; i--) {
    int64_t j = (int64_t)(tu_rand(&st) % (uint64_t)(i + 1)), t = ep[i];
    ep[i] = ep[j];
    ep[j] = t;
  }
  M->xyz0 = malloc((size_t)M->nn * 3 * sizeof(double));
  M->xyz = malloc((size_t)M->nn * 3 * sizeof(double));
  M->conn = malloc((size_t)M->ne * 8 * sizeof(int64_t));
  for (int kz = 0; kz <= nz; kz++)
    for (int64_t t = 0; t < n2; t++) {
      int64_t l = np[(int64_t)kz * n2 + t];
      M->xyz0[3 * l] = p2[2 * t];
      M->xyz0[3 * l + 1] = p2[2 * t + 1];
      M->xyz0[3 * l + 2] = zs[kz];
    }
  make_rotations();
  M->vmin = 1e300;
  M->vmax = 0;
  for (int kz = 0; kz < nz; kz++)
    for (int64_t q = 0; q < nq; q++) {
      int64_t e = ep[(int64_t)kz * nq + q], c0[8];
      for (int v = 0; v < 4; v++) {
        c0[v] = np[(int64_t)kz * n2 + q4[4 * q + v]];
        c0[v + 4] = np[(int64_t)(kz + 1) * n2 + q4[4 * q + v]];
      }
      const int *rot = g_rot[tu_rand(&st) % 24];
      int64_t *c = M->conn + 8 * e;
      for (int v = 0; v < 8; v++) c[v] = c0[rot[v]];
      double J = hex_jac0(M->xyz0, c);
      if (J <= 0) {
        fprintf(stderr, "bench_real_mesh: hex %lld has a Jacobian %g <= 0\n", (long long)e, J);
        exit(1);
      }
      M->vmin = fmin(M->vmin, 8 * J);
      M->vmax = fmax(M->vmax, 8 * J);
    }
  memcpy(M->xyz, M->xyz0, (size_t)M->nn * 3 * sizeof(double));
  free(np);
  free(ep);
  free(q4);
  free(per);
  free(p2);
  free(tid);
  free(xs);
  free(ys);
  free(zs);
}

/* Nodes of a moving mesh at step s: a smooth near-identity deformation of the
 * reference (orientation and topology kept; every node moves). */
static void mesh_move(rm_mesh *M, int64_t s) {
  double A = 1e-3 * (double)s;
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < M->nn; i++) {
    const double *p = M->xyz0 + 3 * i;
    double *q = M->xyz + 3 * i;
    q[0] = p[0] + A * sin(0.5 * p[2] + 0.2 * p[1]);
    q[1] = p[1] + A * sin(0.3 * p[0]);
    q[2] = p[2] + A * cos(0.4 * p[1]);
  }
}

/* -------------------------------------------------------------- fields -- */

static const double LC[3] = {1.1, 0.35, 1.7}; /* centre of the level sets */

static void level_set(const rm_mesh *M, double k, double phase, double *f) {
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < M->nn; i++) {
    const double *p = M->xyz0 + 3 * i;
    double r = sqrt((p[0] - LC[0]) * (p[0] - LC[0]) + (p[1] - LC[1]) * (p[1] - LC[1]) +
                    (p[2] - LC[2]) * (p[2] - LC[2]));
    f[i] = sin(k * r + 0.3 + phase);
  }
}

static double crossed(const rm_mesh *M, const double *f) {
  int64_t n = 0;
#pragma omp parallel for reduction(+ : n) schedule(static)
  for (int64_t e = 0; e < M->ne; e++) {
    const int64_t *c = M->conn + 8 * e;
    double lo = f[c[0]], hi = lo;
    for (int v = 1; v < 8; v++) {
      lo = fmin(lo, f[c[v]]);
      hi = fmax(hi, f[c[v]]);
    }
    n += lo < 0 && hi > 0;
  }
  return (double)n / (double)M->ne;
}

/* k such that the zero level set of sin(k r + 0.3) crosses about `target` of the hexes */
static double tune(const rm_mesh *M, double target, double *f, double *got) {
  double lo = log(0.05), hi = log(2000.0);
  for (int it = 0; it < 30; it++) {
    double mid = 0.5 * (lo + hi);
    level_set(M, exp(mid), 0, f);
    double fr = crossed(M, f);
    if (fr < target) lo = mid;
    else hi = mid;
  }
  double k = exp(0.5 * (lo + hi));
  level_set(M, k, 0, f);
  *got = crossed(M, f);
  return k;
}

/* --------------------------------------------------------------- cases -- */

typedef struct rm_case {
  const char *name;  /* short name (BENCH_CASES) */
  const char *label; /* table label */
  const char *yaml;  /* the extract (one line under extracts:) */
  int moving;
  int toggle;        /* 0.1% of g flips sign before each later step */
  int evolve;        /* the level set (1, 10, 30: f1, f10, f30; -1: none) and f2 change
                        at every step, as a solver's fields do; 0: nothing changes */
  const char *peer;  /* key of the peer's JSON */
  const char *target;
  double target_ratio; /* >0: VTK/ours at least this; <0: ours at most -x ms */
} rm_case;

typedef struct rm_fields {
  double k[3];    /* wave numbers of f1, f10, f30 */
  double *f[3];   /* f1, f10, f30 */
  double *f2, *f2base, *g, *g0;
} rm_fields;

/* The fields of a later step s of a case whose fields evolve: the level set's
 * shells shift by a small phase (the fraction crossed stays the same), f2 drifts. */
static void fields_step(const rm_mesh *M, rm_fields *F, int lev, int64_t s) {
  if (lev == 0) return;
  int i = lev == 1 ? 0 : lev == 10 ? 1 : lev == 30 ? 2 : -1;
  if (i >= 0) level_set(M, F->k[i], 0.02 * (double)s, F->f[i]);
  double d = 1e-3 * (double)s;
#pragma omp parallel for schedule(static)
  for (int64_t n = 0; n < M->nn; n++) F->f2[n] = F->f2base[n] + d;
}

typedef struct rm_result {
  double first, median, best;
  double cpu; /* median CPU seconds of the process over a later step (all threads) */
  int64_t cells_first, cells_last, bytes_step;
} rm_result;

static int cmpd(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

static void die(ins_context ctx, ins_status st, const char *what) {
  fprintf(stderr, "bench_real_mesh: %s: %s: %s\n", what, ins_status_string(st),
          ctx ? ins_last_error(ctx) : "");
  exit(1);
}

/* BENCH_PERF_CTL=fifo: profile only the later steps, with
 *   mkfifo ctl; perf record -D -1 --control fifo:ctl -e cpu-clock -g ./bench_real_mesh ...
 * (perf starts disabled; "enable"/"disable" are written around the timed steps; with
 * BENCH_PERF_FIRST=1 around step 1, the commit and first output, instead). */
static void perf_ctl(const char *cmd) {
  static FILE *f;
  static int tried;
  if (!tried) {
    tried = 1;
    const char *p = getenv("BENCH_PERF_CTL");
    if (p) f = fopen(p, "w");
  }
  if (f) {
    fprintf(f, "%s\n", cmd);
    fflush(f);
  }
}

static void run_case(rm_mesh *M, const rm_case *C, int threads, rm_fields *F, int nsteps,
                     const char *outroot, rm_result *R) {
  char dir[512], cfg[2048];
  snprintf(dir, sizeof dir, "%s/insitu_real_mesh_%d_%s_%d", outroot, (int)getpid(), C->name,
           threads);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, every: 1, compress: false, fsync: %s, release_threads: %s}\n"
           "extracts:\n  x: %s\n",
           dir, getenv("BENCH_FSYNC") && atoi(getenv("BENCH_FSYNC")) == 0 ? "false" : "true",
           getenv("BENCH_RELEASE") && atoi(getenv("BENCH_RELEASE")) == 0 ? "false" : "true",
           C->yaml);
  memcpy(F->g, F->g0, (size_t)M->ne * sizeof *F->g);
  for (int i = 0; i < 3; i++) level_set(M, F->k[i], 0, F->f[i]);
  memcpy(F->f2, F->f2base, (size_t)M->nn * sizeof *F->f2);
  double *g = F->g;
  if (C->moving) mesh_move(M, 1);
  else memcpy(M->xyz, M->xyz0, (size_t)M->nn * 3 * sizeof(double));
  ins_options o = {0};
  o.config_text = cfg;
  o.threads = threads;
  o.verbose = getenv("BENCH_VERBOSE") ? atoi(getenv("BENCH_VERBOSE")) : 0; /* 2: per-extract times */
  ins_context ctx = NULL;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st) die(ctx, st, "create");
  int blk;
  if ((st = ins_mesh_set_coords(ctx, M->nn, INS_FLOAT64, M->xyz)) ||
      (st = ins_mesh_set_coords_static(ctx, !C->moving)) ||
      (st = ins_mesh_add_block(ctx, 1, INS_HEX8, M->ne, INS_INT64, M->conn, 0, &blk)) ||
      (st = ins_field_nodal(ctx, "f1", INS_SCALAR, INS_FLOAT64, F->f[0])) ||
      (st = ins_field_nodal(ctx, "f10", INS_SCALAR, INS_FLOAT64, F->f[1])) ||
      (st = ins_field_nodal(ctx, "f30", INS_SCALAR, INS_FLOAT64, F->f[2])) ||
      (st = ins_field_nodal(ctx, "f2", INS_SCALAR, INS_FLOAT64, F->f2)) ||
      (st = ins_field_element(ctx, "g", blk, INS_SCALAR, INS_FLOAT64, g)))
    die(ctx, st, "mesh");
  int prof_first = getenv("BENCH_PERF_FIRST") != NULL; /* profile step 1 instead */
  if (prof_first) perf_ctl("enable");
  double t0 = now_s();
  if ((st = ins_execute(ctx, 1, 0.0))) die(ctx, st, "step 1");
  R->first = now_s() - t0;
  if (prof_first) perf_ctl("disable");
  int64_t b0 = 0, b1 = 0;
  ins_get_extract_stats(ctx, 0, NULL, NULL, &b0, &R->cells_first);
  double *ts = malloc((size_t)nsteps * sizeof *ts), *cs = malloc((size_t)nsteps * sizeof *cs);
  uint64_t rs = 777;
  int64_t ntog = M->ne / 1000 > 0 ? M->ne / 1000 : 1;
  for (int s = 0; s < nsteps; s++) {
    int64_t step = 2 + s;
    if (C->moving) mesh_move(M, step);
    fields_step(M, F, C->evolve, step);
    if (C->toggle)
      for (int64_t i = 0; i < ntog; i++) {
        int64_t e = (int64_t)(tu_rand(&rs) % (uint64_t)M->ne);
        g[e] = -g[e];
      }
    if (!prof_first) perf_ctl("enable");
    double c0 = cpu_s();
    t0 = now_s();
    if ((st = ins_execute(ctx, step, 0.1 * (double)step))) die(ctx, st, "step");
    ts[s] = now_s() - t0;
    cs[s] = cpu_s() - c0;
    if (!prof_first) perf_ctl("disable");
  }
  ins_get_extract_stats(ctx, 0, NULL, NULL, &b1, &R->cells_last);
  R->bytes_step = nsteps > 0 ? (b1 - b0) / nsteps : 0;
  if ((st = ins_context_destroy(&ctx))) die(NULL, st, "destroy");
  qsort(ts, (size_t)nsteps, sizeof *ts, cmpd);
  qsort(cs, (size_t)nsteps, sizeof *cs, cmpd);
  R->cpu = nsteps % 2 ? cs[nsteps / 2] : 0.5 * (cs[nsteps / 2 - 1] + cs[nsteps / 2]);
  free(cs);
  R->best = ts[0];
  R->median = nsteps % 2 ? ts[nsteps / 2] : 0.5 * (ts[nsteps / 2 - 1] + ts[nsteps / 2]);
  free(ts);
  if (getenv("BENCH_KEEP_OUT")) return; /* the files stay (to compare two builds) */
  char rm[600];
  snprintf(rm, sizeof rm, "rm -rf '%s'", dir);
  if (system(rm) != 0) fprintf(stderr, "bench_real_mesh: could not remove %s\n", dir);
}

/* The VTK peer as a child process that answers filter names on its stdin. */
typedef struct rm_peer {
  FILE *to, *from;
  pid_t pid;
} rm_peer;

static int peer_start(rm_peer *p, char *const argv[], char *hello, size_t len) {
  int a[2], b[2];
  memset(p, 0, sizeof *p);
  if (pipe(a) || pipe(b)) return -1;
  pid_t pid = fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    dup2(a[0], 0);
    dup2(b[1], 1);
    close(a[0]);
    close(a[1]);
    close(b[0]);
    close(b[1]);
    execv(argv[0], argv);
    _exit(127);
  }
  close(a[0]);
  close(b[1]);
  p->pid = pid;
  p->to = fdopen(a[1], "w");
  p->from = fdopen(b[0], "r");
  hello[0] = 0;
  if (!p->to || !p->from || !fgets(hello, (int)len, p->from)) return -1;
  return 0;
}

/* VTK's seconds for one filter (NaN without a peer); its JSON line in buf. */
static double peer_ask(rm_peer *p, const char *op, char *buf, size_t len) {
  buf[0] = 0;
  if (!p->to) return NAN;
  fprintf(p->to, "%s\n", op);
  fflush(p->to);
  if (!fgets(buf, (int)len, p->from)) {
    buf[0] = 0;
    return NAN;
  }
  return bu_json(buf, op, "seconds");
}

static void peer_stop(rm_peer *p) {
  if (!p->to) return;
  fclose(p->to);
  fclose(p->from);
  int stt;
  waitpid(p->pid, &stt, 0);
  memset(p, 0, sizeof *p);
}

static int wanted(const char *list, const char *name) {
  if (!list || !*list) return 1;
  size_t n = strlen(name);
  for (const char *p = list; (p = strstr(p, name)); p += n)
    if ((p == list || p[-1] == ',') && (p[n] == 0 || p[n] == ',')) return 1;
  return 0;
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  const char *sizes = argc > 1 ? argv[1] : "1000000";
  const char *peer_script = argc > 2 ? argv[2] : "bench/real_mesh_peer.py";
  const char *outroot = getenv("BENCH_OUT_DIR") ? getenv("BENCH_OUT_DIR") : "/dev/shm";
  const char *cases_env = getenv("BENCH_CASES");
  const char *thr_env = getenv("BENCH_THREADS") ? getenv("BENCH_THREADS") : "1,2";
  int nsteps = getenv("BENCH_STEPS") ? atoi(getenv("BENCH_STEPS")) : 5;
  if (nsteps < 1) nsteps = 1;
  /* cut plane: oblique to every mesh direction, through the cylinder's wake */
  const double CP[3] = {0.8, 0.1, 1.9}, CN[3] = {0.36, 0.48, 0.8};
  char cut_yaml[256];
  snprintf(cut_yaml, sizeof cut_yaml,
           "{type: cutplane, point: [%g, %g, %g], normal: [%g, %g, %g], fields: [f2]}", CP[0],
           CP[1], CP[2], CN[0], CN[1], CN[2]);
  const rm_case cases[] = {
      {"surface", "external surface, nothing changed", "{type: surface, fields: [f2]}", 0, 0, 0,
       "vtkDataSetSurfaceFilter", "<= 8 ms", -8},
      {"surface_moving", "external surface, coordinates moved", "{type: surface, fields: [f2]}",
       1, 0, 0, "vtkDataSetSurfaceFilter", "", 0},
      {"iso1", "isosurface 1%, static", "{type: isosurface, field: f1, values: [0], fields: [f2]}",
       0, 0, 1, "vtkContour3DLinearGrid_f1", ">= 3x", 3},
      {"iso10", "isosurface 10%, static",
       "{type: isosurface, field: f10, values: [0], fields: [f2]}", 0, 0, 10,
       "vtkContour3DLinearGrid_f10", ">= 3x", 3},
      {"iso30", "isosurface 30%, static",
       "{type: isosurface, field: f30, values: [0], fields: [f2]}", 0, 0, 30,
       "vtkContour3DLinearGrid_f30", ">= 3x", 3},
      {"iso1_moving", "isosurface 1%, moving",
       "{type: isosurface, field: f1, values: [0], fields: [f2]}", 1, 0, 1,
       "vtkContour3DLinearGrid_f1", ">= 3x", 3},
      {"iso10_moving", "isosurface 10%, moving",
       "{type: isosurface, field: f10, values: [0], fields: [f2]}", 1, 0, 10,
       "vtkContour3DLinearGrid_f10", ">= 3x", 3},
      {"iso30_moving", "isosurface 30%, moving",
       "{type: isosurface, field: f30, values: [0], fields: [f2]}", 1, 0, 30,
       "vtkContour3DLinearGrid_f30", ">= 3x", 3},
      {"cut", "cut plane, static (f2 changing)", cut_yaml, 0, 0, -1, "vtkCutter", "", 0},
      {"cut_moving", "cut plane, moving", cut_yaml, 1, 0, -1, "vtkCutter", ">= 3x", 3},
      {"threshold", "threshold surface, 0.1% toggling, static",
       "{type: threshold, field: g, range: [0, 1e300]}", 0, 1, 0,
       "vtkThreshold+vtkDataSetSurfaceFilter", ">= 20x", 20},
      {"threshold_moving", "threshold surface, 0.1% toggling, moving",
       "{type: threshold, field: g, range: [0, 1e300]}", 1, 1, 0,
       "vtkThreshold+vtkDataSetSurfaceFilter", ">= 20x", 20},
  };
  const int ncase = (int)(sizeof cases / sizeof cases[0]);
  char list[256];
  snprintf(list, sizeof list, "%s", sizes);
  for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
    long target = atol(tok);
    int m = (int)lround(cbrt((double)target / 36.0));
    if (m < 4) m = 4;
    int nz = (int)lround((double)target / (18.0 * m * m));
    if (nz < 2) nz = 2;
    rm_mesh M;
    double tg = now_s();
    mesh_make(&M, m, nz, 20261215u);
    tg = now_s() - tg;
    long long ne = (long long)M.ne;
    double *f1 = malloc((size_t)M.nn * sizeof(double)), *f10 = malloc((size_t)M.nn * sizeof(double)),
           *f30 = malloc((size_t)M.nn * sizeof(double)), *f2 = malloc((size_t)M.nn * sizeof(double)),
           *g = malloc((size_t)M.ne * sizeof(double)), *g0 = malloc((size_t)M.ne * sizeof(double));
    double fr1, fr10, fr30;
    double k1 = tune(&M, 0.01, f1, &fr1), k10 = tune(&M, 0.10, f10, &fr10),
           k30 = tune(&M, 0.30, f30, &fr30);
    double *f2base = malloc((size_t)M.nn * sizeof(double));
    for (int64_t i = 0; i < M.nn; i++) {
      const double *x = M.xyz0 + 3 * i;
      f2[i] = f2base[i] = x[0] + 2 * x[1] * x[1] + sin(3 * x[2]);
    }
    rm_fields F = {{k1, k10, k30}, {f1, f10, f30}, f2, f2base, g, g0};
    int64_t nsel = 0;
    for (int64_t e = 0; e < M.ne; e++) {
      double c[3] = {0, 0, 0};
      for (int j = 0; j < 8; j++)
        for (int d = 0; d < 3; d++) c[d] += M.xyz0[3 * M.conn[8 * e + j] + d] / 8;
      g0[e] = c[0] - 0.6 + 0.4 * sin(1.5 * c[2]) + 0.3 * c[1];
      if (g0[e] == 0) g0[e] = 1e-12;
      nsel += g0[e] >= 0;
    }
    printf("mesh: cylinder in a channel, %lld hexes, %lld nodes (O-grid %d x %d, tensor grid, %d "
           "layers), generated in %.2f s; hex volumes %.3g .. %.3g (ratio %.3g)\n",
           ne, (long long)M.nn, 4 * m, m, nz, tg, M.vmin, M.vmax, M.vmax / M.vmin);
    printf("level sets sin(k|x-c|+0.3) = 0: f1 k=%.4g crosses %.2f%% of the hexes, f10 k=%.4g "
           "%.2f%%, f30 k=%.4g %.2f%%; threshold g >= 0 selects %.1f%%, %lld elements toggle per "
           "step\n",
           k1, 100 * fr1, k10, 100 * fr10, k30, 100 * fr30, 100.0 * (double)nsel / (double)ne,
           (long long)(M.ne / 1000));
    fprintf(stderr, "{\"operation\":\"real_mesh\",\"elements\":%lld,\"nodes\":%lld,"
                    "\"crossed_f1\":%s,\"crossed_f10\":%s,\"crossed_f30\":%s,\"selected\":%lld}\n",
            ne, (long long)M.nn, bu_j(fr1), bu_j(fr10), bu_j(fr30), (long long)nsel);
    fflush(stdout);
    /* the peer: started now (it reads the .vtu once), asked case by case below */
    char js[16384] = "";
    rm_peer peer = {0};
    if (!getenv("BENCH_NO_PEER")) {
      char vtu[600], plane[256];
      snprintf(vtu, sizeof vtu, "%s/insitu_real_mesh_%d_%lld.vtu", outroot, (int)getpid(), ne);
      tu_box bx = {M.nn, M.ne, M.xyz0, M.conn, NULL, NULL};
      bu_array pa[4] = {{"f1", 1, f1}, {"f10", 1, f10}, {"f30", 1, f30}, {"f2", 1, f2}},
               ca[1] = {{"g", 1, g0}};
      bu_write_vtu(vtu, &bx, pa, 4, ca, 1);
      snprintf(plane, sizeof plane, "--plane=%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", CP[0], CP[1],
               CP[2], CN[0], CN[1], CN[2]);
      char repeat[16];
      snprintf(repeat, sizeof repeat, "%d",
               getenv("BENCH_PEER_REPEAT") ? atoi(getenv("BENCH_PEER_REPEAT")) : 3);
      char *pargv[] = {"/usr/bin/python3", (char *)peer_script, vtu, "--serve", "--repeat", repeat,
                       "--threads", "2", plane, "--threshold=0,1e300", NULL};
      double tp = now_s();
      if (peer_start(&peer, pargv, js, sizeof js)) {
        fprintf(stderr, "bench_real_mesh: the VTK peer did not start (%s)\n", peer_script);
        peer_stop(&peer);
      }
      tp = now_s() - tp;
      if (!getenv("BENCH_KEEP_VTU")) remove(vtu);
      printf("VTK peer (read the .vtu in %.1f s): %s", tp, js);
    }
    printf("%-44s %3s %10s %10s %10s %10s %10s %10s %10s %8s %8s\n", "case", "thr", "first_ms",
           "median_ms", "best_ms", "cells_1st", "vtk_cells", "MB/step", "vtk_ms", "ratio", "cpu_ms");
    rm_result res[2][sizeof cases / sizeof cases[0]];
    int have[2][sizeof cases / sizeof cases[0]];
    double vtk_s[2][sizeof cases / sizeof cases[0]];
    memset(have, 0, sizeof have);
    for (int threads = 1; threads <= 2; threads++) {
      char tb[8];
      snprintf(tb, sizeof tb, "%d", threads);
      if (!wanted(thr_env, tb)) continue;
#ifdef _OPENMP
      omp_set_num_threads(threads);
#endif
      for (int c = 0; c < ncase; c++) {
        if (!wanted(cases_env, cases[c].name)) continue;
        rm_result *r = &res[threads - 1][c];
        char pj[4096];
        double v = peer_ask(&peer, cases[c].peer, pj, sizeof pj);
        vtk_s[threads - 1][c] = v;
        if (peer.to) usleep(300000); /* let VTK's TBB workers go to sleep first */
        run_case(&M, &cases[c], threads, &F, nsteps, outroot, r);
        have[threads - 1][c] = 1;
        int hv = isfinite(v) && v > 0;
        /* cells of step 1 (the fields VTK read) against VTK's polygons */
        printf("%-44s %3d %10.2f %10.2f %10.2f %10lld %10.0f %10.2f %10.2f %8.2f %8.2f\n",
               cases[c].label, threads, 1e3 * r->first, 1e3 * r->median, 1e3 * r->best,
               (long long)r->cells_first, bu_json(pj, cases[c].peer, "polys"),
               r->bytes_step / 1e6, hv ? 1e3 * v : NAN, hv ? v / r->median : NAN, 1e3 * r->cpu);
        fprintf(stderr,
                "{\"operation\":\"real_mesh:%s\",\"elements\":%lld,\"threads\":%d,"
                "\"first_seconds\":%s,\"seconds\":%s,\"best_seconds\":%s,\"cpu_seconds\":%s,\"steps\":%d,"
                "\"cells_first\":%lld,\"cells_last\":%lld,\"bytes_per_step\":%lld,\"peer\":\"%s\","
                "\"peer_seconds\":%s,\"ratio\":%s}\n",
                cases[c].name, ne, threads, bu_j(r->first), bu_j(r->median), bu_j(r->best),
                bu_j(r->cpu), nsteps, (long long)r->cells_first, (long long)r->cells_last,
                (long long)r->bytes_step, cases[c].peer, bu_j(hv ? v : NAN),
                bu_j(hv ? v / r->median : NAN));
        fflush(stdout);
      }
    }
    /* the summary: later steps at 2 threads (1 thread beside), VTK's best of 3 at 2 threads */
    printf("\n| %lld hexes, later output steps, files written | ours, 1 thread (ms) | ours, 2 "
           "threads (ms) | VTK 9.1, 2 threads (ms) | ratio (2 threads) | target | met |\n"
           "|---|---|---|---|---|---|---|\n",
           ne);
    for (int c = 0; c < ncase; c++) {
      int t = have[1][c] ? 1 : have[0][c] ? 0 : -1;
      if (t < 0) continue;
      double v = vtk_s[t][c];
      int hv = isfinite(v) && v > 0;
      double ours = res[t][c].median, ratio = hv ? v / ours : NAN;
      const char *met = "";
      if (cases[c].target_ratio < 0) met = 1e3 * ours <= -cases[c].target_ratio ? "yes" : "no";
      else if (cases[c].target_ratio > 0 && hv) met = ratio >= cases[c].target_ratio ? "yes" : "no";
      char o1[32] = "–", vv[32] = "–", rr[32] = "–";
      if (have[0][c]) snprintf(o1, sizeof o1, "%.2f", 1e3 * res[0][c].median);
      if (hv) snprintf(vv, sizeof vv, "%.1f", 1e3 * v);
      if (hv) snprintf(rr, sizeof rr, "%.2fx", ratio);
      printf("| %s | %s | %.2f | %s | %s | %s | %s |\n", cases[c].label, o1,
             have[1][c] ? 1e3 * res[1][c].median : NAN, vv, rr,
             *cases[c].target ? cases[c].target : "–", *met ? met : "–");
      if (c == 0) { /* the surface's first step: commit + surface + file */
        double f = res[t][c].first, rf = hv ? v / f : NAN;
        char o1f[32] = "–";
        if (have[0][c]) snprintf(o1f, sizeof o1f, "%.1f", 1e3 * res[0][c].first);
        printf("| external surface, first step (commit + surface + file) | %s | %.1f | %s | %s | "
               ">= 10x | %s |\n",
               o1f, have[1][c] ? 1e3 * res[1][c].first : NAN, vv,
               hv ? (snprintf(rr, sizeof rr, "%.2fx", rf), rr) : "–",
               hv ? (rf >= 10 ? "yes" : "no") : "–");
      }
    }
    printf("(ours: median of %d later steps; VTK: best of %d, timed just before ours; ratio = VTK / "
           "ours)\n",
           nsteps, getenv("BENCH_PEER_REPEAT") ? atoi(getenv("BENCH_PEER_REPEAT")) : 3);
    peer_stop(&peer);
    printf("peak RSS of this process so far: %.0f MB (%.0f B/hex)\n\n", bu_peak_rss_mb(),
           bu_peak_rss_mb() * 1048576.0 / (double)ne);
    fflush(stdout);
    free(f1);
    free(f10);
    free(f30);
    free(f2);
    free(g);
    free(g0);
    free(f2base);
    free(M.xyz0);
    free(M.xyz);
    free(M.conn);
  }
  MPI_Finalize();
  return 0;
}
