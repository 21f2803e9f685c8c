/* Isosurface and cut-plane kernel (insitu/iso.c). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdlib.h>

#include "testutil.h"
#include "alloc.h"
#include "plane_clip.h"
#include "hex_cut.h"

/* A one-block hex mesh over borrowed arrays. */
typedef struct tmesh {
  ins_mesh m;
  ins_block b;
} tmesh;

static void tmesh_make(tmesh *t, int64_t nn, const double *xyz, int64_t nh, const int64_t *conn) {
  memset(t, 0, sizeof *t);
  t->b.type = INS_HEX8;
  t->b.npe = 8;
  t->b.n = nh;
  t->b.conn = (ins_view){conn, INS_INT64, 8};
  t->m.n_nodes = nn;
  t->m.x = (ins_view){xyz, INS_FLOAT64, 24};
  t->m.y = (ins_view){xyz + 1, INS_FLOAT64, 24};
  t->m.z = (ins_view){xyz + 2, INS_FLOAT64, 24};
  t->m.n_blocks = 1;
  t->m.blocks = &t->b;
  t->m.n_hex = nh;
}

/* Topology of a triangle soup: every undirected edge used by exactly two
 * triangles, once in each direction (closed and consistently oriented);
 * returns V - E + F over the referenced vertices. */
static int cmp_edge(const void *a, const void *b) {
  const int64_t *x = a, *y = b;
  if (x[0] != y[0]) return x[0] < y[0] ? -1 : 1;
  if (x[1] != y[1]) return x[1] < y[1] ? -1 : 1;
  return (x[2] > y[2]) - (x[2] < y[2]);
}
static void check_closed(const ins_iso *iso, int64_t *euler) {
  int64_t ne = 3 * iso->nt;
  int64_t *ed = malloc((size_t)(ne > 0 ? ne : 1) * 3 * sizeof *ed);
  char *used = calloc((size_t)iso->nv + 1, 1);
  for (int64_t t = 0; t < iso->nt; t++)
    for (int k = 0; k < 3; k++) {
      int64_t a = iso->t[t].v[k], b = iso->t[t].v[(k + 1) % 3];
      assert_true(a != b);
      used[a] = 1;
      int64_t *r = ed + 3 * (3 * t + k);
      r[0] = a < b ? a : b;
      r[1] = a < b ? b : a;
      r[2] = a < b ? 1 : -1; /* direction */
    }
  qsort(ed, (size_t)ne, 3 * sizeof *ed, cmp_edge);
  int64_t nedges = 0;
  for (int64_t i = 0; i < ne; i += 2) {
    assert_true(i + 1 < ne);
    assert_true(ed[3 * i] == ed[3 * i + 3] && ed[3 * i + 1] == ed[3 * i + 4]);
    assert_true(ed[3 * i + 2] == -1 && ed[3 * i + 5] == 1);
    if (i + 2 < ne) assert_false(ed[3 * i] == ed[3 * i + 6] && ed[3 * i + 1] == ed[3 * i + 7]);
    nedges++;
  }
  int64_t nv = 0;
  for (int64_t i = 0; i < iso->nv; i++) nv += used[i];
  *euler = nv - nedges + iso->nt;
  free(ed);
  free(used);
}

static double tri_area(const ins_iso *iso, double *signed_vol, const double c[3]) {
  double a = 0, vol = 0;
  for (int64_t t = 0; t < iso->nt; t++) {
    const double *p0 = iso->v[iso->t[t].v[0]].p, *p1 = iso->v[iso->t[t].v[1]].p,
                 *p2 = iso->v[iso->t[t].v[2]].p;
    double u[3], w[3], n[3], q[3];
    for (int d = 0; d < 3; d++) {
      u[d] = p1[d] - p0[d];
      w[d] = p2[d] - p0[d];
      q[d] = p0[d] - c[d];
    }
    n[0] = u[1] * w[2] - u[2] * w[1];
    n[1] = u[2] * w[0] - u[0] * w[2];
    n[2] = u[0] * w[1] - u[1] * w[0];
    a += 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    vol += (q[0] * n[0] + q[1] * n[1] + q[2] * n[2]) / 6.0;
  }
  if (signed_vol) *signed_vol = vol;
  return a;
}

/* Apply one of the 24 proper rotations of the local hex numbering. */
static void rotate_hex(int64_t c[8], int r) {
  static const int rz[8] = {1, 2, 3, 0, 5, 6, 7, 4}; /* about z */
  static const int rx[8] = {3, 2, 6, 7, 0, 1, 5, 4}; /* about x */
  static const int ry[8] = {4, 0, 3, 7, 5, 1, 2, 6}; /* about y */
  int64_t t[8];
  for (int k = 0; k < r % 4; k++) {
    for (int j = 0; j < 8; j++) t[j] = c[rz[j]];
    memcpy(c, t, sizeof t);
  }
  int q = (r / 4) % 6; /* which face goes to the bottom */
  const int *op = q < 4 ? rx : ry;
  int times = q < 4 ? q : (q == 4 ? 1 : 3);
  for (int k = 0; k < times; k++) {
    for (int j = 0; j < 8; j++) t[j] = c[op[j]];
    memcpy(c, t, sizeof t);
  }
}

static double hex_det(const double *xyz, const int64_t c[8]) {
  /* sign of the centre Jacobian: (x1-x0 + ...) approximated by edge vectors */
  double a[3], b[3], d[3];
  for (int k = 0; k < 3; k++) {
    a[k] = (xyz[3 * c[1] + k] + xyz[3 * c[2] + k] + xyz[3 * c[5] + k] + xyz[3 * c[6] + k]) -
           (xyz[3 * c[0] + k] + xyz[3 * c[3] + k] + xyz[3 * c[4] + k] + xyz[3 * c[7] + k]);
    b[k] = (xyz[3 * c[2] + k] + xyz[3 * c[3] + k] + xyz[3 * c[6] + k] + xyz[3 * c[7] + k]) -
           (xyz[3 * c[0] + k] + xyz[3 * c[1] + k] + xyz[3 * c[4] + k] + xyz[3 * c[5] + k]);
    d[k] = (xyz[3 * c[4] + k] + xyz[3 * c[5] + k] + xyz[3 * c[6] + k] + xyz[3 * c[7] + k]) -
           (xyz[3 * c[0] + k] + xyz[3 * c[1] + k] + xyz[3 * c[2] + k] + xyz[3 * c[3] + k]);
  }
  return a[0] * (b[1] * d[2] - b[2] * d[1]) - a[1] * (b[0] * d[2] - b[2] * d[0]) +
         a[2] * (b[0] * d[1] - b[1] * d[0]);
}

