/*
 * problem_impact.c -- a cylindrical hex projectile strikes a hex plate.
 *
 *   block 1  hex8   projectile, material 1: radius R, length LP, its bottom a
 *                   gap G above the plate, moving down at V0
 *   block 2  hex8   plate [-1,1]^2 x [-TP,0], material 2
 *   block 3  quad4  shell skin on the plate's top face, material 3 (shares the
 *                   nodes of the hex faces under it, normal +z)
 *   block 4  beam2  stiffeners under the plate along x and y, material 4
 *
 * Kinematics are analytic.  Contact at tc = G / V0; after it the penetration
 * d(t) = V0 TAU (1 - exp(-(t - tc)/TAU)) (velocity continuous at contact).
 * The projectile translates by -(G + d) and its nose spreads; the plate dents by
 * d(t) g(r) with g = 1 under the projectile and a Gaussian fall-off outside.
 * Plastic strain of a plate element (and of the shell over it) is
 *   eps = A (1 - exp(-(t - tc)/TAUE)) exp(-(r/LE)^2) exp(-depth/LD)
 * from its reference centroid; it fails (activity 0, for good) when
 * eps > EPS_FAIL, so failure starts at the top near the axis and spreads
 * outwards and down until the plate is perforated.
 * Node coordinates are moved in place: x = X + displacement.
 *
 * Layout exercised: float32 interleaved coordinates, 1-based int32
 * connectivity and ids, float64 displacement, float32 velocity, uint8 (plate)
 * and int32 (shell) activity vectors.
 */
#include "mock.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define R 0.25
#define LP 0.5
#define G 0.1
#define V0 1.0
#define TP 0.2
#define HALF 1.0
#define TAU 0.15
#define WD 0.3
#define SPREAD 0.3
#define A 1.0
#define TAUE 0.1
#define LE 0.3
#define LD 0.2
#define EPS_FAIL 0.35

enum { B_PROJ, B_PLATE, B_SHELL, B_BEAM };

typedef struct impact {
  int nx, nz, m, nl;       /* plate nx*nx*nz, projectile m*m*nl */
  int64_t g_nodes, g_elems;
  mg_local L;
  uint8_t *body;           /* per node: 0 projectile, 1 plate */
  float *xyz;
  int32_t *conn[4], *egid[4], *ngid;
  double *disp;
  float *vel;
  double *eps[3];          /* projectile, plate, shell */
  double *weight[3];       /* spatial factor of eps per element */
  uint8_t *act_plate;
  int32_t *act_shell;
} impact;

static double smooth_g(double r) { return r <= R ? 1.0 : exp(-((r - R) / WD) * ((r - R) / WD)); }

/* Square [-1,1]^2 to the disk (elliptical grid mapping), scaled to radius R. */
static void disk(double u, double v, double *x, double *y) {
  *x = R * u * sqrt(1.0 - 0.5 * v * v);
  *y = R * v * sqrt(1.0 - 0.5 * u * u);
}

static double centroid_z_weight(const mg_mesh *m, const int64_t *c) {
  double x = 0, y = 0, z = 0;
  for (int k = 0; k < 8; k++) {
    x += m->xyz[3 * c[k]] / 8.0;
    y += m->xyz[3 * c[k] + 1] / 8.0;
    z += m->xyz[3 * c[k] + 2] / 8.0;
  }
  double r2 = x * x + y * y, depth = -z;
  return exp(-r2 / (LE * LE)) * exp(-depth / LD);
}

