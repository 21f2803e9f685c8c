/* core/alloc.h -- the allocator seam: all library memory goes through it. */
#ifndef INSITU_ALLOC_H
#define INSITU_ALLOC_H

#include "status.h"

/* All library memory goes through these.  They return NULL on failure (never
 * abort).  ins_alloc_set() installs the host allocator (NULL = libc).
 * The failure-injection seam: ins__alloc_fail_at(n) makes the n-th allocation
 * from now on fail (n >= 1; 0 disables); ins__alloc_count() counts calls. */
void *ins_malloc(size_t n);
void *ins_calloc(size_t count, size_t size);
void *ins_realloc(void *p, size_t n);
void ins_free(void *p);
char *ins_strdup(const char *s);
void ins_alloc_set(const ins_allocator *a);
void ins__alloc_fail_at(long n);
long ins__alloc_count(void);
int64_t ins__alloc_live_bytes(void); /* bytes currently allocated through the seam */

/* Grow *p (elements of size sz) so it holds at least need elements; keeps
 * capacity (so memory stays flat across steps). */
ins_status ins_reserve(ins_err *e, void **p, int64_t *cap, int64_t need, size_t sz);
/* Ask for transparent huge pages over the 2 MB-aligned part of a buffer of
 * at least 4 MB (where the kernel offers them on request, a fresh buffer
 * then takes one page fault per 2 MB instead of per 4 kB).  Advice only: no
 * effect on the contents, ignored where unsupported. */
void ins_advise_huge(void *p, size_t n);
/* Raise glibc's trim and mmap thresholds to the maxima its own dynamic
 * adjustment reaches (64 MiB and 32 MiB), once per process, unless the
 * environment sets them (GLIBC_TUNABLES with malloc settings, or
 * MALLOC_TRIM_THRESHOLD_ / MALLOC_MMAP_THRESHOLD_): memory freed at the top of
 * the heap is then kept for the next allocations instead of being handed back
 * to the kernel and faulted in again (llvmpipe allocates and frees its binning
 * memory at every frame).  No effect without glibc.  Returns true when it set
 * them. */
bool ins_malloc_keep_freed(void);

#endif
