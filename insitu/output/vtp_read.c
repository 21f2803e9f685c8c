/* Reading the extract database (output/vtp_read.h).  The .vtp files are
 * XML followed by raw appended data, which is not XML: the XML part (up to
 * <AppendedData) goes through expat, closed by hand, and the arrays are read
 * from the bytes after the '_' mark at their offsets.  A block is
 *   raw:        [UInt64 nbytes][bytes]
 *   compressed: [nblocks][blocksize][last size or 0][csize_0..][zlib streams]
 * (header_type UInt64, the writer's).  Every size is checked against the
 * file, so a damaged file is an error naming it, never a crash. */
#include "alloc.h"
#include "vtp_priv.h"
#include "vtp_read.h"

#include <expat.h>
#include <stdio.h>
#include <stdlib.h>
#include <zlib.h>
#ifdef INS_HAVE_LIBDEFLATE
#include <libdeflate.h>
#endif

static ins_status slurp(ins_err *e, const char *path, char **buf, size_t *len) {
  FILE *f = fopen(path, "rb");
  INS_CHECK(e, f, INS_ERR_IO, "cannot open %s", path);
  char *b = NULL;
  size_t n = 0, cap = 0;
  for (;;) {
    if (n + 65536 + 1 > cap) {
      size_t nc = cap ? 2 * cap : 1 << 17;
      char *nb = ins_realloc(b, nc);
      if (!nb) {
        ins_free(b);
        fclose(f);
        return INS_ERR(e, INS_ERR_NOMEM, "out of memory reading %s", path);
      }
      b = nb, cap = nc;
    }
    size_t got = fread(b + n, 1, 65536, f);
    n += got;
    if (got < 65536) break;
  }
  bool bad = ferror(f);
  fclose(f);
  if (bad) {
    ins_free(b);
    return INS_ERR(e, INS_ERR_IO, "error reading %s", path);
  }
  b[n] = 0;
  *buf = b;
  *len = n;
  return INS_OK;
}

static const char *attr(const XML_Char **a, const char *name) {
  for (int i = 0; a[i]; i += 2)
    if (strcmp(a[i], name) == 0) return a[i + 1];
  return NULL;
}

/* ---------------------------------------------------------------- .pvd / .pvtp */

typedef struct list_ud {
  ins_err *e;
  ins_status st;
  const char *path;
  const char *tag, *key;   /* element and attribute collected */
  char (*items)[1024];
  double *times;
  int n, cap;
} list_ud;

static void list_start(void *ud_, const XML_Char *name, const XML_Char **a) {
  list_ud *u = ud_;
  if (u->st != INS_OK || strcmp(name, u->tag) != 0) return;
  const char *v = attr(a, u->key);
  if (!v || strlen(v) >= 1024) {
    u->st = INS_ERR(u->e, INS_ERR_IO, "%s: a <%s> without a usable %s", u->path, u->tag, u->key);
    return;
  }
  if (u->n == u->cap) {
    int nc = u->cap ? 2 * u->cap : 64;
    char(*ni)[1024] = ins_realloc(u->items, (size_t)nc * sizeof *ni);
    double *nt = ni ? ins_realloc(u->times, (size_t)nc * sizeof *nt) : NULL;
    if (ni) u->items = ni;
    if (nt) u->times = nt;
    if (!ni || !nt) {
      u->st = INS_ERR(u->e, INS_ERR_NOMEM, "out of memory reading %s", u->path);
      return;
    }
    u->cap = nc;
  }
  snprintf(u->items[u->n], 1024, "%s", v);
  const char *t = attr(a, "timestep");
  u->times[u->n] = t ? strtod(t, NULL) : 0;
  u->n++;
}

static ins_status read_list(ins_err *e, const char *path, list_ud *u) {
  char *buf;
  size_t len;
  INS_TRY(slurp(e, path, &buf, &len));
  XML_Parser p = XML_ParserCreate(NULL);
  if (!p) {
    ins_free(buf);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory (XML parser)");
  }
  u->e = e, u->st = INS_OK, u->path = path;
  XML_SetUserData(p, u);
  XML_SetElementHandler(p, list_start, NULL);
  if (XML_Parse(p, buf, (int)len, 1) == XML_STATUS_ERROR && u->st == INS_OK)
    u->st = INS_ERR(e, INS_ERR_IO, "%s:%lu: %s", path, (unsigned long)XML_GetCurrentLineNumber(p),
                    XML_ErrorString(XML_GetErrorCode(p)));
  XML_ParserFree(p);
  ins_free(buf);
  if (u->st != INS_OK) {
    ins_free(u->items);
    ins_free(u->times);
  }
  return u->st;
}

