/* Failure injection over the whole library (issue 7, items 1-3 and 5).
 *
 * Allocation failures: through the allocator seam (ins__alloc_fail_at), the
 * 1st, 2nd, ... allocation of context creation (with the mesh description),
 * of the first step (mesh commit, every extract type, a scene with a PNG
 * recorder) and of later steps fails in turn, on one rank (the last), until
 * the call completes without reaching the failing allocation.  Each time:
 * no crash, every rank returns an error in that call (INS_ERR_NOMEM on the
 * failing rank, INS_ERR_REMOTE or INS_ERR_NOMEM elsewhere), the next steps
 * succeed and give the geometry of an undisturbed run, and after destroy the
 * live bytes of the seam are back to where they were (ASan checks the rest).
 *
 * I/O failures: through the I/O seam (ins__io_set_hooks), every open, write,
 * fsync, close and rename of one step fails in turn with ENOSPC, EDQUOT, EIO,
 * and is interrupted once (EINTR: retried) or cut short (continued).  Each
 * failure: an INS_ERR_IO naming the errno on the failing rank, no temporary
 * left, no file of that step under the failing final name, every earlier
 * file and the .pvd of the failing extract byte-identical; EINTR and short
 * writes change nothing.  Then a disk-full period of three steps, after which
 * the run recovers: the .pvd files list the steps before and after it.
 *
 * A mini soak: 300 steps with every extract, live bytes of the seam after
 * step 100 equal those after step 300 (apart from the probes' time history).
 *
 * Figures (allocations tried, I/O operations failed) are printed with
 * HARDEN_REPORT=1 for docs/reliability.md. */
#include "alloc.h"
#include "io.h"
#include "context.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <dirent.h>
#include <errno.h>
#include <sys/stat.h>
#include <unistd.h>

#include "harden_util.h"

static int rank, size;
static char root[256];
static bool report, full, light; /* light: several ranks, a sample only */

enum { NX = 4, NY = 3, NZ = 2 };

static const char *const stateless[] = {"skin", "iso", "cut", "thr", "edges",
                                        "ref",  "mat", "grid", "stream", NULL};

static void make_dir(const char *sub, char *dir, size_t n) {
  snprintf(dir, n, "%s/%s", root, sub);
  if (rank == 0) hm_rmtree(dir);
  MPI_Barrier(MPI_COMM_WORLD);
}

/* overlap: output.overlap: true added to the output map */
static ins_context make_ctx_ext(hm *m, const char *dir, int maxf, bool scene, bool overlap) {
  char cfg[4096], cfg2[4200];
  hm_config(cfg, sizeof cfg, dir, maxf, scene);
  const char *out = strstr(cfg, "output: {");
  assert_non_null(out);
  snprintf(cfg2, sizeof cfg2, "%.*soutput: {%s%s", (int)(out - cfg), cfg,
           overlap ? "overlap: true, " : "", out + 9);
  ins_options o = {0};
  o.config_text = cfg2;
  ins_context ctx;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(ctx));
  st = hm_describe(ctx, m);
  if (st != INS_OK) fail_msg("describe: %s", ins_last_error(ctx));
  return ctx;
}

static ins_context make_ctx(hm *m, const char *dir, int maxf, bool scene) {
  return make_ctx_ext(m, dir, maxf, scene, false);
}

static void step_ok(ins_context ctx, hm *m, int64_t s) {
  hm_activity(m, s);
  ins_status st = ins_execute(ctx, s, 0.1 * (double)s);
  if (st != INS_OK) fail_msg("step %lld: %s", (long long)s, ins_last_error(ctx));
}

/* Every stateless extract of a equals that of b. */
static void same_geometry(ins_context a, ins_context b, const char *what, long n) {
  for (int i = 0; stateless[i]; i++) {
    ins_extract *ea = hm_extract(a, stateless[i]), *eb = hm_extract(b, stateless[i]);
    assert_non_null(ea);
    assert_non_null(eb);
    hm_figs fa = hm_figures(&ea->pd, MPI_COMM_WORLD), fb = hm_figures(&eb->pd, MPI_COMM_WORLD);
    if (!hm_figs_equal(fa, fb))
      fail_msg("%s n=%ld: extract %s has %g/%g/%g cells, area %g, length %g; undisturbed %g/%g/%g, "
               "%g, %g",
               what, n, stateless[i], fa.verts, fa.lines, fa.polys, fa.area, fa.length, fb.verts,
               fb.lines, fb.polys, fb.area, fb.length);
  }
}

/* Statuses of a collective call after an injected failure on rank `target`:
 * all fail or none; the target reports `own`, the others INS_ERR_REMOTE (or
 * their own error). */
