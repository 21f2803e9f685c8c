/* core/plane_clip.c -- the plane clip of a polydata (keeps (x - p).n >= 0),
 * and a plane read from a config map with `point` and `normal`. */
#include "alloc.h"
#include "plane_clip.h"
#include "view.h"

#include <math.h>
#include <stdlib.h>
#ifdef _OPENMP
#include <omp.h>
#define OMP(x) _Pragma(#x)
#else
#define OMP(x)
#endif

/* ---------------------------------------------------------------- plane clip */

/* One output point of a clip: a copy of input point a (b < 0), or the cut of
 * edge (a, b) at a + t (b - a). */
typedef struct clip_src {
  int64_t a, b;
  double t;
} clip_src;

typedef struct clipper {
  ins_err *e;
  const ins_polydata *in;
  ins_polydata *out;
  const double *d;     /* signed distance per input point */
  int64_t *map;        /* input point -> output point + 1 */
  clip_src *src;
  int64_t nsrc, src_cap;
  ins_iso_slot *tab;   /* cut points by input edge */
  int64_t tcap, tused;
  int64_t *cell_src;   /* output cell -> input cell */
  int64_t ncell, cell_cap;
} clipper;

static ins_status clip_emit(clipper *c, int64_t a, int64_t b, double t, int64_t *id) {
  INS_TRY(ins_reserve(c->e, (void **)&c->src, &c->src_cap, c->nsrc + 1, sizeof *c->src));
  const double *pa = c->in->pts + 3 * a;
  double p[3] = {pa[0], pa[1], pa[2]};
  if (b >= 0) {
    const double *pb = c->in->pts + 3 * b;
    for (int k = 0; k < 3; k++) p[k] += t * (pb[k] - pa[k]);
  }
  INS_TRY(ins_pd_add_point(c->e, c->out, p, id));
  c->src[c->nsrc++] = (clip_src){a, b, t};
  return INS_OK;
}

static ins_status clip_keep(clipper *c, int64_t a, int64_t *id) {
  if (c->map[a]) {
    *id = c->map[a] - 1;
    return INS_OK;
  }
  INS_TRY(clip_emit(c, a, -1, 0, id));
  c->map[a] = *id + 1;
  return INS_OK;
}

/* The point where edge (a, b) meets the plane, shared by the cells of the edge. */
static ins_status clip_cut(clipper *c, int64_t a, int64_t b, int64_t *id) {
  if (c->d[a] == 0) return clip_keep(c, a, id); /* the plane through a kept point */
  if (c->d[b] == 0) return clip_keep(c, b, id);
  if (a > b) {
    int64_t t = a;
    a = b;
    b = t;
  }
  if (2 * (c->tused + 1) > c->tcap) {
    int64_t cap = c->tcap ? 2 * c->tcap : 1024;
    ins_iso_slot *nt = ins_calloc((size_t)cap, sizeof *nt);
    INS_CHECK(c->e, nt, INS_ERR_NOMEM, "clip: out of memory");
    for (int64_t i = 0; i < c->tcap; i++) {
      if (!c->tab[i].id) continue;
      uint64_t h = ins_hash3(c->tab[i].a, c->tab[i].b, 0) & (uint64_t)(cap - 1);
      while (nt[h].id) h = (h + 1) & (uint64_t)(cap - 1);
      nt[h] = c->tab[i];
    }
    ins_free(c->tab);
    c->tab = nt;
    c->tcap = cap;
  }
  uint64_t mask = (uint64_t)c->tcap - 1, h = ins_hash3(a, b, 0) & mask;
  while (c->tab[h].id) {
    if (c->tab[h].a == a && c->tab[h].b == b) {
      *id = c->tab[h].id - 1;
      return INS_OK;
    }
    h = (h + 1) & mask;
  }
  double da = c->d[a], db = c->d[b];
  INS_TRY(clip_emit(c, a, b, da / (da - db), id));
  c->tab[h] = (ins_iso_slot){a, b, 0, *id + 1};
  c->tused++;
  return INS_OK;
}

static ins_status clip_cell(clipper *c, int64_t in_cell) {
  INS_TRY(ins_reserve(c->e, (void **)&c->cell_src, &c->cell_cap, c->ncell + 1, sizeof *c->cell_src));
  c->cell_src[c->ncell++] = in_cell;
  return INS_OK;
}

