/* Sort-last depth compositing by binary swap (Ma, Painter, Hansen and Krogh,
 * "Parallel volume rendering using binary-swap compositing", 1994).
 *
 * With P ranks, the ranks beyond the largest power of two P2 <= P first send
 * their whole image to rank r - P2 (the "fold").  The P2 remaining ranks then
 * run log2(P2) stages: at stage k, rank r pairs with r ^ 2^k, the rank with the
 * bit clear keeps the first half of its current pixel range and sends the
 * second half, the partner the reverse, and each composites what it receives
 * into the half it keeps.  Every rank ends with 1/P2 of the finished frame and
 * those pieces are gathered to rank 0.  Each rank sends about one image in
 * total, independent of P, instead of P-1 full images arriving at rank 0.
 *
 * Ties (equal depth) go to the lower ranks, so the result does not depend on
 * the message order.
 *
 * Only the pixels that can change the result travel: a rank's piece covers a
 * part of the frame, and a pixel at depth 1 (background) never wins the depth
 * test, so every message carries the runs of covered pixels of its range
 * (gaps shorter than GAP pixels ride along), with their colour and depth
 * (encode/composite_runs).  The final pieces gathered to rank 0 carry every
 * pixel that is not exactly the background (depth 1 and the colour of the
 * range's first depth-1 pixel), and rank 0 fills the rest with that colour
 * and depth 1 (copy_runs), so rank 0 ends with the same bytes as if every
 * pixel had travelled. */
#include "comm.h"
#include "alloc.h"
#include "render.h"
#include <limits.h>
#include <math.h>

ins_status ins_image_resize(ins_err *e, ins_image *img, int w, int h) {
  INS_CHECK(e, w > 0 && h > 0 && w <= 16384 && h <= 16384, INS_ERR_ARG,
            "image size %dx%d out of range (1..16384)", w, h);
  int64_t n = (int64_t)w * h;
  if (n > img->cap) {
    uint8_t *c = ins_realloc(img->rgba, (size_t)n * 4);
    INS_CHECK(e, c, INS_ERR_NOMEM, "out of memory for a %dx%d image", w, h);
    img->rgba = c;
    float *d = ins_realloc(img->depth, (size_t)n * sizeof(float));
    INS_CHECK(e, d, INS_ERR_NOMEM, "out of memory for a %dx%d depth image", w, h);
    img->depth = d;
    img->cap = n;
  }
  img->w = w;
  img->h = h;
  return INS_OK;
}

void ins_image_clear(ins_image *img, const float bg[4]) {
  uint8_t c[4];
  for (int i = 0; i < 4; i++) {
    float v = bg[i] < 0 ? 0 : bg[i] > 1 ? 1 : bg[i];
    c[i] = (uint8_t)lrintf(v * 255.0f);
  }
  int64_t n = (int64_t)img->w * img->h;
  for (int64_t i = 0; i < n; i++) {
    memcpy(img->rgba + 4 * i, c, 4);
    img->depth[i] = 1.0f;
  }
}

void ins_image_free(ins_image *img) {
  ins_free(img->rgba);
  ins_free(img->depth);
  ins_free(img->xbuf);
  memset(img, 0, sizeof *img);
}

void ins_composite_span(uint8_t *dst_rgba, float *dst_z, const uint8_t *src_rgba,
                        const float *src_z, int64_t n, bool src_first) {
  if (src_first) {
    for (int64_t i = 0; i < n; i++)
      if (src_z[i] <= dst_z[i] && src_z[i] < 1.0f) {
        dst_z[i] = src_z[i];
        memcpy(dst_rgba + 4 * i, src_rgba + 4 * i, 4);
      }
  } else {
    for (int64_t i = 0; i < n; i++)
      if (src_z[i] < dst_z[i]) {
        dst_z[i] = src_z[i];
        memcpy(dst_rgba + 4 * i, src_rgba + 4 * i, 4);
      }
  }
}

