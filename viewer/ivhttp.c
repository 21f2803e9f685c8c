/* ivhttp.c: the libwebsockets side of insitu-view's server (see ivhttp.h).
 * One lws context, one vhost, one service thread sleeping in lws_service()
 * (poll); requests are decided by ivh_route() and served by libwebsockets
 * (files through lws_serve_http_file, API bodies in chunks when writable).
 * The WebSocket of the live stream (cfg.ws_path) is the same protocol's
 * connections after an upgrade: the token and the path are checked before it
 * (LWS_CALLBACK_HTTP_CONFIRM_UPGRADE), the rest is the owner's callbacks. */
#include "ivhttp.h"

#include <libwebsockets.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#define CHUNK 16384

struct ivh_server {
  ivh_router router;
  ivh_config cfg;
  struct lws_context *ctx;
  struct lws_protocols protocols[2];
  pthread_t thread;
  atomic_int stop;
  atomic_int ws_count;
  int port;
  char bind[64];
};

typedef struct pss {
  char *body;
  size_t len, off;
  int is_ws;     /* an established WebSocket connection */
  void *ws_conn; /* the owner's state of it (cfg.ws_open) */
  size_t ws_rx;  /* bytes of the client's message so far */
} pss;

static const char csp[] = "default-src 'self'; img-src 'self' data: blob:; "
                          "style-src 'self' 'unsafe-inline'; connect-src 'self'; "
                          "frame-ancestors 'none'; base-uri 'none'; form-action 'none'";

static int add_hdr(struct lws *wsi, const char *name, const char *val, unsigned char **p,
                   unsigned char *end) {
  return lws_add_http_header_by_name(wsi, (const unsigned char *)name, (const unsigned char *)val,
                                     (int)strlen(val), p, end);
}

static int reply_status_text(struct lws *wsi, int status, int complete) {
  const char *text = status == 401   ? "401 token required"
                     : status == 403 ? "403 forbidden"
                     : status == 404 ? "404 not found"
                     : status == 405 ? "405 only GET"
                     : status == 414 ? "414 too long"
                     : status == 503 ? "503 too many connections"
                                     : "400 bad request";
  unsigned char buf[LWS_PRE + 512], *start = buf + LWS_PRE, *p = start, *end = buf + sizeof buf;
  size_t n = strlen(text);
  if (lws_add_http_common_headers(wsi, (unsigned)status, "text/plain", n, &p, end) ||
      add_hdr(wsi, "cache-control:", "no-store", &p, end) ||
      add_hdr(wsi, "x-content-type-options:", "nosniff", &p, end) ||
      lws_finalize_write_http_header(wsi, start, &p, end))
    return -1;
  unsigned char body[LWS_PRE + 64];
  memcpy(body + LWS_PRE, text, n);
  if (lws_write(wsi, body + LWS_PRE, n, LWS_WRITE_HTTP_FINAL) != (int)n) return -1;
  if (!complete) return 0;
  return lws_http_transaction_completed(wsi) ? -1 : 0;
}

static int reply_status(struct lws *wsi, int status) { return reply_status_text(wsi, status, 1); }

static int header(struct lws *wsi, enum lws_token_indexes tok, char *buf, int cap) {
  int n = lws_hdr_total_length(wsi, tok);
  if (n <= 0) return 0;
  if (n >= cap || lws_hdr_copy(wsi, buf, cap, tok) < 0) return -1;
  return 1;
}

/* The query, re-joined from libwebsockets' fragments: its length, -1 when too long. */
static int get_query(struct lws *wsi, char *query, size_t cap) {
  size_t ql = 0;
  query[0] = 0;
  for (int i = 0; i < 64; i++) {
    char frag[1024];
    int n = lws_hdr_copy_fragment(wsi, frag, sizeof frag, WSI_TOKEN_HTTP_URI_ARGS, i);
    if (n < 0) break;
    if (ql + (size_t)n + 2 >= cap) return -1;
    if (ql) query[ql++] = '&';
    memcpy(query + ql, frag, (size_t)n);
    ql += (size_t)n;
    query[ql] = 0;
  }
  return (int)ql;
}

/* Before a WebSocket upgrade: the token (401), the path (404), the number of
 * WebSocket clients (503).  0 lets it proceed, >0: refused with a reply. */
