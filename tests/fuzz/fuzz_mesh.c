/* libFuzzer target for the mesh description entry points (issue 7, item 8):
 * the input bytes are decoded into node coordinates, element blocks
 * (hex8/quad4/beam2) with their connectivity, global ids, materials and
 * activity vectors, a side set, global node ids, and nodal, element and
 * callback fields -- values drawn mostly from a small grid so that real
 * geometry comes out, with NaN, +-Inf, huge numbers, out-of-range and negative
 * indices mixed in -- then handed to a context that has every extract type
 * (and a scene with a PNG recorder when bit 6 of the first byte is set), and executed for up to three steps (activity and fields changed in
 * between, as a solver does).  Then the context is destroyed.
 *
 * Must hold for every input: no crash (AddressSanitizer, UBSan), no hang
 * (libFuzzer -timeout), every call returns a documented status with a
 * non-empty message when it is not INS_OK, never INS_ERR_INTERNAL, and after
 * ins_context_destroy() the library's live bytes (allocator seam) are back to
 * what they were.  A violated rule is __builtin_trap().
 *
 * Build and run: scripts/fuzz.sh (a clang build with -Dfuzzing=true).  The
 * plain driver tests/fuzz/replay.c runs the seed corpus and the regression
 * inputs through the same function in the normal test suite (fuzz_mesh_replay).
 */
#define _XOPEN_SOURCE 700 /* nftw */
#include "alloc.h"

#include <ftw.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef struct rd {
  const uint8_t *p;
  size_t n, at;
} rd;

/* Next byte; zeros once the input is used up (every input is a valid program). */
static unsigned byte(rd *r) { return r->at < r->n ? r->p[r->at++] : 0u; }

/* A coordinate or field value: mostly multiples of 1/8 in [-2, 2], sometimes
 * something nasty. */
static double value(rd *r) {
  unsigned b = byte(r);
  switch (b) {
  case 255: return NAN;
  case 254: return INFINITY;
  case 253: return -INFINITY;
  case 252: return 1e300;
  case 251: return -1e300;
  case 250: return 5e-324;
  case 249: return -0.0;
  case 248: return 3.4e38;
  default: return ((double)(b % 33) - 16.0) / 8.0;
  }
}

/* A node index of a connectivity numbered from `base` over nn nodes: mostly
 * valid, sometimes negative or past the end. */
static int64_t node_index(rd *r, int64_t nn, int base) {
  unsigned b = byte(r);
  switch (b) {
  case 255: return -1;
  case 254: return nn + base;
  case 253: return base - 1;
  case 252: return INT32_MAX;
  case 251: return INT32_MIN;
  case 250: return (int64_t)1 << 40;
  default: return (int64_t)(b % (unsigned)(nn > 0 ? nn : 1)) + base;
  }
}

/* Integer array of type t (INS_INT32 or INS_INT64) from int64 values. */
static void *ints(ins_dtype t, const int64_t *v, int64_t n) {
  void *out = malloc((size_t)(n + 1) * 8);
  for (int64_t i = 0; i < n; i++) {
    if (t == INS_INT32)
      ((int32_t *)out)[i] = (int32_t)v[i];
    else
      ((int64_t *)out)[i] = v[i];
  }
  return out;
}

/* Real array of type t (INS_FLOAT32 or INS_FLOAT64) with n values from r. */
static void *reals(ins_dtype t, int64_t n, rd *r) {
  void *out = malloc((size_t)(n + 1) * 8);
  for (int64_t i = 0; i < n; i++) {
    double v = value(r);
    if (t == INS_FLOAT32)
      ((float *)out)[i] = (float)v;
    else
      ((double *)out)[i] = v;
  }
  return out;
}

static void refill_reals(void *a, ins_dtype t, int64_t n, rd *r) {
  for (int64_t i = 0; i < n; i++) {
    double v = value(r);
    if (t == INS_FLOAT32)
      ((float *)a)[i] = (float)v;
    else
      ((double *)a)[i] = v;
  }
}