static void test_rotations_proper(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 1, 1, 1, 1, 1, 1, 0);
  for (int r = 0; r < 24; r++) {
    int64_t c[8];
    memcpy(c, b.conn, sizeof c);
    rotate_hex(c, r);
    assert_true(hex_det(b.xyz, c) > 0);
    for (int i = 0; i < 8; i++) /* still a permutation */
      for (int j = i + 1; j < 8; j++) assert_true(c[i] != c[j]);
  }
  tu_box_free(&b);
}

typedef struct sphere_case {
  double area, vol;
  int64_t nt, euler;
} sphere_case;

static const double C[3] = {0.5123, 0.4871, 0.5037};
static const double R = 0.3;

/* Distance-to-C sphere of radius R in the unit box; mode 1 rotates every hex's
 * local numbering and the whole geometry, mode 2 also mirrors some hexes. */
static sphere_case sphere(int n, unsigned seed, int mode) {
  tu_box b;
  tu_box_make(&b, n, n, n, 1, 1, 1, seed);
  uint64_t rs = seed + 7;
  double *val = malloc((size_t)b.n_nodes * sizeof *val);
  double Q[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, c[3] = {C[0], C[1], C[2]};
  if (mode) { /* rotation by 0.7 rad about (1,2,2)/3 */
    double ax[3] = {1.0 / 3, 2.0 / 3, 2.0 / 3}, th = 0.7, cs = cos(th), sn = sin(th);
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++)
        Q[i][j] = cs * (i == j) + (1 - cs) * ax[i] * ax[j] +
                  sn * ((i == 1 && j == 0) ? ax[2] : (i == 0 && j == 1) ? -ax[2]
                        : (i == 0 && j == 2) ? ax[1] : (i == 2 && j == 0) ? -ax[1]
                        : (i == 2 && j == 1) ? ax[0] : (i == 1 && j == 2) ? -ax[0] : 0);
  }
  for (int64_t i = 0; i < b.n_nodes; i++) {
    double p[3];
    for (int d = 0; d < 3; d++) p[d] = Q[d][0] * b.xyz[3 * i] + Q[d][1] * b.xyz[3 * i + 1] + Q[d][2] * b.xyz[3 * i + 2];
    memcpy(b.xyz + 3 * i, p, sizeof p);
  }
  double cc[3];
  for (int d = 0; d < 3; d++) cc[d] = Q[d][0] * c[0] + Q[d][1] * c[1] + Q[d][2] * c[2];
  for (int64_t i = 0; i < b.n_nodes; i++) {
    double s = 0;
    for (int d = 0; d < 3; d++) s += (b.xyz[3 * i + d] - cc[d]) * (b.xyz[3 * i + d] - cc[d]);
    val[i] = sqrt(s);
  }
  if (mode)
    for (int64_t h = 0; h < b.n_hex; h++) {
      rotate_hex(b.conn + 8 * h, (int)(tu_rand(&rs) % 24));
      if (mode == 2 && tu_rand(&rs) % 3 == 0) { /* mirror: swap bottom and top */
        int64_t *q = b.conn + 8 * h, t[4];
        memcpy(t, q, sizeof t);
        memcpy(q, q + 4, sizeof t);
        memcpy(q + 4, t, sizeof t);
      }
    }
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  ins_iso iso = {0};
  ins_err e = {0};
  ins_view sv = {val, INS_FLOAT64, 8};
  double lev = R;
  assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, &lev, 1, 0, NULL, NULL, NULL, 0), INS_OK);
  sphere_case r;
  r.nt = iso.nt;
  check_closed(&iso, &r.euler);
  r.area = tri_area(&iso, &r.vol, cc);
  /* normals: unit, pointing outward (towards increasing distance) */
  float *nrm = malloc((size_t)(3 * iso.nv + 3) * sizeof *nrm);
  ins_iso_normals(&iso, nrm);
  for (int64_t i = 0; i < iso.nv; i++) {
    double q[3], dot = 0, l = 0;
    for (int d = 0; d < 3; d++) {
      q[d] = (iso.v[i].p[d] - cc[d]) / R;
      dot += q[d] * nrm[3 * i + d];
      l += (double)nrm[3 * i + d] * nrm[3 * i + d];
    }
    assert_true(fabs(l - 1) < 1e-5);
    assert_true(dot > 0.95);
  }
  free(nrm);
  ins_iso_free(&iso);
  free(val);
  tu_box_free(&b);
  return r;
}

static void test_sphere_closed_converges(void **state) {
  (void)state;
  double exact = 4 * M_PI * R * R, err[3];
  int ns[3] = {10, 20, 40};
  for (int i = 0; i < 3; i++) {
    sphere_case s = sphere(ns[i], 0, 0);
    assert_int_equal(s.euler, 2);
    assert_true(s.vol > 0);
    if (!(fabs(s.vol - 4.0 / 3 * M_PI * R * R * R) < 0.1 * s.vol)) fail_msg("n %d vol %g area %g", ns[i], s.vol, s.area);
    err[i] = fabs(s.area - exact) / exact;
  }
  for (int i = 0; i + 1 < 3; i++) {
    double ratio = err[i] / err[i + 1];
    if (!(ratio > 3.0 && ratio < 5.5))
      fail_msg("area error ratio %g (errors %g %g)", ratio, err[i], err[i + 1]);
  }
}

static void test_sphere_permuted_rotated(void **state) {
  (void)state;
  double exact = 4 * M_PI * R * R;
  sphere_case ref = sphere(20, 0, 0);
  for (unsigned seed = 1; seed <= 3; seed++) {
    for (int mode = 1; mode <= 2; mode++) {
      sphere_case s = sphere(20, seed, mode);
      assert_int_equal(s.euler, 2);
      assert_true(s.vol > 0);
      assert_int_equal(s.nt, ref.nt);
      assert_true(fabs(s.area - exact) < 2 * fabs(ref.area - exact) + 1e-3 * exact);
    }
  }
}

/* Every hex of an n^3 box split into 2 wedges or 6 tets written as degenerate
 * hexes: the sphere is still closed. */
