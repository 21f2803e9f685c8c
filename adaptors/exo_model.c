/*
 * exo_model.c -- read an Exodus II file into the arrays a solver would hand to
 * the library (see exo_model.h).
 *
 * Choices (documented in docs/exodus_replay.md):
 *  - Element types by case-insensitive prefix: HEX* -> hex8 (first 8 nodes),
 *    TET*, WEDGE*, PYRAMID* -> hex8 with repeated nodes, SHELL*, QUAD* -> quad4,
 *    TRI* -> quad4 with the last node repeated, BAR*, BEAM*, EDGE*, TRUSS*,
 *    ROD* -> beam2 (end nodes).  Other types (SPHERE, NSIDED ...) are skipped.
 *  - Partition: the drawable elements, in file order, are cut into `size`
 *    contiguous ranges; a rank's nodes are the nodes its elements use, in file
 *    order, and their global ids come from the node number map.
 *  - Variables: names ending in _1.._N (N >= 4, all present) are integration
 *    points and are averaged into one value; then _1_1.._3_3 become a symmetric
 *    tensor (off-diagonals averaged), _xx/_yy/_zz/_xy/_yz/_zx (or _xz) a
 *    symmetric tensor, _x/_y/_z and _1/_2/_3 (no _4) a vector.  An element
 *    field is defined on the blocks where the truth table has all its parts.
 */
#include "exo_model.h"
#include "exo_ncheck.h"

#include <ctype.h>
#include <errno.h>
#include <exodusII.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

/* Most nodal (and most element) variables grouped into fields. */
#define EXO_MAX_VARS 10000

static int fail(exo_model *m, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int fail(exo_model *m, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(m->err, sizeof m->err, fmt, ap);
  va_end(ap);
  return -1;
}

/* Failure of an Exodus call: add the library's own message. */
static int exfail(exo_model *m, int code, const char *what) {
  const char *msg = NULL, *func = NULL;
  int err = 0;
  ex_get_err(&msg, &func, &err);
  return fail(m, "%s failed (status %d%s%s%s%s)", what, code, msg && *msg ? ": " : "",
              msg ? msg : "", func && *func ? " in " : "", func ? func : "");
}

#define EXO_TRY(m, call, what)                          \
  do {                                                  \
    int exo__s = (call);                                \
    if (exo__s < 0) return exfail((m), exo__s, (what)); \
  } while (0)

static void *xcalloc(exo_model *m, size_t n, size_t sz, int *ok) {
  void *p = calloc(n ? n : 1, sz);
  if (!p) {
    fail(m, "out of memory (%zu x %zu bytes)", n, sz);
    *ok = 0;
  }
  return p;
}

/* A count n read from the header, of things the file must hold `per` values
 * (of at least 4 bytes) for, that the file is too short to hold: a malformed
 * header, refused before anything is allocated for it. */
static int too_many(exo_model *m, int64_t n, int64_t per, const char *what) {
  if (n >= 0 && per >= 1 && n <= m->max_items / per) return 0;
  fail(m, "the header promises %lld %s, more than a file of %lld bytes can hold: malformed file",
       (long long)n, what, (long long)(m->max_items * 4));
  return 1;
}

static int prefix_ci(const char *s, const char *p) {
  for (; *p; s++, p++)
    if (toupper((unsigned char)*s) != *p) return 0;
  return 1;
}

/* Library type and node pick-list for an Exodus element type string. */
static int map_type(const char *t, int npe, ins_elem_type *it, int *inpe, const int **pick) {
  static const int hex[8] = {0, 1, 2, 3, 4, 5, 6, 7};
  static const int tet[8] = {0, 1, 2, 2, 3, 3, 3, 3};
  static const int wedge[8] = {0, 1, 2, 2, 3, 4, 5, 5};
  static const int pyr[8] = {0, 1, 2, 3, 4, 4, 4, 4};
  static const int quad[4] = {0, 1, 2, 3};
  static const int tri[4] = {0, 1, 2, 2};
  static const struct {
    const char *prefix;
    ins_elem_type type;
    int min_npe, npe;
    const int *pick;
  } table[] = {
      {"HEX", INS_HEX8, 8, 8, hex},     {"TET", INS_HEX8, 4, 8, tet},
      {"WEDGE", INS_HEX8, 6, 8, wedge}, {"PYRA", INS_HEX8, 5, 8, pyr},
      {"SHELL", INS_QUAD4, 4, 4, quad}, {"QUAD", INS_QUAD4, 4, 4, quad},
      {"TRI", INS_QUAD4, 3, 4, tri},    {"BAR", INS_BEAM2, 2, 2, hex},
      {"BEAM", INS_BEAM2, 2, 2, hex},   {"EDGE", INS_BEAM2, 2, 2, hex},
      {"TRUSS", INS_BEAM2, 2, 2, hex},  {"ROD", INS_BEAM2, 2, 2, hex},
  };
  for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
    /* "TRISHELL" is a triangle, "SHELL3" too: decide shells by node count. */
    if (!prefix_ci(t, table[i].prefix)) continue;
    if (table[i].type == INS_QUAD4 && npe == 3) {
      *it = INS_QUAD4, *inpe = 4, *pick = tri;
      return 1;
    }
    if (npe < table[i].min_npe) return 0;
    *it = table[i].type, *inpe = table[i].npe, *pick = table[i].pick;
    return 1;
  }
  return 0;
}

