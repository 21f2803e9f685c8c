/*
 * vtkio.c -- VTK XML output of extracts: one stand-alone .vtp per rank per
 * output step (the paper's processor-local datasets), a .pvtp per step and a
 * .pvd time series per extract written by rank 0.  See docs/formats.md.
 *
 * The .vtp files use binary *appended* data (raw, after the XML) with 64-bit
 * block headers, optionally compressed in VTK's zlib block format:
 *   [nblocks][blocksize][last partial block size or 0][csize_0..csize_n-1][data]
 * Points are Float64 so the geometry is exact; connectivity and offsets Int64.
 * Every file goes through the io seam, so it appears whole or not at all.
 */
#include "internal.h"

#include <mpi.h>
#include <stdlib.h>
#include <zlib.h>
#ifdef INS_HAVE_LIBDEFLATE
#include <libdeflate.h>
#endif

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
#define INS_BYTE_ORDER "BigEndian"
#else
#define INS_BYTE_ORDER "LittleEndian"
#endif

/* Uncompressed size of one zlib block; level 1 favours speed over ratio.
 * With libdeflate (the same zlib streams, read by any zlib) its level 2: on
 * the 1.4 MB of a 100-streamline piece 1.7x faster than zlib's level 1 and
 * 3% smaller (its level 1 is 2.6x faster but 11% larger). */
#define ZBLOCK ((int64_t)1 << 16)
#define ZLEVEL 1
#define DEFLATE_LEVEL 2

