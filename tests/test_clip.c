/* `clip: {point, normal}` on every extract with geometry (extract.c): the
 * extract's result cut by the plane, keeping (x - point).normal >= 0.
 *
 * A 4 x 3 x 2 hex box over [0,4] x [0,3] x [0,2] (shuffled numbering), p = x:
 *  - the isosurface p = 1.5 is the rectangle x = 1.5, 3 x 2 = 6; clipped by
 *    y >= 1.3 it keeps 1.7 x 2 = 3.4;
 *  - a threshold of every element is the box's surface, 52; clipped by
 *    y >= 1.3 (not capped) it keeps the faces x = 0 and 4 (2 x 1.7 x 2), z = 0
 *    and 2 (2 x 4 x 1.7) and y = 3 (4 x 2): 28.4;
 *  - a cut plane z = 1 (4 x 3 = 12) clipped by x + y >= 3 (normal (1, 1, 0)
 *    through (1.5, 1.5, 0)) keeps the part above the diagonal: 12 - 4.5 = 7.5;
 *  - a vector grid of 8 x 6 points at x = 0.25 + 0.5 i, y = 0.25 + 0.5 j on
 *    z = 1 keeps the 8 x 3 points with y >= 1.3;
 * every kept point on the kept side.  The same extracts unclipped keep their
 * full areas (the clip changes nothing else). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <math.h>
#include <unistd.h>

#include "context.h"
#include "testutil.h"

static char out_dir[256];

static double area(const ins_polydata *pd) {
  double a = 0;
  for (int64_t q = 0; q < pd->npolys; q++) {
    const int64_t o = pd->poly_off[q], n = pd->poly_off[q + 1] - o;
    const double *x0 = pd->pts + 3 * pd->poly_conn[o];
    for (int64_t k = 1; k + 1 < n; k++) {
      const double *x1 = pd->pts + 3 * pd->poly_conn[o + k], *x2 = pd->pts + 3 * pd->poly_conn[o + k + 1];
      double u[3], v[3];
      for (int d = 0; d < 3; d++) u[d] = x1[d] - x0[d], v[d] = x2[d] - x0[d];
      a += 0.5 * sqrt(pow(u[1] * v[2] - u[2] * v[1], 2) + pow(u[2] * v[0] - u[0] * v[2], 2) +
                      pow(u[0] * v[1] - u[1] * v[0], 2));
    }
  }
  return a;
}

static ins_polydata *pd_of(ins_context c, const char *name) {
  for (int i = 0; i < c->n_extracts; i++)
    if (strcmp(c->extracts[i].name, name) == 0) return &c->extracts[i].pd;
  fail_msg("no extract %s", name);
  return NULL;
}

/* Every point used by a cell of pd on the kept side of (p, n). */
static void all_kept(const ins_polydata *pd, const double p[3], const double n[3]) {
  for (int64_t k = 0; k < pd->npts; k++) {
    const double *x = pd->pts + 3 * k;
    double s = (x[0] - p[0]) * n[0] + (x[1] - p[1]) * n[1] + (x[2] - p[2]) * n[2];
    assert_true(s >= -1e-12);
  }
}

