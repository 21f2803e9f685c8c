/*
 * derive.c -- derived quantities, computed only when an extract asks for them
 * and cached for the step.  A derived name is a base field plus a suffix; the
 * base may itself be derived ("velocity_vorticity_magnitude" is the magnitude
 * of the vorticity of velocity).  Registered fields always win over a
 * derivation of the same name.
 *
 *   suffix          base              result
 *   _magnitude      any               |v|; a symmetric tensor's Frobenius norm
 *   _x _y _z        vector            component
 *   _xx _yy _zz
 *   _xy _yz _xz     symmetric tensor  component
 *   _von_mises      symmetric tensor  sqrt(((s1-s2)^2+(s2-s3)^2+(s3-s1)^2)/2
 *                                     + 3(sxy^2+syz^2+sxz^2))
 *   _pressure       symmetric tensor  -(sxx+syy+szz)/3
 *   _vorticity      nodal vector      curl u (vector)
 *   _helicity       nodal vector      u . curl u
 *   _q_criterion    nodal vector      Q = (|W|^2 - |S|^2)/2 = -tr(L L)/2, L = grad u
 *   _divergence     nodal vector      tr L
 *   _stream_function nodal vector     psi of a planar flow: dpsi/dy = u, dpsi/dx = -v
 *                   (planar mesh)     (kernels/planar.c: u dy - v dx integrated along
 *                                     the quads' edges from a reference node, psi = 0
 *                                     at the node of smallest global id)
 *
 * The pointwise quantities keep the association of their base (nodal or
 * element).  The gradient ones use the element shape functions: for each
 * active hex the gradient of its trilinear interpolant at the element centre,
 * L = J^-1 dN/dxi u (exact for a linear field, and defined for the degenerate
 * hexes solvers write as wedges and tets), averaged at each node over its
 * hexes weighted by their volume (on a planar mesh: each quad as the hex it
 * sweeps through its plane, so d/dz = 0 and the weights are the areas).  Under MPI the sums at a node on a
 * partition boundary are added over the ranks holding it (seva/partition_match.c shared
 * nodes), so the result equals the 1-rank one.  That exchange is collective:
 * it happens in ins_derive_prepare(), which the context calls on every rank
 * before the extracts of an output step for every gradient quantity named in
 * the config; a gradient first asked for elsewhere (outside a collective
 * phase) averages its own rank's hexes only.  Nodes with no active hex read
 * NaN.
 */
#include "alloc.h"
#include "context.h"
#include "derive.h"
#include "fields.h"
#include "locate.h"
#include "planar.h"
#include <limits.h>
#include <math.h>

typedef enum {
  D_MAG, D_X, D_Y, D_Z,
  D_XX, D_YY, D_ZZ, D_XY, D_YZ, D_XZ,
  D_VON_MISES, D_PRESSURE,
  D_VORTICITY, D_HELICITY, D_Q, D_DIV, D_STREAM
} dkind;

typedef enum { NEEDS_ANY, NEEDS_VECTOR, NEEDS_TENSOR, NEEDS_NODAL_VECTOR, NEEDS_PLANAR } dneeds;

static const struct {
  const char *suffix;
  dkind k;
  dneeds needs;
  int ncomp; /* of the result */
} suffixes[] = {
    {"_stream_function", D_STREAM, NEEDS_PLANAR, 1},
    {"_magnitude", D_MAG, NEEDS_ANY, 1},
    {"_von_mises", D_VON_MISES, NEEDS_TENSOR, 1},
    {"_pressure", D_PRESSURE, NEEDS_TENSOR, 1},
    {"_vorticity", D_VORTICITY, NEEDS_NODAL_VECTOR, 3},
    {"_helicity", D_HELICITY, NEEDS_NODAL_VECTOR, 1},
    {"_q_criterion", D_Q, NEEDS_NODAL_VECTOR, 1},
    {"_divergence", D_DIV, NEEDS_NODAL_VECTOR, 1},
    {"_xx", D_XX, NEEDS_TENSOR, 1},
    {"_yy", D_YY, NEEDS_TENSOR, 1},
    {"_zz", D_ZZ, NEEDS_TENSOR, 1},
    {"_xy", D_XY, NEEDS_TENSOR, 1},
    {"_yz", D_YZ, NEEDS_TENSOR, 1},
    {"_xz", D_XZ, NEEDS_TENSOR, 1},
    {"_x", D_X, NEEDS_VECTOR, 1},
    {"_y", D_Y, NEEDS_VECTOR, 1},
    {"_z", D_Z, NEEDS_VECTOR, 1},
};
#define NSUFFIX ((int)(sizeof suffixes / sizeof suffixes[0]))

