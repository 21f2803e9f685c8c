/* bench/bench_writer.c -- how fast the extract writer puts a piece on disk.
 *
 * Builds one polydata shaped like the 30% isosurface of bench/real_mesh at
 * 10^6 hexes (T triangles on T/2 points: Float64 points, Float32 normals, a
 * Float32 point field, Int64 connectivity and offsets) and writes it as a .vtp
 * through the library's writer (output/vtp.c: binary appended, the arrays
 * written in place, a temporary file renamed into place) into BENCH_OUT_DIR
 * (default /dev/shm, a tmpfs), best of R:
 *
 *   raw, fsync          output.compress: false, output.fsync: true (the defaults' durability)
 *   raw, no fsync       output.compress: false, output.fsync: false
 *   compressed, fsync   output.compress: true (libdeflate level 1 when built with it)
 *   floor               one write() of the same number of bytes from one buffer, then fsync
 *                       (what the file system itself takes)
 *
 * GB/s = file bytes / seconds (for the compressed piece also the bytes of the
 * arrays it encodes / seconds).  Usage: bench_writer [T] [R]  (default 600000 5);
 * BENCH_THREADS (default 2): the library's threads (output.threads), which
 * compress the blocks of a piece side by side.
 * One JSON object per case on stderr. */
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "clock.h"
#include "polydata.h"
#include "pool.h"
#include "status.h"
#include "vtp_priv.h"

static double best_of(int reps, double (*fn)(void *), void *arg) {
  double best = 1e30;
  for (int r = 0; r < reps; r++) {
    double t = fn(arg);
    if (t < best) best = t;
  }
  return best;
}

typedef struct wcase {
  const ins_polydata *pd;
  const char *path;
  bool sync, compress;
  int64_t bytes;
} wcase;

static double run_vtp(void *arg) {
  wcase *c = arg;
  ins_err e = {0};
  c->bytes = 0; /* the writer adds to it */
  double t0 = ins_now();
  ins_status st = ins_vtp_write_decl(&e, c->path, c->pd, c->sync, NULL, c->compress, &c->bytes, NULL);
  double t = ins_now() - t0;
  if (st != INS_OK) {
    fprintf(stderr, "bench_writer: %s: %s\n", c->path, e.msg);
    exit(1);
  }
  return t;
}

typedef struct fcase {
  const char *path;
  const void *buf;
  size_t n;
} fcase;

static double run_floor(void *arg) {
  fcase *c = arg;
  double t0 = ins_now();
  int fd = open(c->path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) {
    perror(c->path);
    exit(1);
  }
  size_t done = 0;
  while (done < c->n) {
    ssize_t w = write(fd, (const char *)c->buf + done, c->n - done);
    if (w <= 0) {
      perror("write");
      exit(1);
    }
    done += (size_t)w;
  }
  fsync(fd);
  close(fd);
  return ins_now() - t0;
}

int main(int argc, char **argv) {
  int64_t nt = argc > 1 ? atoll(argv[1]) : 600000;
  int reps = argc > 2 ? atoi(argv[2]) : 5;
  const char *dir = getenv("BENCH_OUT_DIR") ? getenv("BENCH_OUT_DIR") : "/dev/shm";
  int64_t np = nt / 2 + 2;
  int threads = getenv("BENCH_THREADS") ? atoi(getenv("BENCH_THREADS")) : 2;
  ins_threads_set(threads);
  ins_pool_hold(); /* as a context does */
  ins_err e = {0};
  ins_polydata pd = {0};
  /* points on a wavy sheet, triangles of a strip pattern: values of no consequence to the
   * writer except that they are not runs of one byte (the compressed case) */
  if (ins_pd_reserve_points(&e, &pd, np) != INS_OK) return 1;
  for (int64_t i = 0; i < np; i++) {
    double p[3] = {(double)(i % 1000) * 1e-3, (double)(i / 1000) * 1e-3,
                   0.01 * (double)((i * 2654435761u) % 1000) * 1e-3};
    int64_t id;
    if (ins_pd_add_point(&e, &pd, p, &id) != INS_OK) return 1;
  }
  for (int64_t t = 0; t < nt; t++) {
    int64_t a = (t / 2) % (np - 2), v[3] = {a, a + 1, a + 2};
    if (ins_pd_add_poly(&e, &pd, v, 3) != INS_OK) return 1;
  }
  void *nrm, *fld;
  if (ins_pd_point_array(&e, &pd, "Normals", 3, INS_FLOAT32, np, &nrm) != INS_OK ||
      ins_pd_point_array(&e, &pd, "f2", 1, INS_FLOAT32, np, &fld) != INS_OK)
    return 1;
  for (int64_t i = 0; i < np; i++) {
    float *n = (float *)nrm + 3 * i;
    n[0] = 0.6f, n[1] = 0.0f, n[2] = 0.8f;
    ((float *)fld)[i] = (float)(i % 977) * 0.25f;
  }
  int64_t raw_arrays = np * (24 + 12 + 4) + nt * (3 * 8 + 8);
  char path[4096];
  snprintf(path, sizeof path, "%s/bench_writer_%d.vtp", dir, (int)getpid());
  printf("piece: %lld triangles, %lld points, %.1f MB of arrays; to %s, %d threads, best of %d\n",
         (long long)nt, (long long)np, raw_arrays / 1e6, dir, threads, reps);
  printf("%-22s %10s %10s %10s %12s\n", "case", "MB", "ms", "GB/s", "arrays GB/s");
  struct {
    const char *name, *key;
    bool sync, compress;
  } cs[] = {{"raw, fsync", "raw_fsync", true, false},
            {"raw, no fsync", "raw_nofsync", false, false},
            {"compressed, fsync", "compressed_fsync", true, true}};
  int64_t raw_bytes = 0;
  for (size_t k = 0; k < sizeof cs / sizeof cs[0]; k++) {
    wcase c = {&pd, path, cs[k].sync, cs[k].compress, 0};
    double t = best_of(reps, run_vtp, &c);
    if (!cs[k].compress) raw_bytes = c.bytes;
    printf("%-22s %10.2f %10.2f %10.2f %12.2f\n", cs[k].name, c.bytes / 1e6, 1e3 * t,
           c.bytes / t / 1e9, raw_arrays / t / 1e9);
    fprintf(stderr,
            "{\"operation\":\"writer:%s\",\"threads\":%d,\"triangles\":%lld,\"bytes\":%lld,\"seconds\":%.6f,"
            "\"gb_per_s\":%.3f,\"arrays_gb_per_s\":%.3f}\n",
            cs[k].key, threads, (long long)nt, (long long)c.bytes, t, c.bytes / t / 1e9,
            raw_arrays / t / 1e9);
    unlink(path);
  }
  void *buf = malloc((size_t)raw_bytes);
  if (!buf) return 1;
  memset(buf, 0x5a, (size_t)raw_bytes);
  fcase f = {path, buf, (size_t)raw_bytes};
  double t = best_of(reps, run_floor, &f);
  printf("%-22s %10.2f %10.2f %10.2f %12s\n", "floor: write()+fsync", raw_bytes / 1e6, 1e3 * t,
         raw_bytes / t / 1e9, "-");
  fprintf(stderr,
          "{\"operation\":\"writer:floor\",\"bytes\":%lld,\"seconds\":%.6f,\"gb_per_s\":%.3f}\n",
          (long long)raw_bytes, t, raw_bytes / t / 1e9);
  unlink(path);
  free(buf);
  ins_pd_free(&pd);
  ins_pool_drop();
  return 0;
}
