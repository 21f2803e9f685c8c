/* insitu-view: serves an extract database to a browser (docs/viewer.md).
 *
 *   insitu-view DIR [--port N] [--bind ADDR] [--token T] [--assets DIR] [--max-connections N]
 *
 * Prints the address to open (with the access token) and serves until SIGINT/SIGTERM. */
#include "dbindex.h"
#include "ivhttp.h"

#include <errno.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static void usage(FILE *f) {
  fprintf(f,
          "usage: insitu-view DIR [--port N] [--bind ADDR] [--token T] [--assets DIR]\n"
          "                       [--max-connections N]\n"
          "Serves the extract database in DIR (the .pvd/.pvtp/.vtp files insitu writes) to a\n"
          "browser and prints the address to open.\n"
          "  --port N      TCP port (default 8765; 0: any free port)\n"
          "  --bind ADDR   address to listen on (default 127.0.0.1; anything else is reachable\n"
          "                from other machines: the token is then the only protection)\n"
          "  --token T     access token (16-128 of A-Z a-z 0-9 - _); default: a random one\n"
          "  --assets DIR  the page's files (default: beside the program)\n");
}

typedef struct app {
  char root[PATH_MAX];
} app;

static int api(void *user, const char *name, const char *query, char **body, size_t *len,
               const char **mime) {
  app *a = user;
  (void)query;
  if (strcmp(name, "index") == 0) {
    *mime = "application/json";
    return ivd_index_json(a->root, body, len) == 0 ? 200 : 500;
  }
  return 404;
}

static int is_dir_with_page(const char *d) {
  char p[PATH_MAX];
  struct stat st;
  snprintf(p, sizeof p, "%s/index.html", d);
  return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

/* The page: --assets, $INSITU_VIEW_ASSETS, <exe dir>/web (build tree), or
 * <exe dir>/../share/insitu/viewer (installed). */
static int find_assets(const char *given, char *out, size_t cap) {
  if (given) {
    snprintf(out, cap, "%s", given);
    return is_dir_with_page(out) ? 0 : -1;
  }
  const char *env = getenv("INSITU_VIEW_ASSETS");
  if (env && *env) {
    snprintf(out, cap, "%s", env);
    return is_dir_with_page(out) ? 0 : -1;
  }
  char exe[PATH_MAX - 64];
  ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n <= 0) return -1;
  exe[n] = 0;
  char *sl = strrchr(exe, '/');
  if (!sl) return -1;
  *sl = 0;
  snprintf(out, cap, "%s/web", exe);
  if (is_dir_with_page(out)) return 0;
  snprintf(out, cap, "%s/../share/insitu/viewer", exe);
  if (is_dir_with_page(out)) return 0;
  return -1;
}

static int parse_int(const char *s, int lo, int hi, int *v) {
  char *e;
  errno = 0;
  long x = strtol(s, &e, 10);
  if (errno || e == s || *e || x < lo || x > hi) return -1;
  *v = (int)x;
  return 0;
}

int main(int argc, char **argv) {
  const char *dir = NULL, *bind = "127.0.0.1", *token = NULL, *assets = NULL;
  int port = 8765, maxc = 32;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    const char *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) {
      usage(stdout);
      return 0;
    } else if (strcmp(a, "--port") == 0 && v) {
      if (parse_int(v, 0, 65535, &port)) {
        fprintf(stderr, "insitu-view: --port %s: not a port number (0-65535)\n", v);
        return 2;
      }
      i++;
    } else if (strcmp(a, "--max-connections") == 0 && v) {
      if (parse_int(v, 1, 1000, &maxc)) {
        fprintf(stderr, "insitu-view: --max-connections %s: not in 1..1000\n", v);
        return 2;
      }
      i++;
    } else if (strcmp(a, "--bind") == 0 && v) {
      bind = v;
      i++;
    } else if (strcmp(a, "--token") == 0 && v) {
      token = v;
      i++;
    } else if (strcmp(a, "--assets") == 0 && v) {
      assets = v;
      i++;
    } else if (a[0] == '-' || dir) {
      fprintf(stderr, "insitu-view: unexpected argument '%s'\n", a);
      usage(stderr);
      return 2;
    } else {
      dir = a;
    }
  }
  if (!dir) {
    usage(stderr);
    return 2;
  }
  app ap;
  if (!realpath(dir, ap.root)) {
    fprintf(stderr, "insitu-view: %s: %s\n", dir, strerror(errno));
    return 1;
  }
  char page[PATH_MAX];
  if (find_assets(assets, page, sizeof page) != 0) {
    fprintf(stderr, "insitu-view: the page's files (index.html) were not found%s%s\n",
            assets ? " in " : "", assets ? assets : "");
    return 1;
  }
  char tok[IVH_TOKEN_MAX + 1];
  if (!token) {
    if (ivh_random_token(tok, sizeof tok, 16) != 0) {
      fprintf(stderr, "insitu-view: no random source for the token\n");
      return 1;
    }
    token = tok;
  }
  if (!ivh_is_loopback(bind))
    fprintf(stderr,
            "insitu-view: WARNING: listening on %s, not on the loopback address: other machines "
            "can connect, and only the token keeps them out (there is no TLS: anyone on the "
            "network path can read it). Prefer the default and an SSH tunnel (docs/viewer.md).\n",
            bind);
  /* The signals are taken by this thread (sigwait), not by the server's. */
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &set, NULL);
  signal(SIGPIPE, SIG_IGN);
  ivh_config cfg = {.bind = bind, .port = port, .token = token, .data_dir = ap.root,
                    .assets_dir = page, .max_connections = maxc, .api = api, .api_user = &ap};
  ivh_server *srv;
  char err[512];
  if (ivh_start(&cfg, &srv, err, sizeof err) != 0) {
    fprintf(stderr, "insitu-view: %s\n", err);
    return 1;
  }
  const char *host = ivh_is_loopback(bind) ? "127.0.0.1" : bind;
  if (strcmp(bind, "localhost") == 0 || strcmp(bind, "127.0.0.1") != 0) host = bind;
  int v6 = strchr(host, ':') != NULL && host[0] != '[';
  printf("insitu-view: serving %s\n", ap.root);
  printf("open http://%s%s%s:%d/?token=%s\n", v6 ? "[" : "", host, v6 ? "]" : "", ivh_port(srv),
         ivh_token(srv));
  printf("(Ctrl-C stops; from another machine: ssh -L %d:127.0.0.1:%d THIS_HOST, then open the "
         "same address there)\n",
         ivh_port(srv), ivh_port(srv));
  fflush(stdout);
  int sig = 0;
  sigwait(&set, &sig);
  ivh_stop(srv);
  return 0;
}
