/*
 * internal.h -- private structures of the library.  Never included by public
 * headers.  Kernels (seva.c, surface.c, iso.c ...) take these structures and
 * contain no MPI calls; MPI lives in context.c, seva_mpi.c and vtkio.c.
 */
#ifndef INSITU_INTERNAL_H
#define INSITU_INTERNAL_H

#include "insitu.h"
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

/* ---------------------------------------------------------------- errors */

/* An error record: status plus message.  Kernels that have no context write
 * into one of these; the context copies it into its last-error buffer. */
typedef struct ins_err {
  ins_status status;
  char msg[1024];
} ins_err;

/* Record an error at the call site (file:line go into debug builds only). */
ins_status ins__err_set(ins_err *e, ins_status st, const char *file, int line, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 5, 6)))
#endif
    ;
#define INS_ERR(e, st, ...) ins__err_set((e), (st), __FILE__, __LINE__, __VA_ARGS__)
/* Check a condition; on failure record and return the status. */
#define INS_CHECK(e, cond, st, ...)                                                                \
  do {                                                                                             \
    if (!(cond)) return INS_ERR((e), (st), __VA_ARGS__);                                          \
  } while (0)
/* Propagate a failed call (the callee already recorded the message). */
#define INS_TRY(call)                                                                              \
  do {                                                                                             \
    ins_status ins__s = (call);                                                                    \
    if (ins__s != INS_OK) return ins__s;                                                           \
  } while (0)

/* ---------------------------------------------------------------- memory */
/* All library memory goes through these.  They return NULL on failure (never
 * abort).  ins_alloc_set() installs the host allocator (NULL = libc).
 * The failure-injection seam: ins__alloc_fail_at(n) makes the n-th allocation
 * from now on fail (n >= 1; 0 disables); ins__alloc_count() counts calls. */
void *ins_malloc(size_t n);
void *ins_calloc(size_t count, size_t size);
void *ins_realloc(void *p, size_t n);
void ins_free(void *p);
char *ins_strdup(const char *s);
void ins_alloc_set(const ins_allocator *a);
void ins__alloc_fail_at(long n);
long ins__alloc_count(void);
int64_t ins__alloc_live_bytes(void); /* bytes currently allocated through the seam */
/* Tests: ins__alloc_count() before and after the partition matching of the
 * last commit (context.c), to fail each of its allocations in turn. */
extern long ins__match_allocs[2];

/* Grow *p (elements of size sz) so it holds at least need elements; keeps
 * capacity (so memory stays flat across steps). */
ins_status ins_reserve(ins_err *e, void **p, int64_t *cap, int64_t need, size_t sz);
/* Ask for transparent huge pages over the 2 MB-aligned part of a buffer of
 * at least 4 MB (where the kernel offers them on request, a fresh buffer
 * then takes one page fault per 2 MB instead of per 4 kB).  Advice only: no
 * effect on the contents, ignored where unsupported. */
void ins_advise_huge(void *p, size_t n);

/* ---------------------------------------------------------------- io seam */
/* Every file the library writes goes through these: they retry EINTR and
 * short writes, and a test can inject failures (ENOSPC, EIO, short write ...).
 * ins_file_write_atomic() writes to "<path>.tmp.<pid>", fsyncs, renames: a file
 * appears whole or not at all. */
typedef struct ins_io_hooks {
  /* Returns -1 with errno set to inject a failure, or 0 to proceed; for "write"
   * it may instead return a positive byte count to force a short write.  Op is
   * one of "open","write","fsync","rename","close"; nth counts ops of that kind
   * since the hooks were set (the first is 1; EINTR retries count); path is
   * the file's final name. */
  int (*before)(void *user, const char *op, const char *path, long nth);
  void *user;
} ins_io_hooks;
void ins__io_set_hooks(const ins_io_hooks *h);

