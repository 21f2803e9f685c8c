/*
 * insitu.h -- public API of the insitu in-situ co-processing library.
 *
 * A finite-element solver links the library, describes its mesh and fields as
 * *views* onto its own arrays (read in place, never written), and calls
 * ins_execute() once per time step.  The library builds the SEVA face
 * structures once, follows element failure incrementally, and writes the
 * graphics extracts and frames the YAML config file asks for.
 *
 * Conventions
 *  - Every function returns an ins_status; INS_OK is 0.  A readable message for
 *    the last failure on a context is returned by ins_last_error().
 *  - Nothing in the library aborts, exits or asserts.
 *  - "Collective" means every rank of the context's communicator must make the
 *    call, in the same order.  A collective call returns the same status on
 *    every rank (if one rank fails, all ranks return INS_ERR_REMOTE or the
 *    failing rank's status).
 *  - Handles are opaque.  ins_context_destroy() takes the address of the
 *    handle, accepts NULL and sets the handle to NULL.
 *  - Arrays passed in are borrowed: the caller keeps ownership and must keep
 *    them alive (at the same address) until the context is destroyed or the
 *    view is replaced by a new call with the same name/block.
 *  - Threads: a context is used from one thread at a time (the solver's).
 *    Different contexts may be used from different threads.  With
 *    output.overlap the library runs the output steps on a thread of its own;
 *    every call on the context first waits for the step in flight, so the
 *    solver may change its arrays as soon as a call returns.  MPI must then be
 *    initialised with MPI_THREAD_MULTIPLE (the library falls back to
 *    synchronous output and says so otherwise).  ins_status_string() and
 *    ins_version() may be called from any thread.
 *  - Only the functions declared here are exported by the shared library.
 */
#ifndef INSITU_H
#define INSITU_H

#include <stddef.h>
#include <stdint.h>
#include <mpi.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The shared library exports these declarations only (it is built with hidden
 * visibility). */
#if defined(__GNUC__)
#define INS_EXPORT __attribute__((visibility("default")))
#else
#define INS_EXPORT
#endif

#define INSITU_VERSION_MAJOR 0
#define INSITU_VERSION_MINOR 1
#define INSITU_VERSION_PATCH 0
#define INSITU_VERSION_STRING "0.1.0"

/** Status codes. */
typedef enum ins_status {
  INS_OK = 0,
  INS_ERR_ARG,         /**< invalid argument (NULL pointer, bad enum, negative size) */
  INS_ERR_NOMEM,       /**< an allocation failed */
  INS_ERR_CONFIG,      /**< the config file is malformed or names something unknown */
  INS_ERR_MESH,        /**< the mesh description is invalid (connectivity, NaN coordinates) */
  INS_ERR_FIELD,       /**< a field is missing, has the wrong shape, or holds bad values */
  INS_ERR_IO,          /**< a file could not be written (disk full, permissions) */
  INS_ERR_MPI,         /**< an MPI call failed */
  INS_ERR_STATE,       /**< call made in the wrong order (e.g. mesh changed after commit) */
  INS_ERR_UNSUPPORTED, /**< feature not compiled in (e.g. video without libavcodec) */
  INS_ERR_REMOTE,      /**< another rank failed in a collective phase */
  INS_ERR_INTERNAL     /**< an internal invariant was violated (a library bug) */
} ins_status;

/** Element types.  Local node numbering follows Exodus II / Patran:
 *  hex8 nodes 0-3 counter-clockwise on the bottom face, 4-7 above them;
 *  quad4 shells 0-3 counter-clockwise (normal by the right-hand rule);
 *  beam2 nodes 0,1.  Wedges and tets may be written as hex8 with repeated nodes. */
typedef enum ins_elem_type { INS_HEX8 = 0, INS_QUAD4 = 1, INS_BEAM2 = 2 } ins_elem_type;

/** Element types of data the library reads. */
typedef enum ins_dtype {
  INS_FLOAT32 = 0,
  INS_FLOAT64 = 1,
  INS_INT32 = 2,
  INS_INT64 = 3,
  INS_UINT8 = 4
} ins_dtype;

/** Where a field lives. */
typedef enum ins_assoc { INS_NODAL = 0, INS_ELEMENT = 1 } ins_assoc;

/** Field shapes: number of components. Symmetric tensors are stored
 *  xx, yy, zz, xy, yz, xz. */
