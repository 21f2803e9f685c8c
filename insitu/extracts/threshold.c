/*
 * threshold.c -- the `threshold` extract: the external surface of the
 * elements whose scalar lies in a range.
 *
 * A threshold is just another activity vector (the SEVA design): the selection is
 * combined with the solver's activity and drawn through a SEVA state over the
 * same topology (ctx->seva), so no second face structure is built.  Between
 * output steps only the elements whose selection changed are touched
 * (ins_seva_state_update), as for element failure; a full recompute is done
 * when many changed, where it is cheaper.  Under MPI the partners of
 * partition faces are exchanged every run (ins_seva_exchange_remote), so a
 * face between a selected element and an unselected one on another rank is
 * drawn, and one between two selected elements is not.  Shells and beams are
 * selected by the same rule (beams drawn as lines when selected).
 */
#include "alloc.h"
#include "context.h"
#include "fields.h"
#include "threshold.h"
#include "beam_lines.h"

#include <math.h>

void ins_threshold_select(const ins_mesh *m, const ins_field *f, double lo, double hi, bool any,
                          const uint8_t *hex_act, const uint8_t *shell_act, uint8_t *hex_sel,
                          uint8_t *shell_sel, uint8_t *beam_sel, uint8_t *node_in) {
  if (f->assoc == INS_NODAL && node_in) /* one pass over the nodes, then bytes per element */
    for (int64_t i = 0; i < m->n_nodes; i++) {
      double v = ins_field_nodal_get(f, i, 0);
      node_in[i] = v >= lo && v <= hi;
    }
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type == INS_BEAM2 && !beam_sel) continue;
    uint8_t *out = bk->type == INS_HEX8 ? hex_sel : bk->type == INS_QUAD4 ? shell_sel : beam_sel;
    const uint8_t *act = bk->type == INS_HEX8 ? hex_act : bk->type == INS_QUAD4 ? shell_act : NULL;
    for (int64_t k = 0; k < bk->n; k++) {
      int64_t i = bk->first + k;
      bool sel = false;
      if (act ? act[i] : ins_block_active(bk, k)) {
        if (f->assoc == INS_ELEMENT) {
          double v = ins_field_elem_get(f, b, k, 0);
          sel = v >= lo && v <= hi;
        } else {
          int nin = 0;
          for (int j = 0; j < bk->npe; j++) {
            int64_t n = ins_block_node(bk, k, j);
            if (node_in) {
              nin += node_in[n];
            } else {
              double v = ins_field_nodal_get(f, n, 0);
              nin += v >= lo && v <= hi;
            }
          }
          sel = any ? nin > 0 : nin == bk->npe;
        }
      }
      out[i] = sel;
    }
  }
}

typedef struct thr_priv {
  const char *field;
  ins_cfg_node *field_node;
  double lo, hi;
  bool any;
  double feature_angle;
  bool have_state;
  ins_seva_state st;       /* the threshold's own visibility over ctx->seva */
  uint8_t *hex_new, *shell_new, *remote_new, *beam_new, *node_in;
  int64_t *list;           /* changed hexes, shells, remote entries */
  int64_t list_cap;
} thr_priv;

static void thr_destroy(ins_extract *ex) {
  thr_priv *p = ex->priv;
  if (!p) return;
  ins_seva_state_free(&p->st);
  ins_free(p->hex_new);
  ins_free(p->shell_new);
  ins_free(p->remote_new);
  ins_free(p->beam_new);
  ins_free(p->node_in);
  ins_free(p->list);
  ins_free(p);
  ex->priv = NULL;
}

static ins_status thr_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  thr_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(e, p, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  ex->priv = p;
  p->field_node = ins_cfg_get(node, "field");
  if (!p->field_node) return ins_cfg_error(e, &ctx->cfg, node, "missing key 'field'");
  INS_TRY(ins_cfg_string(e, &ctx->cfg, node, "field", NULL, &p->field));
  ins_cfg_node *rn = ins_cfg_get(node, "range");
  if (!rn) return ins_cfg_error(e, &ctx->cfg, node, "missing key 'range'");
  double r[2];
  int n;
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, node, "range", 2, 2, r, &n));
  if (isnan(r[0]) || isnan(r[1]) || r[0] > r[1])
    return ins_cfg_error(e, &ctx->cfg, rn, "range must be [low, high] with low <= high");
  p->lo = r[0];
  p->hi = r[1];
  static const char *const modes[] = {"all", "any", NULL};
  int mode;
  INS_TRY(ins_cfg_enum(e, &ctx->cfg, node, "nodes", modes, 0, &mode));
  p->any = mode == 1;
  INS_TRY(ins_cfg_double(e, &ctx->cfg, node, "feature_angle", 30.0, 0.0, 180.0,
                         &p->feature_angle));
  if (ctx->declared_fields && !ins_field_known(ctx, p->field))
    return ins_cfg_error(e, &ctx->cfg, p->field_node,
                         "unknown field '%s' (not registered by the solver and not derivable)",
                         p->field);
  return INS_OK;
}

