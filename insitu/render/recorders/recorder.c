/* Recorder drivers behind one interface (render.h: ins_rec_driver): the
 * table of drivers, the failure policy shared by all of them, file-name
 * patterns, and the null driver.
 *
 * Failure policy: the in-situ library must never take the solver down, and a
 * full disk should not produce one message per frame.  The first failing
 * open/frame is returned to the caller (which reports it); the recorder then
 * switches itself off and drops later frames.  Image sequences (drivers with
 * `resumable`) are only suspended by a frame that fails with INS_ERR_IO or
 * INS_ERR_NOMEM (a full disk): the next frames are tried, dropped without a
 * message while they fail, and recording resumes at the first frame written,
 * so a disk that fills up for a while costs the frames of that while and no
 * more (the frame numbers keep counting: the files of the lost frames are
 * missing).  Image-sequence drivers write
 * every frame atomically through the io seam, so frames written before the
 * failure stay intact; the video driver writes a fragmented MP4, whose
 * fragments before the failure stay playable. */
#include "alloc.h"
#include "clock.h"
#include "io.h"
#include "render.h"
#include <stdio.h>

const ins_rec_driver *const ins_recorder_types[] = {&ins_rec_null_ops, &ins_rec_png_ops,
                                                       &ins_rec_exr_ops, &ins_rec_video_ops, NULL};

const ins_rec_driver *ins_recorder_find(const char *type) {
  for (int i = 0; ins_recorder_types[i]; i++)
    if (strcmp(ins_recorder_types[i]->type, type) == 0) return ins_recorder_types[i];
  return NULL;
}

void ins_recorder_init(ins_recorder *r, const ins_rec_driver *ops) {
  memset(r, 0, sizeof *r);
  r->ops = ops;
  r->fps = 30;
  snprintf(r->codec, sizeof r->codec, "libx264");
  snprintf(r->preset, sizeof r->preset, "superfast");
  r->crf = 20;
  r->bitrate = 8000000;
  r->depth = true;
  r->half = true;
  r->compression = -1; /* driver default */
}

ins_status ins_recorder_frame(ins_err *e, ins_recorder *r, const ins_frame *f) {
  if (r->failed || r->closed) return INS_OK;
  double t0 = ins_now();
  ins_status st = INS_OK;
  bool transient = false; /* a frame (not the open, not its size) failed */
  if (!r->opened) {
    r->width = f->width;
    r->height = f->height;
    if (r->ops->missing)
      st = INS_ERR(e, INS_ERR_UNSUPPORTED, "%s recorder: %s", r->ops->type, r->ops->missing);
    else st = r->ops->open ? r->ops->open(e, r) : INS_OK;
    r->opened = true; /* close() runs even after a failed open */
  }
  if (st == INS_OK) {
    if (f->width != r->width || f->height != r->height) {
      st = INS_ERR(e, INS_ERR_ARG, "recorder %s: frame %dx%d differs from the first frame %dx%d",
                   r->path, f->width, f->height, r->width, r->height);
    } else {
      ins_err saved;
      if (r->suspended) saved = *e; /* a frame dropped while suspended leaves no message */
      st = r->ops->frame(e, r, f);
      transient = st == INS_ERR_IO || st == INS_ERR_NOMEM;
      if (r->suspended && transient && r->ops->resumable) *e = saved;
    }
  }
  r->seconds += ins_now() - t0;
  if (st != INS_OK && r->ops->resumable && transient) {
    r->dropped++;
    if (r->suspended) return INS_OK; /* still no room: reported when it started */
    r->suspended = true;
    r->suspensions++;
    size_t n = strlen(e->msg);
    if (n + 96 < sizeof e->msg)
      snprintf(e->msg + n, sizeof e->msg - n,
               " (recorder suspended after %lld frames: frames resume when they can be written)",
               (long long)r->frames);
    return st;
  }
  if (st != INS_OK) {
    r->failed = true;
    size_t n = strlen(e->msg);
    if (n + 64 < sizeof e->msg)
      snprintf(e->msg + n, sizeof e->msg - n, " (recorder switched off after %lld frames)",
               (long long)r->frames);
    return st;
  }
  r->suspended = false; /* written: a suspended recorder resumes */
  r->frames++;
  return INS_OK;
}

ins_status ins_recorder_close(ins_err *e, ins_recorder *r) {
  if (!r->opened || r->closed) return INS_OK;
  r->closed = true;
  return r->ops->close ? r->ops->close(e, r) : INS_OK;
}

/* Parse a pattern: position and length of the single %d / %0Nd, width N. */
static bool pattern_parse(const char *p, size_t *at, size_t *len, int *width) {
  bool found = false;
  for (size_t i = 0; p[i]; i++) {
    if (p[i] != '%') continue;
    if (found) return false;
    size_t j = i + 1;
    int w = 0;
    if (p[j] == '0') {
      j++;
      while (p[j] >= '0' && p[j] <= '9' && w < 100) w = w * 10 + (p[j++] - '0');
      if (w == 0 || w > 20) return false;
    }
    if (p[j] != 'd') return false;
    *at = i;
    *len = j + 1 - i;
    *width = w;
    found = true;
    i = j;
  }
  return found;
}