static int read_names(exo_model *m, ex_entity_type type, int n, int len, char ***out) {
  int ok = 1;
  char **names = xcalloc(m, (size_t)n, sizeof *names, &ok);
  if (!ok) return -1;
  *out = names;
  for (int i = 0; i < n; i++) {
    names[i] = xcalloc(m, (size_t)len + 1, 1, &ok);
    if (!ok) return -1;
  }
  if (n > 0) EXO_TRY(m, ex_get_variable_names(m->exoid, type, n, names), "reading variable names");
  for (int i = 0; i < n; i++) {
    size_t l = strlen(names[i]);
    while (l > 0 && isspace((unsigned char)names[i][l - 1])) names[i][--l] = '\0';
  }
  return 0;
}

/* ------------------------------------------------------------ grouping */

/* An intermediate "item": a name made of one variable or the average of its
 * integration-point variables. */
typedef struct item {
  char *name;
  int nterm;
  exo_term *term;
  int nip;
  int used;
} item;

static int find_item(item *it, int n, const char *name) {
  for (int i = 0; i < n; i++)
    if (!it[i].used && strcmp(it[i].name, name) == 0) return i;
  return -1;
}

static int find_name(char **names, int n, const char *name) {
  for (int i = 0; i < n; i++)
    if (strcmp(names[i], name) == 0) return i;
  return -1;
}

/* Trailing "_<digits>": returns the integer and the base length, or -1. */
static long trailing_index(const char *s, size_t *base_len) {
  size_t l = strlen(s), i = l;
  while (i > 0 && isdigit((unsigned char)s[i - 1])) i--;
  if (i == l || i < 2 || s[i - 1] != '_' || l - i > 6) return -1;
  *base_len = i - 1;
  return strtol(s + i, NULL, 10);
}

static void free_items(item *it, int n) {
  if (!it) return;
  for (int i = 0; i < n; i++) {
    free(it[i].name);
    free(it[i].term);
  }
  free(it);
}

/* Items: integration points averaged, the rest one variable each. */
static int make_items(exo_model *m, char **names, int nv, item **out, int *nout) {
  int ok = 1, n = 0;
  item *it = xcalloc(m, (size_t)nv, sizeof *it, &ok);
  int *taken = xcalloc(m, (size_t)nv, sizeof *taken, &ok);
  char *base = xcalloc(m, 512, 1, &ok);
  if (!ok) goto done;
  for (int i = 0; i < nv && ok; i++) {
    if (taken[i]) continue;
    size_t bl;
    long q = trailing_index(names[i], &bl);
    int npts = 0;
    if (q >= 1 && bl < 400) {
      memcpy(base, names[i], bl);
      base[bl] = '\0';
      /* Count members base_1..base_N; all of 1..N must be there exactly once. */
      int cnt = 0;
      long maxq = 0;
      for (int j = 0; j < nv; j++) {
        size_t bj;
        long qj = trailing_index(names[j], &bj);
        if (qj >= 1 && bj == bl && strncmp(names[j], base, bl) == 0) {
          cnt++;
          if (qj > maxq) maxq = qj;
        }
      }
      if (cnt >= 4 && cnt <= 27 && maxq == cnt && find_name(names, nv, base) < 0) npts = cnt;
    }
    it[n].name = strdup(npts ? base : names[i]);
    it[n].term = xcalloc(m, (size_t)(npts ? npts : 1), sizeof(exo_term), &ok);
    if (!it[n].name || !ok) {
      ok = 0;
      fail(m, "out of memory");
      n++;
      break;
    }
    if (npts) {
      for (int j = 0; j < nv; j++) {
        size_t bj;
        long qj = trailing_index(names[j], &bj);
        if (qj >= 1 && bj == strlen(base) && strncmp(names[j], base, bj) == 0) {
          it[n].term[qj - 1].var = j + 1;
          it[n].term[qj - 1].w = 1.0 / npts;
          taken[j] = 1;
        }
      }
      it[n].nterm = npts;
      it[n].nip = npts;
    } else {
      it[n].term[0].var = i + 1;
      it[n].term[0].w = 1.0;
      it[n].nterm = 1;
      it[n].nip = 1;
      taken[i] = 1;
    }
    n++;
  }
done:
  free(taken);
  free(base);
  *out = it;
  *nout = n;
  return ok ? 0 : -1;
}

