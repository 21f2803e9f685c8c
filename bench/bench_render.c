/* Benchmark of the picture path (issue 4): frame time at 1920x1080 of
 *   (a) the external surface of an N^3 hex box (default 100^3 = 10^6 hexes),
 *   (b) an isosurface (a gyroid, g = 0, several 10^5 triangles) of the same mesh,
 * both coloured by the nodal field f2 = x + 2y^2 + sin(3z) (viridis, range
 * [0, 4]), one white headlight, colour bar and annotation, the camera orbiting
 * about z by ORBIT degrees per frame.  Run under mpirun at 1 or 2 ranks: each
 * rank owns a slab of the box along x (with global node and element ids).
 *
 * "frame" is the sum of the phases' maxima over the ranks (prepare, render,
 * composite) and rank 0's overlay and recording; "frame_rank" the slowest
 * rank's own prepare + render + composite (waits for the other ranks fall in
 * its prepare and composite) plus the same overlay and recording.
 *
 * The library runs its normal path: ins_execute() per step, one scene per
 * picture, every step a frame; the scene's own timers give the split into
 * prepare (colours, bounds, camera), render (OSMesa and readback; split into
 * upload: comparing with the kept buffers, gathering and uploading, draw: GL
 * work up to glFinish, read: the depth read back; render_cpu: the CPU seconds
 * of the process during the render, all threads), composite
 * (binary swap over MPI), and on rank 0 overlay (colour bar, text, depth
 * conversion), encode (libx264) and write (MP4 muxing and file writes).  The
 * first frame (step 0: shader compilation, font and encoder set-up) is a
 * warm-up and not counted, as pvbatch's start-up and file reading are not.
 *
 * Step 0 also writes the two extracts as .pvtp/.vtp into OUT (skin/, iso/);
 * bench/render_peer.py renders those files with ParaView's pvbatch with the
 * same camera, size, colour map and light (bench/render_bench.py runs both).
 *
 * Usage: bench_render OUT [N] [FRAMES] [RECORDER]
 *   RECORDER: video (default; MP4, libx264 superfast), null, png (frames
 *   under OUT/frames_<scene>/).  Prints one JSON line per picture on stdout
 *   (rank 0) with the per-frame seconds, the camera and the triangle count. */
#include "context.h"
#include "render.h"
#include <math.h>
#include <time.h>
#include <stdio.h>
#include <stdlib.h>

#define ORBIT 3.0 /* degrees per frame */

static void die(ins_context ctx, ins_status st, const char *what) {
  fprintf(stderr, "bench_render: %s: %s: %s\n", what, ins_status_string(st),
          ctx ? ins_last_error(ctx) : "");
  MPI_Abort(MPI_COMM_WORLD, 1);
}