static ins_status clip_run(clipper *c, int64_t **buf, int64_t *buf_cap) {
  const ins_polydata *in = c->in;
  for (int64_t v = 0; v < in->nverts; v++) {
    int64_t a = in->vert_conn[v], id;
    if (c->d[a] < 0) continue;
    INS_TRY(clip_keep(c, a, &id));
    INS_TRY(ins_pd_add_vert(c->e, c->out, id));
    INS_TRY(clip_cell(c, v));
  }
  for (int64_t l = 0; l < in->nlines; l++) {
    const int64_t *pt = in->line_conn + in->line_off[l];
    int n = (int)(in->line_off[l + 1] - in->line_off[l]), m = 0;
    INS_TRY(ins_reserve(c->e, (void **)buf, buf_cap, 2 * n + 2, sizeof **buf));
    for (int k = 0; k < n; k++) {
      bool in_k = c->d[pt[k]] >= 0;
      if (k > 0 && in_k != (c->d[pt[k - 1]] >= 0)) {
        INS_TRY(clip_cut(c, pt[k - 1], pt[k], &(*buf)[m]));
        if (m == 0 || (*buf)[m] != (*buf)[m - 1]) m++;
        if (!in_k) { /* the piece ends at the cut */
          if (m >= 2) {
            INS_TRY(ins_pd_add_line(c->e, c->out, *buf, m));
            INS_TRY(clip_cell(c, in->nverts + l));
          }
          m = 0;
        } else { /* a piece starts at the cut */
          (*buf)[0] = (*buf)[m - 1];
          m = 1;
        }
      }
      if (in_k) {
        INS_TRY(clip_keep(c, pt[k], &(*buf)[m]));
        if (m == 0 || (*buf)[m] != (*buf)[m - 1]) m++;
      }
    }
    if (m >= 2) {
      INS_TRY(ins_pd_add_line(c->e, c->out, *buf, m));
      INS_TRY(clip_cell(c, in->nverts + l));
    }
  }
  for (int64_t q = 0; q < in->npolys; q++) {
    const int64_t *pt = in->poly_conn + in->poly_off[q];
    int n = (int)(in->poly_off[q + 1] - in->poly_off[q]), m = 0;
    INS_TRY(ins_reserve(c->e, (void **)buf, buf_cap, 2 * n + 2, sizeof **buf));
    for (int k = 0; k < n; k++) { /* Sutherland-Hodgman against one plane */
      int64_t a = pt[k], b = pt[(k + 1) % n];
      bool ia = c->d[a] >= 0, ib = c->d[b] >= 0;
      if (ia) INS_TRY(clip_keep(c, a, &(*buf)[m++]));
      if (ia != ib) INS_TRY(clip_cut(c, a, b, &(*buf)[m++]));
    }
    /* a cut through a vertex makes the cut point coincide with it: drop repeats */
    int r = 0;
    for (int k = 0; k < m; k++)
      if (r == 0 || (*buf)[r - 1] != (*buf)[k]) (*buf)[r++] = (*buf)[k];
    while (r > 1 && (*buf)[r - 1] == (*buf)[0]) r--;
    if (r < 3) continue;
    INS_TRY(ins_pd_add_poly(c->e, c->out, *buf, r));
    INS_TRY(clip_cell(c, in->nverts + in->nlines + q));
  }
  return INS_OK;
}

static void arr_set(ins_array *a, int64_t i, double v) {
  switch (a->type) {
  case INS_FLOAT32: ((float *)a->data)[i] = (float)v; break;
  case INS_FLOAT64: ((double *)a->data)[i] = v; break;
  case INS_INT32: ((int32_t *)a->data)[i] = (int32_t)v; break;
  case INS_INT64: ((int64_t *)a->data)[i] = (int64_t)v; break;
  case INS_UINT8: ((uint8_t *)a->data)[i] = (uint8_t)v; break;
  }
}

