/* Tests of insitu/recorder.c and the drivers: file patterns, PNG frames read
 * back with libpng, an EXR read back with the OpenEXR Core library (channels,
 * size, colour and depth values), an MP4 checked with ffprobe (frame count,
 * size, codec), and the failure policy: a failing recorder (disk full,
 * unwritable directory) reports once, later frames are dropped quietly and
 * earlier frames stay intact. */
#include "io.h"
#include "render.h"
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <errno.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include "render_util.h"

#ifdef INS_HAVE_EXR
#include <openexr.h>
#endif

static char dir[256];

static int setup(void **state) {
  (void)state;
  snprintf(dir, sizeof dir, "/tmp/ins_test_rec_XXXXXX");
  return mkdtemp(dir) ? 0 : -1;
}
static int teardown(void **state) {
  (void)state;
  char cmd[300];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  return system(cmd) == 0 ? 0 : -1;
}

/* A w x h test frame: a colour ramp, depth = 1 + x on the left half, INFINITY
 * (background) on the right half. */
static void make_frame(int w, int h, int k, uint8_t *rgba, float *z) {
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      uint8_t *p = rgba + 4 * (y * w + x);
      p[0] = (uint8_t)(x * 255 / (w - 1));
      p[1] = (uint8_t)(y * 255 / (h - 1));
      p[2] = (uint8_t)(k * 40);
      p[3] = 255;
      z[y * w + x] = x < w / 2 ? 1.0f + (float)x : INFINITY;
    }
}

static void test_patterns(void **state) {
  (void)state;
  ins_err e;
  char out[64];
  assert_true(ins_recorder_pattern_ok("a/b_%06d.png"));
  assert_true(ins_recorder_pattern_ok("%d.exr"));
  assert_false(ins_recorder_pattern_ok("a.png"));
  assert_false(ins_recorder_pattern_ok("%d_%d.png"));
  assert_false(ins_recorder_pattern_ok("%s.png"));
  assert_false(ins_recorder_pattern_ok("50%_%d.png"));
  assert_int_equal(ins_recorder_frame_path(&e, "f_%04d.png", 7, out, sizeof out), INS_OK);
  assert_string_equal(out, "f_0007.png");
  assert_int_equal(ins_recorder_frame_path(&e, "x/%d", 123, out, sizeof out), INS_OK);
  assert_string_equal(out, "x/123");
  assert_int_not_equal(ins_recorder_frame_path(&e, "bad", 1, out, sizeof out), INS_OK);
  assert_non_null(ins_recorder_find("video"));
  assert_non_null(ins_recorder_find("null"));
  assert_null(ins_recorder_find("gif"));
}

static void test_null(void **state) {
  (void)state;
  ins_err e;
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_null_ops);
  uint8_t rgba[16 * 4];
  float z[16];
  make_frame(4, 4, 0, rgba, z);
  ins_frame f = {.width = 4, .height = 4, .rgba = rgba, .depth = z};
  for (int i = 0; i < 3; i++) assert_int_equal(ins_recorder_frame(&e, &r, &f), INS_OK);
  assert_int_equal(r.frames, 3);
  /* a frame of another size is refused (and switches the recorder off) */
  f.width = 2;
  assert_int_equal(ins_recorder_frame(&e, &r, &f), INS_ERR_ARG);
  assert_int_equal(ins_recorder_close(&e, &r), INS_OK);
}

#ifdef INS_HAVE_PNG
static void test_png(void **state) {
  (void)state;
  ins_err e;
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_png_ops);
  snprintf(r.path, sizeof r.path, "%s/png/frame_%%03d.png", dir);
  int w = 33, h = 17;
  uint8_t *rgba = malloc((size_t)w * h * 4);
  float *z = malloc((size_t)w * h * sizeof(float));
  for (int k = 0; k < 3; k++) {
    make_frame(w, h, k, rgba, z);
    ins_frame f = {.width = w, .height = h, .rgba = rgba, .depth = z, .index = k};
    assert_int_equal(ins_recorder_frame(&e, &r, &f), INS_OK);
  }
  assert_int_equal(ins_recorder_close(&e, &r), INS_OK);
  assert_true(r.bytes > 0);
  for (int k = 0; k < 3; k++) {
    char path[600];
    snprintf(path, sizeof path, "%s/png/frame_%03d.png", dir, k);
    uint8_t *back = NULL;
    int bw, bh;
    assert_int_equal(ru_png_read(path, &back, &bw, &bh), 0);
    assert_int_equal(bw, w);
    assert_int_equal(bh, h);
    make_frame(w, h, k, rgba, z);
    assert_memory_equal(back, rgba, (size_t)w * h * 4);
    free(back);
  }
  free(rgba);
  free(z);
}

