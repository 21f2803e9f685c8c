/*
 * surface.c -- the external surface extract (paper section 2, second pass of
 * SEVA, and "Vertex Normals for Rendering").
 *
 * The polygon list is the visible hex faces of a SEVA state plus the active
 * shells; active beams become lines.  Only the nodes the cells use become
 * points.  Vertex normals are the average of the unit normals of the
 * polygons around a node; where a polygon's normal is further than the
 * feature angle from that average (a sharp corner or edge), the node is split:
 * its polygons are grouped by angle and every group gets its own point with
 * the group's averaged normal, so each smooth side of an edge shades smoothly
 * and the edge stays crisp.
 */
#include "alloc.h"
#include "plane_clip.h"
#include "context.h"
#include "fields.h"
#include "comm.h"

#include <math.h>
#include <stdlib.h>

/* Scratch kept across steps (memory stays flat, and scales with the surface,
 * not the mesh).  Used nodes are numbered u in order of first use, found
 * through an open-addressing hash table of u (-1: empty) keyed by node. */
typedef struct surf_scratch {
  int64_t *htab; /* power of two, at least twice nu */
  int64_t htab_cap;
  int64_t nu;
  int64_t *unode; /* u -> node */
  int64_t unode_cap;
  double *uxyz; /* 3 per u */
  int64_t uxyz_cap;
  double *unrm; /* 3 per u: summed unit face normals */
  int64_t unrm_cap;
  int64_t *upt; /* u -> point (first point of a split node) */
  int64_t upt_cap;
  int64_t *ucnt; /* u -> end of its group in corner[] (split nodes) */
  int64_t ucnt_cap;
  int64_t npoly, nline;
  int64_t *poff; /* npoly+1 */
  int64_t poff_cap;
  int64_t *pvu; /* polygon corners as u */
  int64_t pvu_cap;
  int64_t *cpt; /* polygon corners as points */
  int64_t cpt_cap;
  int64_t *cpoly; /* polygon of each corner */
  int64_t cpoly_cap;
  double *fnrm; /* 3 per polygon: unit normal */
  int64_t fnrm_cap;
  int64_t *lvu; /* 2 per line, as u */
  int64_t lvu_cap;
  int32_t *cblk; /* per cell (lines, then polygons): block */
  int64_t cblk_cap;
  int64_t *celm; /* per cell: element within the block */
  int64_t celm_cap;
  int64_t *corner; /* corners of split nodes, grouped by node */
  int64_t corner_cap;
  double *clus; /* 3 per cluster of one split node */
  int64_t clus_cap;
  int64_t *pu; /* point -> u */
  int64_t pu_cap;
  double *pnrm; /* 3 per point */
  int64_t pnrm_cap;
  uint8_t *vis; /* face visibility under other shell activity */
  int64_t vis_cap;
  /* partition seams (surface extract under MPI) */
  int64_t *sidx; /* u -> shared node index or -1 */
  int64_t sidx_cap;
  double *shv; /* n_shared * SEAM_K values sent */
  int64_t shv_cap;
  double *shr; /* n_shent * SEAM_K values received */
  int64_t shr_cap;
  uint8_t *shsel; /* n_shared: split somewhere */
  int64_t shsel_cap;
  int64_t *est; /* n_shared+1: entries of each shared node (CSR) */
  int64_t est_cap;
  int64_t *ent; /* entries grouped by shared node */
  int64_t ent_cap;
  double *lst; /* 4 per normal of one split node: x y z corner (-1: another rank's) */
  int64_t lst_cap;
  int64_t *cl_of; /* cluster of each list item */
  int64_t cl_of_cap;
  int64_t *cl_pt; /* point of each cluster (-1: no corner here) */
  int64_t cl_pt_cap;
  uint8_t *uline; /* u -> used by a line */
  int64_t uline_cap;
  int seam_on; /* shr holds the other ranks' normals at split shared nodes */
  /* The surface extract's own scratch: the arrays that scale with the surface
   * are carved at the start of every build from one buffer (huge pages where
   * the kernel offers them), sized from the visible faces, so that a first
   * build takes a few large page faults instead of thousands of small ones
   * and no array is copied while it grows.  An array that outgrows its part
   * moves to a block of its own (sres); the next build's carve sizes the
   * buffer for what was used.  Other callers' temporary scratch has no arena. */
  bool use_arena;
  char *arena;
  size_t arena_cap;
  int64_t used_nu, used_np; /* the last build's counts (the next carve's floor) */
} surf_scratch;

/* Polygon normals at one split node sent to the other ranks holding it: at
 * most SEAM_M (a node with more polygons on one rank sends its first SEAM_M). */
enum { SEAM_M = 12, SEAM_K = 1 + 3 * SEAM_M };

typedef struct surf_priv {
  double feature_angle;
  surf_scratch sc;
  bool clip;                     /* `clip: {point, normal}`: keep (x - point).normal >= 0 */
  bool clip_cap;                 /* `clip: {cap: true}`: close the cut */
  double clip_pt[3], clip_n[3];
  ins_polydata unclipped;
  /* ex->pd and sc hold the surface of the last run, built from the activity
   * of act_gversion, the SEVA build seva_gen and the (static) coordinates:
   * while all three hold on every rank, a run only reads the fields again. */
  bool kept;
  uint64_t kept_gversion, kept_seva_gen;
} surf_priv;

static inline bool in_arena(const surf_scratch *s, const void *p) {
  return p && s->arena && (const char *)p >= s->arena && (const char *)p < s->arena + s->arena_cap;
}

