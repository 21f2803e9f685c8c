/*
 * extracts/particles.c -- the `particles` extract (paper, "Particle Traces").
 *
 * A rake of seeds (points, a line or a plane) is released at a given time, and
 * optionally again at a fixed interval (time lines).  Particles move through
 * the time-dependent velocity by midpoint second-order Runge-Kutta; between two
 * solver steps the velocity is linear in time between the previous step's
 * nodal values (the extract keeps a copy) and the current ones, and in space it
 * is the element's own trilinear interpolant.  Each new point is found by
 * walking from the element of the last one through the SEVA face adjacency
 * (locate.c); only when the walk fails does the global index search.
 *
 * Streamlines (mode: streamlines) integrate the same way through the current
 * field held fixed, from the rake, at every output step.
 *
 * Under MPI a particle whose next point lies beyond a partition face is sent,
 * with its path so far and the state of its RK2 step, to the rank that owns the
 * element on the other side (the two sides of a partition face know each other
 * by their pair index, seva/partition_match.c), which resumes it there.  The velocity at a
 * point is evaluated in the same element on every partition, so the paths are
 * the same at any number of ranks.  The run is collective: every rank takes
 * part in every exchange round even after a local error.
 */
#include "alloc.h"
#include "clock.h"
#include "context.h"
#include "fields.h"
#include "particles.h"
#include "particle.h"
#include "worker.h"

#include <limits.h>
#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>
#ifdef _OPENMP
#include <omp.h>
#endif

/* ---------------------------------------------------------------- extract */

enum { RAKE_POINTS, RAKE_LINE, RAKE_PLANE };

typedef struct trace {
  int mode;                 /* 0 pathlines, 1 streamlines */
  const char *velocity;
  int rake;
  int n_seeds;
  double *seeds;            /* 3 per seed */
  int rake_dim[2];          /* plane: nu, nv; line: n, 1; points: n, 1 */
  double release, release_every;
  long max_releases;
  long substeps;
  double max_dt;
  bool paths, time_lines;
  bool streaklines;         /* one polyline per seed through the particles it released */
  long max_points;
  double step;              /* streamlines: integration step (time) */
  long max_steps;
  long out_every;           /* output cadence (the extract runs every step) */
  bool static_mesh;         /* skip the per-step check for moved nodes */
  int prev_velocity;        /* 0: sparse (near the particles), 1: full copy */
  /* state */
  ins_locator loc;
  ins_particle *P;
  int64_t np, p_cap;
  int stride;               /* doubles per path point: x y z t speed + fields */
  int nfv;                  /* field values per point */
  ins_field **fl;           /* ex->fields resolved for this step */
  int nfl;
  double *u0;               /* previous step's velocity: 3 per node, or 3 per cached node */
  int64_t u0_cap;
  /* Sparse previous velocity: the nodes of the elements within reach of every
   * particle (and of the seeds while releases are pending). */
  bool u0_sparse;           /* u0 holds the values of u0_nodes (u0_slot maps nodes to them) */
  int32_t *u0_slot;         /* per node: index into u0_nodes, -1 */
  int64_t *u0_nodes, u0_n, u0_nodes_cap;
  int32_t *stamp;           /* per hex: last neighbourhood search that reached it */
  int32_t stamp_cur;
  int64_t *bfs, bfs_cap;
  int64_t *rem, rem_cap;    /* remote faces reached by one neighbourhood search */
  int64_t *seed_h;          /* per seed: its element at the last search, -1 */
  int64_t u0_misses;        /* lookups of this step outside the cached nodes */
  int64_t n_u0_misses;      /* over the run */
  int64_t n_sparse_steps, n_full_steps;
  int64_t n_ball_imports;   /* neighbourhood searches continued for other ranks (over the run) */
  bool sparse_off;          /* a miss happened: full copies from then on */
  /* Streamlines: the path buffers of the last output step, reused by the
   * next one (no reallocation while the lines grow again). */
  struct path_buf { double *p; int64_t cap; } *pool;
  int64_t npool, pool_cap;
  ins_hexcache hc;          /* per-hex data of the particle kernel, reset every step */
  /* One per thread (streamlines on several threads), each in its own cache
   * lines: the threads count hits and misses in them at every lookup. */
  struct hc_slot { ins_hexcache c; char pad[128]; } *hcs;
  int nhcs;
  /* What the walks learnt about the visited hexes, kept across steps while
   * the activity is unchanged (act_version); their geometry only while the
   * mesh is static. */
  ins_hexgeom geo;
  uint64_t geo_act;
  bool geo_fixed;           /* the geometry in geo is trusted: the mesh was static since */
  struct helper *hp;        /* the second thread of two-thread streamlines (NULL: none yet) */
  double t0;
  bool have_u0;
  long next_release;        /* index of the next release */
  int64_t n_released, n_lost_seeds, n_migrations;
  ins_status err;           /* first local error of this step, carried through collectives */
  ins_context ctx;
} trace;

static const char *const mode_words[] = {"pathlines", "streamlines", NULL};
static const char *const prev_words[] = {"sparse", "full", NULL};

static ins_status vec3_at(ins_context ctx, ins_cfg_node *n, double v[3]) {
  if (n->kind != INS_CFG_SEQ || n->n != 3)
    return ins_cfg_error(&ctx->err, &ctx->cfg, n, "expected a point [x, y, z]");
  for (int i = 0; i < 3; i++) {
    ins_cfg_node *c = n->child[i];
    char *end = NULL;
    if (c->kind != INS_CFG_SCALAR || !c->value || !*c->value)
      return ins_cfg_error(&ctx->err, &ctx->cfg, c, "expected a number");
    v[i] = strtod(c->value, &end);
    if (*end || !isfinite(v[i]))
      return ins_cfg_error(&ctx->err, &ctx->cfg, c, "expected a finite number, got '%s'",
                           c->value);
    c->used = true;
  }
  n->used = true;
  return INS_OK;
}

static ins_status parse_rake(ins_context ctx, ins_extract *ex, trace *T, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  ins_cfg_node *r = ins_cfg_get(node, "seeds");
  if (!r) return ins_cfg_error(e, cfg, node, "missing key 'seeds' (points, line or plane)");
  if (r->kind != INS_CFG_MAP || r->n != 1)
    return ins_cfg_error(e, cfg, r, "expected a map with one of 'points', 'line' or 'plane'");
  ins_cfg_node *pts = ins_cfg_get(r, "points"), *line = ins_cfg_get(r, "line"),
               *plane = ins_cfg_get(r, "plane");
  int n;
  if (pts) {
    if (pts->kind != INS_CFG_SEQ || pts->n < 1)
      return ins_cfg_error(e, cfg, pts, "expected a list of points [[x, y, z], ...]");
    T->rake = RAKE_POINTS;
    T->n_seeds = pts->n;
    T->rake_dim[0] = pts->n;
    T->rake_dim[1] = 1;
    T->seeds = ins_malloc((size_t)pts->n * 3 * sizeof *T->seeds);
    INS_CHECK(e, T->seeds, INS_ERR_NOMEM, "out of memory for the seeds of '%s'", ex->name);
    for (int i = 0; i < pts->n; i++) INS_TRY(vec3_at(ctx, pts->child[i], T->seeds + 3 * i));
  } else if (line) {
    if (line->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, line, "expected a map");
    double a[3], b[3];
    long cnt;
    INS_CHECK(e, ins_cfg_get(line, "from") && ins_cfg_get(line, "to"), INS_ERR_CONFIG,
              "%s:%d:%d: extracts.%s.seeds.line: needs 'from' and 'to'", cfg->file, line->line,
              line->col, ex->name);
    INS_TRY(ins_cfg_doubles(e, cfg, line, "from", 3, 3, a, &n));
    INS_TRY(ins_cfg_doubles(e, cfg, line, "to", 3, 3, b, &n));
    INS_TRY(ins_cfg_int(e, cfg, line, "count", 10, 1, 1000000, &cnt));
    T->rake = RAKE_LINE;
    T->n_seeds = (int)cnt;
    T->rake_dim[0] = (int)cnt;
    T->rake_dim[1] = 1;
    T->seeds = ins_malloc((size_t)cnt * 3 * sizeof *T->seeds);
    INS_CHECK(e, T->seeds, INS_ERR_NOMEM, "out of memory for the seeds of '%s'", ex->name);
    for (long i = 0; i < cnt; i++) {
      double s = cnt > 1 ? (double)i / (double)(cnt - 1) : 0.5;
      for (int d = 0; d < 3; d++) T->seeds[3 * i + d] = a[d] + s * (b[d] - a[d]);
    }
  } else if (plane) {
    if (plane->kind != INS_CFG_MAP) return ins_cfg_error(e, cfg, plane, "expected a map");
    double o[3], u[3], v[3], dims[2];
    INS_CHECK(e, ins_cfg_get(plane, "origin") && ins_cfg_get(plane, "u") && ins_cfg_get(plane, "v"),
              INS_ERR_CONFIG, "%s:%d:%d: extracts.%s.seeds.plane: needs 'origin', 'u' and 'v'",
              cfg->file, plane->line, plane->col, ex->name);
    INS_TRY(ins_cfg_doubles(e, cfg, plane, "origin", 3, 3, o, &n));
    INS_TRY(ins_cfg_doubles(e, cfg, plane, "u", 3, 3, u, &n));
    INS_TRY(ins_cfg_doubles(e, cfg, plane, "v", 3, 3, v, &n));
    dims[0] = dims[1] = 5;
    if (ins_cfg_get(plane, "dims")) INS_TRY(ins_cfg_doubles(e, cfg, plane, "dims", 2, 2, dims, &n));
    for (int k = 0; k < 2; k++)
      if (!(dims[k] >= 1 && dims[k] <= 10000 && dims[k] == floor(dims[k])))
        return ins_cfg_error(e, cfg, ins_cfg_get(plane, "dims"),
                             "dims must be whole numbers in 1..10000");
    T->rake = RAKE_PLANE;
    T->rake_dim[0] = (int)dims[0];
    T->rake_dim[1] = (int)dims[1];
    T->n_seeds = T->rake_dim[0] * T->rake_dim[1];
    if (T->n_seeds > 1000000)
      return ins_cfg_error(e, cfg, ins_cfg_get(plane, "dims"), "more than 10^6 seeds");
    T->seeds = ins_malloc((size_t)T->n_seeds * 3 * sizeof *T->seeds);
    INS_CHECK(e, T->seeds, INS_ERR_NOMEM, "out of memory for the seeds of '%s'", ex->name);
    for (int j = 0; j < T->rake_dim[1]; j++)
      for (int i = 0; i < T->rake_dim[0]; i++) {
        double a = T->rake_dim[0] > 1 ? (double)i / (T->rake_dim[0] - 1) : 0.5;
        double b = T->rake_dim[1] > 1 ? (double)j / (T->rake_dim[1] - 1) : 0.5;
        for (int d = 0; d < 3; d++)
          T->seeds[3 * (j * T->rake_dim[0] + i) + d] = o[d] + a * u[d] + b * v[d];
      }
  } else {
    return ins_cfg_error(e, cfg, r, "expected one of 'points', 'line' or 'plane'");
  }
  return INS_OK;
}

