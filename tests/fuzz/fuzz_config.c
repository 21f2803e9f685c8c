/* libFuzzer target for insitu/config.c: parse the bytes as a config, read
 * every key with every getter (as a module would, right or wrong type), check
 * for unknown keys and free.  Then parse again with one allocation failing
 * and check that the failure is INS_ERR_NOMEM and leaks nothing.
 *
 * Built and run by scripts/fuzz.sh (a clang build with -Dfuzzing=true; the
 * seed corpus and tests/fuzz/regress_config are replayed in the normal suite
 * by the fuzz_config_replay test).  By hand, from the repository root:
 *   clang -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -std=c11 \
 *     -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -Iinsitu $(pkg-config --cflags ompi-c) \
 *     tests/fuzz/fuzz_config.c insitu/config.c insitu/alloc.c insitu/error.c -lyaml -lm \
 *     -o fuzz_config
 *   mkdir -p fuzz_out && ./fuzz_config -max_total_time=180 -dict=tests/fuzz/config.dict \
 *     fuzz_out tests/fuzz/corpus_config
 * Inputs that once crashed go to tests/fuzz/regress_config/ (none so far); replay them, and the
 * seed corpus, with: ./fuzz_config -runs=0 tests/fuzz/regress_config tests/fuzz/corpus_config
 */
#include "alloc.h"
#include "config.h"

#include <limits.h>
#include <stdint.h>
#include <stdlib.h>

static const char *const words[] = {"surface", "iso", "cut", NULL};

/* Every getter on every key of every map, depth first. */
static void read_all(ins_cfg *cfg, ins_cfg_node *n) {
  ins_err e = {0};
  char path[256];
  ins_cfg_path(n, path, sizeof path);
  ins_cfg_error(&e, cfg, n, "visited");
  for (int i = 0; i < n->n; i++) {
    ins_cfg_node *c = n->child[i];
    if (n->kind == INS_CFG_MAP) {
      double d, v[4];
      long l;
      bool b;
      int k, nv;
      const char *s, **list;
      ins_cfg_double(&e, cfg, n, c->key, 0.0, -1e300, 1e300, &d);
      ins_cfg_int(&e, cfg, n, c->key, 0, LONG_MIN, LONG_MAX, &l);
      ins_cfg_bool(&e, cfg, n, c->key, false, &b);
      ins_cfg_string(&e, cfg, n, c->key, NULL, &s);
      ins_cfg_enum(&e, cfg, n, c->key, words, 0, &k);
      ins_cfg_doubles(&e, cfg, n, c->key, 1, 4, v, &nv);
      if (ins_cfg_strings(&e, cfg, n, c->key, &list, &nv) == INS_OK) ins_free(list);
    }
    read_all(cfg, c);
  }
}

/* What a context does with a config: read a few known keys, then the rest. */
static void read_known(ins_cfg *cfg) {
  ins_err e = {0};
  ins_cfg_node *out = ins_cfg_get(cfg->root, "output");
  ins_cfg_node *ex = ins_cfg_get(cfg->root, "extracts");
  const char *dir;
  long every;
  bool compress;
  ins_cfg_string(&e, cfg, out, "dir", "insitu_out", &dir);
  ins_cfg_int(&e, cfg, out, "every", 1, 1, LONG_MAX, &every);
  ins_cfg_bool(&e, cfg, out, "compress", true, &compress);
  for (int i = 0; ex && ex->kind == INS_CFG_MAP && i < ex->n; i++) {
    int type;
    double angle;
    ins_cfg_enum(&e, cfg, ex->child[i], "type", words, 0, &type);
    ins_cfg_double(&e, cfg, ex->child[i], "feature_angle", 30.0, 0.0, 180.0, &angle);
  }
  ins_status st = ins_cfg_check_unused(&e, cfg, cfg->root);
  if (st != INS_OK && (st != INS_ERR_CONFIG || strncmp(e.msg, "fuzz.yaml:", 10) != 0))
    __builtin_trap();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char *text = malloc(size + 1);
  if (!text) return 0;
  memcpy(text, data, size);
  text[size] = '\0';

  int64_t live0 = ins__alloc_live_bytes();
  long count0 = ins__alloc_count();
  ins_err e = {0};
  ins_cfg cfg;
  ins_status st = ins_cfg_parse_text(&e, text, "fuzz.yaml", &cfg);
  long allocs = ins__alloc_count() - count0;
  if (st == INS_OK) {
    if (!cfg.root || cfg.root->kind != INS_CFG_MAP) __builtin_trap();
    read_known(&cfg);
    read_all(&cfg, cfg.root);
    if (ins_cfg_check_unused(&e, &cfg, cfg.root) != INS_OK) __builtin_trap();
  } else if (st != INS_ERR_CONFIG || strncmp(e.msg, "fuzz.yaml:", 10) != 0 || cfg.root) {
    __builtin_trap();
  }
  ins_cfg_free(&cfg);
  if (ins__alloc_live_bytes() != live0) __builtin_trap();

  if (st == INS_OK && allocs > 0) {
    uint32_t h = 2166136261u;
    for (size_t i = 0; i < size; i++) h = (h ^ data[i]) * 16777619u;
    ins__alloc_fail_at(1 + (long)(h % (uint32_t)allocs));
    st = ins_cfg_parse_text(&e, text, "fuzz.yaml", &cfg);
    ins__alloc_fail_at(0);
    if (st != INS_ERR_NOMEM || cfg.root) __builtin_trap();
    ins_cfg_free(&cfg);
    if (ins__alloc_live_bytes() != live0) __builtin_trap();
  }
  free(text);
  return 0;
}
