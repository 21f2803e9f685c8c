/* dbindex.c: the JSON listing of an extract database (see dbindex.h).  The
 * .pvd, .pvtp and the XML heads of the .vtp pieces are read with expat; no
 * binary data is decoded here (the page reads the pieces itself). */
#define _GNU_SOURCE /* memmem */
#include "dbindex.h"

#include "jbuf.h"

#include <dirent.h>
#include <expat.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* ---- reading XML files with expat ---- */

typedef void (*elem_fn)(void *u, const char *name, const char **attr);
typedef struct xml_ctx {
  elem_fn fn;
  void *u;
  int depth_point, depth_cell; /* inside PPointData / PCellData */
} xml_ctx;

static void XMLCALL x_start(void *ud, const XML_Char *name, const XML_Char **attr) {
  xml_ctx *x = ud;
  x->fn(x->u, name, attr);
}

static const char *attr_get(const char **attr, const char *name) {
  for (int i = 0; attr[i]; i += 2)
    if (strcmp(attr[i], name) == 0) return attr[i + 1];
  return NULL;
}

/* Parses the first `limit` bytes of a file (the whole file if 0; a .vtp up to its
 * <AppendedData>). */
static int parse_file(const char *path, size_t limit, elem_fn fn, void *u) {
  FILE *f = fopen(path, "rb");
  if (!f) return -1;
  size_t cap = limit ? limit : (size_t)1 << 24;
  char *buf = malloc(cap + 1);
  if (!buf) {
    fclose(f);
    return -1;
  }
  size_t n = fread(buf, 1, cap, f);
  fclose(f);
  buf[n] = 0;
  size_t use = n;
  char *ad = NULL;
  if (limit) {
    ad = memmem(buf, n, "<AppendedData", 13);
    if (ad) use = (size_t)(ad - buf);
  }
  XML_Parser p = XML_ParserCreate(NULL);
  if (!p) {
    free(buf);
    return -1;
  }
  xml_ctx x = {fn, u, 0, 0};
  XML_SetUserData(p, &x);
  XML_SetStartElementHandler(p, x_start);
  int ok = XML_Parse(p, buf, (int)use, limit ? 0 : 1) != XML_STATUS_ERROR;
  XML_ParserFree(p);
  free(buf);
  return ok ? 0 : -1;
}

/* ---- the .pvd ---- */

typedef struct entry {
  char time[64];
  char file[PATH_MAX]; /* relative to the .pvd's directory */
} entry;
typedef struct pvd_ctx {
  entry *e;
  int n, cap;
} pvd_ctx;

static void pvd_elem(void *u, const char *name, const char **attr) {
  pvd_ctx *c = u;
  if (strcmp(name, "DataSet") != 0) return;
  const char *t = attr_get(attr, "timestep"), *f = attr_get(attr, "file");
  if (!f) return;
  if (c->n == c->cap) {
    int cap = c->cap ? c->cap * 2 : 64;
    entry *q = realloc(c->e, (size_t)cap * sizeof *q);
    if (!q) return;
    c->e = q;
    c->cap = cap;
  }
  entry *e = &c->e[c->n++];
  snprintf(e->time, sizeof e->time, "%s", t ? t : "0");
  snprintf(e->file, sizeof e->file, "%s", f);
}

/* ---- the .pvtp ---- */

#define MAX_ARR 64
typedef struct arr {
  char name[128], type[16];
  int comps;
} arr;
typedef struct pvtp_ctx {
  char src[4096][256];
  int nsrc;
  arr parr[MAX_ARR], carr[MAX_ARR];
  int np, nc;
  int where; /* 1 point data, 2 cell data, 0 other */
} pvtp_ctx;

static void add_arr(arr *a, int *n, const char **attr) {
  const char *nm = attr_get(attr, "Name"), *ty = attr_get(attr, "type"),
             *nc = attr_get(attr, "NumberOfComponents");
  if (!nm || *n >= MAX_ARR) return;
  for (int i = 0; i < *n; i++)
    if (strcmp(a[i].name, nm) == 0) return;
  snprintf(a[*n].name, sizeof a[*n].name, "%s", nm);
  snprintf(a[*n].type, sizeof a[*n].type, "%s", ty ? ty : "");
  a[*n].comps = nc ? atoi(nc) : 1;
  (*n)++;
}

