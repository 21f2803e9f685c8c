/*
 * edges.c -- the `edges` extract (feature and boundary edges of a surface)
 * and the `reference` extract (a named set of faces drawn as its own
 * surface: a side set, or the boundary of the elements of some materials or
 * element blocks), paper section 4: "reference surfaces, cutplanes,
 * isosurfaces, edges".
 *
 * Feature edges are found on the polygons of a polydata after merging points
 * that coincide exactly (the surface extract splits nodes at sharp corners for
 * shading, so the two sides of an edge do not share point ids): an edge used
 * by one polygon is a boundary edge, by two a feature edge when their normals
 * differ by more than the angle, by more than two (a shell fin on a solid,
 * a T-junction) always an edge.
 *
 * A reference surface goes through ins_surface_build like every other
 * surface: a side set becomes a SEVA state whose visible faces are the set's
 * faces; a material or block selection is an activity vector (as for a
 * threshold), its partition faces exchanged with the other ranks.
 */
#include "volume.h"

#include <math.h>
#include <stdlib.h>

/* ---------------------------------------------------------------- lines */

ins_status ins_pd_keep_lines(ins_err *e, const ins_mesh *m, const uint8_t *beam_keep,
                             ins_polydata *pd) {
  if (pd->nlines == 0) return INS_OK;
  /* the surface's lines are the active beams, block by block, in order */
  int64_t l = 0, w = 0, wc = 0;
  uint8_t *keep = ins_malloc((size_t)pd->nlines);
  INS_CHECK(e, keep, INS_ERR_NOMEM, "out of memory filtering %lld lines", (long long)pd->nlines);
  for (int b = 0; b < m->n_blocks && l < pd->nlines; b++) {
    const ins_block *bk = &m->blocks[b];
    if (bk->type != INS_BEAM2) continue;
    for (int64_t k = 0; k < bk->n && l < pd->nlines; k++)
      if (ins_block_active(bk, k)) keep[l++] = beam_keep ? beam_keep[bk->first + k] : 0;
  }
  for (; l < pd->nlines; l++) keep[l] = 0;
  for (l = 0; l < pd->nlines; l++) {
    if (!keep[l]) continue;
    int64_t a = pd->line_off[l], n = pd->line_off[l + 1] - a;
    memmove(pd->line_conn + wc, pd->line_conn + a, (size_t)n * sizeof *pd->line_conn);
    pd->line_off[w] = wc;
    wc += n;
    w++;
  }
  if (pd->line_off) pd->line_off[w] = wc;
  /* cell arrays: verts, lines, polys */
  for (int i = 0; i < pd->nca; i++) {
    ins_array *a = &pd->ca[i];
    size_t sz = ins_dtype_size(a->type) * (size_t)a->ncomp;
    char *d = a->data;
    int64_t o = pd->nverts;
    for (l = 0; l < pd->nlines; l++)
      if (keep[l]) memmove(d + (size_t)(o++) * sz, d + (size_t)(pd->nverts + l) * sz, sz);
    memmove(d + (size_t)o * sz, d + (size_t)(pd->nverts + pd->nlines) * sz,
            (size_t)pd->npolys * sz);
    a->n = o + pd->npolys;
  }
  int64_t dropped = pd->nlines - w;
  pd->nlines = w;
  ins_free(keep);
  if (dropped == 0) return INS_OK;
  /* drop the points no cell uses any more */
  int64_t *map = ins_malloc((size_t)(pd->npts > 0 ? pd->npts : 1) * sizeof *map);
  INS_CHECK(e, map, INS_ERR_NOMEM, "out of memory compacting %lld points", (long long)pd->npts);
  for (int64_t p = 0; p < pd->npts; p++) map[p] = -1;
  for (int64_t v = 0; v < pd->nverts; v++) map[pd->vert_conn[v]] = 0;
  for (int64_t c = 0; c < (pd->nlines ? pd->line_off[pd->nlines] : 0); c++) map[pd->line_conn[c]] = 0;
  for (int64_t c = 0; c < (pd->npolys ? pd->poly_off[pd->npolys] : 0); c++) map[pd->poly_conn[c]] = 0;
  int64_t np = 0;
  for (int64_t p = 0; p < pd->npts; p++) {
    if (map[p] < 0) continue;
    map[p] = np;
    memmove(pd->pts + 3 * np, pd->pts + 3 * p, 3 * sizeof *pd->pts);
    for (int i = 0; i < pd->npa; i++) {
      ins_array *a = &pd->pa[i];
      size_t sz = ins_dtype_size(a->type) * (size_t)a->ncomp;
      memmove((char *)a->data + (size_t)np * sz, (char *)a->data + (size_t)p * sz, sz);
    }
    np++;
  }
  for (int i = 0; i < pd->npa; i++) pd->pa[i].n = np;
  pd->npts = np;
  for (int64_t v = 0; v < pd->nverts; v++) pd->vert_conn[v] = map[pd->vert_conn[v]];
  for (int64_t c = 0; c < (pd->nlines ? pd->line_off[pd->nlines] : 0); c++)
    pd->line_conn[c] = map[pd->line_conn[c]];
  for (int64_t c = 0; c < (pd->npolys ? pd->poly_off[pd->npolys] : 0); c++)
    pd->poly_conn[c] = map[pd->poly_conn[c]];
  ins_free(map);
  return INS_OK;
}

/* ---------------------------------------------------------------- seams */

static uint64_t hash_pair(const double *pq) {
  uint64_t h = 0x9E3779B97F4A7C15ull;
  for (int k = 0; k < 6; k++) {
    double v = pq[k] == 0 ? 0.0 : pq[k];
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    h ^= u + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
  }
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ull;
  return h ^ (h >> 29);
}

