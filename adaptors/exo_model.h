/*
 * exo_model.h -- an Exodus II results file read as a solver would hold it in
 * memory: this rank's share of the elements, its local nodes with global ids,
 * and the file's variables grouped into library fields (vectors and symmetric
 * tensors reassembled from their components, integration points averaged).
 * Used by exodus_replay.c; no library calls here, no MPI (the caller passes
 * rank and size).  Every function returns 0 on success or -1 with a message in
 * m->err.
 */
#ifndef EXO_MODEL_H
#define EXO_MODEL_H

#include "insitu.h"
#include <stdint.h>
#include <stdio.h>

#define EXO_NAME_MAX 64 /* the library's field-name limit (INS_NAME_MAX) */

/* One element block: the part of it this rank owns. */
typedef struct exo_block {
  int64_t id;              /* Exodus block id (any int, 0 allowed) */
  char name[EXO_NAME_MAX]; /* block name, may be "" */
  char type[40];           /* element type string from the file */
  int supported;           /* 0: type the library cannot draw (skipped) */
  ins_elem_type itype;
  int npe_file, npe;   /* nodes per element in the file / for the library */
  int64_t n_file;      /* elements in the file */
  int64_t file_offset; /* 0-based index of its first element in the file */
  int64_t first, n;    /* this rank's elements: first..first+n-1 (block-local) */
  int64_t *conn;       /* n*npe local node indices, 0-based */
  int64_t *gid;        /* n global element ids (element number map) */
  uint8_t *active;     /* n activity flags (1 alive) when a death variable is defined here */
  int has_death;
} exo_block;

/* One term of a field component: weight * Exodus variable (1-based index). */
typedef struct exo_term {
  int var;
  double w;
} exo_term;

/* A library field made of Exodus variables. */
typedef struct exo_group {
  char name[EXO_NAME_MAX];
  ins_field_kind kind;
  int nterm[6];
  exo_term *term[6];
  int nip;       /* integration points averaged (1: none) */
  double *nodal; /* nodal: n_nodes*kind values, interleaved */
  double **elem; /* element: per block n*kind values, NULL where undefined */
} exo_group;

typedef struct exo_model {
  char err[1024];
  int exoid;
  int rank, size;
  int num_dim;
  int64_t n_nodes_file, n_elem_file;
  int n_blocks;
  exo_block *blocks;
  int64_t n_nodes;    /* local nodes */
  double *x, *y, *z;  /* local coordinates */
  int64_t *node_gid;  /* local -> global node id (node number map) */
  int64_t *node_file; /* local -> 0-based file node index */
  int n_steps;
  double *times;
  int n_nod_vars, n_elem_vars;
  char **nod_names, **elem_names;
  int *truth; /* n_blocks * n_elem_vars, 1 if defined */
  int n_nod_groups, n_elem_groups;
  exo_group *nod_groups, *elem_groups;
  int n_long_names; /* variables skipped: name too long for the library */
  int death_var;    /* 1-based element variable index, 0: none */
  double *scratch;  /* max(n_nodes_file, largest local block) doubles */
  int64_t scratch_n;
  int64_t max_items; /* most values a count in the header may promise (file size / 4
                        for a classic netCDF file, whose data all take space) */
} exo_model;

/* Open `path`, read the mesh and this rank's share of it (elements split in
 * contiguous ranges over the ranks in file order), and group the variables.
 * death_name: element variable whose value 1 marks dead elements, or NULL. */
int exo_model_open(exo_model *m, const char *path, int rank, int size, const char *death_name);

/* Read the values of step `step` (1-based) into the group buffers and the
 * activity arrays. */
int exo_model_read_step(exo_model *m, int step);

/* Print blocks, variables and the fields made of them (for --list). */
void exo_model_print(const exo_model *m, FILE *out);

void exo_model_close(exo_model *m);

#endif
