/* seva/seva.h -- the SEVA face structures: built once, updated incrementally with element activity. */
#ifndef INSITU_SEVA_H
#define INSITU_SEVA_H

#include "mesh.h"

/* Face slots: slot = 6*h + f for hex h (over all hex blocks) and local face f.
 * nbr[slot]: the partner slot when the face is shared by two local hexes,
 * INS_NBR_BOUNDARY when unpaired, INS_NBR_DEGENERATE when the face has fewer
 * than 3 distinct nodes (no face), INS_NBR_REMOTE when paired with a face on
 * another rank (see remote_* below). */
#define INS_NBR_BOUNDARY (-1)
#define INS_NBR_DEGENERATE (-2)
#define INS_NBR_REMOTE (-3)

typedef struct ins_seva {
  int64_t n_hex, n_shell;
  int32_t *nbr;             /* 6*n_hex */
  /* shells lying on hex faces: sorted by hex slot */
  int64_t n_cover;
  int32_t *cover_slot;      /* hex slot */
  int32_t *cover_shell;     /* shell index (over all shell blocks) */
  int32_t *cover_by_shell;  /* indices into cover_* sorted by shell (binary search) */
  /* partition-boundary faces paired with another rank */
  int64_t n_remote;
  int32_t *remote_slot;     /* local slot, ordered by (peer rank, pair id) */
  int32_t *remote_rank;
  int32_t *remote_sorted;   /* indices into remote_* sorted by remote_slot (binary search) */
  int n_peers;
  int *peer_rank, *peer_first, *peer_count; /* ranges into remote_* per peer */
  /* shells on another rank lying on local hex faces ("remote covers"): entry
   * r is one (peer rank, shell) pair, ordered by (peer, the peer's shell
   * index); its activity is remote_act[n_remote + r], and the faces it covers
   * are in cover_* with cover_shell = -(r + 1).  The other way round, the
   * local shells whose activity peers need: rsend_shell, ordered by (peer,
   * shell).  Built with the partition faces (seva/partition_match.c). */
  int64_t n_rcov;
  int n_rcov_peers;
  int *rcov_peer_rank, *rcov_peer_first, *rcov_peer_count;
  int64_t n_rsend;
  int32_t *rsend_shell;
  int n_rsend_peers;
  int *rsend_peer_rank, *rsend_peer_first, *rsend_peer_count;
  int64_t n_dup_faces;      /* faces found more than twice (bad mesh) */
  /* nodes held by other ranks too (same global id), for sums over ranks
   * (ins_shared_exchange); built with the partition faces */
  int64_t n_shared;
  int32_t *shared_node;     /* local node index, sorted (binary search) */
  int64_t n_shent;          /* (peer, node) entries, grouped by peer, by global id */
  int32_t *shent_idx;       /* index into shared_node */
  int n_shpeers;
  int *shpeer_rank, *shpeer_first, *shpeer_count; /* ranges into shent_* per peer */
} ins_seva;

/* A visibility state over the SEVA topology for one activity pattern (the
 * solver's, or a threshold's combined with it).  vis bit f of vis[h] says hex
 * face f is drawn; shell_vis[s] says shell s is drawn. */
typedef struct ins_seva_state {
  uint8_t *act;             /* n_hex hex activity (0/1) */
  uint8_t *shell_act;       /* n_shell */
  uint8_t *remote_act;      /* n_remote + n_rcov: activity of the remote partner element,
                               then of the remote covering shells */
  uint8_t *vis;             /* n_hex: bits 0..5 */
  int64_t n_visible;        /* drawn hex faces */
} ins_seva_state;

/* Build the topology from the mesh (hex and shell blocks).  Kernel, no MPI.
 * ins__seva_force_generic = 1 (tests only) takes the general path even where
 * the packed-key radix path applies; both give the same topology. */
extern int ins__seva_force_generic;
ins_status ins_seva_build(ins_err *e, const ins_mesh *m, ins_seva *s);
void ins_seva_free(ins_seva *s);
/* Full recompute of a state from activity arrays (1 byte per element).
 * ins_seva_state_init: a state with every element active, computed;
 * ins_seva_state_alloc: the same arrays, every element active, no face drawn
 * yet (for a caller that sets the activity and then calls
 * ins_seva_state_full). */
ins_status ins_seva_state_init(ins_err *e, const ins_seva *s, ins_seva_state *st);
ins_status ins_seva_state_alloc(ins_err *e, const ins_seva *s, ins_seva_state *st);
void ins_seva_state_full(const ins_seva *s, ins_seva_state *st);
/* Apply changed activity: for hexes in list `hex` (new values already in
 * st->act) and shells in `shell`, update only their faces. */
void ins_seva_state_update(const ins_seva *s, ins_seva_state *st, const int64_t *hex, int64_t nh,
                           const int64_t *shell, int64_t ns);
/* Entries of remote_act (partner hexes, then covering shells on other ranks). */
static inline int64_t ins_seva_n_remote_act(const ins_seva *s) { return s->n_remote + s->n_rcov; }
/* Add covers of local hex slots by remote covering shells (cover_shell < 0):
 * merged into cover_* (kept sorted).  Kernel. */
ins_status ins_seva_add_covers(ins_err *e, ins_seva *s, const int32_t *slot, const int32_t *code,
                               int64_t n);
/* Remote activity changed for entries `idx` of remote_act (partner hexes
 * below n_remote, covering shells above). */
void ins_seva_state_update_remote(const ins_seva *s, ins_seva_state *st, const int64_t *idx,
                                  int64_t n);
void ins_seva_state_free(ins_seva_state *st);
/* Index into remote_* of a slot marked INS_NBR_REMOTE (binary search on
 * remote_sorted), or -1. */
int64_t ins_seva_remote_index(const ins_seva *s, int64_t slot);
/* Active owners of the face at a slot (0, 1 or 2). */
int ins_seva_face_count(const ins_seva *s, const ins_seva_state *st, int64_t slot);

#endif