/* p, q in lexicographic order into out[6]. */
static void order_pair(const double *p, const double *q, double *out) {
  bool swap = p[0] != q[0] ? p[0] > q[0] : p[1] != q[1] ? p[1] > q[1] : p[2] > q[2];
  memcpy(out, swap ? q : p, 3 * sizeof *out);
  memcpy(out + 3, swap ? p : q, 3 * sizeof *out);
}

void ins_seam_free(ins_seam *s) {
  ins_free(s->xyz);
  ins_free(s->tab);
  ins_free(s->decision);
  memset(s, 0, sizeof *s);
}

int64_t ins_seam_find(const ins_seam *s, const double *p, const double *q) {
  if (!s || s->n == 0) return -1;
  double pq[6];
  order_pair(p, q, pq);
  uint64_t mask = (uint64_t)s->cap - 1;
  for (uint64_t h = hash_pair(pq) & mask; s->tab[h] >= 0; h = (h + 1) & mask)
    if (memcmp(s->xyz + 6 * s->tab[h], pq, sizeof pq) == 0) return s->tab[h];
  return -1;
}

bool ins_seam_has(const ins_seam *s, const double *p, const double *q) {
  return ins_seam_find(s, p, q) >= 0;
}

static ins_status seam_index(ins_err *e, ins_seam *s);

/* A mesh edge by the global ids of its ends (a < b), and a pair of them. */
typedef struct gedge {
  int64_t a, b;
} gedge;
typedef struct gedge2 {
  gedge x, y; /* x < y */
} gedge2;

static int gedge_cmp(gedge x, gedge y) {
  if (x.a != y.a) return x.a < y.a ? -1 : 1;
  return (x.b > y.b) - (x.b < y.b);
}

static int cmp_gedge2(const void *p, const void *q) {
  const gedge2 *u = p, *v = q;
  int c = gedge_cmp(u->x, v->x);
  return c ? c : gedge_cmp(u->y, v->y);
}

static gedge gedge_of(const ins_mesh *m, int64_t na, int64_t nb) {
  int64_t a = ins_node_gid(m, na), b = ins_node_gid(m, nb);
  return a < b ? (gedge){a, b} : (gedge){b, a};
}

static gedge2 gedge2_of(gedge x, gedge y) {
  return gedge_cmp(x, y) <= 0 ? (gedge2){x, y} : (gedge2){y, x};
}

/* iso_seam's table: the pairs of mesh edges (by global node ids) of every
 * face paired with another rank, sorted.  It depends on the mesh and the
 * partition faces only, so it is built once per SEVA build and shared by
 * every extract (ctx->seam_fp). */
static ins_status iso_seam_faces(ins_context ctx) {
  ins_err *e = &ctx->err;
  const ins_seva *sv = &ctx->seva;
  const ins_mesh *m = &ctx->mesh;
  gedge2 *fp = ins_malloc((size_t)(6 * sv->n_remote) * sizeof *fp);
  INS_CHECK(e, fp, INS_ERR_NOMEM, "edges: out of memory for %lld seam faces",
            (long long)sv->n_remote);
  int64_t nfp = 0;
  for (int64_t k = 0; k < sv->n_remote; k++) {
    int64_t slot = sv->remote_slot[k], local;
    int b = ins_mesh_find_elem(m, INS_HEX8, slot / 6, &local);
    if (b < 0) continue;
    gedge ed[4];
    int ne = 0;
    for (int j = 0; j < 4; j++) {
      int64_t na = ins_block_node(&m->blocks[b], local, ins_hex_face[slot % 6][j]),
              nb = ins_block_node(&m->blocks[b], local, ins_hex_face[slot % 6][(j + 1) & 3]);
      if (na != nb) ed[ne++] = gedge_of(m, na, nb);
    }
    for (int i = 0; i < ne; i++)
      for (int j = i + 1; j < ne; j++) fp[nfp++] = gedge2_of(ed[i], ed[j]);
  }
  qsort(fp, (size_t)nfp, sizeof *fp, cmp_gedge2);
  ins_free(ctx->seam_fp);
  ctx->seam_fp = fp;
  ctx->seam_nfp = nfp;
  ctx->seam_fp_gen = ctx->seva_gen;
  return INS_OK;
}

/* The seam of an isosurface or cut plane: its polygon edges lying on a face
 * paired with another rank.  Their ends are interpolated points on mesh
 * edges, not nodes; an end is named by its mesh edge's two global node ids
 * (the same on every rank), and a polygon edge is on the seam when both its
 * ends' mesh edges are edges of one such face.  The coordinates are those of
 * the polydata: the kernel computes a vertex from the end with the lower
 * global id, so both ranks hold the same bits and ins_seam_decide matches
 * them. */
static ins_status iso_seam(ins_context ctx, const ins_iso *iso, const ins_polydata *pd,
                           ins_seam *s) {
  ins_err *e = &ctx->err;
  const ins_seva *sv = &ctx->seva;
  const ins_mesh *m = &ctx->mesh;
  if (iso->nv != pd->npts || iso->nt != pd->npolys || sv->n_remote == 0) return INS_OK;
  if (ctx->seam_fp_gen != ctx->seva_gen) INS_TRY(iso_seam_faces(ctx));
  const gedge2 *fp = ctx->seam_fp;
  const int64_t nfp = ctx->seam_nfp;
  ins_status st = INS_OK;
  for (int64_t t = 0; t < iso->nt && st == INS_OK; t++)
    for (int k = 0; k < 3; k++) {
      const ins_iso_vert *u = &iso->v[iso->t[t].v[k]], *w = &iso->v[iso->t[t].v[(k + 1) % 3]];
      gedge2 key = gedge2_of(gedge_of(m, u->a, u->b), gedge_of(m, w->a, w->b));
      if (!bsearch(&key, fp, (size_t)nfp, sizeof *fp, cmp_gedge2)) continue;
      st = ins_reserve(e, (void **)&s->xyz, &s->xyz_cap, 6 * (s->n + 1), sizeof *s->xyz);
      if (st != INS_OK) break;
      order_pair(pd->pts + 3 * iso->t[t].v[k], pd->pts + 3 * iso->t[t].v[(k + 1) % 3],
                 s->xyz + 6 * s->n++);
    }
  return st;
}

