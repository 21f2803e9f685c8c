/*
 * extracts/vector_grid.c -- the `vector_grid` extract (paper, "Vector Grids").
 *
 * A regular grid given by a box (or a plane) and its dimensions, independent of
 * the mesh resolution.  Each grid point is located once (bounding-box index,
 * then the inverse isoparametric map) and its element and shape-function values
 * are kept; every step the chosen vector and fields are evaluated with the
 * element's own shape functions, never resampled.  The grid is located again
 * only when the mesh moves.  Points outside the mesh are left out, and so are
 * points whose element has failed.
 *
 * Output: one vertex cell per found grid point carrying the vector, and
 * optionally an arrow glyph per point (a square shaft and a pyramid head as
 * polygons) scaled by the vector's magnitude or of fixed length.  Every point
 * of a glyph carries its grid point's values, so a scene colours glyphs by any
 * of them; `color_by` adds a scalar point array "color".
 *
 * A point on a face, edge or corner lies in several elements.  Each is kept as
 * a candidate, and the point is evaluated in the active candidate with the
 * smallest global element id, so the choice does not depend on how the mesh
 * is partitioned (nor on which element the index lists first): a point
 * between a failed and a live element shows with the live one at any rank
 * count.  Under MPI every rank locates the grid in its own elements and the
 * choice is agreed by one reduction (minimum id per point) whenever the grid
 * is located again or the activity of some candidate changed.  The automatic
 * glyph scale uses the global largest magnitude.  The extract is collective
 * for these reductions.
 */
#include "alloc.h"
#include "clock.h"
#include "context.h"
#include "fields.h"
#include "locate.h"

#include <limits.h>
#include <math.h>

typedef struct vg_point {
  int64_t index;     /* linear grid index i + nx*(j + ny*k) */
  int64_t h;         /* hex */
  int64_t nodes[8];
  double N[8];
  double x[3];
} vg_point;

typedef struct vgrid {
  bool plane;
  double origin[3], axis[3][3]; /* point(i,j,k) = origin + sum_d t_d * axis[d] */
  int dim[3];
  const char *vector;
  const char *color_by;
  bool glyph, fixed;
  double scale_factor;           /* 0: automatic */
  double spacing;                /* smallest grid spacing */
  ins_locator loc;
  vg_point *pt;
  int64_t npt, pt_cap;
  /* Candidates: the hexes containing grid point i are cand_h[cand_off[i] ..
   * cand_off[i+1]-1] with natural coordinates cand_xi (3 each). */
  int64_t *cand_off;             /* per grid point + 1 */
  int64_t *cand_h, cand_cap;
  double *cand_xi;
  int64_t cand_xi_cap;
  int64_t *mykey;                /* per grid point: smallest global id of an active candidate
                                    here, INT64_MAX none */
  int64_t *key;                  /* the same agreed over the ranks */
  bool located;
  bool static_mesh;              /* skip the per-step check for moved nodes */
  double locate_seconds;
} vgrid;

static const char *const glyph_words[] = {"arrow", "none", NULL};
static const char *const scale_words[] = {"magnitude", "fixed", NULL};

static int64_t grid_count(const vgrid *g) { return (int64_t)g->dim[0] * g->dim[1] * g->dim[2]; }

static void grid_point(const vgrid *g, int64_t idx, double p[3]) {
  int64_t i = idx % g->dim[0], j = (idx / g->dim[0]) % g->dim[1], k = idx / g->dim[0] / g->dim[1];
  double t[3] = {g->dim[0] > 1 ? (double)i / (g->dim[0] - 1) : 0.5,
                 g->dim[1] > 1 ? (double)j / (g->dim[1] - 1) : 0.5,
                 g->dim[2] > 1 ? (double)k / (g->dim[2] - 1) : 0.5};
  if (g->plane) t[2] = 0.0;
  for (int d = 0; d < 3; d++)
    p[d] = g->origin[d] + t[0] * g->axis[0][d] + t[1] * g->axis[1][d] + t[2] * g->axis[2][d];
}

