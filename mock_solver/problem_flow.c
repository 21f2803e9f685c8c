/*
 * problem_flow.c -- 3-D flow past a circular cylinder (U = 1, D = 1), with an
 * analytic transient wake.
 *
 * Mesh: a hex O-grid between the cylinder r = D/2 and the box
 * [XMIN,XMAX] x [-H,H]; outer nodes are spread evenly along the box
 * perimeter, radial lines are straight rays from the cylinder axis, and the
 * radial spacing is graded geometrically towards the cylinder.  Extruded over
 * [0, LZ] in z.
 *
 * Velocity: potential flow around the cylinder plus a Karman street of
 * Lamb-Oseen vortices of alternating sign released every 1/(2f) at
 * (X0, +-B) (the upper row turns clockwise), convected at UC, their strength
 * faded in after release and out after AGE_MAX, each with its circle-theorem
 * image inside the cylinder.  f = ST * U / D with ST = 0.21.  Vortex k (released
 * at k/(2f)) depends only on t - k/(2f) and on the parity of k, so the field
 * is exactly periodic with period 1/f: at any fixed point of the wake the
 * velocity oscillates at f (on the centre line y = 0 the cross-stream
 * component v does; u there oscillates at 2f).
 * Pressure: Bernoulli for the potential part plus a low-pressure Gaussian in
 * each vortex core.  vorticity: the z vorticity of the cores.
 *
 * flow2d: the same O-grid and field as one layer of quad4 elements in the
 * plane z = 0 (a planar mesh: the library's 2-D point location, the stream
 * function of the flow).
 *
 * Layout exercised: float64 interleaved coordinates, 0-based int32
 * connectivity, int64 node ids, float32 pressure.
 */
#include "mock.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>

#define U 1.0
#define D 1.0
#define ST 0.21
#define XMIN (-5.0)
#define XMAX 15.0
#define H 5.0
#define LZ 2.0
#define X0 1.0
#define B 0.5
#define UC 0.85
#define GAMMA 2.0
#define RC0 0.3
#define NU 0.005
#define AGE_MAX 36.0
#define GRADING 1.06

typedef struct flow {
  bool planar;       /* flow2d: quads in z = 0 (nz = 0) */
  int nt, nr, nz;
  int64_t g_nodes, g_elems;
  mg_local L;
  double *xyz;
  int32_t *conn;
  int32_t *egid;
  double *vel;
  float *pressure;
  double *vort;
  /* The field does not depend on z: it is evaluated once per column of nodes. */
  int64_t n_cols;
  int64_t *col;      /* per local node: its column */
  int64_t *col_node; /* per column: one local node in it */
  double *col_val;   /* per column: u, v, p, vorticity */
} flow;

static double smoothstep(double u) { return u <= 0.0 ? 0.0 : u >= 1.0 ? 1.0 : u * u * (3.0 - 2.0 * u); }

/* Point on the box perimeter at arc length s from (XMAX, 0), counter-clockwise. */
static void perimeter(double s, double *x, double *y) {
  const double w = XMAX - XMIN, side[5] = {H, w, 2 * H, w, H};
  double p[6][2] = {{XMAX, 0}, {XMAX, H}, {XMIN, H}, {XMIN, -H}, {XMAX, -H}, {XMAX, 0}};
  for (int k = 0; k < 5; k++) {
    if (s <= side[k] || k == 4) {
      double f = s / side[k];
      *x = p[k][0] + f * (p[k + 1][0] - p[k][0]);
      *y = p[k][1] + f * (p[k + 1][1] - p[k][1]);
      return;
    }
    s -= side[k];
  }
}

