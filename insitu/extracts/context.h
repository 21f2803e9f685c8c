/* runtime/context.h -- the context: the state of one ins_context handle. */
#ifndef INSITU_CONTEXT_H
#define INSITU_CONTEXT_H

#include "comm.h"
#include "log.h"
#include "extract.h"
#include "partition_match.h"

/* ---------------------------------------------------------------- context */
struct ins_context_s {
  MPI_Comm comm;
  int rank, size;
  ins_err err;                 /* last error */
  ins_cfg cfg;
  bool have_cfg;
  char out_dir[512];
  long every;                  /* output.every */
  bool compress;               /* output.compress (zlib) */
  bool fsync;                  /* output.fsync: fsync every extract file and its directory */
  bool async;                  /* output.async: a background thread writes the files */
  bool release_threads;        /* output.release_threads: end the OpenMP team after a step */
  bool keep_heap;              /* output.keep_heap: raise glibc's thresholds when scenes render */
  bool pool_held;           /* holds the kernels' helper threads (core/pool.h) */
  struct ins_worker *writer;   /* core/worker.h (NULL when synchronous) */
  uint64_t act_version;        /* bumped whenever this rank's SEVA state changes */
  uint64_t seva_gen;           /* bumped at every SEVA build (a commit, or its retry) */
  /* The sorted pairs of mesh edges of the faces paired with other ranks,
   * which every isosurface's and cut plane's seam looks its edges up in
   * (extracts/seams.c): built once per SEVA build (seam_fp_gen = seva_gen; 0: not
   * built), freed with the SEVA structures. */
  void *seam_fp;
  int64_t seam_nfp;
  uint64_t seam_fp_gen;
  uint64_t act_gversion;       /* bumped (on every rank) whenever any rank's activity changes */
  int max_failures;            /* output.max_failures: switch an extract off after N */
  int threads;
  int verbose;
  ins_mesh mesh;
  int n_fields;
  int64_t fields_cap;
  ins_field **fields;          /* each field allocated on its own: pointers stay valid */
  void **act_copy;             /* per block: bytes of the activity vector last seen */
  const char **declared_fields; /* from ins_options.fields, or NULL */
  ins_seva seva;
  /* planar mesh: the quads' edge adjacency (nbr, kernels/planar.h; n_hex = the
   * number of quads) and its edges paired with other ranks (remote_*, peer_*:
   * seva/partition_match.h, ins_seva_match_planar); nothing else is set */
  ins_seva planar_seva;
  ins_seva_state st;
  bool seva_built;
  int64_t *changed_hex, *changed_shell, *changed_remote; /* scratch lists */
  int64_t changed_hex_cap, changed_shell_cap, changed_remote_cap;
  uint8_t *remote_tmp;
  int64_t remote_tmp_cap;
  int n_extracts;
  ins_extract *extracts;
  ins_stats stats;
  int64_t step;                /* current step (valid inside ins_execute) */
  double time;
  int64_t n_inverted;          /* inverted/zero-volume hexes seen at commit */
  bool activity_resync;        /* an activity update failed part-way: rebuild it in full */
  struct ins_scenes *scenes;   /* render/scene.c: scenes, recorders, in-between state (or NULL) */
  bool overlap;                /* output.overlap: output steps run on a library thread */
  struct ins_pipeline *pipe;   /* pipeline.c (NULL when synchronous) */
  double step_dt;              /* solver time since the previous ins_execute (-1: first) */
  double last_call_time;       /* time of the previous ins_execute (stats.steps > 1) */
  char **need_names;           /* fields extracts read without the config naming them */
  int n_need_names;
  bool reload;                 /* output.reload: watch the config file (runtime/reload.c) */
  char *config_path;           /* the config file (NULL: given as text) */
  int64_t config_mtime;        /* rank 0: its modification time last seen, ns */
  ins_cfg *old_cfgs;           /* configs replaced by reloads (kept extracts point into them) */
  int n_old_cfgs;
  struct ins_queries *queries; /* runtime/queries.c: queries, plots and triggers (or NULL) */
  struct ins_hexidx *hexidx;   /* extracts/extract.c: the hex index of the volumetric extracts (or NULL) */
  int64_t last_step;           /* step of the previous ins_execute (have_last_step) */
  bool have_last_step;
  bool warned_repeat, warned_back; /* said once: a repeated / an earlier step */
  struct ins_live *live;       /* output/live.c: the live stream's server (rank 0), or NULL */
  struct {
    bool on;                   /* output.live given */
    bool edit;                 /* output.live.edit: pages may send a config (runtime/reload.c) */
    char *text;                /* rank 0, with edit: the config text given (not a file) */
    int port, queue, max_viewers, max_mb;
    char bind[64];
    char assets[512];          /* "" : $INSITU_VIEW_ASSETS or the installed page */
  } live_cfg;
};


/* Record an error on the context (the message is kept for ins_last_error). */
#define INS_CTX_ERR(ctx, st, ...) INS_ERR(&(ctx)->err, (st), __VA_ARGS__)


/* Warnings and status agreement with the context's verbosity, rank, communicator
 * and error record (core/log.h, comm/comm.h). */
#define ins_warn(ctx, ...) ins_log_warn((ctx)->verbose, (ctx)->rank, __VA_ARGS__)
#define ins_agree(ctx, local, phase) \
  ins_comm_agree((ctx)->comm, (ctx)->rank, &(ctx)->err, (local), (phase))

/* What point location walks through (locate.h): the SEVA face adjacency and
 * hex activity, or on a planar mesh (ins_mesh.planar) the quads' edge
 * adjacency and shell activity. */
static inline const int32_t *ins_ctx_loc_nbr(const struct ins_context_s *ctx) {
  return ctx->mesh.planar ? ctx->planar_seva.nbr : ctx->seva.nbr;
}
/* The structure that names the remote faces of that adjacency (INS_NBR_REMOTE
 * slots: remote_*, peer_*): the SEVA one, or the planar mesh's edges. */
static inline const ins_seva *ins_ctx_loc_seva(const struct ins_context_s *ctx) {
  return ctx->mesh.planar ? &ctx->planar_seva : &ctx->seva;
}
static inline const uint8_t *ins_ctx_loc_act(const struct ins_context_s *ctx) {
  return ctx->mesh.planar ? ctx->st.shell_act : ctx->st.act;
}

/* The partition view of a context (seva/partition_match.h). */
#define INS_PART(ctx)                                                                              \
  (&(ins_part){(ctx)->comm, (ctx)->rank, (ctx)->size, &(ctx)->err, &(ctx)->seva, &(ctx)->mesh})

#endif
