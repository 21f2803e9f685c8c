/*
 * output/vtp.c -- the .vtp encoder: one stand-alone .vtp per rank per output
 * step (the paper's processor-local datasets); the .pvtp per step and the .pvd
 * series that rank 0 writes are output/series.c.  See docs/formats.md.
 *
 * The .vtp files use binary *appended* data (raw, after the XML) with 64-bit
 * block headers, optionally compressed in VTK's zlib block format:
 *   [nblocks][blocksize][last partial block size or 0][csize_0..csize_n-1][data]
 * Points are Float64 so the geometry is exact; connectivity and offsets Int64.
 * Every file goes through the io seam, so it appears whole or not at all.
 */
#include "alloc.h"
#include "clock.h"
#include "io.h"
#include "pool.h"
#include "vtk.h"
#include "vtp_priv.h"

#include <mpi.h>
#include <stdlib.h>
#include <zlib.h>
#ifdef INS_HAVE_LIBDEFLATE
#include <libdeflate.h>
#endif


/* Uncompressed size of one zlib block; level 1 favours speed over ratio.
 * With libdeflate (the same zlib streams, read by any zlib) its level 2: on
 * the 1.4 MB of a 100-streamline piece 1.7x faster than zlib's level 1 and
 * 3% smaller (its level 1 is 2.6x faster but 11% larger). */
#define ZBLOCK ((int64_t)1 << 16)
#define ZLEVEL 1
#define DEFLATE_LEVEL 2

const char *ins_vtk_type(ins_dtype t) {
  switch (t) {
  case INS_FLOAT32: return "Float32";
  case INS_FLOAT64: return "Float64";
  case INS_INT32: return "Int32";
  case INS_INT64: return "Int64";
  case INS_UINT8: return "UInt8";
  }
  return "Float64";
}

/* XML attribute text: escape the five special characters. */
const char *ins_xml_attr(char *buf, size_t len, const char *s) {
  size_t j = 0;
  for (; *s && j + 7 < len; s++) {
    const char *r = NULL;
    switch (*s) {
    case '&': r = "&amp;"; break;
    case '<': r = "&lt;"; break;
    case '>': r = "&gt;"; break;
    case '"': r = "&quot;"; break;
    case '\'': r = "&apos;"; break;
    default: break;
    }
    if (r) {
      size_t n = strlen(r);
      memcpy(buf + j, r, n);
      j += n;
    } else {
      buf[j++] = *s;
    }
  }
  buf[j] = '\0';
  return buf;
}

/* One appended data array: raw bytes, the VTK vertex offsets 1..n (not stored
 * in the polydata), or a filler (NaN for floats, 0 for integers). */
enum { BLK_DATA, BLK_IOTA, BLK_FILL };
typedef struct blk {
  const void *data;
  int64_t nbytes;
  int kind;
  ins_dtype type; /* of a filler */
  int64_t off;    /* offset in the appended section */
} blk;

/* One <DataArray> of the point or cell data. */
typedef struct xarr {
  const char *name;
  ins_dtype type;
  int ncomp;
  int blk;
} xarr;

#define MAX_ARRAYS 64
#define MAX_BLOCKS (2 * MAX_ARRAYS + 7)

typedef struct vtp_writer {
  ins_err *e;
  ins_file *f;
  bool compress;
  blk b[MAX_BLOCKS];
  int nb;
  xarr pa[MAX_ARRAYS], ca[MAX_ARRAYS];
  int npa, nca;
  unsigned char *z; /* compressed section (compress only) */
  int64_t zlen, zcap;
  z_stream zs;      /* one deflate state, reset per block (cheaper than compress2) */
  bool zinit;
#ifdef INS_HAVE_LIBDEFLATE
  struct libdeflate_compressor *dc; /* used instead of zs when there is one */
#endif
  double t_encode;  /* seconds spent compressing */
  int64_t scratch[ZBLOCK / 8];
} vtp_writer;

