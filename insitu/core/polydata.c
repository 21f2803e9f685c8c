/*
 * polydata.c -- the output geometry of an extract on one rank.
 *
 * Storage is kept across steps: ins_pd_reset() sets every count to zero and
 * forgets the array declarations, but the buffers stay in their slots, so an
 * extract that declares the same arrays in the same order every step reuses
 * the same memory and the footprint stays flat.
 */
#include "alloc.h"
#include "polydata.h"
#include "view.h"

#include <math.h>

void ins_pd_reset(ins_polydata *pd) {
  pd->npts = 0;
  pd->nverts = 0;
  pd->nlines = 0;
  pd->npolys = 0;
  pd->npa = 0;
  pd->nca = 0;
}

void ins_pd_free(ins_polydata *pd) {
  ins_free(pd->pts);
  ins_free(pd->vert_conn);
  ins_free(pd->line_off);
  ins_free(pd->line_conn);
  ins_free(pd->poly_off);
  ins_free(pd->poly_conn);
  for (int i = 0; i < 32; i++) {
    ins_free(pd->pa[i].data);
    ins_free(pd->ca[i].data);
  }
  memset(pd, 0, sizeof *pd);
}

ins_status ins_pd_reserve_points(ins_err *e, ins_polydata *pd, int64_t npts) {
  INS_CHECK(e, npts >= 0, INS_ERR_ARG, "negative point count %lld", (long long)npts);
  return ins_reserve(e, (void **)&pd->pts, &pd->pts_cap, 3 * npts, sizeof *pd->pts);
}

ins_status ins_pd_add_point(ins_err *e, ins_polydata *pd, const double p[3], int64_t *id) {
  INS_TRY(ins_reserve(e, (void **)&pd->pts, &pd->pts_cap, 3 * (pd->npts + 1), sizeof *pd->pts));
  double *q = pd->pts + 3 * pd->npts;
  q[0] = p[0];
  q[1] = p[1];
  q[2] = p[2];
  if (id) *id = pd->npts;
  pd->npts++;
  return INS_OK;
}

static ins_status check_ids(ins_err *e, const ins_polydata *pd, const int64_t *pts, int n,
                            const char *what) {
  for (int i = 0; i < n; i++)
    INS_CHECK(e, pts[i] >= 0 && pts[i] < pd->npts, INS_ERR_INTERNAL,
              "%s refers to point %lld of %lld", what, (long long)pts[i], (long long)pd->npts);
  return INS_OK;
}

ins_status ins_pd_add_vert(ins_err *e, ins_polydata *pd, int64_t pt) {
  INS_TRY(check_ids(e, pd, &pt, 1, "vertex cell"));
  INS_TRY(ins_reserve(e, (void **)&pd->vert_conn, &pd->vert_cap, pd->nverts + 1,
                      sizeof *pd->vert_conn));
  pd->vert_conn[pd->nverts++] = pt;
  return INS_OK;
}

/* Append a cell to an (offsets, connectivity) pair: off has ncells+1 entries. */
static ins_status add_cell(ins_err *e, int64_t *ncells, int64_t **off, int64_t *off_cap,
                           int64_t **conn, int64_t *conn_cap, const int64_t *pts, int n) {
  INS_TRY(ins_reserve(e, (void **)off, off_cap, *ncells + 2, sizeof **off));
  if (*ncells == 0) (*off)[0] = 0;
  int64_t at = (*off)[*ncells];
  INS_TRY(ins_reserve(e, (void **)conn, conn_cap, at + n, sizeof **conn));
  memcpy(*conn + at, pts, (size_t)n * sizeof *pts);
  (*off)[*ncells + 1] = at + n;
  (*ncells)++;
  return INS_OK;
}

ins_status ins_pd_add_line(ins_err *e, ins_polydata *pd, const int64_t *pts, int n) {
  INS_CHECK(e, n >= 2, INS_ERR_INTERNAL, "line cell with %d points", n);
  INS_TRY(check_ids(e, pd, pts, n, "line cell"));
  return add_cell(e, &pd->nlines, &pd->line_off, &pd->line_off_cap, &pd->line_conn,
                  &pd->line_conn_cap, pts, n);
}