/* Free an array unless it lies in the arena. */
static void sfree(surf_scratch *s, void *p) {
  if (!in_arena(s, p)) ins_free(p);
}

/* ins_reserve() for the scratch arrays: an array carved from the arena that
 * must grow moves to a block of its own (its contents copied). */
static ins_status sres(ins_err *e, surf_scratch *s, void **p, int64_t *cap, int64_t need,
                       size_t sz) {
  if (need <= *cap) return INS_OK;
  if (!in_arena(s, *p)) return ins_reserve(e, p, cap, need, sz);
  int64_t nc = *cap > 0 ? *cap : 16;
  while (nc < need)
    nc = nc < (INT64_MAX / 2) ? nc * 2 : need;
  if ((uint64_t)nc > SIZE_MAX / sz)
    return INS_ERR(e, INS_ERR_NOMEM, "allocation of %lld items of %zu bytes is too large",
                   (long long)nc, sz);
  void *q = ins_malloc((size_t)nc * sz);
  if (!q)
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory growing a buffer to %lld bytes",
                   (long long)nc * (long long)sz);
  if (*cap > 0) memcpy(q, *p, (size_t)*cap * sz);
  *p = q;
  *cap = nc;
  return INS_OK;
}

static void scratch_free(surf_scratch *s) {
  const bool use_arena = s->use_arena;
  sfree(s, s->htab);
  sfree(s, s->unode);
  sfree(s, s->uxyz);
  sfree(s, s->unrm);
  sfree(s, s->upt);
  sfree(s, s->ucnt);
  sfree(s, s->poff);
  sfree(s, s->pvu);
  sfree(s, s->cpt);
  sfree(s, s->cpoly);
  sfree(s, s->fnrm);
  sfree(s, s->lvu);
  sfree(s, s->cblk);
  sfree(s, s->celm);
  sfree(s, s->corner);
  sfree(s, s->clus);
  sfree(s, s->pu);
  sfree(s, s->pnrm);
  sfree(s, s->vis);
  sfree(s, s->sidx);
  sfree(s, s->shv);
  sfree(s, s->shr);
  sfree(s, s->shsel);
  sfree(s, s->est);
  sfree(s, s->ent);
  sfree(s, s->lst);
  sfree(s, s->cl_of);
  sfree(s, s->cl_pt);
  sfree(s, s->uline);
  ins_free(s->arena);
  memset(s, 0, sizeof *s);
  s->use_arena = use_arena;
}