/* Split name into base + known suffix; returns the suffix index or -1. */
static int split(const char *name, char *base, size_t len) {
  size_t n = strlen(name);
  for (int i = 0; i < NSUFFIX; i++) {
    size_t m = strlen(suffixes[i].suffix);
    if (n > m && strcmp(name + n - m, suffixes[i].suffix) == 0 && n - m < len) {
      memcpy(base, name, n - m);
      base[n - m] = 0;
      return i;
    }
  }
  return -1;
}

bool ins_derive_known(ins_context ctx, const char *name) {
  char base[INS_NAME_MAX];
  if (split(name, base, sizeof base) < 0) return false;
  return ins_field_known(ctx, base);
}

/* Pointwise value of a derivation from the base's components. */
static double pointwise(dkind k, int ncomp, const double *v) {
  switch (k) {
  case D_MAG: {
    double s = 0;
    for (int c = 0; c < ncomp; c++) s += (ncomp == 6 && c >= 3 ? 2 : 1) * v[c] * v[c];
    return sqrt(s);
  }
  case D_X: case D_XX: return v[0];
  case D_Y: case D_YY: return v[1];
  case D_Z: case D_ZZ: return v[2];
  case D_XY: return v[3];
  case D_YZ: return v[4];
  case D_XZ: return v[5];
  case D_VON_MISES: {
    double a = v[0] - v[1], b = v[1] - v[2], c = v[2] - v[0];
    return sqrt(0.5 * (a * a + b * b + c * c) + 3 * (v[3] * v[3] + v[4] * v[4] + v[5] * v[5]));
  }
  case D_PRESSURE: return -(v[0] + v[1] + v[2]) / 3;
  default: return NAN;
  }
}


/* Volume-weighted nodal average of the element-centre velocity gradients:
 * L[9*i + 3*a + b] = d u_a / d x_b.  w: per-node weight scratch.  collective
 * (ins_derive_prepare only): the sums at partition nodes are exchanged, and
 * every rank must call. */
static ins_status nodal_gradient(ins_context ctx, const ins_field *u, double *L, double *w,
                                 bool collective) {
  const ins_mesh *m = &ctx->mesh;
  memset(L, 0, (size_t)m->n_nodes * 9 * sizeof *L);
  memset(w, 0, (size_t)m->n_nodes * sizeof *w);
  /* (on a planar mesh the quads as the hexes they sweep: mesh.h) */
  const uint8_t *act = ctx->seva_built ? ins_ctx_loc_act(ctx) : NULL;
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->type != ins_mesh_cell_type(m)) continue;
    for (int64_t k = 0; k < b->n; k++) {
      if (act && !act[b->first + k]) continue;
      int64_t nd[8];
      double x[8][3], v[8][3];
      for (int j = 0; j < 8; j++) {
        nd[j] = ins_cell_node(b, k, j);
        ins_cell_xyz(m, nd[j], j, x[j]);
        for (int c = 0; c < 3; c++) v[j][c] = ins_field_nodal_get(u, nd[j], c);
      }
      double Le[9], det;
      if (!ins_hex8_center_gradient(x, v, Le, &det)) continue;
      double vol = 8 * fabs(det);
      for (int j = 0; j < 8; j++) {
        int dup = 0; /* a repeated node of a degenerate hex counts once */
        for (int q = 0; q < j; q++) dup |= nd[q] == nd[j];
        if (dup) continue;
        double *o = L + 9 * nd[j];
        for (int q = 0; q < 9; q++) o[q] += vol * Le[q];
        w[nd[j]] += vol;
      }
    }
  }
  if (collective && ctx->size > 1) {
    INS_TRY(ins_shared_node_gradient_sum(ctx, INS_OK, L, w));
  }
  for (int64_t i = 0; i < m->n_nodes; i++) {
    double *o = L + 9 * i;
    if (w[i] > 0)
      for (int q = 0; q < 9; q++) o[q] /= w[i];
    else
      for (int q = 0; q < 9; q++) o[q] = NAN;
  }
  return INS_OK;
}

