/* Benchmark of the foundation: SEVA build + external surface extraction,
 * incremental element failure vs a full rebuild, and memory per hex, on a
 * randomly permuted hex box, side by side with VTK 9.1's surface filters on
 * the same mesh (exported once as .vtu and timed by bench/vtk_peer.py).
 * Prints a table and one JSON object per line and measurement. */
#include "alloc.h"
#include "clock.h"
#include "context.h"
#include "testutil.h"
#include <math.h>
#include <stdlib.h>
#include <sys/resource.h>

static void die(ins_context ctx, ins_status st, const char *what) {
  fprintf(stderr, "bench_seva: %s: %s: %s\n", what, ins_status_string(st), ins_last_error(ctx));
  exit(1);
}

static void write_vtu(const char *path, const tu_box *b) {
  FILE *f = fopen(path, "wb");
  if (!f) { perror(path); exit(1); }
  uint64_t np = (uint64_t)b->n_nodes, nc = (uint64_t)b->n_hex;
  uint64_t s_pts = np * 24, s_conn = nc * 64, s_off = nc * 8, s_typ = nc;
  fprintf(f, "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" "
             "byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n"
             "<Piece NumberOfPoints=\"%llu\" NumberOfCells=\"%llu\">\n"
             "<Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/></Points>\n"
             "<Cells><DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" offset=\"%llu\"/>\n"
             "<DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=\"%llu\"/>\n"
             "<DataArray type=\"UInt8\" Name=\"types\" format=\"appended\" offset=\"%llu\"/></Cells>\n"
             "</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_",
          (unsigned long long)np, (unsigned long long)nc, (unsigned long long)(8 + s_pts),
          (unsigned long long)(16 + s_pts + s_conn), (unsigned long long)(24 + s_pts + s_conn + s_off));
  fwrite(&s_pts, 8, 1, f);
  fwrite(b->xyz, 8, np * 3, f);
  fwrite(&s_conn, 8, 1, f);
  fwrite(b->conn, 8, nc * 8, f);
  fwrite(&s_off, 8, 1, f);
  for (uint64_t i = 1; i <= nc; i++) { int64_t o = (int64_t)(8 * i); fwrite(&o, 8, 1, f); }
  fwrite(&s_typ, 8, 1, f);
  for (uint64_t i = 0; i < nc; i++) fputc(12, f);
  fprintf(f, "\n</AppendedData>\n</VTKFile>\n");
  fclose(f);
}

/* Pull "key": {"seconds": X ...} out of the peer's JSON line. */
static double json_seconds(const char *js, const char *key) {
  const char *p = strstr(js, key);
  if (!p) return NAN;
  p = strstr(p, "\"seconds\":");
  return p ? atof(p + 10) : NAN;
}

static double peak_rss_mb(void) {
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;
}

