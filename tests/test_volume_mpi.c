/* The volumetric extracts (isosurface, cutplane, threshold) through the public
 * API at 1, 2 and 4 ranks: a box split into z slabs (global node ids; at 4
 * ranks the last rank has no elements) gives the same triangle count and area
 * as the kernel on the whole box, and cuts give the exact cross-sections. */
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
#include "level_set.h"
#include "threshold.h"

static int rank, size;
static char out_dir[256];

enum { NX = 10, NY = 9, NZ = 12 };
static const double C[3] = {0.48, 0.53, 0.51};

static double dist(const double *x) {
  double s = 0;
  for (int d = 0; d < 3; d++) s += (x[d] - C[d]) * (x[d] - C[d]);
  return sqrt(s);
}

/* This rank's slab of the unit box: layers k0..k1-1. */
typedef struct slab {
  tu_box b;
  int k0, k1;
  double *dist, *vel, *marker;
  int32_t *mat;
  ins_context ctx;
  int blk;
} slab;

static void slab_make(slab *s, const char *extracts) {
  int nr = size > 2 ? size - 1 : size; /* at 4 ranks the last one is empty */
  s->k0 = rank < nr ? NZ * rank / nr : NZ;
  s->k1 = rank < nr ? NZ * (rank + 1) / nr : NZ;
  int nz = s->k1 - s->k0;
  if (nz > 0) {
    tu_box_make(&s->b, NX, NY, nz, 1, 1, (double)nz / NZ, 100 + (unsigned)rank);
    for (int64_t i = 0; i < s->b.n_nodes; i++) {
      s->b.xyz[3 * i + 2] += (double)s->k0 / NZ;
      s->b.gid[i] += (int64_t)s->k0 * (NX + 1) * (NY + 1);
    }
    for (int64_t e = 0; e < s->b.n_hex; e++) s->b.egid[e] += (int64_t)s->k0 * NX * NY;
  } else {
    memset(&s->b, 0, sizeof s->b);
  }
  int64_t nn = s->b.n_nodes, nh = s->b.n_hex;
  s->dist = malloc((size_t)(nn + 1) * sizeof(double));
  s->vel = malloc((size_t)(3 * nn + 3) * sizeof(double));
  s->marker = malloc((size_t)(nh + 1) * sizeof(double));
  s->mat = malloc((size_t)(nh + 1) * sizeof(int32_t));
  for (int64_t i = 0; i < nn; i++) {
    const double *x = s->b.xyz + 3 * i;
    s->dist[i] = dist(x);
    s->vel[3 * i] = -(x[1] - 0.5);
    s->vel[3 * i + 1] = x[0] - 0.5;
    s->vel[3 * i + 2] = 0.25;
  }
  for (int64_t e = 0; e < nh; e++) { /* element centre x index + z index */
    int64_t g = s->b.egid[e] - 1;
    s->marker[e] = (double)(g % NX) + 10.0 * (double)(g / (NX * NY));
    s->mat[e] = g % NX >= 5 ? 2 : 1;
  }
  char cfg[2048];
  snprintf(cfg, sizeof cfg, "output: {dir: %s, every: 1}\nextracts:\n%s", out_dir, extracts);
  ins_options o = {0};
  o.config_text = cfg;
  ins_status st = ins_context_create_ext(MPI_COMM_WORLD, &o, &s->ctx);
  if (st != INS_OK) fail_msg("context: %s", ins_last_error(s->ctx));
  assert_int_equal(ins_mesh_set_coords(s->ctx, nn, INS_FLOAT64, s->b.xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(s->ctx, INS_INT64, s->b.gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(s->ctx, 1, INS_HEX8, nh, INS_INT64, s->b.conn, 0, &s->blk),
                   INS_OK);
  assert_int_equal(ins_block_set_global_elem_ids(s->ctx, s->blk, INS_INT64, s->b.egid), INS_OK);
  assert_int_equal(ins_block_set_materials(s->ctx, s->blk, INS_INT32, s->mat), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "dist", INS_SCALAR, INS_FLOAT64, s->dist), INS_OK);
  assert_int_equal(ins_field_nodal(s->ctx, "velocity", INS_VECTOR, INS_FLOAT64, s->vel), INS_OK);
  assert_int_equal(ins_field_element(s->ctx, "marker", s->blk, INS_SCALAR, INS_FLOAT64, s->marker),
                   INS_OK);
}

static void slab_free(slab *s) {
  assert_int_equal(ins_context_destroy(&s->ctx), INS_OK);
  free(s->dist);
  free(s->vel);
  free(s->marker);
  free(s->mat);
  if (s->b.n_hex) tu_box_free(&s->b);
}

static ins_extract *find_extract(ins_context ctx, const char *name) {
  for (int i = 0; i < ctx->n_extracts; i++)
    if (strcmp(ctx->extracts[i].name, name) == 0) return &ctx->extracts[i];
  fail_msg("no extract %s", name);
  return NULL;
}

/* Global triangle count and area of an extract. */
static void totals(ins_context ctx, const char *name, int64_t *ntri, double *area) {
  ins_extract *ex = find_extract(ctx, name);
  int64_t n = ex->pd.npolys;
  double a = ins_pd_area(&ex->pd);
  MPI_Allreduce(&n, ntri, 1, MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD);
  MPI_Allreduce(&a, area, 1, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD);
}

/* The kernel on the whole box, one process. */
static void reference(const double *lev, int nlev, int64_t *ntri, double *area) {
  tu_box b;
  tu_box_make(&b, NX, NY, NZ, 1, 1, 1, 0);
  double *v = malloc((size_t)b.n_nodes * sizeof *v);
  for (int64_t i = 0; i < b.n_nodes; i++) v[i] = dist(b.xyz + 3 * i);
  ins_block bl = {0};
  bl.type = INS_HEX8;
  bl.npe = 8;
  bl.n = b.n_hex;
  bl.conn = (ins_view){b.conn, INS_INT64, 8};
  ins_mesh m = {0};
  m.n_nodes = b.n_nodes;
  m.x = (ins_view){b.xyz, INS_FLOAT64, 24};
  m.y = (ins_view){b.xyz + 1, INS_FLOAT64, 24};
  m.z = (ins_view){b.xyz + 2, INS_FLOAT64, 24};
  m.n_blocks = 1;
  m.blocks = &bl;
  m.n_hex = b.n_hex;
  ins_iso iso = {0};
  ins_err e = {0};
  ins_view sv = {v, INS_FLOAT64, 8};
  assert_int_equal(ins_iso_levels(&e, &iso, &m, &sv, lev, nlev, 0, NULL, NULL, NULL, 1), INS_OK);
  ins_polydata pd = {0};
  assert_int_equal(ins_iso_to_polydata(&e, &iso, &pd), INS_OK);
  *ntri = pd.npolys;
  *area = ins_pd_area(&pd);
  ins_pd_free(&pd);
  ins_iso_free(&iso);
  free(v);
  tu_box_free(&b);
}

static void test_iso_cut_ranks(void **state) {
  (void)state;
  slab s;
  slab_make(&s, "  iso: {type: isosurface, field: dist, values: [0.3, 0.18], fields: [velocity]}\n"
                "  cut:\n"
                "    type: cutplane\n"
                "    fields: [dist, marker]\n"
                "    planes:\n"
                "      - {point: [0.5, 0.5, 0.41], normal: [0, 0, 2]}\n"
                "      - {point: [0.5, 0.5, 0.0], normal: [1, 1, 0]}\n");
  ins_status st = ins_execute(s.ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s.ctx));
  int64_t nt, rnt;
  double a, ra;
  double lev[2] = {0.3, 0.18};
  totals(s.ctx, "iso", &nt, &a);
  reference(lev, 2, &rnt, &ra);
  assert_int_equal(nt, rnt);
  if (fabs(a - ra) > 1e-12 * ra) fail_msg("iso area %.15g, one-process kernel %.15g", a, ra);
  /* fields carried: velocity interpolated (linear: exact) and the level value */
  ins_extract *ex = find_extract(s.ctx, "iso");
  ins_array *va = ins_pd_find_point_array(&ex->pd, "velocity"),
            *da = ins_pd_find_point_array(&ex->pd, "dist");
  assert_non_null(va);
  assert_non_null(da);
  for (int64_t i = 0; i < ex->pd.npts; i++) {
    const double *x = ex->pd.pts + 3 * i;
    const float *v = (const float *)va->data + 3 * i;
    assert_true(fabs(v[0] + (x[1] - 0.5)) < 1e-6 && fabs(v[1] - (x[0] - 0.5)) < 1e-6);
    float d = ((const float *)da->data)[i];
    assert_true(d == 0.3f || d == 0.18f);
  }
  /* cut planes: z = 0.41 (area 1) and x + y = 1 (area sqrt 2) */
  totals(s.ctx, "cut", &nt, &a);
  if (fabs(a - (1 + sqrt(2.0))) > 1e-12) fail_msg("cut area %.15g", a);
  ex = find_extract(s.ctx, "cut");
  ins_array *pl = ins_pd_find_cell_array(&ex->pd, "plane"), *mk = ins_pd_find_cell_array(&ex->pd, "marker");
  assert_non_null(pl);
  assert_non_null(mk);
  int64_t n0 = 0, gn0;
  for (int64_t t = 0; t < ex->pd.npolys; t++) n0 += ((const int32_t *)pl->data)[t] == 0;
  MPI_Allreduce(&n0, &gn0, 1, MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD);
  assert_int_equal(gn0, 2 * NX * NY); /* z = 0.41 crosses one layer: 2 triangles per hex */
  slab_free(&s);
}