static int setup(const mock_args *a, MPI_Comm comm, void **state, mock_state *v) {
  int rank, size;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  impact *p = mg_alloc(sizeof *p);
  double n = (double)a->elements;
  p->nz = (int)lround(cbrt(0.8 * n / 100.0));
  if (p->nz < 2) p->nz = 2;
  p->nx = (int)lround(sqrt(0.8 * n / p->nz));
  if (p->nx < 4) p->nx = 4;
  double h = 2.0 * HALF / p->nx;
  p->m = (int)lround(2.0 * R / h);
  if (p->m < 2) p->m = 2;
  p->nl = (int)lround(LP / h);
  if (p->nl < 2) p->nl = 2;
  int nx = p->nx, nz = p->nz, mm = p->m, nl = p->nl;

  mg_mesh g = {0};
  int64_t np_proj = (int64_t)(mm + 1) * (mm + 1) * (nl + 1);
  int64_t np_plate = (int64_t)(nx + 1) * (nx + 1) * (nz + 1);
  g.n_nodes = np_proj + np_plate;
  g.xyz = mg_alloc((size_t)(3 * g.n_nodes) * sizeof(double));
#define PN(i, j, k) (((int64_t)(k) * (mm + 1) + (j)) * (mm + 1) + (i))
#define QN(i, j, k) (np_proj + ((int64_t)(k) * (nx + 1) + (j)) * (nx + 1) + (i))
  for (int k = 0; k <= nl; k++)
    for (int j = 0; j <= mm; j++)
      for (int i = 0; i <= mm; i++) {
        double *x = g.xyz + 3 * PN(i, j, k);
        disk(-1.0 + 2.0 * i / mm, -1.0 + 2.0 * j / mm, &x[0], &x[1]);
        x[2] = G + LP * k / nl;
      }
  for (int k = 0; k <= nz; k++)
    for (int j = 0; j <= nx; j++)
      for (int i = 0; i <= nx; i++) {
        double *x = g.xyz + 3 * QN(i, j, k);
        x[0] = -HALF + 2.0 * HALF * i / nx;
        x[1] = -HALF + 2.0 * HALF * j / nx;
        x[2] = -TP + TP * k / nz;
      }
  int bp = mg_add_block(&g, 1, 1, INS_HEX8, (int64_t)mm * mm * nl);
  int bq = mg_add_block(&g, 2, 2, INS_HEX8, (int64_t)nx * nx * nz);
  int bs = mg_add_block(&g, 3, 3, INS_QUAD4, (int64_t)nx * nx);
  int stiff[3] = {nx / 4, nx / 2, (3 * nx) / 4};
  int bb = mg_add_block(&g, 4, 4, INS_BEAM2, 2 * 3 * (int64_t)nx);
  int64_t e = 0;
  for (int k = 0; k < nl; k++)
    for (int j = 0; j < mm; j++)
      for (int i = 0; i < mm; i++, e++) {
        int64_t *c = g.blocks[bp].conn + 8 * e;
        int64_t q[8] = {PN(i, j, k),     PN(i + 1, j, k),     PN(i + 1, j + 1, k),
                        PN(i, j + 1, k), PN(i, j, k + 1),     PN(i + 1, j, k + 1),
                        PN(i + 1, j + 1, k + 1), PN(i, j + 1, k + 1)};
        for (int t = 0; t < 8; t++) c[t] = q[t];
      }
  e = 0;
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < nx; j++)
      for (int i = 0; i < nx; i++, e++) {
        int64_t *c = g.blocks[bq].conn + 8 * e;
        int64_t q[8] = {QN(i, j, k),     QN(i + 1, j, k),     QN(i + 1, j + 1, k),
                        QN(i, j + 1, k), QN(i, j, k + 1),     QN(i + 1, j, k + 1),
                        QN(i + 1, j + 1, k + 1), QN(i, j + 1, k + 1)};
        for (int t = 0; t < 8; t++) c[t] = q[t];
      }
  /* Shell s = j*nx + i lies on the top face (nodes 4..7) of hex (i, j, nz-1). */
  for (int j = 0; j < nx; j++)
    for (int i = 0; i < nx; i++) {
      int64_t *c = g.blocks[bs].conn + 4 * ((int64_t)j * nx + i);
      c[0] = QN(i, j, nz);
      c[1] = QN(i + 1, j, nz);
      c[2] = QN(i + 1, j + 1, nz);
      c[3] = QN(i, j + 1, nz);
    }
  e = 0;
  for (int s = 0; s < 3; s++)
    for (int i = 0; i < nx; i++) {
      int64_t *c = g.blocks[bb].conn + 2 * e++;
      c[0] = QN(i, stiff[s], 0);
      c[1] = QN(i + 1, stiff[s], 0);
      c = g.blocks[bb].conn + 2 * e++;
      c[0] = QN(stiff[s], i, 0);
      c[1] = QN(stiff[s], i + 1, 0);
    }
  mg_number_elements(&g);
  if (mg_count_inverted(&g)) {
    fprintf(stderr, "mock_solver: impact mesh has inverted hexes\n");
    mg_mesh_free(&g);
    free(p);
    return 1;
  }
  p->g_nodes = g.n_nodes;
  p->g_elems = 0;
  for (int b = 0; b < g.n_blocks; b++) p->g_elems += g.blocks[b].n;
  if (p->g_nodes > INT32_MAX || p->g_elems > INT32_MAX) {
    fprintf(stderr, "mock_solver: impact mesh too large for 32-bit ids\n");
    mg_mesh_free(&g);
    free(p);
    return 1;
  }
  mg_partition(&g, size, rank, a->slab, &p->L);

  /* Per-element spatial factors of the plastic strain, from the global mesh so
   * that a shell and the hex under it agree exactly on every rank. */
  mg_local *L = &p->L;
  for (int b = 0; b < 3; b++) p->weight[b] = mg_alloc((size_t)L->blocks[b].n * sizeof(double));
  for (int64_t k = 0; k < L->blocks[B_PROJ].n; k++) {
    const int64_t *c = g.blocks[bp].conn + 8 * L->blocks[B_PROJ].gelem[k];
    double z = 0;
    for (int t = 0; t < 8; t++) z += g.xyz[3 * c[t] + 2] / 8.0;
    p->weight[B_PROJ][k] = exp(-(z - G) / (0.2 * LP));
  }
  for (int64_t k = 0; k < L->blocks[B_PLATE].n; k++)
    p->weight[B_PLATE][k] =
        centroid_z_weight(&g, g.blocks[bq].conn + 8 * L->blocks[B_PLATE].gelem[k]);
  for (int64_t k = 0; k < L->blocks[B_SHELL].n; k++) {
    int64_t s = L->blocks[B_SHELL].gelem[k], hex = (int64_t)(nz - 1) * nx * nx + s;
    p->weight[B_SHELL][k] = centroid_z_weight(&g, g.blocks[bq].conn + 8 * hex);
  }
  mg_mesh_free(&g);

  int64_t nn = L->n_nodes;
  p->body = mg_alloc((size_t)nn);
  p->xyz = mg_alloc((size_t)(3 * nn) * sizeof(float));
  p->ngid = mg_alloc((size_t)nn * sizeof(int32_t));
  for (int64_t i = 0; i < nn; i++) {
    p->body[i] = L->gnode[i] >= np_proj;
    p->ngid[i] = (int32_t)(L->gnode[i] + 1);
    for (int d = 0; d < 3; d++) p->xyz[3 * i + d] = (float)L->X[3 * i + d];
  }
  p->disp = mg_alloc((size_t)(3 * nn) * sizeof(double));
  p->vel = mg_alloc((size_t)(3 * nn) * sizeof(float));
  for (int b = 0; b < 4; b++) {
    const mg_local_block *lb = &L->blocks[b];
    p->conn[b] = mg_alloc((size_t)(lb->n * lb->npe) * sizeof(int32_t));
    p->egid[b] = mg_alloc((size_t)lb->n * sizeof(int32_t));
    for (int64_t k = 0; k < lb->n * lb->npe; k++) p->conn[b][k] = (int32_t)(lb->conn[k] + 1);
    for (int64_t k = 0; k < lb->n; k++) p->egid[b][k] = (int32_t)lb->egid[k];
  }
  for (int b = 0; b < 3; b++) p->eps[b] = mg_alloc((size_t)L->blocks[b].n * sizeof(double));
  p->act_plate = mg_alloc((size_t)L->blocks[B_PLATE].n);
  p->act_shell = mg_alloc((size_t)L->blocks[B_SHELL].n * sizeof(int32_t));
  for (int64_t k = 0; k < L->blocks[B_PLATE].n; k++) p->act_plate[k] = 1;
  for (int64_t k = 0; k < L->blocks[B_SHELL].n; k++) p->act_shell[k] = 1;

  v->n_nodes = nn;
  v->coord_type = INS_FLOAT32;
  v->xyz = p->xyz;
  v->node_gid_type = INS_INT32;
  v->node_gid = p->ngid;
  v->n_blocks = 4;
  for (int b = 0; b < 4; b++) {
    const mg_local_block *lb = &L->blocks[b];
    v->blocks[b] = (mock_block_desc){.id = lb->id, .type = lb->type, .n = lb->n,
                                     .conn_type = INS_INT32, .conn = p->conn[b], .base = 1,
                                     .material = lb->material, .gid_type = INS_INT32,
                                     .gid = p->egid[b]};
  }
  v->blocks[B_PLATE].act_type = INS_UINT8;
  v->blocks[B_PLATE].act = p->act_plate;
  v->blocks[B_SHELL].act_type = INS_INT32;
  v->blocks[B_SHELL].act = p->act_shell;
  int nf = 0;
  v->fields[nf++] = (mock_field_desc){.name = "displacement", .assoc = INS_NODAL,
                                      .kind = INS_VECTOR, .type = INS_FLOAT64, .data = p->disp};
  v->fields[nf++] = (mock_field_desc){.name = "velocity", .assoc = INS_NODAL, .kind = INS_VECTOR,
                                      .type = INS_FLOAT32, .data = p->vel};
  for (int b = 0; b < 3; b++)
    v->fields[nf++] = (mock_field_desc){.name = "plastic_strain", .assoc = INS_ELEMENT, .block = b,
                                        .kind = INS_SCALAR, .type = INS_FLOAT64, .data = p->eps[b]};
  v->n_fields = nf;
  *state = p;
  return 0;
}

