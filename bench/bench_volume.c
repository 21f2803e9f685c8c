/* Benchmark of the volumetric extracts: isosurface, cut plane and threshold
 * drawn as a surface, on a randomly permuted hex box, at 1 and 2 threads,
 * side by side with VTK 9.1 on the same mesh and fields (exported once as
 * .vtu and timed by bench/vtk_peer.py): vtkContour3DLinearGrid, vtkContourFilter,
 * vtkCutter, vtkPlaneCutter, vtkThreshold + vtkDataSetSurfaceFilter.
 *
 * Fields: nodal f = distance to the interior point C (isosurface f = R, a
 * sphere), nodal f2 = x + 2y^2 + sin(3z) (carried onto the surfaces; its
 * integral over them is compared with VTK's), element g = f at the element
 * centre (threshold range [0, G]).  Our times are the extracts' own run
 * functions (geometry, normals, carried fields, material and element ids;
 * no file output), called directly after the mesh is committed.  The hex
 * index the isosurface and cut-plane extracts share is built at the commit,
 * once per mesh; its time and memory are printed on their own line.
 * Usage: bench_volume [sizes] [peer script]. */
#include "bench_util.h"
#include "clock.h"
#include "context.h"
#include "fields.h"
#include "hex_cut.h"
#include <math.h>
#include <stdlib.h>
#ifdef _OPENMP
#include <omp.h>
#endif

static const double C[3] = {0.4123, 0.4711, 0.5317};
static const double R = 0.3;
static const double G = 0.4;
/* cut plane: through C, oblique to every mesh plane */
static const double PN[3] = {0.3, 0.5, 0.8};

static void die(ins_context ctx, ins_status st, const char *what) {
  fprintf(stderr, "bench_volume: %s: %s: %s\n", what, ins_status_string(st), ins_last_error(ctx));
  exit(1);
}

/* Area and integral of point array "f2" (float) over the polygons of pd, fan
 * triangulated, the same way the peer measures VTK's output. */
static void measure(ins_polydata *pd, double *area, double *integral, int64_t *ntri) {
  ins_array *fa = ins_pd_find_point_array(pd, "f2");
  const float *f = fa ? fa->data : NULL;
  double A = 0, I = 0;
  int64_t nt = 0;
  for (int64_t c = 0; c < pd->npolys; c++) {
    const int64_t *v = pd->poly_conn + pd->poly_off[c];
    int n = (int)(pd->poly_off[c + 1] - pd->poly_off[c]);
    const double *p0 = pd->pts + 3 * v[0];
    for (int k = 1; k + 1 < n; k++) {
      const double *p1 = pd->pts + 3 * v[k], *p2 = pd->pts + 3 * v[k + 1];
      double u[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
      double w[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
      double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                      u[0] * w[1] - u[1] * w[0]};
      double ar = 0.5 * sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
      A += ar;
      if (f) I += ar * ((double)f[v[0]] + f[v[k]] + f[v[k + 1]]) / 3.0;
      nt++;
    }
  }
  *area = A;
  *integral = I;
  *ntri = nt;
}

typedef struct mesh_data {
  tu_box b;
  double *f, *f2, *g;
} mesh_data;

static ins_context make_context_ext(const mesh_data *md, int threads, const char *extracts,
                                    bool coords_static, long every) {
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: /tmp/insitu_bench_out, every: %ld}\n"
                            "extracts:\n%s",
           every, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  o.threads = threads;
  ins_context ctx;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st) die(ctx, st, "create");
  int blk;
  if ((st = ins_mesh_set_coords(ctx, md->b.n_nodes, INS_FLOAT64, md->b.xyz)) ||
      (st = ins_mesh_set_coords_static(ctx, coords_static)) ||
      (st = ins_mesh_add_block(ctx, 1, INS_HEX8, md->b.n_hex, INS_INT64, md->b.conn, 0, &blk)) ||
      (st = ins_field_nodal(ctx, "f", INS_SCALAR, INS_FLOAT64, md->f)) ||
      (st = ins_field_nodal(ctx, "f2", INS_SCALAR, INS_FLOAT64, md->f2)) ||
      (st = ins_field_element(ctx, "g", blk, INS_SCALAR, INS_FLOAT64, md->g)))
    die(ctx, st, "mesh");
  /* step 1: commit (validation, SEVA); nothing is due at this step unless every = 1 */
  if ((st = ins_execute(ctx, 1, 0.0))) die(ctx, st, "commit");
  return ctx;
}

