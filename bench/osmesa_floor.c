/* The renderer's floor (issue 15 item 5): a bare OSMesa program that draws the
 * triangles of an extract piece at 1920x1080 the fastest sensible way and
 * reads colour and depth back, as the library must for compositing.
 *
 * The piece is a .vtp the library wrote (bench_render writes OUT/skin/ and
 * OUT/iso/ at its step 0); reading it, the fan triangulation and the colour
 * mapping (f2, viridis, [0, 4]: bench_render's pictures) are not timed.  Then,
 * per frame, with the same camera orbit as bench_render (3 degrees a frame),
 * the same fixed-function state as the library (one white headlight, two-sided
 * lighting, GL_NORMALIZE, colour material, specular 0.3, shininess 30,
 * depth test) and one GL context, it times
 *   upload  glBufferSubData of positions, normals, colours and indices (only
 *           in the "upload" case: geometry that changed since the last frame);
 *   submit  glClear, the matrices and one glDrawElements of GL_TRIANGLES from
 *           VBOs (float positions and normals, RGBA8 colours, uint32 indices):
 *           llvmpipe shades the vertices and bins the triangles here;
 *   finish  glFinish: the rasteriser threads, and OSMesa's copy of the colour
 *           into the caller's image (top row first: OSMESA_Y_UP 0);
 *   read    glReadPixels of the depth as GL_FLOAT, flipped to top row first
 *           (colour and depth top row first are what the library hands on);
 *   cpu     the CPU seconds of the whole process during the frame (every
 *           thread), a figure that a loaded machine inflates less than the
 *           wall clock.
 * frame = upload + submit + finish + read.  Cases (one per run):
 *   kept    VBOs uploaded once (the floor for geometry that did not change);
 *   upload  every attribute uploaded every frame (the floor for new geometry);
 *   client  client-side vertex arrays (no VBO), what a renderer without
 *           GL-side buffers does.
 * Vertices are renumbered in the order the triangles first use them (as the
 * library's renderer does).  Prints the mean and the best seconds per frame of
 * each phase (the first frame, shader compilation, not counted) and one JSON
 * line; with PNG, writes the last frame there (to compare with the library's).
 * --default-malloc leaves glibc's allocation thresholds as a fresh process has
 * them (see the comment in main: llvmpipe's memory then faults in at every
 * frame).
 *
 * Under mpirun with one process per rank's piece (bench/render_bench.py), the
 * processes start every frame together (a barrier that sleeps, outside the
 * timed part) and frame_sync is the mean over the frames of the slowest
 * process's frame: a compositing renderer waits for its slowest rank at every
 * frame, so that, not the slowest process's mean over unsynchronised frames,
 * is its floor.  Compositing is not part of the floor.
 *
 * Usage: osmesa_floor PIECE.vtp [FRAMES] [kept|upload|client] [PNG|-] [--default-malloc] */
#include "render.h"
#include "vtp_read.h"
#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>
#include <GL/osmesa.h>
#include <malloc.h>
#include <mpi.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* CPU seconds of the process, every thread (llvmpipe's rasterisers too). */
static double cpu_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void fail(const char *what) {
  fprintf(stderr, "osmesa_floor: %s\n", what);
  exit(1);
}

static void mat_look_at(const ins_camera *c, double m[16]) {
  double f[3], s[3], u[3];
  for (int i = 0; i < 3; i++) f[i] = c->at[i] - c->eye[i];
  double l = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  for (int i = 0; i < 3; i++) f[i] /= l;
  s[0] = f[1] * c->up[2] - f[2] * c->up[1];
  s[1] = f[2] * c->up[0] - f[0] * c->up[2];
  s[2] = f[0] * c->up[1] - f[1] * c->up[0];
  l = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
  for (int i = 0; i < 3; i++) s[i] /= l;
  u[0] = s[1] * f[2] - s[2] * f[1];
  u[1] = s[2] * f[0] - s[0] * f[2];
  u[2] = s[0] * f[1] - s[1] * f[0];
  double mm[16] = {s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
                   -(s[0] * c->eye[0] + s[1] * c->eye[1] + s[2] * c->eye[2]),
                   -(u[0] * c->eye[0] + u[1] * c->eye[1] + u[2] * c->eye[2]),
                   f[0] * c->eye[0] + f[1] * c->eye[1] + f[2] * c->eye[2], 1};
  memcpy(m, mm, sizeof mm);
}