static int add_blk(vtp_writer *w, const void *data, int64_t nbytes, int kind, ins_dtype type) {
  blk *b = &w->b[w->nb];
  b->data = data;
  b->nbytes = nbytes;
  b->kind = kind;
  b->type = type;
  b->off = 0;
  return w->nb++;
}

/* Bytes [at, at+n) of a block (at a multiple of ZBLOCK, n <= ZBLOCK);
 * generated blocks are made in `scratch` (ZBLOCK bytes). */
static const void *gen_bytes(const blk *b, int64_t at, int64_t n, int64_t *scratch) {
  if (b->kind == BLK_DATA) return (const char *)b->data + at;
  if (b->kind == BLK_IOTA) {
    for (int64_t i = 0; i < n / 8; i++) scratch[i] = at / 8 + i + 1;
  } else if (b->type == INS_FLOAT32) {
    float *x = (float *)(void *)scratch;
    for (int64_t i = 0; i < n / 4; i++) x[i] = __builtin_nanf("");
  } else if (b->type == INS_FLOAT64) {
    double *x = (double *)(void *)scratch;
    for (int64_t i = 0; i < n / 8; i++) x[i] = __builtin_nan("");
  } else {
    memset(scratch, 0, (size_t)n);
  }
  return scratch;
}

static const void *blk_bytes(vtp_writer *w, const blk *b, int64_t at, int64_t n) {
  return gen_bytes(b, at, n, w->scratch);
}

static void z_put64(vtp_writer *w, int64_t at, uint64_t v) { memcpy(w->z + at, &v, 8); }

static voidpf z_alloc(voidpf user, uInt items, uInt size) {
  (void)user;
  return ins_calloc(items, size);
}

static void z_free(voidpf user, voidpf p) {
  (void)user;
  ins_free(p);
}

/* One block into w->z at w->zlen: its compressed size. */
static ins_status z_block(vtp_writer *w, const void *in, int64_t n, int64_t *out) {
#ifdef INS_HAVE_LIBDEFLATE
  if (w->dc) {
    size_t bound = libdeflate_zlib_compress_bound(w->dc, (size_t)n);
    INS_TRY(ins_reserve(w->e, (void **)&w->z, &w->zcap, w->zlen + (int64_t)bound, 1));
    size_t got = libdeflate_zlib_compress(w->dc, in, (size_t)n, w->z + w->zlen, bound);
    INS_CHECK(w->e, got > 0, INS_ERR_INTERNAL, "libdeflate: a %lld-byte block did not fit its bound",
              (long long)n);
    *out = (int64_t)got;
    return INS_OK;
  }
#endif
  uLong bound = deflateBound(&w->zs, (uLong)n);
  INS_TRY(ins_reserve(w->e, (void **)&w->z, &w->zcap, w->zlen + (int64_t)bound, 1));
  deflateReset(&w->zs);
  w->zs.next_in = (Bytef *)(uintptr_t)in;
  w->zs.avail_in = (uInt)n;
  w->zs.next_out = w->z + w->zlen;
  w->zs.avail_out = (uInt)bound;
  int zr = deflate(&w->zs, Z_FINISH);
  INS_CHECK(w->e, zr == Z_STREAM_END, INS_ERR_INTERNAL, "zlib deflate failed (%d)", zr);
  *out = (int64_t)w->zs.total_out;
  return INS_OK;
}

/* libdeflate when it is built in and its compressor can be had (no memory
 * for it: zlib, which reports its own failure). */
static bool use_libdeflate(vtp_writer *w) {
#ifdef INS_HAVE_LIBDEFLATE
  if (!w->dc && !w->zinit) w->dc = libdeflate_alloc_compressor(DEFLATE_LEVEL);
  return w->dc != NULL;
#else
  (void)w;
  return false;
#endif
}

/* An array's block header at w->zlen: [nblocks][blocksize][last size][the
 * compressed sizes, filled as the blocks are appended]; *hdr: where it starts. */
