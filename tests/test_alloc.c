/* The allocator seam: live-byte accounting, failure injection, host allocator. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdlib.h>
#include "alloc.h"

static void live_bytes_return_to_zero(void **state) {
  (void)state;
  int64_t base = ins__alloc_live_bytes();
  void *a = ins_malloc(100), *b = ins_calloc(10, 8);
  assert_non_null(a);
  assert_non_null(b);
  assert_int_equal(ins__alloc_live_bytes() - base, 180);
  a = ins_realloc(a, 300);
  assert_non_null(a);
  assert_int_equal(ins__alloc_live_bytes() - base, 380);
  ins_free(a);
  ins_free(b);
  ins_free(NULL);
  assert_int_equal(ins__alloc_live_bytes(), base);
}

static void nth_allocation_fails(void **state) {
  (void)state;
  ins__alloc_fail_at(3);
  void *a = ins_malloc(8), *b = ins_malloc(8), *c = ins_malloc(8), *d = ins_malloc(8);
  assert_non_null(a);
  assert_non_null(b);
  assert_null(c);
  assert_non_null(d);
  ins_free(a);
  ins_free(b);
  ins_free(d);
}

static void reserve_grows_and_reports(void **state) {
  (void)state;
  ins_err e = {0};
  int *p = NULL;
  int64_t cap = 0;
  assert_int_equal(ins_reserve(&e, (void **)&p, &cap, 100, sizeof *p), INS_OK);
  assert_true(cap >= 100);
  int64_t c0 = cap;
  assert_int_equal(ins_reserve(&e, (void **)&p, &cap, 50, sizeof *p), INS_OK);
  assert_int_equal(cap, c0);
  ins__alloc_fail_at(1);
  assert_int_equal(ins_reserve(&e, (void **)&p, &cap, c0 * 4, sizeof *p), INS_ERR_NOMEM);
  assert_int_equal(cap, c0); /* the old buffer is kept on failure */
  assert_non_null(strstr(e.msg, "out of memory"));
  ins_free(p);
}

static size_t host_calls;
static void *host_malloc(size_t n, void *u) { (void)u; host_calls++; return malloc(n); }
static void *host_realloc(void *p, size_t n, void *u) { (void)u; host_calls++; return realloc(p, n); }
static void host_free(void *p, void *u) { (void)u; free(p); }

static void host_allocator_is_used(void **state) {
  (void)state;
  ins_allocator a = {host_malloc, host_realloc, host_free, NULL};
  ins_alloc_set(&a);
  void *p = ins_malloc(10);
  assert_true(host_calls == 1);
  ins_free(p);
  ins_alloc_set(NULL);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(live_bytes_return_to_zero),
      cmocka_unit_test(nth_allocation_fails),
      cmocka_unit_test(reserve_grows_and_reports),
      cmocka_unit_test(host_allocator_is_used),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