static void mat_perspective(double fovy, double aspect, double n, double f, double m[16]) {
  double t = 1.0 / tan(fovy * M_PI / 360.0);
  memset(m, 0, 16 * sizeof(double));
  m[0] = t / aspect;
  m[5] = t;
  m[10] = (f + n) / (n - f);
  m[11] = -1;
  m[14] = 2 * f * n / (n - f);
}

enum { KEPT, UPLOAD, CLIENT, NCASE };
enum { UPL, SUBMIT, FINISH, READ, FRAME, CPU, NPH };
static const char *phase_names[NPH] = {"upload", "submit", "finish", "read", "frame", "cpu"};
static const char *case_names[NCASE] = {"kept", "upload", "client"};

/* A barrier of all the floor's processes that sleeps while it waits (an MPI
 * barrier polls, taking the core from whatever else runs there). */
static void sleeping_barrier(void) {
  MPI_Request rq;
  MPI_Ibarrier(MPI_COMM_WORLD, &rq);
  for (int done = 0;;) {
    MPI_Test(&rq, &done, MPI_STATUS_IGNORE);
    if (done) return;
    struct timespec ts = {0, 50000};
    nanosleep(&ts, NULL);
  }
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  int nprocs = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &nprocs);
  if (argc < 2) {
    fprintf(stderr, "usage: osmesa_floor PIECE.vtp [FRAMES] [kept|upload|client] [PNG]\n");
    return 2;
  }
  int frames = argc > 2 ? atoi(argv[2]) : 10;
  int want = -1;
  for (int c = 0; c < NCASE; c++)
    if (strcmp(argc > 3 ? argv[3] : "kept", case_names[c]) == 0) want = c;
  const char *png = argc > 4 && strcmp(argv[4], "-") != 0 ? argv[4] : NULL;
  const int W = 1920, H = 1080;
  if (frames < 1 || want < 0) fail("bad FRAMES or case (kept, upload or client)");
  /* llvmpipe allocates and frees its binning memory at every frame.  With
   * glibc's initial thresholds (128 KiB) that memory is handed back to the
   * kernel and faults in again at the next frame, which takes more CPU than
   * the drawing; glibc raises the thresholds by itself once a process frees a
   * large block (up to 32 MiB / 64 MiB), as any process that ran a solver's
   * set-up and the library's first step has.  The floor starts there. */
  if (!(argc > 5 && strcmp(argv[5], "--default-malloc") == 0)) {
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 64 << 20);
  }
  /* ---- the piece, as GL arrays (not timed) */
  ins_polydata pd = {0};
  ins_err err = {0};
  if (ins_vtp_read(&err, argv[1], &pd) != INS_OK) fail(err.msg);
  int64_t ntri = 0;
  for (int64_t p = 0; p < pd.npolys; p++) ntri += pd.poly_off[p + 1] - pd.poly_off[p] - 2;
  if (ntri <= 0) fail("the piece has no polygons");
  int64_t nv = pd.npts;
  float *pos = malloc((size_t)nv * 3 * sizeof(float)), *nrm = calloc((size_t)nv * 3, sizeof(float));
  uint8_t *col = malloc((size_t)nv * 4);
  uint32_t *idx = malloc((size_t)ntri * 3 * sizeof(uint32_t));
  if (!pos || !nrm || !col || !idx) fail("out of memory");
  const ins_array *an = ins_pd_find_point_array(&pd, "Normals");
  const ins_array *af = ins_pd_find_point_array(&pd, "f2");
  ins_colorby cb = {.cmap = INS_CMAP_VIRIDIS, .lo = 0, .hi = 4};
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (int64_t i = 0; i < nv; i++) {
    for (int d = 0; d < 3; d++) {
      double v = pd.pts[3 * i + d];
      pos[3 * i + d] = (float)v;
      if (v < lo[d]) lo[d] = v;
      if (v > hi[d]) hi[d] = v;
      if (an && an->ncomp == 3) nrm[3 * i + d] = (float)ins_array_get(an, 3 * i + d);
    }
    if (af) ins_colorby_map(&cb, ins_array_get(af, i), col + 4 * i);
    else col[4 * i] = col[4 * i + 1] = col[4 * i + 2] = col[4 * i + 3] = 200;
  }
  int64_t ni = 0;
  for (int64_t p = 0; p < pd.npolys; p++) {
    const int64_t *c = pd.poly_conn + pd.poly_off[p];
    int n = (int)(pd.poly_off[p + 1] - pd.poly_off[p]);
    for (int k = 1; k + 1 < n; k++) {
      idx[ni++] = (uint32_t)c[0];
      idx[ni++] = (uint32_t)c[k];
      idx[ni++] = (uint32_t)c[k + 1];
    }
  }
  { /* vertices in the order the triangles first use them (as the library's renderer) */
    int64_t *remap = malloc((size_t)nv * sizeof(int64_t));
    float *p2 = malloc((size_t)nv * 12), *n2 = malloc((size_t)nv * 12);
    uint8_t *c2 = malloc((size_t)nv * 4);
    if (!remap || !p2 || !n2 || !c2) fail("out of memory");
    for (int64_t i = 0; i < nv; i++) remap[i] = -1;
    int64_t k = 0;
    for (int64_t i = 0; i < ni; i++) {
      int64_t v = idx[i];
      if (remap[v] < 0) {
        remap[v] = k;
        memcpy(p2 + 3 * k, pos + 3 * v, 12);
        memcpy(n2 + 3 * k, nrm + 3 * v, 12);
        memcpy(c2 + 4 * k, col + 4 * v, 4);
        k++;
      }
      idx[i] = (uint32_t)remap[v];
    }
    free(pos), free(nrm), free(col), free(remap);
    pos = p2, nrm = n2, col = c2, nv = k;
  }
  if (!an) { /* area-weighted normals from the triangles */
    for (int64_t t = 0; t < ntri; t++) {
      const float *a = pos + 3 * idx[3 * t], *b = pos + 3 * idx[3 * t + 1],
                  *c = pos + 3 * idx[3 * t + 2];
      float u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
      float n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
      for (int k = 0; k < 3; k++)
        for (int d = 0; d < 3; d++) nrm[3 * idx[3 * t + k] + d] += n[d];
    }
  }
  /* ---- GL: the same context as the library's renderer */
  const int attribs[] = {OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 24,
                         OSMESA_PROFILE, OSMESA_COMPAT_PROFILE, 0};
  OSMesaContext gl = OSMesaCreateContextAttribs(attribs, NULL);
  if (!gl) fail("OSMesaCreateContextAttribs failed");
  size_t np = (size_t)W * H;
  uint8_t *rgba = malloc(np * 4);
  float *depth = malloc(np * sizeof(float));
  if (!rgba || !depth) fail("out of memory");
  if (!OSMesaMakeCurrent(gl, rgba, GL_UNSIGNED_BYTE, W, H)) fail("OSMesaMakeCurrent failed");
  OSMesaPixelStore(OSMESA_Y_UP, 0); /* the colour lands top row first */
  GLuint vbo[4];
  glGenBuffers(4, vbo);
  size_t sz[4] = {(size_t)nv * 12, (size_t)nv * 12, (size_t)nv * 4, (size_t)ni * 4};
  const void *src[4] = {pos, nrm, col, idx};
  for (int k = 0; k < 4; k++) {
    GLenum tgt = k == 3 ? GL_ELEMENT_ARRAY_BUFFER : GL_ARRAY_BUFFER;
    glBindBuffer(tgt, vbo[k]);
    glBufferData(tgt, (GLsizeiptr)sz[k], src[k], GL_DYNAMIC_DRAW);
  }
  glBindBuffer(GL_ARRAY_BUFFER, 0);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, 0);
  glViewport(0, 0, W, H);
  glClearColor(0.1f, 0.11f, 0.13f, 1);
  glClearDepth(1.0);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glShadeModel(GL_SMOOTH);
  glEnable(GL_NORMALIZE);
  GLfloat amb[4] = {0.18f, 0.18f, 0.18f, 1}, zero[4] = {0, 0, 0, 1}, one[4] = {1, 1, 1, 1};
  GLfloat ks[4] = {0.3f, 0.3f, 0.3f, 1}, hp[4] = {0, 0, 1, 0};
  glLightModelfv(GL_LIGHT_MODEL_AMBIENT, amb);
  glLightModeli(GL_LIGHT_MODEL_TWO_SIDE, GL_TRUE);
  glLightModeli(GL_LIGHT_MODEL_LOCAL_VIEWER, GL_FALSE);
  glMatrixMode(GL_MODELVIEW);
  glLoadIdentity();
  glLightfv(GL_LIGHT0, GL_POSITION, hp); /* a headlight: eye space */
  glLightfv(GL_LIGHT0, GL_AMBIENT, zero);
  glLightfv(GL_LIGHT0, GL_DIFFUSE, one);
  glLightfv(GL_LIGHT0, GL_SPECULAR, one);
  glEnable(GL_LIGHT0);
  glEnable(GL_LIGHTING);
  glMaterialfv(GL_FRONT_AND_BACK, GL_SPECULAR, ks);
  glMaterialf(GL_FRONT_AND_BACK, GL_SHININESS, 30);
  glEnable(GL_COLOR_MATERIAL);
  glColorMaterial(GL_FRONT_AND_BACK, GL_AMBIENT_AND_DIFFUSE);
  glEnableClientState(GL_VERTEX_ARRAY);
  glEnableClientState(GL_NORMAL_ARRAY);
  glEnableClientState(GL_COLOR_ARRAY);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  /* bench_render's camera: the box centre from (1, -1.6, 0.9), 30 degrees */
  ins_camera cam0 = {.at = {0.5, 0.5, 0.5}, .up = {0, 0, 1}, .view_angle = 30};
  double dir[3] = {1, -1.6, 0.9}, dl = sqrt(1 + 1.6 * 1.6 + 0.81);
  double dist = 0.5 * sqrt(3.0) / sin(30 * M_PI / 360.0) * 0.92;
  for (int d = 0; d < 3; d++) cam0.eye[d] = cam0.at[d] + dir[d] / dl * dist;
  double t[NCASE][NPH] = {{0}}, tmin[NCASE][NPH] = {{0}};
  double *fsync = calloc((size_t)frames + 1, sizeof(double)); /* frame f's frame time */
  if (!fsync) fail("out of memory");
  int counted[NCASE] = {0};
  for (int f = 0; f <= frames; f++)
    for (int c = 0; c < NCASE; c++) {
      if (c != want) continue;
      ins_camera cam = cam0;
      ins_camera_orbit(&cam, 3.0 * f);
      ins_camera_clip(&cam, lo, hi);
      if (nprocs > 1) sleeping_barrier();
      double t0 = now(), c0 = cpu_now();
      if (c == UPLOAD)
        for (int k = 0; k < 4; k++) {
          GLenum tgt = k == 3 ? GL_ELEMENT_ARRAY_BUFFER : GL_ARRAY_BUFFER;
          glBindBuffer(tgt, vbo[k]);
          glBufferSubData(tgt, 0, (GLsizeiptr)sz[k], src[k]);
        }
      double t1 = now();
      glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
      double m[16];
      glMatrixMode(GL_PROJECTION);
      mat_perspective(cam.view_angle, (double)W / H, cam.znear, cam.zfar, m);
      glLoadMatrixd(m);
      glMatrixMode(GL_MODELVIEW);
      mat_look_at(&cam, m);
      glLoadMatrixd(m);
      if (c == CLIENT) {
        glBindBuffer(GL_ARRAY_BUFFER, 0);
        glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, 0);
        glVertexPointer(3, GL_FLOAT, 0, pos);
        glNormalPointer(GL_FLOAT, 0, nrm);
        glColorPointer(4, GL_UNSIGNED_BYTE, 0, col);
        glDrawElements(GL_TRIANGLES, (GLsizei)ni, GL_UNSIGNED_INT, idx);
      } else {
        glBindBuffer(GL_ARRAY_BUFFER, vbo[0]);
        glVertexPointer(3, GL_FLOAT, 0, NULL);
        glBindBuffer(GL_ARRAY_BUFFER, vbo[1]);
        glNormalPointer(GL_FLOAT, 0, NULL);
        glBindBuffer(GL_ARRAY_BUFFER, vbo[2]);
        glColorPointer(4, GL_UNSIGNED_BYTE, 0, NULL);
        glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, vbo[3]);
        glDrawElements(GL_TRIANGLES, (GLsizei)ni, GL_UNSIGNED_INT, NULL);
      }
      double t1b = now();
      glFinish();
      double t2 = now();
      glReadPixels(0, 0, W, H, GL_DEPTH_COMPONENT, GL_FLOAT, depth);
      for (int y = 0; y < H / 2; y++) {
        float *a = depth + (size_t)y * W, *b = depth + (size_t)(H - 1 - y) * W;
        for (int x = 0; x < W; x++) {
          float v = a[x];
          a[x] = b[x];
          b[x] = v;
        }
      }
      double t3 = now();
      if (glGetError() != GL_NO_ERROR) fail("OpenGL error");
      if (f == 0) continue; /* warm-up: shader compilation, first touch of the buffers */
      double ph[NPH] = {t1 - t0, t1b - t1, t2 - t1b, t3 - t2, t3 - t0, cpu_now() - c0};
      fsync[f] = t3 - t0;
      for (int k = 0; k < NPH; k++) {
        t[c][k] += ph[k];
        if (counted[c] == 0 || ph[k] < tmin[c][k]) tmin[c][k] = ph[k];
      }
      counted[c]++;
    }
  /* the slowest process's time of each frame (they started it together) */
  if (nprocs > 1) MPI_Allreduce(MPI_IN_PLACE, fsync, frames + 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
  double sync = 0, sync_best = 0;
  for (int f = 1; f <= frames; f++) {
    sync += fsync[f] / frames;
    if (f == 1 || fsync[f] < sync_best) sync_best = fsync[f];
  }
  free(fsync);
  /* a check that something was drawn: covered pixels of the last frame */
  int64_t covered = 0;
  for (size_t i = 0; i < np; i++) covered += depth[i] < 1.0f;
  printf("osmesa_floor: %s: %lld triangles, %lld points, %dx%d, %d frames per case, %lld pixels "
         "covered\n",
         argv[1], (long long)ntri, (long long)nv, W, H, frames, (long long)covered);
  printf("seconds per frame, mean (best) over the frames; submit = glClear .. glDrawElements "
         "returned, finish = glFinish, frame = upload + submit + finish + read; cpu = CPU seconds "
         "of the process (all threads) per frame\n");
  printf("%-8s", "case");
  for (int k = 0; k < NPH; k++) printf(" %17s", phase_names[k]);
  printf("\n");
  for (int c = 0; c < NCASE; c++) {
    if (!counted[c]) continue;
    printf("%-8s", case_names[c]);
    for (int k = 0; k < NPH; k++) printf("   %7.4f (%.4f)", t[c][k] / counted[c], tmin[c][k]);
    printf("\n");
  }
  for (int c = 0; c < NCASE; c++) {
    if (!counted[c]) continue;
    printf("{\"bench\": \"osmesa_floor\", \"case\": \"%s\", \"triangles\": %lld, "
           "\"points\": %lld, \"width\": %d, \"height\": %d, \"frames\": %d, \"covered\": %lld",
           case_names[c], (long long)ntri, (long long)nv, W, H, counted[c], (long long)covered);
    for (int k = 0; k < NPH; k++)
      printf(", \"%s\": %.6f, \"%s_best\": %.6f", phase_names[k], t[c][k] / counted[c],
             phase_names[k], tmin[c][k]);
    printf(", \"processes\": %d, \"frame_sync\": %.6f, \"frame_sync_best\": %.6f}\n", nprocs,
           sync, sync_best);
  }
  if (png) { /* the last frame, to compare with the library's */
    ins_image img = {.w = W, .h = H, .rgba = rgba, .depth = depth};
    int64_t b;
    if (ins_png_write(&err, png, &img, &b) != INS_OK) fail(err.msg);
  }
  glDeleteBuffers(4, vbo);
  OSMesaDestroyContext(gl);
  free(pos), free(nrm), free(col), free(idx), free(rgba), free(depth);
  ins_pd_free(&pd);
  MPI_Finalize();
  return 0;
}