/* Disk full at the third frame: that frame reports INS_ERR_IO once and
 * suspends the recorder; the fourth is written again (space is back: the
 * image sequence resumes), frames 0, 1 and 3 are intact, no partial file.
 * (Until issue 7 the recorder was switched off here and frame 3 lost.) */
static int full_at_third_open(void *user, const char *op, const char *path, long nth) {
  (void)user;
  (void)path;
  if (strcmp(op, "write") == 0 && nth == 3) {
    errno = ENOSPC;
    return -1;
  }
  return 0;
}

static void test_png_disk_full(void **state) {
  (void)state;
  ins_err e;
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_png_ops);
  snprintf(r.path, sizeof r.path, "%s/full/f_%%d.png", dir);
  int w = 20, h = 10;
  uint8_t rgba[20 * 10 * 4];
  float z[200];
  ins_io_hooks hk = {.before = full_at_third_open};
  ins__io_set_hooks(&hk);
  int errors = 0;
  for (int k = 0; k < 4; k++) {
    make_frame(w, h, k, rgba, z);
    ins_frame f = {.width = w, .height = h, .rgba = rgba, .depth = z, .index = k};
    ins_status st = ins_recorder_frame(&e, &r, &f);
    if (st != INS_OK) {
      errors++;
      assert_int_equal(st, INS_ERR_IO);
      assert_non_null(strstr(e.msg, "No space left on device"));
      assert_non_null(strstr(e.msg, "suspended"));
    }
  }
  ins__io_set_hooks(NULL);
  assert_int_equal(errors, 1);
  assert_int_equal(r.frames, 3);
  assert_int_equal(r.dropped, 1);
  assert_int_equal(r.suspensions, 1);
  assert_false(r.suspended);
  assert_int_equal(ins_recorder_close(&e, &r), INS_OK);
  for (int k = 0; k < 4; k++) {
    char path[600];
    snprintf(path, sizeof path, "%s/full/f_%d.png", dir, k);
    struct stat sb;
    assert_int_equal(stat(path, &sb) == 0, k != 2);
    if (k != 2) {
      uint8_t *back = NULL;
      int bw, bh;
      assert_int_equal(ru_png_read(path, &back, &bw, &bh), 0);
      make_frame(w, h, k, rgba, z);
      assert_memory_equal(back, rgba, sizeof rgba);
      free(back);
    }
  }
  char cmd[600];
  snprintf(cmd, sizeof cmd, "ls %s/full | grep -q tmp", dir);
  assert_int_not_equal(system(cmd), 0); /* no temporary left behind */
}
#endif