ins_status ins_pvd_read(ins_err *e, const char *path, ins_series_entry **out, int *n) {
  list_ud u = {.tag = "DataSet", .key = "file"};
  INS_TRY(read_list(e, path, &u));
  ins_series_entry *s = ins_calloc((size_t)(u.n > 0 ? u.n : 1), sizeof *s);
  if (!s) {
    ins_free(u.items), ins_free(u.times);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory reading %s", path);
  }
  for (int i = 0; i < u.n; i++) {
    s[i].time = u.times[i];
    snprintf(s[i].file, sizeof s[i].file, "%s", u.items[i]);
    const char *m = strrchr(u.items[i], '_');
    s[i].step = m && m[1] == 's' ? strtoll(m + 2, NULL, 10) : i;
  }
  ins_free(u.items), ins_free(u.times);
  *out = s;
  *n = u.n;
  return INS_OK;
}

ins_status ins_pvtp_read(ins_err *e, const char *path, char (**out)[1024], int *n) {
  list_ud u = {.tag = "Piece", .key = "Source"};
  INS_TRY(read_list(e, path, &u));
  ins_free(u.times);
  *out = u.items;
  *n = u.n;
  return INS_OK;
}

/* ---------------------------------------------------------------- .vtp */

typedef struct darr {
  char name[INS_NAME_MAX];
  ins_dtype type;
  int ncomp;
  int64_t off;
  int where;   /* 0 point data, 1 cell data, 2 points, 3.. topology (section*2 + conn/offsets) */
} darr;

enum { W_PD, W_CD, W_PTS, W_TOPO };

typedef struct vtp_ud {
  ins_err *e;
  ins_status st;
  const char *path;
  int section;   /* W_PD, W_CD, W_PTS, or W_TOPO + 0 verts / 1 lines / 2 polys */
  bool compressed;
  int64_t npts, ncell[3];
  darr a[80];
  int na;
} vtp_ud;

static bool parse_type(const char *t, ins_dtype *d) {
  static const struct { const char *n; ins_dtype d; } m[] = {
      {"Float32", INS_FLOAT32}, {"Float64", INS_FLOAT64}, {"Int32", INS_INT32},
      {"Int64", INS_INT64},     {"UInt8", INS_UINT8}};
  for (int i = 0; i < 5; i++)
    if (t && strcmp(t, m[i].n) == 0) return *d = m[i].d, true;
  return false;
}

