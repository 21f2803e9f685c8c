/* extracts/isosurface.c -- the `isosurface` extract (kernels/hex_cut.c cuts
 * the hexes), and what it shares with the `cutplane` extract (level_set.h). */
#include "alloc.h"
#include "context.h"
#include "fields.h"
#include "level_set.h"
#include "pool.h"

#include <math.h>
#include <string.h>
#include <stdlib.h>

/* ---------------------------------------------------------------- extracts */

void ins_ls_xyz_deformed(void *user, int64_t i, double p[3]) {
  const ins_ls_xyz *u = user;
  ins_extract_node_xyz(u->ctx, u->ex, u->disp, i, p);
}

ins_status ins_ls_priv_new(ins_context ctx, ins_extract *ex, iso_priv **p) {
  *p = ins_calloc(1, sizeof **p);
  INS_CHECK(&ctx->err, *p, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  ex->priv = *p;
  return INS_OK;
}

void ins_ls_destroy(ins_extract *ex) {
  iso_priv *p = ex->priv;
  if (!p) return;
  ins_iso_free(&p->iso);
  ins_contour_free(&p->ct);
  ins_free(p->dist);
  ins_free(p->cut_act);
  ins_free(p);
  ex->priv = NULL;
}

const uint8_t *ins_ls_hex_act(ins_context ctx) {
  const uint8_t *act = ctx->seva_built ? ctx->st.act : NULL;
  if (act && ctx->mesh.n_hex > 0 && !memchr(act, 0, (size_t)ctx->mesh.n_hex)) act = NULL;
  return act;
}

/* Resolve the displacement field an extract asks for (NULL: undeformed). */
ins_status ins_ls_disp(ins_context ctx, const ins_extract *ex, ins_field **disp) {
  *disp = NULL;
  if (ex->displacement_field && ex->displacement_scale != 0.0) {
    INS_TRY(ins_field_resolve(ctx, ex->displacement_field, disp));
    INS_CHECK(&ctx->err, (*disp)->assoc == INS_NODAL && (*disp)->ncomp == 3, INS_ERR_FIELD,
              "extract %s: displacement field '%s' must be a nodal vector", ex->name,
              ex->displacement_field);
  }
  return INS_OK;
}

typedef struct ids_job {
  const ins_mesh *m;
  const ins_iso *iso;
  int32_t *mat;
  int64_t *gid;
} ids_job;

static void ids_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const ids_job *j = arg;
  for (int64_t t = lo; t < hi; t++) {
    const ins_block *b = &j->m->blocks[j->iso->t[t].block];
    j->mat[t] = ins_block_material(b, j->iso->t[t].elem);
    j->gid[t] = ins_block_gid(b, j->iso->t[t].elem);
  }
}

/* The kernel's output as the extract's polydata: geometry, normals, the
 * selected fields (nodal ones interpolated on the edges, element ones as cell
 * data of the hex that made each triangle), material and element id. */
ins_status ins_ls_fill(ins_context ctx, ins_extract *ex, const ins_iso *iso) {
  ins_err *e = &ctx->err;
  ins_polydata *pd = &ex->pd;
  ins_pd_reset(pd);
  INS_TRY(ins_iso_to_polydata(e, iso, pd));
  for (int i = 0; i < ex->nfields; i++) {
    ins_field *f;
    INS_TRY(ins_field_resolve(ctx, ex->fields[i], &f));
    float *out;
    if (f->assoc == INS_NODAL) {
      INS_TRY(ins_pd_point_array(e, pd, f->name, f->ncomp, INS_FLOAT32, iso->nv, (void **)&out));
      ins_iso_interp(iso, f, out);
    } else {
      INS_TRY(ins_pd_cell_array(e, pd, f->name, f->ncomp, INS_FLOAT32, iso->nt, (void **)&out));
      for (int64_t t = 0; t < iso->nt; t++)
        for (int c = 0; c < f->ncomp; c++)
          out[t * f->ncomp + c] = (float)ins_field_elem_get(f, iso->t[t].block, iso->t[t].elem, c);
    }
  }
  int32_t *mat;
  int64_t *gid;
  INS_TRY(ins_pd_cell_array(e, pd, "material", 1, INS_INT32, iso->nt, (void **)&mat));
  INS_TRY(ins_pd_cell_array(e, pd, "element_id", 1, INS_INT64, iso->nt, (void **)&gid));
  ids_job ij = {&ctx->mesh, iso, mat, gid};
  ins_pool_range(ins_iso_out_threads(iso, iso->nt), iso->nt, 16384, ids_range, &ij);
  return INS_OK;
}

