/*
 * seva.c -- SEVA face structures (Surface Extraction with Volumetric
 * Adaptivity, paper section 2 "Surface Extraction").
 *
 * First pass (once per mesh): every hex face gets a key made of its sorted
 * distinct node numbers; faces with equal keys are back-to-back pairs.  The
 * paper sorts the keys with an indexed heap sort, O(N log N).  Here the face
 * slots are distributed into one bucket per smallest node (a counting sort,
 * O(N)), and faces are matched inside each bucket, which holds only the few
 * faces around one node.  Buckets hold slot numbers only (4 bytes per face;
 * the rest of a key is recomputed from the connectivity when the bucket is
 * matched), because on large meshes the cost is memory traffic, and fresh
 * memory is the most expensive kind.  The master surface list is stored as
 * one partner slot per face slot (nbr), 24 bytes per hex.
 *
 * Second pass (every step): a face is drawn when its hex is active and the
 * other side is empty (no partner, or an inactive one, locally or on another
 * rank) and no active shell lies on it.  An activity change touches only the
 * faces of the changed elements and their partners.
 */
#include "alloc.h"
#include "clock.h"
#include "seva.h"

#include "pool.h"

#include <limits.h>
#include <stdatomic.h>
#include <stdlib.h>
#ifdef _OPENMP
#include <omp.h>
#endif

const int ins_hex_face[6][4] = {{0, 1, 5, 4}, {1, 2, 6, 5}, {2, 3, 7, 6},
                                {0, 4, 7, 3}, {0, 3, 2, 1}, {4, 5, 6, 7}};

/* Large scratch and face arrays are touched in random order: ask for
 * transparent huge pages (fewer TLB misses and page faults).  Only advice;
 * harmless where the allocator does not use fresh pages. */
static void *huge_malloc(size_t n) {
  void *q = ins_malloc(n);
  ins_advise_huge(q, n);
  return q;
}

/* Padding of the fourth key entry of a triangular face: sorts after any node. */
#define KEY_PAD INT32_MAX

/* Buckets up to this size are matched by direct comparison (larger ones are
 * sorted); the connectivity of the faces being matched is prefetched this
 * many faces ahead. */
enum { SMALL_BUCKET = 64, AHEAD = 64 };

/* A face in its bucket: the key without its smallest node (the bucket) and
 * the slot. */
typedef struct face_ent {
  int32_t k[3];
  int32_t slot;
} face_ent;

/* Temporary state of a build, freed whatever happens. */
typedef struct build_tmp {
  const ins_block **hb; /* hex blocks with elements, by first */
  int nhb;
  int32_t *start; /* n_nodes+1: bucket n is ent[start[n] .. start[n+1]) */
  int32_t *ent;   /* face slots grouped by smallest node */
  int64_t *cover; /* (slot << 32 | shell) pairs */
  int64_t n_cover, cover_cap;
  face_ent *big; /* keys of one long bucket */
  int64_t big_cap;
} build_tmp;

/* Branch-free compare-exchange: face nodes are in random order, so a branch
 * here would be mispredicted half of the time. */
#define CSWAP(a, b)                                                                                \
  do {                                                                                             \
    const int32_t lo_ = (a) < (b) ? (a) : (b), hi_ = (a) < (b) ? (b) : (a);                        \
    (a) = lo_;                                                                                     \
    (b) = hi_;                                                                                     \
  } while (0)

/* Sorted distinct nodes of a 4-node face into key[4] (key[3] = KEY_PAD for a
 * triangle).  Returns the number of distinct nodes. */
static inline int face_key(int32_t a, int32_t b, int32_t c, int32_t d, int32_t key[4]) {
  CSWAP(a, b);
  CSWAP(c, d);
  CSWAP(a, c);
  CSWAP(b, d);
  CSWAP(b, c);
  int n = 1;
  key[0] = a;
  key[n] = b;
  n += b != a;
  key[n] = c;
  n += c != b;
  key[n] = d;
  n += d != c;
  for (int i = n; i < 4; i++)
    key[i] = KEY_PAD;
  return n;
}

/* Node j of element e of block b, base removed. */
static inline int32_t conn_at(const ins_block *b, int64_t e, int j) {
  const int64_t i = e * b->npe + j;
  if (b->conn.type == INS_INT32 && b->conn.stride == 4)
    return ((const int32_t *)b->conn.data)[i] - b->base;
  if (b->conn.type == INS_INT64 && b->conn.stride == 8)
    return (int32_t)(((const int64_t *)b->conn.data)[i] - b->base);
  return (int32_t)ins_block_node(b, e, j);
}

static inline void load_nodes(const ins_block *b, int64_t e, int32_t *nd) {
  for (int j = 0; j < b->npe; j++)
    nd[j] = conn_at(b, e, j);
}

/* Hex block holding hex h (blocks sorted by first, none empty). */
static inline const ins_block *hex_block(const build_tmp *t, int64_t h, int64_t *local) {
  int lo = 0, hi = t->nhb - 1;
  while (lo < hi) {
    int mid = (lo + hi + 1) / 2;
    if (t->hb[mid]->first <= h)
      lo = mid;
    else
      hi = mid - 1;
  }
  *local = h - t->hb[lo]->first;
  return t->hb[lo];
}

static inline void slot_key(const build_tmp *t, int32_t slot, int32_t key[4]) {
  int64_t el;
  const ins_block *b = hex_block(t, slot / 6, &el);
  const int *fc = ins_hex_face[slot % 6];
  face_key(conn_at(b, el, fc[0]), conn_at(b, el, fc[1]), conn_at(b, el, fc[2]),
           conn_at(b, el, fc[3]), key);
}

static inline void slot_prefetch(const build_tmp *t, int32_t slot) {
  int64_t el;
  const ins_block *b = hex_block(t, slot / 6, &el);
  const char *row = (const char *)b->conn.data + el * b->npe * b->conn.stride;
  __builtin_prefetch(row);
  __builtin_prefetch(row + b->npe * b->conn.stride - 1); /* rows straddle cache lines */
}

static inline int ent_eq(const face_ent *x, const face_ent *y) {
  return ((x->k[0] ^ y->k[0]) | (x->k[1] ^ y->k[1]) | (x->k[2] ^ y->k[2])) == 0;
}

static int ent_qcmp(const void *a, const void *b) {
  const face_ent *x = a, *y = b;
  for (int i = 0; i < 3; i++)
    if (x->k[i] != y->k[i])
      return x->k[i] < y->k[i] ? -1 : 1;
  return (x->slot > y->slot) - (x->slot < y->slot);
}

/* Pair the faces of a run of n equal keys: the two smallest slots are
 * partners (so the result does not depend on the order of the bucket), the
 * others are duplicates and stay boundary.  Returns the number of those. */
