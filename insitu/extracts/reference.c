/* extracts/reference.c -- the `reference` extract: a named set of faces drawn
 * as its own surface (a side set, or the boundary of the elements of some
 * materials or blocks), built by ins_surface_build like every other surface. */
#include "alloc.h"
#include "context.h"
#include "beam_lines.h"
#include "fields.h"
#include "locate.h"
#include <stdlib.h>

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
  /* wall_shear: {velocity, viscosity}: the wall shear stress on every face */
  const char *ws_velocity;  /* NULL: not asked for */
  double viscosity;
  int64_t (*gid_hex)[2];    /* (global element id, hex) of every hex, sorted */
  int64_t n_gid_hex;
} ref_priv;

static void ref_destroy(ins_extract *ex) {
  ref_priv *p = ex->priv;
  if (!p) return;
  ins_seva_state_free(&p->st);
  ins_free(p->shell_off);
  ins_free(p->beam_sel);
  ins_free(p->gid_hex);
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
  ins_cfg_node *ws = ins_cfg_get(node, "wall_shear");
  if (ws) {
    if (ws->kind != INS_CFG_MAP)
      return ins_cfg_error(e, &ctx->cfg, ws, "expected a map {velocity: FIELD, viscosity: MU}");
    INS_TRY(ins_cfg_string(e, &ctx->cfg, ws, "velocity", "velocity", &p->ws_velocity));
    INS_CHECK(e, ins_cfg_get(ws, "viscosity"), INS_ERR_CONFIG,
              "%s:%d:%d: extracts.%s.wall_shear: needs 'viscosity' (the dynamic viscosity mu)",
              ctx->cfg.file, ws->line, ws->col, ex->name);
    INS_TRY(ins_cfg_double(e, &ctx->cfg, ws, "viscosity", 0.0, 0.0, 1e300, &p->viscosity));
    INS_TRY(ins_extract_need_field(ctx, p->ws_velocity));
  }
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

static int cmp_pair(const void *a, const void *b) {
  const int64_t *x = a, *y = b;
  if (x[0] != y[0]) return x[0] < y[0] ? -1 : 1;
  return x[1] < y[1] ? -1 : x[1] > y[1];
}

/* The hex of every global element id (the faces know their element by it). */
static ins_status gid_table(ins_context ctx, ins_extract *ex, ref_priv *p) {
  const ins_mesh *m = &ctx->mesh;
  p->gid_hex = ins_malloc((size_t)(m->n_hex > 0 ? m->n_hex : 1) * sizeof *p->gid_hex);
  INS_CHECK(&ctx->err, p->gid_hex, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  int64_t n = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_HEX8) continue;
    for (int64_t k = 0; k < bk->n; k++) {
      p->gid_hex[n][0] = ins_block_gid(bk, k);
      p->gid_hex[n++][1] = bk->first + k;
    }
  }
  qsort(p->gid_hex, (size_t)n, sizeof *p->gid_hex, cmp_pair);
  p->n_gid_hex = n;
  return INS_OK;
}