/* Threshold of the nodal distance (all nodes within 0.3: a voxel ball that
 * straddles the slab boundaries): the faces between selected elements on two
 * ranks are not drawn, so the union of the ranks' surfaces is the one-process
 * SEVA answer. */
static void test_threshold_ranks(void **state) {
  (void)state;
  slab s;
  slab_make(&s, "  thr: {type: threshold, field: dist, range: [0, 0.3], fields: [marker]}\n"
                "  thr_e: {type: threshold, field: marker, range: [33, 37]}\n");
  ins_status st = ins_execute(s.ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s.ctx));
  int64_t nq, nq_e;
  double a, a_e;
  totals(s.ctx, "thr", &nq, &a);
  totals(s.ctx, "thr_e", &nq_e, &a_e);
  /* marker 33..37: i = 3..7 in layer k = 3, one hex thick: a 5 x NY x 1 slab */
  double hx = 1.0 / NX, hz = 1.0 / NZ;
  assert_int_equal(nq_e, 2 * (5 * NY + NY * 1 + 1 * 5));
  assert_true(fabs(a_e - 2 * (5 * hx * 1.0 + 1.0 * hz + hz * 5 * hx)) < 1e-12);
  /* reference: the SEVA kernel on the whole box */
  tu_box b;
  tu_box_make(&b, NX, NY, NZ, 1, 1, 1, 0);
  double *v = malloc((size_t)b.n_nodes * sizeof *v);
  for (int64_t i = 0; i < b.n_nodes; i++) v[i] = dist(b.xyz + 3 * i);
  ins_block bl = {0};
  bl.type = INS_HEX8;
  bl.npe = 8;
  bl.n = b.n_hex;
  bl.conn = (ins_view){b.conn, INS_INT64, 8};
  ins_mesh m = {0};
  m.n_nodes = b.n_nodes;
  m.x = (ins_view){b.xyz, INS_FLOAT64, 24};
  m.y = (ins_view){b.xyz + 1, INS_FLOAT64, 24};
  m.z = (ins_view){b.xyz + 2, INS_FLOAT64, 24};
  m.n_blocks = 1;
  m.blocks = &bl;
  m.n_hex = b.n_hex;
  ins_err e = {0};
  ins_seva sv = {0};
  ins_seva_state ss;
  assert_int_equal(ins_seva_build(&e, &m, &sv), INS_OK);
  assert_int_equal(ins_seva_state_init(&e, &sv, &ss), INS_OK);
  ins_field f = {0};
  f.assoc = INS_NODAL;
  f.ncomp = 1;
  f.comp[0] = (ins_view){v, INS_FLOAT64, 8};
  ins_threshold_select(&m, &f, 0, 0.3, false, NULL, NULL, ss.act, ss.shell_act, NULL, NULL);
  ins_seva_state_full(&sv, &ss);
  assert_true(ss.n_visible > 0);
  assert_int_equal(nq, ss.n_visible);
  double ra = 0;
  for (int64_t h = 0; h < b.n_hex; h++)
    for (int fc = 0; fc < 6; fc++)
      if (ss.vis[h] >> fc & 1) {
        const double *p[4];
        for (int j = 0; j < 4; j++) p[j] = b.xyz + 3 * b.conn[8 * h + ins_hex_face[fc][j]];
        double d1[3], d2[3];
        for (int d = 0; d < 3; d++) {
          d1[d] = p[2][d] - p[0][d];
          d2[d] = p[3][d] - p[1][d];
        }
        double cx = d1[1] * d2[2] - d1[2] * d2[1], cy = d1[2] * d2[0] - d1[0] * d2[2],
               cz = d1[0] * d2[1] - d1[1] * d2[0];
        ra += 0.5 * sqrt(cx * cx + cy * cy + cz * cz);
      }
  if (fabs(a - ra) > 1e-12 * ra) fail_msg("threshold area %.15g, one process %.15g", a, ra);
  ins_seva_state_free(&ss);
  ins_seva_free(&sv);
  free(v);
  tu_box_free(&b);
  slab_free(&s);
}