static void advance(void *s, int64_t step, double t) {
  (void)step;
  impact *p = s;
  const double tc = G / V0, since = t > tc ? t - tc : 0.0;
  const double d = V0 * TAU * (1.0 - exp(-since / TAU));
  const double dd = t > tc ? V0 * exp(-since / TAU) : 0.0;
  for (int64_t i = 0; i < p->L.n_nodes; i++) {
    const double *X = p->L.X + 3 * i;
    double r = sqrt(X[0] * X[0] + X[1] * X[1]);
    double u[3], w[3];
    if (p->body[i] == 0) {
      double nose = SPREAD * exp(-(X[2] - G) / (0.2 * LP)) / R;
      u[0] = nose * d * X[0];
      u[1] = nose * d * X[1];
      u[2] = t <= tc ? -V0 * t : -(G + d);
      w[0] = nose * dd * X[0];
      w[1] = nose * dd * X[1];
      w[2] = t <= tc ? -V0 : -dd;
    } else {
      double gr = smooth_g(r);
      u[0] = u[1] = w[0] = w[1] = 0.0;
      u[2] = -d * gr;
      w[2] = -dd * gr;
    }
    for (int c = 0; c < 3; c++) {
      p->disp[3 * i + c] = u[c];
      p->vel[3 * i + c] = (float)w[c];
      p->xyz[3 * i + c] = (float)(X[c] + u[c]);
    }
  }
  const double rise = A * (1.0 - exp(-since / TAUE));
  for (int64_t k = 0; k < p->L.blocks[B_PROJ].n; k++) p->eps[B_PROJ][k] = 0.5 * rise * p->weight[B_PROJ][k];
  for (int64_t k = 0; k < p->L.blocks[B_PLATE].n; k++) {
    double e = rise * p->weight[B_PLATE][k];
    p->eps[B_PLATE][k] = e;
    if (e > EPS_FAIL) p->act_plate[k] = 0;
  }
  for (int64_t k = 0; k < p->L.blocks[B_SHELL].n; k++) {
    double e = rise * p->weight[B_SHELL][k];
    p->eps[B_SHELL][k] = e;
    if (e > EPS_FAIL) p->act_shell[k] = 0;
  }
}