static void test_sphere_degenerate(void **state) {
  (void)state;
  for (int kind = 0; kind < 2; kind++) {
    int n = 16;
    tu_box b;
    tu_box_make(&b, n, n, n, 1, 1, 1, 5);
    int per = kind == 0 ? 2 : 6;
    int64_t nh = b.n_hex * per;
    int64_t *conn = malloc((size_t)(8 * nh) * sizeof *conn);
    for (int64_t h = 0; h < b.n_hex; h++) {
      const int64_t *c = b.conn + 8 * h;
      int64_t *o = conn + 8 * per * h;
      if (kind == 0) {
        int64_t w[2][8] = {{c[0], c[1], c[2], c[2], c[4], c[5], c[6], c[6]},
                           {c[0], c[2], c[3], c[3], c[4], c[6], c[7], c[7]}};
        memcpy(o, w, sizeof w);
      } else {
        static const int perm[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                       {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
        for (int p = 0; p < 6; p++) { /* Kuhn: 0 -> +e_a -> +e_b -> 6 */
          int bit[3] = {0, 0, 0}, v[4];
          v[0] = 0;
          for (int s = 0; s < 3; s++) {
            bit[perm[p][s]] = 1;
            int x = bit[0], y = bit[1], z = bit[2];
            v[s + 1] = z * 4 + (y ? (x ? 2 : 3) : (x ? 1 : 0));
          }
          int64_t t[8] = {c[v[0]], c[v[1]], c[v[2]], c[v[2]], c[v[3]], c[v[3]], c[v[3]], c[v[3]]};
          double q[3][3];
          for (int s = 0; s < 3; s++)
            for (int d = 0; d < 3; d++) q[s][d] = b.xyz[3 * c[v[s + 1]] + d] - b.xyz[3 * c[v[0]] + d];
          double det = q[0][0] * (q[1][1] * q[2][2] - q[1][2] * q[2][1]) -
                       q[0][1] * (q[1][0] * q[2][2] - q[1][2] * q[2][0]) +
                       q[0][2] * (q[1][0] * q[2][1] - q[1][1] * q[2][0]);
          if (det < 0) { /* make the base triangle counter-clockwise seen from the apex */
            int64_t s = t[1];
            t[1] = t[2];
            t[2] = t[3] = s;
          }
          memcpy(o + 8 * p, t, sizeof t);
        }
      }
    }
    double *val = malloc((size_t)b.n_nodes * sizeof *val);
    for (int64_t i = 0; i < b.n_nodes; i++) {
      double s = 0;
      for (int d = 0; d < 3; d++) s += (b.xyz[3 * i + d] - C[d]) * (b.xyz[3 * i + d] - C[d]);
      val[i] = sqrt(s);
    }
    tmesh tm;
    tmesh_make(&tm, b.n_nodes, b.xyz, nh, conn);
    ins_iso iso = {0};
    ins_err e = {0};
    ins_view sv = {val, INS_FLOAT64, 8};
    double lev = R;
    assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, &lev, 1, 0, NULL, NULL, NULL, 0), INS_OK);
    int64_t euler;
    check_closed(&iso, &euler);
    assert_int_equal(euler, 2);
    double vol, a = tri_area(&iso, &vol, C), exact = 4 * M_PI * R * R;
    assert_true(vol > 0);
    assert_true(fabs(a - exact) < 0.02 * exact);
    ins_iso_free(&iso);
    free(val);
    free(conn);
    tu_box_free(&b);
  }
}

/* Several levels in one pass: nested spheres, each closed, tagged by level. */
static void test_levels(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 24, 24, 24, 1, 1, 1, 3);
  double *val = malloc((size_t)b.n_nodes * sizeof *val);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    double s = 0;
    for (int d = 0; d < 3; d++) s += (b.xyz[3 * i + d] - C[d]) * (b.xyz[3 * i + d] - C[d]);
    val[i] = sqrt(s);
  }
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  ins_iso iso = {0};
  ins_err e = {0};
  ins_view sv = {val, INS_FLOAT64, 8};
  double lev[9] = {0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.42, 0.44};
  assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, lev, 9, 10, NULL, NULL, NULL, 0), INS_OK);
  int64_t euler;
  check_closed(&iso, &euler);
  assert_int_equal(euler, 18);
  double area[9] = {0};
  for (int64_t t = 0; t < iso.nt; t++) {
    const ins_iso_tri *tr = &iso.t[t];
    assert_true(tr->tag >= 10 && tr->tag < 19);
    for (int k = 0; k < 3; k++) assert_int_equal(iso.v[tr->v[k]].tag, tr->tag);
    const double *p0 = iso.v[tr->v[0]].p, *p1 = iso.v[tr->v[1]].p, *p2 = iso.v[tr->v[2]].p;
    double u[3], w[3];
    for (int d = 0; d < 3; d++) {
      u[d] = p1[d] - p0[d];
      w[d] = p2[d] - p0[d];
    }
    double n0 = u[1] * w[2] - u[2] * w[1], n1 = u[2] * w[0] - u[0] * w[2],
           n2 = u[0] * w[1] - u[1] * w[0];
    area[tr->tag - 10] += 0.5 * sqrt(n0 * n0 + n1 * n1 + n2 * n2);
  }
  for (int j = 0; j < 9; j++) {
    double ex = 4 * M_PI * lev[j] * lev[j];
    double hr = (1.0 / 24) / lev[j]; /* trilinear interpolation error ~ (h/r)^2 */
    if (!(fabs(area[j] - ex) < 0.5 * hr * hr * ex)) fail_msg("level %d area %g exact %g", j, area[j], ex);
  }
  /* inactive hexes are skipped: nothing when all are off */
  uint8_t *act = calloc((size_t)b.n_hex, 1);
  ins_iso_reset(&iso);
  assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, lev, 9, 0, act, NULL, NULL, 0), INS_OK);
  assert_int_equal(iso.nt, 0);
  assert_int_equal(iso.nv, 0);
  free(act);
  ins_iso_free(&iso);
  free(val);
  tu_box_free(&b);
}

/* Plane cuts through a 4x3x5 box over [0,2]x[0,1]x[0,3]: the signed distance
 * is trilinear-exact, so the area is the exact cross-section. */
