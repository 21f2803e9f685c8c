/* Benchmark of the sampling extracts on a randomly permuted hex box, side by
 * side with VTK 9.1 on the same mesh and fields (exported once as .vtu, timed
 * by bench/vtk_peer.py):
 *   - a 20x20x20 vector grid over a box a little larger than the mesh, vs
 *     vtkProbeFilter with vtkStaticCellLocator (points found, sum of the
 *     interpolated vectors);
 *   - 100 streamlines in a steady unit-speed swirl, RK2 with the same fixed
 *     step, vs vtkStreamTracer (lines, points, total length);
 *   - 100 particles over 1000 solver steps of a time-dependent field (the
 *     velocity alternates between two swirls Ua, Ub from step to step and is
 *     linear in time in between, 2 RK2 steps per solver step as VTK takes),
 *     vs vtkParticleTracer (particles left, sum of their final positions).
 * The spatial index is built once per mesh and reported on its own line.
 * Usage: bench_sampling [sizes] [peer script]. */
#include "bench_util.h"
#include "clock.h"
#include "context.h"
#include "fields.h"
#include "particles.h"
#include "particle.h"
#include "worker.h"
#include "vtk.h"
#include <math.h>
#include <stdlib.h>
#include <time.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#define NSEED 100
static const double SL_A[3] = {0.6013, 0.5037, 0.0513}, SL_B[3] = {0.8513, 0.5037, 0.0513};
static const double PT_A[3] = {0.6013, 0.5037, 0.3013}, PT_B[3] = {0.8513, 0.5037, 0.3013};
static const double SL_STEP = 0.002;
static const int SL_STEPS = 450;
static const double PT_DT = 0.002;
static const int PT_STEPS = 1000;
static const double W = 0.3;

static int g_threads = 1; /* library threads of the next context */
/* BENCH_REPEAT: steady runs of each streamline measurement after the first
 * one (best kept; default 5; large values for profiling).
 * BENCH_STREAM_ONLY=1: no VTK peer, no particles (profiling the
 * streamlines); 2: the kernel alone; 3: the 1-thread extract alone; 4: the
 * extract without its file at 1 and 2 threads, interleaved. */
static int g_repeat = 5;

static void die(ins_context ctx, ins_status st, const char *what) {
  fprintf(stderr, "bench_sampling: %s: %s: %s\n", what, ins_status_string(st), ins_last_error(ctx));
  exit(1);
}

static void seed(const double a[3], const double b[3], int i, double p[3]) {
  for (int d = 0; d < 3; d++) p[d] = a[d] + (b[d] - a[d]) * i / (NSEED - 1);
}

static ins_context make_context_ext(const tu_box *b, const char *extracts,
                                    const char *const *names, const double *const *data, int nf,
                                    const char *output_more) {
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: /tmp/insitu_bench_out, every: 1000000000%s%s}\n"
                            "extracts:\n%s",
           output_more ? ", " : "", output_more ? output_more : "", extracts);
  ins_options o = {0};
  o.config_text = cfg;
  o.threads = g_threads;
  ins_context ctx;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st) die(ctx, st, "create");
  int blk;
  if ((st = ins_mesh_set_coords(ctx, b->n_nodes, INS_FLOAT64, b->xyz)) ||
      (st = ins_mesh_add_block(ctx, 1, INS_HEX8, b->n_hex, INS_INT64, b->conn, 0, &blk)))
    die(ctx, st, "mesh");
  /* The box never moves (as the mock solver's box, flow and acoustic problems
   * declare); BENCH_MOVING=1 leaves it undeclared: the per-step cost of a
   * mesh that may move (particles walked again, index checked lazily). */
  if (!getenv("BENCH_MOVING") && (st = ins_mesh_set_coords_static(ctx, 1))) die(ctx, st, "static");
  for (int i = 0; i < nf; i++)
    if ((st = ins_field_nodal(ctx, names[i], INS_VECTOR, INS_FLOAT64, data[i])))
      die(ctx, st, names[i]);
  return ctx;
}

static ins_context make_context(const tu_box *b, const char *extracts, const char *const *names,
                                const double *const *data, int nf) {
  return make_context_ext(b, extracts, names, data, nf, NULL);
}

