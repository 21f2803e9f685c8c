/* Partition-boundary faces.  A hex face left unpaired on one rank may be the
 * same face (same global node ids) as an unpaired face on another rank: then
 * it is interior.  The keys of all unpaired faces go to an owner rank chosen
 * by hashing the key; the owner pairs equal keys and tells both sides who
 * their partner is.  Done once per mesh.  Each step where activity changed,
 * the two sides exchange the activity of the hexes behind these faces, so a
 * face opens when the element on the other rank fails.
 *
 * Shells go to the same owners by their keys: a shell lying on a hex face of
 * another rank becomes a "remote cover" of that face (the hex's rank learns
 * the shell's activity every step, the shell's rank sends it), so the hex
 * face under an active shell is not drawn whichever ranks hold them.  A
 * shell whose key no unpaired face matches may lie on a face interior to one
 * other rank (both hexes there): such "orphan" keys are sent to every rank,
 * which looks them up among its locally paired faces. */
#include "comm.h"
#include "alloc.h"
#include "partition_match.h"
#include <stdlib.h>

typedef struct {
  int64_t key[4]; /* sorted distinct global node ids, -1 padded */
  int64_t slot;   /* local slot on the source rank */
  int64_t rank;   /* source rank (filled on the owner) */
} face_rec;

typedef struct {
  int64_t slot;  /* local slot */
  int64_t peer;  /* partner rank */
  int64_t pair;  /* pair id: the same on both sides */
} pair_rec;

static uint64_t mix(uint64_t h) {
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  h *= 0xc4ceb9fe1a85ec53ull;
  h ^= h >> 33;
  return h;
}

static int cmp_face(const void *a, const void *b) {
  const face_rec *x = a, *y = b;
  for (int i = 0; i < 4; i++)
    if (x->key[i] != y->key[i]) return x->key[i] < y->key[i] ? -1 : 1;
  if (x->rank != y->rank) return x->rank < y->rank ? -1 : 1;
  return x->slot < y->slot ? -1 : x->slot > y->slot;
}

static int cmp_pair(const void *a, const void *b) {
  const pair_rec *x = a, *y = b;
  if (x->peer != y->peer) return x->peer < y->peer ? -1 : 1;
  return x->pair < y->pair ? -1 : x->pair > y->pair;
}

static const int32_t *g_slots; /* for sorting remote_sorted (qsort has no context) */
static int cmp_by_slot(const void *a, const void *b) {
  int32_t x = g_slots[*(const int32_t *)a], y = g_slots[*(const int32_t *)b];
  return x < y ? -1 : x > y;
}

/* Sorted distinct global ids v[0..4) into key (padded with -1); sorts v. */
static void sort_key(int64_t v[4], int64_t key[4]) {
  for (int i = 1; i < 4; i++)
    for (int j = i; j > 0 && v[j - 1] > v[j]; j--) {
      int64_t t = v[j];
      v[j] = v[j - 1];
      v[j - 1] = t;
    }
  int n = 0;
  for (int i = 0; i < 4; i++)
    if (n == 0 || v[i] != key[n - 1]) key[n++] = v[i];
  while (n < 4) key[n++] = -1;
}

static void face_key(const ins_mesh *m, int64_t slot, int64_t key[4]) {
  int64_t h = slot / 6, local;
  int f = (int)(slot % 6);
  int b = ins_mesh_find_elem(m, INS_HEX8, h, &local);
  int64_t v[4];
  for (int j = 0; j < 4; j++) v[j] = ins_node_gid(m, ins_block_node(&m->blocks[b], local, ins_hex_face[f][j]));
  sort_key(v, key);
}

/* Global key of shell sh (index over all shell blocks); the number of
 * distinct nodes. */
static int shell_key(const ins_mesh *m, int64_t sh, int64_t key[4]) {
  int64_t local;
  int b = ins_mesh_find_elem(m, INS_QUAD4, sh, &local);
  int64_t v[4];
  for (int j = 0; j < 4; j++) v[j] = ins_node_gid(m, ins_block_node(&m->blocks[b], local, j));
  sort_key(v, key);
  int n = 0;
  while (n < 4 && key[n] >= 0) n++;
  return n;
}

static int owner_of(const int64_t key[4], int p) {
  uint64_t h = mix((uint64_t)key[0] * 0x9e3779b97f4a7c15ull ^ mix((uint64_t)key[1]) ^
                   mix((uint64_t)key[2] + 7) ^ mix((uint64_t)key[3] + 13));
  return (int)(h % (uint64_t)p);
}

/* An all-to-all of variable-size records (comm.h: ins_comm_exchange). */
static ins_status alltoallv_bytes(const ins_part *pt, ins_status st, const void *send,
                                  const int *scount, void **recv, int64_t *nrecv, size_t rec) {
  return ins_comm_exchange(pt->comm, pt->rank, pt->err, st, false, "partition face matching",
                           send, scount, rec, recv, nrecv, NULL);
}

/* ------------------------------------------------------------ remote covers */
typedef struct {
  int64_t kind; /* 0: cover of local slot a by shell id of rank peer; 1: send shell a to peer */
  int64_t a, peer, id, dest;
} cov_rec;

static int cmp_key_only(const void *a, const void *b) {
  const face_rec *x = a, *y = b;
  for (int i = 0; i < 4; i++)
    if (x->key[i] != y->key[i]) return x->key[i] < y->key[i] ? -1 : 1;
  return 0;
}