ins_status ins_shared_node_gradient_sum(ins_context ctx, ins_status local, double *L, double *w) {
  const ins_seva *s = &ctx->seva;
  const int64_t ns = s->n_shared;
  double *v = NULL;
  if (local == INS_OK && ns > 0) {
    v = ins_malloc((size_t)ns * 10 * sizeof *v);
    if (!v) local = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory summing gradients at partition nodes");
  }
  if (local == INS_OK)
    for (int64_t i = 0; i < ns; i++) {
      memcpy(v + 10 * i, L + 9 * (int64_t)s->shared_node[i], 9 * sizeof *v);
      v[10 * i + 9] = w[s->shared_node[i]];
    }
  ins_status st = ins_shared_sum(INS_PART(ctx), local, v, 10);
  if (st == INS_OK)
    for (int64_t i = 0; i < ns; i++) {
      memcpy(L + 9 * (int64_t)s->shared_node[i], v + 10 * i, 9 * sizeof *v);
      w[s->shared_node[i]] = v[10 * i + 9];
    }
  ins_free(v);
  return st;
}

static ins_status derive_gradient(ins_context ctx, const char *name, dkind k, const ins_field *u,
                                  ins_field *f, bool collective) {
  const ins_mesh *m = &ctx->mesh;
  int64_t nn = m->n_nodes > 0 ? m->n_nodes : 1;
  double *L = ins_malloc((size_t)nn * 9 * sizeof *L), *w = ins_malloc((size_t)nn * sizeof *w);
  if (!L || !w) {
    ins_free(L);
    ins_free(w);
    ins_status st = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory deriving '%s' on %lld nodes",
                                name, (long long)m->n_nodes);
    if (collective && ctx->size > 1) /* the others wait in the exchange */
      (void)ins_shared_node_gradient_sum(ctx, st, NULL, NULL);
    return st;
  }
  ins_status st = nodal_gradient(ctx, u, L, w, collective);
  if (st == INS_OK) {
    for (int64_t i = 0; i < m->n_nodes; i++) {
      const double *g = L + 9 * i;
      double om[3] = {g[7] - g[5], g[2] - g[6], g[3] - g[1]};
      double *o = f->cache + (int64_t)f->ncomp * i;
      switch (k) {
      case D_VORTICITY: memcpy(o, om, sizeof om); break;
      case D_HELICITY: {
        double h = 0;
        for (int c = 0; c < 3; c++) h += ins_field_nodal_get(u, i, c) * om[c];
        o[0] = h;
        break;
      }
      case D_Q: {
        double s = 0;
        for (int a = 0; a < 3; a++)
          for (int b = 0; b < 3; b++) s += g[3 * a + b] * g[3 * b + a];
        o[0] = -0.5 * s;
        break;
      }
      default: o[0] = g[0] + g[4] + g[8]; break;
      }
    }
  }
  ins_free(L);
  ins_free(w);
  return st;
}

/* The gradient quantity suffixes[si] of the nodal vector src into f's cache,
 * for this step.  collective: see nodal_gradient(); a rank that fails before
 * the exchange still takes part in it. */
static ins_status gradient_into(ins_context ctx, const char *name, int si, const ins_field *src,
                                ins_field *f, bool collective) {
  const int64_t nc = suffixes[si].ncomp, n = ctx->mesh.n_nodes * nc;
  ins_status st = ins_reserve(&ctx->err, (void **)&f->cache, &f->cache_cap, n > 0 ? n : 1,
                              sizeof(double));
  if (st != INS_OK) {
    if (collective && ctx->size > 1) (void)ins_shared_node_gradient_sum(ctx, st, NULL, NULL);
    return st;
  }
  INS_TRY(derive_gradient(ctx, name, suffixes[si].k, src, f, collective));
  for (int c = 0; c < nc; c++)
    f->comp[c] = (ins_view){f->cache + c, INS_FLOAT64, (int64_t)(nc * sizeof(double))};
  f->cache_step = ctx->stats.steps;
  return INS_OK;
}

