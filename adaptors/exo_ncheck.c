/*
 * exo_ncheck.c -- detect truncated netCDF classic files before reading them.
 *
 * Exodus II files are netCDF files.  For the classic formats (CDF-1, CDF-2
 * "64-bit offset", CDF-5) the netCDF library reads missing bytes past the end
 * of a truncated file as fill values without any error, so a cut-off results
 * file would replay as zeros.  This file parses the classic header (the
 * format is specified in the netCDF User Guide, "File Format Specification")
 * to find where the last variable ends, exactly as netCDF's own NC_calcsize
 * does, and compares that with the size of the file.  netCDF-4 (HDF5) files
 * are left to HDF5, which reports truncation itself.
 *
 * exo_nc_check_layout() guards the Exodus library (Debian's 6.02) against
 * files whose layout disagrees with their own header, which it trusts: it
 * reads some global attributes into one int or float, some variables whole
 * into arrays sized by a header dimension (the block ids into num_el_blk
 * ints, coordx into num_nodes doubles, time_whole into time_step doubles, the
 * truth table into num_el_blk x num_elem_var ints ...), others with start and
 * count arrays of a fixed rank, and the element type attribute into a
 * 33-byte buffer.  A file with a longer attribute or a variable of another
 * shape made it write past those buffers (heap and stack overflows found by
 * hand-made files, tests/fuzz/regress_exodus/layout_*.e).
 */
#include "exo_ncheck.h"

#include <ctype.h>
#include <errno.h>
#include <netcdf.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

typedef struct rd {
  const unsigned char *p;
  size_t n, at;
  int ver; /* 1, 2 or 5 */
  int bad;
} rd;

static uint64_t be(rd *r, int bytes) {
  if (r->bad || r->n - r->at < (size_t)bytes) {
    r->bad = 1;
    return 0;
  }
  uint64_t v = 0;
  for (int i = 0; i < bytes; i++) v = (v << 8) | r->p[r->at + i];
  r->at += (size_t)bytes;
  return v;
}
/* Sizes saturate instead of wrapping: a header promising more than 2^64 bytes
 * describes a file longer than any on disk, and is reported as truncated. */
static uint64_t sat_mul(uint64_t a, uint64_t b) {
  return a && b > UINT64_MAX / a ? UINT64_MAX : a * b;
}
static uint64_t sat_add(uint64_t a, uint64_t b) { return b > UINT64_MAX - a ? UINT64_MAX : a + b; }
static uint64_t count(rd *r) { return be(r, r->ver == 5 ? 8 : 4); }
static void skip(rd *r, uint64_t bytes) {
  uint64_t padded = (bytes + 3) & ~(uint64_t)3;
  if (r->bad || padded < bytes || padded > r->n - r->at) {
    r->bad = 1;
    return;
  }
  r->at += (size_t)padded;
}
static int type_size(uint64_t t) {
  static const int sz[12] = {0, 1, 1, 2, 4, 4, 8, 1, 2, 4, 8, 8};
  return t >= 1 && t <= 11 ? sz[t] : 0;
}
static void skip_name(rd *r) { skip(r, count(r)); }
static void skip_atts(rd *r) {
  uint64_t tag = be(r, 4), n = count(r);
  if (tag == 0 && n == 0) return;
  if (tag != 0x0C) {
    r->bad = 1;
    return;
  }
  for (uint64_t i = 0; i < n && !r->bad; i++) {
    skip_name(r);
    int ts = type_size(be(r, 4));
    uint64_t ne = count(r);
    if (!ts || ne > r->n) {
      r->bad = 1;
      return;
    }
    skip(r, ne * (uint64_t)ts);
  }
}