/* Pixel range owned by rank r (< p2) after all binary-swap stages. */
static void final_range(int r, int p2, int64_t n, int64_t *lo, int64_t *hi) {
  int64_t a = 0, b = n;
  for (int bit = 1; bit < p2; bit <<= 1) {
    int64_t mid = a + (b - a) / 2;
    if (r & bit) a = mid;
    else b = mid;
  }
  *lo = a;
  *hi = b;
}


/* ---------------------------------------------------------------- run-length messages
 * A message of a pixel range of m pixels: int32 header {nruns, npix, ref
 * colour, 0}, nruns (start, length) pairs relative to the range's first pixel,
 * then the runs' colours (4 bytes a pixel) and depths (floats), all 4-byte
 * units; it travels as MPI_INT. */
#define GAP 16

/* Bytes of the largest message of m pixels (runs are at least GAP apart). */
static int64_t enc_bound(int64_t m) { return 16 + 8 * (m / (GAP + 1) + 1) + 8 * m; }

/* Whether pixel i travels: covered, or (for the gather) not the background. */
static inline bool keep_px(const float *z, const uint8_t *c, int64_t i, bool gather,
                           uint32_t ref) {
  if (z[i] < 1.0f) return true;
  if (!gather) return false;
  uint32_t v;
  memcpy(&v, c + 4 * i, 4);
  return v != ref;
}

/* Encode pixels lo .. lo+m of img into buf (enc_bound(m) bytes); returns the
 * message's bytes. */
static int64_t encode(const ins_image *img, int64_t lo, int64_t m, bool gather, uint8_t *buf) {
  const float *z = img->depth + lo;
  const uint8_t *c = img->rgba + 4 * lo;
  uint32_t ref = 0;
  if (gather)
    for (int64_t i = 0; i < m; i++)
      if (!(z[i] < 1.0f)) {
        memcpy(&ref, c + 4 * i, 4);
        break;
      }
  int32_t *runs = (int32_t *)(void *)(buf + 16);
  int64_t nr = 0, np = 0, i = 0;
  while (i < m) {
    while (i < m && !keep_px(z, c, i, gather, ref)) i++;
    if (i == m) break;
    int64_t s = i, last = i;
    for (i = s + 1; i < m; i++) {
      if (keep_px(z, c, i, gather, ref)) last = i;
      else if (i - last >= GAP) break;
    }
    runs[2 * nr] = (int32_t)s;
    runs[2 * nr + 1] = (int32_t)(last - s + 1);
    np += last - s + 1;
    nr++;
    i = last + 1;
  }
  uint8_t *pc = (uint8_t *)(runs + 2 * nr);
  float *pz = (float *)(void *)(pc + 4 * np);
  for (int64_t r = 0; r < nr; r++) {
    int64_t s0 = runs[2 * r], len = runs[2 * r + 1];
    memcpy(pc, c + 4 * s0, (size_t)len * 4);
    memcpy(pz, z + s0, (size_t)len * sizeof(float));
    pc += 4 * len;
    pz += len;
  }
  int32_t hdr[4] = {(int32_t)nr, (int32_t)np, 0, 0};
  memcpy(&hdr[2], &ref, 4);
  memcpy(buf, hdr, sizeof hdr);
  return 16 + 8 * nr + 8 * np;
}

/* The runs of a message received for a range of m pixels (bytes: what
 * arrived at most), checked before use. */
static ins_status open_msg(ins_err *e, const uint8_t *buf, int64_t bytes, int64_t m,
                           const int32_t **runs, int64_t *nr, const uint8_t **pc,
                           const float **pz, uint32_t *ref) {
  int32_t hdr[4];
  INS_CHECK(e, bytes >= 16, INS_ERR_INTERNAL, "compositing: a short message (%lld bytes)",
            (long long)bytes);
  memcpy(hdr, buf, sizeof hdr);
  int64_t n_r = hdr[0], n_p = hdr[1];
  INS_CHECK(e, n_r >= 0 && n_p >= 0 && n_p <= m && 16 + 8 * n_r + 8 * n_p <= bytes,
            INS_ERR_INTERNAL, "compositing: a malformed message (%lld runs, %lld pixels)",
            (long long)n_r, (long long)n_p);
  *runs = (const int32_t *)(const void *)(buf + 16);
  int64_t tot = 0, end = 0;
  for (int64_t r = 0; r < n_r; r++) {
    int64_t s0 = (*runs)[2 * r], len = (*runs)[2 * r + 1];
    INS_CHECK(e, s0 >= end && len > 0 && s0 + len <= m, INS_ERR_INTERNAL,
              "compositing: a malformed message (run %lld)", (long long)r);
    end = s0 + len;
    tot += len;
  }
  INS_CHECK(e, tot == n_p, INS_ERR_INTERNAL, "compositing: a malformed message (pixels)");
  *nr = n_r;
  *pc = (const uint8_t *)(*runs + 2 * n_r);
  *pz = (const float *)(const void *)(*pc + 4 * n_p);
  memcpy(ref, &hdr[2], 4);
  return INS_OK;
}

