/*
 * output/live.c -- output.live: the live stream of the extract states to
 * insitu-view pages (see live.h for the design, docs/viewer.md for the use).
 *
 * Threads.  The step's thread (the solver's, or the output thread with
 * output.overlap) owns the table of latest entries and makes states; it hands
 * them over through `inbox` (a mutex, at most `queue` states: the oldest is
 * dropped) and wakes the server thread only when a viewer is connected.
 * Everything else -- the viewers, their rings, the states' reference counts,
 * the messages and the piece cache -- lives on the server thread (the
 * libwebsockets service thread of viewer/ivhttp.c, asleep in poll()).
 *
 * A message (one binary WebSocket message per state):
 *   u32 little-endian n, n bytes of JSON header, then the pieces' bytes
 *   header: {"seq":S,"step":N,"time":T,"extracts":[{"name":"skin","step":N,
 *            "file_step":F,"time":T,"pieces":[{"rank":0,"bytes":B},...]},...]}
 *   the pieces follow in the order listed, each exactly the .vtp file
 *   <dir>/<name>/<name>_s<F>_r<rank>.vtp; "bytes":-1 marks one that could not
 *   be read (removed meanwhile) or did not fit output.live.max_mb.
 */
#include "live.h"

#include "alloc.h"
#include "context.h"
#include "io.h"
#include "jbuf.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

ins_status ins_live_parse(ins_context ctx, const ins_cfg *cfg, ins_cfg_node *out) {
  ins_err *e = &ctx->err;
  memset(&ctx->live_cfg, 0, sizeof ctx->live_cfg);
  ins_cfg_node *lv = out ? ins_cfg_get(out, "live") : NULL;
  if (!lv) return INS_OK;
  if (lv->kind == INS_CFG_SCALAR) {
    bool on = false;
    INS_TRY(ins_cfg_bool(e, cfg, out, "live", false, &on));
    if (!on) return INS_OK;
  } else if (lv->kind != INS_CFG_MAP) {
    return ins_cfg_error(e, cfg, lv, "expected a map (port, bind, queue, max_viewers, max_mb, "
                                     "assets, edit) or true/false");
  }
  long port = 0, queue = 4, maxv = 8, maxmb = 256;
  const char *bind = "127.0.0.1", *assets = "";
  bool edit = false;
  if (lv->kind == INS_CFG_MAP) {
    INS_TRY(ins_cfg_bool(e, cfg, lv, "edit", false, &edit));
    INS_TRY(ins_cfg_int(e, cfg, lv, "port", 0, 0, 65535, &port));
    INS_TRY(ins_cfg_string(e, cfg, lv, "bind", bind, &bind));
    INS_TRY(ins_cfg_int(e, cfg, lv, "queue", 4, 1, 64, &queue));
    INS_TRY(ins_cfg_int(e, cfg, lv, "max_viewers", 8, 1, 64, &maxv));
    INS_TRY(ins_cfg_int(e, cfg, lv, "max_mb", 256, 1, 65536, &maxmb));
    INS_TRY(ins_cfg_string(e, cfg, lv, "assets", assets, &assets));
    if (strlen(bind) == 0 || strlen(bind) >= sizeof ctx->live_cfg.bind)
      return ins_cfg_error(e, cfg, ins_cfg_get(lv, "bind"), "an address of 1..%d characters",
                           (int)sizeof ctx->live_cfg.bind - 1);
    if (strlen(assets) >= sizeof ctx->live_cfg.assets)
      return ins_cfg_error(e, cfg, ins_cfg_get(lv, "assets"), "the path is too long");
  }
  ctx->live_cfg.on = true;
  ctx->live_cfg.edit = edit;
  ctx->live_cfg.port = (int)port;
  ctx->live_cfg.queue = (int)queue;
  ctx->live_cfg.max_viewers = (int)maxv;
  ctx->live_cfg.max_mb = (int)maxmb;
  snprintf(ctx->live_cfg.bind, sizeof ctx->live_cfg.bind, "%s", bind);
  snprintf(ctx->live_cfg.assets, sizeof ctx->live_cfg.assets, "%s", assets);
  return INS_OK;
}