static ins_context make_context(const mesh_data *md, int threads, const char *extracts) {
  return make_context_ext(md, threads, extracts, false, 1000000000);
}

/* Best per-step time of ins_execute() for a context whose extracts are due at
 * every step (run, normals, fields and the .vtp/.pvtp/.pvd files). */
static double execute_best(ins_context ctx, int repeat) {
  double best = 1e30;
  for (int r = 0; r < repeat; r++) {
    double t0 = ins_now();
    ins_status st = ins_execute(ctx, 2 + r, 0.1 * (2 + r));
    double t = ins_now() - t0;
    if (st) die(ctx, st, "execute");
    best = fmin(best, t);
  }
  return best;
}

static double run_best(ins_context ctx, ins_extract *ex, int repeat) {
  double best = 1e30;
  for (int r = 0; r < repeat; r++) {
    double t0 = ins_now();
    ins_status st = ex->ops->run(ctx, ex);
    double t = ins_now() - t0;
    if (st) die(ctx, st, ex->name);
    best = fmin(best, t);
  }
  return best;
}

/* Area and integral of f2 over the kernel's own output, in double precision
 * (the polydata carries f2 as float). */
static void measure_kernel(const ins_iso *it, const double *f2, double *area, double *integral) {
  double *val = malloc((size_t)(it->nv > 0 ? it->nv : 1) * sizeof *val);
  for (int64_t i = 0; i < it->nv; i++) {
    const ins_iso_vert *v = &it->v[i];
    if (v->a >= 0) {
      val[i] = f2[v->a] + v->t * (f2[v->b] - f2[v->a]);
    } else {
      const int64_t *cl = it->cen + v->b;
      double s = 0;
      for (int64_t k = 1; k <= cl[0]; k++) s += val[cl[k]];
      val[i] = s / (double)cl[0];
    }
  }
  double A = 0, I = 0;
  for (int64_t t = 0; t < it->nt; t++) {
    const double *p0 = it->v[it->t[t].v[0]].p, *p1 = it->v[it->t[t].v[1]].p,
                 *p2 = it->v[it->t[t].v[2]].p;
    double u[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
    double w[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
    double cr[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
    double ar = 0.5 * sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
    A += ar;
    I += ar * (val[it->t[t].v[0]] + val[it->t[t].v[1]] + val[it->t[t].v[2]]) / 3.0;
  }
  free(val);
  *area = A;
  *integral = I;
}

static double rel(double a, double b) { return fabs(a - b) / fmax(fabs(b), 1e-300); }

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  const char *sizes = argc > 1 ? argv[1] : "1000000,10000000";
  const char *peer_script = argc > 2 ? argv[2] : "bench/vtk_peer.py";
  double pn = sqrt(PN[0] * PN[0] + PN[1] * PN[1] + PN[2] * PN[2]);
  double N[3] = {PN[0] / pn, PN[1] / pn, PN[2] / pn};
  bu_header();
  char list[256];
  snprintf(list, sizeof list, "%s", sizes);
  for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
    long target = atol(tok);
    int n = (int)lround(cbrt((double)target));
    mesh_data md;
    tu_box_make(&md.b, n, n, n, 1.0, 1.0, 1.0, 12345u);
    const tu_box *b = &md.b;
    long long ne = (long long)b->n_hex;
    int repeat = ne > 2000000 ? 2 : 5;
    if (getenv("BENCH_REPEAT")) repeat = atoi(getenv("BENCH_REPEAT")) > 0 ? atoi(getenv("BENCH_REPEAT")) : 1;
    md.f = malloc((size_t)b->n_nodes * sizeof *md.f);
    md.f2 = malloc((size_t)b->n_nodes * sizeof *md.f2);
    md.g = malloc((size_t)b->n_hex * sizeof *md.g);
    for (int64_t i = 0; i < b->n_nodes; i++) {
      const double *x = b->xyz + 3 * i;
      md.f[i] = sqrt((x[0] - C[0]) * (x[0] - C[0]) + (x[1] - C[1]) * (x[1] - C[1]) +
                     (x[2] - C[2]) * (x[2] - C[2]));
      md.f2[i] = x[0] + 2 * x[1] * x[1] + sin(3 * x[2]);
    }
    for (int64_t e = 0; e < b->n_hex; e++) {
      double c[3] = {0, 0, 0};
      for (int j = 0; j < 8; j++)
        for (int d = 0; d < 3; d++) c[d] += b->xyz[3 * b->conn[8 * e + j] + d] / 8;
      md.g[e] = sqrt((c[0] - C[0]) * (c[0] - C[0]) + (c[1] - C[1]) * (c[1] - C[1]) +
                     (c[2] - C[2]) * (c[2] - C[2]));
    }
    /* The peer: VTK on the same mesh and fields. */
    char vtu[256], cmd[1024], js[8192];
    snprintf(vtu, sizeof vtu, "/tmp/insitu_bench_volume_%lld.vtu", ne);
    bu_array pa[2] = {{"f", 1, md.f}, {"f2", 1, md.f2}}, ca[1] = {{"g", 1, md.g}};
    bu_write_vtu(vtu, b, pa, 2, ca, 1);
    snprintf(cmd, sizeof cmd,
             "/usr/bin/python3 %s %s --repeat %d --ops "
             "contour3d,contour3d_bare,contour,cutter,planecutter,threshold --iso=%.17g "
             "--plane=%.17g,%.17g,%.17g,%.17g,%.17g,%.17g --threshold=0,%.17g",
             peer_script, vtu, ne > 2000000 ? 1 : 3, R, C[0], C[1], C[2], N[0], N[1], N[2], G);
    double tp = ins_now();
    bu_run_peer(cmd, js, sizeof js);
    tp = ins_now() - tp;
    if (!getenv("BENCH_KEEP_VTU")) remove(vtu);
    if (!js[0]) fprintf(stderr, "bench_volume: the VTK peer gave no answer (%s)\n", cmd);
    double v_c3 = bu_json(js, "vtkContour3DLinearGrid", "seconds"),
           v_c3b = bu_json(js, "vtkContour3DLinearGrid_bare", "seconds"),
           v_cf = bu_json(js, "vtkContourFilter", "seconds"),
           v_cut = bu_json(js, "vtkCutter", "seconds"),
           v_pc = bu_json(js, "vtkPlaneCutter", "seconds"),
           v_thr = bu_json(js, "vtkThreshold+vtkDataSetSurfaceFilter", "seconds");
    char extracts[1024];
    snprintf(extracts, sizeof extracts,
             "  iso: {type: isosurface, field: f, values: [%.17g], fields: [f2], every: 1000000000}\n"
             "  cut: {type: cutplane, point: [%.17g, %.17g, %.17g], normal: [%.17g, %.17g, %.17g], "
             "fields: [f2], every: 1000000000}\n"
             "  thr: {type: threshold, field: g, range: [0, %.17g], every: 1000000000}\n",
             R, C[0], C[1], C[2], N[0], N[1], N[2], G);
    for (int threads = 1; threads <= 2; threads++) {
#ifdef _OPENMP
      omp_set_num_threads(threads);
#else
      if (threads > 1) break;
#endif
      ins_context ctx = make_context(&md, threads, extracts);
      ins_extract *ex_iso = &ctx->extracts[0], *ex_cut = &ctx->extracts[1],
                  *ex_thr = &ctx->extracts[2];
      /* The hex index of the isosurface and cut-plane extracts is built once
       * per mesh, at the commit (outside every timed run below): its cost. */
      if (ctx->hexidx) {
        const ins_hexidx *hx = ctx->hexidx;
        printf("  hex index (built once per mesh at the commit, shared by the isosurface and "
               "cut-plane extracts): %.3f s, %.1f MB = %.1f B/hex (%lld clusters, %d chunks)\n",
               hx->seconds, hx->bytes / 1e6, (double)hx->bytes / (double)(hx->n_hex ? hx->n_hex : 1),
               (long long)hx->nclu, hx->nchunk);
        fprintf(stderr, "{\"operation\":\"hex_index_build(once per mesh)\",\"elements\":%lld,"
                        "\"threads\":%d,\"seconds\":%s,\"bytes\":%lld}\n",
                ne, threads, bu_j(hx->seconds), (long long)hx->bytes);
      }
      /* threshold first: its first run after the commit is a full selection */
      double t0 = ins_now();
      ins_status st = ex_thr->ops->run(ctx, ex_thr);
      double t_thr = ins_now() - t0;
      if (st) die(ctx, st, "threshold");
      double t_thr_again = run_best(ctx, ex_thr, repeat);
      double t_iso = run_best(ctx, ex_iso, repeat);
      double t_cut = run_best(ctx, ex_cut, repeat);
      /* the isosurface kernel alone (no polydata, normals or fields), with the
       * context's hex index as the extract uses it */
      ins_iso it;
      memset(&it, 0, sizeof it);
      it.idx = ctx->hexidx;
      ins_field *ff;
      if ((st = ins_field_resolve(ctx, "f", &ff))) die(ctx, st, "resolve f");
      double t_kern = 1e30;
      for (int r = 0; r < repeat; r++) {
        ins_iso_reset(&it);
        t0 = ins_now();
        ins_err e = {0};
        if (ins_iso_levels(&e, &it, &ctx->mesh, &ff->comp[0], &R, 1, 0, NULL, NULL, NULL,
                           threads)) {
          fprintf(stderr, "kernel: %s\n", e.msg);
          return 1;
        }
        t_kern = fmin(t_kern, ins_now() - t0);
      }
      double ka, kI;
      measure_kernel(&it, md.f2, &ka, &kI);
      ins_iso_free(&it);
      /* More full threshold runs: a fresh context each (the first run of an
       * extract recomputes its selection in full). */
      for (int r = 1; r < repeat; r++) {
        ins_context c2 = make_context(&md, threads, extracts);
        t0 = ins_now();
        if ((st = c2->extracts[2].ops->run(c2, &c2->extracts[2]))) die(c2, st, "threshold");
        t_thr = fmin(t_thr, ins_now() - t0);
        ins_context_destroy(&c2);
      }
      /* The cut with static coordinates: the first run cuts, the later ones
       * keep the geometry and re-interpolate f2 (what a step costs then). */
      char one[512];
      snprintf(one, sizeof one,
               "  cut: {type: cutplane, point: [%.17g, %.17g, %.17g], normal: [%.17g, %.17g, "
               "%.17g], fields: [f2], every: 1000000000}\n",
               C[0], C[1], C[2], N[0], N[1], N[2]);
      ins_context cs = make_context_ext(&md, threads, one, true, 1000000000);
      t0 = ins_now();
      if ((st = cs->extracts[0].ops->run(cs, &cs->extracts[0]))) die(cs, st, "cut");
      double t_cut_first = ins_now() - t0;
      double t_cut_kept = run_best(cs, &cs->extracts[0], repeat);
      ins_context_destroy(&cs);
      /* ins_execute per step with the extract due at every step (files written) */
      snprintf(one, sizeof one,
               "  iso: {type: isosurface, field: f, values: [%.17g], fields: [f2], every: 1}\n", R);
      cs = make_context_ext(&md, threads, one, true, 1);
      double t_exec_iso = execute_best(cs, repeat);
      ins_context_destroy(&cs);
      snprintf(one, sizeof one,
               "  cut: {type: cutplane, point: [%.17g, %.17g, %.17g], normal: [%.17g, %.17g, "
               "%.17g], fields: [f2], every: 1}\n",
               C[0], C[1], C[2], N[0], N[1], N[2]);
      cs = make_context_ext(&md, threads, one, false, 1);
      double t_exec_cut = execute_best(cs, repeat);
      ins_context_destroy(&cs);
      cs = make_context_ext(&md, threads, one, true, 1);
      double t_exec_cut_kept = execute_best(cs, repeat);
      ins_context_destroy(&cs);
      bu_emit("isosurface", ne, threads, t_iso, v_c3, "vtkContour3DLinearGrid(merge,normals,f2)");
      bu_emit("isosurface", ne, threads, t_iso, v_c3b, "vtkContour3DLinearGrid(defaults)");
      bu_emit("isosurface", ne, threads, t_iso, v_cf, "vtkContourFilter");
      bu_emit("isosurface_kernel(ins_iso_levels)", ne, threads, t_kern, v_c3b,
              "vtkContour3DLinearGrid(defaults)");
      bu_emit("cutplane", ne, threads, t_cut, v_cut, "vtkCutter");
      bu_emit("cutplane", ne, threads, t_cut, v_pc, "vtkPlaneCutter");
      bu_emit("cutplane(static coords, first)", ne, threads, t_cut_first, v_cut, "vtkCutter");
      bu_emit("cutplane(static coords, kept, per step)", ne, threads, t_cut_kept, v_cut,
              "vtkCutter");
      bu_emit("ins_execute(isosurface+files)", ne, threads, t_exec_iso, v_c3,
              "vtkContour3DLinearGrid(merge,normals,f2)");
      bu_emit("ins_execute(cutplane+files)", ne, threads, t_exec_cut, v_cut, "vtkCutter");
      bu_emit("ins_execute(cutplane kept+files)", ne, threads, t_exec_cut_kept, v_cut,
              "vtkCutter");
      bu_emit("threshold_surface(full)", ne, threads, t_thr, v_thr,
              "vtkThreshold+vtkDataSetSurfaceFilter");
      bu_emit("threshold_surface(rerun,unchanged)", ne, threads, t_thr_again, v_thr,
              "vtkThreshold+vtkDataSetSurfaceFilter");
      if (threads == 1) {
        double a, I, va, vI;
        int64_t nt;
        measure(&ex_iso->pd, &a, &I, &nt);
        va = bu_json(js, "vtkContour3DLinearGrid", "area");
        vI = bu_json(js, "vtkContour3DLinearGrid", "integral_f2");
        printf("  check isosurface f=%.2f: area %.12f (VTK %.12f, rel %.2e; sphere %.6f), "
               "int f2 dA %.12f (VTK %.12f, rel %.2e; in double from the kernel %.12f, "
               "rel %.2e), %lld triangles (VTK %.0f), %lld points (VTK %.0f)\n",
               R, a, va, rel(a, va), 4 * M_PI * R * R, I, vI, rel(I, vI), kI, rel(kI, vI),
               (long long)nt, bu_json(js, "vtkContour3DLinearGrid", "triangles"),
               (long long)ex_iso->pd.npts, bu_json(js, "vtkContour3DLinearGrid", "points"));
        fprintf(stderr, "{\"operation\":\"check_isosurface\",\"elements\":%lld,\"area\":%s,"
                        "\"peer_area\":%s,\"integral_f2\":%s,\"integral_f2_double\":%s,"
                        "\"peer_integral_f2\":%s,\"triangles\":%lld,\"peer_triangles\":%s}\n",
                ne, bu_j(a), bu_j(va), bu_j(I), bu_j(kI), bu_j(vI), (long long)nt,
                bu_j(bu_json(js, "vtkContour3DLinearGrid", "triangles")));
        measure(&ex_cut->pd, &a, &I, &nt);
        va = bu_json(js, "vtkCutter", "area");
        vI = bu_json(js, "vtkCutter", "integral_f2");
        printf("  check cut plane: area %.12f (vtkCutter %.12f, rel %.2e; vtkPlaneCutter %.12f), "
               "int f2 dA %.12f (VTK %.12f, rel %.2e), %lld triangles (vtkCutter %.0f, "
               "vtkPlaneCutter %.0f)\n",
               a, va, rel(a, va), bu_json(js, "vtkPlaneCutter", "area"), I, vI, rel(I, vI),
               (long long)nt, bu_json(js, "vtkCutter", "triangles"),
               bu_json(js, "vtkPlaneCutter", "triangles"));
        fprintf(stderr, "{\"operation\":\"check_cutplane\",\"elements\":%lld,\"area\":%s,"
                        "\"peer_area\":%s,\"integral_f2\":%s,\"peer_integral_f2\":%s,"
                        "\"triangles\":%lld,\"peer_triangles\":%s}\n",
                ne, bu_j(a), bu_j(va), bu_j(I), bu_j(vI), (long long)nt,
                bu_j(bu_json(js, "vtkCutter", "triangles")));
        measure(&ex_thr->pd, &a, &I, &nt);
        int64_t nsel = 0;
        for (int64_t e = 0; e < b->n_hex; e++) nsel += md.g[e] <= G;
        va = bu_json(js, "vtkThreshold+vtkDataSetSurfaceFilter", "area");
        printf("  check threshold g<=%.2f: %lld elements selected (VTK %.0f), %lld faces "
               "(VTK %.0f), area %.12f (VTK %.12f, rel %.2e)\n",
               G, (long long)nsel, bu_json(js, "vtkThreshold+vtkDataSetSurfaceFilter", "selected"),
               (long long)ex_thr->pd.npolys,
               bu_json(js, "vtkThreshold+vtkDataSetSurfaceFilter", "polys"), a, va, rel(a, va));
        fprintf(stderr, "{\"operation\":\"check_threshold\",\"elements\":%lld,\"faces\":%lld,"
                        "\"peer_faces\":%s,\"area\":%s,\"peer_area\":%s}\n",
                ne, (long long)ex_thr->pd.npolys,
                bu_j(bu_json(js, "vtkThreshold+vtkDataSetSurfaceFilter", "polys")), bu_j(a), bu_j(va));
        printf("  VTK: %s (the peer ran %.1f s including reading the .vtu)\n", js, tp);
      }
      ins_context_destroy(&ctx);
    }
    free(md.f);
    free(md.f2);
    free(md.g);
    tu_box_free(&md.b);
  }
  printf("peak RSS of the run: %.0f MB\n", bu_peak_rss_mb());
  MPI_Finalize();
  return 0;
}
