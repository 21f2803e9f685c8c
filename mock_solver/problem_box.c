/*
 * problem_box.c -- an NX x NY x NZ hex block on [0,1]^3 with randomly permuted
 * node and element numbering, and analytic fields:
 *   pressure    p = sin(2 pi (x - c t)) cos(pi y) cos(pi z / 2)   (nodal, transient)
 *   velocity    u = (1 + 0.5 sin(2 pi (x - c t)), 0.25 cos(pi y) sin(2 pi t), 0.1 sin(pi z))
 *   temperature T = 300 + 50 x + 20 y^2 + 10 z                     (nodal, steady)
 *   density     rho = 1000 (1 + 0.05 sin(2 pi (xc - c t)))          (element, centroid)
 * Layout exercised: double coordinates as separate x/y/z arrays, 0-based int64
 * connectivity, velocity given per component, float32 temperature and density.
 */
#include "mock.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#define WAVE_SPEED 0.5

typedef struct box {
  int nx, ny, nz;
  mg_local L;
  double *x, *y, *z;
  double *pressure;
  double *vel[3];
  float *temperature;
  float *density;
  double *centroid_x; /* per element */
} box;

static void dims_from_elements(int64_t n, int d[3]) {
  int k = (int)lround(cbrt((double)n));
  if (k < 1) k = 1;
  d[0] = d[1] = d[2] = k;
}

static int setup(const mock_args *a, MPI_Comm comm, void **state, mock_state *v) {
  int rank, size;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  box *b = mg_alloc(sizeof *b);
  int d[3];
  if (a->dims[0] > 0) {
    d[0] = a->dims[0];
    d[1] = a->dims[1];
    d[2] = a->dims[2];
  } else {
    dims_from_elements(a->elements, d);
  }
  b->nx = d[0];
  b->ny = d[1];
  b->nz = d[2];
  int nx = b->nx, ny = b->ny, nz = b->nz;

  mg_mesh m = {0};
  m.n_nodes = (int64_t)(nx + 1) * (ny + 1) * (nz + 1);
  m.xyz = mg_alloc((size_t)(3 * m.n_nodes) * sizeof(double));
  for (int k = 0; k <= nz; k++)
    for (int j = 0; j <= ny; j++)
      for (int i = 0; i <= nx; i++) {
        int64_t s = ((int64_t)k * (ny + 1) + j) * (nx + 1) + i;
        m.xyz[3 * s] = (double)i / nx;
        m.xyz[3 * s + 1] = (double)j / ny;
        m.xyz[3 * s + 2] = (double)k / nz;
      }
  int hb = mg_add_block(&m, 1, 1, INS_HEX8, (int64_t)nx * ny * nz);
#define N(i, j, k) (((int64_t)(k) * (ny + 1) + (j)) * (nx + 1) + (i))
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++) {
        int64_t *c = m.blocks[hb].conn + 8 * (((int64_t)k * ny + j) * nx + i);
        c[0] = N(i, j, k);
        c[1] = N(i + 1, j, k);
        c[2] = N(i + 1, j + 1, k);
        c[3] = N(i, j + 1, k);
        c[4] = N(i, j, k + 1);
        c[5] = N(i + 1, j, k + 1);
        c[6] = N(i + 1, j + 1, k + 1);
        c[7] = N(i, j + 1, k + 1);
      }