/* First record of sorted r[0..n) whose key is not below key. */
static int64_t key_lower(const face_rec *r, int64_t n, const int64_t key[4]) {
  face_rec k;
  memcpy(k.key, key, sizeof k.key);
  int64_t lo = 0, hi = n;
  while (lo < hi) {
    int64_t mid = lo + (hi - lo) / 2;
    if (cmp_key_only(&r[mid], &k) < 0)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}

static int cmp_cov(const void *a, const void *b) {
  const cov_rec *x = a, *y = b;
  if (x->kind != y->kind) return x->kind < y->kind ? -1 : 1;
  if (x->peer != y->peer) return x->peer < y->peer ? -1 : 1;
  if (x->id != y->id) return x->id < y->id ? -1 : 1;
  return (x->a > y->a) - (x->a < y->a);
}

static int cmp_i64v(const void *a, const void *b) {
  int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
  return (x > y) - (x < y);
}

static ins_status nomem_cov(const ins_part *pt) {
  return INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory matching shells across ranks");
}

/* Orphan shells (their key matched no unpaired face) from every rank: looked
 * up among the local faces shared by two local hexes.  Appends cover records
 * (kind 0 kept here, kind 1 for the shell's rank) to *out. */
static ins_status orphan_lookup(const ins_part *pt, ins_status st, const face_rec *orph, int64_t no,
                                cov_rec **out, int64_t *nout, int64_t *cap) {
  const ins_seva *s = pt->seva;
  const ins_mesh *m = pt->mesh;
  int *cnt = ins_calloc((size_t)pt->size * 2, sizeof(int));
  int mine = (int)no, tot = 0;
  if (!cnt && st == INS_OK) st = nomem_cov(pt);
  st = ins_comm_agree(pt->comm, pt->rank, pt->err, st, "partition shell matching");
  if (st != INS_OK) {
    ins_free(cnt);
    return st;
  }
  if (ins_mpi_allgather(&mine, 1, MPI_INT, cnt, 1, MPI_INT, pt->comm) != MPI_SUCCESS) {
    ins_free(cnt);
    return INS_ERR(pt->err, INS_ERR_MPI, "MPI_Allgather failed in partition shell matching");
  }
  int *disp = cnt + pt->size;
  int64_t all = 0;
  for (int r = 0; r < pt->size; r++) {
    if ((all + cnt[r]) * (int64_t)sizeof(face_rec) > INT32_MAX) {
      ins_free(cnt);
      return INS_ERR(pt->err, INS_ERR_MESH, "too many unmatched shells for partition matching");
    }
    disp[r] = (int)(all * (int64_t)sizeof(face_rec));
    all += cnt[r];
    cnt[r] *= (int)sizeof(face_rec);
  }
  tot = (int)all;
  if (tot == 0) {
    ins_free(cnt);
    return INS_OK;
  }
  face_rec *g = ins_malloc((size_t)tot * sizeof *g);
  int64_t *gids = ins_malloc((size_t)tot * 4 * sizeof *gids);
  uint8_t *mark = ins_calloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1), 1);
  if (!g || !gids || !mark) st = nomem_cov(pt);
  st = ins_comm_agree(pt->comm, pt->rank, pt->err, st, "partition shell matching");
  if (st == INS_OK &&
      ins_mpi_allgatherv(orph, (int)(no * (int64_t)sizeof *orph), MPI_BYTE, g, cnt, disp, MPI_BYTE,
                     pt->comm) != MPI_SUCCESS)
    st = INS_ERR(pt->err, INS_ERR_MPI, "MPI_Allgatherv failed in partition shell matching");
  if (st == INS_OK) {
    qsort(g, (size_t)tot, sizeof *g, cmp_face);
    int64_t ng = 0;
    for (int64_t i = 0; i < tot; i++)
      for (int k = 0; k < 4; k++)
        if (g[i].key[k] >= 0) gids[ng++] = g[i].key[k];
    qsort(gids, (size_t)ng, sizeof *gids, cmp_i64v);
    for (int64_t i = 0; i < m->n_nodes; i++) {
      const int64_t x = ins_node_gid(m, i);
      mark[i] = bsearch(&x, gids, (size_t)ng, sizeof *gids, cmp_i64v) != NULL;
    }
    for (int bi = 0; bi < m->n_blocks && st == INS_OK; bi++) {
      const ins_block *b = &m->blocks[bi];
      if (b->type != INS_HEX8) continue;
      for (int64_t el = 0; el < b->n && st == INS_OK; el++)
        for (int f = 0; f < 6 && st == INS_OK; f++) {
          const int64_t slot = 6 * (b->first + el) + f;
          if (s->nbr[slot] < 0) continue;
          int ok = 1;
          for (int j = 0; j < 4; j++) ok &= mark[ins_block_node(b, el, ins_hex_face[f][j])];
          if (!ok) continue;
          face_rec k;
          face_key(m, slot, k.key);
          for (int64_t i = key_lower(g, tot, k.key); i < tot && cmp_key_only(&g[i], &k) == 0; i++) {
            if (g[i].rank == pt->rank) continue;
            st = ins_reserve(pt->err, (void **)out, cap, *nout + 2, sizeof **out);
            if (st != INS_OK) break;
            const int64_t sh = -g[i].slot - 1;
            (*out)[(*nout)++] = (cov_rec){0, slot, g[i].rank, sh, pt->rank};
            (*out)[(*nout)++] = (cov_rec){1, sh, pt->rank, sh, g[i].rank};
          }
        }
    }
  }
  ins_free(cnt);
  ins_free(g);
  ins_free(gids);
  ins_free(mark);
  return st;
}

/* Owner side of the shell matching (hrec: the unpaired faces it received,
 * sorted; srec: the shells, sorted), then the cover tables on every rank.
 * Collective; st is agreed at every stage. */
