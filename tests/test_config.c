/* Tests for insitu/config.c: the YAML tree, its getters and the exact
 * "file:line:col: key.path: message" of every kind of error. */
#include <setjmp.h>
#include <stdarg.h>
#include <limits.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "alloc.h"
#include "config.h"

static const char *example =
    "output:\n"
    "  dir: out\n"
    "  every: 5            # write extracts every 5 steps\n"
    "extracts:\n"
    "  skin:\n"
    "    type: surface\n"
    "    fields: [pressure, velocity]\n"
    "    feature_angle: 30\n";

static const char *const types[] = {"surface", "iso", "cut", NULL};

/* Path of a file in tests/configs/. */
static void config_path(char *buf, size_t len, const char *name) {
  const char *root = getenv("INS_SOURCE_ROOT");
  assert_non_null(root);
  snprintf(buf, len, "%s/tests/configs/%s", root, name);
}

/* Parse text named "run.yaml" and expect a config error with exactly msg. */
static void expect_parse_error(const char *text, const char *msg) {
  ins_err e = {0};
  ins_cfg cfg;
  assert_int_equal(ins_cfg_parse_text(&e, text, "run.yaml", &cfg), INS_ERR_CONFIG);
  assert_string_equal(e.msg, msg);
  assert_null(cfg.root);
  ins_cfg_free(&cfg);
}

/* Read the example the way output/extract parsing does. */
static ins_status read_example(ins_err *e, ins_cfg *cfg) {
  ins_cfg_node *out = ins_cfg_get(cfg->root, "output");
  ins_cfg_node *skin = ins_cfg_get(ins_cfg_get(cfg->root, "extracts"), "skin");
  const char *dir, **fields;
  long every;
  bool compress;
  int type, nf;
  double angle;
  INS_TRY(ins_cfg_string(e, cfg, out, "dir", "insitu_out", &dir));
  INS_TRY(ins_cfg_int(e, cfg, out, "every", 1, 1, LONG_MAX, &every));
  INS_TRY(ins_cfg_bool(e, cfg, out, "compress", true, &compress));
  INS_TRY(ins_cfg_enum(e, cfg, skin, "type", types, -1, &type));
  INS_TRY(ins_cfg_strings(e, cfg, skin, "fields", &fields, &nf));
  ins_free(fields);
  INS_TRY(ins_cfg_double(e, cfg, skin, "feature_angle", 45.0, 0.0, 180.0, &angle));
  return ins_cfg_check_unused(e, cfg, cfg->root);
}