/* Add item terms (scaled by w) to component c of group g. */
static int add_terms(exo_model *m, exo_group *g, int c, const item *it, double w) {
  exo_term *t = realloc(g->term[c], (size_t)(g->nterm[c] + it->nterm) * sizeof *t);
  if (!t) return fail(m, "out of memory");
  g->term[c] = t;
  for (int k = 0; k < it->nterm; k++) {
    t[g->nterm[c] + k].var = it->term[k].var;
    t[g->nterm[c] + k].w = it->term[k].w * w;
  }
  g->nterm[c] += it->nterm;
  if (it->nip > g->nip) g->nip = it->nip;
  return 0;
}

static int name_taken(const exo_group *g, int ng, const char *name) {
  for (int i = 0; i < ng; i++)
    if (strcmp(g[i].name, name) == 0) return 1;
  return 0;
}

/* Build groups from items.  `other`/`nother`: groups of the other association
 * (names must not clash: an element field named like a nodal one gets "_elem"). */
static int make_groups(exo_model *m, item *it, int ni, int num_dim, const exo_group *other,
                       int nother, exo_group **out, int *nout) {
  static const char *t9[6][2] = {{"_1_1", NULL},   {"_2_2", NULL},   {"_3_3", NULL},
                                 {"_1_2", "_2_1"}, {"_2_3", "_3_2"}, {"_1_3", "_3_1"}};
  static const char *t6[6] = {"_xx", "_yy", "_zz", "_xy", "_yz", "_zx"};
  static const char *vx[3] = {"_x", "_y", "_z"};
  static const char *v1[3] = {"_1", "_2", "_3"};
  int ok = 1, ng = 0;
  exo_group *g = xcalloc(m, (size_t)ni, sizeof *g, &ok);
  *out = g;
  *nout = 0;
  if (!ok) return -1;
  /* flat row-major 3x3 (Albany/LCM): 1 2 3 / 4 5 6 / 7 8 9 */
  static const char *f9[6][2] = {{"_1", NULL}, {"_5", NULL}, {"_9", NULL},
                                 {"_2", "_4"}, {"_6", "_8"}, {"_3", "_7"}};
  static const char *const suffixes[6] = {"_1_1", "_1", "_xx", "_x", "_1", ""};
  char buf[EXO_NAME_MAX + 16];
  for (int pass = 0; pass < 6; pass++) {
    for (int i = 0; i < ni; i++) {
      if (it[i].used) continue;
      const char *nm = it[i].name;
      size_t l = strlen(nm);
      size_t sl = strlen(suffixes[pass]);
      if (l <= sl || strcmp(nm + l - sl, suffixes[pass]) != 0) continue;
      char base[EXO_NAME_MAX];
      if (l - sl >= EXO_NAME_MAX) {
        if (pass == 5) m->n_long_names++; /* too long for the library: skipped */
        continue;
      }
      memcpy(base, nm, l - sl);
      base[l - sl] = '\0';
      int idx[6][2], ncomp = 0, kind = 1;
      for (int c = 0; c < 6; c++) idx[c][0] = idx[c][1] = -1;
      if (pass == 0 || pass == 1) {
        ncomp = 6, kind = INS_SYMTENSOR;
        for (int c = 0; c < 6; c++)
          for (int k = 0; k < 2; k++) {
            const char *suf = pass == 0 ? t9[c][k] : f9[c][k];
            if (!suf) continue;
            snprintf(buf, sizeof buf, "%s%s", base, suf);
            if ((idx[c][k] = find_item(it, ni, buf)) < 0) ncomp = 0;
          }
        if (pass == 1) {
          snprintf(buf, sizeof buf, "%s_10", base);
          if (find_item(it, ni, buf) >= 0) ncomp = 0;
        }
      } else if (pass == 2) {
        ncomp = 6, kind = INS_SYMTENSOR;
        for (int c = 0; c < 6; c++) {
          snprintf(buf, sizeof buf, "%s%s", base, t6[c]);
          idx[c][0] = find_item(it, ni, buf);
          if (idx[c][0] < 0 && c == 5) {
            snprintf(buf, sizeof buf, "%s_xz", base);
            idx[c][0] = find_item(it, ni, buf);
          }
          if (idx[c][0] < 0) ncomp = 0;
        }
      } else if (pass == 3 || pass == 4) {
        ncomp = 3, kind = INS_VECTOR;
        for (int c = 0; c < 3; c++) {
          snprintf(buf, sizeof buf, "%s%s", base, pass == 3 ? vx[c] : v1[c]);
          idx[c][0] = find_item(it, ni, buf);
        }
        if (idx[0][0] < 0 || idx[1][0] < 0)
          ncomp = 0;
        else if (idx[2][0] < 0 && !(pass == 3 && num_dim == 2))
          ncomp = 0;
        if (pass == 4) {
          snprintf(buf, sizeof buf, "%s_4", base);
          if (find_item(it, ni, buf) >= 0) ncomp = 0;
        }
      } else {
        ncomp = 1, kind = INS_SCALAR;
        idx[0][0] = i;
      }
      if (ncomp == 0) continue;
      /* A base name that is itself a variable keeps the components apart. */
      if (pass < 5 && (find_item(it, ni, base) >= 0 || name_taken(g, ng, base))) continue;
      exo_group *gr = &g[ng];
      memset(gr, 0, sizeof *gr);
      snprintf(gr->name, sizeof gr->name, "%s", base);
      if (name_taken(other, nother, gr->name)) {
        if (strlen(base) + 5 >= EXO_NAME_MAX) continue;
        memcpy(gr->name + strlen(base), "_elem", 6);
      }
      gr->kind = (ins_field_kind)kind;
      gr->nip = 1;
      for (int c = 0; c < ncomp && ok; c++)
        for (int k = 0; k < 2 && ok; k++)
          if (idx[c][k] >= 0)
            ok = add_terms(m, gr, c, &it[idx[c][k]], idx[c][1] >= 0 ? 0.5 : 1.0) == 0;
      for (int c = 0; c < ncomp; c++)
        for (int k = 0; k < 2; k++)
          if (idx[c][k] >= 0) it[idx[c][k]].used = 1;
      ng++;
      *nout = ng;
      if (!ok) return -1;
    }
  }
  return 0;
}