static ins_status thr_prepare(ins_context ctx, ins_extract *ex) {
  thr_priv *p = ex->priv;
  ins_err *e = &ctx->err;
  if (!ins_field_known(ctx, p->field))
    return ins_cfg_error(e, &ctx->cfg, p->field_node,
                         "unknown field '%s' (not registered by the solver and not derivable)",
                         p->field);
  const ins_seva *s = &ctx->seva;
  /* A commit retried after a failure prepares again: drop the earlier buffers. */
  ins_seva_state_free(&p->st);
  ins_free(p->hex_new);
  ins_free(p->shell_new);
  ins_free(p->remote_new);
  ins_free(p->beam_new);
  ins_free(p->node_in);
  p->hex_new = p->shell_new = p->remote_new = p->beam_new = p->node_in = NULL;
  INS_TRY(ins_seva_state_init(e, s, &p->st));
  p->have_state = false; /* the first run recomputes in full */
  p->hex_new = ins_malloc((size_t)(s->n_hex > 0 ? s->n_hex : 1));
  p->shell_new = ins_malloc((size_t)(s->n_shell > 0 ? s->n_shell : 1));
  p->remote_new = ins_malloc((size_t)(ins_seva_n_remote_act(s) > 0 ? ins_seva_n_remote_act(s) : 1));
  p->beam_new = ins_malloc((size_t)(ctx->mesh.n_beam > 0 ? ctx->mesh.n_beam : 1));
  p->node_in = ins_malloc((size_t)(ctx->mesh.n_nodes > 0 ? ctx->mesh.n_nodes : 1));
  INS_CHECK(e, p->hex_new && p->shell_new && p->remote_new && p->beam_new && p->node_in,
            INS_ERR_NOMEM,
            "extract %s: out of memory for the selection of %lld hexes", ex->name,
            (long long)s->n_hex);
  return INS_OK;
}

/* Changed entries of a new selection against the state's: listed, copied in. */
static int64_t diff(const uint8_t *nw, uint8_t *cur, int64_t n, int64_t *list, int64_t max) {
  int64_t c = 0;
  for (int64_t i = 0; i < n; i++)
    if (nw[i] != cur[i]) {
      if (c < max) list[c] = i;
      c++;
      cur[i] = nw[i];
    }
  return c;
}

static ins_status select_local(ins_context ctx, thr_priv *p) {
  ins_field *f;
  INS_TRY(ins_field_resolve(ctx, p->field, &f));
  INS_CHECK(&ctx->err, f->ncomp == 1, INS_ERR_FIELD,
            "threshold field '%s' has %d components; name a scalar such as '%s_magnitude'",
            p->field, f->ncomp, p->field);
  ins_threshold_select(&ctx->mesh, f, p->lo, p->hi, p->any, ctx->st.act, ctx->st.shell_act,
                       p->hex_new, p->shell_new, p->beam_new, p->node_in);
  return INS_OK;
}

/* Collective: every rank reaches the exchange, even after a local error
 * (prepare ran on every rank at commit, or no extract runs). */
static ins_status thr_run(ins_context ctx, ins_extract *ex) {
  thr_priv *p = ex->priv;
  const ins_seva *s = &ctx->seva;
  ins_status st = select_local(ctx, p);
  if (st != INS_OK) {
    memcpy(p->hex_new, p->st.act, (size_t)s->n_hex);
    memcpy(p->shell_new, p->st.shell_act, (size_t)s->n_shell);
  }
  ins_status xs = ins_seva_exchange_remote(INS_PART(ctx), p->hex_new, p->shell_new, p->remote_new);
  INS_TRY(st);
  INS_TRY(xs);
  /* Incremental when few changed (a changed element touches its 6 faces and
   * their partners; a full pass touches every hex once). */
  int64_t max = s->n_hex / 16 + 16;
  INS_TRY(ins_reserve(&ctx->err, (void **)&p->list, &p->list_cap, max, sizeof *p->list));
  int64_t nh = diff(p->hex_new, p->st.act, s->n_hex, p->list, max);
  int64_t ns = diff(p->shell_new, p->st.shell_act, s->n_shell, p->list + (nh < max ? nh : max),
                    max - (nh < max ? nh : max));
  bool full = !p->have_state || nh + ns > max;
  if (!full) ins_seva_state_update(s, &p->st, p->list, nh, p->list + nh, ns);
  int64_t nr = diff(p->remote_new, p->st.remote_act, ins_seva_n_remote_act(s), p->list, full ? 0 : max);
  if (!full && nr > max) full = true;
  if (full)
    ins_seva_state_full(s, &p->st);
  else
    ins_seva_state_update_remote(s, &p->st, p->list, nr);
  p->have_state = true;
  INS_TRY(ins_surface_build(ctx, ex, &p->st, NULL, &ex->pd, p->feature_angle));
  return ins_pd_keep_lines(&ctx->err, &ctx->mesh, p->beam_new, &ex->pd);
}

const ins_extract_ops ins_extract_threshold_ops = {
    .type = "threshold",
    .parse = thr_parse,
    .prepare = thr_prepare,
    .run = thr_run,
    .destroy = thr_destroy,
    .collective = true,
    .writes_vtk = true,
};