static void test_example(void **state) {
  (void)state;
  ins_err e = {0};
  ins_cfg cfg;
  assert_int_equal(ins_cfg_parse_text(&e, example, "run.yaml", &cfg), INS_OK);
  assert_string_equal(cfg.file, "run.yaml");
  assert_int_equal(cfg.root->kind, INS_CFG_MAP);
  assert_int_equal(cfg.root->n, 2);

  ins_cfg_node *out = ins_cfg_get(cfg.root, "output");
  ins_cfg_node *ex = ins_cfg_get(cfg.root, "extracts");
  ins_cfg_node *skin = ins_cfg_get(ex, "skin");
  assert_non_null(out);
  assert_non_null(skin);
  assert_null(ins_cfg_get(cfg.root, "render"));

  const char *dir;
  long every, max_failures;
  bool compress;
  assert_int_equal(ins_cfg_string(&e, &cfg, out, "dir", "insitu_out", &dir), INS_OK);
  assert_string_equal(dir, "out");
  assert_int_equal(ins_cfg_int(&e, &cfg, out, "every", 1, 1, LONG_MAX, &every), INS_OK);
  assert_int_equal(every, 5);
  assert_int_equal(ins_cfg_bool(&e, &cfg, out, "compress", true, &compress), INS_OK);
  assert_true(compress);
  assert_int_equal(ins_cfg_int(&e, &cfg, out, "max_failures", 3, 0, LONG_MAX, &max_failures),
                   INS_OK);
  assert_int_equal(max_failures, 3);

  int type;
  assert_int_equal(ins_cfg_enum(&e, &cfg, skin, "type", types, -1, &type), INS_OK);
  assert_int_equal(type, 0);

  const char **fields;
  int nf;
  assert_int_equal(ins_cfg_strings(&e, &cfg, skin, "fields", &fields, &nf), INS_OK);
  assert_int_equal(nf, 2);
  assert_string_equal(fields[0], "pressure");
  assert_string_equal(fields[1], "velocity");
  ins_free(fields);

  double angle;
  assert_int_equal(ins_cfg_double(&e, &cfg, skin, "feature_angle", 45.0, 0.0, 180.0, &angle),
                   INS_OK);
  assert_true(angle == 30.0);

  /* Positions: 1-based, value and key. */
  ins_cfg_node *fa = ins_cfg_get(skin, "feature_angle");
  assert_int_equal(fa->line, 8);
  assert_int_equal(fa->col, 20);
  assert_int_equal(fa->key_line, 8);
  assert_int_equal(fa->key_col, 5);
  assert_int_equal(skin->line, 5);
  assert_int_equal(skin->col, 3);
  ins_cfg_node *ev = ins_cfg_get(out, "every");
  assert_int_equal(ev->line, 3);
  assert_int_equal(ev->col, 10);
  ins_cfg_node *fl = ins_cfg_get(skin, "fields");
  assert_int_equal(fl->kind, INS_CFG_SEQ);
  assert_int_equal(fl->n, 2);
  assert_int_equal(fl->child[1]->index, 1);
  assert_int_equal(fl->child[1]->line, 7);
  assert_int_equal(fl->child[1]->col, 24);

  char path[128];
  ins_cfg_path(fa, path, sizeof path);
  assert_string_equal(path, "extracts.skin.feature_angle");
  ins_cfg_path(fl->child[1], path, sizeof path);
  assert_string_equal(path, "extracts.skin.fields[1]");
  ins_cfg_path(cfg.root, path, sizeof path);
  assert_string_equal(path, "");
  ins_cfg_path(fa, path, 9);
  assert_string_equal(path, "extracts");

  assert_int_equal(ins_cfg_check_unused(&e, &cfg, cfg.root), INS_OK);
  ins_cfg_free(&cfg);
  assert_null(cfg.root);
  ins_cfg_free(&cfg);
}

static void test_example_file(void **state) {
  (void)state;
  char path[1024];
  ins_err e = {0};
  ins_cfg cfg;
  config_path(path, sizeof path, "example.yaml");
  assert_int_equal(ins_cfg_parse_file(&e, path, &cfg), INS_OK);
  assert_string_equal(cfg.file, path);
  assert_int_equal(read_example(&e, &cfg), INS_OK);
  ins_cfg_free(&cfg);
}

/* A bad file: parse error with the file's path in front of want. */
static void expect_file_error(const char *name, ins_status st, const char *want) {
  char path[1024], msg[1200];
  ins_err e = {0};
  ins_cfg cfg;
  config_path(path, sizeof path, name);
  assert_int_equal(ins_cfg_parse_file(&e, path, &cfg), st);
  snprintf(msg, sizeof msg, "%s%s", path, want);
  assert_string_equal(e.msg, msg);
  assert_null(cfg.root);
}

static void test_syntax_errors(void **state) {
  (void)state;
  expect_file_error("bad_indent.yaml", INS_ERR_CONFIG,
                    ":3:2: did not find expected key (while parsing a block mapping that starts "
                    "at line 1, column 1)");
  expect_file_error("unclosed_flow.yaml", INS_ERR_CONFIG,
                    ":5:18: did not find expected ',' or ']' (while parsing a flow sequence that "
                    "starts at line 4, column 13)");
  expect_parse_error("a: 1\n\tb: 2\n",
                     "run.yaml:2:1: found a tab character that violates indentation (while "
                     "scanning a plain scalar that starts at line 1, column 4)");
  expect_parse_error("a: \"abc\n",
                     "run.yaml:2:1: found unexpected end of stream (while scanning a quoted "
                     "scalar that starts at line 1, column 4)");
  expect_parse_error("a: b\nc: \xff\n", "run.yaml:2:4: invalid leading UTF-8 octet (byte 0xff)");
}