static void pvtp_elem(void *u, const char *name, const char **attr) {
  pvtp_ctx *c = u;
  if (strcmp(name, "PPointData") == 0) c->where = 1;
  else if (strcmp(name, "PCellData") == 0) c->where = 2;
  else if (strcmp(name, "PPoints") == 0) c->where = 0;
  else if (strcmp(name, "PDataArray") == 0) {
    if (c->where == 1) add_arr(c->parr, &c->np, attr);
    if (c->where == 2) add_arr(c->carr, &c->nc, attr);
  } else if (strcmp(name, "Piece") == 0) {
    const char *s = attr_get(attr, "Source");
    if (s && c->nsrc < 4096) snprintf(c->src[c->nsrc++], sizeof c->src[0], "%s", s);
  }
}

/* ---- a piece's head ---- */

typedef struct piece_ctx {
  long long np, nv, nl, npoly;
  int seen;
} piece_ctx;
static void piece_elem(void *u, const char *name, const char **attr) {
  piece_ctx *c = u;
  if (strcmp(name, "Piece") != 0 || c->seen) return;
  const char *a;
  c->seen = 1;
  if ((a = attr_get(attr, "NumberOfPoints"))) c->np = atoll(a);
  if ((a = attr_get(attr, "NumberOfVerts"))) c->nv = atoll(a);
  if ((a = attr_get(attr, "NumberOfLines"))) c->nl = atoll(a);
  if ((a = attr_get(attr, "NumberOfPolys"))) c->npoly = atoll(a);
}

/* dir of rel ("a/b/c.pvd" -> "a/b/"), into out. */
static void dir_of(const char *rel, char *out, size_t cap) {
  const char *sl = strrchr(rel, '/');
  size_t n = sl ? (size_t)(sl - rel + 1) : 0;
  if (n >= cap) n = 0;
  memcpy(out, rel, n);
  out[n] = 0;
}

/* root/rel, resolved; 0 if it is a regular file inside root (its size in *size). */
static int inside(const char *root, const char *rel, char *abs, long long *size) {
  char j[PATH_MAX * 2];
  snprintf(j, sizeof j, "%s/%s", root, rel);
  if (!realpath(j, abs)) return -1;
  size_t rl = strlen(root);
  if (strncmp(abs, root, rl) != 0 || abs[rl] != '/') return -1;
  struct stat st;
  if (stat(abs, &st) != 0 || !S_ISREG(st.st_mode)) return -1;
  if (size) *size = (long long)st.st_size;
  return 0;
}

static long long num_after(const char *s, const char *tag) {
  const char *p = NULL, *q = s;
  while ((q = strstr(q, tag))) p = q++;
  return p ? atoll(p + strlen(tag)) : -1;
}

