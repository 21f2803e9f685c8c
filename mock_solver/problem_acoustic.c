/*
 * problem_acoustic.c -- the paper's third case (PING): a plane acoustic wave
 * in a fluid box strikes a streamlined elastic body, solved by the real
 * explicit integrator of acoustic.c.
 *
 *   block 1  hex8   fluid: a 2:1:1 grid on [-2,2] x [-1,1] x [-1,1] with the
 *                   hexes inside the body removed
 *   block 2  quad4  the body's skin: shells on the fluid faces around the
 *                   void (prolate spheroid, semi-axes 0.6, 0.18, 0.18),
 *                   normals out of the body
 *
 * Nodal fields: pressure (total perturbation), incident_pressure,
 * scattered_pressure; displacement, velocity, acceleration of the body's skin
 * (zero elsewhere).  Units: c = 1, rho = 1; incident frequency 1 (one
 * wavelength = the body length / 1.2).
 */
#include "acoustic.h"
#include "mock.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define LX 2.0
#define LY 1.0
#define BA 0.6
#define BB 0.18

typedef struct acoustic {
  int nx, ny, nz;
  int64_t global_hex, global_nodes;
  mg_local L;
  ac_solver S;
} acoustic;

static int inside_body(double x, double y, double z) {
  return (x * x) / (BA * BA) + (y * y + z * z) / (BB * BB) < 1.0;
}

