/* Time-history plots (the paper's Fig. 9d): lines over a shared x axis with
 * round ticks, text through the font of text.c (FreeType when available),
 * anti-aliased lines (Wu's algorithm: each pixel of a line gets the coverage of
 * the ideal line).  A kernel: no MPI, rank 0 calls it. */
#include "alloc.h"
#include "render.h"
#include <math.h>

static const uint8_t PALETTE[][3] = {{31, 119, 180}, {214, 39, 40},  {44, 160, 44},
                                     {255, 127, 14}, {148, 103, 189}, {140, 86, 75}};

static void blend(ins_image *img, int x, int y, const uint8_t c[3], double a) {
  if (x < 0 || y < 0 || x >= img->w || y >= img->h || !(a > 0)) return;
  if (a > 1) a = 1;
  uint8_t *p = img->rgba + 4 * ((int64_t)y * img->w + x);
  for (int k = 0; k < 3; k++) p[k] = (uint8_t)lround(p[k] + (c[k] - p[k]) * a);
  p[3] = 255;
}

static double fpart(double v) { return v - floor(v); }

/* Wu's line, drawn twice half a pixel apart for a line about 1.5 px wide. */
static void wu_line(ins_image *img, double x0, double y0, double x1, double y1,
                    const uint8_t c[3]) {
  bool steep = fabs(y1 - y0) > fabs(x1 - x0);
  if (steep) {
    double t = x0; x0 = y0; y0 = t;
    t = x1; x1 = y1; y1 = t;
  }
  if (x0 > x1) {
    double t = x0; x0 = x1; x1 = t;
    t = y0; y0 = y1; y1 = t;
  }
  double dx = x1 - x0, dy = y1 - y0;
  double g = dx == 0 ? 1 : dy / dx;
  int xa = (int)lround(x0), xb = (int)lround(x1);
  for (int x = xa; x <= xb; x++) {
    double y = y0 + g * (x - x0);
    for (int w = 0; w < 2; w++) {
      double off = w * 0.6;
      int yy = (int)floor(y + off);
      double ff = fpart(y + off);
      if (steep) {
        blend(img, yy, x, c, 1 - ff);
        blend(img, yy + 1, x, c, ff);
      } else {
        blend(img, x, yy, c, 1 - ff);
        blend(img, x, yy + 1, c, ff);
      }
    }
  }
}

static void rect(ins_image *img, int x0, int y0, int x1, int y1, const uint8_t c[3]) {
  for (int y = y0; y <= y1; y++)
    for (int x = x0; x <= x1; x++) blend(img, x, y, c, 1.0);
}

/* Round tick step: 1, 2 or 5 times a power of ten, about n ticks over span. */
static double tick_step(double span, int n) {
  if (!(span > 0)) return 1;
  double raw = span / n, p = pow(10, floor(log10(raw))), m = raw / p;
  return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
}

static void range(const ins_plot_series *s, int ns, bool use_y, double *lo, double *hi) {
  *lo = INFINITY;
  *hi = -INFINITY;
  for (int i = 0; i < ns; i++)
    for (int64_t k = 0; k < s[i].n; k++) {
      double v = use_y ? s[i].y[k] : s[i].x[k];
      if (!isfinite(v)) continue;
      if (v < *lo) *lo = v;
      if (v > *hi) *hi = v;
    }
  if (!(*lo <= *hi)) *lo = 0, *hi = 1;
  if (*hi - *lo <= 1e-300 * fmax(1.0, fabs(*hi))) {
    double d = *lo == 0 ? 1 : fabs(*lo) * 0.1;
    *lo -= d;
    *hi += d;
  }
}

