/*
 * locate.c -- point location inside hex8 and quad4 elements.
 *
 * The inverse isoparametric map follows the paper ("Vector Grids", Eqs. 10-14):
 * x(xi) is written as c0 + c1 xi + c2 eta + c3 zeta + c4 eta zeta + c5 xi zeta +
 * c6 xi eta + c7 xi eta zeta per coordinate; the linear part [c1 c2 c3] is
 * solved by Cramer's rule for the first estimate (exact for parallelepipeds),
 * then Newton's method on the full map converges quadratically.
 *
 * Candidate elements come from a uniform grid over the element bounding boxes
 * (about one cell per element, each element listed in every cell its box
 * touches).  The boxes are grown by a margin and the node coordinates at build
 * time are kept, so a moving (Lagrangian) mesh reuses the index until some node
 * has moved further than the margin.
 *
 * The walk is the paper's "Particle Traces" algorithm: natural coordinates
 * beyond +-1 name the face the point left through, and the SEVA master surface
 * list (nbr) gives the element on the other side.
 */
#include "alloc.h"
#include "clock.h"
#include "locate.h"
#include "seva.h"

#include <float.h>
#include <math.h>
#include <sched.h>

const signed char ins_hex8_node_xi[8][3] = {{-1, -1, -1}, {1, -1, -1}, {1, 1, -1}, {-1, 1, -1},
                                            {-1, -1, 1},  {1, -1, 1},  {1, 1, 1},  {-1, 1, 1}};

void ins_hex8_shape(const double xi[3], double N[8]) {
  double a[2] = {0.5 * (1 - xi[0]), 0.5 * (1 + xi[0])};
  double b[2] = {0.5 * (1 - xi[1]), 0.5 * (1 + xi[1])};
  double c[2] = {0.5 * (1 - xi[2]), 0.5 * (1 + xi[2])};
  N[0] = a[0] * b[0] * c[0];
  N[1] = a[1] * b[0] * c[0];
  N[2] = a[1] * b[1] * c[0];
  N[3] = a[0] * b[1] * c[0];
  N[4] = a[0] * b[0] * c[1];
  N[5] = a[1] * b[0] * c[1];
  N[6] = a[1] * b[1] * c[1];
  N[7] = a[0] * b[1] * c[1];
}

static double det3(const double A[3][3]) {
  return A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
         A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
         A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
}

/* Solve A x = b by Cramer's rule; false when A is singular relative to the
 * size of its columns. */
static bool cramer3(const double A[3][3], const double b[3], double x[3]) {
  double d = det3(A);
  double s = 1.0;
  for (int j = 0; j < 3; j++) s *= sqrt(A[0][j] * A[0][j] + A[1][j] * A[1][j] + A[2][j] * A[2][j]);
  if (!(fabs(d) > 1e-13 * s) || !isfinite(d)) return false;
  for (int j = 0; j < 3; j++) {
    double M[3][3];
    for (int r = 0; r < 3; r++)
      for (int c = 0; c < 3; c++) M[r][c] = c == j ? b[r] : A[r][c];
    x[j] = det3(M) / d;
  }
  return true;
}

void ins_hex8_coef(const double X[8][3], double c[3][8]) {
  for (int d = 0; d < 3; d++) {
    double s[8] = {0};
    for (int i = 0; i < 8; i++) {
      const double x = X[i][d];
      const double a = ins_hex8_node_xi[i][0], b = ins_hex8_node_xi[i][1],
                   g = ins_hex8_node_xi[i][2];
      s[0] += x;
      s[1] += a * x;
      s[2] += b * x;
      s[3] += g * x;
      s[4] += b * g * x;
      s[5] += a * g * x;
      s[6] += a * b * x;
      s[7] += a * b * g * x;
    }
    for (int k = 0; k < 8; k++) c[d][k] = 0.125 * s[k];
  }
}

int ins_hex8_inverse(const double X[8][3], const double p[3], double xi[3], double tol, int maxit) {
  double c[3][8];
  ins_hex8_coef(X, c);
  return ins_hex8_inverse_coef(c, p, xi, tol, maxit);
}

int ins_hex8_prep(const double c[3][8], double ai[3][3]) {
  const double A[3][3] = {{c[0][1], c[0][2], c[0][3]},
                          {c[1][1], c[1][2], c[1][3]},
                          {c[2][1], c[2][2], c[2][3]}};
  double d = det3(A);
  double s = 1.0;
  for (int j = 0; j < 3; j++) s *= sqrt(A[0][j] * A[0][j] + A[1][j] * A[1][j] + A[2][j] * A[2][j]);
  if (!(fabs(d) > 1e-13 * s) || !isfinite(d)) return INS_HEX8_SINGULAR;
  /* Inverse of the linear part (adjugate over the determinant). */
  const double r = 1.0 / d;
  ai[0][0] = (A[1][1] * A[2][2] - A[1][2] * A[2][1]) * r;
  ai[0][1] = (A[0][2] * A[2][1] - A[0][1] * A[2][2]) * r;
  ai[0][2] = (A[0][1] * A[1][2] - A[0][2] * A[1][1]) * r;
  ai[1][0] = (A[1][2] * A[2][0] - A[1][0] * A[2][2]) * r;
  ai[1][1] = (A[0][0] * A[2][2] - A[0][2] * A[2][0]) * r;
  ai[1][2] = (A[0][2] * A[1][0] - A[0][0] * A[1][2]) * r;
  ai[2][0] = (A[1][0] * A[2][1] - A[1][1] * A[2][0]) * r;
  ai[2][1] = (A[0][1] * A[2][0] - A[0][0] * A[2][1]) * r;
  ai[2][2] = (A[0][0] * A[1][1] - A[0][1] * A[1][0]) * r;
  /* Affine when the bilinear and trilinear terms move no point of the
   * element by more than 1e-13 in natural coordinates: |xi| <= 1 there, so
   * they shift x by at most sum_k |c[d][k]| (k = 4..7), and the linear
   * inverse maps that to at most ||ai||_inf times as much. */
  double nl = 0.0, an = 0.0;
  for (int d2 = 0; d2 < 3; d2++) {
    double t = fabs(c[d2][4]) + fabs(c[d2][5]) + fabs(c[d2][6]) + fabs(c[d2][7]);
    nl = nl > t ? nl : t;
    double a = fabs(ai[d2][0]) + fabs(ai[d2][1]) + fabs(ai[d2][2]);
    an = an > a ? an : a;
  }
  return nl * an <= 1e-13 ? INS_HEX8_AFFINE : INS_HEX8_GENERAL;
}