#ifdef INS_HAVE_EXR
static void test_exr(void **state) {
  (void)state;
  ins_err e;
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_exr_ops);
  snprintf(r.path, sizeof r.path, "%s/exr/f_%%04d.exr", dir);
  int w = 40, h = 37; /* not a multiple of the 16-line ZIP chunks */
  uint8_t *rgba = malloc((size_t)w * h * 4);
  float *z = malloc((size_t)w * h * sizeof(float));
  make_frame(w, h, 2, rgba, z);
  ins_frame f = {.width = w, .height = h, .rgba = rgba, .depth = z, .index = 5, .step = 42,
                 .time = 0.5};
  assert_int_equal(ins_recorder_frame(&e, &r, &f), INS_OK);
  assert_int_equal(ins_recorder_close(&e, &r), INS_OK);

  char path[600];
  snprintf(path, sizeof path, "%s/exr/f_0005.exr", dir);
  exr_context_t c;
  assert_int_equal(exr_start_read(&c, path, NULL), EXR_ERR_SUCCESS);
  exr_attr_box2i_t dw;
  assert_int_equal(exr_get_data_window(c, 0, &dw), EXR_ERR_SUCCESS);
  assert_int_equal(dw.max.x - dw.min.x + 1, w);
  assert_int_equal(dw.max.y - dw.min.y + 1, h);
  const exr_attr_chlist_t *cl;
  assert_int_equal(exr_get_channels(c, 0, &cl), EXR_ERR_SUCCESS);
  assert_int_equal(cl->num_channels, 5);
  const char *names[5] = {"A", "B", "G", "R", "Z"};
  for (int i = 0; i < 5; i++) {
    assert_string_equal(cl->entries[i].name.str, names[i]);
    assert_int_equal(cl->entries[i].pixel_type, i == 4 ? EXR_PIXEL_FLOAT : EXR_PIXEL_HALF);
  }
  int32_t step = 0;
  assert_int_equal(exr_attr_get_int(c, 0, "insitu_step", &step), EXR_ERR_SUCCESS);
  assert_int_equal(step, 42);
  /* decode every channel as float */
  float *px[5];
  for (int i = 0; i < 5; i++) px[i] = malloc((size_t)w * h * sizeof(float));
  int32_t spc;
  assert_int_equal(exr_get_scanlines_per_chunk(c, 0, &spc), EXR_ERR_SUCCESS);
  exr_decode_pipeline_t dec;
  bool init = false;
  for (int y = 0; y < h; y += spc) {
    exr_chunk_info_t ci;
    assert_int_equal(exr_read_scanline_chunk_info(c, 0, y, &ci), EXR_ERR_SUCCESS);
    if (!init) assert_int_equal(exr_decoding_initialize(c, 0, &ci, &dec), EXR_ERR_SUCCESS);
    else assert_int_equal(exr_decoding_update(c, 0, &ci, &dec), EXR_ERR_SUCCESS);
    for (int k = 0; k < dec.channel_count; k++) {
      exr_coding_channel_info_t *ch = &dec.channels[k];
      int idx = -1;
      for (int i = 0; i < 5; i++)
        if (strcmp(ch->channel_name, names[i]) == 0) idx = i;
      ch->user_bytes_per_element = 4;
      ch->user_data_type = EXR_PIXEL_FLOAT;
      ch->user_pixel_stride = 4;
      ch->user_line_stride = 4 * w;
      ch->decode_to_ptr = (uint8_t *)(px[idx] + (size_t)ci.start_y * w);
    }
    if (!init) assert_int_equal(exr_decoding_choose_default_routines(c, 0, &dec), EXR_ERR_SUCCESS);
    init = true;
    assert_int_equal(exr_decoding_run(c, 0, &dec), EXR_ERR_SUCCESS);
  }
  exr_decoding_destroy(c, &dec);
  exr_finish(&c);
  for (int y = 0; y < h; y++)
    for (int x = 0; x < w; x++) {
      int i = y * w + x;
      /* depth exact (float), infinite on the background */
      if (x < w / 2) assert_true(px[4][i] == 1.0f + (float)x);
      else assert_true(isinf(px[4][i]));
      assert_true(px[0][i] == 1.0f); /* alpha */
      /* colour is linear: the sRGB byte decoded */
      double s = rgba[4 * i] / 255.0;
      double lin = s <= 0.04045 ? s / 12.92 : pow((s + 0.055) / 1.055, 2.4);
      assert_true(fabs(px[3][i] - lin) <= 1e-3 * (lin > 0.1 ? lin * 10 : 1));
    }
  assert_true(px[3][w - 1] == 1.0f && px[3][0] == 0.0f);
  for (int i = 0; i < 5; i++) free(px[i]);
  free(rgba);
  free(z);
}
#endif

#ifdef INS_HAVE_VIDEO
static int probe(const char *file, const char *entries, char *out, size_t n) {
  char cmd[1200];
  snprintf(cmd, sizeof cmd,
           "ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=%s "
           "-of default=noprint_wrappers=1 '%s' 2>/dev/null",
           entries, file);
  FILE *p = popen(cmd, "r");
  if (!p) return -1;
  size_t got = fread(out, 1, n - 1, p);
  out[got] = 0;
  return pclose(p) == 0 ? 0 : -1;
}

static void test_video(void **state) {
  (void)state;
  ins_err e;
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_video_ops);
  snprintf(r.path, sizeof r.path, "%s/vid/movie.mp4", dir);
  r.fps = 10;
  int w = 96, h = 64;
  uint8_t *rgba = malloc((size_t)w * h * 4);
  float *z = malloc((size_t)w * h * sizeof(float));
  for (int k = 0; k < 25; k++) {
    make_frame(w, h, k % 6, rgba, z);
    ins_frame f = {.width = w, .height = h, .rgba = rgba, .depth = z, .index = k};
    assert_int_equal(ins_recorder_frame(&e, &r, &f), INS_OK);
  }
  assert_int_equal(ins_recorder_close(&e, &r), INS_OK);
  assert_string_equal(r.used_codec, "libx264");
  char out[512];
  assert_int_equal(probe(r.path, "codec_name,width,height,nb_read_frames,r_frame_rate", out,
                         sizeof out), 0);
  assert_non_null(strstr(out, "codec_name=h264"));
  assert_non_null(strstr(out, "width=96"));
  assert_non_null(strstr(out, "height=64"));
  assert_non_null(strstr(out, "nb_read_frames=25"));
  assert_non_null(strstr(out, "r_frame_rate=10/1"));
  /* no .part left behind */
  char part[1100];
  snprintf(part, sizeof part, "%s.part", r.path);
  assert_int_not_equal(access(part, F_OK), 0);
  free(rgba);
  free(z);
}

/* The directory cannot be made (a regular file is in the way): the first
 * frame reports the failure, later frames are dropped without a message. */