static double gyroid(double x, double y, double z) {
  const double k = 2 * M_PI * 2.5; /* 2.5 periods across the box */
  return sin(k * x) * cos(k * y) + sin(k * y) * cos(k * z) + sin(k * z) * cos(k * x);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  int rank, size;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  if (argc < 2) {
    if (rank == 0) fprintf(stderr, "usage: bench_render OUT [N] [FRAMES] [video|null|png]\n");
    MPI_Finalize();
    return 2;
  }
  const char *out = argv[1];
  int n = argc > 2 ? atoi(argv[2]) : 100;
  int frames = argc > 3 ? atoi(argv[3]) : 10;
  const char *recorder = argc > 4 ? argv[4] : "video";
  if (n < 2 || frames < 1) {
    if (rank == 0) fprintf(stderr, "bench_render: bad N or FRAMES\n");
    MPI_Finalize();
    return 2;
  }
  /* this rank's slab of hex columns i0 <= i < i1 */
  int i0 = (int)((int64_t)n * rank / size), i1 = (int)((int64_t)n * (rank + 1) / size);
  int lx = i1 - i0;
  int64_t nn = (int64_t)(lx + 1) * (n + 1) * (n + 1), ne = (int64_t)lx * n * n;
  double *xyz = malloc((size_t)(3 * nn + 3) * sizeof(double));
  double *g = malloc((size_t)(nn + 1) * sizeof(double)), *f2 = malloc((size_t)(nn + 1) * sizeof(double));
  int64_t *gid = malloc((size_t)(nn + 1) * sizeof(int64_t));
  int64_t *conn = malloc((size_t)(8 * ne + 8) * sizeof(int64_t));
  int64_t *egid = malloc((size_t)(ne + 1) * sizeof(int64_t));
  if (!xyz || !g || !f2 || !gid || !conn || !egid) die(NULL, INS_ERR_NOMEM, "allocating the mesh");
  double h = 1.0 / n;
#define LNODE(i, j, k) (((int64_t)(k) * (n + 1) + (j)) * (lx + 1) + ((i) - i0))
  for (int k = 0; k <= n; k++)
    for (int j = 0; j <= n; j++)
      for (int i = i0; i <= i1; i++) {
        int64_t p = LNODE(i, j, k);
        double x = i * h, y = j * h, z = k * h;
        xyz[3 * p] = x, xyz[3 * p + 1] = y, xyz[3 * p + 2] = z;
        g[p] = gyroid(x, y, z);
        f2[p] = x + 2 * y * y + sin(3 * z);
        gid[p] = ((int64_t)k * (n + 1) + j) * (n + 1) + i;
      }
  int64_t q = 0;
  for (int k = 0; k < n; k++)
    for (int j = 0; j < n; j++)
      for (int i = i0; i < i1; i++, q++) {
        int64_t *c = conn + 8 * q;
        c[0] = LNODE(i, j, k), c[1] = LNODE(i + 1, j, k);
        c[2] = LNODE(i + 1, j + 1, k), c[3] = LNODE(i, j + 1, k);
        c[4] = LNODE(i, j, k + 1), c[5] = LNODE(i + 1, j, k + 1);
        c[6] = LNODE(i + 1, j + 1, k + 1), c[7] = LNODE(i, j + 1, k + 1);
        egid[q] = ((int64_t)k * n + j) * n + i + 1;
      }
#undef LNODE
  /* the camera: looking at the box centre from direction dir, fitting the
   * bounding sphere in the 30 degree vertical view angle */
  const double at[3] = {0.5, 0.5, 0.5}, up[3] = {0, 0, 1}, va = 30;
  double dir[3] = {1, -1.6, 0.9}, dl = sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  double dist = 0.5 * sqrt(3.0) / sin(va * M_PI / 360.0) * 0.92, eye[3];
  for (int d = 0; d < 3; d++) eye[d] = at[d] + dir[d] / dl * dist;
  const int W = 1920, H = 1080;
  const float bg[3] = {0.1f, 0.11f, 0.13f};
  char rec[512];
  const char *pics[2] = {"surface", "isosurface"}, *exs[2] = {"skin", "iso"};
  char cfg[8192];
  int len = snprintf(cfg, sizeof cfg,
                     "output: {dir: %s, every: 1000000000}\n"
                     "extracts:\n"
                     "  skin: {type: surface, fields: [f2]}\n"
                     "  iso: {type: isosurface, field: g, values: [0], fields: [f2]}\n"
                     "scenes:\n",
                     out);
  for (int s = 0; s < 2; s++) {
    if (strcmp(recorder, "video") == 0)
      snprintf(rec, sizeof rec, "[{type: video, path: %s.mp4, fps: 30}]", pics[s]);
    else if (strcmp(recorder, "png") == 0)
      snprintf(rec, sizeof rec, "[{type: png, path: 'frames_%s/frame_%%04d.png'}]", pics[s]);
    else
      snprintf(rec, sizeof rec, "[{type: null}]");
    len += snprintf(cfg + len, sizeof cfg - (size_t)len,
                    "  %s:\n"
                    "    extracts: [%s]\n"
                    "    every: 1\n"
                    "    representation: solid\n"
                    "    color_by: {field: f2, range: [0, 4], colormap: viridis}\n"
                    "    camera: {position: [%.9g, %.9g, %.9g], look_at: [%g, %g, %g], up: [%g, %g, "
                    "%g], view_angle: %g, orbit: %g}\n"
                    "    lights: [{headlight: true, color: [1, 1, 1]}]\n"
                    "    image: {width: %d, height: %d, background: [%g, %g, %g]}\n"
                    "    recorders: %s\n",
                    pics[s], exs[s], eye[0], eye[1], eye[2], at[0], at[1], at[2], up[0], up[1],
                    up[2], va, ORBIT, W, H, bg[0], bg[1], bg[2], rec);
  }
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx = NULL;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st) die(ctx, st, "create");
  int blk;
  if ((st = ins_mesh_set_coords(ctx, nn, INS_FLOAT64, xyz)) ||
      (st = ins_mesh_set_coords_static(ctx, 1)) ||
      (st = ins_mesh_set_global_node_ids(ctx, INS_INT64, gid)) ||
      (st = ins_mesh_add_block(ctx, 1, INS_HEX8, ne, INS_INT64, conn, 0, &blk)) ||
      (st = ins_block_set_global_elem_ids(ctx, blk, INS_INT64, egid)) ||
      (st = ins_field_nodal(ctx, "g", INS_SCALAR, INS_FLOAT64, g)) ||
      (st = ins_field_nodal(ctx, "f2", INS_SCALAR, INS_FLOAT64, f2)))
    die(ctx, st, "mesh");
  /* warm-up frame (step 0: writes the extracts, compiles the shaders) */
  double t0 = MPI_Wtime();
  if ((st = ins_execute(ctx, 0, 0.0))) die(ctx, st, "execute step 0");
  double warm = MPI_Wtime() - t0;
  ins_scene_times a[2], b[2];
  for (int s = 0; s < 2; s++) ins_scenes_times(ctx, s, &a[s]);
  /* triangles per picture, summed over the ranks */
  double tri[2] = {0, 0};
  for (int s = 0; s < 2; s++) {
    for (int e = 0; e < ctx->n_extracts; e++) {
      const ins_extract *ex = &ctx->extracts[e];
      if (strcmp(ex->name, exs[s]) != 0) continue;
      for (int64_t p = 0; p < ex->pd.npolys; p++)
        tri[s] += (double)(ex->pd.poly_off[p + 1] - ex->pd.poly_off[p] - 2);
    }
  }
  MPI_Allreduce(MPI_IN_PLACE, tri, 2, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD);
  struct timespec c0, c1;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
  double wall0 = MPI_Wtime();
  for (int f = 1; f <= frames; f++)
    if ((st = ins_execute(ctx, f, 0.01 * f))) die(ctx, st, "execute");
  double wall = MPI_Wtime() - wall0;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
  /* CPU seconds of this rank's process per step (both pictures, every thread):
   * what a loaded machine inflates least */
  double step_cpu = ((double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec)) /
                    frames;
  for (int s = 0; s < 2; s++) ins_scenes_times(ctx, s, &b[s]);
  if ((st = ins_context_destroy(&ctx))) die(ctx, st, "destroy (closing the recorders)");
  /* rank 0's recorder figures; render and composite: the slowest rank */
  for (int s = 0; s < 2; s++) {
    double nf = (double)(b[s].frames - a[s].frames);
    double v[10] = {(b[s].prepare - a[s].prepare) / nf, (b[s].render - a[s].render) / nf,
                   (b[s].composite - a[s].composite) / nf, (b[s].record - a[s].record) / nf,
                   (b[s].render_upload - a[s].render_upload) / nf,
                   (b[s].render_draw - a[s].render_draw) / nf,
                   (b[s].render_read - a[s].render_read) / nf,
                   (b[s].render_cpu - a[s].render_cpu) / nf,
                   (b[s].composite_cpu - a[s].composite_cpu) / nf, step_cpu};
    double vmax[10];
    MPI_Reduce(v, vmax, 10, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    /* a rank's own prepare + render + composite: its wall time up to the
     * finished composite (a rank waiting for a slower one waits inside its
     * prepare or composite); the slowest rank's, unlike the sum of the
     * phases' maxima, counts no wait twice */
    double own = v[0] + v[1] + v[2], own_max;
    MPI_Reduce(&own, &own_max, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    /* every rank's own phases, to see which waits for which */
    double *all = rank == 0 ? malloc((size_t)size * 10 * sizeof(double)) : NULL;
    MPI_Gather(v, 10, MPI_DOUBLE, all, 10, MPI_DOUBLE, 0, MPI_COMM_WORLD);
    if (rank != 0) continue;
    char per[4096];
    int pl = 0;
    for (int r = 0; r < size && all && pl < (int)sizeof per - 200; r++)
      pl += snprintf(per + pl, sizeof per - (size_t)pl,
                     "%s{\"prepare\": %.6f, \"render\": %.6f, \"render_upload\": %.6f, "
                     "\"render_draw\": %.6f, \"render_read\": %.6f, \"render_cpu\": %.6f, "
                     "\"composite\": %.6f, \"composite_cpu\": %.6f, \"step_cpu\": %.6f}",
                     r ? ", " : "", all[10 * r], all[10 * r + 1], all[10 * r + 4],
                     all[10 * r + 5], all[10 * r + 6], all[10 * r + 7], all[10 * r + 2],
                     all[10 * r + 8], all[10 * r + 9]);
    if (!all) snprintf(per, sizeof per, "%s", "");
    free(all);
    double rec_s = (b[s].rec_seconds - a[s].rec_seconds) / nf;
    double write = (b[s].rec_write - a[s].rec_write) / nf;
    double bgnd = (b[s].rec_background - a[s].rec_background) / nf;
    double overlay = v[3] - rec_s; /* rank 0 only */
    double frame = vmax[0] + vmax[1] + vmax[2] + v[3];
    double frame_rank = own_max + v[3];
    printf("{\"picture\": \"%s\", \"ranks\": %d, \"n\": %d, \"hexes\": %lld, \"triangles\": %.0f, "
           "\"width\": %d, \"height\": %d, \"frames\": %.0f, \"recorder\": \"%s\", "
           "\"prepare\": %.6f, \"render\": %.6f, \"render_upload\": %.6f, \"render_draw\": %.6f, "
           "\"render_read\": %.6f, \"render_cpu\": %.6f, \"composite\": %.6f, \"composite_cpu\": %.6f, "
           "\"step_cpu\": %.6f, \"overlay\": %.6f, "
           "\"record\": %.6f, \"encoder_thread\": %.6f, \"write\": %.6f, \"frame\": %.6f, \"frame_rank\": %.6f, \"bytes_per_frame\": %.0f, "
           "\"warmup_step\": %.4f, \"wall_per_step\": %.4f, "
           "\"camera\": {\"eye\": [%.9g, %.9g, %.9g], \"at\": [%g, %g, %g], \"up\": [%g, %g, %g], "
           "\"view_angle\": %g, \"orbit\": %g}, \"background\": [%g, %g, %g], "
           "\"range\": [0, 4], \"extract\": \"%s\", \"per_rank\": [%s]}\n",
           pics[s], size, n, (long long)n * n * n, tri[s], W, H, nf, recorder, vmax[0], vmax[1],
           vmax[4], vmax[5], vmax[6], vmax[7], vmax[2], vmax[8], vmax[9], overlay, rec_s, bgnd, write, frame, frame_rank,
           (double)(b[s].rec_bytes - a[s].rec_bytes) / nf, warm, wall / frames, eye[0], eye[1],
           eye[2], at[0], at[1], at[2], up[0], up[1], up[2], va, ORBIT, bg[0], bg[1], bg[2],
           exs[s], per);
  }
  free(xyz), free(g), free(f2), free(gid), free(conn), free(egid);
  MPI_Finalize();
  return 0;
}