/* ---------------------------------------------------------------- stream function
 * Each rank integrates psi over its own quads (kernels/planar.c), one
 * constant per connected part of them (psi = 0 at the part's node of
 * smallest global id).  Under MPI the constants are fixed over the ranks:
 * the values at the shared partition nodes are exchanged with the ranks
 * holding them (ins_shared_exchange); for each pair of parts (on two ranks)
 * that meet at shared nodes the lower rank takes the mean difference of
 * their values there; every rank gathers those differences and the parts'
 * reference ids, and walks the same breadth-first spanning tree of the parts
 * from the part with the smallest reference id of each connected set (its
 * constant 0): psi = 0 at the node of smallest global id of every connected
 * part of the whole mesh, as at one rank. */

typedef struct sf_edge {
  int64_t a, peer, b; /* local part, the peer rank's part */
  double sum;
  int64_t n;
} sf_edge;

/* The constants of this rank's parts (c[k] added to part k), from every
 * rank's parts and differences.  all: per rank r, at off[r]: nparts, nedges,
 * nparts reference ids, then (a, peer, b, d) per edge.  Local. */
static ins_status sf_tree(ins_context ctx, const double *all, const int *off, int64_t nmine,
                          double *c) {
  const int P = ctx->size;
  int64_t *first = ins_malloc((size_t)(P + 1) * sizeof *first);
  if (!first) return INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the stream function");
  int64_t ng = 0, ne = 0;
  for (int r = 0; r < P; r++) {
    first[r] = ng;
    ng += (int64_t)all[off[r]];
    ne += (int64_t)all[off[r] + 1];
  }
  first[P] = ng;
  double *refg = ins_malloc((size_t)(ng + 1) * sizeof *refg), *cg = ins_malloc((size_t)(ng + 1) * sizeof *cg);
  int64_t *deg = ins_calloc((size_t)ng + 2, sizeof *deg), *adj = ins_malloc((size_t)(2 * ne + 1) * sizeof *adj);
  double *ad = ins_malloc((size_t)(2 * ne + 1) * sizeof *ad);
  int64_t *order = ins_malloc((size_t)(ng + 1) * sizeof *order), *queue = ins_malloc((size_t)(ng + 1) * sizeof *queue);
  int64_t *fill = ins_malloc((size_t)(ng + 1) * sizeof *fill);
  ins_status st = INS_OK;
  if (!refg || !cg || !deg || !adj || !ad || !order || !queue || !fill) {
    st = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the stream function");
    goto out;
  }
  for (int r = 0; r < P; r++) {
    const double *h = all + off[r];
    const int64_t np = (int64_t)h[0], nr = (int64_t)h[1];
    for (int64_t k = 0; k < np; k++) refg[first[r] + k] = h[2 + k];
    for (int64_t k = 0; k < nr; k++) {
      const double *q = h + 2 + np + 4 * k;
      const int peer = (int)q[1];
      const int64_t ga = first[r] + (int64_t)q[0], gb = first[peer] + (int64_t)q[2];
      deg[ga + 1]++, deg[gb + 1]++;
    }
  }
  for (int64_t g = 0; g < ng; g++) deg[g + 1] += deg[g];
  memcpy(fill, deg, (size_t)ng * sizeof *fill);
  for (int r = 0; r < P; r++) {
    const double *h = all + off[r];
    const int64_t np = (int64_t)h[0], nr = (int64_t)h[1];
    for (int64_t k = 0; k < nr; k++) {
      const double *q = h + 2 + np + 4 * k;
      const int64_t ga = first[r] + (int64_t)q[0], gb = first[(int)q[1]] + (int64_t)q[2];
      /* psi_a + c_a = psi_b + c_b at the shared nodes: c_b = c_a + d */
      adj[fill[ga]] = gb, ad[fill[ga]++] = q[3];
      adj[fill[gb]] = ga, ad[fill[gb]++] = -q[3];
    }
  }
  /* roots: the parts in the order of their reference ids (then of their ranks) */
  for (int64_t g = 0; g < ng; g++) order[g] = g, cg[g] = NAN;
  for (int64_t i = 1; i < ng; i++) /* insertion sort: few parts */
    for (int64_t j = i; j > 0 && (refg[order[j - 1]] > refg[order[j]] ||
                                  (refg[order[j - 1]] == refg[order[j]] && order[j - 1] > order[j]));
         j--) {
      int64_t t = order[j];
      order[j] = order[j - 1], order[j - 1] = t;
    }
  for (int64_t i = 0; i < ng; i++) {
    const int64_t root = order[i];
    if (!isnan(cg[root])) continue;
    cg[root] = 0.0;
    int64_t head = 0, tail = 0;
    queue[tail++] = root;
    while (head < tail) {
      const int64_t a = queue[head++];
      for (int64_t k = deg[a]; k < deg[a + 1]; k++)
        if (isnan(cg[adj[k]])) {
          cg[adj[k]] = cg[a] + ad[k];
          queue[tail++] = adj[k];
        }
    }
  }
  for (int64_t k = 0; k < nmine; k++) c[k] = cg[first[ctx->rank] + k];
out:
  ins_free(first), ins_free(refg), ins_free(cg), ins_free(deg), ins_free(adj), ins_free(ad);
  ins_free(order), ins_free(queue), ins_free(fill);
  return st;
}