#ifndef INS_HAVE_LWS

ins_status ins_live_start(ins_context ctx) {
  if (ctx->live_cfg.on)
    ins_warn(ctx, "output.live: this library was built without libwebsockets: no live stream "
                  "(the run goes on)");
  return INS_OK;
}
void ins_live_note(ins_context ctx, const char *name, int64_t step, double time,
                   int64_t file_step) {
  (void)ctx, (void)name, (void)step, (void)time, (void)file_step;
}
void ins_live_publish(ins_context ctx) { (void)ctx; }
void ins_live_stats(ins_context ctx, ins_stats *s) { (void)ctx, (void)s; }
void ins_live_stop(ins_context ctx) { (void)ctx; }
char *ins_live_take_config(ins_context ctx) {
  (void)ctx;
  return NULL;
}
void ins_live_config_result(ins_context ctx, int64_t step, bool ok, const char *msg) {
  (void)ctx, (void)step, (void)ok, (void)msg;
}
void ins_live_set_config(ins_context ctx, const char *text) { (void)ctx, (void)text; }

#else

#include "ivhttp.h"

#include <errno.h>
#include <pthread.h>
#include <stdatomic.h>
#include <sys/stat.h>
#include <unistd.h>

typedef struct lentry {
  char name[INS_NAME_MAX];
  int64_t step, file_step;
  double time;
} lentry;

typedef struct lstate {
  int refs;                /* server thread (after the hand-over) */
  int64_t seq, step;
  double time;
  int n;
  lentry *e;
  unsigned char *msg;      /* built when a viewer first needs it */
  size_t len;
  bool built;
} lstate;

/* The pieces of one extract last read (server thread): reused while the
 * extract's entry names the same files. */
typedef struct lcache {
  char name[INS_NAME_MAX];
  int64_t file_step;
  int nranks;
  unsigned char **buf;
  int64_t *len;            /* -1: not read */
} lcache;

typedef struct viewer {
  struct ins_live *L;
  ivh_ws *ws;
  lstate **ring;           /* L->queue slots */
  int head, count;
  lstate *cur;             /* being sent */
  size_t off;
  bool cur_reply;          /* cur is a config reply, not a state */
  lstate *reply;           /* output.live.edit: the latest reply not sent yet */
  char *rx;                /* output.live.edit: the message being received */
  size_t rxn, rxcap;
  struct viewer *next;
} viewer;

struct ins_live {
  ivh_server *srv;
  int queue, nranks;
  int64_t max_bytes;
  char dir[512];
  /* the step's thread */
  lentry *tab;
  int ntab, captab;
  bool dirty;
  int64_t seq;
  /* hand-over */
  pthread_mutex_t mu;
  lstate **inbox;
  int nin;
  /* output.live.edit (under mu): a config sent by a page and not yet taken,
   * the config in force (GET /api/config), the reply to the last one taken */
  bool edit;
  char *pending;
  char *cfg_text;
  lstate *reply;
  /* figures (any thread) */
  atomic_llong sent, dropped, viewers_total;
  /* the server thread */
  lstate *latest;
  viewer *viewers;
  lcache **cache;          /* each allocated on its own: pointers to them stay valid */
  int ncache;
};

static void unref(lstate *s) {
  if (!s || --s->refs > 0) return;
  ins_free(s->msg);
  ins_free(s->e);
  ins_free(s);
}

/* ----------------------------------------------------------- the message */

static int64_t read_file(const char *path, unsigned char **out, int64_t limit) {
  *out = NULL;
  FILE *f = fopen(path, "rb");
  if (!f) return -1;
  struct stat st;
  if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode) || st.st_size > limit) {
    fclose(f);
    return -1;
  }
  unsigned char *b = ins_malloc(st.st_size > 0 ? (size_t)st.st_size : 1);
  if (!b) {
    fclose(f);
    return -1;
  }
  size_t got = fread(b, 1, (size_t)st.st_size, f);
  fclose(f);
  if ((off_t)got != st.st_size) {
    ins_free(b);
    return -1;
  }
  *out = b;
  return (int64_t)got;
}

