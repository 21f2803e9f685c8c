/* core/log.c -- the library's warnings: "insitu: warning: ..." on stderr, from
 * rank 0 only and only at verbose >= 1. */
#include "log.h"

void ins_log_warn(int verbose, int rank, const char *fmt, ...) {
  if (verbose < 1 || rank != 0) return;
  va_list ap;
  va_start(ap, fmt);
  fprintf(stderr, "insitu: warning: ");
  vfprintf(stderr, fmt, ap);
  fprintf(stderr, "\n");
  va_end(ap);
}
