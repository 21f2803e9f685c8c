/*
 * acoustic.c -- explicit linear acoustics on hex8 (see acoustic.h).
 *
 * Weak form of p_tt = c^2 lap p:  M p_tt + K p = c^2 int_G N dp/dn, with
 * M the lumped mass (vol/8 per node, the row sum of the trilinear consistent
 * mass) and K = c^2 int grad N . grad N.  For an axis-aligned brick of edges
 * (hx, hy, hz) the trilinear stiffness separates:
 *   K_e = c^2 (hy hz/hx Ax + hx hz/hy Ay + hx hy/hz Az),
 *   Ax_ij = s(a_i,a_j) m(b_i,b_j) m(c_i,c_j), s = +1/-1, m = 1/3 / 1/6,
 * where (a,b,c) in {0,1}^3 are the node's corner indices.
 * Boundaries: on the outer faces the scattered field p - p_inc leaves by the
 * first-order absorbing condition d(p - p_inc)/dn = -(p - p_inc)_t / c, and on
 * the body surface dp/dn_fluid = rho w_tt, with the surface's normal motion w
 * obeying m_s w_tt = -p - k w.
 */
#include "acoustic.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const int corner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                 {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
static double A[3][8][8]; /* Ax, Ay, Az on the unit cube */

static void init_tables(void) {
  static int done = 0;
  if (done) return;
  for (int d = 0; d < 3; d++)
    for (int i = 0; i < 8; i++)
      for (int j = 0; j < 8; j++) {
        double v = 1.0;
        for (int k = 0; k < 3; k++) {
          int same = corner[i][k] == corner[j][k];
          v *= k == d ? (same ? 1.0 : -1.0) : (same ? 1.0 / 3.0 : 1.0 / 6.0);
        }
        A[d][i][j] = v;
      }
  done = 1;
}

static void *xcalloc(size_t n, size_t s) {
  void *p = calloc(n ? n : 1, s);
  if (!p) {
    fprintf(stderr, "acoustic: out of memory\n");
    exit(1);
  }
  return p;
}

double ac_incident(const ac_params *P, const double x[3], double t, double *dpdt) {
  double s = P->dir[0] * x[0] + P->dir[1] * x[1] + P->dir[2] * x[2];
  double tau = t - (s - P->x0) / P->c;
  double w = 2.0 * M_PI * P->frequency;
  if (!P->incident || tau <= 0) {
    if (dpdt) *dpdt = 0;
    return 0;
  }
  /* A smooth start over one period: ramp r(tau) = sin^2 for tau < T. */
  double T = 1.0 / P->frequency, r = 1.0, dr = 0.0;
  if (tau < T) {
    double a = M_PI * tau / (2 * T);
    r = sin(a) * sin(a);
    dr = 2 * sin(a) * cos(a) * M_PI / (2 * T);
  }
  if (dpdt) *dpdt = P->amplitude * (dr * sin(w * tau) + r * w * cos(w * tau));
  return P->amplitude * r * sin(w * tau);
}

static void face_nodes(const int64_t *c, int f, int64_t out[4]) {
  static const int F[6][4] = {{0, 1, 5, 4}, {1, 2, 6, 5}, {2, 3, 7, 6},
                              {0, 4, 7, 3}, {0, 3, 2, 1}, {4, 5, 6, 7}};
  for (int j = 0; j < 4; j++) out[j] = c[F[f][j]];
}

/* Area vector of a planar quad (outward for the owning hex). */
static void quad_area(const double *xyz, const int64_t n[4], double a[3]) {
  const double *p0 = xyz + 3 * n[0], *p1 = xyz + 3 * n[1], *p2 = xyz + 3 * n[2], *p3 = xyz + 3 * n[3];
  double d1[3], d2[3];
  for (int k = 0; k < 3; k++) {
    d1[k] = p2[k] - p0[k];
    d2[k] = p3[k] - p1[k];
  }
  a[0] = 0.5 * (d1[1] * d2[2] - d1[2] * d2[1]);
  a[1] = 0.5 * (d1[2] * d2[0] - d1[0] * d2[2]);
  a[2] = 0.5 * (d1[0] * d2[1] - d1[1] * d2[0]);
}