static int on_upgrade(ivh_server *s, struct lws *wsi) {
  char path[1100], query[2048], cookie[1024], auth[256];
  int n = lws_hdr_copy(wsi, path, sizeof path, WSI_TOKEN_GET_URI);
  int ql = get_query(wsi, query, sizeof query);
  int hc = header(wsi, WSI_TOKEN_HTTP_COOKIE, cookie, sizeof cookie);
  int ha = header(wsi, WSI_TOKEN_HTTP_AUTHORIZATION, auth, sizeof auth);
  int status = 0;
  if (n < 0 || ql < 0 || hc < 0 || ha < 0) status = 400;
  else if (!ivh_authorized(&s->router, ql ? query : NULL, hc ? cookie : NULL, ha ? auth : NULL,
                           NULL))
    status = 401;
  else if (!s->cfg.ws_path || strcmp(path, s->cfg.ws_path) != 0) status = 404;
  else if (atomic_load(&s->ws_count) >= (s->cfg.ws_max_clients > 0 ? s->cfg.ws_max_clients : 8))
    status = 503;
  if (!status) return 0;
  return reply_status_text(wsi, status, 0) ? -1 : 1;
}

static int on_http(ivh_server *s, struct lws *wsi, pss *ps, const char *in, size_t inlen) {
  const char *method = lws_hdr_total_length(wsi, WSI_TOKEN_GET_URI) > 0 ? "GET" : "OTHER";
  char path[1100];
  if (inlen >= sizeof path) return reply_status(wsi, 414);
  memcpy(path, in, inlen);
  path[inlen] = 0;
  char query[2048];
  int ql = get_query(wsi, query, sizeof query);
  if (ql < 0) return reply_status(wsi, 414);
  char cookie[1024], auth[256];
  int hc = header(wsi, WSI_TOKEN_HTTP_COOKIE, cookie, sizeof cookie);
  int ha = header(wsi, WSI_TOKEN_HTTP_AUTHORIZATION, auth, sizeof auth);
  if (hc < 0 || ha < 0) return reply_status(wsi, 400);
  ivh_route_result *r = malloc(sizeof *r);
  if (!r) return -1;
  ivh_route(&s->router, method, path, ql ? query : NULL, hc ? cookie : NULL, ha ? auth : NULL, r);
  int rc;
  if (r->kind == IVH_ROUTE_FILE) {
    unsigned char hdr[1024], *p = hdr, *end = hdr + sizeof hdr;
    char ck[256];
    int bad = 0;
    if (r->set_cookie) {
      snprintf(ck, sizeof ck, "%s=%s; Path=/; HttpOnly; SameSite=Strict", s->router.cookie_name,
               s->router.token);
      bad |= add_hdr(wsi, "set-cookie:", ck, &p, end);
    }
    if (r->is_page) bad |= add_hdr(wsi, "content-security-policy:", csp, &p, end);
    bad |= add_hdr(wsi, "cache-control:", "no-cache", &p, end);
    bad |= add_hdr(wsi, "x-content-type-options:", "nosniff", &p, end);
    bad |= add_hdr(wsi, "referrer-policy:", "no-referrer", &p, end);
    if (bad) {
      free(r);
      return -1;
    }
    int n = lws_serve_http_file(wsi, r->path, r->mime, (const char *)hdr, (int)(p - hdr));
    rc = (n < 0 || (n > 0 && lws_http_transaction_completed(wsi))) ? -1 : 0;
  } else if (r->kind == IVH_ROUTE_API) {
    char *body = NULL;
    size_t len = 0;
    const char *mime = "application/json";
    int status = s->cfg.api ? s->cfg.api(s->cfg.api_user, r->path, r->query, &body, &len, &mime)
                            : 404;
    if (status != 200 || !body) {
      free(body);
      rc = reply_status(wsi, status == 200 ? 500 : status);
    } else {
      unsigned char buf[LWS_PRE + 512], *start = buf + LWS_PRE, *p = start,
                                        *end = buf + sizeof buf;
      if (lws_add_http_common_headers(wsi, 200, mime, len, &p, end) ||
          add_hdr(wsi, "cache-control:", "no-store", &p, end) ||
          add_hdr(wsi, "x-content-type-options:", "nosniff", &p, end) ||
          lws_finalize_write_http_header(wsi, start, &p, end)) {
        free(body);
        rc = -1;
      } else {
        ps->body = body;
        ps->len = len;
        ps->off = 0;
        lws_callback_on_writable(wsi);
        rc = 0;
      }
    }
  } else {
    rc = reply_status(wsi, r->status);
  }
  free(r);
  return rc;
}