/* planar: the flow2d variant, one layer of quad4 elements in z = 0. */
static int setup_any(const mock_args *a, MPI_Comm comm, void **state, mock_state *v, bool planar) {
  int rank, size;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  flow *p = mg_alloc(sizeof *p);
  p->planar = planar;
  double n = (double)a->elements;
  p->nz = planar ? 0 : (int)lround(0.25 * cbrt(n));
  if (p->nz < 1 && !planar) p->nz = 1;
  p->nr = (int)lround(sqrt(n / (planar ? 1 : p->nz) / 3.0));
  if (p->nr < 2) p->nr = 2;
  p->nt = 4 * (int)lround(3.0 * p->nr / 4.0);
  if (p->nt < 8) p->nt = 8;
  int nt = p->nt, nr = p->nr, nz = p->nz;

  mg_mesh g = {0};
  g.n_nodes = (int64_t)nt * (nr + 1) * (nz + 1);
  g.xyz = mg_alloc((size_t)(3 * g.n_nodes) * sizeof(double));
  const double perim = 2.0 * (XMAX - XMIN) + 4.0 * H;
#define FN(i, j, k) ((((int64_t)(k) * (nr + 1) + (j)) * nt) + ((i) % nt))
  for (int i = 0; i < nt; i++) {
    double xo, yo;
    perimeter(perim * i / nt, &xo, &yo);
    double th = atan2(yo, xo), xi = 0.5 * D * cos(th), yi = 0.5 * D * sin(th);
    for (int j = 0; j <= nr; j++) {
      double s = (pow(GRADING, j) - 1.0) / (pow(GRADING, nr) - 1.0);
      if (j == nr) s = 1.0;
      for (int k = 0; k <= nz; k++) {
        double *x = g.xyz + 3 * FN(i, j, k);
        x[0] = xi + s * (xo - xi);
        x[1] = yi + s * (yo - yi);
        x[2] = planar ? 0.0 : LZ * k / nz;
      }
    }
  }
  int hb = mg_add_block(&g, 1, 1, planar ? INS_QUAD4 : INS_HEX8,
                        (int64_t)nt * nr * (planar ? 1 : nz));
  int64_t e = 0;
  if (planar) /* counter-clockwise seen from +z */
    for (int j = 0; j < nr; j++)
      for (int i = 0; i < nt; i++, e++) {
        int64_t *c = g.blocks[hb].conn + 4 * e;
        int64_t q[4] = {FN(i, j, 0), FN(i + 1, j, 0), FN(i + 1, j + 1, 0), FN(i, j + 1, 0)};
        for (int t = 0; t < 4; t++) c[t] = q[t];
      }
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < nr; j++)
      for (int i = 0; i < nt; i++, e++) {
        int64_t *c = g.blocks[hb].conn + 8 * e;
        int64_t q[8] = {FN(i, j, k),     FN(i, j + 1, k),     FN(i + 1, j + 1, k),
                        FN(i + 1, j, k), FN(i, j, k + 1),     FN(i, j + 1, k + 1),
                        FN(i + 1, j + 1, k + 1), FN(i + 1, j, k + 1)};
        for (int t = 0; t < 8; t++) c[t] = q[t];
      }