typedef enum ins_field_kind { INS_SCALAR = 1, INS_VECTOR = 3, INS_SYMTENSOR = 6 } ins_field_kind;

/** Opaque library context: one per solver instance and communicator. */
typedef struct ins_context_s *ins_context;

/** Replaceable allocator (all library memory goes through it). */
typedef struct ins_allocator {
  void *(*malloc_fn)(size_t size, void *user);
  void *(*realloc_fn)(void *ptr, size_t size, void *user);
  void (*free_fn)(void *ptr, void *user);
  void *user;
} ins_allocator;

/** Options for ins_context_create_ext(); zero-initialise then set what you need. */
typedef struct ins_options {
  const char *config_path;  /**< YAML config file, or NULL */
  const char *config_text;  /**< YAML config text (used if config_path is NULL) */
  const char *output_dir;   /**< overrides output.dir of the config when not NULL */
  const ins_allocator *allocator; /**< NULL: malloc/realloc/free.  Process-wide: it is
                                       installed for every context of the process (the
                                       library's memory is one pool); set the same
                                       allocator for all contexts, before the first */
  int threads;              /**< worker threads for kernels, 0 = config/default */
  int verbose;              /**< 0 silent, 1 warnings to stderr on rank 0, 2 info */
  const char *const *fields; /**< NULL-terminated names of the fields the solver will
                                  register; when given, a config naming any other field
                                  fails at context creation (else at the first step) */
} ins_options;

/** Brief: human-readable name of a status code. Not collective. Never NULL. */
INS_EXPORT const char *ins_status_string(ins_status status);

/** Brief: library version string. Not collective. */
INS_EXPORT const char *ins_version(void);

/**
 * Brief: create a context from a config file.
 * Collective over `comm`.  Before MPI_Init or after MPI_Finalize it returns
 * INS_ERR_STATE, for MPI_COMM_NULL INS_ERR_ARG, with no MPI call on the
 * communicator (*ctx then only carries the message).  Every rank must be
 * given the same config: the ranks compare a hash of the parsed config (every
 * key but output.dir -- the directory in use is compared instead -- and
 * output.threads) and refuse a config that differs with INS_ERR_CONFIG on
 * every rank.  The communicator is duplicated (the library owns the
 * duplicate and sets MPI_ERRORS_RETURN on it); the caller keeps `comm`.
 * The config file is read and fully validated here: an error names the file,
 * line, column and key path.  On failure *ctx is still a valid handle (so that
 * ins_last_error() can be read) unless the status is INS_ERR_NOMEM/INS_ERR_ARG,
 * in which case *ctx may be NULL; destroy it in every case.
 * config_path may be NULL: then nothing is extracted until a config is given.
 */
INS_EXPORT ins_status ins_context_create(MPI_Comm comm, const char *config_path, ins_context *ctx);

/** Brief: like ins_context_create() with more options.  Collective. */
INS_EXPORT ins_status ins_context_create_ext(MPI_Comm comm, const ins_options *opts, ins_context *ctx);

/** Brief: finish outputs (close series, recorders), free everything, set *ctx = NULL.
 *  Collective: every rank returns the same status (a failure on one rank, such
 *  as a recorder that could not close its file on rank 0, is returned on all).
 *  Accepts NULL and *ctx == NULL.  The message of a failure cannot be read
 *  afterwards (the handle is gone): ins_context_destroy_ex() hands it back.
 *  After MPI_Finalize it frees the memory without any MPI call (outputs still
 *  queued are not finished) and returns INS_ERR_STATE. */
INS_EXPORT ins_status ins_context_destroy(ins_context *ctx);

/** Brief: ins_context_destroy() that hands back its message: on failure the
 *  message of the first failure of destroy (what ins_last_error() would have
 *  said: the last overlapped or asynchronous write, a recorder that could not
 *  finish its file, a probes' _frequency.csv that could not be written ...;
 *  on the other ranks "rank N failed (...): ..."), on success "".  `msg`
 *  receives at most len-1 characters and a terminating NUL; it may be NULL
 *  (then len is ignored).  Collective, as ins_context_destroy(). */
INS_EXPORT ins_status ins_context_destroy_ex(ins_context *ctx, char *msg, size_t len);