typedef struct ins_file ins_file; /* buffered writer */
ins_status ins_file_open(ins_err *e, const char *final_path, ins_file **f);
ins_status ins_file_write(ins_err *e, ins_file *f, const void *buf, size_t n);
ins_status ins_file_printf(ins_err *e, ins_file *f, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* fsync + close + rename to the final name; on failure the temp is removed and
 * any earlier file under the final name is untouched. *f is freed either way. */
ins_status ins_file_commit(ins_err *e, ins_file **f, int64_t *bytes_written);
void ins_file_abort(ins_file **f); /* close and unlink the temp file */
ins_status ins_mkdir_p(ins_err *e, const char *dir);

/* ---------------------------------------------------------------- views */
typedef struct ins_view {
  const void *data; /* NULL: absent */
  ins_dtype type;
  int64_t stride;   /* bytes between consecutive items */
} ins_view;

static inline double ins_view_get(const ins_view *v, int64_t i) {
  const char *p = (const char *)v->data + i * v->stride;
  switch (v->type) {
  case INS_FLOAT32: return *(const float *)p;
  case INS_FLOAT64: return *(const double *)p;
  case INS_INT32: return *(const int32_t *)p;
  case INS_INT64: return (double)*(const int64_t *)p;
  case INS_UINT8: return *(const uint8_t *)p;
  }
  return 0.0;
}
static inline int64_t ins_view_geti(const ins_view *v, int64_t i) {
  const char *p = (const char *)v->data + i * v->stride;
  switch (v->type) {
  case INS_FLOAT32: return (int64_t) * (const float *)p;
  case INS_FLOAT64: return (int64_t) * (const double *)p;
  case INS_INT32: return *(const int32_t *)p;
  case INS_INT64: return *(const int64_t *)p;
  case INS_UINT8: return *(const uint8_t *)p;
  }
  return 0;
}
size_t ins_dtype_size(ins_dtype t);

/* ---------------------------------------------------------------- mesh */
/* Hex face table (Exodus II side order), 0-based local nodes, outward normal by
 * the right-hand rule for a positively oriented hex. */
extern const int ins_hex_face[6][4];

typedef struct ins_block {
  int id;               /* solver's block id */
  ins_elem_type type;
  int npe;              /* nodes per element: 8, 4, 2 */
  int64_t n;            /* elements */
  ins_view conn;        /* n*npe entries (stride = dtype size) */
  int base;             /* 0 or 1 */
  int material;         /* per-block material (used when mat.data == NULL) */
  ins_view mat;         /* per-element material or absent */
  ins_view gid;         /* global element ids or absent */
  int64_t gid_offset;   /* default global ids: gid_offset + local index + 1 */
  ins_view act;         /* activity or absent (all active) */
  int64_t first;        /* index of the block's first element among elements of its type */
} ins_block;

typedef struct ins_side_set {
  char name[64];
  int block;
  int64_t n;
  const int64_t *pairs; /* (elem, face) */
} ins_side_set;

typedef struct ins_mesh {
  int64_t n_nodes;
  ins_view x, y, z;
  ins_view node_gid;      /* absent: identity (local index) */
  int n_blocks;
  ins_block *blocks;
  int64_t n_hex, n_shell, n_beam; /* totals per type over blocks */
  int n_side_sets;
  ins_side_set *side_sets;
  bool committed;
  bool coords_static; /* ins_mesh_set_coords_static: coordinates never move */
} ins_mesh;

/* Local node index (0-based) of node j of element e of block b. */
static inline int64_t ins_block_node(const ins_block *b, int64_t e, int j) {
  return ins_view_geti(&b->conn, e * b->npe + j) - b->base;
}
static inline int ins_block_active(const ins_block *b, int64_t e) {
  if (b->act.data == NULL) return 1;
  if (b->act.type == INS_UINT8) return ((const uint8_t *)b->act.data)[e * b->act.stride] != 0;
  return ins_view_get(&b->act, e) != 0.0;
}
static inline int ins_block_material(const ins_block *b, int64_t e) {
  return b->mat.data ? (int)ins_view_geti(&b->mat, e) : b->material;
}
static inline int64_t ins_block_gid(const ins_block *b, int64_t e) {
  return b->gid.data ? ins_view_geti(&b->gid, e) : b->gid_offset + e + 1;
}
static inline int64_t ins_node_gid(const ins_mesh *m, int64_t i) {
  return m->node_gid.data ? ins_view_geti(&m->node_gid, i) : i;
}
static inline void ins_node_xyz(const ins_mesh *m, int64_t i, double p[3]) {
  p[0] = ins_view_get(&m->x, i);
  p[1] = ins_view_get(&m->y, i);
  p[2] = ins_view_get(&m->z, i);
}
/* Block holding the k-th element of a type (binary search over blocks of that
 * type); *local receives the index within the block.  Returns block index. */
int ins_mesh_find_elem(const ins_mesh *m, ins_elem_type t, int64_t k, int64_t *local);

/* Validate connectivity range, NaN/Inf coordinates; count inverted/zero-volume
 * hexes into *n_inverted (a warning, not an error). */
ins_status ins_mesh_validate(ins_err *e, const ins_mesh *m, int64_t *n_inverted);

/* ---------------------------------------------------------------- fields */
#define INS_NAME_MAX 64
typedef struct ins_field {
  char name[INS_NAME_MAX];
  ins_assoc assoc;
  int ncomp;             /* 1, 3, 6 */
  /* nodal: comp[c] over nodes; element: per block, blk[b*6+c] (absent = NaN) */
  ins_view comp[6];
  ins_view *blk;         /* element fields: n_blocks*6 views */
  ins_nodal_fn fn;       /* callback nodal field */
  void *fn_user;
  double *cache;         /* callback/derived values, n*ncomp, valid for cache_step */
  int64_t cache_cap;
  int64_t cache_step;
  bool derived;          /* computed by derive.c */
  uint8_t overlap_copy;  /* pipeline.c: 0 not decided yet, 1 copied each step, 2 not read */
} ins_field;

/* A resolved field ready to read: value of component c at item i (node index,
 * or element k of block b).  NaN where absent. */
static inline double ins_field_nodal_get(const ins_field *f, int64_t i, int c) {
  return ins_view_get(&f->comp[c], i);
}
static inline double ins_field_elem_get(const ins_field *f, int b, int64_t k, int c) {
  const ins_view *v = &f->blk[b * 6 + c];
  return v->data ? ins_view_get(v, k) : __builtin_nan("");
}

/* ---------------------------------------------------------------- polydata */
typedef struct ins_array {
  char name[INS_NAME_MAX];
  int ncomp;
  ins_dtype type;   /* INS_FLOAT32, INS_FLOAT64, INS_INT32, INS_INT64, INS_UINT8 */
  int64_t n;        /* tuples */
  void *data;
  int64_t cap;      /* bytes */
} ins_array;

/* Value i (a tuple component index, not a tuple) of a as a double. */
static inline double ins_array_get(const ins_array *a, int64_t i) {
  switch (a->type) {
  case INS_FLOAT32: return ((const float *)a->data)[i];
  case INS_FLOAT64: return ((const double *)a->data)[i];
  case INS_INT32: return ((const int32_t *)a->data)[i];
  case INS_INT64: return (double)((const int64_t *)a->data)[i];
  case INS_UINT8: return ((const uint8_t *)a->data)[i];
  }
  return 0;
}

/* Output geometry of one extract on one rank.  Cells are ordered as VTK's
 * PolyData orders them: verts, then lines, then polys; cell arrays follow that
 * order.  Storage is kept between steps (reset, not freed). */
typedef struct ins_polydata {
  int64_t npts;
  double *pts; int64_t pts_cap;              /* 3*npts */
  int64_t nverts;
  int64_t *vert_conn; int64_t vert_cap;      /* one point per vert cell */
  int64_t nlines;
  int64_t *line_off; int64_t line_off_cap;   /* nlines+1, line_off[0] = 0 */
  int64_t *line_conn; int64_t line_conn_cap;
  int64_t npolys;
  int64_t *poly_off; int64_t poly_off_cap;   /* npolys+1 */
  int64_t *poly_conn; int64_t poly_conn_cap;
  int npa, nca;
  ins_array pa[32];  /* point arrays */
  ins_array ca[32];  /* cell arrays */
  bool hide_verts;   /* the renderer leaves the vertex cells out (they stay in the
                        files): the vector grid's anchor points under its arrows */
} ins_polydata;

void ins_pd_reset(ins_polydata *pd);  /* counts to 0, keep memory */
void ins_pd_free(ins_polydata *pd);
ins_status ins_pd_reserve_points(ins_err *e, ins_polydata *pd, int64_t npts);
ins_status ins_pd_add_point(ins_err *e, ins_polydata *pd, const double p[3], int64_t *id);
ins_status ins_pd_add_vert(ins_err *e, ins_polydata *pd, int64_t pt);
ins_status ins_pd_add_line(ins_err *e, ins_polydata *pd, const int64_t *pts, int n);
ins_status ins_pd_add_poly(ins_err *e, ins_polydata *pd, const int64_t *pts, int n);
/* Add (or find by name and resize) an array with n tuples; returns its data. */
ins_status ins_pd_point_array(ins_err *e, ins_polydata *pd, const char *name, int ncomp,
                              ins_dtype type, int64_t n, void **data);
ins_status ins_pd_cell_array(ins_err *e, ins_polydata *pd, const char *name, int ncomp,
                             ins_dtype type, int64_t n, void **data);
ins_array *ins_pd_find_point_array(ins_polydata *pd, const char *name);
ins_array *ins_pd_find_cell_array(ins_polydata *pd, const char *name);
static inline int64_t ins_pd_ncells(const ins_polydata *pd) {
  return pd->nverts + pd->nlines + pd->npolys;
}
/* Sum of polygon areas (fan triangulation of each polygon). */
double ins_pd_area(const ins_polydata *pd);
/* Copy src into dst, reusing dst's buffers (reset on failure). */
ins_status ins_pd_copy(ins_err *e, ins_polydata *dst, const ins_polydata *src);

/* ---------------------------------------------------------------- config */
/* The YAML file becomes a tree of nodes that remember where they were.  Each
 * module reads its keys with the getters below; a getter marks the key used.
 * After parsing, ins_cfg_check_unused() reports the first key nobody read, so
 * unknown keys are errors without a central schema. */
typedef enum ins_cfg_kind { INS_CFG_SCALAR, INS_CFG_SEQ, INS_CFG_MAP } ins_cfg_kind;
typedef struct ins_cfg_node ins_cfg_node;
struct ins_cfg_node {
  ins_cfg_kind kind;
  char *key;            /* key in parent map, or NULL */
  char *value;          /* scalar text */
  int line, col;        /* 1-based position of the value (or key for maps) */
  int key_line, key_col;
  int n;                /* children (seq items or map entries) */
  ins_cfg_node **child;
  ins_cfg_node *parent;
  int index;            /* position in a parent sequence, -1 otherwise */
  bool used;
  char hint[32];        /* closest key a getter asked the parent for and missed ("did you mean") */
};
typedef struct ins_cfg {
  char file[512];       /* file name for messages ("<string>" for text) */
  ins_cfg_node *root;   /* a map (may be empty) */
} ins_cfg;

ins_status ins_cfg_parse_file(ins_err *e, const char *path, ins_cfg *cfg);
ins_status ins_cfg_parse_text(ins_err *e, const char *text, const char *name, ins_cfg *cfg);
void ins_cfg_free(ins_cfg *cfg);
/* Key path of a node, e.g. "extracts.skin.feature_angle" or "extracts.iso.values[2]". */
void ins_cfg_path(const ins_cfg_node *n, char *buf, size_t len);
/* Child of a map by key (marks it used) or NULL. */
ins_cfg_node *ins_cfg_get(ins_cfg_node *map, const char *key);
/* Typed getters: absent key -> *out = dflt, INS_OK; present but wrong type or
 * out of [lo,hi] -> INS_ERR_CONFIG with "file:line:col: key.path: message". */
ins_status ins_cfg_double(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                          double dflt, double lo, double hi, double *out);
ins_status ins_cfg_int(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                       long dflt, long lo, long hi, long *out);
ins_status ins_cfg_bool(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                        bool dflt, bool *out);
/* String: *out points into the tree (valid while cfg lives); dflt may be NULL. */
ins_status ins_cfg_string(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                          const char *dflt, const char **out);
/* One of a set of words (NULL-terminated list); *out = index. */
ins_status ins_cfg_enum(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                        const char *const *words, int dflt, int *out);
/* A list of numbers with min..max entries (a single scalar counts as one). */
ins_status ins_cfg_doubles(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                           int min, int max, double *out, int *n);
/* A list of strings; *out is an array of pointers into the tree, ins_free it. */
ins_status ins_cfg_strings(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                           const char ***out, int *n);
/* Error located at a node: "file:line:col: path: message". */
ins_status ins_cfg_error(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, const char *fmt,
                         ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* First unused key anywhere below n -> error naming it ("unknown key"). */
ins_status ins_cfg_check_unused(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n);

/* ---------------------------------------------------------------- SEVA */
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
   * shell).  Built with the partition faces (seva_mpi.c). */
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
/* Full recompute of a state from activity arrays (1 byte per element). */
ins_status ins_seva_state_init(ins_err *e, const ins_seva *s, ins_seva_state *st);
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

/* ---------------------------------------------------------------- extracts */
typedef struct ins_extract ins_extract;

/* One extract type (surface, isosurface, ...).  Registered in extract.c.
 * parse: read the type's own keys from the config map `node` (the generic keys
 *   type/fields/every/displacement_scale/displacement_field are read before).
 * prepare: called once at mesh commit (after SEVA is built); may be NULL.
 * run: build this rank's geometry for the current step into ex->pd.  Local work
 *   only: no MPI calls (the context agrees on the status across ranks after),
 *   unless `collective` is set: then run may communicate on ctx->comm but must
 *   reach every collective call even after a local error (carry the error on).
 * destroy: free ex->priv. */
typedef struct ins_extract_ops {
  const char *type;
  ins_status (*parse)(ins_context ctx, ins_extract *ex, ins_cfg_node *node);
  ins_status (*prepare)(ins_context ctx, ins_extract *ex);
  ins_status (*run)(ins_context ctx, ins_extract *ex);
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
  /* series (.pvd) state, rank 0 */
  int64_t n_out, out_cap;
  int64_t *out_step;
  double *out_time;
  int64_t *out_file;           /* entry i names the files of step out_file[i] */
  /* reuse of unchanged output: run sets `unchanged` when ex->pd is identical to
   * what the files of step file_step hold (have_files); the step is then
   * listed in the .pvd with those files and nothing is written. */
  bool unchanged;
  bool have_files;
  int64_t file_step;
  uint64_t pd_version, file_version; /* content version of ex->pd (bumped by extracts
                                        that set `unchanged`), and of the files */
  struct ins_series_async *async; /* vtkio.c: steps queued on the asynchronous writer */
  /* figures */
  double seconds;
  int64_t bytes;
  int64_t bytes_async;         /* written by the writer thread (under its lock) */
  int64_t cells;
  int failures;
  bool disabled;
  double t_compute, t_write;   /* main thread: run, and write (or hand-off) */
  double t_compute1;           /* the first output's compute (builds, fresh buffers) */
  double t_encode, t_io;       /* encoding+compression, file output (writer lock when async) */
  int64_t n_written, n_reused; /* output steps written, and listed with earlier files */
};

ins_status ins__extract_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node);
ins_status ins__extract_check_fields(ins_context ctx, ins_extract *ex);
void ins__extract_free(ins_extract *ex);