bool ins_recorder_pattern_ok(const char *pattern) {
  size_t at, len;
  int w;
  return pattern_parse(pattern, &at, &len, &w);
}

ins_status ins_recorder_frame_path(ins_err *e, const char *pattern, int64_t index, char *out,
                                   size_t outlen) {
  size_t at, len;
  int w;
  INS_CHECK(e, pattern_parse(pattern, &at, &len, &w), INS_ERR_ARG,
            "file pattern '%s' needs exactly one %%d or %%0Nd", pattern);
  int n = snprintf(out, outlen, "%.*s%0*lld%s", (int)at, pattern, w, (long long)index,
                   pattern + at + len);
  INS_CHECK(e, n > 0 && (size_t)n < outlen, INS_ERR_ARG, "file name from '%s' too long", pattern);
  return INS_OK;
}

ins_status ins_recorder_mkdir_for(ins_err *e, const char *path) {
  char dir[1024];
  snprintf(dir, sizeof dir, "%s", path);
  char *slash = strrchr(dir, '/');
  if (!slash || slash == dir) return INS_OK;
  *slash = 0;
  return ins_mkdir_p(e, dir);
}

/* The null driver accepts frames and writes nothing: a scene can be timed or
 * tested without output, and it is the smallest example of a driver. */
static ins_status null_frame(ins_err *e, ins_recorder *r, const ins_frame *f) {
  (void)e;
  (void)r;
  (void)f;
  return INS_OK;
}

const ins_rec_driver ins_rec_null_ops = {
    .type = "null", .default_path = "%s", .frame = null_frame};

bool ins_recorder_uses_depth(const ins_recorder *r) {
  if (r->ops == &ins_rec_exr_ops) return r->depth;
  if (r->ops == &ins_rec_user_driver) return r->user && r->user->ops.wants_depth;
  return false;
}

/* ---------------------------------------------------------------- registered recorders */

/* The keys every recorder map has; the others are the options of a
 * registered recorder. */
static bool common_key(const char *k) {
  static const char *const common[] = {"type", "path", "fps", "every", "inbetween", NULL};
  for (int i = 0; common[i]; i++)
    if (strcmp(k, common[i]) == 0) return true;
  return false;
}

typedef struct user_priv {
  void *state;
  const char **options;
} user_priv;

static ins_status user_fail(ins_err *e, const ins_recorder *r, const char *what, const char *msg) {
  return INS_ERR(e, INS_ERR_IO, "scene '%s': recorder %s: %s", r->scene ? r->scene : "?", r->type,
                 msg[0] ? msg : what);
}

static ins_status user_open(ins_err *e, ins_recorder *r) {
  INS_CHECK(e, r->user, INS_ERR_CONFIG, "%s", r->unresolved_msg);
  user_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(e, p, INS_ERR_NOMEM, "recorder %s: out of memory", r->type);
  r->priv = p;
  int n = 0;
  for (int i = 0; r->node && r->node->kind == INS_CFG_MAP && i < r->node->n; i++) n++;
  p->options = ins_calloc((size_t)(2 * n + 1), sizeof *p->options);
  INS_CHECK(e, p->options, INS_ERR_NOMEM, "recorder %s: out of memory", r->type);
  int k = 0;
  for (int i = 0; i < n; i++) {
    const ins_cfg_node *c = r->node->child[i];
    if (c->kind != INS_CFG_SCALAR || common_key(c->key)) continue;
    p->options[k++] = c->key;
    p->options[k++] = c->value ? c->value : "";
  }
  ins_recorder_info info = {.type = r->type, .scene = r->scene ? r->scene : "", .path = r->path,
                            .width = r->width, .height = r->height, .fps = r->fps,
                            .options = p->options};
  if (!r->user->ops.open) return INS_OK;
  char msg[512] = "";
  if (r->user->ops.open(r->user->user, &info, &p->state, msg, sizeof msg) != 0)
    return user_fail(e, r, "open failed", msg);
  return INS_OK;
}

static ins_status user_frame(ins_err *e, ins_recorder *r, const ins_frame *f) {
  user_priv *p = r->priv;
  if (!r->user->ops.frame) return INS_OK;
  char msg[512] = "";
  if (r->user->ops.frame(r->user->user, p->state, f, msg, sizeof msg) != 0)
    return user_fail(e, r, "frame failed", msg);
  return INS_OK;
}

static ins_status user_close(ins_err *e, ins_recorder *r) {
  user_priv *p = r->priv;
  ins_status st = INS_OK;
  if (p && r->user && r->user->ops.close) {
    char msg[512] = "";
    if (r->user->ops.close(r->user->user, p->state, msg, sizeof msg) != 0)
      st = user_fail(e, r, "close failed", msg);
  }
  if (p) ins_free(p->options);
  ins_free(p);
  r->priv = NULL;
  return st;
}

const ins_rec_driver ins_rec_user_driver = {.type = "(registered)",
                                            .default_path = "%s",
                                            .open = user_open,
                                            .frame = user_frame,
                                            .close = user_close};