/* Length and point count of the polylines of pd; sum of its vertex points. */
static void lines_measure(const ins_polydata *pd, double *len, int64_t *npts, double sum_v[3]) {
  double L = 0;
  int64_t n = 0;
  for (int64_t c = 0; c < pd->nlines; c++) {
    const int64_t *v = pd->line_conn + pd->line_off[c];
    int64_t k = pd->line_off[c + 1] - pd->line_off[c];
    n += k;
    for (int64_t j = 0; j + 1 < k; j++) {
      const double *p = pd->pts + 3 * v[j], *q = pd->pts + 3 * v[j + 1];
      L += sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                (p[2] - q[2]) * (p[2] - q[2]));
    }
  }
  sum_v[0] = sum_v[1] = sum_v[2] = 0;
  for (int64_t c = 0; c < pd->nverts; c++)
    for (int d = 0; d < 3; d++) sum_v[d] += pd->pts[3 * pd->vert_conn[c] + d];
  *len = L;
  *npts = n;
}

typedef struct trace_acc {
  double prev[3];
  double length;
  int64_t points;
} trace_acc;

static void on_step(void *user, ins_particle *p) {
  trace_acc *a = user;
  double d2 = 0;
  for (int d = 0; d < 3; d++) d2 += (p->x[d] - a->prev[d]) * (p->x[d] - a->prev[d]);
  a->length += sqrt(d2);
  a->points++;
  memcpy(a->prev, p->x, sizeof a->prev);
}

/* Process CPU time: on a loaded machine the wall clock includes waiting for a
 * core; the CPU time of the (one-threaded) work does not. */
static double cpu_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double rel(double a, double b) { return fabs(a - b) / fmax(fabs(b), 1e-300); }

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  const char *sizes = argc > 1 ? argv[1] : "1000000";
  const char *peer_script = argc > 2 ? argv[2] : "bench/vtk_peer.py";
  if (getenv("BENCH_REPEAT") && atoi(getenv("BENCH_REPEAT")) > 0) g_repeat = atoi(getenv("BENCH_REPEAT"));
  const int stream_only = getenv("BENCH_STREAM_ONLY") ? atoi(getenv("BENCH_STREAM_ONLY")) : 0;
#ifdef _OPENMP
  omp_set_num_threads(1);