static void vtp_start(void *ud_, const XML_Char *name, const XML_Char **a) {
  vtp_ud *u = ud_;
  if (u->st != INS_OK) return;
  ins_err *e = u->e;
  if (strcmp(name, "VTKFile") == 0) {
    const char *ht = attr(a, "header_type"), *bo = attr(a, "byte_order"), *c = attr(a, "compressor");
    if (!ht || strcmp(ht, "UInt64") != 0 || !bo || strcmp(bo, INS_BYTE_ORDER) != 0) {
      u->st = INS_ERR(e, INS_ERR_IO, "%s: only header_type UInt64 in the byte order %s is read",
                      u->path, INS_BYTE_ORDER);
      return;
    }
    if (c && strcmp(c, "vtkZLibDataCompressor") != 0) {
      u->st = INS_ERR(e, INS_ERR_IO, "%s: compressor %s is not read (vtkZLibDataCompressor is)",
                      u->path, c);
      return;
    }
    u->compressed = c != NULL;
  } else if (strcmp(name, "Piece") == 0) {
    static const char *const k[4] = {"NumberOfPoints", "NumberOfVerts", "NumberOfLines",
                                      "NumberOfPolys"};
    const char *s = attr(a, "NumberOfStrips");
    for (int i = 0; i < 4; i++) {
      const char *v = attr(a, k[i]);
      long long x = v ? strtoll(v, NULL, 10) : -1;
      if (x < 0) {
        u->st = INS_ERR(e, INS_ERR_IO, "%s: Piece without %s", u->path, k[i]);
        return;
      }
      if (i == 0) u->npts = x;
      else u->ncell[i - 1] = x;
    }
    if (s && strtoll(s, NULL, 10) != 0)
      u->st = INS_ERR(e, INS_ERR_IO, "%s: triangle strips are not read", u->path);
  } else if (strcmp(name, "PointData") == 0) u->section = W_PD;
  else if (strcmp(name, "CellData") == 0) u->section = W_CD;
  else if (strcmp(name, "Points") == 0) u->section = W_PTS;
  else if (strcmp(name, "Verts") == 0) u->section = W_TOPO;
  else if (strcmp(name, "Lines") == 0) u->section = W_TOPO + 2;
  else if (strcmp(name, "Polys") == 0) u->section = W_TOPO + 4;
  else if (strcmp(name, "Strips") == 0) u->section = -1;
  else if (strcmp(name, "DataArray") == 0 && u->section >= 0) {
    darr d = {0};
    const char *nm = attr(a, "Name"), *nc = attr(a, "NumberOfComponents"), *fm = attr(a, "format"),
               *of = attr(a, "offset");
    if (!fm || strcmp(fm, "appended") != 0 || !of || !parse_type(attr(a, "type"), &d.type) ||
        !nm || strlen(nm) >= sizeof d.name || u->na == 80) {
      u->st = INS_ERR(e, INS_ERR_IO,
                      "%s: DataArray '%s' is not an appended array of a known type (or too many)",
                      u->path, nm ? nm : "?");
      return;
    }
    snprintf(d.name, sizeof d.name, "%s", nm);
    d.ncomp = nc ? atoi(nc) : 1;
    d.off = strtoll(of, NULL, 10);
    d.where = u->section;
    if (u->section >= W_TOPO) d.where += strcmp(nm, "offsets") == 0;
    if (d.ncomp < 1 || d.ncomp > 64 || d.off < 0) {
      u->st = INS_ERR(e, INS_ERR_IO, "%s: DataArray '%s' has a bad size or offset", u->path, nm);
      return;
    }
    u->a[u->na++] = d;
  }
}

static uint64_t get64(const char *p) {
  uint64_t v;
  memcpy(&v, p, 8);
  return v;
}

/* The bytes of the array at offset off of the appended section [base, end):
 * into *out (allocated, `want` bytes expected). */
static ins_status read_block(ins_err *e, const vtp_ud *u, const char *base, const char *end,
                             int64_t off, int64_t want, void **out) {
  const char *p = base + off;
  INS_CHECK(e, off >= 0 && p + 8 <= end, INS_ERR_IO, "%s: an array offset is past the end",
            u->path);
  void *dst = ins_malloc((size_t)(want > 0 ? want : 1));
  INS_CHECK(e, dst, INS_ERR_NOMEM, "out of memory reading %s", u->path);
  ins_status st = INS_OK;
  if (!u->compressed) {
    uint64_t n = get64(p);
    if (n != (uint64_t)want)
      st = INS_ERR(e, INS_ERR_IO, "%s: an array holds %llu bytes, %lld expected", u->path,
                   (unsigned long long)n, (long long)want);
    else if ((uint64_t)(end - p - 8) < n)
      st = INS_ERR(e, INS_ERR_IO, "%s: an array of %llu bytes runs past the end of the file",
                   u->path, (unsigned long long)n);
    else
      memcpy(dst, p + 8, (size_t)n);
  } else {
    uint64_t nb = get64(p), bs = p + 24 <= end ? get64(p + 8) : 0, last = p + 24 <= end ? get64(p + 16) : 0;
    uint64_t total = nb == 0 ? 0 : (nb - 1) * bs + (last ? last : bs);
    if (p + 24 > end || nb > (uint64_t)(end - p) / 8 || total != (uint64_t)want ||
        (uint64_t)(end - p) < 24 + 8 * nb)
      st = INS_ERR(e, INS_ERR_IO, "%s: a compressed array's header does not match its %lld bytes",
                   u->path, (long long)want);
    const char *z = p + 24 + 8 * nb;
#ifdef INS_HAVE_LIBDEFLATE
    struct libdeflate_decompressor *dd = st == INS_OK ? libdeflate_alloc_decompressor() : NULL;
#endif
    for (uint64_t k = 0; st == INS_OK && k < nb; k++) {
      uint64_t cs = get64(p + 24 + 8 * k), us = k + 1 < nb || !last ? bs : last;
      if ((uint64_t)(end - z) < cs) {
        st = INS_ERR(e, INS_ERR_IO, "%s: a compressed block runs past the end", u->path);
        break;
      }
      bool ok;
#ifdef INS_HAVE_LIBDEFLATE
      size_t got = 0;
      if (dd)
        ok = libdeflate_zlib_decompress(dd, z, (size_t)cs, (char *)dst + k * bs, (size_t)us,
                                        &got) == LIBDEFLATE_SUCCESS && got == us;
      else
#endif
      {
        uLongf dl = (uLongf)us;
        ok = uncompress((Bytef *)dst + k * bs, &dl, (const Bytef *)z, (uLong)cs) == Z_OK && dl == us;
      }
      if (!ok) st = INS_ERR(e, INS_ERR_IO, "%s: a compressed block does not inflate", u->path);
      z += cs;
    }
#ifdef INS_HAVE_LIBDEFLATE
    if (dd) libdeflate_free_decompressor(dd);
#endif
  }
  if (st != INS_OK) {
    ins_free(dst);
    return st;
  }
  *out = dst;
  return INS_OK;
}

