/* Hardening, second round (issue 18): one regression test per item, and the
 * two new families of the fault-injection sweep (docs/reliability.md).
 *
 *  1. configs that differ between ranks are refused at context creation, on
 *     every rank, instead of hanging in the first collective extract
 *     (family "divergent configs"; output.threads may differ);
 *  2. MPI not initialised, already finalised, MPI_COMM_NULL: an error, never
 *     a process killed by MPI;
 *  3. connectivity changed in place after the commit, node/element counts
 *     whose byte counts overflow, NaN/Inf coordinates after the commit;
 *  4. the movie stays playable up to its last fragment (a run killed, a disk
 *     that fills up), and a recorder failure is reported like an extract's;
 *  5. ins_context_destroy_ex() hands back the message of a failing destroy;
 *     with output.async the .pvd lists every step complete on disk;
 *  6. a disk that fills and clears: extracts are suspended and retried with
 *     a backoff, said once, and write again once space is back ("disk fills
 *     then clears", synchronous and asynchronous);
 *  7. probe CSV rows are whole after a full disk; a _frequency.csv that
 *     cannot be written is reported by destroy;
 *  8. step numbers that differ between ranks, NaN/Inf times: refused on
 *     every rank (family "divergent steps"); meshes that differ between ranks
 *     (family "divergent meshes") never hang and agree on the status;
 *  9. a FIFO as config path, probes outside the mesh (warned),
 *     ins_block_set_material after the commit, ins_execute before any mesh,
 *     a video failure in the same frame as a PNG failure, decreasing or
 *     repeated step numbers (warned).
 *
 * A hang is a failure, never a CI hang: every test arms alarm(2) and the
 * handler ends the process with a message naming the test.  Disk-full
 * periods are made with the I/O seam (ins__io_set_hooks) and, for files the
 * seam may not see, with RLIMIT_FSIZE (writes beyond the limit fail with
 * EFBIG, SIGXFSZ ignored).  Counts of the families are printed with
 * HARDEN_REPORT=1 ("REPORT ..."). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "io.h"
#include "harden_util.h"


static int rank, size;
static char root[256];
static bool report;
static const char *cur_test = "";
static int pre_init_status = -1; /* item 2: ins_context_create before MPI_Init (child) */

static void on_alarm(int sig) {
  (void)sig;
  char b[256];
  int n = snprintf(b, sizeof b, "rank %d: HANG: %s did not finish within its time limit\n", rank,
                   cur_test);
  if (write(2, b, (size_t)n) < 0) _exit(98);
  _exit(98);
}
#define GUARD(secs)                                                                                \
  do {                                                                                             \
    cur_test = __func__;                                                                           \
    alarm(secs);                                                                                   \
  } while (0)

static void make_dir(const char *sub, char *dir, size_t n) {
  snprintf(dir, n, "%s/%s", root, sub);
  if (rank == 0) hm_rmtree(dir);
  MPI_Barrier(MPI_COMM_WORLD);
}

static ins_status make(const char *cfg, ins_context *ctx) {
  ins_options o = {0};
  o.config_text = cfg;
  o.verbose = 1;
  return ins_context_create_ext(MPI_COMM_WORLD, &o, ctx);
}

static void statuses(ins_status st, int *all) {
  int mine = (int)st;
  MPI_Allgather(&mine, 1, MPI_INT, all, 1, MPI_INT, MPI_COMM_WORLD);
}

/* Every rank failed (or every rank succeeded). */
static bool agreed(ins_status st, bool *all_failed) {
  int all[64];
  statuses(st, all);
  int nf = 0;
  for (int r = 0; r < size; r++) nf += all[r] != INS_OK;
  *all_failed = nf == size;
  return nf == 0 || nf == size;
}

