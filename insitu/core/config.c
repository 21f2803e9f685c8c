/*
 * config.c -- the YAML config file as a tree of positioned nodes.
 *
 * libyaml's event API feeds a small builder: each scalar, sequence and map
 * becomes an ins_cfg_node that remembers its 1-based line and column (libyaml
 * marks are 0-based) and, for map entries, those of its key.  Nodes are
 * attached to their parent as soon as they exist, so a failure at any point
 * (syntax error, allocation failure) frees everything by freeing the root.
 *
 * There is no central schema: each module reads its own keys with the getters
 * below, which mark them used, and ins_cfg_check_unused() then reports the
 * first key nobody asked for.  To make "did you mean" useful for the common
 * typo (the user wrote `feature_angel`, the getter asked for the absent
 * `feature_angle`), a getter that misses a key records it in the hint of the
 * closest unused sibling; that costs no allocation.
 *
 * Only one document per file; anchors and aliases are rejected (a config that
 * needs them is better written out), and nesting is limited to CFG_MAX_DEPTH
 * so that the recursive walks below stay shallow whatever the input.  The
 * size of the tree is bounded too: at most CFG_MAX_KEYS keys in one map (the
 * duplicate-key check is quadratic: 40000 keys took 4.7 s) and CFG_MAX_NODES
 * nodes in all (a list of 4 million numbers, 8 MB of text, made 457 MB of
 * nodes).
 */
#include "alloc.h"
#include "config.h"

#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <strings.h>
#include <yaml.h>

#define CFG_MAX_DEPTH 64
#define CFG_MAX_KEYS 4096
#define CFG_MAX_NODES (1 << 16)
#define CFG_MAX_FILE (64L << 20)

/* ---------------------------------------------------------------- errors */

static const char *cfg_file(const ins_cfg *cfg) {
  return cfg && cfg->file[0] ? cfg->file : "<config>";
}

static size_t path_append(const ins_cfg_node *n, char *buf, size_t len, size_t pos) {
  int w;
  if (!n || !n->parent) return pos;
  pos = path_append(n->parent, buf, len, pos);
  if (pos >= len) return pos;
  if (n->index >= 0)
    w = snprintf(buf + pos, len - pos, "[%d]", n->index);
  else
    w = snprintf(buf + pos, len - pos, "%s%s", pos > 0 ? "." : "", n->key ? n->key : "");
  return w < 0 ? len : pos + (size_t)w;
}

void ins_cfg_path(const ins_cfg_node *n, char *buf, size_t len) {
  if (!buf || len == 0) return;
  buf[0] = '\0';
  path_append(n, buf, len, 0);
}

static ins_status cfg_verror_at(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, int line,
                                int col, const char *fmt, va_list ap) {
  char msg[768], path[256];
  vsnprintf(msg, sizeof msg, fmt, ap);
  ins_cfg_path(n, path, sizeof path);
  if (!n) return INS_ERR(e, INS_ERR_CONFIG, "%s: %s", cfg_file(cfg), msg);
  if (!path[0])
    return INS_ERR(e, INS_ERR_CONFIG, "%s:%d:%d: %s", cfg_file(cfg), line, col, msg);
  return INS_ERR(e, INS_ERR_CONFIG, "%s:%d:%d: %s: %s", cfg_file(cfg), line, col, path, msg);
}

#if defined(__GNUC__)
__attribute__((format(printf, 6, 7)))
#endif
static ins_status
cfg_error_at(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, int line, int col,
             const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  ins_status st = cfg_verror_at(e, cfg, n, line, col, fmt, ap);
  va_end(ap);
  return st;
}

ins_status ins_cfg_error(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, const char *fmt,
                         ...) {
  va_list ap;
  va_start(ap, fmt);
  ins_status st = cfg_verror_at(e, cfg, n, n ? n->line : 0, n ? n->col : 0, fmt, ap);
  va_end(ap);
  return st;
}

ins_status ins_cfg_error_col(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, int offset,
                             const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  int col = n ? n->col + (n->quoted ? 1 : 0) + offset : 0;
  ins_status st = cfg_verror_at(e, cfg, n, n ? n->line : 0, col, fmt, ap);
  va_end(ap);
  return st;
}