/** Brief: message for the last failure on this context ("" if none).  Not
 *  collective.  The string is owned by the context, valid until the next call. */
INS_EXPORT const char *ins_last_error(ins_context ctx);

/* ------------------------------------------------------------------------- */
/* Mesh description.  Not collective; make these calls before the first      */
/* ins_execute() (the mesh is committed there).  The arrays are borrowed.     */

/**
 * Brief: node coordinates, interleaved x0 y0 z0 x1 y1 z1 ...
 * type is INS_FLOAT32 or INS_FLOAT64.  Coordinates are re-read at every step,
 * so a Lagrangian solver may move its nodes in place.
 */
INS_EXPORT ins_status ins_mesh_set_coords(ins_context ctx, int64_t n_nodes, ins_dtype type, const void *xyz);

/**
 * Brief: node coordinates read in place from an array of records: node i's x,
 * y, z are the three consecutive values (of `type`) at byte offset
 * i * byte_stride from xyz, e.g. inside an array of structs
 * `struct node { double x, y, z, p, T; }` (xyz = &nodes[0].x, byte_stride =
 * sizeof(struct node)).  byte_stride 0 means packed (3 values); a nonzero
 * stride is at least 3 values or negative, and xyz and byte_stride are
 * multiples of the value size (the alignment of the type), which C
 * structs of float or double members always satisfy.  Otherwise as
 * ins_mesh_set_coords.
 */
INS_EXPORT ins_status ins_mesh_set_coords_strided(ins_context ctx, int64_t n_nodes, ins_dtype type,
                                                  const void *xyz, int64_t byte_stride);

/** Brief: node coordinates as three separate arrays (each n_nodes long). */
INS_EXPORT ins_status ins_mesh_set_coords_xyz(ins_context ctx, int64_t n_nodes, ins_dtype type, const void *x,
                                   const void *y, const void *z);

/**
 * Brief: declare that the node coordinates will not change after the first
 * ins_execute() (an Eulerian or fixed mesh).  Not collective; call before the
 * first step.  With this declaration the library may cache geometry that
 * depends only on coordinates (cut-plane topology, the point-location index,
 * the mesh's edges) instead of checking the coordinates for motion at every
 * step.  Default: coordinates may move (a Lagrangian solver).  Moving the
 * nodes after declaring them static gives stale pictures, never a crash.
 */
INS_EXPORT ins_status ins_mesh_set_coords_static(ins_context ctx, int is_static);

/**
 * Brief: global node ids (INS_INT32 or INS_INT64), one per local node.
 * Required under MPI when ranks share nodes: faces on partition boundaries are
 * recognised by their global node ids.  Optional on one rank.
 */
INS_EXPORT ins_status ins_mesh_set_global_node_ids(ins_context ctx, ins_dtype type, const void *ids);

/**
 * Brief: add an element block.
 * `conn` holds n_elems * nodes_per_elem local node indices (8, 4 or 2), of type
 * INS_INT32 or INS_INT64, numbered from `base` (0 or 1).  `block_id` is the
 * solver's id (any int, unique per rank, the same id on every rank for the
 * same block).  *block receives the handle used by the calls below.
 */
INS_EXPORT ins_status ins_mesh_add_block(ins_context ctx, int block_id, ins_elem_type type, int64_t n_elems,
                              ins_dtype conn_type, const void *conn, int base, int *block);

/** Brief: one material number for the whole block (default: the block id). */
INS_EXPORT ins_status ins_block_set_material(ins_context ctx, int block, int material);

/** Brief: a material number per element (INS_INT32 or INS_INT64, n_elems values). */
INS_EXPORT ins_status ins_block_set_materials(ins_context ctx, int block, ins_dtype type, const void *mat);

/** Brief: global element ids (INS_INT32 or INS_INT64, n_elems values).  Default:
 *  a global numbering made from the block order and the rank order. */
INS_EXPORT ins_status ins_block_set_global_elem_ids(ins_context ctx, int block, ins_dtype type, const void *ids);

/**
 * Brief: the block's element activity vector (nonzero = active, 0 = failed).
 * type is INS_UINT8, INS_INT32, INS_INT64 or INS_FLOAT64.  The solver updates it
 * in place; every ins_execute() compares it with the state the library last saw
 * and touches only the faces of elements that changed.  Without it, all
 * elements are active.
 */
