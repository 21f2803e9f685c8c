/* comm/agree.c -- agreement of all ranks on the outcome of a collective phase.
 * Every collective phase of the library ends in one of these, so that a failure
 * on one rank becomes the same status on all ranks and no rank is left waiting
 * in a collective that another rank skipped. */
#include "comm.h"
#include <limits.h>

int ins_comm_agree_flag(MPI_Comm comm, int ok) {
  int all = 0;
  if (ins_mpi_allreduce(&ok, &all, 1, MPI_INT, MPI_MIN, comm) != MPI_SUCCESS) return 0;
  return all;
}

ins_status ins_comm_all(MPI_Comm comm, ins_err *e, int mine, bool *all, const char *what) {
  int ok = mine != 0, every = 0;
  *all = false;
  if (ins_mpi_allreduce(&ok, &every, 1, MPI_INT, MPI_MIN, comm) != MPI_SUCCESS)
    return INS_ERR(e, INS_ERR_MPI, "MPI_Allreduce failed %s", what);
  *all = every != 0;
  return INS_OK;
}

static _Thread_local ins_status t_agreed;

ins_status ins_comm_agreed_status(void) { return t_agreed; }

ins_status ins_comm_agree(MPI_Comm comm, int rank, ins_err *err, ins_status local,
                          const char *phase) {
  t_agreed = INS_OK;
  int mine = local == INS_OK ? INT_MAX : rank, first = INT_MAX;
  if (ins_mpi_allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, comm) != MPI_SUCCESS)
    return INS_ERR(err, INS_ERR_MPI, "%s: MPI_Allreduce failed while agreeing on the status",
                   phase);
  if (first == INT_MAX) return INS_OK;
  /* Everyone learns the first failing rank's status and message. */
  struct {
    int status;
    char msg[sizeof err->msg];
  } buf;
  if (rank == first) {
    buf.status = (int)local;
    memcpy(buf.msg, err->msg, sizeof buf.msg);
  }
  if (ins_mpi_bcast(&buf, (int)sizeof buf, MPI_BYTE, first, comm) != MPI_SUCCESS)
    return INS_ERR(err, INS_ERR_MPI, "%s: MPI_Bcast of the error message failed", phase);
  t_agreed = (ins_status)buf.status;
  if (rank == first || local != INS_OK) return local;
  buf.msg[sizeof buf.msg - 1] = 0;
  return INS_ERR(err, INS_ERR_REMOTE, "rank %d failed (%s): %s", first, phase, buf.msg);
}
