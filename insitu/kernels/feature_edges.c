/*
 * kernels/feature_edges.c -- feature and boundary edges of a surface (the kernel of
 * the `edges` extract, extracts/edges.c; the `reference` extract is extracts/reference.c)
 * and the `reference` extract (a named set of faces drawn as its own
 * surface: a side set, or the boundary of the elements of some materials or
 * element blocks), paper section 4: "reference surfaces, cutplanes,
 * isosurfaces, edges".
 *
 * Feature edges are found on the polygons of a polydata after merging points
 * that coincide exactly (the surface extract splits nodes at sharp corners for
 * shading, so the two sides of an edge do not share point ids): an edge used
 * by one polygon is a boundary edge, by two a feature edge when their normals
 * differ by more than the angle, by more than two (a shell fin on a solid,
 * a T-junction) always an edge.
 *
 * A reference surface goes through ins_surface_build like every other
 * surface: a side set becomes a SEVA state whose visible faces are the set's
 * faces; a material or block selection is an activity vector (as for a
 * threshold), its partition faces exchanged with the other ranks.
 */
#include "alloc.h"
#include "view.h"
#include "feature_edges.h"

#include <stdlib.h>

#include <math.h>

/* ---------------------------------------------------------------- edges kernel */

typedef struct edge_rec {
  int64_t a, b; /* canonical points, a < b */
  int64_t poly;
} edge_rec;

static int cmp_edge(const void *x, const void *y) {
  const edge_rec *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return (p->poly > q->poly) - (p->poly < q->poly);
}

static uint64_t hash_pt(const double *p) {
  uint64_t h = 0x9E3779B97F4A7C15ull;
  for (int k = 0; k < 3; k++) {
    double v = p[k] == 0 ? 0.0 : p[k]; /* -0 and +0 are one point */
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    h ^= u + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
  }
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ull;
  return h ^ (h >> 29);
}

/* canon[p]: the first point with p's exact coordinates. */
static ins_status merge_points(ins_err *e, const ins_polydata *pd, int64_t *canon) {
  int64_t cap = 16;
  while (cap < 2 * pd->npts) cap *= 2;
  int64_t *tab = ins_malloc((size_t)cap * sizeof *tab);
  INS_CHECK(e, tab, INS_ERR_NOMEM, "out of memory merging %lld points", (long long)pd->npts);
  for (int64_t i = 0; i < cap; i++) tab[i] = -1;
  uint64_t mask = (uint64_t)cap - 1;
  for (int64_t p = 0; p < pd->npts; p++) {
    const double *x = pd->pts + 3 * p;
    uint64_t h = hash_pt(x) & mask;
    for (;;) {
      int64_t q = tab[h];
      if (q < 0) {
        tab[h] = p;
        canon[p] = p;
        break;
      }
      const double *y = pd->pts + 3 * q;
      if (x[0] == y[0] && x[1] == y[1] && x[2] == y[2]) {
        canon[p] = q;
        break;
      }
      h = (h + 1) & mask;
    }
  }
  ins_free(tab);
  return INS_OK;
}


typedef struct edges_work {
  int64_t *canon, *map;
  edge_rec *ed;
  int64_t *src_pt, *src_cell; /* output point -> input point, output cell -> input cell */
  int64_t nsrc, src_cap, ncell, cell_cap;
} edges_work;

static ins_status emit_edge(ins_err *e, const ins_polydata *in, edges_work *w, ins_polydata *out,
                            const edge_rec *r, uint8_t kind, uint8_t **kinds, int64_t *kcap) {
  int64_t id[2];
  int64_t ends[2] = {r->a, r->b};
  for (int k = 0; k < 2; k++) {
    if (w->map[ends[k]] < 0) {
      INS_TRY(ins_pd_add_point(e, out, in->pts + 3 * ends[k], &w->map[ends[k]]));
      INS_TRY(ins_reserve(e, (void **)&w->src_pt, &w->src_cap, w->nsrc + 1, sizeof *w->src_pt));
      w->src_pt[w->nsrc++] = ends[k];
    }
    id[k] = w->map[ends[k]];
  }
  INS_TRY(ins_pd_add_line(e, out, id, 2));
  INS_TRY(ins_reserve(e, (void **)&w->src_cell, &w->cell_cap, w->ncell + 1, sizeof *w->src_cell));
  INS_TRY(ins_reserve(e, (void **)kinds, kcap, w->ncell + 1, 1));
  (*kinds)[w->ncell] = kind;
  w->src_cell[w->ncell++] = in->nverts + in->nlines + r->poly;
  return INS_OK;
}