static int on_writeable(struct lws *wsi, pss *ps) {
  if (!ps->body) return 0;
  static _Thread_local unsigned char buf[LWS_PRE + CHUNK];
  size_t n = ps->len - ps->off;
  if (n > CHUNK) n = CHUNK;
  memcpy(buf + LWS_PRE, ps->body + ps->off, n);
  int last = ps->off + n == ps->len;
  if (lws_write(wsi, buf + LWS_PRE, n, last ? LWS_WRITE_HTTP_FINAL : LWS_WRITE_HTTP) != (int)n)
    return -1;
  ps->off += n;
  if (last) {
    free(ps->body);
    ps->body = NULL;
    return lws_http_transaction_completed(wsi) ? -1 : 0;
  }
  lws_callback_on_writable(wsi);
  return 0;
}

static int callback(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                    size_t len) {
  struct lws_context *ctx = lws_get_context(wsi);
  ivh_server *s = ctx ? lws_context_user(ctx) : NULL;
  pss *ps = user;
  switch (reason) {
  case LWS_CALLBACK_HTTP: return on_http(s, wsi, ps, in, len);
  case LWS_CALLBACK_HTTP_BODY: return -1; /* only GET: nobody has a body */
  case LWS_CALLBACK_HTTP_WRITEABLE: return on_writeable(wsi, ps);
  case LWS_CALLBACK_HTTP_FILE_COMPLETION:
    return lws_http_transaction_completed(wsi) ? -1 : 0;
  case LWS_CALLBACK_CLOSED_HTTP:
  case LWS_CALLBACK_HTTP_DROP_PROTOCOL:
    if (ps) {
      free(ps->body);
      ps->body = NULL;
    }
    break;
  case LWS_CALLBACK_HTTP_CONFIRM_UPGRADE: return on_upgrade(s, wsi);
  case LWS_CALLBACK_ESTABLISHED:
    memset(ps, 0, sizeof *ps);
    ps->ws_conn = s->cfg.ws_open ? s->cfg.ws_open(s->cfg.ws_user, (ivh_ws *)wsi) : NULL;
    if (!ps->ws_conn) return -1;
    ps->is_ws = 1;
    atomic_fetch_add(&s->ws_count, 1);
    return 0;
  case LWS_CALLBACK_SERVER_WRITEABLE:
    if (!ps || !ps->is_ws) return -1;
    return s->cfg.ws_writable && s->cfg.ws_writable(s->cfg.ws_user, ps->ws_conn, (ivh_ws *)wsi)
               ? -1
               : 0;
  case LWS_CALLBACK_RECEIVE: {
    if (!ps || !ps->is_ws) return -1;
    size_t max = (size_t)(s->cfg.ws_max_message > 0 ? s->cfg.ws_max_message : 256);
    int first = ps->ws_rx == 0;
    int last = lws_is_final_fragment(wsi) && lws_remaining_packet_payload(wsi) == 0;
    ps->ws_rx += len;
    if (ps->ws_rx > max || !s->cfg.ws_receive ||
        s->cfg.ws_receive(s->cfg.ws_user, ps->ws_conn, in, len, first, last))
      return -1; /* too long, or not understood: the client is dropped */
    if (last) ps->ws_rx = 0;
    return 0;
  }
  case LWS_CALLBACK_CLOSED:
    if (ps && ps->is_ws) {
      ps->is_ws = 0;
      if (s->cfg.ws_close) s->cfg.ws_close(s->cfg.ws_user, ps->ws_conn);
      ps->ws_conn = NULL;
      atomic_fetch_sub(&s->ws_count, 1);
    }
    return 0;
  case LWS_CALLBACK_EVENT_WAIT_CANCELLED:
    if (s && s->cfg.on_wake) s->cfg.on_wake(s->cfg.wake_user);
    break;
  default: break;
  }
  return lws_callback_http_dummy(wsi, reason, user, in, len);
}

static void *service(void *arg) {
  ivh_server *s = arg;
  if (s->cfg.nice > 0) /* this thread only (Linux: a thread's nice value is its own) */
    (void)setpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid), s->cfg.nice);
  while (!atomic_load(&s->stop))
    if (lws_service(s->ctx, 0) < 0) break;
  return NULL;
}

static void log_emit(int level, const char *line) {
  if (level & LLL_ERR) fprintf(stderr, "libwebsockets: %s", line);
}