static ins_status match_covers(const ins_part *pt, const face_rec *hrec, int64_t nh,
                               const face_rec *srec, int64_t ns) {
  ins_seva *s = pt->seva;
  const int p = pt->size;
  ins_status st = INS_OK;
  cov_rec *out = NULL, *recv = NULL, *sendb = NULL;
  face_rec *orph = NULL;
  int64_t nout = 0, cap = 0, no = 0, nrecv = 0;
  int *scount = ins_calloc((size_t)p * 2, sizeof(int));
  if (!scount) st = nomem_cov(pt);
  if (st == INS_OK && ns) {
    orph = ins_malloc((size_t)ns * sizeof *orph);
    if (!orph) st = nomem_cov(pt);
  }
  for (int64_t i = 0; i < ns && st == INS_OK; i++) {
    const face_rec *sr = &srec[i];
    int64_t k = key_lower(hrec, nh, sr->key), sh = -sr->slot - 1;
    if (k >= nh || cmp_key_only(&hrec[k], sr) != 0) {
      orph[no++] = *sr;
      continue;
    }
    for (; k < nh && cmp_key_only(&hrec[k], sr) == 0 && st == INS_OK; k++) {
      if (hrec[k].rank == sr->rank) continue; /* covered there already */
      st = ins_reserve(pt->err, (void **)&out, &cap, nout + 2, sizeof *out);
      if (st != INS_OK) break;
      out[nout++] = (cov_rec){0, hrec[k].slot, sr->rank, sh, hrec[k].rank};
      out[nout++] = (cov_rec){1, sh, hrec[k].rank, sh, sr->rank};
    }
  }
  st = orphan_lookup(pt, st, orph, no, &out, &nout, &cap);
  /* Kind-0 records of the orphan look-up are for this rank itself: they go
   * through the exchange like the others (dest = own rank). */
  if (st == INS_OK && nout) {
    sendb = ins_malloc((size_t)nout * sizeof *sendb);
    if (!sendb) st = nomem_cov(pt);
  }
  if (st == INS_OK) {
    int *fill = scount + p;
    for (int64_t i = 0; i < nout; i++) scount[out[i].dest]++;
    for (int r = 0, off = 0; r < p; r++) {
      fill[r] = off;
      off += scount[r];
    }
    for (int64_t i = 0; i < nout; i++) sendb[fill[out[i].dest]++] = out[i];
  } else if (scount) {
    memset(scount, 0, (size_t)p * sizeof(int));
  }
  if (!scount) { /* meets the others in alltoallv_bytes' first agreement */
    ins_free(out);
    ins_free(orph);
    return ins_comm_agree(pt->comm, pt->rank, pt->err, st, "partition shell matching");
  }
  st = alltoallv_bytes(pt, st, sendb, scount, (void **)&recv, &nrecv, sizeof *recv);
  ins_free(sendb);
  ins_free(out);
  ins_free(orph);
  ins_free(scount);
  if (st == INS_OK && nrecv) {
    qsort(recv, (size_t)nrecv, sizeof *recv, cmp_cov);
    int64_t n0 = 0;
    while (n0 < nrecv && recv[n0].kind == 0) n0++;
    /* covers: one entry per (peer, shell id); slots may repeat an entry */
    int32_t *slot = ins_malloc((size_t)(n0 > 0 ? n0 : 1) * sizeof *slot);
    int32_t *code = ins_malloc((size_t)(n0 > 0 ? n0 : 1) * sizeof *code);
    int64_t ne = 0, nent = 0, npe = 0, nse = 0, nsp = 0;
    for (int64_t i = 0; i < n0; i++) {
      nent += i == 0 || recv[i].peer != recv[i - 1].peer || recv[i].id != recv[i - 1].id;
      npe += i == 0 || recv[i].peer != recv[i - 1].peer;
    }
    for (int64_t i = n0; i < nrecv; i++) {
      const int nw = i == n0 || recv[i].peer != recv[i - 1].peer || recv[i].a != recv[i - 1].a;
      nse += nw;
      nsp += i == n0 || recv[i].peer != recv[i - 1].peer;
    }
    const size_t pe1 = (size_t)(npe > 0 ? npe : 1), sp1 = (size_t)(nsp > 0 ? nsp : 1);
    s->rcov_peer_rank = ins_malloc(pe1 * sizeof(int));
    s->rcov_peer_first = ins_malloc(pe1 * sizeof(int));
    s->rcov_peer_count = ins_malloc(pe1 * sizeof(int));
    s->rsend_shell = ins_malloc((size_t)(nse > 0 ? nse : 1) * sizeof(int32_t));
    s->rsend_peer_rank = ins_malloc(sp1 * sizeof(int));
    s->rsend_peer_first = ins_malloc(sp1 * sizeof(int));
    s->rsend_peer_count = ins_malloc(sp1 * sizeof(int));
    if (!slot || !code || !s->rcov_peer_rank || !s->rcov_peer_first || !s->rcov_peer_count ||
        !s->rsend_shell || !s->rsend_peer_rank || !s->rsend_peer_first || !s->rsend_peer_count) {
      st = nomem_cov(pt);
    } else {
      int64_t r = -1;
      for (int64_t i = 0; i < n0; i++) {
        if (i == 0 || recv[i].peer != recv[i - 1].peer || recv[i].id != recv[i - 1].id) {
          r++;
          if (i == 0 || recv[i].peer != recv[i - 1].peer) {
            s->rcov_peer_rank[s->n_rcov_peers] = (int)recv[i].peer;
            s->rcov_peer_first[s->n_rcov_peers] = (int)r;
            s->rcov_peer_count[s->n_rcov_peers] = 0;
            s->n_rcov_peers++;
          }
          s->rcov_peer_count[s->n_rcov_peers - 1]++;
        } else if (recv[i].a == recv[i - 1].a) {
          continue; /* the same cover twice */
        }
        slot[ne] = (int32_t)recv[i].a;
        code[ne++] = (int32_t)(-1 - r);
      }
      s->n_rcov = r + 1;
      for (int64_t i = n0; i < nrecv; i++) {
        if (i > n0 && recv[i].peer == recv[i - 1].peer && recv[i].a == recv[i - 1].a) continue;
        if (i == n0 || recv[i].peer != recv[i - 1].peer) {
          s->rsend_peer_rank[s->n_rsend_peers] = (int)recv[i].peer;
          s->rsend_peer_first[s->n_rsend_peers] = (int)s->n_rsend;
          s->rsend_peer_count[s->n_rsend_peers] = 0;
          s->n_rsend_peers++;
        }
        s->rsend_peer_count[s->n_rsend_peers - 1]++;
        s->rsend_shell[s->n_rsend++] = (int32_t)recv[i].a;
      }
      st = ins_seva_add_covers(pt->err, s, slot, code, ne);
    }
    ins_free(slot);
    ins_free(code);
  }
  ins_free(recv);
  return st;
}

/* The faces left unpaired on this rank and the shells to send along: a shell
 * lying on a face shared by two local hexes needs nobody else (no third hex
 * has that face; inner[shell] = 1), the others go to the owners too.  Their
 * count (with inner NULL: the faces only). */
static int64_t count_unpaired(const ins_seva *s, uint8_t *inner) {
  int64_t nb = 0, nsh = 0;
  for (int64_t i = 0; i < 6 * s->n_hex; i++) nb += s->nbr[i] == INS_NBR_BOUNDARY;
  if (inner) {
    for (int64_t i = 0; i < s->n_cover; i++)
      if (s->cover_shell[i] >= 0 && s->nbr[s->cover_slot[i]] >= 0) inner[s->cover_shell[i]] = 1;
    for (int64_t i = 0; i < s->n_shell; i++) nsh += !inner[i];
  }
  return nb + nsh;
}

/* Bucket the unpaired faces and the shells (slot -(shell + 1)) by owner rank
 * into send (scount records for each rank; tmp and fill are scratch of nb
 * records and p ints).  Returns the number of records (shells without a face
 * are left out). */