static ins_status tr_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  const ins_cfg *cfg = &ctx->cfg;
  trace *T = ins_calloc(1, sizeof *T);
  INS_CHECK(e, T, INS_ERR_NOMEM, "out of memory for particle extract '%s'", ex->name);
  ex->priv = T;
  T->ctx = ctx;
  if (ex->displacement_field)
    return ins_cfg_error(e, cfg, ins_cfg_get(node, "displacement_field"),
                         "particles move through the mesh as the solver moves it; "
                         "displacement_field is not supported here");
  INS_TRY(ins_cfg_enum(e, cfg, node, "mode", mode_words, 0, &T->mode));
  INS_TRY(ins_cfg_string(e, cfg, node, "velocity", "velocity", &T->velocity));
  INS_TRY(ins_extract_need_field(ctx, T->velocity)); /* output.overlap copies it */
  INS_TRY(parse_rake(ctx, ex, T, node));
  INS_TRY(ins_cfg_double(e, cfg, node, "release", -INFINITY, -1e300, 1e300, &T->release));
  INS_TRY(ins_cfg_double(e, cfg, node, "release_every", 0.0, 0.0, 1e300, &T->release_every));
  INS_TRY(ins_cfg_int(e, cfg, node, "releases", 0, 0, 1000000000, &T->max_releases));
  INS_TRY(ins_cfg_int(e, cfg, node, "substeps", 4, 1, 100000, &T->substeps));
  INS_TRY(ins_cfg_double(e, cfg, node, "max_dt", 0.0, 0.0, 1e300, &T->max_dt));
  INS_TRY(ins_cfg_bool(e, cfg, node, "paths", true, &T->paths));
  INS_TRY(ins_cfg_bool(e, cfg, node, "time_lines", false, &T->time_lines));
  INS_TRY(ins_cfg_bool(e, cfg, node, "streaklines", false, &T->streaklines));
  INS_TRY(ins_cfg_int(e, cfg, node, "max_points", 0, 0, 1000000000, &T->max_points));
  INS_TRY(ins_cfg_double(e, cfg, node, "step", 0.0, 0.0, 1e300, &T->step));
  INS_TRY(ins_cfg_int(e, cfg, node, "max_steps", 1000, 1, 100000000, &T->max_steps));
  INS_TRY(ins_cfg_bool(e, cfg, node, "static_mesh", false, &T->static_mesh));
  INS_TRY(ins_cfg_enum(e, cfg, node, "previous_velocity", prev_words, 0, &T->prev_velocity));
  if (T->mode == 1 && !(T->step > 0))
    return ins_cfg_error(e, cfg, node, "streamlines need 'step' (the integration step, > 0)");
  if (T->streaklines && T->mode == 1)
    return ins_cfg_error(e, cfg, ins_cfg_get(node, "streaklines"),
                         "streaklines belong to pathlines (released particles), not to "
                         "streamlines");
  if (T->time_lines && T->mode == 1)
    return ins_cfg_error(e, cfg, ins_cfg_get(node, "time_lines"),
                         "time lines belong to pathlines, not to streamlines");
  return INS_OK;
}

static ins_status tr_prepare(ins_context ctx, ins_extract *ex) {
  trace *T = ex->priv;
  if (!ins_field_known(ctx, T->velocity))
    return ins_cfg_error(&ctx->err, &ctx->cfg,
                         ins_cfg_get(ex->node, "velocity") ? ins_cfg_get(ex->node, "velocity")
                                                           : ex->node,
                         "unknown field '%s' (not registered by the solver and not derivable)",
                         T->velocity);
  /* Particles move every step; files are written at the extract's cadence. */
  if (T->out_every == 0) T->out_every = ex->every > 0 ? ex->every : 1;
  ex->every = 1;
  ins_loc_free(&T->loc);
  ins_hexgeom_clear(&T->geo); /* a new commit: hex numbers and nodes anew */
  T->have_u0 = false;
  /* A commit (retried) may have changed the mesh: node and hex maps anew. */
  ins_free(T->u0_slot);
  ins_free(T->stamp);
  ins_free(T->seed_h);
  T->u0_slot = NULL;
  T->stamp = NULL;
  T->seed_h = NULL;
  T->u0_n = 0;
  T->u0_sparse = false;
  return INS_OK;
}

/* ---------------------------------------------------------------- paths */

/* Append the particle's current point (position, time, speed, fields). */
static ins_status record_e(trace *T, ins_particle *p, const ins_flowfield *f, ins_err *e) {
  ins_context ctx = T->ctx;
  if (T->max_points > 0 && p->npath >= T->max_points) {
    memmove(p->path, p->path + T->stride,
            (size_t)(p->npath - 1) * (size_t)T->stride * sizeof *p->path);
    p->npath--;
  }
  if ((p->npath + 1) * T->stride > p->path_cap) /* (the common case: room left) */
    INS_TRY(ins_reserve(e, (void **)&p->path, &p->path_cap, (p->npath + 1) * T->stride,
                        sizeof *p->path));
  double *q = p->path + p->npath * T->stride;
  q[0] = p->x[0];
  q[1] = p->x[1];
  q[2] = p->x[2];
  q[3] = p->t;
  double u[3] = {NAN, NAN, NAN};
  if (p->h >= 0) {
    ins_flow_velocity(f, p->h, p->xi, p->t, u);
    /* the next RK2 step starts with this very evaluation */
    memcpy(p->u, u, sizeof u);
    p->have_u = 1;
  }
  q[4] = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  int64_t nodes[8];
  double N[8];
  bool ok = T->nfl > 0 && p->h >= 0 && ins_loc_hex_nodes(&ctx->mesh, p->h, nodes);
  if (ok) ins_hex8_shape(p->xi, N);
  int k = 5;
  for (int i = 0; i < T->nfl; i++) {
    if (ok)
      ins_loc_sample(&ctx->mesh, T->fl[i], p->h, nodes, N, q + k);
    else
      for (int c = 0; c < T->fl[i]->ncomp; c++) q[k + c] = NAN;
    k += T->fl[i]->ncomp;
  }
  p->npath++;
  return INS_OK;
}

static ins_status record(trace *T, ins_particle *p, const ins_flowfield *f) {
  return record_e(T, p, f, &T->ctx->err);
}

typedef struct step_ctx {
  trace *T;
  const ins_flowfield *f;
  ins_err *e;       /* where a failure's message goes */
  ins_status *st;   /* the first failure */
} step_ctx;

/* Streamlines record every integration step. */
static void on_stream_step(void *user, ins_particle *p) {
  step_ctx *s = user;
  if (*s->st != INS_OK) return;
  ins_status st = record_e(s->T, p, s->f, s->e);
  if (st != INS_OK) *s->st = st; /* written only on failure: it may share a line with others' */
}

static void particle_free(ins_particle *p) {
  ins_free(p->path);
  p->path = NULL;
  p->npath = p->path_cap = 0;
}

static ins_status add_particle(trace *T, const ins_particle *p) {
  INS_TRY(ins_reserve(&T->ctx->err, (void **)&T->P, &T->p_cap, T->np + 1, sizeof *T->P));
  T->P[T->np++] = *p;
  return INS_OK;
}

/* The element of each seed at its last search (-1: none), allocated once. */
static ins_status seed_hints(trace *T) {
  if (T->seed_h) return INS_OK;
  T->seed_h = ins_malloc((size_t)(T->n_seeds > 0 ? T->n_seeds : 1) * sizeof *T->seed_h);
  INS_CHECK(&T->ctx->err, T->seed_h, INS_ERR_NOMEM, "out of memory for the seeds");
  for (int i = 0; i < T->n_seeds; i++) T->seed_h[i] = -1;
  return INS_OK;
}

/* Seed i in a local active hex: walked from its hex of the last search
 * (found there at once unless the mesh moved or the hex failed: no global
 * search, so the moved-node check of a mesh that may move is not needed),
 * else the global search.  The same hex and natural coordinates as the
 * global search found the last time while nothing moved. */
static bool find_seed(trace *T, const ins_flowfield *f, int i, int64_t *h, double xi[3]) {
  const ins_mesh *m = f->m;
  const double *q = T->seeds + 3 * i;
  int64_t slot, h0 = T->seed_h[i];
  bool found = h0 >= 0 && h0 < ins_mesh_n_cells(m)
                   ? ins_loc_walk(f->loc, m, f->nbr, f->act, q, h0, h, xi, &slot, NULL) ==
                         INS_WALK_FOUND
                   : ins_loc_find(f->loc, m, f->act, q, h, xi);
  T->seed_h[i] = found ? *h : -1;
  return found;
}

/* Release the rake at time tr: every rank looks for every seed in its hexes;
 * the lowest rank that found a seed owns its particle.  Collective. */
static ins_status release_rake(trace *T, const ins_flowfield *f, long k, double tr) {
  ins_context ctx = T->ctx;
  int n = T->n_seeds;
  int32_t *own = ins_malloc((size_t)n * sizeof *own);
  int64_t *hs = ins_malloc((size_t)n * sizeof *hs);
  double *xis = ins_malloc((size_t)n * 3 * sizeof *xis);
  ins_status st = INS_OK;
  if (!own || !hs || !xis) {
    st = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory releasing particles");
    n = 0;
  }
  if (st == INS_OK) st = seed_hints(T);
  for (int i = 0; i < n; i++) {
    bool found = T->err == INS_OK && st == INS_OK && find_seed(T, f, i, &hs[i], xis + 3 * i);
    own[i] = found ? ctx->rank : INT_MAX;
  }
  /* Every rank takes part even after a local failure (n == 0 there is not
   * allowed: the reduction must have the same count everywhere). */
  int32_t dummy = INT_MAX;
  int cnt = T->n_seeds;
  int32_t *buf = own ? own : &dummy;
  if (!own) cnt = 1;
  bool all_ok;
  ins_status ast = ins_comm_all(ctx->comm, &ctx->err, own != NULL, &all_ok, "releasing particles");
  if (ast != INS_OK) st = ast;
  if (all_ok && ctx->size > 1 &&
      ins_mpi_allreduce(MPI_IN_PLACE, buf, cnt, MPI_INT32_T, MPI_MIN, ctx->comm) != MPI_SUCCESS)
    st = INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed releasing particles");
  for (int i = 0; all_ok && st == INS_OK && i < n; i++) {
    if (own[i] == INT_MAX) {
      T->n_lost_seeds++;
      continue;
    }
    if (own[i] != ctx->rank) continue;
    ins_particle p;
    memset(&p, 0, sizeof p);
    memcpy(p.x, T->seeds + 3 * i, sizeof p.x);
    memcpy(p.xi, xis + 3 * i, sizeof p.xi);
    p.t = tr;
    p.h = hs[i];
    p.id = (int64_t)k * T->n_seeds + i;
    p.release = (int32_t)k;
    p.seed = i;
    p.status = INS_PT_ALIVE;
    p.mark = tr == ctx->time; /* released at the step's time: already recorded there */
    if (T->npool > 0) { /* a buffer of the last streamlines */
      T->npool--;
      p.path = T->pool[T->npool].p;
      p.path_cap = T->pool[T->npool].cap;
    }
    st = record(T, &p, f);
    if (st == INS_OK) st = add_particle(T, &p);
    if (st != INS_OK) particle_free(&p);
    T->n_released++;
  }
  ins_free(own);
  ins_free(hs);
  ins_free(xis);
  return st;
}