int ivh_start(const ivh_config *cfg, ivh_server **out, char *err, size_t errlen) {
  *out = NULL;
  ivh_server *s = calloc(1, sizeof *s);
  if (!s) {
    snprintf(err, errlen, "out of memory");
    return -1;
  }
  s->cfg = *cfg;
  snprintf(s->bind, sizeof s->bind, "%s", cfg->bind ? cfg->bind : "127.0.0.1");
  if (ivh_router_init(&s->router, cfg->token, cfg->data_dir, cfg->assets_dir, cfg->port, err,
                      errlen) != 0) {
    free(s);
    return -1;
  }
  lws_set_log_level(LLL_ERR, log_emit);
  s->protocols[0] = (struct lws_protocols){"http", callback, sizeof(pss), 0, 0, NULL, 0};
  struct lws_context_creation_info info;
  memset(&info, 0, sizeof info);
  info.port = cfg->port;
  info.iface = s->bind;
  info.protocols = s->protocols;
  info.user = s;
  int maxc = cfg->max_connections > 0 ? cfg->max_connections : 32;
  if (cfg->ws_path) maxc += cfg->ws_max_clients > 0 ? cfg->ws_max_clients : 8;
  /* listen socket, the cancel pipe and a little slack besides the clients */
  info.fd_limit_per_thread = (unsigned)maxc + 4;
  info.count_threads = 1;
  info.max_http_header_data = (unsigned short)(cfg->max_header > 0 ? cfg->max_header : 4096);
  info.max_http_header_pool = (unsigned short)maxc;
  info.timeout_secs = (unsigned)(cfg->idle_timeout > 0 ? cfg->idle_timeout : 10);
  info.keepalive_timeout = cfg->idle_timeout > 0 ? cfg->idle_timeout : 10;
  /* files go out in pieces of this size per writable event (the default 4 KiB makes a
   * 10 MB piece thousands of poll rounds) */
  info.pt_serv_buf_size = 256 * 1024;
  info.options = LWS_SERVER_OPTION_DISABLE_IPV6 * (strchr(s->bind, ':') == NULL);
  s->ctx = lws_create_context(&info);
  if (!s->ctx) {
    snprintf(err, errlen, "cannot listen on %s port %d (in use, or not an address of this machine)",
             s->bind, cfg->port);
    free(s);
    return -1;
  }
  struct lws_vhost *vh = lws_get_vhost_by_name(s->ctx, "default");
  s->port = vh ? lws_get_vhost_listen_port(vh) : cfg->port;
  if (s->port <= 0) {
    snprintf(err, errlen, "cannot listen on %s port %d", s->bind, cfg->port);
    lws_context_destroy(s->ctx);
    free(s);
    return -1;
  }
  /* The cookie is named after the port: now that it is known. */
  snprintf(s->router.cookie_name, sizeof s->router.cookie_name, "insitu_view_%d", s->port);
  if (pthread_create(&s->thread, NULL, service, s) != 0) {
    snprintf(err, errlen, "cannot start the server thread");
    lws_context_destroy(s->ctx);
    free(s);
    return -1;
  }
  *out = s;
  return 0;
}

int ivh_port(const ivh_server *s) { return s ? s->port : 0; }
const char *ivh_token(const ivh_server *s) { return s ? s->router.token : NULL; }

void ivh_wake(ivh_server *s) {
  if (s) lws_cancel_service(s->ctx);
}

int ivh_ws_send(ivh_ws *c, const void *data, size_t len, int first, int last) {
  static _Thread_local unsigned char buf[LWS_PRE + IVH_WS_FRAGMENT];
  if (len > IVH_WS_FRAGMENT) return -1;
  memcpy(buf + LWS_PRE, data, len);
  int flags = lws_write_ws_flags(LWS_WRITE_BINARY, first, last);
  return lws_write((struct lws *)c, buf + LWS_PRE, len, (enum lws_write_protocol)flags) ==
                 (int)len
             ? 0
             : -1;
}

void ivh_ws_want_write(ivh_ws *c) { lws_callback_on_writable((struct lws *)c); }

int ivh_ws_count(const ivh_server *s) { return s ? atomic_load(&s->ws_count) : 0; }

void ivh_stop(ivh_server *s) {
  if (!s) return;
  atomic_store(&s->stop, 1);
  lws_cancel_service(s->ctx);
  pthread_join(s->thread, NULL);
  lws_context_destroy(s->ctx);
  free(s);
}