#undef FN
  mg_number_elements(&g);
  if (mg_count_inverted(&g)) {
    fprintf(stderr, "mock_solver: flow mesh has inverted hexes\n");
    mg_mesh_free(&g);
    free(p);
    return 1;
  }
  p->g_nodes = g.n_nodes;
  p->g_elems = g.blocks[hb].n;
  if (p->g_elems > INT32_MAX) {
    fprintf(stderr, "mock_solver: flow mesh too large for 32-bit connectivity\n");
    mg_mesh_free(&g);
    free(p);
    return 1;
  }
  mg_partition(&g, size, rank, a->slab, &p->L);
  mg_mesh_free(&g);

  mg_local *L = &p->L;
  int64_t nn = L->n_nodes, ne = L->blocks[0].n;
  const int npe = planar ? 4 : 8;
  p->xyz = L->X;
  p->conn = mg_alloc((size_t)(npe * ne) * sizeof(int32_t));
  p->egid = mg_alloc((size_t)ne * sizeof(int32_t));
  for (int64_t k = 0; k < npe * ne; k++) p->conn[k] = (int32_t)L->blocks[0].conn[k];
  for (int64_t k = 0; k < ne; k++) p->egid[k] = (int32_t)L->blocks[0].egid[k];
  p->vel = mg_alloc((size_t)(3 * nn) * sizeof(double));
  p->pressure = mg_alloc((size_t)nn * sizeof(float));
  p->vort = mg_alloc((size_t)nn * sizeof(double));
  int64_t per_layer = (int64_t)nt * (nr + 1);
  int64_t *seen = mg_alloc((size_t)per_layer * sizeof(int64_t));
  for (int64_t i = 0; i < per_layer; i++) seen[i] = -1;
  p->col = mg_alloc((size_t)nn * sizeof(int64_t));
  p->col_node = mg_alloc((size_t)nn * sizeof(int64_t));
  for (int64_t i = 0; i < nn; i++) {
    int64_t xy = L->gnode[i] % per_layer;
    if (seen[xy] < 0) {
      seen[xy] = p->n_cols;
      p->col_node[p->n_cols++] = i;
    }
    p->col[i] = seen[xy];
  }
  free(seen);
  p->col_val = mg_alloc((size_t)(4 * p->n_cols) * sizeof(double));

  v->n_nodes = nn;
  v->coord_type = INS_FLOAT64;
  v->xyz = p->xyz;
  v->coords_static = 1;
  v->node_gid_type = INS_INT64;
  v->node_gid = L->gnode;
  v->n_blocks = 1;
  v->blocks[0] = (mock_block_desc){.id = 1, .type = planar ? INS_QUAD4 : INS_HEX8, .n = ne, .conn_type = INS_INT32,
                                   .conn = p->conn, .base = 0, .material = 1,
                                   .gid_type = INS_INT32, .gid = p->egid};
  v->n_fields = 3;
  v->fields[0] = (mock_field_desc){.name = "velocity", .assoc = INS_NODAL, .kind = INS_VECTOR,
                                   .type = INS_FLOAT64, .data = p->vel};
  v->fields[1] = (mock_field_desc){.name = "pressure", .assoc = INS_NODAL, .kind = INS_SCALAR,
                                   .type = INS_FLOAT32, .data = p->pressure};
  v->fields[2] = (mock_field_desc){.name = "vorticity", .assoc = INS_NODAL, .kind = INS_SCALAR,
                                   .type = INS_FLOAT64, .data = p->vort};
  *state = p;
  return 0;
}

static int setup(const mock_args *a, MPI_Comm comm, void **state, mock_state *v) {
  return setup_any(a, comm, state, v, false);
}

static int setup2d(const mock_args *a, MPI_Comm comm, void **state, mock_state *v) {
  return setup_any(a, comm, state, v, true);
}

typedef struct vortex {
  double x, y, gamma, rc;
} vortex;

/* Lamb-Oseen vortex: adds its velocity and vorticity at (x, y). */
static void lamb_oseen(const vortex *w, double x, double y, double *u, double *vv, double *om) {
  double dx = x - w->x, dy = y - w->y, r2 = dx * dx + dy * dy, c2 = w->rc * w->rc;
  double ex = exp(-r2 / c2);
  double k = r2 > 1e-300 ? w->gamma / (2.0 * M_PI * r2) * (1.0 - ex) : 0.0;
  *u -= k * dy;
  *vv += k * dx;
  *om += w->gamma / (M_PI * c2) * ex;
}