#endif
  bu_header();
  char list[256];
  snprintf(list, sizeof list, "%s", sizes);
  for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
    long target = atol(tok);
    int n = (int)lround(cbrt((double)target));
    tu_box b;
    tu_box_make(&b, n, n, n, 1.0, 1.0, 1.0, 12345u);
    long long ne = (long long)b.n_hex;
    int64_t nn = b.n_nodes;
    double *U = malloc((size_t)nn * 24), *Us = malloc((size_t)nn * 24),
           *Ua = malloc((size_t)nn * 24), *Ub = malloc((size_t)nn * 24);
    for (int64_t i = 0; i < nn; i++) {
      const double *x = b.xyz + 3 * i;
      double rx = x[0] - 0.5, ry = x[1] - 0.5, s = 1.0 / sqrt(rx * rx + ry * ry + W * W);
      U[3 * i] = sin(2 * x[1]) + x[2];
      U[3 * i + 1] = x[0] * x[2];
      U[3 * i + 2] = cos(x[0]) + x[1];
      Us[3 * i] = -ry * s;
      Us[3 * i + 1] = rx * s;
      Us[3 * i + 2] = W * s;
      Ua[3 * i] = -ry;
      Ua[3 * i + 1] = rx;
      Ua[3 * i + 2] = 0.3;
      Ub[3 * i] = -1.3 * ry;
      Ub[3 * i + 1] = 1.3 * rx;
      Ub[3 * i + 2] = 0.1;
    }
    /* The peer. */
    char vtu[256], cmd[1024], js[8192];
    snprintf(vtu, sizeof vtu, "/tmp/insitu_bench_sampling_%lld.vtu", ne);
    bu_array pa[4] = {{"U", 3, U}, {"Us", 3, Us}, {"Ua", 3, Ua}, {"Ub", 3, Ub}};
    bu_write_vtu(vtu, &b, pa, 4, NULL, 0);
    snprintf(cmd, sizeof cmd,
             "/usr/bin/python3 %s %s --repeat 3 --ops probe,stream "
             "--probe=-0.1,-0.1,-0.1,1.1,1.1,1.1,20,20,20 --stream=%.17g,%d "
             "--seeds=%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d",
             peer_script, vtu, SL_STEP, SL_STEPS, SL_A[0], SL_A[1], SL_A[2], SL_B[0], SL_B[1],
             SL_B[2], NSEED);
    /* The peer takes one seed line per run: the particles have their own. */
    char cmd2[1024];
    snprintf(cmd2, sizeof cmd2,
             "/usr/bin/python3 %s %s --repeat 1 --ops particles --particles=%.17g,%d "
             "--seeds=%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d",
             peer_script, vtu, PT_DT, PT_STEPS, PT_A[0], PT_A[1], PT_A[2], PT_B[0], PT_B[1],
             PT_B[2], NSEED);
    char js2[8192];
    js[0] = js2[0] = 0;
    if (!stream_only) {
      bu_run_peer(cmd, js, sizeof js);
      bu_run_peer(cmd2, js2, sizeof js2);
    }
    if (!getenv("BENCH_KEEP_VTU")) remove(vtu);
    if (!js[0] || !js2[0]) fprintf(stderr, "bench_sampling: the VTK peer gave no answer\n");

    /* ---- vector grid */
    const char *vnames[1] = {"U"};
    const double *vdata[1] = {U};
    ins_context ctx = make_context(
        &b,
        "  vg: {type: vector_grid, box: {min: [-0.1, -0.1, -0.1], max: [1.1, 1.1, 1.1]}, "
        "dims: [20, 20, 20], vector: U, glyph: none, every: 1000000000}\n",
        vnames, vdata, 1);
    ins_status st;
    double t0 = ins_now();
    if ((st = ins_execute(ctx, 1, 0.0))) die(ctx, st, "commit");
    double t_commit = ins_now() - t0;
    ins_err e = {0};
    ins_locator L;
    double t_index = 1e30;
    for (int r = 0; r < 3; r++) {
      memset(&L, 0, sizeof L);
      t0 = ins_now();
      if (ins_loc_build(&e, &ctx->mesh, &L)) {
        fprintf(stderr, "index: %s\n", e.msg);
        return 1;
      }
      t_index = fmin(t_index, ins_now() - t0);
      if (r < 2) ins_loc_free(&L);
    }
    /* location of the 8000 grid points alone, in the index L */
    double t_find = ins_now();
    int64_t nfound = 0;
    for (int64_t i = 0; i < 8000; i++) {
      double p[3] = {-0.1 + 1.2 * (double)(i % 20) / 19, -0.1 + 1.2 * (double)(i / 20 % 20) / 19,
                     -0.1 + 1.2 * (double)(i / 400) / 19},
             xi[3];
      int64_t h;
      nfound += ins_loc_find(&L, &ctx->mesh, NULL, p, &h, xi);
    }
    t_find = ins_now() - t_find;
    ins_extract *vg = &ctx->extracts[0];
    t0 = ins_now();
    if ((st = vg->ops->run(ctx, vg))) die(ctx, st, "vector grid");
    double t_vg_first = ins_now() - t0;
    double t_vg = 1e30;
    for (int r = 0; r < 5; r++) {
      t0 = ins_now();
      if ((st = vg->ops->run(ctx, vg))) die(ctx, st, "vector grid");
      t_vg = fmin(t_vg, ins_now() - t0);
    }
    ins_array *ua = ins_pd_find_point_array(&vg->pd, "U");
    double sum_u = 0;
    for (int64_t k = 0; ua && k < vg->pd.nverts; k++) {
      const double *v = (const double *)ua->data + 3 * vg->pd.vert_conn[k];
      sum_u += v[0] + v[1] + v[2];
    }
    int64_t found = vg->pd.nverts;
    ins_context_destroy(&ctx);
    double v_probe = bu_json(js, "vtkProbeFilter", "seconds"),
           v_loc = bu_json(js, "vtkProbeFilter", "locator_seconds");
    bu_emit("mesh_commit(validate+seva)", ne, 1, t_commit, NAN, "-");
    bu_emit("index_build(ins_loc_build)", ne, 1, t_index, v_loc, "vtkStaticCellLocator.BuildLocator");
    bu_emit("vector_grid_first(index+locate+sample)", ne, 1, t_vg_first, v_probe,
            "vtkProbeFilter(StaticCellLocator)");
    bu_emit("vector_grid_first-index(locate+sample)", ne, 1, t_vg_first - t_index, v_probe,
            "vtkProbeFilter(StaticCellLocator)");
    bu_emit("vector_grid_step", ne, 1, t_vg, v_probe, "vtkProbeFilter(StaticCellLocator)");
    bu_emit("locate_8000_points(ins_loc_find)", ne, 1, t_find, NAN, "-");
    printf("  check vector grid: %lld of 8000 points found (VTK %.0f; ins_loc_find %lld), sum of U %.15g "
           "(VTK %.15g, rel %.2e)\n",
           (long long)found, bu_json(js, "vtkProbeFilter", "found"), (long long)nfound, sum_u,
           bu_json(js, "vtkProbeFilter", "sum_u"), rel(sum_u, bu_json(js, "vtkProbeFilter", "sum_u")));
    fprintf(stderr, "{\"operation\":\"check_vector_grid\",\"elements\":%lld,\"found\":%lld,"
                    "\"peer_found\":%s,\"sum_u\":%s,\"peer_sum_u\":%s}\n",
            ne, (long long)found, bu_j(bu_json(js, "vtkProbeFilter", "found")), bu_j(sum_u),
            bu_j(bu_json(js, "vtkProbeFilter", "sum_u")));

    /* ---- streamlines: the kernel alone (the index L built above) ... */
    const char *snames[1] = {"Us"};
    const double *sdata[1] = {Us};
    char ex[1024];
    snprintf(ex, sizeof ex,
             "  sl: {type: particles, mode: streamlines, velocity: Us, seeds: {line: {from: "
             "[%.17g, %.17g, %.17g], to: [%.17g, %.17g, %.17g], count: %d}}, step: %.17g, "
             "max_steps: %d, every: 2}\n",
             SL_A[0], SL_A[1], SL_A[2], SL_B[0], SL_B[1], SL_B[2], NSEED, SL_STEP, SL_STEPS);
    ctx = make_context(&b, ex, snames, sdata, 1);
    if ((st = ins_execute(ctx, 1, 0.0))) die(ctx, st, "commit"); /* commit, index; no output */
    ins_field *us;
    if ((st = ins_field_resolve(ctx, "Us", &us))) die(ctx, st, "Us");
    ins_hexcache hc;
    if (ins_hexcache_init(&e, &hc, 1024)) {
      fprintf(stderr, "cache: %s\n", e.msg);
      return 1;
    }
    ins_flowfield ff = {.m = &ctx->mesh, .loc = &L, .nbr = ctx->seva.nbr, .u1 = us, .cache = &hc};
    /* Run 0 is a first step (every element's geometry computed); the later
     * runs are steady steps of a static mesh: the geometry of the elements
     * visited before comes from the table kept across steps, as in the
     * extract (the nodal velocities are read again at every run). */
    ins_hexgeom kgeo = {0};
    double t_kern = 1e30, klen = 0, c_kern = 1e30, c0, t_kern1 = 0;
    int64_t kpts = 0;
    hc.hits = hc.misses = 0;
    hc.keep_geo = true;
    for (int r = 0; r < g_repeat + 1; r++) {
      ins_hexcache_reset(&hc);
      ins_hexgeom_take(&kgeo, &hc);
      hc.geo = &kgeo;
      hc.geo_fixed = !getenv("BENCH_MOVING"); /* else: nodes and links kept, geometry computed */
      t0 = ins_now();
      c0 = cpu_now();
      klen = 0;
      kpts = 0;
      for (int i = 0; i < NSEED; i++) {
        ins_particle p;
        memset(&p, 0, sizeof p);
        seed(SL_A, SL_B, i, p.x);
        if (!ins_loc_find(&L, &ctx->mesh, NULL, p.x, &p.h, p.xi)) continue;
        trace_acc acc = {{p.x[0], p.x[1], p.x[2]}, 0, 1};
        int64_t slot;
        ins_particle_advance(&ff, &p, SL_STEP * SL_STEPS, SL_STEP, &slot, on_step, &acc);
        klen += acc.length;
        kpts += acc.points;
      }
      if (r == 0) {
        t_kern1 = ins_now() - t0;
        continue;
      }
      t_kern = fmin(t_kern, ins_now() - t0);
      c_kern = fmin(c_kern, cpu_now() - c0);
    }
    ins_hexgeom_free(&kgeo);
    printf("  streamlines kernel: element cache %lld hits, %lld misses (%.1f%% hits) over %d runs\n",
           (long long)hc.hits, (long long)hc.misses,
           100.0 * (double)hc.hits / fmax(1.0, (double)(hc.hits + hc.misses)), g_repeat + 1);
    if (stream_only == 2) { /* BENCH_STREAM_ONLY=2: the kernel alone (profiling) */
      printf("streamlines kernel %.6f s (cpu %.6f s), first run %.6f s\n", t_kern, c_kern, t_kern1);
      MPI_Finalize();
      return 0;
    }
    /* ... and the extract (release, trace, record, polydata, .vtp), every 2nd
     * step.  "nofile": the same run less the time its own .vtp/.pvtp/.pvd write
     * reported (ex->t_encode + ex->t_io, measured inside the same call): the
     * in-memory polydata, what vtkStreamTracer's figure produces. */
    /* The first output step (step 2: nothing kept yet) on its own, then the
     * best of g_repeat steady steps (the geometry of the elements visited
     * before kept across steps: the mesh is declared static). */
    double t_sl = 1e30, c_sl = 1e30, t_wz = 1e30, t_wr = 1e30, t_sl2 = 1e30, t_nf = 1e30,
           t_nf2 = 1e30, t_as2 = 1e30, t_nf1 = 0, t_nf21 = 0;
    int64_t step_no = 2;
    for (int r = 0; r < g_repeat + 1; r++) {
      ins_extract *x = &ctx->extracts[0];
      double w0 = x->t_encode + x->t_io;
      t0 = ins_now();
      c0 = cpu_now();
      if ((st = ins_execute(ctx, step_no, 0.0))) die(ctx, st, "streamlines");
      double t = ins_now() - t0;
      step_no += 2;
      if (r == 0) {
        t_nf1 = t - (x->t_encode + x->t_io - w0);
        continue;
      }
      t_sl = fmin(t_sl, t);
      c_sl = fmin(c_sl, cpu_now() - c0);
      t_nf = fmin(t_nf, t - (x->t_encode + x->t_io - w0));
    }
    if (stream_only == 4) { /* BENCH_STREAM_ONLY=4: the extract without its file at 1 and 2
                               * threads, interleaved run by run (the same load for both) */
      double best[2] = {1e30, 1e30}, sum[2] = {0, 0};
      for (int r = 0; r < g_repeat; r++)
        for (int k = 0; k < 2; k++) {
          ins_threads_set(k + 1);
          ins_extract *x = &ctx->extracts[0];
          double w0 = x->t_encode + x->t_io;
          t0 = ins_now();
          if ((st = ins_execute(ctx, step_no, 0.0))) die(ctx, st, "streamlines");
          double t = ins_now() - t0 - (x->t_encode + x->t_io - w0);
          step_no += 2;
          best[k] = fmin(best[k], t);
          sum[k] += t;
        }
      printf("streamlines extract without the file: 1 thread best %.6f mean %.6f s; 2 threads best "
             "%.6f mean %.6f s (%d runs each, interleaved)\n",
             best[0], sum[0] / g_repeat, best[1], sum[1] / g_repeat, g_repeat);
      ins_context_destroy(&ctx);
      MPI_Finalize();
      return 0;
    }
    if (stream_only == 3) { /* BENCH_STREAM_ONLY=3: the 1-thread extract alone (profiling) */
      printf("streamlines extract %.6f s, without the file %.6f s (kernel %.6f s); first step "
             "without the file %.6f s (kernel %.6f s)\n",
             t_sl, t_nf, t_kern, t_nf1, t_kern1);
      ins_context_destroy(&ctx);
      MPI_Finalize();
      return 0;
    }
    /* The .vtp write alone (the extract above includes one, compressed). */
    int64_t bytes_z = 0, bytes_raw = 0;
    for (int r = 0; r < 3; r++) {
      bytes_z = bytes_raw = 0; /* ins_vtp_write adds to them */
      t0 = ins_now();
      if (ins_vtp_write(&e, "/tmp/insitu_bench_out/sl_z.vtp", &ctx->extracts[0].pd, true, &bytes_z))
        fprintf(stderr, "write: %s\n", e.msg);
      t_wz = fmin(t_wz, ins_now() - t0);
      t0 = ins_now();
      if (ins_vtp_write(&e, "/tmp/insitu_bench_out/sl_raw.vtp", &ctx->extracts[0].pd, false,
                        &bytes_raw))
        fprintf(stderr, "write: %s\n", e.msg);
      t_wr = fmin(t_wr, ins_now() - t0);
    }
    printf("  streamlines .vtp: %lld bytes compressed (%s), %lld raw\n", (long long)bytes_z,
#ifdef INS_HAVE_LIBDEFLATE
           "libdeflate level 2",
#else
           "zlib level 1",
#endif
           (long long)bytes_raw);
    double slen, sv[3];
    int64_t spts;
    lines_measure(&ctx->extracts[0].pd, &slen, &spts, sv);
    int64_t slines = ctx->extracts[0].pd.nlines;
    ins_context_destroy(&ctx);
    /* The same extract with the streamlines spread over 2 library threads (VTK
     * runs on 2 TBB threads); the same lines bit for bit.  Then once more with
     * output.async: the write goes to the library's writer thread and the
     * caller's ins_execute keeps only the copy of the polydata. */
    g_threads = 2;
    double slen2 = 0, sv2[3], slen3 = 0, sv3[3];
    int64_t spts2 = 0, spts3 = 0;
    for (int async = 0; async < 2; async++) {
      ctx = make_context_ext(&b, ex, snames, sdata, 1, async ? "async: true" : NULL);
      if ((st = ins_execute(ctx, 1, 0.0))) die(ctx, st, "commit");
      step_no = 2;
      for (int r = 0; r < g_repeat + 1; r++) {
        ins_extract *x = &ctx->extracts[0];
        double w0 = x->t_encode + x->t_io;
        t0 = ins_now();
        if ((st = ins_execute(ctx, step_no, 0.0))) die(ctx, st, "streamlines");
        double t = ins_now() - t0;
        step_no += 2;
        if (r == 0 && !async) t_nf21 = t - (x->t_encode + x->t_io - w0);
        if (r == 0) { /* the first step: not among the steady ones */
          if (async) {
            ins_worker_drain(ctx->writer);
            if ((st = ins_vtk_async_poll(ctx, false))) die(ctx, st, "async write");
          }
          continue;
        }
        if (async) {
          t_as2 = fmin(t_as2, t);
          ins_worker_drain(ctx->writer); /* the next run starts with an idle writer */
          if ((st = ins_vtk_async_poll(ctx, false))) die(ctx, st, "async write");
        } else {
          t_sl2 = fmin(t_sl2, t);
          t_nf2 = fmin(t_nf2, t - (x->t_encode + x->t_io - w0));
        }
      }
      if (async)
        lines_measure(&ctx->extracts[0].pd, &slen3, &spts3, sv3);
      else
        lines_measure(&ctx->extracts[0].pd, &slen2, &spts2, sv2);
      ins_context_destroy(&ctx);
    }
    g_threads = 1;