/* All extract types known to the library (NULL-terminated). */
extern const ins_extract_ops *const ins_extract_types[];
extern const ins_extract_ops ins_extract_surface_ops;
/* Volumetric extracts (iso.c, threshold.c, edges.c). */
extern const ins_extract_ops ins_extract_isosurface_ops, ins_extract_cutplane_ops;
extern const ins_extract_ops ins_extract_threshold_ops;
extern const ins_extract_ops ins_extract_edges_ops, ins_extract_reference_ops;
/* vgrid.c, trace.c, probe.c (point location kernels: locate.h) */
extern const ins_extract_ops ins_extract_vector_grid_ops, ins_extract_particles_ops;
extern const ins_extract_ops ins_extract_probes_ops;
/* iso.c: a plane from a config map with `point` and `normal` (normal made
 * unit); and the plane clip of a polydata, keeping (x - p).n >= 0 (in != out). */
ins_status ins_cfg_plane(ins_context ctx, ins_cfg_node *map, double pt[3], double nrm[3]);
ins_status ins_pd_clip_plane(ins_err *e, const ins_polydata *in, const double p[3],
                             const double n[3], ins_polydata *out);
/* Build the external surface of an arbitrary SEVA state into pd (reset first):
 * beams of active beam2 elements as lines, then visible hex faces and active
 * shells (shell_act_override, n_shell bytes, replaces st->shell_act when not
 * NULL) as polygons; point array "Normals" (averaged, split at corners sharper
 * than feature_angle degrees), the fields of ex->fields, cell arrays "material"
 * and "element_id".  Coordinates deformed as ex asks.  Local, no MPI. */