#define MAXB 4
typedef struct blk {
  ins_elem_type type;
  int64_t n;
  int handle;
  void *conn, *gid, *mat, *act, *strain;
  ins_dtype act_t, strain_t;
} blk;

typedef struct mesh {
  int64_t nn;
  ins_dtype ct;
  void *xyz, *x, *y, *z, *ngid;
  int nb;
  blk b[MAXB];
  int64_t *side;
  void *p, *vel, *vc[3];
  ins_dtype pt;
  double cb_scale;
  int cb_fail_at;
  int cb_calls;
} mesh;

static int vel_cb(void *user, int64_t first, int64_t count, double *out) {
  mesh *m = user;
  if (m->cb_fail_at > 0 && ++m->cb_calls == m->cb_fail_at) return 1;
  for (int64_t i = 0; i < count; i++)
    for (int c = 0; c < 3; c++) out[3 * i + c] = m->cb_scale * (double)((first + i + c) % 5);
  return 0;
}

static void mesh_free(mesh *m) {
  free(m->xyz), free(m->x), free(m->y), free(m->z), free(m->ngid), free(m->side);
  free(m->p), free(m->vel);
  for (int c = 0; c < 3; c++) free(m->vc[c]);
  for (int i = 0; i < m->nb; i++) {
    free(m->b[i].conn), free(m->b[i].gid), free(m->b[i].mat), free(m->b[i].act);
    free(m->b[i].strain);
  }
}

static const ins_status documented[] = {INS_OK,         INS_ERR_ARG,   INS_ERR_NOMEM,
                                        INS_ERR_CONFIG, INS_ERR_MESH,  INS_ERR_FIELD,
                                        INS_ERR_IO,     INS_ERR_STATE, INS_ERR_UNSUPPORTED};

/* The rule every public call obeys. */
static void check(ins_context ctx, ins_status st) {
  if (st == INS_OK) return;
  bool ok = false;
  for (size_t i = 0; i < sizeof documented / sizeof *documented; i++) ok |= st == documented[i];
  if (!ok) {
    fprintf(stderr, "fuzz_mesh: status %d (%s): %s\n", (int)st, ins_status_string(st),
            ctx ? ins_last_error(ctx) : "");
    __builtin_trap();
  }
  if (ctx && ins_last_error(ctx)[0] == '\0') {
    fprintf(stderr, "fuzz_mesh: status %s without a message\n", ins_status_string(st));
    __builtin_trap();
  }
}

static char workdir[256];
static char config[4096];       /* every extract type and a scene */
static char config_nosc[4096];  /* the same without the scene (rendering is slow) */

static int rm_one(const char *path, const struct stat *sb, int flag, struct FTW *ftw) {
  (void)sb, (void)flag;
  if (ftw->level > 0) remove(path);
  return 0;
}
static void clean_workdir(void) { nftw(workdir, rm_one, 16, FTW_DEPTH | FTW_PHYS); }
static void at_exit(void) {
  int fin = 0;
  MPI_Finalized(&fin);
  if (!fin) MPI_Finalize();
  if (workdir[0]) {
    clean_workdir();
    rmdir(workdir);
  }
}