static void cache_clear(lcache *c) {
  for (int r = 0; c->buf && r < c->nranks; r++) ins_free(c->buf[r]);
  ins_free(c->buf);
  ins_free(c->len);
  c->buf = NULL;
  c->len = NULL;
}

/* The cache of entry e's extract, (re)read when it names other files. */
static lcache *cached(struct ins_live *L, const lentry *e, int64_t *budget) {
  lcache *c = NULL;
  for (int i = 0; i < L->ncache; i++)
    if (strcmp(L->cache[i]->name, e->name) == 0) c = L->cache[i];
  if (!c) {
    lcache **nc = ins_realloc(L->cache, (size_t)(L->ncache + 1) * sizeof *nc);
    if (!nc) return NULL;
    L->cache = nc;
    c = ins_calloc(1, sizeof *c);
    if (!c) return NULL;
    L->cache[L->ncache++] = c;
    snprintf(c->name, sizeof c->name, "%s", e->name);
    c->file_step = -1;
  }
  if (c->buf && c->file_step == e->file_step) {
    for (int r = 0; r < c->nranks; r++) *budget -= c->len[r] > 0 ? c->len[r] : 0;
    return c;
  }
  cache_clear(c);
  c->nranks = L->nranks;
  c->file_step = e->file_step;
  c->buf = ins_calloc((size_t)c->nranks, sizeof *c->buf);
  c->len = ins_calloc((size_t)c->nranks, sizeof *c->len);
  if (!c->buf || !c->len) {
    cache_clear(c);
    return NULL;
  }
  for (int r = 0; r < c->nranks; r++) {
    char path[1400];
    snprintf(path, sizeof path, "%s/%s/%s_s%08lld_r%04d.vtp", L->dir, e->name, e->name,
             (long long)e->file_step, r);
    c->len[r] = read_file(path, &c->buf[r], *budget);
    if (c->len[r] > 0) *budget -= c->len[r];
  }
  return c;
}

/* s->msg: the header and the pieces (server thread).  false: no memory. */
static bool build(struct ins_live *L, lstate *s) {
  if (s->built) return s->msg != NULL;
  s->built = true;
  int64_t budget = L->max_bytes;
  lcache **cs = ins_calloc((size_t)(s->n > 0 ? s->n : 1), sizeof *cs);
  if (!cs) return false;
  ins_jbuf h = {0};
  ins_jbuf_printf(&h, "{\"seq\":%lld,\"step\":%lld,\"time\":", (long long)s->seq,
                  (long long)s->step);
  ins_jbuf_num(&h, s->time);
  ins_jbuf_puts(&h, ",\"extracts\":[");
  size_t body = 0;
  for (int i = 0; i < s->n; i++) {
    const lentry *e = &s->e[i];
    cs[i] = cached(L, e, &budget);
    ins_jbuf_puts(&h, i ? ",{\"name\":" : "{\"name\":");
    ins_jbuf_str(&h, e->name);
    ins_jbuf_printf(&h, ",\"step\":%lld,\"file_step\":%lld,\"time\":", (long long)e->step,
                    (long long)e->file_step);
    ins_jbuf_num(&h, e->time);
    ins_jbuf_puts(&h, ",\"pieces\":[");
    for (int r = 0; r < L->nranks; r++) {
      int64_t b = cs[i] ? cs[i]->len[r] : -1;
      ins_jbuf_printf(&h, "%s{\"rank\":%d,\"bytes\":%lld}", r ? "," : "", r, (long long)b);
      if (b > 0) body += (size_t)b;
    }
    ins_jbuf_puts(&h, "]}");
  }
  ins_jbuf_puts(&h, "]}");
  size_t hl = h.n;
  s->len = 4 + hl + body;
  s->msg = h.oom ? NULL : ins_malloc(s->len);
  if (s->msg) {
    uint32_t n = (uint32_t)hl;
    unsigned char *p = s->msg;
    p[0] = (unsigned char)(n & 255), p[1] = (unsigned char)((n >> 8) & 255);
    p[2] = (unsigned char)((n >> 16) & 255), p[3] = (unsigned char)(n >> 24);
    memcpy(p + 4, h.p, hl);
    size_t o = 4 + hl;
    for (int i = 0; i < s->n; i++)
      for (int r = 0; cs[i] && r < L->nranks; r++)
        if (cs[i]->len[r] > 0) {
          memcpy(p + o, cs[i]->buf[r], (size_t)cs[i]->len[r]);
          o += (size_t)cs[i]->len[r];
        }
  }
  ins_jbuf_free(&h);
  ins_free(cs);
  return s->msg != NULL;
}

