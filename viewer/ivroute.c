/* ivroute.c: what a request to insitu-view may see (see ivhttp.h).  No socket
 * here: the libwebsockets side (ivhttp.c) hands over the method, path, query
 * and the two headers, and serves what this decides; tests/fuzz/fuzz_viewer.c
 * feeds it arbitrary bytes. */
#include "ivhttp.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

static void seterr(char *err, size_t errlen, const char *fmt, const char *a) {
  if (err && errlen) snprintf(err, errlen, fmt, a);
}

int ivh_router_init(ivh_router *r, const char *token, const char *data_dir,
                    const char *assets_dir, int port, char *err, size_t errlen) {
  memset(r, 0, sizeof *r);
  size_t n = token ? strlen(token) : 0;
  if (n < 16 || n > IVH_TOKEN_MAX) {
    seterr(err, errlen, "the token must have 16 to 128 characters%s", "");
    return -1;
  }
  for (size_t i = 0; i < n; i++) {
    char c = token[i];
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
          c == '-' || c == '_')) {
      seterr(err, errlen, "the token may only hold A-Z a-z 0-9 - _%s", "");
      return -1;
    }
  }
  memcpy(r->token, token, n + 1);
  struct stat st;
  if (!data_dir || !realpath(data_dir, r->data_real) || stat(r->data_real, &st) != 0 ||
      !S_ISDIR(st.st_mode)) {
    seterr(err, errlen, "%s: not a directory", data_dir ? data_dir : "(null)");
    return -1;
  }
  if (assets_dir) {
    if (!realpath(assets_dir, r->assets_real) || stat(r->assets_real, &st) != 0 ||
        !S_ISDIR(st.st_mode)) {
      seterr(err, errlen, "%s: the page's directory does not exist", assets_dir);
      return -1;
    }
  }
  snprintf(r->cookie_name, sizeof r->cookie_name, "insitu_view_%d", port);
  return 0;
}

int ivh_token_ok(const ivh_router *r, const char *cand, size_t n) {
  size_t tn = strlen(r->token);
  unsigned diff = (unsigned)(n ^ tn);
  for (size_t i = 0; i < tn; i++) diff |= (unsigned char)r->token[i] ^ (i < n ? (unsigned char)cand[i] : 0u);
  return diff == 0;
}

int ivh_random_token(char *out, size_t outlen, size_t nbytes) {
  unsigned char b[64];
  if (nbytes > sizeof b || outlen < 2 * nbytes + 1) return -1;
  size_t got = 0;
  while (got < nbytes) {
    ssize_t k = getrandom(b + got, nbytes - got, 0);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) break;
    got += (size_t)k;
  }
  if (got < nbytes) {
    int fd = open("/dev/urandom", O_RDONLY | O_CLOEXEC);
    if (fd < 0) return -1;
    while (got < nbytes) {
      ssize_t k = read(fd, b + got, nbytes - got);
      if (k < 0 && errno == EINTR) continue;
      if (k <= 0) break;
      got += (size_t)k;
    }
    close(fd);
    if (got < nbytes) return -1;
  }
  static const char hex[] = "0123456789abcdef";
  for (size_t i = 0; i < nbytes; i++) {
    out[2 * i] = hex[b[i] >> 4];
    out[2 * i + 1] = hex[b[i] & 15];
  }
  out[2 * nbytes] = 0;
  return 0;
}

int ivh_is_loopback(const char *a) {
  if (!a) return 1;
  return strncmp(a, "127.", 4) == 0 || strcmp(a, "::1") == 0 || strcmp(a, "localhost") == 0 ||
         strcmp(a, "[::1]") == 0;
}

