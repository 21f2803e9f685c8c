/* Derived quantities, computed only when an extract asks for them and cached
 * for the step: "<vector>_magnitude", "<vector>_x|_y|_z". */
#include "internal.h"
#include <math.h>

typedef enum { D_MAG, D_X, D_Y, D_Z } dkind;
static const struct {
  const char *suffix;
  dkind k;
} suffixes[] = {{"_magnitude", D_MAG}, {"_x", D_X}, {"_y", D_Y}, {"_z", D_Z}};

/* Split name into base + known suffix; returns suffix index or -1. */
static int split(const char *name, char *base, size_t len) {
  size_t n = strlen(name);
  for (size_t i = 0; i < sizeof suffixes / sizeof suffixes[0]; i++) {
    size_t m = strlen(suffixes[i].suffix);
    if (n > m && strcmp(name + n - m, suffixes[i].suffix) == 0 && n - m < len) {
      memcpy(base, name, n - m);
      base[n - m] = 0;
      return (int)i;
    }
  }
  return -1;
}

bool ins_derive_known(ins_context ctx, const char *name) {
  char base[INS_NAME_MAX];
  if (split(name, base, sizeof base) < 0) return false;
  return ins_field_known(ctx, base);
}

static double value(const ins_field *src, dkind k, double v[6]) {
  switch (k) {
  case D_MAG: {
    double s = 0;
    for (int c = 0; c < src->ncomp; c++) s += v[c] * v[c];
    return sqrt(s);
  }
  case D_X: return v[0];
  case D_Y: return v[1];
  case D_Z: return v[2];
  }
  return NAN;
}

ins_status ins_derive(ins_context ctx, const char *name, ins_field **out) {
  char base[INS_NAME_MAX];
  int si = split(name, base, sizeof base);
  if (si < 0) return INS_CTX_ERR(ctx, INS_ERR_FIELD, "unknown field '%s'", name);
  ins_field *src;
  INS_TRY(ins_field_resolve(ctx, base, &src));
  dkind k = suffixes[si].k;
  INS_CHECK(&ctx->err, k == D_MAG || src->ncomp == 3, INS_ERR_FIELD,
            "field '%s': '%s' has %d components, components _x/_y/_z need a vector", name, base,
            src->ncomp);
  ins_field *f;
  INS_TRY(ins__field_get_or_add(ctx, "derive", name, src->assoc, 1, true, &f));
  if (f->cache_step == ctx->stats.steps) {
    *out = f;
    return INS_OK;
  }
  const ins_mesh *m = &ctx->mesh;
  if (src->assoc == INS_NODAL) {
    INS_TRY(ins_reserve(&ctx->err, (void **)&f->cache, &f->cache_cap, m->n_nodes > 0 ? m->n_nodes : 1,
                        sizeof(double)));
    for (int64_t i = 0; i < m->n_nodes; i++) {
      double v[6];
      for (int c = 0; c < src->ncomp; c++) v[c] = ins_field_nodal_get(src, i, c);
      f->cache[i] = value(src, k, v);
    }
    f->comp[0] = (ins_view){f->cache, INS_FLOAT64, sizeof(double)};
  } else {
    int64_t total = 0;
    for (int b = 0; b < m->n_blocks; b++) total += m->blocks[b].n;
    INS_TRY(ins_reserve(&ctx->err, (void **)&f->cache, &f->cache_cap, total > 0 ? total : 1,
                        sizeof(double)));
    if (!f->blk) {
      f->blk = ins_calloc((size_t)(m->n_blocks > 0 ? m->n_blocks : 1) * 6, sizeof *f->blk);
      INS_CHECK(&ctx->err, f->blk, INS_ERR_NOMEM, "out of memory deriving '%s'", name);
    }
    int64_t off = 0;
    for (int b = 0; b < m->n_blocks; b++) {
      const ins_block *bk = &m->blocks[b];
      for (int64_t e = 0; e < bk->n; e++) {
        double v[6];
        for (int c = 0; c < src->ncomp; c++) v[c] = ins_field_elem_get(src, b, e, c);
        f->cache[off + e] = value(src, k, v);
      }
      f->blk[b * 6] = (ins_view){f->cache + off, INS_FLOAT64, sizeof(double)};
      off += bk->n;
    }
  }
  f->cache_step = ctx->stats.steps;
  *out = f;
  return INS_OK;
}