static void check_agreed(ins_status st, bool fired_any, int target, ins_status own,
                         const char *what, long n) {
  int mine = st != INS_OK, all_min, all_max;
  MPI_Allreduce(&mine, &all_min, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  MPI_Allreduce(&mine, &all_max, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (all_min != all_max) fail_msg("%s n=%ld: ranks disagree (rank %d: %d)", what, n, rank, st);
  if (!fired_any) return;
  if (!all_max) fail_msg("%s n=%ld: the injected failure was not reported", what, n);
  if (rank == target && st != own)
    fail_msg("%s n=%ld: status %s, expected %s", what, n, ins_status_string(st),
             ins_status_string(own));
  if (rank != target && st != INS_ERR_REMOTE && st != own)
    fail_msg("%s n=%ld: status %s on a rank without failure", what, n, ins_status_string(st));
}

static bool any(bool b) {
  int v = b, all;
  MPI_Allreduce(&v, &all, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  return all != 0;
}

/* ------------------------------------------------------------ allocation */

/* The failure points tried: every one with HARDEN_FULL=1 (scripts, docs);
 * in the suite the first 12 and an even sample of the rest (more at one rank
 * than at several, where each step is slow on two cores). */
static long next_n(long n, long total) {
  if (full || n < (light ? 2 : 12)) return n + 1;
  long k = light ? 3 : 30, stride = total / k > 1 ? total / k : 1;
  long nx = n + stride;
  return nx > total && n < total ? total : nx;
}

/* Fail allocation n of context creation + mesh description on the last rank
 * (every n: creation alone is cheap); the context that was made in the end
 * runs a step. */
static void alloc_fail_creation(void **state) {
  (void)state;
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 3u);
  char dir[512], cfg[4096];
  make_dir("create", dir, sizeof dir);
  hm_config(cfg, sizeof cfg, dir, 3, true);
  ins_options o = {0};
  o.config_text = cfg;
  const int target = size - 1;
  long total = 0; /* a clean creation's allocations, for the sample */
  {
    long c0 = ins__alloc_count();
    ins_context ctx = NULL;
    assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
    assert_int_equal(hm_describe(ctx, &m), INS_OK);
    total = ins__alloc_count() - c0;
    ins_context_destroy(&ctx);
    MPI_Bcast(&total, 1, MPI_LONG, target, MPI_COMM_WORLD);
  }
  long n = 1, tried = 0;
  for (;; n = light ? next_n(n, total) : n + 1) {
    int64_t base = ins__alloc_live_bytes();
    long c0 = ins__alloc_count();
    if (rank == target) ins__alloc_fail_at(n);
    ins_context ctx = NULL;
    ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx);
    bool fired = rank == target && ins__alloc_count() - c0 >= n;
    check_agreed(st, any(fired), target, INS_ERR_NOMEM, "creation", n);
    ins_status ds = INS_OK;
    if (st == INS_OK) ds = hm_describe(ctx, &m);
    fired = rank == target && ins__alloc_count() - c0 >= n;
    ins__alloc_fail_at(0);
    if (fired && st == INS_OK && ds != INS_ERR_NOMEM)
      fail_msg("creation n=%ld: mesh description returned %s", n, ins_status_string(ds));
    if (!fired && ds != INS_OK) fail_msg("describe: %s", ins_last_error(ctx));
    bool done = !any(fired);
    if (done) step_ok(ctx, &m, 0);
    ins_context_destroy(&ctx);
    assert_null(ctx);
    if (ins__alloc_live_bytes() != base)
      fail_msg("creation n=%ld: %lld bytes leaked", n, (long long)(ins__alloc_live_bytes() - base));
    tried++;
    if (done) break;
  }
  if (n <= total) fail_msg("creation completed at n=%ld of %ld allocations", n, total);
  if (report && rank == 0)
    printf("REPORT alloc_creation ranks=%d allocations=%ld failure_points_tried=%ld\n", size, total,
           tried - 1);
  hm_free(&m);
}

/* Allocations made by the last rank in the first step of a fresh context. */
static long first_step_allocs(hm *m, const char *dir) {
  ins_context ctx = make_ctx(m, dir, 1000000, true);
  hm_activity(m, 0);
  long c0 = ins__alloc_count();
  step_ok(ctx, m, 0);
  long c = ins__alloc_count() - c0;
  ins_context_destroy(&ctx);
  MPI_Bcast(&c, 1, MPI_LONG, size - 1, MPI_COMM_WORLD);
  return c;
}

/* Fail allocation n of the first step (commit, every extract, the scene);
 * the next step must give the geometry of an undisturbed run. */
static void alloc_fail_first_step(void **state) {
  (void)state;
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 5u);
  char dir[512], rdir[512];
  make_dir("first", dir, sizeof dir);
  make_dir("first_ref", rdir, sizeof rdir);
  ins_context ref = make_ctx(&m, rdir, 1000000, false);
  for (int s = 0; s < 2; s++) step_ok(ref, &m, s);
  long total = first_step_allocs(&m, dir);
  const int target = size - 1;
  long n = 1, tried = 0;
  for (;; n = next_n(n, total)) {
    int64_t base = ins__alloc_live_bytes();
    ins_context ctx = make_ctx(&m, dir, 1000000, true);
    hm_activity(&m, 0);
    long c0 = ins__alloc_count();
    if (rank == target) ins__alloc_fail_at(n);
    ins_status st = ins_execute(ctx, 0, 0.0);
    bool fired = rank == target && ins__alloc_count() - c0 >= n;
    ins__alloc_fail_at(0);
    bool fired_any = any(fired);
    check_agreed(st, fired_any, target, INS_ERR_NOMEM, "first step", n);
    step_ok(ctx, &m, 1);
    same_geometry(ctx, ref, "first step", n);
    ins_context_destroy(&ctx);
    if (ins__alloc_live_bytes() != base)
      fail_msg("first step n=%ld: %lld bytes leaked", n, (long long)(ins__alloc_live_bytes() - base));
    tried++;
    if (!fired_any) break;
  }
  if (n <= total) fail_msg("the first step completed at n=%ld of %ld allocations", n, total);
  ins_context_destroy(&ref);
  if (report && rank == 0)
    printf("REPORT alloc_first_step ranks=%d allocations=%ld failure_points_tried=%ld\n", size,
           total, tried - 1);
  hm_free(&m);
}

/* Fail allocation n of a later step (elements failing and reviving), in one
 * context: the step after must equal the undisturbed run. */