/* ----------------------------------------------------------- the server thread */

static void push(struct ins_live *L, viewer *v, lstate *s) {
  if (v->count == L->queue) { /* slow viewer: the oldest goes */
    unref(v->ring[v->head]);
    v->head = (v->head + 1) % L->queue;
    v->count--;
    atomic_fetch_add(&L->dropped, 1);
  }
  s->refs++;
  v->ring[(v->head + v->count) % L->queue] = s;
  v->count++;
}

/* The states handed over since the last time: the latest kept, each queued for every viewer. */
static void take_inbox(struct ins_live *L) {
  lstate *got[64];
  pthread_mutex_lock(&L->mu);
  int n = L->nin;
  memcpy(got, L->inbox, (size_t)n * sizeof *got);
  L->nin = 0;
  lstate *reply = L->reply;
  L->reply = NULL;
  pthread_mutex_unlock(&L->mu);
  if (reply) { /* to every viewer (the page that sent it shows it) */
    reply->refs = 0;
    for (viewer *v = L->viewers; v; v = v->next) {
      unref(v->reply);
      reply->refs++;
      v->reply = reply;
      ivh_ws_want_write(v->ws);
    }
    if (!reply->refs) {
      reply->refs = 1;
      unref(reply);
    }
  }
  for (int i = 0; i < n; i++) {
    lstate *s = got[i];
    s->refs = 1; /* the `latest` reference */
    unref(L->latest);
    L->latest = s;
    for (viewer *v = L->viewers; v; v = v->next) push(L, v, s);
  }
  if (n)
    for (viewer *v = L->viewers; v; v = v->next) ivh_ws_want_write(v->ws);
}

static void on_wake(void *user) { take_inbox(user); }

static void *ws_open(void *user, ivh_ws *ws) {
  struct ins_live *L = user;
  viewer *v = ins_calloc(1, sizeof *v);
  if (!v) return NULL;
  v->ring = ins_calloc((size_t)L->queue, sizeof *v->ring);
  if (!v->ring) {
    ins_free(v);
    return NULL;
  }
  v->L = L;
  v->ws = ws;
  take_inbox(L); /* the newest state first, then each new one */
  if (L->latest) push(L, v, L->latest);
  v->next = L->viewers;
  L->viewers = v;
  atomic_fetch_add(&L->viewers_total, 1);
  if (v->count) ivh_ws_want_write(ws);
  return v;
}

static int ws_writable(void *user, void *conn, ivh_ws *ws) {
  struct ins_live *L = user;
  viewer *v = conn;
  if (!v->cur && v->reply) { /* a config reply goes before the next state */
    v->cur = v->reply;
    v->reply = NULL;
    v->cur_reply = true;
    v->off = 0;
  }
  while (!v->cur) {
    v->cur_reply = false;
    if (!v->count) return 0;
    v->cur = v->ring[v->head];
    v->head = (v->head + 1) % L->queue;
    v->count--;
    v->off = 0;
    if (!build(L, v->cur)) { /* no memory for it: this viewer misses it */
      unref(v->cur);
      v->cur = NULL;
      atomic_fetch_add(&L->dropped, 1);
    }
  }
  size_t n = v->cur->len - v->off;
  if (n > IVH_WS_FRAGMENT) n = IVH_WS_FRAGMENT;
  int first = v->off == 0, last = v->off + n == v->cur->len;
  if (ivh_ws_send(ws, v->cur->msg + v->off, n, first, last) != 0) return 1;
  v->off += n;
  if (last) {
    unref(v->cur);
    v->cur = NULL;
    if (!v->cur_reply) atomic_fetch_add(&L->sent, 1);
    v->cur_reply = false;
  }
  if (v->cur || v->count || v->reply) ivh_ws_want_write(ws);
  return 0;
}