/* The surface extract clipped to x >= 0.35: the x = 1 face and 0.65 of the
 * four side faces remain, open at the plane. */
static void test_surface_clip(void **state) {
  (void)state;
  slab s;
  slab_make(&s, "  half: {type: surface, fields: [dist], clip: {point: [0.35, 0, 0], normal: [3, 0, 0]}}\n");
  ins_status st = ins_execute(s.ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s.ctx));
  int64_t n;
  double a;
  totals(s.ctx, "half", &n, &a);
  assert_int_equal(n, NY * NZ + 2 * (NX - 3) * NY + 2 * (NX - 3) * NZ);
  if (fabs(a - (1 + 4 * 0.65)) > 1e-12) fail_msg("clipped area %.15g", a);
  ins_extract *ex = find_extract(s.ctx, "half");
  ins_array *da = ins_pd_find_point_array(&ex->pd, "dist");
  assert_non_null(da);
  for (int64_t i = 0; i < ex->pd.npts; i++) {
    assert_true(ex->pd.pts[3 * i] >= 0.35 - 1e-15);
    assert_true(fabs(((float *)da->data)[i] - dist(ex->pd.pts + 3 * i)) < 0.02);
  }
  slab_free(&s);
}

/* A material's reference surface across slabs: the columns i >= 5 are
 * material 2; no face between two of its elements on two ranks is drawn.
 * Its feature edges are the 12 edges of that box. */
