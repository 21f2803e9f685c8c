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
  int64_t ncap;        /* cap polygons (the last ncap cells) */
  int64_t cap_pts;     /* the caps' points: cap_pts .. npts - 1 */
  double n[3];         /* the unit normal */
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


/* ---------------------------------------------------------------- caps */

typedef struct cap_edge {
  int64_t a, b; /* rim point ids (canonical), a < b */
  int64_t cell; /* the output cell it came from */
} cap_edge;

static int cmp_cap_edge(const void *x, const void *y) {
  const cap_edge *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return p->cell < q->cell ? -1 : p->cell > q->cell;
}

static const double *g_cap_pts; /* for sorting points by position (qsort has no context) */
static int cmp_pos(const void *x, const void *y) {
  const double *p = g_cap_pts + 3 * *(const int64_t *)x, *q = g_cap_pts + 3 * *(const int64_t *)y;
  for (int d = 0; d < 3; d++)
    if (p[d] != q[d]) return p[d] < q[d] ? -1 : 1;
  return (*(const int64_t *)x > *(const int64_t *)y) - (*(const int64_t *)x < *(const int64_t *)y);
}

/* Is output point i on the plane (a cut point, or a kept point at distance 0)? */
static bool on_plane(const clipper *c, int64_t i) {
  return c->src[i].b >= 0 || c->d[c->src[i].a] == 0;
}

/* Close the cut.  The points of the output polygons on the plane are merged
 * by position (to 1e-9 of the output's extent: a surface splits its points
 * along feature edges); the edges between them that no other output polygon
 * shares form the open rim; each closed loop of the rim becomes a polygon of
 * its own points (copies, with the arrays of the points they copy; their
 * normals set to -n after the arrays are made), wound to face -n.  A rim
 * point where other than two rim edges meet leaves its chain open. */