static int group_defined(const exo_model *m, const exo_group *g, int b) {
  for (int c = 0; c < (int)g->kind; c++)
    for (int k = 0; k < g->nterm[c]; k++)
      if (!m->truth[b * m->n_elem_vars + g->term[c][k].var - 1]) return 0;
  return 1;
}

/* ------------------------------------------------------------ open */

static int read_blocks(exo_model *m, int nblk) {
  int ok = 1;
  if (too_many(m, nblk, 1, "element blocks")) return -1;
  int *ids = xcalloc(m, (size_t)nblk, sizeof *ids, &ok);
  m->blocks = xcalloc(m, (size_t)nblk, sizeof *m->blocks, &ok);
  if (!ok) {
    free(ids);
    return -1;
  }
  m->n_blocks = nblk;
  int st = nblk > 0 ? ex_get_ids(m->exoid, EX_ELEM_BLOCK, ids) : 0;
  if (st < 0) {
    free(ids);
    return exfail(m, st, "reading element block ids");
  }
  int64_t off = 0;
  for (int b = 0; b < nblk; b++) {
    exo_block *bl = &m->blocks[b];
    int ne = 0, npe = 0, nedge = 0, nface = 0, nattr = 0;
    bl->id = ids[b];
    st = ex_get_block(m->exoid, EX_ELEM_BLOCK, ids[b], bl->type, &ne, &npe, &nedge, &nface, &nattr);
    if (st < 0) {
      free(ids);
      return exfail(m, st, "reading an element block");
    }
    if (ne < 0 || npe < 0) {
      free(ids);
      return fail(m, "element block %lld has %d elements of %d nodes: malformed file",
                  (long long)bl->id, ne, npe);
    }
    if (too_many(m, (int64_t)ne * (npe ? npe : 1), 1, "connectivity entries")) {
      free(ids);
      return -1;
    }
    bl->n_file = ne;
    bl->npe_file = npe;
    bl->file_offset = off;
    off += ne;
    const int *pick;
    bl->supported = ne > 0 && map_type(bl->type, npe, &bl->itype, &bl->npe, &pick);
    /* Names may be as long as the file's name length (up to 255). */
    char name[256 + 8] = "";
    if (ex_get_name(m->exoid, EX_ELEM_BLOCK, ids[b], name) < 0) name[0] = '\0';
    /* Names longer than the block name field are cut (intended). */
    name[sizeof bl->name - 1] = '\0';
    memcpy(bl->name, name, sizeof bl->name);
  }
  free(ids);
  if (off != m->n_elem_file)
    return fail(m, "element blocks hold %lld elements but the file declares %lld: malformed file",
                (long long)off, (long long)m->n_elem_file);
  return 0;
}

static int cmp_i64(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return (x > y) - (x < y);
}