INS_EXPORT ins_status ins_block_set_activity(ins_context ctx, int block, ins_dtype type, const void *activity);

/**
 * Brief: a side set (reference surface): n faces given as (element index within
 * `block`, local face 0..5 of the hex face table) pairs, 0-based, borrowed.
 * The `name` is what a `reference` extract refers to.
 */
INS_EXPORT ins_status ins_mesh_add_side_set(ins_context ctx, const char *name, int block, int64_t n,
                                 const int64_t *elem_face_pairs);

/* ------------------------------------------------------------------------- */
/* Fields.  Not collective.  Calling again with the same name (and block for  */
/* element fields) re-points the view, e.g. after the solver swaps buffers.   */

/**
 * Brief: a nodal field, interleaved components (n_nodes * kind values).
 * type INS_FLOAT32 or INS_FLOAT64.
 */
INS_EXPORT ins_status ins_field_nodal(ins_context ctx, const char *name, ins_field_kind kind, ins_dtype type,
                           const void *data);

/**
 * Brief: a nodal field read in place from an array of records: node i's
 * `kind` components are consecutive values (of `type`) at byte offset
 * i * byte_stride from data, e.g. the pressure inside an array of
 * `struct node { double x, y, z, p, T; }` (data = &nodes[0].p, byte_stride =
 * sizeof(struct node)), or a Fortran array section.  byte_stride 0 means
 * packed (kind values, as ins_field_nodal); a nonzero stride spans at least
 * the kind values or is negative (records in reverse order), and data and
 * byte_stride are multiples of the value size.  The extracts are the same,
 * byte for byte, as from a packed copy.
 */
INS_EXPORT ins_status ins_field_nodal_strided(ins_context ctx, const char *name, ins_field_kind kind,
                                              ins_dtype type, const void *data, int64_t byte_stride);

/** Brief: a nodal field given as one array per component (kind arrays). */
INS_EXPORT ins_status ins_field_nodal_components(ins_context ctx, const char *name, ins_field_kind kind,
                                      ins_dtype type, const void *const *components);

/** Brief: an element field on one block, interleaved (n_elems * kind values).
 *  Elements of blocks without this field read as NaN (excluded from ranges). */
INS_EXPORT ins_status ins_field_element(ins_context ctx, const char *name, int block, ins_field_kind kind,
                             ins_dtype type, const void *data);

/**
 * Brief: a nodal field supplied through a callback, for solvers whose data are
 * not in a flat array.  fn writes count*kind doubles for nodes first..first+count-1
 * into out; it returns 0 on success.  Called during ins_execute() only.
 */
typedef int (*ins_nodal_fn)(void *user, int64_t first, int64_t count, double *out);
INS_EXPORT ins_status ins_field_nodal_callback(ins_context ctx, const char *name, ins_field_kind kind,
                                    ins_nodal_fn fn, void *user);

/* ------------------------------------------------------------------------- */
/* Execution. */

/**
 * Brief: run the co-processing for one solver step.
 * Collective.  The first call commits the mesh (validates connectivity and
 * coordinates, builds the SEVA face structures and matches partition faces
 * across ranks).  Every call reads the activity vectors and fields in place,
 * updates the surfaces incrementally, and runs the extracts and scenes that are
 * due at this step.  An extract that fails is reported (status and message),
 * the others still run, and the solver may go on: the next call works.
 * The ranks first agree on the step: different step numbers, a NaN or
 * infinite time on any rank, a mesh described on no rank (first call), a
 * block connectivity changed in place since the commit or a non-finite
 * coordinate (steps with something due; coordinates not declared static)
 * are refused on every rank (INS_ERR_ARG, INS_ERR_STATE, INS_ERR_MESH) and
 * the next good step works.  A repeated or decreasing step number is
 * accepted with a warning (once each).  INS_ERR_STATE after MPI_Finalize.
 *
 * With `output.overlap: true` (and MPI initialised with MPI_THREAD_MULTIPLE;
 * otherwise the steps stay synchronous, with a warning), a step with anything
 * due is copied -- the activity vectors, the fields the config names (also as
 * the base of a derived quantity), the coordinates unless declared static;
 * callback fields are called here, on the caller's thread -- and run on a
 * library thread while this call returns: the solver may overwrite its arrays
 * at once.  Connectivity, materials and ids are still read in place and must
 * not change.  The call first waits for the previous step, so at most one is
 * in flight -- unless nothing is due at this step by the cadences: then it
 * returns at once and the step in flight goes on.  The first output step
 * (it builds what the later ones keep) runs in this call, on its copy, and
 * returns its own status.  Any other call on the
 * context waits for it too.  A failure of an overlapped step is returned by
 * the next ins_execute() that waits (or by ins_context_destroy()), on every
 * rank, its message starting with "step N (overlapped):".
 */
