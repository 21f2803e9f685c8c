/* Tests of insitu/io.c: atomic buffered files under injected failures
 * (ENOSPC, EDQUOT, EIO on every operation), short writes, EINTR, mkdir -p. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include <dirent.h>
#include <errno.h>
#include <sys/stat.h>
#include <unistd.h>

#include "alloc.h"
#include "io.h"

/* Injection plan: fail attempt `nth` of operation `op` with `err`; for short
 * writes return `short_n` on every write attempt up to `short_upto`; for EINTR
 * fail the first `eintr` attempts of every operation. */
typedef struct plan {
  const char *op;
  long nth;
  int err;
  long short_n, short_upto;
  long eintr;
  long calls[5];
} plan;

static const char *const ops[5] = {"open", "write", "fsync", "rename", "close"};

static int before(void *user, const char *op, const char *path, long nth) {
  plan *p = user;
  (void)path;
  for (int i = 0; i < 5; i++)
    if (strcmp(op, ops[i]) == 0) p->calls[i]++;
  if (p->eintr && nth <= p->eintr) {
    errno = EINTR;
    return -1;
  }
  if (p->op && strcmp(op, p->op) == 0 && nth == p->nth) {
    errno = p->err;
    return -1;
  }
  if (p->short_n && strcmp(op, "write") == 0 && nth <= p->short_upto) return (int)p->short_n;
  return 0;
}

static char dir[256];

static int setup(void **state) {
  (void)state;
  snprintf(dir, sizeof dir, "/tmp/ins_test_io_XXXXXX");
  return mkdtemp(dir) ? 0 : -1;
}

static int teardown(void **state) {
  (void)state;
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  return system(cmd);
}

/* Number of directory entries other than . and .. */
static int entries(const char *d) {
  DIR *dp = opendir(d);
  if (!dp) return -1;
  int n = 0;
  struct dirent *de;
  while ((de = readdir(dp)))
    if (strcmp(de->d_name, ".") && strcmp(de->d_name, "..")) n++;
  closedir(dp);
  return n;
}

static char *slurp(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *b = malloc((size_t)n + 1);
  *len = fread(b, 1, (size_t)n, f);
  fclose(f);
  return b;
}

/* Content larger than the 1 MiB buffer, so commit issues several writes. */
#define BIG ((size_t)3 << 19)
static unsigned char *pattern(unsigned seed) {
  unsigned char *b = malloc(BIG);
  for (size_t i = 0; i < BIG; i++) b[i] = (unsigned char)(i * 31u + seed + (i >> 11));
  return b;
}

/* Write header line + BIG bytes + trailer through the seam. */
static ins_status write_file(ins_err *e, const char *path, const unsigned char *data,
                             int64_t *bytes) {
  ins_file *f = NULL;
  INS_TRY(ins_file_open(e, path, &f));
  ins_status st = ins_file_printf(e, f, "header %d\n", 42);
  if (st == INS_OK) st = ins_file_write(e, f, data, 1000);
  if (st == INS_OK) st = ins_file_write(e, f, data + 1000, BIG - 1000);
  if (st == INS_OK) st = ins_file_printf(e, f, "trailer\n");
  if (st != INS_OK) {
    ins_file_abort(&f);
    return st;
  }
  return ins_file_commit(e, &f, bytes);
}

static void check_content(const char *path, const unsigned char *data) {
  size_t len = 0;
  char *b = slurp(path, &len);
  assert_non_null(b);
  assert_int_equal(len, 10 + BIG + 8);
  assert_memory_equal(b, "header 42\n", 10);
  assert_memory_equal(b + 10, data, BIG);
  assert_memory_equal(b + 10 + BIG, "trailer\n", 8);
  free(b);
}

static void test_plain_write(void **state) {
  (void)state;
  ins_err e = {0};
  char path[300];
  snprintf(path, sizeof path, "%s/plain.bin", dir);
  unsigned char *d = pattern(1);
  int64_t bytes = 5;
  assert_int_equal(write_file(&e, path, d, &bytes), INS_OK);
  assert_int_equal(bytes, 5 + 10 + (int64_t)BIG + 8);
  check_content(path, d);
  assert_int_equal(entries(dir), 1);
  unlink(path);
  free(d);
}