/* ---------------------------------------------------------------- migration */

static int peer_of(const ins_seva *s, int64_t r) {
  for (int q = 0; q < s->n_peers; q++)
    if (r >= s->peer_first[q] && r < s->peer_first[q] + s->peer_count[q]) return q;
  return -1;
}

typedef struct outbox {
  char *buf;
  int64_t len, cap;
} outbox;

/* Two-thread streamlines: a helper thread, started once and asleep between
 * steps, and the caller's thread share the lines of a step.  The caller
 * takes lines from the front, the helper from the back (each keeps runs of
 * neighbouring lines, which share elements in its cache); the caller does
 * not wait for the helper to wake up -- only for the lines it took.  (With an
 * OpenMP team the step waited for the second thread to arrive, milliseconds
 * on a virtual machine whose idle core must be woken, even when the caller
 * could have done every line meanwhile.)  A claim is one compare-and-swap on
 * ticket = job (16 bits) | first unclaimed line (24) | end of them (24), so
 * a helper waking after its job is over finds nothing to take. */
typedef struct sl_job {
  trace *T;
  ins_flowfield f;
  double t_end, dt_max;
  int64_t n;                  /* lines of the step */
} sl_job;

/* The helper is a worker (core/worker.h) with one reused job: a step's job
 * submitted while the helper has not yet taken the previous one is the one
 * it takes (it reads the latest under the worker's lock). */
struct helper {
  ins_job wake;               /* first: the worker's job */
  ins_worker *w;
  uint32_t gen;               /* the last job published (under the worker's lock) */
  sl_job job;                 /* under the worker's lock */
  _Atomic uint64_t ticket;
  _Atomic int64_t done;       /* lines of the current job finished, by either thread */
  ins_err err;                /* the helper's first failure in the current job */
  ins_status st;
};

static inline uint64_t tk_pack(uint64_t g, uint64_t lo, uint64_t hi) {
  return (g & 0xffff) << 48 | lo << 24 | hi;
}

/* Line of job gen taken from the front or the back; -1 when none is left. */
static int64_t tk_claim(struct helper *H, uint32_t gen, bool front) {
  uint64_t v = atomic_load(&H->ticket);
  for (;;) {
    uint64_t g = v >> 48, lo = (v >> 24) & 0xffffff, hi = v & 0xffffff;
    if (g != (gen & 0xffff) || lo >= hi) return -1;
    uint64_t nv = front ? tk_pack(g, lo + 1, hi) : tk_pack(g, lo, hi - 1);
    if (atomic_compare_exchange_weak(&H->ticket, &v, nv)) return front ? (int64_t)lo : (int64_t)hi - 1;
  }
}

/* One streamline of the step (a private copy while it moves: neighbouring
 * particles share cache lines, and the threads would write them at every
 * RK2 step). */
static void run_line(trace *T, const ins_flowfield *ft, step_ctx *sc, int64_t i, double t_end,
                     double dt_max) {
  if (T->P[i].status != INS_PT_ALIVE || *sc->st != INS_OK) return;
  ins_particle lp = T->P[i], *p = &lp;
  int64_t slot;
  int r = ins_particle_advance(ft, p, t_end, dt_max, &slot, on_stream_step, sc);
  if (r == INS_PT_DONE) p->status = INS_PT_STOPPED;
  if (r == INS_PT_REMOTE) p->status = INS_PT_LEFT; /* no remote faces on one rank */
  T->P[i] = lp;
}

/* A thread's element cache for this step's lines. */
static void line_cache(trace *T, ins_flowfield *ft, int k) {
  ft->cache = &T->hcs[k].c;
  ins_hexcache_reset(ft->cache);
  ft->cache->geo = T->hc.geo;
  ft->cache->geo_fixed = T->hc.geo_fixed;
  ft->cache->keep_geo = T->hc.keep_geo;
}

/* The helper's part of the latest job: lines from the back, until none is left. */
static ins_status helper_run(ins_job *j) {
  struct helper *H = (struct helper *)j;
  ins_worker_lock(H->w);
  const uint32_t gen = H->gen;
  sl_job job = H->job;
  ins_worker_unlock(H->w);
  /* Nothing of the job is touched before a line is taken: a job that is
   * over may already be followed by other uses of its data. */
  int64_t i = tk_claim(H, gen, false);
  if (i >= 0) {
    trace *T = job.T;
    ins_flowfield ft = job.f;
    line_cache(T, &ft, 1);
    step_ctx sc = {T, &ft, &H->err, &H->st};
    do {
      run_line(T, &ft, &sc, i, job.t_end, job.dt_max);
      if (atomic_fetch_add(&H->done, 1) + 1 == job.n) { /* the step's last line: wake the caller */
        ins_worker_lock(H->w);
        ins_worker_notify(H->w);
        ins_worker_unlock(H->w);
      }
    } while ((i = tk_claim(H, gen, false)) >= 0);
  }
  return INS_OK;
}

static void helper_stop(trace *T) {
  struct helper *H = T->hp;
  if (!H) return;
  ins_worker_destroy(&H->w);
  ins_free(H);
  T->hp = NULL;
}

/* The two-thread run; false when the helper cannot be had (then the caller
 * falls back). */
static bool advance_two(trace *T, const ins_flowfield *f, double t_end, double dt_max) {
  if (T->np >= (1 << 24)) return false;
  if (!T->hp) {
    struct helper *H = ins_calloc(1, sizeof *H);
    if (!H) return false;
    atomic_init(&H->ticket, 0);
    atomic_init(&H->done, 0);
    H->wake.run = helper_run;
    /* two jobs at the most: the one running (a late helper's, over) and the
     * next, so that handing a step over never waits for the helper */
    static const ins_worker_opts opts = {.what = "streamline helper", .max_jobs = 2};
    ins_err scratch;
    if (ins_worker_create(&scratch, &opts, &H->w) != INS_OK) {
      ins_free(H);
      return false;
    }
    T->hp = H;
  }
  struct helper *H = T->hp;
  ins_worker_lock(H->w);
  H->job = (sl_job){T, *f, t_end, dt_max, T->np};
  H->st = INS_OK;
  H->gen++;
  const uint32_t gen = H->gen;
  atomic_store(&H->done, 0);
  atomic_store(&H->ticket, tk_pack(gen, 0, (uint64_t)T->np));
  ins_worker_unlock(H->w);
  ins_worker_submit(H->w, &H->wake);
  ins_flowfield ft = *f;
  line_cache(T, &ft, 0);
  ins_err err = {0};
  ins_status st = INS_OK;
  step_ctx sc = {T, &ft, &err, &st};
  for (int64_t i; (i = tk_claim(H, gen, true)) >= 0;) {
    run_line(T, &ft, &sc, i, t_end, dt_max);
    atomic_fetch_add(&H->done, 1);
  }
  if (atomic_load(&H->done) < T->np) { /* the helper's last line: it wakes us */
    ins_worker_lock(H->w);
    while (atomic_load(&H->done) < T->np) ins_worker_wait(H->w);
    ins_worker_unlock(H->w);
  }
  if (st != INS_OK && T->err == INS_OK) {
    T->ctx->err = err;
    T->err = st;
  }
  if (H->st != INS_OK && T->err == INS_OK) {
    T->ctx->err = H->err;
    T->err = H->st;
  }
  return true;
}

/* Advance every alive particle of this rank to t_end; particles that must
 * continue elsewhere are serialised into the outboxes (one per rank) and
 * removed.  Returns the number sent. */
/* Streamlines on one rank are independent: spread them over the library's
 * threads, each with its own element cache and error record (the results are
 * those of one thread, bit for bit).  Returns false when this does not apply
 * (then the serial loop runs). */
static bool advance_threads(trace *T, const ins_flowfield *f, double t_end, double dt_max) {
  ins_context ctx = T->ctx;
  int nth = ins_threads_get();
  if (T->mode != 1 || ctx->size != 1 || nth < 2 || T->np < 2) return false;
  if (nth > T->np) nth = (int)T->np;
  if (T->nhcs < nth) {
    struct hc_slot *h = ins_realloc(T->hcs, (size_t)nth * sizeof *h);
    if (!h) return false;
    T->hcs = h;
    for (; T->nhcs < nth; T->nhcs++)
      if (ins_hexcache_init(&ctx->err, &T->hcs[T->nhcs].c, 1024) != INS_OK) return false;
  }
  if (nth == 2 && advance_two(T, f, t_end, dt_max)) return true;
#ifdef _OPENMP
  ins_err *errs = ins_calloc((size_t)nth, sizeof *errs);
  ins_status *sts = ins_calloc((size_t)nth, sizeof *sts);
  if (!errs || !sts) {
    ins_free(errs);
    ins_free(sts);
    return false;
  }
#pragma omp parallel num_threads(nth)
  {
    int tid = omp_get_thread_num();
    ins_flowfield ft = *f;
    line_cache(T, &ft, tid);
    step_ctx sc = {T, &ft, &errs[tid], &sts[tid]};
#pragma omp for schedule(guided)
    for (int64_t i = 0; i < T->np; i++) {
      if (T->P[i].status != INS_PT_ALIVE || sts[tid] != INS_OK) continue;
      /* a private copy: neighbouring particles share cache lines, and the
       * threads would write them at every RK2 step */
      ins_particle lp = T->P[i], *p = &lp;
      int64_t slot;
      int r = ins_particle_advance(&ft, p, t_end, dt_max, &slot, on_stream_step, &sc);
      if (r == INS_PT_DONE) p->status = INS_PT_STOPPED;
      if (r == INS_PT_REMOTE) p->status = INS_PT_LEFT; /* no remote faces on one rank */
      T->P[i] = lp;
    }
  }
  for (int k = 0; k < nth; k++)
    if (sts[k] != INS_OK && T->err == INS_OK) {
      ctx->err = errs[k];
      T->err = sts[k];
    }
  ins_free(errs);
  ins_free(sts);
  return true;
#else
  return false;
#endif
}