/* The user's text for a message: quoted, control characters escaped, long
 * values cut. */
static const char *quote(const char *s, char *buf, size_t len) {
  size_t o = 0;
  buf[o++] = '"';
  for (; *s && o + 8 < len; s++) {
    unsigned char c = (unsigned char)*s;
    if (c < 0x20 || c == 0x7f) o += (size_t)snprintf(buf + o, len - o, "\\x%02x", c);
    else if (c == '"' || c == '\\') { buf[o++] = '\\'; buf[o++] = (char)c; }
    else buf[o++] = (char)c;
  }
  if (*s) { memcpy(buf + o, "...", 3); o += 3; }
  buf[o++] = '"';
  buf[o] = '\0';
  return buf;
}

static const char *kind_name(ins_cfg_kind k) {
  return k == INS_CFG_MAP ? "a map" : k == INS_CFG_SEQ ? "a sequence" : "a scalar";
}

/* ---------------------------------------------------------------- tree */

static void node_free(ins_cfg_node *n) {
  if (!n) return;
  for (int i = 0; i < n->n; i++) node_free(n->child[i]);
  ins_free(n->child);
  ins_free(n->key);
  ins_free(n->value);
  ins_free(n);
}

void ins_cfg_free(ins_cfg *cfg) {
  if (!cfg) return;
  node_free(cfg->root);
  memset(cfg, 0, sizeof *cfg);
}

/* Children arrays grow by doubling; the capacity is implicit: the smallest
 * power of two >= n, so a full array is one whose n is 0 or a power of two. */
static ins_cfg_node *node_new(ins_cfg_kind kind, ins_cfg_node *parent) {
  ins_cfg_node *n = ins_calloc(1, sizeof *n);
  if (!n) return NULL;
  n->kind = kind;
  n->parent = parent;
  n->index = -1;
  if (parent) {
    int k = parent->n;
    if ((k & (k - 1)) == 0) {
      ins_cfg_node **c = ins_realloc(parent->child, sizeof *c * (size_t)(k ? 2 * k : 1));
      if (!c) {
        ins_free(n);
        return NULL;
      }
      parent->child = c;
    }
    parent->child[parent->n++] = n;
  }
  return n;
}

static char *dup_len(const char *s, size_t len) {
  char *d = ins_malloc(len + 1);
  if (!d) return NULL;
  memcpy(d, s, len);
  d[len] = '\0';
  return d;
}

/* ---------------------------------------------------------------- parser */

typedef struct builder {
  ins_err *e;
  ins_cfg *cfg;
  const char *text;
  size_t len;
  ins_cfg_node *stack[CFG_MAX_DEPTH];
  int depth;
  char *key;          /* pending map key, waiting for its value */
  int key_line, key_col;
  int ndocs;
  long nodes;         /* nodes made so far (CFG_MAX_NODES) */
} builder;

static ins_status nomem(builder *b) {
  return INS_ERR(b->e, INS_ERR_NOMEM, "%s: out of memory while reading the config",
                 cfg_file(b->cfg));
}

/* Line and column (1-based, counting UTF-8 characters) of a byte offset. */
static void offset_pos(const char *text, size_t len, size_t off, int *line, int *col) {
  *line = 1;
  *col = 1;
  for (size_t i = 0; i < off && i < len; i++) {
    unsigned char c = (unsigned char)text[i];
    if (c == '\n') { (*line)++; *col = 1; }
    else if ((c & 0xc0) != 0x80) (*col)++;
  }
}

