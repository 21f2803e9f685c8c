/* Tests of insitu/seva.c: face pairing, degenerate hexes, shells on faces,
 * duplicate elements, and the incremental state against full rebuilds. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "alloc.h"
#include "clock.h"
#include "seva.h"
#include "testutil.h"

/* A hand-made mesh: coordinates are irrelevant to SEVA, only connectivity. */
typedef struct tmesh {
  ins_mesh m;
  ins_block blk[4];
  double xyz[3];
} tmesh;

static void tmesh_init(tmesh *t, int64_t n_nodes) {
  memset(t, 0, sizeof *t);
  t->m.n_nodes = n_nodes;
  t->m.x = (ins_view){t->xyz, INS_FLOAT64, 0};
  t->m.y = (ins_view){t->xyz + 1, INS_FLOAT64, 0};
  t->m.z = (ins_view){t->xyz + 2, INS_FLOAT64, 0};
  t->m.blocks = t->blk;
}

/* Append a block; conn is INT64 (or INT32 when c32 is given), 0-based unless base. */
static void tmesh_block(tmesh *t, ins_elem_type type, int64_t n, const void *conn, ins_dtype ct,
                        int base) {
  ins_block *b = &t->blk[t->m.n_blocks++];
  b->id = t->m.n_blocks;
  b->type = type;
  b->npe = type == INS_HEX8 ? 8 : type == INS_QUAD4 ? 4 : 2;
  b->n = n;
  b->conn = (ins_view){conn, ct, (int64_t)ins_dtype_size(ct)};
  b->base = base;
  b->material = b->id;
  int64_t *tot = type == INS_HEX8 ? &t->m.n_hex : type == INS_QUAD4 ? &t->m.n_shell : &t->m.n_beam;
  b->first = *tot;
  *tot += n;
}

typedef struct built {
  ins_seva s;
  ins_seva_state st;
} built;

static void build_all(const ins_mesh *m, built *b) {
  ins_err e = {0};
  assert_int_equal(ins_seva_build(&e, m, &b->s), INS_OK);
  assert_int_equal(ins_seva_state_init(&e, &b->s, &b->st), INS_OK);
}

static void built_free(built *b) {
  ins_seva_state_free(&b->st);
  ins_seva_free(&b->s);
}

/* Pairing is symmetric. */
static void check_symmetric(const ins_seva *s) {
  for (int64_t i = 0; i < 6 * s->n_hex; i++)
    if (s->nbr[i] >= 0)
      assert_int_equal(s->nbr[s->nbr[i]], i);
}

static int64_t popcount_vis(const ins_seva *s, const ins_seva_state *st) {
  int64_t n = 0;
  for (int64_t h = 0; h < s->n_hex; h++)
    n += __builtin_popcount(st->vis[h]);
  return n;
}

/* Distinct nodes of face f of hex h in a block with INT64 conn. */
static int face_distinct(const int64_t *conn, int64_t h, int f) {
  int64_t v[4];
  int n = 0;
  for (int j = 0; j < 4; j++) {
    int64_t x = conn[8 * h + ins_hex_face[f][j]];
    int seen = 0;
    for (int k = 0; k < n; k++)
      seen |= v[k] == x;
    if (!seen)
      v[n++] = x;
  }
  return n;
}

static void test_boxes(void **state) {
  (void)state;
  /* the last is large enough for the threaded passes */
  const int sz[][3] = {{1, 1, 1},    {2, 1, 1},  {2, 3, 4},   {5, 1, 7},
                       {10, 10, 10}, {17, 3, 9}, {31, 29, 30}};
  for (size_t i = 0; i < sizeof sz / sizeof sz[0]; i++)
    for (unsigned seed = 0; seed < 3; seed++) {
      const int nx = sz[i][0], ny = sz[i][1], nz = sz[i][2];
      tu_box bx;
      tu_box_make(&bx, nx, ny, nz, 1, 1, 1, seed * 7919u);
      tmesh t;
      tmesh_init(&t, bx.n_nodes);
      tmesh_block(&t, INS_HEX8, bx.n_hex, bx.conn, INS_INT64, 0);
      built b;
      build_all(&t.m, &b);
      const int64_t want = 2 * ((int64_t)nx * ny + (int64_t)ny * nz + (int64_t)nz * nx);
      assert_int_equal(b.st.n_visible, want);
      assert_int_equal(popcount_vis(&b.s, &b.st), want);
      assert_int_equal(b.s.n_dup_faces, 0);
      int64_t paired = 0, bnd = 0;
      for (int64_t k = 0; k < 6 * bx.n_hex; k++) {
        paired += b.s.nbr[k] >= 0;
        bnd += b.s.nbr[k] == INS_NBR_BOUNDARY;
      }
      assert_int_equal(bnd, want);
      assert_int_equal(paired, 6 * bx.n_hex - want);
      check_symmetric(&b.s);
      built_free(&b);
      tu_box_free(&bx);
    }
}