static void test_structure_errors(void **state) {
  (void)state;
  expect_file_error("root_sequence.yaml", INS_ERR_CONFIG,
                    ":1:1: the config must be a map of keys (output:, extracts: ...), got a "
                    "sequence");
  expect_parse_error("just words\n",
                     "run.yaml:1:1: the config must be a map of keys (output:, extracts: ...), "
                     "got a scalar");
  expect_file_error("duplicate_key.yaml", INS_ERR_CONFIG,
                    ":5:5: extracts.skin.type: duplicate key (first given at line 3, again at "
                    "line 5)");
  expect_parse_error("a: &x 1\nb: *x\n", "run.yaml:1:4: anchors are not supported in a config: &x");
  expect_parse_error("b: *x\n", "run.yaml:1:4: aliases are not supported in a config: *x");
  expect_parse_error("a: 1\n---\nb: 2\n",
                     "run.yaml:2:1: only one YAML document per config file is supported");
  expect_parse_error("a:\n  ? [x, y]\n  : 1\n",
                     "run.yaml:2:5: a: a map key must be a plain word, not a sequence");

  /* Nesting is limited (the tree walks are recursive). */
  char deep[300];
  memset(deep, '[', 100);
  memcpy(deep, "a: ", 3);
  deep[100] = '\0';
  expect_parse_error(deep, "run.yaml:1:67: the config is nested more than 64 levels deep");
}

/* The tree's size is bounded: 4096 keys in one map (the 4097th is refused
 * where it stands), 2^16 nodes in all (counted: the root map, the list, its
 * items). */
static void test_size_limits(void **state) {
  (void)state;
  char *text = malloc(4097 * 16 + 32), *p = text;
  assert_non_null(text);
  p += sprintf(p, "extracts:\n");
  for (int i = 0; i < 4096; i++) p += sprintf(p, "  k%d: 1\n", i);
  ins_err e = {0};
  ins_cfg cfg;
  assert_int_equal(ins_cfg_parse_text(&e, text, "run.yaml", &cfg), INS_OK);
  assert_int_equal(ins_cfg_get(cfg.root, "extracts")->n, 4096);
  ins_cfg_free(&cfg);
  sprintf(p, "  k4096: 1\n");
  expect_parse_error(text,
                     "run.yaml:4098:3: extracts: a map has more than 4096 keys: too large for a "
                     "config");
  free(text);

  int items = (1 << 16) - 2; /* + the list + the root = 2^16 nodes */
  text = malloc((size_t)items * 2 + 16);
  assert_non_null(text);
  p = text + sprintf(text, "a: [");
  for (int i = 0; i < items; i++) p += sprintf(p, "1,");
  sprintf(p - 1, "]\n");
  assert_int_equal(ins_cfg_parse_text(&e, text, "run.yaml", &cfg), INS_OK);
  assert_int_equal(ins_cfg_get(cfg.root, "a")->n, items);
  ins_cfg_free(&cfg);
  sprintf(p - 1, ",1]\n");
  expect_parse_error(text,
                     "run.yaml:1:131073: the config has more than 65536 values, lists and maps: "
                     "too large for a config");
  free(text);
}

static void test_empty(void **state) {
  (void)state;
  const char *texts[] = {"", "# only a comment\n", "---\n", "\n\n"};
  for (size_t i = 0; i < sizeof texts / sizeof texts[0]; i++) {
    ins_err e = {0};
    ins_cfg cfg;
    assert_int_equal(ins_cfg_parse_text(&e, texts[i], NULL, &cfg), INS_OK);
    assert_string_equal(cfg.file, "<string>");
    assert_int_equal(cfg.root->kind, INS_CFG_MAP);
    assert_int_equal(cfg.root->n, 0);
    long every;
    assert_int_equal(ins_cfg_int(&e, &cfg, ins_cfg_get(cfg.root, "output"), "every", 1, 1,
                                 LONG_MAX, &every),
                     INS_OK);
    assert_int_equal(every, 1);
    assert_int_equal(ins_cfg_check_unused(&e, &cfg, cfg.root), INS_OK);
    ins_cfg_free(&cfg);
  }
  char path[1024];
  ins_err e = {0};
  ins_cfg cfg;
  config_path(path, sizeof path, "empty.yaml");
  assert_int_equal(ins_cfg_parse_file(&e, path, &cfg), INS_OK);
  assert_int_equal(cfg.root->n, 0);
  ins_cfg_free(&cfg);
}

