/* core/log.h -- the library's warnings on stderr. */
#ifndef INSITU_LOG_H
#define INSITU_LOG_H

#include "status.h"

/* "insitu: warning: ..." on stderr, from rank 0 only and only at verbose >= 1
 * (core/log.c); ins_warn(ctx, ...) with the context's verbosity and rank. */
void ins_log_warn(int verbose, int rank, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#endif
