/* checksum_recorder.c -- a recorder of the solver's own, through the public
 * recorder interface (ins_recorder_register in insitu.h).
 *
 * The "solver" is a box of NX x NY x NZ hexes on [0,1]^3 split over the MPI
 * ranks in slabs along z, with a pressure field p = x + t; a scene colours its
 * surface by p and names the recorder type `checksum`, which this program
 * registers.  Rank 0 receives every composited frame (RGBA, depth, time) and
 * writes one line per frame to the recorder's path:
 *
 *   frame INDEX step STEP time TIME key 0|1 size WxH fnv1a64 HEX drawn N
 *
 * where HEX is the 64-bit FNV-1a hash of the RGBA bytes and N the number of
 * pixels with a finite depth (covered by the body).  A solver would send the
 * frame to its own system in the same place.
 *
 * usage: checksum_recorder [NX NY NZ STEPS OUTDIR]   (t = step * 0.01)
 */
#include "insitu.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct sink {
  FILE *f;
  long frames;
} sink;

static int ck_open(void *user, const ins_recorder_info *info, void **state, char *msg,
                   size_t len) {
  (void)user;
  sink *s = calloc(1, sizeof *s);
  if (!s) {
    snprintf(msg, len, "out of memory");
    return 1;
  }
  *state = s;
  s->f = fopen(info->path, "w");
  if (!s->f) {
    snprintf(msg, len, "cannot write %s", info->path);
    return 1;
  }
  fprintf(s->f, "# scene %s, %dx%d\n", info->scene, info->width, info->height);
  return 0;
}

static int ck_frame(void *user, void *state, const ins_frame *fr, char *msg, size_t len) {
  (void)user;
  sink *s = state;
  uint64_t h = 1469598103934665603ull; /* FNV-1a, 64 bits */
  size_t n = (size_t)fr->width * fr->height;
  for (size_t i = 0; i < 4 * n; i++) h = (h ^ fr->rgba[i]) * 1099511628211ull;
  long drawn = 0;
  for (size_t i = 0; fr->depth && i < n; i++) drawn += isfinite(fr->depth[i]) ? 1 : 0;
  if (fprintf(s->f, "frame %lld step %lld time %.6g key %d size %dx%d fnv1a64 %016llx drawn %ld\n",
              (long long)fr->index, (long long)fr->step, fr->time, fr->key, fr->width, fr->height,
              (unsigned long long)h, drawn) < 0) {
    snprintf(msg, len, "write failed");
    return 1;
  }
  s->frames++;
  return 0;
}

static int ck_close(void *user, void *state, char *msg, size_t len) {
  (void)user;
  sink *s = state;
  int rc = 0;
  if (s && s->f && fclose(s->f) != 0) {
    snprintf(msg, len, "close failed");
    rc = 1;
  }
  free(s);
  return rc;
}

static const char *config =
    "extracts:\n"
    "  skin: {type: surface, fields: [p], every: 1000000}\n"
    "scenes:\n"
    "  box:\n"
    "    extracts: [skin]\n"
    "    color_by: {field: p, range: [0, 1.2]}\n"
    "    image: {width: 160, height: 120}\n"
    "    every: 5\n"
    "    inbetween: 1\n"
    "    recorder: {type: checksum, path: frames.txt}\n";

