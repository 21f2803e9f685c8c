/*
 * core/pool.c -- the kernels' parallel loops on the library's own helper
 * threads (pool.h).  One mutex and two condition variables: `wake` starts the
 * helpers on a new loop (or stops them), `idle` tells the caller that the last
 * helper inside its loop has left.  Items are claimed with an atomic counter;
 * a loop is "open" from its start until the caller finds no item left, and a
 * helper joins only an open loop, so the caller waits for the helpers that
 * joined (running their last item), never for one that has not woken yet.
 */
#include "pool.h"

#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdbool.h>

static struct {
  pthread_mutex_t mu;
  pthread_cond_t wake, idle;
  pthread_t th[INS_POOL_MAX];
  int nth;           /* helpers started */
  int holders;
  bool stop;
  bool busy;         /* a loop runs (claimed by its caller) */
  bool open;         /* it still takes helpers */
  uint64_t gen;      /* loops started so far */
  int want, joined;  /* helpers the loop may take, and took */
  int inside;        /* helpers running its items */
  ins_pool_fn fn;
  void *arg;
  int64_t n;
  atomic_llong next; /* next item to claim */
} P = {.mu = PTHREAD_MUTEX_INITIALIZER, .wake = PTHREAD_COND_INITIALIZER, .idle = PTHREAD_COND_INITIALIZER};

static void run_items(int slot) {
  for (;;) {
    long long i = atomic_fetch_add_explicit(&P.next, 1, memory_order_relaxed);
    if (i >= P.n) break;
    P.fn(P.arg, (int64_t)i, slot);
  }
}

static void *helper_main(void *unused) {
  (void)unused;
  pthread_mutex_lock(&P.mu);
  uint64_t seen = P.gen;
  for (;;) {
    while (!P.stop && (P.gen == seen || !P.open || P.joined >= P.want))
      pthread_cond_wait(&P.wake, &P.mu);
    if (P.stop) break;
    seen = P.gen;
    int slot = ++P.joined;
    P.inside++;
    pthread_mutex_unlock(&P.mu);
    run_items(slot);
    pthread_mutex_lock(&P.mu);
    if (--P.inside == 0) pthread_cond_signal(&P.idle);
  }
  pthread_mutex_unlock(&P.mu);
  return NULL;
}

/* With the lock held: at least `want` helpers (fewer when one cannot start). */
static void grow(int want) {
  while (P.nth < want && P.nth < INS_POOL_MAX - 1) {
    /* the helper takes no signal meant for the solver's threads */
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    int rc = pthread_create(&P.th[P.nth], NULL, helper_main, NULL);
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    if (rc != 0) break;
    P.nth++;
  }
}

void ins_pool_for(int threads, int64_t n, ins_pool_fn fn, void *arg) {
  if (n <= 0) return;
  if (threads > INS_POOL_MAX) threads = INS_POOL_MAX;
  int want = threads - 1;
  if (want > n - 1) want = (int)(n - 1);
  bool par = false;
  if (want > 0) {
    pthread_mutex_lock(&P.mu);
    if (!P.busy && P.holders > 0 && !P.stop) {
      grow(want);
      if (want > P.nth) want = P.nth;
      if (want > 0) {
        par = true;
        P.busy = P.open = true;
        P.gen++;
        P.want = want;
        P.joined = 0;
        P.fn = fn;
        P.arg = arg;
        P.n = n;
        atomic_store_explicit(&P.next, 0, memory_order_relaxed);
        pthread_cond_broadcast(&P.wake);
      }
    }
    pthread_mutex_unlock(&P.mu);
  }
  if (!par) {
    for (int64_t i = 0; i < n; i++) fn(arg, i, 0);
    return;
  }
  run_items(0);
  pthread_mutex_lock(&P.mu);
  P.open = false; /* no item left: a helper that wakes now goes back to sleep */
  while (P.inside > 0) pthread_cond_wait(&P.idle, &P.mu);
  P.busy = false;
  pthread_mutex_unlock(&P.mu);
}

typedef struct range_job {
  ins_pool_range_fn fn;
  void *arg;
  int64_t n, nchunk;
} range_job;

static void range_item(void *arg, int64_t c, int slot) {
  const range_job *r = arg;
  r->fn(r->arg, r->n * c / r->nchunk, r->n * (c + 1) / r->nchunk, slot);
}

void ins_pool_range(int threads, int64_t n, int64_t grain, ins_pool_range_fn fn, void *arg) {
  if (n <= 0) return;
  if (grain < 1) grain = 1;
  if (threads <= 1 || n <= grain) {
    fn(arg, 0, n, 0);
    return;
  }
  int64_t nchunk = (n + grain - 1) / grain, most = 64 * (int64_t)threads;
  if (nchunk > most) nchunk = most;
  range_job r = {fn, arg, n, nchunk};
  ins_pool_for(threads, nchunk, range_item, &r);
}

void ins_pool_hold(void) {
  pthread_mutex_lock(&P.mu);
  P.holders++;
  pthread_mutex_unlock(&P.mu);
}

void ins_pool_drop(void) {
  pthread_mutex_lock(&P.mu);
  if (P.holders > 0 && --P.holders > 0) {
    pthread_mutex_unlock(&P.mu);
    return;
  }
  /* the last holder: no loop runs (a holder's loops return before it drops) */
  P.stop = true;
  pthread_cond_broadcast(&P.wake);
  int nth = P.nth;
  pthread_mutex_unlock(&P.mu);
  for (int i = 0; i < nth; i++) pthread_join(P.th[i], NULL);
  pthread_mutex_lock(&P.mu);
  P.nth = 0;
  P.stop = false;
  pthread_mutex_unlock(&P.mu);
}

int ins_pool_helpers(void) {
  pthread_mutex_lock(&P.mu);
  int n = P.nth;
  pthread_mutex_unlock(&P.mu);
  return n;
}