static int64_t bucket_by_owner(const ins_part *pt, const uint8_t *inner, int64_t nb,
                               face_rec *tmp, face_rec *send, int *scount, int *fill) {
  const ins_seva *s = pt->seva;
  const ins_mesh *m = pt->mesh;
  int p = pt->size;
  int64_t j = 0;
  for (int64_t i = 0; i < 6 * s->n_hex && j < nb; i++) {
    if (s->nbr[i] != INS_NBR_BOUNDARY) continue;
    face_key(m, i, tmp[j].key);
    tmp[j].slot = i;
    int owner = owner_of(tmp[j].key, p);
    scount[owner]++;
    tmp[j].rank = owner; /* reuse as the destination while bucketing */
    j++;
  }
  for (int64_t i = 0; i < s->n_shell; i++) {
    if (inner[i]) continue;
    if (shell_key(m, i, tmp[j].key) < 3) {
      nb--; /* no face */
      continue;
    }
    tmp[j].slot = -(i + 1);
    int owner = owner_of(tmp[j].key, p);
    scount[owner]++;
    tmp[j].rank = owner;
    j++;
  }
  int off = 0;
  for (int r = 0; r < p; r++) {
    fill[r] = off;
    off += scount[r];
  }
  for (int64_t i = 0; i < nb; i++) {
    int r = (int)tmp[i].rank;
    send[fill[r]] = tmp[i];
    send[fill[r]].rank = pt->rank;
    fill[r]++;
  }
  return nb;
}

/* What the face matching keeps between its phases. */
typedef struct face_match {
  int *scount, *fill;      /* p ints each */
  face_rec *recv, *srec;   /* the keys this rank owns: faces, and shells apart */
  int64_t nrecv, nsrec;
  pair_rec *psend, *precv; /* pair records made here (2 per pair), and received */
  int64_t npairs, nprecv;
} face_match;

/* Owner: set the shells apart and pair equal face keys coming from different
 * ranks (two records psend[2k], psend[2k+1] per pair).  Local. */
static ins_status pair_keys(const ins_part *pt, face_match *x) {
  ins_status st = INS_OK;
  x->npairs = 0;
  memset(x->scount, 0, (size_t)pt->size * sizeof(int));
  x->nsrec = 0;
  if (x->nrecv) {
    qsort(x->recv, (size_t)x->nrecv, sizeof *x->recv, cmp_face);
    x->psend = ins_malloc((size_t)x->nrecv * sizeof *x->psend);
    x->srec = ins_malloc((size_t)x->nrecv * sizeof *x->srec);
    if (!x->psend || !x->srec)
      st = INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory in partition face matching");
  }
  if (st == INS_OK) { /* shells apart; the faces stay in order */
    int64_t nh = 0;
    for (int64_t i = 0; i < x->nrecv; i++) {
      if (x->recv[i].slot < 0)
        x->srec[x->nsrec++] = x->recv[i];
      else
        x->recv[nh++] = x->recv[i];
    }
    x->nrecv = nh;
  }
  if (st == INS_OK) {
    for (int64_t i = 0; i + 1 < x->nrecv; i++) {
      face_rec *a = &x->recv[i], *b = &x->recv[i + 1];
      if (memcmp(a->key, b->key, sizeof a->key) != 0 || a->rank == b->rank) continue;
      int64_t pid = ((int64_t)pt->rank << 40) | x->npairs;
      x->psend[2 * x->npairs] = (pair_rec){a->slot, b->rank, pid};
      x->psend[2 * x->npairs + 1] = (pair_rec){b->slot, a->rank, pid};
      /* destinations: a->rank gets the first, b->rank the second */
      x->npairs++;
      i++; /* a key is paired once; further copies stay boundary */
    }
  }
  return st;
}

/* Re-bucket the pair records by destination rank (x->scount for each); NULL
 * with every count 0 when there is none or after a failure (*st). */
static pair_rec *bucket_pairs(const ins_part *pt, ins_status *st, face_match *x) {
  int p = pt->size;
  const pair_rec *psend = x->psend;
  int64_t npairs = x->npairs;
  pair_rec *pbuck = NULL;
  if (*st == INS_OK && npairs) {
    pbuck = ins_malloc((size_t)(2 * npairs) * sizeof *pbuck);
    if (!pbuck) *st = INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory in partition face matching");
  }
  if (*st == INS_OK && npairs) {
    for (int64_t k = 0; k < npairs; k++) {
      x->scount[psend[2 * k + 1].peer]++; /* record 2k goes to the rank of its partner's peer */
      x->scount[psend[2 * k].peer]++;
    }
    int off = 0;
    for (int r = 0; r < p; r++) {
      x->fill[r] = off;
      off += x->scount[r];
    }
    for (int64_t k = 0; k < npairs; k++) {
      /* record 2k is for the rank that is peer of record 2k+1, and vice versa */
      pbuck[x->fill[psend[2 * k + 1].peer]++] = psend[2 * k];
      pbuck[x->fill[psend[2 * k].peer]++] = psend[2 * k + 1];
    }
  } else {
    memset(x->scount, 0, (size_t)p * sizeof(int));
    x->npairs = 0;
  }
  return pbuck;
}

/* This rank's side of the pairs it received: its remote faces, by peer rank
 * (s->remote_*, s->peer_*), and those slots marked INS_NBR_REMOTE.  Local. */
static ins_status store_remote(const ins_part *pt, pair_rec *precv, int64_t nprecv) {
  ins_seva *s = pt->seva;
  qsort(precv, (size_t)nprecv, sizeof *precv, cmp_pair);
  s->n_remote = nprecv;
  int np = 0;
  for (int64_t k = 0; k < nprecv; k++)
    if (k == 0 || precv[k].peer != precv[k - 1].peer) np++;
  size_t n1 = (size_t)(nprecv > 0 ? nprecv : 1);
  s->remote_slot = ins_malloc(n1 * sizeof(int32_t));
  s->remote_rank = ins_malloc(n1 * sizeof(int32_t));
  s->remote_sorted = ins_malloc(n1 * sizeof(int32_t));
  size_t np1 = (size_t)(np > 0 ? np : 1);
  s->peer_rank = ins_malloc(np1 * sizeof(int));
  s->peer_first = ins_malloc(np1 * sizeof(int));
  s->peer_count = ins_malloc(np1 * sizeof(int));
  if (!s->remote_slot || !s->remote_rank || !s->remote_sorted || !s->peer_rank ||
      !s->peer_first || !s->peer_count)
    return INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory in partition face matching");
  s->n_peers = 0;
  for (int64_t k = 0; k < nprecv; k++) {
    s->remote_slot[k] = (int32_t)precv[k].slot;
    s->remote_rank[k] = (int32_t)precv[k].peer;
    s->remote_sorted[k] = (int32_t)k;
    s->nbr[precv[k].slot] = INS_NBR_REMOTE;
    if (k == 0 || precv[k].peer != precv[k - 1].peer) {
      s->peer_rank[s->n_peers] = (int)precv[k].peer;
      s->peer_first[s->n_peers] = (int)k;
      s->peer_count[s->n_peers] = 0;
      s->n_peers++;
    }
    s->peer_count[s->n_peers - 1]++;
  }
  g_slots = s->remote_slot;
  qsort(s->remote_sorted, (size_t)nprecv, sizeof(int32_t), cmp_by_slot);
  return INS_OK;
}