static void list_extract(ins_jbuf *b, const char *root, const char *rel, int *first) {
  char abs[PATH_MAX];
  if (inside(root, rel, abs, NULL) != 0) return;
  pvd_ctx pc = {0};
  if (parse_file(abs, 0, pvd_elem, &pc) != 0) {
    free(pc.e);
    return;
  }
  char base[PATH_MAX];
  dir_of(rel, base, sizeof base);
  char name[PATH_MAX];
  snprintf(name, sizeof name, "%s", rel);
  name[strlen(name) - 4] = 0;
  ins_jbuf_puts(b, *first ? "\n" : ",\n");
  *first = 0;
  ins_jbuf_puts(b, "{\"name\":");
  ins_jbuf_str(b, name);
  ins_jbuf_puts(b, ",\"pvd\":");
  ins_jbuf_str(b, rel);
  /* scenes sidecar beside the .pvd */
  ins_jbuf_puts(b, ",\"steps\":[");
  pvtp_ctx *uni = calloc(1, sizeof *uni);
  pvtp_ctx *c = calloc(1, sizeof *c);
  for (int i = 0; uni && c && i < pc.n; i++) {
    char prel[PATH_MAX * 2], pabs[PATH_MAX];
    snprintf(prel, sizeof prel, "%s%s", base, pc.e[i].file);
    memset(c, 0, sizeof *c);
    if (inside(root, prel, pabs, NULL) != 0 || parse_file(pabs, 0, pvtp_elem, c) != 0) continue;
    for (int k = 0; k < c->np; k++) {
      const char *at[] = {"Name", c->parr[k].name, "type", c->parr[k].type, NULL};
      char nc[16];
      snprintf(nc, sizeof nc, "%d", c->parr[k].comps);
      const char *at2[] = {at[0], at[1], at[2], at[3], "NumberOfComponents", nc, NULL};
      add_arr(uni->parr, &uni->np, at2);
    }
    for (int k = 0; k < c->nc; k++) {
      char nc[16];
      snprintf(nc, sizeof nc, "%d", c->carr[k].comps);
      const char *at2[] = {"Name", c->carr[k].name, "type", c->carr[k].type,
                           "NumberOfComponents", nc, NULL};
      add_arr(uni->carr, &uni->nc, at2);
    }
    char pdir[PATH_MAX * 2];
    dir_of(prel, pdir, sizeof pdir);
    char prel_clean[PATH_MAX];
    /* the .pvtp relative to root, without "./" */
    snprintf(prel_clean, sizeof prel_clean, "%s", pabs + strlen(root) + 1);
    ins_jbuf_puts(b, i ? ",\n " : "\n ");
    char *tend;
    double tv = strtod(pc.e[i].time, &tend);
    char ts[40];
    if (tend != pc.e[i].time && tv == tv && tv - tv == 0) {
      snprintf(ts, sizeof ts, "%.15g", tv); /* shortest of 15 and 17 digits that reads back */
      if (strtod(ts, NULL) != tv) snprintf(ts, sizeof ts, "%.17g", tv);
    }
    else snprintf(ts, sizeof ts, "null");
    ins_jbuf_printf(b, "{\"index\":%d,\"step\":%lld,\"time\":%s,\"file\":", i,
         num_after(pc.e[i].file, "_s"), ts);
    ins_jbuf_str(b, prel_clean);
    ins_jbuf_puts(b, ",\"pieces\":[");
    for (int k = 0; k < c->nsrc; k++) {
      char vrel[PATH_MAX * 2], vabs[PATH_MAX];
      long long size = 0;
      snprintf(vrel, sizeof vrel, "%s%s", pdir, c->src[k]);
      ins_jbuf_puts(b, k ? "," : "");
      if (inside(root, vrel, vabs, &size) != 0) {
        ins_jbuf_printf(b, "{\"rank\":%d,\"missing\":true}", k);
        continue;
      }
      piece_ctx pcx = {0};
      parse_file(vabs, 65536, piece_elem, &pcx);
      long long rank = num_after(c->src[k], "_r");
      ins_jbuf_printf(b, "{\"rank\":%lld,\"file\":", rank >= 0 ? rank : k);
      ins_jbuf_str(b, vabs + strlen(root) + 1);
      ins_jbuf_printf(b, ",\"bytes\":%lld,\"points\":%lld,\"verts\":%lld,\"lines\":%lld,\"polys\":%lld}",
           size, pcx.np, pcx.nv, pcx.nl, pcx.npoly);
    }
    ins_jbuf_puts(b, "]}");
  }
  ins_jbuf_puts(b, "]");
  for (int w = 0; uni && w < 2; w++) {
    ins_jbuf_puts(b, w ? ",\"cell_arrays\":[" : ",\"point_arrays\":[");
    arr *a = w ? uni->carr : uni->parr;
    int n = w ? uni->nc : uni->np;
    for (int k = 0; k < n; k++) {
      ins_jbuf_puts(b, k ? ",{\"name\":" : "{\"name\":");
      ins_jbuf_str(b, a[k].name);
      ins_jbuf_puts(b, ",\"type\":");
      ins_jbuf_str(b, a[k].type);
      ins_jbuf_printf(b, ",\"components\":%d}", a[k].comps);
    }
    ins_jbuf_puts(b, "]");
  }
  ins_jbuf_puts(b, "}");
  free(uni);
  free(c);
  free(pc.e);
}