static int check(ins_context ctx, ins_status st, const char *what) {
  if (st == INS_OK) return 0;
  fprintf(stderr, "checksum_recorder: %s: %s: %s\n", what, ins_status_string(st),
          ctx ? ins_last_error(ctx) : "");
  return 1;
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  int rank, size;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  int nx = argc > 3 ? atoi(argv[1]) : 4, ny = argc > 3 ? atoi(argv[2]) : 4,
      nz = argc > 3 ? atoi(argv[3]) : 4 * size;
  int steps = argc > 4 ? atoi(argv[4]) : 11;
  const char *out = argc > 5 ? argv[5] : "checksum_out";
  if (nx < 1 || ny < 1 || nz < size || steps < 1) {
    if (rank == 0) fprintf(stderr, "usage: checksum_recorder [NX NY NZ STEPS OUTDIR]\n");
    MPI_Finalize();
    return 2;
  }
  /* this rank's slab of element layers k0..k1-1 and node layers k0..k1 */
  int k0 = nz * rank / size, k1 = nz * (rank + 1) / size, nl = k1 - k0 + 1;
  int64_t nn = (int64_t)(nx + 1) * (ny + 1) * nl, ne = (int64_t)nx * ny * (k1 - k0);
  double *xyz = malloc((size_t)(3 * nn) * sizeof *xyz), *p = malloc((size_t)nn * sizeof *p);
  int64_t *gid = malloc((size_t)nn * sizeof *gid), *conn = malloc((size_t)(8 * ne + 8) * sizeof *conn);
  int64_t *egid = malloc((size_t)(ne + 1) * sizeof *egid);
  if (!xyz || !p || !gid || !conn || !egid) return 1;
  for (int k = 0; k < nl; k++)
    for (int j = 0; j <= ny; j++)
      for (int i = 0; i <= nx; i++) {
        int64_t l = ((int64_t)k * (ny + 1) + j) * (nx + 1) + i;
        xyz[3 * l] = (double)i / nx, xyz[3 * l + 1] = (double)j / ny;
        xyz[3 * l + 2] = (double)(k + k0) / nz;
        gid[l] = (((int64_t)(k + k0) * (ny + 1) + j) * (nx + 1) + i) + 1;
      }
  int64_t e = 0;
  for (int k = 0; k < k1 - k0; k++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++, e++) {
        int64_t n0 = ((int64_t)k * (ny + 1) + j) * (nx + 1) + i, sj = nx + 1,
                sk = (int64_t)(nx + 1) * (ny + 1);
        int64_t c[8] = {n0, n0 + 1, n0 + 1 + sj, n0 + sj, n0 + sk, n0 + 1 + sk, n0 + 1 + sj + sk,
                        n0 + sj + sk};
        memcpy(conn + 8 * e, c, sizeof c);
        egid[e] = (((int64_t)(k + k0) * ny + j) * nx + i) + 1;
      }
  ins_options o = {0};
  o.config_text = config;
  o.output_dir = out;
  o.verbose = 1;
  ins_context ctx = NULL;
  int blk, bad = 0;
  bad |= check(ctx, ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), "create");
  ins_recorder_ops ops = {.open = ck_open, .frame = ck_frame, .close = ck_close, .wants_depth = 1};
  if (!bad) bad |= check(ctx, ins_recorder_register(ctx, "checksum", &ops, NULL), "register");
  if (!bad) bad |= check(ctx, ins_mesh_set_coords(ctx, nn, INS_FLOAT64, xyz), "coords");
  if (!bad) bad |= check(ctx, ins_mesh_set_global_node_ids(ctx, INS_INT64, gid), "node ids");
  if (!bad)
    bad |= check(ctx, ins_mesh_add_block(ctx, 1, INS_HEX8, ne, INS_INT64, conn, 0, &blk), "block");
  if (!bad) bad |= check(ctx, ins_block_set_global_elem_ids(ctx, blk, INS_INT64, egid), "elem ids");
  if (!bad) bad |= check(ctx, ins_field_nodal(ctx, "p", INS_SCALAR, INS_FLOAT64, p), "field");
  for (int s = 0; s < steps && !bad; s++) {
    double t = 0.01 * s;
    for (int64_t l = 0; l < nn; l++) p[l] = xyz[3 * l] + 10 * t;
    bad |= check(ctx, ins_execute(ctx, s, t), "execute");
  }
  bad |= check(ctx, ins_context_destroy(&ctx), "destroy");
  free(xyz), free(p), free(gid), free(conn), free(egid);
  MPI_Finalize();
  return bad;
}