static void test_reference_ranks(void **state) {
  (void)state;
  slab s;
  slab_make(&s, "  m2: {type: reference, material: 2, fields: [dist]}\n"
                "  m2_edges: {type: edges, of: m2}\n"
                "  outline: {type: edges}\n");
  ins_status st = ins_execute(s.ctx, 0, 0.0);
  if (st != INS_OK) fail_msg("execute: %s", ins_last_error(s.ctx));
  int64_t n;
  double a;
  totals(s.ctx, "m2", &n, &a);
  int m = NX - 5;
  assert_int_equal(n, 2 * (m * NY + NY * NZ + NZ * m));
  double w = (double)m / NX;
  if (fabs(a - 2 * (w + 1 + w)) > 1e-12) fail_msg("reference area %.15g", a);
  ins_extract *ex = find_extract(s.ctx, "m2_edges");
  int64_t nl = ex->pd.nlines, gnl;
  MPI_Allreduce(&nl, &gnl, 1, MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD);
  /* the slabs' open rims along the partition seams are not boundary edges */
  assert_int_equal(gnl, 4 * (m + NY + NZ));
  ex = find_extract(s.ctx, "outline");
  nl = ex->pd.nlines;
  MPI_Allreduce(&nl, &gnl, 1, MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD);
  assert_int_equal(gnl, 4 * (NX + NY + NZ));
  slab_free(&s);
}


/* Two polydata are the same to the bit: points, polygons, arrays by name. */
static void assert_same_pd(const ins_polydata *a, const ins_polydata *b) {
  assert_int_equal(a->npts, b->npts);
  assert_int_equal(a->npolys, b->npolys);
  assert_true(a->npts == 0 || memcmp(a->pts, b->pts, (size_t)(3 * a->npts) * sizeof *a->pts) == 0);
  assert_true(a->npolys == 0 || memcmp(a->poly_off, b->poly_off,
                                       (size_t)(a->npolys + 1) * sizeof *a->poly_off) == 0);
  assert_true(a->npolys == 0 ||
              memcmp(a->poly_conn, b->poly_conn,
                     (size_t)a->poly_off[a->npolys] * sizeof *a->poly_conn) == 0);
  assert_int_equal(a->npa, b->npa);
  assert_int_equal(a->nca, b->nca);
  for (int k = 0; k < a->npa + a->nca; k++) {
    const ins_array *x = k < a->npa ? &a->pa[k] : &a->ca[k - a->npa];
    const ins_array *y = k < a->npa ? &b->pa[k] : &b->ca[k - a->npa];
    assert_string_equal(x->name, y->name);
    assert_int_equal(x->n, y->n);
    assert_int_equal(x->ncomp, y->ncomp);
    assert_int_equal(x->type, y->type);
    size_t sz = (size_t)x->n * (size_t)x->ncomp * ins_dtype_size(x->type);
    if (sz && memcmp(x->data, y->data, sz) != 0) fail_msg("array %s differs", x->name);
  }
}

