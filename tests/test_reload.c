/* Reloading the config during a run, at 1, 2 and 4 ranks: ins_context_reconfigure
 * (valid, then invalid, then valid) and output.reload (the config file
 * rewritten mid-run) change the outputs at the right steps, the invalid one is
 * refused with file:line:col and changes nothing, and the unchanged extract's
 * series goes on without a gap. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include "context.h"
#include "render_util.h"
#include "testutil.h"

static int rank, size;

typedef struct part_mesh {
  int64_t nn, ne;
  double *xyz;
  int64_t *conn, *gid;
} part_mesh;

/* An nx*ny*nz box split in x-slabs over the ranks. */
static void make_part(part_mesh *p, int nx, int ny, int nz) {
  tu_box b;
  tu_box_make(&b, nx, ny, nz, 2.0, 1.0, 0.5, 0);
  int64_t *g2l = malloc((size_t)b.n_nodes * sizeof *g2l);
  for (int64_t i = 0; i < b.n_nodes; i++) g2l[i] = -1;
  p->xyz = malloc((size_t)(3 * b.n_nodes) * sizeof(double));
  p->conn = malloc((size_t)(8 * b.n_hex + 8) * sizeof(int64_t));
  p->gid = malloc((size_t)(b.n_nodes + 1) * sizeof(int64_t));
  p->nn = p->ne = 0;
  for (int64_t e = 0; e < b.n_hex; e++) {
    int i = (int)((b.egid[e] - 1) % nx);
    if (i < nx * rank / size || i >= nx * (rank + 1) / size) continue;
    for (int j = 0; j < 8; j++) {
      int64_t l = b.conn[8 * e + j];
      if (g2l[l] < 0) {
        g2l[l] = p->nn;
        memcpy(p->xyz + 3 * p->nn, b.xyz + 3 * l, 3 * sizeof(double));
        p->gid[p->nn++] = b.gid[l];
      }
      p->conn[8 * p->ne + j] = g2l[l];
    }
    p->ne++;
  }
  free(g2l);
  tu_box_free(&b);
}

static void setup_mesh(ins_context ctx, part_mesh *p) {
  int blk;
  assert_int_equal(ins_mesh_set_coords(ctx, p->nn, INS_FLOAT64, p->xyz), INS_OK);
  assert_int_equal(ins_mesh_set_global_node_ids(ctx, INS_INT64, p->gid), INS_OK);
  assert_int_equal(ins_mesh_add_block(ctx, 1, INS_HEX8, p->ne, INS_INT64, p->conn, 0, &blk),
                   INS_OK);
}

/* Steps listed in DIR/NAME.pvd (rank 0), in order; returns the count. */
static int pvd_steps(const char *dir, const char *name, int64_t *steps, int max) {
  char path[512];
  snprintf(path, sizeof path, "%s/%s.pvd", dir, name);
  FILE *f = fopen(path, "r");
  if (!f) return -1;
  char line[1024];
  int n = 0;
  while (fgets(line, sizeof line, f)) {
    char *s = strstr(line, "_s");
    char *q = strstr(line, ".pvtp");
    if (!s || !q || n == max) continue;
    steps[n++] = strtoll(s + 2, NULL, 10);
  }
  fclose(f);
  return n;
}

static const char *A = "output: {dir: DIR, every: 1}\n"
                       "extracts:\n"
                       "  skin: {type: surface}\n";
static const char *B = "output: {dir: DIR, every: 1}\n"
                       "extracts:\n"
                       "  skin: {type: surface}\n"
                       "  skin2: {type: surface, every: 2}\n";
static const char *BAD = "output: {dir: DIR, every: 1}\n"
                         "extracts:\n"
                         "  skin: {type: surface}\n"
                         "  skin2: {type: surface, colour: red}\n";

static char *with_dir(const char *t, const char *dir) {
  static char buf[4][1024];
  static int k;
  char *out = buf[k++ % 4];
  const char *at = strstr(t, "DIR");
  snprintf(out, 1024, "%.*s%s%s", (int)(at - t), t, dir, at + 3);
  return out;
}