static ins_status syntax_error(builder *b, const yaml_parser_t *p) {
  const char *file = cfg_file(b->cfg);
  const char *problem = p->problem ? p->problem : "invalid YAML";
  int line, col;
  if (p->error == YAML_MEMORY_ERROR) return nomem(b);
  if (p->error == YAML_READER_ERROR) {
    offset_pos(b->text, b->len, p->problem_offset, &line, &col);
    if (p->problem_value >= 0)
      return INS_ERR(b->e, INS_ERR_CONFIG, "%s:%d:%d: %s (byte 0x%02x)", file, line, col, problem,
                     (unsigned)p->problem_value);
    return INS_ERR(b->e, INS_ERR_CONFIG, "%s:%d:%d: %s", file, line, col, problem);
  }
  line = (int)p->problem_mark.line + 1;
  col = (int)p->problem_mark.column + 1;
  if (p->context)
    return INS_ERR(b->e, INS_ERR_CONFIG, "%s:%d:%d: %s (%s that starts at line %d, column %d)",
                   file, line, col, problem, p->context, (int)p->context_mark.line + 1,
                   (int)p->context_mark.column + 1);
  return INS_ERR(b->e, INS_ERR_CONFIG, "%s:%d:%d: %s", file, line, col, problem);
}

static ins_status event_error(builder *b, const yaml_event_t *ev, const char *msg,
                              const char *name) {
  return INS_ERR(b->e, INS_ERR_CONFIG, "%s:%d:%d: %s%s", cfg_file(b->cfg),
                 (int)ev->start_mark.line + 1, (int)ev->start_mark.column + 1, msg,
                 name ? name : "");
}

/* A map key arrives: check it is a scalar and not a duplicate, keep it. */
static ins_status take_key(builder *b, ins_cfg_node *map, const yaml_event_t *ev) {
  int line = (int)ev->start_mark.line + 1, col = (int)ev->start_mark.column + 1;
  if (ev->type != YAML_SCALAR_EVENT)
    return cfg_error_at(b->e, b->cfg, map, line, col,
                        "a map key must be a plain word, not a %s",
                        ev->type == YAML_MAPPING_START_EVENT ? "map" : "sequence");
  if (map->n >= CFG_MAX_KEYS)
    return cfg_error_at(b->e, b->cfg, map, line, col,
                        "a map has more than %d keys: too large for a config", CFG_MAX_KEYS);
  const char *k = (const char *)ev->data.scalar.value;
  size_t klen = ev->data.scalar.length;
  for (int i = 0; i < map->n; i++) {
    const ins_cfg_node *c = map->child[i];
    if (strlen(c->key) == klen && memcmp(c->key, k, klen) == 0)
      return cfg_error_at(b->e, b->cfg, c, line, col,
                          "duplicate key (first given at line %d, again at line %d)", c->key_line,
                          line);
  }
  b->key = dup_len(k, klen);
  if (!b->key) return nomem(b);
  b->key_line = line;
  b->key_col = col;
  return INS_OK;
}

static ins_status take_node(builder *b, const yaml_event_t *ev) {
  int line = (int)ev->start_mark.line + 1, col = (int)ev->start_mark.column + 1;
  ins_cfg_kind kind = INS_CFG_MAP;
  const yaml_char_t *anchor = ev->data.mapping_start.anchor;
  if (ev->type == YAML_SCALAR_EVENT) {
    kind = INS_CFG_SCALAR;
    anchor = ev->data.scalar.anchor;
  } else if (ev->type == YAML_SEQUENCE_START_EVENT) {
    kind = INS_CFG_SEQ;
    anchor = ev->data.sequence_start.anchor;
  }
  if (anchor)
    return event_error(b, ev, "anchors are not supported in a config: &", (const char *)anchor);

  ins_cfg_node *parent = b->depth ? b->stack[b->depth - 1] : NULL;
  if (!parent && kind != INS_CFG_MAP) {
    bool empty = kind == INS_CFG_SCALAR && ev->data.scalar.length == 0 &&
                 ev->data.scalar.style == YAML_PLAIN_SCALAR_STYLE;
    if (!empty)
      return event_error(b, ev, "the config must be a map of keys (output:, extracts: ...), got ",
                         kind == INS_CFG_SEQ ? "a sequence" : "a scalar");
    b->cfg->root = node_new(INS_CFG_MAP, NULL);
    if (!b->cfg->root) return nomem(b);
    b->cfg->root->line = b->cfg->root->key_line = line;
    b->cfg->root->col = b->cfg->root->key_col = col;
    return INS_OK;
  }
  if (parent && parent->kind == INS_CFG_MAP && !b->key) return take_key(b, parent, ev);
  if (kind != INS_CFG_SCALAR && b->depth == CFG_MAX_DEPTH)
    return INS_ERR(b->e, INS_ERR_CONFIG, "%s:%d:%d: the config is nested more than %d levels deep",
                   cfg_file(b->cfg), line, col, CFG_MAX_DEPTH);
  if (++b->nodes > CFG_MAX_NODES)
    return INS_ERR(b->e, INS_ERR_CONFIG,
                   "%s:%d:%d: the config has more than %d values, lists and maps: too large for "
                   "a config",
                   cfg_file(b->cfg), line, col, CFG_MAX_NODES);

  ins_cfg_node *n = node_new(kind, parent);
  if (!n) return nomem(b);
  if (!parent) b->cfg->root = n;
  n->line = n->key_line = line;
  n->col = n->key_col = col;
  if (parent && parent->kind == INS_CFG_MAP) {
    n->key = b->key;
    b->key = NULL;
    n->key_line = b->key_line;
    n->key_col = b->key_col;
    if (kind == INS_CFG_MAP) {
      n->line = n->key_line;
      n->col = n->key_col;
    }
  } else if (parent) {
    n->index = parent->n - 1;
  }
  if (kind == INS_CFG_SCALAR) {
    n->value = dup_len((const char *)ev->data.scalar.value, ev->data.scalar.length);
    if (!n->value) return nomem(b);
    n->quoted = ev->data.scalar.style == YAML_SINGLE_QUOTED_SCALAR_STYLE ||
                ev->data.scalar.style == YAML_DOUBLE_QUOTED_SCALAR_STYLE;
  } else {
    b->stack[b->depth++] = n;
  }
  return INS_OK;
}