static int64_t advance_local(trace *T, const ins_flowfield *f, double t_end, double dt_max,
                             outbox *out) {
  ins_context ctx = T->ctx;
  const ins_seva *s = ins_ctx_loc_seva(ctx);
  step_ctx sc = {T, f, &ctx->err, &T->err};
  if (advance_threads(T, f, t_end, dt_max)) return 0;
  int64_t sent = 0;
  for (int64_t i = 0; i < T->np && T->err == INS_OK;) {
    ins_particle *p = &T->P[i];
    if (p->status != INS_PT_ALIVE) {
      i++;
      continue;
    }
    int64_t slot = p->hint;
    int r = INS_PT_REMOTE; /* h == -2: arrived here but lies beyond another partition face */
    if (p->h != -2)
      r = ins_particle_advance(f, p, t_end, dt_max, &slot, T->mode == 1 ? on_stream_step : NULL,
                               &sc);
    if (r == INS_PT_DONE || r == INS_PT_OUT) {
      if (T->mode == 0 && !p->mark) {
        T->err = record(T, p, f);
        p->mark = 1;
      }
      if (r == INS_PT_DONE && T->mode == 1) p->status = INS_PT_STOPPED;
      i++;
      continue;
    }
    /* r == INS_PT_REMOTE: hand the particle to the owner of the other side. */
    int64_t ri = ins_seva_remote_index(s, slot);
    int q = ri >= 0 ? peer_of(s, ri) : -1;
    if (q < 0 || p->hops >= 64) {
      p->status = INS_PT_LEFT;
      i++;
      continue;
    }
    int dest = s->peer_rank[q];
    p->hint = ri - s->peer_first[q];
    p->hops++;
    int64_t bytes = (int64_t)sizeof *p + p->npath * T->stride * (int64_t)sizeof(double);
    outbox *o = &out[dest];
    T->err = ins_reserve(&ctx->err, (void **)&o->buf, &o->cap, o->len + bytes, 1);
    if (T->err != INS_OK) break;
    ins_particle hdr = *p;
    hdr.path = NULL;
    hdr.path_cap = 0;
    memcpy(o->buf + o->len, &hdr, sizeof hdr);
    if (p->npath)
      memcpy(o->buf + o->len + sizeof hdr, p->path, (size_t)(bytes - (int64_t)sizeof hdr));
    o->len += bytes;
    particle_free(p);
    T->P[i] = T->P[--T->np];
    sent++;
    T->n_migrations++;
  }
  return sent;
}

/* Unpack particles received from rank src and locate them on this side. */
static void receive(trace *T, const ins_flowfield *f, const char *buf, int64_t len, int src) {
  ins_context ctx = T->ctx;
  const ins_seva *s = ins_ctx_loc_seva(ctx);
  int q = -1;
  for (int k = 0; k < s->n_peers; k++)
    if (s->peer_rank[k] == src) q = k;
  int64_t off = 0;
  while (off + (int64_t)sizeof(ins_particle) <= len && T->err == INS_OK) {
    ins_particle p;
    memcpy(&p, buf + off, sizeof p);
    off += sizeof p;
    int64_t nd = p.npath * T->stride;
    p.path = NULL;
    p.path_cap = 0;
    if (nd > 0) {
      T->err = ins_reserve(&ctx->err, (void **)&p.path, &p.path_cap, nd, sizeof *p.path);
      if (T->err != INS_OK) break;
      memcpy(p.path, buf + off, (size_t)nd * sizeof *p.path);
    }
    off += nd * (int64_t)sizeof(double);
    p.have_u = 0; /* evaluated in the other rank's element */
    int64_t h0 = -1, slot;
    if (q >= 0 && p.hint >= 0 && p.hint < s->peer_count[q])
      h0 = s->remote_slot[s->peer_first[q] + p.hint] / 6;
    int r = ins_particle_locate(f, &p, h0, &slot);
    if (r == INS_PT_OUT) p.status = INS_PT_LEFT;
    if (r == INS_PT_REMOTE) { /* the next round sends it on */
      p.h = -2;
      p.hint = slot;
    }
    /* A step that ended beyond the partition face completes here. */
    if (r == INS_PT_DONE && p.stage == 0 && T->mode == 1) T->err = record(T, &p, f);
    if (T->err == INS_OK) T->err = add_particle(T, &p);
    if (T->err != INS_OK) particle_free(&p);
  }
}

/* Sum (sent, failed) over ranks.  Returns false when the reduction itself failed. */
static bool sum2(ins_context ctx, int64_t a, int64_t b, int64_t out[2]) {
  int64_t v[2] = {a, b};
  return ins_mpi_allreduce(v, out, 2, MPI_INT64_T, MPI_SUM, ctx->comm) == MPI_SUCCESS;
}

/* Pack the outboxes into sbuf (emptying them), send them to their ranks
 * and receive the others' (comm.h: ins_comm_exchange; the ranks have agreed
 * that they are fine): *rbuf (freed first, then the caller's) holds rank r's
 * rc[r] bytes at offset rd[r].  Collective; agreed on every rank. */
static ins_status exchange(ins_context ctx, outbox *out, char *sbuf, int *cnt, char **rbuf,
                           const char *what) {
  const int P = ctx->size;
  int *sc = cnt, *rc = cnt + 2 * P, *rd = cnt + 3 * P;
  int64_t stot = 0;
  for (int r = 0; r < P; r++) {
    sc[r] = (int)out[r].len;
    if (out[r].len) memcpy(sbuf + stot, out[r].buf, (size_t)out[r].len);
    stot += out[r].len;
    out[r].len = 0;
  }
  ins_free(*rbuf);
  int64_t n = 0;
  ins_status st = ins_comm_exchange(ctx->comm, ctx->rank, &ctx->err, INS_OK, true, what, sbuf, sc,
                                    1, (void **)rbuf, &n, rc);
  for (int r = 0, at = 0; st == INS_OK && r < P; r++) {
    rd[r] = at;
    at += rc[r];
  }
  return st;
}

/* Move every particle to t_end, exchanging migrants until none is in flight
 * anywhere.  Collective: a rank that fails locally says so in the next
 * reduction, and then every rank stops exchanging (particles in flight are
 * dropped; the step reports the error). */
static ins_status advance_all(trace *T, const ins_flowfield *f, double t_end, double dt_max) {
  ins_context ctx = T->ctx;
  const int P = ctx->size;
  outbox *out = ins_calloc((size_t)P, sizeof *out);
  int *cnt = ins_calloc((size_t)4 * P, sizeof(int));
  if ((!out || !cnt) && T->err == INS_OK)
    T->err = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory moving particles");
  ins_status mpi = INS_OK;
  char *sbuf = NULL, *rbuf = NULL;
  int64_t scap = 0;
  for (;;) {
    int64_t sent = 0, tot[2];
    if (T->err == INS_OK) sent = advance_local(T, f, t_end, dt_max, out);
    if (P == 1) break;
    int64_t stot = 0;
    if (T->err == INS_OK) {
      for (int r = 0; r < P; r++) stot += out[r].len;
      if (stot > INT_MAX / 2)
        T->err = INS_CTX_ERR(ctx, INS_ERR_INTERNAL, "particle messages too large (%lld bytes)",
                             (long long)stot);
    }
    if (T->err == INS_OK) T->err = ins_reserve(&ctx->err, (void **)&sbuf, &scap, stot + 1, 1);
    if (!sum2(ctx, sent, T->err != INS_OK, tot)) {
      mpi = INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed moving particles");
      break;
    }
    if (tot[1] > 0 || tot[0] == 0) break;
    /* Everyone is fine and something moves: counts, then the particles. */
    int *rc = cnt + 2 * P, *rd = cnt + 3 * P;
    ins_status xs = exchange(ctx, out, sbuf, cnt, &rbuf, "moving particles");
    if (xs == INS_ERR_MPI) {
      mpi = xs;
      break;
    }
    if (xs != INS_OK) {
      if (T->err == INS_OK) T->err = xs;
      break;
    }
    for (int r = 0; r < P && T->err == INS_OK; r++)
      if (rc[r]) receive(T, f, rbuf + rd[r], rc[r], r);
  }
  if (out)
    for (int r = 0; r < P; r++) ins_free(out[r].buf);
  ins_free(out);
  ins_free(cnt);
  ins_free(sbuf);
  ins_free(rbuf);
  return mpi;
}

/* ---------------------------------------------------------------- output */

static int cmp_particle(const void *a, const void *b) {
  const ins_particle *x = a, *y = b;
  return x->id < y->id ? -1 : x->id > y->id;
}

static int cmp_tl(const void *a, const void *b) {
  const double *x = a, *y = b;
  if (x[0] != y[0]) return x[0] < y[0] ? -1 : 1;
  return x[1] < y[1] ? -1 : x[1] > y[1];
}

/* Gather the current points of all alive particles on rank 0 (release,
 * seed, then the path record).  Collective. */
