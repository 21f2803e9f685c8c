/* Helpers of the hardening tests (test_hardening.c, test_partitions.c,
 * test_badinput.c, fuzz targets): a box of hexes with a quad4 shell skin on
 * its top, beam2 stiffeners along one edge, a bottom side set, nodal and
 * element fields and activity vectors, split in x-slabs over any number of
 * parts (parts beyond nx get no elements); a config enabling every extract
 * type and a scene; and per-extract global figures to compare runs.
 *
 * Structured numbering: node (i,j,k) has global id (k*(ny+1)+j)*(nx+1)+i, hex
 * (i,j,k) global id (k*ny+j)*nx+i+1, the shell over hex (i,j,nz-1) id
 * HM_SHELL0 + j*nx+i, the beam from node (i,0,0) id HM_BEAM0 + i.  Local
 * numbers follow first use over permuted elements. */
#ifndef INS_HARDEN_UTIL_H
#define INS_HARDEN_UTIL_H
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "context.h"
#include "testutil.h"

#define HM_SHELL0 1000000
#define HM_BEAM0 2000000

typedef struct hm {
  int nx, ny, nz;
  double lx, ly, lz;
  int64_t nn, nhex, nshell, nbeam, nside;
  double *xyz;
  int64_t *gid;
  int64_t *hconn, *hgid; /* 8 per hex, 0-based */
  uint8_t *hact;
  int32_t *sconn, *sgid, *sact; /* 4 per shell, 1-based */
  int64_t *bconn, *bgid;        /* 2 per beam */
  int64_t *side;                /* (hex, face 4) of the bottom layer */
  double *p, *vel;              /* nodal: p = x + 0.1 y, rotating velocity */
  float *strain;                /* per hex */
  int hblk, sblk, bblk;
} hm;

static inline int64_t hm_node_gid(const hm *m, int i, int j, int k) {
  return ((int64_t)k * (m->ny + 1) + j) * (m->nx + 1) + i;
}

