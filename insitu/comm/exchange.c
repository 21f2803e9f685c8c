/* comm/exchange.c -- the library's one all-to-all of variable-size records
 * (comm.h: ins_comm_exchange): counts first, then the records, with the
 * failures of every rank agreed on before each collective so that no rank is
 * left waiting in one that another rank skipped. */
#include "alloc.h"
#include "comm.h"
#include <limits.h>

ins_status ins_comm_exchange(MPI_Comm comm, int rank, ins_err *e, ins_status local, bool agreed,
                             const char *what, const void *send, const int *scount, size_t rec,
                             void **recv, int64_t *nrecv, int *rcount) {
  *recv = NULL;
  *nrecv = 0;
  int p = 0;
  if (MPI_Comm_size(comm, &p) != MPI_SUCCESS)
    return INS_ERR(e, INS_ERR_MPI, "%s: MPI_Comm_size failed", what);
  int *cnt = ins_calloc((size_t)p * 5, sizeof(int));
  ins_status st = local;
  if (!cnt && st == INS_OK) st = INS_ERR(e, INS_ERR_NOMEM, "%s: out of memory", what);
  if (!agreed || st != INS_OK) st = ins_comm_agree(comm, rank, e, st, what);
  if (st != INS_OK) {
    ins_free(cnt);
    return st;
  }
  int *rc = cnt, *sdisp = cnt + p, *rdisp = cnt + 2 * p, *sb = cnt + 3 * p, *rb = cnt + 4 * p;
  if (ins_mpi_alltoall(scount, 1, MPI_INT, rc, 1, MPI_INT, comm) != MPI_SUCCESS) {
    ins_free(cnt);
    return INS_ERR(e, INS_ERR_MPI, "%s: MPI_Alltoall of the counts failed", what);
  }
  int64_t ts = 0, tr = 0;
  for (int r = 0; r < p; r++) {
    ts += scount[r];
    tr += rc[r];
  }
  if ((ts > tr ? ts : tr) * (int64_t)rec > INT_MAX)
    st = INS_ERR(e, INS_ERR_INTERNAL, "%s: more than %d bytes to exchange on one rank", what,
                 INT_MAX);
  for (int64_t r = 0, s = 0, q = 0; st == INS_OK && r < p; r++) {
    sdisp[r] = (int)(s * (int64_t)rec);
    rdisp[r] = (int)(q * (int64_t)rec);
    sb[r] = (int)(scount[r] * (int64_t)rec);
    rb[r] = (int)(rc[r] * (int64_t)rec);
    s += scount[r];
    q += rc[r];
  }
  if (st == INS_OK) {
    *recv = ins_malloc((size_t)(tr > 0 ? tr : 1) * rec);
    if (!*recv) st = INS_ERR(e, INS_ERR_NOMEM, "%s: out of memory", what);
  }
  st = ins_comm_agree(comm, rank, e, st, what);
  if (st == INS_OK &&
      ins_mpi_alltoallv(send, sb, sdisp, MPI_BYTE, *recv, rb, rdisp, MPI_BYTE, comm) != MPI_SUCCESS)
    st = INS_ERR(e, INS_ERR_MPI, "%s: MPI_Alltoallv failed", what);
  if (st == INS_OK) {
    *nrecv = tr;
    if (rcount) memcpy(rcount, rc, (size_t)p * sizeof(int));
  } else {
    ins_free(*recv);
    *recv = NULL;
  }
  ins_free(cnt);
  return st;
}
