/* kernels/hex_index.c -- the hex index: hexes clustered along a Morton curve,
 * with per-cluster bounds and node lists (see ins_hexidx in hex_index.h). */
#include "alloc.h"
#include "clock.h"
#include "hex_index.h"

#include <math.h>
#include <stdlib.h>
#ifdef _OPENMP
#include <omp.h>
#define OMP(x) _Pragma(#x)
#else
#define OMP(x)
#endif

/* ---------------------------------------------------------------- hex index */
/* See ins_hexidx in hex_index.h. */

#define HEXIDX_CHUNKS 32

void ins_hexidx_free(ins_hexidx *ix) {
  ins_free(ix->clu_slot);
  ins_free(ix->clu_node);
  ins_free(ix->clu_block);
  ins_free(ix->node);
  ins_free(ix->lnd);
  ins_free(ix->elem);
  ins_free(ix->seam);
  memset(ix, 0, sizeof *ix);
}

/* 10 bits spread to every third bit. */
static inline uint32_t spread3(uint32_t v) {
  v &= 0x3ff;
  v = (v | v << 16) & 0x030000ff;
  v = (v | v << 8) & 0x0300f00f;
  v = (v | v << 4) & 0x030c30c3;
  v = (v | v << 2) & 0x09249249;
  return v;
}

/* Stable sort of keys by their high 32 bits (LSD radix, 4 passes of 8 bits). */
static void sort_hi32(uint64_t *key, uint64_t *tmp, int64_t n) {
  for (int pass = 0; pass < 4; pass++) {
    int sh = 32 + 8 * pass;
    int64_t cnt[257] = {0};
    for (int64_t i = 0; i < n; i++) cnt[((key[i] >> sh) & 255) + 1]++;
    for (int d = 0; d < 256; d++) cnt[d + 1] += cnt[d];
    for (int64_t i = 0; i < n; i++) tmp[cnt[(key[i] >> sh) & 255]++] = key[i];
    uint64_t *t = key;
    key = tmp;
    tmp = t;
  }
  /* four passes: the sorted keys are back in the caller's `key` array */
}

/* The bounding box of the nodes (lo) and the scale of a 10-bit grid over it. */
static void node_grid(const ins_mesh *m, double lo[3], double sc[3]) {
  double lo0 = INFINITY, lo1 = INFINITY, lo2 = INFINITY, hi0 = -INFINITY, hi1 = -INFINITY,
         hi2 = -INFINITY;
  OMP(omp parallel for schedule(static) reduction(min : lo0, lo1, lo2) reduction(max : hi0, hi1, hi2))
  for (int64_t i = 0; i < m->n_nodes; i++) {
    double p[3];
    ins_node_xyz(m, i, p);
    lo0 = fmin(lo0, p[0]);
    lo1 = fmin(lo1, p[1]);
    lo2 = fmin(lo2, p[2]);
    hi0 = fmax(hi0, p[0]);
    hi1 = fmax(hi1, p[1]);
    hi2 = fmax(hi2, p[2]);
  }
  double hi[3] = {hi0, hi1, hi2};
  lo[0] = lo0;
  lo[1] = lo1;
  lo[2] = lo2;
  for (int d = 0; d < 3; d++) sc[d] = hi[d] > lo[d] ? 1023.999 / (hi[d] - lo[d]) : 0.0;
}

/* The hexes of block b in space-filling-curve order: key[r] = code << 32 | k. */
static void block_order(const ins_mesh *m, const ins_block *b, const double lo[3],
                        const double sc[3], uint64_t *key, uint64_t *tmp) {
  /* the hex's place: its first node (as good as the centre for an order,
   * and one random read per hex instead of eight) */
  OMP(omp parallel for schedule(static))
  for (int64_t k = 0; k < b->n; k++) {
    if (k + 16 < b->n) {
      int64_t ahead = ins_block_node(b, k + 16, 0);
      __builtin_prefetch((const char *)m->x.data + ahead * m->x.stride);
    }
    double c[3];
    ins_node_xyz(m, ins_block_node(b, k, 0), c);
    uint32_t q[3];
    for (int d = 0; d < 3; d++) {
      double u = (c[d] - lo[d]) * sc[d];
      q[d] = u > 0 && u < 1024 ? (uint32_t)u : 0; /* NaN or out of the box: corner */
    }
    uint64_t code = spread3(q[0]) | spread3(q[1]) << 1 | spread3(q[2]) << 2;
    key[k] = code << 32 | (uint64_t)k;
  }
  sort_hi32(key, tmp, b->n);
}