static ins_status edges_run(ins_err *e, const ins_polydata *in, double angle, bool boundary,
                            const ins_seam *seam, edges_work *w, ins_polydata *out,
                            uint8_t **kinds, int64_t *kcap) {
  int64_t np = in->npts > 0 ? in->npts : 1;
  int64_t ne = in->npolys ? in->poly_off[in->npolys] : 0;
  w->canon = ins_malloc((size_t)np * sizeof *w->canon);
  w->map = ins_malloc((size_t)np * sizeof *w->map);
  w->ed = ins_malloc((size_t)(ne > 0 ? ne : 1) * sizeof *w->ed);
  INS_CHECK(e, w->canon && w->map && w->ed, INS_ERR_NOMEM, "edges: out of memory for %lld edges",
            (long long)ne);
  INS_TRY(merge_points(e, in, w->canon));
  for (int64_t p = 0; p < in->npts; p++) w->map[p] = -1;
  int64_t n = 0;
  for (int64_t c = 0; c < in->npolys; c++) {
    const int64_t *v = in->poly_conn + in->poly_off[c];
    int m = (int)(in->poly_off[c + 1] - in->poly_off[c]);
    for (int k = 0; k < m; k++) {
      int64_t a = w->canon[v[k]], b = w->canon[v[(k + 1) % m]];
      if (a == b) continue;
      w->ed[n++] = (edge_rec){a < b ? a : b, a < b ? b : a, c};
    }
  }
  qsort(w->ed, (size_t)n, sizeof *w->ed, cmp_edge);
  double cosang = cos(angle * M_PI / 180.0);
  for (int64_t i = 0; i < n;) {
    int64_t j = i + 1;
    while (j < n && w->ed[j].a == w->ed[i].a && w->ed[j].b == w->ed[i].b) j++;
    int uses = (int)(j - i);
    int64_t si2 = -1;
    if (uses == 1) {
      int64_t si = ins_seam_find(seam, in->pts + 3 * w->ed[i].a, in->pts + 3 * w->ed[i].b);
      if (si < 0) {
        if (boundary) INS_TRY(emit_edge(e, in, w, out, &w->ed[i], 0, kinds, kcap));
      } else if (seam && seam->decision && seam->decision[si] >= 0) {
        INS_TRY(emit_edge(e, in, w, out, &w->ed[i], seam->decision[si], kinds, kcap));
      }
    } else if (seam && seam->decision &&
               (si2 = ins_seam_find(seam, in->pts + 3 * w->ed[i].a, in->pts + 3 * w->ed[i].b)) >=
                   0 &&
               seam->decision[si2] != -2) {
      if (seam->decision[si2] >= 0)
        INS_TRY(emit_edge(e, in, w, out, &w->ed[i], seam->decision[si2], kinds, kcap));
    } else if (uses == 2 && angle < 180) {
      double n1[3], n2[3];
      ins_pd_poly_normal(in, w->ed[i].poly, n1);
      ins_pd_poly_normal(in, w->ed[i + 1].poly, n2);
      if (n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2] < cosang)
        INS_TRY(emit_edge(e, in, w, out, &w->ed[i], 1, kinds, kcap));
    } else if (uses > 2) {
      INS_TRY(emit_edge(e, in, w, out, &w->ed[i], 2, kinds, kcap));
    }
    i = j;
  }
  /* point arrays (not the shading normals) and cell arrays of the polygon */
  for (int k = 0; k < in->npa; k++) {
    const ins_array *ia = &in->pa[k];
    if (strcmp(ia->name, "Normals") == 0) continue;
    void *d;
    INS_TRY(ins_pd_point_array(e, out, ia->name, ia->ncomp, ia->type, w->nsrc, &d));
    size_t sz = ins_dtype_size(ia->type) * (size_t)ia->ncomp;
    for (int64_t p = 0; p < w->nsrc; p++)
      memcpy((char *)d + (size_t)p * sz, (const char *)ia->data + (size_t)w->src_pt[p] * sz, sz);
  }
  for (int k = 0; k < in->nca; k++) {
    const ins_array *ia = &in->ca[k];
    void *d;
    INS_TRY(ins_pd_cell_array(e, out, ia->name, ia->ncomp, ia->type, w->ncell, &d));
    size_t sz = ins_dtype_size(ia->type) * (size_t)ia->ncomp;
    for (int64_t c = 0; c < w->ncell; c++)
      memcpy((char *)d + (size_t)c * sz, (const char *)ia->data + (size_t)w->src_cell[c] * sz, sz);
  }
  uint8_t *kd;
  INS_TRY(ins_pd_cell_array(e, out, "edge_kind", 1, INS_UINT8, w->ncell, (void **)&kd));
  if (w->ncell) memcpy(kd, *kinds, (size_t)w->ncell);
  return INS_OK;
}

ins_status ins_pd_edges(ins_err *e, const ins_polydata *in, double angle, bool boundary,
                        const ins_seam *seam, ins_polydata *out) {
  INS_CHECK(e, in != out, INS_ERR_ARG, "edges: input and output polydata must differ");
  INS_CHECK(e, angle >= 0 && angle <= 180, INS_ERR_ARG, "edges: angle %g outside 0..180", angle);
  ins_pd_reset(out);
  edges_work w = {0};
  uint8_t *kinds = NULL;
  int64_t kcap = 0;
  ins_status st = edges_run(e, in, angle, boundary, seam, &w, out, &kinds, &kcap);
  ins_free(w.canon);
  ins_free(w.map);
  ins_free(w.ed);
  ins_free(w.src_pt);
  ins_free(w.src_cell);
  ins_free(kinds);
  if (st != INS_OK) ins_pd_reset(out);
  return st;
}