/* Fix the constants of this rank's parts over the ranks (see above).
 * Collective: every rank reaches every exchange, `local` carrying its status. */
static ins_status sf_join(ins_context ctx, ins_status local, double *psi, const int32_t *part,
                          int64_t np, const int64_t *ref) {
  const ins_seva *s = &ctx->seva;
  const int P = ctx->size;
  const int64_t ns = s->n_shared;
  double *send = NULL, *recv = NULL, *mine = NULL, *all = NULL, *c = NULL;
  int *cnt = NULL;
  sf_edge *ed = NULL;
  int64_t ned = 0, edcap = 0;
  if (local == INS_OK) {
    send = ins_malloc((size_t)(2 * ns + 1) * sizeof *send);
    recv = ins_malloc((size_t)(2 * s->n_shent + 1) * sizeof *recv);
    if (!send || !recv) local = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the stream function");
  }
  if (local == INS_OK)
    for (int64_t i = 0; i < ns; i++) {
      const int64_t n = s->shared_node[i];
      send[2 * i] = psi[n];
      send[2 * i + 1] = part[n] >= 0 && isfinite(psi[n]) ? (double)part[n] : -1.0;
    }
  ins_status st = ins_shared_exchange(INS_PART(ctx), local, send, 2, NULL, recv);
  /* the differences to the parts of higher ranks, in the shared nodes' order */
  for (int i = 0; st == INS_OK && i < s->n_shpeers; i++) {
    const int peer = s->shpeer_rank[i];
    if (peer < ctx->rank) continue;
    for (int e = s->shpeer_first[i]; e < s->shpeer_first[i] + s->shpeer_count[i]; e++) {
      const int64_t idx = s->shent_idx[e], n = s->shared_node[idx];
      const double b = recv[2 * (int64_t)e + 1];
      if (send[2 * idx + 1] < 0 || b < 0) continue;
      const double d = psi[n] - recv[2 * (int64_t)e];
      if (!isfinite(d)) continue;
      int64_t k = ned - 1;
      while (k >= 0 && !(ed[k].a == part[n] && ed[k].peer == peer && ed[k].b == (int64_t)b)) k--;
      if (k < 0) {
        st = ins_reserve(&ctx->err, (void **)&ed, &edcap, ned + 1, sizeof *ed);
        if (st != INS_OK) break;
        k = ned++;
        ed[k] = (sf_edge){part[n], peer, (int64_t)b, 0.0, 0};
      }
      ed[k].sum += d;
      ed[k].n++;
    }
  }
  int64_t len = 2 + np + 4 * ned;
  if (st == INS_OK && len > INT_MAX / 4)
    st = INS_CTX_ERR(ctx, INS_ERR_UNSUPPORTED, "stream function: too many parts on one rank");
  if (st == INS_OK) {
    mine = ins_malloc((size_t)len * sizeof *mine);
    cnt = ins_malloc((size_t)2 * P * sizeof *cnt);
    c = ins_malloc((size_t)(np + 1) * sizeof *c);
    if (!mine || !cnt || !c) st = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the stream function");
  }
  bool ok = false;
  ins_status ast = ins_comm_all(ctx->comm, &ctx->err, st == INS_OK, &ok, "the stream function");
  if (st == INS_OK && ast != INS_OK) st = ast;
  if (st == INS_OK && !ok) st = INS_CTX_ERR(ctx, INS_ERR_REMOTE, "another rank could not compute the stream function");
  if (ok) {
    mine[0] = (double)np, mine[1] = (double)ned;
    for (int64_t k = 0; k < np; k++) mine[2 + k] = (double)ins_node_gid(&ctx->mesh, ref[k]);
    for (int64_t k = 0; k < ned; k++) {
      double *q = mine + 2 + np + 4 * k;
      q[0] = (double)ed[k].a, q[1] = (double)ed[k].peer, q[2] = (double)ed[k].b;
      q[3] = ed[k].sum / (double)ed[k].n;
    }
    int n1 = (int)len, *rc = cnt, *rd = cnt + P;
    if (ins_mpi_allgather(&n1, 1, MPI_INT, rc, 1, MPI_INT, ctx->comm) != MPI_SUCCESS) {
      st = INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allgather failed for the stream function");
    } else {
      int64_t tot = 0;
      for (int r = 0; r < P; r++) rd[r] = (int)tot, tot += rc[r];
      int bad = tot > INT_MAX / 2;
      if (!bad) {
        all = ins_malloc((size_t)(tot + 1) * sizeof *all);
        bad = !all;
      }
      bool all_ok = false;
      ast = ins_comm_all(ctx->comm, &ctx->err, !bad, &all_ok, "the stream function");
      if (ast != INS_OK || !all_ok)
        st = ast != INS_OK ? ast
             : bad ? INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the stream function")
                   : INS_CTX_ERR(ctx, INS_ERR_REMOTE, "another rank could not compute the stream function");
      else if (ins_mpi_allgatherv(mine, n1, MPI_DOUBLE, all, rc, rd, MPI_DOUBLE, ctx->comm) != MPI_SUCCESS)
        st = INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allgatherv failed for the stream function");
      else
        st = sf_tree(ctx, all, rd, np, c);
    }
  }
  if (st == INS_OK)
    for (int64_t i = 0; i < ctx->mesh.n_nodes; i++)
      if (part[i] >= 0) psi[i] += c[part[i]];
  ins_free(send), ins_free(recv), ins_free(mine), ins_free(all), ins_free(c), ins_free(cnt), ins_free(ed);
  return st;
}