/* Same box split into two hex blocks, one 1-based with 32-bit connectivity:
 * global hex numbering is block->first + local index. */
static void test_two_blocks(void **state) {
  (void)state;
  tu_box bx;
  tu_box_make(&bx, 4, 3, 2, 1, 1, 1, 5);
  const int64_t n0 = 10, n1 = bx.n_hex - n0;
  int32_t *c1 = malloc((size_t)(8 * n1) * sizeof *c1);
  for (int64_t i = 0; i < 8 * n1; i++)
    c1[i] = (int32_t)bx.conn[8 * n0 + i] + 1;
  tmesh t;
  tmesh_init(&t, bx.n_nodes);
  tmesh_block(&t, INS_HEX8, n0, bx.conn, INS_INT64, 0);
  tmesh_block(&t, INS_HEX8, n1, c1, INS_INT32, 1);
  built b;
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 2 * (4 * 3 + 3 * 2 + 2 * 4));
  /* fail hex 0 of block 2 (global n0): its faces' partners appear */
  int64_t h = n0, exposed = 0;
  for (int f = 0; f < 6; f++)
    exposed += b.s.nbr[6 * h + f] >= 0 ? 1 : -1;
  b.st.act[h] = 0;
  ins_seva_state_update(&b.s, &b.st, &h, 1, NULL, 0);
  assert_int_equal(b.st.n_visible, 2 * (4 * 3 + 3 * 2 + 2 * 4) + exposed);
  built_free(&b);
  free(c1);
  tu_box_free(&bx);
}

static void test_single_and_pair(void **state) {
  (void)state;
  /* 3---2---5      two hexes sharing face 1-2-6-5 of the first
   * |   |   |      (bottom nodes 0..5, top nodes 6..11)
   * 0---1---4 */
  const int64_t conn[16] = {0, 1, 2, 3, 6, 7, 8, 9, 1, 4, 5, 2, 7, 10, 11, 8};
  tmesh t;
  tmesh_init(&t, 12);
  tmesh_block(&t, INS_HEX8, 1, conn, INS_INT64, 0);
  built b;
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 6);
  assert_int_equal(b.st.vis[0], 0x3f);
  built_free(&b);

  tmesh_init(&t, 12);
  tmesh_block(&t, INS_HEX8, 2, conn, INS_INT64, 0);
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 10);
  /* face 1 of hex 0 is face 3 of hex 1 */
  assert_int_equal(b.s.nbr[1], 6 + 3);
  assert_int_equal(b.s.nbr[6 + 3], 1);
  assert_int_equal(ins_seva_face_count(&b.s, &b.st, 1), 2);
  assert_int_equal(ins_seva_face_count(&b.s, &b.st, 0), 1);
  /* hex 1 fails: hex 0 alone, all 6 faces */
  int64_t h = 1;
  b.st.act[1] = 0;
  ins_seva_state_update(&b.s, &b.st, &h, 1, NULL, 0);
  assert_int_equal(b.st.n_visible, 6);
  assert_int_equal(b.st.vis[0], 0x3f);
  assert_int_equal(b.st.vis[1], 0);
  assert_int_equal(ins_seva_face_count(&b.s, &b.st, 1), 1);
  assert_int_equal(ins_seva_face_count(&b.s, &b.st, 6), 0);
  /* both fail: nothing */
  h = 0;
  b.st.act[0] = 0;
  ins_seva_state_update(&b.s, &b.st, &h, 1, NULL, 0);
  assert_int_equal(b.st.n_visible, 0);
  /* hex 1 comes back (0 -> 1) */
  h = 1;
  b.st.act[1] = 1;
  ins_seva_state_update(&b.s, &b.st, &h, 1, NULL, 0);
  assert_int_equal(b.st.n_visible, 6);
  assert_int_equal(b.st.vis[1], 0x3f);
  built_free(&b);
}