/* Newton on the full map from the linear estimate lin (the starting point). */
static int newton(const double c[3][8], const double p[3], const double lin[3], double xi[3],
                  double tol, int maxit) {
  xi[0] = lin[0];
  xi[1] = lin[1];
  xi[2] = lin[2];
  for (int it = 1; it <= maxit; it++) {
    const double u = xi[0], v = xi[1], w = xi[2];
    double f[3], J[3][3], dx[3];
    for (int d = 0; d < 3; d++) {
      const double *k = c[d];
      f[d] = k[0] + k[1] * u + k[2] * v + k[3] * w + k[4] * v * w + k[5] * u * w + k[6] * u * v +
             k[7] * u * v * w - p[d];
      J[d][0] = k[1] + k[5] * w + k[6] * v + k[7] * v * w;
      J[d][1] = k[2] + k[4] * w + k[6] * u + k[7] * u * w;
      J[d][2] = k[3] + k[4] * v + k[5] * u + k[7] * u * v;
    }
    if (!cramer3(J, f, dx)) break;
    double m = 0.0;
    for (int d = 0; d < 3; d++) {
      xi[d] -= dx[d];
      double a = fabs(dx[d]);
      m = m > a ? m : a;
    }
    if (!(fabs(xi[0]) + fabs(xi[1]) + fabs(xi[2]) < 1e3)) break;
    if (m < tol) return it;
  }
  /* Not converged: the linear estimate is the better guide to the direction
   * of the point. */
  xi[0] = lin[0];
  xi[1] = lin[1];
  xi[2] = lin[2];
  return -1;
}

int ins_hex8_inverse_prep(const double c[3][8], int kind, const double ai[3][3], const double p[3],
                          double xi[3], double tol, int maxit) {
  if (kind == INS_HEX8_SINGULAR) {
    xi[0] = xi[1] = xi[2] = 0.0;
    return -1;
  }
  const double r[3] = {p[0] - c[0][0], p[1] - c[1][0], p[2] - c[2][0]};
  double lin[3];
  for (int d = 0; d < 3; d++) lin[d] = ai[d][0] * r[0] + ai[d][1] * r[1] + ai[d][2] * r[2];
  if (kind == INS_HEX8_AFFINE) { /* exact: no Newton step */
    xi[0] = lin[0];
    xi[1] = lin[1];
    xi[2] = lin[2];
    return 0;
  }
  return newton(c, p, lin, xi, tol, maxit);
}

int ins_hex8_inverse_coef(const double c[3][8], const double p[3], double xi[3], double tol,
                          int maxit) {
  double ai[3][3];
  int kind = ins_hex8_prep(c, ai);
  return ins_hex8_inverse_prep(c, kind, (const double(*)[3])ai, p, xi, tol, maxit);
}

int ins_hex8_face_of(int axis, int side) {
  static const int face[3][2] = {{3, 1}, {0, 2}, {4, 5}};
  return face[axis][side > 0];
}

int ins_hex8_exit_faces(const double xi[3], double slack, int order[3]) {
  double viol[3];
  int n = 0;
  for (int a = 0; a < 3; a++) {
    double v = fabs(xi[a]) - 1.0;
    if (v > slack) {
      int f = ins_hex8_face_of(a, xi[a] > 0 ? 1 : -1);
      int k = n++;
      while (k > 0 && viol[k - 1] < v) {
        viol[k] = viol[k - 1];
        order[k] = order[k - 1];
        k--;
      }
      viol[k] = v;
      order[k] = f;
    }
  }
  return n;
}

bool ins_hex8_center_gradient(const double X[8][3], const double v[8][3], double L[9],
                              double *det_out) {
  /* At the centre dN_j/dxi_d = xi_j[d] / 8; J[d][c] = dx_c/dxi_d, G[d][a] = dv_a/dxi_d. */
  double J[3][3] = {{0}}, G[3][3] = {{0}};
  for (int j = 0; j < 8; j++)
    for (int d = 0; d < 3; d++) {
      double dn = 0.125 * ins_hex8_node_xi[j][d];
      for (int c = 0; c < 3; c++) {
        J[d][c] += dn * X[j][c];
        G[d][c] += dn * v[j][c];
      }
    }
  double det = J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) -
               J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0]) +
               J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]);
  if (!(fabs(det) > 0) || !isfinite(det)) return false;
  if (det_out) *det_out = det;
  double Ji[3][3]; /* dxi_d/dx_c = Ji[c][d] */
  Ji[0][0] = (J[1][1] * J[2][2] - J[1][2] * J[2][1]) / det;
  Ji[0][1] = (J[0][2] * J[2][1] - J[0][1] * J[2][2]) / det;
  Ji[0][2] = (J[0][1] * J[1][2] - J[0][2] * J[1][1]) / det;
  Ji[1][0] = (J[1][2] * J[2][0] - J[1][0] * J[2][2]) / det;
  Ji[1][1] = (J[0][0] * J[2][2] - J[0][2] * J[2][0]) / det;
  Ji[1][2] = (J[0][2] * J[1][0] - J[0][0] * J[1][2]) / det;
  Ji[2][0] = (J[1][0] * J[2][1] - J[1][1] * J[2][0]) / det;
  Ji[2][1] = (J[0][1] * J[2][0] - J[0][0] * J[2][1]) / det;
  Ji[2][2] = (J[0][0] * J[1][1] - J[0][1] * J[1][0]) / det;
  for (int a = 0; a < 3; a++)
    for (int c = 0; c < 3; c++) {
      double t = 0;
      for (int d = 0; d < 3; d++) t += Ji[c][d] * G[d][a];
      L[3 * a + c] = t;
    }
  return true;
}