static void describe(void *s, char *buf, size_t n) {
  impact *p = s;
  snprintf(buf, n,
           "impact: projectile %dx%dx%d hexes, plate %dx%dx%d hexes, %d shells, %d beams; "
           "%lld elements, %lld nodes",
           p->m, p->m, p->nl, p->nx, p->nx, p->nz, p->nx * p->nx, 6 * p->nx,
           (long long)p->g_elems, (long long)p->g_nodes);
}

static int64_t failed(void *s) {
  impact *p = s;
  int64_t f = 0;
  for (int64_t k = 0; k < p->L.blocks[B_PLATE].n; k++) f += !p->act_plate[k];
  for (int64_t k = 0; k < p->L.blocks[B_SHELL].n; k++) f += !p->act_shell[k];
  return f;
}

static void destroy(void *s) {
  impact *p = s;
  if (!p) return;
  mg_local_free(&p->L);
  free(p->body);
  free(p->xyz);
  free(p->ngid);
  for (int b = 0; b < 4; b++) {
    free(p->conn[b]);
    free(p->egid[b]);
  }
  for (int b = 0; b < 3; b++) {
    free(p->eps[b]);
    free(p->weight[b]);
  }
  free(p->disp);
  free(p->vel);
  free(p->act_plate);
  free(p->act_shell);
  free(p);
}

const mock_problem mock_problem_impact = {
    .name = "impact",
    .summary = "hex projectile strikes a shell-skinned, beam-stiffened hex plate; elements fail",
    .default_config = mock_config_impact,
    .default_elements = 20000,
    .default_steps = 100,
    .default_dt = 0.005,
    .setup = setup,
    .advance = advance,
    .describe = describe,
    .failed = failed,
    .destroy = destroy,
};
