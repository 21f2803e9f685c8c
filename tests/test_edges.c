/* Edges and reference surfaces (insitu/edges.c) on a box counted by hand.
 *
 *   the box: NX x NY x NZ hexes over [0,LX]x[0,LY]x[0,LZ], two blocks:
 *   block 10 (material 5) = columns i < 3, block 20 (material 1) = the rest,
 *   a beam block 30 (material 5) along the bottom edge y = z = 0,
 *   side set "wall" = the x = 0 faces (Exodus face 3 of the i = 0 hexes).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdlib.h>
#include <unistd.h>

#include "testutil.h"
#include "alloc.h"
#include "context.h"

static char out_dir[256];

enum { NX = 6, NY = 3, NZ = 4 };
static const double LX = 1.2, LY = 0.9, LZ = 2.0;

typedef struct scene {
  tu_box b;
  int64_t *conn[2], n[2];
  int64_t *beam, nbeam;
  int64_t *wall, nwall;
  double *x;
  ins_context ctx;
} scene;

static void scene_make(scene *s, const char *extracts) {
  tu_box_make(&s->b, NX, NY, NZ, LX, LY, LZ, 5);
  for (int k = 0; k < 2; k++) {
    s->conn[k] = malloc((size_t)(8 * s->b.n_hex) * sizeof(int64_t));
    s->n[k] = 0;
  }
  s->wall = malloc((size_t)(2 * s->b.n_hex) * sizeof(int64_t));
  s->nwall = 0;
  for (int64_t e = 0; e < s->b.n_hex; e++) {
    int i = (int)((s->b.egid[e] - 1) % NX), k = i < 3 ? 0 : 1;
    memcpy(s->conn[k] + 8 * s->n[k], s->b.conn + 8 * e, 8 * sizeof(int64_t));
    if (i == 0) {
      s->wall[2 * s->nwall] = s->n[k];
      s->wall[2 * s->nwall + 1] = 3;
      s->nwall++;
    }
    s->n[k]++;
  }
  /* beams between consecutive nodes on y = z = 0 */
  s->beam = malloc((size_t)(2 * NX) * sizeof(int64_t));
  s->nbeam = NX;
  for (int i = 0; i < NX; i++)
    for (int64_t p = 0; p < s->b.n_nodes; p++) {
      if (s->b.gid[p] == i) s->beam[2 * i] = p;
      if (s->b.gid[p] == i + 1) s->beam[2 * i + 1] = p;
    }
  s->x = malloc((size_t)s->b.n_nodes * sizeof(double));
  for (int64_t p = 0; p < s->b.n_nodes; p++) s->x[p] = s->b.xyz[3 * p];
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", out_dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &s->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(s->ctx));
  int h[3];
  assert_int_equal(ins_mesh_set_coords(s->ctx, s->b.n_nodes, INS_FLOAT64, s->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 10, INS_HEX8, s->n[0], INS_INT64, s->conn[0], 0, &h[0]),
                   INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 20, INS_HEX8, s->n[1], INS_INT64, s->conn[1], 0, &h[1]),
                   INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 30, INS_BEAM2, s->nbeam, INS_INT64, s->beam, 0, &h[2]),
                   INS_OK);
  assert_int_equal(ins_block_set_material(s->ctx, h[0], 5), INS_OK);
  assert_int_equal(ins_block_set_material(s->ctx, h[1], 1), INS_OK);
  assert_int_equal(ins_block_set_material(s->ctx, h[2], 5), INS_OK);
  assert_int_equal(ins_mesh_add_side_set(s->ctx, "wall", h[0], s->nwall, s->wall), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "x", INS_SCALAR, INS_FLOAT64, s->x), INS_OK);
  st = ins_execute(s->ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s->ctx));
}

static void scene_free(scene *s) {
  assert_int_equal(ins_context_destroy(&s->ctx), INS_OK);
  free(s->conn[0]);
  free(s->conn[1]);
  free(s->beam);
  free(s->wall);
  free(s->x);
  tu_box_free(&s->b);
}

static ins_polydata *pd_of(scene *s, const char *name) {
  for (int i = 0; i < s->ctx->n_extracts; i++)
    if (strcmp(s->ctx->extracts[i].name, name) == 0) return &s->ctx->extracts[i].pd;
  fail_msg("no extract %s", name);
  return NULL;
}

static double line_length(const ins_polydata *pd) {
  double l = 0;
  for (int64_t c = 0; c < pd->nlines; c++) {
    const int64_t *v = pd->line_conn + pd->line_off[c];
    for (int64_t k = 0; k + 1 < pd->line_off[c + 1] - pd->line_off[c]; k++) {
      const double *p = pd->pts + 3 * v[k], *q = pd->pts + 3 * v[k + 1];
      l += sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                (p[2] - q[2]) * (p[2] - q[2]));
    }
  }
  return l;
}