static void reconfigure_mid_run(void **state) {
  (void)state;
  char dir[64]; /* one per rank count: reload_np1/2/4 may run at the same time */
  snprintf(dir, sizeof dir, "reload_test_api_%d", size);
  part_mesh p;
  make_part(&p, 8, 3, 2);
  ins_options o = {0};
  o.config_text = with_dir(A, dir);
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  setup_mesh(ctx, &p);
  for (int s = 0; s < 30; s++) {
    if (s == 10) assert_int_equal(ins_context_reconfigure(ctx, with_dir(B, dir)), INS_OK);
    if (s == 15) {
      assert_int_equal(ins_context_reconfigure(ctx, with_dir(BAD, dir)), INS_ERR_CONFIG);
      const char *m = ins_last_error(ctx);
      assert_non_null(strstr(m, "<reconfigure>:4:26: extracts.skin2.colour: unknown key"));
      assert_int_equal(ctx->n_extracts, 2); /* the old config stays */
    }
    if (s == 20) assert_int_equal(ins_context_reconfigure(ctx, with_dir(A, dir)), INS_OK);
    assert_int_equal(ins_execute(ctx, s, 0.1 * s), INS_OK);
  }
  ins_stats st;
  assert_int_equal(ins_get_stats(ctx, &st), INS_OK);
  assert_int_equal(st.reloads, 2);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    int64_t steps[64];
    assert_int_equal(pvd_steps(dir, "skin", steps, 64), 30);
    for (int s = 0; s < 30; s++) assert_int_equal(steps[s], s); /* continuous */
    assert_int_equal(pvd_steps(dir, "skin2", steps, 64), 5);
    for (int k = 0; k < 5; k++) assert_int_equal(steps[k], 10 + 2 * k);
  }
  free(p.xyz);
  free(p.conn);
  free(p.gid);
}

static void write_file(const char *path, const char *text) {
  char tmp[600];
  snprintf(tmp, sizeof tmp, "%s.tmp", path);
  FILE *f = fopen(tmp, "w");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
  assert_int_equal(rename(tmp, path), 0);
}

/* output.reload: rank 0 rewrites the file at steps 5 (valid), 10 (invalid) and
 * 15 (valid); the change is seen at the next step. */
static void reload_file(void **state) {
  (void)state;
  char dir[64], path[256], a[256], b[256], bad[256];
  snprintf(dir, sizeof dir, "reload_test_file_%d", size); /* reload_np1/2/4 may run together */
  snprintf(path, sizeof path, "reload_test_%d.yaml", size);
  snprintf(a, sizeof a,
           "output: {dir: %s, every: 1, reload: true}\n"
           "extracts: {skin: {type: surface}}\n",
           dir);
  snprintf(b, sizeof b,
           "output: {dir: %s, every: 1, reload: true}\n"
           "extracts: {skin: {type: surface}, skin3: {type: surface, every: 3}}\n",
           dir);
  snprintf(bad, sizeof bad,
           "output: {dir: %s, every: 1, reload: true}\n"
           "extracts: {skin: {type: surface}, skin3: {type: surfac}}\n",
           dir);
  if (rank == 0) write_file(path, a);
  MPI_Barrier(MPI_COMM_WORLD);
  part_mesh p;
  make_part(&p, 8, 3, 2);
  ins_options o = {0};
  o.config_path = path;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  setup_mesh(ctx, &p);
  for (int s = 0; s < 24; s++) {
    if (rank == 0 && (s == 5 || s == 10 || s == 15)) {
      struct timespec ts = {0, 20000000}; /* a later modification time */
      nanosleep(&ts, NULL);
      write_file(path, s == 5 ? b : s == 10 ? bad : a);
    }
    assert_int_equal(ins_execute(ctx, s, 0.1 * s), INS_OK);
    if (s == 5 || s == 10) assert_int_equal(ctx->n_extracts, 2);
    if (s == 15) assert_int_equal(ctx->n_extracts, 1);
  }
  ins_stats st;
  assert_int_equal(ins_get_stats(ctx, &st), INS_OK);
  assert_int_equal(st.reloads, 2);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    int64_t steps[64];
    assert_int_equal(pvd_steps(dir, "skin", steps, 64), 24);
    for (int s = 0; s < 24; s++) assert_int_equal(steps[s], s);
    /* skin3 from step 5 to 14 at its cadence: 6, 9, 12 */
    assert_int_equal(pvd_steps(dir, "skin3", steps, 64), 3);
    assert_int_equal(steps[0], 6);
    assert_int_equal(steps[1], 9);
    assert_int_equal(steps[2], 12);
    unlink(path);
  }
  free(p.xyz);
  free(p.conn);
  free(p.gid);
}

