/*
 * writer.c -- the asynchronous writer (output.async: true).
 *
 * One background thread per context takes finished jobs (a library-owned copy
 * of an extract's polydata to encode, compress and write, an index file ...)
 * from a FIFO queue and runs them, so the solver does not wait for zlib and
 * the disk.  The queue is bounded by job count and by bytes: submitting waits
 * while it is full (back-pressure; memory stays bounded).  The thread makes no
 * MPI calls.  Each job carries its own error record; its `done` callback runs
 * on the writer thread with the queue lock held, and owners read the results
 * they publish under ins_writer_lock().
 */
#include "alloc.h"
#include "clock.h"
#include "queue.h"

#include <pthread.h>

struct ins_writer {
  pthread_mutex_t mu;
  pthread_cond_t work;   /* queue not empty, or stop */
  pthread_cond_t space;  /* a job finished: room in the queue, or idle */
  pthread_t th;
  bool started, stop;
  ins_job *head, *tail;
  int njobs;             /* queued + running */
  int64_t nbytes;        /* bytes of queued + running jobs */
  int max_jobs;
  int64_t max_bytes;
  double busy;           /* seconds spent running jobs */
};

static void *writer_main(void *arg) {
  ins_writer *w = arg;
  pthread_mutex_lock(&w->mu);
  for (;;) {
    while (!w->head && !w->stop) pthread_cond_wait(&w->work, &w->mu);
    if (!w->head) break; /* stop and nothing left */
    ins_job *j = w->head;
    pthread_mutex_unlock(&w->mu);
    double t0 = ins_now();
    j->err.status = INS_OK;
    j->err.msg[0] = 0;
    j->status = j->run(j);
    double dt = ins_now() - t0;
    pthread_mutex_lock(&w->mu);
    w->busy += dt;
    w->head = j->next;
    if (!w->head) w->tail = NULL;
    w->njobs--;
    w->nbytes -= j->bytes;
    if (j->done) j->done(j); /* may recycle or free j */
    pthread_cond_broadcast(&w->space);
  }
  pthread_mutex_unlock(&w->mu);
  return NULL;
}

ins_status ins_writer_create(ins_err *e, int max_jobs, int64_t max_bytes, ins_writer **out) {
  *out = NULL;
  ins_writer *w = ins_calloc(1, sizeof *w);
  INS_CHECK(e, w, INS_ERR_NOMEM, "out of memory creating the asynchronous writer");
  w->max_jobs = max_jobs > 0 ? max_jobs : 1;
  w->max_bytes = max_bytes > 0 ? max_bytes : 1;
  if (pthread_mutex_init(&w->mu, NULL) != 0) {
    ins_free(w);
    return INS_ERR(e, INS_ERR_INTERNAL, "asynchronous writer: pthread_mutex_init failed");
  }
  pthread_cond_init(&w->work, NULL);
  pthread_cond_init(&w->space, NULL);
  int rc = pthread_create(&w->th, NULL, writer_main, w);
  if (rc != 0) {
    pthread_cond_destroy(&w->work);
    pthread_cond_destroy(&w->space);
    pthread_mutex_destroy(&w->mu);
    ins_free(w);
    return INS_ERR(e, INS_ERR_INTERNAL,
                   "asynchronous writer: cannot start the thread (%s); set output.async: false",
                   strerror(rc));
  }
  w->started = true;
  *out = w;
  return INS_OK;
}

void ins_writer_submit(ins_writer *w, ins_job *j) {
  j->next = NULL;
  pthread_mutex_lock(&w->mu);
  /* a job larger than the whole budget still goes, alone */
  while (w->njobs > 0 && (w->njobs >= w->max_jobs || w->nbytes + j->bytes > w->max_bytes))
    pthread_cond_wait(&w->space, &w->mu);
  if (w->tail) w->tail->next = j;
  else w->head = j;
  w->tail = j;
  w->njobs++;
  w->nbytes += j->bytes;
  pthread_cond_signal(&w->work);
  pthread_mutex_unlock(&w->mu);
}

void ins_writer_drain(ins_writer *w) {
  if (!w) return;
  pthread_mutex_lock(&w->mu);
  while (w->njobs > 0) pthread_cond_wait(&w->space, &w->mu);
  pthread_mutex_unlock(&w->mu);
}

void ins_writer_lock(ins_writer *w) {
  if (w) pthread_mutex_lock(&w->mu);
}

void ins_writer_unlock(ins_writer *w) {
  if (w) pthread_mutex_unlock(&w->mu);
}

double ins_writer_busy(ins_writer *w) {
  if (!w) return 0.0;
  pthread_mutex_lock(&w->mu);
  double b = w->busy;
  pthread_mutex_unlock(&w->mu);
  return b;
}

void ins_writer_destroy(ins_writer **pw) {
  ins_writer *w = *pw;
  if (!w) return;
  pthread_mutex_lock(&w->mu);
  w->stop = true;
  pthread_cond_signal(&w->work);
  pthread_mutex_unlock(&w->mu);
  if (w->started) pthread_join(w->th, NULL); /* runs what is queued first */
  pthread_cond_destroy(&w->work);
  pthread_cond_destroy(&w->space);
  pthread_mutex_destroy(&w->mu);
  ins_free(w);
  *pw = NULL;
}