static ins_status take_event(builder *b, const yaml_event_t *ev) {
  switch (ev->type) {
  case YAML_DOCUMENT_START_EVENT:
    if (++b->ndocs > 1)
      return event_error(b, ev, "only one YAML document per config file is supported", NULL);
    return INS_OK;
  case YAML_ALIAS_EVENT:
    return event_error(b, ev, "aliases are not supported in a config: *",
                       (const char *)ev->data.alias.anchor);
  case YAML_SCALAR_EVENT:
  case YAML_SEQUENCE_START_EVENT:
  case YAML_MAPPING_START_EVENT:
    return take_node(b, ev);
  case YAML_SEQUENCE_END_EVENT:
  case YAML_MAPPING_END_EVENT:
    if (b->depth > 0) b->depth--;
    return INS_OK;
  default:
    return INS_OK;
  }
}

static ins_status parse_buffer(ins_err *e, const char *text, size_t len, ins_cfg *cfg) {
  builder b;
  yaml_parser_t p;
  yaml_event_t ev;
  ins_status st = INS_OK;
  bool done = false;

  memset(&b, 0, sizeof b);
  b.e = e;
  b.cfg = cfg;
  b.text = text;
  b.len = len;
  if (!yaml_parser_initialize(&p)) return nomem(&b);
  yaml_parser_set_input_string(&p, (const unsigned char *)text, len);
  while (st == INS_OK && !done) {
    if (!yaml_parser_parse(&p, &ev)) {
      st = syntax_error(&b, &p);
      break;
    }
    st = take_event(&b, &ev);
    done = ev.type == YAML_STREAM_END_EVENT;
    yaml_event_delete(&ev);
  }
  yaml_parser_delete(&p);
  ins_free(b.key);
  if (st == INS_OK && !cfg->root) {
    cfg->root = node_new(INS_CFG_MAP, NULL);
    if (!cfg->root) st = nomem(&b);
    else cfg->root->line = cfg->root->col = cfg->root->key_line = cfg->root->key_col = 1;
  }
  if (st != INS_OK) {
    node_free(cfg->root);
    cfg->root = NULL;
  }
  return st;
}

ins_status ins_cfg_parse_text(ins_err *e, const char *text, const char *name, ins_cfg *cfg) {
  if (!cfg) return INS_ERR(e, INS_ERR_ARG, "ins_cfg_parse_text: cfg is NULL");
  memset(cfg, 0, sizeof *cfg);
  snprintf(cfg->file, sizeof cfg->file, "%s", name ? name : "<string>");
  if (!text) return INS_ERR(e, INS_ERR_ARG, "%s: config text is NULL", cfg->file);
  return parse_buffer(e, text, strlen(text), cfg);
}

