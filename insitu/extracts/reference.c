/* extracts/reference.c -- the `reference` extract: a named set of faces drawn
 * as its own surface (a side set, or the boundary of the elements of some
 * materials or blocks), built by ins_surface_build like every other surface. */
#include "alloc.h"
#include "context.h"
#include "beam_lines.h"

#include <math.h>

/* ---------------------------------------------------------------- reference */

#define REF_MAX_IDS 64

typedef struct ref_priv {
  const char *side_set;
  int nmat, nblk;
  double mat[REF_MAX_IDS], blk[REF_MAX_IDS];
  double angle;
  ins_seva_state st;
  bool have_state;
  uint8_t *shell_off;       /* zeros: a side set draws no shells */
  uint8_t *beam_sel;
  /* the region's SEVA state depends only on the activity: kept while no
   * rank's activity changed (material and block numbers are fixed) */
  bool sel_valid;
  uint64_t sel_gversion;
  const void *sel_act;
} ref_priv;

static void ref_destroy(ins_extract *ex) {
  ref_priv *p = ex->priv;
  if (!p) return;
  ins_seva_state_free(&p->st);
  ins_free(p->shell_off);
  ins_free(p->beam_sel);
  ins_free(p);
  ex->priv = NULL;
}

static ins_status ref_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  ref_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(e, p, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  ex->priv = p;
  INS_TRY(ins_cfg_string(e, &ctx->cfg, node, "side_set", NULL, &p->side_set));
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, node, "material", 0, REF_MAX_IDS, p->mat, &p->nmat));
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, node, "block", 0, REF_MAX_IDS, p->blk, &p->nblk));
  INS_TRY(ins_cfg_double(e, &ctx->cfg, node, "feature_angle", 30.0, 0.0, 180.0, &p->angle));
  int kinds = (p->side_set != NULL) + (p->nmat > 0) + (p->nblk > 0);
  if (kinds != 1)
    return ins_cfg_error(e, &ctx->cfg, node,
                         "a reference surface needs exactly one of 'side_set', 'material', "
                         "'block'");
  const double *ids = p->nmat ? p->mat : p->blk;
  for (int i = 0; i < p->nmat + p->nblk; i++)
    if (ids[i] != floor(ids[i]))
      return ins_cfg_error(e, &ctx->cfg, ins_cfg_get(node, p->nmat ? "material" : "block"),
                           "ids must be integers");
  return INS_OK;
}

static ins_status ref_prepare(ins_context ctx, ins_extract *ex) {
  ref_priv *p = ex->priv;
  const ins_seva *s = &ctx->seva;
  /* A commit retried after a failure prepares again: drop the earlier buffers. */
  ins_seva_state_free(&p->st);
  ins_free(p->shell_off);
  ins_free(p->beam_sel);
  p->shell_off = p->beam_sel = NULL;
  p->sel_valid = false;
  INS_TRY(ins_seva_state_init(&ctx->err, s, &p->st));
  p->shell_off = ins_calloc((size_t)(s->n_shell > 0 ? s->n_shell : 1), 1);
  p->beam_sel = ins_calloc((size_t)(ctx->mesh.n_beam > 0 ? ctx->mesh.n_beam : 1), 1);
  INS_CHECK(&ctx->err, p->shell_off && p->beam_sel, INS_ERR_NOMEM,
            "extract %s: out of memory", ex->name);
  return INS_OK;
}

static bool in_list(const double *ids, int n, int v) {
  for (int i = 0; i < n; i++)
    if ((int)ids[i] == v) return true;
  return false;
}

/* Region selection: elements of the listed materials or blocks, if active. */
static void ref_select(ins_context ctx, ref_priv *p) {
  const ins_mesh *m = &ctx->mesh;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    for (int64_t k = 0; k < bk->n; k++) {
      int64_t i = bk->first + k;
      bool sel = p->nblk ? in_list(p->blk, p->nblk, bk->id)
                         : in_list(p->mat, p->nmat, ins_block_material(bk, k));
      if (bk->type == INS_HEX8) p->st.act[i] = sel && ctx->st.act[i];
      else if (bk->type == INS_QUAD4) p->st.shell_act[i] = sel && ctx->st.shell_act[i];
      else p->beam_sel[i] = sel;
    }
  }
}

static ins_status ref_run(ins_context ctx, ins_extract *ex) {
  ref_priv *p = ex->priv;
  const ins_seva *s = &ctx->seva;
  const ins_mesh *m = &ctx->mesh;
  if (p->side_set) {
    const ins_side_set *ss = NULL;
    for (int i = 0; i < m->n_side_sets; i++)
      if (strcmp(m->side_sets[i].name, p->side_set) == 0) ss = &m->side_sets[i];
    memset(p->st.vis, 0, (size_t)s->n_hex);
    p->st.n_visible = 0;
    if (ss) {
      const ins_block *bk = &m->blocks[ss->block];
      for (int64_t i = 0; i < ss->n; i++) {
        int64_t h = bk->first + ss->pairs[2 * i];
        int f = (int)ss->pairs[2 * i + 1];
        if (!ctx->st.act[h] || (p->st.vis[h] >> f & 1)) continue;
        p->st.vis[h] |= (uint8_t)(1u << f);
        p->st.n_visible++;
      }
    }
    INS_TRY(ins_surface_build(ctx, ex, &p->st, p->shell_off, &ex->pd, p->angle));
    return ins_pd_keep_lines(&ctx->err, m, NULL, &ex->pd);
  }
  /* collective: every rank reaches the exchange, or every rank skips it */
  int keep = p->sel_valid && p->sel_gversion == ctx->act_gversion && p->sel_act == ctx->st.act,
      all = 0;
  if (ins_mpi_allreduce(&keep, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "extract %s: MPI_Allreduce failed", ex->name);
  if (!all) {
    p->sel_valid = false;
    ref_select(ctx, p);
    INS_TRY(ins_seva_exchange_remote(INS_PART(ctx), p->st.act, p->st.shell_act, p->st.remote_act));
    ins_seva_state_full(s, &p->st);
    p->sel_valid = true;
    p->sel_gversion = ctx->act_gversion;
    p->sel_act = ctx->st.act;
  }
  INS_TRY(ins_surface_build(ctx, ex, &p->st, NULL, &ex->pd, p->angle));
  return ins_pd_keep_lines(&ctx->err, m, p->beam_sel, &ex->pd);
}

const ins_extract_ops ins_extract_reference_ops = {
    .type = "reference",
    .parse = ref_parse,
    .prepare = ref_prepare,
    .run = ref_run,
    .destroy = ref_destroy,
    .collective = true,
    .writes_vtk = true,
};