ins_status ins_seam_build(ins_context ctx, const ins_extract *ex, const ins_field *disp,
                          ins_seam *s) {
  ins_err *e = &ctx->err;
  const ins_seva *sv = &ctx->seva;
  const ins_mesh *m = &ctx->mesh;
  s->n = 0;
  ins_free(s->decision);
  s->decision = NULL;
  s->decision_cap = 0;
  if (!ctx->seva_built || sv->n_remote + sv->n_rcov + sv->n_rsend == 0) return INS_OK;
  const ins_iso *iso = ins_iso_of(ex);
  if (iso) {
    INS_TRY(iso_seam(ctx, iso, &ex->pd, s));
    return seam_index(e, s);
  }
  /* the edges of the faces paired with another rank, of the faces under
   * shells of other ranks, and of the shells lying on other ranks' faces */
  int64_t nrc = 0;
  for (int64_t i = 0; i < sv->n_cover; i++) nrc += sv->cover_shell[i] < 0;
  const int64_t nf = sv->n_remote + nrc + sv->n_rsend;
  INS_TRY(ins_reserve(e, (void **)&s->xyz, &s->xyz_cap, 6 * 4 * nf, sizeof *s->xyz));
  for (int64_t k = 0, c = 0; k < nf; k++) {
    int64_t slot = -1, local;
    if (k < sv->n_remote) {
      slot = sv->remote_slot[k];
    } else if (k < sv->n_remote + nrc) {
      while (sv->cover_shell[c] >= 0) c++;
      slot = sv->cover_slot[c++];
    }
    int b = slot >= 0 ? ins_mesh_find_elem(m, INS_HEX8, slot / 6, &local)
                      : ins_mesh_find_elem(m, INS_QUAD4, sv->rsend_shell[k - sv->n_remote - nrc],
                                           &local);
    if (b < 0) continue;
    double x[4][3];
    int64_t nd[4];
    for (int j = 0; j < 4; j++) {
      nd[j] = ins_block_node(&m->blocks[b], local, slot >= 0 ? ins_hex_face[slot % 6][j] : j);
      ins_extract_node_xyz(ctx, ex, disp, nd[j], x[j]);
    }
    for (int j = 0; j < 4; j++)
      if (nd[j] != nd[(j + 1) & 3]) order_pair(x[j], x[(j + 1) & 3], s->xyz + 6 * s->n++);
  }
  return seam_index(e, s);
}

static ins_status seam_index(ins_err *e, ins_seam *s) {
  int64_t cap = 16;
  while (cap < 2 * s->n) cap *= 2;
  if (cap > s->cap) {
    ins_free(s->tab);
    s->cap = 0;
    s->tab = ins_malloc((size_t)cap * sizeof *s->tab);
    INS_CHECK(e, s->tab, INS_ERR_NOMEM, "edges: out of memory for %lld seam edges",
              (long long)s->n);
    s->cap = cap;
  }
  for (int64_t i = 0; i < s->cap; i++) s->tab[i] = -1;
  uint64_t mask = (uint64_t)s->cap - 1;
  for (int64_t i = 0; i < s->n; i++) {
    uint64_t h = hash_pair(s->xyz + 6 * i) & mask;
    while (s->tab[h] >= 0) h = (h + 1) & mask;
    s->tab[h] = i;
  }
  return INS_OK;
}

/* One surface polygon edge on the seam: endpoints (ordered), the polygon's
 * unit normal, the rank holding it. */
typedef struct seam_rec {
  double pq[6], n[3], rank;
} seam_rec;

static int cmp_seam_rec(const void *a, const void *b) {
  const double *x = ((const seam_rec *)a)->pq, *y = ((const seam_rec *)b)->pq;
  for (int k = 0; k < 6; k++)
    if (x[k] != y[k]) return x[k] < y[k] ? -1 : 1;
  return 0;
}

static void poly_normal(const ins_polydata *pd, int64_t c, double n[3]); /* unit Newell normal */

/* Collective: every rank learns whether every rank got its memory. */
static ins_status seam_agree_alloc(ins_context ctx, int ok) {
  int all = 0;
  if (ins_mpi_allreduce(&ok, &all, 1, MPI_INT, MPI_MIN, ctx->comm) == MPI_SUCCESS && all)
    return INS_OK;
  return ok ? INS_ERR(&ctx->err, INS_ERR_REMOTE, "edges: another rank failed in the seam exchange")
            : INS_ERR(&ctx->err, INS_ERR_NOMEM, "edges: out of memory for the seam exchange");
}

