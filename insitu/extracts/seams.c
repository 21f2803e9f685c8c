/* extracts/seams.c -- the seams of an extract along partition boundaries:
 * the edges of its polygons that lie on faces shared with another rank, so that
 * feature edges are decided the same way at any rank count. */
#include "alloc.h"
#include "context.h"
#include "level_set.h"
#include "seams.h"

#include <math.h>
#include <stdlib.h>

/* ---------------------------------------------------------------- seams */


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
      ins_seam_order_pair(pd->pts + 3 * iso->t[t].v[k], pd->pts + 3 * iso->t[t].v[(k + 1) % 3],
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
    return ins_seam_index(e, s);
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
      if (nd[j] != nd[(j + 1) & 3]) ins_seam_order_pair(x[j], x[(j + 1) & 3], s->xyz + 6 * s->n++);
  }
  return ins_seam_index(e, s);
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


/* Collective: every rank learns whether every rank got its memory. */
static ins_status seam_agree_alloc(ins_context ctx, int ok) {
  bool all;
  ins_status st = ins_comm_all(ctx->comm, &ctx->err, ok, &all, "in the seam exchange");
  if (all) return INS_OK;
  return st != INS_OK ? st : ok ? INS_ERR(&ctx->err, INS_ERR_REMOTE, "edges: another rank failed in the seam exchange")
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
          if (!have_n) ins_pd_poly_normal(in, c, nrm), have_n = true;
          seam_rec *r = &mine[nm++];
          ins_seam_order_pair(a, b, r->pq);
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