void ins_quad4_shape(const double xi[2], double N[4]) {
  double a0 = 0.5 * (1 - xi[0]), a1 = 0.5 * (1 + xi[0]);
  double b0 = 0.5 * (1 - xi[1]), b1 = 0.5 * (1 + xi[1]);
  N[0] = a0 * b0;
  N[1] = a1 * b0;
  N[2] = a1 * b1;
  N[3] = a0 * b1;
}

int ins_quad4_inverse(const double X[4][2], const double p[2], double xi[2], double tol, int maxit) {
  /* x = c0 + c1 xi + c2 eta + c3 xi eta (the paper's Eqs. 6-7, divided by 4). */
  double c[2][4];
  for (int d = 0; d < 2; d++) {
    c[d][0] = 0.25 * (X[0][d] + X[1][d] + X[2][d] + X[3][d]);
    c[d][1] = 0.25 * (-X[0][d] + X[1][d] + X[2][d] - X[3][d]);
    c[d][2] = 0.25 * (-X[0][d] - X[1][d] + X[2][d] + X[3][d]);
    c[d][3] = 0.25 * (X[0][d] - X[1][d] + X[2][d] - X[3][d]);
  }
  double lin[2];
  {
    double a = c[0][1], b = c[0][2], g = c[1][1], h = c[1][2];
    double r0 = p[0] - c[0][0], r1 = p[1] - c[1][0];
    double d = a * h - b * g, s = hypot(a, g) * hypot(b, h);
    if (!(fabs(d) > 1e-13 * s) || !isfinite(d)) {
      xi[0] = xi[1] = 0.0;
      return -1;
    }
    lin[0] = (r0 * h - b * r1) / d;
    lin[1] = (a * r1 - r0 * g) / d;
  }
  xi[0] = lin[0];
  xi[1] = lin[1];
  for (int it = 1; it <= maxit; it++) {
    const double u = xi[0], v = xi[1];
    double f[2], J[2][2];
    for (int d = 0; d < 2; d++) {
      f[d] = c[d][0] + c[d][1] * u + c[d][2] * v + c[d][3] * u * v - p[d];
      J[d][0] = c[d][1] + c[d][3] * v;
      J[d][1] = c[d][2] + c[d][3] * u;
    }
    double d = J[0][0] * J[1][1] - J[0][1] * J[1][0];
    double s = hypot(J[0][0], J[1][0]) * hypot(J[0][1], J[1][1]);
    if (!(fabs(d) > 1e-13 * s) || !isfinite(d)) break;
    double d0 = (f[0] * J[1][1] - J[0][1] * f[1]) / d;
    double d1 = (J[0][0] * f[1] - f[0] * J[1][0]) / d;
    xi[0] -= d0;
    xi[1] -= d1;
    if (!(fabs(xi[0]) + fabs(xi[1]) < 1e3)) break;
    if (fmax(fabs(d0), fabs(d1)) < tol) return it;
  }
  xi[0] = lin[0];
  xi[1] = lin[1];
  return -1;
}

int ins_quad4_exit_edges(const double xi[2], double slack, int order[2]) {
  static const int edge[2][2] = {{3, 1}, {0, 2}};
  double viol[2];
  int n = 0;
  for (int a = 0; a < 2; a++) {
    double v = fabs(xi[a]) - 1.0;
    if (v > slack) {
      int k = n++;
      if (k > 0 && viol[0] < v) {
        viol[1] = viol[0];
        order[1] = order[0];
        k = 0;
      }
      viol[k] = v;
      order[k] = edge[a][xi[a] > 0];
    }
  }
  return n;
}

/* ---------------------------------------------------------------- mesh access */

int ins_loc_hex_block(const ins_mesh *m, int64_t h, int64_t *local) {
  if (h < 0 || h >= ins_mesh_n_cells(m)) {
    *local = -1;
    return -1;
  }
  return ins_mesh_find_elem(m, ins_mesh_cell_type(m), h, local);
}

bool ins_loc_hex(const ins_mesh *m, int64_t h, int64_t nodes[8], double X[8][3]) {
  int64_t k;
  int b = ins_loc_hex_block(m, h, &k);
  if (b < 0) return false;
  const ins_block *bk = &m->blocks[b];
  for (int j = 0; j < 8; j++) {
    nodes[j] = ins_cell_node(bk, k, j);
    ins_cell_xyz(m, nodes[j], j, X[j]);
  }
  return true;
}

bool ins_loc_hex_nodes(const ins_mesh *m, int64_t h, int64_t nodes[8]) {
  int64_t k;
  int b = ins_loc_hex_block(m, h, &k);
  if (b < 0) return false;
  const ins_block *bk = &m->blocks[b];
  for (int j = 0; j < 8; j++) nodes[j] = ins_cell_node(bk, k, j);
  return true;
}

void ins_loc_sample(const ins_mesh *m, const ins_field *f, int64_t h, const int64_t nodes[8],
                    const double N[8], double *out) {
  if (f->assoc == INS_ELEMENT) {
    int64_t k;
    int b = ins_loc_hex_block(m, h, &k);
    for (int c = 0; c < f->ncomp; c++)
      out[c] = b >= 0 ? ins_field_elem_get(f, b, k, c) : __builtin_nan("");
    return;
  }
  for (int c = 0; c < f->ncomp; c++) {
    double s = 0.0;
    for (int j = 0; j < 8; j++) s += N[j] * ins_field_nodal_get(f, nodes[j], c);
    out[c] = s;
  }
}