static ins_status clip_arrays(clipper *c) {
  const ins_polydata *in = c->in;
  ins_polydata *out = c->out;
  for (int k = 0; k < in->npa; k++) {
    const ins_array *ia = &in->pa[k];
    void *data;
    INS_TRY(ins_pd_point_array(c->e, out, ia->name, ia->ncomp, ia->type, out->npts, &data));
    ins_array *oa = &out->pa[out->npa - 1];
    bool real = ia->type == INS_FLOAT32 || ia->type == INS_FLOAT64;
    int nc = ia->ncomp;
    for (int64_t i = 0; i < c->nsrc; i++) {
      const clip_src *s = &c->src[i];
      /* integers: the value of the endpoint on the kept side */
      int64_t from = s->b < 0 || real || c->d[s->a] >= 0 ? s->a : s->b;
      for (int q = 0; q < nc; q++) {
        double v = ins_array_get(ia, from * nc + q);
        if (s->b >= 0 && real) v += s->t * (ins_array_get(ia, s->b * nc + q) - v);
        arr_set(oa, i * nc + q, v);
      }
      if (s->b >= 0 && real && nc == 3 && strcmp(ia->name, "Normals") == 0) {
        double l = 0;
        for (int q = 0; q < 3; q++) l += ins_array_get(oa, i * 3 + q) * ins_array_get(oa, i * 3 + q);
        l = sqrt(l);
        if (l > 0)
          for (int q = 0; q < 3; q++) arr_set(oa, i * 3 + q, ins_array_get(oa, i * 3 + q) / l);
      }
    }
  }
  for (int k = 0; k < in->nca; k++) {
    const ins_array *ia = &in->ca[k];
    void *data;
    INS_TRY(ins_pd_cell_array(c->e, out, ia->name, ia->ncomp, ia->type, c->ncell, &data));
    size_t sz = ins_dtype_size(ia->type) * (size_t)ia->ncomp;
    for (int64_t i = 0; i < c->ncell; i++)
      memcpy((char *)data + (size_t)i * sz, (const char *)ia->data + (size_t)c->cell_src[i] * sz, sz);
  }
  return INS_OK;
}

ins_status ins_pd_clip_plane(ins_err *e, const ins_polydata *in, const double p[3],
                             const double n[3], ins_polydata *out) {
  INS_CHECK(e, in != out, INS_ERR_ARG, "clip: input and output polydata must differ");
  double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  INS_CHECK(e, l > 0 && isfinite(l), INS_ERR_ARG, "clip: the plane normal is zero");
  ins_pd_reset(out);
  clipper c = {0};
  c.e = e;
  c.in = in;
  c.out = out;
  int64_t np = in->npts > 0 ? in->npts : 1;
  double *d = ins_malloc((size_t)np * sizeof *d);
  c.map = ins_calloc((size_t)np, sizeof *c.map);
  int64_t *buf = NULL, buf_cap = 0;
  ins_status st = INS_OK;
  if (!d || !c.map) st = INS_ERR(e, INS_ERR_NOMEM, "clip: out of memory for %lld points",
                                 (long long)in->npts);
  if (st == INS_OK) {
    for (int64_t i = 0; i < in->npts; i++) {
      const double *x = in->pts + 3 * i;
      d[i] = ((x[0] - p[0]) * n[0] + (x[1] - p[1]) * n[1] + (x[2] - p[2]) * n[2]) / l;
    }
    c.d = d;
    st = clip_run(&c, &buf, &buf_cap);
  }
  if (st == INS_OK) st = clip_arrays(&c);
  ins_free(d);
  ins_free(c.map);
  ins_free(c.src);
  ins_free(c.tab);
  ins_free(c.cell_src);
  ins_free(buf);
  return st;
}

/* A plane from a map with `point` and `normal` (the normal made unit). */
ins_status ins_cfg_plane(ins_err *e, const ins_cfg *cfg, ins_cfg_node *map, double pt[3],
                         double nrm[3]) {
  int n;
  if (!ins_cfg_get(map, "point")) return ins_cfg_error(e, cfg, map, "missing key 'point'");
  INS_TRY(ins_cfg_doubles(e, cfg, map, "point", 3, 3, pt, &n));
  if (!ins_cfg_get(map, "normal")) return ins_cfg_error(e, cfg, map, "missing key 'normal'");
  INS_TRY(ins_cfg_doubles(e, cfg, map, "normal", 3, 3, nrm, &n));
  double l = sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]);
  if (!(l > 0) || !isfinite(l) || !isfinite(pt[0] + pt[1] + pt[2]))
    return ins_cfg_error(e, cfg, ins_cfg_get(map, "normal"),
                         "the plane needs a finite point and a nonzero normal");
  for (int k = 0; k < 3; k++) nrm[k] /= l;
  return INS_OK;
}
