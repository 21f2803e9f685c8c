/* core/pool.c: every item runs once, slots stay in range, a loop without a holder or inside
 * another loop runs on the caller, two callers at once both finish, the helpers sleep
 * between loops and are joined by the last drop. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <dirent.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include "pool.h"

#define N 100000

typedef struct count_job {
  atomic_int *seen;   /* per item: times run */
  atomic_int *slot_of; /* per item: the slot that ran it */
  atomic_int bad_slot;
  int threads;
  int nested;         /* run an inner loop inside every 1000th item */
  atomic_long inner;  /* items the inner loops ran */
} count_job;

static void inner_item(void *arg, int64_t i, int slot) {
  (void)i;
  count_job *j = arg;
  if (slot != 0) atomic_store(&j->bad_slot, 1); /* nested: on the calling thread alone */
  atomic_fetch_add(&j->inner, 1);
}

static void count_item(void *arg, int64_t i, int slot) {
  count_job *j = arg;
  atomic_fetch_add(&j->seen[i], 1);
  atomic_store(&j->slot_of[i], slot);
  if (slot < 0 || slot >= j->threads) atomic_store(&j->bad_slot, 1);
  if (j->nested && i % 1000 == 0) ins_pool_for(j->threads, 10, inner_item, j);
}

static void run_count(int threads, int nested, int *max_slot) {
  count_job j = {calloc(N, sizeof(atomic_int)), calloc(N, sizeof(atomic_int)), 0, threads, nested, 0};
  assert_non_null(j.seen);
  assert_non_null(j.slot_of);
  ins_pool_for(threads, N, count_item, &j);
  int ms = 0;
  for (int i = 0; i < N; i++) {
    assert_int_equal(atomic_load(&j.seen[i]), 1);
    int s = atomic_load(&j.slot_of[i]);
    if (s > ms) ms = s;
  }
  assert_int_equal(atomic_load(&j.bad_slot), 0);
  if (nested) assert_int_equal(atomic_load(&j.inner), 10 * (N / 1000));
  *max_slot = ms;
  free(j.seen);
  free(j.slot_of);
}

static void without_holder_on_the_caller(void **state) {
  (void)state;
  int ms = -1;
  run_count(4, 0, &ms);
  assert_int_equal(ms, 0);
  assert_int_equal(ins_pool_helpers(), 0);
}

static void every_item_once(void **state) {
  (void)state;
  ins_pool_hold();
  int ms = -1;
  for (int rep = 0; rep < 20; rep++) {
    run_count(4, 0, &ms);
    assert_true(ms >= 0 && ms < 4);
  }
  assert_true(ins_pool_helpers() <= 3);
  run_count(1, 0, &ms);
  assert_int_equal(ms, 0);
  ins_pool_for(4, 0, count_item, NULL); /* nothing to run */
  ins_pool_drop();
  assert_int_equal(ins_pool_helpers(), 0);
}

static void nested_loop_runs_inline(void **state) {
  (void)state;
  ins_pool_hold();
  int ms = -1;
  run_count(3, 1, &ms);
  ins_pool_drop();
  assert_int_equal(ins_pool_helpers(), 0);
}

typedef struct range_job {
  atomic_int *seen;
  atomic_int chunks;
} range_job;

static void range_fn(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  range_job *r = arg;
  assert_true(lo < hi);
  atomic_fetch_add(&r->chunks, 1);
  for (int64_t i = lo; i < hi; i++) atomic_fetch_add(&r->seen[i], 1);
}

static void ranges_cover_once(void **state) {
  (void)state;
  ins_pool_hold();
  const int64_t sizes[] = {1, 7, 1000, 65536, 65537, N};
  const int64_t grains[] = {1, 100, 4096, 100000};
  for (size_t a = 0; a < sizeof sizes / sizeof *sizes; a++)
    for (size_t g = 0; g < sizeof grains / sizeof *grains; g++) {
      int64_t n = sizes[a];
      range_job r = {calloc((size_t)n, sizeof(atomic_int)), 0};
      ins_pool_range(2, n, grains[g], range_fn, &r);
      for (int64_t i = 0; i < n; i++) assert_int_equal(atomic_load(&r.seen[i]), 1);
      int64_t want = n <= grains[g] ? 1 : (n + grains[g] - 1) / grains[g];
      if (want > 128) want = 128; /* at most 64 chunks per thread */
      assert_int_equal(atomic_load(&r.chunks), want);
      free(r.seen);
    }
  ins_pool_drop();
}

static void *other_caller(void *arg) {
  int *ms = arg;
  for (int rep = 0; rep < 10; rep++) run_count(2, 0, ms);
  return NULL;
}

static void two_callers_at_once(void **state) {
  (void)state;
  ins_pool_hold();
  pthread_t th;
  int ms1 = -1, ms2 = -1;
  assert_int_equal(pthread_create(&th, NULL, other_caller, &ms1), 0);
  for (int rep = 0; rep < 10; rep++) run_count(2, 0, &ms2);
  pthread_join(th, NULL);
  assert_true(ms1 >= 0 && ms1 < 2 && ms2 >= 0 && ms2 < 2);
  ins_pool_drop();
}

/* CPU nanoseconds of every thread of the process except the caller (schedstat). */
static long long others_cpu_ns(void) {
  long self = (long)syscall(SYS_gettid);
  DIR *d = opendir("/proc/self/task");
  if (!d) return -1;
  long long sum = 0;
  struct dirent *de;
  while ((de = readdir(d))) {
    if (de->d_name[0] == '.' || atol(de->d_name) == self) continue;
    char path[300];
    snprintf(path, sizeof path, "/proc/self/task/%s/schedstat", de->d_name);
    FILE *f = fopen(path, "r");
    if (!f) continue;
    long long ns = 0;
    if (fscanf(f, "%lld", &ns) == 1) sum += ns;
    fclose(f);
  }
  closedir(d);
  return sum;
}

static void helpers_sleep_between_loops(void **state) {
  (void)state;
  ins_pool_hold();
  int ms = -1;
  run_count(3, 0, &ms);
  assert_true(ins_pool_helpers() >= 1); /* started (unless the system refused threads) */
  struct timespec ts = {0, 20 * 1000 * 1000};
  nanosleep(&ts, NULL); /* late wake-ups of the last loop are over */
  long long c0 = others_cpu_ns();
  if (c0 < 0) {
    ins_pool_drop();
    skip();
  }
  ts.tv_nsec = 200 * 1000 * 1000;
  nanosleep(&ts, NULL);
  long long c1 = others_cpu_ns();
  /* sleeping on a condition variable: no CPU at all (a spinning helper would take ~200 ms) */
  assert_true(c1 - c0 < 2 * 1000 * 1000);
  ins_pool_drop();
  assert_int_equal(ins_pool_helpers(), 0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(without_holder_on_the_caller),
      cmocka_unit_test(every_item_once),
      cmocka_unit_test(nested_loop_runs_inline),
      cmocka_unit_test(ranges_cover_once),
      cmocka_unit_test(two_callers_at_once),
      cmocka_unit_test(helpers_sleep_between_loops),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
