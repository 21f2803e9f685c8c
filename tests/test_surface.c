/* Tests of insitu/surface.c on small meshes counted by hand: a box's faces,
 * area and outward normals split at its edges and corners, beams as lines,
 * shells replacing the hex faces they lie on, fields carried, failures, an
 * empty surface that still has every array. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmocka.h>

#include "alloc.h"
#include "context.h"
#include "testutil.h"

static char out_dir[256];

/* A box a*b*c of nx*ny*nz hexes (permuted), plus optional extras. */
typedef struct scene {
  tu_box bx;
  double cx, cy, cz;
  uint8_t *act;
  ins_context ctx;
  int hex_blk;
} scene;

static void scene_make(scene *s, int nx, int ny, int nz, double a, double b, double c,
                       unsigned seed, const char *extracts) {
  tu_box_make(&s->bx, nx, ny, nz, a, b, c, seed);
  s->cx = a / 2;
  s->cy = b / 2;
  s->cz = c / 2;
  s->act = malloc((size_t)s->bx.n_hex);
  memset(s->act, 1, (size_t)s->bx.n_hex);
  char cfg[1024];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts: {%s}\n", out_dir,
           extracts ? extracts : "");
  ins_options o = {0};
  o.config_text = cfg;
  assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &s->ctx), INS_OK);
  assert_int_equal(ins_mesh_set_coords(s->ctx, s->bx.n_nodes, INS_FLOAT64, s->bx.xyz), INS_OK);
  assert_int_equal(
      ins_mesh_add_block(s->ctx, 7, INS_HEX8, s->bx.n_hex, INS_INT64, s->bx.conn, 0, &s->hex_blk),
      INS_OK);
  assert_int_equal(ins_block_set_activity(s->ctx, s->hex_blk, INS_UINT8, s->act), INS_OK);
}

static void scene_free(scene *s) {
  assert_int_equal(ins_context_destroy(&s->ctx), INS_OK);
  free(s->act);
  tu_box_free(&s->bx);
}

static int64_t box_faces(int nx, int ny, int nz) {
  return 2 * ((int64_t)nx * ny + (int64_t)ny * nz + (int64_t)nz * nx);
}

static ins_status build(scene *s, ins_extract *ex, ins_polydata *pd, double angle) {
  return ins_surface_build(s->ctx, ex, &s->ctx->st, NULL, pd, angle);
}

static const float *normals(ins_polydata *pd) {
  ins_array *a = ins_pd_find_point_array(pd, "Normals");
  assert_non_null(a);
  assert_int_equal(a->ncomp, 3);
  assert_int_equal(a->type, INS_FLOAT32);
  assert_int_equal(a->n, pd->npts);
  return a->data;
}

/* Every point's normal is a unit vector pointing away from the box centre. */
static void check_outward(const scene *s, ins_polydata *pd) {
  const float *n = normals(pd);
  for (int64_t p = 0; p < pd->npts; p++) {
    const double *x = pd->pts + 3 * p;
    double d[3] = {x[0] - s->cx, x[1] - s->cy, x[2] - s->cz};
    assert_true(n[3 * p] * d[0] + n[3 * p + 1] * d[1] + n[3 * p + 2] * d[2] > 0);
    assert_true(fabs(n[3 * p] * n[3 * p] + n[3 * p + 1] * n[3 * p + 1] +
                     n[3 * p + 2] * n[3 * p + 2] - 1.0) < 1e-6);
  }
}

/* A box: 3x4x5, and 12x11x13 (more surface nodes than the node table's
 * first size, so it grows). */
