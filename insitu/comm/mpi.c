/*
 * comm/mpi.c -- the library's MPI collectives and waits, polite on the output
 * thread.
 *
 * Open MPI (like most MPIs) waits for a message by polling: a rank whose peer
 * is late burns its core in the progress loop.  On the solver's thread that
 * is harmless (it has nothing else to do), but the output thread of
 * output.overlap runs beside the solver on the same cores: at 2 ranks on 2
 * cores, a rank's output thread waiting in an agreement for the other rank's
 * output thread took its core from its own solver (measured: most of the
 * output thread's CPU time at 10^6 nodes, 2 ranks, was spent polling in the
 * shared-memory transport).  On a thread marked with ins_mpi_polite() the
 * calls below start the non-blocking form of the operation and test it: 8
 * tests without a sleep, then sleeps of 10 us doubling up to 0.1 ms between
 * the tests, so a late peer costs the waiting thread latency instead of the
 * solver's cycles.  On other threads they are the blocking calls.  A scene's
 * frame marks the caller's thread polite while it runs (render/scene.c): a
 * rank whose piece is drawn first waits there for the others' renders, and
 * polling would take a core from them (and from the rasteriser threads) on a
 * machine where ranks share cores.
 *
 * Results are those of the blocking calls: the library reduces only with
 * exact operations (MIN/MAX, integer sums, sums where one rank contributes
 * each entry) and moves data, so the algorithm that MPI picks does not change
 * a bit of the output (tests/test_async.c compares overlapped with
 * synchronous output trees at 1, 2 and 4 ranks).
 */
#include "comm.h"
#include "clock.h"

#include <time.h>

static _Thread_local bool t_polite;
static _Thread_local int64_t t_calls;    /* polite waits on this thread */
static _Thread_local double t_seconds;   /* their time */

bool ins_mpi_polite(bool on) {
  bool was = t_polite;
  t_polite = on;
  return was;
}

void ins_mpi_polite_stats(int64_t *calls, double *seconds) {
  *calls = t_calls;
  *seconds = t_seconds;
}

int ins_mpi_waitall(int n, MPI_Request *rq, MPI_Status *st) {
  if (!t_polite) return MPI_Waitall(n, rq, st);
  long ns = 10000;
  double t0 = ins_now();
  t_calls++;
  for (int spin = 0;; spin++) {
    int done = 0;
    int rc = MPI_Testall(n, rq, &done, st);
    if (rc != MPI_SUCCESS || done) {
      t_seconds += ins_now() - t0;
      return rc;
    }
    if (spin < 8) continue; /* a peer that is about to arrive: no sleep yet */
    struct timespec ts = {0, ns};
    nanosleep(&ts, NULL);
    if (ns < 100000) ns *= 2;
  }
}

/* The wait for a non-blocking operation just started (rc: its start's). */
static int wait_started(int rc, MPI_Request *r) {
  return rc == MPI_SUCCESS ? ins_mpi_waitall(1, r, MPI_STATUSES_IGNORE) : rc;
}

int ins_mpi_allreduce(const void *sbuf, void *rbuf, int n, MPI_Datatype t, MPI_Op op,
                      MPI_Comm comm) {
  if (!t_polite) return MPI_Allreduce(sbuf, rbuf, n, t, op, comm);
  MPI_Request r;
  return wait_started(MPI_Iallreduce(sbuf, rbuf, n, t, op, comm, &r), &r);
}

int ins_mpi_allgather(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, int rn,
                      MPI_Datatype rt, MPI_Comm comm) {
  if (!t_polite) return MPI_Allgather(sbuf, sn, st, rbuf, rn, rt, comm);
  MPI_Request r;
  return wait_started(MPI_Iallgather(sbuf, sn, st, rbuf, rn, rt, comm, &r), &r);
}

int ins_mpi_allgatherv(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, const int *rn,
                       const int *displs, MPI_Datatype rt, MPI_Comm comm) {
  if (!t_polite) return MPI_Allgatherv(sbuf, sn, st, rbuf, rn, displs, rt, comm);
  MPI_Request r;
  return wait_started(MPI_Iallgatherv(sbuf, sn, st, rbuf, rn, displs, rt, comm, &r), &r);
}

int ins_mpi_alltoall(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, int rn,
                     MPI_Datatype rt, MPI_Comm comm) {
  if (!t_polite) return MPI_Alltoall(sbuf, sn, st, rbuf, rn, rt, comm);
  MPI_Request r;
  return wait_started(MPI_Ialltoall(sbuf, sn, st, rbuf, rn, rt, comm, &r), &r);
}

int ins_mpi_alltoallv(const void *sbuf, const int *sn, const int *sd, MPI_Datatype st, void *rbuf,
                      const int *rn, const int *rd, MPI_Datatype rt, MPI_Comm comm) {
  if (!t_polite) return MPI_Alltoallv(sbuf, sn, sd, st, rbuf, rn, rd, rt, comm);
  MPI_Request r;
  return wait_started(MPI_Ialltoallv(sbuf, sn, sd, st, rbuf, rn, rd, rt, comm, &r), &r);
}