static void test_degenerate(void **state) {
  (void)state;
  /* wedge written as a hex: triangle 0 1 2 below, 3 4 5 above */
  const int64_t wedge[8] = {0, 1, 2, 2, 3, 4, 5, 5};
  tmesh t;
  tmesh_init(&t, 6);
  tmesh_block(&t, INS_HEX8, 1, wedge, INS_INT64, 0);
  built b;
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 5);
  int tri = 0, quad = 0;
  for (int f = 0; f < 6; f++) {
    if (b.st.vis[0] & (1 << f)) {
      int n = face_distinct(wedge, 0, f);
      tri += n == 3;
      quad += n == 4;
    } else {
      assert_int_equal(b.s.nbr[f], INS_NBR_DEGENERATE);
      assert_int_equal(ins_seva_face_count(&b.s, &b.st, f), 0);
    }
  }
  assert_int_equal(tri, 2);
  assert_int_equal(quad, 3);
  built_free(&b);

  /* tet: 0 1 2 base, apex 3 */
  const int64_t tet[8] = {0, 1, 2, 2, 3, 3, 3, 3};
  tmesh_init(&t, 4);
  tmesh_block(&t, INS_HEX8, 1, tet, INS_INT64, 0);
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 4);
  for (int f = 0; f < 6; f++)
    if (b.st.vis[0] & (1 << f))
      assert_int_equal(face_distinct(tet, 0, f), 3);
  built_free(&b);

  /* a wedge on the top face 4 5 6 7 of a hex, ridge 8-9:
   *   hex faces 5 + wedge faces 4 (its quad bottom is glued) = 9 */
  const int64_t hw[16] = {0, 1, 2, 3, 4, 5, 6, 7, 4, 5, 6, 7, 8, 8, 9, 9};
  tmesh_init(&t, 10);
  tmesh_block(&t, INS_HEX8, 2, hw, INS_INT64, 0);
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 9);
  assert_int_equal(b.s.nbr[5], 6 + 4);
  check_symmetric(&b.s);
  built_free(&b);

  /* two wedges glued by their triangle 3 4 5: 5 + 5 - 2 */
  const int64_t ww[16] = {0, 1, 2, 2, 3, 4, 5, 5, 3, 4, 5, 5, 6, 7, 8, 8};
  tmesh_init(&t, 9);
  tmesh_block(&t, INS_HEX8, 2, ww, INS_INT64, 0);
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 8);
  assert_int_equal(b.s.nbr[5], 6 + 4); /* top triangle of A = bottom triangle of B */
  /* a triangle never pairs with a quad holding the same three nodes */
  const int64_t tq[16] = {0, 1, 2, 2, 3, 4, 5, 5, 0, 1, 2, 6, 7, 8, 9, 10};
  built_free(&b);
  tmesh_init(&t, 11);
  tmesh_block(&t, INS_HEX8, 2, tq, INS_INT64, 0);
  build_all(&t.m, &b);
  assert_int_equal(b.st.n_visible, 11);
  built_free(&b);
}