static void test_box(void **state) {
  (void)state;
  for (int big = 0; big < 2; big++) {
    const int nx = big ? 12 : 3, ny = big ? 11 : 4, nz = big ? 13 : 5;
    const double a = 1.5, b = 2.0, c = 2.5;
    scene s;
    scene_make(&s, nx, ny, nz, a, b, c, 17, NULL);
    assert_int_equal(ins_execute(s.ctx, 0, 0.0), INS_OK);
    ins_extract ex = {0};
    ins_polydata pd = {0};
    assert_int_equal(build(&s, &ex, &pd, 30.0), INS_OK);
    assert_int_equal(pd.npolys, box_faces(nx, ny, nz));
    assert_int_equal(pd.nlines, 0);
    assert_int_equal(pd.nverts, 0);
    assert_true(fabs(ins_pd_area(&pd) - 2 * (a * b + b * c + c * a)) < 1e-12);
    for (int64_t k = 0; k < pd.npolys; k++)
      assert_int_equal(pd.poly_off[k + 1] - pd.poly_off[k], 4);
    check_outward(&s, &pd);
    /* at 30 degrees: corner nodes give 3 points, other edge nodes 2, face nodes 1 */
    const int64_t all = (int64_t)(nx + 1) * (ny + 1) * (nz + 1),
                  inner = (int64_t)(nx - 1) * (ny - 1) * (nz - 1),
                  edge = 4 * ((nx - 1) + (ny - 1) + (nz - 1));
    assert_int_equal(pd.npts, (all - inner) + edge + 2 * 8);
    /* each polygon's corners carry exactly its own face normal */
    const float *n = normals(&pd);
    for (int64_t k = 0; k < pd.npolys; k++) {
      const int64_t *q = pd.poly_conn + pd.poly_off[k];
      const double *p0 = pd.pts + 3 * q[0], *p1 = pd.pts + 3 * q[1], *p2 = pd.pts + 3 * q[2];
      double u[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
      double v[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
      double w[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                     u[0] * v[1] - u[1] * v[0]};
      double l = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
      for (int j = 0; j < 4; j++)
        for (int d = 0; d < 3; d++)
          assert_true(fabs(n[3 * q[j] + d] - w[d] / l) < 1e-6);
    }
    /* no feature angle limit (180): one point per surface node; a corner's normal
     * is the diagonal */
    assert_int_equal(build(&s, &ex, &pd, 180.0), INS_OK);
    assert_int_equal(pd.npts, all - inner);
    n = normals(&pd);
    int corners = 0;
    for (int64_t p = 0; p < pd.npts; p++) {
      const double *x = pd.pts + 3 * p;
      if ((x[0] == 0 || x[0] == a) && (x[1] == 0 || x[1] == b) && (x[2] == 0 || x[2] == c)) {
        corners++;
        for (int d = 0; d < 3; d++)
          assert_true(fabs(fabs(n[3 * p + d]) - 1 / sqrt(3.0)) < 1e-6);
      }
    }
    assert_int_equal(corners, 8);
    check_outward(&s, &pd);
    /* always the cell arrays, one value per cell */
    ins_array *mat = ins_pd_find_cell_array(&pd, "material"),
              *id = ins_pd_find_cell_array(&pd, "element_id");
    assert_non_null(mat);
    assert_non_null(id);
    assert_int_equal(mat->type, INS_INT32);
    assert_int_equal(id->type, INS_INT64);
    assert_int_equal(mat->n, pd.npolys);
    assert_int_equal(id->n, pd.npolys);
    for (int64_t k = 0; k < pd.npolys; k++) {
      assert_int_equal(((int32_t *)mat->data)[k], 7); /* default material: block id */
      int64_t g = ((int64_t *)id->data)[k];
      assert_true(g >= 1 && g <= s.bx.n_hex);
    }
    ins_pd_free(&pd);
    scene_free(&s);
  }
}

/* A hex in the middle of a face fails: its outer face goes, five open up. */
static void test_failure(void **state) {
  (void)state;
  const int nx = 3, ny = 3, nz = 3;
  scene s;
  scene_make(&s, nx, ny, nz, 3, 3, 3, 5, NULL);
  assert_int_equal(ins_execute(s.ctx, 0, 0.0), INS_OK);
  int64_t h = -1; /* structured element (1, 1, 0): bottom face centre */
  for (int64_t e = 0; e < s.bx.n_hex; e++)
    if (s.bx.egid[e] == 1 + 1 * nx + 1)
      h = e;
  assert_true(h >= 0);
  s.act[h] = 0;
  assert_int_equal(ins_execute(s.ctx, 1, 0.1), INS_OK);
  ins_extract ex = {0};
  ins_polydata pd = {0};
  assert_int_equal(build(&s, &ex, &pd, 30.0), INS_OK);
  assert_int_equal(pd.npolys, box_faces(nx, ny, nz) + 4);
  assert_true(fabs(ins_pd_area(&pd) - (6 * 9 + 4)) < 1e-12);
  /* revival: back to the box */
  s.act[h] = 1;
  assert_int_equal(ins_execute(s.ctx, 2, 0.2), INS_OK);
  assert_int_equal(build(&s, &ex, &pd, 30.0), INS_OK);
  assert_int_equal(pd.npolys, box_faces(nx, ny, nz));
  /* all failed: nothing drawn, but every array is there */
  memset(s.act, 0, (size_t)s.bx.n_hex);
  assert_int_equal(ins_execute(s.ctx, 3, 0.3), INS_OK);
  assert_int_equal(build(&s, &ex, &pd, 30.0), INS_OK);
  assert_int_equal(pd.npolys, 0);
  assert_int_equal(pd.npts, 0);
  assert_non_null(ins_pd_find_point_array(&pd, "Normals"));
  assert_non_null(ins_pd_find_cell_array(&pd, "material"));
  assert_non_null(ins_pd_find_cell_array(&pd, "element_id"));
  ins_pd_free(&pd);
  scene_free(&s);
}

/* Beams (one failed) are lines, listed first; a shell on a box face replaces
 * that face; fields: nodal temperature = x, element stress on hexes only. */
static void test_beams_shells_fields(void **state) {
  (void)state;
  const int nx = 2, ny = 2, nz = 2;
  scene s;
  scene_make(&s, nx, ny, nz, 2, 2, 2, 3, NULL);
  const tu_box *b = &s.bx;
  /* locate structured nodes by coordinates */
  int64_t at[3][3][3];
  for (int64_t i = 0; i < b->n_nodes; i++)
    at[(int)lround(b->xyz[3 * i])][(int)lround(b->xyz[3 * i + 1])][(int)lround(b->xyz[3 * i + 2])] =
        i;
  /* beams along the top edge y = 0, z = 2, and one inside (failed) */
  int64_t beams[6] = {at[0][0][2], at[1][0][2], at[1][0][2], at[2][0][2], at[0][0][0], at[1][1][1]};
  uint8_t bact[3] = {1, 1, 0};
  /* shell on the top face quarter x,y in [0,1], z = 2 */
  int64_t shell[4] = {at[0][0][2], at[1][0][2], at[1][1][2], at[0][1][2]};
  int bb, sb;
  assert_int_equal(ins_mesh_add_block(s.ctx, 20, INS_BEAM2, 3, INS_INT64, beams, 0, &bb), INS_OK);
  assert_int_equal(ins_block_set_activity(s.ctx, bb, INS_UINT8, bact), INS_OK);
  assert_int_equal(ins_mesh_add_block(s.ctx, 30, INS_QUAD4, 1, INS_INT64, shell, 0, &sb), INS_OK);
  double *temp = malloc((size_t)b->n_nodes * sizeof(double));
  for (int64_t i = 0; i < b->n_nodes; i++)
    temp[i] = b->xyz[3 * i];
  float *stress = malloc((size_t)b->n_hex * sizeof(float));
  for (int64_t e = 0; e < b->n_hex; e++)
    stress[e] = (float)(10 * b->egid[e]);
  assert_int_equal(ins_field_nodal(s.ctx, "temp", INS_SCALAR, INS_FLOAT64, temp), INS_OK);
  assert_int_equal(ins_field_element(s.ctx, "stress", s.hex_blk, INS_SCALAR, INS_FLOAT32, stress),
                   INS_OK);
  assert_int_equal(ins_execute(s.ctx, 0, 0.0), INS_OK);
  const char *fields[2] = {"temp", "stress"};
  ins_extract ex = {0};
  ex.fields = fields;
  ex.nfields = 2;
  ins_polydata pd = {0};
  assert_int_equal(build(&s, &ex, &pd, 30.0), INS_OK);
  assert_int_equal(pd.nlines, 2);
  assert_int_equal(pd.npolys, box_faces(nx, ny, nz)); /* one hex face became the shell */
  assert_true(fabs(ins_pd_area(&pd) - 24.0) < 1e-12);
  const int64_t nc = ins_pd_ncells(&pd);
  ins_array *mat = ins_pd_find_cell_array(&pd, "material"),
            *st = ins_pd_find_cell_array(&pd, "stress"), *tp = ins_pd_find_point_array(&pd, "temp");
  assert_non_null(mat);
  assert_non_null(st);
  assert_non_null(tp);
  assert_int_equal(st->n, nc);
  assert_int_equal(tp->n, pd.npts);
  const int32_t *m = mat->data;
  const float *sv = st->data, *tv = tp->data;
  int shells = 0;
  for (int64_t k = 0; k < nc; k++) {
    if (k < 2) {
      assert_int_equal(m[k], 20); /* lines first */
      assert_true(isnan(sv[k]));
    } else if (m[k] == 30) {
      shells++;
      assert_true(isnan(sv[k]));
    } else {
      assert_int_equal(m[k], 7);
      assert_true(sv[k] >= 10 && sv[k] <= 80 && fmodf(sv[k], 10.0f) == 0);
    }
  }
  assert_int_equal(shells, 1);
  for (int64_t p = 0; p < pd.npts; p++)
    assert_true(tv[p] == (float)pd.pts[3 * p]);
  /* the lines join the right points */
  for (int64_t l = 0; l < 2; l++) {
    const double *p = pd.pts + 3 * pd.line_conn[pd.line_off[l]],
                 *q = pd.pts + 3 * pd.line_conn[pd.line_off[l] + 1];
    assert_true(p[1] == 0 && p[2] == 2 && q[1] == 0 && q[2] == 2 && fabs(q[0] - p[0]) == 1);
  }
  /* the shell fails: the hex face is drawn again */
  uint8_t off = 0;
  assert_int_equal(ins_surface_build(s.ctx, &ex, &s.ctx->st, &off, &pd, 30.0), INS_OK);
  assert_int_equal(pd.npolys, box_faces(nx, ny, nz));
  mat = ins_pd_find_cell_array(&pd, "material");
  for (int64_t k = 0; k < ins_pd_ncells(&pd); k++)
    assert_int_not_equal(((int32_t *)mat->data)[k], 30);
  ins_pd_free(&pd);
  scene_free(&s);
  free(temp);
  free(stress);
}

/* Wedge and tet written as hexes: triangles. */
static void test_degenerate(void **state) {
  (void)state;
  const double xyz[3 * 6] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 0, 1, 1};
  const int64_t wedge[8] = {0, 1, 2, 2, 3, 4, 5, 5}, tet[8] = {0, 1, 2, 2, 3, 3, 3, 3};
  for (int k = 0; k < 2; k++) {
    ins_options o = {0};
    ins_context ctx;
    assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &ctx), INS_OK);
    int blk;
    assert_int_equal(ins_mesh_set_coords(ctx, k ? 4 : 6, INS_FLOAT64, xyz), INS_OK);
    assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, 1, INS_INT64, k ? tet : wedge, 0, &blk),
                     INS_OK);
    assert_int_equal(ins_execute(ctx, 0, 0.0), INS_OK);
    ins_extract ex = {0};
    ins_polydata pd = {0};
    assert_int_equal(ins_surface_build(ctx, &ex, &ctx->st, NULL, &pd, 30.0), INS_OK);
    int tri = 0, quad = 0;
    for (int64_t c = 0; c < pd.npolys; c++) {
      int64_t n = pd.poly_off[c + 1] - pd.poly_off[c];
      tri += n == 3;
      quad += n == 4;
    }
    assert_int_equal(tri, k ? 4 : 2);
    assert_int_equal(quad, k ? 0 : 3);
    /* wedge: 2 * 1/2 + 2 * 1 + sqrt(2); tet: 3 * 1/2 + sqrt(3)/2 */
    double want = k ? 1.5 + sqrt(3.0) / 2 : 3.0 + sqrt(2.0);
    assert_true(fabs(ins_pd_area(&pd) - want) < 1e-12);
    /* normals point out of the (convex) solid: away from its centroid */
    scene c = {.cx = k ? 0.25 : 1 / 3.0, .cy = k ? 0.25 : 1 / 3.0, .cz = k ? 0.25 : 0.5};
    check_outward(&c, &pd);
    ins_pd_free(&pd);
    assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  }
}

