/*
 * writer.h -- the asynchronous writer thread (writer.c): a bounded FIFO of
 * jobs run on one background thread.  No MPI on that thread.
 */
#ifndef INSITU_WRITER_H
#define INSITU_WRITER_H

#include "status.h"

typedef struct ins_job ins_job;
struct ins_job {
  ins_job *next;                   /* queue link (writer-owned while queued) */
  ins_status (*run)(ins_job *j);   /* on the writer thread; fills j->err on failure */
  void (*done)(ins_job *j);        /* on the writer thread, queue lock held; may free j */
  int64_t bytes;                   /* memory the job holds (for the queue's byte bound) */
  ins_status status;               /* result of run */
  ins_err err;
};

typedef struct ins_writer ins_writer;

/* Start the thread.  At most max_jobs jobs and max_bytes bytes are queued (a
 * single larger job is let through alone). */
ins_status ins_writer_create(ins_err *e, int max_jobs, int64_t max_bytes, ins_writer **w);
/* Queue a job; waits while the queue is full. */
void ins_writer_submit(ins_writer *w, ins_job *j);
/* Wait until every queued job has run. */
void ins_writer_drain(ins_writer *w);
/* The queue lock (results published by `done` callbacks are read under it). */
void ins_writer_lock(ins_writer *w);
void ins_writer_unlock(ins_writer *w);
/* Seconds the thread spent running jobs so far. */
double ins_writer_busy(ins_writer *w);
/* Run what is queued, stop the thread, free. */
void ins_writer_destroy(ins_writer **w);

#endif
