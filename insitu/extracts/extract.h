/* extracts/extract.h -- one extract type behind one ops table, and what every extract shares. */
#ifndef INSITU_EXTRACT_H
#define INSITU_EXTRACT_H

#include "config.h"
#include "polydata.h"
#include "hex_index.h"
#include "field.h"
#include "seva.h"

typedef struct ins_extract ins_extract;

/* One extract type (surface, isosurface, ...).  Registered in extract.c.
 * parse: read the type's own keys from the config map `node` (the generic keys
 *   type/fields/every/displacement_scale/displacement_field are read before).
 * prepare: called once at mesh commit (after SEVA is built); may be NULL.
 * run: build this rank's geometry for the current step into ex->pd.  Local work
 *   only: no MPI calls (the context agrees on the status across ranks after),
 *   unless `collective` is set: then run may communicate on ctx->comm but must
 *   reach every collective call even after a local error (carry the error on).
 *   A failed run may leave ex->pd half-filled: ins_extract_run resets it.
 * on_failure: called after a failed run, to drop other state the run had begun
 *   to keep (a cache); may be NULL.
 * destroy: free ex->priv. */
typedef struct ins_extract_ops {
  const char *type;
  ins_status (*parse)(ins_context ctx, ins_extract *ex, ins_cfg_node *node);
  ins_status (*prepare)(ins_context ctx, ins_extract *ex);
  ins_status (*run)(ins_context ctx, ins_extract *ex);
  void (*on_failure)(ins_extract *ex);
  void (*destroy)(ins_extract *ex);
  bool collective;
  bool writes_vtk;   /* false for extracts that write their own files (probes CSV) */
} ins_extract_ops;

struct ins_extract {
  char name[INS_NAME_MAX];
  const ins_extract_ops *ops;
  void *priv;
  ins_cfg_node *node;          /* its config map (for error positions) */
  long every;                  /* write every N steps (0: output.every) */
  const char **fields;         /* names from `fields:` (pointers into cfg) */
  int nfields;
  ins_cfg_node *fields_node;
  double displacement_scale;   /* 0: undeformed */
  const char *displacement_field;
  ins_polydata pd;             /* this rank's geometry of the last run */
  /* `clip: {point, normal}` on any extract with geometry but `surface` (which
   * clips its own): the run builds into `unclipped` (the extract finds its own
   * last result there) and pd is its plane clip, (x - point).normal >= 0 */
  bool clip;
  bool clip_cap;                 /* clip: {cap: true}: close the cut of a closed surface */
  double clip_pt[3], clip_n[3];
  ins_polydata unclipped;
  /* series (.pvd) state, rank 0 */
  int64_t n_out, out_cap;
  int64_t *out_step;
  double *out_time;
  int64_t *out_file;           /* entry i names the files of step out_file[i] */
  /* reuse of unchanged output: run sets `unchanged` when ex->pd is identical to
   * what the files of step file_step hold (have_files); the step is then
   * listed in the .pvd with those files and nothing is written. */
  bool unchanged;
  /* Set by a run of an extract that writes at its own cadence (writes_vtk
   * false: particles run every step): write the files of this step now. */
  bool write_now;
  bool have_files;
  int64_t file_step;
  uint64_t pd_version, file_version; /* content version of ex->pd (bumped by extracts
                                        that set `unchanged`), and of the files */
  struct ins_series_async *async; /* output/series.c: steps queued on the asynchronous writer */
  /* figures */
  double seconds;
  int64_t bytes;
  int64_t bytes_async;         /* written by the writer thread (under its lock) */
  int64_t cells;
  int failures;                /* in a row */
  bool disabled;               /* switched off (a failure that is not the disk's) */
  int64_t resume_at;           /* suspended (disk full) until ctx->stats.steps reaches it */
  int64_t backoff;             /* calls skipped at the next suspension (1, 2, 4 ... 32) */
  int64_t suspended_since;     /* stats.steps at the first failure of the period (-1: none) */
  bool said_suspended;         /* warned for the current period */
  double t_compute, t_write;   /* main thread: run, and write (or hand-off) */
  double t_compute1;           /* the first output's compute (builds, fresh buffers) */
  double t_encode, t_io;       /* encoding+compression, file output (writer lock when async) */
  int64_t n_written, n_reused; /* output steps written, and listed with earlier files */
  /* triggers (runtime/triggers.c): a gated extract runs only while a
   * trigger's window is open (gate_open), or once for a snapshot (snap) */
  bool gated, gate_open, snap;
  bool ran;                    /* ran at the current step */
  struct ins_prering *pre;     /* pre-trigger history (NULL: none) */
};

