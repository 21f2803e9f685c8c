/*
 * io.c -- the I/O seam.  Every file the library writes goes through here.
 *
 * A file is written to "<final>.tmp.<pid>" in the same directory through a
 * 1 MiB buffer, then committed: flush, fsync, close, rename(2) onto the final
 * name, fsync of the directory (best effort).  rename(2) within a directory is
 * atomic, so a reader sees the earlier file or the new one, whole, never a
 * torn one; a failure at any point removes the temporary file and leaves the
 * earlier file byte-identical.
 *
 * EINTR is retried and short writes are continued.  Tests inject failures
 * through ins__io_set_hooks(): the hook is called before each attempt of an
 * operation with the final path of the file; `nth` counts attempts of that
 * operation since the hooks were set, starting at 1.  The directory fsync is
 * best effort and not hooked.
 */
#include "alloc.h"
#include "io.h"

#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#define INS_IO_BUF (1u << 20)

enum { OP_OPEN, OP_WRITE, OP_FSYNC, OP_RENAME, OP_CLOSE, OP_N };
static const char *const op_name[OP_N] = {"open", "write", "fsync", "rename", "close"};

/* Test-only seam: set by a single-threaded test before writing. */
static ins_io_hooks g_hooks;
static long g_count[OP_N];

struct ins_file {
  int fd;
  bool failed;     /* temp already removed after an error */
  char *path;      /* final name */
  char *tmp;       /* temporary name */
  char *buf;
  size_t len;
  int64_t size;    /* bytes handed to write(2) so far */
  bool nosync;     /* ins_file_set_sync(f, false): no fsync at the commit */
};

void ins_file_set_sync(ins_file *f, bool sync) {
  if (f) f->nosync = !sync;
}

ins_status ins_file_set_mode(ins_err *e, ins_file *f, unsigned mode) {
  INS_CHECK(e, f && f->fd >= 0, INS_ERR_ARG, "ins_file_set_mode: no open file");
  INS_CHECK(e, fchmod(f->fd, (mode_t)mode) == 0, INS_ERR_IO, "%s: cannot set its mode: %s",
            f->path, strerror(errno));
  return INS_OK;
}

void ins__io_set_hooks(const ins_io_hooks *h) {
  if (h)
    g_hooks = *h;
  else
    memset(&g_hooks, 0, sizeof g_hooks);
  for (int i = 0; i < OP_N; i++) g_count[i] = 0;
}

/* Ask the hook about the next attempt of `op`: -1 (errno set) to fail it, 0 to
 * proceed, or for writes a positive byte limit. */
static long hook(int op, const char *path) {
  if (!g_hooks.before) return 0;
  long nth = ++g_count[op];
  return g_hooks.before(g_hooks.user, op_name[op], path, nth);
}

static ins_status io_fail(ins_err *e, const char *path, int op, int err) {
  return INS_ERR(e, INS_ERR_IO, "%s: %s failed: %s", path, op_name[op], strerror(err));
}

/* Remove the temporary after a failure; keeps the first error's errno. */
static void discard(ins_file *f) {
  if (f->fd >= 0) close(f->fd);
  f->fd = -1;
  if (!f->failed) unlink(f->tmp);
  f->failed = true;
}

static void file_free(ins_file *f) {
  ins_free(f->buf);
  ins_free(f->tmp);
  ins_free(f->path);
  ins_free(f);
}

static ins_status raw_write(ins_err *e, ins_file *f, const char *p, size_t n) {
  while (n > 0) {
    size_t chunk = n;
    long h = hook(OP_WRITE, f->path);
    if (h < 0) {
      if (errno == EINTR) continue;
      int err = errno;
      discard(f);
      return io_fail(e, f->path, OP_WRITE, err);
    }
    if (h > 0 && (size_t)h < chunk) chunk = (size_t)h;
    ssize_t w = write(f->fd, p, chunk);
    if (w < 0) {
      if (errno == EINTR) continue;
      int err = errno;
      discard(f);
      return io_fail(e, f->path, OP_WRITE, err);
    }
    if (w == 0) {
      discard(f);
      return io_fail(e, f->path, OP_WRITE, ENOSPC);
    }
    p += w;
    n -= (size_t)w;
    f->size += w;
  }
  return INS_OK;
}

static ins_status flush(ins_err *e, ins_file *f) {
  if (f->len == 0) return INS_OK;
  size_t n = f->len;
  f->len = 0;
  return raw_write(e, f, f->buf, n);
}