/* Elements of the drawable blocks split over ranks; local nodes. */
static int partition(exo_model *m) {
  int ok = 1;
  int64_t total = 0;
  for (int b = 0; b < m->n_blocks; b++)
    if (m->blocks[b].supported) total += m->blocks[b].n_file;
  int64_t lo = total * m->rank / m->size, hi = total * (m->rank + 1) / m->size;
  int64_t *node_local = xcalloc(m, (size_t)m->n_nodes_file, sizeof *node_local, &ok);
  int *fconn = NULL;
  int *emap = xcalloc(m, (size_t)m->n_elem_file, sizeof *emap, &ok);
  int *nmap = xcalloc(m, (size_t)m->n_nodes_file, sizeof *nmap, &ok);
  double *fx = xcalloc(m, (size_t)m->n_nodes_file, sizeof *fx, &ok);
  double *fy = xcalloc(m, (size_t)m->n_nodes_file, sizeof *fy, &ok);
  double *fz = xcalloc(m, (size_t)m->n_nodes_file, sizeof *fz, &ok);
  int rc = -1;
  if (!ok) goto done;
  int st;
  if (m->n_elem_file > 0 && (st = ex_get_id_map(m->exoid, EX_ELEM_MAP, emap)) < 0) {
    exfail(m, st, "reading the element number map");
    goto done;
  }
  if (m->n_nodes_file > 0 && (st = ex_get_id_map(m->exoid, EX_NODE_MAP, nmap)) < 0) {
    exfail(m, st, "reading the node number map");
    goto done;
  }
  if (m->n_nodes_file > 0 && (st = ex_get_coord(m->exoid, fx, m->num_dim > 1 ? fy : NULL,
                                                m->num_dim > 2 ? fz : NULL)) < 0) {
    exfail(m, st, "reading the node coordinates");
    goto done;
  }
  int64_t pos = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    exo_block *bl = &m->blocks[b];
    if (!bl->supported) continue;
    int64_t a = lo > pos ? lo - pos : 0, e = hi - pos < bl->n_file ? hi - pos : bl->n_file;
    pos += bl->n_file;
    bl->first = a;
    bl->n = e > a ? e - a : 0;
    bl->conn = xcalloc(m, (size_t)(bl->n * bl->npe), sizeof *bl->conn, &ok);
    bl->gid = xcalloc(m, (size_t)bl->n, sizeof *bl->gid, &ok);
    bl->active = xcalloc(m, (size_t)bl->n, 1, &ok);
    free(fconn);
    fconn = xcalloc(m, (size_t)(bl->n * bl->npe_file), sizeof *fconn, &ok);
    if (!ok) goto done;
    if (bl->n == 0) continue;
    st = ex_get_n_conn(m->exoid, EX_ELEM_BLOCK, bl->id, bl->first + 1, bl->n, fconn, NULL, NULL);
    if (st < 0) {
      exfail(m, st, "reading element connectivity");
      goto done;
    }
    ins_elem_type t;
    int npe;
    const int *pick;
    map_type(bl->type, bl->npe_file, &t, &npe, &pick);
    for (int64_t k = 0; k < bl->n; k++) {
      bl->gid[k] = emap[bl->file_offset + bl->first + k];
      bl->active[k] = 1;
      for (int j = 0; j < bl->npe_file; j++) {
        int v = fconn[k * bl->npe_file + j];
        if (v < 1 || v > m->n_nodes_file) {
          fail(m, "element %lld of block %lld uses node %d, outside 1..%lld: malformed file",
               (long long)(bl->first + k + 1), (long long)bl->id, v, (long long)m->n_nodes_file);
          goto done;
        }
      }
      for (int j = 0; j < bl->npe; j++) {
        int v = fconn[k * bl->npe_file + pick[j]] - 1;
        bl->conn[k * bl->npe + j] = v;
        node_local[v] = 1;
      }
    }
  }
  /* Local nodes in file order. */
  m->n_nodes = 0;
  for (int64_t i = 0; i < m->n_nodes_file; i++) node_local[i] = node_local[i] ? m->n_nodes++ : -1;
  m->x = xcalloc(m, (size_t)m->n_nodes, sizeof *m->x, &ok);
  m->y = xcalloc(m, (size_t)m->n_nodes, sizeof *m->y, &ok);
  m->z = xcalloc(m, (size_t)m->n_nodes, sizeof *m->z, &ok);
  m->node_gid = xcalloc(m, (size_t)m->n_nodes, sizeof *m->node_gid, &ok);
  m->node_file = xcalloc(m, (size_t)m->n_nodes, sizeof *m->node_file, &ok);
  if (!ok) goto done;
  for (int64_t i = 0; i < m->n_nodes_file; i++) {
    int64_t l = node_local[i];
    if (l < 0) continue;
    m->x[l] = fx[i], m->y[l] = fy[i], m->z[l] = fz[i];
    m->node_gid[l] = nmap[i];
    m->node_file[l] = i;
  }
  for (int b = 0; b < m->n_blocks; b++) {
    exo_block *bl = &m->blocks[b];
    for (int64_t k = 0; bl->supported && k < bl->n * bl->npe; k++)
      bl->conn[k] = node_local[bl->conn[k]];
  }
  /* The number maps must be one-to-one (global node ids identify shared
   * nodes across ranks); fall back to the file position when they are not. */
  int dup = 0;
  for (int pass = 0; pass < 2; pass++) {
    int64_t n = pass == 0 ? m->n_nodes_file : m->n_elem_file;
    const int *map = pass == 0 ? nmap : emap;
    int64_t *copy = xcalloc(m, (size_t)n, sizeof *copy, &ok);
    if (!ok) goto done;
    for (int64_t i = 0; i < n; i++) copy[i] = map[i];
    qsort(copy, (size_t)n, sizeof *copy, cmp_i64);
    dup = 0;
    for (int64_t i = 1; i < n; i++)
      if (copy[i] == copy[i - 1]) dup = 1;
    free(copy);
    if (!dup) continue;
    if (pass == 0)
      for (int64_t l = 0; l < m->n_nodes; l++) m->node_gid[l] = m->node_file[l] + 1;
    else
      for (int b = 0; b < m->n_blocks; b++)
        for (int64_t k = 0; m->blocks[b].supported && k < m->blocks[b].n; k++)
          m->blocks[b].gid[k] = m->blocks[b].file_offset + m->blocks[b].first + k + 1;
  }
  rc = 0;