static ins_status gather_current(trace *T, double **all, int64_t *nall) {
  ins_context ctx = T->ctx;
  const int w = 2 + T->stride;
  *all = NULL;
  *nall = 0;
  int64_t n = 0;
  for (int64_t i = 0; i < T->np; i++)
    if (T->P[i].status == INS_PT_ALIVE && T->P[i].npath > 0) n++;
  double *mine = ins_malloc((size_t)(n * w + 1) * sizeof *mine);
  int cnt = mine && n * w < INT_MAX / 2 ? (int)(n * w) : 0;
  n = 0;
  for (int64_t i = 0; mine && i < T->np; i++) {
    const ins_particle *p = &T->P[i];
    if (p->status != INS_PT_ALIVE || p->npath == 0) continue;
    mine[n * w] = p->release;
    mine[n * w + 1] = p->seed;
    memcpy(mine + n * w + 2, p->path + (p->npath - 1) * T->stride, (size_t)T->stride * sizeof(double));
    n++;
  }
  int P = ctx->size;
  int *rc = ctx->rank == 0 ? ins_calloc((size_t)2 * P, sizeof(int)) : NULL;
  ins_status st = mine ? INS_OK : INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for time lines");
  int dummy[2];
  if (ins_mpi_gather(&cnt, 1, MPI_INT, rc ? rc : dummy, 1, MPI_INT, 0, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Gather failed for time lines");
  double *buf = NULL;
  int64_t tot = 0;
  if (ctx->rank == 0) {
    for (int r = 0; rc && r < P; r++) {
      rc[P + r] = (int)tot;
      tot += rc[r];
    }
    buf = ins_malloc((size_t)(tot + 1) * sizeof *buf);
  }
  /* Rank 0 out of memory still receives nothing of size: shrink its counts. */
  if (ctx->rank == 0 && (!buf || !rc || tot > INT_MAX / 2)) {
    st = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory gathering time lines");
  }
  bool all_ok;
  INS_TRY(ins_comm_all(ctx->comm, &ctx->err, st == INS_OK || ctx->rank != 0, &all_ok,
                       "for time lines"));
  if (all_ok && ins_mpi_gatherv(mine ? mine : (double *)dummy, cnt, MPI_DOUBLE, buf, rc,
                            rc ? rc + P : NULL, MPI_DOUBLE, 0, ctx->comm) != MPI_SUCCESS)
    st = INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Gatherv failed for time lines");
  ins_free(mine);
  ins_free(rc);
  if (st != INS_OK || !all_ok || ctx->rank != 0) {
    ins_free(buf);
    return st;
  }
  *all = buf;
  *nall = tot / w;
  return INS_OK;
}

/* Points: every path point (or only the current point without paths), each
 * path one polyline of consecutive ids, a vert at every alive particle's
 * current point; rec[k] the record behind point k (room is made for ntl
 * time-line points after them). */
static ins_status add_paths(trace *T, ins_polydata *pd, int64_t ntl, const double ***rec_out,
                            int64_t *rec_cap) {
  ins_err *e = &T->ctx->err;
  ins_status st = INS_OK;
  int64_t npts = 0, nvert = 0, nline = 0;
  for (int64_t i = 0; i < T->np; i++) {
    const ins_particle *p = &T->P[i];
    npts += T->paths ? p->npath : (p->npath > 0);
    nvert += p->status == INS_PT_ALIVE && p->npath > 0;
    nline += T->paths && p->npath >= 2;
  }
  int64_t *vert_pt = ins_malloc((size_t)(nvert + 1) * sizeof *vert_pt);
  if (!vert_pt) st = INS_ERR(e, INS_ERR_NOMEM, "out of memory building particle output");
  if (st == INS_OK) st = ins_pd_reserve_points(e, pd, npts + ntl);
  if (st == INS_OK)
    st = ins_reserve(e, (void **)rec_out, rec_cap, npts + ntl + 1, sizeof **rec_out);
  const double **rec = *rec_out;
  /* The paths' points go straight into the reserved point array, and each
   * path becomes one polyline of consecutive ids (connectivity reserved once). */
  int64_t nv = 0, nlpts = 0;
  if (st == INS_OK && T->paths) {
    for (int64_t i = 0; i < T->np; i++)
      if (T->P[i].npath >= 2) nlpts += T->P[i].npath;
    st = ins_reserve(e, (void **)&pd->line_off, &pd->line_off_cap, pd->nlines + 1 + nline,
                     sizeof *pd->line_off);
    if (st == INS_OK && pd->nlines == 0) pd->line_off[0] = 0;
    if (st == INS_OK)
      st = ins_reserve(e, (void **)&pd->line_conn, &pd->line_conn_cap,
                       pd->line_off[pd->nlines] + nlpts, sizeof *pd->line_conn);
  }
  for (int64_t i = 0; i < T->np && st == INS_OK; i++) {
    const ins_particle *p = &T->P[i];
    if (p->npath == 0) continue;
    int64_t first = pd->npts, k0 = T->paths ? 0 : p->npath - 1;
    double *q = pd->pts + 3 * pd->npts;
    for (int64_t k = k0; k < p->npath; k++, q += 3) {
      const double *r = p->path + k * T->stride;
      rec[pd->npts++] = r;
      q[0] = r[0];
      q[1] = r[1];
      q[2] = r[2];
    }
    if (p->status == INS_PT_ALIVE) vert_pt[nv++] = pd->npts - 1;
    if (T->paths && p->npath >= 2) {
      int64_t *c = pd->line_conn + pd->line_off[pd->nlines];
      for (int64_t k = 0; k < p->npath; k++) c[k] = first + k;
      pd->line_off[pd->nlines + 1] = pd->line_off[pd->nlines] + p->npath;
      pd->nlines++;
    }
  }
  for (int64_t k = 0; k < nv && st == INS_OK; k++) st = ins_pd_add_vert(e, pd, vert_pt[k]);
  ins_free(vert_pt);
  return st;
}

/* The ntl gathered particles (records of 2 + stride: release, seed, then the
 * particle's) as points, sorted by (release, seed); *base the id of the
 * first. */
static ins_status add_gathered_points(trace *T, ins_polydata *pd, double *tl, int64_t ntl,
                                      const double **rec, int64_t *base) {
  ins_err *e = &T->ctx->err;
  const int w = 2 + T->stride;
  ins_status st = INS_OK;
  qsort(tl, (size_t)ntl, (size_t)w * sizeof *tl, cmp_tl);
  *base = pd->npts;
  for (int64_t k = 0; k < ntl && st == INS_OK; k++) {
    rec[pd->npts] = tl + k * w + 2;
    st = ins_pd_add_point(e, pd, tl + k * w + 2, NULL);
  }
  return st;
}

/* Time lines (rank 0): the gathered particles (points base..base+ntl-1) of
 * one release joined in rake order, one polyline per row of a plane rake;
 * the release of each line. */
static ins_status add_time_lines(trace *T, ins_polydata *pd, const double *tl, int64_t ntl,
                                 int64_t base, int32_t **tl_release, int64_t *ntl_lines) {
  ins_err *e = &T->ctx->err;
  const int w = 2 + T->stride;
  int64_t tlr_cap = 0;
  ins_status st = INS_OK;
  int nu = T->rake == RAKE_PLANE ? T->rake_dim[0] : T->n_seeds;
  int64_t *ids = ins_malloc((size_t)(ntl + 1) * sizeof *ids);
  if (!ids && st == INS_OK) st = INS_ERR(e, INS_ERR_NOMEM, "out of memory for time lines");
  for (int64_t a = 0; st == INS_OK && a < ntl;) {
    int64_t b = a, row = (int64_t)tl[a * w + 1] / nu;
    while (b < ntl && tl[b * w] == tl[a * w] && (int64_t)tl[b * w + 1] / nu == row) b++;
    if (b - a >= 2) {
      for (int64_t k = a; k < b; k++) ids[k - a] = base + k;
      st = ins_pd_add_line(e, pd, ids, (int)(b - a));
      if (st == INS_OK)
        st = ins_reserve(e, (void **)tl_release, &tlr_cap, *ntl_lines + 1, sizeof **tl_release);
      if (st == INS_OK) (*tl_release)[(*ntl_lines)++] = (int32_t)tl[a * w];
    }
    a = b;
  }
  ins_free(ids);
  return st;
}

/* Streaklines (rank 0): the current particles of each seed (points
 * base..base+ntl-1), the newest release (nearest the seed) first; the seed of
 * each line. */
static ins_status add_streaklines(trace *T, ins_polydata *pd, const double *tl, int64_t ntl,
                                  int64_t base, int32_t **sk_seed, int64_t *nsk) {
  ins_err *e = &T->ctx->err;
  const int w = 2 + T->stride;
  int64_t sk_cap = 0;
  ins_status st = INS_OK;
  int64_t *ids = ins_malloc((size_t)(ntl + 1) * sizeof *ids);
  if (!ids) st = INS_ERR(e, INS_ERR_NOMEM, "out of memory for streaklines");
  for (int sd = 0; st == INS_OK && sd < T->n_seeds; sd++) {
    int64_t n = 0;
    for (int64_t k = ntl - 1; k >= 0; k--) /* (release, seed) order, read backwards */
      if ((int64_t)tl[k * w + 1] == sd) ids[n++] = base + k;
    if (n < 2) continue;
    st = ins_pd_add_line(e, pd, ids, (int)n);
    if (st == INS_OK) st = ins_reserve(e, (void **)sk_seed, &sk_cap, *nsk + 1, sizeof **sk_seed);
    if (st == INS_OK) (*sk_seed)[(*nsk)++] = sd;
  }
  ins_free(ids);
  return st;
}

/* Point arrays "time", "speed" and the fields from the records; cell arrays
 * "particle_id" and "release" (verts, then paths, then time lines, then
 * streaklines: particle_id -2 - seed, release -1). */
static ins_status particle_arrays(trace *T, ins_extract *ex, const double **rec,
                                  const int32_t *tl_release, int64_t ntl_lines,
                                  const int32_t *sk_seed, int64_t nsk) {
  ins_err *e = &T->ctx->err;
  ins_polydata *pd = &ex->pd;
  const int64_t np = pd->npts;
  ins_status st = INS_OK;
  {
    double *t, *sp;
    st = ins_pd_point_array(e, pd, "time", 1, INS_FLOAT64, np, (void **)&t);
    if (st == INS_OK) st = ins_pd_point_array(e, pd, "speed", 1, INS_FLOAT64, np, (void **)&sp);
    for (int64_t k = 0; st == INS_OK && k < np; k++) {
      t[k] = rec[k][3];
      sp[k] = rec[k][4];
    }
  }
  int off = 5;
  for (int i = 0; i < T->nfl && st == INS_OK; i++) {
    double *a;
    int nc = T->fl[i]->ncomp;
    st = ins_pd_point_array(e, pd, ex->fields[i], nc, INS_FLOAT64, np, (void **)&a);
    for (int64_t k = 0; st == INS_OK && k < np; k++)
      memcpy(a + nc * k, rec[k] + off, (size_t)nc * sizeof *a);
    off += nc;
  }
  if (st == INS_OK) {
    int64_t nc = ins_pd_ncells(pd), c = 0;
    int64_t *pid;
    int32_t *rel;
    st = ins_pd_cell_array(e, pd, "particle_id", 1, INS_INT64, nc, (void **)&pid);
    if (st == INS_OK) st = ins_pd_cell_array(e, pd, "release", 1, INS_INT32, nc, (void **)&rel);
    for (int pass = 0; st == INS_OK && pass < 2; pass++)
      for (int64_t i = 0; i < T->np; i++) {
        const ins_particle *p = &T->P[i];
        bool has = pass == 0 ? p->status == INS_PT_ALIVE && p->npath > 0
                             : T->paths && p->npath >= 2;
        if (!has) continue;
        pid[c] = p->id;
        rel[c] = p->release;
        c++;
      }
    for (int64_t k = 0; st == INS_OK && k < ntl_lines; k++, c++) {
      pid[c] = -1;
      rel[c] = tl_release[k];
    }
    for (int64_t k = 0; st == INS_OK && k < nsk; k++, c++) {
      pid[c] = -2 - (int64_t)sk_seed[k];
      rel[c] = -1;
    }
  }
  return st;
}

static ins_status build_output(trace *T, ins_extract *ex) {
  ins_polydata *pd = &ex->pd;
  ins_pd_reset(pd);
  if (T->np > 0) qsort(T->P, (size_t)T->np, sizeof *T->P, cmp_particle);
  double *tl = NULL;
  int64_t ntl = 0;
  ins_status st = INS_OK;
  if (T->time_lines || T->streaklines) st = gather_current(T, &tl, &ntl);
  const double **rec = NULL; /* the record behind each point */
  int64_t rec_cap = 0;
  if (st == INS_OK) st = add_paths(T, pd, ntl, &rec, &rec_cap);
  int32_t *tl_release = NULL, *sk_seed = NULL;
  int64_t ntl_lines = 0, nsk = 0, base = pd->npts;
  if (st == INS_OK && ntl > 0) st = add_gathered_points(T, pd, tl, ntl, rec, &base);
  if (st == INS_OK && ntl > 0 && T->time_lines)
    st = add_time_lines(T, pd, tl, ntl, base, &tl_release, &ntl_lines);
  if (st == INS_OK && ntl > 0 && T->streaklines)
    st = add_streaklines(T, pd, tl, ntl, base, &sk_seed, &nsk);
  if (st == INS_OK) st = particle_arrays(T, ex, rec, tl_release, ntl_lines, sk_seed, nsk);
  ins_free(rec);
  ins_free(tl);
  ins_free(tl_release);
  ins_free(sk_seed);
  return st;
}

/* ---------------------------------------------------------------- run */

/* Copy the current velocity as the previous step's (3 per node). */
static ins_status keep_velocity_full(trace *T, const ins_field *u) {
  ins_context ctx = T->ctx;
  int64_t n = ctx->mesh.n_nodes;
  T->u0_sparse = false;
  INS_TRY(ins_reserve(&ctx->err, (void **)&T->u0, &T->u0_cap, 3 * n + 1, sizeof *T->u0));
  const ins_view *v = u->comp;
  if (v[0].type == INS_FLOAT64 && v[0].stride == 24 &&
      (const char *)v[1].data == (const char *)v[0].data + 8 &&
      (const char *)v[2].data == (const char *)v[0].data + 16)
    memcpy(T->u0, v[0].data, (size_t)n * 24);
  else
    for (int64_t i = 0; i < n; i++)
      for (int c = 0; c < 3; c++) T->u0[3 * i + c] = ins_field_nodal_get(u, i, c);
  T->n_full_steps++;
  return INS_OK;
}

/* Elements searched around one point at most (beyond: a full copy). */
#define BALL_MAX 20000

/* Squared distance from p to the box lo..hi. */
static inline double box_dist2(const double lo[3], const double hi[3], const double p[3]) {
  double d2 = 0.0;
  for (int d = 0; d < 3; d++) {
    double g = p[d] < lo[d] ? lo[d] - p[d] : p[d] > hi[d] ? p[d] - hi[d] : 0.0;
    d2 += g * g;
  }
  return d2;
}

static inline void hex_box(const double X[8][3], double lo[3], double hi[3]) {
  for (int d = 0; d < 3; d++) {
    lo[d] = hi[d] = X[0][d];
    for (int j = 1; j < 8; j++) {
      lo[d] = X[j][d] < lo[d] ? X[j][d] : lo[d];
      hi[d] = X[j][d] > hi[d] ? X[j][d] : hi[d];
    }
  }
}

/* Under MPI the neighbourhood of a point may continue on other ranks (a
 * particle, or one arriving next step, may step across a partition face):
 * the ball search records the remote faces it reaches, and the owner of the
 * other side continues the same search (same point, same reach) from the
 * elements behind those faces.  Per destination rank, one record per search:
 * p[3], reach, hops, n, then n pair indices (all as doubles). */
#define BALL_HOPS 4

typedef struct ball_out {
  outbox *out;    /* one per rank */
  int hops;       /* of the search being run */
} ball_out;

/* Append a double to an outbox. */
static ins_status put_d(ins_err *e, outbox *o, double v) {
  INS_TRY(ins_reserve(e, (void **)&o->buf, &o->cap, o->len + (int64_t)sizeof v, 1));
  memcpy(o->buf + o->len, &v, sizeof v);
  o->len += (int64_t)sizeof v;
  return INS_OK;
}

/* Keep the current velocity at the nodes of every element whose bounding
 * box comes within reach of p, found from the seed elements hs[0..ns-1]
 * through the face adjacency (the seeds themselves are kept untested when
 * test_seeds is false).  With a fixed mesh the index's boxes (grown by its
 * margin) are tested, else the nodes' current coordinates.  Remote faces of
 * the elements kept go to bo (may be NULL).  *ok is false when the
 * neighbourhood is too large. */
static ins_status ball_search(trace *T, const ins_field *u, const double p[3], double reach,
                              const int64_t *hs, int ns, bool test_seeds, bool fixed,
                              ball_out *bo, bool *ok) {
  ins_context ctx = T->ctx;
  const ins_mesh *m = &ctx->mesh;
  const ins_seva *sv = &ctx->seva;
  const int32_t *nbr = sv->nbr;
  const float *boxes = fixed && T->loc.box && T->loc.n_elem == m->n_hex ? T->loc.box : NULL;
  int64_t nodes[8];
  double X[8][3], lo[3], hi[3];
  const double reach2 = reach * reach;
  if (++T->stamp_cur == INT32_MAX) {
    memset(T->stamp, 0, (size_t)m->n_hex * sizeof *T->stamp);
    T->stamp_cur = 1;
  }
  const int32_t cur = T->stamp_cur;
  INS_TRY(ins_reserve(&ctx->err, (void **)&T->bfs, &T->bfs_cap, 64 + ns, sizeof *T->bfs));
  int64_t n = 0, k = 0, nrem = 0;
  for (int i = 0; i < ns; i++)
    if (hs[i] >= 0 && hs[i] < m->n_hex && T->stamp[hs[i]] != cur) {
      T->stamp[hs[i]] = cur;
      T->bfs[n++] = hs[i];
    }
  const int64_t nseed = n;
  while (k < n) {
    const int64_t idx = k;
    int64_t e = T->bfs[k++];
    if (test_seeds || idx >= nseed) {
      if (boxes) {
        const float *bx = boxes + 6 * e;
        for (int d = 0; d < 3; d++) {
          lo[d] = bx[d];
          hi[d] = bx[3 + d];
        }
      } else {
        if (!ins_loc_hex(m, e, nodes, X)) continue;
        hex_box(X, lo, hi);
      }
      if (!(box_dist2(lo, hi, p) <= reach2)) continue;
    }
    if (!ins_loc_hex_nodes(m, e, nodes)) continue;
    INS_TRY(ins_reserve(&ctx->err, (void **)&T->u0_nodes, &T->u0_nodes_cap, T->u0_n + 8,
                        sizeof *T->u0_nodes));
    INS_TRY(ins_reserve(&ctx->err, (void **)&T->u0, &T->u0_cap, 3 * (T->u0_n + 8), sizeof *T->u0));
    for (int j = 0; j < 8; j++) {
      int64_t nd = nodes[j];
      if (T->u0_slot[nd] >= 0) continue;
      T->u0_slot[nd] = (int32_t)T->u0_n;
      T->u0_nodes[T->u0_n] = nd;
      for (int c = 0; c < 3; c++) T->u0[3 * T->u0_n + c] = ins_field_nodal_get(u, nd, c);
      T->u0_n++;
    }
    for (int f = 0; f < 6; f++) {
      int32_t sl = nbr[6 * e + f];
      if (sl == INS_NBR_REMOTE && bo) { /* remembered for the other side */
        INS_TRY(ins_reserve(&ctx->err, (void **)&T->rem, &T->rem_cap, nrem + 1, sizeof *T->rem));
        T->rem[nrem++] = 6 * e + f;
        continue;
      }
      if (sl < 0) continue;
      int64_t nb = sl / 6;
      if (T->stamp[nb] == cur) continue;
      if (n >= BALL_MAX) {
        *ok = false;
        return INS_OK;
      }
      INS_TRY(ins_reserve(&ctx->err, (void **)&T->bfs, &T->bfs_cap, n + 1, sizeof *T->bfs));
      T->stamp[nb] = cur;
      T->bfs[n++] = nb;
    }
  }
  if (!bo || nrem == 0 || bo->hops >= BALL_HOPS) return INS_OK;
  /* One record per peer rank reached. */
  for (int q = 0; q < sv->n_peers; q++) {
    int64_t cnt = 0;
    for (int64_t i = 0; i < nrem; i++) {
      int64_t ri = ins_seva_remote_index(sv, T->rem[i]);
      cnt += ri >= 0 && peer_of(sv, ri) == q;
    }
    if (cnt == 0) continue;
    outbox *o = &bo->out[sv->peer_rank[q]];
    INS_TRY(put_d(&ctx->err, o, p[0]));
    INS_TRY(put_d(&ctx->err, o, p[1]));
    INS_TRY(put_d(&ctx->err, o, p[2]));
    INS_TRY(put_d(&ctx->err, o, reach));
    INS_TRY(put_d(&ctx->err, o, (double)(bo->hops + 1)));
    INS_TRY(put_d(&ctx->err, o, (double)cnt));
    for (int64_t i = 0; i < nrem; i++) {
      int64_t ri = ins_seva_remote_index(sv, T->rem[i]);
      if (ri >= 0 && peer_of(sv, ri) == q)
        INS_TRY(put_d(&ctx->err, o, (double)(ri - sv->peer_first[q])));
    }
  }
  return INS_OK;
}

/* Cache the current velocity near point p (in hex h0): every element whose
 * bounding box comes within reach of p, reach = max(4 dt |u|max, a quarter
 * of the element's size), |u|max over the nodes of h0: a particle keeps
 * inside the cached elements during the next step unless its speed more than
 * quadruples in one step (from rest: unless it moves more than a quarter
 * element).  A lookup outside is detected (a miss) and switches to full
 * copies.  *ok is false when the neighbourhood is too large. */
static ins_status cache_ball(trace *T, const ins_field *u, const double p[3], int64_t h0,
                             double dt, bool fixed, ball_out *bo, bool *ok) {
  const ins_mesh *m = &T->ctx->mesh;
  int64_t nodes[8];
  double X[8][3], lo[3], hi[3];
  if (!ins_loc_hex(m, h0, nodes, X)) return INS_OK;
  hex_box(X, lo, hi);
  double size = 0.0, vmax2 = 0.0;
  for (int d = 0; d < 3; d++) size = hi[d] - lo[d] > size ? hi[d] - lo[d] : size;
  for (int j = 0; j < 8; j++) {
    double s2 = 0.0;
    for (int c = 0; c < 3; c++) {
      double v = ins_field_nodal_get(u, nodes[j], c);
      s2 += v * v;
    }
    vmax2 = s2 > vmax2 ? s2 : vmax2;
  }
  double reach = fmax(0.25 * size, 4.0 * dt * sqrt(vmax2));
  if (!isfinite(reach)) {
    *ok = false;
    return INS_OK;
  }
  return ball_search(T, u, p, reach, &h0, 1, false, fixed, bo, ok);
}

static bool release_pending(const trace *T) {
  if (T->max_releases > 0 && T->next_release >= T->max_releases) return false;
  if (T->release_every == 0.0 && T->next_release > 0) return false;
  return true;
}

/* Keep the current velocity near the particles (and the seeds while
 * releases are pending) only; under MPI (bo set) the remote faces the
 * neighbourhoods reach are recorded for the other side.  *done is false when
 * the neighbourhoods are too large to be worth it (then nothing is kept). */
static ins_status keep_velocity_sparse(trace *T, const ins_flowfield *f, const ins_field *u,
                                       double dt, ball_out *bo, bool *done) {
  ins_context ctx = T->ctx;
  const ins_mesh *m = &ctx->mesh;
  const bool fixed = T->static_mesh || m->coords_static;
  *done = false;
  if (!ctx->seva.nbr) return INS_OK; /* no face adjacency (no hexes): full copies */
  if (!T->u0_slot) {
    T->u0_slot = ins_malloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1) * sizeof *T->u0_slot);
    T->stamp = ins_calloc((size_t)(m->n_hex > 0 ? m->n_hex : 1), sizeof *T->stamp);
    if (!T->u0_slot || !T->stamp) {
      ins_free(T->u0_slot);
      ins_free(T->stamp);
      T->u0_slot = NULL;
      T->stamp = NULL;
      return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the previous velocity");
    }
    for (int64_t i = 0; i < m->n_nodes; i++) T->u0_slot[i] = -1;
    T->u0_n = 0;
    T->stamp_cur = 0;
  }
  for (int64_t k = 0; k < T->u0_n; k++) T->u0_slot[T->u0_nodes[k]] = -1;
  T->u0_n = 0;
  T->u0_sparse = false;
  bool ok = true;
  for (int64_t i = 0; i < T->np && ok; i++) {
    const ins_particle *p = &T->P[i];
    if (p->status != INS_PT_ALIVE || p->h < 0) continue;
    INS_TRY(cache_ball(T, u, p->x, p->h, dt, fixed, bo, &ok));
  }
  if (ok && release_pending(T)) {
    INS_TRY(seed_hints(T));
    for (int i = 0; i < T->n_seeds && ok; i++) {
      int64_t h;
      double xi[3];
      if (find_seed(T, f, i, &h, xi))
        INS_TRY(cache_ball(T, u, T->seeds + 3 * i, h, dt, fixed, bo, &ok));
    }
  }
  /* Gathering a node costs several cache misses, streaming it a few
   * nanoseconds: beyond a sixteenth of the nodes the full copy is cheaper
   * (on small meshes either takes microseconds). */
  if (!ok || (T->u0_n > m->n_nodes / 16 && T->u0_n > 4096)) {
    for (int64_t k = 0; k < T->u0_n; k++) T->u0_slot[T->u0_nodes[k]] = -1;
    T->u0_n = 0;
    return INS_OK;
  }
  T->u0_sparse = true;
  T->n_sparse_steps++;
  *done = true;
  return INS_OK;
}