/* Every error on every operation, with and without an earlier file. */
static void test_injected_failures(void **state) {
  (void)state;
  static const int errs[3] = {ENOSPC, EDQUOT, EIO};
  unsigned char *old = pattern(2), *neu = pattern(3);
  char path[300];
  snprintf(path, sizeof path, "%s/out/skin_s00000005_r0000.vtp", dir);
  ins_err e = {0};
  char sub[300];
  snprintf(sub, sizeof sub, "%s/out", dir);
  assert_int_equal(ins_mkdir_p(&e, sub), INS_OK);
  for (int earlier = 0; earlier < 2; earlier++)
    for (int k = 0; k < 3; k++)
      for (int o = 0; o < 5; o++) {
        unlink(path);
        if (earlier) assert_int_equal(write_file(&e, path, old, NULL), INS_OK);
        /* Fail the second write so the first one already reached the file. */
        plan p = {.op = ops[o], .nth = o == 1 ? 2 : 1, .err = errs[k]};
        ins__io_set_hooks(&(ins_io_hooks){before, &p});
        int64_t bytes = 0;
        ins_status st = write_file(&e, path, neu, &bytes);
        ins__io_set_hooks(NULL);
        assert_int_equal(st, INS_ERR_IO);
        assert_int_equal(e.status, INS_ERR_IO);
        assert_int_equal(bytes, 0);
        char want[400];
        snprintf(want, sizeof want, "%s: %s failed: %s", path, ops[o], strerror(errs[k]));
        assert_string_equal(e.msg, want);
        if (earlier) {
          check_content(path, old);
          assert_int_equal(entries(sub), 1);
        } else {
          assert_int_equal(access(path, F_OK), -1);
          assert_int_equal(entries(sub), 0);
        }
        /* The next write without injection works. */
        assert_int_equal(write_file(&e, path, neu, &bytes), INS_OK);
        check_content(path, neu);
        assert_int_equal(entries(sub), 1);
      }
  unlink(path);
  rmdir(sub);
  free(old);
  free(neu);
}

static void test_short_writes(void **state) {
  (void)state;
  unsigned char *d = pattern(4);
  char path[300];
  snprintf(path, sizeof path, "%s/short.bin", dir);
  plan p = {.short_n = 1, .short_upto = 3};
  ins__io_set_hooks(&(ins_io_hooks){before, &p});
  ins_err e = {0};
  int64_t bytes = 0;
  ins_status st = write_file(&e, path, d, &bytes);
  assert_int_equal(st, INS_OK);
  /* Three 1-byte writes, then the rest of the first buffer, then the rest. */
  assert_true(p.calls[1] >= 5);
  p = (plan){.short_n = 4093, .short_upto = 1000};
  ins__io_set_hooks(&(ins_io_hooks){before, &p});
  st = write_file(&e, path, d, &bytes);
  ins__io_set_hooks(NULL);
  assert_int_equal(st, INS_OK);
  assert_true(p.calls[1] > (long)(BIG / 4093));
  assert_int_equal(bytes, 2 * (10 + (int64_t)BIG + 8));
  check_content(path, d);
  assert_int_equal(entries(dir), 1);
  unlink(path);
  free(d);
}

static void test_eintr(void **state) {
  (void)state;
  unsigned char *d = pattern(5);
  char path[300];
  snprintf(path, sizeof path, "%s/eintr.bin", dir);
  plan p = {.eintr = 2};
  ins__io_set_hooks(&(ins_io_hooks){before, &p});
  ins_err e = {0};
  ins_status st = write_file(&e, path, d, NULL);
  ins__io_set_hooks(NULL);
  assert_int_equal(st, INS_OK);
  /* Each operation was attempted again after its two interruptions. */
  for (int o = 0; o < 5; o++) assert_true(p.calls[o] >= 3);
  check_content(path, d);
  assert_int_equal(entries(dir), 1);
  unlink(path);
  free(d);
}

