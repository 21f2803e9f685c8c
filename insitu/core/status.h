/* core/status.h -- error records: a status and a message, and the macros that carry them. */
#ifndef INSITU_STATUS_H
#define INSITU_STATUS_H

#include "insitu.h"
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

/* Longest name of a field, array or extract (with its terminating NUL). */
#define INS_NAME_MAX 64


/* An error record: status plus message.  Kernels that have no context write
 * into one of these; the context copies it into its last-error buffer. */
typedef struct ins_err {
  ins_status status;
  char msg[1024];
} ins_err;

/* Record an error at the call site (file:line go into debug builds only). */
ins_status ins__err_set(ins_err *e, ins_status st, const char *file, int line, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 5, 6)))
#endif
    ;
#define INS_ERR(e, st, ...) ins__err_set((e), (st), __FILE__, __LINE__, __VA_ARGS__)
/* Check a condition; on failure record and return the status. */
#define INS_CHECK(e, cond, st, ...)                                                                \
  do {                                                                                             \
    if (!(cond)) return INS_ERR((e), (st), __VA_ARGS__);                                          \
  } while (0)
/* Propagate a failed call (the callee already recorded the message). */
#define INS_TRY(call)                                                                              \
  do {                                                                                             \
    ins_status ins__s = (call);                                                                    \
    if (ins__s != INS_OK) return ins__s;                                                           \
  } while (0)

#endif