/* Continue the neighbourhood searches other ranks sent (rbuf: rc[r] bytes
 * from rank r at rd[r]) from the elements behind the faces they reached. */
static ins_status ball_imports(trace *T, const ins_field *u, const char *rbuf, const int *rc,
                               const int *rd, bool fixed, ball_out *bo, bool *ok) {
  ins_context ctx = T->ctx;
  const ins_seva *sv = &ctx->seva;
  for (int r = 0; r < ctx->size; r++) {
    int q = -1;
    for (int k = 0; k < sv->n_peers; k++)
      if (sv->peer_rank[k] == r) q = k;
    const int64_t nd = rc[r] / (int64_t)sizeof(double);
    int64_t at = 0;
    while (at + 6 <= nd && *ok) {
      double hd[6];
      memcpy(hd, rbuf + rd[r] + at * 8, sizeof hd);
      int64_t cnt = (int64_t)hd[5];
      if (cnt < 1 || at + 6 + cnt > nd || q < 0)
        return INS_CTX_ERR(ctx, INS_ERR_INTERNAL, "bad neighbourhood record from rank %d", r);
      INS_TRY(ins_reserve(&ctx->err, (void **)&T->rem, &T->rem_cap, cnt, sizeof *T->rem));
      int ns = 0;
      for (int64_t i = 0; i < cnt; i++) {
        double v;
        memcpy(&v, rbuf + rd[r] + (at + 6 + i) * 8, sizeof v);
        int64_t hint = (int64_t)v;
        if (hint >= 0 && hint < sv->peer_count[q])
          T->rem[ns++] = sv->remote_slot[sv->peer_first[q] + hint] / 6;
      }
      at += 6 + cnt;
      /* the seeds are copied out: the search reuses T->rem for its own faces */
      int64_t seeds[64], *hs = ns <= 64 ? seeds : ins_malloc((size_t)ns * sizeof *hs);
      if (!hs) return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the previous velocity");
      memcpy(hs, T->rem, (size_t)ns * sizeof *hs);
      bo->hops = (int)hd[4];
      T->n_ball_imports++;
      ins_status st = ball_search(T, u, hd, hd[3], hs, ns, true, fixed, bo, ok);
      if (hs != seeds) ins_free(hs);
      INS_TRY(st);
    }
  }
  return INS_OK;
}