static int dsize(ins_dtype t) { return t == INS_FLOAT64 || t == INS_INT64 ? 8 : t == INS_UINT8 ? 1 : 4; }

static ins_status vtp_build(ins_err *e, vtp_ud *u, const char *base, const char *end,
                            ins_polydata *pd) {
  int64_t p0 = pd->npts, c0 = ins_pd_ncells(pd);
  int64_t nc = u->ncell[0] + u->ncell[1] + u->ncell[2];
  void *buf = NULL;
  ins_status st = INS_OK;
  /* points */
  const darr *pts = NULL;
  for (int i = 0; i < u->na; i++)
    if (u->a[i].where == W_PTS) pts = &u->a[i];
  INS_CHECK(e, pts && pts->ncomp == 3 && pts->type == INS_FLOAT64, INS_ERR_IO,
            "%s: no Float64 Points with 3 components", u->path);
  INS_TRY(read_block(e, u, base, end, pts->off, 24 * u->npts, &buf));
  for (int64_t i = 0; st == INS_OK && i < u->npts; i++)
    st = ins_pd_add_point(e, pd, (double *)buf + 3 * i, NULL);
  ins_free(buf);
  INS_TRY(st);
  /* topology: verts, lines, polys (each: connectivity then offsets) */
  int64_t *conn[3] = {NULL, NULL, NULL}, *offs[3] = {NULL, NULL, NULL};
  for (int t = 0; t < 3 && st == INS_OK; t++) {
    const darr *c = NULL, *o = NULL;
    for (int i = 0; i < u->na; i++) {
      if (u->a[i].where == W_TOPO + 2 * t) c = &u->a[i];
      if (u->a[i].where == W_TOPO + 2 * t + 1) o = &u->a[i];
    }
    if (u->ncell[t] == 0) continue;
    if (!c || !o || c->type != INS_INT64 || o->type != INS_INT64) {
      st = INS_ERR(e, INS_ERR_IO, "%s: cells without Int64 connectivity and offsets", u->path);
      break;
    }
    st = read_block(e, u, base, end, o->off, 8 * u->ncell[t], (void **)&offs[t]);
    if (st != INS_OK) break;
    int64_t len = offs[t][u->ncell[t] - 1];
    if (len < 0 || len > ((int64_t)1 << 40)) {
      st = INS_ERR(e, INS_ERR_IO, "%s: bad cell offsets", u->path);
      break;
    }
    st = read_block(e, u, base, end, c->off, 8 * len, (void **)&conn[t]);
    if (st != INS_OK) break;
    int64_t prev = 0, ids[256];
    for (int64_t k = 0; k < u->ncell[t] && st == INS_OK; k++) {
      int64_t n = offs[t][k] - prev;
      if (n < 1 || n > 256 || offs[t][k] > len) {
        st = INS_ERR(e, INS_ERR_IO, "%s: a cell of %lld points", u->path, (long long)n);
        break;
      }
      for (int64_t j = 0; j < n; j++) {
        int64_t id = conn[t][prev + j];
        if (id < 0 || id >= u->npts) {
          st = INS_ERR(e, INS_ERR_IO, "%s: a cell names point %lld of %lld", u->path,
                       (long long)id, (long long)u->npts);
          break;
        }
        ids[j] = id + p0;
      }
      if (st != INS_OK) break;
      if (t == 0) {
        for (int64_t j = 0; j < n && st == INS_OK; j++) st = ins_pd_add_vert(e, pd, ids[j]);
      } else if (t == 1) {
        st = ins_pd_add_line(e, pd, ids, (int)n);
      } else {
        st = ins_pd_add_poly(e, pd, ids, (int)n);
      }
      prev = offs[t][k];
    }
  }
  for (int t = 0; t < 3; t++) ins_free(conn[t]), ins_free(offs[t]);
  INS_TRY(st);
  INS_CHECK(e, u->ncell[0] == 0 || ins_pd_ncells(pd) - c0 == nc, INS_ERR_IO,
            "%s: a vertex cell with several points", u->path);
  /* point and cell arrays */
  for (int i = 0; i < u->na && st == INS_OK; i++) {
    const darr *d = &u->a[i];
    if (d->where != W_PD && d->where != W_CD) continue;
    bool point = d->where == W_PD;
    ins_array *have = point ? ins_pd_find_point_array(pd, d->name) : ins_pd_find_cell_array(pd, d->name);
    if (!have && (point ? p0 : c0) > 0) continue; /* not in the first piece: left out */
    if (have && (have->type != d->type || have->ncomp != d->ncomp)) continue;
    int64_t n0 = point ? p0 : c0, n = point ? u->npts : nc;
    if (!have && (point ? pd->npa : pd->nca) >= 32) continue;
    void *data;
    st = point ? ins_pd_point_array(e, pd, d->name, d->ncomp, d->type, n0 + n, &data)
               : ins_pd_cell_array(e, pd, d->name, d->ncomp, d->type, n0 + n, &data);
    if (st != INS_OK) break;
    int64_t bytes = n * d->ncomp * dsize(d->type);
    st = read_block(e, u, base, end, d->off, bytes, &buf);
    if (st != INS_OK) break;
    memcpy((char *)data + n0 * d->ncomp * dsize(d->type), buf, (size_t)bytes);
    ins_free(buf);
  }
  return st;
}