static void test_video_unwritable(void **state) {
  (void)state;
  ins_err e;
  char blocker[600];
  snprintf(blocker, sizeof blocker, "%s/blocker", dir);
  FILE *fp = fopen(blocker, "w");
  assert_non_null(fp);
  fclose(fp);
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_video_ops);
  snprintf(r.path, sizeof r.path, "%s/sub/movie.mp4", blocker);
  uint8_t rgba[16 * 16 * 4];
  float z[256];
  make_frame(16, 16, 0, rgba, z);
  int errors = 0;
  for (int k = 0; k < 5; k++) {
    ins_frame f = {.width = 16, .height = 16, .rgba = rgba, .depth = z, .index = k};
    if (ins_recorder_frame(&e, &r, &f) != INS_OK) {
      errors++;
      assert_non_null(strstr(e.msg, "blocker"));
    }
  }
  assert_int_equal(errors, 1);
  assert_int_equal(r.frames, 0);
  assert_int_equal(ins_recorder_close(&e, &r), INS_OK);
}

/* A full disk while the encoder thread writes (RLIMIT_FSIZE makes writes
 * beyond 64 kB fail with EFBIG): the failure is reported exactly once, by a
 * later frame() or by close(), naming the file; frames before it were
 * encoded, and the fragments written so far are left playable. */
static void test_video_disk_full(void **state) {
  (void)state;
  ins_err e;
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_video_ops);
  snprintf(r.path, sizeof r.path, "%s/vid/full.mp4", dir);
  snprintf(r.preset, sizeof r.preset, "ultrafast");
  r.crf = 0; /* lossless: big packets */
  r.fps = 5;
  int w = 320, h = 240;
  uint8_t *rgba = malloc((size_t)w * h * 4);
  float *z = malloc((size_t)w * h * sizeof(float));
  uint64_t seed = 7;
  struct rlimit old, lim;
  assert_int_equal(getrlimit(RLIMIT_FSIZE, &old), 0);
  lim = old;
  lim.rlim_cur = 64 * 1024;
  void (*oldsig)(int) = signal(SIGXFSZ, SIG_IGN);
  assert_int_equal(setrlimit(RLIMIT_FSIZE, &lim), 0);
  int errors = 0;
  for (int k = 0; k < 40; k++) {
    make_frame(w, h, k, rgba, z);
    for (int i = 0; i < w * h; i++) { /* noise: incompressible */
      seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
      rgba[4 * i] = (uint8_t)(seed >> 56);
    }
    ins_frame f = {.width = w, .height = h, .rgba = rgba, .depth = z, .index = k};
    if (ins_recorder_frame(&e, &r, &f) != INS_OK) {
      errors++;
      assert_non_null(strstr(e.msg, "full.mp4"));
    }
  }
  if (ins_recorder_close(&e, &r) != INS_OK) {
    errors++;
    assert_non_null(strstr(e.msg, "full.mp4"));
  }
  assert_int_equal(setrlimit(RLIMIT_FSIZE, &old), 0);
  signal(SIGXFSZ, oldsig);
  assert_int_equal(errors, 1);
  assert_true(r.failed || r.frames < 40);
  assert_true(r.frames >= 1);
  free(rgba);
  free(z);
}

/* The codec fallback: asking for an encoder that does not exist fails with a
 * message naming it. */
static void test_video_bad_codec(void **state) {
  (void)state;
  ins_err e;
  ins_recorder r;
  ins_recorder_init(&r, &ins_rec_video_ops);
  snprintf(r.path, sizeof r.path, "%s/vid/bad.mp4", dir);
  snprintf(r.codec, sizeof r.codec, "no_such_codec");
  uint8_t rgba[16 * 16 * 4];
  float z[256];
  make_frame(16, 16, 0, rgba, z);
  ins_frame f = {.width = 16, .height = 16, .rgba = rgba, .depth = z};
  assert_int_equal(ins_recorder_frame(&e, &r, &f), INS_ERR_UNSUPPORTED);
  assert_non_null(strstr(e.msg, "no_such_codec"));
  assert_int_equal(ins_recorder_close(&e, &r), INS_OK);
}
#endif

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_patterns),
      cmocka_unit_test(test_null),
#ifdef INS_HAVE_PNG
      cmocka_unit_test(test_png),
      cmocka_unit_test(test_png_disk_full),
#endif
#ifdef INS_HAVE_EXR
      cmocka_unit_test(test_exr),
#endif
#ifdef INS_HAVE_VIDEO
      cmocka_unit_test(test_video),
      cmocka_unit_test(test_video_unwritable),
      cmocka_unit_test(test_video_disk_full),
      cmocka_unit_test(test_video_bad_codec),
#endif
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