static ins_status vg_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  vgrid *g = ins_calloc(1, sizeof *g);
  INS_CHECK(e, g, INS_ERR_NOMEM, "out of memory for vector grid '%s'", ex->name);
  ex->priv = g;
  if (ex->displacement_field)
    return ins_cfg_error(e, cfg, ins_cfg_get(node, "displacement_field"),
                         "a vector grid samples the mesh as the solver moves it; "
                         "displacement_field is not supported here");
  INS_TRY(ins_cfg_string(e, cfg, node, "vector", "velocity", &g->vector));
  INS_TRY(ins_extract_need_field(ctx, g->vector)); /* output.overlap copies it */
  INS_TRY(ins_cfg_string(e, cfg, node, "color_by", NULL, &g->color_by));
  int gl, sc;
  INS_TRY(ins_cfg_enum(e, cfg, node, "glyph", glyph_words, 0, &gl));
  INS_TRY(ins_cfg_enum(e, cfg, node, "scale", scale_words, 0, &sc));
  g->glyph = gl == 0;
  g->fixed = sc == 1;
  INS_TRY(ins_cfg_double(e, cfg, node, "scale_factor", 0.0, 0.0, 1e30, &g->scale_factor));
  INS_TRY(ins_cfg_bool(e, cfg, node, "static_mesh", false, &g->static_mesh));
  ins_cfg_node *box = ins_cfg_get(node, "box"), *plane = ins_cfg_get(node, "plane");
  if (!box == !plane)
    return ins_cfg_error(e, cfg, node, "a vector grid needs exactly one of 'box' or 'plane'");
  double v[3];
  int n;
  double dims[3];
  int nd;
  if (box) {
    if (box->kind != INS_CFG_MAP)
      return ins_cfg_error(e, cfg, box, "expected a map with 'min' and 'max'");
    double lo[3], hi[3];
    INS_CHECK(e, ins_cfg_get(box, "min") && ins_cfg_get(box, "max"), INS_ERR_CONFIG,
              "%s:%d:%d: extracts.%s.box: needs 'min' and 'max'", cfg->file, box->line, box->col,
              ex->name);
    INS_TRY(ins_cfg_doubles(e, cfg, box, "min", 3, 3, lo, &n));
    INS_TRY(ins_cfg_doubles(e, cfg, box, "max", 3, 3, hi, &n));
    for (int d = 0; d < 3; d++) {
      if (!(hi[d] >= lo[d]))
        return ins_cfg_error(e, cfg, ins_cfg_get(box, "max"), "max must not be below min");
      g->origin[d] = lo[d];
      for (int a = 0; a < 3; a++) g->axis[a][d] = a == d ? hi[d] - lo[d] : 0.0;
    }
  } else {
    g->plane = true;
    if (plane->kind != INS_CFG_MAP)
      return ins_cfg_error(e, cfg, plane, "expected a map with 'origin', 'u' and 'v'");
    INS_CHECK(e, ins_cfg_get(plane, "origin") && ins_cfg_get(plane, "u") && ins_cfg_get(plane, "v"),
              INS_ERR_CONFIG, "%s:%d:%d: extracts.%s.plane: needs 'origin', 'u' and 'v'",
              cfg->file, plane->line, plane->col, ex->name);
    INS_TRY(ins_cfg_doubles(e, cfg, plane, "origin", 3, 3, g->origin, &n));
    INS_TRY(ins_cfg_doubles(e, cfg, plane, "u", 3, 3, v, &n));
    memcpy(g->axis[0], v, sizeof v);
    INS_TRY(ins_cfg_doubles(e, cfg, plane, "v", 3, 3, v, &n));
    memcpy(g->axis[1], v, sizeof v);
  }
  ins_cfg_node *dn = ins_cfg_get(node, "dims");
  if (!dn) return ins_cfg_error(e, cfg, node, "missing key 'dims'");
  INS_TRY(ins_cfg_doubles(e, cfg, node, "dims", g->plane ? 2 : 3, g->plane ? 2 : 3, dims, &nd));
  g->dim[2] = 1;
  int64_t total = 1;
  for (int d = 0; d < nd; d++) {
    if (!(dims[d] >= 1 && dims[d] <= 100000 && dims[d] == floor(dims[d])))
      return ins_cfg_error(e, cfg, dn, "dims must be whole numbers in 1..100000");
    g->dim[d] = (int)dims[d];
    total *= g->dim[d];
  }
  if (total > 100000000)
    return ins_cfg_error(e, cfg, dn, "%lld grid points is more than the limit of 10^8",
                         (long long)total);
  g->spacing = INFINITY;
  for (int d = 0; d < nd; d++) {
    double len = sqrt(g->axis[d][0] * g->axis[d][0] + g->axis[d][1] * g->axis[d][1] +
                      g->axis[d][2] * g->axis[d][2]);
    if (g->dim[d] > 1 && len > 0) g->spacing = fmin(g->spacing, len / (g->dim[d] - 1));
  }
  if (!isfinite(g->spacing)) g->spacing = 0.0;
  return INS_OK;
}

