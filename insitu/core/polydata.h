/* core/polydata.h -- the output geometry of an extract on one rank (VTK PolyData order). */
#ifndef INSITU_POLYDATA_H
#define INSITU_POLYDATA_H

#include "status.h"


typedef struct ins_array {
  char name[INS_NAME_MAX];
  int ncomp;
  ins_dtype type;   /* INS_FLOAT32, INS_FLOAT64, INS_INT32, INS_INT64, INS_UINT8 */
  int64_t n;        /* tuples */
  void *data;
  int64_t cap;      /* bytes */
} ins_array;

/* Value i (a tuple component index, not a tuple) of a as a double. */
static inline double ins_array_get(const ins_array *a, int64_t i) {
  switch (a->type) {
  case INS_FLOAT32: return ((const float *)a->data)[i];
  case INS_FLOAT64: return ((const double *)a->data)[i];
  case INS_INT32: return ((const int32_t *)a->data)[i];
  case INS_INT64: return (double)((const int64_t *)a->data)[i];
  case INS_UINT8: return ((const uint8_t *)a->data)[i];
  }
  return 0;
}

/* Output geometry of one extract on one rank.  Cells are ordered as VTK's
 * PolyData orders them: verts, then lines, then polys; cell arrays follow that
 * order.  Storage is kept between steps (reset, not freed). */
typedef struct ins_polydata {
  int64_t npts;
  double *pts; int64_t pts_cap;              /* 3*npts */
  int64_t nverts;
  int64_t *vert_conn; int64_t vert_cap;      /* one point per vert cell */
  int64_t nlines;
  int64_t *line_off; int64_t line_off_cap;   /* nlines+1, line_off[0] = 0 */
  int64_t *line_conn; int64_t line_conn_cap;
  int64_t npolys;
  int64_t *poly_off; int64_t poly_off_cap;   /* npolys+1 */
  int64_t *poly_conn; int64_t poly_conn_cap;
  int npa, nca;
  ins_array pa[32];  /* point arrays */
  ins_array ca[32];  /* cell arrays */
  bool hide_verts;   /* the renderer leaves the vertex cells out (they stay in the
                        files): the vector grid's anchor points under its arrows */
} ins_polydata;

void ins_pd_reset(ins_polydata *pd);  /* counts to 0, keep memory */
void ins_pd_free(ins_polydata *pd);
ins_status ins_pd_reserve_points(ins_err *e, ins_polydata *pd, int64_t npts);
ins_status ins_pd_add_point(ins_err *e, ins_polydata *pd, const double p[3], int64_t *id);
ins_status ins_pd_add_vert(ins_err *e, ins_polydata *pd, int64_t pt);
ins_status ins_pd_add_line(ins_err *e, ins_polydata *pd, const int64_t *pts, int n);
ins_status ins_pd_add_poly(ins_err *e, ins_polydata *pd, const int64_t *pts, int n);
/* Add (or find by name and resize) an array with n tuples; returns its data. */
ins_status ins_pd_point_array(ins_err *e, ins_polydata *pd, const char *name, int ncomp,
                              ins_dtype type, int64_t n, void **data);
ins_status ins_pd_cell_array(ins_err *e, ins_polydata *pd, const char *name, int ncomp,
                             ins_dtype type, int64_t n, void **data);
ins_array *ins_pd_find_point_array(ins_polydata *pd, const char *name);
ins_array *ins_pd_find_cell_array(ins_polydata *pd, const char *name);
static inline int64_t ins_pd_ncells(const ins_polydata *pd) {
  return pd->nverts + pd->nlines + pd->npolys;
}
/* Unit normal of polygon c (Newell; zero for a degenerate polygon). */
void ins_pd_poly_normal(const ins_polydata *pd, int64_t c, double n[3]);
/* Sum of polygon areas (fan triangulation of each polygon). */
double ins_pd_area(const ins_polydata *pd);
/* Copy src into dst, reusing dst's buffers (reset on failure). */
ins_status ins_pd_copy(ins_err *e, ins_polydata *dst, const ins_polydata *src);

#endif
