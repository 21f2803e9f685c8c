/* Plain driver for the libFuzzer targets of tests/fuzz (no clang needed):
 * feeds every file given on the command line, and every regular file of
 * every directory given (in name order, README* skipped), to the target's
 * LLVMFuzzerTestOneInput, in this process, as libFuzzer does.  A target
 * signals a broken rule with __builtin_trap() (the test then fails); under
 * the AddressSanitizer build memory errors and leaks fail it too.  Used by
 * the fuzz_*_replay tests to run the seed corpora and the inputs that once
 * crashed (tests/fuzz/regress_*) in the normal suite. */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerInitialize(int *argc, char ***argv) __attribute__((weak));

static long run_file(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) {
    perror(path);
    exit(1);
  }
  size_t cap = 1 << 16, n = 0;
  uint8_t *buf = malloc(cap);
  size_t got;
  while (buf && (got = fread(buf + n, 1, cap - n, f)) > 0) {
    n += got;
    if (n == cap) buf = realloc(buf, cap *= 2);
  }
  fclose(f);
  if (!buf) exit(1);
  /* An exact-size copy, so that reading past the input is caught by ASan. */
  uint8_t *data = malloc(n ? n : 1);
  memcpy(data, buf, n);
  free(buf);
  LLVMFuzzerTestOneInput(data, n);
  free(data);
  return 1;
}

static int by_name(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

int main(int argc, char **argv) {
  if (LLVMFuzzerInitialize) LLVMFuzzerInitialize(&argc, &argv);
  long total = 0;
  for (int i = 1; i < argc; i++) {
    struct stat sb;
    if (stat(argv[i], &sb) != 0) {
      printf("%s: absent (no inputs)\n", argv[i]);
      continue;
    }
    if (!S_ISDIR(sb.st_mode)) {
      total += run_file(argv[i]);
      continue;
    }
    DIR *d = opendir(argv[i]);
    if (!d) {
      perror(argv[i]);
      return 1;
    }
    char **names = NULL;
    size_t nn = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
      if (e->d_name[0] == '.' || strncmp(e->d_name, "README", 6) == 0) continue;
      names = realloc(names, (nn + 1) * sizeof *names);
      names[nn++] = strdup(e->d_name);
    }
    closedir(d);
    qsort(names, nn, sizeof *names, by_name);
    long here = 0;
    for (size_t k = 0; k < nn; k++) {
      char path[4096];
      snprintf(path, sizeof path, "%s/%s", argv[i], names[k]);
      if (stat(path, &sb) == 0 && S_ISREG(sb.st_mode)) here += run_file(path);
      free(names[k]);
    }
    free(names);
    printf("%s: %ld inputs\n", argv[i], here);
    total += here;
  }
  printf("replayed %ld inputs, no rule broken\n", total);
  return 0;
}