static void test_shell_cover(void **state) {
  (void)state;
  const int64_t conn[16] = {0, 1, 2, 3, 6, 7, 8, 9, 1, 4, 5, 2, 7, 10, 11, 8};
  /* shell 0 on the top of hex 0 (another rotation of its nodes), shell 1 on
   * the shared face, shell 2 floating, shell 3 on the top of hex 1 */
  const int64_t sh[16] = {7, 8, 9, 6, 1, 2, 8, 7, 0, 4, 10, 6, 7, 10, 11, 8};
  tmesh t;
  tmesh_init(&t, 12);
  tmesh_block(&t, INS_HEX8, 2, conn, INS_INT64, 0);
  tmesh_block(&t, INS_QUAD4, 4, sh, INS_INT64, 0);
  built b;
  build_all(&t.m, &b);
  assert_int_equal(b.s.n_cover, 4); /* top 0, shared face twice, top 1 */
  for (int64_t i = 1; i < b.s.n_cover; i++)
    assert_true(b.s.cover_slot[i - 1] <= b.s.cover_slot[i]);
  assert_int_equal(b.st.n_visible, 10 - 2);
  assert_int_equal(b.st.vis[0] & (1 << 5), 0);
  /* shell 0 fails: hex 0's top is drawn again */
  int64_t s = 0;
  b.st.shell_act[0] = 0;
  ins_seva_state_update(&b.s, &b.st, NULL, 0, &s, 1);
  assert_int_equal(b.st.n_visible, 10 - 1);
  assert_true(b.st.vis[0] & (1 << 5));
  /* hex 1 fails: the shared face of hex 0 is exposed but covered by shell 1 */
  int64_t h = 1;
  b.st.act[1] = 0;
  ins_seva_state_update(&b.s, &b.st, &h, 1, NULL, 0);
  assert_int_equal(b.st.n_visible, 5);
  assert_int_equal(b.st.vis[0] & (1 << 1), 0);
  /* shell 1 fails too: now that face is drawn */
  s = 1;
  b.st.shell_act[1] = 0;
  ins_seva_state_update(&b.s, &b.st, NULL, 0, &s, 1);
  assert_int_equal(b.st.n_visible, 6);
  assert_true(b.st.vis[0] & (1 << 1));
  /* full rebuild agrees */
  uint8_t v[2] = {b.st.vis[0], b.st.vis[1]};
  ins_seva_state_full(&b.s, &b.st);
  assert_int_equal(b.st.vis[0], v[0]);
  assert_int_equal(b.st.vis[1], v[1]);
  assert_int_equal(b.st.n_visible, 6);
  built_free(&b);
}

static void test_duplicates(void **state) {
  (void)state;
  const int64_t one[8] = {0, 1, 2, 3, 4, 5, 6, 7};
  int64_t three[24];
  for (int i = 0; i < 24; i++)
    three[i] = one[i % 8];
  tmesh t;
  tmesh_init(&t, 8);
  tmesh_block(&t, INS_HEX8, 3, three, INS_INT64, 0);
  built b;
  build_all(&t.m, &b);
  /* each face three times: the first two pair, the third is boundary */
  assert_int_equal(b.s.n_dup_faces, 6);
  assert_int_equal(b.st.n_visible, 6);
  assert_int_equal(b.st.vis[2], 0x3f);
  for (int f = 0; f < 6; f++)
    assert_int_equal(b.s.nbr[f], 6 + f);
  built_free(&b);
}

/* Copies of interior hexes appended to a large (threaded) box: each face of a
 * copy is found three times; the two smallest slots pair, so the copies'
 * faces are drawn. */
static void test_duplicates_large(void **state) {
  (void)state;
  const int n = 30;
  tu_box bx;
  tu_box_make(&bx, n, n, n, 1, 1, 1, 77);
  enum { NCOPY = 5 };
  int64_t *conn = malloc((size_t)(8 * (bx.n_hex + NCOPY)) * sizeof *conn);
  memcpy(conn, bx.conn, (size_t)(8 * bx.n_hex) * sizeof *conn);
  int copies = 0;
  for (int64_t e = 0; e < bx.n_hex && copies < NCOPY; e++) {
    int64_t sidx = bx.egid[e] - 1;
    int i = (int)(sidx % n), j = (int)(sidx / n % n), k = (int)(sidx / n / n);
    if (i == 0 || j == 0 || k == 0 || i == n - 1 || j == n - 1 || k == n - 1 || (i + j + k) % 7)
      continue;
    memcpy(conn + 8 * (bx.n_hex + copies), bx.conn + 8 * e, 8 * sizeof *conn);
    copies++;
  }
  assert_int_equal(copies, NCOPY);
  tmesh t;
  tmesh_init(&t, bx.n_nodes);
  tmesh_block(&t, INS_HEX8, bx.n_hex + NCOPY, conn, INS_INT64, 0);
  built b;
  build_all(&t.m, &b);
  assert_int_equal(b.s.n_dup_faces, 6 * NCOPY);
  assert_int_equal(b.st.n_visible, 6 * n * n + 6 * NCOPY);
  for (int c = 0; c < NCOPY; c++)
    assert_int_equal(b.st.vis[bx.n_hex + c], 0x3f);
  check_symmetric(&b.s);
  built_free(&b);
  free(conn);
  tu_box_free(&bx);
}