ins_status ins_seam_decide(ins_context ctx, const ins_polydata *in, double angle, bool boundary,
                           ins_seam *s, ins_status st) {
  ins_err *e = &ctx->err;
  seam_rec *mine = NULL, *all = NULL;
  int *counts = NULL, *displs = NULL;
  int64_t nm = 0;
  /* 1. the local records (only when this rank is fine so far) */
  if (st == INS_OK && s->n > 0 && in->npolys > 0) {
    int64_t ne = in->poly_off[in->npolys];
    mine = ins_malloc((size_t)ne * sizeof *mine);
    s->decision = ins_malloc((size_t)s->n);
    if (!mine || !s->decision) {
      st = INS_ERR(e, INS_ERR_NOMEM, "edges: out of memory for %lld seam edges", (long long)ne);
    } else {
      memset(s->decision, 0xfe, (size_t)s->n); /* -2: no decision, the local kernel's */
      for (int64_t c = 0; c < in->npolys; c++) {
        const int64_t *v = in->poly_conn + in->poly_off[c];
        int m = (int)(in->poly_off[c + 1] - in->poly_off[c]);
        double nrm[3];
        bool have_n = false;
        for (int k = 0; k < m; k++) {
          const double *a = in->pts + 3 * v[k], *b = in->pts + 3 * v[(k + 1) % m];
          if (memcmp(a, b, 3 * sizeof *a) == 0 || ins_seam_find(s, a, b) < 0) continue;
          if (!have_n) poly_normal(in, c, nrm), have_n = true;
          seam_rec *r = &mine[nm++];
          order_pair(a, b, r->pq);
          memcpy(r->n, nrm, sizeof nrm);
          r->rank = ctx->rank;
        }
      }
    }
  }
  /* 2. agree, then gather every rank's records */
  int bad = st != INS_OK, anybad = 1;
  if (ins_mpi_allreduce(&bad, &anybad, 1, MPI_INT, MPI_MAX, ctx->comm) != MPI_SUCCESS && st == INS_OK)
    st = INS_ERR(e, INS_ERR_MPI, "edges: MPI_Allreduce failed in the seam exchange");
  if (anybad) goto done;
  int len = (int)(nm * (int64_t)(sizeof(seam_rec) / sizeof(double)));
  counts = ins_malloc((size_t)ctx->size * sizeof *counts);
  displs = ins_malloc((size_t)ctx->size * sizeof *displs);
  if ((st = seam_agree_alloc(ctx, counts && displs)) != INS_OK) goto done;
  if (ins_mpi_allgather(&len, 1, MPI_INT, counts, 1, MPI_INT, ctx->comm) != MPI_SUCCESS) {
    st = INS_ERR(e, INS_ERR_MPI, "edges: MPI_Allgather failed in the seam exchange");
    goto done;
  }
  int64_t tot = 0;
  for (int r = 0; r < ctx->size; r++) displs[r] = (int)tot, tot += counts[r];
  all = ins_malloc((size_t)(tot > 0 ? tot : 1) * sizeof(double));
  if ((st = seam_agree_alloc(ctx, all != NULL)) != INS_OK) goto done;
  if (ins_mpi_allgatherv(mine ? (void *)mine : (void *)all, len, MPI_DOUBLE, all, counts, displs,
                     MPI_DOUBLE, ctx->comm) != MPI_SUCCESS) {
    st = INS_ERR(e, INS_ERR_MPI, "edges: MPI_Allgatherv failed in the seam exchange");
    goto done;
  }
  /* 3. decide each local edge that is single here */
  int64_t na = tot / (int64_t)(sizeof(seam_rec) / sizeof(double));
  seam_rec *rec = (seam_rec *)all;
  qsort(rec, (size_t)na, sizeof *rec, cmp_seam_rec);
  double cosang = cos(angle * M_PI / 180.0);
  for (int64_t i = 0; i < na;) {
    int64_t j = i + 1;
    while (j < na && cmp_seam_rec(&rec[i], &rec[j]) == 0) j++;
    int nmine = 0, lowest = ctx->size;
    for (int64_t k = i; k < j; k++) {
      nmine += (int)rec[k].rank == ctx->rank;
      if ((int)rec[k].rank < lowest) lowest = (int)rec[k].rank;
    }
    int uses = (int)(j - i);
    if (nmine >= 2 && uses > nmine) { /* non-manifold over the ranks: drawn once */
      int64_t si = ins_seam_find(s, rec[i].pq, rec[i].pq + 3);
      if (si >= 0) s->decision[si] = (int8_t)(lowest == ctx->rank ? 2 : -1);
    } else if (nmine == 1) {
      int64_t si = ins_seam_find(s, rec[i].pq, rec[i].pq + 3);
      int kind = -1;
      if (uses == 1) {
        kind = boundary ? 0 : -1;
      } else if (lowest == ctx->rank) {
        if (uses > 2)
          kind = 2;
        else if (angle < 180 && rec[i].n[0] * rec[i + 1].n[0] + rec[i].n[1] * rec[i + 1].n[1] +
                                        rec[i].n[2] * rec[i + 1].n[2] <
                                    cosang)
          kind = 1;
      }
      if (si >= 0) s->decision[si] = (int8_t)kind;
    }
    i = j;
  }
done:
  ins_free(mine);
  ins_free(all);
  ins_free(counts);
  ins_free(displs);
  return st;
}

/* ---------------------------------------------------------------- edges kernel */

typedef struct edge_rec {
  int64_t a, b; /* canonical points, a < b */
  int64_t poly;
} edge_rec;

static int cmp_edge(const void *x, const void *y) {
  const edge_rec *p = x, *q = y;
  if (p->a != q->a) return p->a < q->a ? -1 : 1;
  if (p->b != q->b) return p->b < q->b ? -1 : 1;
  return (p->poly > q->poly) - (p->poly < q->poly);
}

