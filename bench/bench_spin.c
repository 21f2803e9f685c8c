/* Does the library burn the solver's cores between its steps?  (issue 15, item 3)
 *
 * A mock solver step: two solver threads (the caller and one pthread) each do a
 * fixed amount of arithmetic and meet at a barrier; then the caller calls
 * ins_execute().  The library is configured with an isosurface and a threshold
 * on a permuted hex box (2 library threads), due every `every` steps.  Measured
 * over the solver phases only (from the return of ins_execute() to the next
 * call):
 *  - the CPU time of every thread that is neither the caller nor the solver's
 *    pthread (the library's and its OpenMP runtime's threads), from
 *    /proc/self/task/<tid>/schedstat (nanoseconds on a CPU);
 *  - the wall time of the solver phase, against the same phases without any
 *    library context (median of the steps).
 *  - the median time of ins_execute() itself.
 * BENCH_RELEASE=0 sets output.release_threads: false (the library's OpenMP
 * team is kept between steps, as without the release).
 * Modes: none (no context), idle (configured, nothing due: every = 1000000),
 * every10, every1.  Usage: bench_spin [box n, default 60] [steps, default 60].
 * One line per mode on stdout, one JSON object per mode on stderr. */
#define _GNU_SOURCE
#include "bench_util.h"
#include "insitu.h"
#include <dirent.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static pid_t g_main_tid, g_solver_tid;

/* CPU ns of every thread of this process except the solver's two. */
static double other_cpu_ns(int *nthreads) {
  DIR *d = opendir("/proc/self/task");
  double s = 0;
  int n = 0;
  if (!d) return NAN;
  struct dirent *de;
  while ((de = readdir(d))) {
    if (de->d_name[0] == '.') continue;
    pid_t tid = (pid_t)atoi(de->d_name);
    if (tid == g_main_tid || tid == g_solver_tid) continue;
    char p[128];
    snprintf(p, sizeof p, "/proc/self/task/%d/schedstat", (int)tid);
    FILE *f = fopen(p, "r");
    if (!f) continue;
    unsigned long long run = 0;
    if (fscanf(f, "%llu", &run) == 1) s += (double)run;
    fclose(f);
    n++;
  }
  closedir(d);
  if (nthreads) *nthreads = n;
  return s;
}

/* The solver's work: a fixed number of dependent multiply-adds per thread. */
static volatile double g_sink;
static long g_work = 20000000;
static double work(long n, double x) {
  double a = x, b = 1.0000001;
  for (long i = 0; i < n; i++) a = a * b + 1e-9;
  return a;
}

static pthread_barrier_t g_bar;
static volatile int g_stop;
static void *solver_thread(void *arg) {
  (void)arg;
  g_solver_tid = (pid_t)syscall(SYS_gettid);
  pthread_barrier_wait(&g_bar);
  for (;;) {
    pthread_barrier_wait(&g_bar); /* start of a solver phase */
    if (g_stop) break;
    g_sink = work(g_work, 1.0);
    pthread_barrier_wait(&g_bar); /* end of it */
  }
  return NULL;
}

