/*
 * core/pool.h -- the kernels' parallel loops on the library's own threads.
 *
 * ins_pool_for(threads, n, fn, arg) runs fn(arg, i, slot) for every item i in
 * [0, n), on the calling thread and up to threads - 1 helper threads that the
 * library starts on first use.  Items are claimed one at a time, in increasing
 * order, by whichever thread is free (so a thread the machine descheduled does
 * not hold the others up), and the call returns when every item has run.
 * Helpers that were woken but had not started when the items ran out are not
 * waited for: the caller never waits for a thread that has not run, only for
 * items in progress.  Between loops the helpers sleep on a condition variable
 * (never spin, no CPU time).  One loop at a time in the process: a call made
 * while another thread's loop runs (two contexts, or a nested call) runs its
 * items on the calling thread alone.  slot (0: the caller, 1..threads-1 the
 * helpers that joined) is distinct among the threads running one loop, for
 * per-thread scratch (a loop run inline inside another one numbers its own:
 * slot 0, which the outer loop's caller also has).  No MPI, no allocation on the loop's path.
 *
 * The helpers exist while a holder does (ins_pool_hold: the contexts); the last
 * ins_pool_drop stops and joins them.  Without a holder, or when a helper
 * cannot be started, the items run on fewer threads (the same results).
 */
#ifndef INSITU_POOL_H
#define INSITU_POOL_H

#include <stdint.h>

/* Most threads one loop uses (the caller included). */
#define INS_POOL_MAX 64

typedef void (*ins_pool_fn)(void *arg, int64_t item, int slot);

void ins_pool_for(int threads, int64_t n, ins_pool_fn fn, void *arg);

/* [0, n) in chunks of about `grain` items (at least one, at most 64 * threads
 * chunks), fn(arg, lo, hi, slot) for each: the same loop for element-wise
 * work.  Runs on the caller alone when n <= grain or threads <= 1. */
typedef void (*ins_pool_range_fn)(void *arg, int64_t lo, int64_t hi, int slot);
void ins_pool_range(int threads, int64_t n, int64_t grain, ins_pool_range_fn fn, void *arg);

void ins_pool_hold(void);
void ins_pool_drop(void);

/* Helper threads running now (for tests). */
int ins_pool_helpers(void);

#endif