static void advance(void *s, int64_t step, double t) {
  (void)step;
  flow *p = s;
  const double f = ST * U / D, th = 0.5 / f, a2 = 0.25 * D * D;
  /* Vortices alive at t: released at k*th with 0 <= t - k*th < AGE_MAX. */
  vortex w[3 * 64];
  int nw = 0;
  double core[64][4]; /* x, y, gamma, rc of the real vortices (pressure) */
  int nc = 0;
  for (long k = (long)ceil((t - AGE_MAX) / th); k * th <= t && nc < 64; k++) {
    double age = t - k * th;
    if (age < 0.0 || age >= AGE_MAX) continue;
    int upper = (k % 2 + 2) % 2 == 0;
    double fade = smoothstep(age / th) * (1.0 - smoothstep((age - (AGE_MAX - 4.0 * th)) / (4.0 * th)));
    double gam = (upper ? -GAMMA : GAMMA) * fade;
    double rc = sqrt(RC0 * RC0 + 4.0 * NU * age);
    double xk = X0 + UC * age, yk = upper ? B : -B;
    w[nw++] = (vortex){xk, yk, gam, rc};
    /* Circle theorem: image -gamma at a^2 / conj(z_k), +gamma at the centre. */
    double r2 = xk * xk + yk * yk;
    w[nw++] = (vortex){a2 * xk / r2, a2 * yk / r2, -gam, rc * a2 / r2};
    w[nw++] = (vortex){0.0, 0.0, gam, 0.5 * D};
    core[nc][0] = xk;
    core[nc][1] = yk;
    core[nc][2] = gam;
    core[nc][3] = rc;
    nc++;
  }
  for (int64_t c = 0; c < p->n_cols; c++) {
    int64_t i = p->col_node[c];
    double x = p->xyz[3 * i], y = p->xyz[3 * i + 1];
    double r2 = x * x + y * y, r4 = r2 * r2;
    double u = U * (1.0 - a2 * (x * x - y * y) / r4), vv = -2.0 * U * a2 * x * y / r4;
    double pr = 0.5 * (U * U - (u * u + vv * vv)), om = 0.0;
    for (int k = 0; k < nw; k++) lamb_oseen(&w[k], x, y, &u, &vv, &om);
    for (int k = 0; k < nc; k++) {
      double dx = x - core[k][0], dy = y - core[k][1], c2 = core[k][3] * core[k][3];
      double ut = core[k][2] / (2.0 * M_PI * core[k][3]);
      pr -= ut * ut * exp(-(dx * dx + dy * dy) / c2);
    }
    double *cv = p->col_val + 4 * c;
    cv[0] = u;
    cv[1] = vv;
    cv[2] = pr;
    cv[3] = om;
  }
  for (int64_t i = 0; i < p->L.n_nodes; i++) {
    const double *cv = p->col_val + 4 * p->col[i];
    p->vel[3 * i] = cv[0];
    p->vel[3 * i + 1] = cv[1];
    p->vel[3 * i + 2] = 0.0;
    p->pressure[i] = (float)cv[2];
    p->vort[i] = cv[3];
  }
}

static void describe(void *s, char *buf, size_t n) {
  flow *p = s;
  if (p->planar) {
    snprintf(buf, n,
             "flow2d: planar cylinder O-grid %d around x %d radial: %lld quads, %lld nodes in z = 0; "
             "St %.2f, shedding frequency %.4f, period %.4f",
             p->nt, p->nr, (long long)p->g_elems, (long long)p->g_nodes, ST, ST * U / D,
             D / (ST * U));
    return;
  }
  snprintf(buf, n,
           "flow: cylinder O-grid %d around x %d radial x %d span: %lld hexes, %lld nodes; "
           "St %.2f, shedding frequency %.4f, period %.4f",
           p->nt, p->nr, p->nz, (long long)p->g_elems, (long long)p->g_nodes, ST, ST * U / D,
           D / (ST * U));
}

static int64_t failed(void *s) {
  (void)s;
  return 0;
}

static void destroy(void *s) {
  flow *p = s;
  if (!p) return;
  mg_local_free(&p->L);
  free(p->conn);
  free(p->egid);
  free(p->vel);
  free(p->pressure);
  free(p->vort);
  free(p->col);
  free(p->col_node);
  free(p->col_val);
  free(p);
}

const mock_problem mock_problem_flow = {
    .name = "flow",
    .summary = "3-D flow past a cylinder: O-grid, analytic Karman street at St = 0.21",
    .default_config = mock_config_flow,
    .default_elements = 20000,
    .default_steps = 400,
    .default_dt = 1.0 / (40.0 * ST),
    .setup = setup,
    .advance = advance,
    .describe = describe,
    .failed = failed,
    .destroy = destroy,
};

const mock_problem mock_problem_flow2d = {
    .name = "flow2d",
    .summary = "2-D flow past a cylinder: the flow problem's O-grid as quads in z = 0 (a planar mesh)",
    .default_config = mock_config_flow2d,
    .default_elements = 6000,
    .default_steps = 200,
    .default_dt = 1.0 / (40.0 * ST),
    .setup = setup2d,
    .advance = advance,
    .describe = describe,
    .failed = failed,
    .destroy = destroy,
};
