/* output/scenes_index.c -- the scenes sidecar insitu_scenes.json (see
 * scenes_index.h and docs/formats.md), written by rank 0 atomically like the
 * .pvd files. */
#include "scenes_index.h"

#include "alloc.h"
#include "io.h"
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

typedef struct jbuf {
  char *p;
  size_t n, cap;
  bool oom;
} jbuf;

static void put(jbuf *b, const char *s, size_t n) {
  if (b->oom) return;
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
static void puts_(jbuf *b, const char *s) { put(b, s, strlen(s)); }
static void putf(jbuf *b, const char *fmt, ...) {
  char t[128];
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(t, sizeof t, fmt, ap);
  va_end(ap);
  if (n > 0) put(b, t, (size_t)n < sizeof t ? (size_t)n : sizeof t - 1);
}
static void num(jbuf *b, double v) {
  if (isfinite(v)) putf(b, "%.17g", v);
  else puts_(b, "null");
}
static void str(jbuf *b, const char *s) {
  puts_(b, "\"");
  for (const unsigned char *p = (const unsigned char *)(s ? s : ""); *p; p++) {
    if (*p == '"' || *p == '\\') {
      char t[3] = {'\\', (char)*p, 0};
      puts_(b, t);
    } else if (*p < 0x20) {
      putf(b, "\\u%04x", *p);
    } else {
      put(b, (const char *)p, 1);
    }
  }
  puts_(b, "\"");
}
static void vec3(jbuf *b, const double v[3]) {
  puts_(b, "[");
  for (int k = 0; k < 3; k++) {
    if (k) puts_(b, ", ");
    num(b, v[k]);
  }
  puts_(b, "]");
}

ins_status ins_scenes_index_text(ins_err *e, const ins_scene_view *v, int n, char **out,
                                 size_t *len) {
  INS_CHECK(e, out && len && (n == 0 || v), INS_ERR_ARG, "ins_scenes_index_text: NULL argument");
  jbuf b = {0};
  puts_(&b, "{\n  \"version\": 1,\n  \"scenes\": [");
  for (int i = 0; i < n; i++) {
    const ins_scene_view *s = &v[i];
    puts_(&b, i ? ",\n    {" : "\n    {");
    puts_(&b, "\"name\": ");
    str(&b, s->name);
    puts_(&b, ", \"extracts\": [");
    for (int k = 0; k < s->nex; k++) {
      if (k) puts_(&b, ", ");
      str(&b, s->ex[k]);
    }
    puts_(&b, "]");
    if (!s->have_frame) {
      puts_(&b, ", \"camera\": null}");
      continue;
    }
    putf(&b, ", \"step\": %lld, \"time\": ", (long long)s->step);
    num(&b, s->time);
    puts_(&b, ",\n     \"camera\": {\"position\": ");
    vec3(&b, s->eye);
    puts_(&b, ", \"focal_point\": ");
    vec3(&b, s->at);
    puts_(&b, ", \"up\": ");
    vec3(&b, s->up);
    puts_(&b, ", \"view_angle\": ");
    num(&b, s->view_angle);
    puts_(&b, "},\n     \"color_by\": ");
    if (!s->color) {
      puts_(&b, "null}");
      continue;
    }
    puts_(&b, "{\"field\": ");
    str(&b, s->field);
    if (s->comp < 0) puts_(&b, ", \"component\": \"magnitude\"");
    else putf(&b, ", \"component\": %d", s->comp);
    puts_(&b, ", \"colormap\": ");
    str(&b, s->colormap);
    puts_(&b, ", \"range\": ");
    if (s->range_mode == 0) {
      puts_(&b, "[");
      num(&b, s->lo);
      puts_(&b, ", ");
      num(&b, s->hi);
      puts_(&b, "]");
    } else {
      puts_(&b, s->range_mode == 1 ? "\"running\"" : "\"per_step\"");
    }
    puts_(&b, ", \"range_used\": [");
    num(&b, s->lo);
    puts_(&b, ", ");
    num(&b, s->hi);
    puts_(&b, "], \"cutoff\": ");
    if (s->has_cutoff) num(&b, s->cutoff);
    else puts_(&b, "null");
    puts_(&b, "}}");
  }
  puts_(&b, "\n  ]\n}\n");
  if (b.oom) {
    ins_free(b.p);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory writing the scenes index");
  }
  *out = b.p;
  *len = b.n;
  return INS_OK;
}

ins_status ins_scenes_index_write(ins_err *e, const char *dir, const ins_scene_view *v, int n,
                                  int64_t *bytes) {
  INS_CHECK(e, dir, INS_ERR_ARG, "ins_scenes_index_write: NULL directory");
  char path[4096];
  int pn = snprintf(path, sizeof path, "%s/%s", dir, INS_SCENES_INDEX_NAME);
  INS_CHECK(e, pn > 0 && (size_t)pn < sizeof path, INS_ERR_ARG,
            "ins_scenes_index_write: output directory name too long");
  char *text = NULL;
  size_t len = 0;
  INS_TRY(ins_scenes_index_text(e, v, n, &text, &len));
  ins_file *f = NULL;
  ins_status st = ins_mkdir_p(e, dir);
  if (st == INS_OK) st = ins_file_open(e, path, &f);
  if (st == INS_OK) st = ins_file_write(e, f, text, len);
  if (st == INS_OK) st = ins_file_commit(e, &f, bytes);
  else if (f) ins_file_abort(&f);
  ins_free(text);
  return st;
}
