/* kernels/hex_index.h -- the hex index: hexes clustered along a Morton curve, with per-cluster bounds
 * and node lists, which the isosurface and cut-plane scans test instead of every hex. */
#ifndef INSITU_HEX_INDEX_H
#define INSITU_HEX_INDEX_H

#include "mesh.h"

/* Most threads a scan of the index uses. */
#define INS_ISO_MAX_THREADS 64

/* A per-mesh index of the hexes for the scan of the isosurface and cut-plane
 * kernels, built once (the connectivity cannot change after the commit) and
 * shared by every extract of a context.  The hexes of each block are put in
 * Morton order of their centres (at build time; any order is correct, this
 * one is fast) and grouped into clusters of at most 64 hexes with at most 256
 * distinct nodes.  A cluster lists its distinct nodes once (32-bit local
 * indices) and each hex its 8 nodes as one-byte positions in that list, so
 * the scan tests a cluster's ~125 nodes instead of its 512 node references
 * and skips it whole when they all lie on one side of every level; only the
 * hexes of mixed clusters are tested one by one.  The crossed hexes then come
 * in spatial order, so neighbouring hexes share their nodes' and vertices'
 * cache lines.  The clusters are split into a fixed number of chunks (a
 * function of the mesh only), cut in parallel and merged in order: the output
 * does not depend on the thread count.  Only the vertices of edges whose two
 * ends are on the seam between chunks are looked up when merging; the others
 * are appended as they are. */
/* Cluster sizes of the hex index: hexes per cluster, nodes per cluster. */
#define HEXIDX_CLU_HEX 64
#define HEXIDX_CLU_NODE 256
typedef struct ins_hexidx {
  int64_t n_hex;      /* hexes indexed (every hex8 block) */
  int64_t nclu;
  int64_t *clu_slot;  /* nclu + 1: cluster q holds slots clu_slot[q] .. clu_slot[q+1]-1 */
  int64_t *clu_node;  /* nclu + 1: its distinct nodes are node[clu_node[q] .. clu_node[q+1]-1] */
  int32_t *clu_block; /* the block of cluster q */
  uint32_t *node;     /* the clusters' node lists (local node indices) */
  int64_t node_cap;
  uint8_t *lnd;       /* 8 per slot: the hex's nodes as positions in its cluster's list */
  uint32_t *elem;     /* per slot: element index within the block */
  int nchunk;
  int64_t chunk[INS_ISO_MAX_THREADS + 1]; /* chunk c: clusters chunk[c] .. chunk[c+1]-1 */
  uint64_t *seam;     /* bit per node: referenced by hexes of two or more chunks (an edge
                         with an end off the seam lies in one chunk only) */
  int64_t bytes;      /* memory held */
  double seconds;     /* time the build took */
} ins_hexidx;

/* Build the index of m's hexes (coordinates: node positions for the order only). */
ins_status ins_hexidx_build(ins_err *e, const ins_mesh *m, ins_hexidx *ix);
void ins_hexidx_free(ins_hexidx *ix);

#endif
