/* extracts/cutplane.c -- the `cutplane` extract: the zero isosurface of the
 * signed distance to each plane (paper: "a cut plane is an isosurface of the
 * distance"), with the chosen fields interpolated onto it. */
#include "alloc.h"
#include "plane_clip.h"
#include "context.h"
#include "level_set.h"

#include <math.h>
#include <stdlib.h>
#ifdef _OPENMP
#include <omp.h>
#define OMP(x) _Pragma(#x)
#else
#define OMP(x)
#endif

static ins_status cutplane_prepare(ins_context ctx, ins_extract *ex) {
  (void)ex;
  const ins_hexidx *ix;
  return ins_ctx_hexidx(ctx, &ix);
}

static ins_status cutplane_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  iso_priv *p;
  INS_TRY(ins_ls_priv_new(ctx, ex, &p));
  ins_err *e = &ctx->err;
  ins_cfg_node *planes = ins_cfg_get(node, "planes");
  bool single = ins_cfg_get(node, "point") || ins_cfg_get(node, "normal");
  if (planes && single)
    return ins_cfg_error(e, &ctx->cfg, planes, "give either 'planes' or 'point' and 'normal'");
  if (!planes) {
    p->nplanes = 1;
    return ins_cfg_plane(&ctx->err, &ctx->cfg, node, p->pt[0], p->nrm[0]);
  }
  if (planes->kind != INS_CFG_SEQ || planes->n < 1 || planes->n > CUT_MAX_PLANES)
    return ins_cfg_error(e, &ctx->cfg, planes, "expected a list of 1 to %d planes, each a map "
                                                "with 'point' and 'normal'", CUT_MAX_PLANES);
  for (int i = 0; i < planes->n; i++) {
    ins_cfg_node *m = planes->child[i];
    m->used = true;
    if (m->kind != INS_CFG_MAP)
      return ins_cfg_error(e, &ctx->cfg, m, "a plane is a map with 'point' and 'normal'");
    INS_TRY(ins_cfg_plane(&ctx->err, &ctx->cfg, m, p->pt[i], p->nrm[i]));
  }
  p->nplanes = planes->n;
  return INS_OK;
}

/* The cut's geometry depends on the coordinates, the planes and the hex
 * activity only: with coordinates declared static (ins_mesh_set_coords_static)
 * and no displacement, it is kept while the activity the kernel saw is
 * unchanged, and a step only re-interpolates the fields onto it. */
static bool cut_cache_valid(ins_context ctx, const iso_priv *p, const ins_field *disp) {
  if (!p->cut_cached || disp || !ctx->mesh.coords_static) return false;
  const uint8_t *act = ins_ls_hex_act(ctx);
  if ((act != NULL) != p->cut_act_set) return false;
  return !act || memcmp(act, p->cut_act, (size_t)ctx->mesh.n_hex) == 0;
}

static ins_status cutplane_run(ins_context ctx, ins_extract *ex) {
  iso_priv *p = ex->priv;
  ins_err *e = &ctx->err;
  const ins_mesh *m = &ctx->mesh;
  ins_field *disp;
  INS_TRY(ins_ls_disp(ctx, ex, &disp));
  if (cut_cache_valid(ctx, p, disp)) {
    p->cut_reused++;
  } else {
    p->cut_cached = false;
    ins_ls_xyz u = {ctx, ex, disp};
    const uint8_t *act = ins_ls_hex_act(ctx);
    ins_iso_reset(&p->iso);
    INS_TRY(ins_ctx_hexidx(ctx, &p->iso.idx));
    ins_view dv = {p->dist, INS_FLOAT64, sizeof(double)};
    static const double zero = 0.0;
    for (int k = 0; k < p->nplanes; k++) {
      const double *q = p->pt[k], *n = p->nrm[k];
      double pl[6] = {q[0], q[1], q[2], n[0], n[1], n[2]};
      if (disp) { /* distances of the deformed nodes */
        INS_TRY(ins_reserve(e, (void **)&p->dist, &p->dist_cap, m->n_nodes > 0 ? m->n_nodes : 1,
                            sizeof *p->dist));
        dv.data = p->dist;
        for (int64_t i = 0; i < m->n_nodes; i++) {
          double x[3];
          ins_extract_node_xyz(ctx, ex, disp, i, x);
          p->dist[i] = (x[0] - q[0]) * n[0] + (x[1] - q[1]) * n[1] + (x[2] - q[2]) * n[2];
        }
      }
      /* undeformed: the kernel takes the distances from the coordinates */
      p->iso.plane = disp ? NULL : pl;
      p->iso.grad = n; /* the gradient of the signed distance is the unit normal */
      ins_status st = ins_iso_levels(e, &p->iso, m, &dv, &zero, 1, k, act,
                                     disp ? ins_ls_xyz_deformed : NULL, &u, ctx->threads);
      p->iso.plane = NULL;
      INS_TRY(st);
    }
    if (m->coords_static && !disp) {
      p->cut_act_set = act != NULL;
      if (act) {
        INS_TRY(ins_reserve(e, (void **)&p->cut_act, &p->cut_act_cap, m->n_hex > 0 ? m->n_hex : 1,
                            1));
        memcpy(p->cut_act, act, (size_t)m->n_hex);
      }
      p->cut_cached = true;
    }
  }
  INS_TRY(ins_ls_fill(ctx, ex, &p->iso));
  int32_t *pl;
  INS_TRY(ins_pd_cell_array(e, &ex->pd, "plane", 1, INS_INT32, p->iso.nt, (void **)&pl));
  for (int64_t t = 0; t < p->iso.nt; t++) pl[t] = p->iso.t[t].tag;
  return INS_OK;
}

/* A failed run leaves no cut cached that it did not finish. */
static void cutplane_on_failure(ins_extract *ex) { ((iso_priv *)ex->priv)->cut_cached = false; }

int64_t ins_cutplane_reused(const ins_extract *ex) {
  return ex->ops == &ins_extract_cutplane_ops && ex->priv ? ((const iso_priv *)ex->priv)->cut_reused
                                                          : -1;
}

const ins_extract_ops ins_extract_cutplane_ops = {
    .type = "cutplane",
    .parse = cutplane_parse,
    .prepare = cutplane_prepare,
    .run = cutplane_run,
    .on_failure = cutplane_on_failure,
    .destroy = ins_ls_destroy,
    .collective = false,
    .writes_vtk = true,
};