ins_status ins_surface_build(ins_context ctx, ins_extract *ex, const ins_seva_state *st,
                             const uint8_t *shell_act_override, ins_polydata *pd,
                             double feature_angle);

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
  bool async;                  /* output.async: a background thread writes the files */
  struct ins_writer *writer;   /* writer.h (NULL when synchronous) */
  uint64_t act_version;        /* bumped whenever this rank's SEVA state changes */
  uint64_t seva_gen;           /* bumped at every SEVA build (a commit, or its retry) */
  /* The sorted pairs of mesh edges of the faces paired with other ranks,
   * which every isosurface's and cut plane's seam looks its edges up in
   * (edges.c): built once per SEVA build (seam_fp_gen = seva_gen; 0: not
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
  struct ins_scenes *scenes;   /* scene.c: scenes, recorders, in-between state (or NULL) */
  bool overlap;                /* output.overlap: output steps run on a library thread */
  struct ins_pipeline *pipe;   /* pipeline.c (NULL when synchronous) */
  double step_dt;              /* solver time since the previous ins_execute (-1: first) */
  double last_call_time;       /* time of the previous ins_execute (stats.steps > 1) */
  char **need_names;           /* fields extracts read without the config naming them */
  int n_need_names;
  struct ins_hexidx *hexidx;   /* iso.c: the hex index of the volumetric extracts (or NULL) */
};