static ins_status z_header(vtp_writer *w, blk *b, int64_t *nblk, int64_t *hdr) {
  *nblk = (b->nbytes + ZBLOCK - 1) / ZBLOCK;
  *hdr = b->off = w->zlen;
  INS_TRY(ins_reserve(w->e, (void **)&w->z, &w->zcap, w->zlen + 8 * (3 + *nblk), 1));
  z_put64(w, *hdr, (uint64_t)*nblk);
  z_put64(w, *hdr + 8, (uint64_t)ZBLOCK);
  z_put64(w, *hdr + 16, (uint64_t)(b->nbytes % ZBLOCK));
  w->zlen += 8 * (3 + *nblk);
  return INS_OK;
}

static ins_status encode_z(vtp_writer *w, blk *b) {
  if (!use_libdeflate(w) && !w->zinit) {
    w->zs.zalloc = z_alloc;
    w->zs.zfree = z_free;
    w->zs.opaque = NULL;
    int zr = deflateInit(&w->zs, ZLEVEL);
    INS_CHECK(w->e, zr == Z_OK, zr == Z_MEM_ERROR ? INS_ERR_NOMEM : INS_ERR_INTERNAL,
              "zlib deflateInit failed (%d)", zr);
    w->zinit = true;
  }
  int64_t nblk, hdr;
  INS_TRY(z_header(w, b, &nblk, &hdr));
  for (int64_t k = 0; k < nblk; k++) {
    int64_t at = k * ZBLOCK;
    int64_t n = b->nbytes - at < ZBLOCK ? b->nbytes - at : ZBLOCK, got = 0;
    INS_TRY(z_block(w, blk_bytes(w, b, at, n), n, &got));
    z_put64(w, hdr + 8 * (3 + k), (uint64_t)got);
    w->zlen += got;
  }
  return INS_OK;
}

#ifdef INS_HAVE_LIBDEFLATE
/* With libdeflate and more than one thread, the blocks are compressed side
 * by side on the library's pool: up to ZBATCH blocks of one array at a time,
 * each into its own slot of a staging area by the compressor of the thread
 * that takes it, then appended in order -- the bytes of the serial loop
 * (libdeflate's output depends only on the block and the level). */
#define ZBATCH_PER_THREAD 16

typedef struct zitem {
  const blk *b;
  int64_t at, len, hdr_at; /* block bytes, and where its compressed size goes */
  size_t got;
} zitem;

typedef struct zpar {
  vtp_writer *w;
  int threads;
  struct libdeflate_compressor *dc[INS_POOL_MAX];
  int64_t *scratch;    /* ZBLOCK bytes per thread */
  unsigned char *stage;
  size_t bound;        /* bytes per staging slot */
  zitem *it;
  int n, cap;
} zpar;

static void z_item(void *arg, int64_t i, int slot) {
  zpar *p = arg;
  zitem *it = &p->it[i];
  const void *in = gen_bytes(it->b, it->at, it->len, p->scratch + slot * (ZBLOCK / 8));
  it->got = libdeflate_zlib_compress(p->dc[slot], in, (size_t)it->len,
                                     p->stage + (size_t)i * p->bound, p->bound);
}

static ins_status z_flush(zpar *p) {
  vtp_writer *w = p->w;
  if (p->n == 0) return INS_OK;
  ins_pool_for(p->threads, p->n, z_item, p);
  for (int i = 0; i < p->n; i++) {
    const zitem *it = &p->it[i];
    INS_CHECK(w->e, it->got > 0, INS_ERR_INTERNAL,
              "libdeflate: a %lld-byte block did not fit its bound", (long long)it->len);
    INS_TRY(ins_reserve(w->e, (void **)&w->z, &w->zcap, w->zlen + (int64_t)it->got, 1));
    memcpy(w->z + w->zlen, p->stage + (size_t)i * p->bound, it->got);
    z_put64(w, it->hdr_at, (uint64_t)it->got);
    w->zlen += (int64_t)it->got;
  }
  p->n = 0;
  return INS_OK;
}