/* The owners' round shared by faces and planar edges: pair the keys, send
 * each pair record to the ranks holding its faces, store the remote
 * neighbours, agree.  Collective. */
static ins_status pair_round(const ins_part *pt, face_match *x, const char *phase) {
  ins_status st = pair_keys(pt, x);
  pair_rec *pbuck = bucket_pairs(pt, &st, x);
  st = alltoallv_bytes(pt, st, pbuck, x->scount, (void **)&x->precv, &x->nprecv,
                       sizeof(pair_rec));
  ins_free(pbuck);
  if (st == INS_OK) st = store_remote(pt, x->precv, x->nprecv);
  return ins_comm_agree(pt->comm, pt->rank, pt->err, st, phase);
}

static void face_match_free(face_match *x) {
  ins_free(x->srec);
  ins_free(x->scount);
  ins_free(x->fill);
  ins_free(x->recv);
  ins_free(x->psend);
  ins_free(x->precv);
}

/* Every rank reaches both all-to-all exchanges whatever happened locally: a
 * local failure is carried in `st` and sends nothing. */
static ins_status match_faces(const ins_part *pt) {
  ins_seva *s = pt->seva;
  int p = pt->size;
  if (p == 1) return INS_OK;
  ins_status st = INS_OK;
  uint8_t *inner = ins_calloc((size_t)(s->n_shell > 0 ? s->n_shell : 1), 1);
  int64_t nb = count_unpaired(s, inner);
  face_rec *send = ins_malloc((size_t)(nb > 0 ? nb : 1) * sizeof *send);
  face_match x = {0};
  x.scount = ins_calloc((size_t)p, sizeof(int));
  x.fill = ins_calloc((size_t)p, sizeof(int));
  face_rec *tmp = ins_malloc((size_t)(nb > 0 ? nb : 1) * sizeof *tmp);
  if (!send || !x.scount || !x.fill || !tmp || !inner)
    st = INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory in partition face matching");
  st = ins_comm_agree(pt->comm, pt->rank, pt->err, st, "partition face matching");
  if (st != INS_OK) {
    ins_free(tmp);
    goto out;
  }
  nb = bucket_by_owner(pt, inner, nb, tmp, send, x.scount, x.fill);
  ins_free(tmp);
  st = alltoallv_bytes(pt, st, send, x.scount, (void **)&x.recv, &x.nrecv, sizeof(face_rec));
  if (st != INS_OK) goto out;
  st = pair_round(pt, &x, "partition face matching");
  if (st == INS_OK) st = match_covers(pt, x.recv, x.nrecv, x.srec, x.nsrec);
out:
  ins_free(inner);
  ins_free(send);
  face_match_free(&x);
  return st;
}

/* ------------------------------------------------------------ planar edges
 * A planar mesh's quads are walked through their edges (kernels/planar.h:
 * slot 6 q + f, f = 0..3 the edge from node f to node f + 1).  An edge left
 * unpaired on this rank is keyed by its two global node ids and paired with
 * the same edge of another rank exactly as a hex face is (the same owners,
 * the same pair records), so a particle crossing it is handed over like one
 * crossing a partition face. */
static void edge_key(const ins_mesh *m, int64_t slot, int64_t key[4]) {
  int64_t q = slot / 6, local;
  int f = (int)(slot % 6);
  int b = ins_mesh_find_elem(m, INS_QUAD4, q, &local);
  int64_t a = ins_node_gid(m, ins_block_node(&m->blocks[b], local, f)),
          c = ins_node_gid(m, ins_block_node(&m->blocks[b], local, (f + 1) & 3));
  key[0] = a < c ? a : c;
  key[1] = a < c ? c : a;
  key[2] = key[3] = -1;
}

static ins_status match_edges(const ins_part *pt) {
  ins_seva *s = pt->seva;
  const int p = pt->size;
  ins_status st = INS_OK;
  int64_t nb = 0;
  for (int64_t i = 0; i < 6 * s->n_hex; i++) nb += i % 6 < 4 && s->nbr[i] == INS_NBR_BOUNDARY;
  face_rec *send = ins_malloc((size_t)(nb > 0 ? nb : 1) * sizeof *send);
  face_match x = {0};
  x.scount = ins_calloc((size_t)p, sizeof(int));
  x.fill = ins_calloc((size_t)p, sizeof(int));
  face_rec *tmp = ins_malloc((size_t)(nb > 0 ? nb : 1) * sizeof *tmp);
  if (!send || !x.scount || !x.fill || !tmp)
    st = INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory matching planar partition edges");
  st = ins_comm_agree(pt->comm, pt->rank, pt->err, st, "planar partition edge matching");
  if (st == INS_OK) {
    int64_t j = 0;
    for (int64_t i = 0; i < 6 * s->n_hex; i++) {
      if (i % 6 >= 4 || s->nbr[i] != INS_NBR_BOUNDARY) continue;
      edge_key(pt->mesh, i, tmp[j].key);
      tmp[j].slot = i;
      tmp[j].rank = owner_of(tmp[j].key, p);
      x.scount[tmp[j].rank]++;
      j++;
    }
    for (int r = 0, off = 0; r < p; r++) {
      x.fill[r] = off;
      off += x.scount[r];
    }
    for (int64_t i = 0; i < nb; i++) {
      const int r = (int)tmp[i].rank;
      send[x.fill[r]] = tmp[i];
      send[x.fill[r]].rank = pt->rank;
      x.fill[r]++;
    }
    st = alltoallv_bytes(pt, st, send, x.scount, (void **)&x.recv, &x.nrecv, sizeof(face_rec));
    if (st == INS_OK) {
      st = pair_round(pt, &x, "planar partition edge matching");
    }
  }
  ins_free(tmp);
  ins_free(send);
  face_match_free(&x);
  return st;
}

ins_status ins_seva_match_planar(const ins_part *pt) {
  if (pt->size == 1) return INS_OK;
  return match_edges(pt);
}