static int64_t pair_run(int32_t *nbr, const face_ent *run, int64_t n) {
  int32_t a = INT32_MAX, b = INT32_MAX;
  for (int64_t i = 0; i < n; i++) {
    const int32_t sl = run[i].slot;
    nbr[sl] = INS_NBR_BOUNDARY;
    if (sl < a) {
      b = a;
      a = sl;
    } else if (sl < b) {
      b = sl;
    }
  }
  if (n < 2)
    return 0;
  nbr[a] = b;
  nbr[b] = a;
  return n - 2;
}

/* Match the faces of one bucket (keys filled in).  Small buckets (the usual
 * case: the faces around one node) by direct comparison, long ones sorted. */
static int64_t match_bucket(int32_t *nbr, face_ent *b, int64_t n) {
  int64_t dup = 0;
  if (n <= SMALL_BUCKET) {
    uint64_t done = 0;
    face_ent run[SMALL_BUCKET];
    for (int64_t i = 0; i < n; i++) {
      if (done >> i & 1)
        continue;
      int64_t r = 0;
      run[r++] = b[i];
      for (int64_t j = i + 1; j < n; j++)
        if (ent_eq(&b[i], &b[j])) {
          run[r++] = b[j];
          done |= (uint64_t)1 << j;
        }
      if (r == 1)
        nbr[b[i].slot] = INS_NBR_BOUNDARY;
      else
        dup += pair_run(nbr, run, r);
    }
    return dup;
  }
  qsort(b, (size_t)n, sizeof *b, ent_qcmp);
  for (int64_t i = 0; i < n;) {
    int64_t j = i + 1;
    while (j < n && ent_eq(&b[i], &b[j]))
      j++;
    dup += pair_run(nbr, b + i, j - i);
    i = j;
  }
  return dup;
}

static ins_status hex_blocks(ins_err *e, const ins_mesh *m, build_tmp *t) {
  t->hb = ins_malloc((size_t)(m->n_blocks > 0 ? m->n_blocks : 1) * sizeof *t->hb);
  INS_CHECK(e, t->hb, INS_ERR_NOMEM, "SEVA: no memory for the block table");
  int64_t next = 0;
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->type != INS_HEX8 || b->n == 0)
      continue;
    INS_CHECK(e, b->first == next && b->first + b->n <= m->n_hex, INS_ERR_INTERNAL,
              "SEVA: hex block %d numbered from %lld, expected %lld (of %lld hexes)", b->id,
              (long long)b->first, (long long)next, (long long)m->n_hex);
    next += b->n;
    t->hb[t->nhb++] = b;
  }
  INS_CHECK(e, next == m->n_hex, INS_ERR_INTERNAL, "SEVA: hex blocks hold %lld of %lld hexes",
            (long long)next, (long long)m->n_hex);
  return INS_OK;
}

static ins_status bad_node(ins_err *e, const ins_block *b, int64_t el, int64_t n_nodes) {
  for (int j = 0; j < b->npe; j++) {
    int64_t v = ins_block_node(b, el, j);
    if (v < 0 || v >= n_nodes)
      return INS_ERR(e, INS_ERR_MESH,
                     "block %d element %lld: node %lld out of range (%lld nodes, base %d)", b->id,
                     (long long)el, (long long)v + b->base, (long long)n_nodes, b->base);
  }
  return INS_ERR(e, INS_ERR_INTERNAL, "SEVA: block %d element %lld reported out of range", b->id,
                 (long long)el);
}

/* Whether a loop over n items is worth threads.  The passes that scatter into
 * shared buckets use atomics only when threaded. */
static int use_threads(int64_t n) {
#ifdef _OPENMP
  return n > 20000 && ins_threads_get() > 1;
#else
  (void)n;
  return 0;
#endif
}

/* First pass: the smallest node of every face slot, kept in nbr for now
 * (INS_NBR_DEGENERATE for a face with fewer than 3 distinct nodes), and the
 * size of every node's bucket. */
static ins_status count_faces(ins_err *e, const ins_mesh *m, ins_seva *s, build_tmp *t) {
  const int64_t nn = m->n_nodes;
  t->start = ins_calloc((size_t)nn + 1, sizeof *t->start);
  INS_CHECK(e, t->start, INS_ERR_NOMEM, "SEVA: no memory for %lld node buckets", (long long)nn);
  int32_t *cnt = t->start + 1, *nbr = s->nbr;
  for (int bi = 0; bi < t->nhb; bi++) {
    const ins_block *b = t->hb[bi];
    const int64_t nel = b->n, first = b->first;
    int64_t first_bad = INT64_MAX;
    const int par = use_threads(nel);
#ifdef _OPENMP
#pragma omp parallel for num_threads(ins_threads_get()) schedule(static) reduction(min : first_bad) if (par)
#endif
    for (int64_t el = 0; el < nel; el++) {
      int32_t nd[8], key[4];
      load_nodes(b, el, nd);
      int ok = 1;
      for (int j = 0; j < 8; j++)
        ok &= nd[j] >= 0 && nd[j] < nn;
      if (!ok) {
        if (el < first_bad)
          first_bad = el;
        continue;
      }
      int32_t *nb = nbr + 6 * (first + el);
      for (int f = 0; f < 6; f++) {
        const int *fc = ins_hex_face[f];
        if (face_key(nd[fc[0]], nd[fc[1]], nd[fc[2]], nd[fc[3]], key) < 3) {
          nb[f] = INS_NBR_DEGENERATE;
          continue;
        }
        nb[f] = key[0];
        if (par)
          __atomic_fetch_add(&cnt[key[0]], 1, __ATOMIC_RELAXED);
        else
          cnt[key[0]]++;
      }
    }
    if (first_bad != INT64_MAX)
      return bad_node(e, b, first_bad, nn);
  }
  return INS_OK;
}

/* Counting sort of the face slots by smallest node. */
static ins_status bucket_faces(ins_err *e, const ins_mesh *m, const ins_seva *s, build_tmp *t) {
  const int64_t nn = m->n_nodes, nslot = 6 * s->n_hex;
  /* exclusive prefix sums into start[1..nn]: start[n+1] is where bucket n
   * begins; the scatter advances it to where bucket n ends */
  int64_t run = 0;
  for (int64_t n = 1; n <= nn; n++) {
    int32_t c = t->start[n];
    t->start[n] = (int32_t)run;
    run += c;
  }
  t->ent = ins_malloc((size_t)(run > 0 ? run : 1) * sizeof *t->ent);
  INS_CHECK(e, t->ent, INS_ERR_NOMEM, "SEVA: no memory for %lld faces", (long long)run);
  int32_t *pos = t->start + 1;
  const int32_t *nbr = s->nbr;
  const int par = use_threads(nslot);
#ifdef _OPENMP
#pragma omp parallel for num_threads(ins_threads_get()) schedule(static) if (par)
#endif
  for (int64_t k = 0; k < nslot; k++) {
    const int32_t n = nbr[k];
    if (n < 0)
      continue;
    if (par)
      t->ent[__atomic_fetch_add(&pos[n], 1, __ATOMIC_RELAXED)] = (int32_t)k;
    else
      t->ent[pos[n]++] = (int32_t)k;
  }
  return INS_OK;
}