void ac_global_data(int64_t n_nodes, const double *xyz, int64_t n_hex, const int64_t *conn,
                    int64_t n_outer, const int64_t *outer, int64_t n_body, const int64_t *body,
                    double *mass, double *bnd_area, double *bnd_normal, double *body_area,
                    double *body_normal) {
  memset(mass, 0, (size_t)n_nodes * sizeof(double));
  memset(bnd_area, 0, (size_t)n_nodes * sizeof(double));
  memset(bnd_normal, 0, (size_t)(3 * n_nodes) * sizeof(double));
  memset(body_area, 0, (size_t)n_nodes * sizeof(double));
  memset(body_normal, 0, (size_t)(3 * n_nodes) * sizeof(double));
  for (int64_t e = 0; e < n_hex; e++) {
    const int64_t *c = conn + 8 * e;
    double hx = fabs(xyz[3 * c[1]] - xyz[3 * c[0]]), hy = fabs(xyz[3 * c[3] + 1] - xyz[3 * c[0] + 1]),
           hz = fabs(xyz[3 * c[4] + 2] - xyz[3 * c[0] + 2]);
    for (int j = 0; j < 8; j++) mass[c[j]] += hx * hy * hz / 8.0;
  }
  for (int pass = 0; pass < 2; pass++) {
    int64_t n = pass ? n_body : n_outer;
    const int64_t *fl = pass ? body : outer;
    double *ar = pass ? body_area : bnd_area, *nr = pass ? body_normal : bnd_normal;
    for (int64_t i = 0; i < n; i++) {
      int64_t q[4];
      face_nodes(conn + 8 * fl[2 * i], (int)fl[2 * i + 1], q);
      double a[3];
      quad_area(xyz, q, a);
      double am = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
      /* Body faces belong to fluid hexes: their outward normal points into the
       * body, so the body's outward normal is the opposite. */
      double sg = pass ? -1.0 : 1.0;
      for (int j = 0; j < 4; j++) {
        ar[q[j]] += am / 4.0;
        for (int k = 0; k < 3; k++) nr[3 * q[j] + k] += sg * a[k] / 4.0;
      }
    }
  }
  for (int64_t i = 0; i < n_nodes; i++) {
    double *v = body_normal + 3 * i;
    double m = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (m > 0)
      for (int k = 0; k < 3; k++) v[k] /= m;
  }
}

typedef struct {
  int64_t gid, local;
} gl;
static int cmp_gl(const void *a, const void *b) {
  const gl *x = a, *y = b;
  return x->gid < y->gid ? -1 : x->gid > y->gid;
}

/* Shared nodes: every rank's global ids go to every rank once; each pair of
 * ranks lists the nodes they share in increasing global id. */
