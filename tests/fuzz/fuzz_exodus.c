/* libFuzzer target for the Exodus II reader of the replay adaptor
 * (adaptors/exo_model.c, exo_ncheck.c; issue 7, item 8).  The input bytes are
 * written to a file, which is opened as the replay does: at 1 rank (every
 * step read, the model printed as for --list) and as rank 1 of 3 with the
 * death variable "cell_death" (every step read).  The reader's rules: no
 * crash, no leak (of memory or of file descriptors: the Exodus library's
 * ex_open used to keep the netCDF file open when it failed), no hang;
 * exo_model_open() and exo_model_read_step() return
 * 0, or -1 with a non-empty message; a model that opened has a consistent
 * shape (local node indices in range, activity flags 0/1).  A broken rule is
 * __builtin_trap().
 *
 * The netCDF and Exodus libraries are Debian's (not instrumented): the
 * coverage figures are those of the reader.  Seeds: tests/fuzz/corpus_exodus
 * (small files made by tests/fuzz/make_exodus_seeds.py and the smallest real
 * file of ../shared/data/real); build and run with scripts/fuzz.sh.  The plain
 * driver tests/fuzz/replay.c replays the seeds and tests/fuzz/regress_exodus
 * in the normal suite (fuzz_exodus_replay). */
#include "exo_model.h"

#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char path[256];

static void at_exit(void) {
  if (path[0]) unlink(path);
}

int LLVMFuzzerInitialize(int *argc, char ***argv) {
  (void)argc, (void)argv;
  const char *base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  snprintf(path, sizeof path, "%s/fuzz_exodus_%d.e", base, (int)getpid());
  atexit(at_exit);
  return 0;
}

static void must(int ok, const char *what, const exo_model *m) {
  if (ok) return;
  fprintf(stderr, "fuzz_exodus: %s (%s)\n", what, m->err);
  __builtin_trap();
}

static void shape(const exo_model *m) {
  for (int b = 0; b < m->n_blocks; b++) {
    const exo_block *bl = &m->blocks[b];
    must(bl->n >= 0 && bl->first >= 0 && bl->first + bl->n <= bl->n_file, "block range", m);
    if (!bl->supported) continue;
    for (int64_t k = 0; k < bl->n * bl->npe; k++)
      must(bl->conn[k] >= 0 && bl->conn[k] < m->n_nodes, "local node index out of range", m);
    if (bl->has_death)
      for (int64_t k = 0; k < bl->n; k++) must(bl->active[k] <= 1, "activity flag", m);
  }
}

static void one(int rank, int size, const char *death, int print) {
  exo_model m;
  if (exo_model_open(&m, path, rank, size, death) == 0) {
    shape(&m);
    if (print) {
      FILE *null = fopen("/dev/null", "w");
      if (null) {
        exo_model_print(&m, null);
        fclose(null);
      }
    }
    int steps = m.n_steps < 64 ? m.n_steps : 64;
    for (int s = 1; s <= steps; s++) {
      int rc = exo_model_read_step(&m, s);
      must(rc == 0 || (rc == -1 && m.err[0]), "read_step status", &m);
      if (rc == 0) shape(&m);
    }
    /* A step outside the file is an error with a message. */
    must(exo_model_read_step(&m, m.n_steps + 1) == -1 && m.err[0], "step past the end", &m);
  } else {
    must(m.err[0] != '\0', "failed open without a message", &m);
  }
  exo_model_close(&m);
}

/* Open file descriptors of this process, -1 if /proc is not there. */
static int open_fds(void) {
  DIR *d = opendir("/proc/self/fd");
  if (!d) return -1;
  int n = 0;
  while (readdir(d)) n++;
  closedir(d);
  return n;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (!path[0]) LLVMFuzzerInitialize(NULL, NULL);
  int fds = open_fds();
  FILE *f = fopen(path, "wb");
  if (!f) return 0;
  size_t w = fwrite(data, 1, size, f);
  if (fclose(f) != 0 || w != size) return 0;
  one(0, 1, NULL, 1);
  one(1, 3, "cell_death", 0);
  int left = open_fds();
  if (fds >= 0 && left != fds) {
    fprintf(stderr, "fuzz_exodus: %d file descriptors open before the input, %d after\n", fds,
            left);
    __builtin_trap();
  }
  return 0;
}