static ins_status encode_all_par(vtp_writer *w, zpar *p) {
  for (int i = 0; i < w->nb; i++) {
    blk *b = &w->b[i];
    int64_t nblk, hdr;
    INS_TRY(z_header(w, b, &nblk, &hdr));
    for (int64_t k = 0; k < nblk; k++) {
      int64_t at = k * ZBLOCK;
      p->it[p->n++] = (zitem){b, at, b->nbytes - at < ZBLOCK ? b->nbytes - at : ZBLOCK,
                              hdr + 8 * (3 + k), 0};
      if (p->n == p->cap) INS_TRY(z_flush(p));
    }
    INS_TRY(z_flush(p)); /* the next array's header follows this one's data */
  }
  return INS_OK;
}

/* INS_OK and *done when the blocks were compressed in parallel; *done false:
 * one thread, or no memory for the staging (the serial loop then runs). */
static ins_status encode_par(vtp_writer *w, bool *done) {
  *done = false;
  int threads = ins_threads_get();
  if (threads > INS_POOL_MAX) threads = INS_POOL_MAX;
  int64_t total = 0;
  for (int i = 0; i < w->nb; i++) total += w->b[i].nbytes;
  if (threads < 2 || total < 4 * ZBLOCK) return INS_OK;
  zpar p = {.w = w, .threads = threads, .cap = ZBATCH_PER_THREAD * threads};
  bool ok = true;
  for (int t = 0; t < threads && ok; t++) ok = (p.dc[t] = libdeflate_alloc_compressor(DEFLATE_LEVEL));
  if (ok) {
    p.bound = libdeflate_zlib_compress_bound(p.dc[0], ZBLOCK);
    p.scratch = ins_malloc((size_t)threads * ZBLOCK);
    p.stage = ins_malloc((size_t)p.cap * p.bound);
    p.it = ins_malloc((size_t)p.cap * sizeof *p.it);
    ok = p.scratch && p.stage && p.it;
  }
  ins_status st = INS_OK;
  if (ok) {
    st = encode_all_par(w, &p);
    *done = true;
  }
  for (int t = 0; t < threads; t++)
    if (p.dc[t]) libdeflate_free_compressor(p.dc[t]);
  ins_free(p.scratch);
  ins_free(p.stage);
  ins_free(p.it);
  return st;
}
#endif

static ins_status put_blocks(vtp_writer *w) {
  if (w->compress) return ins_file_write(w->e, w->f, w->z, (size_t)w->zlen);
  for (int i = 0; i < w->nb; i++) {
    const blk *b = &w->b[i];
    uint64_t n = (uint64_t)b->nbytes;
    INS_TRY(ins_file_write(w->e, w->f, &n, 8));
    if (b->kind == BLK_DATA) { /* in place, one write (a large one bypasses the buffer) */
      if (b->nbytes > 0) INS_TRY(ins_file_write(w->e, w->f, b->data, (size_t)b->nbytes));
      continue;
    }
    for (int64_t at = 0; at < b->nbytes; at += ZBLOCK) {
      int64_t len = b->nbytes - at < ZBLOCK ? b->nbytes - at : ZBLOCK;
      INS_TRY(ins_file_write(w->e, w->f, blk_bytes(w, b, at, len), (size_t)len));
    }
  }
  return INS_OK;
}

static ins_status put_array(vtp_writer *w, const char *ind, const char *type, const char *name,
                            int ncomp, int bi) {
  char nb[6 * INS_NAME_MAX + 8];
  return ins_file_printf(w->e, w->f,
                         "%s<DataArray type=\"%s\" Name=\"%s\" NumberOfComponents=\"%d\" "
                         "format=\"appended\" offset=\"%lld\"/>\n",
                         ind, type, ins_xml_attr(nb, sizeof nb, name), ncomp,
                         (long long)w->b[bi].off);
}

static bool has_normals(const xarr *a, int n) {
  for (int i = 0; i < n; i++)
    if (strcmp(a[i].name, "Normals") == 0 && a[i].ncomp == 3) return true;
  return false;
}

