/*
 * kernels/periodogram.c -- the dominant frequency of a time history: the peak
 * of its Lomb-Scargle periodogram (Lomb 1976, Scargle 1982), which handles
 * uneven sampling without resampling: mean and linear trend removed, a grid
 * of 5 frequencies per 1/T from 1/T up to the Nyquist frequency of the median
 * step, then the peak refined by golden-section search.  And the temporal
 * aliasing check of Eq. 17.
 */
#include "alloc.h"
#include "periodogram.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>

/* ---------------------------------------------------------------- kernel */

typedef struct ls_data {
  const double *t, *y;
  int64_t n;
} ls_data;

/* Lomb-Scargle power at angular frequency w (direct evaluation). */
static double ls_power(const ls_data *d, double w) {
  double s2 = 0, c2 = 0;
  for (int64_t j = 0; j < d->n; j++) {
    s2 += sin(2 * w * d->t[j]);
    c2 += cos(2 * w * d->t[j]);
  }
  double tau = atan2(s2, c2) / (2 * w);
  double yc = 0, ys = 0, cc = 0, ss = 0;
  for (int64_t j = 0; j < d->n; j++) {
    double a = w * (d->t[j] - tau), c = cos(a), s = sin(a);
    yc += d->y[j] * c;
    ys += d->y[j] * s;
    cc += c * c;
    ss += s * s;
  }
  return 0.5 * ((cc > 0 ? yc * yc / cc : 0) + (ss > 0 ? ys * ys / ss : 0));
}

