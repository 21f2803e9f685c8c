/*
 * core/worker.h -- one background thread that runs jobs: the library's one
 * idiom for a worker (the asynchronous writer, the overlapped step, the
 * two-thread streamlines' helper, the video encoder).
 *
 * The thread sleeps on a condition variable while it has nothing to do and
 * never spins.  Jobs run in the order they were submitted, one at a time; the
 * queue is bounded by job count and by bytes, and submitting waits while it
 * is full (a single job larger than the byte bound goes alone).  A job that
 * is submitted again while it still waits to start is not queued twice: it
 * runs once, on whatever its owner published (under the worker's lock) by
 * then -- a one-slot mailbox when the owner reuses one job.  Each job carries
 * its own error record.  No MPI in here; a worker whose jobs call MPI sets it
 * up in its on_start hook.
 */
#ifndef INSITU_WORKER_H
#define INSITU_WORKER_H

#include "status.h"

typedef struct ins_job ins_job;
struct ins_job {
  ins_job *next;                   /* queue link (worker-owned while queued) */
  ins_status (*run)(ins_job *j);   /* on the worker thread, lock not held; fills j->err */
  void (*done)(ins_job *j);        /* on the worker thread, lock held, may be NULL; may free j */
  int64_t bytes;                   /* memory the job holds (for the queue's byte bound) */
  ins_status status;               /* result of run */
  ins_err err;                     /* cleared before run */
  bool queued;                     /* worker-owned: waiting to start */
};

typedef struct ins_worker ins_worker;

typedef struct ins_worker_opts {
  const char *what;          /* names the thread in messages: "asynchronous writer" */
  const char *key;           /* the config key that turns it off ("output.async"), or NULL */
  int max_jobs;              /* jobs queued or running at the most (>= 1) */
  int64_t max_bytes;         /* their bytes at the most (0: no bound) */
  void (*on_start)(void);    /* first thing on the new thread, or NULL */
} ins_worker_opts;

/* Start the thread. */
ins_status ins_worker_create(ins_err *e, const ins_worker_opts *o, ins_worker **w);
/* Queue a job (nothing when it already waits to start); waits while the
 * queue is full. */
void ins_worker_submit(ins_worker *w, ins_job *j);
/* Wait until every queued job has run (nothing for NULL). */
void ins_worker_drain(ins_worker *w);
/* The worker's lock: what `done` callbacks and jobs publish is read under it
 * (nothing for NULL). */
void ins_worker_lock(ins_worker *w);
void ins_worker_unlock(ins_worker *w);
/* With the lock held: sleep until ins_worker_notify() or the end of a job
 * (callers re-check their condition in a loop). */
void ins_worker_wait(ins_worker *w);
/* With the lock held: wake the callers of ins_worker_wait(). */
void ins_worker_notify(ins_worker *w);
/* Seconds the thread spent running jobs so far. */
double ins_worker_busy(ins_worker *w);
/* Run what is queued, stop the thread, free (nothing for NULL). */
void ins_worker_destroy(ins_worker **w);

#endif