/* Find the hex faces every shell lies on. */
static ins_status match_shells(ins_err *e, const ins_mesh *m, build_tmp *t) {
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->type != INS_QUAD4)
      continue;
    INS_CHECK(e, b->first >= 0 && b->first + b->n <= m->n_shell, INS_ERR_INTERNAL,
              "SEVA: shell block %d numbered outside 0..%lld", b->id, (long long)m->n_shell);
    for (int64_t el = 0; el < b->n; el++) {
      int32_t nd[4], key[4], hk[4];
      load_nodes(b, el, nd);
      for (int j = 0; j < 4; j++)
        if (nd[j] < 0 || nd[j] >= m->n_nodes)
          return bad_node(e, b, el, m->n_nodes);
      if (face_key(nd[0], nd[1], nd[2], nd[3], key) < 3)
        continue;
      for (int32_t i = t->start[key[0]]; i < t->start[key[0] + 1]; i++) {
        const int32_t sl = t->ent[i];
        slot_key(t, sl, hk);
        if (hk[1] != key[1] || hk[2] != key[2] || hk[3] != key[3])
          continue;
        INS_TRY(
            ins_reserve(e, (void **)&t->cover, &t->cover_cap, t->n_cover + 1, sizeof *t->cover));
        t->cover[t->n_cover++] = ((int64_t)sl << 32) | (b->first + el);
      }
    }
  }
  return INS_OK;
}

static void fill_ent(const build_tmp *t, int32_t slot, face_ent *x) {
  int32_t key[4];
  slot_key(t, slot, key);
  x->k[0] = key[1];
  x->k[1] = key[2];
  x->k[2] = key[3];
  x->slot = slot;
}

/* Match the buckets of nodes lo..hi-1 (the long ones are left to
 * long_buckets()).  The keys are recomputed from the connectivity, whose rows
 * are prefetched a few faces ahead: reading them costs less than keeping the
 * keys in memory. */
static int64_t match_nodes(int32_t *nbr, const build_tmp *t, int64_t lo, int64_t hi) {
  face_ent ent[SMALL_BUCKET];
  int64_t dup = 0;
  const int32_t e0 = t->start[lo], e1 = t->start[hi];
  int32_t pf = e0;
  for (int64_t n = lo; n < hi; n++) {
    const int32_t b0 = t->start[n], cnt = t->start[n + 1] - b0;
    for (const int32_t want = b0 + cnt + AHEAD < e1 ? b0 + cnt + AHEAD : e1; pf < want; pf++)
      slot_prefetch(t, t->ent[pf]);
    if (cnt == 1) {
      nbr[t->ent[b0]] = INS_NBR_BOUNDARY;
      continue;
    }
    if (cnt == 0 || cnt > SMALL_BUCKET)
      continue;
    for (int32_t i = 0; i < cnt; i++)
      fill_ent(t, t->ent[b0 + i], &ent[i]);
    dup += match_bucket(nbr, ent, cnt);
  }
  return dup;
}

static ins_status long_buckets(ins_err *e, ins_seva *s, build_tmp *t, int64_t nn) {
  for (int64_t n = 0; n < nn; n++) {
    const int32_t b0 = t->start[n], cnt = t->start[n + 1] - b0;
    if (cnt <= SMALL_BUCKET)
      continue;
    INS_TRY(ins_reserve(e, (void **)&t->big, &t->big_cap, cnt, sizeof *t->big));
    for (int32_t i = 0; i < cnt; i++)
      fill_ent(t, t->ent[b0 + i], &t->big[i]);
    s->n_dup_faces += match_bucket(s->nbr, t->big, cnt);
  }
  return INS_OK;
}

static void match_all(ins_seva *s, const build_tmp *t, int64_t nn) {
  int64_t dup = 0;
  const int64_t chunk = 16384, nchunk = (nn + chunk - 1) / chunk;
#ifdef _OPENMP
#pragma omp parallel for num_threads(ins_threads_get()) schedule(dynamic, 1) reduction(+ : dup) if (use_threads(nn))
#endif
  for (int64_t c = 0; c < nchunk; c++) {
    const int64_t lo = c * chunk, hi = lo + chunk < nn ? lo + chunk : nn;
    dup += match_nodes(s->nbr, t, lo, hi);
  }
  s->n_dup_faces = dup;
}

static int cmp_cover_pair(const void *a, const void *b) {
  const int32_t *x = a, *y = b;
  if (x[0] != y[0])
    return x[0] < y[0] ? -1 : 1;
  return (x[1] > y[1]) - (x[1] < y[1]);
}

/* The covers from nc (slot, shell code) pairs (scratch, reordered): sorted by
 * slot into cover_slot/cover_shell, and cover_by_shell indexing them by shell
 * code.  Replaces the previous covers; on failure s is left as it was. */
static ins_status set_covers(ins_err *e, ins_seva *s, int32_t *pairs, int64_t nc) {
  int32_t *cs = ins_malloc((size_t)nc * sizeof *cs), *ch = ins_malloc((size_t)nc * sizeof *ch),
          *cb = ins_malloc((size_t)nc * sizeof *cb);
  if (!cs || !ch || !cb) {
    ins_free(cs);
    ins_free(ch);
    ins_free(cb);
    return INS_ERR(e, INS_ERR_NOMEM, "SEVA: no memory for %lld shell covers", (long long)nc);
  }
  qsort(pairs, (size_t)nc, 2 * sizeof *pairs, cmp_cover_pair);
  for (int64_t i = 0; i < nc; i++) {
    cs[i] = pairs[2 * i];
    ch[i] = pairs[2 * i + 1];
  }
  /* reuse the pairs to sort the indices by shell code */
  for (int64_t i = 0; i < nc; i++) {
    pairs[2 * i] = ch[i];
    pairs[2 * i + 1] = (int32_t)i;
  }
  qsort(pairs, (size_t)nc, 2 * sizeof *pairs, cmp_cover_pair);
  for (int64_t i = 0; i < nc; i++)
    cb[i] = pairs[2 * i + 1];
  ins_free(s->cover_slot);
  ins_free(s->cover_shell);
  ins_free(s->cover_by_shell);
  s->cover_slot = cs;
  s->cover_shell = ch;
  s->cover_by_shell = cb;
  s->n_cover = nc;
  return INS_OK;
}

/* The build's covers, t->cover[i] = slot << 32 | shell, turned into pairs in
 * place (each 8-byte entry becomes its own two int32). */
static ins_status store_covers(ins_err *e, ins_seva *s, build_tmp *t) {
  const int64_t nc = t->n_cover;
  if (nc == 0)
    return INS_OK;
  int32_t *pairs = (int32_t *)t->cover;
  for (int64_t i = 0; i < nc; i++) {
    const int64_t v = t->cover[i];
    pairs[2 * i] = (int32_t)(v >> 32);
    pairs[2 * i + 1] = (int32_t)(v & 0xffffffff);
  }
  return set_covers(e, s, pairs, nc);
}