#undef N
  mg_number_elements(&m);
  mg_permute(&m, a->seed);
  if (mg_count_inverted(&m)) {
    fprintf(stderr, "mock_solver: box mesh has inverted hexes\n");
    mg_mesh_free(&m);
    free(b);
    return 1;
  }
  mg_partition(&m, size, rank, a->slab, &b->L);
  mg_mesh_free(&m);

  mg_local *L = &b->L;
  int64_t nn = L->n_nodes, ne = L->blocks[0].n;
  b->x = mg_alloc((size_t)nn * sizeof(double));
  b->y = mg_alloc((size_t)nn * sizeof(double));
  b->z = mg_alloc((size_t)nn * sizeof(double));
  for (int64_t i = 0; i < nn; i++) {
    b->x[i] = L->X[3 * i];
    b->y[i] = L->X[3 * i + 1];
    b->z[i] = L->X[3 * i + 2];
  }
  b->pressure = mg_alloc((size_t)nn * sizeof(double));
  for (int c = 0; c < 3; c++) b->vel[c] = mg_alloc((size_t)nn * sizeof(double));
  b->temperature = mg_alloc((size_t)nn * sizeof(float));
  for (int64_t i = 0; i < nn; i++)
    b->temperature[i] = (float)(300.0 + 50.0 * b->x[i] + 20.0 * b->y[i] * b->y[i] + 10.0 * b->z[i]);
  b->density = mg_alloc((size_t)ne * sizeof(float));
  b->centroid_x = mg_alloc((size_t)ne * sizeof(double));
  for (int64_t e = 0; e < ne; e++) {
    double s = 0.0;
    for (int k = 0; k < 8; k++) s += b->x[L->blocks[0].conn[8 * e + k]];
    b->centroid_x[e] = s / 8.0;
  }

  v->n_nodes = nn;
  v->coord_type = INS_FLOAT64;
  v->xyz = NULL;
  v->coords_static = 1;
  v->x = b->x;
  v->y = b->y;
  v->z = b->z;
  v->node_gid_type = INS_INT64;
  v->node_gid = L->gnode;
  v->n_blocks = 1;
  v->blocks[0] = (mock_block_desc){.id = 1, .type = INS_HEX8, .n = ne, .conn_type = INS_INT64,
                                   .conn = L->blocks[0].conn, .base = 0, .material = 1,
                                   .gid_type = INS_INT64, .gid = L->blocks[0].egid};
  v->n_fields = 4;
  v->fields[0] = (mock_field_desc){.name = "pressure", .assoc = INS_NODAL, .kind = INS_SCALAR,
                                   .type = INS_FLOAT64, .data = b->pressure};
  v->fields[1] = (mock_field_desc){.name = "velocity", .assoc = INS_NODAL, .kind = INS_VECTOR,
                                   .type = INS_FLOAT64,
                                   .comp = {b->vel[0], b->vel[1], b->vel[2]}};
  v->fields[2] = (mock_field_desc){.name = "temperature", .assoc = INS_NODAL, .kind = INS_SCALAR,
                                   .type = INS_FLOAT32, .data = b->temperature};
  v->fields[3] = (mock_field_desc){.name = "density", .assoc = INS_ELEMENT, .block = 0,
                                   .kind = INS_SCALAR, .type = INS_FLOAT32, .data = b->density};
  *state = b;
  return 0;
}

static void advance(void *s, int64_t step, double t) {
  (void)step;
  box *b = s;
  const double tp = 2.0 * M_PI;
  for (int64_t i = 0; i < b->L.n_nodes; i++) {
    double ph = tp * (b->x[i] - WAVE_SPEED * t);
    b->pressure[i] = sin(ph) * cos(M_PI * b->y[i]) * cos(0.5 * M_PI * b->z[i]);
    b->vel[0][i] = 1.0 + 0.5 * sin(ph);
    b->vel[1][i] = 0.25 * cos(M_PI * b->y[i]) * sin(tp * t);
    b->vel[2][i] = 0.1 * sin(M_PI * b->z[i]);
  }
  for (int64_t e = 0; e < b->L.blocks[0].n; e++)
    b->density[e] = (float)(1000.0 * (1.0 + 0.05 * sin(tp * (b->centroid_x[e] - WAVE_SPEED * t))));
}

static void describe(void *s, char *buf, size_t n) {
  box *b = s;
  snprintf(buf, n, "box %dx%dx%d: %lld hexes, %lld nodes (permuted numbering)", b->nx, b->ny,
           b->nz, (long long)b->nx * b->ny * b->nz,
           (long long)(b->nx + 1) * (b->ny + 1) * (b->nz + 1));
}

static int64_t failed(void *s) {
  (void)s;
  return 0;
}

static void destroy(void *s) {
  box *b = s;
  if (!b) return;
  mg_local_free(&b->L);
  free(b->x);
  free(b->y);
  free(b->z);
  free(b->pressure);
  for (int c = 0; c < 3; c++) free(b->vel[c]);
  free(b->temperature);
  free(b->density);
  free(b->centroid_x);
  free(b);
}

const mock_problem mock_problem_box = {
    .name = "box",
    .summary = "NXxNYxNZ hex block on [0,1]^3, permuted numbering, analytic waves",
    .default_config = mock_config_box,
    .default_elements = 8000,
    .default_steps = 100,
    .default_dt = 0.01,
    .setup = setup,
    .advance = advance,
    .describe = describe,
    .failed = failed,
    .destroy = destroy,
};