/* A name given by a type key (`field:`) must be known like the `fields:`. */
ins_status ins_ls_check_field(ins_context ctx, const ins_cfg_node *n, const char *name) {
  if (!ins_field_known(ctx, name))
    return ins_cfg_error(&ctx->err, &ctx->cfg, n,
                         "unknown field '%s' (not registered by the solver and not derivable)",
                         name);
  return INS_OK;
}

static ins_status isosurface_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  iso_priv *p;
  INS_TRY(ins_ls_priv_new(ctx, ex, &p));
  ins_err *e = &ctx->err;
  p->field_node = ins_cfg_get(node, "field");
  if (!p->field_node) return ins_cfg_error(e, &ctx->cfg, node, "missing key 'field'");
  INS_TRY(ins_cfg_string(e, &ctx->cfg, node, "field", NULL, &p->field));
  if (!ins_cfg_get(node, "values")) return ins_cfg_error(e, &ctx->cfg, node, "missing key 'values'");
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, node, "values", 1, ISO_MAX_LEVELS, p->lev, &p->nlev));
  for (int i = 0; i < p->nlev; i++)
    if (!isfinite(p->lev[i]))
      return ins_cfg_error(e, &ctx->cfg, ins_cfg_get(node, "values"), "values must be finite");
  if (ctx->declared_fields) INS_TRY(ins_ls_check_field(ctx, p->field_node, p->field));
  return INS_OK;
}

/* At the commit: the mesh's hex index, shared by the context's isosurfaces
 * and cut planes, is built once here rather than in a step. */
static ins_status isosurface_prepare(ins_context ctx, ins_extract *ex) {
  iso_priv *p = ex->priv;
  INS_TRY(ins_ls_check_field(ctx, p->field_node, p->field));
  const ins_hexidx *ix;
  return ins_ctx_hexidx(ctx, &ix);
}


typedef struct lev_job {
  const ins_iso *iso;
  const double *lev;
  float *out;
} lev_job;

static void lev_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  const lev_job *j = arg;
  for (int64_t i = lo; i < hi; i++) j->out[i] = (float)j->lev[j->iso->v[i].tag];
}

/* A mesh of quad4 elements and no hexes: the isosurface of a nodal scalar
 * is its contour lines (kernels/planar.c), one two-point line per quad
 * crossing, with the same arrays as the triangles of a hex mesh's
 * isosurface: the level's value and the nodal fields at the points, element
 * fields, material and element_id per line. */
static ins_status contour_fill(ins_context ctx, ins_extract *ex, const iso_priv *p) {
  ins_err *e = &ctx->err;
  const ins_contour *ct = &p->ct;
  ins_polydata *pd = &ex->pd;
  ins_pd_reset(pd);
  INS_TRY(ins_pd_reserve_points(e, pd, ct->nv));
  for (int64_t i = 0; i < ct->nv; i++) memcpy(pd->pts + 3 * i, ct->v[i].p, 3 * sizeof(double));
  pd->npts = ct->nv;
  for (int64_t s = 0; s < ct->ns; s++) INS_TRY(ins_pd_add_line(e, pd, ct->s[s].v, 2));
  for (int i = 0; i < ex->nfields; i++) {
    ins_field *f;
    INS_TRY(ins_field_resolve(ctx, ex->fields[i], &f));
    float *out;
    if (f->assoc == INS_NODAL) {
      INS_TRY(ins_pd_point_array(e, pd, f->name, f->ncomp, INS_FLOAT32, ct->nv, (void **)&out));
      for (int64_t k = 0; k < ct->nv; k++)
        for (int c = 0; c < f->ncomp; c++) {
          const double a = ins_field_nodal_get(f, ct->v[k].a, c), b = ins_field_nodal_get(f, ct->v[k].b, c);
          out[k * f->ncomp + c] = (float)(a + ct->v[k].t * (b - a));
        }
    } else {
      INS_TRY(ins_pd_cell_array(e, pd, f->name, f->ncomp, INS_FLOAT32, ct->ns, (void **)&out));
      for (int64_t s = 0; s < ct->ns; s++)
        for (int c = 0; c < f->ncomp; c++)
          out[s * f->ncomp + c] = (float)ins_field_elem_get(f, ct->s[s].block, ct->s[s].elem, c);
    }
  }
  int32_t *mat;
  int64_t *gid;
  INS_TRY(ins_pd_cell_array(e, pd, "material", 1, INS_INT32, ct->ns, (void **)&mat));
  INS_TRY(ins_pd_cell_array(e, pd, "element_id", 1, INS_INT64, ct->ns, (void **)&gid));
  for (int64_t s = 0; s < ct->ns; s++) {
    const ins_block *b = &ctx->mesh.blocks[ct->s[s].block];
    mat[s] = ins_block_material(b, ct->s[s].elem);
    gid[s] = ins_block_gid(b, ct->s[s].elem);
  }
  float *lv;
  INS_TRY(ins_pd_point_array(e, pd, p->field, 1, INS_FLOAT32, ct->nv, (void **)&lv));
  for (int64_t i = 0; i < ct->nv; i++) lv[i] = (float)p->lev[ct->v[i].tag];
  return INS_OK;
}