static ins_status check_field(ins_context ctx, ins_extract *ex, const char *key, const char *name) {
  if (!name || ins_field_known(ctx, name)) return INS_OK;
  ins_cfg_node *n = ins_cfg_get(ex->node, key);
  return ins_cfg_error(&ctx->err, &ctx->cfg, n ? n : ex->node,
                       "unknown field '%s' (not registered by the solver and not derivable)",
                       name);
}

static ins_status vg_prepare(ins_context ctx, ins_extract *ex) {
  vgrid *g = ex->priv;
  INS_TRY(check_field(ctx, ex, "vector", g->vector));
  INS_TRY(check_field(ctx, ex, "color_by", g->color_by));
  int64_t n = grid_count(g);
  ins_free(g->cand_off); /* a commit retried after a failure prepares again */
  ins_free(g->mykey);
  ins_free(g->key);
  g->cand_off = ins_calloc((size_t)n + 1, sizeof *g->cand_off);
  g->mykey = ins_malloc((size_t)n * sizeof *g->mykey);
  g->key = ins_malloc((size_t)n * sizeof *g->key);
  INS_CHECK(&ctx->err, g->cand_off && g->mykey && g->key, INS_ERR_NOMEM,
            "out of memory for the %lld points of vector grid '%s'", (long long)n, ex->name);
  for (int64_t i = 0; i < n; i++) g->mykey[i] = g->key[i] = INT64_MAX;
  g->located = false;
  return INS_OK;
}

static int64_t hex_gid(const ins_mesh *m, int64_t h) {
  int64_t k;
  int b = ins_loc_hex_block(m, h, &k);
  return b >= 0 ? ins_block_gid(&m->blocks[b], k) : INT64_MAX;
}

/* Locate every grid point in this rank's hexes (any activity: a failed
 * element is skipped at output time, so revived elements show again), every
 * hex containing it. */
static ins_status locate_grid(ins_context ctx, vgrid *g) {
  const ins_mesh *m = &ctx->mesh;
  int64_t n = grid_count(g);
  double t0 = ins_now();
  int64_t nc = 0;
  for (int64_t i = 0; i < n; i++) {
    double p[3], xi[3 * 8];
    int64_t hs[8];
    grid_point(g, i, p);
    int k = ins_loc_find_all(&g->loc, m, p, hs, xi, 8);
    g->cand_off[i] = nc;
    if (k == 0) continue;
    INS_TRY(ins_reserve(&ctx->err, (void **)&g->cand_h, &g->cand_cap, nc + k, sizeof *g->cand_h));
    INS_TRY(ins_reserve(&ctx->err, (void **)&g->cand_xi, &g->cand_xi_cap, 3 * (nc + k),
                        sizeof *g->cand_xi));
    memcpy(g->cand_h + nc, hs, (size_t)k * sizeof *hs);
    memcpy(g->cand_xi + 3 * nc, xi, (size_t)(3 * k) * sizeof *xi);
    nc += k;
  }
  g->cand_off[n] = nc;
  if (g->loc.status != INS_OK) return g->loc.status;
  g->locate_seconds = ins_now() - t0;
  return INS_OK;
}

/* This rank's choice per point: the active candidate with the smallest
 * global id.  Returns whether any choice changed since the last call. */