/* Where the clustering stands: the next hex slot, cluster and node entry. */
typedef struct clu_fill {
  int64_t slot, nclu, nnode;
  uint32_t *stamp; /* per node: the cluster number + 1 that last took it */
  uint8_t *pos;    /* per node: its place in that cluster */
} clu_fill;

/* Cut the hexes of block bi, in the order of key, into clusters of at most
 * HEXIDX_CLU_HEX hexes and HEXIDX_CLU_NODE distinct nodes. */
static ins_status cluster_block(ins_err *e, ins_hexidx *ix, const ins_block *b, int bi,
                                const uint64_t *key, clu_fill *cf) {
  ins_status st = INS_OK;
  uint32_t *stamp = cf->stamp;
  uint8_t *pos = cf->pos;
  int64_t slot = cf->slot, nclu = cf->nclu, nnode = cf->nnode;
  int64_t cnode = 0, chex = 0; /* the open cluster's nodes and hexes (chex 0: none open) */
  for (int64_t r = 0; r < b->n && st == INS_OK; r++) {
    int64_t k = (int64_t)(key[r] & 0xffffffffu), nd[8];
    if (r + 16 < b->n) /* random rows of the connectivity, and their nodes' marks */
      __builtin_prefetch((const char *)b->conn.data +
                         (int64_t)(key[r + 16] & 0xffffffffu) * 8 * b->conn.stride);
    if (r + 6 < b->n) {
      int64_t ahead[8];
      ins_hex_nodes(b, (int64_t)(key[r + 6] & 0xffffffffu), ahead);
      for (int j = 0; j < 8; j++) {
        __builtin_prefetch(&stamp[ahead[j]]);
        __builtin_prefetch(&pos[ahead[j]]);
      }
    }
    ins_hex_nodes(b, k, nd);
    int fresh = 0;
    for (int j = 0; j < 8; j++) {
      if (chex && stamp[nd[j]] == (uint32_t)nclu + 1) continue;
      bool dup = false;
      for (int i = 0; i < j && !dup; i++) dup = nd[i] == nd[j];
      fresh += !dup;
    }
    if (!chex || chex == HEXIDX_CLU_HEX || cnode + fresh > HEXIDX_CLU_NODE) {
      /* open cluster nclu + 1 (stamps hold the cluster number + 1) */
      if (chex) nclu++;
      ix->clu_slot[nclu] = slot;
      ix->clu_node[nclu] = nnode;
      ix->clu_block[nclu] = bi;
      cnode = chex = 0;
    }
    uint32_t mark = (uint32_t)nclu + 1;
    if (nnode + 8 > ix->node_cap &&
        (st = ins_reserve(e, (void **)&ix->node, &ix->node_cap, nnode + 8, sizeof *ix->node)))
      break;
    for (int j = 0; j < 8; j++) {
      if (stamp[nd[j]] != mark) {
        stamp[nd[j]] = mark;
        pos[nd[j]] = (uint8_t)cnode++;
        ix->node[nnode++] = (uint32_t)nd[j];
      }
      ix->lnd[8 * slot + j] = pos[nd[j]];
    }
    ix->elem[slot++] = (uint32_t)k;
    chex++;
  }
  if (chex) nclu++; /* close the block's last cluster */
  /* a new block starts a new cluster, and stamps of the next one differ */
  cf->slot = slot;
  cf->nclu = nclu;
  cf->nnode = nnode;
  return st;
}

/* Seam nodes: those referenced by more than one chunk (stamp, zeroed here,
 * holds the first chunk + 1 that references a node). */
static void mark_seams(ins_hexidx *ix, int nch, int64_t nnode, uint32_t *stamp, int64_t n_nodes) {
  memset(stamp, 0, (size_t)(n_nodes > 0 ? n_nodes : 1) * sizeof *stamp);
  for (int c = 0; c < nch; c++)
    for (int64_t i = ix->clu_node[ix->chunk[c]]; i < ix->clu_node[ix->chunk[c + 1]]; i++) {
      uint32_t v = ix->node[i];
      if (i + 16 < nnode) __builtin_prefetch(&stamp[ix->node[i + 16]]);
      if (!stamp[v])
        stamp[v] = (uint32_t)c + 1;
      else if (stamp[v] != (uint32_t)c + 1)
        ix->seam[v >> 6] |= 1ull << (v & 63);
    }
}