/* ---------------------------------------------------------------- index */

static float round_down(double v) {
  float f = (float)v;
  return (double)f > v ? nextafterf(f, -INFINITY) : f;
}
static float round_up(double v) {
  float f = (float)v;
  return (double)f < v ? nextafterf(f, INFINITY) : f;
}

void ins_loc_free(ins_locator *L) {
  ins_free(L->box);
  ins_free(L->cell_start);
  ins_free(L->cell_elem);
  ins_free(L->x0);
  memset(L, 0, sizeof *L);
}

static inline int cell_coord(const ins_locator *L, int d, double x) {
  double t = (x - L->lo[d]) * L->inv_cell[d];
  if (!(t > 0)) return 0;
  if (t >= L->dim[d]) return L->dim[d] - 1;
  return (int)t;
}

/* Free the index, keeping its counters and the lazy-build state. */
static void loc_reset(ins_locator *L) {
  int64_t builds = L->n_builds, refreshes = L->n_refreshes;
  ins_err *lazy_err = L->err;
  ins_status lazy_status = L->status;
  bool stale = atomic_load(&L->stale);
  int busy = atomic_load(&L->busy);
  ins_loc_free(L);
  L->n_builds = builds + 1;
  L->n_refreshes = refreshes;
  L->err = lazy_err;
  L->status = lazy_status;
  atomic_store(&L->stale, stale);
  atomic_store(&L->busy, busy);
}

/* The bounding box of every hex into L->box (float), and the bounds of them
 * all into lo/hi.  Returns the sum of the boxes' largest extents. */
static double elem_boxes(const ins_mesh *m, ins_locator *L, double lo[3], double hi[3]) {
  double diag = 0.0;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != ins_mesh_cell_type(m)) continue;
    const double *x0 = L->x0;
    const double zh = m->planar ? m->planar_half : 0.0; /* a quad's swept hex */
    float *box = L->box + 6 * bk->first;
    double l0 = DBL_MAX, l1 = DBL_MAX, l2 = DBL_MAX, h0 = -DBL_MAX, h1 = -DBL_MAX, h2 = -DBL_MAX;
    double dsum = 0.0;
#pragma omp parallel for num_threads(ins_threads_get()) schedule(static) if (bk->n > 100000) \
    reduction(min : l0, l1, l2) reduction(max : h0, h1, h2) reduction(+ : dsum)
    for (int64_t k = 0; k < bk->n; k++) {
      double bl[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, bh[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
      /* Node numbers are in no spatial order: ask for the coordinates of an
       * element ahead while this one waits for memory. */
      if (k + 8 < bk->n)
        for (int j = 0; j < 8; j++) __builtin_prefetch(x0 + 3 * ins_cell_node(bk, k + 8, j));
      for (int j = 0; j < 8; j++) {
        const double *x = x0 + 3 * ins_cell_node(bk, k, j);
        for (int d = 0; d < 3; d++) {
          bl[d] = fmin(bl[d], x[d]);
          bh[d] = fmax(bh[d], x[d]);
        }
      }
      bl[2] -= zh;
      bh[2] += zh;
      float *bx = box + 6 * k;
      for (int d = 0; d < 3; d++) {
        bx[d] = (float)bl[d];
        bx[3 + d] = (float)bh[d];
      }
      l0 = fmin(l0, bl[0]);
      l1 = fmin(l1, bl[1]);
      l2 = fmin(l2, bl[2]);
      h0 = fmax(h0, bh[0]);
      h1 = fmax(h1, bh[1]);
      h2 = fmax(h2, bh[2]);
      dsum += fmax(bh[0] - bl[0], fmax(bh[1] - bl[1], bh[2] - bl[2]));
    }
    lo[0] = fmin(lo[0], l0);
    lo[1] = fmin(lo[1], l1);
    lo[2] = fmin(lo[2], l2);
    hi[0] = fmax(hi[0], h0);
    hi[1] = fmax(hi[1], h1);
    hi[2] = fmax(hi[2], h2);
    diag += dsum;
  }
  return diag;
}

/* Grow the boxes (rounded outwards to float) and the grid bounds by the
 * margin; size the grid for about four elements per cell (a box, an element
 * and its margin, then touches about five cells, and a query tests about
 * twenty boxes).  Returns the number of cells. */
static int64_t size_grid(ins_locator *L, int64_t n, const double lo[3], const double hi[3]) {
  for (int64_t h = 0; h < n; h++) {
    float *bx = L->box + 6 * h;
    for (int d = 0; d < 3; d++) {
      bx[d] = round_down((double)bx[d] - L->margin);
      bx[3 + d] = round_up((double)bx[3 + d] + L->margin);
    }
  }
  double ext[3], vol = 1.0;
  int nd = 0;
  for (int d = 0; d < 3; d++) {
    L->lo[d] = lo[d] - 2 * L->margin;
    L->hi[d] = hi[d] + 2 * L->margin;
    ext[d] = L->hi[d] - L->lo[d];
    if (ext[d] > 1e-9 * L->h_mean + DBL_MIN) {
      vol *= ext[d];
      nd++;
    }
  }
  double cell = nd > 0 ? pow(4.0 * vol / (double)n, 1.0 / nd) : 1.0;
  int64_t ncell = 1;
  for (int d = 0; d < 3; d++) {
    double k = cell > 0 ? ceil(ext[d] / cell) : 1.0;
    if (!(k >= 1)) k = 1;
    if (k > 1 << 20) k = 1 << 20;
    L->dim[d] = (int)k;
    ncell *= L->dim[d];
    L->inv_cell[d] = ext[d] > 0 ? L->dim[d] / ext[d] : 0.0;
  }
  while (ncell > 4 * n + 64) { /* pathological aspect ratios */
    ncell = 1;
    for (int d = 0; d < 3; d++) {
      L->dim[d] = L->dim[d] > 1 ? (L->dim[d] + 1) / 2 : 1;
      ncell *= L->dim[d];
      L->inv_cell[d] = ext[d] > 0 ? L->dim[d] / ext[d] : 0.0;
    }
  }
  return ncell;
}