static bool choose_local(ins_context ctx, vgrid *g) {
  const ins_mesh *m = &ctx->mesh;
  const uint8_t *act = ins_ctx_loc_act(ctx);
  bool changed = false;
  for (int64_t i = 0; i < grid_count(g); i++) {
    int64_t best = INT64_MAX;
    for (int64_t c = g->cand_off[i]; c < g->cand_off[i + 1]; c++) {
      int64_t h = g->cand_h[c];
      if (act && h < ins_mesh_n_cells(m) && !act[h]) continue;
      int64_t id = hex_gid(m, h);
      if (id < best) best = id;
    }
    if (best != g->mykey[i]) changed = true;
    g->mykey[i] = best;
  }
  return changed;
}

/* Keep the points whose agreed element is here, with their shape function
 * values. */
static ins_status keep_owned(ins_context ctx, vgrid *g) {
  const ins_mesh *m = &ctx->mesh;
  int64_t n = grid_count(g);
  g->npt = 0;
  for (int64_t i = 0; i < n; i++) {
    if (g->key[i] == INT64_MAX || g->mykey[i] != g->key[i]) continue;
    int64_t c = g->cand_off[i];
    for (; c < g->cand_off[i + 1]; c++)
      if (hex_gid(m, g->cand_h[c]) == g->key[i]) break;
    if (c == g->cand_off[i + 1]) continue;
    INS_TRY(ins_reserve(&ctx->err, (void **)&g->pt, &g->pt_cap, g->npt + 1, sizeof *g->pt));
    vg_point *q = &g->pt[g->npt++];
    double X[8][3];
    q->index = i;
    q->h = g->cand_h[c];
    grid_point(g, i, q->x);
    ins_loc_hex(m, q->h, q->nodes, X);
    ins_hex8_shape(g->cand_xi + 3 * c, q->N);
  }
  return INS_OK;
}

/* Local half of the run: refresh the index, locate if the mesh moved, choose
 * the candidates.  *relocated: the choice must be agreed again. */
static ins_status vg_local(ins_context ctx, vgrid *g, bool *relocated) {
  *relocated = false;
  bool moved = false, rebuilt = false;
  if (!g->loc.cell_start) {
    INS_TRY(ins_loc_build(&ctx->err, &ctx->mesh, &g->loc));
    moved = true;
  } else if (!g->static_mesh && !ctx->mesh.coords_static) {
    INS_TRY(ins_loc_refresh(&ctx->err, &ctx->mesh, &g->loc, &moved, &rebuilt));
  }
  if (moved || !g->located) {
    INS_TRY(locate_grid(ctx, g));
    *relocated = true;
  }
  if (choose_local(ctx, g)) *relocated = true;
  return INS_OK;
}

static void arrow(double L, const double d[3], const double p[3], double out[13][3]) {
  /* Orthonormal frame (d, a, b). */
  double a[3], b[3];
  double t[3] = {fabs(d[0]) < 0.9 ? 1.0 : 0.0, fabs(d[0]) < 0.9 ? 0.0 : 1.0, 0.0};
  a[0] = d[1] * t[2] - d[2] * t[1];
  a[1] = d[2] * t[0] - d[0] * t[2];
  a[2] = d[0] * t[1] - d[1] * t[0];
  double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  for (int c = 0; c < 3; c++) a[c] /= na;
  b[0] = d[1] * a[2] - d[2] * a[1];
  b[1] = d[2] * a[0] - d[0] * a[2];
  b[2] = d[0] * a[1] - d[1] * a[0];
  static const double sq[4][2] = {{1, 1}, {-1, 1}, {-1, -1}, {1, -1}};
  const double ws = 0.04 * L, wh = 0.12 * L, lh = 0.7 * L;
  for (int k = 0; k < 4; k++)
    for (int c = 0; c < 3; c++) {
      out[k][c] = p[c] + ws * (sq[k][0] * a[c] + sq[k][1] * b[c]);
      out[4 + k][c] = out[k][c] + lh * d[c];
      out[8 + k][c] = p[c] + lh * d[c] + wh * (sq[k][0] * a[c] + sq[k][1] * b[c]);
    }
  for (int c = 0; c < 3; c++) out[12][c] = p[c] + L * d[c];
}