static void alloc_fail_later_steps(void **state) {
  (void)state;
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 9u);
  char dir[512], rdir[512];
  make_dir("later", dir, sizeof dir);
  make_dir("later_ref", rdir, sizeof rdir);
  int64_t base = ins__alloc_live_bytes();
  ins_context ref = make_ctx(&m, rdir, 1000000, false);
  ins_context ctx = make_ctx(&m, dir, 1000000, true);
  step_ok(ref, &m, 0);
  step_ok(ctx, &m, 0);
  const int target = size - 1;
  long n = 1, tried = 0, total = 0;
  int64_t s = 1;
  for (;; n = next_n(n, total), s += 2) {
    hm_activity(&m, s);
    long c0 = ins__alloc_count();
    if (rank == target) ins__alloc_fail_at(n);
    ins_status st = ins_execute(ctx, s, 0.1 * (double)s);
    long used = ins__alloc_count() - c0;
    bool fired = rank == target && used >= n;
    ins__alloc_fail_at(0);
    bool fired_any = any(fired);
    check_agreed(st, fired_any, target, INS_ERR_NOMEM, "later step", n);
    step_ok(ref, &m, s);
    step_ok(ctx, &m, s + 1);
    step_ok(ref, &m, s + 1);
    same_geometry(ctx, ref, "later step", n);
    if (n == 1) { /* a clean step's allocations, for the sample */
      step_ok(ctx, &m, s + 2);
      step_ok(ref, &m, s + 2);
      total = ins__alloc_count();
      step_ok(ctx, &m, s + 3);
      total = ins__alloc_count() - total;
      step_ok(ref, &m, s + 3);
      MPI_Bcast(&total, 1, MPI_LONG, target, MPI_COMM_WORLD);
      s += 2;
    }
    tried++;
    if (!fired_any) break;
  }
  ins_context_destroy(&ctx);
  ins_context_destroy(&ref);
  if (ins__alloc_live_bytes() != base)
    fail_msg("later steps: %lld bytes leaked", (long long)(ins__alloc_live_bytes() - base));
  if (report && rank == 0)
    printf("REPORT alloc_later_steps ranks=%d allocations_per_step=%ld failure_points_tried=%ld\n",
           size, total, tried - 1);
  hm_free(&m);
}

/* The same with output.overlap: the step runs on the library's output thread,
 * so the failure of step s comes back from a later call.  Fail allocation n
 * (counted over the caller's copy, the output thread and the writer thread)
 * of step s on the last rank; wait (ins_get_stats); steps s+1 and s+2 then
 * return the failure on every rank (step s+1's call: a failure on the output
 * thread; step s+2's: one on the writer thread, which the output thread learns
 * at step s+1), the same way on all ranks, and from step s+3 on the geometry
 * is that of the undisturbed synchronous run. */
static void alloc_fail_overlapped_steps(void **state) {
  (void)state;
  int level = 0;
  MPI_Query_thread(&level);
  if (level < MPI_THREAD_MULTIPLE) skip();
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 9u);
  char dir[512], rdir[512];
  make_dir("overlap", dir, sizeof dir);
  make_dir("overlap_ref", rdir, sizeof rdir);
  int64_t base = ins__alloc_live_bytes();
  ins_context ref = make_ctx(&m, rdir, 1000000, false);
  ins_context ctx = make_ctx_ext(&m, dir, 1000000, true, true);
  ins_stats stats;
  step_ok(ref, &m, 0);
  step_ok(ctx, &m, 0);
  const int target = size - 1;
  long n = 1, tried = 0, total = 0;
  int64_t s = 1;
  for (;; n = next_n(n, total), s += 4) {
    hm_activity(&m, s);
    assert_int_equal(ins_get_stats(ctx, &stats), INS_OK); /* nothing in flight */
    long c0 = ins__alloc_count();
    if (rank == target) ins__alloc_fail_at(n);
    ins_status st0 = ins_execute(ctx, s, 0.1 * (double)s);
    assert_int_equal(ins_get_stats(ctx, &stats), INS_OK); /* waits for both threads */
    long used = ins__alloc_count() - c0;
    bool fired = rank == target && used >= n;
    ins__alloc_fail_at(0);
    bool fired_any = any(fired);
    if (st0 != INS_OK) fail_msg("overlap n=%ld: step %lld returned %d before it ran", n, (long long)s, (int)st0);
    step_ok(ref, &m, s);
    hm_activity(&m, s + 1);
    ins_status st1 = ins_execute(ctx, s + 1, 0.1 * (double)(s + 1));
    if (st1 != INS_OK && !strstr(ins_last_error(ctx), "(overlapped)"))
      fail_msg("overlap n=%ld: message does not name the step: %s", n, ins_last_error(ctx));
    hm_activity(&m, s + 2);
    ins_status st2 = ins_execute(ctx, s + 2, 0.1 * (double)(s + 2));
    if (st2 != INS_OK && !strstr(ins_last_error(ctx), "(overlapped)"))
      fail_msg("overlap n=%ld: message does not name the step: %s", n, ins_last_error(ctx));
    /* one of the two calls reports it, each the same on every rank */
    check_agreed(st1, false, target, INS_ERR_NOMEM, "overlapped step (next call)", n);
    check_agreed(st2, false, target, INS_ERR_NOMEM, "overlapped step (call after)", n);
    if (fired_any && !any(st1 != INS_OK || st2 != INS_OK))
      fail_msg("overlap n=%ld: the injected failure was not reported", n);
    if (rank == target && (st1 != INS_OK || st2 != INS_OK) &&
        (st1 != INS_OK ? st1 : st2) != INS_ERR_NOMEM)
      fail_msg("overlap n=%ld: status %s on the failing rank", n,
               ins_status_string(st1 != INS_OK ? st1 : st2));
    step_ok(ref, &m, s + 1);
    step_ok(ref, &m, s + 2);
    step_ok(ctx, &m, s + 3);
    step_ok(ref, &m, s + 3);
    assert_int_equal(ins_get_stats(ctx, &stats), INS_OK);
    same_geometry(ctx, ref, "overlapped step", n);
    if (n == 1) { /* a clean step's allocations, for the sample */
      hm_activity(&m, s + 4);
      total = ins__alloc_count();
      step_ok(ctx, &m, s + 4);
      assert_int_equal(ins_get_stats(ctx, &stats), INS_OK);
      total = ins__alloc_count() - total;
      step_ok(ref, &m, s + 4);
      MPI_Bcast(&total, 1, MPI_LONG, target, MPI_COMM_WORLD);
      s += 1;
    }
    tried++;
    if (!fired_any) break;
  }
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  ins_context_destroy(&ref);
  if (ins__alloc_live_bytes() != base)
    fail_msg("overlapped steps: %lld bytes leaked", (long long)(ins__alloc_live_bytes() - base));
  if (report && rank == 0)
    printf("REPORT alloc_overlapped_steps ranks=%d allocations_per_step=%ld failure_points_tried=%ld\n",
           size, total, tried - 1);
  hm_free(&m);
}