static void test_cut_exact(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 4, 3, 5, 2, 1, 3, 11);
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  double *val = malloc((size_t)b.n_nodes * sizeof *val);
  struct {
    double p[3], n[3], area;
    int64_t nt; /* expected triangles, or -1 */
  } cs[] = {
      {{0, 0, 1.3}, {0, 0, 1}, 2.0, 4 * 3 * 2},   /* between node layers: 2 triangles per hex */
      {{0, 0, 1.2}, {0, 0, -1}, 2.0, 4 * 3 * 2},  /* through a node layer */
      {{0.7, 0, 0}, {1, 0, 0}, 3.0, 3 * 5 * 2},
      {{1, 0.5, 1.5}, {0, 3, 1}, -1, -1}, /* oblique */
  };
  for (size_t k = 0; k < sizeof cs / sizeof cs[0]; k++) {
    double l = sqrt(cs[k].n[0] * cs[k].n[0] + cs[k].n[1] * cs[k].n[1] + cs[k].n[2] * cs[k].n[2]);
    for (int64_t i = 0; i < b.n_nodes; i++) {
      double s = 0;
      for (int d = 0; d < 3; d++) s += (b.xyz[3 * i + d] - cs[k].p[d]) * cs[k].n[d] / l;
      val[i] = s;
    }
    ins_iso iso = {0};
    ins_err e = {0};
    ins_view sv = {val, INS_FLOAT64, 8};
    double lev = 0;
    assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, &lev, 1, 0, NULL, NULL, NULL, 0), INS_OK);
    double a = tri_area(&iso, NULL, cs[k].p);
    /* plane 3y + z = 3 runs from (y=1, z=0) to (y=0, z=3): length sqrt(10),
     * times the x extent 2. */
    double exact = k == 3 ? 2 * sqrt(10.0) : cs[k].area;
    if (fabs(a - exact) > 1e-12 * exact) fail_msg("cut %zu: area %.15g, exact %.15g", k, a, exact);
    if (cs[k].nt >= 0) assert_int_equal(iso.nt, cs[k].nt);
    /* normals = the plane normal; triangles wound the same way */
    float *nrm = malloc((size_t)(3 * iso.nv + 3) * sizeof *nrm);
    ins_iso_normals(&iso, nrm);
    for (int64_t i = 0; i < iso.nv; i++)
      for (int d = 0; d < 3; d++) assert_true(fabs(nrm[3 * i + d] - cs[k].n[d] / l) < 1e-6);
    for (int64_t t = 0; t < iso.nt; t++) {
      const double *p0 = iso.v[iso.t[t].v[0]].p, *p1 = iso.v[iso.t[t].v[1]].p,
                   *p2 = iso.v[iso.t[t].v[2]].p;
      double u[3], w[3];
      for (int d = 0; d < 3; d++) {
        u[d] = p1[d] - p0[d];
        w[d] = p2[d] - p0[d];
      }
      double dn = (u[1] * w[2] - u[2] * w[1]) * cs[k].n[0] + (u[2] * w[0] - u[0] * w[2]) * cs[k].n[1] +
                  (u[0] * w[1] - u[1] * w[0]) * cs[k].n[2];
      assert_true(dn >= 0);
    }
    free(nrm);
    ins_iso_free(&iso);
  }
  free(val);
  tu_box_free(&b);
}

/* A random field on a permuted box with rotated and mirrored hexes, boundary
 * nodes held above every level: each level set is closed, so every edge must
 * be shared by two triangles in opposite directions.  Values are quarters, so
 * many nodes sit exactly on a level, and alternating faces are common. */
static void test_random_closed(void **state) {
  (void)state;
  for (unsigned seed = 1; seed <= 20; seed++) {
    int n = 7;
    tu_box b;
    tu_box_make(&b, n, n, n, 1, 1, 1, seed);
    uint64_t rs = seed * 31 + 1;
    double *val = malloc((size_t)b.n_nodes * sizeof *val);
    for (int64_t i = 0; i < b.n_nodes; i++) {
      bool edge = false;
      for (int d = 0; d < 3; d++) edge |= b.xyz[3 * i + d] == 0 || b.xyz[3 * i + d] == 1;
      val[i] = edge ? 2.0 : (double)(tu_rand(&rs) % 5) / 4;
    }
    for (int64_t h = 0; h < b.n_hex; h++) {
      rotate_hex(b.conn + 8 * h, (int)(tu_rand(&rs) % 24));
      if (tu_rand(&rs) % 2) {
        int64_t *q = b.conn + 8 * h, t[4];
        memcpy(t, q, sizeof t);
        memcpy(q, q + 4, sizeof t);
        memcpy(q + 4, t, sizeof t);
      }
    }
    tmesh tm;
    tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
    ins_iso iso = {0};
    ins_err e = {0};
    ins_view sv = {val, INS_FLOAT64, 8};
    double lev[3] = {0.3, 0.5, 0.75};
    assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, lev, 3, 0, NULL, NULL, NULL, 0), INS_OK);
    assert_true(iso.nt > 0);
    int64_t euler;
    check_closed(&iso, &euler);
    assert_true(euler % 2 == 0);
    ins_iso_free(&iso);
    free(val);
    tu_box_free(&b);
  }
}

/* A linear field interpolated onto cut vertices is exact; the polydata has
 * the triangles, points and unit normals of the kernel. */
static void test_interp_polydata(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 5, 4, 3, 1, 1, 1, 9);
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  double *val = malloc((size_t)b.n_nodes * sizeof *val), *lin = malloc((size_t)b.n_nodes * 3 * sizeof *lin);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    const double *x = b.xyz + 3 * i;
    val[i] = x[0] + 0.5 * x[1] - 0.25 * x[2];
    lin[3 * i] = x[0] + 2 * x[1] + 3 * x[2];
    lin[3 * i + 1] = -x[2];
    lin[3 * i + 2] = 7;
  }
  ins_field f = {0};
  f.ncomp = 3;
  for (int c = 0; c < 3; c++) f.comp[c] = (ins_view){lin + c, INS_FLOAT64, 24};
  ins_iso iso = {0};
  ins_err e = {0};
  ins_view sv = {val, INS_FLOAT64, 8};
  double lev = 0.6;
  assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, &lev, 1, 0, NULL, NULL, NULL, 0), INS_OK);
  float *out = malloc((size_t)(3 * iso.nv) * sizeof *out);
  ins_iso_interp(&iso, &f, out);
  for (int64_t i = 0; i < iso.nv; i++) {
    const double *p = iso.v[i].p;
    assert_true(fabs(out[3 * i] - (p[0] + 2 * p[1] + 3 * p[2])) < 1e-5);
    assert_true(fabs(out[3 * i + 1] + p[2]) < 1e-6);
    assert_true(out[3 * i + 2] == 7.0f);
    assert_true(fabs(p[0] + 0.5 * p[1] - 0.25 * p[2] - lev) < 1e-12);
  }
  ins_polydata pd = {0};
  assert_int_equal(ins_iso_to_polydata(&e, &iso, &pd), INS_OK);
  assert_int_equal(pd.npts, iso.nv);
  assert_int_equal(pd.npolys, iso.nt);
  ins_array *na = ins_pd_find_point_array(&pd, "Normals");
  assert_non_null(na);
  assert_int_equal(na->n, iso.nv);
  const float *nn = na->data;
  double l = sqrt(1 + 0.25 + 0.0625);
  for (int64_t i = 0; i < pd.npts; i++) {
    assert_true(fabs(nn[3 * i] - 1 / l) < 1e-6);
    assert_true(fabs(nn[3 * i + 1] - 0.5 / l) < 1e-6);
    assert_true(fabs(nn[3 * i + 2] + 0.25 / l) < 1e-6);
  }
  free(out);
  ins_pd_free(&pd);
  ins_iso_free(&iso);
  free(val);
  free(lin);
  tu_box_free(&b);
}