/* The cells' element lists (L->cell_start, L->cell_elem): a counting pass,
 * then a filling pass over the boxes. */
static ins_status fill_grid(ins_err *e, ins_locator *L, int64_t n, int64_t ncell) {
  L->cell_start = ins_calloc((size_t)ncell + 1, sizeof *L->cell_start);
  if (!L->cell_start) {
    ins_loc_free(L);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory building the point-location grid");
  }
  int64_t total = 0;
  for (int pass = 0; pass < 2; pass++) {
    for (int64_t h = 0; h < n; h++) {
      const float *bx = L->box + 6 * h;
      int c0[3], c1[3];
      for (int d = 0; d < 3; d++) {
        c0[d] = cell_coord(L, d, bx[d]);
        c1[d] = cell_coord(L, d, bx[3 + d]);
      }
      for (int k = c0[2]; k <= c1[2]; k++)
        for (int j = c0[1]; j <= c1[1]; j++)
          for (int i = c0[0]; i <= c1[0]; i++) {
            int64_t c = ((int64_t)k * L->dim[1] + j) * L->dim[0] + i;
            if (pass == 0)
              L->cell_start[c + 1]++;
            else
              L->cell_elem[L->cell_start[c]++] = (int32_t)h;
          }
    }
    if (pass == 0) {
      for (int64_t c = 0; c < ncell; c++) L->cell_start[c + 1] += L->cell_start[c];
      total = L->cell_start[ncell];
      L->cell_elem = ins_malloc((size_t)(total > 0 ? total : 1) * sizeof *L->cell_elem);
      if (!L->cell_elem) {
        ins_loc_free(L);
        return INS_ERR(e, INS_ERR_NOMEM, "out of memory building the point-location grid");
      }
    } else {
      /* The fill advanced every start to the next cell's start: shift back. */
      for (int64_t c = ncell; c > 0; c--) L->cell_start[c] = L->cell_start[c - 1];
      L->cell_start[0] = 0;
    }
  }
  return INS_OK;
}