/* ------------------------------------------------------------ I/O */

enum { M_ENOSPC, M_EDQUOT, M_EIO, M_SHORT, M_EINTR, M_N };
static const char *const mode_name[M_N] = {"ENOSPC", "EDQUOT", "EIO", "short write", "EINTR"};
static const int mode_errno[M_N] = {ENOSPC, EDQUOT, EIO, 0, EINTR};
static const char *const io_ops[5] = {"open", "write", "fsync", "close", "rename"};

typedef struct io_inj {
  int op;           /* index into io_ops, -1: count only */
  long nth;         /* fail this attempt; 0: every attempt */
  int mode;
  bool fired;
  char path[1024];  /* final path of the first failed file */
  long count[5];
} io_inj;

static int io_before(void *user, const char *op, const char *path, long nth) {
  io_inj *j = user;
  int k = 0;
  while (k < 5 && strcmp(io_ops[k], op) != 0) k++;
  if (k == 5) return 0;
  j->count[k] = nth;
  if (j->op != k || (j->nth && nth != j->nth)) return 0;
  if (!j->fired) snprintf(j->path, sizeof j->path, "%s", path);
  j->fired = true;
  if (j->mode == M_SHORT) return 5; /* 5 bytes this time; the rest is retried */
  errno = mode_errno[j->mode];
  return -1;
}

/* The files under a directory with their contents. */
typedef struct snap {
  int n, cap;
  char **name;
  char **data;
  long *len;
} snap;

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

static void snap_walk(snap *s, const char *dir, const char *rel) {
  char path[1536];
  snprintf(path, sizeof path, "%s%s%s", dir, rel[0] ? "/" : "", rel);
  DIR *d = opendir(path);
  if (!d) return;
  struct dirent *de;
  while ((de = readdir(d))) {
    if (de->d_name[0] == '.') continue;
    char r[1024], full[2600];
    snprintf(r, sizeof r, "%s%s%s", rel, rel[0] ? "/" : "", de->d_name);
    snprintf(full, sizeof full, "%s/%s", dir, r);
    struct stat sb;
    if (stat(full, &sb) != 0) continue;
    if (S_ISDIR(sb.st_mode)) {
      snap_walk(s, dir, r);
      continue;
    }
    if (s->n == s->cap) {
      s->cap = s->cap ? 2 * s->cap : 64;
      s->name = realloc(s->name, (size_t)s->cap * sizeof *s->name);
      s->data = realloc(s->data, (size_t)s->cap * sizeof *s->data);
      s->len = realloc(s->len, (size_t)s->cap * sizeof *s->len);
    }
    s->name[s->n] = strdup(r);
    s->data[s->n] = slurp(full, &s->len[s->n]);
    s->n++;
  }
  closedir(d);
}

static void snap_free(snap *s) {
  for (int i = 0; i < s->n; i++) free(s->name[i]), free(s->data[i]);
  free(s->name), free(s->data), free(s->len);
  memset(s, 0, sizeof *s);
}

static int snap_find(const snap *s, const char *name) {
  for (int i = 0; i < s->n; i++)
    if (strcmp(s->name[i], name) == 0) return i;
  return -1;
}

/* The extract a file belongs to: "<name>.pvd" or "<name>/...". */
static void owner_of(const char *rel, char *name, size_t n) {
  snprintf(name, n, "%s", rel);
  char *p = strchr(name, '/');
  if (p) *p = 0;
  else if ((p = strstr(name, ".pvd")) != NULL) *p = 0;
}

static bool ends_with(const char *s, const char *t) {
  size_t a = strlen(s), b = strlen(t);
  return a >= b && strcmp(s + a - b, t) == 0;
}

/* After a step where `failed` (relative final path, "" when nothing failed)
 * could not be written: nothing half-written, earlier files unchanged. */
static void check_files(const char *dir, const snap *before, const char *failed, const char *what) {
  snap after = {0};
  snap_walk(&after, dir, "");
  char owner[1024] = "";
  if (failed[0]) owner_of(failed, owner, sizeof owner);
  for (int i = 0; i < after.n; i++) {
    const char *nm = after.name[i];
    if (strstr(nm, ".tmp.")) fail_msg("%s: temporary file %s left behind", what, nm);
    int j = snap_find(before, nm);
    if (j < 0) {
      if (strcmp(nm, failed) == 0) fail_msg("%s: %s appeared although its write failed", what, nm);
      if ((ends_with(nm, ".vtp") || ends_with(nm, ".pvtp") || ends_with(nm, ".pvd")) &&
          (after.len[i] < 11 || memcmp(after.data[i] + after.len[i] - 11, "</VTKFile>\n", 11) != 0))
        fail_msg("%s: new file %s is incomplete", what, nm);
      if (strcmp(nm, "insitu_scenes.json") == 0 &&
          (after.len[i] < 2 || memcmp(after.data[i] + after.len[i] - 2, "}\n", 2) != 0))
        fail_msg("%s: new file %s is incomplete", what, nm);
      continue;
    }
    bool same = before->len[j] == after.len[i] &&
                memcmp(before->data[j], after.data[i], (size_t)after.len[i]) == 0;
    if (same) continue;
    char o[1024];
    owner_of(nm, o, sizeof o);
    /* indexes rewritten at every step: an extract's .pvd (unless that extract's write failed)
     * and the scenes index (unless its own write failed) */
    bool may_change = ends_with(nm, ".csv") || (ends_with(nm, ".pvd") && strcmp(o, owner) != 0) ||
                      (strcmp(nm, "insitu_scenes.json") == 0 && strcmp(failed, nm) != 0);
    if (!may_change) fail_msg("%s: earlier file %s changed", what, nm);
  }
  for (int j = 0; j < before->n; j++)
    if (snap_find(&after, before->name[j]) < 0)
      fail_msg("%s: earlier file %s disappeared", what, before->name[j]);
  snap_free(&after);
}