/* Scenes change during the run.  At step 4 "view" changes its colour map
 * (its PNG sequence goes on: frames 0-3 alike, 4-7 alike and different),
 * "gone" is removed (4 frames), "fresh" is added (4 frames from 0), and the
 * scenes are reordered, so the trigger's gated scene "lit" moves from index 2
 * to 1 and must still be the one its window opens at step 6 (2 frames).  At
 * step 8 a new image size and then new recorders for "view" are refused
 * (named) and the old scenes stay (frame 8 is frame 7 again). */
static const char *SA =
    "output: {dir: DIR, every: 1}\n"
    "extracts: {skin: {type: surface, fields: [pressure]}}\n"
    "triggers: {late: {when: step >= 6, enable: [lit], window: {steps: 100}}}\n"
    "scenes:\n"
    "  view:\n"
    "    extracts: [skin]\n"
    "    color_by: {field: pressure, range: [0, 2], colormap: viridis}\n"
    "    annotation: false\n"
    "    image: {width: 48, height: 32}\n"
    "    recorder: {type: png}\n"
    "  gone: {extracts: [skin], image: {width: 32, height: 32}, recorder: {type: png}}\n"
    "  lit: {extracts: [skin], image: {width: 32, height: 32}, recorder: {type: png}}\n";
static const char *SB =
    "output: {dir: DIR, every: 1}\n"
    "extracts: {skin: {type: surface, fields: [pressure]}}\n"
    "triggers: {late: {when: step >= 6, enable: [lit], window: {steps: 100}}}\n"
    "scenes:\n"
    "  fresh: {extracts: [skin], image: {width: 32, height: 32}, recorder: {type: png}}\n"
    "  lit: {extracts: [skin], image: {width: 32, height: 32}, recorder: {type: png}}\n"
    "  view:\n"
    "    extracts: [skin]\n"
    "    color_by: {field: pressure, range: [0, 2], colormap: cool_warm}\n"
    "    annotation: false\n"
    "    image: {width: 48, height: 32}\n"
    "    recorder: {type: png}\n";

static char *replace1(const char *t, const char *from, const char *to) {
  static char buf[4][2048];
  static int k;
  char *out = buf[k++ % 4];
  const char *at = strstr(t, from);
  snprintf(out, 2048, "%.*s%s%s", (int)(at - t), t, to, at + strlen(from));
  return out;
}

#ifdef INS_HAVE_PNG
static int frame_count(const char *dir, const char *scene) {
  int n = 0;
  for (;; n++) {
    char path[600];
    snprintf(path, sizeof path, "%s/%s/frame_%06d.png", dir, scene, n);
    if (access(path, F_OK) != 0) return n;
  }
}

static int64_t frame_diff(const char *dir, const char *scene, int a, int b) {
  char pa[600], pb[600];
  snprintf(pa, sizeof pa, "%s/%s/frame_%06d.png", dir, scene, a);
  snprintf(pb, sizeof pb, "%s/%s/frame_%06d.png", dir, scene, b);
  uint8_t *ia = NULL, *ib = NULL;
  int wa = 0, ha = 0, wb = 0, hb = 0;
  assert_int_equal(ru_png_read(pa, &ia, &wa, &ha), 0);
  assert_int_equal(ru_png_read(pb, &ib, &wb, &hb), 0);
  assert_int_equal(wa, wb);
  assert_int_equal(ha, hb);
  int64_t d = ru_diff(ia, ib, (int64_t)wa * ha, 0);
  free(ia);
  free(ib);
  return d;
}
#endif

