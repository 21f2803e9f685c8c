/* tests/testmain.c -- the main of the MPI tests with a temporary output
 * directory (testutil.h: tu_mpi_main, TU_MPI_MAIN).  Apart from testutil.c,
 * which the benchmarks link too, because it needs cmocka. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <mpi.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "testutil.h"
#include "alloc.h"
#include "insitu.h"
#include <string.h>

void tu_config_refused(const void *comm, const char *cfg, const char *want, const char *label) {
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx = NULL;
  ins_status st = ins_context_create_ext(*(const MPI_Comm *)comm, &o, &ctx);
  const char *msg = ins_last_error(ctx);
  if (st != INS_ERR_CONFIG || !strstr(msg, want))
    fail_msg("config %s: %s '%s' (wanted INS_ERR_CONFIG naming '%s')", label,
             ins_status_string(st), msg, want);
  ins_context_destroy(&ctx);
}

int tu_mpi_main(int *argc, char ***argv, const char *tmpl, char *out_dir, size_t out_len,
                const struct CMUnitTest *tests, size_t n, int (*group_setup)(void **state)) {
  MPI_Init(argc, argv);
  int rank = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  if (rank == 0) {
    snprintf(out_dir, out_len, "%s", tmpl);
    if (!mkdtemp(out_dir)) out_dir[0] = 0;
  }
  MPI_Bcast(out_dir, (int)out_len, MPI_CHAR, 0, MPI_COMM_WORLD);
  if (!out_dir[0]) {
    fprintf(stderr, "cannot make a temporary directory from %s\n", tmpl);
    MPI_Finalize();
    return 1;
  }
  int rc = _cmocka_run_group_tests("tests", tests, n, group_setup, NULL);
  if (ins__alloc_live_bytes() != 0) { /* everything the library allocated is freed */
    fprintf(stderr, "%lld bytes still allocated\n", (long long)ins__alloc_live_bytes());
    rc = 1;
  }
  MPI_Barrier(MPI_COMM_WORLD);
  if (rank == 0) {
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
    if (system(cmd) != 0) rc = 1;
  }
  MPI_Finalize();
  return rc;
}