static bool pvd_lists(const char *dir, const char *ex, int64_t step) {
  char path[1024], needle[128];
  snprintf(path, sizeof path, "%s/%s.pvd", dir, ex);
  snprintf(needle, sizeof needle, "%s_s%08lld.pvtp", ex, (long long)step);
  long len;
  char *d = slurp(path, &len);
  bool found = d && strstr(d, needle);
  free(d);
  return found;
}

static const char *const vtk_extracts[] = {"skin", "iso",  "cut",   "thr",    "edges", "ref",
                                           "mat",  "grid", "trace", "stream", NULL};

/* Fail each I/O operation of a step in turn, in every mode, on one rank
 * (cycling through the ranks). */
static void io_fail_each_operation(void **state) {
  (void)state;
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 13u);
  char dir[512];
  make_dir("io", dir, sizeof dir);
  ins_context ctx = make_ctx(&m, dir, 1000000, true);
  int64_t s = 0;
  step_ok(ctx, &m, s++);
  io_inj j = {.op = -1};
  ins_io_hooks h = {io_before, &j};
  ins__io_set_hooks(&h);
  step_ok(ctx, &m, s++);
  ins__io_set_hooks(NULL);
  long count[5], maxc[5];
  memcpy(count, j.count, sizeof count);
  MPI_Allreduce(count, maxc, 5, MPI_LONG, MPI_MAX, MPI_COMM_WORLD);
  long injected = 0, recovered = 0;
  int iter = 0;
  for (int op = 0; op < 5; op++)
    for (int mode = 0; mode < M_N; mode++) {
      if (mode == M_SHORT && strcmp(io_ops[op], "write") != 0) continue;
      if (light && (mode == M_EDQUOT || mode == M_EIO || mode == M_SHORT)) continue;
      if (light && (op == 2 || op == 3)) continue; /* several ranks: open, write, rename */
      long ns[3] = {1, maxc[op], (maxc[op] + 1) / 2};
      int nsample = full ? (int)maxc[op] : light ? 1 : 3;
      for (int q = 0; q < nsample; q++) {
        long nth = full ? q + 1 : ns[q];
        if (!full && q > 0 && nth == ns[q - 1]) continue;
        int target = iter++ % size;
        snap before = {0};
        if (rank == 0) snap_walk(&before, dir, "");
        memset(&j, 0, sizeof j);
        j.op = op;
        j.nth = nth;
        j.mode = mode;
        if (rank == target) ins__io_set_hooks(&h);
        hm_activity(&m, s);
        ins_status st = ins_execute(ctx, s, 0.1 * (double)s);
        ins__io_set_hooks(NULL);
        char what[160];
        snprintf(what, sizeof what, "step %lld: %s #%ld fails with %s on rank %d", (long long)s,
                 io_ops[op], nth, mode_name[mode], target);
        bool fired = any(j.fired);
        bool harmless = mode == M_SHORT || mode == M_EINTR;
        if (harmless) {
          if (any(st != INS_OK)) fail_msg("%s: %s", what, ins_last_error(ctx));
        } else {
          check_agreed(st, fired, target, INS_ERR_IO, what, nth);
          if (rank == target && j.fired && !strstr(ins_last_error(ctx), strerror(mode_errno[mode])))
            fail_msg("%s: message '%s' does not name the error", what, ins_last_error(ctx));
          injected += fired;
        }
        /* The failed file's name relative to dir, known on the target rank. */
        char rel[1024] = "";
        if (rank == target && j.fired && !harmless) {
          size_t dl = strlen(dir);
          snprintf(rel, sizeof rel, "%s", strncmp(j.path, dir, dl) == 0 ? j.path + dl + 1 : j.path);
        }
        MPI_Bcast(rel, sizeof rel, MPI_CHAR, target, MPI_COMM_WORLD);
        MPI_Barrier(MPI_COMM_WORLD);
        if (rank == 0) check_files(dir, &before, rel, what);
        snap_free(&before);
        s++;
        step_ok(ctx, &m, s); /* space is back */
        if (rank == 0)
          for (int e = 0; vtk_extracts[e]; e++)
            if (!pvd_lists(dir, vtk_extracts[e], s))
              fail_msg("%s: %s.pvd does not list the next step", what, vtk_extracts[e]);
        recovered++;
        s++;
      }
    }
  ins_context_destroy(&ctx);
  if (report && rank == 0)
    printf("REPORT io_each_op ranks=%d ops_per_step(open,write,fsync,close,rename)=%ld,%ld,%ld,%ld,"
           "%ld failures_injected=%ld steps_recovered=%ld\n",
           size, maxc[0], maxc[1], maxc[2], maxc[3], maxc[4], injected, recovered);
  hm_free(&m);
}

/* A disk that is full for two steps on every rank, then has room again:
 * those steps fail, nothing earlier is touched, and with the default
 * max_failures (3) every extract resumes writing. */
static void io_disk_full_then_recovers(void **state) {
  (void)state;
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 17u);
  char dir[512];
  make_dir("full", dir, sizeof dir);
  ins_context ctx = make_ctx(&m, dir, 3, false);
  for (int64_t s = 0; s < 3; s++) step_ok(ctx, &m, s);
  io_inj j = {.op = 0, .nth = 0, .mode = M_ENOSPC};
  ins_io_hooks h = {io_before, &j};
  for (int round = 0; round < 2; round++) { /* twice: the count restarts after a success */
    int64_t s0 = 3 + 3 * round;
    snap before = {0};
    if (rank == 0) snap_walk(&before, dir, "");
    for (int64_t s = s0; s < s0 + 2; s++) {
      for (int op = 0; op < 5; op++) { /* every operation of every file fails */
        ins__io_set_hooks(&h);
        j.op = op;
        hm_activity(&m, s);
        ins_status st = ins_execute(ctx, s, 0.1 * (double)s);
        ins__io_set_hooks(NULL);
        if (st == INS_OK) fail_msg("step %lld with a full disk (%s) succeeded", (long long)s,
                                   io_ops[op]);
        if (op == 0) break; /* open fails first: the others are never reached */
      }
    }
    MPI_Barrier(MPI_COMM_WORLD);
    if (rank == 0) check_files(dir, &before, "", "disk full");
    snap_free(&before);
    step_ok(ctx, &m, s0 + 2);
    if (rank == 0)
      for (int e = 0; vtk_extracts[e]; e++) {
        if (!pvd_lists(dir, vtk_extracts[e], 2) || !pvd_lists(dir, vtk_extracts[e], s0 + 2) ||
            pvd_lists(dir, vtk_extracts[e], s0) || pvd_lists(dir, vtk_extracts[e], s0 + 1))
          fail_msg("round %d: %s.pvd lists the wrong steps", round, vtk_extracts[e]);
      }
  }
  for (int i = 0; i < ctx->n_extracts; i++) assert_false(ctx->extracts[i].disabled);
  ins_context_destroy(&ctx);
  hm_free(&m);
}