/* Static coordinates: the cut plane keeps its geometry across steps and only
 * re-interpolates the fields; it equals a fresh cut (a context without the
 * declaration) after the fields change, after elements fail (the kept
 * geometry is dropped and rebuilt) and on the steps after. */
static void test_cut_cache(void **state) {
  (void)state;
  const char *cfg = "  cut:\n"
                    "    type: cutplane\n"
                    "    fields: [dist, velocity, marker]\n"
                    "    planes:\n"
                    "      - {point: [0.5, 0.5, 0.43], normal: [0.1, 0.2, 1]}\n"
                    "      - {point: [0.37, 0.5, 0.5], normal: [1, 0.3, 0]}\n";
  slab sa, sb; /* sa: static coordinates (kept cut), sb: a fresh cut every step */
  slab_make(&sa, cfg);
  slab_make(&sb, cfg);
  assert_int_equal(ins_mesh_set_coords_static(sa.ctx, 1), INS_OK);
  int64_t nh = sa.b.n_hex, nn = sa.b.n_nodes;
  uint8_t *act[2];
  slab *sl[2] = {&sa, &sb};
  for (int k = 0; k < 2; k++) {
    act[k] = malloc((size_t)nh + 1);
    memset(act[k], 1, (size_t)nh + 1);
    assert_int_equal(ins_block_set_activity(sl[k]->ctx, sl[k]->blk, INS_UINT8, act[k]), INS_OK);
  }
  ins_extract *ca = find_extract(sa.ctx, "cut"), *cb = find_extract(sb.ctx, "cut");
  int64_t ntri[5], expect = 0;
  double area[5];
  for (int step = 1; step <= 5; step++) {
    bool changed = false; /* this rank's activity changes at this step */
    if (step == 2 || step == 4) /* new field values */
      for (int k = 0; k < 2; k++) {
        for (int64_t i = 0; i < nn; i++) {
          sl[k]->dist[i] += 0.01 * step * sin(7.0 * (double)i);
          sl[k]->vel[3 * i + 2] = 0.1 * step;
        }
        for (int64_t e = 0; e < nh; e++) sl[k]->marker[e] += step;
      }
    if (step == 3) /* elements fail: every third of the layers k = 4, 5 */
      for (int k = 0; k < 2; k++)
        for (int64_t e = 0; e < nh; e++) {
          int64_t g = sa.b.egid[e] - 1, layer = g / (NX * NY);
          if ((layer == 4 || layer == 5) && g % 3 == 0) {
            act[k][e] = 0;
            changed = true;
          }
        }
    for (int k = 0; k < 2; k++) {
      ins_status st = ins_execute(sl[k]->ctx, step, 0.1 * step);
      if (st != INS_OK) fail_msg("execute: %s", ins_last_error(sl[k]->ctx));
    }
    assert_same_pd(&ca->pd, &cb->pd);
    totals(sa.ctx, "cut", &ntri[step - 1], &area[step - 1]);
    /* the kept geometry is reused after the first step unless this rank's
     * activity changed, never without the declaration */
    if (step > 1 && !changed) expect++;
    assert_int_equal(ins_cutplane_reused(ca), expect);
    assert_int_equal(ins_cutplane_reused(cb), 0);
  }
  int64_t nchanged = expect < 4, gchanged;
  MPI_Allreduce(&nchanged, &gchanged, 1, MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD);
  assert_true(gchanged >= 1); /* some rank rebuilt its cut at step 3 */
  assert_true(ntri[0] > 0);
  assert_int_equal(ntri[1], ntri[0]);
  assert_true(ntri[2] < ntri[1]); /* failed elements are not cut */
  assert_true(area[2] < area[1] - 1e-3);
  assert_int_equal(ntri[4], ntri[2]);
  for (int k = 0; k < 2; k++) free(act[k]);
  slab_free(&sa);
  slab_free(&sb);
}

static int ranks(void **state) {
  (void)state;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  return 0;
}

int main(int argc, char **argv) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_iso_cut_ranks),
      cmocka_unit_test(test_threshold_ranks),
      cmocka_unit_test(test_surface_clip),
      cmocka_unit_test(test_reference_ranks),
      cmocka_unit_test(test_cut_cache),
  };
  return TU_MPI_MAIN("/tmp/ins_volume_XXXXXX", out_dir, tests, ranks);
}
