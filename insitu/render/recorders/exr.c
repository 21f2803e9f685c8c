/* OpenEXR image sequence through the OpenEXR Core C API: one scanline file per
 * frame with half (or float) R, G, B, A and a float depth channel "Z" holding
 * the eye-space distance along the view axis (INFINITY on the background).
 * Colour is stored linear, as EXR readers expect: the 8-bit sRGB frame values
 * are decoded through the sRGB transfer curve.  The core library writes into
 * memory through a custom write function (it seeks back for the chunk offset
 * table at the end), and the finished file goes out through the io seam, so a
 * frame appears whole or not at all. */
#include "alloc.h"
#include "io.h"
#include "render.h"
#include <math.h>
#include <stdio.h>

#ifdef INS_HAVE_EXR
#include <openexr.h>

typedef struct exr_priv {
  uint8_t *buf;              /* the file being built */
  size_t n, cap;
  bool nomem;
  char msg[256];
  uint16_t lut_half[256];    /* sRGB byte -> linear half */
  float lut_float[256];
  void *planes;              /* planar copies of R,G,B,A (2 or 4 bytes) and Z */
  int64_t planes_cap;
} exr_priv;

/* Round-to-nearest-even float -> IEEE half, with subnormals, for finite v. */
static uint16_t to_half(float v) {
  uint32_t x;
  memcpy(&x, &v, 4);
  uint32_t sign = (x >> 16) & 0x8000u;
  int32_t exp = (int32_t)((x >> 23) & 0xff) - 127 + 15;
  uint32_t man = x & 0x7fffffu;
  if (((x >> 23) & 0xff) == 0xff) return (uint16_t)(sign | 0x7c00u | (man ? 0x200u : 0));
  if (exp >= 31) return (uint16_t)(sign | 0x7c00u);
  if (exp <= 0) {
    if (exp < -10) return (uint16_t)sign;
    man |= 0x800000u;
    int shift = 14 - exp;
    uint32_t h = man >> shift, rem = man & ((1u << shift) - 1), half = 1u << (shift - 1);
    if (rem > half || (rem == half && (h & 1))) h++;
    return (uint16_t)(sign | h);
  }
  uint32_t h = (uint32_t)exp << 10 | man >> 13, rem = man & 0x1fffu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1))) h++;
  return (uint16_t)(sign | h);
}

static int64_t mem_write(exr_const_context_t c, void *user, const void *buf, uint64_t sz,
                         uint64_t off, exr_stream_error_func_ptr_t err) {
  exr_priv *p = user;
  if (off + sz > p->cap) {
    size_t cap = (size_t)(off + sz) * 2;
    uint8_t *b = ins_realloc(p->buf, cap);
    if (!b) {
      p->nomem = true;
      if (err) err(c, EXR_ERR_OUT_OF_MEMORY, "out of memory");
      return -1;
    }
    p->buf = b;
    p->cap = cap;
  }
  memcpy(p->buf + off, buf, sz);
  if (off + sz > p->n) p->n = (size_t)(off + sz);
  return (int64_t)sz;
}

static void on_error(exr_const_context_t c, exr_result_t code, const char *msg) {
  void *user = NULL;
  if (exr_get_user_data(c, &user) == EXR_ERR_SUCCESS && user) {
    exr_priv *p = user;
    snprintf(p->msg, sizeof p->msg, "%s (%s)", msg ? msg : "", exr_get_default_error_message(code));
  }
}

static void *exr_alloc(size_t n) { return ins_malloc(n); }
static void exr_free(void *p) { ins_free(p); }

