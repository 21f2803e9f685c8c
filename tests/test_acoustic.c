/* The acoustic solver of the mock (mock_solver/acoustic.c) is a real explicit
 * integrator: a plane pulse in a rigid-walled channel travels at the sound
 * speed and its discrete energy is conserved; split over ranks, the answer is
 * the same. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "../mock_solver/acoustic.h"

typedef struct chan {
  int64_t nn, ne, gnn;
  double *X;
  int64_t *conn, *gnode;
  ac_solver S;
} chan;

/* An nx x 2 x 2 channel on [0,10] x [0,0.1] x [0,0.1], elements split in
 * x-slabs over the ranks. */
static void make_channel(chan *c, int nx, double c0) {
  int rank, size;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  int ny = 2, nz = 2;
  int64_t gnn = (int64_t)(nx + 1) * (ny + 1) * (nz + 1), gne = (int64_t)nx * ny * nz;
  double *xyz = calloc((size_t)(3 * gnn), sizeof(double));
  int64_t *gconn = calloc((size_t)(8 * gne), sizeof(int64_t));
#define NID(i, j, k) (((int64_t)(k) * (ny + 1) + (j)) * (nx + 1) + (i))
  for (int k = 0; k <= nz; k++)
    for (int j = 0; j <= ny; j++)
      for (int i = 0; i <= nx; i++) {
        int64_t s = NID(i, j, k);
        xyz[3 * s] = 10.0 * i / nx;
        xyz[3 * s + 1] = 0.1 * j / ny;
        xyz[3 * s + 2] = 0.1 * k / nz;
      }
  int64_t e = 0;
  int lo = nx * rank / size, hi = nx * (rank + 1) / size;
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++, e++) {
        int64_t *q = gconn + 8 * e;
        q[0] = NID(i, j, k); q[1] = NID(i + 1, j, k); q[2] = NID(i + 1, j + 1, k); q[3] = NID(i, j + 1, k);
        q[4] = NID(i, j, k + 1); q[5] = NID(i + 1, j, k + 1); q[6] = NID(i + 1, j + 1, k + 1); q[7] = NID(i, j + 1, k + 1);
      }
  double *mass = calloc((size_t)gnn, sizeof(double)), *ba = calloc((size_t)gnn, sizeof(double)),
         *bn = calloc((size_t)(3 * gnn), sizeof(double)), *ya = calloc((size_t)gnn, sizeof(double)),
         *yn = calloc((size_t)(3 * gnn), sizeof(double));
  ac_global_data(gnn, xyz, gne, gconn, 0, NULL, 0, NULL, mass, ba, bn, ya, yn);
  /* local part */
  int64_t *g2l = malloc((size_t)gnn * sizeof(int64_t));
  for (int64_t i = 0; i < gnn; i++) g2l[i] = -1;
  c->conn = calloc((size_t)(8 * gne), sizeof(int64_t));
  c->gnode = calloc((size_t)gnn, sizeof(int64_t));
  c->nn = c->ne = 0;
  e = 0;
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++, e++) {
        if (i < lo || i >= hi) continue;
        for (int q = 0; q < 8; q++) {
          int64_t g = gconn[8 * e + q];
          if (g2l[g] < 0) { g2l[g] = c->nn; c->gnode[c->nn++] = g; }
          c->conn[8 * c->ne + q] = g2l[g];
        }
        c->ne++;
      }
  c->X = calloc((size_t)(3 * (c->nn + 1)), sizeof(double));
  for (int64_t l = 0; l < c->nn; l++) memcpy(c->X + 3 * l, xyz + 3 * c->gnode[l], 3 * sizeof(double));
  ac_params P = {.c = c0, .rho = 1.0, .dir = {1, 0, 0}, .absorbing = 0, .incident = 0};
  assert_int_equal(ac_init(&c->S, &P, MPI_COMM_WORLD, c->nn, c->X, c->gnode, c->ne, c->conn, mass,
                           ba, bn, ya, yn, 0.5),
                   0);
  c->gnn = gnn;
  free(xyz); free(gconn); free(mass); free(ba); free(bn); free(ya); free(yn); free(g2l);
#undef NID
}

static void free_channel(chan *c) {
  ac_free(&c->S);
  free(c->X); free(c->conn); free(c->gnode);
}

static double g(double x) { return exp(-pow((x - 3.0) / 0.4, 2)); }
static double dg(double x) { return -2.0 * (x - 3.0) / 0.16 * g(x); }

/* Centre of the pulse: first moment of p^2 over all ranks (shared nodes are
 * equal on every rank, so counting them twice does not move the centre). */
static double pulse_centre(chan *c) {
  double m[2] = {0, 0}, t[2];
  for (int64_t i = 0; i < c->nn; i++) {
    double p = c->S.p[i];
    m[0] += p * p * c->X[3 * i];
    m[1] += p * p;
  }
  MPI_Allreduce(m, t, 2, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD);
  return t[0] / t[1];
}

static void plane_wave_travels_at_sound_speed(void **state) {
  (void)state;
  const double c0 = 1.5;
  chan c;
  make_channel(&c, 400, c0);
  /* right-moving pulse p = g(x - c t); v(t = -dt/2) = -c g'(x + c dt/2) */
  for (int64_t i = 0; i < c.nn; i++) {
    double x = c.X[3 * i];
    c.S.p[i] = g(x);
    c.S.v[i] = -c0 * dg(x + 0.5 * c0 * c.S.dt);
  }
  double x0 = pulse_centre(&c), e0 = ac_energy(&c.S), emax = e0, emin = e0;
  double T = 2.4;
  while (c.S.t + 0.5 * c.S.dt < T) {
    ac_step(&c.S);
    if (((int64_t)(c.S.t / c.S.dt)) % 50 == 0) {
      double en = ac_energy(&c.S);
      emax = fmax(emax, en);
      emin = fmin(emin, en);
    }
  }
  double speed = (pulse_centre(&c) - x0) / c.S.t;
  if (fabs(speed - c0) / c0 > 0.01) fail_msg("pulse speed %.5f, sound speed %.5f", speed, c0);
  /* leapfrog conserves a modified energy: the plain one oscillates by O(dt^2) */
  if ((emax - emin) / e0 > 0.01) fail_msg("energy varies by %.3g%%", 100 * (emax - emin) / e0);
  free_channel(&c);
}

static void stable_step_from_mesh(void **state) {
  (void)state;
  chan c;
  make_channel(&c, 100, 2.0);
  /* h = 0.1 x 0.05 x 0.05, cfl 0.5: dt = 0.5 / (c sqrt(100 + 400 + 400)) */
  assert_true(fabs(c.S.dt - 0.5 / (2.0 * sqrt(900.0))) < 1e-12);
  free_channel(&c);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(plane_wave_travels_at_sound_speed),
      cmocka_unit_test(stable_step_from_mesh),
  };
  int rc = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Finalize();
  return rc;
}