/* ------------------------------------------------ radix build (fast path)
 *
 * The same face matching with the random memory traffic taken out.  Every
 * face (and shell) becomes a 16-byte record holding its whole key and its
 * slot: a = k1 << 32 | k2, b = k3 << (s + sb) | (k0 & low) << sb | slot, where
 * k0 < k1 < k2 < k3 are the sorted distinct nodes (k3 = pad for a triangle).
 * Pass 1 counts the records per top bucket (k0 >> s, about 2048 buckets) per
 * thread; pass 2 recomputes them from the connectivity (read in order both
 * times) and scatters them, each thread into its own ranges, so the writes go
 * to a few thousand streams instead of a million random places.  Pass 3
 * takes one top bucket at a time (a few tens of kB, in cache), sorts it by
 * the low bits of k0 with a counting sort and matches the faces of every
 * node with 64-bit compares.  Only the partner writes into nbr stay random.
 * Used when the packed key fits 128 bits (up to ~2^24 nodes per rank). */
#ifndef SEVA_TOP_BITS
#define SEVA_TOP_BITS 11
#endif
enum { TOP_BITS = SEVA_TOP_BITS };
int ins__seva_force_generic = 0;

typedef struct frec {
  uint64_t a, b;
} frec;

/* The elements are cut into chunks (pieces of one block); pass 1 counts the
 * records of every chunk per top bucket, so that pass 2 can write each chunk's
 * records to their own ranges whichever thread takes it: the layout (chunk
 * order, then element order) does not depend on the threads. */
typedef struct fchunk {
  int bi;          /* block */
  int64_t lo, hi;  /* its elements */
  int64_t bad;     /* first element with a node out of range, or -1 */
} fchunk;

typedef struct fplan {
  const ins_mesh *m;
  int32_t *nbr;
  int w, s, sb, nthr;
  uint64_t pad, low_mask, slot_mask;
  int64_t ntop, nhs;       /* top buckets; hex slots (6 n_hex; shells follow) */
  int64_t nch;             /* chunks */
  fchunk *ch;
  int64_t *off;            /* nch * ntop: per-chunk counts, then write positions */
  int64_t *top;            /* ntop + 1 */
  uint8_t *has_shell;      /* ntop */
  frec *rec;
  int64_t nrec, maxb;
  /* pass 3 */
  frec *tmp;               /* nthr * maxb */
  int32_t *cnt;            /* nthr * (2^s + 1) */
  atomic_llong dup;
} fplan;

static int bits_for(uint64_t n) { /* smallest w with 2^w > n */
  int w = 0;
  while (w < 63 && ((uint64_t)1 << w) <= n)
    w++;
  return w;
}

static inline void load8(const ins_block *b, int64_t el, int32_t nd[8]) {
  if (b->conn.type == INS_INT32 && b->conn.stride == 4) {
    const int32_t *c = (const int32_t *)b->conn.data + 8 * el;
    for (int j = 0; j < 8; j++)
      nd[j] = c[j] - b->base;
  } else if (b->conn.type == INS_INT64 && b->conn.stride == 8) {
    const int64_t *c = (const int64_t *)b->conn.data + 8 * el;
    for (int j = 0; j < 8; j++) {
      const int64_t v = c[j] - b->base;
      nd[j] = v < 0 || v > INT32_MAX ? -1 : (int32_t)v;
    }
  } else {
    for (int j = 0; j < 8; j++) {
      const int64_t v = ins_block_node(b, el, j);
      nd[j] = v < 0 || v > INT32_MAX ? -1 : (int32_t)v;
    }
  }
}

/* Record of a face with nodes a..d; returns the number of distinct nodes
 * (the record is made only for 3 or 4). */
static inline int make_rec(const fplan *p, int32_t a, int32_t b, int32_t c, int32_t d,
                           uint64_t slot, frec *r, int64_t *top) {
  int32_t key[4];
  const int n = face_key(a, b, c, d, key);
  const uint64_t k3 = n == 4 ? (uint64_t)key[3] : p->pad;
  *top = key[0] >> p->s;
  r->a = (uint64_t)key[1] << 32 | (uint32_t)key[2];
  r->b = k3 << (p->s + p->sb) | ((uint64_t)key[0] & p->low_mask) << p->sb | slot;
  return n;
}

/* Passes 1 (scatter = 0: count) and 2 (scatter = 1) over chunk c. */
static inline __attribute__((always_inline)) void fast_faces(fplan *p, int64_t c, int scatter) {
  const ins_mesh *m = p->m;
  int64_t *cnt = p->off + c * p->ntop;
  const int64_t nn = m->n_nodes;
  fchunk *ch = &p->ch[c];
  const ins_block *b = &m->blocks[ch->bi];
  const int64_t lo = ch->lo, hi = ch->hi;
  if (b->type == INS_HEX8) {
    int32_t *nb = p->nbr + 6 * b->first;
    for (int64_t el = lo; el < hi; el++) {
      int32_t nd[8];
      load8(b, el, nd);
      if (!scatter) {
        int ok = 1;
        for (int j = 0; j < 8; j++)
          ok &= nd[j] >= 0 && nd[j] < nn;
        if (!ok) { /* reported after the pass; pass 2 never runs then */
          if (ch->bad < 0) ch->bad = el;
          continue;
        }
      }
      for (int f = 0; f < 6; f++) {
        const int *fc = ins_hex_face[f];
        const int32_t a = nd[fc[0]], bb = nd[fc[1]], c = nd[fc[2]], d = nd[fc[3]];
        if (!scatter) { /* the bucket only: the smallest node, and whether a face at all */
          const int eq = (a == bb) + (a == c) + (a == d) + (bb == c) + (bb == d) + (c == d);
          if (eq >= 2) { /* fewer than 3 distinct nodes (as face_key counts them) */
            nb[6 * el + f] = INS_NBR_DEGENERATE;
            continue;
          }
          const int32_t lo1 = a < bb ? a : bb, lo2 = c < d ? c : d;
          cnt[(lo1 < lo2 ? lo1 : lo2) >> p->s]++;
          continue;
        }
        frec r;
        int64_t top;
        if (make_rec(p, a, bb, c, d, (uint64_t)(6 * (b->first + el) + f), &r, &top) < 3)
          continue; /* marked degenerate by pass 1 */
        p->rec[cnt[top]++] = r;
      }
    }
  } else {
    for (int64_t el = lo; el < hi; el++) {
      int32_t nd[4];
      int ok = 1;
      for (int j = 0; j < 4; j++) {
        const int64_t v = ins_block_node(b, el, j);
        nd[j] = v < 0 || v >= nn ? -1 : (int32_t)v;
        ok &= nd[j] >= 0;
      }
      if (!ok) {
        if (!scatter && ch->bad < 0) ch->bad = el;
        continue;
      }
      frec r;
      int64_t top;
      if (make_rec(p, nd[0], nd[1], nd[2], nd[3], (uint64_t)(p->nhs + b->first + el), &r, &top) <
          3)
        continue;
      if (scatter) {
        p->rec[cnt[top]++] = r;
      } else {
        cnt[top]++;
        __atomic_store_n(&p->has_shell[top], 1, __ATOMIC_RELAXED);
      }
    }
  }
}

