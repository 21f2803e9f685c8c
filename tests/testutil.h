/* Shared helpers for tests: small meshes whose answers can be counted by hand. */
#ifndef INS_TESTUTIL_H
#define INS_TESTUTIL_H
#include <stddef.h>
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

/* The main of a cmocka test on MPI with a temporary output directory:
 * MPI_Init, out_dir made by rank 0 from the mkdtemp template tmpl and
 * broadcast, the group of tests (after group_setup, which may be NULL), the check that the library freed all it
 * allocated, the directory removed, MPI_Finalize.  Returns the exit code (1
 * when the directory cannot be made, a test fails or memory is left). */
struct CMUnitTest;
int tu_mpi_main(int *argc, char ***argv, const char *tmpl, char *out_dir, size_t out_len,
                const struct CMUnitTest *tests, size_t n, int (*group_setup)(void **state));
#define TU_MPI_MAIN(tmpl, out_dir, tests, group_setup)                                             \
  tu_mpi_main(&argc, &argv, (tmpl), (out_dir), sizeof(out_dir), (tests),                         \
              sizeof(tests) / sizeof((tests)[0]), (group_setup))

/* A config the library must refuse (testmain.c, cmocka): ins_context_create_ext
 * on comm (an MPI_Comm) with config text cfg fails with INS_ERR_CONFIG and a
 * message containing `want`; the test fails otherwise, naming `label`. */
void tu_config_refused(const void *comm, const char *cfg, const char *want, const char *label);
#define TU_CONFIG_REFUSED(comm, cfg, want, label)                                                   \
  do {                                                                                             \
    MPI_Comm tu__c = (comm);                                                                       \
    tu_config_refused(&tu__c, (cfg), (want), (label));                                             \
  } while (0)

/* Deterministic pseudo-random numbers for tests (xorshift). */
uint64_t tu_rand(uint64_t *state);
double tu_rand01(uint64_t *state);
#endif
