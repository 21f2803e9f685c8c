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
 * the message order. */
#include "comm.h"
#include "alloc.h"
#include "render.h"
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
  ins_free(img->xrgba);
  ins_free(img->xdepth);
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


/* Exchange: send n pixels starting at `so`, receive n2 pixels into scratch;
 * colour and depth travel at the same time. */
static ins_status swap(ins_err *e, MPI_Comm comm, int peer, const ins_image *img, int64_t so,
                       int64_t sn, uint8_t *rc, float *rz, int64_t rn) {
  MPI_Request rq[4];
  INS_MPI(e, ins_mpi_irecv(rc, (int)(4 * rn), MPI_BYTE, peer, 71, comm, &rq[0]), "colour exchange");
  INS_MPI(e, ins_mpi_irecv(rz, (int)rn, MPI_FLOAT, peer, 72, comm, &rq[1]), "depth exchange");
  INS_MPI(e, ins_mpi_isend(img->rgba + 4 * so, (int)(4 * sn), MPI_BYTE, peer, 71, comm, &rq[2]),
         "colour exchange");
  INS_MPI(e, ins_mpi_isend(img->depth + so, (int)sn, MPI_FLOAT, peer, 72, comm, &rq[3]),
         "depth exchange");
  INS_MPI(e, ins_mpi_waitall(4, rq, MPI_STATUSES_IGNORE), "exchange");
  return INS_OK;
}

static ins_status composite(ins_err *e, MPI_Comm comm, ins_image *img, uint8_t *sc, float *sz,
                            int rank, int size) {
  int64_t n = (int64_t)img->w * img->h;
  int p2 = 1;
  while (p2 * 2 <= size) p2 *= 2;
  if (rank >= p2) {
    INS_MPI(e, ins_mpi_send(img->rgba, (int)(4 * n), MPI_BYTE, rank - p2, 73, comm), "fold send");
    INS_MPI(e, ins_mpi_send(img->depth, (int)n, MPI_FLOAT, rank - p2, 74, comm), "fold send");
  } else {
    if (rank + p2 < size) {
      INS_MPI(e, ins_mpi_recv(sc, (int)(4 * n), MPI_BYTE, rank + p2, 73, comm, MPI_STATUS_IGNORE),
             "fold receive");
      INS_MPI(e, ins_mpi_recv(sz, (int)n, MPI_FLOAT, rank + p2, 74, comm, MPI_STATUS_IGNORE),
             "fold receive");
      ins_composite_span(img->rgba, img->depth, sc, sz, n, false);
    }
    int64_t a = 0, b = n;
    for (int bit = 1; bit < p2; bit <<= 1) {
      int peer = rank ^ bit;
      int64_t mid = a + (b - a) / 2;
      bool low = (rank & bit) == 0;
      int64_t keep_lo = low ? a : mid, keep_hi = low ? mid : b;
      int64_t send_lo = low ? mid : a, send_hi = low ? b : mid;
      INS_TRY(swap(e, comm, peer, img, send_lo, send_hi - send_lo, sc, sz, keep_hi - keep_lo));
      ins_composite_span(img->rgba + 4 * keep_lo, img->depth + keep_lo, sc, sz,
                         keep_hi - keep_lo, !low);
      a = keep_lo;
      b = keep_hi;
    }
  }
  /* gather the pieces to rank 0 */
  if (rank == 0) {
    MPI_Request rq[2 * 64];
    int nr = 0;
    for (int r = 1; r < p2; r++) {
      int64_t lo, hi;
      final_range(r, p2, n, &lo, &hi);
      INS_MPI(e,
             ins_mpi_irecv(img->rgba + 4 * lo, (int)(4 * (hi - lo)), MPI_BYTE, r, 75, comm, &rq[nr++]),
             "gather receive");
      INS_MPI(e, ins_mpi_irecv(img->depth + lo, (int)(hi - lo), MPI_FLOAT, r, 76, comm, &rq[nr++]),
             "gather receive");
      if (nr == 2 * 64 || r == p2 - 1) {
        INS_MPI(e, ins_mpi_waitall(nr, rq, MPI_STATUSES_IGNORE), "gather receive");
        nr = 0;
      }
    }
  } else if (rank < p2) {
    int64_t lo, hi;
    final_range(rank, p2, n, &lo, &hi);
    MPI_Request rq[2];
    INS_MPI(e, ins_mpi_isend(img->rgba + 4 * lo, (int)(4 * (hi - lo)), MPI_BYTE, 0, 75, comm, &rq[0]),
           "gather send");
    INS_MPI(e, ins_mpi_isend(img->depth + lo, (int)(hi - lo), MPI_FLOAT, 0, 76, comm, &rq[1]),
           "gather send");
    INS_MPI(e, ins_mpi_waitall(2, rq, MPI_STATUSES_IGNORE), "gather send");
  }
  return INS_OK;
}

ins_status ins_composite(ins_err *e, MPI_Comm comm, ins_image *img) {
  int rank, size;
  INS_MPI(e, ins_comm_rank_size(comm, &rank, &size), "MPI_Comm_rank/size");
  if (size == 1) return INS_OK;
  int64_t n = (int64_t)img->w * img->h;
  /* scratch for the received halves, kept in the image between frames */
  int ok = 1;
  if (n > img->xcap) {
    ins_free(img->xrgba);
    ins_free(img->xdepth);
    img->xrgba = ins_malloc((size_t)n * 4);
    img->xdepth = ins_malloc((size_t)n * sizeof(float));
    img->xcap = img->xrgba && img->xdepth ? n : 0;
    ok = img->xcap > 0;
  }
  /* one collective: every rank must agree on the size (or the exchanges would
   * mismatch) and have its scratch */
  int v[5] = {img->w, img->h, -img->w, -img->h, ok}, m[5];
  INS_MPI(e, ins_mpi_allreduce(v, m, 5, MPI_INT, MPI_MIN, comm), "size check");
  INS_CHECK(e, m[0] == -m[2] && m[1] == -m[3], INS_ERR_INTERNAL,
            "compositing: ranks disagree on the image size (%dx%d .. %dx%d)", m[0], m[1], -m[2],
            -m[3]);
  int all_ok = m[4];
  uint8_t *sc = img->xrgba;
  float *sz = img->xdepth;
  ins_status st = INS_OK;
  if (!ok) st = INS_ERR(e, INS_ERR_NOMEM, "compositing: out of memory for %lld pixels", (long long)n);
  else if (!all_ok) st = INS_ERR(e, INS_ERR_REMOTE, "compositing: another rank ran out of memory");
  else st = composite(e, comm, img, sc, sz, rank, size);
  return st;
}