ins_status ins_cfg_parse_file(ins_err *e, const char *path, ins_cfg *cfg) {
  if (!cfg) return INS_ERR(e, INS_ERR_ARG, "ins_cfg_parse_file: cfg is NULL");
  memset(cfg, 0, sizeof *cfg);
  if (!path) return INS_ERR(e, INS_ERR_ARG, "config path is NULL");
  snprintf(cfg->file, sizeof cfg->file, "%s", path);

  /* Opened without blocking and checked to be a regular file: a FIFO (or a
   * device) would block the read -- and the collective creation -- for ever. */
  int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return INS_ERR(e, INS_ERR_IO, "cannot open config file %s: %s", path, strerror(errno));
  struct stat sb;
  if (fstat(fd, &sb) == 0 && S_ISDIR(sb.st_mode)) {
    close(fd);
    return INS_ERR(e, INS_ERR_IO, "cannot read config file %s: %s", path, strerror(EISDIR));
  }
  if (fstat(fd, &sb) != 0 || !S_ISREG(sb.st_mode)) {
    close(fd);
    return INS_ERR(e, INS_ERR_CONFIG, "config file %s is not a regular file (a FIFO or a device "
                   "cannot be read as a config)", path);
  }
  int fl = fcntl(fd, F_GETFL);
  if (fl >= 0) fcntl(fd, F_SETFL, fl & ~O_NONBLOCK);
  FILE *f = fdopen(fd, "rb");
  if (!f) {
    int err = errno;
    close(fd);
    return INS_ERR(e, INS_ERR_IO, "cannot open config file %s: %s", path, strerror(err));
  }
  char *buf = NULL;
  size_t len = 0, cap = 0;
  ins_status st = INS_OK;
  for (;;) {
    if (len == cap) {
      if ((long)cap >= CFG_MAX_FILE) {
        st = INS_ERR(e, INS_ERR_CONFIG, "%s: config file is larger than %ld MiB", path,
                     CFG_MAX_FILE >> 20);
        break;
      }
      size_t ncap = cap ? 2 * cap : 4096;
      char *nb = ins_realloc(buf, ncap);
      if (!nb) {
        st = INS_ERR(e, INS_ERR_NOMEM, "%s: out of memory while reading the config", path);
        break;
      }
      buf = nb;
      cap = ncap;
    }
    size_t got = fread(buf + len, 1, cap - len, f);
    len += got;
    if (got == 0) {
      if (ferror(f))
        st = INS_ERR(e, INS_ERR_IO, "cannot read config file %s: %s", path, strerror(errno));
      break;
    }
  }
  fclose(f);
  if (st == INS_OK) st = parse_buffer(e, buf ? buf : "", len, cfg);
  ins_free(buf);
  return st;
}

/* ---------------------------------------------------------------- lookups */

/* Optimal string alignment distance (Levenshtein plus adjacent swaps), for
 * "did you mean".  Keys longer than 63 bytes get no suggestion. */
static int edit_distance(const char *a, const char *b) {
  enum { M = 64 };
  int la = (int)strlen(a), lb = (int)strlen(b);
  if (la >= M || lb >= M) return INT_MAX;
  int d[M][M];
  for (int i = 0; i <= la; i++) d[i][0] = i;
  for (int j = 0; j <= lb; j++) d[0][j] = j;
  for (int i = 1; i <= la; i++) {
    for (int j = 1; j <= lb; j++) {
      int cost = a[i - 1] != b[j - 1];
      int v = d[i - 1][j] + 1;
      if (d[i][j - 1] + 1 < v) v = d[i][j - 1] + 1;
      if (d[i - 1][j - 1] + cost < v) v = d[i - 1][j - 1] + cost;
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] && d[i - 2][j - 2] + 1 < v)
        v = d[i - 2][j - 2] + 1;
      d[i][j] = v;
    }
  }
  return d[la][lb];
}

/* Close enough to suggest: at most 2 edits, and fewer edits than either word
 * has characters (so "x" never suggests "y"). */