static bool quads_only(const ins_mesh *m) {
  if (m->n_hex > 0) return false;
  for (int b = 0; b < m->n_blocks; b++)
    if (m->blocks[b].type == INS_QUAD4 && m->blocks[b].n > 0) return true;
  return false;
}

static ins_status isosurface_run(ins_context ctx, ins_extract *ex) {
  iso_priv *p = ex->priv;
  ins_err *e = &ctx->err;
  ins_field *f, *disp;
  INS_TRY(ins_field_resolve(ctx, p->field, &f));
  INS_CHECK(e, f->assoc == INS_NODAL, INS_ERR_FIELD,
            "extract %s: isosurface field '%s' is an element field; it needs nodal values",
            ex->name, p->field);
  INS_CHECK(e, f->ncomp == 1, INS_ERR_FIELD,
            "extract %s: isosurface field '%s' has %d components; name a scalar such as "
            "'%s_magnitude' or '%s_x'",
            ex->name, p->field, f->ncomp, p->field, p->field);
  INS_TRY(ins_ls_disp(ctx, ex, &disp));
  ins_ls_xyz u = {ctx, ex, disp};
  if (quads_only(&ctx->mesh)) {
    INS_TRY(ins_planar_contour(e, &ctx->mesh, &f->comp[0], p->lev, p->nlev,
                               ctx->seva_built ? ctx->st.shell_act : NULL,
                               disp ? ins_ls_xyz_deformed : NULL, &u, &p->ct));
    return contour_fill(ctx, ex, p);
  }
  ins_iso_reset(&p->iso);
  INS_TRY(ins_ctx_hexidx(ctx, &p->iso.idx));
  INS_TRY(ins_iso_levels(e, &p->iso, &ctx->mesh, &f->comp[0], p->lev, p->nlev, 0,
                         ins_ls_hex_act(ctx), disp ? ins_ls_xyz_deformed : NULL, &u,
                         ctx->threads));
  INS_TRY(ins_ls_fill(ctx, ex, &p->iso));
  float *lv;
  INS_TRY(ins_pd_point_array(e, &ex->pd, p->field, 1, INS_FLOAT32, p->iso.nv, (void **)&lv));
  lev_job lj = {&p->iso, p->lev, lv};
  ins_pool_range(ins_iso_out_threads(&p->iso, p->iso.nv), p->iso.nv, 16384, lev_range, &lj);
  return INS_OK;
}

const ins_extract_ops ins_extract_isosurface_ops = {
    .type = "isosurface",
    .parse = isosurface_parse,
    .prepare = isosurface_prepare,
    .run = isosurface_run,
    .destroy = ins_ls_destroy,
    .collective = false,
    .writes_vtk = true,
};


const ins_iso *ins_iso_of(const ins_extract *ex) {
  if ((ex->ops != &ins_extract_isosurface_ops && ex->ops != &ins_extract_cutplane_ops) || !ex->priv)
    return NULL;
  return &((const iso_priv *)ex->priv)->iso;
}
