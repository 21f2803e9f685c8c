/* ivhttp.h: the HTTP server of insitu-view, a small module that the library's
 * live stream (issue 17) can reuse inside a solver's process.
 *
 * - libwebsockets does the HTTP (and, for the live stream, the WebSocket)
 *   protocol work; this module decides what a request may see (ivh_route) and
 *   runs the server on its own thread, which sleeps in poll() inside
 *   lws_service() and never spins.  ivh_start() and ivh_stop() may be called
 *   from any thread; ivh_wake() wakes the service thread (thread safe) and
 *   has it call cfg.on_wake there, which is how a producer hands it work
 *   (e.g. a new state queued for WebSocket clients) without ever waiting.
 * - Security: every request needs the token (query `token=`, the cookie set
 *   when the page is opened with it, or `Authorization: Bearer`), else 401;
 *   only GET; only the bundled page assets and, under /data/, regular files
 *   of the database directory with an extension of the database (realpath
 *   must stay inside it: `..`, symlinks out of it and hidden files refused);
 *   request headers bounded (max_header), connections bounded
 *   (max_connections), idle connections timed out.
 *
 * URL space:  /  /index.html  /<asset>        the page (one directory, no subdirectories)
 *             cfg.ws_path (e.g. /live)        the WebSocket of the live stream (if set)
 *             /data/<path under DIR>          .pvd .pvtp .vtp .json .png .csv files of DIR
 *             /api/<name>?<query>             cfg.api (e.g. /api/index, the database listing)
 */
#ifndef IVHTTP_H
#define IVHTTP_H

#include <limits.h>
#include <stddef.h>

#ifndef PATH_MAX
#define PATH_MAX 4096
#endif

/* ---- routing: pure functions, no socket (fuzzed by tests/fuzz/fuzz_viewer.c) ---- */

#define IVH_TOKEN_MAX 128

typedef struct ivh_router {
  char token[IVH_TOKEN_MAX + 1];
  char data_real[PATH_MAX];   /* realpath of the database directory */
  char assets_real[PATH_MAX]; /* realpath of the page's directory ("" = none) */
  char cookie_name[48];       /* insitu_view_<port> */
} ivh_router;

typedef enum { IVH_ROUTE_ERROR, IVH_ROUTE_FILE, IVH_ROUTE_API } ivh_route_kind;

typedef struct ivh_route_result {
  ivh_route_kind kind;
  int status;            /* 200, or the error status (400, 401, 403, 404, 405, 414) */
  int set_cookie;        /* the page was opened with a good token in the query */
  int is_page;           /* the page (index.html): gets the Content-Security-Policy */
  const char *mime;      /* for IVH_ROUTE_FILE */
  char path[PATH_MAX];   /* IVH_ROUTE_FILE: resolved file; IVH_ROUTE_API: the api name */
  char query[1024];      /* IVH_ROUTE_API: the query string (token removed) */
} ivh_route_result;

/* 0 on success; -1 with a message in err when a directory does not exist or the token is
 * shorter than 16 or longer than IVH_TOKEN_MAX characters or not [A-Za-z0-9_-]. */
int ivh_router_init(ivh_router *r, const char *token, const char *data_dir,
                    const char *assets_dir, int port, char *err, size_t errlen);

/* Decides a request.  method: "GET", ...; path: the URI path (as received, percent-decoded
 * or not: both are checked); query: the raw query string or NULL; cookie, auth: the Cookie
 * and Authorization header values or NULL.  Never touches anything but stat/realpath. */
void ivh_route(const ivh_router *r, const char *method, const char *path, const char *query,
               const char *cookie, const char *auth, ivh_route_result *out);

/* 1 when a request carries the token: in the query (`token=`), the cookie, or
 * `Authorization: Bearer` (each may be NULL). */
int ivh_authorized(const ivh_router *r, const char *query, const char *cookie, const char *auth,
                   int *from_query);

/* Constant-time comparison of a candidate against the token (n bytes of cand). */
int ivh_token_ok(const ivh_router *r, const char *cand, size_t n);

/* A random token of 2*nbytes hex characters (getrandom, else /dev/urandom); 0 on success. */
int ivh_random_token(char *out, size_t outlen, size_t nbytes);

/* 1 when addr is a loopback address (127.0.0.0/8, ::1, localhost). */
int ivh_is_loopback(const char *addr);

/* ---- the server ---- */

typedef struct ivh_server ivh_server;

/* An API handler, run on the service thread: fills *body (malloc'd, freed by the server)
 * and *len, sets *mime (static string) and returns the HTTP status. */
typedef int (*ivh_api_fn)(void *user, const char *name, const char *query, char **body,
                          size_t *len, const char **mime);

/* A WebSocket connection (the live stream), valid from ws_open to ws_close; only used on the
 * service thread. */
typedef struct ivh_ws ivh_ws;

typedef struct ivh_config {
  const char *bind;       /* address to listen on; NULL: 127.0.0.1 */
  int port;               /* 0: a free port (see ivh_port) */
  const char *token;      /* required */
  const char *data_dir;   /* required: the database directory */
  const char *assets_dir; /* the page's files; NULL: no page */
  int max_connections;    /* 0: 32 */
  int max_header;         /* bytes of request line + headers; 0: 4096 */
  int idle_timeout;       /* seconds; 0: 10 */
  ivh_api_fn api;
  void *api_user;
  void (*on_wake)(void *user); /* run on the service thread after ivh_wake() */
  void *wake_user;
  /* WebSocket (the live stream).  A GET of ws_path with `Upgrade: websocket` is accepted
   * when it carries the token (else 401, like any request) and fewer than ws_max_clients
   * are connected (else 503); other paths get 404.  The callbacks run on the service
   * thread with ws_user.  A client's data messages go to ws_receive (each fragment at most
   * ws_max_message bytes; 0: 256); returning non-zero drops the client, as does a message
   * longer than ws_max_message. */
  int nice;               /* > 0: the service thread lowers its own priority by this much
                             (setpriority on the thread), so that inside a solver's process it
                             takes the cores the solver leaves */
  const char *ws_path;    /* NULL: no WebSocket */
  int ws_max_clients;     /* 0: 8 */
  int ws_max_message;
  void *ws_user;
  void *(*ws_open)(void *user, ivh_ws *c); /* the connection's state; NULL refuses it */
  int (*ws_writable)(void *user, void *conn, ivh_ws *c); /* non-zero: close */
  /* first/last: the chunk starts/ends a message (a message may come in several) */
  int (*ws_receive)(void *user, void *conn, const void *data, size_t len, int first, int last);
  void (*ws_close)(void *user, void *conn);
} ivh_config;

/* Starts listening and the service thread.  0 on success; -1 with a message in err. */
int ivh_start(const ivh_config *cfg, ivh_server **out, char *err, size_t errlen);
int ivh_port(const ivh_server *s);
const char *ivh_token(const ivh_server *s);
void ivh_wake(ivh_server *s);
/* WebSocket output, on the service thread: one fragment of a binary message (first/last:
 * its place in the message; at most IVH_WS_FRAGMENT bytes).  0 on success, -1 when the
 * connection failed (the caller returns non-zero from ws_writable). */
#define IVH_WS_FRAGMENT 65536
int ivh_ws_send(ivh_ws *c, const void *data, size_t len, int first, int last);
/* Ask for a ws_writable call when the connection can take more (service thread). */
void ivh_ws_want_write(ivh_ws *c);
/* WebSocket connections open now (any thread). */
int ivh_ws_count(const ivh_server *s);

/* Stops the thread, closes every connection, frees.  NULL is fine. */
void ivh_stop(ivh_server *s);

#endif