INS_EXPORT ins_status ins_execute(ins_context ctx, int64_t step, double time);

/**
 * Brief: replace the config during the run.  Collective: every rank passes the
 * same text.  The text is validated in full first (parsed, every extract,
 * scene, query and trigger read, fields checked against the registered ones,
 * new extracts prepared); on an error the call returns INS_ERR_CONFIG with the
 * file:line:col message in ins_last_error(), rank 0 prints it once, and the
 * old config stays.  On success the new config takes effect at the next
 * ins_execute(): extracts whose definition did not change keep their state
 * and series; a new extract starts a series; a changed one starts afresh with
 * its series going on; a removed one has its files and series completed.
 * scenes:, queries:, plots:, triggers: and the output keys other than
 * `every` and `reload` cannot change (INS_ERR_CONFIG).  With output.overlap the
 * call waits for the step in flight.  docs/config.md, "Reloading".
 */
INS_EXPORT ins_status ins_context_reconfigure(ins_context ctx, const char *config_text);

/** Timing and volume figures of a context (local to the calling rank). */
typedef struct ins_stats {
  int64_t steps;             /**< ins_execute() calls */
  int64_t output_steps;      /**< steps at which something was written */
  double seconds_total;      /**< wall time inside ins_execute() */
  double seconds_setup;      /**< of which: mesh commit (SEVA build, matching) */
  double seconds_activity;   /**< of which: incremental activity updates */
  int64_t bytes_written;     /**< bytes of extracts, indices and frames written by this rank */
  int64_t raw_state_bytes;   /**< bytes of the raw state (coords + registered fields) per step */
  int n_extracts;            /**< number of configured extracts */
  double seconds_background; /**< output.overlap: output-thread time of the steps handed over
                                  (not part of seconds_total, which is the caller's thread) */
  int64_t triggers_fired;    /**< times a trigger's condition fired (docs/config.md, triggers:) */
  int64_t pre_trigger_states; /**< pre-trigger states written when triggers fired */
  int64_t reloads;           /**< configs taken by ins_context_reconfigure or output.reload */
  int64_t live_states_sent;    /**< output.live (rank 0): states sent whole to a viewer (one per
                                    viewer that received it) */
  int64_t live_states_dropped; /**< output.live (rank 0): states a viewer missed because it was
                                    slow (its queue was full: the oldest was dropped) */
  int64_t live_viewers;        /**< output.live (rank 0): viewer connections accepted so far */
  int live_port;               /**< output.live (rank 0): the live server's port; 0: no server */
} ins_stats;

/** Brief: figures for the calling rank.  Not collective. */
INS_EXPORT ins_status ins_get_stats(ins_context ctx, ins_stats *stats);

/** Brief: per-extract figures: name (owned by ctx), seconds spent, bytes written,
 *  cells in the last output.  Not collective. */
INS_EXPORT ins_status ins_get_extract_stats(ins_context ctx, int index, const char **name, double *seconds,
                                 int64_t *bytes, int64_t *cells);

/**
 * Brief: dominant frequency (cycles per unit of solver time) of one signal of a
 * `probes` extract, measured from its time history so far (Lomb-Scargle
 * periodogram, exact for uneven time steps, peak refined to well below the
 * 1/T resolution; see docs/sampling.md).
 * `probe_set` is the extract's name in the config; `index` counts the
 * signals in the order of the CSV columns after step,time: probe by probe, and
 * within a probe field by field, component by component (x, y, z).  E.g. with
 * `fields: [velocity]` signal 1 is the y velocity at the first probe.
 * Not collective: every rank keeps the same history, so every rank gets the
 * same answer.  INS_ERR_ARG: no such probe set or signal; INS_ERR_STATE: fewer
 * than 8 samples so far, or a constant signal.
 */
INS_EXPORT ins_status ins_get_probe_frequency(ins_context ctx, const char *probe_set, int index, double *hz);

