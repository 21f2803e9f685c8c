/*
 * mock_adaptor.h -- glue between the mock solver and the insitu library.
 *
 * The mock solver keeps its state in its own arrays, in whatever layout each
 * problem chooses (float or double coordinates, interleaved or separate x/y/z,
 * 32- or 64-bit connectivity numbered from 0 or 1).  A mock_state describes
 * those arrays; the adaptor hands them to the library as views (zero copy), so
 * the solver updates them in place between steps and the library reads them at
 * every ins_execute().
 *
 * Every ins_ call made here is checked; a failure is printed with
 * ins_last_error() and counted, and the solver goes on (the library's contract
 * is that the solver can continue after any failure).
 */
#ifndef MOCK_ADAPTOR_H
#define MOCK_ADAPTOR_H

#include <stdint.h>
#include <stdio.h>
#include <mpi.h>
#include "insitu.h"

#define MOCK_MAX_BLOCKS 8
#define MOCK_MAX_FIELDS 16

/* One element block of the calling rank (n may be 0; pointers stay non-NULL). */
typedef struct mock_block_desc {
  int id;                 /* the solver's block id, the same on every rank */
  ins_elem_type type;
  int64_t n;              /* local elements */
  ins_dtype conn_type;    /* INS_INT32 or INS_INT64 */
  const void *conn;       /* n * nodes-per-element local node numbers */
  int base;               /* 0 or 1 */
  int material;
  ins_dtype gid_type;     /* global element ids */
  const void *gid;
  ins_dtype act_type;     /* activity vector, or act == NULL (all active) */
  const void *act;
} mock_block_desc;

/* One field.  Nodal fields are interleaved in `data`, or given per component in
 * `comp` when data == NULL.  Element fields belong to blocks[block]; the same
 * name may appear once per block. */
typedef struct mock_field_desc {
  const char *name;
  ins_assoc assoc;
  int block;
  ins_field_kind kind;
  ins_dtype type;
  const void *data;
  const void *comp[3];
} mock_field_desc;

/* The solver state of the calling rank as the library sees it. */
typedef struct mock_state {
  int64_t n_nodes;
  ins_dtype coord_type;   /* INS_FLOAT32 or INS_FLOAT64 */
  const void *xyz;        /* interleaved, or NULL and then x, y, z */
  const void *x, *y, *z;
  ins_dtype node_gid_type;
  const void *node_gid;   /* global node ids */
  int coords_static;      /* nodes never move: ins_mesh_set_coords_static */
  int n_blocks;
  mock_block_desc blocks[MOCK_MAX_BLOCKS];
  int n_fields;
  mock_field_desc fields[MOCK_MAX_FIELDS];
} mock_state;

/* How to create the library context. */
typedef struct mock_adaptor_opts {
  const char *config_path; /* a YAML file, or NULL */
  const char *config_text; /* used when config_path is NULL */
  const char *out_dir;     /* overrides output.dir of the config */
  int verbose;             /* ins_options.verbose */
  int64_t max_steps;       /* steps that will be executed (for per-step timing) */
} mock_adaptor_opts;

typedef struct mock_adaptor mock_adaptor;

/* Create the context and describe the mesh and fields of `s` (borrowed: the
 * arrays it points to must stay alive until mock_adaptor_destroy()).
 * Collective over comm.  Returns NULL only when out of memory; when the
 * library could not be set up, the adaptor runs without it and
 * mock_adaptor_failures() is nonzero. */
mock_adaptor *mock_adaptor_create(MPI_Comm comm, const mock_state *s, const mock_adaptor_opts *o);

/* Run the co-processing for one step and time it.  Collective.  Returns the
 * status of ins_execute() (INS_OK when the library is not available). */
ins_status mock_adaptor_execute(mock_adaptor *ad, int64_t step, double time);

/* Number of ins_ calls that failed on this rank so far. */
int64_t mock_adaptor_failures(const mock_adaptor *ad);

/* Gather the figures of every rank and print the summary on rank 0 of comm
 * to `out`.  Collective.  Call before mock_adaptor_destroy(). */
void mock_adaptor_summary(mock_adaptor *ad, FILE *out);

/* Dominant frequency of signal `index` of a probe set (ins_get_probe_frequency);
 * returns 1 when known.  Not collective. */
int mock_adaptor_probe_frequency(mock_adaptor *ad, const char *probe_set, int index, double *hz);

/* Destroy the context (finishing the outputs) and the adaptor; *ad = NULL.
 * Collective.  Accepts NULL.  Returns the number of ins_ calls that failed on
 * this rank over the adaptor's life. */
int64_t mock_adaptor_destroy(mock_adaptor **ad);

#endif