ins_status ins_file_open(ins_err *e, const char *final_path, ins_file **out) {
  INS_CHECK(e, final_path && out, INS_ERR_ARG, "ins_file_open: NULL argument");
  *out = NULL;
  ins_file *f = ins_calloc(1, sizeof *f);
  INS_CHECK(e, f, INS_ERR_NOMEM, "%s: out of memory opening the file", final_path);
  f->fd = -1;
  size_t n = strlen(final_path);
  f->path = ins_strdup(final_path);
  f->tmp = ins_malloc(n + 32);
  f->buf = ins_malloc(INS_IO_BUF);
  if (!f->path || !f->tmp || !f->buf) {
    file_free(f);
    return INS_ERR(e, INS_ERR_NOMEM, "%s: out of memory opening the file", final_path);
  }
  snprintf(f->tmp, n + 32, "%s.tmp.%ld", final_path, (long)getpid());
  for (;;) {
    if (hook(OP_OPEN, f->path) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    f->fd = open(f->tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (f->fd >= 0 || errno != EINTR) break;
  }
  if (f->fd < 0) {
    int err = errno;
    ins_status st = io_fail(e, final_path, OP_OPEN, err);
    file_free(f);
    return st;
  }
  *out = f;
  return INS_OK;
}

ins_status ins_file_write(ins_err *e, ins_file *f, const void *buf, size_t n) {
  INS_CHECK(e, f, INS_ERR_ARG, "ins_file_write: NULL file");
  INS_CHECK(e, !f->failed, INS_ERR_IO, "%s: write after a failed write", f->path);
  const char *p = buf;
  if (f->len + n <= INS_IO_BUF) {
    memcpy(f->buf + f->len, p, n);
    f->len += n;
    return INS_OK;
  }
  /* Top up the buffer, flush it, then write large remainders directly. */
  size_t room = INS_IO_BUF - f->len;
  memcpy(f->buf + f->len, p, room);
  f->len += room;
  p += room;
  n -= room;
  INS_TRY(flush(e, f));
  if (n >= INS_IO_BUF) return raw_write(e, f, p, n);
  memcpy(f->buf, p, n);
  f->len = n;
  return INS_OK;
}

ins_status ins_file_printf(ins_err *e, ins_file *f, const char *fmt, ...) {
  INS_CHECK(e, f, INS_ERR_ARG, "ins_file_printf: NULL file");
  INS_CHECK(e, !f->failed, INS_ERR_IO, "%s: write after a failed write", f->path);
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(f->buf + f->len, INS_IO_BUF - f->len, fmt, ap);
  va_end(ap);
  INS_CHECK(e, n >= 0, INS_ERR_INTERNAL, "%s: bad format string", f->path);
  if (f->len + (size_t)n < INS_IO_BUF) {
    f->len += (size_t)n;
    return INS_OK;
  }
  /* Did not fit: flush what was there and format again into the empty buffer
   * or, for a huge line, into a temporary one. */
  INS_TRY(flush(e, f));
  if ((size_t)n < INS_IO_BUF) {
    va_start(ap, fmt);
    vsnprintf(f->buf, INS_IO_BUF, fmt, ap);
    va_end(ap);
    f->len = (size_t)n;
    return INS_OK;
  }
  char *tmp = ins_malloc((size_t)n + 1);
  INS_CHECK(e, tmp, INS_ERR_NOMEM, "%s: out of memory formatting %d bytes", f->path, n);
  va_start(ap, fmt);
  vsnprintf(tmp, (size_t)n + 1, fmt, ap);
  va_end(ap);
  ins_status st = raw_write(e, f, tmp, (size_t)n);
  ins_free(tmp);
  return st;
}

/* fsync the directory holding `path` so the rename itself is durable.  Best
 * effort: some file systems refuse fsync on directories. */
static void sync_dir(const char *path) {
  const char *slash = strrchr(path, '/');
  char dir[4096];
  if (!slash) {
    dir[0] = '.';
    dir[1] = '\0';
  } else {
    size_t n = (size_t)(slash - path);
    if (n == 0) n = 1;
    if (n >= sizeof dir) return;
    memcpy(dir, path, n);
    dir[n] = '\0';
  }
  int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  while (fsync(fd) < 0 && errno == EINTR) {
  }
  close(fd);
}

ins_status ins_file_commit(ins_err *e, ins_file **fp, int64_t *bytes_written) {
  INS_CHECK(e, fp && *fp, INS_ERR_ARG, "ins_file_commit: NULL file");
  ins_file *f = *fp;
  *fp = NULL;
  ins_status st = INS_OK;
  if (f->failed) {
    st = INS_ERR(e, INS_ERR_IO, "%s: commit after a failed write", f->path);
    goto done;
  }
  st = flush(e, f);
  if (st != INS_OK) goto done;
  for (; !f->nosync;) {
    int r = hook(OP_FSYNC, f->path) < 0 ? -1 : fsync(f->fd);
    if (r == 0) break;
    if (errno == EINTR) continue;
    int err = errno;
    discard(f);
    st = io_fail(e, f->path, OP_FSYNC, err);
    goto done;
  }
  for (;;) {
    if (hook(OP_CLOSE, f->path) < 0) {
      if (errno == EINTR) continue;
      int err = errno;
      discard(f);
      st = io_fail(e, f->path, OP_CLOSE, err);
      goto done;
    }
    /* On Linux the descriptor is released even when close(2) reports EINTR,
     * so a real close is never retried; the data were fsynced above. */
    int r = close(f->fd);
    int err = errno;
    f->fd = -1;
    if (r == 0 || err == EINTR) break;
    discard(f);
    st = io_fail(e, f->path, OP_CLOSE, err);
    goto done;
  }
  for (;;) {
    int r = hook(OP_RENAME, f->path) < 0 ? -1 : rename(f->tmp, f->path);
    if (r == 0) break;
    if (errno == EINTR) continue;
    int err = errno;
    discard(f);
    st = io_fail(e, f->path, OP_RENAME, err);
    goto done;
  }
  if (!f->nosync) sync_dir(f->path);
  if (bytes_written) *bytes_written += f->size;
done:
  file_free(f);
  return st;
}

void ins_file_abort(ins_file **fp) {
  if (!fp || !*fp) return;
  discard(*fp);
  file_free(*fp);
  *fp = NULL;
}

ins_status ins_mkdir_p(ins_err *e, const char *dir) {
  INS_CHECK(e, dir && dir[0], INS_ERR_ARG, "ins_mkdir_p: empty directory name");
  size_t n = strlen(dir);
  char *p = ins_malloc(n + 1);
  INS_CHECK(e, p, INS_ERR_NOMEM, "%s: out of memory", dir);
  memcpy(p, dir, n + 1);
  ins_status st = INS_OK;
  /* Create each prefix in turn; EEXIST is fine when it is a directory (another
   * rank may be making the same tree at the same time). */
  for (size_t i = 1; i <= n && st == INS_OK; i++) {
    if (p[i] != '/' && p[i] != '\0') continue;
    if (p[i - 1] == '/') continue;
    char c = p[i];
    p[i] = '\0';
    if (mkdir(p, 0755) != 0) {
      int err = errno;
      struct stat sb;
      if (stat(p, &sb) != 0 || !S_ISDIR(sb.st_mode))
        st = INS_ERR(e, INS_ERR_IO, "%s: mkdir failed: %s", p,
                     err == EEXIST ? strerror(ENOTDIR) : strerror(err));
    }
    p[i] = c;
  }
  ins_free(p);
  return st;
}

/* ------------------------------------------------------------ append files */

/* A file written in place, record by record (the probes' CSV rows, the
 * fragments of a movie): each ins_append_write() lands whole or not at all --
 * after a failed or short write the file is cut back to its length before
 * it, so a full disk never leaves a torn record, and the next record may be
 * tried again.  Through the same hooks as above ("open", "write"). */
struct ins_append {
  int fd;
  char *path;
  int64_t size; /* bytes of whole records */
};

ins_status ins_append_open(ins_err *e, const char *path, ins_append **out) {
  INS_CHECK(e, path && out, INS_ERR_ARG, "ins_append_open: NULL argument");
  *out = NULL;
  ins_append *a = ins_calloc(1, sizeof *a);
  char *p = ins_strdup(path);
  if (!a || !p) {
    ins_free(a);
    ins_free(p);
    return INS_ERR(e, INS_ERR_NOMEM, "%s: out of memory opening the file", path);
  }
  a->path = p;
  a->fd = -1;
  for (;;) {
    if (hook(OP_OPEN, path) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    a->fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (a->fd >= 0 || errno != EINTR) break;
  }
  if (a->fd < 0) {
    int err = errno;
    ins_free(a->path);
    ins_free(a);
    return io_fail(e, path, OP_OPEN, err);
  }
  *out = a;
  return INS_OK;
}

ins_status ins_append_write(ins_err *e, ins_append *a, const void *buf, size_t n) {
  INS_CHECK(e, a && a->fd >= 0, INS_ERR_ARG, "ins_append_write: file not open");
  const char *p = buf;
  size_t left = n;
  int err = 0;
  while (left > 0) {
    size_t chunk = left;
    long h = hook(OP_WRITE, a->path);
    if (h < 0) {
      if (errno == EINTR) continue;
      err = errno;
      break;
    }
    if (h > 0 && (size_t)h < chunk) chunk = (size_t)h;
    ssize_t w = write(a->fd, p, chunk);
    if (w < 0) {
      if (errno == EINTR) continue;
      err = errno;
      break;
    }
    if (w == 0) {
      err = ENOSPC;
      break;
    }
    p += w;
    left -= (size_t)w;
  }
  if (err == 0) {
    a->size += (int64_t)n;
    return INS_OK;
  }
  /* cut the torn record off (and put the offset back: O_APPEND is not used) */
  if (ftruncate(a->fd, (off_t)a->size) != 0 || lseek(a->fd, (off_t)a->size, SEEK_SET) < 0) {
    int terr = errno;
    return INS_ERR(e, INS_ERR_IO, "%s: write failed: %s, and cutting the torn record off failed: %s",
                   a->path, strerror(err), strerror(terr));
  }
  return io_fail(e, a->path, OP_WRITE, err);
}

int64_t ins_append_size(const ins_append *a) { return a ? a->size : 0; }

void ins_append_close(ins_append **ap) {
  if (!ap || !*ap) return;
  ins_append *a = *ap;
  if (a->fd >= 0) close(a->fd);
  ins_free(a->path);
  ins_free(a);
  *ap = NULL;
}