/* Mesh of part `part` of `parts` (x-slabs of columns nx*part/parts ..). */
static inline void hm_make(hm *m, int nx, int ny, int nz, int parts, int part, unsigned seed) {
  memset(m, 0, sizeof *m);
  m->nx = nx, m->ny = ny, m->nz = nz;
  m->lx = 2.0, m->ly = 1.5, m->lz = 1.0;
  /* part >= parts: an empty part */
  int lo = part < parts ? nx * part / parts : nx, hi = part < parts ? nx * (part + 1) / parts : nx;
  int64_t nodes_all = (int64_t)(nx + 1) * (ny + 1) * (nz + 1);
  int64_t *g2l = malloc((size_t)nodes_all * sizeof *g2l);
  for (int64_t i = 0; i < nodes_all; i++) g2l[i] = -1;
  int64_t cap = (int64_t)(hi - lo) * ny * nz;
  m->xyz = malloc((size_t)(3 * nodes_all + 3) * sizeof(double));
  m->gid = malloc((size_t)(nodes_all + 1) * sizeof(int64_t));
  m->hconn = malloc((size_t)(8 * cap + 8) * sizeof(int64_t));
  m->hgid = malloc((size_t)(cap + 1) * sizeof(int64_t));
  m->hact = malloc((size_t)(cap + 1));
  m->strain = malloc((size_t)(cap + 1) * sizeof(float));
  m->side = malloc((size_t)(2 * cap + 2) * sizeof(int64_t));
  m->sconn = malloc((size_t)(4 * (hi - lo) * ny + 4) * sizeof(int32_t));
  m->sgid = malloc((size_t)((hi - lo) * ny + 1) * sizeof(int32_t));
  m->sact = malloc((size_t)((hi - lo) * ny + 1) * sizeof(int32_t));
  m->bconn = malloc((size_t)(2 * (hi - lo) + 2) * sizeof(int64_t));
  m->bgid = malloc((size_t)((hi - lo) + 1) * sizeof(int64_t));
  /* Elements of the slab in a random order. */
  int64_t *order = malloc((size_t)(cap + 1) * sizeof *order);
  for (int64_t e = 0; e < cap; e++) order[e] = e;
  uint64_t rs = seed;
  if (seed)
    for (int64_t e = cap - 1; e > 0; e--) {
      int64_t r = (int64_t)(tu_rand(&rs) % (uint64_t)(e + 1)), t = order[e];
      order[e] = order[r];
      order[r] = t;
    }
  for (int64_t q = 0; q < cap; q++) {
    int64_t s = order[q];
    int i = lo + (int)(s % (hi - lo)), j = (int)(s / (hi - lo) % ny), k = (int)(s / (hi - lo) / ny);
    int64_t *c = m->hconn + 8 * m->nhex;
    static const int off[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                  {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    for (int v = 0; v < 8; v++) {
      int64_t g = hm_node_gid(m, i + off[v][0], j + off[v][1], k + off[v][2]);
      if (g2l[g] < 0) {
        g2l[g] = m->nn;
        m->xyz[3 * m->nn] = m->lx * (i + off[v][0]) / nx;
        m->xyz[3 * m->nn + 1] = m->ly * (j + off[v][1]) / ny;
        m->xyz[3 * m->nn + 2] = m->lz * (k + off[v][2]) / nz;
        m->gid[m->nn++] = g;
      }
      c[v] = g2l[g];
    }
    m->hgid[m->nhex] = ((int64_t)k * ny + j) * nx + i + 1;
    m->hact[m->nhex] = 1;
    m->strain[m->nhex] = 0.01f * (float)(i + j + k);
    if (k == 0) {
      m->side[2 * m->nside] = m->nhex;
      m->side[2 * m->nside + 1] = 4;
      m->nside++;
    }
    if (k == nz - 1) {
      for (int v = 0; v < 4; v++) m->sconn[4 * m->nshell + v] = (int32_t)c[4 + v] + 1;
      m->sgid[m->nshell] = HM_SHELL0 + j * nx + i;
      m->sact[m->nshell] = 1;
      m->nshell++;
    }
    if (j == 0 && k == 0) {
      m->bconn[2 * m->nbeam] = c[0];
      m->bconn[2 * m->nbeam + 1] = c[1];
      m->bgid[m->nbeam] = HM_BEAM0 + i;
      m->nbeam++;
    }    m->nhex++;
  }
  m->p = malloc((size_t)(m->nn + 1) * sizeof(double));
  m->vel = malloc((size_t)(3 * m->nn + 3) * sizeof(double));
  for (int64_t n = 0; n < m->nn; n++) {
    const double *x = m->xyz + 3 * n;
    m->p[n] = x[0] + 0.1 * x[1];
    m->vel[3 * n] = -(x[1] - 0.75);
    m->vel[3 * n + 1] = x[0] - 1.0;
    m->vel[3 * n + 2] = 0.1;
  }
  free(order);
  free(g2l);
}

static inline void hm_free(hm *m) {
  free(m->xyz), free(m->gid), free(m->hconn), free(m->hgid), free(m->hact), free(m->strain);
  free(m->side), free(m->sconn), free(m->sgid), free(m->sact), free(m->bconn), free(m->bgid);
  free(m->p), free(m->vel);
  memset(m, 0, sizeof *m);
}

/* Describe the mesh and fields to a context; the first failing status. */
static inline ins_status hm_describe(ins_context ctx, hm *m) {
  ins_status st;
#define HM_TRY(x)                                                                                  \
  do {                                                                                             \
    if ((st = (x)) != INS_OK) return st;                                                           \
  } while (0)
  HM_TRY(ins_mesh_set_coords(ctx, m->nn, INS_FLOAT64, m->xyz));
  HM_TRY(ins_mesh_set_global_node_ids(ctx, INS_INT64, m->gid));
  HM_TRY(ins_mesh_add_block(ctx, 1, INS_HEX8, m->nhex, INS_INT64, m->hconn, 0, &m->hblk));
  HM_TRY(ins_block_set_global_elem_ids(ctx, m->hblk, INS_INT64, m->hgid));
  HM_TRY(ins_block_set_activity(ctx, m->hblk, INS_UINT8, m->hact));
  HM_TRY(ins_mesh_add_block(ctx, 2, INS_QUAD4, m->nshell, INS_INT32, m->sconn, 1, &m->sblk));
  HM_TRY(ins_block_set_global_elem_ids(ctx, m->sblk, INS_INT32, m->sgid));
  HM_TRY(ins_block_set_activity(ctx, m->sblk, INS_INT32, m->sact));
  HM_TRY(ins_mesh_add_block(ctx, 3, INS_BEAM2, m->nbeam, INS_INT64, m->bconn, 0, &m->bblk));
  HM_TRY(ins_block_set_global_elem_ids(ctx, m->bblk, INS_INT64, m->bgid));
  HM_TRY(ins_mesh_add_side_set(ctx, "bottom", m->hblk, m->nside, m->side));
  HM_TRY(ins_field_nodal(ctx, "p", INS_SCALAR, INS_FLOAT64, m->p));
  HM_TRY(ins_field_nodal(ctx, "velocity", INS_VECTOR, INS_FLOAT64, m->vel));
  HM_TRY(ins_field_element(ctx, "strain", m->hblk, INS_SCALAR, INS_FLOAT32, m->strain));
#undef HM_TRY
  return INS_OK;
}

/* Element failures of step s: a pattern over global ids, the same at any
 * partition (a hex fails when its id is 0 mod 7 shifted by s, shells over
 * failed hexes fail too). */
static inline void hm_activity(hm *m, int64_t s) {
  for (int64_t e = 0; e < m->nhex; e++) m->hact[e] = (uint8_t)((m->hgid[e] + s) % 7 != 0);
  for (int64_t e = 0; e < m->nshell; e++) m->sact[e] = (m->sgid[e] + s) % 5 != 0;
}

/* Every extract type, a scene with a PNG recorder.  `extra` is appended to the
 * extracts map (may be ""). */
static inline void hm_config_ext(char *buf, size_t n, const char *dir, int max_failures,
                                 bool scene, const char *iso_values, const char *thr_range) {
  snprintf(buf, n,
           "output: {dir: %s, every: 1, max_failures: %d, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p, velocity, strain]}\n"
           "  iso: {type: isosurface, field: p, values: %s, fields: [velocity]}\n"
           "  cut: {type: cutplane, point: [1.0, 0.7, 0.5], normal: [0, 1, 0.2], fields: [p]}\n"
           "  thr: {type: threshold, field: p, range: %s, fields: [strain]}\n"
           "  edges: {type: edges}\n"
           "  ref: {type: reference, side_set: bottom}\n"
           "  mat: {type: reference, block: [2]}\n"
           "  grid: {type: vector_grid, vector: velocity, fields: [p],\n"
           "         box: {min: [0.1, 0.1, 0.1], max: [1.9, 1.4, 0.9]}, dims: [3, 3, 2]}\n"
           "  trace:\n"
           "    type: particles\n"
           "    seeds: {line: {from: [0.3, 0.2, 0.3], to: [1.7, 1.3, 0.6], count: 4}}\n"
           "    release_every: 0.3\n"
           "    releases: 4\n"
           "    max_points: 30\n"
           "    fields: [p]\n"
           "  stream:\n"
           "    type: particles\n"
           "    mode: streamlines\n"
           "    seeds: {points: [[0.5, 0.5, 0.5], [1.5, 1.0, 0.2]]}\n"
           "    step: 0.1\n"
           "    max_steps: 20\n"
           "  probe: {type: probes, fields: [p], points: [[1.0, 0.7, 0.5]], nodes: [3]}\n"
           "%s",
           dir, max_failures, iso_values, thr_range,
           scene ? "scenes:\n"
                   "  view:\n"
                   "    extracts: [skin, iso, cut]\n"
                   "    color_by: {field: p}\n"
                   "    image: {width: 24, height: 16}\n"
                   "    recorder: {type: png, path: 'view_%04d.png'}\n"
                 : "");
}

static inline void hm_config(char *buf, size_t n, const char *dir, int max_failures,
                             bool scene) {
  hm_config_ext(buf, n, dir, max_failures, scene, "[0.77, 1.3]", "[0.5, 1.2]");
}

/* Global figures of one extract's geometry over comm. */
typedef struct hm_figs {
  double verts, lines, polys, area, length;
} hm_figs;

static inline hm_figs hm_figures(const ins_polydata *pd, MPI_Comm comm) {
  double len = 0.0;
  for (int64_t c = 0; c < pd->nlines; c++)
    for (int64_t k = pd->line_off[c]; k + 1 < pd->line_off[c + 1]; k++) {
      const double *a = pd->pts + 3 * pd->line_conn[k], *b = pd->pts + 3 * pd->line_conn[k + 1];
      len += sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                  (a[2] - b[2]) * (a[2] - b[2]));
    }
  double loc[5] = {(double)pd->nverts, (double)pd->nlines, (double)pd->npolys, ins_pd_area(pd),
                   len},
         g[5];
  MPI_Allreduce(loc, g, 5, MPI_DOUBLE, MPI_SUM, comm);
  return (hm_figs){g[0], g[1], g[2], g[3], g[4]};
}

static inline bool hm_figs_equal(hm_figs a, hm_figs b) {
  double ta = 1e-9 * (1.0 + fabs(a.area)), tl = 1e-9 * (1.0 + fabs(a.length));
  return a.verts == b.verts && a.lines == b.lines && a.polys == b.polys &&
         fabs(a.area - b.area) <= ta && fabs(a.length - b.length) <= tl;
}

static inline ins_extract *hm_extract(ins_context ctx, const char *name) {
  for (int i = 0; i < ctx->n_extracts; i++)
    if (strcmp(ctx->extracts[i].name, name) == 0) return &ctx->extracts[i];
  return NULL;
}

/* Remove a directory tree made by a test (files one level deep and below). */
static inline void hm_rmtree(const char *dir) {
  char cmd[1100];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  if (system(cmd) != 0) fprintf(stderr, "could not remove %s\n", dir);
}
#endif