static void fast_count_item(void *arg, int64_t c, int slot) {
  (void)slot;
  fast_faces(arg, c, 0);
}

static void fast_scatter_item(void *arg, int64_t c, int slot) {
  (void)slot;
  fast_faces(arg, c, 1);
}

static int frec_cmp(const void *x, const void *y) {
  const frec *a = x, *b = y;
  if (a->a != b->a)
    return a->a < b->a ? -1 : 1;
  return (a->b > b->b) - (a->b < b->b);
}

/* Cover entries found in buckets with shells (serial part). */
typedef struct cover_sink {
  ins_err *e;
  build_tmp *t;
  ins_status st;
} cover_sink;

/* A run of n records with the same key: the two smallest hex slots are
 * partners, further hex slots stay boundary (duplicates, counted); every shell
 * in the run covers every hex face of it. */
static int64_t fast_run(int32_t *nbr, const fplan *p, const frec *const *run, int n,
                        cover_sink *cs) {
  uint32_t a = UINT32_MAX, b = UINT32_MAX;
  int nh = 0, nsh = 0;
  for (int i = 0; i < n; i++) {
    const uint32_t sl = (uint32_t)(run[i]->b & p->slot_mask);
    if (sl >= (uint64_t)p->nhs) {
      nsh++;
      continue;
    }
    nh++;
    nbr[sl] = INS_NBR_BOUNDARY;
    if (sl < a) {
      b = a;
      a = sl;
    } else if (sl < b) {
      b = sl;
    }
  }
  if (nh >= 2) {
    nbr[a] = (int32_t)b;
    nbr[b] = (int32_t)a;
  }
  if (nsh && nh && cs && cs->st == INS_OK)
    for (int i = 0; i < n; i++) {
      const uint64_t si = run[i]->b & p->slot_mask;
      if (si < (uint64_t)p->nhs)
        continue;
      for (int j = 0; j < n; j++) {
        const uint64_t hj = run[j]->b & p->slot_mask;
        if (hj >= (uint64_t)p->nhs)
          continue;
        if ((cs->st = ins_reserve(cs->e, (void **)&cs->t->cover, &cs->t->cover_cap,
                                  cs->t->n_cover + 1, sizeof *cs->t->cover)) != INS_OK)
          return nh > 2 ? nh - 2 : 0;
        cs->t->cover[cs->t->n_cover++] = (int64_t)hj << 32 | (int64_t)(si - (uint64_t)p->nhs);
      }
    }
  return nh > 2 ? nh - 2 : 0;
}

static inline int frec_eq(const frec *x, const frec *y, int sb) {
  return ((x->a ^ y->a) | ((x->b ^ y->b) >> sb)) == 0;
}

/* The faces around one node. */
static int64_t fast_group(int32_t *nbr, const fplan *p, frec *g, int64_t n, cover_sink *cs) {
  const frec *run[SMALL_BUCKET];
  if (n == 1) {
    const uint64_t sl = g[0].b & p->slot_mask;
    if (sl < (uint64_t)p->nhs)
      nbr[sl] = INS_NBR_BOUNDARY;
    return 0;
  }
  int64_t dup = 0;
  if (n <= SMALL_BUCKET) {
    uint64_t done = 0;
    for (int64_t i = 0; i < n; i++) {
      if (done >> i & 1)
        continue;
      int r = 0;
      run[r++] = &g[i];
      for (int64_t j = i + 1; j < n; j++)
        if (frec_eq(&g[i], &g[j], p->sb)) {
          run[r++] = &g[j];
          done |= (uint64_t)1 << j;
        }
      dup += fast_run(nbr, p, run, r, cs);
    }
    return dup;
  }
  qsort(g, (size_t)n, sizeof *g, frec_cmp);
  for (int64_t i = 0; i < n;) {
    int64_t j = i + 1;
    while (j < n && frec_eq(&g[i], &g[j], p->sb))
      j++;
    /* runs longer than SMALL_BUCKET (a grossly duplicated face) go in pieces of
     * the same key; only the first piece pairs */
    for (int64_t k = i; k < j; k += SMALL_BUCKET) {
      const int r = (int)(j - k < SMALL_BUCKET ? j - k : SMALL_BUCKET);
      for (int q = 0; q < r; q++)
        run[q] = &g[k + q];
      if (k == i) {
        dup += fast_run(nbr, p, run, r, cs);
      } else {
        for (int q = 0; q < r; q++) {
          const uint64_t sl = run[q]->b & p->slot_mask;
          if (sl < (uint64_t)p->nhs) {
            nbr[sl] = INS_NBR_BOUNDARY;
            dup++;
          }
        }
      }
    }
    i = j;
  }
  return dup;
}

/* One top bucket: counting sort by the low bits of k0 into tmp, then match. */
static int64_t fast_bucket(int32_t *nbr, const fplan *p, int64_t k, frec *tmp, int32_t *cnt,
                           cover_sink *cs) {
  const frec *r = p->rec + p->top[k];
  const int64_t n = p->top[k + 1] - p->top[k];
  if (n == 0)
    return 0;
  const int64_t nl = (int64_t)1 << p->s;
  memset(cnt, 0, (size_t)(nl + 1) * sizeof *cnt);
  for (int64_t i = 0; i < n; i++)
    cnt[((r[i].b >> p->sb) & p->low_mask) + 1]++;
  for (int64_t i = 0; i < nl; i++)
    cnt[i + 1] += cnt[i];
  for (int64_t i = 0; i < n; i++) {
    /* the partner writes below go to random places: fetch their lines now,
     * many at a time, instead of one store miss after the other */
    const uint64_t sl = r[i].b & p->slot_mask;
    if (sl < (uint64_t)p->nhs)
      __builtin_prefetch(nbr + sl, 1, 1);
    tmp[cnt[(r[i].b >> p->sb) & p->low_mask]++] = r[i];
  }
  /* cnt[i] is now the end of group i */
  int64_t dup = 0, g0 = 0;
  for (int64_t i = 0; i < nl; i++) {
    const int64_t g1 = cnt[i];
    if (g1 > g0)
      dup += fast_group(nbr, p, tmp + g0, g1 - g0, cs);
    g0 = g1;
  }
  return dup;
}

/* Pass 3 over top buckets lo..hi-1 (those without shells: the others are
 * matched afterwards on the caller, which collects their covers). */
static void fast_match_range(void *arg, int64_t lo, int64_t hi, int slot) {
  fplan *p = arg;
  const int64_t nl1 = ((int64_t)1 << p->s) + 1;
  int64_t dup = 0;
  for (int64_t k = lo; k < hi; k++)
    if (!p->has_shell[k])
      dup += fast_bucket(p->nbr, p, k, p->tmp + (int64_t)slot * p->maxb, p->cnt + slot * nl1,
                         NULL);
  atomic_fetch_add_explicit(&p->dup, dup, memory_order_relaxed);
}