static void build_exchange(ac_solver *s, const int64_t *gnode) {
  int rank, size;
  MPI_Comm_rank(s->comm, &rank);
  MPI_Comm_size(s->comm, &size);
  s->n_nbr = 0;
  s->nbr_rank = xcalloc((size_t)size, sizeof(int));
  s->nbr_first = xcalloc((size_t)size + 1, sizeof(int64_t));
  s->nbr_count = xcalloc((size_t)size, sizeof(int64_t));
  if (size == 1) {
    s->nbr_node = xcalloc(1, sizeof(int64_t));
    s->sendbuf = xcalloc(1, sizeof(double));
    s->recvbuf = xcalloc(1, sizeof(double));
    s->shared = xcalloc(1, sizeof(int64_t));
    s->own = xcalloc(1, sizeof(double));
    return;
  }
  int n = (int)s->n_nodes;
  int *counts = xcalloc((size_t)size, sizeof(int)), *displs = xcalloc((size_t)size, sizeof(int));
  MPI_Allgather(&n, 1, MPI_INT, counts, 1, MPI_INT, s->comm);
  int64_t total = 0;
  for (int r = 0; r < size; r++) {
    displs[r] = (int)total;
    total += counts[r];
  }
  int64_t *all = xcalloc((size_t)total, sizeof(int64_t));
  MPI_Allgatherv(gnode, n, MPI_INT64_T, all, counts, displs, MPI_INT64_T, s->comm);
  gl *mine = xcalloc((size_t)n, sizeof(gl));
  for (int64_t i = 0; i < n; i++) mine[i] = (gl){gnode[i], i};
  qsort(mine, (size_t)n, sizeof(gl), cmp_gl);
  int64_t cap = 1024, used = 0;
  s->nbr_node = xcalloc((size_t)cap, sizeof(int64_t));
  gl *theirs = xcalloc((size_t)(total > 0 ? total : 1), sizeof(gl));
  for (int r = 0; r < size; r++) {
    if (r == rank) continue;
    for (int i = 0; i < counts[r]; i++) theirs[i] = (gl){all[displs[r] + i], 0};
    qsort(theirs, (size_t)counts[r], sizeof(gl), cmp_gl);
    int64_t a = 0, b = 0, first = used;
    while (a < n && b < counts[r]) {
      if (mine[a].gid < theirs[b].gid) a++;
      else if (mine[a].gid > theirs[b].gid) b++;
      else {
        if (used == cap) {
          cap *= 2;
          s->nbr_node = realloc(s->nbr_node, (size_t)cap * sizeof(int64_t));
          if (!s->nbr_node) exit(1);
        }
        s->nbr_node[used++] = mine[a].local;
        a++;
        b++;
      }
    }
    if (used > first) {
      s->nbr_rank[s->n_nbr] = r;
      s->nbr_first[s->n_nbr] = first;
      s->nbr_count[s->n_nbr] = used - first;
      s->n_nbr++;
    }
  }
  s->sendbuf = xcalloc((size_t)(used > 0 ? used : 1), sizeof(double));
  s->recvbuf = xcalloc((size_t)(used > 0 ? used : 1), sizeof(double));
  /* distinct shared nodes */
  char *seen = xcalloc((size_t)(n > 0 ? n : 1), 1);
  s->shared = xcalloc((size_t)(used > 0 ? used : 1), sizeof(int64_t));
  s->own = xcalloc((size_t)(used > 0 ? used : 1), sizeof(double));
  for (int64_t k = 0; k < used; k++)
    if (!seen[s->nbr_node[k]]) {
      seen[s->nbr_node[k]] = 1;
      s->shared[s->n_shared++] = s->nbr_node[k];
    }
  free(seen);
  free(theirs);
  free(mine);
  free(all);
  free(counts);
  free(displs);
}

/* Sum f over the ranks sharing each node, in increasing rank order. */
static void assemble(ac_solver *s, double *f) {
  if (s->n_nbr == 0) return;
  int rank;
  MPI_Comm_rank(s->comm, &rank);
  int64_t tot = s->nbr_first[s->n_nbr - 1] + s->nbr_count[s->n_nbr - 1];
  for (int64_t k = 0; k < tot; k++) s->sendbuf[k] = f[s->nbr_node[k]];
  MPI_Request req[2 * 64];
  int nr = 0;
  for (int i = 0; i < s->n_nbr; i++) {
    MPI_Irecv(s->recvbuf + s->nbr_first[i], (int)s->nbr_count[i], MPI_DOUBLE, s->nbr_rank[i], 51,
              s->comm, &req[nr++]);
    MPI_Isend(s->sendbuf + s->nbr_first[i], (int)s->nbr_count[i], MPI_DOUBLE, s->nbr_rank[i], 51,
              s->comm, &req[nr++]);
    if (nr == 2 * 64) {
      MPI_Waitall(nr, req, MPI_STATUSES_IGNORE);
      nr = 0;
    }
  }
  MPI_Waitall(nr, req, MPI_STATUSES_IGNORE);
  /* Own parts per distinct shared node, then restart them from 0 and add all
   * parts in increasing rank order. */
  for (int64_t k = 0; k < s->n_shared; k++) {
    int64_t nd = s->shared[k];
    s->own[k] = f[nd];
    f[nd] = 0.0;
  }
  int own_done = 0;
  for (int i = 0; i <= s->n_nbr; i++) {
    if (!own_done && (i == s->n_nbr || s->nbr_rank[i] > rank)) {
      for (int64_t k = 0; k < s->n_shared; k++) f[s->shared[k]] += s->own[k];
      own_done = 1;
    }
    if (i == s->n_nbr) break;
    for (int64_t k = s->nbr_first[i]; k < s->nbr_first[i] + s->nbr_count[i]; k++)
      f[s->nbr_node[k]] += s->recvbuf[k];
  }
}

