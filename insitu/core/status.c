/* core/status.c -- status names, the version, and recording an error. */
#include "status.h"

static const char *const names[] = {
    "ok",           "invalid argument", "out of memory",    "config error",
    "mesh error",   "field error",      "I/O error",        "MPI error",
    "call out of order", "not supported in this build", "another rank failed",
    "internal error"};

const char *ins_status_string(ins_status s) {
  if ((int)s < 0 || (size_t)s >= sizeof names / sizeof names[0]) return "unknown status";
  return names[s];
}

const char *ins_version(void) { return INSITU_VERSION_STRING; }

ins_status ins__err_set(ins_err *e, ins_status st, const char *file, int line, const char *fmt,
                        ...) {
  (void)file;
  (void)line;
  if (!e) return st;
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(e->msg, sizeof e->msg, fmt, ap);
  va_end(ap);
#ifdef INS_DEBUG_ERRORS
  size_t n = strlen(e->msg);
  snprintf(e->msg + n, sizeof e->msg - n, " [%s:%d]", file, line);
#endif
  e->status = st;
  return st;
}