static uint64_t hash_pt(const double *p) {
  uint64_t h = 0x9E3779B97F4A7C15ull;
  for (int k = 0; k < 3; k++) {
    double v = p[k] == 0 ? 0.0 : p[k]; /* -0 and +0 are one point */
    uint64_t u;
    memcpy(&u, &v, sizeof u);
    h ^= u + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
  }
  h ^= h >> 31;
  h *= 0xBF58476D1CE4E5B9ull;
  return h ^ (h >> 29);
}

/* canon[p]: the first point with p's exact coordinates. */
static ins_status merge_points(ins_err *e, const ins_polydata *pd, int64_t *canon) {
  int64_t cap = 16;
  while (cap < 2 * pd->npts) cap *= 2;
  int64_t *tab = ins_malloc((size_t)cap * sizeof *tab);
  INS_CHECK(e, tab, INS_ERR_NOMEM, "out of memory merging %lld points", (long long)pd->npts);
  for (int64_t i = 0; i < cap; i++) tab[i] = -1;
  uint64_t mask = (uint64_t)cap - 1;
  for (int64_t p = 0; p < pd->npts; p++) {
    const double *x = pd->pts + 3 * p;
    uint64_t h = hash_pt(x) & mask;
    for (;;) {
      int64_t q = tab[h];
      if (q < 0) {
        tab[h] = p;
        canon[p] = p;
        break;
      }
      const double *y = pd->pts + 3 * q;
      if (x[0] == y[0] && x[1] == y[1] && x[2] == y[2]) {
        canon[p] = q;
        break;
      }
      h = (h + 1) & mask;
    }
  }
  ins_free(tab);
  return INS_OK;
}

static void poly_normal(const ins_polydata *pd, int64_t c, double n[3]) {
  const int64_t *v = pd->poly_conn + pd->poly_off[c];
  int m = (int)(pd->poly_off[c + 1] - pd->poly_off[c]);
  n[0] = n[1] = n[2] = 0;
  for (int k = 0; k < m; k++) { /* Newell */
    const double *p = pd->pts + 3 * v[k], *q = pd->pts + 3 * v[(k + 1) % m];
    n[0] += (p[1] - q[1]) * (p[2] + q[2]);
    n[1] += (p[2] - q[2]) * (p[0] + q[0]);
    n[2] += (p[0] - q[0]) * (p[1] + q[1]);
  }
  double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (l > 0)
    for (int k = 0; k < 3; k++) n[k] /= l;
}

typedef struct edges_work {
  int64_t *canon, *map;
  edge_rec *ed;
  int64_t *src_pt, *src_cell; /* output point -> input point, output cell -> input cell */
  int64_t nsrc, src_cap, ncell, cell_cap;
} edges_work;

static ins_status emit_edge(ins_err *e, const ins_polydata *in, edges_work *w, ins_polydata *out,
                            const edge_rec *r, uint8_t kind, uint8_t **kinds, int64_t *kcap) {
  int64_t id[2];
  int64_t ends[2] = {r->a, r->b};
  for (int k = 0; k < 2; k++) {
    if (w->map[ends[k]] < 0) {
      INS_TRY(ins_pd_add_point(e, out, in->pts + 3 * ends[k], &w->map[ends[k]]));
      INS_TRY(ins_reserve(e, (void **)&w->src_pt, &w->src_cap, w->nsrc + 1, sizeof *w->src_pt));
      w->src_pt[w->nsrc++] = ends[k];
    }
    id[k] = w->map[ends[k]];
  }
  INS_TRY(ins_pd_add_line(e, out, id, 2));
  INS_TRY(ins_reserve(e, (void **)&w->src_cell, &w->cell_cap, w->ncell + 1, sizeof *w->src_cell));
  INS_TRY(ins_reserve(e, (void **)kinds, kcap, w->ncell + 1, 1));
  (*kinds)[w->ncell] = kind;
  w->src_cell[w->ncell++] = in->nverts + in->nlines + r->poly;
  return INS_OK;
}

