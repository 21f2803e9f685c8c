/* The allocator seam.  Every allocation carries a 16-byte header with its size
 * so the library can report live bytes (leak checks in tests, flat-memory
 * checks in soaks) whatever allocator the host installs.  The failure
 * injection counter lets tests fail the n-th allocation. */
#include "alloc.h"
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#define HDR 16

static void *libc_malloc(size_t n, void *u) { (void)u; return malloc(n); }
static void *libc_realloc(void *p, size_t n, void *u) { (void)u; return realloc(p, n); }
static void libc_free(void *p, void *u) { (void)u; free(p); }

static ins_allocator g_alloc = {libc_malloc, libc_realloc, libc_free, NULL};
static long g_fail_at = 0;   /* 0: off; else countdown to the failing call */
static long g_count = 0;
static int64_t g_live = 0;

void ins_alloc_set(const ins_allocator *a) {
  if (a && a->malloc_fn && a->realloc_fn && a->free_fn) g_alloc = *a;
  else g_alloc = (ins_allocator){libc_malloc, libc_realloc, libc_free, NULL};
}

void ins__alloc_fail_at(long n) { g_fail_at = n; }
long ins__alloc_count(void) { return __atomic_load_n(&g_count, __ATOMIC_RELAXED); }
int64_t ins__alloc_live_bytes(void) { return __atomic_load_n(&g_live, __ATOMIC_RELAXED); }

static int should_fail(void) {
  __atomic_add_fetch(&g_count, 1, __ATOMIC_RELAXED);
  if (__atomic_load_n(&g_fail_at, __ATOMIC_RELAXED) <= 0) return 0;
  return __atomic_sub_fetch(&g_fail_at, 1, __ATOMIC_RELAXED) == 0;
}

void *ins_malloc(size_t n) {
  if (should_fail() || n > SIZE_MAX - HDR) return NULL;
  char *p = g_alloc.malloc_fn(n + HDR, g_alloc.user);
  if (!p) return NULL;
  *(size_t *)p = n;
  __atomic_add_fetch(&g_live, (int64_t)n, __ATOMIC_RELAXED);
  return p + HDR;
}

void *ins_calloc(size_t count, size_t size) {
  if (size && count > SIZE_MAX / size) return NULL;
  void *p = ins_malloc(count * size);
  if (p) memset(p, 0, count * size);
  return p;
}

void *ins_realloc(void *q, size_t n) {
  if (!q) return ins_malloc(n);
  if (should_fail() || n > SIZE_MAX - HDR) return NULL;
  char *old = (char *)q - HDR;
  size_t on = *(size_t *)old;
  char *p = g_alloc.realloc_fn(old, n + HDR, g_alloc.user);
  if (!p) return NULL;
  *(size_t *)p = n;
  __atomic_add_fetch(&g_live, (int64_t)n - (int64_t)on, __ATOMIC_RELAXED);
  return p + HDR;
}

void ins_free(void *q) {
  if (!q) return;
  char *p = (char *)q - HDR;
  __atomic_sub_fetch(&g_live, (int64_t)*(size_t *)p, __ATOMIC_RELAXED);
  g_alloc.free_fn(p, g_alloc.user);
}

void ins_advise_huge(void *p, size_t n) {
#ifdef MADV_HUGEPAGE
  const uintptr_t huge = (uintptr_t)2 << 20;
  if (!p || n < 2 * huge) return;
  uintptr_t lo = ((uintptr_t)p + huge - 1) & ~(huge - 1), hi = ((uintptr_t)p + n) & ~(huge - 1);
  if (hi > lo) (void)madvise((void *)lo, hi - lo, MADV_HUGEPAGE);
#else
  (void)p;
  (void)n;
#endif
}

char *ins_strdup(const char *s) {
  if (!s) return NULL;
  size_t n = strlen(s) + 1;
  char *d = ins_malloc(n);
  if (d) memcpy(d, s, n);
  return d;
}

ins_status ins_reserve(ins_err *e, void **p, int64_t *cap, int64_t need, size_t sz) {
  if (need <= *cap) return INS_OK;
  int64_t nc = *cap > 0 ? *cap : 16;
  while (nc < need) nc = nc < (INT64_MAX / 2) ? nc * 2 : need;
  if ((uint64_t)nc > SIZE_MAX / sz)
    return INS_ERR(e, INS_ERR_NOMEM, "allocation of %lld items of %zu bytes is too large",
                   (long long)nc, sz);
  void *q = ins_realloc(*p, (size_t)nc * sz);
  if (!q)
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory growing a buffer to %lld bytes",
                   (long long)nc * (long long)sz);
  *p = q;
  *cap = nc;
  return INS_OK;
}

bool ins_malloc_keep_freed(void) {
#ifdef __GLIBC__
  static int done; /* 0 not yet, 1 set, -1 left to the environment */
  if (done) return done > 0;
  const char *t = getenv("GLIBC_TUNABLES");
  if ((t && strstr(t, "glibc.malloc.")) || getenv("MALLOC_TRIM_THRESHOLD_") ||
      getenv("MALLOC_MMAP_THRESHOLD_") || getenv("MALLOC_TOP_PAD_")) {
    done = -1;
    return false;
  }
  /* glibc's DEFAULT_MMAP_THRESHOLD_MAX on 64-bit, and twice that to trim */
  int ok = mallopt(M_MMAP_THRESHOLD, 32 << 20) && mallopt(M_TRIM_THRESHOLD, 64 << 20);
  done = ok ? 1 : -1;
  return ok;
#else
  return false;
#endif
}