/* ------------------------------------------------------------------------- */
/* Recorders of your own: receive each finished frame of a scene in your code. */

/** A finished frame: composited over every rank, colour bar and annotation
 *  drawn.  The built-in recorders (png, exr, video, null) receive the same
 *  struct. */
typedef struct ins_frame {
  int width, height;
  const uint8_t *rgba;  /**< width*height*4 bytes RGBA, row 0 at the top, alpha 255 */
  const float *depth;   /**< width*height eye-space distances from the camera, INFINITY on
                             the background; NULL unless the recorder asked for depth */
  int64_t index;        /**< frame number within this recording, from 0 */
  int64_t step;         /**< solver step of the key state (the next key for in-betweens) */
  double time;          /**< simulation time of the frame (interpolated for in-betweens) */
  int key;              /**< 0 for in-between frames, 1 for key frames */
} ins_frame;

/** What a recorder is told when it opens (strings owned by the library, valid
 *  until close returns). */
typedef struct ins_recorder_info {
  const char *type;     /**< the name it was registered under */
  const char *scene;    /**< the scene's name */
  const char *path;     /**< the recorder's `path` key resolved against output.dir (default
                             output.dir/<scene name>); the library writes nothing there */
  int width, height;    /**< frame size (every frame of the recording has it) */
  double fps;           /**< the recorder's `fps` key (default 30) */
  const char *const *options; /**< NULL-terminated key, value, key, value ... of the
                                   recorder map's other scalar keys, as written */
} ins_recorder_info;

/** The callbacks of a recorder.  Each returns 0 on success; on failure it
 *  returns non-zero and may write a message into msg (msg_len bytes, already
 *  "" on entry). */
typedef struct ins_recorder_ops {
  /** Before the first frame of one recording (one scene's `recorder:` entry).
   *  *state is NULL on entry; set it to what frame and close need. */
  int (*open)(void *user, const ins_recorder_info *info, void **state, char *msg,
              size_t msg_len);
  /** One frame.  The buffers belong to the library and are reused after the
   *  call returns: copy what you keep. */
  int (*frame)(void *user, void *state, const ins_frame *frame, char *msg, size_t msg_len);
  /** Flush and free `state`.  Called exactly once for every open that was
   *  called (also after open or a frame failed), when the context is
   *  destroyed.  May be NULL. */
  int (*close)(void *user, void *state, char *msg, size_t msg_len);
  /** Non-zero: fill ins_frame.depth (costs a conversion per pixel). */
  int wants_depth;
} ins_recorder_ops;

/**
 * Brief: make a recorder type `name` that a scene of the config can name with
 * `recorder: {type: <name>, ...}` (also in a `recorders:` list, beside the
 * built-in null, png, exr and video).
 *
 * Call it on every rank (not collective: it only records `ops` and `user`),
 * after ins_context_create() and before the first ins_execute(); scene
 * recorders of a type that is neither built in nor registered by then make
 * that ins_execute() return INS_ERR_CONFIG on every rank (once, naming the
 * config line) and are switched off.  `name`: letters, digits, '_' and '-',
 * at most 63 characters, not a built-in's name nor registered twice
 * (INS_ERR_ARG).  `ops` is copied; `user` is handed to every callback and must
 * stay valid until ins_context_destroy() returns.
 *
 * Who calls what: the callbacks run on rank 0 only (the frame is composited
 * there), in frame order, one at a time for the whole context -- never
 * concurrently -- on the thread that calls ins_execute() or, with
 * output.async or output.overlap, on a library thread: keep them free of
 * calls into this context.  open runs before the first frame, with the size
 * of that frame; close runs at ins_context_destroy().
 *
 * A failure (non-zero return) is reported once: the ins_execute() (or, for
 * output.async, a later one; or ins_context_destroy() for close) returns
 * INS_ERR_IO (INS_ERR_REMOTE on the other ranks, as for every collective
 * failure) with the message "scene 'S': recorder T: <msg>",
 * the recorder is switched off (no later frame, close still called) and the
 * solver, the scene's other recorders and the extracts go on.
 */
INS_EXPORT ins_status ins_recorder_register(ins_context ctx, const char *name,
                                            const ins_recorder_ops *ops, void *user);

#ifdef __cplusplus
}
#endif
#endif