static ins_status put_xml(vtp_writer *w, const ins_polydata *pd, int bpts, const int topo[3][2]) {
  ins_err *e = w->e;
  ins_file *f = w->f;
  INS_TRY(ins_file_printf(e, f,
                          "<?xml version=\"1.0\"?>\n"
                          "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"%s\" "
                          "header_type=\"UInt64\"%s>\n"
                          "  <PolyData>\n"
                          "    <Piece NumberOfPoints=\"%lld\" NumberOfVerts=\"%lld\" "
                          "NumberOfLines=\"%lld\" NumberOfStrips=\"0\" NumberOfPolys=\"%lld\">\n",
                          INS_BYTE_ORDER,
                          w->compress ? " compressor=\"vtkZLibDataCompressor\"" : "",
                          (long long)pd->npts, (long long)pd->nverts, (long long)pd->nlines,
                          (long long)pd->npolys));
  INS_TRY(ins_file_printf(e, f, "      <PointData%s>\n",
                          has_normals(w->pa, w->npa) ? " Normals=\"Normals\"" : ""));
  for (int i = 0; i < w->npa; i++)
    INS_TRY(put_array(w, "        ", ins_vtk_type(w->pa[i].type), w->pa[i].name, w->pa[i].ncomp,
                      w->pa[i].blk));
  INS_TRY(ins_file_printf(e, f, "      </PointData>\n      <CellData>\n"));
  for (int i = 0; i < w->nca; i++)
    INS_TRY(put_array(w, "        ", ins_vtk_type(w->ca[i].type), w->ca[i].name, w->ca[i].ncomp,
                      w->ca[i].blk));
  INS_TRY(ins_file_printf(e, f, "      </CellData>\n      <Points>\n"));
  INS_TRY(put_array(w, "        ", "Float64", "Points", 3, bpts));
  INS_TRY(ins_file_printf(e, f, "      </Points>\n"));
  static const char *const tag[3] = {"Verts", "Lines", "Polys"};
  for (int t = 0; t < 3; t++) {
    INS_TRY(ins_file_printf(e, f, "      <%s>\n", tag[t]));
    INS_TRY(put_array(w, "        ", "Int64", "connectivity", 1, topo[t][0]));
    INS_TRY(put_array(w, "        ", "Int64", "offsets", 1, topo[t][1]));
    INS_TRY(ins_file_printf(e, f, "      </%s>\n", tag[t]));
  }
  return ins_file_printf(e, f,
                         "    </Piece>\n"
                         "  </PolyData>\n"
                         "  <AppendedData encoding=\"raw\">\n   _");
}

static void add_xarr(vtp_writer *w, xarr *list, int *n, const char *name, ins_dtype type,
                     int ncomp, int64_t tuples, const void *data) {
  int64_t nbytes = tuples * ncomp * (int64_t)ins_dtype_size(type);
  list[*n] = (xarr){name, type, ncomp,
                    add_blk(w, data, nbytes, data ? BLK_DATA : BLK_FILL, type)};
  (*n)++;
}

static bool declared(const ins_array *a, int n, const char *name) {
  for (int i = 0; i < n; i++)
    if (strcmp(a[i].name, name) == 0) return true;
  return false;
}

/* The whole file: the polydata's arrays, then fillers for the declarations of
 * `more` (may be NULL) that the polydata lacks. */