/*  A 4x4 grid of unit-square quads in z = 0 over [0,1]^2, a polyline along
 *  y = 0.5 and a vertex on every point, clipped by x >= 0.3:
 *
 *    +----+--:-+----+----+     kept: columns from x = 0.3 on (the column
 *    |    |  : |    |    |     [0.25, 0.5] cut to [0.3, 0.5]), area 0.7,
 *    +----+--:-+----+----+     15 grid points + 5 cut points, 12 polygons,
 *    ...     x = 0.3           one line of 4 points, 15 vertices.
 */
static void test_clip_plane(void **state) {
  (void)state;
  ins_polydata in = {0}, out = {0};
  ins_err e = {0};
  for (int j = 0; j <= 4; j++)
    for (int i = 0; i <= 4; i++) {
      double p[3] = {i / 4.0, j / 4.0, 0};
      assert_int_equal(ins_pd_add_point(&e, &in, p, NULL), INS_OK);
    }
  for (int64_t i = 0; i < 25; i++) assert_int_equal(ins_pd_add_vert(&e, &in, i), INS_OK);
  int64_t line[5] = {10, 11, 12, 13, 14};
  assert_int_equal(ins_pd_add_line(&e, &in, line, 5), INS_OK);
  for (int j = 0; j < 4; j++)
    for (int i = 0; i < 4; i++) {
      int64_t q[4] = {j * 5 + i, j * 5 + i + 1, (j + 1) * 5 + i + 1, (j + 1) * 5 + i};
      assert_int_equal(ins_pd_add_poly(&e, &in, q, 4), INS_OK);
    }
  float *f, *nrm;
  int32_t *id;
  assert_int_equal(ins_pd_point_array(&e, &in, "f", 1, INS_FLOAT32, 25, (void **)&f), INS_OK);
  for (int i = 0; i < 25; i++) f[i] = (float)in.pts[3 * i];
  assert_int_equal(ins_pd_point_array(&e, &in, "Normals", 3, INS_FLOAT32, 25, (void **)&nrm), INS_OK);
  for (int i = 0; i < 25; i++) {
    nrm[3 * i] = (float)(i % 5 - 2);
    nrm[3 * i + 1] = 0;
    nrm[3 * i + 2] = 1;
  }
  int64_t nc = ins_pd_ncells(&in);
  assert_int_equal(ins_pd_cell_array(&e, &in, "id", 1, INS_INT32, nc, (void **)&id), INS_OK);
  for (int64_t c = 0; c < nc; c++) id[c] = (int32_t)c;
  double p[3] = {0.3, 7, -2}, n[3] = {2, 0, 0};
  assert_int_equal(ins_pd_clip_plane(&e, &in, p, n, &out), INS_OK);
  assert_int_equal(out.npts, 20);
  assert_int_equal(out.nverts, 15);
  assert_int_equal(out.nlines, 1);
  assert_int_equal(out.line_off[1], 4);
  assert_int_equal(out.npolys, 12);
  assert_true(fabs(ins_pd_area(&out) - 0.7) < 1e-12);
  ins_array *fa = ins_pd_find_point_array(&out, "f"), *na = ins_pd_find_point_array(&out, "Normals"),
            *ia = ins_pd_find_cell_array(&out, "id");
  assert_non_null(fa);
  assert_non_null(na);
  assert_non_null(ia);
  assert_int_equal(fa->n, 20);
  assert_int_equal(ia->n, 15 + 1 + 12);
  for (int64_t i = 0; i < out.npts; i++) {
    assert_true(out.pts[3 * i] >= 0.3 - 1e-15);
    assert_true(fabs(((float *)fa->data)[i] - out.pts[3 * i]) < 1e-6);
    const float *q = (const float *)na->data + 3 * i;
    assert_true(fabs(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] - 1) < 1e-5 ||
                fabs(out.pts[3 * i] - 0.3) > 1e-12);
  }
  const int32_t *oid = ia->data;
  for (int64_t c = 0; c < 15; c++) assert_true(oid[c] < 25);
  assert_int_equal(oid[15], 25);
  for (int64_t c = 16; c < 28; c++) assert_true(oid[c] >= 26 && (oid[c] - 26) % 4 != 0);
  ins_pd_free(&in);
  ins_pd_free(&out);
}

/* The cut does not depend on the thread count: same vertices (positions to
 * the bit), same triangles, normals to rounding. */
static void test_threads(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 30, 30, 30, 1, 1, 1, 4);
  double *val = malloc((size_t)b.n_nodes * sizeof *val);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    double s = 0;
    for (int d = 0; d < 3; d++) s += (b.xyz[3 * i + d] - C[d]) * (b.xyz[3 * i + d] - C[d]);
    val[i] = sqrt(s) + 0.05 * sin(40 * b.xyz[3 * i]);
  }
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  ins_view sv = {val, INS_FLOAT64, 8};
  double lev[2] = {0.3, 0.2};
  ins_iso one = {0}, many = {0};
  ins_err e = {0};
  assert_int_equal(ins_iso_levels(&e, &one, &tm.m, &sv, lev, 2, 0, NULL, NULL, NULL, 1), INS_OK);
  for (int nth = 2; nth <= 5; nth += 3) {
    ins_iso_reset(&many);
    assert_int_equal(ins_iso_levels(&e, &many, &tm.m, &sv, lev, 2, 0, NULL, NULL, NULL, nth), INS_OK);
    assert_int_equal(one.nv, many.nv);
    assert_int_equal(one.nt, many.nt);
    assert_int_equal(one.ncen, many.ncen);
    for (int64_t i = 0; i < one.nv; i++) {
      assert_true(memcmp(one.v[i].p, many.v[i].p, sizeof one.v[i].p) == 0);
      assert_int_equal(one.v[i].a, many.v[i].a);
      for (int d = 0; d < 3; d++)
        assert_true(fabs(one.v[i].g[d] - many.v[i].g[d]) <= 1e-12 * (1 + fabs(one.v[i].g[d])));
    }
    for (int64_t t = 0; t < one.nt; t++)
      assert_true(memcmp(one.t[t].v, many.t[t].v, sizeof one.t[t].v) == 0);
  }
  int64_t euler;
  check_closed(&many, &euler);
  ins_iso_free(&one);
  ins_iso_free(&many);
  free(val);
  tu_box_free(&b);
}