/* The stream function of the nodal vector src into f's cache for this step.
 * collective (under MPI, from ins_derive_prepare): one continuous field over
 * the ranks; otherwise each rank's parts keep their own constants.  A rank
 * that fails still takes part in the exchanges. */
static ins_status stream_into(ins_context ctx, const ins_field *src, ins_field *f, bool collective) {
  const ins_mesh *m = &ctx->mesh;
  const bool join = collective && ctx->size > 1;
  int32_t *part = NULL;
  int64_t np = 0, *ref = NULL;
  ins_status st = ins_reserve(&ctx->err, (void **)&f->cache, &f->cache_cap,
                              m->n_nodes > 0 ? m->n_nodes : 1, sizeof(double));
  if (st == INS_OK && join) {
    part = ins_malloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1) * sizeof *part);
    if (!part) st = INS_CTX_ERR(ctx, INS_ERR_NOMEM, "out of memory for the stream function");
  }
  if (st == INS_OK)
    st = ins_planar_stream_function(&ctx->err, m, ctx->seva_built ? ctx->st.shell_act : NULL, src,
                                    f->cache, part, join ? &np : NULL, join ? &ref : NULL);
  if (join) st = sf_join(ctx, st, f->cache, part, np, ref);
  ins_free(part);
  ins_free(ref);
  INS_TRY(st);
  f->comp[0] = (ins_view){f->cache, INS_FLOAT64, (int64_t)sizeof(double)};
  f->cache_step = ctx->stats.steps;
  return INS_OK;
}

