#include "testutil.h"
#include <stdlib.h>

uint64_t tu_rand(uint64_t *s) {
  uint64_t x = *s ? *s : 88172645463325252ull;
  x ^= x << 13;
  x ^= x >> 7;
  x ^= x << 17;
  *s = x;
  return x;
}

double tu_rand01(uint64_t *s) { return (double)(tu_rand(s) >> 11) / 9007199254740992.0; }

static int64_t *perm(int64_t n, uint64_t *st) {
  int64_t *p = malloc((size_t)(n > 0 ? n : 1) * sizeof *p);
  for (int64_t i = 0; i < n; i++) p[i] = i;
  if (*st)
    for (int64_t i = n - 1; i > 0; i--) {
      int64_t j = (int64_t)(tu_rand(st) % (uint64_t)(i + 1));
      int64_t t = p[i];
      p[i] = p[j];
      p[j] = t;
    }
  return p;
}

void tu_box_make(tu_box *b, int nx, int ny, int nz, double lx, double ly, double lz,
                 unsigned seed) {
  uint64_t st = seed;
  int64_t nn = (int64_t)(nx + 1) * (ny + 1) * (nz + 1), ne = (int64_t)nx * ny * nz;
  b->n_nodes = nn;
  b->n_hex = ne;
  b->xyz = malloc((size_t)(3 * nn) * sizeof(double));
  b->conn = malloc((size_t)(8 * (ne > 0 ? ne : 1)) * sizeof(int64_t));
  b->gid = malloc((size_t)nn * sizeof(int64_t));
  b->egid = malloc((size_t)(ne > 0 ? ne : 1) * sizeof(int64_t));
  int64_t *np = perm(nn, &st); /* structured node s -> local index np[s] */
  int64_t *ep = perm(ne, &st);
  for (int k = 0; k <= nz; k++)
    for (int j = 0; j <= ny; j++)
      for (int i = 0; i <= nx; i++) {
        int64_t s = ((int64_t)k * (ny + 1) + j) * (nx + 1) + i, l = np[s];
        b->xyz[3 * l] = lx * i / nx;
        b->xyz[3 * l + 1] = ly * j / ny;
        b->xyz[3 * l + 2] = lz * k / nz;
        b->gid[l] = s;
      }
#define N(i, j, k) np[((int64_t)(k) * (ny + 1) + (j)) * (nx + 1) + (i)]
  for (int k = 0; k < nz; k++)
    for (int j = 0; j < ny; j++)
      for (int i = 0; i < nx; i++) {
        int64_t s = ((int64_t)k * ny + j) * nx + i, e = ep[s];
        int64_t *c = b->conn + 8 * e;
        c[0] = N(i, j, k);
        c[1] = N(i + 1, j, k);
        c[2] = N(i + 1, j + 1, k);
        c[3] = N(i, j + 1, k);
        c[4] = N(i, j, k + 1);
        c[5] = N(i + 1, j, k + 1);
        c[6] = N(i + 1, j + 1, k + 1);
        c[7] = N(i, j + 1, k + 1);
        b->egid[e] = s + 1;
      }
#undef N
  free(np);
  free(ep);
}

void tu_box_free(tu_box *b) {
  free(b->xyz);
  free(b->conn);
  free(b->gid);
  free(b->egid);
}
