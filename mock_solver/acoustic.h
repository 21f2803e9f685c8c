/*
 * acoustic.h -- a real explicit solver for the linear acoustic wave equation
 * p_tt = c^2 lap(p) on an axis-aligned hex8 grid, with lumped mass, central
 * differences (leapfrog) at a stable time step computed from the mesh, an
 * incident plane wave entering through first-order absorbing (Engquist-Majda)
 * boundaries that let the scattered field out, and an elastic body whose
 * surface nodes respond to the fluid pressure and push back on it.
 *
 * Distributed: each rank owns some elements; nodes shared between ranks get
 * their internal forces summed over the ranks in rank order, so every copy of
 * a shared node carries bit-identical values.
 */
#ifndef MOCK_ACOUSTIC_H
#define MOCK_ACOUSTIC_H

#include <stdint.h>
#include <mpi.h>

typedef struct ac_params {
  double c, rho;          /* sound speed, fluid density */
  double amplitude;       /* incident plane wave amplitude */
  double frequency;       /* incident frequency (Hz) */
  double dir[3];          /* propagation direction (unit) */
  double x0;              /* the wave front is at dir.x = x0 at t = 0 */
  double shell_mass;      /* body surface mass per area (rho_s h) */
  double shell_stiffness; /* spring per area holding the body surface */
  int absorbing;          /* 1: absorbing outer boundary, 0: rigid walls */
  int incident;           /* 1: drive the incident wave */
} ac_params;

/* The solver on one rank.  Arrays of n_nodes unless stated. */
typedef struct ac_solver {
  ac_params P;
  MPI_Comm comm;
  int64_t n_nodes, n_hex;
  const double *X;        /* 3*n_nodes reference coordinates (borrowed) */
  const int64_t *conn;    /* 8*n_hex local 0-based (borrowed) */
  double *h;              /* 3*n_hex element edge lengths */
  double *minv;           /* inverse lumped mass (0 where no mass) */
  double *bnd_area;       /* lumped outer-boundary area per node */
  double *bnd_normal;     /* 3*n: outward normal of the outer boundary (area weighted) */
  double *body_area;      /* lumped body-surface area per node */
  double *body_normal;    /* 3*n: unit normal out of the body (into the fluid) */
  double *p, *v, *f;      /* pressure, dp/dt, force scratch */
  double *w, *wv, *wa;    /* body surface normal displacement, velocity, acceleration */
  double *p_inc, *p_sca;  /* incident and scattered pressure (output fields) */
  double *disp, *vel, *acc; /* 3*n body displacement/velocity/acceleration vectors */
  double dt;              /* stable step used */
  double t;
  /* shared-node exchange */
  int n_nbr;
  int *nbr_rank;
  int64_t *nbr_first, *nbr_count, *nbr_node;
  double *sendbuf, *recvbuf;
  int64_t n_shared;
  int64_t *shared;        /* distinct shared nodes */
  double *own;            /* this rank's part at each shared node */
} ac_solver;

/* Set up on this rank's part: X/conn borrowed; gnode = global node ids;
 * global_area/normal arrays (indexed by global node) give the outer boundary
 * and body surface data computed on the global mesh, so every rank sees the
 * same values without communication; gmass the lumped mass per global node.
 * Collective (builds the shared-node exchange).  Returns 0 on success. */
int ac_init(ac_solver *s, const ac_params *P, MPI_Comm comm, int64_t n_nodes, const double *X,
            const int64_t *gnode, int64_t n_hex, const int64_t *conn, const double *gmass,
            const double *gbnd_area, const double *gbnd_normal, const double *gbody_area,
            const double *gbody_normal, double cfl);

/* Global lumped mass and boundary data on a global hex mesh (every rank calls
 * it on the same global mesh).  Outer boundary and body-surface faces are given
 * as (hex, local face) pairs; the body is where there are no hexes. */
void ac_global_data(int64_t n_nodes, const double *xyz, int64_t n_hex, const int64_t *conn,
                    int64_t n_outer, const int64_t *outer_faces, int64_t n_body,
                    const int64_t *body_faces, double *mass, double *bnd_area,
                    double *bnd_normal, double *body_area, double *body_normal);

/* Stable time step of the grid (CFL number cfl <= 1). */
double ac_stable_dt(const ac_solver *s, double cfl);
/* Advance one step of dt.  Collective. */
void ac_step(ac_solver *s);
/* Discrete energy (kinetic + potential) of the fluid, summed over ranks
 * (shared nodes counted once).  Collective. */
double ac_energy(ac_solver *s);
/* Incident pressure and its time derivative at x, t. */
double ac_incident(const ac_params *P, const double x[3], double t, double *dpdt);
void ac_free(ac_solver *s);

#endif