/* The sparse previous velocity on several ranks: each rank keeps the nodes
 * near its own particles and seeds, and, in exchange rounds, those near the
 * particles and seeds of other ranks whose neighbourhoods cross into it
 * (a particle that arrives during the next step finds its previous velocity
 * here as it would on one rank).  The rounds end when nothing is in flight
 * (at most BALL_HOPS + 1).  Sparse only if every rank could: *done is the
 * same everywhere.  Collective; a local failure is agreed on (full copies). */
static ins_status keep_velocity_sparse_mpi(trace *T, const ins_flowfield *f, const ins_field *u,
                                           double dt, bool *done) {
  ins_context ctx = T->ctx;
  const int P = ctx->size;
  const bool fixed = T->static_mesh || ctx->mesh.coords_static;
  *done = false;
  outbox *out = ins_calloc((size_t)P, sizeof *out);
  int *cnt = ins_calloc((size_t)4 * P, sizeof(int));
  ins_status st = out && cnt ? INS_OK
                             : INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the previous velocity");
  ball_out bo = {out, 0};
  bool local = false;
  if (st == INS_OK) st = keep_velocity_sparse(T, f, u, dt, &bo, &local);
  bool ok = st == INS_OK && local;
  char *sbuf = NULL, *rbuf = NULL;
  int64_t scap = 0;
  ins_status mpi = INS_OK;
  for (int round = 0; round <= BALL_HOPS + 1; round++) {
    int64_t stot = 0;
    for (int r = 0; ok && r < P; r++) stot += out[r].len;
    if (ok && stot > INT_MAX / 2) ok = false;
    if (ok && ins_reserve(&ctx->err, (void **)&sbuf, &scap, stot + 1, 1) != INS_OK) ok = false;
    int64_t v[2] = {stot, !ok}, tot[2];
    if (ins_mpi_allreduce(v, tot, 2, MPI_INT64_T, MPI_SUM, ctx->comm) != MPI_SUCCESS) {
      mpi = INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed keeping the previous velocity");
      break;
    }
    if (tot[1] > 0) {
      ok = false;
      break;
    }
    if (tot[0] == 0) break; /* nothing in flight anywhere: every neighbourhood is complete */
    if (round == BALL_HOPS + 1) { /* cannot happen (hops are bounded): be safe */
      ok = false;
      break;
    }
    int *rc = cnt + 2 * P, *rd = cnt + 3 * P;
    ins_status xs = exchange(ctx, out, sbuf, cnt, &rbuf, "keeping the previous velocity");
    if (xs == INS_ERR_MPI) {
      mpi = xs;
      break;
    }
    if (xs != INS_OK) {
      ok = false;
      break;
    }
    ins_status s2 = ball_imports(T, u, rbuf, rc, rd, fixed, &bo, &ok);
    if (s2 != INS_OK) {
      if (st == INS_OK) st = s2;
      ok = false;
    }
    /* a rank that gives up still takes part in the rounds (its partners
     * learn it at the next reduction) */
  }
  if (mpi == INS_OK) {
    bool all;
    mpi = ins_comm_all(ctx->comm, &ctx->err, ok, &all, "keeping the previous velocity");
    ok = all;
  }
  if (out)
    for (int r = 0; r < P; r++) ins_free(out[r].buf);
  ins_free(out);
  ins_free(cnt);
  ins_free(sbuf);
  ins_free(rbuf);
  if (mpi != INS_OK) return mpi;
  if (ok) {
    *done = true;
    return INS_OK;
  }
  /* Not sparse this step (on every rank): forget the nodes gathered. */
  if (local) T->n_sparse_steps--;
  for (int64_t k = 0; T->u0_slot && k < T->u0_n; k++) T->u0_slot[T->u0_nodes[k]] = -1;
  T->u0_n = 0;
  T->u0_sparse = false;
  return st;
}

/* Keep the current velocity as the previous step's: near the particles
 * (unless configured otherwise or a miss happened), else all of it.
 * Collective under MPI (every rank calls it, the same decision everywhere). */
static ins_status keep_velocity(trace *T, const ins_flowfield *f, const ins_field *u, double dt) {
  ins_context ctx = T->ctx;
  /* (a planar mesh keeps full copies: the neighbourhood search is the hexes') */
  if (T->prev_velocity == 0 && !T->sparse_off && !ctx->mesh.planar &&
      (ctx->size > 1 || ctx->seva.nbr)) {
    bool done = false;
    if (ctx->size == 1)
      INS_TRY(keep_velocity_sparse(T, f, u, dt, NULL, &done));
    else
      INS_TRY(keep_velocity_sparse_mpi(T, f, u, dt, &done));
    if (done) return INS_OK;
  }
  return keep_velocity_full(T, u);
}

static ins_status resolve_fields(trace *T, ins_extract *ex, ins_field **u) {
  ins_context ctx = T->ctx;
  INS_TRY(ins_field_resolve(ctx, T->velocity, u));
  INS_CHECK(&ctx->err, (*u)->ncomp == 3 && (*u)->assoc == INS_NODAL, INS_ERR_FIELD,
            "particles '%s': velocity field '%s' must be a nodal vector", ex->name, T->velocity);
  if (!T->fl && ex->nfields > 0) {
    T->fl = ins_calloc((size_t)ex->nfields, sizeof *T->fl);
    INS_CHECK(&ctx->err, T->fl, INS_ERR_NOMEM, "out of memory");
  }
  int stride = 5;
  for (int i = 0; i < ex->nfields; i++) {
    INS_TRY(ins_field_resolve(ctx, ex->fields[i], &T->fl[i]));
    stride += T->fl[i]->ncomp;
  }
  T->nfl = ex->nfields;
  INS_CHECK(&ctx->err, T->stride == 0 || T->stride == stride, INS_ERR_FIELD,
            "particles '%s': the fields changed shape between steps", ex->name);
  T->stride = stride;
  return INS_OK;
}