/* ------------------------------------------------------------ agreement */

/* A callback field that fails on one rank at chosen steps. */
typedef struct cb_field {
  const hm *m;
  int fail_rank;
  int64_t *step;     /* current step */
  int64_t from, to;  /* fails for steps in [from, to] ... */
  bool odd_only;     /* ... or at odd steps only */
  long calls;
} cb_field;

static int cb_scalar(void *user, int64_t first, int64_t count, double *out) {
  cb_field *c = user;
  c->calls++;
  bool in = *c->step >= c->from && *c->step <= c->to && (!c->odd_only || *c->step % 2 == 1);
  if (rank == c->fail_rank && in) return 1;
  for (int64_t i = 0; i < count; i++) out[i] = c->m->p[first + i];
  return 0;
}

static int cb_vector(void *user, int64_t first, int64_t count, double *out) {
  cb_field *c = user;
  bool in = *c->step >= c->from && *c->step <= c->to && (!c->odd_only || *c->step % 2 == 1);
  if (rank == c->fail_rank && in) return 1;
  memcpy(out, c->m->vel + 3 * first, (size_t)(3 * count) * sizeof(double));
  return 0;
}

/* The statuses of all ranks at one step. */
static void statuses(ins_status st, int *all) {
  int mine = (int)st;
  MPI_Allgather(&mine, 1, MPI_INT, all, 1, MPI_INT, MPI_COMM_WORLD);
}

/* One rank fails inside a local phase (a callback field of an isosurface) and
 * inside a collective one (the velocity of particles, which exchange
 * particles between ranks): every rank returns an error in that step, the
 * failing rank INS_ERR_FIELD and the others INS_ERR_REMOTE naming it; the
 * next step runs and gives the undisturbed geometry. */
static void one_rank_fails_all_agree(void **state) {
  (void)state;
  hm m;
  hm_make(&m, 6, 3, 2, size, rank, 19u);
  char dir[512], cfg[2048];
  make_dir("agree", dir, sizeof dir);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, max_failures: 3, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface}\n"
           "  iso: {type: isosurface, field: q, values: [1.1]}\n"
           "  trace: {type: particles, velocity: w, seeds: {points: [[0.3, 0.7, 0.5], "
           "[1.7, 0.4, 0.5]]}, release_every: 0.2, releases: 3}\n",
           dir);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  int64_t step = 0;
  int fail_rank = size > 1 ? 1 : 0;
  cb_field q = {&m, fail_rank, &step, 1, 1000, true, 0};
  cb_field w = {&m, fail_rank, &step, 6, 6, false, 0};
  assert_int_equal(ins_field_nodal_callback(ctx, "q", INS_SCALAR, cb_scalar, &q), INS_OK);
  assert_int_equal(ins_field_nodal_callback(ctx, "w", INS_VECTOR, cb_vector, &w), INS_OK);
  int all[64];
  double area0 = 0;
  for (step = 0; step < 12; step++) {
    ins_status st = ins_execute(ctx, step, 0.1 * (double)step);
    statuses(st, all);
    bool should_fail = step % 2 == 1 || step == 6;
    for (int r = 0; r < size; r++) {
      if (!should_fail && all[r] != INS_OK)
        fail_msg("step %lld: rank %d returned %s", (long long)step, r,
                 ins_status_string((ins_status)all[r]));
      if (should_fail && all[r] != (r == fail_rank ? INS_ERR_FIELD : INS_ERR_REMOTE))
        fail_msg("step %lld: rank %d returned %s", (long long)step, r,
                 ins_status_string((ins_status)all[r]));
    }
    if (should_fail && rank != fail_rank) {
      char needle[32];
      snprintf(needle, sizeof needle, "rank %d", fail_rank);
      assert_non_null(strstr(ins_last_error(ctx), needle));
    }
    if (should_fail && rank == fail_rank) assert_non_null(strstr(ins_last_error(ctx), "callback"));
    if (!should_fail) {
      hm_figs f = hm_figures(&hm_extract(ctx, "iso")->pd, MPI_COMM_WORLD);
      if (step == 0) area0 = f.area;
      assert_true(f.polys > 0);
      assert_true(fabs(f.area - area0) < 1e-9); /* q is steady */
    }
  }
  /* Failures at every other step never add up to max_failures in a row. */
  for (int i = 0; i < ctx->n_extracts; i++) assert_false(ctx->extracts[i].disabled);
  ins_context_destroy(&ctx);
  hm_free(&m);
}

/* An extract that keeps failing (on one rank) is switched off on every rank
 * after output.max_failures steps in a row, with one message on stderr; the
 * other extracts go on and later steps succeed. */