static void test_io_errors(void **state) {
  (void)state;
  ins_err e = {0};
  ins_cfg cfg;
  assert_int_equal(ins_cfg_parse_file(&e, "/nonexistent/run.yaml", &cfg), INS_ERR_IO);
  assert_string_equal(e.msg,
                      "cannot open config file /nonexistent/run.yaml: No such file or directory");
  assert_null(cfg.root);
  assert_int_equal(ins_cfg_parse_file(&e, "/", &cfg), INS_ERR_IO);
  assert_string_equal(e.msg, "cannot read config file /: Is a directory");
}

/* Parse text (must succeed), run one getter through fn, expect msg. */
typedef ins_status (*getter_fn)(ins_err *e, ins_cfg *cfg);

static void expect_getter_error(const char *text, getter_fn fn, const char *msg) {
  ins_err e = {0};
  ins_cfg cfg;
  assert_int_equal(ins_cfg_parse_text(&e, text, "run.yaml", &cfg), INS_OK);
  assert_int_equal(fn(&e, &cfg), INS_ERR_CONFIG);
  assert_string_equal(e.msg, msg);
  ins_cfg_free(&cfg);
}

static ins_cfg_node *skin_of(ins_cfg *cfg) {
  return ins_cfg_get(ins_cfg_get(cfg->root, "extracts"), "skin");
}

static ins_status get_angle(ins_err *e, ins_cfg *cfg) {
  double v;
  return ins_cfg_double(e, cfg, skin_of(cfg), "feature_angle", 45.0, 0.0, 180.0, &v);
}
static ins_status get_every(ins_err *e, ins_cfg *cfg) {
  long v;
  return ins_cfg_int(e, cfg, ins_cfg_get(cfg->root, "output"), "every", 1, 1, LONG_MAX, &v);
}
static ins_status get_threads(ins_err *e, ins_cfg *cfg) {
  long v;
  return ins_cfg_int(e, cfg, ins_cfg_get(cfg->root, "output"), "threads", 0, 0, 256, &v);
}
static ins_status get_compress(ins_err *e, ins_cfg *cfg) {
  bool v;
  return ins_cfg_bool(e, cfg, ins_cfg_get(cfg->root, "output"), "compress", true, &v);
}
static ins_status get_dir(ins_err *e, ins_cfg *cfg) {
  const char *v;
  return ins_cfg_string(e, cfg, ins_cfg_get(cfg->root, "output"), "dir", "insitu_out", &v);
}
static ins_status get_type(ins_err *e, ins_cfg *cfg) {
  int v;
  return ins_cfg_enum(e, cfg, skin_of(cfg), "type", types, -1, &v);
}
static ins_status get_fields(ins_err *e, ins_cfg *cfg) {
  const char **v;
  int n;
  ins_status st = ins_cfg_strings(e, cfg, skin_of(cfg), "fields", &v, &n);
  ins_free(v);
  return st;
}
static ins_status get_values(ins_err *e, ins_cfg *cfg) {
  double v[4];
  int n;
  ins_cfg_node *iso = ins_cfg_get(ins_cfg_get(cfg->root, "extracts"), "iso");
  return ins_cfg_doubles(e, cfg, iso, "values", 1, 4, v, &n);
}