ins_status ins_derive(ins_context ctx, const char *name, ins_field **out) {
  char base[INS_NAME_MAX];
  int si = split(name, base, sizeof base);
  if (si < 0) return INS_CTX_ERR(ctx, INS_ERR_FIELD, "unknown field '%s'", name);
  ins_field *src;
  INS_TRY(ins_field_resolve(ctx, base, &src));
  dkind k = suffixes[si].k;
  switch (suffixes[si].needs) {
  case NEEDS_ANY: break;
  case NEEDS_VECTOR:
    INS_CHECK(&ctx->err, src->ncomp == 3, INS_ERR_FIELD,
              "field '%s': '%s' has %d components, components _x/_y/_z need a vector", name, base,
              src->ncomp);
    break;
  case NEEDS_TENSOR:
    INS_CHECK(&ctx->err, src->ncomp == 6, INS_ERR_FIELD,
              "field '%s': '%s' has %d components; %s needs a symmetric tensor (6)", name, base,
              src->ncomp, suffixes[si].suffix);
    break;
  case NEEDS_PLANAR:
    INS_CHECK(&ctx->err, ctx->mesh.planar, INS_ERR_FIELD,
              "field '%s': a stream function needs a planar mesh (quad4 elements only, all in "
              "one plane z = const)",
              name);
    __attribute__((fallthrough)); /* and a nodal vector */
  case NEEDS_NODAL_VECTOR:
    INS_CHECK(&ctx->err, src->ncomp == 3 && src->assoc == INS_NODAL, INS_ERR_FIELD,
              "field '%s': %s needs a nodal vector field; '%s' is %s with %d components", name,
              suffixes[si].suffix, base, src->assoc == INS_NODAL ? "nodal" : "an element field",
              src->ncomp);
    break;
  }
  int nc = suffixes[si].ncomp;
  ins_field *f;
  INS_TRY(ins__field_get_or_add(ctx, "derive", name, src->assoc, nc, true, &f));
  if (f->cache_step == ctx->stats.steps) {
    *out = f;
    return INS_OK;
  }
  if (suffixes[si].needs == NEEDS_PLANAR) {
    INS_TRY(stream_into(ctx, src, f, false));
    *out = f;
    return INS_OK;
  }
  if (suffixes[si].needs == NEEDS_NODAL_VECTOR) { /* nodal, checked above */
    INS_TRY(gradient_into(ctx, name, si, src, f, false));
    *out = f;
    return INS_OK;
  }
  const ins_mesh *m = &ctx->mesh;
  if (src->assoc == INS_NODAL) { /* pointwise: one component */
    INS_TRY(ins_reserve(&ctx->err, (void **)&f->cache, &f->cache_cap,
                        m->n_nodes > 0 ? m->n_nodes : 1, sizeof(double)));
    for (int64_t i = 0; i < m->n_nodes; i++) {
      double v[6];
      for (int c = 0; c < src->ncomp; c++) v[c] = ins_field_nodal_get(src, i, c);
      f->cache[i] = pointwise(k, src->ncomp, v);
    }
    f->comp[0] = (ins_view){f->cache, INS_FLOAT64, (int64_t)sizeof(double)};
  } else {
    int64_t total = 0;
    for (int b = 0; b < m->n_blocks; b++) total += m->blocks[b].n;
    INS_TRY(ins_reserve(&ctx->err, (void **)&f->cache, &f->cache_cap, total > 0 ? total : 1,
                        sizeof(double)));
    if (!f->blk) {
      f->blk = ins_calloc((size_t)(m->n_blocks > 0 ? m->n_blocks : 1) * 6, sizeof *f->blk);
      INS_CHECK(&ctx->err, f->blk, INS_ERR_NOMEM, "out of memory deriving '%s'", name);
    }
    int64_t off = 0;
    for (int b = 0; b < m->n_blocks; b++) {
      const ins_block *bk = &m->blocks[b];
      if (!src->blk[b * 6].data) { /* the base is absent on this block: so is the result */
        f->blk[b * 6] = (ins_view){NULL, INS_FLOAT64, sizeof(double)};
        continue;
      }
      for (int64_t e = 0; e < bk->n; e++) {
        double v[6];
        for (int c = 0; c < src->ncomp; c++) v[c] = ins_field_elem_get(src, b, e, c);
        f->cache[off + e] = pointwise(k, src->ncomp, v);
      }
      f->blk[b * 6] = (ins_view){f->cache + off, INS_FLOAT64, sizeof(double)};
      off += bk->n;
    }
  }
  f->cache_step = ctx->stats.steps;
  *out = f;
  return INS_OK;
}