static void failing_extract_switched_off(void **state) {
  (void)state;
  hm m;
  hm_make(&m, 4, 3, 2, size, rank, 23u);
  char dir[512], cfg[2048];
  make_dir("off", dir, sizeof dir);
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, max_failures: 4, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface}\n"
           "  iso: {type: isosurface, field: q, values: [1.1]}\n",
           dir);
  ins_options o = {0};
  o.config_text = cfg;
  o.verbose = 1;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  int64_t step = 0;
  int fail_rank = size - 1;
  cb_field q = {&m, fail_rank, &step, 3, 1000000, false, 0};
  assert_int_equal(ins_field_nodal_callback(ctx, "q", INS_SCALAR, cb_scalar, &q), INS_OK);
  /* Capture stderr of rank 0 (where warnings go). */
  char errpath[600];
  snprintf(errpath, sizeof errpath, "%s_stderr_%d.txt", dir, rank);
  fflush(stderr);
  int saved = dup(2);
  FILE *cap = fopen(errpath, "w+");
  assert_non_null(cap);
  dup2(fileno(cap), 2);
  int all[64], failed_steps = 0;
  for (step = 0; step < 12; step++) {
    ins_status st = ins_execute(ctx, step, 0.1 * (double)step);
    statuses(st, all);
    for (int r = 1; r < size; r++)
      if ((all[r] == INS_OK) != (all[0] == INS_OK)) fail_msg("step %lld: ranks disagree", (long long)step);
    failed_steps += all[0] != INS_OK;
    bool expect_fail = step >= 3 && step < 3 + 4;
    if (expect_fail != (st != INS_OK))
      fail_msg("step %lld: %s (%s)", (long long)step, ins_status_string(st), ins_last_error(ctx));
    if (step == 6) assert_non_null(strstr(ins_last_error(ctx), "switched off"));
    if (step < 6) assert_null(strstr(ins_last_error(ctx), "switched off"));
    assert_true(pvd_lists(dir, "skin", step));
  }
  fflush(stderr);
  dup2(saved, 2);
  close(saved);
  long len;
  fclose(cap);
  char *text = slurp(errpath, &len);
  int msgs = 0;
  for (char *p = text; p && (p = strstr(p, "switched off")); p++) msgs++;
  free(text);
  assert_int_equal(failed_steps, 4);
  assert_int_equal(msgs, rank == 0 ? 1 : 0);
  assert_true(hm_extract(ctx, "iso")->disabled);
  assert_false(hm_extract(ctx, "skin")->disabled);
  ins_context_destroy(&ctx);
  hm_free(&m);
}

/* ------------------------------------------------------------ recorders */

/* Fails every I/O operation on frame files (.png, .exr) with ENOSPC. */
static int frames_full(void *user, const char *op, const char *path, long nth) {
  (void)op, (void)nth;
  long *hits = user;
  size_t n = strlen(path);
  if ((n > 4 && strcmp(path + n - 4, ".png") == 0) || (n > 4 && strcmp(path + n - 4, ".exr") == 0)) {
    ++*hits;
    errno = ENOSPC;
    return -1;
  }
  return 0;
}

/* A frame file is whole: PNG signature and IEND chunk at the end; EXR magic. */
static bool frame_whole(const char *path) {
  long len = 0;
  char *d = slurp(path, &len);
  bool ok = false;
  if (d && len > 20) {
    const unsigned char *u = (const unsigned char *)d;
    size_t n = strlen(path);
    if (strcmp(path + n - 4, ".png") == 0)
      ok = memcmp(u, "\x89PNG\r\n\x1a\n", 8) == 0 && memcmp(u + len - 8, "IEND", 4) == 0;
    else
      ok = u[0] == 0x76 && u[1] == 0x2f && u[2] == 0x31 && u[3] == 0x01;
  }
  free(d);
  return ok;
}

/* Image-sequence recorders through a disk-full period (issue 7, item 5):
 * frames 0-2 are written; while every write of a frame file fails (steps 3-5)
 * the first failing step returns INS_ERR_IO on every rank, reported once, the
 * next ones succeed (frames dropped silently); when space returns (step 6)
 * frames resume under their own numbers; frames 0-2 are byte-identical, 3-5
 * absent, no temporary left; the extracts wrote every step meanwhile. */
static void recorder_resumes_after_disk_full(void **state) {
  (void)state;
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 29u);
  char dir[512], cfg[2048];
  make_dir("frames", dir, sizeof dir);
  const char *exts[2] = {"png", "exr"};
#ifdef INS_HAVE_EXR
  const int nrec = 2;
#else
  const int nrec = 1;