ins_status ins_plot_draw(ins_err *e, ins_font *font, ins_image *img, const char *title,
                         const char *xlabel, const ins_plot_series *s, int ns) {
  const float white[4] = {1, 1, 1, 1};
  ins_image_clear(img, white);
  const uint8_t black[3] = {0, 0, 0}, grid[3] = {225, 225, 225}, dark[3] = {60, 60, 60};
  int lh = ins_font_line_height(font), asc = ins_font_ascent(font);
  double xlo, xhi, ylo, yhi;
  range(s, ns, false, &xlo, &xhi);
  range(s, ns, true, &ylo, &yhi);
  double ys = tick_step(yhi - ylo, 5), xs = tick_step(xhi - xlo, 6);
  ylo = floor(ylo / ys) * ys;
  yhi = ceil(yhi / ys) * ys;
  /* the widest y label sets the left margin */
  char buf[64];
  int lw = 0;
  for (double v = ylo; v <= yhi + ys * 0.5; v += ys) {
    snprintf(buf, sizeof buf, "%.4g", fabs(v) < ys * 1e-6 ? 0.0 : v);
    int w = ins_text_width(font, buf);
    if (w > lw) lw = w;
  }
  int L = lw + 14, R = img->w - 16, T = lh + 12, B = img->h - 2 * lh - 10;
  if (R - L < 20 || B - T < 20)
    return INS_ERR(e, INS_ERR_ARG, "plot: image %dx%d too small for its labels", img->w, img->h);
  double sx = (R - L) / (xhi - xlo), sy = (B - T) / (yhi - ylo);
  /* grid and tick labels */
  for (double v = ylo; v <= yhi + ys * 0.5; v += ys) {
    int y = (int)lround(B - (v - ylo) * sy);
    rect(img, L, y, R, y, grid);
    snprintf(buf, sizeof buf, "%.4g", fabs(v) < ys * 1e-6 ? 0.0 : v);
    INS_TRY(ins_text_draw(e, font, img, L - 6 - ins_text_width(font, buf), y + asc / 2, buf,
                          dark));
  }
  for (double v = ceil(xlo / xs) * xs; v <= xhi + xs * 1e-9; v += xs) {
    int x = (int)lround(L + (v - xlo) * sx);
    rect(img, x, T, x, B, grid);
    snprintf(buf, sizeof buf, "%.4g", fabs(v) < xs * 1e-6 ? 0.0 : v);
    INS_TRY(ins_text_draw(e, font, img, x - ins_text_width(font, buf) / 2, B + 4 + asc, buf,
                          dark));
  }
  rect(img, L, T, R, T, black);
  rect(img, L, B, R, B, black);
  rect(img, L, T, L, B, black);
  rect(img, R, T, R, B, black);
  if (xlabel)
    INS_TRY(ins_text_draw(e, font, img, (L + R - ins_text_width(font, xlabel)) / 2,
                          B + 6 + asc + lh, xlabel, dark));
  if (title) INS_TRY(ins_text_draw(e, font, img, L, 6 + asc, title, black));
  /* lines, then the legend in the upper right */
  for (int i = 0; i < ns; i++) {
    const uint8_t *c = PALETTE[i % 6];
    for (int64_t k = 1; k < s[i].n; k++) {
      double ya = s[i].y[k - 1], yb = s[i].y[k];
      if (!isfinite(ya) || !isfinite(yb) || !isfinite(s[i].x[k - 1]) || !isfinite(s[i].x[k]))
        continue;
      wu_line(img, L + (s[i].x[k - 1] - xlo) * sx, B - (ya - ylo) * sy,
              L + (s[i].x[k] - xlo) * sx, B - (yb - ylo) * sy, c);
    }
    if (s[i].n == 1 && isfinite(s[i].y[0]))
      rect(img, (int)(L + (s[i].x[0] - xlo) * sx) - 1, (int)(B - (s[i].y[0] - ylo) * sy) - 1,
           (int)(L + (s[i].x[0] - xlo) * sx) + 1, (int)(B - (s[i].y[0] - ylo) * sy) + 1, c);
    int w = ins_text_width(font, s[i].name);
    int y = T + 6 + (i + 1) * lh;
    rect(img, R - w - 34, y - asc / 2 - 1, R - w - 14, y - asc / 2 + 1, c);
    INS_TRY(ins_text_draw(e, font, img, R - w - 8, y, s[i].name, black));
  }
  return INS_OK;
}