static void test_wrong_type(void **state) {
  (void)state;
  char path[1024], msg[1200];
  ins_err e = {0};
  ins_cfg cfg;
  config_path(path, sizeof path, "wrong_type.yaml");
  assert_int_equal(ins_cfg_parse_file(&e, path, &cfg), INS_OK);
  assert_int_equal(get_angle(&e, &cfg), INS_ERR_CONFIG);
  snprintf(msg, sizeof msg,
           "%s:7:20: extracts.skin.feature_angle: expected a number, got \"thirty\"", path);
  assert_string_equal(e.msg, msg);
  ins_cfg_free(&cfg);

  expect_getter_error("extracts:\n  skin:\n    feature_angle: inf\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: expected a finite number, got "
                      "\"inf\"");
  expect_getter_error("extracts:\n  skin:\n    feature_angle: 1e999\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: expected a finite number, got "
                      "\"1e999\"");
  expect_getter_error("extracts:\n  skin:\n    feature_angle: \" 30\"\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: expected a number, got \" 30\"");
  expect_getter_error("extracts:\n  skin:\n    feature_angle: 0x1e\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: expected a number, got "
                      "\"0x1e\"");
  expect_getter_error("extracts:\n  skin:\n    feature_angle: 30deg\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: expected a number, got "
                      "\"30deg\"");
  /* A map or a sequence where a scalar is expected. */
  expect_getter_error("extracts:\n  skin:\n    feature_angle:\n      deg: 30\n", get_angle,
                      "run.yaml:3:5: extracts.skin.feature_angle: expected a number, got a map");
  expect_getter_error("extracts:\n  skin:\n    feature_angle: [30, 40]\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: expected a number, got a "
                      "sequence");
  expect_getter_error("output:\n  dir:\n    - a\n    - b\n", get_dir,
                      "run.yaml:3:5: output.dir: expected a string, got a sequence");
  expect_getter_error("output:\n  compress: maybe\n", get_compress,
                      "run.yaml:2:13: output.compress: expected true or false (or yes/no, "
                      "on/off), got \"maybe\"");
  expect_getter_error("extracts:\n  skin:\n    fields: {a: 1}\n", get_fields,
                      "run.yaml:3:5: extracts.skin.fields: expected a string or a list of "
                      "strings, got a map");
  expect_getter_error("extracts:\n  skin:\n    fields: [a, [b]]\n", get_fields,
                      "run.yaml:3:17: extracts.skin.fields[1]: expected a string, got a "
                      "sequence");
  /* A section that is not a map. */
  expect_getter_error("output: fast\n", get_every,
                      "run.yaml:1:9: output: expected a map of keys (such as 'every'), got "
                      "\"fast\"");
}

static void test_integers(void **state) {
  (void)state;
  expect_getter_error("output:\n  every: 2.5\n", get_every,
                      "run.yaml:2:10: output.every: expected an integer, got 2.5");
  expect_getter_error("output:\n  every: five\n", get_every,
                      "run.yaml:2:10: output.every: expected an integer, got \"five\"");
  expect_getter_error("output:\n  every: 0\n", get_every,
                      "run.yaml:2:10: output.every: 0 is out of range: must be >= 1");
  expect_getter_error("output:\n  every: 99999999999999999999\n", get_every,
                      "run.yaml:2:10: output.every: 99999999999999999999 is out of range: must "
                      "be >= 1");
  expect_getter_error("output:\n  threads: 300\n", get_threads,
                      "run.yaml:2:12: output.threads: 300 is out of range: must be between 0 "
                      "and 256");

  ins_err e = {0};
  ins_cfg cfg;
  long v;
  assert_int_equal(ins_cfg_parse_text(&e, "a: -7\nb: +3\n", NULL, &cfg), INS_OK);
  assert_int_equal(ins_cfg_int(&e, &cfg, cfg.root, "a", 0, LONG_MIN, LONG_MAX, &v), INS_OK);
  assert_int_equal(v, -7);
  assert_int_equal(ins_cfg_int(&e, &cfg, cfg.root, "b", 0, LONG_MIN, 2, &v), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "<string>:2:4: b: +3 is out of range: must be <= 2");
  ins_cfg_free(&cfg);
}

static void test_doubles_range(void **state) {
  (void)state;
  expect_getter_error("extracts:\n  skin:\n    feature_angle: 200\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: 200 is out of range: must be "
                      "between 0 and 180");
  expect_getter_error("extracts:\n  skin:\n    feature_angle: -1e-3\n", get_angle,
                      "run.yaml:3:20: extracts.skin.feature_angle: -1e-3 is out of range: must be "
                      "between 0 and 180");
}