static int suggest_distance(const char *a, const char *b) {
  int d = edit_distance(a, b);
  int la = (int)strlen(a), lb = (int)strlen(b);
  return d <= 2 && d < la && d < lb ? d : INT_MAX;
}

ins_cfg_node *ins_cfg_peek(const ins_cfg_node *map, const char *key) {
  if (!map || map->kind != INS_CFG_MAP || !key) return NULL;
  for (int i = 0; i < map->n; i++)
    if (map->child[i]->key && strcmp(map->child[i]->key, key) == 0) return map->child[i];
  return NULL;
}

bool ins_cfg_node_equal(const ins_cfg_node *a, const ins_cfg_node *b) {
  if (!a || !b) return a == b;
  if (a->kind != b->kind || a->n != b->n) return false;
  if ((a->key == NULL) != (b->key == NULL) || (a->key && strcmp(a->key, b->key))) return false;
  if (a->kind == INS_CFG_SCALAR)
    return strcmp(a->value ? a->value : "", b->value ? b->value : "") == 0;
  for (int i = 0; i < a->n; i++)
    if (!ins_cfg_node_equal(a->child[i], b->child[i])) return false;
  return true;
}

ins_cfg_node *ins_cfg_get(ins_cfg_node *map, const char *key) {
  if (!map || map->kind != INS_CFG_MAP || !key) return NULL;
  for (int i = 0; i < map->n; i++) {
    if (strcmp(map->child[i]->key, key) == 0) {
      map->child[i]->used = true;
      return map->child[i];
    }
  }
  if (strlen(key) >= sizeof map->child[0]->hint) return NULL;
  for (int i = 0; i < map->n; i++) {
    ins_cfg_node *c = map->child[i];
    if (c->used) continue;
    int d = suggest_distance(c->key, key);
    if (d < INT_MAX && (!c->hint[0] || d < suggest_distance(c->key, c->hint)))
      snprintf(c->hint, sizeof c->hint, "%s", key);
  }
  return NULL;
}

/* The node under key, or NULL when absent; an error if `map` is not a map. */
static ins_status lookup(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                         ins_cfg_node **out) {
  *out = NULL;
  if (!map) return INS_OK;
  if (map->kind != INS_CFG_MAP) {
    char q[96];
    if (map->kind == INS_CFG_SCALAR)
      return ins_cfg_error(e, cfg, map, "expected a map of keys (such as '%s'), got %s", key,
                           quote(map->value, q, sizeof q));
    return ins_cfg_error(e, cfg, map, "expected a map of keys (such as '%s'), got a sequence",
                         key);
  }
  *out = ins_cfg_get(map, key);
  return INS_OK;
}

static ins_status need_scalar(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n,
                              const char *what) {
  if (n->kind == INS_CFG_SCALAR) return INS_OK;
  return ins_cfg_error(e, cfg, n, "expected %s, got %s", what, kind_name(n->kind));
}

/* strtod that must consume the whole text: 0 = a finite number, 1 = not a
 * number, 2 = a number that is not finite (inf, nan, 1e999).  Hexadecimal
 * (which strtod takes) is refused: a config number is decimal. */
static int parse_number(const char *s, double *v) {
  char *end;
  *v = 0.0;
  if (!s[0] || isspace((unsigned char)s[0]) || strpbrk(s, "xX")) return 1;
  *v = strtod(s, &end);
  if (end == s || *end != '\0') return 1;
  return isfinite(*v) ? 0 : 2;
}

static ins_status number_at(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, double *v) {
  char q[96];
  INS_TRY(need_scalar(e, cfg, n, "a number"));
  int r = parse_number(n->value, v);
  if (r == 0) return INS_OK;
  return ins_cfg_error(e, cfg, n, "expected a %snumber, got %s", r == 2 ? "finite " : "",
                       quote(n->value, q, sizeof q));
}