/* Free the context's hex index (iso.c; nothing when none was built). */
void ins_ctx_hexidx_free(ins_context ctx);

/* Record an error on the context (the message is kept for ins_last_error). */
#define INS_CTX_ERR(ctx, st, ...) INS_ERR(&(ctx)->err, (st), __VA_ARGS__)

/* Find a field by name for the current step: registered fields first, then
 * derived quantities (derive.c: "<vec>_magnitude", "<vec>_x|y|z", ...).  The
 * result is valid until the next ins_execute().  INS_ERR_FIELD if unknown. */
ins_status ins_field_resolve(ins_context ctx, const char *name, ins_field **f);
/* True if `name` is known or derivable (used to validate the config). */
bool ins_field_known(ins_context ctx, const char *name);
/* Derived fields (derive.c): compute `name` for the current step, or return
 * INS_ERR_FIELD naming it when it is not derivable. */
ins_status ins_derive(ins_context ctx, const char *name, ins_field **f);
bool ins_derive_known(ins_context ctx, const char *name);
/* Collective: before the extracts of an output step, compute every gradient
 * quantity the config names (vorticity, helicity, Q-criterion, divergence)
 * with the element sums at partition nodes added over the ranks, so those
 * equal the 1-rank values; later lookups in the step use the result. */