static ins_status edges_run(ins_err *e, const ins_polydata *in, double angle, bool boundary,
                            const ins_seam *seam, edges_work *w, ins_polydata *out,
                            uint8_t **kinds, int64_t *kcap) {
  int64_t np = in->npts > 0 ? in->npts : 1;
  int64_t ne = in->npolys ? in->poly_off[in->npolys] : 0;
  w->canon = ins_malloc((size_t)np * sizeof *w->canon);
  w->map = ins_malloc((size_t)np * sizeof *w->map);
  w->ed = ins_malloc((size_t)(ne > 0 ? ne : 1) * sizeof *w->ed);
  INS_CHECK(e, w->canon && w->map && w->ed, INS_ERR_NOMEM, "edges: out of memory for %lld edges",
            (long long)ne);
  INS_TRY(merge_points(e, in, w->canon));
  for (int64_t p = 0; p < in->npts; p++) w->map[p] = -1;
  int64_t n = 0;
  for (int64_t c = 0; c < in->npolys; c++) {
    const int64_t *v = in->poly_conn + in->poly_off[c];
    int m = (int)(in->poly_off[c + 1] - in->poly_off[c]);
    for (int k = 0; k < m; k++) {
      int64_t a = w->canon[v[k]], b = w->canon[v[(k + 1) % m]];
      if (a == b) continue;
      w->ed[n++] = (edge_rec){a < b ? a : b, a < b ? b : a, c};
    }
  }
  qsort(w->ed, (size_t)n, sizeof *w->ed, cmp_edge);
  double cosang = cos(angle * M_PI / 180.0);
  for (int64_t i = 0; i < n;) {
    int64_t j = i + 1;
    while (j < n && w->ed[j].a == w->ed[i].a && w->ed[j].b == w->ed[i].b) j++;
    int uses = (int)(j - i);
    int64_t si2 = -1;
    if (uses == 1) {
      int64_t si = ins_seam_find(seam, in->pts + 3 * w->ed[i].a, in->pts + 3 * w->ed[i].b);
      if (si < 0) {
        if (boundary) INS_TRY(emit_edge(e, in, w, out, &w->ed[i], 0, kinds, kcap));
      } else if (seam && seam->decision && seam->decision[si] >= 0) {
        INS_TRY(emit_edge(e, in, w, out, &w->ed[i], seam->decision[si], kinds, kcap));
      }
    } else if (seam && seam->decision &&
               (si2 = ins_seam_find(seam, in->pts + 3 * w->ed[i].a, in->pts + 3 * w->ed[i].b)) >=
                   0 &&
               seam->decision[si2] != -2) {
      if (seam->decision[si2] >= 0)
        INS_TRY(emit_edge(e, in, w, out, &w->ed[i], seam->decision[si2], kinds, kcap));
    } else if (uses == 2 && angle < 180) {
      double n1[3], n2[3];
      poly_normal(in, w->ed[i].poly, n1);
      poly_normal(in, w->ed[i + 1].poly, n2);
      if (n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2] < cosang)
        INS_TRY(emit_edge(e, in, w, out, &w->ed[i], 1, kinds, kcap));
    } else if (uses > 2) {
      INS_TRY(emit_edge(e, in, w, out, &w->ed[i], 2, kinds, kcap));
    }
    i = j;
  }
  /* point arrays (not the shading normals) and cell arrays of the polygon */
  for (int k = 0; k < in->npa; k++) {
    const ins_array *ia = &in->pa[k];
    if (strcmp(ia->name, "Normals") == 0) continue;
    void *d;
    INS_TRY(ins_pd_point_array(e, out, ia->name, ia->ncomp, ia->type, w->nsrc, &d));
    size_t sz = ins_dtype_size(ia->type) * (size_t)ia->ncomp;
    for (int64_t p = 0; p < w->nsrc; p++)
      memcpy((char *)d + (size_t)p * sz, (const char *)ia->data + (size_t)w->src_pt[p] * sz, sz);
  }
  for (int k = 0; k < in->nca; k++) {
    const ins_array *ia = &in->ca[k];
    void *d;
    INS_TRY(ins_pd_cell_array(e, out, ia->name, ia->ncomp, ia->type, w->ncell, &d));
    size_t sz = ins_dtype_size(ia->type) * (size_t)ia->ncomp;
    for (int64_t c = 0; c < w->ncell; c++)
      memcpy((char *)d + (size_t)c * sz, (const char *)ia->data + (size_t)w->src_cell[c] * sz, sz);
  }
  uint8_t *kd;
  INS_TRY(ins_pd_cell_array(e, out, "edge_kind", 1, INS_UINT8, w->ncell, (void **)&kd));
  if (w->ncell) memcpy(kd, *kinds, (size_t)w->ncell);
  return INS_OK;
}

ins_status ins_pd_edges(ins_err *e, const ins_polydata *in, double angle, bool boundary,
                        const ins_seam *seam, ins_polydata *out) {
  INS_CHECK(e, in != out, INS_ERR_ARG, "edges: input and output polydata must differ");
  INS_CHECK(e, angle >= 0 && angle <= 180, INS_ERR_ARG, "edges: angle %g outside 0..180", angle);
  ins_pd_reset(out);
  edges_work w = {0};
  uint8_t *kinds = NULL;
  int64_t kcap = 0;
  ins_status st = edges_run(e, in, angle, boundary, seam, &w, out, &kinds, &kcap);
  ins_free(w.canon);
  ins_free(w.map);
  ins_free(w.ed);
  ins_free(w.src_pt);
  ins_free(w.src_cell);
  ins_free(kinds);
  if (st != INS_OK) ins_pd_reset(out);
  return st;
}

/* ---------------------------------------------------------------- edges extract */

typedef struct edges_priv {
  double angle;
  bool boundary;
  const char *of;           /* source extract, or NULL: the mesh's external surface */
  ins_cfg_node *of_node;
  const ins_extract *src;
  ins_polydata surf;        /* the external surface, when there is no source */
  ins_seam seam;
  /* Cache of the mesh's edges (no source, no fields, no displacement, fixed
   * coordinates): valid while the SEVA state and the coordinate views stay. */
  bool cached;
  uint64_t act_version;
  const void *vis, *x, *y, *z;
  ins_polydata out;
} edges_priv;

static void edges_destroy(ins_extract *ex) {
  edges_priv *p = ex->priv;
  if (!p) return;
  ins_pd_free(&p->surf);
  ins_pd_free(&p->out);
  ins_seam_free(&p->seam);
  ins_free(p);
  ex->priv = NULL;
}

static ins_status edges_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  edges_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(e, p, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  ex->priv = p;
  INS_TRY(ins_cfg_double(e, &ctx->cfg, node, "feature_angle", 30.0, 0.0, 180.0, &p->angle));
  INS_TRY(ins_cfg_bool(e, &ctx->cfg, node, "boundary", true, &p->boundary));
  p->of_node = ins_cfg_get(node, "of");
  INS_TRY(ins_cfg_string(e, &ctx->cfg, node, "of", NULL, &p->of));
  if (p->of) { /* an extract listed before this one */
    for (int i = 0; i < ctx->n_extracts - 1; i++)
      if (strcmp(ctx->extracts[i].name, p->of) == 0) p->src = &ctx->extracts[i];
    if (!p->src || !p->src->ops->writes_vtk || p->src->ops == &ins_extract_edges_ops)
      return ins_cfg_error(e, &ctx->cfg, p->of_node,
                           "'%s' is not a surface-like extract listed before this one", p->of);
    if (ex->nfields)
      return ins_cfg_error(e, &ctx->cfg, ex->fields_node,
                           "with 'of', the edges carry the fields of '%s'; list them there",
                           p->of);
  }
  return INS_OK;
}