/* A page sends nothing but, with output.live.edit, a config: one text message
 * "config\n" + the YAML text (at most LIVE_EDIT_MAX bytes).  Anything else
 * drops the client.  The text waits in `pending` (a newer one replaces it)
 * until the next step takes it (ins_live_take_config). */
#define LIVE_EDIT_MAX (256 << 10)
static int ws_receive(void *user, void *conn, const void *data, size_t len, int first, int last) {
  struct ins_live *L = user;
  viewer *v = conn;
  if (!L->edit) return 1;
  if (first) v->rxn = 0;
  if (v->rxn + len + 1 > v->rxcap) {
    size_t cap = v->rxn + len + 1 > 4096 ? v->rxn + len + 1 : 4096;
    char *n = ins_realloc(v->rx, cap);
    if (!n) return 1;
    v->rx = n;
    v->rxcap = cap;
  }
  memcpy(v->rx + v->rxn, data, len);
  v->rxn += len;
  if (v->rxn < 7 && !last) return 0;
  if (v->rxn < 7 || memcmp(v->rx, "config\n", 7) != 0) return 1;
  if (!last) return 0;
  v->rx[v->rxn] = 0;
  if (strlen(v->rx) != v->rxn) return 1; /* a NUL inside: not a config */
  char *text = ins_strdup(v->rx + 7);
  if (!text) return 1;
  pthread_mutex_lock(&L->mu);
  ins_free(L->pending);
  L->pending = text;
  pthread_mutex_unlock(&L->mu);
  ins_free(v->rx); /* a config is rare: no buffer kept */
  v->rx = NULL;
  v->rxn = v->rxcap = 0;
  return 0;
}

static void ws_close(void *user, void *conn) {
  struct ins_live *L = user;
  viewer *v = conn;
  for (viewer **p = &L->viewers; *p; p = &(*p)->next)
    if (*p == v) {
      *p = v->next;
      break;
    }
  unref(v->cur);
  unref(v->reply);
  ins_free(v->rx);
  while (v->count) {
    unref(v->ring[v->head]);
    v->head = (v->head + 1) % L->queue;
    v->count--;
  }
  ins_free(v->ring);
  ins_free(v);
}

/* An /api reply: a malloc'ed copy of text (ivhttp frees it with free()). */
static int api_text(const char *text, const char *type, char **body, size_t *len,
                    const char **mime) {
  size_t n = strlen(text);
  *body = malloc(n + 1);
  if (!*body) return 500;
  memcpy(*body, text, n + 1);
  *len = n;
  *mime = type;
  return 200;
}

static int api(void *user, const char *name, const char *query, char **body, size_t *len,
               const char **mime) {
  struct ins_live *L = user;
  (void)query;
  if (L->edit && strcmp(name, "config") == 0) { /* the config in force, for the page's editor */
    pthread_mutex_lock(&L->mu);
    int st = api_text(L->cfg_text ? L->cfg_text : "", "text/plain; charset=utf-8", body, len, mime);
    pthread_mutex_unlock(&L->mu);
    return st;
  }
  if (strcmp(name, "index") != 0) return 404;
  /* the page asks for the database listing first: here it learns that it is live */
  return api_text(L->edit ? "{\"live\":true,\"ws\":\"/live\",\"edit\":true,\"extracts\":[],\"scenes\":[]}"
                          : "{\"live\":true,\"ws\":\"/live\",\"extracts\":[],\"scenes\":[]}",
                  "application/json", body, len, mime);
}

/* ----------------------------------------------------------- the step's thread */