static void emit(const char *op, int64_t n, int threads, double s, double peer, const char *peer_name) {
  printf("%-34s %10lld %3d %12.6f %12.6f %9.1f  %s\n", op, (long long)n, threads, s, peer,
         isfinite(peer) ? peer / s : NAN, peer_name);
  fprintf(stderr, "{\"operation\":\"%s\",\"elements\":%lld,\"threads\":%d,\"seconds\":%.6g,"
                  "\"peer\":\"%s\",\"peer_seconds\":%.6g,\"ratio\":%.4g}\n",
          op, (long long)n, threads, s, peer_name, isfinite(peer) ? peer : -1,
          isfinite(peer) ? peer / s : -1);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  const char *sizes = argc > 1 ? argv[1] : "100000,1000000,10000000";
  const char *peer_script = argc > 2 ? argv[2] : "bench/vtk_peer.py";
  int maxthreads = 2;
  printf("%-34s %10s %3s %12s %12s %9s  %s\n", "operation", "elements", "thr", "seconds",
         "peer_sec", "ratio", "peer");
  char list[256];
  snprintf(list, sizeof list, "%s", sizes);
  for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
    long target = atol(tok);
    int n = (int)lround(cbrt((double)target));
    tu_box b;
    tu_box_make(&b, n, n, n, 1.0, 1.0, 1.0, 12345u);
    int64_t ne = b.n_hex;
    /* The peer: VTK on the same mesh. */
    char vtu[256], cmd[768], js[4096] = "";
    snprintf(vtu, sizeof vtu, "/tmp/insitu_bench_%lld.vtu", (long long)ne);
    write_vtu(vtu, &b);
    snprintf(cmd, sizeof cmd, "/usr/bin/python3 %s %s --repeat %d", peer_script, vtu, ne > 2000000 ? 1 : 3);
    FILE *pp = popen(cmd, "r");
    if (pp) {
      if (!fgets(js, sizeof js, pp)) js[0] = 0;
      pclose(pp);
    }
    remove(vtu);
    double vtk_surf = json_seconds(js, "vtkDataSetSurfaceFilter"),
           vtk_geom = json_seconds(js, "vtkGeometryFilter");
    double vtk_best = fmin(vtk_surf, vtk_geom);
    uint8_t *act = malloc((size_t)ne);
    for (int threads = 1; threads <= maxthreads; threads++) {
#ifndef _OPENMP
      if (threads > 1) break;
#endif
      memset(act, 1, (size_t)ne);
      ins_options o = {0};
      o.threads = threads;
      o.config_text = "output: {dir: /tmp/insitu_bench_out, every: 1000000000}\n"
                      "extracts: {skin: {type: surface, every: 1000000000}}\n";
      ins_context ctx;
      ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
      if (st) die(ctx, st, "create");
      int blk;
      int64_t live0 = ins__alloc_live_bytes();
      if ((st = ins_mesh_set_coords(ctx, b.n_nodes, INS_FLOAT64, b.xyz)) ||
          (st = ins_mesh_add_block(ctx, 1, INS_HEX8, ne, INS_INT64, b.conn, 0, &blk)) ||
          (st = ins_block_set_activity(ctx, blk, INS_UINT8, act)))
        die(ctx, st, "mesh");
      double t0 = ins_now();
      if ((st = ins_execute(ctx, 1, 0.0))) die(ctx, st, "commit");
      double t_commit = ins_now() - t0;
      int64_t persistent = ins__alloc_live_bytes() - live0;
      ins_polydata pd = {0};
      double t_ext = 1e30;
      for (int r = 0; r < 3; r++) {
        t0 = ins_now();
        if ((st = ins_surface_build(ctx, &ctx->extracts[0], &ctx->st, NULL, &pd, 30.0)))
          die(ctx, st, "surface");
        t_ext = fmin(t_ext, ins_now() - t0);
      }
      int64_t polys = pd.npolys;
      double area = ins_pd_area(&pd);
      /* Full rebuild of the face structures (what a tool without SEVA's
       * incremental update redoes when elements fail). */
      double t_full = 1e30;
      for (int r = 0; r < (ne > 2000000 ? 1 : 3); r++) {
        ins_seva s2 = {0};
        ins_seva_state st2 = {0};
        t0 = ins_now();
        ins_err e = {0};
        if (ins_seva_build(&e, &ctx->mesh, &s2) || ins_seva_state_init(&e, &s2, &st2)) {
          fprintf(stderr, "rebuild: %s\n", e.msg);
          return 1;
        }
        memcpy(st2.act, ctx->st.act, (size_t)ne);
        ins_seva_state_full(&s2, &st2);
        t_full = fmin(t_full, ins_now() - t0);
        ins_seva_state_free(&st2);
        ins_seva_free(&s2);
      }
      emit("mesh_commit(validate+seva)", ne, threads, t_commit, NAN, "-");
      emit("seva_build", ne, threads, t_full, NAN, "-");
      emit("surface_extract", ne, threads, t_ext, NAN, "-");
      emit("seva_build+surface", ne, threads, t_full + t_ext, vtk_best,
           vtk_surf <= vtk_geom ? "vtkDataSetSurfaceFilter" : "vtkGeometryFilter");
      emit("commit+surface", ne, threads, t_commit + t_ext, vtk_best,
           vtk_surf <= vtk_geom ? "vtkDataSetSurfaceFilter" : "vtkGeometryFilter");
      double fr[2] = {0.01, 0.0001};
      uint64_t rs = 99;
      for (int k = 0; k < 2; k++) {
        int64_t nf = (int64_t)(fr[k] * ne);
        if (nf < 1) nf = 1;
        double t_inc = 1e30;
        for (int r = 0; r < 3; r++) {
          for (int64_t i = 0; i < nf; i++) act[tu_rand(&rs) % (uint64_t)ne] ^= 1;
          double s0 = ctx->stats.seconds_activity;
          if ((st = ins_execute(ctx, 2 + r + 3 * k, 0.0))) die(ctx, st, "incremental");
          t_inc = fmin(t_inc, ctx->stats.seconds_activity - s0);
        }
        char op[64];
        snprintf(op, sizeof op, "incremental_%g%%_vs_full_rebuild", fr[k] * 100);
        emit(op, ne, threads, t_inc, t_full, "seva_build");
      }
      if (threads == 1) {
        printf("  %lld hexes: %lld external faces (expected %lld), area %.9f (expected 6), "
               "persistent library memory %.2f bytes/hex (SEVA topology+state %.2f), peak RSS %.0f MB\n",
               (long long)ne, (long long)polys, 6LL * n * n, area, (double)persistent / ne,
               (double)(6 * 4 + 1 + 1) + (double)ctx->seva.n_cover * 8 / ne, peak_rss_mb());
        fprintf(stderr, "{\"operation\":\"memory_per_hex\",\"elements\":%lld,\"bytes\":%.3f}\n",
                (long long)ne, (double)persistent / ne);
        if (js[0]) printf("  VTK: %s", js);
      }
      ins_pd_free(&pd);
      ins_context_destroy(&ctx);
    }
    free(act);
    tu_box_free(&b);
  }
  printf("peak RSS of the whole run: %.0f MB\n", peak_rss_mb());
  MPI_Finalize();
  return 0;
}
