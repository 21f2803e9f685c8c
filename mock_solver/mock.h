/*
 * mock.h -- the mock transient FE solver: problems, mesh generation and
 * partitioning.  Each problem lives in its own problem_<name>.c and is listed
 * in the table of problems.c; to add one, write the file, add its descriptor
 * to the table and its source (and default config) to meson.build.
 */
#ifndef MOCK_H
#define MOCK_H

#include <stddef.h>
#include <stdint.h>
#include <mpi.h>
#include "mock_adaptor.h"

/* Command-line settings handed to a problem. */
typedef struct mock_args {
  int64_t elements;   /* approximate element count (0 = problem default) */
  int dims[3];        /* box only: NX,NY,NZ (0 = from elements) */
  uint64_t seed;      /* 0 = no permutation */
  int slab;           /* partition in slabs along x instead of RCB */
  int quiet;
} mock_args;

/* A problem: builds its mesh and fields, then updates them in place each step. */
typedef struct mock_problem {
  const char *name;
  const char *summary;        /* one line for --help */
  const char *default_config; /* YAML text, the same as configs/<name>.yaml */
  int64_t default_elements;
  int64_t default_steps;
  double default_dt;
  /* Build this rank's share of the mesh and the fields at t = 0, fill `view`
   * (the arrays it points to stay owned by *state).  Collective: every rank
   * generates the same global mesh and keeps its part.  Returns 0 on success,
   * else prints a message and returns nonzero. */
  int (*setup)(const mock_args *a, MPI_Comm comm, void **state, mock_state *view);
  /* Advance the solution to time t (fields, coordinates, activity in place). */
  void (*advance)(void *state, int64_t step, double t);
  /* A line describing the global mesh (every rank knows it). */
  void (*describe)(void *state, char *buf, size_t n);
  /* Elements of this rank that have failed so far. */
  int64_t (*failed)(void *state);
  /* Optional: the time step the problem needs (e.g. an explicit solver's
   * stable step from the mesh); used when --dt is not given.  May be NULL. */
  double (*stable_dt)(void *state);
  void (*destroy)(void *state);
} mock_problem;

extern const mock_problem *const mock_problems[]; /* NULL-terminated */
const mock_problem *mock_problem_find(const char *name);

extern const mock_problem mock_problem_box;
extern const mock_problem mock_problem_impact;
extern const mock_problem mock_problem_flow;
extern const mock_problem mock_problem_flow2d;
extern const mock_problem mock_problem_acoustic;

/* Default configs, generated from configs/<name>.yaml (mock_configs.c). */
extern const char mock_config_box[];
extern const char mock_config_impact[];
extern const char mock_config_flow[];
extern const char mock_config_flow2d[];
extern const char mock_config_acoustic[];

/* ------------------------------------------------------------------ meshes */
/* A global mesh, generated identically on every rank: nodes 0..n_nodes-1
 * (global node id = index), blocks of elements with 0-based global node
 * numbers.  Element e of block b has global element id egid[e]. */
#define MG_MAX_BLOCKS MOCK_MAX_BLOCKS
typedef struct mg_block {
  int id, material;
  ins_elem_type type;
  int npe;
  int64_t n;
  int64_t *conn;  /* npe * n */
  int64_t *egid;  /* n */
} mg_block;

typedef struct mg_mesh {
  int64_t n_nodes;
  double *xyz;    /* 3 * n_nodes */
  int n_blocks;
  mg_block blocks[MG_MAX_BLOCKS];
} mg_mesh;

/* A rank's part: local nodes 0..n_nodes-1, each a global node `gnode[l]`. */
typedef struct mg_local_block {
  int id, material;
  ins_elem_type type;
  int npe;
  int64_t n;
  int64_t *conn;  /* local 0-based node numbers */
  int64_t *egid;
  int64_t *gelem; /* index of the element in the global block */
} mg_local_block;

typedef struct mg_local {
  int64_t n_nodes;
  int64_t *gnode; /* global node of each local node */
  double *X;      /* reference coordinates, 3 * n_nodes */
  int n_blocks;
  mg_local_block blocks[MG_MAX_BLOCKS];
} mg_local;

int npe_of(ins_elem_type t);
/* Allocate (never fails: prints and exits, the mock is not the library). */
void *mg_alloc(size_t n);
/* Append a block of n elements to m; returns its index. */
int mg_add_block(mg_mesh *m, int id, int material, ins_elem_type type, int64_t n);
/* Number the elements 1..N over all blocks, in block order. */
void mg_number_elements(mg_mesh *m);
/* Randomly permute node and element numbering (seed != 0). */
void mg_permute(mg_mesh *m, uint64_t seed);
/* Check hexes are positively oriented; returns the number that are not. */
int64_t mg_count_inverted(const mg_mesh *m);
/* Split the elements of all blocks into `parts` parts (recursive coordinate
 * bisection of element centroids, or slabs of equal width along x) and
 * extract part `part`. */
void mg_partition(const mg_mesh *m, int parts, int part, int slab, mg_local *out);
void mg_mesh_free(mg_mesh *m);
void mg_local_free(mg_local *l);

/* Deterministic pseudo-random numbers (xorshift64). */
uint64_t mg_rand(uint64_t *state);

#endif
