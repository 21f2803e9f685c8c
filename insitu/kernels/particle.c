/* kernels/particle.c -- particles in a velocity field known at element nodes:
 * the velocity by the element's shape functions, located by the inverse
 * isoparametric map, advanced by RK2 (Heun) with a step bounded by the element
 * size, walking element to element through the SEVA face adjacency. */
#include "particle.h"

#include <math.h>
#include <string.h>


/* Previous velocity of node n (sparse or full), or NULL on a miss. */
static inline const double *prev_velocity(const ins_flowfield *f, int64_t n) {
  if (!f->u0_slot) return f->u0 + 3 * n;
  int32_t k = f->u0_slot[n];
  return k >= 0 ? f->u0 + 3 * (int64_t)k : NULL;
}

void ins_flow_velocity(const ins_flowfield *f, int64_t h, const double xi[3], double t,
                       double u[3]) {
  double N[8];
  ins_hex8_shape(xi, N);
  double s = 1.0;
  if (f->u0 && f->t1 > f->t0) s = (t - f->t0) / (f->t1 - f->t0);
  const bool mix = f->u0 && s != 1.0;
  double a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
  ins_hexcache_entry *en = f->cache && f->cache->n ? ins_hexcache_get(f->cache, f->m, h) : NULL;
  if (en) {
    /* The element's nodal velocities, read once per step. */
    if (en->vel < 1) {
      for (int j = 0; j < 8; j++)
        for (int c = 0; c < 3; c++) en->u1[j][c] = ins_field_nodal_get(f->u1, en->nodes[j], c);
      en->vel = 1;
    }
    if (mix && en->vel < 2) {
      for (int j = 0; j < 8; j++) {
        const double *w = prev_velocity(f, en->nodes[j]);
        if (!w) { /* outside the cached neighbourhood: the current value stands in */
          w = en->u1[j];
          if (f->misses) (*f->misses)++;
        }
        for (int c = 0; c < 3; c++) en->u0[j][c] = w[c];
      }
      en->vel = 2;
    }
    for (int j = 0; j < 8; j++) {
      for (int c = 0; c < 3; c++) a[c] += N[j] * en->u1[j][c];
      if (mix)
        for (int c = 0; c < 3; c++) b[c] += N[j] * en->u0[j][c];
    }
  } else {
    int64_t nodes[8];
    ins_loc_hex_nodes(f->m, h, nodes);
    for (int j = 0; j < 8; j++) {
      double v[3];
      for (int c = 0; c < 3; c++) v[c] = ins_field_nodal_get(f->u1, nodes[j], c);
      for (int c = 0; c < 3; c++) a[c] += N[j] * v[c];
      if (!mix) continue;
      const double *w = prev_velocity(f, nodes[j]);
      if (!w) { /* outside the cached neighbourhood: the current value stands in */
        w = v;
        if (f->misses) (*f->misses)++;
      }
      for (int c = 0; c < 3; c++) b[c] += N[j] * w[c];
    }
  }
  for (int c = 0; c < 3; c++) u[c] = mix ? (1.0 - s) * b[c] + s * a[c] : a[c];
}

/* Locate point q by walking from h0 (a global search when h0 < 0). */
static inline int locate_point(const ins_flowfield *f, const double q[3], int64_t h0, int64_t *h,
                               double xi[3], int64_t *slot) {
  *slot = -1;
  if (h0 < 0) return ins_loc_find(f->loc, f->m, f->act, q, h, xi) ? INS_PT_DONE : INS_PT_OUT;
  ins_walk_result r =
      ins_loc_walk_cached(f->loc, f->cache, f->m, f->nbr, f->act, q, h0, h, xi, slot, NULL);
  if (r == INS_WALK_REMOTE) return INS_PT_REMOTE;
  return r == INS_WALK_FOUND ? INS_PT_DONE : INS_PT_OUT;
}

int ins_particle_locate(const ins_flowfield *f, ins_particle *p, int64_t h0, int64_t *slot) {
  int64_t h;
  double xi[3];
  int r = locate_point(f, p->stage == 0 ? p->x : p->xm, h0, &h, xi, slot);
  if (r != INS_PT_DONE) return r;
  p->h = h;
  memcpy(p->xi, xi, sizeof xi);
  return INS_PT_DONE;
}

int ins_particle_advance(const ins_flowfield *f, ins_particle *p, double t_end, double dt_max,
                         int64_t *slot, void (*on_step)(void *user, ins_particle *p), void *user) {
  *slot = -1;
  if (f->cache) {
    f->cache->pf_u = f->u1;
    f->cache->pf_nbr = f->nbr;
    f->cache->pf_act = f->act;
    f->cache->cursor = -1; /* a walk of its own through the kept table */
  }
  const double te = fabs(t_end), eps = 1e-12 * (dt_max > te ? dt_max : te),
               dt_full = dt_max * (1 + 1e-9);
  for (;;) {
    if (p->stage == 0) {
      double rest = t_end - p->t;
      if (!(rest > eps)) return INS_PT_DONE;
      double dt = rest <= dt_full ? rest : dt_max;
      double k1[3];
      if (p->have_u) /* recorded at this very point and time */
        memcpy(k1, p->u, sizeof k1);
      else
        ins_flow_velocity(f, p->h, p->xi, p->t, k1);
      p->have_u = 0;
      for (int c = 0; c < 3; c++) {
        p->k1[c] = k1[c];
        p->xm[c] = p->x[c] + 0.5 * dt * k1[c];
      }
      p->dt = dt;
      p->stage = 1;
      int r = ins_particle_locate(f, p, p->h, slot);
      if (r == INS_PT_REMOTE) return r;
      if (r == INS_PT_OUT) {
        p->stage = 0;
        p->status = INS_PT_LEFT;
        return r;
      }
    }
    /* stage 1: the midpoint is located in p->h */
    double k2[3];
    ins_flow_velocity(f, p->h, p->xi, p->t + 0.5 * p->dt, k2);
    double xn[3], xin[3];
    for (int c = 0; c < 3; c++) xn[c] = p->x[c] + p->dt * k2[c];
    int64_t hn;
    int r = locate_point(f, xn, p->h, &hn, xin, slot);
    if (r == INS_PT_OUT) {
      p->stage = 0;
      p->status = INS_PT_LEFT;
      return r;
    }
    /* The step is complete whether or not the new point is on this rank. */
    memcpy(p->x, xn, sizeof xn);
    p->t += p->dt;
    p->stage = 0;
    p->nsteps++;
    if (r == INS_PT_REMOTE) {
      p->h = -1;
      return r;
    }
    p->h = hn;
    memcpy(p->xi, xin, sizeof xin);
    if (on_step) on_step(user, p);
  }
}

