/*
 * core/worker.c -- one background thread running a bounded FIFO of jobs
 * (worker.h).  Condition variables only: `work` wakes the thread (a job, or
 * stop), `space` wakes the callers (a job finished: room in the queue, idle,
 * or what a job published with ins_worker_notify).
 */
#include "worker.h"
#include "alloc.h"
#include "clock.h"

#include <pthread.h>

struct ins_worker {
  pthread_mutex_t mu;
  pthread_cond_t work;   /* queue not empty, or stop */
  pthread_cond_t space;  /* a job finished, or a notify */
  pthread_t th;
  bool stop;
  ins_job *head, *tail;  /* waiting to start */
  int njobs;             /* queued + running */
  int64_t nbytes;        /* bytes of queued + running jobs */
  int max_jobs;
  int64_t max_bytes;
  double busy;           /* seconds spent running jobs */
  void (*on_start)(void);
};

static void *worker_main(void *arg) {
  ins_worker *w = arg;
  if (w->on_start) w->on_start();
  pthread_mutex_lock(&w->mu);
  for (;;) {
    while (!w->head && !w->stop) pthread_cond_wait(&w->work, &w->mu);
    if (!w->head) break; /* stop and nothing left */
    ins_job *j = w->head;
    w->head = j->next;
    if (!w->head) w->tail = NULL;
    j->queued = false;
    pthread_mutex_unlock(&w->mu);
    double t0 = ins_now();
    j->err.status = INS_OK;
    j->err.msg[0] = 0;
    j->status = j->run(j);
    double dt = ins_now() - t0;
    pthread_mutex_lock(&w->mu);
    w->busy += dt;
    w->njobs--;
    w->nbytes -= j->bytes;
    if (j->done) j->done(j); /* may recycle or free j */
    pthread_cond_broadcast(&w->space);
  }
  pthread_mutex_unlock(&w->mu);
  return NULL;
}

ins_status ins_worker_create(ins_err *e, const ins_worker_opts *o, ins_worker **out) {
  *out = NULL;
  ins_worker *w = ins_calloc(1, sizeof *w);
  INS_CHECK(e, w, INS_ERR_NOMEM, "out of memory creating the %s thread", o->what);
  w->max_jobs = o->max_jobs > 0 ? o->max_jobs : 1;
  w->max_bytes = o->max_bytes > 0 ? o->max_bytes : INT64_MAX;
  w->on_start = o->on_start;
  const char *key = o->key ? o->key : "worker";
  if (pthread_mutex_init(&w->mu, NULL) != 0) {
    ins_free(w);
    return INS_ERR(e, INS_ERR_INTERNAL, "%s: pthread_mutex_init failed", key);
  }
  if (pthread_cond_init(&w->work, NULL) != 0) {
    pthread_mutex_destroy(&w->mu);
    ins_free(w);
    return INS_ERR(e, INS_ERR_INTERNAL, "%s: pthread_cond_init failed", key);
  }
  if (pthread_cond_init(&w->space, NULL) != 0) {
    pthread_cond_destroy(&w->work);
    pthread_mutex_destroy(&w->mu);
    ins_free(w);
    return INS_ERR(e, INS_ERR_INTERNAL, "%s: pthread_cond_init failed", key);
  }
  int rc = pthread_create(&w->th, NULL, worker_main, w);
  if (rc != 0) {
    pthread_cond_destroy(&w->work);
    pthread_cond_destroy(&w->space);
    pthread_mutex_destroy(&w->mu);
    ins_free(w);
    if (o->key)
      return INS_ERR(e, INS_ERR_INTERNAL, "%s: cannot start the %s thread (%s); set %s: false",
                     o->key, o->what, strerror(rc), o->key);
    return INS_ERR(e, INS_ERR_INTERNAL, "cannot start the %s thread (%s)", o->what, strerror(rc));
  }
  *out = w;
  return INS_OK;
}

void ins_worker_submit(ins_worker *w, ins_job *j) {
  pthread_mutex_lock(&w->mu);
  if (!j->queued) {
    /* a job larger than the whole budget still goes, alone */
    while (w->njobs > 0 && (w->njobs >= w->max_jobs || w->nbytes + j->bytes > w->max_bytes))
      pthread_cond_wait(&w->space, &w->mu);
    j->next = NULL;
    j->queued = true;
    if (w->tail) w->tail->next = j;
    else w->head = j;
    w->tail = j;
    w->njobs++;
    w->nbytes += j->bytes;
    pthread_cond_signal(&w->work);
  }
  pthread_mutex_unlock(&w->mu);
}

void ins_worker_drain(ins_worker *w) {
  if (!w) return;
  pthread_mutex_lock(&w->mu);
  while (w->njobs > 0) pthread_cond_wait(&w->space, &w->mu);
  pthread_mutex_unlock(&w->mu);
}

void ins_worker_lock(ins_worker *w) {
  if (w) pthread_mutex_lock(&w->mu);
}

void ins_worker_unlock(ins_worker *w) {
  if (w) pthread_mutex_unlock(&w->mu);
}

void ins_worker_wait(ins_worker *w) { pthread_cond_wait(&w->space, &w->mu); }

void ins_worker_notify(ins_worker *w) { pthread_cond_broadcast(&w->space); }

double ins_worker_busy(ins_worker *w) {
  if (!w) return 0.0;
  pthread_mutex_lock(&w->mu);
  double b = w->busy;
  pthread_mutex_unlock(&w->mu);
  return b;
}

void ins_worker_destroy(ins_worker **pw) {
  ins_worker *w = *pw;
  if (!w) return;
  pthread_mutex_lock(&w->mu);
  w->stop = true;
  pthread_cond_signal(&w->work);
  pthread_mutex_unlock(&w->mu);
  pthread_join(w->th, NULL); /* runs what is queued first */
  pthread_cond_destroy(&w->work);
  pthread_cond_destroy(&w->space);
  pthread_mutex_destroy(&w->mu);
  ins_free(w);
  *pw = NULL;
}