static void test_bool_words(void **state) {
  (void)state;
  const char *yes[] = {"true", "True", "yes", "on", "ON"};
  const char *no[] = {"false", "no", "off", "Off", "FALSE"};
  for (int k = 0; k < 2; k++) {
    for (int i = 0; i < 5; i++) {
      char text[64];
      snprintf(text, sizeof text, "output:\n  compress: %s\n", k ? no[i] : yes[i]);
      ins_err e = {0};
      ins_cfg cfg;
      bool v;
      assert_int_equal(ins_cfg_parse_text(&e, text, NULL, &cfg), INS_OK);
      assert_int_equal(
          ins_cfg_bool(&e, &cfg, ins_cfg_get(cfg.root, "output"), "compress", k == 0, &v), INS_OK);
      assert_int_equal(v, k == 0);
      ins_cfg_free(&cfg);
    }
  }
}

static void test_enum(void **state) {
  (void)state;
  expect_getter_error("extracts:\n  skin:\n    type: surfce\n", get_type,
                      "run.yaml:3:11: extracts.skin.type: unknown value \"surfce\", expected one "
                      "of: surface, iso, cut (did you mean 'surface'?)");
  expect_getter_error("extracts:\n  skin:\n    type: volume\n", get_type,
                      "run.yaml:3:11: extracts.skin.type: unknown value \"volume\", expected one "
                      "of: surface, iso, cut");
  ins_err e = {0};
  ins_cfg cfg;
  int v;
  assert_int_equal(ins_cfg_parse_text(&e, "extracts:\n  skin:\n    type: cut\n", NULL, &cfg),
                   INS_OK);
  assert_int_equal(ins_cfg_enum(&e, &cfg, skin_of(&cfg), "type", types, -1, &v), INS_OK);
  assert_int_equal(v, 2);
  assert_int_equal(ins_cfg_enum(&e, &cfg, skin_of(&cfg), "shape", types, 1, &v), INS_OK);
  assert_int_equal(v, 1);
  ins_cfg_free(&cfg);
}

static void test_doubles(void **state) {
  (void)state;
  const char *text = "extracts:\n"
                     "  iso:\n"
                     "    values: [1, 2.5, -3e2]\n"
                     "    origin:\n"
                     "      - 0\n"
                     "      - 1\n"
                     "      - 2\n"
                     "    level: 7\n";
  ins_err e = {0};
  ins_cfg cfg;
  double v[4];
  int n;
  assert_int_equal(ins_cfg_parse_text(&e, text, NULL, &cfg), INS_OK);
  ins_cfg_node *iso = ins_cfg_get(ins_cfg_get(cfg.root, "extracts"), "iso");
  assert_int_equal(ins_cfg_doubles(&e, &cfg, iso, "values", 1, 4, v, &n), INS_OK);
  assert_int_equal(n, 3);
  assert_true(v[0] == 1.0 && v[1] == 2.5 && v[2] == -300.0);
  assert_int_equal(ins_cfg_doubles(&e, &cfg, iso, "origin", 3, 3, v, &n), INS_OK);
  assert_int_equal(n, 3);
  assert_true(v[0] == 0.0 && v[1] == 1.0 && v[2] == 2.0);
  assert_int_equal(ins_cfg_doubles(&e, &cfg, iso, "level", 1, 4, v, &n), INS_OK);
  assert_int_equal(n, 1);
  assert_true(v[0] == 7.0);
  assert_int_equal(ins_cfg_doubles(&e, &cfg, iso, "normal", 3, 3, v, &n), INS_OK);
  assert_int_equal(n, 0);
  assert_int_equal(ins_cfg_check_unused(&e, &cfg, cfg.root), INS_OK);
  assert_int_equal(ins_cfg_doubles(&e, &cfg, iso, "level", 3, 3, v, &n), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "<string>:8:12: extracts.iso.level: expected 3 numbers, got 1");
  ins_cfg_free(&cfg);

  expect_getter_error("extracts:\n  iso:\n    values: [1, 2, x]\n", get_values,
                      "run.yaml:3:20: extracts.iso.values[2]: expected a number, got \"x\"");
  expect_getter_error("extracts:\n  iso:\n    values: [1, 2, 3, 4, 5]\n", get_values,
                      "run.yaml:3:13: extracts.iso.values: expected 1 to 4 numbers, got 5");
  expect_getter_error("extracts:\n  iso:\n    values: []\n", get_values,
                      "run.yaml:3:13: extracts.iso.values: expected 1 to 4 numbers, got 0");
  expect_getter_error("extracts:\n  iso:\n    values: {a: 1}\n", get_values,
                      "run.yaml:3:5: extracts.iso.values: expected a number or a list of numbers, "
                      "got a map");
}