#define RESERVE(e, s, arr, need)                                                                   \
  sres((e), (s), (void **)&(s)->arr, &(s)->arr##_cap, (need), sizeof *(s)->arr)

static inline int64_t hash_slot(int64_t node, int64_t cap) {
  return (int64_t)(((uint64_t)node * 0x9E3779B97F4A7C15ull) >> 32) & (cap - 1);
}

/* Empty the table, sized for n used nodes. */
static ins_status hash_reset(ins_err *e, surf_scratch *s, int64_t n) {
  int64_t cap = s->htab_cap > 0 ? s->htab_cap : 1024;
  while (cap < 2 * n)
    cap *= 2;
  if (cap > s->htab_cap) {
    int64_t *t = in_arena(s, s->htab) ? ins_malloc((size_t)cap * sizeof *t)
                                      : ins_realloc(s->htab, (size_t)cap * sizeof *t);
    INS_CHECK(e, t, INS_ERR_NOMEM, "surface: no memory for a node table of %lld entries",
              (long long)cap);
    s->htab = t;
    s->htab_cap = cap;
  }
  memset(s->htab, 0xff, (size_t)s->htab_cap * sizeof *s->htab);
  return INS_OK;
}

/* Used-node index of a node, registering it on first use. */
static ins_status use_node(ins_err *e, surf_scratch *s, int64_t node, int64_t *u) {
  const int64_t mask = s->htab_cap - 1;
  int64_t i = hash_slot(node, s->htab_cap);
  for (; s->htab[i] >= 0; i = (i + 1) & mask)
    if (s->unode[s->htab[i]] == node) {
      *u = s->htab[i];
      return INS_OK;
    }
  INS_TRY(RESERVE(e, s, unode, s->nu + 1));
  s->unode[s->nu] = node;
  s->htab[i] = *u = s->nu++;
  if (2 * s->nu > s->htab_cap) { /* grow: reinsert everything */
    INS_TRY(hash_reset(e, s, s->nu));
    for (int64_t v = 0; v < s->nu; v++) {
      int64_t j = hash_slot(s->unode[v], s->htab_cap);
      while (s->htab[j] >= 0)
        j = (j + 1) & (s->htab_cap - 1);
      s->htab[j] = v;
    }
  }
  return INS_OK;
}

static ins_status add_cell_src(ins_err *e, surf_scratch *s, int b, int64_t el) {
  const int64_t c = s->nline + s->npoly;
  INS_TRY(RESERVE(e, s, cblk, c + 1));
  INS_TRY(RESERVE(e, s, celm, c + 1));
  s->cblk[c] = b;
  s->celm[c] = el;
  return INS_OK;
}

/* A polygon from n nodes, repeated nodes dropped (first occurrence kept);
 * fewer than 3 distinct nodes make no polygon. */
static ins_status add_poly(ins_err *e, surf_scratch *s, const int64_t *node, int n, int b,
                           int64_t el) {
  int64_t d[4];
  int nd = 0;
  for (int j = 0; j < n; j++) {
    int seen = 0;
    for (int k = 0; k < nd; k++)
      seen |= d[k] == node[j];
    if (!seen)
      d[nd++] = node[j];
  }
  if (nd < 3)
    return INS_OK;
  INS_TRY(RESERVE(e, s, poff, s->npoly + 2));
  const int64_t at = s->poff[s->npoly];
  INS_TRY(RESERVE(e, s, pvu, at + nd));
  for (int j = 0; j < nd; j++)
    INS_TRY(use_node(e, s, d[j], &s->pvu[at + j]));
  INS_TRY(add_cell_src(e, s, b, el));
  s->poff[++s->npoly] = at + nd;
  return INS_OK;
}

/* Visibility of the hex faces when other shells are active than those the
 * state was computed with: a copy of st->vis with the faces that shells lie
 * on decided again (drawn when the hex is active, nothing is on the other
 * side, and no shell that is active now covers it).  Shells on other ranks
 * (cover_shell < 0) count as inactive: the one user, a side set, draws no
 * shells. */
static ins_status override_vis(ins_err *e, const ins_seva *sv, const ins_seva_state *st,
                               const uint8_t *shell_act, surf_scratch *s) {
  INS_TRY(RESERVE(e, s, vis, sv->n_hex));
  memcpy(s->vis, st->vis, (size_t)sv->n_hex);
  for (int64_t i = 0; i < sv->n_cover;) {
    const int32_t slot = sv->cover_slot[i];
    int covered = 0;
    for (; i < sv->n_cover && sv->cover_slot[i] == slot; i++)
      covered |= sv->cover_shell[i] >= 0 && shell_act[sv->cover_shell[i]];
    const int64_t h = slot / 6;
    const uint8_t bit = (uint8_t)(1u << (slot % 6));
    if (st->act[h] && ins_seva_face_count(sv, st, slot) == 1 && !covered)
      s->vis[h] |= bit;
    else
      s->vis[h] &= (uint8_t)~bit;
  }
  return INS_OK;
}

/* Collect the cells: beams first (VTK orders lines before polygons), then
 * visible hex faces and active shells. */
static ins_status collect(ins_err *e, const ins_mesh *m, const uint8_t *vis,
                          const uint8_t *shell_act, surf_scratch *s) {
  s->nu = s->npoly = s->nline = 0;
  INS_TRY(RESERVE(e, s, poff, 1));
  s->poff[0] = 0;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_BEAM2)
      continue;
    for (int64_t el = 0; el < bk->n; el++) {
      if (!ins_block_active(bk, el))
        continue;
      INS_TRY(RESERVE(e, s, lvu, 2 * s->nline + 2));
      for (int j = 0; j < 2; j++)
        INS_TRY(use_node(e, s, ins_block_node(bk, el, j), &s->lvu[2 * s->nline + j]));
      INS_TRY(add_cell_src(e, s, b, el));
      s->nline++;
    }
  }
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type == INS_HEX8) {
      for (int64_t el = 0; el < bk->n; el++) {
        uint64_t word; /* skip runs of hidden hexes 8 at a time */
        if (el + 8 <= bk->n && (memcpy(&word, vis + bk->first + el, 8), word == 0)) {
          el += 7;
          continue;
        }
        const uint8_t v = vis[bk->first + el];
        if (!v)
          continue;
        for (int f = 0; f < 6; f++) {
          if (!(v >> f & 1))
            continue;
          int64_t nd[4];
          for (int j = 0; j < 4; j++)
            nd[j] = ins_block_node(bk, el, ins_hex_face[f][j]);
          INS_TRY(add_poly(e, s, nd, 4, b, el));
        }
      }
    } else if (bk->type == INS_QUAD4) {
      for (int64_t el = 0; el < bk->n; el++) {
        if (!shell_act[bk->first + el])
          continue;
        int64_t nd[4];
        for (int j = 0; j < 4; j++)
          nd[j] = ins_block_node(bk, el, j);
        INS_TRY(add_poly(e, s, nd, 4, b, el));
      }
    }
  }
  return INS_OK;
}

static double unit(double v[3]) {
  const double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (l > 0) {
    v[0] /= l;
    v[1] /= l;
    v[2] /= l;
  }
  return l;
}