static int cmpd(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  int n = argc > 1 ? atoi(argv[1]) : 60;
  int steps = argc > 2 ? atoi(argv[2]) : 60;
  if (getenv("BENCH_SPIN_WORK")) g_work = atol(getenv("BENCH_SPIN_WORK"));
  g_main_tid = (pid_t)syscall(SYS_gettid);
  pthread_barrier_init(&g_bar, NULL, 2);
  pthread_t th;
  pthread_create(&th, NULL, solver_thread, NULL);
  pthread_barrier_wait(&g_bar);
  tu_box b;
  tu_box_make(&b, n, n, n, 1.0, 1.0, 1.0, 12345u);
  double *f = malloc((size_t)b.n_nodes * sizeof *f), *g = malloc((size_t)b.n_hex * sizeof *g);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    const double *x = b.xyz + 3 * i;
    f[i] = sqrt((x[0] - 0.4) * (x[0] - 0.4) + (x[1] - 0.5) * (x[1] - 0.5) +
                (x[2] - 0.5) * (x[2] - 0.5));
  }
  for (int64_t e = 0; e < b.n_hex; e++) g[e] = f[b.conn[8 * e]];
  const char *modes[] = {"none", "idle", "every10", "every1"};
  /* BENCH_RELEASE=0: output.release_threads false (the OpenMP team is kept) */
  const int release = !(getenv("BENCH_RELEASE") && atoi(getenv("BENCH_RELEASE")) == 0);
  const long every[] = {0, 1000000, 10, 1};
  printf("%-8s %6s %14s %14s %16s %16s %8s %12s\n", "mode", "hexes", "solver_med_ms",
         "solver_max_ms", "other_cpu_ms/st", "max_other_ms/st", "threads", "ins_exec_ms");
  char dir[256];
  const char *root = getenv("BENCH_OUT_DIR") ? getenv("BENCH_OUT_DIR") : "/dev/shm";
  snprintf(dir, sizeof dir, "%s/insitu_bench_spin_%d", root, (int)getpid());
  for (int mi = 0; mi < 4; mi++) {
    ins_context ctx = NULL;
    if (every[mi]) {
      char cfg[1024];
      snprintf(cfg, sizeof cfg,
               "output: {dir: %s, every: %ld, compress: false, release_threads: %s}\n"
               "extracts:\n"
               "  iso: {type: isosurface, field: f, values: [0.3]}\n"
               "  thr: {type: threshold, field: g, range: [0, 0.25]}\n",
               dir, every[mi], release ? "true" : "false");
      ins_options o = {0};
      o.config_text = cfg;
      o.threads = 2;
      int blk;
      if (ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx) ||
          ins_mesh_set_coords(ctx, b.n_nodes, INS_FLOAT64, b.xyz) ||
          ins_mesh_set_coords_static(ctx, 1) ||
          ins_mesh_add_block(ctx, 1, INS_HEX8, b.n_hex, INS_INT64, b.conn, 0, &blk) ||
          ins_field_nodal(ctx, "f", INS_SCALAR, INS_FLOAT64, f) ||
          ins_field_element(ctx, "g", blk, INS_SCALAR, INS_FLOAT64, g) ||
          ins_execute(ctx, 0, 0.0)) {
        fprintf(stderr, "bench_spin: %s\n", ctx ? ins_last_error(ctx) : "create failed");
        return 1;
      }
    }
    double *ts = malloc((size_t)steps * sizeof *ts), *oc = malloc((size_t)steps * sizeof *oc),
           *te = calloc((size_t)steps, sizeof *te);
    double other = 0;
    int nth = 0;
    for (int s = 0; s < steps; s++) {
      if (ctx) {
        /* the field changes a little at every step, as a solver's does */
        for (int64_t i = 0; i < b.n_nodes; i++) f[i] += 1e-6;
        double e0 = now_s();
        int bad = ins_execute(ctx, 1 + s, 0.1 * (1 + s));
        te[s] = now_s() - e0;
        if (bad) {
          fprintf(stderr, "bench_spin: %s\n", ins_last_error(ctx));
          return 1;
        }
      }
      double c0 = other_cpu_ns(&nth), t0 = now_s();
      pthread_barrier_wait(&g_bar);
      g_sink = work(g_work, 2.0);
      pthread_barrier_wait(&g_bar);
      ts[s] = now_s() - t0;
      oc[s] = other_cpu_ns(NULL) - c0;
      other += oc[s];
    }
    qsort(ts, (size_t)steps, sizeof *ts, cmpd);
    qsort(oc, (size_t)steps, sizeof *oc, cmpd);
    qsort(te, (size_t)steps, sizeof *te, cmpd);
    printf("%-8s %6lld %14.3f %14.3f %16.4f %16.4f %8d %12.3f\n", modes[mi], (long long)b.n_hex,
           1e3 * ts[steps / 2], 1e3 * ts[steps - 1], 1e-6 * other / steps, 1e-6 * oc[steps - 1],
           nth, 1e3 * te[steps / 2]);
    fprintf(stderr,
            "{\"operation\":\"spin:%s\",\"elements\":%lld,\"steps\":%d,\"solver_median_seconds\":%s,"
            "\"solver_max_seconds\":%s,\"other_threads_cpu_seconds_per_step\":%s,"
            "\"other_threads_cpu_seconds_max_step\":%s,\"other_threads\":%d,"
            "\"ins_execute_median_seconds\":%s}\n",
            modes[mi], (long long)b.n_hex, steps, bu_j(ts[steps / 2]), bu_j(ts[steps - 1]),
            bu_j(1e-9 * other / steps), bu_j(1e-9 * oc[steps - 1]), nth, bu_j(te[steps / 2]));
    fflush(stdout);
    free(ts);
    free(oc);
    free(te);
    ins_context_destroy(&ctx);
    char rm[400];
    snprintf(rm, sizeof rm, "rm -rf '%s'", dir);
    if (system(rm) != 0) fprintf(stderr, "bench_spin: could not remove %s\n", dir);
  }
  g_stop = 1;
  pthread_barrier_wait(&g_bar);
  pthread_join(th, NULL);
  free(f);
  free(g);
  tu_box_free(&b);
  MPI_Finalize();
  return 0;
}