static int hexval(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

/* Percent-decodes src into dst (cap bytes); -1 on a bad escape, a NUL or overflow. */
static int pct_decode(const char *src, char *dst, size_t cap) {
  size_t o = 0;
  for (const char *p = src; *p; p++) {
    int c = (unsigned char)*p;
    if (c == '%') {
      int h = hexval(p[1]), l = h >= 0 ? hexval(p[2]) : -1;
      if (h < 0 || l < 0) return -1;
      c = h * 16 + l;
      p += 2;
    } else if (c == '+') {
      c = ' ';
    }
    if (c == 0 || o + 1 >= cap) return -1;
    dst[o++] = (char)c;
  }
  dst[o] = 0;
  return 0;
}

/* Value of `name` in an &-separated query (first occurrence); its length in *n. */
static const char *query_get(const char *q, const char *name, size_t *n) {
  size_t nl = strlen(name);
  for (const char *p = q; p && *p;) {
    const char *amp = strchr(p, '&');
    size_t seg = amp ? (size_t)(amp - p) : strlen(p);
    if (seg > nl && strncmp(p, name, nl) == 0 && p[nl] == '=') {
      *n = seg - nl - 1;
      return p + nl + 1;
    }
    p = amp ? amp + 1 : NULL;
  }
  return NULL;
}

/* Value of cookie `name` in a Cookie header. */
static const char *cookie_get(const char *c, const char *name, size_t *n) {
  size_t nl = strlen(name);
  for (const char *p = c; p && *p;) {
    while (*p == ' ' || *p == ';') p++;
    const char *semi = strchr(p, ';');
    size_t seg = semi ? (size_t)(semi - p) : strlen(p);
    if (seg > nl && strncmp(p, name, nl) == 0 && p[nl] == '=') {
      *n = seg - nl - 1;
      return p + nl + 1;
    }
    p = semi;
  }
  return NULL;
}

int ivh_authorized(const ivh_router *r, const char *query, const char *cookie, const char *auth,
                   int *from_query) {
  const char *t;
  size_t tn = 0;
  int ok = 0, fq = 0;
  if (query && (t = query_get(query, "token", &tn)) && ivh_token_ok(r, t, tn)) ok = fq = 1;
  if (!ok && cookie && (t = cookie_get(cookie, r->cookie_name, &tn)) && ivh_token_ok(r, t, tn))
    ok = 1;
  if (!ok && auth && strncmp(auth, "Bearer ", 7) == 0 && ivh_token_ok(r, auth + 7, strlen(auth + 7)))
    ok = 1;
  if (from_query) *from_query = fq;
  return ok;
}

static const char *mime_of(const char *name, int data) {
  const char *dot = strrchr(name, '.');
  if (!dot || strchr(dot, '/')) return NULL;
  static const char *const tab[][3] = {
      /* ext, mime, allowed under /data/ */
      {".vtp", "application/octet-stream", "1"}, {".pvtp", "text/xml", "1"},
      {".pvd", "text/xml", "1"},                 {".json", "application/json", "1"},
      {".png", "image/png", "1"},                {".csv", "text/csv", "1"},
      {".html", "text/html; charset=utf-8", ""}, {".js", "text/javascript; charset=utf-8", ""},
      {".css", "text/css", ""},                  {".svg", "image/svg+xml", ""},
      {".ico", "image/x-icon", ""},              {".map", "application/json", ""},
  };
  for (size_t i = 0; i < sizeof tab / sizeof tab[0]; i++)
    if (strcmp(dot, tab[i][0]) == 0) return (!data || tab[i][2][0]) ? tab[i][1] : NULL;
  return NULL;
}

static void fail(ivh_route_result *o, int status) {
  o->kind = IVH_ROUTE_ERROR;
  o->status = status;
}

/* base + "/" + rel resolved, which must be a regular file inside base. */
static void resolve(const char *base, const char *rel, ivh_route_result *o) {
  char joined[PATH_MAX];
  int n = snprintf(joined, sizeof joined, "%s/%s", base, rel);
  if (n < 0 || (size_t)n >= sizeof joined) return fail(o, 414);
  char real[PATH_MAX];
  if (!realpath(joined, real)) return fail(o, 404);
  size_t bl = strlen(base);
  if (strncmp(real, base, bl) != 0 || real[bl] != '/') return fail(o, 403);
  struct stat st;
  if (stat(real, &st) != 0 || !S_ISREG(st.st_mode)) return fail(o, 404);
  memcpy(o->path, real, strlen(real) + 1);
  o->kind = IVH_ROUTE_FILE;
  o->status = 200;
}

void ivh_route(const ivh_router *r, const char *method, const char *path, const char *query,
               const char *cookie, const char *auth, ivh_route_result *o) {
  memset(o, 0, sizeof *o);
  /* 1. The token, before anything is said about the path. */
  int from_query = 0;
  if (!ivh_authorized(r, query, cookie, auth, &from_query)) return fail(o, 401);
  if (!method || strcmp(method, "GET") != 0) return fail(o, 405);
  if (!path || path[0] != '/') return fail(o, 400);
  if (strlen(path) >= 1024) return fail(o, 414);
  char dec[1024];
  if (pct_decode(path, dec, sizeof dec) != 0) return fail(o, 400);
  /* 2. Every segment: no "", ".", "..", hidden names, backslashes or control bytes. */
  for (const char *p = dec + 1; *p;) {
    const char *slash = strchr(p, '/');
    size_t seg = slash ? (size_t)(slash - p) : strlen(p);
    if (seg == 0 && slash) return fail(o, 404);
    if (seg > 0 && p[0] == '.') return fail(o, seg <= 2 && (seg == 1 || p[1] == '.') ? 403 : 404);
    for (size_t i = 0; i < seg; i++)
      if ((unsigned char)p[i] < 0x20 || p[i] == '\\' || p[i] == 0x7f) return fail(o, 400);
    if (!slash) break;
    p = slash + 1;
  }
  /* 3. Where it goes. */
  if (strcmp(dec, "/") == 0 || strcmp(dec, "/index.html") == 0) {
    if (!r->assets_real[0]) return fail(o, 404);
    resolve(r->assets_real, "index.html", o);
    o->mime = "text/html; charset=utf-8";
    o->is_page = 1;
    o->set_cookie = from_query && o->kind == IVH_ROUTE_FILE;
    return;
  }
  if (strncmp(dec, "/api/", 5) == 0) {
    const char *name = dec + 5;
    size_t nl = strlen(name);
    if (nl == 0 || nl >= 64) return fail(o, 404);
    for (size_t i = 0; i < nl; i++)
      if (!((name[i] >= 'a' && name[i] <= 'z') || name[i] == '_')) return fail(o, 404);
    memcpy(o->path, name, nl + 1);
    /* The query without the token, for the handler. */
    size_t w = 0;
    for (const char *p = query; p && *p;) {
      const char *amp = strchr(p, '&');
      size_t seg = amp ? (size_t)(amp - p) : strlen(p);
      if (!(seg >= 6 && strncmp(p, "token=", 6) == 0) && seg > 0) {
        if (w + seg + 2 >= sizeof o->query) return fail(o, 414);
        if (w) o->query[w++] = '&';
        memcpy(o->query + w, p, seg);
        w += seg;
        o->query[w] = 0;
      }
      p = amp ? amp + 1 : NULL;
    }
    o->kind = IVH_ROUTE_API;
    o->status = 200;
    return;
  }
  if (strncmp(dec, "/data/", 6) == 0) {
    const char *rel = dec + 6;
    if (!*rel) return fail(o, 404);
    const char *m = mime_of(rel, 1);
    if (!m) return fail(o, 404);
    resolve(r->data_real, rel, o);
    o->mime = m;
    return;
  }
  /* A page asset: one name, in the page's directory. */
  const char *name = dec + 1;
  if (!r->assets_real[0] || strchr(name, '/')) return fail(o, 404);
  const char *m = mime_of(name, 0);
  if (!m) return fail(o, 404);
  resolve(r->assets_real, name, o);
  o->mime = m;
}