/* Edges along partition seams are decided over the ranks (ins_seam_decide,
 * for the mesh surface and for every `of:` source): a boundary edge here that
 * continues on another rank is not drawn, a feature edge across ranks is
 * drawn once.  The seam is found by the coordinates of the seam faces' nodes
 * (computed as the source computed its points) for node-based sources, and by
 * the mesh edges under an isosurface's or cut plane's points (iso_seam). */
static ins_status edges_run_extract_body(ins_context ctx, ins_extract *ex) {
  edges_priv *p = ex->priv;
  const ins_extract *geo = p->src ? p->src : ex;
  /* The mesh's edges change only with the activity (the SEVA state) or the
   * coordinates: reuse the last result while neither can have changed. */
  const ins_mesh *m = &ctx->mesh;
  bool cacheable = !p->src && ex->nfields == 0 && m->coords_static &&
                   !(ex->displacement_field && ex->displacement_scale != 0.0);
  bool hit = cacheable && p->cached && p->act_version == ctx->act_version &&
             p->vis == ctx->st.vis && p->x == m->x.data && p->y == m->y.data && p->z == m->z.data;
  /* The mesh's edges exchange seam edges with the other ranks (collective):
   * every rank reuses its cache, or none does. */
  const bool exchange = ctx->size > 1;
  if (exchange) {
    int h = hit, all = 0;
    if (ins_mpi_allreduce(&h, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS)
      return INS_CTX_ERR(ctx, INS_ERR_MPI, "extract %s: MPI_Allreduce failed", ex->name);
    hit = all != 0;
  }
  if (hit) {
    ins_status st = &ex->pd == &p->out ? INS_OK : ins_pd_copy(&ctx->err, &ex->pd, &p->out);
    if (st == INS_OK) ex->unchanged = true;
    return st;
  }
  p->cached = false;
  ex->pd_version++;
  const ins_polydata *in = p->src ? &p->src->pd : &p->surf;
  ins_status st = INS_OK;
  if (!p->src) {
    st = ins_surface_build(ctx, ex, &ctx->st, NULL, &p->surf, 180.0);
    if (st == INS_OK) st = ins_pd_keep_lines(&ctx->err, &ctx->mesh, NULL, &p->surf);
  }
  ins_field *disp = NULL;
  if (st == INS_OK && geo->displacement_field && geo->displacement_scale != 0.0)
    st = ins_field_resolve(ctx, geo->displacement_field, &disp);
  if (st == INS_OK) st = ins_seam_build(ctx, geo, disp, &p->seam);
  if (exchange) st = ins_seam_decide(ctx, in, p->angle, p->boundary, &p->seam, st);
  INS_TRY(st);
  INS_TRY(ins_pd_edges(&ctx->err, in, p->angle, p->boundary, &p->seam, &ex->pd));
  if (cacheable) {
    ins_err scratch = {0}; /* a failed cache copy only costs the next step a rebuild */
    if (ins_pd_copy(&scratch, &p->out, &ex->pd) == INS_OK) {
      p->cached = true;
      p->act_version = ctx->act_version;
      p->vis = ctx->st.vis;
      p->x = m->x.data, p->y = m->y.data, p->z = m->z.data;
    }
  }
  return INS_OK;
}

/* A failed run leaves no half-filled geometry behind. */
static ins_status edges_run_extract(ins_context ctx, ins_extract *ex) {
  ins_status st = edges_run_extract_body(ctx, ex);
  if (st != INS_OK) ins_pd_reset(&ex->pd);
  return st;
}

const ins_extract_ops ins_extract_edges_ops = {
    .type = "edges",
    .parse = edges_parse,
    .prepare = NULL,
    .run = edges_run_extract,
    .destroy = edges_destroy,
    .collective = true, /* the mesh's edges exchange seam edges (ins_seam_decide) */
    .writes_vtk = true,
};

/* ---------------------------------------------------------------- reference */

#define REF_MAX_IDS 64

typedef struct ref_priv {
  const char *side_set;
  int nmat, nblk;
  double mat[REF_MAX_IDS], blk[REF_MAX_IDS];
  double angle;
  ins_seva_state st;
  bool have_state;
  uint8_t *shell_off;       /* zeros: a side set draws no shells */
  uint8_t *beam_sel;
  /* the region's SEVA state depends only on the activity: kept while no
   * rank's activity changed (material and block numbers are fixed) */
  bool sel_valid;
  uint64_t sel_gversion;
  const void *sel_act;
} ref_priv;

static void ref_destroy(ins_extract *ex) {
  ref_priv *p = ex->priv;
  if (!p) return;
  ins_seva_state_free(&p->st);
  ins_free(p->shell_off);
  ins_free(p->beam_sel);
  ins_free(p);
  ex->priv = NULL;
}

static ins_status ref_parse(ins_context ctx, ins_extract *ex, ins_cfg_node *node) {
  ins_err *e = &ctx->err;
  ref_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(e, p, INS_ERR_NOMEM, "extract %s: out of memory", ex->name);
  ex->priv = p;
  INS_TRY(ins_cfg_string(e, &ctx->cfg, node, "side_set", NULL, &p->side_set));
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, node, "material", 0, REF_MAX_IDS, p->mat, &p->nmat));
  INS_TRY(ins_cfg_doubles(e, &ctx->cfg, node, "block", 0, REF_MAX_IDS, p->blk, &p->nblk));
  INS_TRY(ins_cfg_double(e, &ctx->cfg, node, "feature_angle", 30.0, 0.0, 180.0, &p->angle));
  int kinds = (p->side_set != NULL) + (p->nmat > 0) + (p->nblk > 0);
  if (kinds != 1)
    return ins_cfg_error(e, &ctx->cfg, node,
                         "a reference surface needs exactly one of 'side_set', 'material', "
                         "'block'");
  const double *ids = p->nmat ? p->mat : p->blk;
  for (int i = 0; i < p->nmat + p->nblk; i++)
    if (ids[i] != floor(ids[i]))
      return ins_cfg_error(e, &ctx->cfg, ins_cfg_get(node, p->nmat ? "material" : "block"),
                           "ids must be integers");
  return INS_OK;
}