#ifdef _OPENMP
    omp_set_num_threads(1);
#endif
    double v_st = bu_json(js, "vtkStreamTracer", "seconds");
    bu_emit("streamlines_kernel_first(100)", ne, 1, t_kern1, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_kernel(100)", ne, 1, t_kern, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_extract_nofile_first(100)", ne, 1, t_nf1, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_extract_nofile_first(100)", ne, 2, t_nf21, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_extract_nofile(100)", ne, 1, t_nf, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_extract_nofile(100)", ne, 2, t_nf2, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_extract(100,+vtp)", ne, 1, t_sl, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_extract(100,+vtp)", ne, 2, t_sl2, v_st, "vtkStreamTracer(RK2)");
    bu_emit("streamlines_extract(100,+vtp,async)", ne, 2, t_as2, v_st, "vtkStreamTracer(RK2)");
    printf("  check streamlines at 2 threads: %lld points, length %.12f; async %lld, %.12f "
           "(1 thread: %lld, %.12f)\n",
           (long long)spts2, slen2, (long long)spts3, slen3, (long long)spts, slen);
    bu_emit("streamlines_vtp_write(compressed)", ne, 1, t_wz, NAN, "-");
    bu_emit("streamlines_vtp_write(raw)", ne, 1, t_wr, NAN, "-");
    printf("  cpu time: streamlines kernel %.4f s, extract %.4f s\n", c_kern, c_sl);
    printf("  check streamlines: %lld lines (VTK %.0f), %lld points (kernel %lld, VTK %.0f), "
           "length %.12f (kernel %.12f, VTK %.12f, rel %.2e); VTK's faster interpolator: %s\n",
           (long long)slines, bu_json(js, "vtkStreamTracer", "lines"), (long long)spts,
           (long long)kpts, bu_json(js, "vtkStreamTracer", "points"), slen, klen,
           bu_json(js, "vtkStreamTracer", "length"),
           rel(slen, bu_json(js, "vtkStreamTracer", "length")),
           strstr(js, "\"interpolator\": \"cell_locator\"") ? "cell locator" : "point locator");
    fprintf(stderr, "{\"operation\":\"check_streamlines\",\"elements\":%lld,\"lines\":%lld,"
                    "\"peer_lines\":%s,\"points\":%lld,\"peer_points\":%s,\"length\":%s,"
                    "\"peer_length\":%s}\n",
            ne, (long long)slines, bu_j(bu_json(js, "vtkStreamTracer", "lines")), (long long)spts,
            bu_j(bu_json(js, "vtkStreamTracer", "points")), bu_j(slen),
            bu_j(bu_json(js, "vtkStreamTracer", "length")));

    /* ---- particles through a time-dependent field */
    const char *pnames[1] = {"vel"};
    const double *pdata[1] = {Ua};
    snprintf(ex, sizeof ex,
             "  pt: {type: particles, mode: pathlines, velocity: vel, seeds: {line: {from: "
             "[%.17g, %.17g, %.17g], to: [%.17g, %.17g, %.17g], count: %d}}, substeps: 2, "
             "every: %d}\n",
             PT_A[0], PT_A[1], PT_A[2], PT_B[0], PT_B[1], PT_B[2], NSEED, PT_STEPS + 1);
    ctx = make_context(&b, ex, pnames, pdata, 1);
    /* solver step k (k = 0..PT_STEPS) is ins_execute step k + 1 at time k dt;
     * output at the last step only */
    t0 = ins_now();
    if ((st = ins_execute(ctx, 1, 0.0))) die(ctx, st, "particles: commit");
    double t_pt_setup = ins_now() - t0, t_pt = 0, t_last = 0, c_pt = 0;
    for (int k = 1; k <= PT_STEPS; k++) {
      if ((st = ins_field_nodal(ctx, "vel", INS_VECTOR, INS_FLOAT64, k % 2 ? Ub : Ua)))
        die(ctx, st, "vel");
      t0 = ins_now();
      c0 = cpu_now();
      if ((st = ins_execute(ctx, k + 1, k * PT_DT))) die(ctx, st, "particles");
      double t = ins_now() - t0;
      if (k < PT_STEPS) {
        t_pt += t;
        c_pt += cpu_now() - c0;
      } else {
        t_last = t;
      }
    }
    int64_t tc[INS_TRACE_NCOUNTERS];
    ins_trace_counters(&ctx->extracts[0], tc);
    printf("  cpu time: particles per step %.6f s; previous velocity kept sparse at %lld steps, "
           "full at %lld, %lld misses, %lld nodes kept at the last step; %lld lazy index checks\n",
           c_pt / (PT_STEPS - 1), (long long)tc[0], (long long)tc[1], (long long)tc[2],
           (long long)tc[3], (long long)tc[4]);
    double ext_seconds = ctx->extracts[0].seconds;
    /* Where the per-step time goes: the O(nodes) work of every step (the
     * index's check that the mesh has not moved, the copy of the velocity
     * kept as the previous step's), and the RK2 integration of the 100
     * particles alone (the kernel, through the same two fields). */
    double t_refresh = 1e30, t_copy = 1e30;
    double *u0 = malloc((size_t)nn * 24);
    for (int r = 0; r < 5; r++) {
      bool moved, rebuilt;
      t0 = ins_now();
      if (ins_loc_refresh(&e, &ctx->mesh, &L, &moved, &rebuilt)) {
        fprintf(stderr, "refresh: %s\n", e.msg);
        return 1;
      }
      t_refresh = fmin(t_refresh, ins_now() - t0);
      t0 = ins_now();
      memcpy(u0, r % 2 ? Ua : Ub, (size_t)nn * 24);
      t_copy = fmin(t_copy, ins_now() - t0);
    }
    ins_field *vel;
    if ((st = ins_field_resolve(ctx, "vel", &vel))) die(ctx, st, "vel");
    ins_particle P[NSEED];
    int np = 0;
    for (int i = 0; i < NSEED; i++) {
      memset(&P[np], 0, sizeof P[np]);
      seed(PT_A, PT_B, i, P[np].x);
      if (ins_loc_find(&L, &ctx->mesh, NULL, P[np].x, &P[np].h, P[np].xi)) np++;
    }
    double t_pk = 0;
    for (int k = 1; k <= PT_STEPS; k++) {
      /* u0: step k-1's field (a copy, as the extract keeps), u1: step k's */
      if ((st = ins_field_nodal(ctx, "vel", INS_VECTOR, INS_FLOAT64, k % 2 ? Ub : Ua)))
        die(ctx, st, "vel");
      if ((st = ins_field_resolve(ctx, "vel", &vel))) die(ctx, st, "vel");
      ins_flowfield fp = {.m = &ctx->mesh, .loc = &L, .nbr = ctx->seva.nbr, .u1 = vel,
                          .u0 = k % 2 ? Ua : Ub, .t0 = (k - 1) * PT_DT, .t1 = k * PT_DT,
                          .cache = &hc};
      t0 = ins_now();
      ins_hexcache_reset(&hc);
      for (int i = 0; i < np; i++) {
        int64_t slot;
        if (P[i].status == INS_PT_ALIVE)
          ins_particle_advance(&fp, &P[i], k * PT_DT, PT_DT / 2, &slot, NULL, NULL);
      }
      t_pk += ins_now() - t0;
    }
    double ksum[3] = {0, 0, 0};
    for (int i = 0; i < np; i++)
      for (int d = 0; d < 3; d++) ksum[d] += P[i].status == INS_PT_ALIVE ? P[i].x[d] : 0;
    free(u0);
    double plen, psum[3];
    int64_t ppts;
    lines_measure(&ctx->extracts[0].pd, &plen, &ppts, psum);
    int64_t alive = ctx->extracts[0].pd.nverts;
    ins_context_destroy(&ctx);
    double v_pt = bu_json(js2, "vtkParticleTracer", "seconds"),
           v_src = bu_json(js2, "vtkParticleTracer", "source_seconds");
    double per_step = t_pt / (PT_STEPS - 1), v_per_step = (v_pt - v_src) / PT_STEPS;
    bu_emit("particles_setup(commit+index+release)", ne, 1, t_pt_setup, NAN, "-");
    bu_emit("particles_per_step(ins_execute)", ne, 1, per_step, v_per_step,
            "vtkParticleTracer(RK2)/step");
    bu_emit("particles_last_step(+vtp)", ne, 1, t_last, NAN, "-");
    bu_emit("particles_kernel_per_step(RK2,100)", ne, 1, t_pk / PT_STEPS, v_per_step,
            "vtkParticleTracer(RK2)/step");
    bu_emit("per_step:ins_loc_refresh(unmoved)", ne, 1, t_refresh, NAN, "-");
    bu_emit("per_step:copy_of_velocity(memcpy)", ne, 1, t_copy, NAN, "-");
    double vs[3] = {bu_json(js2, "vtkParticleTracer", "sum_x"), bu_json(js2, "vtkParticleTracer", "sum_y"),
                    bu_json(js2, "vtkParticleTracer", "sum_z")};
    printf("  particles: %d steps, %.3f s in ins_execute (the extract's own run %.3f s); VTK %.3f s "
           "of which %.3f s in the python source\n",
           PT_STEPS, t_pt + t_last, ext_seconds, v_pt, v_src);
    printf("  check particles: %lld alive (VTK %.0f), sum of positions (%.12f, %.12f, %.12f) "
           "(VTK (%.12f, %.12f, %.12f), max rel %.2e), %lld path points\n",
           (long long)alive, bu_json(js2, "vtkParticleTracer", "particles"), psum[0], psum[1],
           psum[2], vs[0], vs[1], vs[2],
           fmax(rel(psum[0], vs[0]), fmax(rel(psum[1], vs[1]), rel(psum[2], vs[2]))),
           (long long)ppts);
    printf("  check particles kernel: sum of positions (%.12f, %.12f, %.12f), max rel to the "
           "extract %.2e\n",
           ksum[0], ksum[1], ksum[2],
           fmax(rel(ksum[0], psum[0]), fmax(rel(ksum[1], psum[1]), rel(ksum[2], psum[2]))));
    fprintf(stderr, "{\"operation\":\"check_particles\",\"elements\":%lld,\"alive\":%lld,"
                    "\"peer_alive\":%s,\"sum\":[%s,%s,%s],\"peer_sum\":[%s,%s,%s]}\n",
            ne, (long long)alive, bu_j(bu_json(js2, "vtkParticleTracer", "particles")),
            bu_j(psum[0]), bu_j(psum[1]), bu_j(psum[2]), bu_j(vs[0]), bu_j(vs[1]), bu_j(vs[2]));
    printf("  VTK: %s\n  VTK: %s\n", js, js2);
    ins_loc_free(&L);
    ins_hexcache_free(&hc);
    free(U);
    free(Us);
    free(Ua);
    free(Ub);
    tu_box_free(&b);
  }
  printf("peak RSS of the run: %.0f MB\n", bu_peak_rss_mb());
  MPI_Finalize();
  return 0;
}
