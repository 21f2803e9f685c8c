/* core/io.h -- the io seam: every file the library writes goes through it. */
#ifndef INSITU_IO_H
#define INSITU_IO_H

#include "status.h"


/* Every file the library writes goes through these: they retry EINTR and
 * short writes, and a test can inject failures (ENOSPC, EIO, short write ...).
 * ins_file_open() ... ins_file_commit() write to "<path>.tmp.<pid>", fsyncs, renames: a file
 * appears whole or not at all. */
typedef struct ins_io_hooks {
  /* Returns -1 with errno set to inject a failure, or 0 to proceed; for "write"
   * it may instead return a positive byte count to force a short write.  Op is
   * one of "open","write","fsync","rename","close"; nth counts ops of that kind
   * since the hooks were set (the first is 1; EINTR retries count); path is
   * the file's final name. */
  int (*before)(void *user, const char *op, const char *path, long nth);
  void *user;
} ins_io_hooks;
void ins__io_set_hooks(const ins_io_hooks *h);

typedef struct ins_file ins_file; /* buffered writer */
ins_status ins_file_open(ins_err *e, const char *final_path, ins_file **f);
ins_status ins_file_write(ins_err *e, ins_file *f, const void *buf, size_t n);
ins_status ins_file_printf(ins_err *e, ins_file *f, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* fsync + close + rename to the final name; on failure the temp is removed and
 * any earlier file under the final name is untouched. *f is freed either way. */
ins_status ins_file_commit(ins_err *e, ins_file **f, int64_t *bytes_written);
void ins_file_abort(ins_file **f); /* close and unlink the temp file */
/* sync false: ins_file_commit() skips the fsync of the file and of its
 * directory (output.fsync: false).  The file still appears whole or not at
 * all (rename), but a crash of the machine may lose the last ones written. */
void ins_file_set_sync(ins_file *f, bool sync);
/* The file's permission bits (e.g. 0600 for a secret), set on the temporary file before
 * anything is written to it, so the final name never has other bits. */
ins_status ins_file_set_mode(ins_err *e, ins_file *f, unsigned mode);
ins_status ins_mkdir_p(ins_err *e, const char *dir);
/* A file written in place record by record (probe CSV rows, movie
 * fragments): each ins_append_write() lands whole or not at all (a failed
 * write is cut off again, the next one may be tried).  Hooked like the
 * above ("open", "write", with the file's own name). */
typedef struct ins_append ins_append;
ins_status ins_append_open(ins_err *e, const char *path, ins_append **a);
ins_status ins_append_write(ins_err *e, ins_append *a, const void *buf, size_t n);
int64_t ins_append_size(const ins_append *a); /* bytes of whole records written */
void ins_append_close(ins_append **a);

#endif