/* Returns INS_OK with *done = 0 when the keys do not fit (the caller then
 * uses the general path). */
static ins_status fast_build(ins_err *e, const ins_mesh *m, ins_seva *s, build_tmp *t,
                             int *done) {
  fplan p = {0};
  *done = 0;
  const int64_t nslot_all = 6 * m->n_hex + m->n_shell;
  p.w = bits_for((uint64_t)m->n_nodes);
  p.s = p.w > TOP_BITS ? p.w - TOP_BITS : 0;
  p.sb = bits_for((uint64_t)(nslot_all > 0 ? nslot_all - 1 : 0));
  if (p.w + p.s + p.sb > 64 || p.w > 31 || p.sb > 32)
    return INS_OK;
  p.pad = ((uint64_t)1 << p.w) - 1;
  p.low_mask = ((uint64_t)1 << p.s) - 1;
  p.slot_mask = ((uint64_t)1 << p.sb) - 1;
  p.ntop = (m->n_nodes >> p.s) + 1;
  p.nhs = 6 * m->n_hex;
  p.nthr = nslot_all > 20000 ? ins_threads_get() : 1;
  if (p.nthr > INS_POOL_MAX) p.nthr = INS_POOL_MAX;
  p.m = m;
  p.nbr = s->nbr;
  atomic_init(&p.dup, 0);
  ins_status st = INS_OK;
  /* chunks: about 16 per thread over the hex and shell elements */
  int64_t nel = 0;
  for (int bi = 0; bi < m->n_blocks; bi++)
    if (m->blocks[bi].type == INS_HEX8 || m->blocks[bi].type == INS_QUAD4)
      nel += m->blocks[bi].n;
  int64_t csz = nel / (16 * (int64_t)p.nthr) + 1;
  if (csz < 4096) csz = 4096;
  for (int pass = 0; pass < 2; pass++) {
    p.nch = 0;
    for (int bi = 0; bi < m->n_blocks; bi++) {
      const ins_block *b = &m->blocks[bi];
      if ((b->type != INS_HEX8 && b->type != INS_QUAD4) || b->n == 0)
        continue;
      for (int64_t lo = 0; lo < b->n; lo += csz) {
        if (pass)
          p.ch[p.nch] = (fchunk){bi, lo, lo + csz < b->n ? lo + csz : b->n, -1};
        p.nch++;
      }
    }
    if (!pass) {
      p.ch = ins_malloc((size_t)(p.nch > 0 ? p.nch : 1) * sizeof *p.ch);
      if (!p.ch) {
        st = INS_ERR(e, INS_ERR_NOMEM, "SEVA: no memory for %lld chunks", (long long)p.nch);
        goto out;
      }
    }
  }
  p.off = ins_calloc((size_t)((p.nch > 0 ? p.nch : 1) * p.ntop), sizeof *p.off);
  p.top = ins_malloc((size_t)(p.ntop + 1) * sizeof *p.top);
  p.has_shell = ins_calloc((size_t)p.ntop, 1);
  if (!p.off || !p.top || !p.has_shell) {
    st = INS_ERR(e, INS_ERR_NOMEM, "SEVA: no memory for %lld face buckets", (long long)p.ntop);
    goto out;
  }
  ins_pool_for(p.nthr, p.nch, fast_count_item, &p);
  for (int64_t c = 0; c < p.nch; c++)
    if (p.ch[c].bad >= 0) {
      st = bad_node(e, &m->blocks[p.ch[c].bi], p.ch[c].bad, m->n_nodes);
      goto out;
    }
  int64_t run = 0;
  for (int64_t k = 0; k < p.ntop; k++) {
    p.top[k] = run;
    for (int64_t c = 0; c < p.nch; c++) {
      const int64_t n = p.off[c * p.ntop + k];
      p.off[c * p.ntop + k] = run;
      run += n;
    }
    if (run - p.top[k] > p.maxb)
      p.maxb = run - p.top[k];
  }
  p.top[p.ntop] = run;
  p.nrec = run;
  p.rec = huge_malloc((size_t)(run > 0 ? run : 1) * sizeof *p.rec);
  p.tmp = ins_malloc((size_t)p.nthr * (size_t)(p.maxb > 0 ? p.maxb : 1) * sizeof *p.tmp);
  p.cnt = ins_malloc((size_t)p.nthr * (size_t)((1 << p.s) + 1) * sizeof *p.cnt);
  if (!p.rec || !p.tmp || !p.cnt) {
    st = INS_ERR(e, INS_ERR_NOMEM, "SEVA: no memory for %lld face records", (long long)run);
    goto out;
  }
  ins_pool_for(p.nthr, p.nch, fast_scatter_item, &p);
  ins_pool_range(p.nthr, p.ntop, 8, fast_match_range, &p);
  int64_t dup = atomic_load(&p.dup);
  cover_sink cs = {e, t, INS_OK};
  for (int64_t k = 0; k < p.ntop && cs.st == INS_OK; k++)
    if (p.has_shell[k])
      dup += fast_bucket(s->nbr, &p, k, p.tmp, p.cnt, &cs);
  st = cs.st;
  s->n_dup_faces = dup;
  *done = 1;
out:
  ins_free(p.off);
  ins_free(p.top);
  ins_free(p.has_shell);
  ins_free(p.rec);
  ins_free(p.tmp);
  ins_free(p.cnt);
  ins_free(p.ch);
  return st;
}

static ins_status seva_build(ins_err *e, const ins_mesh *m, ins_seva *s, build_tmp *t) {
  INS_CHECK(e, m->n_hex >= 0 && m->n_hex <= INT32_MAX / 6, INS_ERR_MESH,
            "SEVA: %lld hex elements exceed the face slot range (at most %d)", (long long)m->n_hex,
            INT32_MAX / 6);
  INS_CHECK(e, m->n_nodes >= 0 && m->n_nodes < INT32_MAX, INS_ERR_MESH,
            "SEVA: %lld nodes exceed the 32-bit node range", (long long)m->n_nodes);
  INS_CHECK(e, m->n_shell >= 0 && m->n_shell <= INT32_MAX, INS_ERR_MESH,
            "SEVA: %lld shell elements exceed the 32-bit range", (long long)m->n_shell);
  s->n_hex = m->n_hex;
  s->n_shell = m->n_shell;
  s->nbr = huge_malloc((size_t)(6 * m->n_hex > 0 ? 6 * m->n_hex : 1) * sizeof *s->nbr);
  INS_CHECK(e, s->nbr, INS_ERR_NOMEM, "SEVA: no memory for %lld face slots",
            (long long)(6 * m->n_hex));
  INS_TRY(hex_blocks(e, m, t));
  int done = 0;
  if (!ins__seva_force_generic)
    INS_TRY(fast_build(e, m, s, t, &done));
  if (done)
    return store_covers(e, s, t);
  INS_TRY(count_faces(e, m, s, t));
  INS_TRY(bucket_faces(e, m, s, t));
  INS_TRY(match_shells(e, m, t));
  match_all(s, t, m->n_nodes);
  INS_TRY(long_buckets(e, s, t, m->n_nodes));
  return store_covers(e, s, t);
}

