/* comm/comm.h -- every MPI call of the library, and the agreement of all ranks on a status. */
#ifndef INSITU_COMM_H
#define INSITU_COMM_H

#include "status.h"
#include <mpi.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* The library's MPI calls (comm/mpi.c): the blocking MPI calls of the same
 * name and arguments, except on a thread marked with ins_mpi_polite(true)
 * (the output thread of output.overlap), where they run the non-blocking form
 * and sleep between tests instead of polling a core away from the solver. */
bool ins_mpi_polite(bool on); /* returns the thread's previous setting */
/* The calling thread's polite waits so far: how many, and their seconds. */
void ins_mpi_polite_stats(int64_t *calls, double *seconds);
int ins_mpi_waitall(int n, MPI_Request *rq, MPI_Status *st);
int ins_mpi_allreduce(const void *sbuf, void *rbuf, int n, MPI_Datatype t, MPI_Op op,
                      MPI_Comm comm);
int ins_mpi_allgather(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, int rn,
                      MPI_Datatype rt, MPI_Comm comm);
int ins_mpi_allgatherv(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, const int *rn,
                       const int *displs, MPI_Datatype rt, MPI_Comm comm);
int ins_mpi_alltoall(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, int rn,
                     MPI_Datatype rt, MPI_Comm comm);
int ins_mpi_alltoallv(const void *sbuf, const int *sn, const int *sd, MPI_Datatype st, void *rbuf,
                      const int *rn, const int *rd, MPI_Datatype rt, MPI_Comm comm);
int ins_mpi_bcast(void *buf, int n, MPI_Datatype t, int root, MPI_Comm comm);
int ins_mpi_gather(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, int rn, MPI_Datatype rt,
                   int root, MPI_Comm comm);
int ins_mpi_gatherv(const void *sbuf, int sn, MPI_Datatype st, void *rbuf, const int *rn,
                    const int *displs, MPI_Datatype rt, int root, MPI_Comm comm);
int ins_mpi_exscan(const void *sbuf, void *rbuf, int n, MPI_Datatype t, MPI_Op op, MPI_Comm comm);
int ins_mpi_send(const void *buf, int n, MPI_Datatype t, int dest, int tag, MPI_Comm comm);
int ins_mpi_recv(void *buf, int n, MPI_Datatype t, int src, int tag, MPI_Comm comm,
                 MPI_Status *st);


/* Non-blocking point to point (wait with ins_mpi_waitall). */
int ins_mpi_isend(const void *buf, int n, MPI_Datatype t, int dest, int tag, MPI_Comm comm,
                  MPI_Request *rq);
int ins_mpi_irecv(void *buf, int n, MPI_Datatype t, int src, int tag, MPI_Comm comm,
                  MPI_Request *rq);
/* The library's own communicator: a duplicate whose errors return codes
 * (MPI_ERRORS_RETURN) instead of ending the process.  Collective. */
int ins_comm_dup(MPI_Comm comm, MPI_Comm *out);
/* MPI can be used: MPI_Init done and MPI_Finalize not yet (asked without
 * touching any communicator; safe before MPI_Init and after MPI_Finalize). */
bool ins_mpi_usable(void);
void ins_comm_free(MPI_Comm *comm);
int ins_comm_rank_size(MPI_Comm comm, int *rank, int *size);
/* Ranks of comm on this node (1 when that cannot be found out).  Collective. */
int ins_comm_ranks_on_node(MPI_Comm comm);
/* The thread level MPI was initialised with. */
int ins_mpi_thread_level(void);
/* Allreduce of one block of nbytes with a user reduction fn. */
int ins_mpi_allreduce_bytes(const void *sbuf, void *rbuf, int nbytes, MPI_User_function *fn,
                            MPI_Comm comm);
/* The one check of an MPI return: record "<what> failed (<code>)" in e and
 * return INS_ERR_MPI from the calling function. */
#define INS_MPI(e, call, what)                                                                     \
  do {                                                                                             \
    int ins__rc = (call);                                                                          \
    if (ins__rc != MPI_SUCCESS)                                                                    \
      return INS_ERR((e), INS_ERR_MPI, "%s failed (MPI error %d)", (what), ins__rc);              \
  } while (0)

/* Agree on a status across ranks (comm/agree.c): if any rank failed, every
 * rank returns an error; the failing rank keeps its own message, the others get
 * INS_ERR_REMOTE naming the lowest failing rank.  Collective.
 * ins_agree(ctx, ...) on the context's communicator and error record. */
ins_status ins_comm_agree(MPI_Comm comm, int rank, ins_err *err, ins_status local,
                          const char *phase);
/* MIN over an ok flag (1/0); 0 when the reduction itself fails.  Collective;
 * works before a context exists. */
int ins_comm_agree_flag(MPI_Comm comm, int ok);
/* The status of the first failing rank of the calling thread's last
 * ins_comm_agree (INS_OK when none failed): what a rank that got
 * INS_ERR_REMOTE uses to take the same decision as the failing one. */
ins_status ins_comm_agreed_status(void);
/* Whether every rank passes mine != 0: *all.  INS_ERR_MPI naming `what` when
 * the reduction fails (*all is then false).  Collective.  The one way the
 * library asks "did every rank succeed?" short of agreeing a status. */
ins_status ins_comm_all(MPI_Comm comm, ins_err *e, int mine, bool *all, const char *what);

/* The one all-to-all of variable-size records (comm/exchange.c): scount[r]
 * records of `rec` bytes go to rank r, one rank after the other in `send`;
 * *recv (ins_malloc'd; the caller frees it) receives the records from rank 0,
 * 1, ... in order, *nrecv their number and rcount[r] (P ints, may be NULL)
 * how many came from rank r.  `local` is this rank's status going in (with
 * `agreed`, the caller has already agreed on the ranks that it is INS_OK
 * everywhere, and the first agreement is skipped).  Failures -- local ones,
 * memory, more than INT_MAX bytes on a rank -- are agreed on before each
 * collective, so every rank returns success or every rank an error (the
 * failing rank's own, INS_ERR_REMOTE on the others).  `what` names the
 * exchange in messages.  Collective. */
ins_status ins_comm_exchange(MPI_Comm comm, int rank, ins_err *e, ins_status local, bool agreed,
                             const char *what, const void *send, const int *scount, size_t rec,
                             void **recv, int64_t *nrecv, int *rcount);

#endif