ins_status ins_cfg_double(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                          double dflt, double lo, double hi, double *out) {
  ins_cfg_node *n;
  double v;
  *out = dflt;
  INS_TRY(lookup(e, cfg, map, key, &n));
  if (!n) return INS_OK;
  INS_TRY(number_at(e, cfg, n, &v));
  if (v < lo || v > hi) {
    if (hi >= DBL_MAX)
      return ins_cfg_error(e, cfg, n, "%s is out of range: must be >= %g", n->value, lo);
    if (lo <= -DBL_MAX)
      return ins_cfg_error(e, cfg, n, "%s is out of range: must be <= %g", n->value, hi);
    return ins_cfg_error(e, cfg, n, "%s is out of range: must be between %g and %g", n->value,
                         lo, hi);
  }
  *out = v;
  return INS_OK;
}

ins_status ins_cfg_int(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                       long dflt, long lo, long hi, long *out) {
  ins_cfg_node *n;
  char q[96], *end;
  double d;
  *out = dflt;
  INS_TRY(lookup(e, cfg, map, key, &n));
  if (!n) return INS_OK;
  INS_TRY(need_scalar(e, cfg, n, "an integer"));
  const char *s = n->value;
  long v = 0;
  bool whole = false;
  errno = 0;
  if (s[0] && !isspace((unsigned char)s[0])) {
    v = strtol(s, &end, 10);
    whole = end != s && *end == '\0';
  }
  if (!whole) {
    if (parse_number(s, &d) == 0)
      return ins_cfg_error(e, cfg, n, "expected an integer, got %s", s);
    return ins_cfg_error(e, cfg, n, "expected an integer, got %s", quote(s, q, sizeof q));
  }
  if (errno == ERANGE || v < lo || v > hi) {
    if (hi == LONG_MAX)
      return ins_cfg_error(e, cfg, n, "%s is out of range: must be >= %ld", s, lo);
    if (lo == LONG_MIN)
      return ins_cfg_error(e, cfg, n, "%s is out of range: must be <= %ld", s, hi);
    return ins_cfg_error(e, cfg, n, "%s is out of range: must be between %ld and %ld", s, lo, hi);
  }
  *out = v;
  return INS_OK;
}

static bool word_is(const char *s, const char *w) {
  return strcasecmp(s, w) == 0;
}

ins_status ins_cfg_bool(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                        bool dflt, bool *out) {
  ins_cfg_node *n;
  char q[96];
  *out = dflt;
  INS_TRY(lookup(e, cfg, map, key, &n));
  if (!n) return INS_OK;
  INS_TRY(need_scalar(e, cfg, n, "true or false"));
  const char *s = n->value;
  if (word_is(s, "true") || word_is(s, "yes") || word_is(s, "on")) *out = true;
  else if (word_is(s, "false") || word_is(s, "no") || word_is(s, "off")) *out = false;
  else
    return ins_cfg_error(e, cfg, n, "expected true or false (or yes/no, on/off), got %s",
                         quote(s, q, sizeof q));
  return INS_OK;
}

ins_status ins_cfg_string(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                          const char *dflt, const char **out) {
  ins_cfg_node *n;
  *out = dflt;
  INS_TRY(lookup(e, cfg, map, key, &n));
  if (!n) return INS_OK;
  INS_TRY(need_scalar(e, cfg, n, "a string"));
  *out = n->value;
  return INS_OK;
}

ins_status ins_cfg_enum(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                        const char *const *words, int dflt, int *out) {
  ins_cfg_node *n;
  char q[96], list[512], hint[96] = "";
  size_t o = 0;
  int best = INT_MAX;
  *out = dflt;
  INS_TRY(lookup(e, cfg, map, key, &n));
  if (!n) return INS_OK;
  INS_TRY(need_scalar(e, cfg, n, "a word"));
  list[0] = '\0';
  for (int i = 0; words && words[i]; i++) {
    if (strcmp(n->value, words[i]) == 0) {
      *out = i;
      return INS_OK;
    }
    if (o < sizeof list) {
      int w = snprintf(list + o, sizeof list - o, "%s%s", i ? ", " : "", words[i]);
      o = w < 0 ? sizeof list : o + (size_t)w;
    }
    int d = suggest_distance(n->value, words[i]);
    if (d < best) {
      best = d;
      snprintf(hint, sizeof hint, " (did you mean '%s'?)", words[i]);
    }
  }
  return ins_cfg_error(e, cfg, n, "unknown value %s, expected one of: %s%s",
                       quote(n->value, q, sizeof q), list, hint);
}