/* The configured extract: feature_angle parsed, run by ins_execute, the
 * geometry left in ex->pd; a bad angle is a config error naming the key. */
static void test_extract(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 2, 2, 2, 1, 1, 1, 9, "skin: {type: surface, feature_angle: 180}");
  assert_int_equal(ins_execute(s.ctx, 0, 0.0), INS_OK);
  ins_extract *ex = &s.ctx->extracts[0];
  assert_int_equal(ex->pd.npolys, 24);
  assert_int_equal(ex->pd.npts, 26); /* 180 degrees: no splitting */
  /* a build through the extract's own scratch equals one with a temporary */
  ins_extract bare = {0};
  ins_polydata p1 = {0}, p2 = {0};
  assert_int_equal(ins_surface_build(s.ctx, ex, &s.ctx->st, NULL, &p1, 30.0), INS_OK);
  assert_int_equal(ins_surface_build(s.ctx, &bare, &s.ctx->st, NULL, &p2, 30.0), INS_OK);
  assert_int_equal(p1.npts, 26 + 12 + 16); /* 12 edge midpoints twice, 8 corners thrice */
  assert_int_equal(p1.npts, p2.npts);
  assert_int_equal(p1.npolys, p2.npolys);
  assert_memory_equal(p1.pts, p2.pts, (size_t)(3 * p1.npts) * sizeof(double));
  assert_memory_equal(p1.poly_conn, p2.poly_conn, (size_t)(4 * p1.npolys) * sizeof(int64_t));
  ins_pd_free(&p1);
  ins_pd_free(&p2);
  scene_free(&s);
  char cfg[512];
  snprintf(cfg, sizeof cfg,
           "output: {dir: %s}\nextracts: {skin: {type: surface, feature_angle: 200}}\n", out_dir);
  ins_options o = {0};
  o.config_text = cfg;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_SELF, &o, &ctx), INS_ERR_CONFIG);
  assert_non_null(strstr(ins_last_error(ctx), "feature_angle"));
  ins_context_destroy(&ctx);
}