ins_status ins_seva_build(ins_err *e, const ins_mesh *m, ins_seva *s) {
  memset(s, 0, sizeof *s);
  build_tmp t = {0};
  ins_status st = seva_build(e, m, s, &t);
  ins_free(t.hb);
  ins_free(t.start);
  ins_free(t.ent);
  ins_free(t.cover);
  ins_free(t.big);
  if (st != INS_OK)
    ins_seva_free(s);
  return st;
}

void ins_seva_free(ins_seva *s) {
  if (!s)
    return;
  ins_free(s->nbr);
  ins_free(s->cover_slot);
  ins_free(s->cover_shell);
  ins_free(s->cover_by_shell);
  ins_free(s->remote_slot);
  ins_free(s->remote_rank);
  ins_free(s->remote_sorted);
  ins_free(s->peer_rank);
  ins_free(s->peer_first);
  ins_free(s->peer_count);
  ins_free(s->rcov_peer_rank);
  ins_free(s->rcov_peer_first);
  ins_free(s->rcov_peer_count);
  ins_free(s->rsend_shell);
  ins_free(s->rsend_peer_rank);
  ins_free(s->rsend_peer_first);
  ins_free(s->rsend_peer_count);
  ins_free(s->shared_node);
  ins_free(s->shent_idx);
  ins_free(s->shpeer_rank);
  ins_free(s->shpeer_first);
  ins_free(s->shpeer_count);
  memset(s, 0, sizeof *s);
}

/* ---------------------------------------------------------------- state */

int64_t ins_seva_remote_index(const ins_seva *s, int64_t slot) {
  const int64_t lo = ins_lower_i32_by(s->remote_slot, s->remote_sorted, s->n_remote, slot);
  if (lo < s->n_remote && s->remote_slot[s->remote_sorted[lo]] == slot)
    return s->remote_sorted[lo];
  return -1;
}

/* First cover entry of a slot (cover_slot is sorted). */
static int64_t cover_first(const ins_seva *s, int32_t slot) {
  return ins_lower_i32(s->cover_slot, s->n_cover, slot);
}

/* Activity of cover entry i's shell: a local one, or one on another rank
 * (cover_shell = -(r + 1), its activity exchanged into remote_act). */
static inline int cover_active(const ins_seva *s, const ins_seva_state *st, int64_t i) {
  const int32_t c = s->cover_shell[i];
  return c >= 0 ? st->shell_act[c] != 0 : st->remote_act[s->n_remote - 1 - c] != 0;
}

static int covered_by_active_shell(const ins_seva *s, const ins_seva_state *st, int32_t slot) {
  for (int64_t i = cover_first(s, slot); i < s->n_cover && s->cover_slot[i] == slot; i++)
    if (cover_active(s, st, i))
      return 1;
  return 0;
}

static int slot_visible(const ins_seva *s, const ins_seva_state *st, int32_t slot) {
  const int32_t nb = s->nbr[slot];
  if (!st->act[slot / 6] || nb == INS_NBR_DEGENERATE)
    return 0;
  if (nb >= 0) {
    if (st->act[nb / 6])
      return 0;
  } else if (nb == INS_NBR_REMOTE) {
    int64_t k = ins_seva_remote_index(s, slot);
    if (k >= 0 && st->remote_act[k])
      return 0;
  }
  if (s->n_cover && covered_by_active_shell(s, st, slot))
    return 0;
  return 1;
}

/* Recompute one slot's bit, keeping n_visible. */
static void slot_refresh(const ins_seva *s, ins_seva_state *st, int32_t slot) {
  const int32_t h = slot / 6;
  const uint8_t bit = (uint8_t)(1u << (slot - 6 * h));
  const int now = slot_visible(s, st, slot), was = (st->vis[h] & bit) != 0;
  if (now == was)
    return;
  if (now) {
    st->vis[h] |= bit;
    st->n_visible++;
  } else {
    st->vis[h] &= (uint8_t)~bit;
    st->n_visible--;
  }
}

ins_status ins_seva_state_alloc(ins_err *e, const ins_seva *s, ins_seva_state *st) {
  memset(st, 0, sizeof *st);
  st->act = ins_malloc((size_t)(s->n_hex > 0 ? s->n_hex : 1));
  st->vis = ins_malloc((size_t)(s->n_hex > 0 ? s->n_hex : 1));
  st->shell_act = ins_malloc((size_t)(s->n_shell > 0 ? s->n_shell : 1));
  const int64_t nra = ins_seva_n_remote_act(s);
  st->remote_act = ins_malloc((size_t)(nra > 0 ? nra : 1));
  if (!st->act || !st->vis || !st->shell_act || !st->remote_act) {
    ins_seva_state_free(st);
    return INS_ERR(e, INS_ERR_NOMEM, "SEVA: no memory for the activity state of %lld hexes",
                   (long long)s->n_hex);
  }
  memset(st->act, 1, (size_t)s->n_hex);
  memset(st->vis, 0, (size_t)s->n_hex);
  memset(st->shell_act, 1, (size_t)s->n_shell);
  memset(st->remote_act, 1, (size_t)nra);
  return INS_OK;
}

ins_status ins_seva_state_init(ins_err *e, const ins_seva *s, ins_seva_state *st) {
  INS_TRY(ins_seva_state_alloc(e, s, st));
  ins_seva_state_full(s, st);
  return INS_OK;
}

typedef struct full_job {
  const ins_seva *s;
  ins_seva_state *st;
  atomic_llong nvis;
} full_job;

static void full_range(void *arg, int64_t lo, int64_t hi, int slot) {
  (void)slot;
  full_job *j = arg;
  const ins_seva *s = j->s;
  ins_seva_state *st = j->st;
  long long nvis = 0;
  for (int64_t h = lo; h < hi; h++) {
    uint8_t v = 0;
    if (st->act[h]) {
      const int32_t *nb = s->nbr + 6 * h;
      for (int f = 0; f < 6; f++) {
        int on;
        if (nb[f] == INS_NBR_BOUNDARY)
          on = !s->n_cover || !covered_by_active_shell(s, st, (int32_t)(6 * h + f));
        else if (nb[f] >= 0 && st->act[nb[f] / 6])
          on = 0;
        else
          on = slot_visible(s, st, (int32_t)(6 * h + f));
        if (on) {
          v |= (uint8_t)(1u << f);
          nvis++;
        }
      }
    }
    st->vis[h] = v;
  }
  atomic_fetch_add_explicit(&j->nvis, nvis, memory_order_relaxed);
}