/* Local preparation of a step: particles re-found if the mesh may have
 * moved, particles in failed elements stopped.  The index is not checked
 * here: a moving mesh marks it out of date, and the moved-node check runs
 * only when a global search needs the index (a release, a failed walk). */
static ins_status step_local(trace *T, const ins_flowfield *f) {
  ins_context ctx = T->ctx;
  const bool fixed = T->static_mesh || ctx->mesh.coords_static;
  if (!T->loc.cell_start)
    INS_TRY(ins_loc_build(&ctx->err, &ctx->mesh, &T->loc));
  else if (!fixed)
    ins_loc_invalidate(&T->loc, &ctx->err);
  for (int64_t i = 0; i < T->np; i++) {
    ins_particle *p = &T->P[i];
    p->mark = 0;
    p->have_u = 0; /* the fields (and maybe the mesh) changed */
    if (p->status != INS_PT_ALIVE || p->h < 0) continue;
    if (f->act && !f->act[p->h]) {
      p->status = INS_PT_LEFT;
      continue;
    }
    if (!fixed) {
      /* Walked from its element: found there again at once unless the
       * nodes moved. */
      int64_t slot;
      if (ins_particle_locate(f, p, p->h, &slot) != INS_PT_DONE) p->status = INS_PT_LEFT;
    }
  }
  return INS_OK;
}

/* Drop every particle; keep: their path buffers go to the pool for the next
 * release (when the pool has room). */
static void clear_particles(trace *T, bool keep) {
  if (keep && ins_reserve(&T->ctx->err, (void **)&T->pool, &T->pool_cap, T->npool + T->np,
                          sizeof *T->pool) != INS_OK)
    keep = false; /* no room: freed as before (not an error) */
  for (int64_t i = 0; i < T->np; i++) {
    ins_particle *p = &T->P[i];
    if (keep && p->path) {
      T->pool[T->npool++] = (struct path_buf){p->path, p->path_cap};
      p->path = NULL;
      p->npath = p->path_cap = 0;
    } else {
      particle_free(p);
    }
  }
  T->np = 0;
}

static void pool_free(trace *T) {
  for (int64_t i = 0; i < T->npool; i++) ins_free(T->pool[i].p);
  ins_free(T->pool);
  T->pool = NULL;
  T->npool = T->pool_cap = 0;
}

/* The hexes the caches computed this step join the table kept across steps
 * (read-only while the threads walked). */
static void keep_geometry(trace *T) {
  for (int i = -1; i < T->nhcs; i++) ins_hexgeom_take(&T->geo, i < 0 ? &T->hc : &T->hcs[i].c);
}

static ins_status tr_run(ins_context ctx, ins_extract *ex) {
  trace *T = ex->priv;
  T->ctx = ctx;
  T->err = INS_OK;
  ins_field *u = NULL;
  const double t1 = ctx->time;
  T->err = resolve_fields(T, ex, &u);
  if (!T->hc.e && T->err == INS_OK) T->err = ins_hexcache_init(&ctx->err, &T->hc, 1024);
  if (T->hc.e) ins_hexcache_reset(&T->hc);
  /* What the walks learnt about last step's hexes holds while the activity
   * is the same (the walk reads the activity itself; this is the cautious
   * side): their nodes and links always, their geometry while the mesh is
   * static (kept since it was declared so). */
  const bool fixed = T->static_mesh || ctx->mesh.coords_static;
  if (fixed != T->geo_fixed || T->geo_act != ctx->act_version) {
    ins_hexgeom_clear(&T->geo);
    T->geo_act = ctx->act_version;
    T->geo_fixed = fixed;
  }
  T->hc.geo = &T->geo;
  T->hc.geo_fixed = fixed;
  /* a full table keeps what it has (nothing more is listed for it) */
  T->hc.keep_geo = ins_hexgeom_room(&T->geo);
  ins_flowfield f = {&ctx->mesh, &T->loc, ins_ctx_loc_nbr(ctx), ins_ctx_loc_act(ctx), u, NULL, t1, t1,
                     NULL, &T->u0_misses, T->hc.e ? &T->hc : NULL};
  T->u0_misses = 0;
  T->loc.status = INS_OK;
  if (T->err == INS_OK) T->err = step_local(T, &f);
  ins_status mpi = INS_OK;
  if (T->mode == 0) {
    if (!isfinite(T->release)) T->release = t1;
    bool first = !T->have_u0;
    /* The time base (and so dt_max and whether advance_all runs, a
     * collective) must not depend on this rank's own failure. */
    if (!first) f.t0 = T->t0;
    if (!first && T->err == INS_OK) {
      f.u0 = T->u0;
      f.u0_slot = T->u0_sparse ? T->u0_slot : NULL;
    }
    double dt_max = T->substeps > 0 && t1 > f.t0 ? (t1 - f.t0) / (double)T->substeps : 0.0;
    if (T->max_dt > 0 && (dt_max == 0.0 || T->max_dt < dt_max)) dt_max = T->max_dt;
    /* Releases due by t1; on the first step only the last one that is due
     * (earlier ones would all start at the first step's time). */
    for (;;) {
      if (T->max_releases > 0 && T->next_release >= T->max_releases) break;
      if (T->release_every == 0.0 && T->next_release > 0) break;
      double tr = T->release + (double)T->next_release * T->release_every;
      if (tr > t1 + 1e-12 * fmax(1.0, fabs(t1))) break;
      double tn = T->release + (double)(T->next_release + 1) * T->release_every;
      bool later_due = T->release_every > 0 && tn <= t1 + 1e-12 * fmax(1.0, fabs(t1)) &&
                       (T->max_releases == 0 || T->next_release + 1 < T->max_releases);
      if (first && later_due) {
        T->next_release++;
        continue;
      }
      double start = first ? t1 : fmax(tr, f.t0);
      ins_status s = release_rake(T, &f, T->next_release, start);
      if (s != INS_OK && T->err == INS_OK) T->err = s;
      T->next_release++;
      /* Particles released inside the step move on to t1 with the others. */
    }
    if (!first && dt_max > 0) mpi = advance_all(T, &f, t1, dt_max);
    /* Under MPI the misses and whether every rank can keep the velocity are
     * agreed on: the sparse copy is collective, and a miss anywhere switches
     * every rank to full copies. */
    int64_t misses = T->u0_misses;
    bool all_can = true;
    if (ctx->size > 1 && mpi == INS_OK) {
      int64_t v[2] = {T->u0_misses, !(T->err == INS_OK && u)}, tot[2] = {0, 1};
      if (ins_mpi_allreduce(v, tot, 2, MPI_INT64_T, MPI_SUM, ctx->comm) != MPI_SUCCESS)
        mpi = INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed after moving particles");
      misses = tot[0];
      all_can = tot[1] == 0;
    }
    if (misses > 0) {
      /* Some particle reached beyond the neighbourhood kept last step: those
       * lookups used the current velocity.  Keep everything from now on. */
      T->n_u0_misses += T->u0_misses;
      if (!T->sparse_off && ctx->verbose >= 1 && ctx->rank == 0)
        fprintf(stderr,
                "insitu: warning: particles '%s': %lld velocity lookups at step %lld fell "
                "outside the previous step's velocity kept near the particles (the current "
                "velocity stood in); keeping the whole previous velocity from now on\n",
                ex->name, (long long)misses, (long long)ctx->step);
      T->sparse_off = true;
    }
    if (T->err == INS_OK && u)
      T->err = ctx->size > 1 && (!all_can || mpi != INS_OK)
                   ? keep_velocity_full(T, u)
                   : keep_velocity(T, &f, u, first ? 0.0 : t1 - f.t0);
    T->t0 = t1;
    T->have_u0 = T->err == INS_OK;
  } else if (ctx->step % T->out_every == 0) {
    /* Streamlines of the current field, from the rake, every output step. */
    clear_particles(T, true);
    f.t0 = f.t1 = 0.0;
    ins_status s = release_rake(T, &f, 0, 0.0);
    if (s != INS_OK && T->err == INS_OK) T->err = s;
    mpi = advance_all(T, &f, T->step * (double)T->max_steps, T->step);
  }
  keep_geometry(T);
  /* A lazy index refresh that failed (out of memory) fails the step. */
  if (T->loc.status != INS_OK && T->err == INS_OK) T->err = T->loc.status;
  if (mpi != INS_OK) {
    T->have_u0 = false;
    return mpi;
  }
  /* Output at the extract's cadence (the files are written here, since the
   * extract itself runs every step). */
  ins_status st = ins_agree(ctx, T->err, ex->name);
  /* Whether the next step advances (have_u0) must be the same on every rank:
   * advance_all is collective.  A failure on one rank restarts the pathlines'
   * time base on all of them (before, the failing rank skipped the next
   * step's advance while the others entered its MPI_Alltoall: a hang). */
  if (st != INS_OK) T->have_u0 = false;
  if (st != INS_OK || ctx->step % T->out_every != 0) return st;
  st = ins_agree(ctx, build_output(T, ex), ex->name);
  if (st == INS_OK) ex->write_now = true; /* the caller writes the step (output/series.c) */
  return st;
}

static void tr_destroy(ins_extract *ex) {
  trace *T = ex->priv;
  if (!T) return;
  helper_stop(T);
  clear_particles(T, false);
  pool_free(T);
  ins_free(T->P);
  ins_free(T->seeds);
  ins_free(T->u0);
  ins_free(T->u0_slot);
  ins_free(T->u0_nodes);
  ins_free(T->stamp);
  ins_free(T->bfs);
  ins_free(T->rem);
  ins_free(T->seed_h);
  ins_hexcache_free(&T->hc);
  ins_hexgeom_free(&T->geo);
  for (int i = 0; i < T->nhcs; i++) ins_hexcache_free(&T->hcs[i].c);
  ins_free(T->hcs);
  ins_free(T->fl);
  ins_loc_free(&T->loc);
  ins_free(T);
  ex->priv = NULL;
}

void ins_trace_counters(const ins_extract *ex, int64_t out[INS_TRACE_NCOUNTERS]) {
  const trace *T = ex->priv;
  for (int i = 0; i < INS_TRACE_NCOUNTERS; i++) out[i] = 0;
  if (!T) return;
  out[0] = T->n_sparse_steps;
  out[1] = T->n_full_steps;
  out[2] = T->n_u0_misses;
  out[3] = T->u0_sparse ? T->u0_n : 0;
  out[4] = T->loc.n_refreshes;
  out[5] = T->loc.n_builds;
  out[6] = T->n_ball_imports;
  out[7] = T->hc.geo_hits;
  for (int i = 0; i < T->nhcs; i++) out[7] += T->hcs[i].c.geo_hits;
  out[8] = T->geo.clears;
}

const ins_extract_ops ins_extract_particles_ops = {
    .type = "particles",
    .parse = tr_parse,
    .prepare = tr_prepare,
    .run = tr_run,
    .destroy = tr_destroy,
    .collective = true,
    .writes_vtk = false,
};