static void test_clip_counts(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 4, 3, 2, 4.0, 3.0, 2.0, 17);
  double *p = malloc((size_t)b.n_nodes * sizeof *p), *u = malloc((size_t)(3 * b.n_nodes) * sizeof *u);
  for (int64_t i = 0; i < b.n_nodes; i++) {
    p[i] = b.xyz[3 * i];
    u[3 * i] = 1, u[3 * i + 1] = 0.5, u[3 * i + 2] = 0;
  }
  char cfg[4096];
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, every: 1}\nextracts:\n"
           "  iso: {type: isosurface, field: p, values: [1.5]}\n"
           "  iso_c: {type: isosurface, field: p, values: [1.5], clip: {point: [0, 1.3, 0], normal: [0, 1, 0]}}\n"
           "  thr: {type: threshold, field: p, range: [-1, 10]}\n"
           "  thr_c: {type: threshold, field: p, range: [-1, 10], clip: {point: [0, 1.3, 0], normal: [0, 2, 0]}}\n"
           "  cut: {type: cutplane, point: [0, 0, 1], normal: [0, 0, 1]}\n"
           "  cut_c: {type: cutplane, point: [0, 0, 1], normal: [0, 0, 1], clip: {point: [1.5, 1.5, 0], normal: [1, 1, 0]}}\n"
           "  vg_c: {type: vector_grid, vector: u, plane: {origin: [0.25, 0.25, 1], u: [3.5, 0, 0], v: [0, 2.5, 0]}, dims: [8, 6], clip: {point: [0, 1.3, 0], normal: [0, 1, 0]}}\n",
           out_dir);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context c = NULL;
  if (ins_context_create_ext(MPI_COMM_WORLD, &o, &c) != INS_OK)
    fail_msg("context: %s", ins_last_error(c));
  int blk;
  assert_int_equal(ins_mesh_set_coords(c, b.n_nodes, INS_FLOAT64, b.xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(c, INS_INT64, b.gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_HEX8, b.n_hex, INS_INT64, b.conn, 0, &blk), INS_OK);
  assert_int_equal(ins_field_nodal(c, "p", INS_SCALAR, INS_FLOAT64, p), INS_OK);
  assert_int_equal(ins_field_nodal(c, "u", INS_VECTOR, INS_FLOAT64, u), INS_OK);
  for (int s = 0; s < 2; s++) /* twice: the clip builds on the extract's own last result */
    if (ins_execute(c, s, 0.1 * s) != INS_OK) fail_msg("execute: %s", ins_last_error(c));
  const double py[3] = {0, 1.3, 0}, ny[3] = {0, 1, 0}, pd_[3] = {1.5, 1.5, 0}, nd[3] = {1, 1, 0};
  assert_true(fabs(area(pd_of(c, "iso")) - 6.0) < 1e-12);
  assert_true(fabs(area(pd_of(c, "iso_c")) - 3.4) < 1e-12);
  all_kept(pd_of(c, "iso_c"), py, ny);
  assert_true(fabs(area(pd_of(c, "thr")) - 52.0) < 1e-12);
  assert_true(fabs(area(pd_of(c, "thr_c")) - 28.4) < 1e-12);
  all_kept(pd_of(c, "thr_c"), py, ny);
  assert_true(fabs(area(pd_of(c, "cut")) - 12.0) < 1e-12);
  assert_true(fabs(area(pd_of(c, "cut_c")) - 7.5) < 1e-12);
  all_kept(pd_of(c, "cut_c"), pd_, nd);
  ins_polydata *vg = pd_of(c, "vg_c");
  assert_int_equal(vg->nverts, 8 * 3);
  for (int64_t k = 0; k < vg->nverts; k++) assert_true(vg->pts[3 * vg->vert_conn[k] + 1] > 1.3);
  assert_true(vg->hide_verts);
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  /* probes have nothing to clip; a clip that is not a map */
  const char *bad[] = {"  pr: {type: probes, fields: [p], points: [[1, 1, 1]], clip: {point: [0, 0, 0], normal: [1, 0, 0]}}\n",
                       "  iso: {type: isosurface, field: p, values: [1], clip: 3}\n"};
  for (int i = 0; i < 2; i++) {
    snprintf(cfg, sizeof cfg, "output: {dir: %s}\nextracts:\n%s", out_dir, bad[i]);
    TU_CONFIG_REFUSED(MPI_COMM_WORLD, cfg, "clip", bad[i]);
  }
  free(p);
  free(u);
  tu_box_free(&b);
}

/* Edges of pd's polygons by position (endpoints rounded to 1e-9), each with
 * the number of polygons using it: a closed surface uses every edge twice. */
typedef struct pos_edge {
  int64_t k[6];
} pos_edge;

static int cmp_pos_edge(const void *a, const void *b) {
  const pos_edge *x = a, *y = b;
  for (int i = 0; i < 6; i++)
    if (x->k[i] != y->k[i]) return x->k[i] < y->k[i] ? -1 : 1;
  return 0;
}

/* The number of polygon edges used by other than two polygons. */
static int64_t open_edges(const ins_polydata *pd) {
  int64_t n = 0;
  pos_edge *e = malloc((size_t)(pd->poly_off[pd->npolys] + 1) * sizeof *e);
  for (int64_t q = 0; q < pd->npolys; q++) {
    const int64_t o = pd->poly_off[q], m = pd->poly_off[q + 1] - o;
    for (int64_t k = 0; k < m; k++) {
      const double *a = pd->pts + 3 * pd->poly_conn[o + k], *b = pd->pts + 3 * pd->poly_conn[o + (k + 1) % m];
      int64_t ka[3], kb[3];
      for (int d = 0; d < 3; d++) ka[d] = llround(a[d] * 1e9), kb[d] = llround(b[d] * 1e9);
      const bool sw = memcmp(ka, kb, sizeof ka) > 0;
      for (int d = 0; d < 3; d++) e[n].k[d] = sw ? kb[d] : ka[d], e[n].k[3 + d] = sw ? ka[d] : kb[d];
      n++;
    }
  }
  qsort(e, (size_t)n, sizeof *e, cmp_pos_edge);
  int64_t bad = 0;
  for (int64_t i = 0; i < n;) {
    int64_t j = i;
    while (j < n && cmp_pos_edge(&e[i], &e[j]) == 0) j++;
    bad += j - i != 2;
    i = j;
  }
  free(e);
  return bad;
}

/* `clip: {..., cap: true}`: the 4 x 3 x 2 box's surface clipped at its
 * mid-planes is closed again by a cap of the box's cross-section: z >= 1 (a
 * plane through a layer of nodes) keeps the top 12 and half the sides 14 and
 * adds a cap of 4 x 3 = 12; y <= 1.5 (through the middle of the elements)
 * keeps 52/2 and adds 4 x 2 = 8.  Every edge is shared by two polygons
 * (matched by position: the surface splits its points along feature edges),
 * the one cap polygon faces out of the kept part (its normals -n), and the
 * threshold (clipped after its run, extract.c) is capped alike. */