static int64_t hex_of_gid(const ref_priv *p, int64_t gid) {
  int64_t lo = 0, hi = p->n_gid_hex;
  while (lo < hi) {
    int64_t mid = lo + (hi - lo) / 2;
    if (p->gid_hex[mid][0] < gid)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo < p->n_gid_hex && p->gid_hex[lo][0] == gid ? p->gid_hex[lo][1] : -1;
}

/* The wall shear stress on every face of the surface: tau = mu (L + L^T) n
 * with its normal part taken off, n the face's unit normal into the element
 * (the fluid side of a wall), L the velocity gradient of the element at its
 * centre (exact for a linear flow).  Cell arrays wall_shear (the vector, in
 * the direction the fluid drags the wall) and wall_shear_magnitude; NaN on
 * lines and on faces whose element has no gradient. */
static ins_status wall_shear(ins_context ctx, ins_extract *ex, ref_priv *p) {
  ins_polydata *pd = &ex->pd;
  const ins_mesh *m = &ctx->mesh;
  ins_field *u;
  INS_TRY(ins_field_resolve(ctx, p->ws_velocity, &u));
  INS_CHECK(&ctx->err, u->assoc == INS_NODAL && u->ncomp == 3, INS_ERR_FIELD,
            "extract %s: wall_shear needs a nodal vector velocity; '%s' is not one", ex->name,
            p->ws_velocity);
  ins_array *ga = ins_pd_find_cell_array(pd, "element_id");
  const int64_t nc = pd->nverts + pd->nlines + pd->npolys;
  float *tw, *tm;
  INS_TRY(ins_pd_cell_array(&ctx->err, pd, "wall_shear", 3, INS_FLOAT32, nc, (void **)&tw));
  INS_TRY(ins_pd_cell_array(&ctx->err, pd, "wall_shear_magnitude", 1, INS_FLOAT32, nc,
                            (void **)&tm));
  for (int64_t k = 0; k < nc; k++) tw[3 * k] = tw[3 * k + 1] = tw[3 * k + 2] = tm[k] = NAN;
  if (!ga) return INS_OK;
  const int64_t *gid = ga->data;
  for (int64_t q = 0; q < pd->npolys; q++) {
    const int64_t cell = pd->nverts + pd->nlines + q;
    int64_t h = hex_of_gid(p, gid[cell]), nodes[8];
    double X[8][3], v[8][3], L[9];
    if (h < 0 || !ins_loc_hex(m, h, nodes, X)) continue;
    for (int j = 0; j < 8; j++)
      for (int c = 0; c < 3; c++) v[j][c] = ins_field_nodal_get(u, nodes[j], c);
    if (!ins_hex8_center_gradient(X, v, L, NULL)) continue;
    /* face normal (Newell) and centre; oriented into the element */
    double n[3] = {0, 0, 0}, fc[3] = {0, 0, 0}, hc[3] = {0, 0, 0};
    const int64_t a = pd->poly_off[q], b = pd->poly_off[q + 1];
    for (int64_t k = a; k < b; k++) {
      const double *x0 = pd->pts + 3 * pd->poly_conn[k];
      const double *x1 = pd->pts + 3 * pd->poly_conn[k + 1 < b ? k + 1 : a];
      n[0] += (x0[1] - x1[1]) * (x0[2] + x1[2]);
      n[1] += (x0[2] - x1[2]) * (x0[0] + x1[0]);
      n[2] += (x0[0] - x1[0]) * (x0[1] + x1[1]);
      for (int c = 0; c < 3; c++) fc[c] += x0[c] / (double)(b - a);
    }
    for (int j = 0; j < 8; j++)
      for (int c = 0; c < 3; c++) hc[c] += 0.125 * X[j][c];
    double nn = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(nn > 0)) continue;
    double side = 0;
    for (int c = 0; c < 3; c++) side += (hc[c] - fc[c]) * n[c];
    for (int c = 0; c < 3; c++) n[c] *= (side < 0 ? -1.0 : 1.0) / nn;
    double t[3], tn = 0;
    for (int r = 0; r < 3; r++) {
      t[r] = 0;
      for (int c = 0; c < 3; c++) t[r] += p->viscosity * (L[3 * r + c] + L[3 * c + r]) * n[c];
      tn += t[r] * n[r];
    }
    double s2 = 0;
    for (int r = 0; r < 3; r++) {
      t[r] -= tn * n[r];
      tw[3 * cell + r] = (float)t[r];
      s2 += t[r] * t[r];
    }
    tm[cell] = (float)sqrt(s2);
  }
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
  ins_free(p->gid_hex);
  p->gid_hex = NULL;
  p->n_gid_hex = 0;
  if (p->ws_velocity) INS_TRY(gid_table(ctx, ex, p));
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
    if (p->ws_velocity) INS_TRY(wall_shear(ctx, ex, p));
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
  if (p->ws_velocity) INS_TRY(wall_shear(ctx, ex, p));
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