static ins_status ref_prepare(ins_context ctx, ins_extract *ex) {
  ref_priv *p = ex->priv;
  const ins_seva *s = &ctx->seva;
  /* A commit retried after a failure prepares again: drop the earlier buffers. */
  ins_seva_state_free(&p->st);
  ins_free(p->shell_off);
  ins_free(p->beam_sel);
  p->shell_off = p->beam_sel = NULL;
  p->sel_valid = false;
  INS_TRY(ins_seva_state_init(&ctx->err, s, &p->st));
  p->shell_off = ins_calloc((size_t)(s->n_shell > 0 ? s->n_shell : 1), 1);
  p->beam_sel = ins_calloc((size_t)(ctx->mesh.n_beam > 0 ? ctx->mesh.n_beam : 1), 1);
  INS_CHECK(&ctx->err, p->shell_off && p->beam_sel, INS_ERR_NOMEM,
            "extract %s: out of memory", ex->name);
  return INS_OK;
}

static bool in_list(const double *ids, int n, int v) {
  for (int i = 0; i < n; i++)
    if ((int)ids[i] == v) return true;
  return false;
}

/* Region selection: elements of the listed materials or blocks, if active. */
static void ref_select(ins_context ctx, ref_priv *p) {
  const ins_mesh *m = &ctx->mesh;
  for (int b = 0; b < m->n_blocks; b++) {
    const ins_block *bk = &m->blocks[b];
    for (int64_t k = 0; k < bk->n; k++) {
      int64_t i = bk->first + k;
      bool sel = p->nblk ? in_list(p->blk, p->nblk, bk->id)
                         : in_list(p->mat, p->nmat, ins_block_material(bk, k));
      if (bk->type == INS_HEX8) p->st.act[i] = sel && ctx->st.act[i];
      else if (bk->type == INS_QUAD4) p->st.shell_act[i] = sel && ctx->st.shell_act[i];
      else p->beam_sel[i] = sel;
    }
  }
}

static ins_status ref_run_body(ins_context ctx, ins_extract *ex) {
  ref_priv *p = ex->priv;
  const ins_seva *s = &ctx->seva;
  const ins_mesh *m = &ctx->mesh;
  if (p->side_set) {
    const ins_side_set *ss = NULL;
    for (int i = 0; i < m->n_side_sets; i++)
      if (strcmp(m->side_sets[i].name, p->side_set) == 0) ss = &m->side_sets[i];
    memset(p->st.vis, 0, (size_t)s->n_hex);
    p->st.n_visible = 0;
    if (ss) {
      const ins_block *bk = &m->blocks[ss->block];
      for (int64_t i = 0; i < ss->n; i++) {
        int64_t h = bk->first + ss->pairs[2 * i];
        int f = (int)ss->pairs[2 * i + 1];
        if (!ctx->st.act[h] || (p->st.vis[h] >> f & 1)) continue;
        p->st.vis[h] |= (uint8_t)(1u << f);
        p->st.n_visible++;
      }
    }
    INS_TRY(ins_surface_build(ctx, ex, &p->st, p->shell_off, &ex->pd, p->angle));
    return ins_pd_keep_lines(&ctx->err, m, NULL, &ex->pd);
  }
  /* collective: every rank reaches the exchange, or every rank skips it */
  int keep = p->sel_valid && p->sel_gversion == ctx->act_gversion && p->sel_act == ctx->st.act,
      all = 0;
  if (ins_mpi_allreduce(&keep, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "extract %s: MPI_Allreduce failed", ex->name);
  if (!all) {
    p->sel_valid = false;
    ref_select(ctx, p);
    INS_TRY(ins_seva_exchange_remote(ctx, p->st.act, p->st.shell_act, p->st.remote_act));
    ins_seva_state_full(s, &p->st);
    p->sel_valid = true;
    p->sel_gversion = ctx->act_gversion;
    p->sel_act = ctx->st.act;
  }
  INS_TRY(ins_surface_build(ctx, ex, &p->st, NULL, &ex->pd, p->angle));
  return ins_pd_keep_lines(&ctx->err, m, p->beam_sel, &ex->pd);
}

/* A failed run leaves no half-filled geometry behind. */
static ins_status ref_run(ins_context ctx, ins_extract *ex) {
  ins_status st = ref_run_body(ctx, ex);
  if (st != INS_OK) ins_pd_reset(&ex->pd);
  return st;
}

const ins_extract_ops ins_extract_reference_ops = {
    .type = "reference",
    .parse = ref_parse,
    .prepare = ref_prepare,
    .run = ref_run,
    .destroy = ref_destroy,
    .collective = true,
    .writes_vtk = true,
};