static int setup(const mock_args *a, MPI_Comm comm, void **state, mock_state *v) {
  int rank, size;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  acoustic *P = mg_alloc(sizeof *P);
  int k = (int)lround(cbrt((double)(a->elements > 0 ? a->elements : 54000) / 2.0));
  if (k < 4) k = 4;
  P->nx = 2 * k;
  P->ny = P->nz = k;
  int nx = P->nx, ny = P->ny, nz = P->nz;
  mg_mesh m = {0};
  m.n_nodes = (int64_t)(nx + 1) * (ny + 1) * (nz + 1);
  m.xyz = mg_alloc((size_t)(3 * m.n_nodes) * sizeof(double));
#define NID(i, j, l) (((int64_t)(l) * (ny + 1) + (j)) * (nx + 1) + (i))
#define CID(i, j, l) (((int64_t)(l) * ny + (j)) * nx + (i))
  for (int l = 0; l <= nz; l++)
    for (int j = 0; j <= ny; j++)
      for (int i = 0; i <= nx; i++) {
        int64_t s = NID(i, j, l);
        m.xyz[3 * s] = -LX + 2 * LX * i / nx;
        m.xyz[3 * s + 1] = -LY + 2 * LY * j / ny;
        m.xyz[3 * s + 2] = -LY + 2 * LY * l / nz;
      }
  int64_t ncell = (int64_t)nx * ny * nz;
  char *fluid = mg_alloc((size_t)ncell);
  int64_t nfl = 0;
  for (int l = 0; l < nz; l++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++) {
        double cx = -LX + 2 * LX * (i + 0.5) / nx, cy = -LY + 2 * LY * (j + 0.5) / ny,
               cz = -LY + 2 * LY * (l + 0.5) / nz;
        fluid[CID(i, j, l)] = !inside_body(cx, cy, cz);
        nfl += fluid[CID(i, j, l)];
      }
  int64_t *cell_hex = mg_alloc((size_t)ncell * sizeof(int64_t));
  int hb = mg_add_block(&m, 1, 1, INS_HEX8, nfl);
  int64_t e = 0;
  for (int l = 0; l < nz; l++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++) {
        cell_hex[CID(i, j, l)] = -1;
        if (!fluid[CID(i, j, l)]) continue;
        int64_t *c = m.blocks[hb].conn + 8 * e;
        c[0] = NID(i, j, l);
        c[1] = NID(i + 1, j, l);
        c[2] = NID(i + 1, j + 1, l);
        c[3] = NID(i, j + 1, l);
        c[4] = NID(i, j, l + 1);
        c[5] = NID(i + 1, j, l + 1);
        c[6] = NID(i + 1, j + 1, l + 1);
        c[7] = NID(i, j + 1, l + 1);
        cell_hex[CID(i, j, l)] = e++;
      }
  /* Outer faces and body faces as (hex, local face), Exodus face order:
   * f0 -y, f1 +x, f2 +y, f3 -x, f4 -z, f5 +z. */
  static const int dir[6][3] = {{0, -1, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, 0, -1}, {0, 0, 1}};
  int64_t cap = 6 * (int64_t)(nx * ny + ny * nz + nz * nx) + 64, no = 0, nb = 0, bcap = 1024;
  int64_t *outer = mg_alloc((size_t)(2 * cap) * sizeof(int64_t));
  int64_t *body = mg_alloc((size_t)(2 * bcap) * sizeof(int64_t));
  for (int l = 0; l < nz; l++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++) {
        int64_t h = cell_hex[CID(i, j, l)];
        if (h < 0) continue;
        for (int f = 0; f < 6; f++) {
          int ii = i + dir[f][0], jj = j + dir[f][1], ll = l + dir[f][2];
          if (ii < 0 || jj < 0 || ll < 0 || ii >= nx || jj >= ny || ll >= nz) {
            outer[2 * no] = h;
            outer[2 * no++ + 1] = f;
          } else if (!fluid[CID(ii, jj, ll)]) {
            if (nb == bcap) {
              bcap *= 2;
              int64_t *nbp = realloc(body, (size_t)(2 * bcap) * sizeof(int64_t));
              if (!nbp) exit(1);
              body = nbp;
            }
            body[2 * nb] = h;
            body[2 * nb++ + 1] = f;
          }
        }
      }
  /* The skin: one shell per body face, reversed so its normal leaves the body. */
  static const int F[6][4] = {{0, 1, 5, 4}, {1, 2, 6, 5}, {2, 3, 7, 6},
                              {0, 4, 7, 3}, {0, 3, 2, 1}, {4, 5, 6, 7}};
  int sb = mg_add_block(&m, 2, 2, INS_QUAD4, nb);
  for (int64_t s = 0; s < nb; s++) {
    const int64_t *c = m.blocks[hb].conn + 8 * body[2 * s];
    int f = (int)body[2 * s + 1];
    for (int q = 0; q < 4; q++) m.blocks[sb].conn[4 * s + q] = c[F[f][3 - q]];
  }
  double *gmass = mg_alloc((size_t)m.n_nodes * sizeof(double));
  double *garea = mg_alloc((size_t)m.n_nodes * sizeof(double));
  double *gnorm = mg_alloc((size_t)(3 * m.n_nodes) * sizeof(double));
  double *gbarea = mg_alloc((size_t)m.n_nodes * sizeof(double));
  double *gbnorm = mg_alloc((size_t)(3 * m.n_nodes) * sizeof(double));
  ac_global_data(m.n_nodes, m.xyz, nfl, m.blocks[hb].conn, no, outer, nb, body, gmass, garea,
                 gnorm, gbarea, gbnorm);
  P->global_hex = nfl;
  P->global_nodes = m.n_nodes;
  mg_number_elements(&m);
  mg_partition(&m, size, rank, a->slab, &P->L);
  ac_params par = {.c = 1.0, .rho = 1.0, .amplitude = 1.0, .frequency = 1.0,
                   .dir = {1, 0, 0}, .x0 = -LX, .shell_mass = 400.0,
                   .shell_stiffness = 400.0 * pow(2 * M_PI * 0.8, 2), .absorbing = 1, .incident = 1};
  mg_local *L = &P->L;
  int rc = ac_init(&P->S, &par, comm, L->n_nodes, L->X, L->gnode, L->blocks[0].n,
                   L->blocks[0].conn, gmass, garea, gnorm, gbarea, gbnorm, 0.8);
  free(gmass);
  free(garea);
  free(gnorm);
  free(gbarea);
  free(gbnorm);
  free(outer);
  free(body);
  free(fluid);
  free(cell_hex);
  mg_mesh_free(&m);
  if (rc) return rc;
  v->n_nodes = L->n_nodes;
  v->coord_type = INS_FLOAT64;
  v->xyz = L->X;
  v->coords_static = 1;
  v->node_gid_type = INS_INT64;
  v->node_gid = L->gnode;
  v->n_blocks = 2;
  for (int b = 0; b < 2; b++)
    v->blocks[b] = (mock_block_desc){.id = L->blocks[b].id, .type = L->blocks[b].type,
                                     .n = L->blocks[b].n, .conn_type = INS_INT64,
                                     .conn = L->blocks[b].conn, .base = 0,
                                     .material = L->blocks[b].material, .gid_type = INS_INT64,
                                     .gid = L->blocks[b].egid};
  ac_solver *S = &P->S;
  v->n_fields = 6;
  v->fields[0] = (mock_field_desc){.name = "pressure", .assoc = INS_NODAL, .kind = INS_SCALAR,
                                   .type = INS_FLOAT64, .data = S->p};
  v->fields[1] = (mock_field_desc){.name = "incident_pressure", .assoc = INS_NODAL,
                                   .kind = INS_SCALAR, .type = INS_FLOAT64, .data = S->p_inc};
  v->fields[2] = (mock_field_desc){.name = "scattered_pressure", .assoc = INS_NODAL,
                                   .kind = INS_SCALAR, .type = INS_FLOAT64, .data = S->p_sca};
  v->fields[3] = (mock_field_desc){.name = "displacement", .assoc = INS_NODAL, .kind = INS_VECTOR,
                                   .type = INS_FLOAT64, .data = S->disp};
  v->fields[4] = (mock_field_desc){.name = "velocity", .assoc = INS_NODAL, .kind = INS_VECTOR,
                                   .type = INS_FLOAT64, .data = S->vel};
  v->fields[5] = (mock_field_desc){.name = "acceleration", .assoc = INS_NODAL, .kind = INS_VECTOR,
                                   .type = INS_FLOAT64, .data = S->acc};
  *state = P;
  return 0;
#undef NID
#undef CID
}