static bool has_page(const char *d) {
  char p[1200];
  struct stat st;
  snprintf(p, sizeof p, "%s/index.html", d);
  return d[0] && stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

static void free_live(struct ins_live *L) {
  if (!L) return;
  pthread_mutex_destroy(&L->mu);
  for (int i = 0; i < L->nin; i++) {
    L->inbox[i]->refs = 1;
    unref(L->inbox[i]);
  }
  unref(L->latest);
  unref(L->reply);
  ins_free(L->pending);
  ins_free(L->cfg_text);
  for (int i = 0; i < L->ncache; i++) {
    cache_clear(L->cache[i]);
    ins_free(L->cache[i]);
  }
  while (L->viewers) ws_close(L, L->viewers); /* any the server did not close */
  ins_free(L->cache);
  ins_free(L->inbox);
  ins_free(L->tab);
  ins_free(L);
}

/* <dir>/live.token: the address with the token, mode 0600, written atomically. */
static ins_status write_token_file(ins_context ctx, const char *url) {
  ins_err *e = &ctx->err;
  char path[700];
  snprintf(path, sizeof path, "%s/live.token", ctx->out_dir);
  ins_file *f = NULL;
  INS_TRY(ins_mkdir_p(e, ctx->out_dir));
  INS_TRY(ins_file_open(e, path, &f));
  ins_status st = ins_file_set_mode(e, f, 0600);
  if (st == INS_OK) st = ins_file_printf(e, f, "%s\n", url);
  if (st != INS_OK) {
    ins_file_abort(&f);
    return st;
  }
  return ins_file_commit(e, &f, NULL);
}

ins_status ins_live_start(ins_context ctx) {
  if (!ctx->live_cfg.on || ctx->rank != 0 || ctx->live) return INS_OK;
  struct ins_live *L = ins_calloc(1, sizeof *L);
  if (!L || pthread_mutex_init(&L->mu, NULL) != 0) {
    ins_free(L);
    ins_warn(ctx, "output.live: out of memory: no live stream (the run goes on)");
    return INS_OK;
  }
  L->queue = ctx->live_cfg.queue;
  L->nranks = ctx->size;
  L->edit = ctx->live_cfg.edit;
  if (L->edit) { /* the config in force: the file's text, or the text given */
    if (ctx->config_path) {
      unsigned char *t = NULL;
      int64_t n = read_file(ctx->config_path, &t, LIVE_EDIT_MAX);
      if (n >= 0) {
        char *z = ins_realloc(t, (size_t)n + 1);
        if (z) {
          z[n] = 0;
          L->cfg_text = z;
        } else {
          ins_free(t);
        }
      }
    } else if (ctx->live_cfg.text) {
      L->cfg_text = ins_strdup(ctx->live_cfg.text);
    }
  }
  L->max_bytes = (int64_t)ctx->live_cfg.max_mb << 20;
  snprintf(L->dir, sizeof L->dir, "%s", ctx->out_dir);
  L->inbox = ins_calloc((size_t)L->queue, sizeof *L->inbox);
  char token[IVH_TOKEN_MAX + 1];
  if (!L->inbox || ivh_random_token(token, sizeof token, 16) != 0) {
    ins_warn(ctx, "output.live: %s: no live stream (the run goes on)",
             L->inbox ? "no random source for the token" : "out of memory");
    free_live(L);
    return INS_OK;
  }
  /* the page: output.live.assets, $INSITU_VIEW_ASSETS, the installed one */
  char assets[600] = "";
  const char *env = getenv("INSITU_VIEW_ASSETS");
  if (ctx->live_cfg.assets[0])
    snprintf(assets, sizeof assets, "%s", ctx->live_cfg.assets);
  else if (env && *env)
    snprintf(assets, sizeof assets, "%s", env);
  else
    snprintf(assets, sizeof assets, "%s", INS_VIEWER_DATADIR);
  bool page = has_page(assets);
  if (ins_mkdir_p(&ctx->err, ctx->out_dir) != INS_OK) {
    ins_warn(ctx, "output.live: %s: no live stream (the run goes on)", ctx->err.msg);
    ctx->err.status = INS_OK, ctx->err.msg[0] = 0;
    free_live(L);
    return INS_OK;
  }
  ivh_config cfg = {.bind = ctx->live_cfg.bind,
                    .port = ctx->live_cfg.port,
                    .token = token,
                    .data_dir = ctx->out_dir,
                    .assets_dir = page ? assets : NULL,
                    .max_connections = 8,
                    .api = api,
                    .api_user = L,
                    .on_wake = on_wake,
                    .wake_user = L,
                    .nice = 10, /* the solver's threads first */
                    .ws_path = "/live",
                    .ws_max_clients = ctx->live_cfg.max_viewers,
                    .ws_max_message = ctx->live_cfg.edit ? LIVE_EDIT_MAX : 256,
                    .ws_user = L,
                    .ws_open = ws_open,
                    .ws_writable = ws_writable,
                    .ws_receive = ws_receive,
                    .ws_close = ws_close};
  char err[512];
  if (ivh_start(&cfg, &L->srv, err, sizeof err) != 0) {
    ins_warn(ctx, "output.live: %s: no live stream (the run goes on)", err);
    free_live(L);
    return INS_OK;
  }
  ctx->live = L;
  if (!ivh_is_loopback(ctx->live_cfg.bind))
    ins_warn(ctx,
             "output.live: listening on %s, not on the loopback address: other machines can "
             "connect, and only the token keeps them out (there is no TLS: anyone on the network "
             "path can read it).  Prefer the default and an SSH tunnel (docs/viewer.md)",
             ctx->live_cfg.bind);
  const char *host = strcmp(ctx->live_cfg.bind, "0.0.0.0") == 0 ? "127.0.0.1" : ctx->live_cfg.bind;
  int v6 = strchr(host, ':') != NULL && host[0] != '[';
  char url[256];
  snprintf(url, sizeof url, "http://%s%s%s:%d/?token=%s", v6 ? "[" : "", host, v6 ? "]" : "",
           ivh_port(L->srv), token);
  if (write_token_file(ctx, url) != INS_OK) {
    ins_warn(ctx, "output.live: the token file: %s", ctx->err.msg);
    ctx->err.status = INS_OK, ctx->err.msg[0] = 0;
  }
  if (ctx->verbose >= 1) {
    fprintf(stderr, "insitu: live view: open %s (also in %s/live.token)%s\n", url, ctx->out_dir,
            page ? "" : "; the page was not found (set output.live.assets or "
                        "INSITU_VIEW_ASSETS to insitu-view's page directory)");
    fflush(stderr);
  }
  return INS_OK;
}

void ins_live_note(ins_context ctx, const char *name, int64_t step, double time,
                   int64_t file_step) {
  struct ins_live *L = ctx->live;
  if (!L) return;
  lentry *t = NULL;
  for (int i = 0; i < L->ntab; i++)
    if (strcmp(L->tab[i].name, name) == 0) t = &L->tab[i];
  if (!t) {
    if (L->ntab == L->captab) {
      int cap = L->captab ? 2 * L->captab : 8;
      lentry *nt = ins_realloc(L->tab, (size_t)cap * sizeof *nt);
      if (!nt) return; /* no memory: this extract is not streamed this step */
      L->tab = nt;
      L->captab = cap;
    }
    t = &L->tab[L->ntab++];
    snprintf(t->name, sizeof t->name, "%s", name);
  } else if (step < t->step) {
    return; /* an older entry confirmed late: the newer one stays */
  }
  t->step = step;
  t->time = time;
  t->file_step = file_step;
  L->dirty = true;
}

void ins_live_publish(ins_context ctx) {
  struct ins_live *L = ctx->live;
  if (!L || !L->dirty) return;
  L->dirty = false;
  /* entries of extracts no longer configured (a reload removed them) are left out */
  int keep = 0;
  for (int i = 0; i < L->ntab; i++) {
    bool found = false;
    for (int k = 0; k < ctx->n_extracts && !found; k++)
      found = strcmp(ctx->extracts[k].name, L->tab[i].name) == 0;
    if (found) L->tab[keep++] = L->tab[i];
  }
  L->ntab = keep;
  lstate *s = ins_calloc(1, sizeof *s);
  if (s) s->e = ins_malloc((size_t)(keep > 0 ? keep : 1) * sizeof *s->e);
  if (!s || !s->e) {
    ins_free(s);
    return;
  }
  memcpy(s->e, L->tab, (size_t)keep * sizeof *s->e);
  s->n = keep;
  s->seq = ++L->seq;
  s->step = -1;
  for (int i = 0; i < keep; i++)
    if (s->e[i].step > s->step) s->step = s->e[i].step, s->time = s->e[i].time;
  lstate *old = NULL;
  pthread_mutex_lock(&L->mu);
  if (L->nin == L->queue) { /* the server thread has not taken them: the oldest goes */
    old = L->inbox[0];
    memmove(L->inbox, L->inbox + 1, (size_t)(L->nin - 1) * sizeof *L->inbox);
    L->nin--;
  }
  L->inbox[L->nin++] = s;
  pthread_mutex_unlock(&L->mu);
  int viewers = ivh_ws_count(L->srv);
  if (old) {
    atomic_fetch_add(&L->dropped, viewers);
    old->refs = 1;
    unref(old);
  }
  if (viewers > 0) ivh_wake(L->srv); /* nobody watching: nobody woken */
}

void ins_live_stats(ins_context ctx, ins_stats *s) {
  struct ins_live *L = ctx->live;
  if (!L) return;
  s->live_states_sent = atomic_load(&L->sent);
  s->live_states_dropped = atomic_load(&L->dropped);
  s->live_viewers = atomic_load(&L->viewers_total);
  s->live_port = ivh_port(L->srv);
}

void ins_live_stop(ins_context ctx) {
  struct ins_live *L = ctx->live;
  if (!L) return;
  ivh_stop(L->srv); /* joins the thread; the viewers are closed (ws_close) */
  ctx->live = NULL;
  free_live(L);
}

/* ----------------------------------------------------------- output.live.edit */

char *ins_live_take_config(ins_context ctx) {
  struct ins_live *L = ctx->live;
  if (!L || !L->edit) return NULL;
  pthread_mutex_lock(&L->mu);
  char *t = L->pending;
  L->pending = NULL;
  pthread_mutex_unlock(&L->mu);
  return t; /* the caller frees it (ins_free) */
}

void ins_live_set_config(ins_context ctx, const char *text) {
  struct ins_live *L = ctx->live;
  if (!L || !L->edit || !text) return;
  char *t = ins_strdup(text);
  if (!t) return;
  pthread_mutex_lock(&L->mu);
  ins_free(L->cfg_text);
  L->cfg_text = t;
  pthread_mutex_unlock(&L->mu);
}

void ins_live_config_result(ins_context ctx, int64_t step, bool ok, const char *msg) {
  struct ins_live *L = ctx->live;
  if (!L || !L->edit) return;
  ins_jbuf j = {0};
  ins_jbuf_printf(&j, "{\"config\":{\"ok\":%s,\"step\":%lld,\"message\":", ok ? "true" : "false",
                  (long long)step);
  ins_jbuf_str(&j, msg ? msg : "");
  ins_jbuf_puts(&j, "}}");
  lstate *r = ins_calloc(1, sizeof *r);
  if (r && !j.oom) r->msg = ins_malloc(4 + j.n);
  if (!r || !r->msg) {
    ins_free(r);
    ins_jbuf_free(&j);
    return;
  }
  uint32_t n = (uint32_t)j.n;
  unsigned char le[4] = {(unsigned char)n, (unsigned char)(n >> 8), (unsigned char)(n >> 16),
                         (unsigned char)(n >> 24)};
  memcpy(r->msg, le, 4);
  memcpy(r->msg + 4, j.p, j.n);
  r->len = 4 + j.n;
  r->built = true;
  r->refs = 1;
  ins_jbuf_free(&j);
  pthread_mutex_lock(&L->mu);
  lstate *old = L->reply;
  L->reply = r;
  pthread_mutex_unlock(&L->mu);
  if (old) { /* not taken yet: the newer reply replaces it */
    old->refs = 1;
    unref(old);
  }
  ivh_wake(L->srv);
}

#endif