static ins_status clip_caps(clipper *c, const double n[3]) {
  ins_polydata *out = c->out;
  const int64_t np = out->npts, nv = out->nverts, nl = out->nlines, npoly = out->npolys;
  int64_t *canon = ins_malloc((size_t)(np + 1) * sizeof *canon);
  int64_t *ord = ins_malloc((size_t)(np + 1) * sizeof *ord);
  cap_edge *ed = NULL;
  int64_t ne = 0, ecap = 0, *deg = NULL, *adj = NULL, *loop = NULL, *slot = NULL;
  uint8_t *seen = NULL;
  ins_status st = canon && ord ? INS_OK : INS_ERR(c->e, INS_ERR_NOMEM, "clip: out of memory for the cap");
  int64_t non = 0;
  if (st == INS_OK) {
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int64_t i = 0; i < np; i++) {
      canon[i] = -1;
      for (int d = 0; d < 3; d++) lo[d] = fmin(lo[d], out->pts[3 * i + d]), hi[d] = fmax(hi[d], out->pts[3 * i + d]);
      if (on_plane(c, i)) ord[non++] = i;
    }
    double ext = 0;
    for (int d = 0; d < 3 && np > 0; d++) ext = fmax(ext, hi[d] - lo[d]);
    const double eps = 1e-9 * ext;
    g_cap_pts = out->pts;
    qsort(ord, (size_t)non, sizeof *ord, cmp_pos);
    for (int64_t k = 0; k < non; k++) {
      const double *x = out->pts + 3 * ord[k];
      canon[ord[k]] = ord[k];
      for (int64_t j = k - 1; j >= 0 && x[0] - out->pts[3 * ord[j]] <= eps; j--) {
        const double *y = out->pts + 3 * ord[j];
        if (fabs(x[1] - y[1]) <= eps && fabs(x[2] - y[2]) <= eps) {
          canon[ord[k]] = canon[ord[j]];
          break;
        }
      }
    }
  }
  for (int64_t q = 0; q < npoly && st == INS_OK; q++) {
    const int64_t o = out->poly_off[q], m = out->poly_off[q + 1] - o;
    for (int64_t k = 0; k < m; k++) {
      const int64_t a = canon[out->poly_conn[o + k]], b = canon[out->poly_conn[o + (k + 1) % m]];
      if (a < 0 || b < 0 || a == b) continue;
      st = ins_reserve(c->e, (void **)&ed, &ecap, ne + 1, sizeof *ed);
      if (st != INS_OK) break;
      ed[ne++] = (cap_edge){a < b ? a : b, a < b ? b : a, nv + nl + q};
    }
  }
  int64_t nr = 0; /* the rim: edges found once */
  if (st == INS_OK && ne > 0) {
    qsort(ed, (size_t)ne, sizeof *ed, cmp_cap_edge);
    for (int64_t i = 0; i < ne;) {
      int64_t j = i;
      while (j < ne && ed[j].a == ed[i].a && ed[j].b == ed[i].b) j++;
      if (j - i == 1) ed[nr++] = ed[i];
      i = j;
    }
  }
  if (st == INS_OK && nr > 0) {
    deg = ins_calloc((size_t)(2 * nr) + 1, sizeof *deg); /* per rim point */
    adj = ins_malloc((size_t)(4 * nr) * sizeof *adj);
    loop = ins_malloc((size_t)(nr + 1) * sizeof *loop);
    slot = ins_malloc((size_t)np * sizeof *slot);
    seen = ins_calloc((size_t)(2 * nr) + 1, 1);
    if (!deg || !adj || !loop || !slot || !seen)
      st = INS_ERR(c->e, INS_ERR_NOMEM, "clip: out of memory for the cap");
  }
  if (st == INS_OK && nr > 0) {
    for (int64_t i = 0; i < np; i++) slot[i] = -1;
    int64_t ns = 0;
    for (int64_t k = 0; k < nr; k++) /* rim point sl's first two neighbours: adj[2 sl], adj[2 sl + 1] */
      for (int h = 0; h < 2; h++) {
        const int64_t pnt = h ? ed[k].b : ed[k].a;
        if (slot[pnt] < 0) slot[pnt] = ns++;
        const int64_t sl = slot[pnt];
        if (deg[sl] < 2) adj[2 * sl + deg[sl]] = h ? ed[k].a : ed[k].b;
        deg[sl]++;
      }
    for (int64_t k = 0; st == INS_OK && k < nr; k++) {
      const int64_t start = ed[k].a;
      if (seen[slot[start]]) continue;
      int64_t len = 0, prev = -1, cur = start;
      bool closed = false;
      for (;;) {
        const int64_t sl = slot[cur];
        if (deg[sl] != 2 || seen[sl]) break;
        seen[sl] = 1;
        loop[len++] = cur;
        const int64_t nx = adj[2 * sl] != prev ? adj[2 * sl] : adj[2 * sl + 1];
        prev = cur;
        cur = nx;
        if (cur == start) {
          closed = true;
          break;
        }
      }
      if (!closed || len < 3 || len > INT32_MAX) continue;
      double nw[3] = {0, 0, 0}; /* Newell's normal */
      for (int64_t i = 0; i < len; i++) {
        const double *x = out->pts + 3 * loop[i], *y = out->pts + 3 * loop[(i + 1) % len];
        nw[0] += (x[1] - y[1]) * (x[2] + y[2]);
        nw[1] += (x[2] - y[2]) * (x[0] + y[0]);
        nw[2] += (x[0] - y[0]) * (x[1] + y[1]);
      }
      const bool flip = nw[0] * n[0] + nw[1] * n[1] + nw[2] * n[2] > 0;
      for (int64_t i = 0; i < len && st == INS_OK; i++) { /* the cap's own points */
        const clip_src sr = c->src[loop[i]];
        st = clip_emit(c, sr.a, sr.b, sr.t, &loop[i]);
      }
      if (st == INS_OK && flip)
        for (int64_t i = 0, j = len - 1; i < j; i++, j--) {
          int64_t t = loop[i];
          loop[i] = loop[j], loop[j] = t;
        }
      if (st == INS_OK) st = ins_pd_add_poly(c->e, out, loop, (int)len);
      if (st == INS_OK) st = clip_cell(c, c->cell_src[ed[k].cell]);
      if (st == INS_OK) c->ncap++;
    }
  }
  if (st == INS_OK) c->cap_pts = np;
  ins_free(canon), ins_free(ord), ins_free(ed), ins_free(deg), ins_free(adj), ins_free(loop);
  ins_free(slot), ins_free(seen);
  return st;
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

/* The cell array `cap`: 1 on the cap polygons (the last ncap cells), 0 elsewhere. */
static ins_status cap_array(clipper *c) {
  uint8_t *v;
  INS_TRY(ins_pd_cell_array(c->e, c->out, "cap", 1, INS_UINT8, c->ncell, (void **)&v));
  for (int64_t i = 0; i < c->ncell; i++) v[i] = i >= c->ncell - c->ncap;
  ins_array *nr = ins_pd_find_point_array(c->out, "Normals");
  if (nr && nr->ncomp == 3)
    for (int64_t i = c->cap_pts; i < c->out->npts; i++)
      for (int q = 0; q < 3; q++) arr_set(nr, 3 * i + q, -c->n[q]);
  return INS_OK;
}

ins_status ins_pd_clip_plane(ins_err *e, const ins_polydata *in, const double p[3],
                             const double n[3], ins_polydata *out) {
  return ins_pd_clip_plane_cap(e, in, p, n, false, out);
}

ins_status ins_pd_clip_plane_cap(ins_err *e, const ins_polydata *in, const double p[3],
                                 const double n[3], bool cap, ins_polydata *out) {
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
  if (st == INS_OK && cap) {
    for (int k = 0; k < 3; k++) c.n[k] = n[k] / l;
    st = clip_caps(&c, c.n);
  }
  if (st == INS_OK) st = clip_arrays(&c);
  if (st == INS_OK && cap) st = cap_array(&c);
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