/* Composite a received message into pixels lo .. lo+m of img. */
static ins_status composite_runs(ins_err *e, ins_image *img, int64_t lo, int64_t m,
                                 const uint8_t *buf, int64_t bytes, bool src_first) {
  const int32_t *runs;
  int64_t nr;
  const uint8_t *pc;
  const float *pz;
  uint32_t ref;
  INS_TRY(open_msg(e, buf, bytes, m, &runs, &nr, &pc, &pz, &ref));
  for (int64_t r = 0; r < nr; r++) {
    int64_t s0 = lo + runs[2 * r], len = runs[2 * r + 1];
    ins_composite_span(img->rgba + 4 * s0, img->depth + s0, pc, pz, len, src_first);
    pc += 4 * len;
    pz += len;
  }
  return INS_OK;
}

/* Rank 0: a final piece into pixels lo .. lo+m, the background between runs. */
static ins_status copy_runs(ins_err *e, ins_image *img, int64_t lo, int64_t m, const uint8_t *buf,
                            int64_t bytes) {
  const int32_t *runs;
  int64_t nr;
  const uint8_t *pc;
  const float *pz;
  uint32_t ref;
  INS_TRY(open_msg(e, buf, bytes, m, &runs, &nr, &pc, &pz, &ref));
  int64_t at = 0;
  for (int64_t r = 0; r <= nr; r++) {
    int64_t s0 = r < nr ? runs[2 * r] : m, len = r < nr ? runs[2 * r + 1] : 0;
    for (int64_t i = lo + at; i < lo + s0; i++) {
      memcpy(img->rgba + 4 * i, &ref, 4);
      img->depth[i] = 1.0f;
    }
    memcpy(img->rgba + 4 * (lo + s0), pc, (size_t)len * 4);
    memcpy(img->depth + lo + s0, pz, (size_t)len * sizeof(float));
    pc += 4 * len;
    pz += len;
    at = s0 + len;
  }
  return INS_OK;
}

/* Send sbytes of sb to peer and receive at most rcap bytes from it into rb. */
static ins_status swap(ins_err *e, MPI_Comm comm, int peer, const uint8_t *sb, int64_t sbytes,
                       uint8_t *rb, int64_t rcap, int tag) {
  MPI_Request rq[2];
  INS_MPI(e, ins_mpi_irecv(rb, (int)(rcap / 4), MPI_INT, peer, tag, comm, &rq[0]),
          "compositing receive");
  INS_MPI(e, ins_mpi_isend(sb, (int)(sbytes / 4), MPI_INT, peer, tag, comm, &rq[1]),
          "compositing send");
  INS_MPI(e, ins_mpi_waitall(2, rq, MPI_STATUSES_IGNORE), "compositing exchange");
  return INS_OK;
}