/* Displacement: coordinates + scale * u. */
static void test_displacement(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 2, 1, 1, 1, 1, 1, 4, NULL);
  double *u = malloc((size_t)(3 * s.bx.n_nodes) * sizeof(double));
  for (int64_t i = 0; i < 3 * s.bx.n_nodes; i++)
    u[i] = 0.5 * s.bx.xyz[i];
  assert_int_equal(ins_field_nodal(s.ctx, "disp", INS_VECTOR, INS_FLOAT64, u), INS_OK);
  assert_int_equal(ins_execute(s.ctx, 0, 0.0), INS_OK);
  ins_extract ex = {0};
  ex.displacement_field = "disp";
  ex.displacement_scale = 2.0; /* x -> 2x: area times 4 */
  ins_polydata pd = {0};
  assert_int_equal(build(&s, &ex, &pd, 30.0), INS_OK);
  assert_true(fabs(ins_pd_area(&pd) - 4 * 6.0) < 1e-12);
  ins_pd_free(&pd);
  scene_free(&s);
  free(u);
}

/* Memory stays flat over repeated builds through the extract's scratch. */
static void test_flat_memory(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 4, 4, 4, 1, 1, 1, 2, "skin: {type: surface, every: 1000000}");
  assert_int_equal(ins_execute(s.ctx, 0, 0.0), INS_OK);
  ins_extract *ex = &s.ctx->extracts[0];
  uint64_t rng = 5;
  int64_t live = 0;
  for (int step = 1; step < 60; step++) {
    int64_t h = (int64_t)(tu_rand(&rng) % (uint64_t)s.bx.n_hex);
    s.act[h] = !s.act[h];
    assert_int_equal(ins_execute(s.ctx, step, step * 0.1), INS_OK);
    assert_int_equal(ins_extract_surface_ops.run(s.ctx, ex), INS_OK);
    assert_int_equal(ex->pd.npolys, s.ctx->st.n_visible);
    if (step == 30)
      memset(s.act, 1, (size_t)s.bx.n_hex);
    if (step == 31)
      live = ins__alloc_live_bytes();
    if (step > 31)
      assert_true(ins__alloc_live_bytes() <= live);
  }
  scene_free(&s);
}