ins_status ins_loc_build(ins_err *e, const ins_mesh *m, ins_locator *L) {
  double t0 = ins_now();
  loc_reset(L);
  const int64_t n = ins_mesh_n_cells(m);
  L->n_elem = n;
  L->n_nodes = m->n_nodes;
  L->x0 = ins_malloc((size_t)(m->n_nodes > 0 ? 3 * m->n_nodes : 1) * sizeof *L->x0);
  L->box = ins_malloc((size_t)(n > 0 ? 6 * n : 1) * sizeof *L->box);
  if (!L->x0 || !L->box) {
    ins_loc_free(L);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory building the point-location index (%lld hexes)",
                   (long long)n);
  }
  {
    double *x0 = L->x0;
#pragma omp parallel for num_threads(ins_threads_get()) schedule(static) if (m->n_nodes > 100000)
    for (int64_t i = 0; i < m->n_nodes; i++) ins_node_xyz(m, i, x0 + 3 * i);
  }
  double lo[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, hi[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
  double diag = elem_boxes(m, L, lo, hi);
  L->h_mean = n > 0 ? diag / (double)n : 0.0;
  L->margin = 0.05 * L->h_mean;
  if (n == 0) {
    L->dim[0] = L->dim[1] = L->dim[2] = 1;
    L->cell_start = ins_calloc(2, sizeof *L->cell_start);
    L->cell_elem = ins_malloc(sizeof *L->cell_elem);
    if (!L->cell_start || !L->cell_elem) {
      ins_loc_free(L);
      return INS_ERR(e, INS_ERR_NOMEM, "out of memory building the point-location index");
    }
    L->build_seconds = ins_now() - t0;
    return INS_OK;
  }
  INS_TRY(fill_grid(e, L, n, size_grid(L, n, lo, hi)));
  L->build_seconds = ins_now() - t0;
  return INS_OK;
}

ins_status ins_loc_refresh(ins_err *e, const ins_mesh *m, ins_locator *L, bool *moved,
                           bool *rebuilt) {
  *moved = false;
  *rebuilt = false;
  if (L->n_nodes != m->n_nodes || L->n_elem != ins_mesh_n_cells(m) || !L->cell_start) {
    INS_TRY(ins_loc_build(e, m, L));
    *moved = *rebuilt = true;
    return INS_OK;
  }
  double dmax = 0.0;
  for (int64_t i = 0; i < m->n_nodes; i++) {
    double p[3];
    ins_node_xyz(m, i, p);
    const double *q = L->x0 + 3 * i;
    if (p[0] != q[0] || p[1] != q[1] || p[2] != q[2]) {
      double d = fmax(fabs(p[0] - q[0]), fmax(fabs(p[1] - q[1]), fabs(p[2] - q[2])));
      dmax = fmax(dmax, d);
      *moved = true;
    }
  }
  if (*moved && !(dmax <= L->margin)) {
    INS_TRY(ins_loc_build(e, m, L));
    *rebuilt = true;
  }
  return INS_OK;
}

static inline bool in_box(const float *bx, const double p[3]) {
  return p[0] >= bx[0] && p[0] <= bx[3] && p[1] >= bx[1] && p[1] <= bx[4] && p[2] >= bx[2] &&
         p[2] <= bx[5];
}

static inline bool inside(const double xi[3]) {
  return fabs(xi[0]) <= 1 + INS_LOC_INSIDE && fabs(xi[1]) <= 1 + INS_LOC_INSIDE &&
         fabs(xi[2]) <= 1 + INS_LOC_INSIDE;
}

void ins_loc_invalidate(ins_locator *L, ins_err *e) {
  L->err = e;
  atomic_store(&L->stale, true);
}

/* The pending moved-node check of an invalidated index, once, by the first
 * thread that needs it (the others wait).  False when it failed (this
 * search finds nothing; later ones use what the failure left). */
static bool loc_check(ins_locator *L, const ins_mesh *m) {
  if (!atomic_load_explicit(&L->stale, memory_order_acquire)) return true;
  for (int idle = 0; !atomic_compare_exchange_weak(&L->busy, &idle, 1); idle = 0) sched_yield();
  bool ok = true;
  if (atomic_load_explicit(&L->stale, memory_order_relaxed)) {
    L->n_refreshes++;
    bool moved, rebuilt;
    ins_err scratch = {0};
    ins_err *e = L->err ? L->err : &scratch;
    ins_status st = ins_loc_refresh(e, m, L, &moved, &rebuilt);
    if (st != INS_OK) {
      if (L->status == INS_OK) L->status = st;
      ok = false;
    }
    atomic_store_explicit(&L->stale, false, memory_order_release);
  }
  atomic_store_explicit(&L->busy, 0, memory_order_release);
  return ok;
}

bool ins_loc_find(ins_locator *L, const ins_mesh *m, const uint8_t *act, const double p[3],
                  int64_t *h, double xi[3]) {
  if (!loc_check(L, m)) return false;
  if (L->n_elem == 0 || !L->cell_start) return false;
  for (int d = 0; d < 3; d++)
    if (!(p[d] >= L->lo[d] && p[d] <= L->hi[d])) return false;
  int64_t c = ((int64_t)cell_coord(L, 2, p[2]) * L->dim[1] + cell_coord(L, 1, p[1])) * L->dim[0] +
              cell_coord(L, 0, p[0]);
  for (int64_t k = L->cell_start[c]; k < L->cell_start[c + 1]; k++) {
    int32_t e = L->cell_elem[k];
    if (!in_box(L->box + 6 * (int64_t)e, p)) continue;
    if (act && !act[e]) continue;
    int64_t nodes[8];
    double X[8][3], q[3];
    if (!ins_loc_hex(m, e, nodes, X)) continue;
    if (ins_hex8_inverse(X, p, q, INS_LOC_TOL, 12) < 0 || !inside(q)) continue;
    *h = e;
    memcpy(xi, q, sizeof q);
    return true;
  }
  return false;
}

int ins_loc_find_all(ins_locator *L, const ins_mesh *m, const double p[3], int64_t *hs,
                     double *xis, int max) {
  int64_t h;
  double xi[3];
  /* The first search also runs a pending lazy refresh. */
  if (max < 1 || !ins_loc_find(L, m, NULL, p, &h, xi)) return 0;
  int n = 0;
  int64_t c = ((int64_t)cell_coord(L, 2, p[2]) * L->dim[1] + cell_coord(L, 1, p[1])) * L->dim[0] +
              cell_coord(L, 0, p[0]);
  for (int64_t k = L->cell_start[c]; k < L->cell_start[c + 1] && n < max; k++) {
    int32_t e = L->cell_elem[k];
    if (!in_box(L->box + 6 * (int64_t)e, p)) continue;
    int64_t nodes[8];
    double X[8][3], q[3];
    if (!ins_loc_hex(m, e, nodes, X)) continue;
    if (ins_hex8_inverse(X, p, q, INS_LOC_TOL, 12) < 0 || !inside(q)) continue;
    hs[n] = e;
    memcpy(xis + 3 * n, q, sizeof q);
    n++;
  }
  return n;
}

ins_status ins_hexcache_init(ins_err *e, ins_hexcache *c, int n) {
  int k = 1;
  while (k < n) k <<= 1;
  memset(c, 0, sizeof *c);
  c->e = ins_malloc((size_t)k * sizeof *c->e);
  if (!c->e) return INS_ERR(e, INS_ERR_NOMEM, "out of memory for the particle kernel's element cache");
  c->n = k;
  ins_hexcache_reset(c);
  return INS_OK;
}

void ins_hexcache_reset(ins_hexcache *c) {
  for (int i = 0; i < c->n; i++) c->e[i].h = -1;
  c->cursor = -1;
}

void ins_hexcache_free(ins_hexcache *c) {
  ins_free(c->e);
  ins_free(c->pend);
  memset(c, 0, sizeof *c);
}

/* Request the rows of the 8 nodes in the components comp[0..n-1] (an array
 * shared by several components once). */
static inline void prefetch_rows(const ins_view *comp, int n, const int64_t nodes[8]) {
  for (int q = 0; q < n; q++)
    if (comp[q].data && (q == 0 || comp[q].data != comp[q - 1].data))
      for (int j = 0; j < 8; j++)
        __builtin_prefetch((const char *)comp[q].data + nodes[j] * comp[q].stride);
}

/* The walk reached entry k of the kept table.  Its own velocity rows (needed
 * soon; measured faster than skipping them when they were requested ahead);
 * then, if it is further than the walk was, the rows of the entries up to
 * INS_HEXGEOM_LEAD beyond it not requested yet (one entry per hex of a walk
 * that goes the way it went before, the whole lead when it starts or
 * jumps), coordinates too on a mesh that may move, and the entries twice
 * as far (whose nodes are read when their turn comes). */
static void prefetch_ahead(ins_hexcache *c, const ins_mesh *m, int64_t k, const ins_view *u, int nu) {
  const ins_hexgeom *g = c->geo;
  const int64_t cur = c->cursor;
  const bool seq = cur >= 0 && k > cur && k <= cur + INS_HEXGEOM_LEAD;
  if (nu) prefetch_rows(u, nu, g->e[k].nodes); /* (no cost when they are here already) */
  if (k <= cur) return; /* back in an entry met before */
  c->cursor = k;
  const ins_view xv[3] = {m->x, m->y, m->z};
  const int64_t to = k + INS_HEXGEOM_LEAD < g->used ? k + INS_HEXGEOM_LEAD : g->used - 1;
  for (int64_t j = seq ? cur + INS_HEXGEOM_LEAD + 1 : k + 1; j <= to; j++) {
    if (nu) prefetch_rows(u, nu, g->e[j].nodes);
    if (!c->geo_fixed) prefetch_rows(xv, 3, g->e[j].nodes);
    if (j + INS_HEXGEOM_LEAD < g->used)
      for (size_t o = 0; o < sizeof *g->e; o += 64)
        __builtin_prefetch((const char *)&g->e[j + INS_HEXGEOM_LEAD] + o);
  }
}

/* List a hex whose geometry was computed for the table (no room: simply
 * not kept). */
static void note_pending(ins_hexcache *c, const ins_hexcache_entry *en) {
  if (!c->keep_geo || c->npend >= INS_HEXGEOM_MAX_SLOTS / 2) return;
  if (c->npend == c->pend_cap) {
    /* Room for as many as the table keeps at once (address space: only the
     * pages written are memory), in huge pages where the kernel offers
     * them: a first step lists thousands of hexes, and 4 kB page faults
     * cost about 15 us each on the VM of docs/performance.md. */
    const int64_t cap = INS_HEXGEOM_MAX_SLOTS / 2;
    ins_hexgeom_entry *pn = ins_realloc(c->pend, (size_t)cap * sizeof *pn);
    if (!pn) return;
    ins_advise_huge(pn, (size_t)cap * sizeof *pn);
    c->pend = pn;
    c->pend_cap = cap;
  }
  ins_hexgeom_entry *pe = &c->pend[c->npend++];
  pe->h = en->h;
  memcpy(pe->nodes, en->nodes, sizeof pe->nodes);
  memcpy(pe->c, en->c, sizeof pe->c);
  memcpy(pe->ai, en->ai, sizeof pe->ai);
  pe->kind = en->kind;
  pe->pad_ = 0;
}

ins_hexcache_entry *ins_hexcache_fill(ins_hexcache *c, const ins_mesh *m, int64_t h) {
  ins_hexcache_entry *en = &c->e[(uint64_t)h & (uint64_t)(c->n - 1)];
  int64_t k;
  int b = ins_loc_hex_block(m, h, &k);
  if (b < 0) return NULL;
  const ins_field *u = c->pf_u;
  const int nu = u && u->assoc == INS_NODAL ? (u->ncomp < 3 ? u->ncomp : 3) : 0;
  const ins_view xv[3] = {m->x, m->y, m->z};
  const ins_hexgeom_entry *g = ins_hexgeom_find(c->geo, h);
  c->misses++;
  if (c->pf_act) __builtin_prefetch(c->pf_act + h);
  if (g) {
    /* Known hex: its nodes need no connectivity read, and its rows were
     * requested a few hexes ago when the walk goes the way it went before. */
    c->geo_hits++;
    prefetch_ahead(c, m, g - c->geo->e, u ? u->comp : NULL, nu);
    if (c->pf_nbr) __builtin_prefetch(c->pf_nbr + 6 * h); /* the face the walk leaves by */
    memcpy(en->nodes, g->nodes, sizeof en->nodes);
    en->h = h;
    en->vel = 0;
    if (c->geo_fixed) { /* a static mesh: the geometry too */
      memcpy(en->c, g->c, sizeof en->c);
      memcpy(en->ai, g->ai, sizeof en->ai);
      en->kind = g->kind;
      return en;
    }
    /* The mesh may have moved: the geometry from the current coordinates. */
  } else {
    const ins_block *bk = &m->blocks[b];
    for (int j = 0; j < 8; j++) en->nodes[j] = ins_cell_node(bk, k, j);
    /* All of the element's node rows and the rows of the velocity the
     * kernel will read next are requested before the first is read (one
     * memory round trip instead of two), and the connectivity of the
     * neighbours the walk may enter next is on its way. */
    prefetch_rows(xv, 3, en->nodes);
    if (nu) prefetch_rows(u->comp, nu, en->nodes);
    if (c->pf_nbr)
      for (int f = 0; f < 6; f++) {
        int32_t s = c->pf_nbr[6 * h + f];
        int64_t kn;
        int bn = s >= 0 ? ins_loc_hex_block(m, s / 6, &kn) : -1;
        if (bn >= 0 && m->blocks[bn].conn.data)
          __builtin_prefetch((const char *)m->blocks[bn].conn.data +
                             kn * m->blocks[bn].npe * m->blocks[bn].conn.stride);
      }
  }
  double X[8][3];
  for (int j = 0; j < 8; j++) ins_cell_xyz(m, en->nodes[j], j, X[j]);
  ins_hex8_coef(X, en->c);
  en->kind = ins_hex8_prep((const double(*)[8])en->c, en->ai);
  en->h = h;
  en->vel = 0;
  if (!g) note_pending(c, en);
  return en;
}

/* Rebuild the index over e[0..used-1] with n slots. */
static bool hexgeom_index(ins_hexgeom *g, int64_t n) {
  int32_t *sl = ins_malloc((size_t)n * sizeof *sl);
  if (!sl) return false;
  ins_free(g->slot);
  g->slot = sl;
  g->n = n;
  for (int64_t i = 0; i < n; i++) g->slot[i] = -1;
  uint64_t mask = (uint64_t)n - 1;
  for (int64_t k = 0; k < g->used; k++) {
    uint64_t i = ins_hexgeom_slot(g, g->e[k].h);
    while (g->slot[i] >= 0) i = (i + 1) & mask;
    g->slot[i] = (int32_t)k;
  }
  return true;
}

/* Add the unknown entries of a[0..n-1] (a may be g->e + g->used: entries
 * adopted in place) while there is room. */
static void hexgeom_put(ins_hexgeom *g, const ins_hexgeom_entry *a, int64_t n) {
  uint64_t mask = (uint64_t)g->n - 1;
  for (int64_t k = 0; k < n && 2 * (g->used + 1) <= g->n; k++) {
    uint64_t i = ins_hexgeom_slot(g, a[k].h);
    for (; g->slot[i] >= 0; i = (i + 1) & mask)
      if (g->e[g->slot[i]].h == a[k].h) break;
    if (g->slot[i] >= 0) continue; /* known */
    if (&g->e[g->used] != &a[k]) g->e[g->used] = a[k];
    g->slot[i] = (int32_t)g->used++;
  }
}

void ins_hexgeom_take(ins_hexgeom *g, ins_hexcache *c) {
  int64_t n = c->keep_geo ? c->npend : 0;
  c->npend = 0;
  /* index slots for all of them (at most INS_HEXGEOM_MAX_SLOTS) */
  int64_t want = g->n ? g->n : 1024;
  while (want < INS_HEXGEOM_MAX_SLOTS && want < 2 * (g->used + n)) want *= 2;
  if (n == 0 || 2 * (g->used + 1) > want || (want != g->n && !hexgeom_index(g, want))) return;
  if (g->used == 0) {
    /* adopt the list as the storage (its pages are in memory already; the
     * table's former storage becomes the next list) */
    ins_hexgeom_entry *e = g->e;
    int64_t cap = g->cap;
    g->e = c->pend;
    g->cap = c->pend_cap;
    c->pend = e;
    c->pend_cap = cap;
    hexgeom_put(g, g->e, n);
    return;
  }
  int64_t room = want / 2 - g->used;
  ins_err scratch;
  if (ins_reserve(&scratch, (void **)&g->e, &g->cap, g->used + (n < room ? n : room),
                  sizeof *g->e) == INS_OK)
    hexgeom_put(g, c->pend, n);
}

void ins_hexgeom_clear(ins_hexgeom *g) {
  if (g->used == 0) return;
  for (int64_t i = 0; i < g->n; i++) g->slot[i] = -1;
  g->used = 0;
  g->clears++;
}

void ins_hexgeom_free(ins_hexgeom *g) {
  ins_free(g->e);
  ins_free(g->slot);
  memset(g, 0, sizeof *g);
}

#define WALK_MAX 256
#define WALK_RECENT 8

ins_walk_result ins_loc_walk(ins_locator *L, const ins_mesh *m, const int32_t *nbr,
                             const uint8_t *act, const double p[3], int64_t h0, int64_t *h,
                             double xi[3], int64_t *slot, int *steps) {
  return ins_loc_walk_cached(L, NULL, m, nbr, act, p, h0, h, xi, slot, steps);
}

ins_walk_result ins_loc_walk_cached(ins_locator *L, ins_hexcache *hc, const ins_mesh *m,
                                    const int32_t *nbr, const uint8_t *act, const double p[3],
                                    int64_t h0, int64_t *h, double xi[3], int64_t *slot,
                                    int *steps) {
  int64_t cur = h0, recent[WALK_RECENT];
  int nrecent = 0, n = 0;
  int64_t remote = -1;
  *slot = -1;
  const int64_t ncell = ins_mesh_n_cells(m);
  while (cur >= 0 && cur < ncell && n < WALK_MAX) {
    n++;
    double q[3];
    int it;
    ins_hexcache_entry *en = hc && hc->n ? ins_hexcache_get(hc, m, cur) : NULL;
    if (en) {
      it = ins_hex8_inverse_prep((const double(*)[8])en->c, en->kind,
                                 (const double(*)[3])en->ai, p, q, INS_LOC_TOL, 12);
    } else {
      int64_t nodes[8];
      double X[8][3];
      ins_loc_hex(m, cur, nodes, X);
      it = ins_hex8_inverse(X, p, q, INS_LOC_TOL, 12);
    }
    int order[3];
    /* inside (the common case) without sorting faces; the same test as
     * ins_hex8_exit_faces, which decides otherwise */
    const bool in = fabs(q[0]) - 1.0 <= INS_LOC_INSIDE && fabs(q[1]) - 1.0 <= INS_LOC_INSIDE &&
                    fabs(q[2]) - 1.0 <= INS_LOC_INSIDE;
    int nf = in ? 0 : ins_hex8_exit_faces(q, INS_LOC_INSIDE, order);
    if (it >= 0 && nf == 0) {
      if (act && !act[cur]) break; /* in a failed element: ask the index for an active one */
      if (steps) *steps = n;
      *h = cur;
      memcpy(xi, q, sizeof q);
      return INS_WALK_FOUND;
    }
    int64_t next = -1;
    for (int i = 0; i < nf && next < 0; i++) {
      int32_t s = nbr[6 * cur + order[i]];
      if (s >= 0)
        next = s / 6;
      else if (s == INS_NBR_REMOTE) {
        remote = 6 * cur + order[i];
        break;
      } else if (s == INS_NBR_BOUNDARY)
        break;
    }
    if (next < 0) break;
    for (int i = 0; i < nrecent; i++)
      if (recent[i] == next) next = -1;
    if (next < 0) break; /* a cycle: the face choice is not converging */
    recent[nrecent < WALK_RECENT ? nrecent++ : (n % WALK_RECENT)] = cur;
    cur = next;
  }
  if (steps) *steps = n;
  if (ins_loc_find(L, m, act, p, h, xi)) return INS_WALK_FOUND;
  if (remote >= 0) {
    *slot = remote;
    return INS_WALK_REMOTE;
  }
  return INS_WALK_OUTSIDE;
}
