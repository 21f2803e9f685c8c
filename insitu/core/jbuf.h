/* core/jbuf.h -- a growable text buffer for writing JSON (the scenes index,
 * the viewer's database listing).  Memory through the allocator seam; an
 * allocation failure sets `oom` and makes every later call a no-op, so a
 * writer checks once at the end. */
#ifndef INSITU_JBUF_H
#define INSITU_JBUF_H

#include <stdbool.h>
#include <stddef.h>

typedef struct ins_jbuf {
  char *p; /* NUL-terminated text (NULL while empty); free with ins_free */
  size_t n, cap;
  bool oom;
} ins_jbuf;

void ins_jbuf_put(ins_jbuf *b, const char *s, size_t n);
void ins_jbuf_puts(ins_jbuf *b, const char *s);
/* printf-style; any length. */
void ins_jbuf_printf(ins_jbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* A JSON string: quotes, backslashes and control characters escaped (NULL: ""). */
void ins_jbuf_str(ins_jbuf *b, const char *s);
/* A JSON number with round-trip precision (%.17g); null when not finite. */
void ins_jbuf_num(ins_jbuf *b, double v);
void ins_jbuf_free(ins_jbuf *b);

#endif