int ins_mpi_bcast(void *buf, int n, MPI_Datatype t, int root, MPI_Comm comm) {
  if (!t_polite) return MPI_Bcast(buf, n, t, root, comm);
  MPI_Request r;
  return wait_started(MPI_Ibcast(buf, n, t, root, comm, &r), &r);
}

int ins_mpi_gather(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, int rn, MPI_Datatype rt,
                   int root, MPI_Comm comm) {
  if (!t_polite) return MPI_Gather(sbuf, sn, st, rbuf, rn, rt, root, comm);
  MPI_Request r;
  return wait_started(MPI_Igather(sbuf, sn, st, rbuf, rn, rt, root, comm, &r), &r);
}

int ins_mpi_gatherv(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, const int *rn,
                    const int *displs, MPI_Datatype rt, int root, MPI_Comm comm) {
  if (!t_polite) return MPI_Gatherv(sbuf, sn, st, rbuf, rn, displs, rt, root, comm);
  MPI_Request r;
  return wait_started(MPI_Igatherv(sbuf, sn, st, rbuf, rn, displs, rt, root, comm, &r), &r);
}

int ins_mpi_exscan(const void *sbuf, void *rbuf, int n, MPI_Datatype t, MPI_Op op, MPI_Comm comm) {
  if (!t_polite) return MPI_Exscan(sbuf, rbuf, n, t, op, comm);
  MPI_Request r;
  return wait_started(MPI_Iexscan(sbuf, rbuf, n, t, op, comm, &r), &r);
}

int ins_mpi_send(const void *buf, int n, MPI_Datatype t, int dest, int tag, MPI_Comm comm) {
  if (!t_polite) return MPI_Send(buf, n, t, dest, tag, comm);
  MPI_Request r;
  return wait_started(MPI_Isend(buf, n, t, dest, tag, comm, &r), &r);
}

int ins_mpi_recv(void *buf, int n, MPI_Datatype t, int src, int tag, MPI_Comm comm,
                 MPI_Status *st) {
  if (!t_polite) return MPI_Recv(buf, n, t, src, tag, comm, st);
  MPI_Request r;
  int rc = MPI_Irecv(buf, n, t, src, tag, comm, &r);
  return rc == MPI_SUCCESS ? ins_mpi_waitall(1, &r, st == MPI_STATUS_IGNORE ? MPI_STATUSES_IGNORE : st)
                           : rc;
}

/* ---------------------------------------------------------------- point to point, communicators */

int ins_mpi_isend(const void *buf, int n, MPI_Datatype t, int dest, int tag, MPI_Comm comm,
                  MPI_Request *rq) {
  return MPI_Isend(buf, n, t, dest, tag, comm, rq);
}

int ins_mpi_irecv(void *buf, int n, MPI_Datatype t, int src, int tag, MPI_Comm comm,
                  MPI_Request *rq) {
  return MPI_Irecv(buf, n, t, src, tag, comm, rq);
}

bool ins_mpi_usable(void) {
  int init = 0, fin = 0;
  MPI_Initialized(&init);
  MPI_Finalized(&fin);
  return init && !fin;
}

int ins_comm_dup(MPI_Comm comm, MPI_Comm *out) {
  if (MPI_Comm_dup(comm, out) != MPI_SUCCESS) return MPI_ERR_COMM;
  return MPI_Comm_set_errhandler(*out, MPI_ERRORS_RETURN);
}

void ins_comm_free(MPI_Comm *comm) { MPI_Comm_free(comm); }

int ins_comm_rank_size(MPI_Comm comm, int *rank, int *size) {
  int rc = MPI_Comm_rank(comm, rank);
  return rc != MPI_SUCCESS ? rc : MPI_Comm_size(comm, size);
}

int ins_comm_ranks_on_node(MPI_Comm comm) {
  MPI_Comm node;
  int on_node = 1;
  if (MPI_Comm_split_type(comm, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node) == MPI_SUCCESS) {
    MPI_Comm_size(node, &on_node);
    MPI_Comm_free(&node);
  }
  return on_node;
}

int ins_mpi_thread_level(void) {
  int level = MPI_THREAD_SINGLE;
  MPI_Query_thread(&level);
  return level;
}

int ins_mpi_allreduce_bytes(const void *sbuf, void *rbuf, int nbytes, MPI_User_function *fn,
                            MPI_Comm comm) {
  MPI_Datatype t;
  MPI_Op op;
  int rc = MPI_Type_contiguous(nbytes, MPI_BYTE, &t);
  if (rc != MPI_SUCCESS) return rc;
  MPI_Type_commit(&t);
  rc = MPI_Op_create(fn, 0, &op);
  if (rc == MPI_SUCCESS) {
    rc = ins_mpi_allreduce(sbuf, rbuf, 1, t, op, comm);
    MPI_Op_free(&op);
  }
  MPI_Type_free(&t);
  return rc;
}