void ins_derive_prepare(ins_context ctx);

/* "insitu: warning: ..." on stderr, from rank 0 only and only at verbose >= 1
 * (context.c). */
void ins_warn(ins_context ctx, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* Nodal gradient sums: L (9 per node, volume-weighted element gradients) and
 * w (the weights) += the other ranks' sums at shared nodes.  For any module
 * that averages element gradients at nodes (e.g. isosurface normals from a
 * field gradient).  Collective, as ins_shared_exchange (local: the caller's
 * status; L and w untouched unless INS_OK). */
ins_status ins_shared_node_gradient_sum(ins_context ctx, ins_status local, double *L, double *w);
/* Registry internals (field.c), for derive.c: find or create a field entry. */
ins_status ins__field_get_or_add(ins_context ctx, const char *fn, const char *name,
                                 ins_assoc assoc, int ncomp, bool derived, ins_field **out);
ins_field *ins__field_find(ins_context ctx, const char *name);
void ins__fields_free(ins_context ctx);
/* Node coordinates for extracts, deformed by `scale * displacement` when the
 * extract asks for it. */
void ins_extract_node_xyz(ins_context ctx, const ins_extract *ex, const ins_field *disp, int64_t i,
                          double p[3]);

/* Exchange, with the peer ranks of partition-boundary faces, the activity of
 * the local hexes behind each remote face and of the local shells lying on
 * other ranks' hex faces: act[h] (0/1 per local hex) and shell_act[s] in,
 * remote_act[k] (ins_seva_n_remote_act entries) out.  Collective (point-to-point
 * with the peers; every rank must call it, ranks without peers too). */
ins_status ins_seva_exchange_remote(ins_context ctx, const uint8_t *act, const uint8_t *shell_act,
                                   uint8_t *remote_act);
/* Match unpaired faces across ranks by global node ids (seva_mpi.c), and the
 * nodes shared with other ranks.  Collective. */
ins_status ins_seva_match_remote(ins_context ctx);
/* Index of a local node among the shared ones (seva.n_shared), or -1. */
int64_t ins_shared_index(const ins_seva *s, int64_t node);
/* First index of sorted a[0..n) whose value is not below x (n if none). */
static inline int64_t ins_lower_i32(const int32_t *a, int64_t n, int64_t x) {
  int64_t lo = 0, hi = n;
  while (lo < hi) {
    int64_t mid = lo + (hi - lo) / 2;
    if (a[mid] < x)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}
/* The same through an order: first k of order[0..n) with a[order[k]] not
 * below x, where a[order[.]] is sorted. */
static inline int64_t ins_lower_i32_by(const int32_t *a, const int32_t *order, int64_t n,
                                       int64_t x) {
  int64_t lo = 0, hi = n;
  while (lo < hi) {
    int64_t mid = lo + (hi - lo) / 2;
    if (a[order[mid]] < x)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}
/* Exchange k doubles per shared node with every other rank holding the node.
 * send: n_shared*k by shared index (NULL: zeros).  recv: n_shent*k by entry
 * (NULL: discarded); only the entries whose node has sel[idx] != 0 are
 * exchanged (NULL: all), and sel must agree on both sides (derive it from a
 * value already summed over the ranks).  `local` is the caller's status so
 * far: when any rank passes an error, no message is sent and every rank
 * returns an error (the failing one its own).  Collective on ctx->comm. */
ins_status ins_shared_exchange(ins_context ctx, ins_status local, const double *send, int k,
                               const uint8_t *sel, double *recv);
/* vals (n_shared*k) += the values of the other ranks holding each node: the
 * sum over all ranks.  Collective, as ins_shared_exchange. */
ins_status ins_shared_sum(ins_context ctx, ins_status local, double *vals, int k);

/* Write ex->pd of every rank as .vtp files, rank 0's .pvtp and the .pvd series.
 * Collective.  With output.async the pieces and the .pvtp are queued on the
 * writer thread (a copy of ex->pd), and the step enters the .pvd once every
 * rank has written it (ins_vtk_async_poll). */
ins_status ins_vtk_write_step(ins_context ctx, ins_extract *ex);
/* Asynchronous mode: collect the finished writes of every extract, agree with
 * the other ranks which steps are complete everywhere, list those in the .pvd
 * and report a failed write (once, by the call that learns of it).  `final`:
 * wait for the writer to finish first and write the .pvd files synchronously
 * (ins_context_destroy).  Collective. */
ins_status ins_vtk_async_poll(ins_context ctx, bool final);
/* Free an extract's asynchronous state (the writer must be idle). */
void ins_vtk_async_free(ins_extract *ex);
/* Kernel: one stand-alone .vtp (binary appended, optional zlib), atomically. */
ins_status ins_vtp_write(ins_err *e, const char *path, const ins_polydata *pd, bool compress,
                         int64_t *bytes);

/* Agree on a status across ranks (MIN over "ok" flags): if any rank failed,
 * every rank returns an error; the failing rank keeps its own message, the
 * others get INS_ERR_REMOTE naming the lowest failing rank. Collective. */
ins_status ins_agree(ins_context ctx, ins_status local, const char *phase);

/* Worker threads for the kernels (OpenMP).  Set from output.threads by the
 * context; the default is the cores of the node divided by the ranks on it,
 * so an MPI job that already fills the cores does not oversubscribe them. */
int ins_threads_get(void);
void ins_threads_set(int n);

/* The library's MPI calls (mpiwait.c): the blocking MPI calls of the same
 * name and arguments, except on a thread marked with ins_mpi_polite(true)
 * (the output thread of output.overlap), where they run the non-blocking form
 * and sleep between tests instead of polling a core away from the solver. */
void ins_mpi_polite(bool on);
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

/* Seconds since an arbitrary origin (monotonic). */
double ins_now(void);

#endif
