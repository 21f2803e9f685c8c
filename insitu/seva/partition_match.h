/* seva/partition_match.h -- faces and nodes shared with other ranks: matched once, exchanged per step. */
#ifndef INSITU_PARTITION_MATCH_H
#define INSITU_PARTITION_MATCH_H

#include "seva.h"

/* Tests: ins__alloc_count() before and after the partition matching of the
 * last commit (runtime/context.c), to fail each of its allocations in turn. */
extern long ins__match_allocs[2];

/* What the partition matching and the exchanges work on: the communicator,
 * this rank, the error record, the SEVA structures and the mesh (a context
 * passes its own: INS_PART(ctx) in extracts/context.h). */
typedef struct ins_part {
  MPI_Comm comm;
  int rank, size;
  ins_err *err;
  ins_seva *seva;
  const ins_mesh *mesh;
} ins_part;

/* Exchange, with the peer ranks of partition-boundary faces, the activity of
 * the local hexes behind each remote face and of the local shells lying on
 * other ranks' hex faces: act[h] (0/1 per local hex) and shell_act[s] in,
 * remote_act[k] (ins_seva_n_remote_act entries) out.  Collective (point-to-point
 * with the peers; every rank must call it, ranks without peers too). */
ins_status ins_seva_exchange_remote(const ins_part *pt, const uint8_t *act, const uint8_t *shell_act,
                                   uint8_t *remote_act);
/* Match unpaired faces across ranks by global node ids (partition_match.c), and the
 * nodes shared with other ranks.  Collective. */
ins_status ins_seva_match_remote(const ins_part *pt);
/* The same for a planar mesh's quad edges: pt->seva holds only the edge
 * adjacency (nbr: 6 slots per quad, kernels/planar.h; n_hex: the number of
 * quads); its edges left INS_NBR_BOUNDARY (slots f < 4) are paired with the
 * same edge (global node ids) of another rank, marked INS_NBR_REMOTE and
 * listed in remote_* / peer_* as partition faces are.  Collective. */
ins_status ins_seva_match_planar(const ins_part *pt);
/* Index of a local node among the shared ones (seva.n_shared), or -1. */
int64_t ins_shared_index(const ins_seva *s, int64_t node);

/* Exchange k doubles per shared node with every other rank holding the node.
 * send: n_shared*k by shared index (NULL: zeros).  recv: n_shent*k by entry
 * (NULL: discarded); only the entries whose node has sel[idx] != 0 are
 * exchanged (NULL: all), and sel must agree on both sides (derive it from a
 * value already summed over the ranks).  `local` is the caller's status so
 * far: when any rank passes an error, no message is sent and every rank
 * returns an error (the failing one its own).  Collective on pt->comm. */
ins_status ins_shared_exchange(const ins_part *pt, ins_status local, const double *send, int k,
                               const uint8_t *sel, double *recv);
/* vals (n_shared*k) += the values of the other ranks holding each node: the
 * sum over all ranks.  Collective, as ins_shared_exchange. */
ins_status ins_shared_sum(const ins_part *pt, ins_status local, double *vals, int k);

#endif