ins_status ins_pd_add_poly(ins_err *e, ins_polydata *pd, const int64_t *pts, int n) {
  INS_CHECK(e, n >= 3, INS_ERR_INTERNAL, "polygon cell with %d points", n);
  INS_TRY(check_ids(e, pd, pts, n, "polygon cell"));
  return add_cell(e, &pd->npolys, &pd->poly_off, &pd->poly_off_cap, &pd->poly_conn,
                  &pd->poly_conn_cap, pts, n);
}

static ins_array *find(ins_array *a, int n, const char *name) {
  for (int i = 0; i < n; i++)
    if (strcmp(a[i].name, name) == 0) return &a[i];
  return NULL;
}

static ins_status get_array(ins_err *e, ins_array *a, int *na, const char *kind, const char *name,
                            int ncomp, ins_dtype type, int64_t n, void **data) {
  INS_CHECK(e, name && strlen(name) < INS_NAME_MAX, INS_ERR_ARG,
            "%s array name missing or longer than %d characters", kind, INS_NAME_MAX - 1);
  INS_CHECK(e, ncomp >= 1 && ncomp <= 9 && n >= 0, INS_ERR_ARG,
            "%s array '%s': bad shape (%d components, %lld tuples)", kind, name, ncomp,
            (long long)n);
  size_t sz = ins_dtype_size(type);
  INS_CHECK(e, sz > 0, INS_ERR_ARG, "%s array '%s': bad type %d", kind, name, (int)type);
  ins_array *x = find(a, *na, name);
  if (!x) {
    INS_CHECK(e, *na < 32, INS_ERR_INTERNAL, "%s array '%s': more than 32 arrays", kind, name);
    x = &a[*na];
    snprintf(x->name, sizeof x->name, "%s", name);
    x->n = 0;
    (*na)++;
  }
  x->ncomp = ncomp;
  x->type = type;
  ins_status st = ins_reserve(e, &x->data, &x->cap, n * ncomp * (int64_t)sz, 1);
  if (st != INS_OK) {
    x->n = 0;
    return st;
  }
  x->n = n;
  if (data) *data = x->data;
  return INS_OK;
}

ins_status ins_pd_point_array(ins_err *e, ins_polydata *pd, const char *name, int ncomp,
                              ins_dtype type, int64_t n, void **data) {
  return get_array(e, pd->pa, &pd->npa, "point", name, ncomp, type, n, data);
}

ins_status ins_pd_cell_array(ins_err *e, ins_polydata *pd, const char *name, int ncomp,
                             ins_dtype type, int64_t n, void **data) {
  return get_array(e, pd->ca, &pd->nca, "cell", name, ncomp, type, n, data);
}

ins_array *ins_pd_find_point_array(ins_polydata *pd, const char *name) {
  return find(pd->pa, pd->npa, name);
}

ins_array *ins_pd_find_cell_array(ins_polydata *pd, const char *name) {
  return find(pd->ca, pd->nca, name);
}