#define EXR_OK(call)                                                                               \
  do {                                                                                             \
    exr_result_t rc_ = (call);                                                                     \
    if (rc_ != EXR_ERR_SUCCESS) {                                                                  \
      st = INS_ERR(e, p->nomem ? INS_ERR_NOMEM : INS_ERR_IO, "EXR %s: %s failed: %s %s", path,    \
                   #call, exr_get_default_error_message(rc_), p->msg);                             \
      goto done;                                                                                   \
    }                                                                                              \
  } while (0)

static ins_status encode(ins_err *e, ins_recorder *r, const ins_frame *f, const char *path) {
  exr_priv *p = r->priv;
  int w = f->width, h = f->height;
  int64_t n = (int64_t)w * h;
  size_t bpe = r->half ? 2 : 4;
  INS_TRY(ins_reserve(e, &p->planes, &p->planes_cap, n * (int64_t)(4 * bpe + 4), 1));
  /* planes in the file's (alphabetical) channel order: A B G R Z */
  uint8_t *plane[5];
  for (int c = 0; c < 4; c++) plane[c] = (uint8_t *)p->planes + (size_t)c * n * bpe;
  plane[4] = (uint8_t *)p->planes + 4 * (size_t)n * bpe;
  static const int src_comp[4] = {3, 2, 1, 0};
  for (int c = 0; c < 4; c++) {
    for (int64_t i = 0; i < n; i++) {
      uint8_t v = f->rgba[4 * i + src_comp[c]];
      if (r->half) {
        uint16_t hv = c == 0 ? to_half(v / 255.0f) : p->lut_half[v];
        memcpy(plane[c] + 2 * i, &hv, 2);
      } else {
        float fv = c == 0 ? v / 255.0f : p->lut_float[v];
        memcpy(plane[c] + 4 * i, &fv, 4);
      }
    }
  }
  if (r->depth) {
    if (f->depth) memcpy(plane[4], f->depth, (size_t)n * sizeof(float));
    else
      for (int64_t i = 0; i < n; i++) ((float *)(void *)plane[4])[i] = INFINITY;
  }

  ins_status st = INS_OK;
  p->n = 0;
  p->nomem = false;
  p->msg[0] = 0;
  exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
  init.user_data = p;
  init.write_fn = mem_write;
  init.error_handler_fn = on_error;
  init.alloc_fn = exr_alloc;
  init.free_fn = exr_free;
  exr_context_t c = NULL;
  exr_encode_pipeline_t enc;
  bool enc_init = false;
  int part = 0;
  EXR_OK(exr_start_write(&c, path, EXR_WRITE_FILE_DIRECTLY, &init));
  EXR_OK(exr_add_part(c, "frame", EXR_STORAGE_SCANLINE, &part));
  EXR_OK(exr_initialize_required_attr_simple(c, part, w, h,
                                             (exr_compression_t)(r->compression >= 0
                                                                     ? r->compression
                                                                     : EXR_COMPRESSION_ZIP)));
  /* zlib level 1: several times faster than the default for a few % in size */
  if (r->compression < 0 || r->compression == EXR_COMPRESSION_ZIP ||
      r->compression == EXR_COMPRESSION_ZIPS)
    EXR_OK(exr_set_zip_compression_level(c, part, 1));
  exr_pixel_type_t pt = r->half ? EXR_PIXEL_HALF : EXR_PIXEL_FLOAT;
  EXR_OK(exr_add_channel(c, part, "A", pt, EXR_PERCEPTUALLY_LINEAR, 1, 1));
  EXR_OK(exr_add_channel(c, part, "B", pt, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1));
  EXR_OK(exr_add_channel(c, part, "G", pt, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1));
  EXR_OK(exr_add_channel(c, part, "R", pt, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1));
  if (r->depth) EXR_OK(exr_add_channel(c, part, "Z", EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LINEAR, 1, 1));
  EXR_OK(exr_attr_set_int(c, part, "insitu_step", (int32_t)f->step));
  EXR_OK(exr_attr_set_double(c, part, "insitu_time", f->time));
  EXR_OK(exr_write_header(c));
  int32_t spc = 1;
  EXR_OK(exr_get_scanlines_per_chunk(c, part, &spc));
  for (int y = 0; y < h; y += spc) {
    exr_chunk_info_t ci;
    EXR_OK(exr_write_scanline_chunk_info(c, part, y, &ci));
    if (!enc_init) {
      EXR_OK(exr_encoding_initialize(c, part, &ci, &enc));
      enc_init = true;
    } else {
      EXR_OK(exr_encoding_update(c, part, &ci, &enc));
    }
    for (int k = 0; k < enc.channel_count; k++) {
      exr_coding_channel_info_t *ch = &enc.channels[k];
      int idx = ch->channel_name[0] == 'A' ? 0 : ch->channel_name[0] == 'B' ? 1
              : ch->channel_name[0] == 'G' ? 2 : ch->channel_name[0] == 'R' ? 3 : 4;
      size_t eb = idx == 4 ? 4 : bpe;
      ch->user_bytes_per_element = (int16_t)eb;
      ch->user_data_type = (uint16_t)(idx == 4 ? EXR_PIXEL_FLOAT : pt);
      ch->user_pixel_stride = (int32_t)eb;
      ch->user_line_stride = (int32_t)(eb * (size_t)w);
      ch->encode_from_ptr = plane[idx] + (size_t)(ci.start_y) * w * eb;
    }
    if (y == 0) EXR_OK(exr_encoding_choose_default_routines(c, part, &enc));
    EXR_OK(exr_encoding_run(c, part, &enc));
  }
done:
  if (enc_init) exr_encoding_destroy(c, &enc);
  if (c) {
    exr_result_t rc = exr_finish(&c);
    if (st == INS_OK && rc != EXR_ERR_SUCCESS)
      st = INS_ERR(e, p->nomem ? INS_ERR_NOMEM : INS_ERR_IO, "EXR %s: finishing failed: %s %s",
                   path, exr_get_default_error_message(rc), p->msg);
  }
  return st;
}

static ins_status exr_open(ins_err *e, ins_recorder *r) {
  INS_CHECK(e, ins_recorder_pattern_ok(r->path), INS_ERR_CONFIG,
            "exr recorder: path '%s' needs one %%d or %%0Nd for the frame number", r->path);
  exr_priv *p = ins_calloc(1, sizeof *p);
  INS_CHECK(e, p, INS_ERR_NOMEM, "EXR: out of memory");
  for (int i = 0; i < 256; i++) {
    double c = i / 255.0;
    double lin = c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
    p->lut_float[i] = (float)lin;
    p->lut_half[i] = to_half((float)lin);
  }
  r->priv = p;
  return ins_recorder_mkdir_for(e, r->path);
}

static ins_status exr_frame(ins_err *e, ins_recorder *r, const ins_frame *f) {
  char path[1100];
  INS_TRY(ins_recorder_frame_path(e, r->path, f->index, path, sizeof path));
  INS_TRY(encode(e, r, f, path));
  exr_priv *p = r->priv;
  ins_file *file;
  INS_TRY(ins_file_open(e, path, &file));
  ins_status st = ins_file_write(e, file, p->buf, p->n);
  if (st != INS_OK) {
    ins_file_abort(&file);
    return st;
  }
  int64_t bytes = 0;
  INS_TRY(ins_file_commit(e, &file, &bytes));
  r->bytes += bytes;
  return INS_OK;
}

static ins_status exr_close(ins_err *e, ins_recorder *r) {
  (void)e;
  exr_priv *p = r->priv;
  if (p) {
    ins_free(p->buf);
    ins_free(p->planes);
    ins_free(p);
  }
  r->priv = NULL;
  return INS_OK;
}

const ins_rec_driver ins_rec_exr_ops = {.type = "exr",
                                          .default_path = "%s/frame_%%06d.exr",
                                          .open = exr_open,
                                          .frame = exr_frame,
                                          .close = exr_close,
                                          .resumable = true};
#else
const ins_rec_driver ins_rec_exr_ops = {.type = "exr",
                                          .default_path = "%s/frame_%%06d.exr",
                                          .missing = "the library was built without OpenEXR (libopenexr-dev)"};
#endif