/* One step's samples: the vectors of the active grid points (which[k]: the
 * grid point of sample k), and the sample of each glyph point. */
typedef struct vg_samples {
  double *vec;
  int64_t vec_cap;
  int64_t *which, which_cap;
  int64_t nv;
  int64_t *glyph_of, glyph_cap, nglyph_pts;
} vg_samples;

/* Vectors of the active points (they fix the automatic scale); *vmax the
 * longest. */
static ins_status sample_active(ins_context ctx, const vgrid *g, const ins_field *vf,
                                vg_samples *S, double *vmax) {
  ins_err *e = &ctx->err;
  const ins_mesh *m = &ctx->mesh;
  const uint8_t *act = ins_ctx_loc_act(ctx);
  ins_status st = INS_OK;
  for (int64_t i = 0; i < g->npt && st == INS_OK; i++) {
    const vg_point *q = &g->pt[i];
    if (act && q->h < ins_mesh_n_cells(m) && !act[q->h]) continue;
    st = ins_reserve(e, (void **)&S->vec, &S->vec_cap, 3 * (S->nv + 1), sizeof *S->vec);
    if (st == INS_OK) st = ins_reserve(e, (void **)&S->which, &S->which_cap, S->nv + 1, sizeof *S->which);
    if (st != INS_OK) break;
    ins_loc_sample(m, vf, q->h, q->nodes, q->N, S->vec + 3 * S->nv);
    const double *v = S->vec + 3 * S->nv;
    *vmax = fmax(*vmax, sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
    S->which[S->nv++] = i;
  }
  return st;
}

/* The glyph scale: the configured one, or 0.9 spacing over the longest arrow
 * over all ranks (a rank that failed takes part in the reduction, and the
 * failure, *st, is agreed by it).  Returns the failure of the reduction
 * itself. */
static ins_status glyph_scale(ins_context ctx, ins_extract *ex, const vgrid *g, double vmax,
                              ins_status *st, double *sf_out) {
  double sf = g->scale_factor;
  if (sf == 0.0 && !g->fixed && ctx->size > 1) {
    double v[2] = {vmax, *st != INS_OK ? 1.0 : 0.0}, all[2];
    if (ins_mpi_allreduce(v, all, 2, MPI_DOUBLE, MPI_MAX, ctx->comm) != MPI_SUCCESS)
      return INS_CTX_ERR(ctx, INS_ERR_MPI, "vector grid '%s': MPI_Allreduce failed", ex->name);
    vmax = all[0];
    if (all[1] != 0.0 && *st == INS_OK)
      *st = INS_CTX_ERR(ctx, INS_ERR_STATE, "vector grid '%s': another rank failed", ex->name);
  }
  if (sf == 0.0) {
    double h = g->spacing > 0 ? g->spacing : g->loc.h_mean;
    sf = g->fixed ? 0.9 * h : (vmax > 0 ? 0.9 * h / vmax : 0.0);
  }
  *sf_out = sf;
  return INS_OK;
}

/* An arrow of 13 points and 9 polygons per sample with a length. */
static ins_status add_glyphs(ins_err *e, ins_polydata *pd, const vgrid *g, double sf,
                             vg_samples *S) {
  ins_status st = INS_OK;
  for (int64_t k = 0; k < S->nv && st == INS_OK; k++) {
    const double *v = S->vec + 3 * k;
    double mag = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double L = g->fixed ? sf : sf * mag;
    if (!(mag > 0) || !(L > 0) || !isfinite(L)) continue;
    double d[3] = {v[0] / mag, v[1] / mag, v[2] / mag}, P[13][3];
    arrow(L, d, g->pt[S->which[k]].x, P);
    int64_t base = pd->npts;
    for (int j = 0; j < 13 && st == INS_OK; j++) st = ins_pd_add_point(e, pd, P[j], NULL);
    if (st == INS_OK)
      st = ins_reserve(e, (void **)&S->glyph_of, &S->glyph_cap, S->nglyph_pts + 13,
                       sizeof *S->glyph_of);
    if (st != INS_OK) break;
    for (int j = 0; j < 13; j++) S->glyph_of[S->nglyph_pts++] = k;
    for (int s = 0; s < 4 && st == INS_OK; s++) { /* shaft sides */
      int64_t q[4] = {base + s, base + (s + 1) % 4, base + 4 + (s + 1) % 4, base + 4 + s};
      st = ins_pd_add_poly(e, pd, q, 4);
    }
    for (int s = 0; s < 4 && st == INS_OK; s++) { /* head sides */
      int64_t q[3] = {base + 8 + s, base + 8 + (s + 1) % 4, base + 12};
      st = ins_pd_add_poly(e, pd, q, 3);
    }
    if (st == INS_OK) { /* head base, facing back */
      int64_t q[4] = {base + 11, base + 10, base + 9, base + 8};
      st = ins_pd_add_poly(e, pd, q, 4);
    }
  }
  return st;
}

/* Point arrays over all points (glyph points repeat their grid point's
 * values): the vector, its magnitude, "color" and the extract's fields; the
 * cell array "grid_index". */
static ins_status vg_arrays(ins_context ctx, ins_extract *ex, const vgrid *g, const vg_samples *S) {
  ins_err *e = &ctx->err;
  ins_polydata *pd = &ex->pd;
  const ins_mesh *m = &ctx->mesh;
  const double *vec = S->vec;
  const int64_t *which = S->which, *glyph_of = S->glyph_of;
  const int64_t nv = S->nv;
  const int64_t np = pd->npts;
  ins_status st = INS_OK;
#define SRC(p) ((p) < nv ? (p) : glyph_of[(p)-nv])
  {
    double *a;
    st = ins_pd_point_array(e, pd, g->vector, 3, INS_FLOAT64, np, (void **)&a);
    for (int64_t p = 0; st == INS_OK && p < np; p++) memcpy(a + 3 * p, vec + 3 * SRC(p), 24);
  }
  if (st == INS_OK) {
    double *a;
    st = ins_pd_point_array(e, pd, "magnitude", 1, INS_FLOAT64, np, (void **)&a);
    for (int64_t p = 0; st == INS_OK && p < np; p++) {
      const double *v = vec + 3 * SRC(p);
      a[p] = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    }
  }
  for (int f = -1; f < ex->nfields && st == INS_OK; f++) {
    ins_field *fl;
    const char *name = f < 0 ? g->color_by : ex->fields[f];
    if (!name) continue;
    st = ins_field_resolve(ctx, name, &fl);
    double *a = NULL, tmp[6];
    if (st == INS_OK)
      st = ins_pd_point_array(e, pd, f < 0 ? "color" : name, f < 0 ? 1 : fl->ncomp, INS_FLOAT64,
                              np, (void **)&a);
    if (st != INS_OK) break;
    int nc = f < 0 ? 1 : fl->ncomp;
    for (int64_t k = 0; k < nv; k++) {
      const vg_point *q = &g->pt[which[k]];
      ins_loc_sample(m, fl, q->h, q->nodes, q->N, tmp);
      if (f < 0 && fl->ncomp > 1) {
        double s = 0;
        for (int c = 0; c < fl->ncomp && c < 3; c++) s += tmp[c] * tmp[c];
        tmp[0] = sqrt(s);
      }
      memcpy(a + nc * k, tmp, (size_t)nc * sizeof *tmp);
    }
    for (int64_t p = nv; p < np; p++) memcpy(a + nc * p, a + nc * SRC(p), (size_t)nc * sizeof *a);
  }
#undef SRC
  if (st == INS_OK) {
    int64_t *gi;
    int64_t nc = ins_pd_ncells(pd);
    st = ins_pd_cell_array(e, pd, "grid_index", 1, INS_INT64, nc, (void **)&gi);
    for (int64_t c = 0; st == INS_OK && c < nc; c++)
      gi[c] = g->pt[which[c < nv ? c : glyph_of[13 * ((c - nv) / 9)]]].index;
  }
  return st;
}

static ins_status vg_build(ins_context ctx, ins_extract *ex, vgrid *g) {
  ins_err *e = &ctx->err;
  ins_polydata *pd = &ex->pd;
  ins_pd_reset(pd);
  pd->hide_verts = g->glyph; /* drawn as arrows, not as points under them */
  ins_field *vf = NULL, *cf = NULL;
  /* No early return before the reduction of the glyph scale below. */
  ins_status st = ins_field_resolve(ctx, g->vector, &vf);
  if (st == INS_OK && vf->ncomp != 3)
    st = INS_ERR(e, INS_ERR_FIELD, "vector grid '%s': field '%s' has %d components, a vector has 3",
                 ex->name, g->vector, vf->ncomp);
  if (st == INS_OK && g->color_by) st = ins_field_resolve(ctx, g->color_by, &cf);
  (void)cf;
  vg_samples S = {0};
  double vmax = 0.0, sf = 0.0;
  if (st == INS_OK) st = sample_active(ctx, g, vf, &S, &vmax);
  ins_status mst = glyph_scale(ctx, ex, g, vmax, &st, &sf);
  if (mst != INS_OK) {
    ins_free(S.vec);
    ins_free(S.which);
    return mst;
  }
  /* Geometry: verts, then glyph polygons. */
  for (int64_t k = 0; k < S.nv && st == INS_OK; k++) {
    int64_t id;
    st = ins_pd_add_point(e, pd, g->pt[S.which[k]].x, &id);
    if (st == INS_OK) st = ins_pd_add_vert(e, pd, id);
  }
  if (g->glyph && st == INS_OK) st = add_glyphs(e, pd, g, sf, &S);
  if (st == INS_OK) st = vg_arrays(ctx, ex, g, &S);
  ins_free(S.vec);
  ins_free(S.which);
  ins_free(S.glyph_of);
  return st;
}

static ins_status vg_run(ins_context ctx, ins_extract *ex) {
  vgrid *g = ex->priv;
  bool relocated = false;
  ins_status st = vg_local(ctx, g, &relocated);
  int v[2] = {st != INS_OK, relocated}, all[2] = {0, 0};
  if (ins_mpi_allreduce(v, all, 2, MPI_INT, MPI_MAX, ctx->comm) != MPI_SUCCESS && st == INS_OK)
    st = INS_CTX_ERR(ctx, INS_ERR_MPI, "vector grid '%s': MPI_Allreduce failed", ex->name);
  if (all[0]) return st; /* some rank failed: the context agrees on the status */
  if (all[1]) {
    int64_t n = grid_count(g);
    memcpy(g->key, g->mykey, (size_t)n * sizeof *g->key);
    if (ctx->size > 1 && n > INT_MAX)
      return INS_CTX_ERR(ctx, INS_ERR_ARG, "vector grid '%s': too many points", ex->name);
    if (ctx->size > 1 &&
        ins_mpi_allreduce(MPI_IN_PLACE, g->key, (int)n, MPI_INT64_T, MPI_MIN, ctx->comm) !=
            MPI_SUCCESS)
      return INS_CTX_ERR(ctx, INS_ERR_MPI, "vector grid '%s': MPI_Allreduce of owners failed",
                         ex->name);
    st = keep_owned(ctx, g);
    if (st != INS_OK) g->npt = 0; /* located again at the next step */
    g->located = st == INS_OK;
  }
  /* The build takes part in its reduction even after a failure here. */
  ins_status bst = vg_build(ctx, ex, g);
  return st != INS_OK ? st : bst;
}

static void vg_destroy(ins_extract *ex) {
  vgrid *g = ex->priv;
  if (!g) return;
  ins_loc_free(&g->loc);
  ins_free(g->pt);
  ins_free(g->cand_off);
  ins_free(g->cand_h);
  ins_free(g->cand_xi);
  ins_free(g->mykey);
  ins_free(g->key);
  ins_free(g);
  ex->priv = NULL;
}

const ins_extract_ops ins_extract_vector_grid_ops = {
    .type = "vector_grid",
    .parse = vg_parse,
    .prepare = vg_prepare,
    .run = vg_run,
    .destroy = vg_destroy,
    .collective = true,
    .writes_vtk = true,
};