#ifdef INS_HAVE_PNG
static void scenes_case(bool async) {
  char dir[64]; /* one per rank count: the np variants may run at once */
  snprintf(dir, sizeof dir, "reload_test_scenes%s_%d", async ? "_async" : "", size);
  part_mesh p;
  make_part(&p, 8, 3, 2);
  double *pres = malloc((size_t)(p.nn + 1) * sizeof *pres);
  for (int64_t i = 0; i < p.nn; i++) pres[i] = p.xyz[3 * i]; /* x, 0..2 */
  ins_options o = {0};
  const char *sa = with_dir(SA, dir), *sb = with_dir(SB, dir);
  if (async) { /* frames recorded on the writer thread: drained before scenes move */
    sa = replace1(sa, "every: 1}", "every: 1, async: true}");
    sb = replace1(sb, "every: 1}", "every: 1, async: true}");
  }
  o.config_text = sa;
  ins_context ctx;
  assert_int_equal(ins_context_create_ext(MPI_COMM_WORLD, &o, &ctx), INS_OK);
  setup_mesh(ctx, &p);
  assert_int_equal(ins_field_nodal(ctx, "pressure", INS_SCALAR, INS_FLOAT64, pres), INS_OK);
  for (int s = 0; s < 10; s++) {
    if (s == 4) assert_int_equal(ins_context_reconfigure(ctx, sb), INS_OK);
    if (s == 8) {
      assert_int_equal(ins_context_reconfigure(ctx, replace1(sb, "width: 48", "width: 64")),
                       INS_ERR_CONFIG);
      assert_non_null(strstr(ins_last_error(ctx), "scene 'view': the image size cannot change"));
      assert_int_equal(
          ins_context_reconfigure(ctx, replace1(sb, "height: 32}\n    recorder: {type: png}",
                                                "height: 32}\n    recorder: {type: null}")),
          INS_ERR_CONFIG);
      assert_non_null(strstr(ins_last_error(ctx), "scene 'view': its recorders cannot change"));
    }
    ins_status xs = ins_execute(ctx, s, 0.1 * s);
    if (xs != INS_OK) fprintf(stderr, "step %d: %s\n", s, ins_last_error(ctx));
    assert_int_equal(xs, INS_OK);
  }
  ins_stats st;
  assert_int_equal(ins_get_stats(ctx, &st), INS_OK);
  assert_int_equal(st.reloads, 1);
  assert_int_equal(ins_context_destroy(&ctx), INS_OK);
  if (rank == 0) {
    assert_int_equal(frame_count(dir, "view"), 10);
    assert_int_equal(frame_count(dir, "gone"), 4);
    assert_int_equal(frame_count(dir, "fresh"), 6);
    assert_int_equal(frame_count(dir, "lit"), 4); /* steps 6-9 */
    for (int k = 1; k < 4; k++) assert_int_equal(frame_diff(dir, "view", 0, k), 0);
    for (int k = 5; k < 10; k++) assert_int_equal(frame_diff(dir, "view", 4, k), 0);
    assert_true(frame_diff(dir, "view", 0, 4) > 100); /* viridis -> cool_warm */
  }
  free(pres);
  free(p.xyz);
  free(p.conn);
  free(p.gid);
}
#endif

static void reload_scenes(void **state) {
  (void)state;
#ifndef INS_HAVE_PNG
  skip();
#else
  if (!ins_render_available()) skip();
  scenes_case(false);
  scenes_case(true);
#endif
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(reconfigure_mid_run),
      cmocka_unit_test(reload_file),
      cmocka_unit_test(reload_scenes),
  };
  int r = cmocka_run_group_tests(tests, NULL, NULL);
  MPI_Finalize();
  return r;
}