static const char *vtk_type(ins_dtype t) {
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
static const char *xml_attr(char *buf, size_t len, const char *s) {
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

/* An array declaration.  Under MPI every rank learns the union of all ranks'
 * declarations: the .pvtp declares it, and a piece that lacks an array (a rank
 * with no geometry may declare nothing) writes it filled, because VTK's
 * parallel reader rejects pieces missing a declared array. */
typedef struct decl {
  char name[INS_NAME_MAX];
  int32_t cell, ncomp, type, pad;
} decl;

typedef struct decls {
  int np, nc;
  decl p[32], c[32];
} decls;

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
 * generated blocks are made in w->scratch. */
static const void *blk_bytes(vtp_writer *w, const blk *b, int64_t at, int64_t n) {
  if (b->kind == BLK_DATA) return (const char *)b->data + at;
  if (b->kind == BLK_IOTA) {
    for (int64_t i = 0; i < n / 8; i++) w->scratch[i] = at / 8 + i + 1;
  } else if (b->type == INS_FLOAT32) {
    float *x = (float *)(void *)w->scratch;
    for (int64_t i = 0; i < n / 4; i++) x[i] = __builtin_nanf("");
  } else if (b->type == INS_FLOAT64) {
    double *x = (double *)(void *)w->scratch;
    for (int64_t i = 0; i < n / 8; i++) x[i] = __builtin_nan("");
  } else {
    memset(w->scratch, 0, (size_t)n);
  }
  return w->scratch;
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
  int64_t nblk = (b->nbytes + ZBLOCK - 1) / ZBLOCK;
  int64_t hdr = w->zlen;
  b->off = w->zlen;
  INS_TRY(ins_reserve(w->e, (void **)&w->z, &w->zcap, w->zlen + 8 * (3 + nblk), 1));
  z_put64(w, hdr, (uint64_t)nblk);
  z_put64(w, hdr + 8, (uint64_t)ZBLOCK);
  z_put64(w, hdr + 16, (uint64_t)(b->nbytes % ZBLOCK));
  w->zlen += 8 * (3 + nblk);
  for (int64_t k = 0; k < nblk; k++) {
    int64_t at = k * ZBLOCK;
    int64_t n = b->nbytes - at < ZBLOCK ? b->nbytes - at : ZBLOCK, got = 0;
    INS_TRY(z_block(w, blk_bytes(w, b, at, n), n, &got));
    z_put64(w, hdr + 8 * (3 + k), (uint64_t)got);
    w->zlen += got;
  }
  return INS_OK;
}

static ins_status put_blocks(vtp_writer *w) {
  if (w->compress) return ins_file_write(w->e, w->f, w->z, (size_t)w->zlen);
  for (int i = 0; i < w->nb; i++) {
    const blk *b = &w->b[i];
    uint64_t n = (uint64_t)b->nbytes;
    INS_TRY(ins_file_write(w->e, w->f, &n, 8));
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
                         ind, type, xml_attr(nb, sizeof nb, name), ncomp,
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
    INS_TRY(put_array(w, "        ", vtk_type(w->pa[i].type), w->pa[i].name, w->pa[i].ncomp,
                      w->pa[i].blk));
  INS_TRY(ins_file_printf(e, f, "      </PointData>\n      <CellData>\n"));
  for (int i = 0; i < w->nca; i++)
    INS_TRY(put_array(w, "        ", vtk_type(w->ca[i].type), w->ca[i].name, w->ca[i].ncomp,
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
    for (int i = 0; i < w->nb; i++) INS_TRY(encode_z(w, &w->b[i]));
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

static ins_status vtp_write(ins_err *e, const char *path, const ins_polydata *pd,
                            const decls *more, bool compress, int64_t *bytes, double *t_encode) {
  INS_CHECK(e, path && pd, INS_ERR_ARG, "ins_vtp_write: NULL argument");
  vtp_writer *w = ins_calloc(1, sizeof *w);
  INS_CHECK(e, w, INS_ERR_NOMEM, "%s: out of memory", path);
  w->e = e;
  w->compress = compress;
  ins_status st = ins_file_open(e, path, &w->f);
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
  return vtp_write(e, path, pd, NULL, compress, bytes, NULL);
}

/* ------------------------------------------------------------- parallel */

static void decl_merge(decls *d, const decl *x) {
  decl *list = x->cell ? d->c : d->p;
  int *n = x->cell ? &d->nc : &d->np;
  for (int i = 0; i < *n; i++)
    if (strcmp(list[i].name, x->name) == 0) return;
  if (*n < 32) list[(*n)++] = *x;
}

static void decl_add(decls *d, const ins_array *a, int n, int cell) {
  for (int i = 0; i < n; i++) {
    decl x;
    memset(&x, 0, sizeof x);
    snprintf(x.name, sizeof x.name, "%s", a[i].name);
    x.cell = cell;
    x.ncomp = a[i].ncomp;
    x.type = (int32_t)a[i].type;
    decl_merge(d, &x);
  }
}

/* MPI reduction "union in rank order" (not commutative: lower ranks first). */
static void decl_union(void *in, void *inout, int *len, MPI_Datatype *dt) {
  (void)dt;
  decls *a = in, *b = inout;
  for (int k = 0; k < *len; k++) {
    decls u = a[k];
    for (int i = 0; i < b[k].np; i++) decl_merge(&u, &b[k].p[i]);
    for (int i = 0; i < b[k].nc; i++) decl_merge(&u, &b[k].c[i]);
    b[k] = u;
  }
}

/* Collective: every rank receives in *out the union of all ranks' array
 * declarations, ordered by first appearance in rank order. */
static ins_status gather_decls(ins_context ctx, const ins_polydata *pd, decls *out) {
  decls mine;
  memset(&mine, 0, sizeof mine);
  decl_add(&mine, pd->pa, pd->npa, 0);
  decl_add(&mine, pd->ca, pd->nca, 1);
  *out = mine;
  MPI_Datatype t;
  MPI_Op op;
  if (MPI_Type_contiguous((int)sizeof mine, MPI_BYTE, &t) != MPI_SUCCESS)
    return INS_ERR(&ctx->err, INS_ERR_MPI, "MPI_Type_contiguous failed");
  MPI_Type_commit(&t);
  MPI_Op_create(decl_union, 0, &op);
  int rc = ins_mpi_allreduce(&mine, out, 1, t, op, ctx->comm);
  MPI_Op_free(&op);
  MPI_Type_free(&t);
  INS_CHECK(&ctx->err, rc == MPI_SUCCESS, INS_ERR_MPI, "gathering array declarations failed");
  return INS_OK;
}

static ins_status put_pdecl(ins_err *e, ins_file *f, const decl *d) {
  char nb[6 * INS_NAME_MAX + 8];
  return ins_file_printf(e, f,
                         "      <PDataArray type=\"%s\" Name=\"%s\" NumberOfComponents=\"%d\"/>\n",
                         vtk_type((ins_dtype)d->type), xml_attr(nb, sizeof nb, d->name),
                         d->ncomp);
}


static ins_status pvtp_body(ins_err *e, ins_file *f, const decls *d, const char *name, int nranks,
                            int64_t step) {
  bool normals = false;
  for (int i = 0; i < d->np; i++)
    if (strcmp(d->p[i].name, "Normals") == 0 && d->p[i].ncomp == 3) normals = true;
  INS_TRY(ins_file_printf(e, f,
                          "<?xml version=\"1.0\"?>\n"
                          "<VTKFile type=\"PPolyData\" version=\"1.0\" byte_order=\"%s\" "
                          "header_type=\"UInt64\">\n"
                          "  <PPolyData GhostLevel=\"0\">\n"
                          "    <PPointData%s>\n",
                          INS_BYTE_ORDER, normals ? " Normals=\"Normals\"" : ""));
  for (int i = 0; i < d->np; i++) INS_TRY(put_pdecl(e, f, &d->p[i]));
  INS_TRY(ins_file_printf(e, f, "    </PPointData>\n    <PCellData>\n"));
  for (int i = 0; i < d->nc; i++) INS_TRY(put_pdecl(e, f, &d->c[i]));
  INS_TRY(ins_file_printf(e, f,
                          "    </PCellData>\n"
                          "    <PPoints>\n"
                          "      <PDataArray type=\"Float64\" Name=\"Points\" "
                          "NumberOfComponents=\"3\"/>\n"
                          "    </PPoints>\n"));
  char nb[6 * INS_NAME_MAX + 8];
  xml_attr(nb, sizeof nb, name);
  for (int r = 0; r < nranks; r++)
    INS_TRY(ins_file_printf(e, f, "    <Piece Source=\"%s_s%08lld_r%04d.vtp\"/>\n", nb,
                            (long long)step, r));
  return ins_file_printf(e, f, "  </PPolyData>\n</VTKFile>\n");
}

/* Shortest text that reads back as the same double (0.025, not 0.025000000000000001). */
static const char *fmt_time(char *buf, size_t len, double t) {
  for (int prec = 15; prec <= 17; prec++) {
    snprintf(buf, len, "%.*g", prec, t);
    if (strtod(buf, NULL) == t) break;
  }
  return buf;
}

/* The series: entry i at time[i] names the .pvtp of step file[i] (the step
 * itself, or an earlier step whose files hold the same geometry and fields). */
static ins_status pvd_body(ins_err *e, ins_file *f, const char *name, const double *time,
                           const int64_t *file, int64_t n) {
  char nb[6 * INS_NAME_MAX + 8];
  xml_attr(nb, sizeof nb, name);
  INS_TRY(ins_file_printf(e, f,
                          "<?xml version=\"1.0\"?>\n"
                          "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"%s\">\n"
                          "  <Collection>\n",
                          INS_BYTE_ORDER));
  char tb[32];
  for (int64_t i = 0; i < n; i++)
    INS_TRY(ins_file_printf(e, f,
                            "    <DataSet timestep=\"%s\" group=\"\" part=\"0\" "
                            "file=\"%s/%s_s%08lld.pvtp\"/>\n",
                            fmt_time(tb, sizeof tb, time[i]), nb, nb, (long long)file[i]));
  return ins_file_printf(e, f, "  </Collection>\n</VTKFile>\n");
}

static ins_status write_pvtp(ins_err *e, const char *path, const decls *d, const char *name,
                             int nranks, int64_t step, int64_t *bytes) {
  ins_file *f = NULL;
  INS_TRY(ins_file_open(e, path, &f));
  ins_status st = pvtp_body(e, f, d, name, nranks, step);
  if (st != INS_OK) {
    ins_file_abort(&f);
    return st;
  }
  return ins_file_commit(e, &f, bytes);
}

static ins_status write_pvd(ins_err *e, const char *path, const char *name, const double *time,
                            const int64_t *file, int64_t n, int64_t *bytes) {
  ins_file *f = NULL;
  INS_TRY(ins_file_open(e, path, &f));
  ins_status st = pvd_body(e, f, name, time, file, n);
  if (st != INS_OK) {
    ins_file_abort(&f);
    return st;
  }
  return ins_file_commit(e, &f, bytes);
}

/* Make room for one more series entry (out_step, out_time and, once a step
 * names earlier files, out_file share out_cap; without out_file every entry
 * names its own step's files). */
static ins_status series_reserve(ins_err *e, ins_extract *ex, int64_t need) {
  int64_t c1 = ex->out_cap, c2 = ex->out_cap, c3 = ex->out_cap;
  INS_TRY(ins_reserve(e, (void **)&ex->out_step, &c1, need, sizeof *ex->out_step));
  INS_TRY(ins_reserve(e, (void **)&ex->out_time, &c2, need, sizeof *ex->out_time));
  if (ex->out_file)
    INS_TRY(ins_reserve(e, (void **)&ex->out_file, &c3, need, sizeof *ex->out_file));
  else
    c3 = c1;
  ex->out_cap = c1 < c2 ? (c1 < c3 ? c1 : c3) : (c2 < c3 ? c2 : c3);
  return INS_OK;
}

/* The file step of every entry (out_file, or out_step when none differs). */
static const int64_t *series_files(const ins_extract *ex) {
  return ex->out_file ? ex->out_file : ex->out_step;
}

/* Fill entry idx (reserved).  Fails only when the first entry naming earlier
 * files needs out_file and there is no memory; the entry is then unchanged. */
static ins_status series_set(ins_err *e, ins_extract *ex, int64_t idx, int64_t step, double time,
                             int64_t file) {
  if (file != step && !ex->out_file) {
    int64_t cap = 0;
    INS_TRY(ins_reserve(e, (void **)&ex->out_file, &cap, ex->out_cap, sizeof *ex->out_file));
    memcpy(ex->out_file, ex->out_step, (size_t)ex->out_cap * sizeof *ex->out_file);
  }
  ex->out_step[idx] = step;
  ex->out_time[idx] = time;
  if (ex->out_file) ex->out_file[idx] = file;
  return INS_OK;
}

/* Index of the entry for `step` (a step executed again replaces its entry), or
 * a new one at the end; *n becomes the count with it.  The entry is not filled. */
static ins_status series_slot(ins_err *e, ins_extract *ex, int64_t step, int64_t *idx,
                              int64_t *n) {
  *idx = -1;
  *n = ex->n_out;
  for (int64_t i = 0; i < ex->n_out; i++)
    if (ex->out_step[i] == step) *idx = i;
  if (*idx >= 0) return INS_OK;
  INS_TRY(series_reserve(e, ex, ex->n_out + 1));
  *idx = (*n)++;
  return INS_OK;
}

static ins_status extract_dirs(ins_context ctx, ins_extract *ex, char *dir, size_t len) {
  if (snprintf(dir, len, "%s/%s", ctx->out_dir[0] ? ctx->out_dir : ".", ex->name) >= (int)len)
    return INS_ERR(&ctx->err, INS_ERR_ARG, "output directory name too long: %s/%s",
                   ctx->out_dir, ex->name);
  return INS_OK;
}

static void pvd_path(ins_context ctx, const ins_extract *ex, char *path, size_t len) {
  snprintf(path, len, "%s/%s.pvd", ctx->out_dir[0] ? ctx->out_dir : ".", ex->name);
}

/* Reuse the files of ex->file_step for this step?  Every rank must agree
 * (the .pvtp names one file per rank, all of the same step). */
static ins_status agree_reuse(ins_context ctx, ins_extract *ex, bool *reuse) {
  int mine = ex->unchanged && ex->have_files && ex->file_version == ex->pd_version, all = 0;
  if (ins_mpi_allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, ctx->comm) != MPI_SUCCESS)
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed agreeing on file reuse");
  *reuse = all != 0;
  return INS_OK;
}

static ins_status write_step_async(ins_context ctx, ins_extract *ex, const char *dir, bool reuse);

/* Order of a step: rank 0 makes the directory; agree; the ranks share their
 * array declarations; every rank writes its piece; agree; rank 0 writes the .pvtp
 * and only then the .pvd naming it; agree.  A reader that follows the .pvd
 * therefore always finds complete files.  When every rank's geometry and
 * fields are those of the files last written (ex->unchanged), no piece or
 * .pvtp is written: the .pvd lists this step with the earlier files.  Bytes go
 * to ctx->stats.bytes_written; the caller (context.c) credits the difference
 * to ex->bytes. */
ins_status ins_vtk_write_step(ins_context ctx, ins_extract *ex) {
  ins_err *e = &ctx->err;
  ins_status st = INS_OK;
  long long step = (long long)ctx->step;
  char dir[1024], path[1280];
  st = extract_dirs(ctx, ex, dir, sizeof dir);
  if (st == INS_OK && ctx->rank == 0) st = ins_mkdir_p(e, dir);
  INS_TRY(ins_agree(ctx, st, "mkdir"));
  bool reuse = false;
  INS_TRY(agree_reuse(ctx, ex, &reuse));
  if (ctx->writer) return write_step_async(ctx, ex, dir, reuse);

  decls d;
  int64_t b = 0;
  double t0 = ins_now(), tenc = 0;
  if (!reuse) {
    ex->have_files = false; /* until this step's files are complete */
    st = gather_decls(ctx, &ex->pd, &d);
    snprintf(path, sizeof path, "%s/%s_s%08lld_r%04d.vtp", dir, ex->name, step, ctx->rank);
    if (st == INS_OK) st = vtp_write(e, path, &ex->pd, &d, ctx->compress, &b, &tenc);
    ctx->stats.bytes_written += b;
    INS_TRY(ins_agree(ctx, st, "write"));
  }

  int64_t idx = -1, n = ex->n_out;
  st = series_slot(e, ex, ctx->step, &idx, &n);
  double old_time = 0.0;
  int64_t old_file = 0;
  if (st == INS_OK) {
    if (idx < ex->n_out) old_time = ex->out_time[idx], old_file = series_files(ex)[idx];
    st = series_set(e, ex, idx, ctx->step, ctx->time, reuse ? ex->file_step : ctx->step);
  }
  if (st == INS_OK && ctx->rank == 0) {
    b = 0;
    if (!reuse) {
      snprintf(path, sizeof path, "%s/%s_s%08lld.pvtp", dir, ex->name, step);
      st = write_pvtp(e, path, &d, ex->name, ctx->size, ctx->step, &b);
    }
    if (st == INS_OK) {
      pvd_path(ctx, ex, path, sizeof path);
      st = write_pvd(e, path, ex->name, ex->out_time, series_files(ex), n, &b);
    }
    ctx->stats.bytes_written += b;
  }
  st = ins_agree(ctx, st, "index");
  if (st == INS_OK) {
    ex->n_out = n;
    if (reuse) {
      ex->n_reused++;
    } else {
      ex->n_written++;
      ex->have_files = true;
      ex->file_step = ctx->step;
      ex->file_version = ex->pd_version;
      ex->t_encode += tenc;
      ex->t_io += ins_now() - t0 - tenc;
    }
  } else if (idx >= 0 && idx < ex->n_out) {
    ex->out_time[idx] = old_time;
    if (ex->out_file) ex->out_file[idx] = old_file;
  }
  return st;
}

/* ------------------------------------------------------------- asynchronous */

#include "writer.h"

/* Steps of one extract handed to the writer and not yet known to be complete
 * on every rank; at most MAX_PENDING (a full list waits for the writer). */
#define MAX_PENDING 8

typedef struct pend {
  int64_t seq;        /* job sequence number */
  int64_t step, file; /* series entry: step and the step whose files it names */
  double time;
  bool reuse;         /* no job: names earlier files */
  int state;          /* 0 queued, 1 written, 2 failed (set by the writer) */
  ins_err err;
} pend;

typedef struct vjob {
  ins_job base;       /* first: the writer sees an ins_job */
  struct ins_series_async *sa;
  struct vjob *next_free;
  int64_t seq;        /* -1: a .pvd */
  bool compress;
  char path[1280];    /* piece (.vtp), or the .pvd */
  ins_polydata pd;    /* the library's copy of the piece */
  decls d;
  bool pvtp;          /* rank 0: the step's .pvtp after the piece */
  char pvtp_path[1280];
  char name[INS_NAME_MAX];
  int nranks;
  int64_t step;
  double *time;       /* .pvd snapshot */
  int64_t *file, n, cap_t, cap_f;
  int64_t bytes_out;
  double t_encode, t_io;
} vjob;

struct ins_series_async {
  ins_extract *ex;
  int np;
  pend p[MAX_PENDING];
  int64_t seq;
  int64_t last_ok_file; /* main thread: latest real write confirmed everywhere (-1: none) */
  vjob *pool;           /* recycled jobs (writer lock) */
  int live_jobs;
  bool pvd_failed;      /* writer lock */
  ins_err pvd_err;
  bool pvd_stale;       /* rank 0: confirmed entries not in the .pvd on disk yet */
  double pvd_time;      /* when the last .pvd was queued */
};

/* While running, the .pvd of an extract is rewritten at most this often (each
 * rewrite is a file and an fsync); destroy writes the complete one. */
#define PVD_INTERVAL 1.0

static ins_status vjob_run(ins_job *j) {
  vjob *v = (vjob *)j;
  ins_err *e = &j->err;
  double t0 = ins_now();
  v->bytes_out = 0;
  v->t_encode = 0;
  ins_status st = INS_OK;
  if (v->seq >= 0) {
    int64_t b = 0;
    st = vtp_write(e, v->path, &v->pd, &v->d, v->compress, &b, &v->t_encode);
    v->bytes_out += b;
    if (st == INS_OK && v->pvtp) {
      b = 0;
      st = write_pvtp(e, v->pvtp_path, &v->d, v->name, v->nranks, v->step, &b);
      v->bytes_out += b;
    }
  } else {
    int64_t b = 0;
    st = write_pvd(e, v->path, v->name, v->time, v->file, v->n, &b);
    v->bytes_out += b;
  }
  v->t_io = ins_now() - t0 - v->t_encode;
  return st;
}

/* Writer thread, queue lock held. */
static void vjob_done(ins_job *j) {
  vjob *v = (vjob *)j;
  struct ins_series_async *sa = v->sa;
  ins_extract *ex = sa->ex;
  ex->bytes_async += v->bytes_out;
  if (v->seq >= 0) {
    ex->t_encode += v->t_encode;
    ex->t_io += v->t_io;
    for (int i = 0; i < sa->np; i++)
      if (sa->p[i].seq == v->seq && !sa->p[i].reuse) {
        sa->p[i].state = j->status == INS_OK ? 1 : 2;
        if (j->status != INS_OK) sa->p[i].err = j->err;
      }
  } else if (j->status != INS_OK && !sa->pvd_failed) {
    sa->pvd_failed = true;
    sa->pvd_err = j->err;
  }
  v->next_free = sa->pool;
  sa->pool = v;
}

static struct ins_series_async *series_async(ins_context ctx, ins_extract *ex) {
  if (!ex->async) {
    ex->async = ins_calloc(1, sizeof *ex->async);
    if (!ex->async) return NULL;
    ex->async->ex = ex;
    ex->async->last_ok_file = -1;
  }
  (void)ctx;
  return ex->async;
}

static ins_status get_job(ins_context ctx, struct ins_series_async *sa, vjob **out) {
  ins_writer_lock(ctx->writer);
  vjob *v = sa->pool;
  if (v) sa->pool = v->next_free;
  ins_writer_unlock(ctx->writer);
  if (!v) {
    v = ins_calloc(1, sizeof *v);
    INS_CHECK(&ctx->err, v, INS_ERR_NOMEM, "extract %s: out of memory for a write job",
              sa->ex->name);
    v->sa = sa;
    sa->live_jobs++;
  }
  v->base.run = vjob_run;
  v->base.done = vjob_done;
  v->base.status = INS_OK;
  *out = v;
  return INS_OK;
}

static void put_job(ins_context ctx, vjob *v) {
  ins_writer_lock(ctx->writer);
  v->next_free = v->sa->pool;
  v->sa->pool = v;
  ins_writer_unlock(ctx->writer);
}

static int64_t pd_bytes(const ins_polydata *pd) {
  int64_t b = 24 * pd->npts + 8 * (pd->nverts + 2 * pd->nlines + 2 * pd->npolys) +
              8 * ((pd->nlines ? pd->line_off[pd->nlines] : 0) +
                   (pd->npolys ? pd->poly_off[pd->npolys] : 0));
  for (int i = 0; i < pd->npa; i++)
    b += pd->pa[i].n * pd->pa[i].ncomp * (int64_t)ins_dtype_size(pd->pa[i].type);
  for (int i = 0; i < pd->nca; i++)
    b += pd->ca[i].n * pd->ca[i].ncomp * (int64_t)ins_dtype_size(pd->ca[i].type);
  return b + (int64_t)sizeof(vjob);
}

/* Queue the .pvd of the confirmed series (rank 0). */
static ins_status queue_pvd(ins_context ctx, ins_extract *ex) {
  struct ins_series_async *sa = ex->async;
  vjob *v = NULL;
  INS_TRY(get_job(ctx, sa, &v));
  ins_err *e = &ctx->err;
  ins_status st = ins_reserve(e, (void **)&v->time, &v->cap_t, ex->n_out > 0 ? ex->n_out : 1,
                              sizeof *v->time);
  if (st == INS_OK)
    st = ins_reserve(e, (void **)&v->file, &v->cap_f, ex->n_out > 0 ? ex->n_out : 1,
                     sizeof *v->file);
  if (st != INS_OK) {
    put_job(ctx, v);
    return st;
  }
  memcpy(v->time, ex->out_time, (size_t)ex->n_out * sizeof *v->time);
  memcpy(v->file, series_files(ex), (size_t)ex->n_out * sizeof *v->file);
  v->n = ex->n_out;
  v->seq = -1;
  snprintf(v->name, sizeof v->name, "%s", ex->name);
  pvd_path(ctx, ex, v->path, sizeof v->path);
  v->base.bytes = (int64_t)sizeof *v + 16 * v->n;
  ins_writer_submit(ctx->writer, &v->base);
  return INS_OK;
}

static ins_status write_step_async(ins_context ctx, ins_extract *ex, const char *dir, bool reuse) {
  ins_err *e = &ctx->err;
  struct ins_series_async *sa = series_async(ctx, ex);
  INS_TRY(ins_agree(ctx, sa ? INS_OK : INS_ERR(e, INS_ERR_NOMEM, "extract %s: out of memory",
                                                ex->name),
                    "write"));
  if (sa->np == MAX_PENDING) { /* the same on every rank: wait for the writer, then confirm */
    ins_writer_drain(ctx->writer);
    INS_TRY(ins_vtk_async_poll(ctx, false));
  }
  if (reuse) {
    pend *p = &sa->p[sa->np++];
    *p = (pend){.seq = -1, .step = ctx->step, .file = ex->file_step, .time = ctx->time,
                .reuse = true, .state = 1};
    ex->n_reused++;
    return INS_OK;
  }
  ex->have_files = false;
  decls d;
  ins_status st = gather_decls(ctx, &ex->pd, &d);
  vjob *v = NULL;
  if (st == INS_OK) st = get_job(ctx, sa, &v);
  if (st == INS_OK) st = ins_pd_copy(e, &v->pd, &ex->pd);
  if (st != INS_OK && v) {
    put_job(ctx, v);
    v = NULL;
  }
  INS_TRY(ins_agree(ctx, st, "write"));
  if (!v) return INS_CTX_ERR(ctx, INS_ERR_INTERNAL, "extract %s: no write job", ex->name);
  v->seq = sa->seq++;
  v->d = d;
  v->compress = ctx->compress;
  v->step = ctx->step;
  v->nranks = ctx->size;
  snprintf(v->name, sizeof v->name, "%s", ex->name);
  snprintf(v->path, sizeof v->path, "%s/%s_s%08lld_r%04d.vtp", dir, ex->name,
           (long long)ctx->step, ctx->rank);
  v->pvtp = ctx->rank == 0;
  snprintf(v->pvtp_path, sizeof v->pvtp_path, "%s/%s_s%08lld.pvtp", dir, ex->name,
           (long long)ctx->step);
  v->base.bytes = pd_bytes(&v->pd);
  ins_writer_lock(ctx->writer);
  sa->p[sa->np++] = (pend){.seq = v->seq, .step = ctx->step, .file = ctx->step,
                           .time = ctx->time, .reuse = false, .state = 0};
  ins_writer_unlock(ctx->writer);
  ins_writer_submit(ctx->writer, &v->base);
  ex->have_files = true; /* optimistic: a failure found by the poll clears it */
  ex->file_step = ctx->step;
  ex->file_version = ex->pd_version;
  ex->n_written++;
  return INS_OK;
}

ins_status ins_vtk_async_poll(ins_context ctx, bool final) {
  if (!ctx->writer) return INS_OK;
  if (final) ins_writer_drain(ctx->writer);
  ins_err *e = &ctx->err;
  /* flags: per pending entry (not finished, failed), per extract (.pvd failed) */
  int nflags = 0;
  for (int i = 0; i < ctx->n_extracts; i++)
    nflags += 1 + (ctx->extracts[i].async ? 2 * ctx->extracts[i].async->np : 0);
  if (nflags == ctx->n_extracts && !final) {
    bool any = false;
    for (int i = 0; i < ctx->n_extracts; i++) any |= ctx->extracts[i].async != NULL;
    if (!any) return INS_OK;
  }
  int stack[256];
  int *fl = nflags <= 128 ? stack : ins_malloc((size_t)nflags * 2 * sizeof *fl);
  INS_TRY(ins_agree(ctx, fl ? INS_OK : INS_ERR(e, INS_ERR_NOMEM, "out of memory (poll)"),
                    "asynchronous write"));
  int *all = fl + nflags;
  ins_err mine = {0};
  ins_writer_lock(ctx->writer);
  int k = 0;
  for (int i = 0; i < ctx->n_extracts; i++) {
    struct ins_series_async *sa = ctx->extracts[i].async;
    fl[k++] = sa && sa->pvd_failed;
    if (sa && sa->pvd_failed && mine.status == INS_OK) mine = sa->pvd_err;
    if (sa) sa->pvd_failed = false;
    for (int j = 0; sa && j < sa->np; j++) {
      fl[k++] = sa->p[j].state == 0;
      fl[k++] = sa->p[j].state == 2;
    }
  }
  ins_writer_unlock(ctx->writer);
  if (ins_mpi_allreduce(fl, all, nflags, MPI_INT, MPI_MAX, ctx->comm) != MPI_SUCCESS) {
    if (fl != stack) ins_free(fl);
    return INS_CTX_ERR(ctx, INS_ERR_MPI, "MPI_Allreduce failed collecting the writes");
  }
  bool any_failed = false;
  ins_status st = INS_OK;
  k = 0;
  for (int i = 0; i < ctx->n_extracts; i++) {
    ins_extract *ex = &ctx->extracts[i];
    struct ins_series_async *sa = ex->async;
    if (all[k++]) any_failed = true;
    if (!sa) continue;
    int done = 0;
    bool listed = false;
    ins_writer_lock(ctx->writer);
    for (; done < sa->np && !all[k + 2 * done]; done++) {
      pend *p = &sa->p[done];
      bool ok = !all[k + 2 * done + 1];
      if (p->reuse) ok = ok && p->file == sa->last_ok_file;
      else sa->last_ok_file = ok ? p->step : -1;
      if (!ok) {
        any_failed = true;
        if (p->state == 2 && mine.status == INS_OK) mine = p->err;
        if (!p->reuse && p->step == ex->file_step) ex->have_files = false;
        ex->failures++;
        if (ex->failures >= ctx->max_failures) ex->disabled = true;
        continue;
      }
      ex->failures = 0;
      int64_t idx, n;
      if (st == INS_OK) st = series_slot(e, ex, p->step, &idx, &n);
      if (st == INS_OK) st = series_set(e, ex, idx, p->step, p->time, p->file);
      if (st != INS_OK) continue;
      ex->n_out = n;
      listed = true;
    }
    memmove(sa->p, sa->p + done, (size_t)(sa->np - done) * sizeof *sa->p);
    k += 2 * sa->np;
    sa->np -= done;
    ins_writer_unlock(ctx->writer);
    if (listed) sa->pvd_stale = true;
    if (sa->pvd_stale && ctx->rank == 0 && st == INS_OK &&
        (final || ins_now() - sa->pvd_time >= PVD_INTERVAL)) {
      sa->pvd_stale = false;
      sa->pvd_time = ins_now();
      if (final) {
        char path[1280];
        int64_t b = 0;
        pvd_path(ctx, ex, path, sizeof path);
        st = write_pvd(e, path, ex->name, ex->out_time, series_files(ex), ex->n_out, &b);
        ctx->stats.bytes_written += b;
        ex->bytes += b;
      } else {
        st = queue_pvd(ctx, ex);
      }
    }
  }
  if (fl != stack) ins_free(fl);
  if (st == INS_OK && mine.status != INS_OK) {
    ctx->err = mine;
    size_t n = strlen(ctx->err.msg);
    snprintf(ctx->err.msg + n, sizeof ctx->err.msg - n, " (asynchronous write)");
    st = mine.status;
  }
  if (any_failed || final || st != INS_OK) return ins_agree(ctx, st, "asynchronous write");
  return INS_OK;
}

void ins_vtk_async_free(ins_extract *ex) {
  struct ins_series_async *sa = ex->async;
  if (!sa) return;
  while (sa->pool) {
    vjob *v = sa->pool;
    sa->pool = v->next_free;
    ins_pd_free(&v->pd);
    ins_free(v->time);
    ins_free(v->file);
    ins_free(v);
  }
  ins_free(sa);
  ex->async = NULL;
}