int ac_init(ac_solver *s, const ac_params *P, MPI_Comm comm, int64_t n_nodes, const double *X,
            const int64_t *gnode, int64_t n_hex, const int64_t *conn, const double *gmass,
            const double *gbnd_area, const double *gbnd_normal, const double *gbody_area,
            const double *gbody_normal, double cfl) {
  init_tables();
  memset(s, 0, sizeof *s);
  s->P = *P;
  s->comm = comm;
  s->n_nodes = n_nodes;
  s->n_hex = n_hex;
  s->X = X;
  s->conn = conn;
  size_t n = (size_t)n_nodes;
  s->h = xcalloc(3 * (size_t)n_hex, sizeof(double));
  for (int64_t e = 0; e < n_hex; e++) {
    const int64_t *c = conn + 8 * e;
    s->h[3 * e] = fabs(X[3 * c[1]] - X[3 * c[0]]);
    s->h[3 * e + 1] = fabs(X[3 * c[3] + 1] - X[3 * c[0] + 1]);
    s->h[3 * e + 2] = fabs(X[3 * c[4] + 2] - X[3 * c[0] + 2]);
    if (!(s->h[3 * e] > 0 && s->h[3 * e + 1] > 0 && s->h[3 * e + 2] > 0)) {
      fprintf(stderr, "acoustic: element %lld is not an axis-aligned brick\n", (long long)e);
      return 1;
    }
  }
  s->minv = xcalloc(n, sizeof(double));
  s->bnd_area = xcalloc(n, sizeof(double));
  s->bnd_normal = xcalloc(3 * n, sizeof(double));
  s->body_area = xcalloc(n, sizeof(double));
  s->body_normal = xcalloc(3 * n, sizeof(double));
  for (size_t i = 0; i < n; i++) {
    int64_t g = gnode[i];
    s->minv[i] = gmass[g] > 0 ? 1.0 / gmass[g] : 0.0;
    s->bnd_area[i] = gbnd_area[g];
    s->body_area[i] = gbody_area[g];
    for (int k = 0; k < 3; k++) {
      s->bnd_normal[3 * i + k] = gbnd_normal[3 * g + k];
      s->body_normal[3 * i + k] = gbody_normal[3 * g + k];
    }
  }
  s->p = xcalloc(n, sizeof(double));
  s->v = xcalloc(n, sizeof(double));
  s->f = xcalloc(n, sizeof(double));
  s->w = xcalloc(n, sizeof(double));
  s->wv = xcalloc(n, sizeof(double));
  s->wa = xcalloc(n, sizeof(double));
  s->p_inc = xcalloc(n, sizeof(double));
  s->p_sca = xcalloc(n, sizeof(double));
  s->disp = xcalloc(3 * n, sizeof(double));
  s->vel = xcalloc(3 * n, sizeof(double));
  s->acc = xcalloc(3 * n, sizeof(double));
  build_exchange(s, gnode);
  double dt = ac_stable_dt(s, cfl), dtmin = dt;
  MPI_Allreduce(&dt, &dtmin, 1, MPI_DOUBLE, MPI_MIN, comm);
  s->dt = dtmin;
  return 0;
}

double ac_stable_dt(const ac_solver *s, double cfl) {
  double dt = INFINITY;
  for (int64_t e = 0; e < s->n_hex; e++) {
    const double *h = s->h + 3 * e;
    double d = 1.0 / (s->P.c * sqrt(1 / (h[0] * h[0]) + 1 / (h[1] * h[1]) + 1 / (h[2] * h[2])));
    if (d < dt) dt = d;
  }
  return cfl * dt;
}

/* f = -K p over the local elements. */
static void internal_force(const ac_solver *s, const double *p, double *f) {
  memset(f, 0, (size_t)s->n_nodes * sizeof(double));
  double c2 = s->P.c * s->P.c;
  for (int64_t e = 0; e < s->n_hex; e++) {
    const int64_t *c = s->conn + 8 * e;
    const double *h = s->h + 3 * e;
    double wx = c2 * h[1] * h[2] / h[0], wy = c2 * h[0] * h[2] / h[1], wz = c2 * h[0] * h[1] / h[2];
    double pe[8];
    for (int j = 0; j < 8; j++) pe[j] = p[c[j]];
    for (int i = 0; i < 8; i++) {
      double r = 0;
      for (int j = 0; j < 8; j++) r += (wx * A[0][i][j] + wy * A[1][i][j] + wz * A[2][i][j]) * pe[j];
      f[c[i]] -= r;
    }
  }
}