void ins_seva_state_full(const ins_seva *s, ins_seva_state *st) {
  full_job j = {s, st, 0};
  ins_pool_range(ins_threads_get(), s->n_hex, 32768, full_range, &j);
  st->n_visible = atomic_load(&j.nvis);
}

/* Visibility byte of hex h from the current activity (what slot_refresh
 * gives for its six faces). */
static inline uint8_t hex_vis(const ins_seva *s, const ins_seva_state *st, int64_t h,
                              const int32_t *nb) {
  if (!st->act[h])
    return 0;
  uint8_t v = 0;
  for (int f = 0; f < 6; f++) {
    int on;
    if (nb[f] >= 0)
      on = !st->act[nb[f] / 6];
    else if (nb[f] == INS_NBR_BOUNDARY)
      on = 1;
    else
      on = slot_visible(s, st, (int32_t)(6 * h + f));
    if (on && s->n_cover && nb[f] != INS_NBR_DEGENERATE &&
        covered_by_active_shell(s, st, (int32_t)(6 * h + f)))
      on = 0;
    v |= (uint8_t)(on << f);
  }
  return v;
}

/* Pipeline distances (changed hexes ahead): the connectivity row of a changed
 * hex is fetched FAR ahead, the activity and visibility bytes of its partners
 * (found from that row) NEAR ahead. */
enum { UPD_FAR = 16, UPD_NEAR = 6 };

/* The changed hexes: each one's visibility byte is recomputed whole, and the
 * bit of every partner face.  A paired face's partner is paired back
 * (nbr[nbr[slot]] == slot), so the partner's bit is act[partner] && !act[h]
 * (unless a shell covers it) and the partner's (random, cold) nbr row need
 * not be read.  Every bit depends only on the final activity, so a face whose
 * two hexes both changed is simply computed twice with the same answer.
 * Serial: two threads measured slower (1.9 vs 1.0 ms for 10^4 changes on a
 * loaded 2-core machine), the work being a few thousand cache misses.
 * Returns the change of n_visible. */
static int64_t update_hexes(const ins_seva *s, ins_seva_state *st, const int64_t *hex,
                            int64_t nh) {
  const int32_t *nbr = s->nbr;
  const uint8_t *act = st->act;
  uint8_t *vis = st->vis;
  int64_t dv = 0;
  for (int64_t i = 0; i < nh; i++) {
    if (i + UPD_FAR < nh) {
      const int64_t hf = hex[i + UPD_FAR];
      __builtin_prefetch(nbr + 6 * hf);
      __builtin_prefetch(nbr + 6 * hf + 5);
      __builtin_prefetch(act + hf);
      __builtin_prefetch(vis + hf, 1);
    }
    if (i + UPD_NEAR < nh) {
      const int32_t *nn = nbr + 6 * hex[i + UPD_NEAR];
      for (int f = 0; f < 6; f++)
        if (nn[f] >= 0) {
          __builtin_prefetch(act + nn[f] / 6);
          __builtin_prefetch(vis + nn[f] / 6, 1);
        }
    }
    const int64_t h = hex[i];
    const int32_t *nb = nbr + 6 * h;
    const uint8_t v = hex_vis(s, st, h, nb);
    if (vis[h] != v) {
      dv += __builtin_popcount(v) - __builtin_popcount(vis[h]);
      vis[h] = v;
    }
    const int a = act[h] != 0;
    for (int f = 0; f < 6; f++) {
      const int32_t p = nb[f];
      if (p < 0)
        continue;
      const int32_t ph = p / 6;
      const uint8_t bit = (uint8_t)(1u << (p - 6 * ph));
      int on = act[ph] && !a;
      if (on && s->n_cover && covered_by_active_shell(s, st, p))
        on = 0;
      if (((vis[ph] & bit) != 0) == on)
        continue;
      vis[ph] ^= bit;
      dv += on ? 1 : -1;
    }
  }
  return dv;
}

/* Refresh the faces covered by shell code sh (a local shell index, or
 * -(r + 1) for remote cover entry r). */
static void refresh_covered(const ins_seva *s, ins_seva_state *st, int32_t sh) {
  int64_t lo = ins_lower_i32_by(s->cover_shell, s->cover_by_shell, s->n_cover, sh);
  for (; lo < s->n_cover && s->cover_shell[s->cover_by_shell[lo]] == sh; lo++)
    slot_refresh(s, st, s->cover_slot[s->cover_by_shell[lo]]);
}

void ins_seva_state_update(const ins_seva *s, ins_seva_state *st, const int64_t *hex, int64_t nh,
                           const int64_t *shell, int64_t ns) {
  st->n_visible += update_hexes(s, st, hex, nh);
  for (int64_t i = 0; i < ns; i++)
    refresh_covered(s, st, (int32_t)shell[i]);
}

void ins_seva_state_update_remote(const ins_seva *s, ins_seva_state *st, const int64_t *idx,
                                  int64_t n) {
  for (int64_t i = 0; i < n; i++) {
    if (idx[i] < s->n_remote)
      slot_refresh(s, st, s->remote_slot[idx[i]]);
    else
      refresh_covered(s, st, (int32_t)(-1 - (idx[i] - s->n_remote)));
  }
}

ins_status ins_seva_add_covers(ins_err *e, ins_seva *s, const int32_t *slot, const int32_t *code,
                               int64_t n) {
  if (n == 0)
    return INS_OK;
  const int64_t nc = s->n_cover + n;
  int32_t *pairs = ins_malloc((size_t)nc * 2 * sizeof *pairs);
  if (!pairs)
    return INS_ERR(e, INS_ERR_NOMEM, "SEVA: no memory for %lld shell covers", (long long)nc);
  for (int64_t i = 0; i < s->n_cover; i++) {
    pairs[2 * i] = s->cover_slot[i];
    pairs[2 * i + 1] = s->cover_shell[i];
  }
  for (int64_t i = 0; i < n; i++) {
    pairs[2 * (s->n_cover + i)] = slot[i];
    pairs[2 * (s->n_cover + i) + 1] = code[i];
  }
  ins_status st = set_covers(e, s, pairs, nc);
  ins_free(pairs);
  return st;
}

void ins_seva_state_free(ins_seva_state *st) {
  if (!st)
    return;
  ins_free(st->act);
  ins_free(st->shell_act);
  ins_free(st->remote_act);
  ins_free(st->vis);
  memset(st, 0, sizeof *st);
}

int ins_seva_face_count(const ins_seva *s, const ins_seva_state *st, int64_t slot) {
  const int32_t nb = s->nbr[slot];
  if (nb == INS_NBR_DEGENERATE)
    return 0;
  int c = st->act[slot / 6] != 0;
  if (nb >= 0) {
    c += st->act[nb / 6] != 0;
  } else if (nb == INS_NBR_REMOTE) {
    int64_t k = ins_seva_remote_index(s, (int32_t)slot);
    if (k >= 0)
      c += st->remote_act[k] != 0;
  }
  return c;
}