static void test_strings_scalar(void **state) {
  (void)state;
  ins_err e = {0};
  ins_cfg cfg;
  const char **v;
  int n;
  assert_int_equal(ins_cfg_parse_text(&e, "fields: pressure\nnone: []\n", NULL, &cfg), INS_OK);
  assert_int_equal(ins_cfg_strings(&e, &cfg, cfg.root, "fields", &v, &n), INS_OK);
  assert_int_equal(n, 1);
  assert_string_equal(v[0], "pressure");
  ins_free(v);
  assert_int_equal(ins_cfg_strings(&e, &cfg, cfg.root, "none", &v, &n), INS_OK);
  assert_int_equal(n, 0);
  assert_null(v);
  assert_int_equal(ins_cfg_strings(&e, &cfg, cfg.root, "absent", &v, &n), INS_OK);
  assert_int_equal(n, 0);
  ins_cfg_free(&cfg);
}

static void test_unknown_keys(void **state) {
  (void)state;
  ins_err e = {0};
  ins_cfg cfg;
  /* No suggestion: nothing close was asked for or used. */
  const char *t1 = "output:\n  dir: out\nextracts:\n  skin:\n    type: surface\n"
                   "    colour: red\n";
  assert_int_equal(ins_cfg_parse_text(&e, t1, "run.yaml", &cfg), INS_OK);
  assert_int_equal(read_example(&e, &cfg), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "run.yaml:6:5: extracts.skin.colour: unknown key");
  ins_cfg_free(&cfg);

  /* A typo of a key the getter asked for (and missed). */
  const char *t2 = "output:\n  dir: out\nextracts:\n  skin:\n    type: surface\n"
                   "    feature_angel: 30\n";
  assert_int_equal(ins_cfg_parse_text(&e, t2, "run.yaml", &cfg), INS_OK);
  assert_int_equal(read_example(&e, &cfg), INS_ERR_CONFIG);
  assert_string_equal(e.msg,
                      "run.yaml:6:5: extracts.skin.feature_angel: unknown key (did you mean "
                      "'feature_angle'?)");
  ins_cfg_free(&cfg);

  /* A near-duplicate of a used sibling. */
  const char *t3 = "output:\n  dir: out\n  dirs: x\n";
  assert_int_equal(ins_cfg_parse_text(&e, t3, "run.yaml", &cfg), INS_OK);
  assert_int_equal(read_example(&e, &cfg), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "run.yaml:3:3: output.dirs: unknown key (did you mean 'dir'?)");
  ins_cfg_free(&cfg);

  /* A whole unknown section, reported at its key; document order. */
  const char *t4 = "render:\n  width: 10\noutput:\n  bogus: 1\n";
  assert_int_equal(ins_cfg_parse_text(&e, t4, "run.yaml", &cfg), INS_OK);
  assert_int_equal(read_example(&e, &cfg), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "run.yaml:1:1: render: unknown key");
  ins_cfg_free(&cfg);

  /* Maps inside sequences are checked too. */
  const char *t5 = "probes:\n  - name: a\n  - name: b\n    nmae: c\n";
  assert_int_equal(ins_cfg_parse_text(&e, t5, "run.yaml", &cfg), INS_OK);
  ins_cfg_node *probes = ins_cfg_get(cfg.root, "probes");
  for (int i = 0; i < probes->n; i++) {
    const char *name;
    assert_int_equal(ins_cfg_string(&e, &cfg, probes->child[i], "name", NULL, &name), INS_OK);
  }
  assert_int_equal(ins_cfg_check_unused(&e, &cfg, cfg.root), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "run.yaml:4:5: probes[1].nmae: unknown key (did you mean 'name'?)");
  ins_cfg_free(&cfg);
}