static int cmp_str(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Collects relative paths of .pvd files (sorted), and of insitu_scenes.json files. */
static void walk(const char *root, const char *rel, int depth, char ***list, int *n, int *cap,
                 char ***scenes, int *ns, int *scap) {
  char d[PATH_MAX];
  snprintf(d, sizeof d, "%s%s%s", root, *rel ? "/" : "", rel);
  DIR *dir = opendir(d);
  if (!dir) return;
  struct dirent *de;
  while ((de = readdir(dir))) {
    if (de->d_name[0] == '.') continue;
    char r[PATH_MAX], a[PATH_MAX * 2];
    snprintf(r, sizeof r, "%s%s%s", rel, *rel ? "/" : "", de->d_name);
    snprintf(a, sizeof a, "%s/%s", root, r);
    struct stat st;
    if (lstat(a, &st) != 0) continue;
    size_t L = strlen(de->d_name);
    if (S_ISDIR(st.st_mode)) {
      if (depth < 3) walk(root, r, depth + 1, list, n, cap, scenes, ns, scap);
    } else if (S_ISREG(st.st_mode) && L > 4 && strcmp(de->d_name + L - 4, ".pvd") == 0) {
      if (*n == *cap) {
        int c2 = *cap ? *cap * 2 : 16;
        char **q = realloc(*list, (size_t)c2 * sizeof *q);
        if (!q) continue;
        *list = q;
        *cap = c2;
      }
      char *dup = strdup(r);
      if (dup) (*list)[(*n)++] = dup;
    } else if (S_ISREG(st.st_mode) && strcmp(de->d_name, "insitu_scenes.json") == 0) {
      if (*ns == *scap) {
        int c2 = *scap ? *scap * 2 : 4;
        char **q = realloc(*scenes, (size_t)c2 * sizeof *q);
        if (!q) continue;
        *scenes = q;
        *scap = c2;
      }
      char *dup = strdup(r);
      if (dup) (*scenes)[(*ns)++] = dup;
    }
  }
  closedir(dir);
}

int ivd_index_json(const char *root, char **out, size_t *len) {
  ins_jbuf b = {0};
  char **list = NULL, **scenes = NULL;
  int n = 0, cap = 0, ns = 0, scap = 0;
  walk(root, "", 0, &list, &n, &cap, &scenes, &ns, &scap);
  if (n > 1) qsort(list, (size_t)n, sizeof *list, cmp_str);
  if (ns > 1) qsort(scenes, (size_t)ns, sizeof *scenes, cmp_str);
  ins_jbuf_puts(&b, "{\"version\":1,\"extracts\":[");
  int first = 1;
  for (int i = 0; i < n; i++) list_extract(&b, root, list[i], &first);
  ins_jbuf_puts(&b, "],\n\"scenes\":[");
  for (int i = 0; i < ns; i++) {
    ins_jbuf_puts(&b, i ? "," : "");
    ins_jbuf_str(&b, scenes[i]);
  }
  ins_jbuf_puts(&b, "]}\n");
  for (int i = 0; i < n; i++) free(list[i]);
  for (int i = 0; i < ns; i++) free(scenes[i]);
  free(list);
  free(scenes);
  /* The listing is handed to the HTTP layer, which frees it with free(). */
  char *copy = b.oom ? NULL : malloc(b.n + 1);
  if (copy) memcpy(copy, b.p ? b.p : "", b.n + 1);
  size_t n_out = b.n;
  ins_jbuf_free(&b);
  if (!copy) return -1;
  *out = copy;
  *len = n_out;
  return 0;
}