static void test_abort_and_long_printf(void **state) {
  (void)state;
  char path[300];
  snprintf(path, sizeof path, "%s/aborted.txt", dir);
  ins_err e = {0};
  ins_file *f = NULL;
  assert_int_equal(ins_file_open(&e, path, &f), INS_OK);
  assert_int_equal(ins_file_printf(&e, f, "x"), INS_OK);
  ins_file_abort(&f);
  assert_null(f);
  assert_int_equal(entries(dir), 0);
  ins_file_abort(&f);

  /* A formatted string longer than the buffer, after some buffered bytes. */
  size_t n = (size_t)3 << 20;
  char *s = malloc(n + 1);
  for (size_t i = 0; i < n; i++) s[i] = (char)('a' + i % 26);
  s[n] = '\0';
  assert_int_equal(ins_file_open(&e, path, &f), INS_OK);
  assert_int_equal(ins_file_printf(&e, f, "%d:", 7), INS_OK);
  assert_int_equal(ins_file_printf(&e, f, "%s|", s), INS_OK);
  int64_t bytes = 0;
  assert_int_equal(ins_file_commit(&e, &f, &bytes), INS_OK);
  assert_null(f);
  assert_int_equal(bytes, (int64_t)n + 3);
  size_t len = 0;
  char *b = slurp(path, &len);
  assert_int_equal(len, n + 3);
  assert_memory_equal(b, "7:", 2);
  assert_memory_equal(b + 2, s, n);
  assert_int_equal(b[n + 2], '|');
  free(b);
  free(s);
  unlink(path);
}

static void test_open_missing_dir(void **state) {
  (void)state;
  char path[300];
  snprintf(path, sizeof path, "%s/nodir/x.vtp", dir);
  ins_err e = {0};
  ins_file *f = NULL;
  assert_int_equal(ins_file_open(&e, path, &f), INS_ERR_IO);
  assert_null(f);
  assert_non_null(strstr(e.msg, path));
  assert_non_null(strstr(e.msg, "open failed"));
  assert_non_null(strstr(e.msg, strerror(ENOENT)));
}

/* Allocation failures: out of memory is a status, nothing is leaked and no
 * temporary is left behind. */
static void test_nomem(void **state) {
  (void)state;
  unsigned char *d = pattern(6);
  char path[300];
  snprintf(path, sizeof path, "%s/nomem.bin", dir);
  int64_t live = ins__alloc_live_bytes();
  int failed = 0, n;
  ins_status st = INS_ERR_NOMEM;
  for (n = 1; n < 50 && st != INS_OK; n++) {
    ins_err e = {0};
    ins__alloc_fail_at(n);
    st = write_file(&e, path, d, NULL);
    ins__alloc_fail_at(0);
    assert_true(st == INS_OK || st == INS_ERR_NOMEM);
    if (st == INS_ERR_NOMEM) {
      failed++;
      assert_non_null(strstr(e.msg, path));
      assert_int_equal(entries(dir), 0);
    }
    assert_int_equal(ins__alloc_live_bytes(), live);
  }
  assert_int_equal(st, INS_OK);
  assert_true(failed > 0);
  check_content(path, d);
  unlink(path);
  free(d);
}

static void test_mkdir_p(void **state) {
  (void)state;
  char d[300], file[300];
  ins_err e = {0};
  snprintf(d, sizeof d, "%s/a/b//c/", dir);
  assert_int_equal(ins_mkdir_p(&e, d), INS_OK);
  assert_int_equal(ins_mkdir_p(&e, d), INS_OK);
  snprintf(d, sizeof d, "%s/a/b/c", dir);
  struct stat sb;
  assert_int_equal(stat(d, &sb), 0);
  assert_true(S_ISDIR(sb.st_mode));
  /* A plain file in the way. */
  snprintf(file, sizeof file, "%s/a/f", dir);
  FILE *fp = fopen(file, "w");
  assert_non_null(fp);
  fclose(fp);
  snprintf(d, sizeof d, "%s/a/f/g", dir);
  assert_int_equal(ins_mkdir_p(&e, d), INS_ERR_IO);
  assert_non_null(strstr(e.msg, file));
  assert_non_null(strstr(e.msg, "mkdir failed"));
  char cmd[400];
  snprintf(cmd, sizeof cmd, "rm -rf '%s/a'", dir);
  assert_int_equal(system(cmd), 0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_plain_write),
      cmocka_unit_test(test_injected_failures),
      cmocka_unit_test(test_short_writes),
      cmocka_unit_test(test_eintr),
      cmocka_unit_test(test_abort_and_long_printf),
      cmocka_unit_test(test_open_missing_dir),
      cmocka_unit_test(test_nomem),
      cmocka_unit_test(test_mkdir_p),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