static void test_bad_mesh(void **state) {
  (void)state;
  const int64_t conn[8] = {0, 1, 2, 3, 4, 5, 6, 8};
  tmesh t;
  tmesh_init(&t, 8);
  tmesh_block(&t, INS_HEX8, 1, conn, INS_INT64, 0);
  ins_err e = {0};
  ins_seva s;
  int64_t live = ins__alloc_live_bytes();
  assert_int_equal(ins_seva_build(&e, &t.m, &s), INS_ERR_MESH);
  assert_non_null(strstr(e.msg, "out of range"));
  assert_null(s.nbr);
  assert_int_equal(ins__alloc_live_bytes(), live);
}

/* Every allocation of a build may fail: NOMEM, nothing leaked. */
static void test_nomem(void **state) {
  (void)state;
  tu_box bx;
  tu_box_make(&bx, 3, 2, 2, 1, 1, 1, 3);
  const int64_t sh[8] = {bx.conn[0], bx.conn[1], bx.conn[5],  bx.conn[4],
                         bx.conn[8], bx.conn[9], bx.conn[13], bx.conn[12]};
  tmesh t;
  tmesh_init(&t, bx.n_nodes);
  tmesh_block(&t, INS_HEX8, bx.n_hex, bx.conn, INS_INT64, 0);
  tmesh_block(&t, INS_QUAD4, 2, sh, INS_INT64, 0);
  int64_t live = ins__alloc_live_bytes();
  int failures = 0;
  for (long n = 1; n < 40; n++) {
    ins_err e = {0};
    ins_seva s;
    ins_seva_state st;
    ins__alloc_fail_at(n);
    ins_status rc = ins_seva_build(&e, &t.m, &s);
    if (rc == INS_OK) {
      rc = ins_seva_state_init(&e, &s, &st);
      if (rc == INS_OK)
        ins_seva_state_free(&st);
      ins_seva_free(&s);
    }
    ins__alloc_fail_at(0);
    if (rc != INS_OK) {
      assert_int_equal(rc, INS_ERR_NOMEM);
      failures++;
    }
    assert_int_equal(ins__alloc_live_bytes(), live);
  }
  assert_true(failures >= 5);
  tu_box_free(&bx);
}

/* Persistent memory per hex: at most 32 bytes (topology + one state). */
static void test_memory(void **state) {
  (void)state;
  tu_box bx;
  tu_box_make(&bx, 20, 20, 20, 1, 1, 1, 11);
  tmesh t;
  tmesh_init(&t, bx.n_nodes);
  tmesh_block(&t, INS_HEX8, bx.n_hex, bx.conn, INS_INT64, 0);
  int64_t live = ins__alloc_live_bytes();
  built b;
  build_all(&t.m, &b);
  int64_t used = ins__alloc_live_bytes() - live;
  int64_t arrays = 6 * b.s.n_hex * (int64_t)sizeof *b.s.nbr + 2 * b.s.n_hex;
  assert_true(arrays <= 32 * b.s.n_hex);
  assert_true(used <= 32 * b.s.n_hex);
  built_free(&b);
  assert_int_equal(ins__alloc_live_bytes(), live);
  tu_box_free(&bx);
}

/* Random failures and revivals of hexes, shells and remote partners; after
 * every change the incremental state equals a full recompute. */