static int cmp_dbl(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

/* Dominant frequency (cycles per time unit) of samples y at times t (strictly
 * increasing).  Returns INS_ERR_STATE when there are too few samples or the
 * signal is constant.  *power (may be NULL) receives the normalised peak
 * power (fraction of the variance). */
ins_status ins_probe_frequency(ins_err *e, const double *t, const double *y, int64_t n,
                               double *freq, double *power) {
  INS_CHECK(e, n >= 8, INS_ERR_STATE, "only %lld samples; a frequency needs at least 8",
            (long long)n);
  double T = t[n - 1] - t[0];
  INS_CHECK(e, T > 0, INS_ERR_STATE, "the samples span no time");
  double *w = ins_malloc((size_t)(4 * n) * sizeof *w);
  INS_CHECK(e, w, INS_ERR_NOMEM, "out of memory for the periodogram");
  double *tt = w, *yy = w + n, *c = w + 2 * n, *s = w + 3 * n;
  /* Centre the times; remove mean and linear trend. */
  double tm = 0, ym = 0;
  for (int64_t j = 0; j < n; j++) {
    tm += t[j];
    ym += y[j];
  }
  tm /= n;
  ym /= n;
  double stt = 0, sty = 0;
  for (int64_t j = 0; j < n; j++) {
    tt[j] = t[j] - tm;
    stt += tt[j] * tt[j];
    sty += tt[j] * (y[j] - ym);
  }
  double slope = stt > 0 ? sty / stt : 0, var = 0, raw = 0;
  for (int64_t j = 0; j < n; j++) {
    yy[j] = y[j] - ym - slope * tt[j];
    var += yy[j] * yy[j];
    raw += (y[j] - ym) * (y[j] - ym) + ym * ym;
  }
  /* Constant or a pure trend (to rounding): nothing oscillates. */
  if (!(var > 1e-24 * raw) || !isfinite(var)) {
    ins_free(w);
    return INS_ERR(e, INS_ERR_STATE, "the signal is constant (or not finite)");
  }
  /* Median step -> Nyquist frequency. */
  for (int64_t j = 0; j + 1 < n; j++) c[j] = t[j + 1] - t[j];
  qsort(c, (size_t)(n - 1), sizeof *c, cmp_dbl);
  double dtm = c[(n - 1) / 2];
  double fnyq = 0.5 / dtm, df = 1.0 / (5.0 * T);
  int64_t nf = (int64_t)floor((fnyq - 1.0 / T) / df) + 1;
  if (nf < 1) nf = 1;
  if (nf > 200000) {
    nf = 200000;
    df = (fnyq - 1.0 / T) / (nf - 1);
  }
  /* Coarse scan: cos/sin of w t_j advanced by rotation (one complex product
   * per sample and frequency), with the tau-shift done algebraically. */
  const double w0 = 2 * M_PI / T, dw = 2 * M_PI * df;
  double *cr = c, *sr = s; /* reuse: c, s hold cos/sin(w t_j) */
  double *rot = ins_malloc((size_t)(2 * n) * sizeof *rot);
  if (!rot) {
    ins_free(w);
    return INS_ERR(e, INS_ERR_NOMEM, "out of memory for the periodogram");
  }
  for (int64_t j = 0; j < n; j++) {
    cr[j] = cos(w0 * tt[j]);
    sr[j] = sin(w0 * tt[j]);
    rot[2 * j] = cos(dw * tt[j]);
    rot[2 * j + 1] = sin(dw * tt[j]);
  }
  double best = -1, bw = w0;
  for (int64_t k = 0; k < nf; k++) {
    double om = w0 + k * dw;
    double yc = 0, ys = 0, cc = 0, cs = 0;
    for (int64_t j = 0; j < n; j++) {
      yc += yy[j] * cr[j];
      ys += yy[j] * sr[j];
      cc += cr[j] * cr[j];
      cs += cr[j] * sr[j];
    }
    double ss = n - cc;
    /* tan(2 w tau) = 2 cs / (cc - ss); rotate the sums by w tau. */
    double a = 0.5 * atan2(2 * cs, cc - ss), ca = cos(a), sa = sin(a);
    double YC = yc * ca + ys * sa, YS = ys * ca - yc * sa;
    double CC = cc * ca * ca + 2 * cs * ca * sa + ss * sa * sa;
    double SS = n - CC;
    double p = 0.5 * ((CC > 1e-12 ? YC * YC / CC : 0) + (SS > 1e-12 ? YS * YS / SS : 0));
    if (p > best) {
      best = p;
      bw = om;
    }
    for (int64_t j = 0; j < n; j++) {
      double c1 = cr[j] * rot[2 * j] - sr[j] * rot[2 * j + 1];
      double s1 = sr[j] * rot[2 * j] + cr[j] * rot[2 * j + 1];
      cr[j] = c1;
      sr[j] = s1;
    }
  }
  ins_free(rot);
  /* Refine: golden-section search for the maximum within one grid step. */
  ls_data d = {tt, yy, n};
  double lo = fmax(bw - dw, 0.5 * w0), hi = bw + dw;
  const double g = 0.5 * (sqrt(5.0) - 1);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
  double p1 = ls_power(&d, x1), p2 = ls_power(&d, x2);
  for (int it = 0; it < 60 && hi - lo > 1e-12 * bw; it++) {
    if (p1 < p2) {
      lo = x1;
      x1 = x2;
      p1 = p2;
      x2 = lo + g * (hi - lo);
      p2 = ls_power(&d, x2);
    } else {
      hi = x2;
      x2 = x1;
      p2 = p1;
      x1 = hi - g * (hi - lo);
      p1 = ls_power(&d, x1);
    }
  }
  double wb = 0.5 * (lo + hi), pb = ls_power(&d, wb);
  if (pb < best) {
    wb = bw;
    pb = best;
  }
  *freq = wb / (2 * M_PI);
  if (power) *power = 2.0 * pb / var;
  ins_free(w);
  return INS_OK;
}


/* Temporal aliasing (Eq. 17): samples per period of frequency f at key
 * frames every dt_key, and the cadence that gives min_samples. */
bool ins_alias_check(double f, double dt_key, double min_samples, double *samples,
                     double *dt_needed) {
  *samples = f > 0 && dt_key > 0 ? 1.0 / (f * dt_key) : INFINITY;
  *dt_needed = f > 0 && min_samples > 0 ? 1.0 / (f * min_samples) : INFINITY;
  return *samples < min_samples;
}