int exo_nc_check_size(const char *path, char *msg, size_t len, long long *bytes) {
  struct stat sb;
  if (stat(path, &sb) != 0) return snprintf(msg, len, "%s: %s", path, strerror(errno)), -1;
  *bytes = (long long)sb.st_size;
  FILE *f = fopen(path, "rb");
  if (!f) return snprintf(msg, len, "%s: %s", path, strerror(errno)), -1;
  size_t want = (size_t)sb.st_size < ((size_t)64 << 20) ? (size_t)sb.st_size : ((size_t)64 << 20);
  unsigned char *buf = malloc(want ? want : 1);
  if (!buf) {
    fclose(f);
    return snprintf(msg, len, "%s: out of memory reading the header", path), -1;
  }
  size_t got = fread(buf, 1, want, f);
  fclose(f);
  int rc = 1;
  rd r = {buf, got, 0, 0, 0};
  if (got < 4 || memcmp(buf, "CDF", 3) != 0 || (buf[3] != 1 && buf[3] != 2 && buf[3] != 5))
    goto done; /* not classic netCDF: nothing to check here */
  r.ver = buf[3];
  r.at = 4;
  rc = -1;
  uint64_t numrecs = count(&r);
  int streaming = numrecs == (r.ver == 5 ? UINT64_MAX : 0xFFFFFFFFu);
  /* dimensions */
  uint64_t tag = be(&r, 4), ndims = count(&r);
  uint64_t *dimlen = NULL;
  if (tag != 0 && tag != 0x0A) r.bad = 1;
  if (!r.bad && ndims > r.n / 8) r.bad = 1;
  if (!r.bad) dimlen = calloc(ndims ? ndims : 1, sizeof *dimlen);
  if (!dimlen) r.bad = 1;
  for (uint64_t i = 0; i < ndims && !r.bad; i++) {
    skip_name(&r);
    dimlen[i] = count(&r);
  }
  skip_atts(&r);
  /* variables: remember the last fixed and the last record variable */
  tag = be(&r, 4);
  uint64_t nvars = count(&r);
  if (tag != 0 && tag != 0x0B) r.bad = 1;
  uint64_t recsize = 0, nrec = 0, first_rec_unpadded = 0;
  uint64_t last_fix_end = 0, last_fix_pad = 0, last_rec_begin = 0, last_rec_len = 0,
           last_rec_pad = 0;
  int have_rec = 0, have_fix = 0;
  for (uint64_t v = 0; v < nvars && !r.bad; v++) {
    skip_name(&r);
    uint64_t nd = count(&r), product = 1;
    int is_rec = 0;
    for (uint64_t d = 0; d < nd && !r.bad; d++) {
      uint64_t id = count(&r);
      if (id >= ndims) {
        r.bad = 1;
        break;
      }
      if (dimlen[id] == 0 && d == 0)
        is_rec = 1;
      else
        product = sat_mul(product, dimlen[id]);
    }
    skip_atts(&r);
    int ts = type_size(be(&r, 4));
    count(&r); /* vsize: recomputed below (it saturates for huge variables) */
    uint64_t begin = be(&r, r.ver == 1 ? 4 : 8);
    if (!ts) r.bad = 1;
    uint64_t vlen = sat_mul(product, (uint64_t)ts);
    uint64_t padded = vlen > UINT64_MAX - 3 ? UINT64_MAX : (vlen + 3) & ~(uint64_t)3;
    if (is_rec) {
      if (!nrec) first_rec_unpadded = vlen;
      nrec++;
      recsize = sat_add(recsize, padded);
      have_rec = 1;
      last_rec_begin = begin;
      last_rec_len = padded;
      last_rec_pad = padded - vlen;
    } else {
      have_fix = 1;
      if (sat_add(begin, padded) > last_fix_end) {
        last_fix_end = sat_add(begin, padded);
        last_fix_pad = padded - vlen;
      }
    }
  }
  free(dimlen);
  if (r.bad) {
    snprintf(msg, len, "%s: the netCDF header is truncated or malformed", path);
    goto done;
  }
  if (nrec == 1) recsize = first_rec_unpadded;
  /* The last variable may end without its padding. */
  uint64_t expect = r.at, pad = 0;
  if (have_fix && last_fix_end > expect) expect = last_fix_end, pad = last_fix_pad;
  if (have_rec && !streaming) {
    uint64_t e =
        numrecs > 0 ? sat_add(sat_add(last_rec_begin, sat_mul(numrecs - 1, recsize)), last_rec_len)
                    : last_rec_begin;
    if (e > expect) expect = e, pad = numrecs > 0 ? last_rec_pad : 0;
  }
  if (sat_add((uint64_t)sb.st_size, pad) < expect) {
    snprintf(msg, len,
             "%s: truncated or damaged file: %lld bytes, but its netCDF header describes %llu",
             path, (long long)sb.st_size, (unsigned long long)expect);
    goto done;
  }
  rc = 0;
done:
  free(buf);
  return rc;
}

/* ------------------------------------------------------------ layout */

static size_t dim_len(int ncid, const char *name) {
  int id;
  size_t n = 0;
  if (nc_inq_dimid(ncid, name, &id) != NC_NOERR || nc_inq_dimlen(ncid, id, &n) != NC_NOERR) return 0;
  return n;
}

/* name is prefix, digits[, mid, digits] and nothing more ("connect3",
 * "vals_elem_var2eb7"): the names the Exodus library makes with %d. */
static const char *skip_digits(const char *s) {
  if (!isdigit((unsigned char)*s)) return NULL;
  while (isdigit((unsigned char)*s)) s++;
  return s;
}
static int numbered(const char *name, const char *prefix, const char *mid) {
  size_t l = strlen(prefix);
  if (strncmp(name, prefix, l) != 0 || !(name = skip_digits(name + l))) return 0;
  if (!mid) return *name == '\0';
  l = strlen(mid);
  if (strncmp(name, mid, l) != 0 || !(name = skip_digits(name + l))) return 0;
  return *name == '\0';
}

