/* PNG image sequence.  Each frame is encoded into memory with libpng (RGB,
 * 8 bits) and written through the io seam, so a frame file appears whole or
 * not at all and a failure leaves the earlier frames untouched. */
#include "alloc.h"
#include "io.h"
#include "render.h"
#include <stdio.h>

#ifdef INS_HAVE_PNG
#include <png.h>
#include <zlib.h>
#include <setjmp.h>

typedef struct membuf {
  uint8_t *p;
  size_t n, cap;
  bool nomem;
} membuf;

typedef struct png_priv {
  membuf buf;
  png_bytep *rows;
  int rows_cap;
  char msg[256];
} png_priv;

static void mem_write(png_structp png, png_bytep data, png_size_t n) {
  membuf *b = png_get_io_ptr(png);
  if (b->nomem) return;
  if (b->n + n > b->cap) {
    size_t cap = (b->n + n) * 2;
    uint8_t *p = ins_realloc(b->p, cap);
    if (!p) {
      b->nomem = true;
      png_error(png, "out of memory");
    }
    b->p = p;
    b->cap = cap;
  }
  memcpy(b->p + b->n, data, n);
  b->n += n;
}
static void mem_flush(png_structp png) { (void)png; }

static void on_error(png_structp png, png_const_charp msg) {
  png_priv *pp = png_get_error_ptr(png);
  snprintf(pp->msg, sizeof pp->msg, "%s", msg);
  png_longjmp(png, 1);
}
static void on_warning(png_structp png, png_const_charp msg) {
  (void)png;
  (void)msg;
}

/* Encode rgba (w x h, top row first) as an RGB PNG into pp->buf. */
static ins_status encode(ins_err *e, png_priv *pp, const ins_frame *f) {
  if (pp->rows_cap < f->height) {
    png_bytep *r = ins_realloc(pp->rows, (size_t)f->height * sizeof *r);
    INS_CHECK(e, r, INS_ERR_NOMEM, "PNG: out of memory");
    pp->rows = r;
    pp->rows_cap = f->height;
  }
  for (int y = 0; y < f->height; y++) pp->rows[y] = (png_bytep)(f->rgba + (int64_t)y * f->width * 4);
  pp->buf.n = 0;
  pp->buf.nomem = false;
  pp->msg[0] = 0;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, pp, on_error, on_warning);
  INS_CHECK(e, png, INS_ERR_NOMEM, "PNG: out of memory");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, NULL);
    return INS_ERR(e, INS_ERR_NOMEM, "PNG: out of memory");
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return INS_ERR(e, pp->buf.nomem ? INS_ERR_NOMEM : INS_ERR_INTERNAL, "PNG encoding failed: %s",
                   pp->msg);
  }
  png_set_write_fn(png, &pp->buf, mem_write, mem_flush);
  /* frames are mostly smooth shading on a flat background: the SUB filter with
   * fast run-length-friendly deflate is 4-5x faster than libpng's adaptive
   * default at a similar size */
  png_set_filter(png, 0, PNG_FILTER_SUB);
  png_set_compression_level(png, 1);
  png_set_compression_strategy(png, Z_RLE);
  png_set_IHDR(png, info, (png_uint_32)f->width, (png_uint_32)f->height, 8, PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_set_filler(png, 0, PNG_FILLER_AFTER); /* input rows are RGBA: drop the alpha byte */
  png_write_image(png, pp->rows);
  png_write_end(png, NULL);
  png_destroy_write_struct(&png, &info);
  return INS_OK;
}

static ins_status png_open(ins_err *e, ins_recorder *r) {
  INS_CHECK(e, ins_recorder_pattern_ok(r->path), INS_ERR_CONFIG,
            "png recorder: path '%s' needs one %%d or %%0Nd for the frame number", r->path);
  r->priv = ins_calloc(1, sizeof(png_priv));
  INS_CHECK(e, r->priv, INS_ERR_NOMEM, "PNG: out of memory");
  return ins_recorder_mkdir_for(e, r->path);
}

static ins_status png_frame(ins_err *e, ins_recorder *r, const ins_frame *f) {
  png_priv *pp = r->priv;
  INS_TRY(encode(e, pp, f));
  char path[1100];
  INS_TRY(ins_recorder_frame_path(e, r->path, f->index, path, sizeof path));
  ins_file *file;
  INS_TRY(ins_file_open(e, path, &file));
  ins_status st = ins_file_write(e, file, pp->buf.p, pp->buf.n);
  if (st != INS_OK) {
    ins_file_abort(&file);
    return st;
  }
  int64_t bytes = 0;
  INS_TRY(ins_file_commit(e, &file, &bytes));
  r->bytes += bytes;
  return INS_OK;
}

static ins_status png_close(ins_err *e, ins_recorder *r) {
  (void)e;
  png_priv *pp = r->priv;
  if (pp) {
    ins_free(pp->buf.p);
    ins_free(pp->rows);
    ins_free(pp);
  }
  r->priv = NULL;
  return INS_OK;
}

ins_status ins_png_write(ins_err *e, const char *path, const ins_image *img, int64_t *bytes) {
  png_priv pp = {0};
  ins_frame f = {.width = img->w, .height = img->h, .rgba = img->rgba};
  ins_status st = encode(e, &pp, &f);
  ins_file *file = NULL;
  if (st == INS_OK) st = ins_file_open(e, path, &file);
  if (st == INS_OK) {
    st = ins_file_write(e, file, pp.buf.p, pp.buf.n);
    if (st != INS_OK) ins_file_abort(&file);
    else st = ins_file_commit(e, &file, bytes);
  }
  ins_free(pp.buf.p);
  ins_free(pp.rows);
  return st;
}

const ins_rec_driver ins_rec_png_ops = {.type = "png",
                                          .default_path = "%s/frame_%%06d.png",
                                          .open = png_open,
                                          .frame = png_frame,
                                          .close = png_close,
                                          .resumable = true};
#else
ins_status ins_png_write(ins_err *e, const char *path, const ins_image *img, int64_t *bytes) {
  (void)path;
  (void)img;
  (void)bytes;
  return INS_ERR(e, INS_ERR_UNSUPPORTED, "plots need libpng (libpng-dev)");
}
const ins_rec_driver ins_rec_png_ops = {.type = "png",
                                          .default_path = "%s/frame_%%06d.png",
                                          .missing = "the library was built without libpng (libpng-dev)"};
#endif