done:
  free(node_local);
  free(fconn);
  free(emap);
  free(nmap);
  free(fx);
  free(fy);
  free(fz);
  return rc;
}

static int alloc_values(exo_model *m) {
  int ok = 1;
  int64_t need = m->n_nodes_file;
  for (int b = 0; b < m->n_blocks; b++)
    if (m->blocks[b].n > need) need = m->blocks[b].n;
  m->scratch = xcalloc(m, (size_t)need, sizeof *m->scratch, &ok);
  m->scratch_n = need;
  for (int i = 0; i < m->n_nod_groups && ok; i++) {
    exo_group *g = &m->nod_groups[i];
    g->nodal = xcalloc(m, (size_t)(m->n_nodes * g->kind), sizeof *g->nodal, &ok);
  }
  for (int i = 0; i < m->n_elem_groups && ok; i++) {
    exo_group *g = &m->elem_groups[i];
    g->elem = xcalloc(m, (size_t)m->n_blocks, sizeof *g->elem, &ok);
    for (int b = 0; b < m->n_blocks && ok; b++)
      if (m->blocks[b].supported && group_defined(m, g, b))
        g->elem[b] = xcalloc(m, (size_t)(m->blocks[b].n * g->kind), sizeof(double), &ok);
  }
  return ok ? 0 : -1;
}

int exo_model_open(exo_model *m, const char *path, int rank, int size, const char *death_name) {
  memset(m, 0, sizeof *m);
  m->exoid = -1;
  m->rank = rank;
  m->size = size;
  /* Never let the Exodus library print or exit on our behalf. */
  ex_opts(0);
  int cpu_ws = 8, io_ws = 0;
  float version = 0.0f;
  FILE *probe = fopen(path, "rb");
  if (!probe) return fail(m, "%s: cannot open: %s", path, strerror(errno));
  fclose(probe);
  long long bytes = 0;
  int classic = exo_nc_check_size(path, m->err, sizeof m->err, &bytes);
  if (classic < 0 || exo_nc_check_layout(path, m->err, sizeof m->err) < 0) return -1;
  /* A classic netCDF file stores every value it declares (at least 4 bytes
   * each): no count in its header can exceed its size / 4.  netCDF-4 (HDF5)
   * files may compress, so only an overflow bound applies to them. */
  m->max_items = classic == 0 ? (int64_t)(bytes / 4) : INT32_MAX;
  m->exoid = ex_open(path, EX_READ, &cpu_ws, &io_ws, &version);
  if (m->exoid < 0) {
    int code = m->exoid;
    m->exoid = -1;
    const char *msg = NULL, *func = NULL;
    int err = 0;
    ex_get_err(&msg, &func, &err);
    return fail(m, "%s: not a readable Exodus II file (ex_open status %d%s%.300s)", path, code,
                msg && *msg ? ": " : "", msg ? msg : "");
  }
  int len = (int)ex_inquire_int(m->exoid, EX_INQ_DB_MAX_USED_NAME_LENGTH);
  if (len < 32) len = 32;
  if (len > 255) len = 255;
  EXO_TRY(m, ex_set_max_name_length(m->exoid, len), "setting the name length");
  char title[MAX_LINE_LENGTH + 1];
  int ndim = 0, nn = 0, ne = 0, nblk = 0, nns = 0, nss = 0;
  EXO_TRY(m, ex_get_init(m->exoid, title, &ndim, &nn, &ne, &nblk, &nns, &nss), "ex_get_init");
  if (ndim < 1 || ndim > 3 || nn < 0 || ne < 0 || nblk < 0)
    return fail(m, "%s: header has num_dim %d, %d nodes, %d elements, %d blocks: malformed file",
                path, ndim, nn, ne, nblk);
  if (too_many(m, nn, ndim, "nodes") || too_many(m, ne, 1, "elements"))
    return -1;
  m->num_dim = ndim;
  m->n_nodes_file = nn;
  m->n_elem_file = ne;
  if (read_blocks(m, nblk) < 0 || partition(m) < 0) return -1;

  int nt = (int)ex_inquire_int(m->exoid, EX_INQ_TIME);
  if (nt < 0) return fail(m, "%s: cannot read the number of time steps", path);
  if (too_many(m, nt, 1, "time steps")) return -1;
  m->n_steps = nt;
  int ok = 1;
  m->times = xcalloc(m, (size_t)nt, sizeof *m->times, &ok);
  if (!ok) return -1;
  if (nt > 0) EXO_TRY(m, ex_get_all_times(m->exoid, m->times), "reading the time values");

  if (nt > 0) {
    EXO_TRY(m, ex_get_variable_param(m->exoid, EX_NODAL, &m->n_nod_vars),
            "reading nodal variables");
    EXO_TRY(m, ex_get_variable_param(m->exoid, EX_ELEM_BLOCK, &m->n_elem_vars),
            "reading element variables");
    if (too_many(m, m->n_nod_vars, 1, "nodal variables") ||
        too_many(m, m->n_elem_vars, 1, "element variables"))
      return -1;
    /* Grouping the variables into fields compares names pairwise (4000
     * variables: 0.8 s; 40000 would take about a minute). */
    if (m->n_nod_vars > EXO_MAX_VARS || m->n_elem_vars > EXO_MAX_VARS)
      return fail(m, "%s: %d nodal and %d element variables: the replay groups at most %d of each",
                  path, m->n_nod_vars, m->n_elem_vars, EXO_MAX_VARS);
    /* The truth table is read (or, when the file has none, made by the
     * library by looking up every block's every variable) in full. */
    if (too_many(m, (int64_t)m->n_blocks * m->n_elem_vars, 1,
                 "truth-table entries (element blocks x element variables)"))
      return -1;
  }
  if (read_names(m, EX_NODAL, m->n_nod_vars, len, &m->nod_names) < 0 ||
      read_names(m, EX_ELEM_BLOCK, m->n_elem_vars, len, &m->elem_names) < 0)
    return -1;
  m->truth = xcalloc(m, (size_t)m->n_blocks * (size_t)m->n_elem_vars, sizeof *m->truth, &ok);
  if (!ok) return -1;
  if (m->n_blocks > 0 && m->n_elem_vars > 0)
    EXO_TRY(m, ex_get_truth_table(m->exoid, EX_ELEM_BLOCK, m->n_blocks, m->n_elem_vars, m->truth),
            "reading the element variable truth table");

  item *it = NULL;
  int ni = 0;
  int rc = make_items(m, m->nod_names, m->n_nod_vars, &it, &ni);
  if (rc == 0) rc = make_groups(m, it, ni, m->num_dim, NULL, 0, &m->nod_groups, &m->n_nod_groups);
  free_items(it, ni);
  it = NULL;
  if (rc == 0) rc = make_items(m, m->elem_names, m->n_elem_vars, &it, &ni);
  if (rc == 0)
    rc = make_groups(m, it, ni, m->num_dim, m->nod_groups, m->n_nod_groups, &m->elem_groups,
                     &m->n_elem_groups);
  free_items(it, ni);
  if (rc < 0) return -1;

  if (death_name) {
    for (int v = 0; v < m->n_elem_vars && !m->death_var; v++)
      if (strcasecmp(m->elem_names[v], death_name) == 0) m->death_var = v + 1;
    if (!m->death_var)
      return fail(m, "%s: --death %s: no element variable of that name in the file", path,
                  death_name);
    for (int b = 0; b < m->n_blocks; b++)
      m->blocks[b].has_death =
          m->blocks[b].supported && m->truth[b * m->n_elem_vars + m->death_var - 1];
  }
  return alloc_values(m);
}