static ins_status vtp_body(vtp_writer *w, const ins_polydata *pd, const decls *more) {
  ins_err *e = w->e;
  int64_t nc = ins_pd_ncells(pd);
  int topo[3][2];
  for (int i = 0; i < pd->npa; i++) {
    const ins_array *a = &pd->pa[i];
    INS_CHECK(e, a->n == pd->npts, INS_ERR_INTERNAL,
              "point array '%s' has %lld tuples for %lld points", a->name, (long long)a->n,
              (long long)pd->npts);
    add_xarr(w, w->pa, &w->npa, a->name, a->type, a->ncomp, a->n, a->data);
  }
  for (int i = 0; i < pd->nca; i++) {
    const ins_array *a = &pd->ca[i];
    INS_CHECK(e, a->n == nc, INS_ERR_INTERNAL, "cell array '%s' has %lld tuples for %lld cells",
              a->name, (long long)a->n, (long long)nc);
    add_xarr(w, w->ca, &w->nca, a->name, a->type, a->ncomp, a->n, a->data);
  }
  for (int i = 0; more && i < more->np; i++)
    if (!declared(pd->pa, pd->npa, more->p[i].name))
      add_xarr(w, w->pa, &w->npa, more->p[i].name, (ins_dtype)more->p[i].type, more->p[i].ncomp,
               pd->npts, NULL);
  for (int i = 0; more && i < more->nc; i++)
    if (!declared(pd->ca, pd->nca, more->c[i].name))
      add_xarr(w, w->ca, &w->nca, more->c[i].name, (ins_dtype)more->c[i].type, more->c[i].ncomp,
               nc, NULL);
  int bpts = add_blk(w, pd->pts, 3 * pd->npts * 8, BLK_DATA, INS_FLOAT64);
  topo[0][0] = add_blk(w, pd->vert_conn, pd->nverts * 8, BLK_DATA, INS_INT64);
  topo[0][1] = add_blk(w, NULL, pd->nverts * 8, BLK_IOTA, INS_INT64);
  topo[1][0] = add_blk(w, pd->line_conn, pd->nlines ? pd->line_off[pd->nlines] * 8 : 0, BLK_DATA,
                       INS_INT64);
  topo[1][1] = add_blk(w, pd->nlines ? pd->line_off + 1 : NULL, pd->nlines * 8, BLK_DATA,
                       INS_INT64);
  topo[2][0] = add_blk(w, pd->poly_conn, pd->npolys ? pd->poly_off[pd->npolys] * 8 : 0,
                       BLK_DATA, INS_INT64);
  topo[2][1] = add_blk(w, pd->npolys ? pd->poly_off + 1 : NULL, pd->npolys * 8, BLK_DATA,
                       INS_INT64);
  if (w->compress) {
    double t0 = ins_now();
    bool done = false;
#ifdef INS_HAVE_LIBDEFLATE
    INS_TRY(encode_par(w, &done));
#endif
    for (int i = 0; !done && i < w->nb; i++) INS_TRY(encode_z(w, &w->b[i]));
    w->t_encode += ins_now() - t0;
  } else {
    int64_t off = 0;
    for (int i = 0; i < w->nb; i++) {
      w->b[i].off = off;
      off += 8 + w->b[i].nbytes;
    }
  }
  INS_TRY(put_xml(w, pd, bpts, topo));
  INS_TRY(put_blocks(w));
  return ins_file_printf(e, w->f, "\n  </AppendedData>\n</VTKFile>\n");
}

ins_status ins_vtp_write_decl(ins_err *e, const char *path, const ins_polydata *pd, bool sync,
                            const decls *more, bool compress, int64_t *bytes, double *t_encode) {
  INS_CHECK(e, path && pd, INS_ERR_ARG, "ins_vtp_write: NULL argument");
  vtp_writer *w = ins_calloc(1, sizeof *w);
  INS_CHECK(e, w, INS_ERR_NOMEM, "%s: out of memory", path);
  w->e = e;
  w->compress = compress;
  ins_status st = ins_file_open(e, path, &w->f);
  if (st == INS_OK) ins_file_set_sync(w->f, sync);
  if (st == INS_OK) st = vtp_body(w, pd, more);
  if (st == INS_OK)
    st = ins_file_commit(e, &w->f, bytes);
  else
    ins_file_abort(&w->f);
  if (w->zinit) deflateEnd(&w->zs);
#ifdef INS_HAVE_LIBDEFLATE
  if (w->dc) libdeflate_free_compressor(w->dc);
#endif
  if (t_encode) *t_encode += w->t_encode;
  ins_free(w->z);
  ins_free(w);
  return st;
}

ins_status ins_vtp_write(ins_err *e, const char *path, const ins_polydata *pd, bool compress,
                         int64_t *bytes) {
  return ins_vtp_write_decl(e, path, pd, true, NULL, compress, bytes, NULL);
}