static inline double dot3(const double *a, const double *b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* Coordinates of the used nodes, unit polygon normals (Newell's method, exact
 * for planar polygons and a good average for warped quads) and their sums at
 * the nodes. */
static ins_status normals(ins_err *e, ins_context ctx, const ins_extract *ex, const ins_field *disp,
                          surf_scratch *s) {
  INS_TRY(RESERVE(e, s, uxyz, 3 * s->nu));
  INS_TRY(RESERVE(e, s, unrm, 3 * s->nu));
  INS_TRY(RESERVE(e, s, fnrm, 3 * s->npoly));
  for (int64_t u = 0; u < s->nu; u++)
    ins_extract_node_xyz(ctx, ex, disp, s->unode[u], s->uxyz + 3 * u);
  if (s->nu > 0) memset(s->unrm, 0, (size_t)(3 * s->nu) * sizeof *s->unrm);
  for (int64_t p = 0; p < s->npoly; p++) {
    const int64_t a = s->poff[p], n = s->poff[p + 1] - a;
    double nr[3] = {0, 0, 0};
    for (int64_t j = 0; j < n; j++) {
      const double *c = s->uxyz + 3 * s->pvu[a + j], *d = s->uxyz + 3 * s->pvu[a + (j + 1) % n];
      nr[0] += (c[1] - d[1]) * (c[2] + d[2]);
      nr[1] += (c[2] - d[2]) * (c[0] + d[0]);
      nr[2] += (c[0] - d[0]) * (c[1] + d[1]);
    }
    unit(nr);
    memcpy(s->fnrm + 3 * p, nr, sizeof nr);
    for (int64_t j = 0; j < n; j++) {
      double *q = s->unrm + 3 * s->pvu[a + j];
      q[0] += nr[0];
      q[1] += nr[1];
      q[2] += nr[2];
    }
  }
  return INS_OK; /* unrm holds sums: made unit after the seam sums */
}

static ins_status new_point(ins_err *e, surf_scratch *s, int64_t *np, int64_t u,
                            const double nrm[3]) {
  INS_TRY(RESERVE(e, s, pu, *np + 1));
  INS_TRY(RESERVE(e, s, pnrm, 3 * (*np + 1)));
  s->pu[*np] = u;
  memcpy(s->pnrm + 3 * *np, nrm, 3 * sizeof *nrm);
  (*np)++;
  return INS_OK;
}

/* Nodes to split: some polygon's normal is further than the feature angle
 * from the node's average (upt[u] = -2; others -1). */
static ins_status mark_split(ins_err *e, surf_scratch *s, double cmin) {
  const int64_t ncorner = s->poff[s->npoly];
  INS_TRY(RESERVE(e, s, upt, s->nu));
  INS_TRY(RESERVE(e, s, ucnt, s->nu));
  INS_TRY(RESERVE(e, s, cpt, ncorner));
  INS_TRY(RESERVE(e, s, cpoly, ncorner));
  for (int64_t u = 0; u < s->nu; u++)
    s->upt[u] = -1;
  for (int64_t p = 0; p < s->npoly; p++)
    for (int64_t c = s->poff[p]; c < s->poff[p + 1]; c++) {
      s->cpoly[c] = p;
      s->cpt[c] = -1;
      if (dot3(s->fnrm + 3 * p, s->unrm + 3 * s->pvu[c]) < cmin)
        s->upt[s->pvu[c]] = -2;
    }
  return INS_OK;
}

static int cmp_nrm4(const void *a, const void *b) {
  const double *x = a, *y = b;
  for (int d = 0; d < 3; d++)
    if (x[d] != y[d])
      return x[d] < y[d] ? -1 : 1;
  return (x[3] > y[3]) - (x[3] < y[3]);
}

/* Points: one per smooth node; a split node gets one per group of polygons
 * with close normals.  The groups are made from all the polygons at the node
 * (on every rank holding it, see seams()), taken in the order of their
 * normals, so that the result depends neither on the element numbering nor
 * on the partition: a polygon joins the first group whose running average is
 * within the angle.  A group with no polygon on this rank makes no point. */
static ins_status make_points(ins_err *e, const ins_seva *sv, surf_scratch *s, double cmin,
                              int64_t *np) {
  const int64_t ncorner = s->poff[s->npoly];
  /* the corners of the split nodes, grouped by node: ucnt[u] counts, becomes
   * the start of u's group, and after the fill the end of it */
  if (s->nu > 0) memset(s->ucnt, 0, (size_t)s->nu * sizeof *s->ucnt);
  for (int64_t c = 0; c < ncorner; c++)
    if (s->upt[s->pvu[c]] == -2)
      s->ucnt[s->pvu[c]]++;
  int64_t run = 0;
  for (int64_t u = 0; u < s->nu; u++) {
    const int64_t c = s->ucnt[u];
    s->ucnt[u] = run;
    run += c;
  }
  INS_TRY(RESERVE(e, s, corner, run > 0 ? run : 1));
  for (int64_t c = 0; c < ncorner; c++)
    if (s->upt[s->pvu[c]] == -2)
      s->corner[s->ucnt[s->pvu[c]]++] = c;
  INS_TRY(RESERVE(e, s, uline, s->nu > 0 ? s->nu : 1));
  memset(s->uline, 0, (size_t)s->nu);
  for (int64_t l = 0; l < 2 * s->nline; l++)
    s->uline[s->lvu[l]] = 1;
  *np = 0;
  int64_t begin = 0; /* u's group is corner[begin .. ucnt[u]) */
  for (int64_t u = 0; u < s->nu; u++) {
    if (s->upt[u] != -2) {
      s->upt[u] = *np;
      INS_TRY(new_point(e, s, np, u, s->unrm + 3 * u));
      continue;
    }
    const int64_t end = s->ucnt[u], first_pt = *np;
    int64_t line_pt = -1;
    /* the list: this rank's polygons, then the other ranks' */
    int64_t nl = end - begin, ri0 = 0, ri1 = 0;
    const int64_t si = s->seam_on ? s->sidx[u] : -1;
    if (si >= 0) {
      ri0 = s->est[si];
      ri1 = s->est[si + 1];
      for (int64_t q = ri0; q < ri1; q++)
        nl += (int64_t)s->shr[s->ent[q] * SEAM_K];
    }
    INS_TRY(RESERVE(e, s, lst, 4 * nl));
    INS_TRY(RESERVE(e, s, cl_of, nl));
    INS_TRY(RESERVE(e, s, cl_pt, nl));
    INS_TRY(RESERVE(e, s, clus, 3 * nl));
    int64_t k = 0;
    for (int64_t i = begin; i < end; i++, k++) {
      memcpy(s->lst + 4 * k, s->fnrm + 3 * s->cpoly[s->corner[i]], 3 * sizeof(double));
      s->lst[4 * k + 3] = (double)s->corner[i];
    }
    for (int64_t q = ri0; q < ri1; q++) {
      const double *r = s->shr + s->ent[q] * SEAM_K;
      for (int j = 0; j < (int)r[0]; j++, k++) {
        memcpy(s->lst + 4 * k, r + 1 + 3 * j, 3 * sizeof(double));
        s->lst[4 * k + 3] = -1.0;
      }
    }
    qsort(s->lst, (size_t)nl, 4 * sizeof(double), cmp_nrm4);
    int64_t nc = 0;
    for (int64_t i = 0; i < nl; i++) {
      const double *fn = s->lst + 4 * i;
      int64_t c = 0;
      for (; c < nc; c++) {
        double a[3] = {s->clus[3 * c], s->clus[3 * c + 1], s->clus[3 * c + 2]};
        unit(a);
        if (dot3(fn, a) >= cmin)
          break;
      }
      if (c == nc) {
        memset(s->clus + 3 * c, 0, 3 * sizeof *s->clus);
        s->cl_pt[c] = -1;
        nc++;
      }
      for (int d = 0; d < 3; d++)
        s->clus[3 * c + d] += fn[d];
      s->cl_of[i] = c;
      if (fn[3] >= 0)
        s->cl_pt[c] = 0; /* has a corner here */
    }
    if (nc > 0 && s->cl_pt[0] < 0 && s->uline[u])
      s->cl_pt[0] = 0; /* lines take the first group's point, here too */
    for (int64_t c = 0; c < nc; c++) {
      if (s->cl_pt[c] < 0)
        continue;
      double a[3] = {s->clus[3 * c], s->clus[3 * c + 1], s->clus[3 * c + 2]};
      unit(a);
      s->cl_pt[c] = *np;
      INS_TRY(new_point(e, s, np, u, a));
    }
    if (nc > 0 && s->cl_pt[0] >= 0)
      line_pt = s->cl_pt[0];
    if (*np == first_pt) /* split elsewhere, only lines here: one point */
      INS_TRY(new_point(e, s, np, u, s->unrm + 3 * u));
    for (int64_t i = 0; i < nl; i++)
      if (s->lst[4 * i + 3] >= 0)
        s->cpt[(int64_t)s->lst[4 * i + 3]] = s->cl_pt[s->cl_of[i]];
    /* lines through a split node use the point of the first group (in
     * normal order: the same on every rank) */
    s->upt[u] = line_pt >= 0 ? line_pt : first_pt;
    begin = end;
  }
  (void)sv;
  for (int64_t c = 0; c < ncorner; c++)
    if (s->cpt[c] < 0)
      s->cpt[c] = s->upt[s->pvu[c]];
  return INS_OK;
}

/* Partition seams: a node on the boundary between ranks sees only this
 * rank's polygons.  Three exchanges with the ranks holding the same nodes
 * (always all three, whatever happened locally, so nobody waits): the sums
 * of the unit normals (so the average is the 1-rank one), whether any rank
 * splits the node, and at the split nodes the polygon normals themselves (so
 * every rank forms the same groups).  Collective. */
static ins_status seams(ins_context ctx, ins_status rc, surf_scratch *s, double cmin) {
  ins_err *e = &ctx->err;
  const ins_seva *sv = &ctx->seva;
  const int64_t ns = sv->n_shared;
  s->seam_on = 0;
  if (rc == INS_OK)
    rc = RESERVE(e, s, sidx, s->nu > 0 ? s->nu : 1);
  if (rc == INS_OK)
    rc = RESERVE(e, s, shv, (ns > 0 ? ns : 1) * SEAM_K);
  if (rc == INS_OK)
    rc = RESERVE(e, s, shr, (sv->n_shent > 0 ? sv->n_shent : 1) * SEAM_K);
  if (rc == INS_OK)
    rc = RESERVE(e, s, shsel, ns > 0 ? ns : 1);
  if (rc == INS_OK) {
    memset(s->shv, 0, (size_t)(ns * 3) * sizeof *s->shv);
    for (int64_t u = 0; u < s->nu; u++) {
      s->sidx[u] = ins_shared_index(sv, s->unode[u]);
      if (s->sidx[u] >= 0)
        memcpy(s->shv + 3 * s->sidx[u], s->unrm + 3 * u, 3 * sizeof(double));
    }
  }
  rc = ins_shared_sum(INS_PART(ctx), rc, s->shv, 3);
  if (rc == INS_OK) {
    for (int64_t u = 0; u < s->nu; u++) {
      if (s->sidx[u] >= 0)
        memcpy(s->unrm + 3 * u, s->shv + 3 * s->sidx[u], 3 * sizeof(double));
      unit(s->unrm + 3 * u);
    }
    rc = mark_split(e, s, cmin);
  }
  if (rc == INS_OK) {
    memset(s->shv, 0, (size_t)ns * sizeof *s->shv);
    for (int64_t u = 0; u < s->nu; u++)
      if (s->sidx[u] >= 0 && s->upt[u] == -2)
        s->shv[s->sidx[u]] = 1.0;
  }
  rc = ins_shared_sum(INS_PART(ctx), rc, s->shv, 1);
  if (rc == INS_OK) {
    for (int64_t i = 0; i < ns; i++)
      s->shsel[i] = s->shv[i] > 0.5;
    for (int64_t u = 0; u < s->nu; u++)
      if (s->sidx[u] >= 0 && s->shsel[s->sidx[u]])
        s->upt[u] = -2;
    /* this rank's polygon normals at the split shared nodes */
    memset(s->shv, 0, (size_t)(ns * SEAM_K) * sizeof *s->shv);
    for (int64_t p = 0; p < s->npoly; p++)
      for (int64_t c = s->poff[p]; c < s->poff[p + 1]; c++) {
        const int64_t si = s->sidx[s->pvu[c]];
        if (si < 0 || !s->shsel[si])
          continue;
        double *v = s->shv + si * SEAM_K;
        if (v[0] >= SEAM_M)
          continue;
        memcpy(v + 1 + 3 * (int)v[0], s->fnrm + 3 * p, 3 * sizeof(double));
        v[0] += 1;
      }
  }
  rc = ins_shared_exchange(INS_PART(ctx), rc, s->shv, SEAM_K, s->shsel, s->shr);
  /* the entries of every split shared node (CSR) */
  if (rc == INS_OK)
    rc = RESERVE(e, s, est, ns + 1);
  if (rc == INS_OK)
    rc = RESERVE(e, s, ent, sv->n_shent > 0 ? sv->n_shent : 1);
  if (rc == INS_OK) {
    memset(s->est, 0, (size_t)(ns + 1) * sizeof *s->est);
    for (int64_t q = 0; q < sv->n_shent; q++)
      if (s->shsel[sv->shent_idx[q]])
        s->est[sv->shent_idx[q] + 1]++;
    for (int64_t i = 0; i < ns; i++)
      s->est[i + 1] += s->est[i];
    for (int64_t q = 0; q < sv->n_shent; q++)
      if (s->shsel[sv->shent_idx[q]])
        s->ent[s->est[sv->shent_idx[q]]++] = q;
    for (int64_t i = ns; i > 0; i--)
      s->est[i] = s->est[i - 1];
    s->est[0] = 0;
    s->seam_on = 1;
  }
  return rc;
}

/* The extract's fields (element values NaN on blocks without the field),
 * then the material and global element id of every cell. */
static ins_status add_fields(ins_err *e, ins_context ctx, const ins_extract *ex,
                             const surf_scratch *s, ins_polydata *pd, int64_t np) {
  const int64_t nc = s->nline + s->npoly;
  for (int i = 0; i < ex->nfields; i++) {
    ins_field *f;
    INS_TRY(ins_field_resolve(ctx, ex->fields[i], &f));
    float *out;
    if (f->assoc == INS_NODAL) {
      INS_TRY(ins_pd_point_array(e, pd, f->name, f->ncomp, INS_FLOAT32, np, (void **)&out));
      for (int64_t p = 0; p < np; p++)
        for (int c = 0; c < f->ncomp; c++)
          out[p * f->ncomp + c] = (float)ins_field_nodal_get(f, s->unode[s->pu[p]], c);
    } else {
      INS_TRY(ins_pd_cell_array(e, pd, f->name, f->ncomp, INS_FLOAT32, nc, (void **)&out));
      for (int64_t k = 0; k < nc; k++)
        for (int c = 0; c < f->ncomp; c++)
          out[k * f->ncomp + c] =
              f->blk ? (float)ins_field_elem_get(f, s->cblk[k], s->celm[k], c) : NAN;
    }
  }
  int32_t *mat;
  int64_t *gid;
  INS_TRY(ins_pd_cell_array(e, pd, "material", 1, INS_INT32, nc, (void **)&mat));
  INS_TRY(ins_pd_cell_array(e, pd, "element_id", 1, INS_INT64, nc, (void **)&gid));
  for (int64_t k = 0; k < nc; k++) {
    const ins_block *b = &ctx->mesh.blocks[s->cblk[k]];
    mat[k] = ins_block_material(b, s->celm[k]);
    gid[k] = ins_block_gid(b, s->celm[k]);
  }
  return INS_OK;
}

static ins_status fill_pd(ins_err *e, ins_context ctx, const ins_extract *ex, const surf_scratch *s,
                          ins_polydata *pd, int64_t np) {
  INS_TRY(ins_pd_reserve_points(e, pd, np));
  for (int64_t p = 0; p < np; p++) {
    memcpy(pd->pts + 3 * p, s->uxyz + 3 * s->pu[p], 3 * sizeof(double));
  }
  pd->npts = np;
  INS_TRY(ins_reserve(e, (void **)&pd->line_off, &pd->line_off_cap, s->nline + 1,
                      sizeof *pd->line_off));
  INS_TRY(ins_reserve(e, (void **)&pd->line_conn, &pd->line_conn_cap, 2 * s->nline + 1,
                      sizeof *pd->line_conn));
  pd->line_off[0] = 0;
  for (int64_t l = 0; l < s->nline; l++) {
    pd->line_conn[2 * l] = s->upt[s->lvu[2 * l]];
    pd->line_conn[2 * l + 1] = s->upt[s->lvu[2 * l + 1]];
    pd->line_off[l + 1] = 2 * l + 2;
  }
  pd->nlines = s->nline;
  const int64_t ncorner = s->poff[s->npoly];
  INS_TRY(ins_reserve(e, (void **)&pd->poly_off, &pd->poly_off_cap, s->npoly + 1,
                      sizeof *pd->poly_off));
  INS_TRY(ins_reserve(e, (void **)&pd->poly_conn, &pd->poly_conn_cap, ncorner + 1,
                      sizeof *pd->poly_conn));
  memcpy(pd->poly_off, s->poff, (size_t)(s->npoly + 1) * sizeof *pd->poly_off);
  if (ncorner > 0) memcpy(pd->poly_conn, s->cpt, (size_t)ncorner * sizeof *pd->poly_conn);
  pd->npolys = s->npoly;
  float *nrm;
  INS_TRY(ins_pd_point_array(e, pd, "Normals", 3, INS_FLOAT32, np, (void **)&nrm));
  for (int64_t i = 0; i < 3 * np; i++)
    nrm[i] = (float)s->pnrm[i];
  return add_fields(e, ctx, ex, s, pd, np);
}

/* One array of the carve: its pointer, capacity and element size. */
typedef struct carve_item {
  void **p;
  int64_t *cap;
  size_t sz;
  int64_t n;
} carve_item;

#define CARVE(arr, count) {(void **)&s->arr, &s->arr##_cap, sizeof *s->arr, (count)}

/* Carve the arrays of a build with npoly polygons (at most), nline lines, from
 * the arena (grown when too small).  Their contents are not kept: a build
 * fills them all again.  Failing to get a larger arena is not an error: the
 * arrays then grow one by one as before. */
static void arena_carve(surf_scratch *s, int64_t npoly, int64_t nline) {
  int64_t nu = npoly + npoly / 4 + 2 * nline + 1024;
  if (nu < s->used_nu) nu = s->used_nu;
  int64_t np = nu + npoly / 4;
  if (np < s->used_np) np = s->used_np;
  const int64_t nc = 4 * npoly, ncell = npoly + nline + 1;
  int64_t hcap = 1024;
  while (hcap < 2 * nu)
    hcap *= 2;
  carve_item it[] = {
      CARVE(htab, hcap), CARVE(unode, nu),   CARVE(uxyz, 3 * nu),  CARVE(unrm, 3 * nu),
      CARVE(upt, nu),    CARVE(ucnt, nu),    CARVE(sidx, nu),      CARVE(uline, nu),
      CARVE(poff, npoly + 2), CARVE(pvu, nc), CARVE(cpt, nc),      CARVE(cpoly, nc),
      CARVE(fnrm, 3 * npoly), CARVE(cblk, ncell), CARVE(celm, ncell), CARVE(pu, np),
      CARVE(pnrm, 3 * np),
  };
  const int ni = (int)(sizeof it / sizeof it[0]);
  size_t total = 0;
  for (int i = 0; i < ni; i++)
    total += ((size_t)it[i].n * it[i].sz + 63) & ~(size_t)63;
  for (int i = 0; i < ni; i++) { /* contents dropped: every array is refilled */
    sfree(s, *it[i].p);
    *it[i].p = NULL;
    *it[i].cap = 0;
  }
  if (total > s->arena_cap) {
    ins_free(s->arena);
    s->arena_cap = 0;
    const size_t want = total + total / 8;
    s->arena = ins_malloc(want + 64);
    if (!s->arena) return;
    ins_advise_huge(s->arena, want + 64);
    s->arena_cap = want + 64;
  }
  char *at = (char *)(((uintptr_t)s->arena + 63) & ~(uintptr_t)63);
  for (int i = 0; i < ni; i++) {
    *it[i].p = at;
    *it[i].cap = it[i].n;
    at += ((size_t)it[i].n * it[i].sz + 63) & ~(size_t)63;
  }
}

#undef CARVE

/* seam: also make the normals at partition seams the 1-rank ones (collective:
 * every rank reaches the exchanges in seams(), whatever fails before). */
static ins_status build(ins_context ctx, ins_extract *ex, const ins_seva_state *st,
                        const uint8_t *shell_act, ins_polydata *pd, double feature_angle,
                        surf_scratch *s, bool seam) {
  ins_err *e = &ctx->err;
  const ins_mesh *m = &ctx->mesh;
  ins_pd_reset(pd);
  ins_status rc = INS_OK;
  if (!(feature_angle >= 0 && feature_angle <= 180))
    rc = INS_ERR(e, INS_ERR_ARG, "surface: feature angle %g outside 0..180 degrees",
                 feature_angle);
  ins_field *disp = NULL;
  if (rc == INS_OK && ex->displacement_field && ex->displacement_scale != 0.0)
    rc = ins_field_resolve(ctx, ex->displacement_field, &disp);
  if (rc == INS_OK && s->use_arena) {
    int64_t npoly = st->n_visible, nline = m->n_beam;
    if (shell_act && ctx->seva.n_cover > 0) npoly += ctx->seva.n_cover;
    const uint8_t *sa = shell_act ? shell_act : st->shell_act;
    for (int64_t i = 0; i < m->n_shell; i++)
      npoly += sa[i] != 0;
    arena_carve(s, npoly, nline);
  }
  if (rc == INS_OK)
    rc = hash_reset(e, s, s->nu);
  const uint8_t *vis = st->vis;
  if (rc == INS_OK && shell_act && ctx->seva.n_cover > 0) {
    rc = override_vis(e, &ctx->seva, st, shell_act, s);
    vis = s->vis;
  }
  if (rc == INS_OK)
    rc = collect(e, m, vis, shell_act ? shell_act : st->shell_act, s);
  int64_t np = 0;
  const double cmin = cos(feature_angle * M_PI / 180.0) - 1e-9;
  if (rc == INS_OK)
    rc = normals(e, ctx, ex, disp, s);
  if (seam) {
    rc = seams(ctx, rc, s, cmin);
  } else {
    s->seam_on = 0;
    if (rc == INS_OK) {
      for (int64_t u = 0; u < s->nu; u++)
        unit(s->unrm + 3 * u);
      rc = mark_split(e, s, cmin);
    }
  }
  if (rc == INS_OK)
    rc = make_points(e, &ctx->seva, s, cmin, &np);
  if (rc == INS_OK) {
    s->used_nu = s->nu;
    s->used_np = np;
    rc = fill_pd(e, ctx, ex, s, pd, np);
  }
  if (rc != INS_OK)
    ins_pd_reset(pd);
  return rc;
}

/* A surface extract lends its scratch (so repeated builds reuse the memory);
 * any other caller's build uses a temporary one. */
ins_status ins_surface_build(ins_context ctx, ins_extract *ex, const ins_seva_state *st,
                             const uint8_t *shell_act_override, ins_polydata *pd,
                             double feature_angle) {
  if (ex->ops == &ins_extract_surface_ops && ex->priv) {
    ((surf_priv *)ex->priv)->kept = false; /* the scratch now describes pd, not ex->pd */
    return build(ctx, ex, st, shell_act_override, pd, feature_angle,
                 &((surf_priv *)ex->priv)->sc, false);
  }
  surf_scratch s = {0};
  ins_status rc = build(ctx, ex, st, shell_act_override, pd, feature_angle, &s, false);
  scratch_free(&s);
  return rc;
}

static ins_status surface_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  surf_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(&ctx->err, p, INS_ERR_NOMEM, "extract %s: no memory", ex->name);
  p->sc.use_arena = true;
  ex->priv = p;
  ins_cfg_node *clip = ins_cfg_get(node, "clip");
  if (clip) {
    if (clip->kind != INS_CFG_MAP)
      return ins_cfg_error(&ctx->err, &ctx->cfg, clip, "expected a map with 'point' and 'normal'");
    INS_TRY(ins_cfg_plane(&ctx->err, &ctx->cfg, clip, p->clip_pt, p->clip_n));
    INS_TRY(ins_cfg_bool(&ctx->err, &ctx->cfg, clip, "cap", false, &p->clip_cap));
    p->clip = true;
  }
  return ins_cfg_double(&ctx->err, &ctx->cfg, node, "feature_angle", 30.0, 0.0, 180.0,
                        &p->feature_angle);
}