int exo_model_read_step(exo_model *m, int step) {
  if (step < 1 || step > m->n_steps)
    return fail(m, "step %d is outside the file's steps 1..%d", step, m->n_steps);
  /* Nodal values: read the file range that covers this rank's nodes. */
  int64_t nlo = m->n_nodes ? m->node_file[0] : 0;
  int64_t ncount = m->n_nodes ? m->node_file[m->n_nodes - 1] - nlo + 1 : 0;
  for (int i = 0; i < m->n_nod_groups; i++) {
    exo_group *g = &m->nod_groups[i];
    for (int64_t k = 0; k < m->n_nodes * g->kind; k++) g->nodal[k] = 0.0;
    for (int c = 0; c < (int)g->kind; c++)
      for (int t = 0; t < g->nterm[c] && ncount > 0; t++) {
        const exo_term *tm = &g->term[c][t];
        int st =
            ex_get_partial_var(m->exoid, step, EX_NODAL, tm->var, 1, nlo + 1, ncount, m->scratch);
        if (st < 0) {
          char what[200];
          snprintf(what, sizeof what, "reading nodal variable '%s' at step %d",
                   m->nod_names[tm->var - 1], step);
          return exfail(m, st, what);
        }
        for (int64_t l = 0; l < m->n_nodes; l++)
          g->nodal[l * g->kind + c] += tm->w * m->scratch[m->node_file[l] - nlo];
      }
  }
  for (int b = 0; b < m->n_blocks; b++) {
    exo_block *bl = &m->blocks[b];
    if (!bl->supported || bl->n == 0) continue;
    for (int i = 0; i < m->n_elem_groups; i++) {
      exo_group *g = &m->elem_groups[i];
      double *out = g->elem[b];
      if (!out) continue;
      for (int64_t k = 0; k < bl->n * g->kind; k++) out[k] = 0.0;
      for (int c = 0; c < (int)g->kind; c++)
        for (int t = 0; t < g->nterm[c]; t++) {
          const exo_term *tm = &g->term[c][t];
          int st = ex_get_partial_var(m->exoid, step, EX_ELEM_BLOCK, tm->var, bl->id, bl->first + 1,
                                      bl->n, m->scratch);
          if (st < 0) {
            char what[200];
            snprintf(what, sizeof what, "reading element variable '%s' of block %lld at step %d",
                     m->elem_names[tm->var - 1], (long long)bl->id, step);
            return exfail(m, st, what);
          }
          for (int64_t k = 0; k < bl->n; k++) out[k * g->kind + c] += tm->w * m->scratch[k];
        }
    }
    if (bl->has_death) {
      int st = ex_get_partial_var(m->exoid, step, EX_ELEM_BLOCK, m->death_var, bl->id,
                                  bl->first + 1, bl->n, m->scratch);
      if (st < 0) return exfail(m, st, "reading the death variable");
      /* 1 = dead; anything at or above one half counts as dead. */
      for (int64_t k = 0; k < bl->n; k++) bl->active[k] = !(m->scratch[k] >= 0.5);
    }
  }
  return 0;
}

