/* core/jbuf.c -- the growable JSON text buffer (see jbuf.h). */
#include "jbuf.h"

#include "alloc.h"
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

void ins_jbuf_put(ins_jbuf *b, const char *s, size_t n) {
  if (b->oom) return;
  if (n > SIZE_MAX / 2 - b->n - 1) {
    b->oom = true;
    return;
  }
  if (b->n + n + 1 > b->cap) {
    size_t cap = b->cap ? b->cap : 1024;
    while (b->n + n + 1 > cap) cap *= 2;
    char *q = ins_realloc(b->p, cap);
    if (!q) {
      b->oom = true;
      return;
    }
    b->p = q;
    b->cap = cap;
  }
  memcpy(b->p + b->n, s, n);
  b->n += n;
  b->p[b->n] = 0;
}

void ins_jbuf_puts(ins_jbuf *b, const char *s) { ins_jbuf_put(b, s, strlen(s)); }

void ins_jbuf_printf(ins_jbuf *b, const char *fmt, ...) {
  char t[256];
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(t, sizeof t, fmt, ap);
  va_end(ap);
  if (n < 0) return;
  if ((size_t)n < sizeof t) {
    ins_jbuf_put(b, t, (size_t)n);
    return;
  }
  char *big = ins_malloc((size_t)n + 1);
  if (!big) {
    b->oom = true;
    return;
  }
  va_start(ap, fmt);
  vsnprintf(big, (size_t)n + 1, fmt, ap);
  va_end(ap);
  ins_jbuf_put(b, big, (size_t)n);
  ins_free(big);
}

void ins_jbuf_str(ins_jbuf *b, const char *s) {
  ins_jbuf_put(b, "\"", 1);
  const unsigned char *p = (const unsigned char *)(s ? s : "");
  while (*p) {
    const unsigned char *run = p;
    while (*p && *p != '"' && *p != '\\' && *p >= 0x20) p++;
    if (p > run) ins_jbuf_put(b, (const char *)run, (size_t)(p - run));
    if (!*p) break;
    if (*p == '"' || *p == '\\') {
      char t[2] = {'\\', (char)*p};
      ins_jbuf_put(b, t, 2);
    } else {
      ins_jbuf_printf(b, "\\u%04x", *p);
    }
    p++;
  }
  ins_jbuf_put(b, "\"", 1);
}

void ins_jbuf_num(ins_jbuf *b, double v) {
  if (isfinite(v)) ins_jbuf_printf(b, "%.17g", v);
  else ins_jbuf_puts(b, "null");
}

void ins_jbuf_free(ins_jbuf *b) {
  ins_free(b->p);
  *b = (ins_jbuf){0};
}