static void test_random_updates(void **state) {
  (void)state;
  const int nx = 7, ny = 6, nz = 5;
  tu_box bx;
  tu_box_make(&bx, nx, ny, nz, 1, 1, 1, 1234);
  /* shells on random hex faces (boundary and interior) plus one duplicate */
  uint64_t rng = 99;
  enum { NSH = 40 };
  int64_t sh[4 * NSH];
  for (int i = 0; i < NSH; i++) {
    int64_t h = (int64_t)(tu_rand(&rng) % (uint64_t)bx.n_hex);
    int f = (int)(tu_rand(&rng) % 6);
    int rot = (int)(tu_rand(&rng) % 4);
    for (int j = 0; j < 4; j++)
      sh[4 * i + j] = bx.conn[8 * h + ins_hex_face[f][(j + rot) % 4]];
    if (i == NSH - 1)
      for (int j = 0; j < 4; j++)
        sh[4 * i + j] = sh[j];
  }
  tmesh t;
  tmesh_init(&t, bx.n_nodes);
  tmesh_block(&t, INS_HEX8, bx.n_hex, bx.conn, INS_INT64, 0);
  tmesh_block(&t, INS_QUAD4, NSH, sh, INS_INT64, 0);
  ins_err e = {0};
  ins_seva s;
  assert_int_equal(ins_seva_build(&e, &t.m, &s), INS_OK);
  assert_true(s.n_cover >= NSH);
  /* pretend some boundary faces are paired with another rank: every slot k
   * with 7k % 3 == 0, listed in descending slot order */
  int64_t nr = 0;
  for (int64_t k = 0; k < 6 * s.n_hex; k++)
    nr += s.nbr[k] == INS_NBR_BOUNDARY && (k * 7 % 3) == 0;
  s.remote_slot = ins_malloc((size_t)nr * sizeof(int32_t));
  s.remote_rank = ins_malloc((size_t)nr * sizeof(int32_t));
  s.remote_sorted = ins_malloc((size_t)nr * sizeof(int32_t));
  nr = 0;
  for (int64_t k = 6 * s.n_hex - 1; k >= 0; k--)
    if (s.nbr[k] == INS_NBR_BOUNDARY && (k * 7 % 3) == 0) {
      s.remote_slot[nr] = (int32_t)k;
      s.remote_rank[nr] = 1;
      s.nbr[k] = INS_NBR_REMOTE;
      nr++;
    }
  s.n_remote = nr;
  for (int64_t i = 0; i < nr; i++)
    s.remote_sorted[i] = (int32_t)(nr - 1 - i);
  assert_true(nr > 20);

  ins_seva_state inc, ref;
  assert_int_equal(ins_seva_state_init(&e, &s, &inc), INS_OK);
  assert_int_equal(ins_seva_state_init(&e, &s, &ref), INS_OK);
  /* all active: drawn = boundary slots that are neither remote nor covered */
  int64_t want = 0;
  for (int64_t k = 0; k < 6 * s.n_hex; k++) {
    int cov = 0;
    for (int64_t i = 0; i < s.n_cover; i++)
      cov |= s.cover_slot[i] == k;
    want += s.nbr[k] == INS_NBR_BOUNDARY && !cov;
  }
  assert_int_equal(inc.n_visible, want);
  for (int it = 0; it < 6000; it++) {
    int64_t hl[4], sl[3], rl[3];
    int nh = 0, ns = 0, nrl = 0;
    int kind = (int)(tu_rand(&rng) % 8);
    int batch = 1 + (int)(tu_rand(&rng) % 3);
    for (int c = 0; c < batch; c++) {
      if (kind < 5) {
        int64_t h = (int64_t)(tu_rand(&rng) % (uint64_t)s.n_hex);
        inc.act[h] = ref.act[h] = (uint8_t)(tu_rand(&rng) % 3 == 0); /* mostly failing */
        hl[nh++] = h;
      } else if (kind < 7) {
        int64_t k = (int64_t)(tu_rand(&rng) % NSH);
        inc.shell_act[k] = ref.shell_act[k] = (uint8_t)(tu_rand(&rng) % 2);
        sl[ns++] = k;
      } else {
        int64_t k = (int64_t)(tu_rand(&rng) % (uint64_t)nr);
        inc.remote_act[k] = ref.remote_act[k] = (uint8_t)(tu_rand(&rng) % 2);
        rl[nrl++] = k;
      }
    }
    if (it % 500 == 250) { /* mass revival */
      for (int64_t h = 0; h < s.n_hex; h++)
        inc.act[h] = ref.act[h] = 1;
      ins_seva_state_full(&s, &inc);
    }
    if (nh)
      hl[nh] = hl[0], nh++; /* a repeated entry is harmless */
    ins_seva_state_update(&s, &inc, hl, nh, sl, ns);
    ins_seva_state_update_remote(&s, &inc, rl, nrl);
    ins_seva_state_full(&s, &ref);
    assert_memory_equal(inc.vis, ref.vis, (size_t)s.n_hex);
    assert_int_equal(inc.n_visible, ref.n_visible);
    assert_int_equal(inc.n_visible, popcount_vis(&s, &inc));
  }
  ins_seva_state_free(&inc);
  ins_seva_state_free(&ref);
  ins_seva_free(&s);
  tu_box_free(&bx);
}

