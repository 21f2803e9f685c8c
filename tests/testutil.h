/* Shared helpers for tests: small meshes whose answers can be counted by hand. */
#ifndef INS_TESTUTIL_H
#define INS_TESTUTIL_H
#include <stdint.h>

/* An nx*ny*nz hex box over [0,lx]x[0,ly]x[0,lz]; nodes and elements randomly
 * permuted when seed != 0.  conn is 0-based, 8 per hex (Exodus order). */
typedef struct tu_box {
  int64_t n_nodes, n_hex;
  double *xyz;      /* 3*n_nodes interleaved */
  int64_t *conn;    /* 8*n_hex */
  int64_t *gid;     /* global node ids (= unpermuted structured index) */
  int64_t *egid;    /* global element ids (= unpermuted structured index + 1) */
} tu_box;

void tu_box_make(tu_box *b, int nx, int ny, int nz, double lx, double ly, double lz,
                 unsigned seed);
void tu_box_free(tu_box *b);

/* Deterministic pseudo-random numbers for tests (xorshift). */
uint64_t tu_rand(uint64_t *state);
double tu_rand01(uint64_t *state);
#endif