ins_status ins_hexidx_build(ins_err *e, const ins_mesh *m, ins_hexidx *ix) {
  double t0 = ins_now();
  ins_hexidx_free(ix);
  INS_CHECK(e, (uint64_t)m->n_nodes <= UINT32_MAX, INS_ERR_ARG,
            "hex index: more than 2^32 nodes on one rank (%lld)", (long long)m->n_nodes);
  int64_t nh = 0, maxn = 0;
  for (int bi = 0; bi < m->n_blocks; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->type != INS_HEX8) continue;
    INS_CHECK(e, (uint64_t)b->n <= UINT32_MAX, INS_ERR_ARG,
              "hex index: more than 2^32 hexes in block %d", b->id);
    nh += b->n;
    if (b->n > maxn) maxn = b->n;
  }
  double lo[3], sc[3];
  node_grid(m, lo, sc);
  /* upper bounds: a cluster has at least one hex, so at most nh clusters */
  uint64_t *key = ins_malloc((size_t)(maxn > 0 ? maxn : 1) * sizeof *key);
  uint64_t *tmp = ins_malloc((size_t)(maxn > 0 ? maxn : 1) * sizeof *tmp);
  uint32_t *stamp = ins_calloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1), sizeof *stamp);
  uint8_t *pos = ins_malloc((size_t)(m->n_nodes > 0 ? m->n_nodes : 1));
  ix->clu_slot = ins_malloc((size_t)(nh + 2) * sizeof *ix->clu_slot);
  ix->clu_node = ins_malloc((size_t)(nh + 2) * sizeof *ix->clu_node);
  ix->clu_block = ins_malloc((size_t)(nh + 1) * sizeof *ix->clu_block);
  ix->lnd = ins_malloc((size_t)(nh > 0 ? nh : 1) * 8);
  ix->elem = ins_malloc((size_t)(nh > 0 ? nh : 1) * sizeof *ix->elem);
  ins_status st = INS_OK;
  if (!key || !tmp || !stamp || !pos || !ix->clu_slot || !ix->clu_node || !ix->clu_block ||
      !ix->lnd || !ix->elem)
    st = INS_ERR(e, INS_ERR_NOMEM, "hex index: out of memory for %lld hexes", (long long)nh);
  clu_fill cf = {0, 0, 0, stamp, pos};
  for (int bi = 0; bi < m->n_blocks && st == INS_OK; bi++) {
    const ins_block *b = &m->blocks[bi];
    if (b->type != INS_HEX8 || b->n == 0) continue;
    block_order(m, b, lo, sc, key, tmp);
    st = cluster_block(e, ix, b, bi, key, &cf);
  }
  const int64_t slot = cf.slot, nclu = cf.nclu, nnode = cf.nnode;
  ins_free(key);
  ins_free(tmp);
  ins_free(pos);
  if (st != INS_OK) {
    ins_free(stamp);
    ins_hexidx_free(ix);
    return st;
  }
  ix->clu_slot[nclu] = slot;
  ix->clu_node[nclu] = nnode;
  int nch = (int)(nclu / 64);
  nch = nch < 1 ? 1 : nch > HEXIDX_CHUNKS ? HEXIDX_CHUNKS : nch;
  ix->nchunk = nch;
  for (int c = 0; c <= nch; c++) ix->chunk[c] = nclu * c / nch;
  /* seam nodes: stamp = first chunk + 1 that references the node */
  int64_t nw = (m->n_nodes + 63) / 64;
  ix->seam = ins_calloc((size_t)(nw > 0 ? nw : 1), sizeof *ix->seam);
  if (!ix->seam) {
    ins_free(stamp);
    ins_hexidx_free(ix);
    return INS_ERR(e, INS_ERR_NOMEM, "hex index: out of memory for %lld nodes",
                   (long long)m->n_nodes);
  }
  mark_seams(ix, nch, nnode, stamp, m->n_nodes);
  ins_free(stamp);
  if (nnode > 0 && nnode < ix->node_cap) { /* give back the growth slack */
    uint32_t *q = ins_realloc(ix->node, (size_t)nnode * sizeof *q);
    if (q) {
      ix->node = q;
      ix->node_cap = nnode;
    }
  }
  ix->n_hex = nh;
  ix->nclu = nclu;
  ix->bytes = (int64_t)((nclu + 1) * (2 * sizeof(int64_t) + sizeof(int32_t)) +
                        ix->node_cap * sizeof(uint32_t) + nh * (8 + sizeof(uint32_t)) +
                        nw * sizeof(uint64_t));
  ix->seconds = ins_now() - t0;
  return INS_OK;
}