/* The mock's clock gives t; the explicit integrator takes as many stable
 * steps as needed to reach it (one per solver step with the default dt). */
static void advance(void *st, int64_t step, double t) {
  (void)step;
  acoustic *P = st;
  while (P->S.t + 0.5 * P->S.dt < t) ac_step(&P->S);
}

static void describe(void *st, char *buf, size_t n) {
  acoustic *P = st;
  snprintf(buf, n,
           "acoustic %dx%dx%d grid: %lld fluid hexes, %lld nodes, stable dt %.4g (c = 1, f = 1: "
           "%.1f steps per period)",
           P->nx, P->ny, P->nz, (long long)P->global_hex, (long long)P->global_nodes, P->S.dt,
           1.0 / P->S.dt);
}

static double stable_dt(void *st) { return ((acoustic *)st)->S.dt; }

static int64_t failed(void *st) {
  (void)st;
  return 0;
}

static void destroy(void *st) {
  acoustic *P = st;
  if (!P) return;
  ac_free(&P->S);
  mg_local_free(&P->L);
  free(P);
}

/* The integrator's step comes from the mesh (CFL 0.8, see stable_dt); the
 * default_dt below is only what --help shows for the default grid. */
const mock_problem mock_problem_acoustic = {
    .name = "acoustic",
    .summary = "plane wave on an elastic streamlined body: explicit acoustics on hex8 (paper's PING)",
    .default_config = mock_config_acoustic,
    .default_elements = 54000,
    .default_steps = 150,
    .default_dt = 0.0307920143,
    .setup = setup,
    .advance = advance,
    .describe = describe,
    .failed = failed,
    .stable_dt = stable_dt,
    .destroy = destroy,
};