static ins_status count_error(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, int min,
                              int max, int got, const char *what) {
  if (min == max)
    return ins_cfg_error(e, cfg, n, "expected %d %s, got %d", min, what, got);
  return ins_cfg_error(e, cfg, n, "expected %d to %d %s, got %d", min, max, what, got);
}

ins_status ins_cfg_doubles(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                           int min, int max, double *out, int *n) {
  ins_cfg_node *node;
  *n = 0;
  INS_TRY(lookup(e, cfg, map, key, &node));
  if (!node) return INS_OK;
  if (node->kind == INS_CFG_MAP)
    return ins_cfg_error(e, cfg, node, "expected a number or a list of numbers, got a map");
  if (node->kind == INS_CFG_SCALAR) {
    if (1 < min || 1 > max) return count_error(e, cfg, node, min, max, 1, "numbers");
    INS_TRY(number_at(e, cfg, node, &out[0]));
    *n = 1;
    return INS_OK;
  }
  if (node->n < min || node->n > max)
    return count_error(e, cfg, node, min, max, node->n, "numbers");
  for (int i = 0; i < node->n; i++) {
    node->child[i]->used = true;
    INS_TRY(number_at(e, cfg, node->child[i], &out[i]));
  }
  *n = node->n;
  return INS_OK;
}

ins_status ins_cfg_strings(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                           const char ***out, int *n) {
  ins_cfg_node *node;
  *out = NULL;
  *n = 0;
  INS_TRY(lookup(e, cfg, map, key, &node));
  if (!node) return INS_OK;
  if (node->kind == INS_CFG_MAP)
    return ins_cfg_error(e, cfg, node, "expected a string or a list of strings, got a map");
  int count = node->kind == INS_CFG_SCALAR ? 1 : node->n;
  for (int i = 0; node->kind == INS_CFG_SEQ && i < count; i++) {
    node->child[i]->used = true;
    INS_TRY(need_scalar(e, cfg, node->child[i], "a string"));
  }
  if (count == 0) return INS_OK;
  const char **v = ins_malloc(sizeof *v * (size_t)count);
  if (!v) return INS_ERR(e, INS_ERR_NOMEM, "%s: out of memory reading %s", cfg_file(cfg), key);
  for (int i = 0; i < count; i++)
    v[i] = node->kind == INS_CFG_SCALAR ? node->value : node->child[i]->value;
  *out = v;
  *n = count;
  return INS_OK;
}

/* ---------------------------------------------------------------- unused */

static ins_status unknown_key(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n) {
  const ins_cfg_node *p = n->parent;
  const char *best = NULL;
  int bestd = INT_MAX;
  if (n->hint[0]) {
    best = n->hint;
    bestd = suggest_distance(n->key, n->hint);
  }
  for (int i = 0; p && i < p->n; i++) {
    const ins_cfg_node *s = p->child[i];
    if (s == n || !s->used) continue;
    int d = suggest_distance(n->key, s->key);
    if (d < bestd) {
      bestd = d;
      best = s->key;
    }
  }
  if (best)
    return cfg_error_at(e, cfg, n, n->key_line, n->key_col, "unknown key (did you mean '%s'?)",
                        best);
  return cfg_error_at(e, cfg, n, n->key_line, n->key_col, "unknown key");
}

/* A module may walk a map's entries itself (extracts: name -> extract) and
 * only call getters below them: an entry with a used descendant was reached,
 * so it counts as used. */
static bool reached(const ins_cfg_node *n) {
  if (n->used) return true;
  for (int i = 0; i < n->n; i++)
    if (reached(n->child[i])) return true;
  return false;
}

ins_status ins_cfg_check_unused(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n) {
  if (!n) return INS_OK;
  for (int i = 0; i < n->n; i++) {
    const ins_cfg_node *c = n->child[i];
    if (n->kind == INS_CFG_MAP && !reached(c)) return unknown_key(e, cfg, c);
    INS_TRY(ins_cfg_check_unused(e, cfg, c));
  }
  return INS_OK;
}
