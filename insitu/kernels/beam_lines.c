/* kernels/beam_lines.c -- the beam2 elements of a mesh selected as polyline
 * cells of a polydata (surface, threshold and reference extracts). */
#include "alloc.h"
#include "beam_lines.h"

#include <math.h>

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