static void test_feature_edges(void **state) {
  (void)state;
  scene s;
  scene_make(&s, "  box: {type: edges}\n"
                 "  none: {type: edges, feature_angle: 180}\n"
                 "  skin: {type: surface, feature_angle: 30, fields: [x]}\n"
                 "  skin_edges: {type: edges, of: skin}\n"
                 "  cut: {type: cutplane, point: [0, 0, 0.7], normal: [0, 0, 1]}\n"
                 "  cut_edges: {type: edges, of: cut}\n");
  /* the 12 box edges, as 4 (NX + NY + NZ) segments, from the mesh surface and
   * from a surface whose points are split at the edges */
  const char *names[] = {"box", "skin_edges"};
  for (int k = 0; k < 2; k++) {
    ins_polydata *pd = pd_of(&s, names[k]);
    assert_int_equal(pd->nlines, 4 * (NX + NY + NZ));
    assert_int_equal(pd->npolys, 0);
    assert_int_equal(pd->npts, 4 * ((NX - 1) + (NY - 1) + (NZ - 1)) + 8);
    assert_true(fabs(line_length(pd) - 4 * (LX + LY + LZ)) < 1e-12);
    ins_array *kind = ins_pd_find_cell_array(pd, "edge_kind");
    assert_non_null(kind);
    for (int64_t c = 0; c < pd->nlines; c++) assert_int_equal(((uint8_t *)kind->data)[c], 1);
  }
  ins_array *xa = ins_pd_find_point_array(pd_of(&s, "skin_edges"), "x");
  assert_non_null(xa);
  ins_polydata *pd = pd_of(&s, "skin_edges");
  for (int64_t p = 0; p < pd->npts; p++)
    assert_true(fabs(((float *)xa->data)[p] - pd->pts[3 * p]) < 1e-6);
  assert_int_equal(pd_of(&s, "none")->nlines, 0); /* a closed surface has no boundary */
  /* a cut plane's outline: its boundary, the rectangle's perimeter */
  pd = pd_of(&s, "cut_edges");
  assert_int_equal(pd->nlines, 2 * (NX + NY));
  assert_true(fabs(line_length(pd) - 2 * (LX + LY)) < 1e-12);
  ins_array *kind = ins_pd_find_cell_array(pd, "edge_kind");
  for (int64_t c = 0; c < pd->nlines; c++) assert_int_equal(((uint8_t *)kind->data)[c], 0);
  scene_free(&s);
}

static void test_reference(void **state) {
  (void)state;
  scene s;
  scene_make(&s, "  wall: {type: reference, side_set: wall, fields: [x]}\n"
                 "  m5: {type: reference, material: 5}\n"
                 "  m1: {type: reference, material: [1]}\n"
                 "  b20: {type: reference, block: [20, 99]}\n");
  double hx = LX / NX;
  ins_polydata *pd = pd_of(&s, "wall");
  assert_int_equal(pd->npolys, NY * NZ);
  assert_int_equal(pd->nlines, 0);
  assert_true(fabs(ins_pd_area(pd) - LY * LZ) < 1e-12);
  for (int64_t p = 0; p < pd->npts; p++) assert_true(pd->pts[3 * p] == 0);
  ins_array *xa = ins_pd_find_point_array(pd, "x");
  assert_non_null(xa);
  /* the material-5 region: 3 columns, and the beams of material 5 */
  pd = pd_of(&s, "m5");
  assert_int_equal(pd->npolys, 2 * (3 * NY + NY * NZ + NZ * 3));
  assert_int_equal(pd->nlines, NX);
  double w = 3 * hx;
  assert_true(fabs(ins_pd_area(pd) - 2 * (w * LY + LY * LZ + LZ * w)) < 1e-12);
  ins_array *mat = ins_pd_find_cell_array(pd, "material");
  assert_non_null(mat);
  assert_int_equal(mat->n, pd->nlines + pd->npolys);
  for (int64_t c = 0; c < mat->n; c++) assert_int_equal(((int32_t *)mat->data)[c], 5);
  /* material 1 and block 20 are the same 3 other columns, no beams */
  const char *other[] = {"m1", "b20"};
  for (int k = 0; k < 2; k++) {
    pd = pd_of(&s, other[k]);
    int m = NX - 3;
    assert_int_equal(pd->npolys, 2 * (m * NY + NY * NZ + NZ * m));
    assert_int_equal(pd->nlines, 0);
    double wm = m * hx;
    assert_true(fabs(ins_pd_area(pd) - 2 * (wm * LY + LY * LZ + LZ * wm)) < 1e-12);
    for (int64_t p = 0; p < pd->npts; p++) assert_true(pd->pts[3 * p] >= 3 * hx - 1e-12);
  }
  scene_free(&s);
}

static void test_config_errors(void **state) {
  (void)state;
  const char *bad[] = {
      "  r: {type: reference}\n",
      "  r: {type: reference, side_set: a, material: 1}\n",
      "  r: {type: reference, material: 1.5}\n",
      "  e: {type: edges, of: nothing}\n",
      "  e: {type: edges, feature_angle: 200}\n",
      "  s: {type: surface}\n  e: {type: edges, of: s, fields: [x]}\n",
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    char cfg[512];
    snprintf(cfg, sizeof cfg, "output: {dir: %s}\nextracts:\n%s", out_dir, bad[i]);
    char label[32];
    snprintf(label, sizeof label, "%zu", i);
    TU_CONFIG_REFUSED(MPI_COMM_SELF, cfg, "extracts.", label);
  }
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_feature_edges),
      cmocka_unit_test(test_reference),
      cmocka_unit_test(test_config_errors),
  };
  return TU_MPI_MAIN("/tmp/ins_edges_XXXXXX", out_dir, tests, NULL);
}