/* Visible faces of an all-active box with remote faces: boundary minus the
 * remote ones (partner active) minus faces under active shells. */
static void test_remote_basic(void **state) {
  (void)state;
  const int64_t conn[8] = {0, 1, 2, 3, 4, 5, 6, 7};
  tmesh t;
  tmesh_init(&t, 8);
  tmesh_block(&t, INS_HEX8, 1, conn, INS_INT64, 0);
  ins_err e = {0};
  ins_seva s;
  assert_int_equal(ins_seva_build(&e, &t.m, &s), INS_OK);
  s.n_remote = 2;
  s.remote_slot = ins_malloc(2 * sizeof(int32_t));
  s.remote_rank = ins_malloc(2 * sizeof(int32_t));
  s.remote_sorted = ins_malloc(2 * sizeof(int32_t));
  s.remote_slot[0] = 5;
  s.remote_slot[1] = 1;
  s.remote_rank[0] = s.remote_rank[1] = 1;
  s.remote_sorted[0] = 1;
  s.remote_sorted[1] = 0;
  s.nbr[5] = s.nbr[1] = INS_NBR_REMOTE;
  ins_seva_state st;
  assert_int_equal(ins_seva_state_init(&e, &s, &st), INS_OK);
  assert_int_equal(st.n_visible, 4);
  assert_int_equal(ins_seva_face_count(&s, &st, 5), 2);
  int64_t k = 0;
  st.remote_act[0] = 0; /* partner of face 5 fails */
  ins_seva_state_update_remote(&s, &st, &k, 1);
  assert_int_equal(st.n_visible, 5);
  assert_true(st.vis[0] & (1 << 5));
  assert_int_equal(ins_seva_face_count(&s, &st, 5), 1);
  ins_seva_state_free(&st);
  ins_seva_free(&s);
}


/* The packed-key radix path and the general path give the same topology
 * (partners, covers, duplicate count) on a permuted box with degenerate
 * hexes, duplicated hexes, shells on faces (some twice, some on interior
 * faces) and shells on no face, in two blocks (64-bit 0-based and 32-bit
 * 1-based connectivity), at 1 and 2 threads. */