/* Every allocation of the kernels failing in turn: NOMEM comes back (never a
 * crash), nothing leaks, and with no failure the result is the full one. */
static void test_alloc_failures(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 20, 20, 20, 1, 1, 1, 8);
  double *val = malloc((size_t)b.n_nodes * sizeof *val);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    double s = 0;
    for (int d = 0; d < 3; d++) s += (b.xyz[3 * i + d] - C[d]) * (b.xyz[3 * i + d] - C[d]);
    val[i] = sqrt(s);
  }
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  ins_view sv = {val, INS_FLOAT64, 8};
  double lev[2] = {0.3, 0.2};
  for (int nth = 1; nth <= 2; nth++) {
    int64_t before = ins__alloc_live_bytes();
    bool done = false;
    for (long n = 1; !done && n < 10000; n++) {
      ins_iso iso = {0};
      ins_polydata pd = {0}, clipped = {0};
      ins_err e = {0};
      ins__alloc_fail_at(n);
      ins_status st = ins_iso_levels(&e, &iso, &tm.m, &sv, lev, 2, 0, NULL, NULL, NULL, nth);
      if (st == INS_OK) st = ins_iso_to_polydata(&e, &iso, &pd);
      double p[3] = {0.5, 0.5, 0.5}, nn[3] = {1, 1, 0};
      if (st == INS_OK) st = ins_pd_clip_plane(&e, &pd, p, nn, &clipped);
      ins__alloc_fail_at(0);
      if (st == INS_OK) {
        done = true;
        assert_true(clipped.npolys > 0 && clipped.npolys < pd.npolys);
      } else {
        assert_int_equal(st, INS_ERR_NOMEM);
        assert_true(e.msg[0] != 0);
      }
      ins_iso_free(&iso);
      ins_pd_free(&pd);
      ins_pd_free(&clipped);
      assert_int_equal(ins__alloc_live_bytes(), before);
    }
    assert_true(done);
  }
  free(val);
  tu_box_free(&b);
}

/* The scan keeps exactly the hexes whose corners lie on both sides of a level
 * (bit-packed signs for one level, bytes for several or with a NaN), and
 * drops the hexes of a NaN node. */
static void test_scan_hits(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 20, 20, 20, 1, 1, 1, 6);
  double *val = malloc((size_t)b.n_nodes * sizeof *val);
  for (int64_t i = 0; i < b.n_nodes; i++) val[i] = sin(7 * b.xyz[3 * i]) + b.xyz[3 * i + 1];
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  ins_view sv = {val, INS_FLOAT64, 8};
  double lev[2] = {0.4, 0.9};
  for (int pass = 0; pass < 3; pass++) {
    if (pass == 2) val[b.conn[8 * 77 + 3]] = NAN;
    int nl = pass == 0 ? 1 : 2;
    int64_t want = 0;
    for (int64_t h = 0; h < b.n_hex; h++) {
      bool nan = false, cross = false;
      for (int l = 0; l < nl; l++) {
        int lo = 0, hi = 0;
        for (int j = 0; j < 8; j++) {
          double v = val[b.conn[8 * h + j]];
          nan |= isnan(v);
          lo += v < lev[l];
          hi += v >= lev[l];
        }
        cross |= lo && hi;
      }
      want += cross && !nan;
    }
    for (int nth = 1; nth <= 3; nth += 2) {
      ins_iso iso = {0};
      ins_err e = {0};
      assert_int_equal(ins_iso_levels(&e, &iso, &tm.m, &sv, lev, nl, 0, NULL, NULL, NULL, nth),
                       INS_OK);
      int64_t got = 0;
      for (int c = 0; c < INS_ISO_MAX_THREADS; c++) got += iso.nhit[c];
      assert_int_equal(got, want);
      ins_iso_free(&iso);
    }
  }
  free(val);
  tu_box_free(&b);
}


/* ---------------------------------------------------------------- hex index */

/* Triangles as rows of 10 doubles (the three vertex positions, the lowest
 * first with the winding kept, and the tag), sorted: two cuts are the same
 * surface when their rows are equal. */
static int cmp_row(const void *a, const void *b) {
  const double *x = a, *y = b;
  for (int k = 0; k < 10; k++)
    if (x[k] != y[k]) return x[k] < y[k] ? -1 : 1;
  return 0;
}
static int cmp_p(const double *a, const double *b) {
  for (int k = 0; k < 3; k++)
    if (a[k] != b[k]) return a[k] < b[k] ? -1 : 1;
  return 0;
}
static double *canon(const ins_iso *iso) {
  double *r = malloc((size_t)(iso->nt > 0 ? iso->nt : 1) * 10 * sizeof *r);
  for (int64_t t = 0; t < iso->nt; t++) {
    const double *p[3];
    for (int k = 0; k < 3; k++) p[k] = iso->v[iso->t[t].v[k]].p;
    int s = 0;
    for (int k = 1; k < 3; k++)
      if (cmp_p(p[k], p[s]) < 0) s = k;
    for (int k = 0; k < 3; k++) memcpy(r + 10 * t + 3 * k, p[(s + k) % 3], 3 * sizeof(double));
    r[10 * t + 9] = iso->t[t].tag;
  }
  qsort(r, (size_t)iso->nt, 10 * sizeof *r, cmp_row);
  return r;
}

/* The same surface with and without the hex index: the same triangles (vertex
 * positions to the bit), tags, blocks and elements per triangle, gradients
 * to rounding; and with the index the same output at any thread count. */