/* sb, rb: enc_bound(maxm) bytes each, maxm the largest range any message carries. */
static ins_status composite(ins_err *e, MPI_Comm comm, ins_image *img, uint8_t *sb, uint8_t *rb,
                            int64_t cap, int rank, int size) {
  int64_t n = (int64_t)img->w * img->h;
  int p2 = 1;
  while (p2 * 2 <= size) p2 *= 2;
  if (rank >= p2) {
    int64_t b = encode(img, 0, n, false, sb);
    INS_MPI(e, ins_mpi_send(sb, (int)(b / 4), MPI_INT, rank - p2, 73, comm), "fold send");
  } else {
    if (rank + p2 < size) {
      INS_MPI(e, ins_mpi_recv(rb, (int)(cap / 4), MPI_INT, rank + p2, 73, comm, MPI_STATUS_IGNORE),
              "fold receive");
      INS_TRY(composite_runs(e, img, 0, n, rb, cap, false));
    }
    int64_t a = 0, b = n;
    for (int bit = 1; bit < p2; bit <<= 1) {
      int peer = rank ^ bit;
      int64_t mid = a + (b - a) / 2;
      bool low = (rank & bit) == 0;
      int64_t keep_lo = low ? a : mid, keep_hi = low ? mid : b;
      int64_t send_lo = low ? mid : a, send_hi = low ? b : mid;
      int64_t sbytes = encode(img, send_lo, send_hi - send_lo, false, sb);
      INS_TRY(swap(e, comm, peer, sb, sbytes, rb, cap, 71));
      INS_TRY(composite_runs(e, img, keep_lo, keep_hi - keep_lo, rb, cap, !low));
      a = keep_lo;
      b = keep_hi;
    }
  }
  /* gather the pieces to rank 0, one at a time into the one buffer */
  if (rank == 0) {
    for (int r = 1; r < p2; r++) {
      int64_t lo, hi;
      final_range(r, p2, n, &lo, &hi);
      INS_MPI(e, ins_mpi_recv(rb, (int)(cap / 4), MPI_INT, r, 75, comm, MPI_STATUS_IGNORE),
              "gather receive");
      INS_TRY(copy_runs(e, img, lo, hi - lo, rb, cap));
    }
  } else if (rank < p2) {
    int64_t lo, hi;
    final_range(rank, p2, n, &lo, &hi);
    int64_t sbytes = encode(img, lo, hi - lo, true, sb);
    INS_MPI(e, ins_mpi_send(sb, (int)(sbytes / 4), MPI_INT, 0, 75, comm), "gather send");
  }
  return INS_OK;
}

ins_status ins_composite(ins_err *e, MPI_Comm comm, ins_image *img) {
  int rank, size;
  INS_MPI(e, ins_comm_rank_size(comm, &rank, &size), "MPI_Comm_rank/size");
  if (size == 1) return INS_OK;
  int64_t n = (int64_t)img->w * img->h;
  int p2 = 1;
  while (p2 * 2 <= size) p2 *= 2;
  /* the largest range a message carries: the whole image folded in, else a half */
  int64_t maxm = size > p2 ? n : n - n / 2;
  int64_t cap = enc_bound(maxm);
  /* scratch for a message out and one in, kept in the image between frames */
  int ok = cap / 4 <= INT_MAX;
  if (ok && 2 * cap > img->xcap) {
    ins_free(img->xbuf);
    img->xbuf = ins_malloc((size_t)(2 * cap));
    img->xcap = img->xbuf ? 2 * cap : 0;
    ok = img->xbuf != NULL;
  }
  /* one collective: every rank must agree on the size (or the exchanges would
   * mismatch) and have its scratch */
  int v[5] = {img->w, img->h, -img->w, -img->h, ok}, m[5];
  INS_MPI(e, ins_mpi_allreduce(v, m, 5, MPI_INT, MPI_MIN, comm), "size check");
  INS_CHECK(e, m[0] == -m[2] && m[1] == -m[3], INS_ERR_INTERNAL,
            "compositing: ranks disagree on the image size (%dx%d .. %dx%d)", m[0], m[1], -m[2],
            -m[3]);
  int all_ok = m[4];
  ins_status st = INS_OK;
  if (!ok) st = INS_ERR(e, INS_ERR_NOMEM, "compositing: out of memory for %lld pixels", (long long)n);
  else if (!all_ok) st = INS_ERR(e, INS_ERR_REMOTE, "compositing: another rank ran out of memory");
  else st = composite(e, comm, img, img->xbuf, img->xbuf + cap, cap, rank, size);
  return st;
}