/* The failure policy: after output.max_failures failures in a row an
 * extract is switched off, unless the failures are the disk's (INS_ERR_IO,
 * INS_ERR_NOMEM: `transient`): then it is suspended and retried after 1, 2,
 * 4 ... at most 32 calls of ins_execute while it fails, said once per period
 * (`cause`: the failure's message; when it is ctx->err.msg the note is added
 * to it); a success ends the period.  Callers agree on the outcome, so every
 * rank keeps the same state. */
void ins_extract_failed(ins_context ctx, ins_extract *ex, bool transient, const char *cause);
void ins_extract_succeeded(ins_context ctx, ins_extract *ex);
/* Not switched off and not suspended at this call of ins_execute. */
bool ins_extract_runs(ins_context ctx, const ins_extract *ex);

ins_status ins__extract_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node);
ins_status ins__extract_check_fields(ins_context ctx, ins_extract *ex);
void ins__extract_free(ins_extract *ex);

/* All extract types known to the library (NULL-terminated). */
extern const ins_extract_ops *const ins_extract_types[];
extern const ins_extract_ops ins_extract_surface_ops;
/* Volumetric extracts (isosurface.c, cutplane.c, threshold.c, edges.c, reference.c). */
extern const ins_extract_ops ins_extract_isosurface_ops, ins_extract_cutplane_ops;
extern const ins_extract_ops ins_extract_threshold_ops;
extern const ins_extract_ops ins_extract_edges_ops, ins_extract_reference_ops;
/* vector_grid.c, particles.c, probes.c (point location: kernels/locate.h) */
extern const ins_extract_ops ins_extract_vector_grid_ops, ins_extract_particles_ops;
extern const ins_extract_ops ins_extract_probes_ops;

/* Build the external surface of an arbitrary SEVA state into pd (reset first):
 * beams of active beam2 elements as lines, then visible hex faces and active
 * shells (shell_act_override, n_shell bytes, replaces st->shell_act when not
 * NULL) as polygons; point array "Normals" (averaged, split at corners sharper
 * than feature_angle degrees), the fields of ex->fields, cell arrays "material"
 * and "element_id".  Coordinates deformed as ex asks.  Local, no MPI. */
ins_status ins_surface_build(ins_context ctx, ins_extract *ex, const ins_seva_state *st,
                             const uint8_t *shell_act_override, ins_polydata *pd,
                             double feature_angle);


/* Node coordinates for extracts, deformed by `scale * displacement` when the
 * extract asks for it. */
void ins_extract_node_xyz(ins_context ctx, const ins_extract *ex, const ins_field *disp, int64_t i,
                          double p[3]);


/* The context's hex index, shared by its isosurfaces and cut planes (built
 * on first use; extract.c).  The index type is in kernels/hex_index.h. */
struct ins_hexidx;
ins_status ins_ctx_hexidx(ins_context ctx, const struct ins_hexidx **ix);
/* Free the context's hex index (extract.c; nothing when none was built). */
void ins_ctx_hexidx_free(ins_context ctx);

/* Run one extract for the current step into ex->pd, agreeing its status over
 * the ranks (a collective run communicates itself, a local one is agreed after).
 * Collective.  The one way every caller runs an extract. */
ins_status ins_extract_run(ins_context ctx, ins_extract *ex);

/* Record that an extract reads field `name` without its config naming it, so
 * that output.overlap copies it (runtime/pipeline.c reads the list). */
ins_status ins_extract_need_field(ins_context ctx, const char *name);

#endif