static void same_with_index(const ins_mesh *m, const ins_view *sv, const double *lev, int nl,
                            const uint8_t *act, const double *plane) {
  ins_err e = {0};
  ins_hexidx ix = {0};
  assert_int_equal(ins_hexidx_build(&e, m, &ix), INS_OK);
  ins_iso ref = {0};
  ref.plane = plane;
  ref.grad = plane ? plane + 3 : NULL;
  assert_int_equal(ins_iso_levels(&e, &ref, m, sv, lev, nl, 0, act, NULL, NULL, 1), INS_OK);
  assert_true(ref.nt > 0);
  double *want = canon(&ref);
  ins_iso first = {0};
  for (int nth = 1; nth <= 3; nth += 2) {
    ins_iso got = {0};
    got.idx = &ix;
    got.plane = plane;
    got.grad = plane ? plane + 3 : NULL;
    for (int rep = 0; rep < 2; rep++) { /* the second run reuses the buffers */
      ins_iso_reset(&got);
      assert_int_equal(ins_iso_levels(&e, &got, m, sv, lev, nl, 0, act, NULL, NULL, nth), INS_OK);
      assert_int_equal(got.nt, ref.nt);
      assert_int_equal(got.nv, ref.nv);
      double *have = canon(&got);
      assert_true(memcmp(have, want, (size_t)ref.nt * 10 * sizeof *want) == 0);
      free(have);
    }
    /* per vertex (found by its edge): position bits, gradient to rounding */
    for (int64_t i = 0; i < got.nv; i++) {
      if (got.v[i].a < 0) continue;
      int64_t j = 0;
      while (j < ref.nv && !(ref.v[j].a == got.v[i].a && ref.v[j].b == got.v[i].b &&
                             ref.v[j].tag == got.v[i].tag))
        j++;
      assert_true(j < ref.nv);
      assert_true(memcmp(got.v[i].p, ref.v[j].p, sizeof got.v[i].p) == 0);
      for (int d = 0; d < 3; d++)
        assert_true(fabs(got.v[i].g[d] - ref.v[j].g[d]) <= 1e-12 * (1 + fabs(ref.v[j].g[d])));
      if (i > 200) break; /* a sample: the search is quadratic */
    }
    /* block and element of each triangle: the multiset of (block, elem, tag) */
    int64_t *bw = malloc((size_t)ref.nt * 3 * sizeof *bw), *bg = malloc((size_t)ref.nt * 3 * sizeof *bg);
    for (int64_t t = 0; t < ref.nt; t++) {
      bw[3 * t] = ref.t[t].block, bw[3 * t + 1] = ref.t[t].elem, bw[3 * t + 2] = ref.t[t].tag;
      bg[3 * t] = got.t[t].block, bg[3 * t + 1] = got.t[t].elem, bg[3 * t + 2] = got.t[t].tag;
    }
    qsort(bw, (size_t)ref.nt, 3 * sizeof *bw, cmp_edge);
    qsort(bg, (size_t)ref.nt, 3 * sizeof *bg, cmp_edge);
    assert_true(memcmp(bw, bg, (size_t)ref.nt * 3 * sizeof *bw) == 0);
    free(bw);
    free(bg);
    if (nth == 1) {
      first = got;
    } else { /* thread count: identical output, gradients included */
      assert_int_equal(first.nv, got.nv);
      for (int64_t i = 0; i < got.nv; i++)
        assert_true(memcmp(&first.v[i], &got.v[i], offsetof(ins_iso_vert, tag)) == 0);
      for (int64_t t = 0; t < got.nt; t++)
        assert_true(memcmp(first.t[t].v, got.t[t].v, sizeof got.t[t].v) == 0);
      ins_iso_free(&got);
    }
  }
  ins_iso_free(&first);
  free(want);
  ins_iso_free(&ref);
  ins_hexidx_free(&ix);
}

/* The index itself: every hex in exactly one slot, its 8 nodes recovered in
 * order through its cluster's list, clusters within their bounds, chunks
 * covering the clusters in order, seam bits exactly the nodes of hexes of
 * two or more chunks. */
static void check_index(const ins_mesh *m, const ins_hexidx *ix) {
  assert_int_equal(ix->n_hex, m->n_hex);
  assert_int_equal(ix->clu_slot[ix->nclu], m->n_hex);
  char *seen = calloc((size_t)m->n_hex + 1, 1);
  int *chunk_of = malloc((size_t)m->n_nodes * sizeof *chunk_of);
  for (int64_t i = 0; i < m->n_nodes; i++) chunk_of[i] = -1;
  bool *multi = calloc((size_t)m->n_nodes + 1, 1);
  assert_int_equal(ix->chunk[0], 0);
  assert_int_equal(ix->chunk[ix->nchunk], ix->nclu);
  for (int c = 0; c < ix->nchunk; c++) {
    assert_true(ix->chunk[c] < ix->chunk[c + 1]);
    for (int64_t q = ix->chunk[c]; q < ix->chunk[c + 1]; q++) {
      int64_t nh = ix->clu_slot[q + 1] - ix->clu_slot[q], nn = ix->clu_node[q + 1] - ix->clu_node[q];
      if (!(nh >= 1 && nh <= 64 && nn >= 1 && nn <= 256)) fail_msg("cluster %lld: %lld hexes %lld nodes", (long long)q, (long long)nh, (long long)nn);
      const ins_block *b = &m->blocks[ix->clu_block[q]];
      assert_int_equal(b->type, INS_HEX8);
      for (int64_t sl = ix->clu_slot[q]; sl < ix->clu_slot[q + 1]; sl++) {
        int64_t k = ix->elem[sl];
        assert_true(k >= 0 && k < b->n);
        assert_false(seen[b->first + k]);
        seen[b->first + k] = 1;
        for (int j = 0; j < 8; j++) {
          assert_true(ix->lnd[8 * sl + j] < nn);
          int64_t v = ix->node[ix->clu_node[q] + ix->lnd[8 * sl + j]];
          assert_int_equal(v, ins_block_node(b, k, j));
          if (chunk_of[v] >= 0 && chunk_of[v] != c) multi[v] = true;
          chunk_of[v] = c;
        }
      }
    }
  }
  for (int64_t h = 0; h < m->n_hex; h++) assert_true(seen[h]);
  for (int64_t v = 0; v < m->n_nodes; v++)
    assert_int_equal((int)((ix->seam[v >> 6] >> (v & 63)) & 1), (int)multi[v]);
  free(seen);
  free(chunk_of);
  free(multi);
}