static void test_paths_agree(void **state) {
  (void)state;
  const int dims[][3] = {{3, 2, 2}, {31, 29, 30}};
  for (int di = 0; di < 2; di++)
    for (int threads = 1; threads <= 2; threads++) {
      const int nx = dims[di][0], ny = dims[di][1], nz = dims[di][2];
      tu_box bx;
      tu_box_make(&bx, nx, ny, nz, 1, 1, 1, 4242u + (unsigned)di);
      uint64_t rs = 77 + (uint64_t)di;
      const int64_t nh = bx.n_hex, ndup = nh / 50 + 1, n0 = nh / 3, n1 = nh + ndup - n0;
      int64_t *c0 = malloc((size_t)(8 * n0) * sizeof *c0);
      int32_t *c1 = malloc((size_t)(8 * n1) * sizeof *c1);
      int64_t *all = malloc((size_t)(8 * (nh + ndup)) * sizeof *all);
      memcpy(all, bx.conn, (size_t)(8 * nh) * sizeof *all);
      for (int64_t d = 0; d < ndup; d++) /* duplicated hexes */
        memcpy(all + 8 * (nh + d), bx.conn + 8 * (tu_rand(&rs) % (uint64_t)nh), 8 * sizeof *all);
      for (int64_t h = 0; h < nh; h += 1 + (int64_t)(tu_rand(&rs) % 13)) { /* degenerate */
        const int a = (int)(tu_rand(&rs) % 8), b = (int)(tu_rand(&rs) % 8);
        all[8 * h + a] = all[8 * h + b];
        if (h % 2 == 0) { /* face 4 (0 3 2 1) collapses to two nodes */
          all[8 * h + 1] = all[8 * h];
          all[8 * h + 2] = all[8 * h + 3];
        }
      }
      for (int64_t i = 0; i < 8 * n0; i++)
        c0[i] = all[i];
      for (int64_t i = 0; i < 8 * n1; i++)
        c1[i] = (int32_t)(all[8 * n0 + i] + 1);
      const int64_t nsh = nh / 10 + 3;
      int64_t *sh = malloc((size_t)(4 * nsh) * sizeof *sh);
      for (int64_t k = 0; k < nsh; k++) {
        const int64_t h = (int64_t)(tu_rand(&rs) % (uint64_t)nh);
        const int f = (int)(tu_rand(&rs) % 6);
        for (int j = 0; j < 4; j++)
          sh[4 * k + j] = all[8 * h + ins_hex_face[f][j]];
        if (k % 17 == 5) /* on no face */
          sh[4 * k + 3] = (sh[4 * k + 3] + 1) % bx.n_nodes;
        if (k % 11 == 3 && k > 0) /* the same face as the shell before */
          memcpy(sh + 4 * k, sh + 4 * (k - 1), 4 * sizeof *sh);
      }
      tmesh t;
      tmesh_init(&t, bx.n_nodes);
      tmesh_block(&t, INS_HEX8, n0, c0, INS_INT64, 0);
      tmesh_block(&t, INS_QUAD4, nsh, sh, INS_INT64, 0);
      tmesh_block(&t, INS_HEX8, n1, c1, INS_INT32, 1);
      ins_threads_set(threads);
      ins_err e = {0};
      ins_seva sf, sg;
      ins__seva_force_generic = 0;
      assert_int_equal(ins_seva_build(&e, &t.m, &sf), INS_OK);
      ins__seva_force_generic = 1;
      assert_int_equal(ins_seva_build(&e, &t.m, &sg), INS_OK);
      ins__seva_force_generic = 0;
      ins_threads_set(1);
      assert_int_equal(sf.n_dup_faces, sg.n_dup_faces);
      assert_true(sf.n_dup_faces >= 6 * ndup / 2);
      assert_memory_equal(sf.nbr, sg.nbr, (size_t)(6 * (nh + ndup)) * sizeof *sf.nbr);
      assert_int_equal(sf.n_cover, sg.n_cover);
      assert_true(sf.n_cover > nsh / 2);
      assert_memory_equal(sf.cover_slot, sg.cover_slot, (size_t)sf.n_cover * sizeof(int32_t));
      assert_memory_equal(sf.cover_shell, sg.cover_shell, (size_t)sf.n_cover * sizeof(int32_t));
      assert_memory_equal(sf.cover_by_shell, sg.cover_by_shell,
                          (size_t)sf.n_cover * sizeof(int32_t));
      int64_t ndeg = 0;
      for (int64_t k = 0; k < 6 * (nh + ndup); k++)
        ndeg += sf.nbr[k] == INS_NBR_DEGENERATE;
      assert_true(ndeg > 0);
      check_symmetric(&sf);
      ins_seva_free(&sf);
      ins_seva_free(&sg);
      free(sh);
      free(all);
      free(c0);
      free(c1);
      tu_box_free(&bx);
    }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_boxes),
      cmocka_unit_test(test_two_blocks),
      cmocka_unit_test(test_single_and_pair),
      cmocka_unit_test(test_degenerate),
      cmocka_unit_test(test_shell_cover),
      cmocka_unit_test(test_duplicates),
      cmocka_unit_test(test_duplicates_large),
      cmocka_unit_test(test_bad_mesh),
      cmocka_unit_test(test_nomem),
      cmocka_unit_test(test_memory),
      cmocka_unit_test(test_random_updates),
      cmocka_unit_test(test_remote_basic),
      cmocka_unit_test(test_paths_agree),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