ins_status ins_vtp_read(ins_err *e, const char *path, ins_polydata *pd) {
  char *buf;
  size_t len;
  INS_TRY(slurp(e, path, &buf, &len));
  char *ap = strstr(buf, "<AppendedData");
  char *mark = ap ? strchr(ap, '_') : NULL;
  if (!mark) {
    ins_free(buf);
    return INS_ERR(e, INS_ERR_IO, "%s: no <AppendedData> section", path);
  }
  vtp_ud u = {.e = e, .st = INS_OK, .path = path, .section = -1};
  XML_Parser p = XML_ParserCreate(NULL);
  if (!p) {
    ins_free(buf);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory (XML parser)");
  }
  XML_SetUserData(p, &u);
  XML_SetElementHandler(p, vtp_start, NULL);
  static const char tail[] = "</VTKFile>";
  if ((XML_Parse(p, buf, (int)(ap - buf), 0) == XML_STATUS_ERROR ||
       XML_Parse(p, tail, (int)strlen(tail), 1) == XML_STATUS_ERROR) &&
      u.st == INS_OK)
    u.st = INS_ERR(e, INS_ERR_IO, "%s:%lu: %s", path, (unsigned long)XML_GetCurrentLineNumber(p),
                   XML_ErrorString(XML_GetErrorCode(p)));
  XML_ParserFree(p);
  ins_status st = u.st;
  if (st == INS_OK) st = vtp_build(e, &u, mark + 1, buf + len, pd);
  ins_free(buf);
  return st;
}