static void test_clip_cap(void **state) {
  (void)state;
  tu_box b;
  tu_box_make(&b, 4, 3, 2, 4.0, 3.0, 2.0, 29);
  double *p = malloc((size_t)b.n_nodes * sizeof *p);
  for (int64_t i = 0; i < b.n_nodes; i++) p[i] = b.xyz[3 * i];
  char cfg[4096];
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s, every: 1}\nextracts:\n"
           "  skin_z: {type: surface, clip: {point: [0, 0, 1], normal: [0, 0, 1], cap: true}}\n"
           "  skin_y: {type: surface, fields: [p], clip: {point: [0, 1.5, 0], normal: [0, -1, 0], cap: true}}\n"
           "  skin_open: {type: surface, clip: {point: [0, 1.5, 0], normal: [0, -1, 0]}}\n"
           "  thr_y: {type: threshold, field: p, range: [-1, 10], clip: {point: [0, 1.5, 0], normal: [0, -1, 0], cap: true}}\n",
           out_dir);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context c = NULL;
  if (ins_context_create_ext(MPI_COMM_WORLD, &o, &c) != INS_OK)
    fail_msg("context: %s", ins_last_error(c));
  int blk;
  assert_int_equal(ins_mesh_set_coords(c, b.n_nodes, INS_FLOAT64, b.xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(c, INS_INT64, b.gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(c, 1, INS_HEX8, b.n_hex, INS_INT64, b.conn, 0, &blk), INS_OK);
  assert_int_equal(ins_field_nodal(c, "p", INS_SCALAR, INS_FLOAT64, p), INS_OK);
  for (int s = 0; s < 2; s++)
    if (ins_execute(c, s, 0.1 * s) != INS_OK) fail_msg("execute: %s", ins_last_error(c));
  const char *names[3] = {"skin_z", "skin_y", "thr_y"};
  const double total[3] = {26 + 12, 26 + 8, 26 + 8}, section[3] = {12, 8, 8};
  const double nrm[3][3] = {{0, 0, 1}, {0, -1, 0}, {0, -1, 0}};
  for (int x = 0; x < 3; x++) {
    ins_polydata *pd = pd_of(c, names[x]);
    assert_int_equal(open_edges(pd), 0);
    assert_true(fabs(area(pd) - total[x]) < 1e-12);
    const uint8_t *cap = ins_pd_find_cell_array(pd, "cap")->data;
    int64_t ncap = 0, cq = -1;
    for (int64_t q = 0; q < pd->npolys; q++)
      if (cap[pd->nverts + pd->nlines + q]) ncap++, cq = q;
    assert_int_equal(ncap, 1);
    /* the cap alone: its area and orientation (Newell's normal along -n) */
    const int64_t o = pd->poly_off[cq], m = pd->poly_off[cq + 1] - o;
    double nw[3] = {0, 0, 0};
    for (int64_t k = 0; k < m; k++) {
      const double *a = pd->pts + 3 * pd->poly_conn[o + k], *bb = pd->pts + 3 * pd->poly_conn[o + (k + 1) % m];
      nw[0] += (a[1] - bb[1]) * (a[2] + bb[2]);
      nw[1] += (a[2] - bb[2]) * (a[0] + bb[0]);
      nw[2] += (a[0] - bb[0]) * (a[1] + bb[1]);
    }
    const double dot = nw[0] * nrm[x][0] + nw[1] * nrm[x][1] + nw[2] * nrm[x][2];
    assert_true(fabs(0.5 * dot + section[x]) < 1e-12); /* Newell's vector is twice the area */
    ins_array *nr = ins_pd_find_point_array(pd, "Normals");
    if (nr) {
      const float *v = nr->data;
      for (int64_t k = 0; k < m; k++)
        for (int d = 0; d < 3; d++) assert_true(v[3 * pd->poly_conn[o + k] + d] == (float)-nrm[x][d]);
    }
    all_kept(pd, (const double[3]){0, x == 0 ? 0 : 1.5, x == 0 ? 1 : 0}, nrm[x]);
  }
  /* the y cap's points carry p = x */
  ins_polydata *py = pd_of(c, "skin_y");
  const float *pv = ins_pd_find_point_array(py, "p")->data;
  for (int64_t k = 0; k < py->npts; k++) assert_true(fabs(pv[k] - py->pts[3 * k]) < 1e-6);
  /* without cap: open along the cut, no cap array */
  ins_polydata *op = pd_of(c, "skin_open");
  assert_true(open_edges(op) > 0);
  assert_true(fabs(area(op) - 26) < 1e-12);
  assert_null(ins_pd_find_cell_array(op, "cap"));
  assert_int_equal(ins_context_destroy(&c), INS_OK);
  free(p);
  tu_box_free(&b);
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  snprintf(out_dir, sizeof out_dir, "/tmp/ins_test_clip_%d", (int)getpid());
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_clip_counts),
                                     cmocka_unit_test(test_clip_cap)};
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf %s", out_dir);
  if (system(cmd) != 0) r++;
  MPI_Finalize();
  return r;
}