/* ------------------------------------------------------------ shared nodes
 * Nodes with the same global id on several ranks.  Candidates are the nodes
 * of faces left unpaired on this rank (a node whose elements are split over
 * ranks lies on such a face on every rank holding it) and of shells and
 * beams.  Each goes to an owner rank by a hash of its global id; the owner
 * tells every holder which other ranks hold it.  Each rank keeps, per peer,
 * the shared nodes in global-id order, so both sides of a pair list the same
 * nodes in the same order and messages carry values only. */
typedef struct {
  int64_t gid, rank, local;
} node_rec;

typedef struct {
  int64_t peer, gid, local;
} nshare_rec;

static int cmp_node_rec(const void *a, const void *b) {
  const node_rec *x = a, *y = b;
  if (x->gid != y->gid) return x->gid < y->gid ? -1 : 1;
  if (x->rank != y->rank) return x->rank < y->rank ? -1 : 1;
  return (x->local > y->local) - (x->local < y->local);
}

static int cmp_nshare(const void *a, const void *b) {
  const nshare_rec *x = a, *y = b;
  if (x->peer != y->peer) return x->peer < y->peer ? -1 : 1;
  if (x->gid != y->gid) return x->gid < y->gid ? -1 : 1;
  return (x->local > y->local) - (x->local < y->local);
}

static int cmp_i32(const void *a, const void *b) {
  int32_t x = *(const int32_t *)a, y = *(const int32_t *)b;
  return (x > y) - (x < y);
}

int64_t ins_shared_index(const ins_seva *s, int64_t node) {
  const int64_t lo = ins_lower_i32(s->shared_node, s->n_shared, node);
  return lo < s->n_shared && s->shared_node[lo] == node ? lo : -1;
}

static ins_status nomem_nodes(const ins_part *pt) {
  return INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory matching partition nodes");
}

/* Mark the nodes other ranks may hold too: those of faces left unpaired or
 * remote, of every non-hex element, and of faces under shells of other
 * ranks.  Returns their count. */
static int64_t mark_candidates(const ins_part *pt, uint8_t *mark) {
  const ins_seva *s = pt->seva;
  const ins_mesh *m = pt->mesh;
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    for (int64_t el = 0; el < b->n; el++) {
      if (b->type == INS_HEX8) {
        const int32_t *nb = s->nbr + 6 * (b->first + el);
        for (int f = 0; f < 6; f++)
          if (nb[f] == INS_NBR_BOUNDARY || nb[f] == INS_NBR_REMOTE)
            for (int j = 0; j < 4; j++) mark[ins_block_node(b, el, ins_hex_face[f][j])] = 1;
      } else {
        for (int j = 0; j < b->npe; j++) mark[ins_block_node(b, el, j)] = 1;
      }
    }
  }
  /* faces under shells of other ranks: their nodes are on those ranks too
   * (the face itself may be interior here) */
  for (int64_t i = 0; i < s->n_cover; i++) {
    if (s->cover_shell[i] >= 0) continue;
    int64_t local;
    const int b = ins_mesh_find_elem(m, INS_HEX8, s->cover_slot[i] / 6, &local);
    if (b < 0) continue;
    for (int j = 0; j < 4; j++)
      mark[ins_block_node(&m->blocks[b], local, ins_hex_face[s->cover_slot[i] % 6][j])] = 1;
  }
  int64_t nc = 0;
  for (int64_t i = 0; i < m->n_nodes; i++) nc += mark[i];
  return nc;
}

/* The marked nodes into send, bucketed by the owner of their global id
 * (scount records for each rank; fill is scratch). */
static void bucket_nodes(const ins_part *pt, const uint8_t *mark, node_rec *send, int *scount,
                         int *fill) {
  const ins_mesh *m = pt->mesh;
  const int p = pt->size;
  for (int64_t i = 0; i < m->n_nodes; i++)
    if (mark[i]) scount[mix((uint64_t)ins_node_gid(m, i) + 0x51ed27ull) % (uint64_t)p]++;
  for (int r = 0, off = 0; r < p; r++) {
    fill[r] = off;
    off += scount[r];
  }
  for (int64_t i = 0; i < m->n_nodes; i++)
    if (mark[i]) {
      const int64_t g = ins_node_gid(m, i);
      send[fill[mix((uint64_t)g + 0x51ed27ull) % (uint64_t)p]++] = (node_rec){g, pt->rank, i};
    }
}

/* Owner: every holder of a global id learns the other holders.  The records
 * for the holders (*ps, in the order of the groups) go into *pb bucketed by
 * destination rank (scount records for each; fill is scratch).  Local. */
static ins_status tell_holders(const ins_part *pt, node_rec *recv, int64_t nrecv, int *scount,
                               int *fill, nshare_rec **ps_out, nshare_rec **pb_out) {
  const int p = pt->size;
  ins_status st = INS_OK;
  int64_t nout = 0;
  nshare_rec *ps = NULL, *pb = NULL;
  memset(scount, 0, (size_t)p * sizeof(int));
  if (nrecv) {
    qsort(recv, (size_t)nrecv, sizeof *recv, cmp_node_rec);
    for (int64_t i = 0; i < nrecv;) {
      int64_t j = i, g = 0;
      for (; j < nrecv && recv[j].gid == recv[i].gid; j++) g += j == i || recv[j].rank != recv[j - 1].rank;
      nout += g * (g - 1);
      i = j;
    }
    ps = ins_malloc((size_t)(nout > 0 ? nout : 1) * sizeof *ps);
    if (!ps) st = nomem_nodes(pt);
  }
  *ps_out = ps;
  if (st == INS_OK && nout) {
    pb = ins_malloc((size_t)nout * sizeof *pb);
    if (!pb) st = nomem_nodes(pt);
  }
  *pb_out = pb;
  if (st == INS_OK && nout) {
    int64_t k = 0;
    for (int64_t i = 0; i < nrecv;) {
      int64_t j = i;
      while (j < nrecv && recv[j].gid == recv[i].gid) j++;
      for (int64_t a = i; a < j; a++) {
        if (a > i && recv[a].rank == recv[a - 1].rank) continue; /* one node per rank */
        for (int64_t b = i; b < j; b++) {
          if ((b > i && recv[b].rank == recv[b - 1].rank) || recv[b].rank == recv[a].rank) continue;
          ps[k++] = (nshare_rec){recv[b].rank, recv[a].gid, recv[a].local}; /* for rank a */
          scount[recv[a].rank]++;
        }
      }
      i = j;
    }
    /* bucket by destination (rank a), walking the groups in the same order */
    for (int r = 0, off = 0; r < p; r++) {
      fill[r] = off;
      off += scount[r];
    }
    k = 0;
    for (int64_t i = 0; i < nrecv;) {
      int64_t j = i;
      while (j < nrecv && recv[j].gid == recv[i].gid) j++;
      for (int64_t a = i; a < j; a++) {
        if (a > i && recv[a].rank == recv[a - 1].rank) continue;
        for (int64_t b = i; b < j; b++) {
          if ((b > i && recv[b].rank == recv[b - 1].rank) || recv[b].rank == recv[a].rank) continue;
          pb[fill[recv[a].rank]++] = ps[k++];
        }
      }
      i = j;
    }
  }
  return st;
}