/* Beams are drawn from the solver's activity array as it is now (their
 * changes do not bump act_gversion): a surface with beams is always rebuilt. */
static bool has_beams(const ins_mesh *m) {
  for (int b = 0; b < m->n_blocks; b++)
    if (m->blocks[b].type == INS_BEAM2 && m->blocks[b].n > 0) return true;
  return false;
}

/* Collective (the seam normals): every rank gets through build()'s exchanges. */
static ins_status surface_run(ins_context ctx, ins_extract *ex) {
  if (!ex->priv) {
    surf_priv *q = ins_calloc(1, sizeof *q);
    if (q) {
      q->feature_angle = 30.0;
      q->sc.use_arena = true;
      ex->priv = q;
    }
  }
  surf_priv *p = ex->priv;
  if (!p) {
    surf_scratch tmp = {0};
    ins_status rc = seams(ctx, INS_ERR(&ctx->err, INS_ERR_NOMEM, "extract %s: no memory", ex->name),
                          &tmp, 1.0);
    scratch_free(&tmp);
    return rc;
  }
  if (p->clip) {
    INS_TRY(build(ctx, ex, &ctx->st, NULL, &p->unclipped, p->feature_angle, &p->sc, true));
    return ins_pd_clip_plane_cap(&ctx->err, &p->unclipped, p->clip_pt, p->clip_n, p->clip_cap,
                                 &ex->pd);
  }
  /* Nothing the geometry depends on changed since the last run: the same
   * polygons, points, normals and splits, so only the fields are read again
   * (into the arrays a rebuild makes, in the same order: the same bytes).
   * Decided alike on every rank (build() exchanges seam normals). */
  int keep = p->kept && p->kept_gversion == ctx->act_gversion &&
             p->kept_seva_gen == ctx->seva_gen && ctx->mesh.coords_static &&
             !has_beams(&ctx->mesh) && !(ex->displacement_field && ex->displacement_scale != 0.0);
  if (ctx->size > 1) keep = ins_comm_agree_flag(ctx->comm, keep);
  if (keep) {
    ins_status rc = add_fields(&ctx->err, ctx, ex, &p->sc, &ex->pd, ex->pd.npts);
    if (rc != INS_OK) {
      p->kept = false;
      ins_pd_reset(&ex->pd);
    }
    return rc;
  }
  p->kept = false;
  ins_status rc = build(ctx, ex, &ctx->st, NULL, &ex->pd, p->feature_angle, &p->sc, true);
  if (rc == INS_OK) {
    p->kept = true;
    p->kept_gversion = ctx->act_gversion;
    p->kept_seva_gen = ctx->seva_gen;
  }
  return rc;
}

static void surface_destroy(ins_extract *ex) {
  surf_priv *p = ex->priv;
  if (!p)
    return;
  scratch_free(&p->sc);
  ins_pd_free(&p->unclipped);
  ins_free(p);
  ex->priv = NULL;
}

const ins_extract_ops ins_extract_surface_ops = {
    .type = "surface",
    .parse = surface_parse,
    .prepare = NULL,
    .run = surface_run,
    .destroy = surface_destroy,
    .collective = true,
    .writes_vtk = true,
};