/* Any allocation of a build may fail: NOMEM, a consistent (empty) result,
 * nothing leaked, and the next build works. */
static void test_nomem(void **state) {
  (void)state;
  scene s;
  scene_make(&s, 3, 3, 2, 1, 1, 1, 8, NULL);
  double *temp = malloc((size_t)s.bx.n_nodes * sizeof(double));
  for (int64_t i = 0; i < s.bx.n_nodes; i++) temp[i] = 1.0;
  assert_int_equal(ins_field_nodal(s.ctx, "temp", INS_SCALAR, INS_FLOAT64, temp), INS_OK);
  assert_int_equal(ins_execute(s.ctx, 0, 0.0), INS_OK);
  const char *fields[1] = {"temp"};
  ins_extract ex = {0};
  ex.fields = fields;
  ex.nfields = 1;
  int failures = 0;
  for (long n = 1; n < 80; n++) {
    ins_polydata pd = {0};
    int64_t live = ins__alloc_live_bytes();
    ins__alloc_fail_at(n);
    ins_status rc = build(&s, &ex, &pd, 30.0);
    ins__alloc_fail_at(0);
    if (rc != INS_OK) {
      assert_int_equal(rc, INS_ERR_NOMEM);
      assert_int_equal(pd.npolys, 0);
      failures++;
    } else {
      assert_int_equal(pd.npolys, box_faces(3, 3, 2));
    }
    ins_pd_free(&pd);
    assert_int_equal(ins__alloc_live_bytes(), live);
  }
  assert_true(failures >= 10);
  scene_free(&s);
  free(temp);
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_box),
      cmocka_unit_test(test_failure),
      cmocka_unit_test(test_beams_shells_fields),
      cmocka_unit_test(test_degenerate),
      cmocka_unit_test(test_extract),
      cmocka_unit_test(test_displacement),
      cmocka_unit_test(test_flat_memory),
      cmocka_unit_test(test_nomem),
  };
  return TU_MPI_MAIN("/tmp/ins_surface_XXXXXX", out_dir, tests, NULL);
}