static const char *kind_name(ins_field_kind k) {
  return k == INS_SCALAR ? "scalar" : k == INS_VECTOR ? "vector" : "symtensor";
}

static void print_groups(const exo_model *m, const exo_group *g, int n, char **names, FILE *out) {
  for (int i = 0; i < n; i++) {
    fprintf(out, "  %-32s %-9s", g[i].name, kind_name(g[i].kind));
    if (g[i].nip > 1) fprintf(out, " (mean of %d integration points)", g[i].nip);
    fprintf(out, " from");
    for (int c = 0; c < (int)g[i].kind; c++)
      for (int t = 0; t < g[i].nterm[c] && t < 2; t++)
        fprintf(out, " %s%s", names[g[i].term[c][t].var - 1],
                t == 1 && g[i].nterm[c] > 2 ? "..." : "");
    if (g[i].elem) {
      fprintf(out, " on blocks");
      for (int b = 0; b < m->n_blocks; b++)
        if (g[i].elem[b] || (m->blocks[b].supported && group_defined(m, &g[i], b)))
          fprintf(out, " %lld", (long long)m->blocks[b].id);
    }
    fprintf(out, "\n");
  }
}

void exo_model_print(const exo_model *m, FILE *out) {
  fprintf(out, "nodes %lld, elements %lld, dimensions %d, time steps %d\n",
          (long long)m->n_nodes_file, (long long)m->n_elem_file, m->num_dim, m->n_steps);
  for (int b = 0; b < m->n_blocks; b++) {
    const exo_block *bl = &m->blocks[b];
    fprintf(out, "block %lld '%s': %lld x %s (%d nodes)%s\n", (long long)bl->id, bl->name,
            (long long)bl->n_file, bl->type, bl->npe_file,
            bl->supported ? ""
            : bl->n_file  ? " -- not drawable, skipped"
                          : "");
  }
  if (m->n_steps > 0) fprintf(out, "times %.9g .. %.9g\n", m->times[0], m->times[m->n_steps - 1]);
  fprintf(out, "nodal fields (%d from %d variables):\n", m->n_nod_groups, m->n_nod_vars);
  print_groups(m, m->nod_groups, m->n_nod_groups, m->nod_names, out);
  fprintf(out, "element fields (%d from %d variables):\n", m->n_elem_groups, m->n_elem_vars);
  print_groups(m, m->elem_groups, m->n_elem_groups, m->elem_names, out);
}

static void free_groups(exo_group *g, int n, int nblk) {
  if (!g) return;
  for (int i = 0; i < n; i++) {
    for (int c = 0; c < 6; c++) free(g[i].term[c]);
    free(g[i].nodal);
    if (g[i].elem)
      for (int b = 0; b < nblk; b++) free(g[i].elem[b]);
    free(g[i].elem);
  }
  free(g);
}

void exo_model_close(exo_model *m) {
  if (m->exoid >= 0) ex_close(m->exoid);
  m->exoid = -1;
  for (int b = 0; b < m->n_blocks && m->blocks; b++) {
    free(m->blocks[b].conn);
    free(m->blocks[b].gid);
    free(m->blocks[b].active);
  }
  free(m->blocks);
  free(m->x);
  free(m->y);
  free(m->z);
  free(m->node_gid);
  free(m->node_file);
  free(m->times);
  for (int i = 0; i < m->n_nod_vars && m->nod_names; i++) free(m->nod_names[i]);
  for (int i = 0; i < m->n_elem_vars && m->elem_names; i++) free(m->elem_names[i]);
  free(m->nod_names);
  free(m->elem_names);
  free(m->truth);
  free_groups(m->nod_groups, m->n_nod_groups, m->n_blocks);
  free_groups(m->elem_groups, m->n_elem_groups, m->n_blocks);
  free(m->scratch);
  memset(m, 0, sizeof *m);
  m->exoid = -1;
}