/* This rank's shared nodes (sorted, distinct) and, per peer rank, the
 * entries it exchanges with it (s->shared_node, s->shent_idx, s->shpeer_*).
 * Local. */
static ins_status store_shared(const ins_part *pt, nshare_rec *pr, int64_t npr) {
  ins_seva *s = pt->seva;
  qsort(pr, (size_t)npr, sizeof *pr, cmp_nshare);
  int np = 0;
  for (int64_t k = 0; k < npr; k++) np += k == 0 || pr[k].peer != pr[k - 1].peer;
  const size_t n1 = (size_t)(npr > 0 ? npr : 1), np1 = (size_t)(np > 0 ? np : 1);
  s->shared_node = ins_malloc(n1 * sizeof(int32_t));
  s->shent_idx = ins_malloc(n1 * sizeof(int32_t));
  s->shpeer_rank = ins_malloc(np1 * sizeof(int));
  s->shpeer_first = ins_malloc(np1 * sizeof(int));
  s->shpeer_count = ins_malloc(np1 * sizeof(int));
  if (!s->shared_node || !s->shent_idx || !s->shpeer_rank || !s->shpeer_first ||
      !s->shpeer_count)
    return nomem_nodes(pt);
  for (int64_t k = 0; k < npr; k++) s->shared_node[k] = (int32_t)pr[k].local;
  qsort(s->shared_node, (size_t)npr, sizeof(int32_t), cmp_i32);
  int64_t nu = 0;
  for (int64_t k = 0; k < npr; k++)
    if (nu == 0 || s->shared_node[k] != s->shared_node[nu - 1]) s->shared_node[nu++] = s->shared_node[k];
  s->n_shared = nu;
  s->n_shent = npr;
  s->n_shpeers = 0;
  for (int64_t k = 0; k < npr; k++) {
    s->shent_idx[k] = (int32_t)ins_shared_index(s, pr[k].local);
    if (k == 0 || pr[k].peer != pr[k - 1].peer) {
      s->shpeer_rank[s->n_shpeers] = (int)pr[k].peer;
      s->shpeer_first[s->n_shpeers] = (int)k;
      s->shpeer_count[s->n_shpeers] = 0;
      s->n_shpeers++;
    }
    s->shpeer_count[s->n_shpeers - 1]++;
  }
  return INS_OK;
}

static ins_status match_nodes(const ins_part *pt, ins_status st) {
  const ins_mesh *m = pt->mesh;
  const int p = pt->size;
  uint8_t *mark = NULL;
  node_rec *send = NULL, *recv = NULL;
  nshare_rec *ps = NULL, *pr = NULL, *pb = NULL;
  int64_t nrecv = 0, npr = 0;
  int *scount = ins_calloc((size_t)p, sizeof(int)), *fill = ins_calloc((size_t)p, sizeof(int));
  if (st == INS_OK) {
    mark = ins_calloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1), 1);
    if (!mark || !scount || !fill) st = nomem_nodes(pt);
  }
  if (st == INS_OK) {
    int64_t nc = mark_candidates(pt, mark);
    send = ins_malloc((size_t)(nc > 0 ? nc : 1) * sizeof *send);
    if (!send) st = nomem_nodes(pt);
  }
  if (st == INS_OK) bucket_nodes(pt, mark, send, scount, fill);
  else if (scount) memset(scount, 0, (size_t)p * sizeof(int));
  ins_free(mark);
  if (!scount || !fill) { /* meets the others in the first agreement of alltoallv_bytes */
    if (st == INS_OK) st = nomem_nodes(pt);
    ins_free(scount);
    ins_free(fill);
    ins_free(send);
    return ins_comm_agree(pt->comm, pt->rank, pt->err, st, "partition node matching");
  }
  st = alltoallv_bytes(pt, st, send, scount, (void **)&recv, &nrecv, sizeof *recv);
  ins_free(send);
  send = NULL;
  if (st != INS_OK) { /* agreed: every rank stops here (a rank without scount is already out) */
    ins_free(scount);
    ins_free(fill);
    ins_free(recv);
    return st;
  }
  st = tell_holders(pt, recv, nrecv, scount, fill, &ps, &pb);
  if (st != INS_OK) memset(scount, 0, (size_t)p * sizeof(int));
  st = alltoallv_bytes(pt, st, pb, scount, (void **)&pr, &npr, sizeof *pr);
  ins_free(pb);
  if (st == INS_OK) st = store_shared(pt, pr, npr);
  ins_free(scount);
  ins_free(fill);
  ins_free(recv);
  ins_free(ps);
  ins_free(pr);
  return st;
}

ins_status ins_seva_match_remote(const ins_part *pt) {
  if (pt->size == 1) return INS_OK;
  return match_nodes(pt, match_faces(pt));
}