/* A module that walks a map's entries itself (extracts: name -> extract) and
 * reads keys below them: the entries it reached count as used. */
static void test_walked_entries(void **state) {
  (void)state;
  ins_err e = {0};
  ins_cfg cfg;
  const char *text = "extracts:\n  a:\n    type: surface\n  b:\n    type: iso\n    level: 3\n"
                     "  c: {}\n";
  assert_int_equal(ins_cfg_parse_text(&e, text, "run.yaml", &cfg), INS_OK);
  ins_cfg_node *ex = ins_cfg_get(cfg.root, "extracts");
  for (int i = 0; i < 2; i++) {
    int type;
    assert_int_equal(ins_cfg_enum(&e, &cfg, ex->child[i], "type", types, -1, &type), INS_OK);
    assert_int_equal(type, i);
  }
  assert_int_equal(ins_cfg_check_unused(&e, &cfg, cfg.root), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "run.yaml:6:5: extracts.b.level: unknown key");
  double level;
  assert_int_equal(ins_cfg_double(&e, &cfg, ex->child[1], "level", 0, 0, 10, &level), INS_OK);
  assert_int_equal(ins_cfg_check_unused(&e, &cfg, cfg.root), INS_ERR_CONFIG);
  assert_string_equal(e.msg, "run.yaml:7:3: extracts.c: unknown key");
  ins_cfg_free(&cfg);
}

static void test_cfg_error(void **state) {
  (void)state;
  ins_err e = {0};
  ins_cfg cfg;
  assert_int_equal(ins_cfg_parse_text(&e, example, "run.yaml", &cfg), INS_OK);
  ins_cfg_node *fields = ins_cfg_get(skin_of(&cfg), "fields");
  assert_int_equal(ins_cfg_error(&e, &cfg, fields->child[1], "no field named '%s'",
                                 fields->child[1]->value),
                   INS_ERR_CONFIG);
  assert_string_equal(e.msg,
                      "run.yaml:7:24: extracts.skin.fields[1]: no field named 'velocity'");
  ins_cfg_free(&cfg);
}

/* Every allocation of parse + getters fails once in turn: each failure is
 * INS_ERR_NOMEM and leaks nothing. */
static void test_alloc_failures(void **state) {
  (void)state;
  int64_t live0 = ins__alloc_live_bytes();
  long count0 = ins__alloc_count();
  ins_err e = {0};
  ins_cfg cfg;
  assert_int_equal(ins_cfg_parse_text(&e, example, "run.yaml", &cfg), INS_OK);
  assert_int_equal(read_example(&e, &cfg), INS_OK);
  ins_cfg_free(&cfg);
  long needed = ins__alloc_count() - count0;
  assert_true(needed >= 20); /* 14 nodes, their keys and values, child arrays, fields */
  assert_int_equal(ins__alloc_live_bytes(), live0);

  long n;
  for (n = 1;; n++) {
    ins__alloc_fail_at(n);
    ins_status st = ins_cfg_parse_text(&e, example, "run.yaml", &cfg);
    if (st == INS_OK) st = read_example(&e, &cfg);
    ins__alloc_fail_at(0);
    ins_cfg_free(&cfg);
    assert_int_equal(ins__alloc_live_bytes(), live0);
    if (st == INS_OK) break;
    assert_int_equal(st, INS_ERR_NOMEM);
  }
  assert_int_equal(n, needed + 1);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_example),        cmocka_unit_test(test_example_file),
      cmocka_unit_test(test_syntax_errors),  cmocka_unit_test(test_structure_errors),
      cmocka_unit_test(test_empty),          cmocka_unit_test(test_io_errors),
      cmocka_unit_test(test_wrong_type),     cmocka_unit_test(test_integers),
      cmocka_unit_test(test_doubles_range),  cmocka_unit_test(test_bool_words),
      cmocka_unit_test(test_enum),           cmocka_unit_test(test_doubles),
      cmocka_unit_test(test_strings_scalar), cmocka_unit_test(test_unknown_keys),
      cmocka_unit_test(test_walked_entries), cmocka_unit_test(test_cfg_error),
      cmocka_unit_test(test_alloc_failures), cmocka_unit_test(test_size_limits),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
