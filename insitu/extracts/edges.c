/* extracts/edges.c -- the `edges` extract: feature and boundary edges of a
 * surface (kernels/feature_edges.c) with their seams (extracts/seams.c). */
#include "alloc.h"
#include "context.h"
#include "fields.h"
#include "seams.h"
#include "beam_lines.h"
#include "feature_edges.h"

#include <math.h>

/* ---------------------------------------------------------------- edges extract */

typedef struct edges_priv {
  double angle;
  bool boundary;
  const char *of;           /* source extract, or NULL: the mesh's external surface */
  ins_cfg_node *of_node;
  const ins_extract *src;
  ins_polydata surf;        /* the external surface, when there is no source */
  ins_seam seam;
  /* Cache of the mesh's edges (no source, no fields, no displacement, fixed
   * coordinates): valid while the SEVA state and the coordinate views stay. */
  bool cached;
  uint64_t act_version;
  const void *vis, *x, *y, *z;
  ins_polydata out;
} edges_priv;

static void edges_destroy(ins_extract *ex) {
  edges_priv *p = ex->priv;
  if (!p) return;
  ins_pd_free(&p->surf);
  ins_pd_free(&p->out);
  ins_seam_free(&p->seam);
  ins_free(p);
  ex->priv = NULL;
}

static ins_status edges_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  edges_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(e, p, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  ex->priv = p;
  INS_TRY(ins_cfg_double(e, &ctx->cfg, node, "feature_angle", 30.0, 0.0, 180.0, &p->angle));
  INS_TRY(ins_cfg_bool(e, &ctx->cfg, node, "boundary", true, &p->boundary));
  p->of_node = ins_cfg_get(node, "of");
  INS_TRY(ins_cfg_string(e, &ctx->cfg, node, "of", NULL, &p->of));
  if (p->of) { /* an extract listed before this one */
    for (int i = 0; i < ctx->n_extracts - 1; i++)
      if (strcmp(ctx->extracts[i].name, p->of) == 0) p->src = &ctx->extracts[i];
    if (!p->src || !p->src->ops->writes_vtk || p->src->ops == &ins_extract_edges_ops)
      return ins_cfg_error(e, &ctx->cfg, p->of_node,
                           "'%s' is not a surface-like extract listed before this one", p->of);
    if (ex->nfields)
      return ins_cfg_error(e, &ctx->cfg, ex->fields_node,
                           "with 'of', the edges carry the fields of '%s'; list them there",
                           p->of);
  }
  return INS_OK;
}

/* Edges along partition seams are decided over the ranks (ins_seam_decide,
 * for the mesh surface and for every `of:` source): a boundary edge here that
 * continues on another rank is not drawn, a feature edge across ranks is
 * drawn once.  The seam is found by the coordinates of the seam faces' nodes
 * (computed as the source computed its points) for node-based sources, and by
 * the mesh edges under an isosurface's or cut plane's points (iso_seam). */
static ins_status edges_run_extract(ins_context ctx, ins_extract *ex) {
  edges_priv *p = ex->priv;
  const ins_extract *geo = p->src ? p->src : ex;
  /* The mesh's edges change only with the activity (the SEVA state) or the
   * coordinates: reuse the last result while neither can have changed. */
  const ins_mesh *m = &ctx->mesh;
  bool cacheable = !p->src && ex->nfields == 0 && m->coords_static &&
                   !(ex->displacement_field && ex->displacement_scale != 0.0);
  bool hit = cacheable && p->cached && p->act_version == ctx->act_version &&
             p->vis == ctx->st.vis && p->x == m->x.data && p->y == m->y.data && p->z == m->z.data;
  /* The mesh's edges exchange seam edges with the other ranks (collective):
   * every rank reuses its cache, or none does. */
  const bool exchange = ctx->size > 1;
  if (exchange) {
    int h = hit, all = 0;
    if (ins_mpi_allreduce(&h, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS)
      return INS_CTX_ERR(ctx, INS_ERR_MPI, "extract %s: MPI_Allreduce failed", ex->name);
    hit = all != 0;
  }
  if (hit) {
    ins_status st = &ex->pd == &p->out ? INS_OK : ins_pd_copy(&ctx->err, &ex->pd, &p->out);
    if (st == INS_OK) ex->unchanged = true;
    return st;
  }
  p->cached = false;
  ex->pd_version++;
  const ins_polydata *in = p->src ? &p->src->pd : &p->surf;
  ins_status st = INS_OK;
  if (!p->src) {
    st = ins_surface_build(ctx, ex, &ctx->st, NULL, &p->surf, 180.0);
    if (st == INS_OK) st = ins_pd_keep_lines(&ctx->err, &ctx->mesh, NULL, &p->surf);
  }
  ins_field *disp = NULL;
  if (st == INS_OK && geo->displacement_field && geo->displacement_scale != 0.0)
    st = ins_field_resolve(ctx, geo->displacement_field, &disp);
  if (st == INS_OK) st = ins_seam_build(ctx, geo, disp, &p->seam);
  if (exchange) st = ins_seam_decide(ctx, in, p->angle, p->boundary, &p->seam, st);
  INS_TRY(st);
  INS_TRY(ins_pd_edges(&ctx->err, in, p->angle, p->boundary, &p->seam, &ex->pd));
  if (cacheable) {
    ins_err scratch = {0}; /* a failed cache copy only costs the next step a rebuild */
    if (ins_pd_copy(&scratch, &p->out, &ex->pd) == INS_OK) {
      p->cached = true;
      p->act_version = ctx->act_version;
      p->vis = ctx->st.vis;
      p->x = m->x.data, p->y = m->y.data, p->z = m->z.data;
    }
  }
  return INS_OK;
}

const ins_extract_ops ins_extract_edges_ops = {
    .type = "edges",
    .parse = edges_parse,
    .prepare = NULL,
    .run = edges_run_extract,
    .destroy = edges_destroy,
    .collective = true, /* the mesh's edges exchange seam edges (ins_seam_decide) */
    .writes_vtk = true,
};