#endif
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, max_failures: 2, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p]}\n"
           "scenes:\n"
           "  view:\n"
           "    extracts: [skin]\n"
           "    color_by: {field: p}\n"
           "    image: {width: 32, height: 24}\n"
           "    every: 1\n"
           "    recorders: [{type: png, path: 'f/v_%%04d.png'}%s]\n",
           dir, nrec > 1 ? ", {type: exr, path: 'f/v_%04d.exr'}" : "");
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  assert_int_equal(hm_describe(ctx, &m), INS_OK);
  for (int64_t s = 0; s < 3; s++) step_ok(ctx, &m, s);
  MPI_Barrier(MPI_COMM_WORLD);
  char path[700];
  char *before[2][3] = {{0}};
  long blen[2][3];
  if (rank == 0)
    for (int x = 0; x < nrec; x++)
      for (int k = 0; k < 3; k++) {
        snprintf(path, sizeof path, "%s/f/v_%04d.%s", dir, k, exts[x]);
        before[x][k] = slurp(path, &blen[x][k]);
        if (!before[x][k] || !frame_whole(path)) fail_msg("frame %s not written", path);
      }
  long hits = 0;
  ins_io_hooks h = {frames_full, &hits};
  int all[64];
  for (int64_t s = 3; s < 6; s++) {
    ins__io_set_hooks(&h);
    hm_activity(&m, s);
    ins_status st = ins_execute(ctx, s, 0.1 * (double)s);
    ins__io_set_hooks(NULL);
    statuses(st, all);
    for (int r = 0; r < size; r++) {
      ins_status want = s > 3 ? INS_OK : r == 0 ? INS_ERR_IO : INS_ERR_REMOTE;
      if (all[r] != (int)want)
        fail_msg("disk full, step %lld: rank %d returned %s, expected %s", (long long)s, r,
                 ins_status_string((ins_status)all[r]), ins_status_string(want));
    }
    if (s == 3 && rank == 0) {
      const char *msg = ins_last_error(ctx);
      if (!strstr(msg, strerror(ENOSPC)) || !strstr(msg, "suspended") || !strstr(msg, "v_0003"))
        fail_msg("disk full: message '%s'", msg);
    }
    assert_true(pvd_lists(dir, "skin", s)); /* the extract is not affected */
  }
  if (rank == 0 && hits < 3 * nrec) fail_msg("frame writes failed %ld times, expected >= %d", hits, 3 * nrec);
  for (int64_t s = 6; s < 9; s++) step_ok(ctx, &m, s); /* space is back */
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    for (int x = 0; x < nrec; x++) {
      for (int k = 0; k < 9; k++) {
        snprintf(path, sizeof path, "%s/f/v_%04d.%s", dir, k, exts[x]);
        struct stat sb;
        bool exists = stat(path, &sb) == 0;
        if (k >= 3 && k < 6) {
          if (exists) fail_msg("%s written while the disk was full", path);
          continue;
        }
        if (!exists || !frame_whole(path)) fail_msg("%s missing or torn after space returned", path);
        if (k < 3) {
          long len;
          char *now = slurp(path, &len);
          if (len != blen[x][k] || memcmp(now, before[x][k], (size_t)len) != 0)
            fail_msg("%s changed", path);
          free(now);
          free(before[x][k]);
        }
      }
    }
    char fdir[600];
    snprintf(fdir, sizeof fdir, "%s/f", dir);
    DIR *d = opendir(fdir);
    assert_non_null(d);
    struct dirent *de;
    while ((de = readdir(d)) != NULL)
      if (strstr(de->d_name, ".tmp.")) fail_msg("temporary %s left", de->d_name);
    closedir(d);
  }
  /* A second full period is reported again (once). */
  ins__io_set_hooks(&h);
  ins_status st = ins_execute(ctx, 9, 0.9);
  ins__io_set_hooks(NULL);
  statuses(st, all);
  for (int r = 0; r < size; r++)
    if (all[r] == INS_OK) fail_msg("second disk-full period not reported on rank %d", r);
  step_ok(ctx, &m, 10);
  if (rank == 0) {
    snprintf(path, sizeof path, "%s/f/v_%04d.png", dir, 10);
    if (!frame_whole(path)) fail_msg("%s missing after the second period", path);
  }
  if (report && rank == 0)
    printf("REPORT recorder_resume ranks=%d recorders=%d frame_write_failures=%ld "
           "frames_dropped=3 reported_once=yes resumed=yes\n", size, nrec, hits);
  ins_context_destroy(&ctx);
  hm_free(&m);
}

/* ------------------------------------------------------------ soak */

/* Live bytes flat: what the library holds after step 100 equals what it
 * holds after step 300, apart from what a run must keep: the .pvd index of
 * each extract (a step and a time per output, exact from ex->out_cap) and the
 * probes' time history (2 probes: time + 2 values per step, doubling). */
static int64_t series_bytes(ins_context ctx) {
  int64_t b = 0;
  for (int i = 0; i < ctx->n_extracts; i++) b += ctx->extracts[i].out_cap * 16;
  return b;
}

static void memory_flat(void **state) {
  (void)state;
  if (light) skip(); /* one rank here; scripts/soak.sh measures 2 ranks */
  hm m;
  hm_make(&m, NX, NY, NZ, size, rank, 11u);
  char dir[512];
  make_dir("flat", dir, sizeof dir);
  ins_context ctx = make_ctx(&m, dir, 3, true);
  int64_t at100 = 0;
  const int last = full ? 2000 : 300, first = 100;
  for (int s = 0; s <= last; s++) {
    step_ok(ctx, &m, s);
    if (s == first) at100 = ins__alloc_live_bytes() - series_bytes(ctx);
  }
  int64_t growth = ins__alloc_live_bytes() - series_bytes(ctx) - at100;
  const int64_t history = 2 * (int64_t)(last + 1) * 3 * 8;
  if (growth > history)
    fail_msg("live bytes grew by %lld between steps %d and %d (beyond the .pvd index)",
             (long long)growth, first, last);
  if (report && rank == 0)
    printf("REPORT live_bytes_growth steps=%d..%d ranks=%d bytes=%lld (probe history bound %lld)\n",
           first, last, size, (long long)growth, (long long)history);
  ins_context_destroy(&ctx);
  hm_free(&m);
}

int main(int argc, char **argv) {
  int provided = 0; /* MPI_THREAD_MULTIPLE for output.overlap */
  MPI_Init_thread(&argc, &argv, MPI_THREAD_MULTIPLE, &provided);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  report = getenv("HARDEN_REPORT") != NULL;
  full = getenv("HARDEN_FULL") != NULL;
  light = size > 1 && !full;
  long pid = (long)getpid();
  MPI_Bcast(&pid, 1, MPI_LONG, 0, MPI_COMM_WORLD);
  /* Outputs on tmpfs when there is one: every file is fsynced, which costs
   * milliseconds on a disk and would dominate the run time. */
  struct stat sb;
  const char *base = stat("/dev/shm", &sb) == 0 && S_ISDIR(sb.st_mode) && access("/dev/shm", W_OK) == 0
                         ? "/dev/shm/"
                         : "";
  snprintf(root, sizeof root, "%stest_hardening_out_np%d_%ld", base, size, pid);
  if (rank == 0) mkdir(root, 0755);
  MPI_Barrier(MPI_COMM_WORLD);
  if (getenv("HARDEN_FILTER")) cmocka_set_test_filter(getenv("HARDEN_FILTER"));
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(alloc_fail_creation),
      cmocka_unit_test(alloc_fail_first_step),
      cmocka_unit_test(alloc_fail_later_steps),
      cmocka_unit_test(alloc_fail_overlapped_steps),
      cmocka_unit_test(io_fail_each_operation),
      cmocka_unit_test(io_disk_full_then_recovers),
      cmocka_unit_test(one_rank_fails_all_agree),
      cmocka_unit_test(failing_extract_switched_off),
      cmocka_unit_test(recorder_resumes_after_disk_full),
      cmocka_unit_test(memory_flat),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Barrier(MPI_COMM_WORLD);
  if (rc == 0 && rank == 0) hm_rmtree(root);
  MPI_Finalize();
  return rc;
}