int LLVMFuzzerInitialize(int *argc, char ***argv) {
  (void)argc, (void)argv;
  int init = 0;
  MPI_Initialized(&init);
  if (!init) MPI_Init(NULL, NULL);
  const char *base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  snprintf(workdir, sizeof workdir, "%s/fuzz_mesh_XXXXXX", base);
  if (!mkdtemp(workdir)) {
    perror("fuzz_mesh: mkdtemp");
    exit(1);
  }
  snprintf(config, sizeof config,
           "output: {dir: %s/out, every: 1, max_failures: 2, threads: 1}\n"
           "extracts:\n"
           "  skin: {type: surface, fields: [p, velocity, strain]}\n"
           "  iso: {type: isosurface, field: p, values: [0.1, 0.6], fields: [velocity]}\n"
           "  cut: {type: cutplane, point: [0.2, 0.1, 0.3], normal: [0, 1, 0.2], fields: [p]}\n"
           "  thr: {type: threshold, field: p, range: [-0.5, 0.5], fields: [strain]}\n"
           "  edges: {type: edges}\n"
           "  ref: {type: reference, side_set: bottom}\n"
           "  mat: {type: reference, block: [2]}\n"
           "  grid: {type: vector_grid, vector: velocity, fields: [p],\n"
           "         box: {min: [-1, -1, -1], max: [1, 1, 1]}, dims: [3, 3, 2]}\n"
           "  trace:\n"
           "    type: particles\n"
           "    seeds: {line: {from: [-0.5, -0.5, 0.1], to: [0.5, 0.5, 0.2], count: 3}}\n"
           "    release_every: 0.5\n"
           "    releases: 2\n"
           "    max_points: 10\n"
           "  stream:\n"
           "    type: particles\n"
           "    mode: streamlines\n"
           "    seeds: {points: [[0.1, 0.1, 0.1]]}\n"
           "    step: 0.1\n"
           "    max_steps: 10\n"
           "  probe: {type: probes, fields: [p], points: [[0.1, 0.2, 0.3]], nodes: [0]}\n"
           "%s",
           workdir, "scenes:\n"
           "  view:\n"
           "    extracts: [skin, iso, cut]\n"
           "    color_by: {field: p}\n"
           "    image: {width: 16, height: 16}\n"
           "    recorder: {type: png, path: 'view_%04d.png'}\n");
  memcpy(config_nosc, config, sizeof config);
  char *sc = strstr(config_nosc, "scenes:\n");
  if (sc) *sc = '\0';
  atexit(at_exit);
  return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (!workdir[0]) LLVMFuzzerInitialize(NULL, NULL);
  rd r = {data, size, 0};
  int64_t live0 = ins__alloc_live_bytes();
  mesh m;
  memset(&m, 0, sizeof m);

  unsigned flags = byte(&r);
  m.nn = byte(&r) % 40;
  m.ct = (flags & 1) ? INS_FLOAT32 : INS_FLOAT64;

  ins_options o = {0};
  o.config_text = (flags & 0x40) ? config : config_nosc;
  o.verbose = 0;
  o.threads = 1;
  ins_context ctx = NULL;
  ins_status st = ins_context_create_ext(MPI_COMM_SELF, &o, &ctx);
  check(ctx, st);
  if (st != INS_OK && getenv("FUZZ_MESH_VERBOSE"))
    fprintf(stderr, "create: %s: %s\n", ins_status_string(st), ctx ? ins_last_error(ctx) : "");
  if (st != INS_OK && st != INS_ERR_NOMEM) __builtin_trap(); /* the fixed config is valid */
  if (st != INS_OK) goto done;

  /* Coordinates: interleaved or three arrays. */
  if (flags & 2) {
    m.x = reals(m.ct, m.nn, &r), m.y = reals(m.ct, m.nn, &r), m.z = reals(m.ct, m.nn, &r);
    check(ctx, ins_mesh_set_coords_xyz(ctx, m.nn, m.ct, m.x, m.y, m.z));
  } else {
    m.xyz = reals(m.ct, 3 * m.nn, &r);
    check(ctx, ins_mesh_set_coords(ctx, m.nn, m.ct, m.xyz));
  }
  if (flags & 4) check(ctx, ins_mesh_set_coords_static(ctx, 1));
  if (flags & 8) { /* global node ids: mostly distinct, sometimes repeated or negative */
    int64_t *g = malloc((size_t)(m.nn + 1) * sizeof *g);
    for (int64_t i = 0; i < m.nn; i++) {
      unsigned b = byte(&r);
      g[i] = b >= 250 ? (int64_t)b - 252 : 100 + i;
    }
    ins_dtype t = (flags & 16) ? INS_INT32 : INS_INT64;
    m.ngid = ints(t, g, m.nn);
    free(g);
    check(ctx, ins_mesh_set_global_node_ids(ctx, t, m.ngid));
  }

  /* Blocks. */
  m.nb = (int)(byte(&r) % (MAXB + 1));
  for (int i = 0; i < m.nb; i++) {
    blk *b = &m.b[i];
    unsigned bf = byte(&r);
    b->type = (ins_elem_type)(bf % 3);
    b->n = byte(&r) % 12;
    if (bf & 0x80) b->n = -b->n; /* negative sizes are an argument error */
    int npe = b->type == INS_HEX8 ? 8 : b->type == INS_QUAD4 ? 4 : 2;
    int base = (bf >> 2) & 1;
    ins_dtype t = (bf & 8) ? INS_INT32 : INS_INT64;
    int64_t nconn = b->n > 0 ? b->n * npe : 0;
    int64_t *c = malloc((size_t)(nconn + 1) * sizeof *c);
    for (int64_t k = 0; k < nconn; k++) c[k] = node_index(&r, m.nn, base);
    b->conn = ints(t, c, nconn);
    free(c);
    int id = (bf & 0x40) ? 1 : i + 1; /* a repeated block id now and then */
    b->handle = -1;
    ins_status s = ins_mesh_add_block(ctx, id, b->type, b->n, t, b->conn, base, &b->handle);
    check(ctx, s);
    if (s != INS_OK) {
      b->n = 0;
      continue;
    }
    int64_t n = b->n;
    unsigned of = byte(&r);
    if (of & 1) { /* global element ids */
      int64_t *g = malloc((size_t)(n + 1) * sizeof *g);
      for (int64_t k = 0; k < n; k++) {
        unsigned v = byte(&r);
        g[k] = v >= 250 ? (int64_t)v - 250 : 1000 * (i + 1) + k;
      }
      ins_dtype gt = (of & 2) ? INS_INT32 : INS_INT64;
      b->gid = ints(gt, g, n);
      free(g);
      check(ctx, ins_block_set_global_elem_ids(ctx, b->handle, gt, b->gid));
    }
    if (of & 4) check(ctx, ins_block_set_material(ctx, b->handle, (int)byte(&r) - 10));
    if (of & 8) {
      int64_t *g = malloc((size_t)(n + 1) * sizeof *g);
      for (int64_t k = 0; k < n; k++) g[k] = (int64_t)byte(&r) % 4;
      b->mat = ints(INS_INT32, g, n);
      free(g);
      check(ctx, ins_block_set_materials(ctx, b->handle, INS_INT32, b->mat));
    }
    if (of & 16) { /* activity in one of its four types */
      static const ins_dtype at[4] = {INS_UINT8, INS_INT32, INS_INT64, INS_FLOAT64};
      b->act_t = at[(of >> 5) & 3];
      b->act = calloc((size_t)(n + 1), 8);
      for (int64_t k = 0; k < n; k++) {
        unsigned v = byte(&r) % 4;
        switch (b->act_t) {
        case INS_UINT8: ((uint8_t *)b->act)[k] = (uint8_t)(v != 0); break;
        case INS_INT32: ((int32_t *)b->act)[k] = (int32_t)v - 1; break;
        case INS_INT64: ((int64_t *)b->act)[k] = (int64_t)v; break;
        default: ((double *)b->act)[k] = v == 3 ? NAN : (double)(v & 1); break;
        }
      }
      check(ctx, ins_block_set_activity(ctx, b->handle, b->act_t, b->act));
    }
    if (of & 0x80) { /* element field on this block */
      b->strain_t = (of & 0x40) ? INS_FLOAT32 : INS_FLOAT64;
      b->strain = reals(b->strain_t, n, &r);
      check(ctx, ins_field_element(ctx, "strain", b->handle, INS_SCALAR, b->strain_t, b->strain));
    }
  }

  /* A side set on the first block: (element, face) pairs, some out of range. */
  unsigned sf = byte(&r);
  if (m.nb > 0 && (sf & 1) && m.b[0].handle >= 0) {
    int64_t ns = sf >> 4;
    m.side = malloc((size_t)(2 * ns + 2) * sizeof *m.side);
    for (int64_t k = 0; k < ns; k++) {
      unsigned e = byte(&r), f = byte(&r);
      m.side[2 * k] = e >= 250 ? -(int64_t)(e - 249) : (int64_t)(e % (unsigned)(m.b[0].n + 1));
      m.side[2 * k + 1] = (int64_t)(f % 8) - (f >= 128);
    }
    check(ctx, ins_mesh_add_side_set(ctx, "bottom", m.b[0].handle, ns, m.side));
  }

  /* Nodal fields: p, and velocity interleaved, as components or by callback. */
  unsigned ff = byte(&r);
  m.pt = (ff & 1) ? INS_FLOAT32 : INS_FLOAT64;
  if (!(ff & 2)) {
    m.p = reals(m.pt, m.nn, &r);
    check(ctx, ins_field_nodal(ctx, "p", INS_SCALAR, m.pt, m.p));
  }
  switch ((ff >> 2) & 3) {
  case 0:
    m.vel = reals(m.pt, 3 * m.nn, &r);
    check(ctx, ins_field_nodal(ctx, "velocity", INS_VECTOR, m.pt, m.vel));
    break;
  case 1: {
    for (int c = 0; c < 3; c++) m.vc[c] = reals(m.pt, m.nn, &r);
    const void *const comp[3] = {m.vc[0], m.vc[1], m.vc[2]};
    check(ctx, ins_field_nodal_components(ctx, "velocity", INS_VECTOR, m.pt, comp));
    break;
  }
  case 2:
    m.cb_scale = value(&r);
    m.cb_fail_at = (int)(byte(&r) % 4);
    check(ctx, ins_field_nodal_callback(ctx, "velocity", INS_VECTOR, vel_cb, &m));
    break;
  default: break; /* no velocity: the extracts that need it fail with a message */
  }

  /* Steps: the solver changes activity and fields in place between them. */
  int steps = 1 + (int)((ff >> 4) % 3);
  for (int s = 0; s < steps; s++) {
    if (s > 0) {
      for (int i = 0; i < m.nb; i++) {
        blk *b = &m.b[i];
        if (b->act)
          for (int64_t k = 0; k < b->n; k++) {
            unsigned v = byte(&r) & 1;
            switch (b->act_t) {
            case INS_UINT8: ((uint8_t *)b->act)[k] = (uint8_t)v; break;
            case INS_INT32: ((int32_t *)b->act)[k] = (int32_t)v; break;
            case INS_INT64: ((int64_t *)b->act)[k] = (int64_t)v; break;
            default: ((double *)b->act)[k] = (double)v; break;
            }
          }
        if (b->strain) refill_reals(b->strain, b->strain_t, b->n, &r);
      }
      if (m.p) refill_reals(m.p, m.pt, m.nn, &r);
      if (m.xyz && !(flags & 4) && (flags & 32)) refill_reals(m.xyz, m.ct, 3 * m.nn, &r);
    }
    st = ins_execute(ctx, s, 0.25 * s);
    check(ctx, st);
    if (getenv("FUZZ_MESH_VERBOSE")) { /* what the input made: for writing seeds */
      fprintf(stderr, "step %d: %s%s%s\n  cells:", s, ins_status_string(st), st ? ": " : "",
              st ? ins_last_error(ctx) : "");
      const char *name;
      double sec;
      int64_t bytes, cells;
      for (int i = 0; ins_get_extract_stats(ctx, i, &name, &sec, &bytes, &cells) == INS_OK; i++)
        fprintf(stderr, " %s %lld", name, (long long)cells);
      fprintf(stderr, "\n");
    }
  }
  ins_stats stats;
  check(ctx, ins_get_stats(ctx, &stats));

done:
  check(NULL, ins_context_destroy(&ctx));
  if (ctx) __builtin_trap();
  int64_t live = ins__alloc_live_bytes();
  if (live != live0) {
    fprintf(stderr, "fuzz_mesh: %lld bytes of the library still allocated after destroy\n",
            (long long)(live - live0));
    __builtin_trap();
  }
  mesh_free(&m);
  clean_workdir();
  return 0;
}