static int layout(int ncid, const char *path, char *msg, size_t len) {
  /* Global attributes the library reads into a single int or float. */
  static const char *const one_value[] = {"version",      "api_version",
                                          "api version",  "floating_point_word_size",
                                          "floating point word size", "file_size",
                                          "maximum_name_length", "int64_status"};
  for (size_t i = 0; i < sizeof one_value / sizeof one_value[0]; i++) {
    size_t n;
    if (nc_inq_attlen(ncid, NC_GLOBAL, one_value[i], &n) == NC_NOERR && n != 1)
      return snprintf(msg, len,
                      "%s: the global attribute '%s' holds %zu values, the Exodus format has one: "
                      "malformed file",
                      path, one_value[i], n),
             -1;
  }
  /* ex_open returns an error without closing the netCDF file (its memory and
   * descriptor are lost) when the version is missing or below 2.0, or the
   * word size is missing: refused here instead. */
  float version = 0.0f;
  if (nc_get_att_float(ncid, NC_GLOBAL, "version", &version) != NC_NOERR)
    return snprintf(msg, len, "%s: no numeric Exodus 'version' attribute: not an Exodus II file",
                    path),
           -1;
  if (!(version >= 2.0f))
    return snprintf(msg, len, "%s: Exodus version %g is not supported (2.0 or later)", path,
                    (double)version),
           -1;
  int ws = 0;
  if (nc_get_att_int(ncid, NC_GLOBAL, "floating_point_word_size", &ws) != NC_NOERR &&
      nc_get_att_int(ncid, NC_GLOBAL, "floating point word size", &ws) != NC_NOERR)
    return snprintf(msg, len,
                    "%s: no numeric 'floating_point_word_size' attribute: not an Exodus II file",
                    path),
           -1;
  enum { ANY, NBLK, NN, NE, NT, NEV, NDIMS };
  static const char *const dname[NDIMS] = {"", "num_el_blk", "num_nodes", "num_elem",
                                           "time_step", "num_elem_var"};
  size_t val[NDIMS] = {0};
  for (int d = 1; d < NDIMS; d++) val[d] = dim_len(ncid, dname[d]);
  /* Variables read whole (dimension lengths fixed) or by start/count (rank fixed). */
  static const struct {
    const char *name;
    int rank, d[2];
  } want[] = {
      {"eb_prop1", 1, {NBLK}},        {"eb_status", 1, {NBLK}},      {"eb_names", 2, {ANY}},
      {"node_num_map", 1, {NN}},      {"elem_num_map", 1, {NE}},     {"coordx", 1, {NN}},
      {"coordy", 1, {NN}},            {"coordz", 1, {NN}},           {"coord", 2, {ANY}},
      {"time_whole", 1, {NT}},        {"elem_var_tab", 2, {NBLK, NEV}},
      {"name_nod_var", 2, {ANY}},     {"name_elem_var", 2, {ANY}},   {"vals_nod_var", 3, {ANY}},
  };
  int nvars = 0;
  if (nc_inq_nvars(ncid, &nvars) != NC_NOERR) return 0; /* ex_open will say */
  for (int v = 0; v < nvars; v++) {
    char name[NC_MAX_NAME + 1] = "";
    int rank = 0;
    if (nc_inq_varname(ncid, v, name) != NC_NOERR || nc_inq_varndims(ncid, v, &rank) != NC_NOERR)
      continue;
    int wrank = -1;
    const int *wd = NULL;
    for (size_t i = 0; i < sizeof want / sizeof want[0] && wrank < 0; i++)
      if (strcmp(name, want[i].name) == 0) wrank = want[i].rank, wd = want[i].d;
    if (wrank < 0 && (numbered(name, "connect", NULL) || numbered(name, "vals_nod_var", NULL) ||
                      numbered(name, "vals_elem_var", "eb")))
      wrank = 2;
    if (wrank < 0) continue; /* not read by the replay */
    if (rank != wrank)
      return snprintf(msg, len,
                      "%s: variable %s has %d dimensions, the Exodus format gives it %d: "
                      "malformed file",
                      path, name, rank, wrank),
             -1;
    int dims[3];
    if (nc_inq_vardimid(ncid, v, dims) != NC_NOERR) continue;
    for (int k = 0; wd && k < rank && k < 2; k++) {
      size_t n = 0;
      if (wd[k] == ANY || nc_inq_dimlen(ncid, dims[k], &n) != NC_NOERR || n == val[wd[k]])
        continue;
      return snprintf(msg, len,
                      "%s: variable %s has %zu values along its dimension %d, but %s is %zu: "
                      "malformed file",
                      path, name, n, k + 1, dname[wd[k]], val[wd[k]]),
             -1;
    }
    /* ex_get_block reads the element type into 33 bytes (MAX_STR_LENGTH + 1). */
    size_t tl;
    if (numbered(name, "connect", NULL) &&
        nc_inq_attlen(ncid, v, "elem_type", &tl) == NC_NOERR && tl > 33)
      return snprintf(msg, len,
                      "%s: the element type of %s is %zu characters long, the Exodus format "
                      "allows 32: malformed file",
                      path, name, tl),
             -1;
  }
  return 0;
}

int exo_nc_check_layout(const char *path, char *msg, size_t len) {
  int ncid;
  if (nc_open(path, NC_NOWRITE, &ncid) != NC_NOERR) return 0; /* not netCDF: ex_open says so */
  int rc = layout(ncid, path, msg, len);
  nc_close(ncid);
  return rc;
}
