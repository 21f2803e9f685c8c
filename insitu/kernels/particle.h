/* kernels/particle.h -- a particle in a velocity field: located, advanced (RK2) and walked
 * element to element through the SEVA adjacency (paper: particle traces). */
#ifndef INSITU_PARTICLE_H
#define INSITU_PARTICLE_H

#include "locate.h"

/* The velocity a particle moves in: nodal u1 at time t1 and a copy u0 (3 per
 * node, interleaved) at t0, linear in time between them; u0 == NULL: steady. */
typedef struct ins_flowfield {
  const ins_mesh *m;
  ins_locator *loc;
  const int32_t *nbr;     /* SEVA face adjacency */
  const uint8_t *act;     /* hex activity or NULL */
  const ins_field *u1;
  const double *u0;
  double t0, t1;
  /* Sparse previous velocity: when u0_slot is set, node n's values are
   * u0[3 u0_slot[n] ..]; a node without a slot (-1) is a miss: the current
   * velocity stands in for it and *misses (if set) counts it. */
  const int32_t *u0_slot;
  int64_t *misses;
  ins_hexcache *cache;    /* may be NULL */
} ins_flowfield;

enum { INS_PT_ALIVE = 0, INS_PT_LEFT = 1, INS_PT_STOPPED = 2 };
enum { INS_PT_DONE = 0, INS_PT_OUT = 1, INS_PT_REMOTE = 2 };

/* A particle.  Plain data (it travels between ranks as bytes), except path,
 * which the extract owns.  In stage 0 the particle is at x at time t; in
 * stage 1 it is half-way through a midpoint RK2 step: k1 and dt are known and
 * the midpoint xm is the point being located. */
typedef struct ins_particle {
  double x[3], t;
  double xi[3];          /* natural coordinates of the located point in h */
  double k1[3], xm[3], dt;
  int64_t h;             /* local hex holding the point being evaluated; -1 unknown */
  int64_t hint;          /* on migration: pair index of the face crossed */
  int64_t id;            /* release * n_seeds + seed */
  int32_t release, seed;
  int32_t stage, status, hops, mark; /* mark: recorded at the current step */
  int64_t nsteps;        /* RK2 steps taken */
  int64_t npath, path_cap;
  double *path;          /* recorded points, owned by the extract */
  double u[3];           /* velocity at x, t when have_u (the next step's k1) */
  int32_t have_u, pad_;
} ins_particle;

/* Velocity at natural coordinates xi of hex h at time t. */
void ins_flow_velocity(const ins_flowfield *f, int64_t h, const double xi[3], double t,
                       double u[3]);
/* Advance p (located: p->h >= 0) to t_end by midpoint RK2 steps of at most
 * dt_max: k1 = u(x, t), xm = x + dt/2 k1, x' = x + dt u(xm, t + dt/2).  Each
 * point is found by walking from the element of the previous one.  Returns
 * INS_PT_DONE (p at t_end, located), INS_PT_OUT (p left the mesh or entered a
 * failed element; p->status = INS_PT_LEFT, p->x is its last position inside)
 * or INS_PT_REMOTE (the point being located lies beyond the remote face *slot:
 * continue on the rank that owns the other side).  on_step (may be NULL) is
 * called after every completed RK2 step. */
int ins_particle_advance(const ins_flowfield *f, ins_particle *p, double t_end, double dt_max,
                         int64_t *slot, void (*on_step)(void *user, ins_particle *p), void *user);
/* Locate the point p is evaluating (x in stage 0, xm in stage 1) by walking
 * from hex h0 (or a global search when h0 < 0); returns INS_PT_DONE when found
 * (p->h, p->xi set), else INS_PT_OUT or INS_PT_REMOTE (*slot). */
int ins_particle_locate(const ins_flowfield *f, ins_particle *p, int64_t h0, int64_t *slot);

#endif