static bool any(bool b) {
  int v = b, all;
  MPI_Allreduce(&v, &all, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  return all != 0;
}

static char *slurp(const char *path, long *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  *len = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *d = malloc((size_t)*len + 1);
  if (fread(d, 1, (size_t)*len, f) != (size_t)*len) *len = -1;
  d[*len > 0 ? *len : 0] = 0;
  fclose(f);
  return d;
}

static bool exists(const char *path) {
  struct stat sb;
  return stat(path, &sb) == 0;
}

/* The .pvd of extract ex lists step s (the tests pass time 0.1 s; an
 * unchanged extract lists the step with the files of an earlier one). */
static bool pvd_lists(const char *dir, const char *ex, int64_t s) {
  char path[1024];
  snprintf(path, sizeof path, "%s/%s.pvd", dir, ex);
  long len;
  char *d = slurp(path, &len);
  bool found = false;
  for (char *p = d ? strstr(d, "timestep=\"") : NULL; p && !found; p = strstr(p + 1, "timestep=\""))
    found = lround(10.0 * strtod(p + 10, NULL)) == s;
  free(d);
  return found;
}

/* Step s of extract ex is complete on disk: its .pvtp and every piece it names. */
static bool step_complete(const char *dir, const char *ex, int64_t s) {
  char path[1200];
  snprintf(path, sizeof path, "%s/%s/%s_s%08lld.pvtp", dir, ex, ex, (long long)s);
  long len;
  char *d = slurp(path, &len);
  if (!d) return false;
  bool ok = true;
  int pieces = 0;
  for (char *p = strstr(d, "Source=\""); p; p = strstr(p, "Source=\"")) {
    p += 8;
    char *q = strchr(p, '"');
    if (!q) break;
    char piece[1400];
    snprintf(piece, sizeof piece, "%s/%s/%.*s", dir, ex, (int)(q - p), p);
    ok = ok && exists(piece);
    pieces++;
    p = q;
  }
  free(d);
  return ok && pieces == size;
}

/* stderr of this rank into a file while capturing. */
typedef struct capture {
  int saved;
  FILE *f;
} capture;

static void cap_begin(capture *c, const char *dir, const char *tag) {
  char path[700];
  snprintf(path, sizeof path, "%s_%s_stderr_%d.txt", dir, tag, rank);
  fflush(stderr);
  c->saved = dup(2);
  c->f = fopen(path, "w+");
  assert_non_null(c->f);
  dup2(fileno(c->f), 2);
}

/* Stop capturing; the text (malloc'd). */
static char *cap_end(capture *c) {
  fflush(stderr);
  dup2(c->saved, 2);
  close(c->saved);
  long len = ftell(c->f);
  char *t = malloc((size_t)len + 1);
  fseek(c->f, 0, SEEK_SET);
  size_t got = fread(t, 1, (size_t)len, c->f);
  t[got] = 0;
  fclose(c->f);
  return t;
}

static int count_of(const char *hay, const char *needle) {
  int n = 0;
  for (const char *p = strstr(hay, needle); p; p = strstr(p + 1, needle)) n++;
  return n;
}

/* RLIMIT_FSIZE of this process (bytes; RLIM_INFINITY to lift it). */
static void file_limit(rlim_t bytes) {
  struct rlimit rl;
  getrlimit(RLIMIT_FSIZE, &rl);
  rl.rlim_cur = bytes == RLIM_INFINITY ? rl.rlim_max : bytes;
  setrlimit(RLIMIT_FSIZE, &rl);
}

static long file_size(const char *path) {
  struct stat sb;
  return stat(path, &sb) == 0 ? (long)sb.st_size : -1;
}

/* Decodable frames of a movie (ffprobe -count_frames), -1 if none can be read. */
static long movie_frames(const char *path) {
  char cmd[1400], out[256] = {0};
  snprintf(cmd, sizeof cmd,
           "ffprobe -v quiet -count_frames -select_streams v:0 -show_entries "
           "stream=nb_read_frames -of default=noprint_wrappers=1:nokey=1 '%s' 2>/dev/null",
           path);
  FILE *p = popen(cmd, "r");
  if (!p) return -1;
  size_t got = fread(out, 1, sizeof out - 1, p);
  out[got] = 0;
  pclose(p);
  char *end;
  long n = strtol(out, &end, 10);
  return end == out ? -1 : n;
}

static const char *const divergent_extracts[] = {
    /* 0 */ "  skin: {type: surface, fields: [p]}\n",
    /* 1 */ "  skin: {type: surface, fields: [p]}\n"
            "  trace: {type: particles, seeds: {points: [[0.5, 0.5, 0.5]]}, max_points: 10}\n",
    /* 2 */ "  skin: {type: edges}\n",
    /* 3 */ "  skin: {type: surface, fields: [p], every: 2}\n",
    /* 4 */ "  skin: {type: isosurface, field: p, values: [0.7]}\n",
    /* 5 */ "  skin: {type: isosurface, field: p, values: [0.8]}\n",
};

/* ------------------------------------------------------------ item 1 */

/* Family "divergent configs": rank 0 gets the base config, the others a
 * variant.  Each variant that changes what is extracted is refused by
 * ins_context_create on every rank (INS_ERR_CONFIG, the message says the
 * configs differ and names a rank); a variant of output.threads only is
 * accepted; at one rank every case is accepted. */
static void divergent_configs(void **state) {
  (void)state;
  GUARD(120);
  char dir[512], dir2[600];
  make_dir("cfgdiv", dir, sizeof dir);
  snprintf(dir2, sizeof dir2, "%s_other", dir);
  struct {
    int base, variant;
    const char *out_variant; /* output map of the variant ("": as the base) */
    bool scene;              /* variant adds a scene */
    bool refuse;
  } cases[] = {
      {0, 1, "", false, true},  /* an extract more */
      {0, 2, "", false, true},  /* same name, other type */
      {0, 3, "", false, true},  /* other cadence */
      {4, 5, "", false, true},  /* other iso value */
      {0, 0, "", true, true},   /* a scene more */
      {0, 0, "dir", false, true},  /* other output directory */
      {0, 0, "threads", false, false}, /* other thread count: fine */
  };
  const int n = (int)(sizeof cases / sizeof cases[0]);
  int run = 0, survived = 0;
  for (int c = 0; c < n; c++) {
    bool variant = rank > 0;
    int ex = variant ? cases[c].variant : cases[c].base;
    char cfg[2048];
    const char *ov = variant ? cases[c].out_variant : "";
    snprintf(cfg, sizeof cfg,
             "output: {dir: %s, threads: %d}\n"
             "extracts:\n%s%s",
             strcmp(ov, "dir") == 0 ? dir2 : dir, strcmp(ov, "threads") == 0 ? 2 : 1,
             divergent_extracts[ex],
             variant && cases[c].scene
                 ? "scenes:\n  view: {extracts: [skin], image: {width: 16, height: 16}, "
                   "recorder: {type: null}}\n"
                 : "");
    ins_context ctx = NULL;
    ins_status st = make(cfg, &ctx);
    bool all_failed;
    bool ok = agreed(st, &all_failed);
    bool want_refused = size > 1 && cases[c].refuse;
    if (ok && want_refused) {
      ok = all_failed && (st == INS_ERR_CONFIG || st == INS_ERR_REMOTE) &&
           strstr(ins_last_error(ctx), "differ") != NULL;
      if (!ok)
        fprintf(stderr, "rank %d: divergent config %d: %s, '%s'\n", rank, c,
                ins_status_string(st), ins_last_error(ctx));
    } else if (ok && all_failed) {
      ok = false;
      fprintf(stderr, "rank %d: config case %d refused: %s\n", rank, c, ins_last_error(ctx));
    }
    if (st == INS_OK && ok) { /* accepted: the first steps must not hang */
      hm m;
      hm_make(&m, 4, 3, 2, size, rank, 3u);
      assert_int_equal(hm_describe(ctx, &m), INS_OK);
      for (int s = 0; s < 2; s++) {
        st = ins_execute(ctx, s, 0.1 * s);
        ok = ok && agreed(st, &all_failed) && !all_failed;
      }
      ins_context_destroy(&ctx);
      hm_free(&m);
    } else {
      ins_context_destroy(&ctx);
    }
    run++;
    survived += !any(!ok);
  }
  if (report && rank == 0)
    printf("REPORT divergent_configs ranks=%d run=%d survived=%d\n", size, run, survived);
  alarm(0);
  if (survived != run) fail_msg("divergent configs: %d of %d cases survived", survived, run);
}

/* ------------------------------------------------------------ item 2 */

static void mpi_guards(void **state) {
  (void)state;
  GUARD(60);
  /* before MPI_Init (a child forked before it, see main) */
  if (pre_init_status != INS_ERR_STATE)
    fail_msg("ins_context_create before MPI_Init: %s (expected INS_ERR_STATE; -1: the child "
             "was killed)",
             pre_init_status >= 0 ? ins_status_string((ins_status)pre_init_status) : "killed");
  ins_context ctx = NULL;
  ins_status st = ins_context_create(MPI_COMM_NULL, NULL, &ctx);
  if (st != INS_ERR_ARG)
    fail_msg("MPI_COMM_NULL: %s, expected INS_ERR_ARG", ins_status_string(st));
  if (ctx && !strstr(ins_last_error(ctx), "MPI_COMM_NULL"))
    fail_msg("MPI_COMM_NULL: message '%s'", ins_last_error(ctx));
  ins_context_destroy(&ctx);
  /* the library's duplicate returns errors instead of aborting */
  assert_int_equal(ins_context_create(MPI_COMM_WORLD, NULL, &ctx), INS_OK);
  MPI_Errhandler eh;
  MPI_Comm_get_errhandler(ctx->comm, &eh);
  assert_true(eh == MPI_ERRORS_RETURN);
  MPI_Errhandler_free(&eh);
  ins_context_destroy(&ctx);
  alarm(0);
}

/* ------------------------------------------------------------ item 3 */

static const char *skin_cfg(char *buf, size_t n, const char *dir) {
  snprintf(buf, n,
           "output: {dir: %s, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p]}\n"
           "  iso: {type: isosurface, field: p, values: [0.77]}\n",
           dir);
  return buf;
}

/* The rank that changes its mesh: the last one holding elements. */
static int changer(int nx) { return (size < nx ? size : nx) - 1; }

static void connectivity_changed_after_commit(void **state) {
  (void)state;
  GUARD(120);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 5u);
  char dir[512], cfg[1024];
  make_dir("conn", dir, sizeof dir);
  ins_context ctx;
  assert_int_equal(make(skin_cfg(cfg, sizeof cfg, dir), &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  int who = changer(4);
  int64_t keep = m.hconn[0];
  for (int variant = 0; variant < 2; variant++) {
    /* out of range, then another valid node */
    if (rank == who) m.hconn[0] = variant == 0 ? m.nn + 1000 : m.hconn[6];
    ins_status st = ins_execute(ctx, 1 + 2 * variant, 0.1 + 0.2 * variant);
    bool all_failed;
    if (!agreed(st, &all_failed) || !all_failed)
      fail_msg("connectivity changed (variant %d): %s on rank %d", variant,
               ins_status_string(st), rank);
    if (rank == who && (st != INS_ERR_MESH || !strstr(ins_last_error(ctx), "connectivity") ||
                        !strstr(ins_last_error(ctx), "block 1")))
      fail_msg("connectivity changed: %s '%s'", ins_status_string(st), ins_last_error(ctx));
    if (rank == who) m.hconn[0] = keep;
    st = ins_execute(ctx, 2 + 2 * variant, 0.2 + 0.2 * variant);
    if (st != INS_OK) fail_msg("after restoring the connectivity: %s", ins_last_error(ctx));
  }
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

/* A connectivity larger than one check's window (INS_CONN_CHECK_BYTES) is
 * checked over a few steps: a change in its last hex is found within
 * ceil(bytes / window) steps, on every rank, and the step after the restore
 * works. */
static void connectivity_changed_large_mesh(void **state) {
  (void)state;
  GUARD(300);
  hm m;
  hm_make(&m, 50 * size, 50, 40, size, rank, 7u);
  char dir[512], cfg[1024];
  make_dir("connbig", dir, sizeof dir);
  snprintf(cfg, sizeof cfg, "output: {dir: %s, threads: 1}\nextracts:\n  skin: {type: surface}\n",
           dir);
  ins_context ctx;
  assert_int_equal(make(cfg, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  int64_t bytes = m.nhex * 8 * (int64_t)sizeof *m.hconn;
  int64_t steps = (bytes + INS_CONN_CHECK_BYTES - 1) / INS_CONN_CHECK_BYTES + 1; /* + the
                                                                  shells' and beams' chunks */
  assert_true(bytes > INS_CONN_CHECK_BYTES); /* more than one window */
  int who = size - 1;
  int64_t *c = &m.hconn[8 * (m.nhex - 1)], keep = c[0];
  if (rank == who) c[0] = c[6];
  int64_t found = -1;
  for (int64_t s = 1; s <= steps && found < 0; s++) {
    ins_status st = ins_execute(ctx, s, 0.1 * (double)s);
    bool all_failed;
    if (!agreed(st, &all_failed)) fail_msg("step %lld: the ranks disagree", (long long)s);
    if (all_failed) {
      found = s;
      if (rank == who && (st != INS_ERR_MESH || !strstr(ins_last_error(ctx), "connectivity")))
        fail_msg("large mesh: %s '%s'", ins_status_string(st), ins_last_error(ctx));
    }
  }
  if (found < 0) fail_msg("a changed connectivity was not found in %lld steps", (long long)steps);
  if (rank == who) c[0] = keep;
  ins_status st = ins_execute(ctx, found + 1, 0.1 * (double)(found + 1));
  if (st != INS_OK) fail_msg("after restoring the connectivity: %s", ins_last_error(ctx));
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

static void counts_overflow(void **state) {
  (void)state;
  GUARD(30);
  ins_context ctx;
  assert_int_equal(ins_context_create(MPI_COMM_WORLD, NULL, &ctx), INS_OK);
  double xyz[3] = {0, 0, 0};
  int64_t conn[8] = {0};
  const int64_t huge[] = {(int64_t)1 << 61, INT64_MAX / 3 + 1, INT64_MAX};
  for (int i = 0; i < 3; i++) {
    ins_status st = ins_mesh_set_coords(ctx, huge[i], INS_FLOAT64, xyz);
    if (st != INS_ERR_ARG || !strstr(ins_last_error(ctx), "overflow"))
      fail_msg("n_nodes %lld: %s '%s'", (long long)huge[i], ins_status_string(st),
               ins_last_error(ctx));
    st = ins_mesh_set_coords_xyz(ctx, huge[i], INS_FLOAT32, xyz, xyz, xyz);
    if (st != INS_ERR_ARG)
      fail_msg("n_nodes %lld (xyz): %s", (long long)huge[i], ins_status_string(st));
    int b;
    st = ins_mesh_add_block(ctx, 10 + i, INS_HEX8, huge[i] / 2, INS_INT64, conn, 0, &b);
    if (st != INS_ERR_ARG || !strstr(ins_last_error(ctx), "overflow"))
      fail_msg("n_elems %lld: %s '%s'", (long long)(huge[i] / 2), ins_status_string(st),
               ins_last_error(ctx));
  }
  /* the context is still usable: a real mesh commits */
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 1u);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

static void nonfinite_coords_after_commit(void **state) {
  (void)state;
  GUARD(120);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 7u);
  char dir[512], cfg[1024];
  make_dir("nan", dir, sizeof dir);
  ins_context ctx;
  assert_int_equal(make(skin_cfg(cfg, sizeof cfg, dir), &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  int who = changer(4);
  const double bad[2] = {NAN, INFINITY};
  for (int v = 0; v < 2; v++) {
    double keep = rank == who ? m.xyz[3 * 5 + 1] : 0;
    if (rank == who) m.xyz[3 * 5 + 1] = bad[v];
    int64_t s = 1 + 2 * v;
    ins_status st = ins_execute(ctx, s, 0.1 * (double)s);
    bool all_failed;
    if (!agreed(st, &all_failed) || !all_failed)
      fail_msg("%s coordinate after the commit: %s on rank %d", v ? "Inf" : "NaN",
               ins_status_string(st), rank);
    char gid[32];
    snprintf(gid, sizeof gid, "%lld", (long long)(rank == who ? m.gid[5] : 0));
    if (rank == who && (st != INS_ERR_MESH || !strstr(ins_last_error(ctx), "node") ||
                        !strstr(ins_last_error(ctx), gid)))
      fail_msg("non-finite coordinate: %s '%s' (global id %s)", ins_status_string(st),
               ins_last_error(ctx), gid);
    MPI_Barrier(MPI_COMM_WORLD);
    char path[1200];
    snprintf(path, sizeof path, "%s/skin/skin_s%08lld.pvtp", dir, (long long)s);
    if (exists(path)) fail_msg("%s written for a step with non-finite coordinates", path);
    if (rank == who) m.xyz[3 * 5 + 1] = keep;
    st = ins_execute(ctx, s + 1, 0.1 * (double)(s + 1));
    if (st != INS_OK) fail_msg("after restoring the coordinates: %s", ins_last_error(ctx));
  }
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

/* ------------------------------------------------------------ item 4 */

static const char *video_cfg(char *buf, size_t n, const char *dir, const char *more) {
  snprintf(buf, n,
           "output: {dir: %s, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p], every: 1000000}\n"
           "scenes:\n"
           "  view:\n"
           "    extracts: [skin]\n"
           "    color_by: {field: p}\n"
           "    image: {width: 64, height: 48}\n"
           "    every: 1\n"
           "    recorders: [{type: video, path: movie.mp4, fps: 10}%s]\n",
           dir, more);
  return buf;
}

/* A run killed at any moment leaves a .mp4.part that plays up to its last
 * fragment: checked while the run is alive (what is on disk is what a
 * SIGKILL leaves), after 40 frames at 10 frames per second. */
static void video_playable_while_running(void **state) {
  (void)state;
#ifndef INS_HAVE_VIDEO
  skip();
#endif
  GUARD(240);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 9u);
  char dir[512], cfg[2048], part[700];
  make_dir("vidkill", dir, sizeof dir);
  ins_context ctx;
  assert_int_equal(make(video_cfg(cfg, sizeof cfg, dir, ""), &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  const int frames = 40;
  for (int s = 0; s < frames; s++) {
    hm_activity(&m, s);
    ins_status st = ins_execute(ctx, s, 0.1 * s);
    if (st != INS_OK) fail_msg("step %d: %s", s, ins_last_error(ctx));
  }
  long got = 0;
  if (rank == 0) {
    usleep(200000); /* the encoder thread has the last frame at most */
    snprintf(part, sizeof part, "%s/movie.mp4.part", dir);
    got = movie_frames(part);
  }
  MPI_Bcast(&got, 1, MPI_LONG, 0, MPI_COMM_WORLD);
  if (got < frames - 15)
    fail_msg("the .mp4.part of a running recorder decodes %ld of %d frames", got, frames);
  ins_context_destroy(&ctx);
  if (rank == 0) {
    char mp4[700];
    snprintf(mp4, sizeof mp4, "%s/movie.mp4", dir);
    long all = movie_frames(mp4);
    if (all != frames) fail_msg("the finished movie decodes %ld of %d frames", all, frames);
  }
  if (report && rank == 0)
    printf("REPORT video_part ranks=%d frames=%d decodable_while_running=%ld\n", size, frames, got);
  hm_free(&m);
  alarm(0);
}

/* The disk fills (RLIMIT_FSIZE on rank 0, which encodes) after 20 frames: a
 * step (or destroy) reports INS_ERR_IO naming the movie on every rank, and
 * the movie left plays up to the last fragment written before. */
static void video_disk_full_reported(void **state) {
  (void)state;
#ifndef INS_HAVE_VIDEO
  skip();
#endif
  GUARD(240);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 9u);
  char dir[512], cfg[2048], part[700], mp4[700];
  make_dir("vidfull", dir, sizeof dir);
  snprintf(part, sizeof part, "%s/movie.mp4.part", dir);
  snprintf(mp4, sizeof mp4, "%s/movie.mp4", dir);
  ins_context ctx;
  assert_int_equal(make(video_cfg(cfg, sizeof cfg, dir, ""), &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  int reported = 0, frames_before = 20;
  for (int s = 0; s < 60; s++) {
    if (s == frames_before && rank == 0) {
      usleep(200000);
      long sz = file_size(part);
      file_limit((rlim_t)(sz > 0 ? sz : 0) + 600);
    }
    hm_activity(&m, s);
    ins_status st = ins_execute(ctx, s, 0.1 * s);
    bool all_failed;
    if (!agreed(st, &all_failed)) fail_msg("step %d: ranks disagree", s);
    if (st != INS_OK && s < frames_before) fail_msg("step %d: %s", s, ins_last_error(ctx));
    if (st != INS_OK) {
      if (rank == 0 && (st != INS_ERR_IO || !strstr(ins_last_error(ctx), "movie.mp4")))
        fail_msg("step %d: %s '%s'", s, ins_status_string(st), ins_last_error(ctx));
      reported++;
    }
  }
  char msg[1100] = "";
  ins_status st = ins_context_destroy_ex(&ctx, msg, sizeof msg);
  if (rank == 0) file_limit(RLIM_INFINITY);
  if (st != INS_OK) reported++;
  if (!reported) fail_msg("the full disk under the movie was never reported");
  if (reported > 1) fail_msg("the full disk under the movie was reported %d times", reported);
  if (rank == 0) {
    long got = movie_frames(exists(mp4) ? mp4 : part);
    if (got < frames_before - 12)
      fail_msg("after the disk filled the movie decodes %ld frames (%d were written before)", got,
               frames_before);
    if (report)
      printf("REPORT video_disk_full ranks=%d frames_before=%d decodable=%ld reported=%d\n", size,
             frames_before, got, reported);
  }
  hm_free(&m);
  alarm(0);
}

/* ------------------------------------------------------------ item 5 */

/* Fails open of .vtp/.pvtp files (fail_pieces) or of every file (fail_all). */
typedef struct full_disk {
  bool pieces, all;
  const char *only; /* substring of the paths to fail (NULL: any) */
  long hits;
} full_disk;

static int disk_hook(void *user, const char *op, const char *path, long nth) {
  (void)nth;
  full_disk *d = user;
  size_t n = strlen(path);
  bool piece = (n > 4 && strcmp(path + n - 4, ".vtp") == 0) ||
               (n > 5 && strcmp(path + n - 5, ".pvtp") == 0);
  bool hit = d->all || (d->pieces && piece);
  if (d->only && !strstr(path, d->only)) hit = false;
  if (hit && (strcmp(op, "open") == 0 || strcmp(op, "write") == 0)) {
    d->hits++;
    errno = ENOSPC;
    return -1;
  }
  return 0;
}

static void destroy_message_and_complete_index(void **state) {
  (void)state;
  GUARD(180);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 13u);
  char dir[512], cfg[1024];
  make_dir("destroy", dir, sizeof dir);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, async: true, threads: 1, max_failures: 100}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p]}\n",
           dir);
  ins_context ctx;
  assert_int_equal(make(cfg, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  const int good = 10;
  for (int s = 0; s < good; s++) {
    hm_activity(&m, s);
    if (ins_execute(ctx, s, 0.1 * s) != INS_OK) fail_msg("step %d: %s", s, ins_last_error(ctx));
  }
  ins_stats stats;
  ins_get_stats(ctx, &stats); /* waits for the writer */
  full_disk d = {.pieces = true};
  ins_io_hooks h = {disk_hook, &d};
  ins__io_set_hooks(&h);
  for (int s = good; s < good + 4; s++) {
    /* before the last: the failed writes are done, the last step's poll
     * learns of them (and has the .pvd written at once) */
    if (s == good + 3) ins_get_stats(ctx, &stats);
    hm_activity(&m, s);
    ins_status st = ins_execute(ctx, s, 0.1 * s);
    bool all_failed;
    if (!agreed(st, &all_failed)) fail_msg("step %d: ranks disagree", s);
  }
  ins_get_stats(ctx, &stats); /* the .pvd the failures queued is written */
  d.all = true; /* the disk is full now, also for the .pvd */
  char msg[1100];
  memset(msg, 'x', sizeof msg);
  ins_status st = ins_context_destroy_ex(&ctx, msg, sizeof msg);
  ins__io_set_hooks(NULL);
  assert_null(ctx);
  bool all_failed;
  if (!agreed(st, &all_failed) || !all_failed)
    fail_msg("destroy with the disk full: %s on rank %d", ins_status_string(st), rank);
  if (!memchr(msg, 0, sizeof msg)) fail_msg("destroy_ex: message not terminated");
  if ((st == INS_ERR_IO && !strstr(msg, strerror(ENOSPC))) ||
      (st == INS_ERR_REMOTE && !strstr(msg, "rank")) || strlen(msg) == 0)
    fail_msg("destroy_ex: %s '%s'", ins_status_string(st), msg);
  /* too small a buffer: truncated, terminated */
  char tiny[8];
  ins_context c2 = NULL;
  assert_int_equal(ins_context_destroy_ex(&c2, tiny, sizeof tiny), INS_OK);
  assert_string_equal(tiny, "");
  MPI_Barrier(MPI_COMM_WORLD);
  int listed = 0, complete = 0;
  if (rank == 0)
    for (int s = 0; s < good + 4; s++) {
      bool c = step_complete(dir, "skin", s), l = pvd_lists(dir, "skin", s);
      complete += c;
      listed += l;
      if (c != l) fail_msg("step %d: complete on disk %d, listed in the .pvd %d", s, c, l);
    }
  if (report && rank == 0)
    printf("REPORT destroy_index ranks=%d complete=%d listed=%d\n", size, complete, listed);
  hm_free(&m);
  alarm(0);
}

/* ------------------------------------------------------------ item 6 */

/* "Disk fills then clears": every file fails (ENOSPC) during steps
 * [3, 10), then space is back.  The extracts are suspended (said once on
 * stderr, not switched off), retried with a backoff, and once a retry works
 * every later step is written; the run loses the full period and at most
 * the backoff after it. */
static void disk_fills_then_clears_mode(bool async, int *lost, int *resumed_at) {
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 17u);
  char dir[512], cfg[1024];
  make_dir(async ? "clears_async" : "clears", dir, sizeof dir);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, threads: 1%s}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p]}\n"
           "  iso: {type: isosurface, field: p, values: [0.77]}\n",
           dir, async ? ", async: true" : "");
  ins_context ctx;
  assert_int_equal(make(cfg, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  capture cap;
  if (rank == 0) cap_begin(&cap, dir, "clears");
  full_disk d = {.all = true};
  ins_io_hooks h = {disk_hook, &d};
  const int full_from = 3, full_to = 10, last = 60;
  for (int s = 0; s <= last; s++) {
    if (async && (s == full_from || s == full_to)) {
      ins_stats st;
      ins_get_stats(ctx, &st); /* the period starts and ends between writes */
    }
    if (s == full_from) ins__io_set_hooks(&h);
    if (s == full_to) ins__io_set_hooks(NULL);
    hm_activity(&m, s);
    ins_status st = ins_execute(ctx, s, 0.1 * s);
    bool all_failed;
    if (!agreed(st, &all_failed)) fail_msg("step %d: ranks disagree", s);
    if (st != INS_OK && s < full_from) fail_msg("step %d: %s", s, ins_last_error(ctx));
  }
  ins_status st = ins_context_destroy(&ctx);
  char *err = rank == 0 ? cap_end(&cap) : NULL;
  if (st != INS_OK) fail_msg("destroy after the disk cleared: %s", ins_status_string(st));
  if (rank == 0) {
    int says = count_of(err, "suspended");
    if (strstr(err, "switched off")) fail_msg("an extract was switched off: %s", err);
    /* once per extract at most; asynchronous writes may fail fewer than
     * max_failures polls in a row (several steps are confirmed together) */
    if ((!async && says < 1) || says > 2)
      fail_msg("'suspended' said %d times:\n%s", says, err);
    *resumed_at = -1;
    *lost = 0;
    const char *names[2] = {"skin", "iso"};
    for (int e = 0; e < 2; e++) {
      int first_back = -1;
      for (int s = 0; s <= last; s++) {
        bool l = pvd_lists(dir, names[e], s);
        if (s < full_from && !l) fail_msg("%s: step %d lost before the disk filled", names[e], s);
        if (s >= full_to && l && first_back < 0) first_back = s;
        if (s >= full_to && !l) *lost += 1;
        if (first_back >= 0 && !l) fail_msg("%s: step %d lost after resuming at %d", names[e], s, first_back);
      }
      if (first_back < 0 || first_back > full_to + 16)
        fail_msg("%s: writes resumed at step %d after the disk cleared at %d", names[e],
                 first_back, full_to);
      if (first_back > *resumed_at) *resumed_at = first_back;
    }
    free(err);
  }
  hm_free(&m);
}

static void disk_fills_then_clears(void **state) {
  (void)state;
  GUARD(300);
  int lost_s = 0, res_s = 0, lost_a = 0, res_a = 0;
  disk_fills_then_clears_mode(false, &lost_s, &res_s);
  disk_fills_then_clears_mode(true, &lost_a, &res_a);
  if (report && rank == 0)
    printf("REPORT disk_fills_then_clears ranks=%d full=steps 3..9 cleared=10 "
           "sync: resumed_at=%d lost_after_clear=%d; async: resumed_at=%d lost_after_clear=%d\n",
           size, res_s, lost_s, res_a, lost_a);
  alarm(0);
}

/* ------------------------------------------------------------ item 7 */

static void probe_rows_whole(void **state) {
  (void)state;
  GUARD(120);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 21u);
  char dir[512], cfg[1024], csv[700];
  make_dir("probecsv", dir, sizeof dir);
  snprintf(csv, sizeof csv, "%s/probe.csv", dir);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, threads: 1}\n"
           "extracts:\n"
           "  probe: {type: probes, fields: [p, velocity], points: [[1.0, 0.7, 0.5]], nodes: [3]}\n",
           dir);
  ins_context ctx;
  assert_int_equal(make(cfg, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  int failed = 0;
  for (int s = 0; s < 30; s++) {
    if (rank == 0 && s == 10) file_limit((rlim_t)file_size(csv) + 7); /* less than a row */
    if (rank == 0 && s == 13) file_limit(RLIM_INFINITY);
    for (int64_t k = 0; k < m.nn; k++) m.p[k] = sin(0.9 * s) + m.xyz[3 * k];
    ins_status st = ins_execute(ctx, s, 0.1 * s);
    bool all_failed;
    if (!agreed(st, &all_failed)) fail_msg("step %d: ranks disagree", s);
    if (st != INS_OK) {
      failed++;
      if (s < 10 || s >= 13) fail_msg("step %d: %s", s, ins_last_error(ctx));
      if (rank == 0 && (st != INS_ERR_IO || !strstr(ins_last_error(ctx), "probe.csv")))
        fail_msg("step %d: %s '%s'", s, ins_status_string(st), ins_last_error(ctx));
    }
  }
  if (!failed) fail_msg("the full disk under the probe CSV was not reported");
  /* the _frequency.csv cannot be written: destroy says so */
  full_disk d = {.all = true, .only = "_frequency.csv"};
  ins_io_hooks h = {disk_hook, &d};
  ins__io_set_hooks(&h);
  char msg[1100] = "";
  ins_status st = ins_context_destroy_ex(&ctx, msg, sizeof msg);
  ins__io_set_hooks(NULL);
  if (rank == 0 && (st != INS_ERR_IO || !strstr(msg, "_frequency.csv")))
    fail_msg("destroy, _frequency.csv not written: %s '%s'", ins_status_string(st), msg);
  bool all_failed;
  if (!agreed(st, &all_failed) || !all_failed) fail_msg("destroy: ranks disagree");
  if (rank == 0) {
    long len;
    char *t = slurp(csv, &len);
    assert_non_null(t);
    int rows = 0;
    char *line = t;
    for (char *nl; (nl = strchr(line, '\n')); line = nl + 1) {
      int commas = 0;
      for (char *c = line; c < nl; c++) commas += *c == ',';
      if (commas != 1 + 2 * 4) fail_msg("torn row %d: '%.*s'", rows, (int)(nl - line), line);
      rows++;
    }
    if (*line) fail_msg("torn last row '%s'", line);
    /* rows resume once space is back (after the suspension's backoff) */
    char *lastrow = t + len - 1;
    while (lastrow > t && lastrow[-1] != '\n') lastrow--;
    if (rows < 10 + 1 + 10 || atoi(lastrow) != 29)
      fail_msg("%d rows, the last of step %d: the rows did not resume", rows - 1, atoi(lastrow));
    free(t);
  }
  hm_free(&m);
  alarm(0);
}

/* ------------------------------------------------------------ item 8 */

/* Family "divergent steps": different step numbers on the ranks, NaN/Inf
 * times (on every rank, or on one): refused on every rank with INS_ERR_ARG,
 * no .pvtp naming missing pieces, no non-finite time in the .pvd. */
static void divergent_steps(void **state) {
  (void)state;
  GUARD(180);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 25u);
  char dir[512], cfg[1024];
  make_dir("stepdiv", dir, sizeof dir);
  ins_context ctx;
  assert_int_equal(make(skin_cfg(cfg, sizeof cfg, dir), &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  struct {
    int64_t step_add; /* rank r passes step + r * step_add */
    double time;      /* on the ranks in `who` */
    int who;          /* -1 every rank, else that rank */
    bool refuse;
  } cases[] = {
      {1, 0.0, -1, true}, {7, 0.0, -1, true},      {0, NAN, -1, true},
      {0, INFINITY, -1, true}, {0, -INFINITY, -1, true}, {0, NAN, 1, true},
  };
  int n = (int)(sizeof cases / sizeof cases[0]), run = 0, survived = 0;
  int64_t s = 1;
  for (int c = 0; c < n; c++) {
    bool refuse = cases[c].refuse &&
                  (cases[c].step_add == 0 || size > 1) && (cases[c].who < size);
    int64_t mystep = s + rank * cases[c].step_add;
    double t = 0.1 * (double)s;
    if (cases[c].step_add == 0 && (cases[c].who < 0 || cases[c].who == rank)) t = cases[c].time;
    if (cases[c].who >= size) refuse = false;
    ins_status st = ins_execute(ctx, mystep, t);
    bool all_failed, ok = agreed(st, &all_failed);
    if (refuse)
      ok = ok && all_failed && (st == INS_ERR_ARG || st == INS_ERR_REMOTE) &&
           (strstr(ins_last_error(ctx), "step") || strstr(ins_last_error(ctx), "time"));
    else
      ok = ok && !all_failed;
    if (!ok)
      fprintf(stderr, "rank %d: divergent steps case %d: %s '%s'\n", rank, c,
              ins_status_string(st), ins_last_error(ctx));
    s += 1 + (int64_t)size * 8;
    /* a good step after it works */
    st = ins_execute(ctx, s, 0.1 * (double)s);
    ok = ok && st == INS_OK;
    s++;
    run++;
    survived += !any(!ok);
  }
  ins_context_destroy(&ctx);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    /* every .pvtp names pieces that exist; the .pvd has no non-finite time */
    char sub[700];
    snprintf(sub, sizeof sub, "%s/skin", dir);
    DIR *dd = opendir(sub);
    assert_non_null(dd);
    struct dirent *de;
    while ((de = readdir(dd)) != NULL) {
      long long st;
      if (sscanf(de->d_name, "skin_s%8lld.pvtp", &st) == 1 && strstr(de->d_name, ".pvtp") &&
          !step_complete(dir, "skin", st))
        fail_msg("%s names pieces that do not exist", de->d_name);
    }
    closedir(dd);
    char pvd[700];
    snprintf(pvd, sizeof pvd, "%s/skin.pvd", dir);
    long len;
    char *t = slurp(pvd, &len);
    assert_non_null(t);
    if (strstr(t, "nan") || strstr(t, "inf")) fail_msg("non-finite time in the .pvd:\n%s", t);
    free(t);
  }
  if (report && rank == 0)
    printf("REPORT divergent_steps ranks=%d run=%d survived=%d\n", size, run, survived);
  hm_free(&m);
  alarm(0);
  if (survived != run) fail_msg("divergent steps: %d of %d cases survived", survived, run);
}

/* Family "divergent meshes": one rank describes a different mesh (none at
 * all, an extra block, a block of another type under the same id, a missing
 * field, a node count whose bytes overflow); every extract type that talks
 * to other ranks runs.  No hang, every rank returns the same kind of status
 * (all OK or all failed), and a case that is an error is an error on every
 * rank. */
static void divergent_meshes(void **state) {
  (void)state;
  GUARD(300);
  char dir[512], cfg[4096];
  make_dir("meshdiv", dir, sizeof dir);
  hm_config(cfg, sizeof cfg, dir, 3, false);
  enum { C_NONE, C_EXTRA_BLOCK, C_OTHER_TYPE, C_NO_FIELD, C_HUGE, C_N };
  const char *names[C_N] = {"no mesh", "extra block", "other type", "no field", "huge count"};
  int run = 0, survived = 0;
  int who = size - 1;
  for (int c = 0; c < C_N; c++) {
    hm m;
    hm_make(&m, 4, 3, 2, size, rank, 31u);
    ins_context ctx;
    assert_int_equal(make(cfg, &ctx), INS_OK);
    int64_t conn4[4] = {0, 1, 2, 3};
    int b;
    if (rank != who || c == C_EXTRA_BLOCK || c == C_HUGE) {
      assert_int_equal(hm_describe(ctx, &m), INS_OK);
    }
    if (rank == who) {
      if (c == C_EXTRA_BLOCK && m.nn >= 4)
        assert_int_equal(ins_mesh_add_block(ctx, 99, INS_QUAD4, 1, INS_INT64, conn4, 0, &b), INS_OK);
      if (c == C_OTHER_TYPE) {
        ins_mesh_set_coords(ctx, m.nn, INS_FLOAT64, m.xyz);
        ins_mesh_set_global_node_ids(ctx, INS_INT64, m.gid);
        ins_mesh_add_block(ctx, 1, INS_QUAD4, m.nshell, INS_INT32, m.sconn, 1, &b);
        ins_mesh_add_side_set(ctx, "bottom", b, 0, m.side);
        ins_field_nodal(ctx, "p", INS_SCALAR, INS_FLOAT64, m.p);
        ins_field_nodal(ctx, "velocity", INS_VECTOR, INS_FLOAT64, m.vel);
      }
      if (c == C_NO_FIELD) {
        ins_mesh_set_coords(ctx, m.nn, INS_FLOAT64, m.xyz);
        ins_mesh_set_global_node_ids(ctx, INS_INT64, m.gid);
        ins_mesh_add_block(ctx, 1, INS_HEX8, m.nhex, INS_INT64, m.hconn, 0, &m.hblk);
        ins_mesh_add_side_set(ctx, "bottom", m.hblk, m.nside, m.side);
        ins_field_nodal(ctx, "velocity", INS_VECTOR, INS_FLOAT64, m.vel);
      }
      if (c == C_HUGE) ins_mesh_set_coords(ctx, (int64_t)1 << 61, INS_FLOAT64, m.xyz);
    }
    bool ok = true;
    for (int s = 0; s < 3; s++) {
      ins_status st = ins_execute(ctx, s, 0.1 * s);
      bool all_failed;
      if (!agreed(st, &all_failed)) {
        ok = false;
        fprintf(stderr, "rank %d: divergent mesh '%s' step %d: ranks disagree (%s)\n", rank,
                names[c], s, ins_status_string(st));
      }
      bool must_fail = size > 1 && (c == C_OTHER_TYPE || c == C_NO_FIELD);
      if (must_fail && s == 0 && !all_failed) {
        ok = false;
        fprintf(stderr, "rank %d: divergent mesh '%s' accepted\n", rank, names[c]);
      }
    }
    ins_context_destroy(&ctx);
    hm_free(&m);
    run++;
    survived += !any(!ok);
  }
  if (report && rank == 0)
    printf("REPORT divergent_meshes ranks=%d run=%d survived=%d\n", size, run, survived);
  alarm(0);
  if (survived != run) fail_msg("divergent meshes: %d of %d cases survived", survived, run);
}

/* ------------------------------------------------------------ item 9 */

static void fifo_config(void **state) {
  (void)state;
  GUARD(30);
  char path[600];
  snprintf(path, sizeof path, "%s/fifo_%d.yaml", root, rank);
  unlink(path);
  assert_int_equal(mkfifo(path, 0600), 0);
  ins_context ctx = NULL;
  ins_status st = ins_context_create(MPI_COMM_WORLD, path, &ctx);
  if (st != INS_ERR_CONFIG || !strstr(ins_last_error(ctx), "regular file"))
    fail_msg("FIFO as config: %s '%s'", ins_status_string(st), ins_last_error(ctx));
  ins_context_destroy(&ctx);
  unlink(path);
  alarm(0);
}

static void probes_outside_warned(void **state) {
  (void)state;
  GUARD(60);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 33u);
  char dir[512], cfg[1024];
  make_dir("probeout", dir, sizeof dir);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, threads: 1}\n"
           "extracts:\n"
           "  probe: {type: probes, fields: [p], points: [[1.0, 0.7, 0.5], [50, 50, 50]]}\n",
           dir);
  ins_context ctx;
  assert_int_equal(make(cfg, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  capture cap;
  if (rank == 0) cap_begin(&cap, dir, "probe");
  for (int s = 0; s < 3; s++) assert_int_equal(ins_execute(ctx, s, 0.1 * s), INS_OK);
  if (rank == 0) {
    char *t = cap_end(&cap);
    if (count_of(t, "outside the mesh") != 1 || !strstr(t, "50"))
      fail_msg("probe outside the mesh: stderr '%s'", t);
    free(t);
  }
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

static void mesh_calls_after_commit(void **state) {
  (void)state;
  GUARD(60);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 35u);
  ins_context ctx;
  assert_int_equal(ins_context_create(MPI_COMM_WORLD, NULL, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
  ins_status st = ins_block_set_material(ctx, m.hblk, 7);
  if (st != INS_ERR_STATE) fail_msg("ins_block_set_material after the commit: %s", ins_status_string(st));
  int32_t mats[1] = {1};
  st = ins_block_set_materials(ctx, m.hblk, INS_INT32, mats);
  if (st != INS_ERR_STATE) fail_msg("ins_block_set_materials after the commit: %s", ins_status_string(st));
  st = ins_block_set_global_elem_ids(ctx, m.hblk, INS_INT64, m.hgid);
  if (st != INS_ERR_STATE) fail_msg("ins_block_set_global_elem_ids after the commit: %s", ins_status_string(st));
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

static void execute_without_mesh(void **state) {
  (void)state;
  GUARD(60);
  char dir[512], cfg[1024];
  make_dir("nomesh", dir, sizeof dir);
  snprintf(cfg, sizeof cfg, "output: {dir: %s, threads: 1}\nextracts:\n  skin: {type: surface}\n",
           dir);
  ins_context ctx;
  assert_int_equal(make(cfg, &ctx), INS_OK);
  ins_status st = ins_execute(ctx, 0, 0.0);
  bool all_failed;
  if (!agreed(st, &all_failed) || !all_failed || st != INS_ERR_STATE ||
      !strstr(ins_last_error(ctx), "mesh"))
    fail_msg("ins_execute before any mesh: %s '%s'", ins_status_string(st), ins_last_error(ctx));
  /* described afterwards, the mesh commits */
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 37u);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  st = ins_execute(ctx, 1, 0.1);
  if (st != INS_OK) fail_msg("after describing the mesh: %s", ins_last_error(ctx));
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

static void video_and_png_fail_together(void **state) {
  (void)state;
#ifndef INS_HAVE_VIDEO
  skip();
#endif
  GUARD(180);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 39u);
  char dir[512], cfg[2048];
  make_dir("vidpng", dir, sizeof dir);
  video_cfg(cfg, sizeof cfg, dir, ", {type: png, path: 'f/v_%04d.png'}");
  ins_context ctx;
  assert_int_equal(make(cfg, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  bool png = false, mp4 = false;
  full_disk d = {.all = true};
  ins_io_hooks h = {disk_hook, &d};
  for (int s = 0; s < 24; s++) { /* the movie writes a fragment every 5 frames */
    if (s == 3) ins__io_set_hooks(&h);
    if (s == 16) ins__io_set_hooks(NULL);
    hm_activity(&m, s);
    ins_status st = ins_execute(ctx, s, 0.1 * s);
    if (st != INS_OK && rank == 0) {
      png |= strstr(ins_last_error(ctx), ".png") != NULL;
      mp4 |= strstr(ins_last_error(ctx), "movie.mp4") != NULL;
    }
  }
  char msg[1100] = "";
  ins_context_destroy_ex(&ctx, msg, sizeof msg);
  if (rank == 0) {
    mp4 |= strstr(msg, "movie.mp4") != NULL;
    if (!png || !mp4)
      fail_msg("disk full under a PNG and a video recorder: png reported %d, video reported %d",
               png, mp4);
  }
  hm_free(&m);
  alarm(0);
}

static void steps_backwards_warned(void **state) {
  (void)state;
  GUARD(60);
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 41u);
  char dir[512], cfg[1024];
  make_dir("backwards", dir, sizeof dir);
  ins_context ctx;
  assert_int_equal(make(skin_cfg(cfg, sizeof cfg, dir), &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  capture cap;
  if (rank == 0) cap_begin(&cap, dir, "back");
  const int64_t steps[] = {0, 1, 2, 2, 1, 3, 4};
  for (int i = 0; i < 7; i++) assert_int_equal(ins_execute(ctx, steps[i], 0.1 * i), INS_OK);
  if (rank == 0) {
    char *t = cap_end(&cap);
    if (!strstr(t, "step 2") || !strstr(t, "repeated") || !strstr(t, "step 1") ||
        !strstr(t, "earlier"))
      fail_msg("repeated and decreasing steps: stderr '%s'", t);
    free(t);
  }
  ins_context_destroy(&ctx);
  hm_free(&m);
  alarm(0);
}

/* ------------------------------------------------------------ after MPI_Finalize */

static int after_finalize(ins_context ctx) {
  int bad = 0;
  ins_status st = ins_execute(ctx, 5, 0.5);
  if (st != INS_ERR_STATE) {
    fprintf(stderr, "rank %d: ins_execute after MPI_Finalize: %s\n", rank, ins_status_string(st));
    bad = 1;
  }
  st = ins_context_destroy(&ctx);
  if (st != INS_ERR_STATE || ctx) {
    fprintf(stderr, "rank %d: ins_context_destroy after MPI_Finalize: %s\n", rank,
            ins_status_string(st));
    bad = 1;
  }
  ins_context c2 = NULL;
  st = ins_context_create(MPI_COMM_WORLD, NULL, &c2);
  if (st != INS_ERR_STATE) {
    fprintf(stderr, "rank %d: ins_context_create after MPI_Finalize: %s\n", rank,
            ins_status_string(st));
    bad = 1;
  }
  ins_context_destroy(&c2);
  if (!bad) printf("rank %d: calls after MPI_Finalize: INS_ERR_STATE, no abort\n", rank);
  return bad;
}

int main(int argc, char **argv) {
  signal(SIGALRM, on_alarm);
  signal(SIGXFSZ, SIG_IGN);
  /* item 2: before MPI_Init, in a child (an abort there must not end the test) */
  if (!getenv("HARDEN_FILTER") || strstr(getenv("HARDEN_FILTER"), "mpi")) {
    pid_t pid = fork();
    if (pid == 0) {
      alarm(20);
      ins_context c = NULL;
      ins_status st = ins_context_create(MPI_COMM_WORLD, NULL, &c);
      ins_context_destroy(&c);
      _exit(100 + (int)st);
    }
    int ws = 0;
    if (pid > 0 && waitpid(pid, &ws, 0) == pid && WIFEXITED(ws) && WEXITSTATUS(ws) >= 100)
      pre_init_status = WEXITSTATUS(ws) - 100;
  }
  int provided = 0;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_MULTIPLE, &provided);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  report = getenv("HARDEN_REPORT") != NULL;
  long pid = (long)getpid();
  MPI_Bcast(&pid, 1, MPI_LONG, 0, MPI_COMM_WORLD);
  struct stat sb;
  const char *base = stat("/dev/shm", &sb) == 0 && S_ISDIR(sb.st_mode) && access("/dev/shm", W_OK) == 0
                         ? "/dev/shm/"
                         : "";
  snprintf(root, sizeof root, "%stest_hardening2_out_np%d_%ld", base, size, pid);
  if (rank == 0) mkdir(root, 0755);
  MPI_Barrier(MPI_COMM_WORLD);
  if (getenv("HARDEN_FILTER")) cmocka_set_test_filter(getenv("HARDEN_FILTER"));
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(divergent_configs),
      cmocka_unit_test(mpi_guards),
      cmocka_unit_test(connectivity_changed_after_commit),
      cmocka_unit_test(connectivity_changed_large_mesh),
      cmocka_unit_test(counts_overflow),
      cmocka_unit_test(nonfinite_coords_after_commit),
      cmocka_unit_test(video_playable_while_running),
      cmocka_unit_test(video_disk_full_reported),
      cmocka_unit_test(destroy_message_and_complete_index),
      cmocka_unit_test(disk_fills_then_clears),
      cmocka_unit_test(probe_rows_whole),
      cmocka_unit_test(divergent_steps),
      cmocka_unit_test(divergent_meshes),
      cmocka_unit_test(fifo_config),
      cmocka_unit_test(probes_outside_warned),
      cmocka_unit_test(mesh_calls_after_commit),
      cmocka_unit_test(execute_without_mesh),
      cmocka_unit_test(video_and_png_fail_together),
      cmocka_unit_test(steps_backwards_warned),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rc == 0 && rank == 0) hm_rmtree(root);
  /* item 2: after MPI_Finalize, calls return INS_ERR_STATE */
  bool post = !getenv("HARDEN_FILTER") || strstr(getenv("HARDEN_FILTER"), "mpi");
  ins_context late = NULL;
  if (post && ins_context_create(MPI_COMM_WORLD, NULL, &late) != INS_OK) rc = 1;
  MPI_Finalize();
  if (post) {
    alarm(30);
    cur_test = "after_finalize";
    rc |= after_finalize(late);
  }
  return rc;
}
