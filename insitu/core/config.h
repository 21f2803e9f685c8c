/* core/config.h -- the config file as a tree of located nodes, and its typed getters. */
#ifndef INSITU_CONFIG_H
#define INSITU_CONFIG_H

#include "status.h"

/* The YAML file becomes a tree of nodes that remember where they were.  Each
 * module reads its keys with the getters below; a getter marks the key used.
 * After parsing, ins_cfg_check_unused() reports the first key nobody read, so
 * unknown keys are errors without a central schema. */
typedef enum ins_cfg_kind { INS_CFG_SCALAR, INS_CFG_SEQ, INS_CFG_MAP } ins_cfg_kind;
typedef struct ins_cfg_node ins_cfg_node;
struct ins_cfg_node {
  ins_cfg_kind kind;
  char *key;            /* key in parent map, or NULL */
  char *value;          /* scalar text */
  int line, col;        /* 1-based position of the value (or key for maps) */
  int key_line, key_col;
  int n;                /* children (seq items or map entries) */
  ins_cfg_node **child;
  ins_cfg_node *parent;
  int index;            /* position in a parent sequence, -1 otherwise */
  bool used;
  bool quoted;          /* a quoted scalar: its text starts one column after `col` */
  char hint[32];        /* closest key a getter asked the parent for and missed ("did you mean") */
};
typedef struct ins_cfg {
  char file[512];       /* file name for messages ("<string>" for text) */
  ins_cfg_node *root;   /* a map (may be empty) */
} ins_cfg;

ins_status ins_cfg_parse_file(ins_err *e, const char *path, ins_cfg *cfg);
ins_status ins_cfg_parse_text(ins_err *e, const char *text, const char *name, ins_cfg *cfg);
void ins_cfg_free(ins_cfg *cfg);
/* Key path of a node, e.g. "extracts.skin.feature_angle" or "extracts.iso.values[2]". */
void ins_cfg_path(const ins_cfg_node *n, char *buf, size_t len);
/* Child of a map by key (marks it used) or NULL. */
ins_cfg_node *ins_cfg_get(ins_cfg_node *map, const char *key);
/* The entry `key` of a map without marking it used (NULL when absent). */
ins_cfg_node *ins_cfg_peek(const ins_cfg_node *map, const char *key);
/* Two subtrees with the same keys, kinds and scalar texts (positions aside). */
bool ins_cfg_node_equal(const ins_cfg_node *a, const ins_cfg_node *b);
/* Typed getters: absent key -> *out = dflt, INS_OK; present but wrong type or
 * out of [lo,hi] -> INS_ERR_CONFIG with "file:line:col: key.path: message". */
ins_status ins_cfg_double(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                          double dflt, double lo, double hi, double *out);
ins_status ins_cfg_int(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                       long dflt, long lo, long hi, long *out);
ins_status ins_cfg_bool(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                        bool dflt, bool *out);
/* String: *out points into the tree (valid while cfg lives); dflt may be NULL. */
ins_status ins_cfg_string(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                          const char *dflt, const char **out);
/* One of a set of words (NULL-terminated list); *out = index. */
ins_status ins_cfg_enum(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                        const char *const *words, int dflt, int *out);
/* A list of numbers with min..max entries (a single scalar counts as one). */
ins_status ins_cfg_doubles(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                           int min, int max, double *out, int *n);
/* A list of strings; *out is an array of pointers into the tree, ins_free it. */
ins_status ins_cfg_strings(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, const char *key,
                           const char ***out, int *n);
/* Error located at a node: "file:line:col: path: message". */
ins_status ins_cfg_error(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, const char *fmt,
                         ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* Error at a character of a scalar's text: the column is the node's plus
 * `offset` (plus one past the opening quote of a quoted scalar). */
ins_status ins_cfg_error_col(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n, int offset,
                             const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 5, 6)))
#endif
    ;
/* First unused key anywhere below n -> error naming it ("unknown key"). */
ins_status ins_cfg_check_unused(ins_err *e, const ins_cfg *cfg, const ins_cfg_node *n);

#endif
