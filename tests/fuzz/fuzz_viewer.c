/* libFuzzer target for insitu-view's request routing (viewer/ivroute.c): the
 * input is split at newlines into method, path, query, Cookie and
 * Authorization (missing fields are NULL), and ivh_route decides.  Rules
 * checked on every input (a break traps):
 *  - without the right token nothing but 401 comes back;
 *  - a file is only ever served from inside the database directory or the
 *    page's directory (its realpath), and is a regular file;
 *  - only GET is served.
 * The directories are made once in a fresh temporary directory: a database
 * with a .vtp, a hidden file, a symlink to a file outside it and one to a
 * directory outside it; the page's directory with an index.html.
 * Inputs that once broke a rule go to tests/fuzz/regress_viewer/. */
#include "ivhttp.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define TOKEN "0123456789abcdef0123456789abcdef"

static ivh_router router;
static int ready;
static char base_dir[PATH_MAX];

/* The temporary tree goes away at exit (what setup() made, in reverse). */
static void cleanup(void) {
  static const char *const files[] = {"db/skin/skin_s00000000_r0000.vtp", "db/skin.pvd",
                                      "db/.hidden.json", "db/out.vtp", "db/outdir",
                                      "secret/secret.vtp", "page/index.html", "page/app.js"};
  static const char *const dirs[] = {"db/skin", "db", "page", "secret", ""};
  char p[PATH_MAX + 64];
  for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
    snprintf(p, sizeof p, "%s/%s", base_dir, files[i]);
    unlink(p);
  }
  for (size_t i = 0; i < sizeof dirs / sizeof dirs[0]; i++) {
    snprintf(p, sizeof p, "%s/%s", base_dir, dirs[i]);
    rmdir(p);
  }
}

static void put(const char *dir, const char *name, const char *text) {
  char p[PATH_MAX + 64];
  snprintf(p, sizeof p, "%s/%s", dir, name);
  FILE *f = fopen(p, "w");
  if (f) {
    fputs(text, f);
    fclose(f);
  }
}

static void setup(void) {
  const char *tmp = getenv("TMPDIR");
  char base[PATH_MAX];
  snprintf(base, sizeof base, "%s/fuzz_viewer_XXXXXX", tmp && *tmp ? tmp : P_tmpdir);
  if (!mkdtemp(base)) __builtin_trap();
  memcpy(base_dir, base, sizeof base_dir);
  atexit(cleanup);
  char db[PATH_MAX + 16], page[PATH_MAX + 16], outside[PATH_MAX + 16], link[PATH_MAX + 64];
  snprintf(db, sizeof db, "%s/db", base);
  snprintf(page, sizeof page, "%s/page", base);
  snprintf(outside, sizeof outside, "%s/secret", base);
  mkdir(db, 0700);
  mkdir(page, 0700);
  mkdir(outside, 0700);
  snprintf(link, sizeof link, "%s/skin", db);
  mkdir(link, 0700);
  put(db, "skin.pvd", "<VTKFile/>");
  put(db, "skin/skin_s00000000_r0000.vtp", "x");
  put(db, ".hidden.json", "{}");
  put(outside, "secret.vtp", "secret");
  put(page, "index.html", "<html></html>");
  put(page, "app.js", "");
  snprintf(link, sizeof link, "%s/out.vtp", db);
  char target[PATH_MAX + 32];
  snprintf(target, sizeof target, "%s/secret.vtp", outside);
  if (symlink(target, link) != 0) __builtin_trap();
  snprintf(link, sizeof link, "%s/outdir", db);
  if (symlink(outside, link) != 0) __builtin_trap();
  char err[256];
  if (ivh_router_init(&router, TOKEN, db, page, 8765, err, sizeof err) != 0) __builtin_trap();
  ready = 1;
}

static int under(const char *path, const char *dir) {
  size_t n = strlen(dir);
  return dir[0] && strncmp(path, dir, n) == 0 && path[n] == '/';
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (!ready) setup();
  if (size > 8192) return 0;
  char *buf = malloc(size + 1);
  if (!buf) return 0;
  memcpy(buf, data, size);
  buf[size] = 0;
  char *field[5] = {NULL, NULL, NULL, NULL, NULL};
  char *p = buf;
  for (int i = 0; i < 5 && p; i++) {
    field[i] = p;
    char *nl = memchr(p, '\n', strlen(p));
    if (nl) {
      *nl = 0;
      p = nl + 1;
    } else {
      p = NULL;
    }
  }
  /* "-" stands for an absent field */
  for (int i = 0; i < 5; i++)
    if (field[i] && strcmp(field[i], "-") == 0) field[i] = NULL;
  ivh_route_result r;
  ivh_route(&router, field[0], field[1], field[2], field[3], field[4], &r);
  int has_token = (field[2] && strstr(field[2], TOKEN)) || (field[3] && strstr(field[3], TOKEN)) ||
                  (field[4] && strstr(field[4], TOKEN));
  if (!has_token && r.status != 401) __builtin_trap();
  if (r.kind == IVH_ROUTE_FILE) {
    struct stat st;
    if (!under(r.path, router.data_real) && !under(r.path, router.assets_real)) __builtin_trap();
    if (strstr(r.path, "secret")) __builtin_trap();
    if (stat(r.path, &st) != 0 || !S_ISREG(st.st_mode)) __builtin_trap();
    if (!field[0] || strcmp(field[0], "GET") != 0) __builtin_trap();
    if (!r.mime) __builtin_trap();
  }
  if (r.kind != IVH_ROUTE_ERROR && r.status != 200) __builtin_trap();
  free(buf);
  return 0;
}