static void test_index(void **state) {
  (void)state;
  /* a sphere on a permuted, rotated, partly mirrored box (the sphere() case) */
  tu_box b;
  int n = 34; /* enough hexes for several chunks */
  tu_box_make(&b, n, n, n, 1, 1, 1, 11);
  uint64_t rs = 99;
  for (int64_t h = 0; h < b.n_hex; h++) {
    rotate_hex(b.conn + 8 * h, (int)(tu_rand(&rs) % 24));
    if (tu_rand(&rs) % 3 == 0) {
      int64_t *q = b.conn + 8 * h, t[4];
      memcpy(t, q, sizeof t);
      memcpy(q, q + 4, sizeof t);
      memcpy(q + 4, t, sizeof t);
    }
  }
  double *val = malloc((size_t)b.n_nodes * sizeof *val);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    double s = 0;
    for (int d = 0; d < 3; d++) s += (b.xyz[3 * i + d] - C[d]) * (b.xyz[3 * i + d] - C[d]);
    val[i] = sqrt(s) + 0.03 * sin(30 * b.xyz[3 * i + 1]);
  }
  ins_view sv = {val, INS_FLOAT64, 8};
  tmesh tm;
  tmesh_make(&tm, b.n_nodes, b.xyz, b.n_hex, b.conn);
  ins_err e = {0};
  ins_hexidx ix = {0};
  assert_int_equal(ins_hexidx_build(&e, &tm.m, &ix), INS_OK);
  assert_true(ix.nchunk > 1);
  check_index(&tm.m, &ix);
  ins_hexidx_free(&ix);
  double lev[9] = {0.3, 0.1, 0.15, 0.2, 0.25, 0.35, 0.4, 0.42, 0.44};
  same_with_index(&tm.m, &sv, lev, 1, NULL, NULL);
  same_with_index(&tm.m, &sv, lev, 9, NULL, NULL); /* two passes: 7 + 2 levels */
  /* a cut plane from the coordinates (the cutplane extract's way) */
  double pl[6] = {0.41, 0.52, 0.47, 0.3 / sqrt(0.98), 0.5 / sqrt(0.98), 0.8 / sqrt(0.98)};
  double zero = 0;
  same_with_index(&tm.m, &sv, &zero, 1, NULL, pl);
  /* half the hexes inactive */
  uint8_t *act = malloc((size_t)b.n_hex);
  for (int64_t h = 0; h < b.n_hex; h++) act[h] = tu_rand(&rs) % 2;
  same_with_index(&tm.m, &sv, lev, 1, act, NULL);
  same_with_index(&tm.m, &sv, lev, 2, act, NULL);
  /* a node that is not finite drops its hexes, in either path */
  val[b.conn[8 * 1234 + 5]] = NAN;
  same_with_index(&tm.m, &sv, lev, 1, NULL, NULL);
  same_with_index(&tm.m, &sv, lev, 3, NULL, NULL);
  val[b.conn[8 * 1234 + 5]] = 0.5;
  /* degenerate hexes (repeated nodes) in two blocks with a shell block between */
  for (int64_t h = 0; h < b.n_hex; h += 7) {
    b.conn[8 * h + 3] = b.conn[8 * h + 2];
    b.conn[8 * h + 7] = b.conn[8 * h + 6];
  }
  ins_block blk[3];
  memset(blk, 0, sizeof blk);
  int64_t n1 = b.n_hex / 3;
  blk[0] = tm.b;
  blk[0].n = n1;
  blk[1].type = INS_QUAD4;
  blk[1].npe = 4;
  blk[1].n = 2;
  blk[1].conn = (ins_view){b.conn, INS_INT64, 8};
  blk[2] = tm.b;
  blk[2].n = b.n_hex - n1;
  blk[2].conn.data = b.conn + 8 * n1;
  blk[2].first = n1;
  tm.m.blocks = blk;
  tm.m.n_blocks = 3;
  assert_int_equal(ins_hexidx_build(&e, &tm.m, &ix), INS_OK);
  check_index(&tm.m, &ix);
  ins_hexidx_free(&ix);
  same_with_index(&tm.m, &sv, lev, 1, act, NULL);
  same_with_index(&tm.m, &sv, lev, 4, NULL, NULL);
  /* an index of another mesh is not used (hex counts differ) */
  ins_hexidx other = {0};
  blk[2].n -= 5;
  tm.m.n_hex -= 5;
  assert_int_equal(ins_hexidx_build(&e, &tm.m, &other), INS_OK);
  blk[2].n += 5;
  tm.m.n_hex += 5;
  ins_iso a = {0}, c = {0};
  c.idx = &other;
  assert_int_equal(ins_iso_levels(&e, &a, &tm.m, &sv, lev, 1, 0, NULL, NULL, NULL, 1), INS_OK);
  assert_int_equal(ins_iso_levels(&e, &c, &tm.m, &sv, lev, 1, 0, NULL, NULL, NULL, 1), INS_OK);
  assert_int_equal(a.nt, c.nt);
  ins_iso_free(&a);
  ins_iso_free(&c);
  ins_hexidx_free(&other);
  /* allocation failures in the build and in an indexed cut: NOMEM, no leak */
  for (long k = 1;; k++) {
    int64_t before = ins__alloc_live_bytes();
    ins_hexidx fx = {0};
    ins_iso fi = {0};
    ins__alloc_fail_at(k);
    ins_status st = ins_hexidx_build(&e, &tm.m, &fx);
    if (st == INS_OK) {
      fi.idx = &fx;
      st = ins_iso_levels(&e, &fi, &tm.m, &sv, lev, 2, 0, NULL, NULL, NULL, 2);
    }
    ins__alloc_fail_at(0);
    bool ok = st == INS_OK;
    if (!ok) assert_int_equal(st, INS_ERR_NOMEM);
    if (ok) assert_true(fi.nt > 0);
    ins_iso_free(&fi);
    ins_hexidx_free(&fx);
    assert_int_equal(ins__alloc_live_bytes(), before);
    if (ok) break;
    assert_true(k < 10000);
  }
  free(act);
  free(val);
  tu_box_free(&b);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_rotations_proper),
      cmocka_unit_test(test_sphere_closed_converges),
      cmocka_unit_test(test_sphere_permuted_rotated),
      cmocka_unit_test(test_sphere_degenerate),
      cmocka_unit_test(test_levels),
      cmocka_unit_test(test_random_closed),
      cmocka_unit_test(test_threads),
      cmocka_unit_test(test_cut_exact),
      cmocka_unit_test(test_interp_polydata),
      cmocka_unit_test(test_clip_plane),
      cmocka_unit_test(test_alloc_failures),
      cmocka_unit_test(test_scan_hits),
      cmocka_unit_test(test_index),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  if (ins__alloc_live_bytes() != 0) { /* everything the kernels allocated is freed */
    fprintf(stderr, "%lld bytes still allocated\n", (long long)ins__alloc_live_bytes());
    rc = 1;
  }
  return rc;
}