double ins_pd_area(const ins_polydata *pd) {
  double area = 0.0;
  for (int64_t c = 0; c < pd->npolys; c++) {
    const int64_t *v = pd->poly_conn + pd->poly_off[c];
    int n = (int)(pd->poly_off[c + 1] - pd->poly_off[c]);
    const double *p0 = pd->pts + 3 * v[0];
    for (int i = 1; i + 1 < n; i++) {
      const double *p1 = pd->pts + 3 * v[i], *p2 = pd->pts + 3 * v[i + 1];
      double a[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
      double b[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
      double cx = a[1] * b[2] - a[2] * b[1];
      double cy = a[2] * b[0] - a[0] * b[2];
      double cz = a[0] * b[1] - a[1] * b[0];
      area += 0.5 * sqrt(cx * cx + cy * cy + cz * cz);
    }
  }
  return area;
}

/* Copy src into dst (dst's buffers are reused when large enough, so a copy
 * made every step does not allocate once the sizes settle).  On failure dst
 * is reset (empty). */
ins_status ins_pd_copy(ins_err *e, ins_polydata *dst, const ins_polydata *src) {
  INS_CHECK(e, dst != src, INS_ERR_ARG, "ins_pd_copy: source and destination are the same");
  ins_pd_reset(dst);
  int64_t nl = src->nlines ? src->line_off[src->nlines] : 0;
  int64_t np = src->npolys ? src->poly_off[src->npolys] : 0;
  ins_status st = ins_pd_reserve_points(e, dst, src->npts);
  if (st == INS_OK && src->nverts)
    st = ins_reserve(e, (void **)&dst->vert_conn, &dst->vert_cap, src->nverts,
                     sizeof *dst->vert_conn);
  if (st == INS_OK && src->nlines)
    st = ins_reserve(e, (void **)&dst->line_off, &dst->line_off_cap, src->nlines + 1,
                     sizeof *dst->line_off);
  if (st == INS_OK && nl)
    st = ins_reserve(e, (void **)&dst->line_conn, &dst->line_conn_cap, nl, sizeof *dst->line_conn);
  if (st == INS_OK && src->npolys)
    st = ins_reserve(e, (void **)&dst->poly_off, &dst->poly_off_cap, src->npolys + 1,
                     sizeof *dst->poly_off);
  if (st == INS_OK && np)
    st = ins_reserve(e, (void **)&dst->poly_conn, &dst->poly_conn_cap, np, sizeof *dst->poly_conn);
  if (st != INS_OK) return st;
  dst->hide_verts = src->hide_verts;
  if (src->npts) memcpy(dst->pts, src->pts, (size_t)(3 * src->npts) * sizeof *dst->pts);
  if (src->nverts)
    memcpy(dst->vert_conn, src->vert_conn, (size_t)src->nverts * sizeof *dst->vert_conn);
  if (src->nlines) {
    memcpy(dst->line_off, src->line_off, (size_t)(src->nlines + 1) * sizeof *dst->line_off);
    if (nl) memcpy(dst->line_conn, src->line_conn, (size_t)nl * sizeof *dst->line_conn);
  }
  if (src->npolys) {
    memcpy(dst->poly_off, src->poly_off, (size_t)(src->npolys + 1) * sizeof *dst->poly_off);
    if (np) memcpy(dst->poly_conn, src->poly_conn, (size_t)np * sizeof *dst->poly_conn);
  }
  for (int k = 0; k < 2 && st == INS_OK; k++) {
    const ins_array *a = k ? src->ca : src->pa;
    int n = k ? src->nca : src->npa;
    for (int i = 0; i < n && st == INS_OK; i++) {
      void *d = NULL;
      st = k ? ins_pd_cell_array(e, dst, a[i].name, a[i].ncomp, a[i].type, a[i].n, &d)
             : ins_pd_point_array(e, dst, a[i].name, a[i].ncomp, a[i].type, a[i].n, &d);
      size_t bytes = (size_t)a[i].n * (size_t)a[i].ncomp * ins_dtype_size(a[i].type);
      if (st == INS_OK && bytes) memcpy(d, a[i].data, bytes);
    }
  }
  if (st != INS_OK) {
    ins_pd_reset(dst);
    return st;
  }
  dst->npts = src->npts;
  dst->nverts = src->nverts;
  dst->nlines = src->nlines;
  dst->npolys = src->npolys;
  return INS_OK;
}

/* Unit normal of polygon c (Newell; zero for a degenerate polygon). */
void ins_pd_poly_normal(const ins_polydata *pd, int64_t c, double n[3]) {
  const int64_t *v = pd->poly_conn + pd->poly_off[c];
  int m = (int)(pd->poly_off[c + 1] - pd->poly_off[c]);
  n[0] = n[1] = n[2] = 0;
  for (int k = 0; k < m; k++) { /* Newell */
    const double *p = pd->pts + 3 * v[k], *q = pd->pts + 3 * v[(k + 1) % m];
    n[0] += (p[1] - q[1]) * (p[2] + q[2]);
    n[1] += (p[2] - q[2]) * (p[0] + q[0]);
    n[2] += (p[0] - q[0]) * (p[1] + q[1]);
  }
  double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (l > 0)
    for (int k = 0; k < 3; k++) n[k] /= l;
}