ins_status ins_shared_exchange(const ins_part *pt, ins_status local, const double *send, int k,
                               const uint8_t *sel, double *recv) {
  const ins_seva *s = pt->seva;
  if (pt->size == 1) return local;
  const int np = s->n_shpeers;
  /* entries exchanged per peer, packed */
  int64_t n = 0;
  int *cnt = NULL, *first = NULL;
  double *sb = NULL, *rb = NULL;
  MPI_Request *req = NULL;
  if (local == INS_OK && np) {
    cnt = ins_malloc((size_t)np * 2 * sizeof(int));
    req = ins_malloc((size_t)np * 2 * sizeof *req);
    if (cnt && req) {
      first = cnt + np;
      for (int i = 0; i < np; i++) {
        first[i] = (int)n;
        cnt[i] = 0;
        for (int e = s->shpeer_first[i]; e < s->shpeer_first[i] + s->shpeer_count[i]; e++)
          cnt[i] += !sel || sel[s->shent_idx[e]];
        n += cnt[i];
      }
      sb = ins_malloc((size_t)(n > 0 ? n : 1) * (size_t)k * sizeof *sb);
      rb = ins_malloc((size_t)(n > 0 ? n : 1) * (size_t)k * sizeof *rb);
    }
    if (!cnt || !req || !sb || !rb)
      local = INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory exchanging values at partition nodes");
  }
  /* Every rank learns whether all can go on before any message is posted. */
  int mine = local == INS_OK, all = 0;
  if (ins_mpi_allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, pt->comm) != MPI_SUCCESS) all = -1;
  ins_status st = INS_OK;
  if (all != 1) {
    if (!mine) st = local;
    else if (all < 0) st = INS_ERR(pt->err, INS_ERR_MPI, "MPI_Allreduce failed at partition nodes");
    else st = INS_ERR(pt->err, INS_ERR_REMOTE, "another rank could not exchange partition node values");
  } else if (np) {
    for (int i = 0, q = 0; i < np; i++)
      for (int e = s->shpeer_first[i]; e < s->shpeer_first[i] + s->shpeer_count[i]; e++) {
        const int32_t idx = s->shent_idx[e];
        if (sel && !sel[idx]) continue;
        for (int c = 0; c < k; c++) sb[(int64_t)q * k + c] = send ? send[(int64_t)idx * k + c] : 0.0;
        q++;
      }
    int ok = 1;
    for (int i = 0; i < np; i++) {
      ok &= ins_mpi_irecv(rb + (int64_t)first[i] * k, cnt[i] * k, MPI_DOUBLE, s->shpeer_rank[i], 7102,
                      pt->comm, &req[2 * i]) == MPI_SUCCESS;
      ok &= ins_mpi_isend(sb + (int64_t)first[i] * k, cnt[i] * k, MPI_DOUBLE, s->shpeer_rank[i], 7102,
                      pt->comm, &req[2 * i + 1]) == MPI_SUCCESS;
    }
    ok &= ins_mpi_waitall(2 * np, req, MPI_STATUSES_IGNORE) == MPI_SUCCESS;
    if (!ok) {
      st = INS_ERR(pt->err, INS_ERR_MPI, "MPI exchange of partition node values failed");
    } else if (recv) {
      for (int i = 0, q = 0; i < np; i++)
        for (int e = s->shpeer_first[i]; e < s->shpeer_first[i] + s->shpeer_count[i]; e++) {
          if (sel && !sel[s->shent_idx[e]]) continue;
          memcpy(recv + (int64_t)e * k, rb + (int64_t)q * k, (size_t)k * sizeof *recv);
          q++;
        }
    }
  }
  ins_free(cnt);
  ins_free(req);
  ins_free(sb);
  ins_free(rb);
  return st;
}

ins_status ins_shared_sum(const ins_part *pt, ins_status local, double *vals, int k) {
  const ins_seva *s = pt->seva;
  if (pt->size == 1) return local;
  double *recv = NULL;
  if (local == INS_OK) {
    recv = ins_malloc((size_t)(s->n_shent > 0 ? s->n_shent : 1) * (size_t)k * sizeof *recv);
    if (!recv)
      local = INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory summing values at partition nodes");
  }
  ins_status st = ins_shared_exchange(pt, local, vals, k, NULL, recv);
  if (st == INS_OK)
    for (int64_t e = 0; e < s->n_shent; e++)
      for (int c = 0; c < k; c++) vals[(int64_t)s->shent_idx[e] * k + c] += recv[e * k + c];
  ins_free(recv);
  return st;
}

ins_status ins_seva_exchange_remote(const ins_part *pt, const uint8_t *act, const uint8_t *shell_act,
                                   uint8_t *remote_act) {
  const ins_seva *s = pt->seva;
  if (pt->size == 1) return INS_OK;
  const int64_t n = s->n_remote, ns = s->n_rsend;
  const int nq = 2 * s->n_peers + s->n_rcov_peers + s->n_rsend_peers;
  uint8_t *sbuf = nq ? ins_malloc((size_t)(n + ns > 0 ? n + ns : 1)) : NULL;
  MPI_Request *req = nq ? ins_malloc((size_t)nq * sizeof *req) : NULL;
  /* Every rank learns whether all could allocate before any message is
   * posted: a rank that returned early would leave its peers waiting. */
  int mine = !nq || (sbuf && req), all = 0;
  if (ins_mpi_allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, pt->comm) != MPI_SUCCESS) all = -1;
  if (all != 1 || nq == 0) {
    ins_free(sbuf);
    ins_free(req);
    if (!mine) return INS_ERR(pt->err, INS_ERR_NOMEM, "out of memory exchanging partition activity");
    if (all < 0) return INS_ERR(pt->err, INS_ERR_MPI, "MPI_Allreduce failed exchanging partition activity");
    if (all == 0) return INS_ERR(pt->err, INS_ERR_REMOTE, "another rank could not exchange partition activity");
    return INS_OK;
  }
  for (int64_t k = 0; k < n; k++) sbuf[k] = act[s->remote_slot[k] / 6];
  for (int64_t k = 0; k < ns; k++) sbuf[n + k] = shell_act[s->rsend_shell[k]] != 0;
  int ok = 1, q = 0;
  for (int i = 0; i < s->n_peers; i++) {
    int f = s->peer_first[i], c = s->peer_count[i];
    ok &= ins_mpi_irecv(remote_act + f, c, MPI_BYTE, s->peer_rank[i], 7101, pt->comm, &req[q++]) ==
          MPI_SUCCESS;
    ok &= ins_mpi_isend(sbuf + f, c, MPI_BYTE, s->peer_rank[i], 7101, pt->comm, &req[q++]) ==
          MPI_SUCCESS;
  }
  /* shells lying on other ranks' faces: their activity one way */
  for (int i = 0; i < s->n_rcov_peers; i++)
    ok &= ins_mpi_irecv(remote_act + n + s->rcov_peer_first[i], s->rcov_peer_count[i], MPI_BYTE,
                    s->rcov_peer_rank[i], 7103, pt->comm, &req[q++]) == MPI_SUCCESS;
  for (int i = 0; i < s->n_rsend_peers; i++)
    ok &= ins_mpi_isend(sbuf + n + s->rsend_peer_first[i], s->rsend_peer_count[i], MPI_BYTE,
                    s->rsend_peer_rank[i], 7103, pt->comm, &req[q++]) == MPI_SUCCESS;
  ok &= ins_mpi_waitall(q, req, MPI_STATUSES_IGNORE) == MPI_SUCCESS;
  ins_free(sbuf);
  ins_free(req);
  if (!ok) return INS_ERR(pt->err, INS_ERR_MPI, "MPI point-to-point exchange of partition activity failed");
  return INS_OK;
}