void ac_step(ac_solver *s) {
  const ac_params *P = &s->P;
  double dt = s->dt, t = s->t, c = P->c;
  size_t n = (size_t)s->n_nodes;
  /* Body surface: acceleration from the current pressure. */
  for (size_t i = 0; i < n; i++)
    if (s->body_area[i] > 0 && P->shell_mass > 0)
      s->wa[i] = (-s->p[i] - P->shell_stiffness * s->w[i]) / P->shell_mass;
  internal_force(s, s->p, s->f);
  /* Boundary loads are lumped per node and already global (the same on every
   * rank), so they are added after assembly of the element forces. */
  assemble(s, s->f);
  for (size_t i = 0; i < n; i++) {
    double F = s->f[i], damp = 0.0;
    if (s->bnd_area[i] > 0 && P->absorbing) {
      double dpdt, x[3] = {s->X[3 * i], s->X[3 * i + 1], s->X[3 * i + 2]};
      ac_incident(P, x, t, &dpdt);
      const double *nv = s->bnd_normal + 3 * i; /* area-weighted: |nv| ~ area */
      double dn = P->dir[0] * nv[0] + P->dir[1] * nv[1] + P->dir[2] * nv[2];
      F += c * c * (-(dpdt / c) * dn) + c * s->bnd_area[i] * dpdt;
      damp = c * s->bnd_area[i];
    }
    if (s->body_area[i] > 0) F += c * c * P->rho * s->wa[i] * s->body_area[i];
    double a = dt * damp * s->minv[i] * 0.5;
    s->v[i] = ((1.0 - a) * s->v[i] + dt * s->minv[i] * F) / (1.0 + a);
  }
  for (size_t i = 0; i < n; i++) {
    s->p[i] += dt * s->v[i];
    if (s->body_area[i] > 0) {
      s->wv[i] += dt * s->wa[i];
      s->w[i] += dt * s->wv[i];
    }
  }
  s->t = t + dt;
  for (size_t i = 0; i < n; i++) {
    double x[3] = {s->X[3 * i], s->X[3 * i + 1], s->X[3 * i + 2]};
    s->p_inc[i] = ac_incident(P, x, s->t, NULL);
    s->p_sca[i] = s->p[i] - s->p_inc[i];
    for (int k = 0; k < 3; k++) {
      double nk = s->body_normal[3 * i + k];
      s->disp[3 * i + k] = s->w[i] * nk;
      s->vel[3 * i + k] = s->wv[i] * nk;
      s->acc[3 * i + k] = s->wa[i] * nk;
    }
  }
}

double ac_energy(ac_solver *s) {
  int rank;
  MPI_Comm_rank(s->comm, &rank);
  size_t n = (size_t)s->n_nodes;
  /* A node counts on the lowest rank that holds it. */
  char *skip = xcalloc(n, 1);
  for (int i = 0; i < s->n_nbr; i++)
    if (s->nbr_rank[i] < rank)
      for (int64_t k = s->nbr_first[i]; k < s->nbr_first[i] + s->nbr_count[i]; k++)
        skip[s->nbr_node[k]] = 1;
  double ek = 0, ep = 0;
  for (size_t i = 0; i < n; i++)
    if (!skip[i] && s->minv[i] > 0) ek += 0.5 * s->v[i] * s->v[i] / s->minv[i];
  internal_force(s, s->p, s->f); /* element-wise: each element on one rank */
  for (size_t i = 0; i < n; i++) ep -= 0.5 * s->p[i] * s->f[i];
  free(skip);
  double loc[2] = {ek, ep}, glob[2];
  MPI_Allreduce(loc, glob, 2, MPI_DOUBLE, MPI_SUM, s->comm);
  return glob[0] + glob[1];
}

void ac_free(ac_solver *s) {
  free(s->h);
  free(s->minv);
  free(s->bnd_area);
  free(s->bnd_normal);
  free(s->body_area);
  free(s->body_normal);
  free(s->p);
  free(s->v);
  free(s->f);
  free(s->w);
  free(s->wv);
  free(s->wa);
  free(s->p_inc);
  free(s->p_sca);
  free(s->disp);
  free(s->vel);
  free(s->acc);
  free(s->nbr_rank);
  free(s->nbr_first);
  free(s->nbr_count);
  free(s->nbr_node);
  free(s->sendbuf);
  free(s->recvbuf);
  free(s->shared);
  free(s->own);
  memset(s, 0, sizeof *s);
}
