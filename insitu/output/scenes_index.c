/* output/scenes_index.c -- the scenes sidecar insitu_scenes.json (see
 * scenes_index.h and docs/formats.md), written by rank 0 atomically like the
 * .pvd files. */
#include "scenes_index.h"

#include "alloc.h"
#include "io.h"
#include "jbuf.h"
#include <stdio.h>
#include <string.h>

static void vec3(ins_jbuf *b, const double v[3]) {
  ins_jbuf_puts(b, "[");
  for (int k = 0; k < 3; k++) {
    if (k) ins_jbuf_puts(b, ", ");
    ins_jbuf_num(b, v[k]);
  }
  ins_jbuf_puts(b, "]");
}

ins_status ins_scenes_index_text(ins_err *e, const ins_scene_view *v, int n, char **out,
                                 size_t *len) {
  INS_CHECK(e, out && len && (n == 0 || v), INS_ERR_ARG, "ins_scenes_index_text: NULL argument");
  ins_jbuf b = {0};
  ins_jbuf_puts(&b, "{\n  \"version\": 1,\n  \"scenes\": [");
  for (int i = 0; i < n; i++) {
    const ins_scene_view *s = &v[i];
    ins_jbuf_puts(&b, i ? ",\n    {" : "\n    {");
    ins_jbuf_puts(&b, "\"name\": ");
    ins_jbuf_str(&b, s->name);
    ins_jbuf_puts(&b, ", \"extracts\": [");
    for (int k = 0; k < s->nex; k++) {
      if (k) ins_jbuf_puts(&b, ", ");
      ins_jbuf_str(&b, s->ex[k]);
    }
    ins_jbuf_puts(&b, "]");
    if (!s->have_frame) {
      ins_jbuf_puts(&b, ", \"camera\": null}");
      continue;
    }
    ins_jbuf_printf(&b, ", \"step\": %lld, \"time\": ", (long long)s->step);
    ins_jbuf_num(&b, s->time);
    ins_jbuf_puts(&b, ",\n     \"camera\": {\"position\": ");
    vec3(&b, s->eye);
    ins_jbuf_puts(&b, ", \"focal_point\": ");
    vec3(&b, s->at);
    ins_jbuf_puts(&b, ", \"up\": ");
    vec3(&b, s->up);
    ins_jbuf_puts(&b, ", \"view_angle\": ");
    ins_jbuf_num(&b, s->view_angle);
    ins_jbuf_puts(&b, "},\n     \"color_by\": ");
    if (!s->color) {
      ins_jbuf_puts(&b, "null}");
      continue;
    }
    ins_jbuf_puts(&b, "{\"field\": ");
    ins_jbuf_str(&b, s->field);
    if (s->comp < 0) ins_jbuf_puts(&b, ", \"component\": \"magnitude\"");
    else ins_jbuf_printf(&b, ", \"component\": %d", s->comp);
    ins_jbuf_puts(&b, ", \"colormap\": ");
    ins_jbuf_str(&b, s->colormap);
    ins_jbuf_puts(&b, ", \"range\": ");
    if (s->range_mode == 0) {
      ins_jbuf_puts(&b, "[");
      ins_jbuf_num(&b, s->lo);
      ins_jbuf_puts(&b, ", ");
      ins_jbuf_num(&b, s->hi);
      ins_jbuf_puts(&b, "]");
    } else {
      ins_jbuf_puts(&b, s->range_mode == 1 ? "\"running\"" : "\"per_step\"");
    }
    ins_jbuf_puts(&b, ", \"range_used\": [");
    ins_jbuf_num(&b, s->lo);
    ins_jbuf_puts(&b, ", ");
    ins_jbuf_num(&b, s->hi);
    ins_jbuf_puts(&b, "], \"cutoff\": ");
    if (s->has_cutoff) ins_jbuf_num(&b, s->cutoff);
    else ins_jbuf_puts(&b, "null");
    ins_jbuf_puts(&b, "}}");
  }
  ins_jbuf_puts(&b, "\n  ]\n}\n");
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