/* Gradient quantities named anywhere in the config (any scalar that parses as
 * one), in the order of the file: the same on every rank. */
static void gradient_names(ins_context ctx, const ins_cfg_node *n, bool grads, bool streams,
                           const char **names, int *nn, int max) {
  if (!n) return;
  if (n->kind == INS_CFG_SCALAR) {
    char base[INS_NAME_MAX];
    const int si = n->value ? split(n->value, base, sizeof base) : -1;
    if (si < 0 || !((grads && suffixes[si].needs == NEEDS_NODAL_VECTOR) ||
                    (streams && suffixes[si].needs == NEEDS_PLANAR && ctx->mesh.planar)))
      return;
    for (int i = 0; i < *nn; i++)
      if (strcmp(names[i], n->value) == 0) return;
    if (*nn < max) names[(*nn)++] = n->value;
    return;
  }
  for (int i = 0; i < n->n; i++) gradient_names(ctx, n->child[i], grads, streams, names, nn, max);
}

/* Collective.  Every rank walks the same names and reaches the exchange in
 * nodal_gradient() or sf_join() for each, or an agreed failure; a failure
 * here is not the step's: the extracts ask again and report their own
 * errors. */
static void prepare_names(ins_context ctx, bool grads, bool streams) {
  const char *names[32];
  int nn = 0;
  gradient_names(ctx, ctx->cfg.root, grads, streams, names, &nn, 32);
  ins_err saved = ctx->err;
  for (int i = 0; i < nn; i++) {
    char base[INS_NAME_MAX];
    const int si = split(names[i], base, sizeof base);
    ins_field *src = NULL, *f = NULL;
    ins_status st = ins_field_resolve(ctx, base, &src);
    if (st == INS_OK && !(src->ncomp == 3 && src->assoc == INS_NODAL))
      st = INS_CTX_ERR(ctx, INS_ERR_FIELD, "'%s' is not a nodal vector", base);
    if (st == INS_OK)
      st = ins__field_get_or_add(ctx, "derive", names[i], INS_NODAL, suffixes[si].ncomp, true, &f);
    const bool stream = suffixes[si].needs == NEEDS_PLANAR;
    if (st != INS_OK) { /* take part in the exchange all the same */
      if (stream)
        (void)sf_join(ctx, st, NULL, NULL, 0, NULL);
      else
        (void)ins_shared_node_gradient_sum(ctx, st, NULL, NULL);
      continue;
    }
    if (f->cache_step == ctx->stats.steps) continue; /* same on every rank */
    if (stream)
      (void)stream_into(ctx, src, f, true);
    else
      (void)gradient_into(ctx, names[i], si, src, f, true);
  }
  ctx->err = saved;
}

void ins_derive_prepare(ins_context ctx, bool scenes_due) {
  if (ctx->size == 1 || !ctx->have_cfg || !ctx->seva_built) return;
  bool due = false;
  for (int i = 0; i < ctx->n_extracts; i++) {
    const ins_extract *ex = &ctx->extracts[i];
    due |= ins_extract_runs(ctx, ex) && ex->every > 0 && ctx->step % ex->every == 0;
  }
  if (due || (scenes_due && ctx->mesh.planar)) prepare_names(ctx, due, true);
}

void ins_derive_prepare_stream(ins_context ctx) {
  if (ctx->size == 1 || !ctx->have_cfg || !ctx->seva_built || !ctx->mesh.planar) return;
  prepare_names(ctx, false, true);
}
