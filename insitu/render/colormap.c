/* Colour mapping of a scalar (the paper's Eq. 16) and the named colour maps.
 * The maps are piecewise linear through published control colours: viridis
 * and plasma (matplotlib's perceptual maps, sampled at equal steps), Moreland's
 * cool-warm diverging map, and a diverging map that marks the zero crossing
 * with a dark band (for stream function and vorticity pictures, where the sign
 * change is the feature). */
#include "render.h"
#include <math.h>

const char *const ins_cmap_names[] = {"viridis", "plasma",  "cool_warm", "zero_emphasis",
                                      "rainbow", "grayscale", NULL};

typedef struct stop {
  float r, g, b;
} stop;

static const stop viridis[] = {{68, 1, 84},    {72, 40, 120},  {62, 74, 137},
                               {49, 104, 142}, {38, 130, 142}, {31, 158, 137},
                               {53, 183, 121}, {109, 205, 89}, {253, 231, 37}};
static const stop plasma[] = {{13, 8, 135},  {70, 3, 159},   {114, 1, 168},  {156, 23, 158},
                              {189, 55, 134}, {216, 87, 107}, {237, 121, 83}, {251, 159, 58},
                              {253, 202, 38}, {240, 249, 33}};
static const stop cool_warm[] = {{59, 76, 192},   {98, 130, 234}, {141, 176, 254},
                                 {184, 208, 249}, {221, 221, 221}, {245, 196, 173},
                                 {244, 154, 123}, {222, 96, 77},   {180, 4, 38}};
static const stop rainbow[] = {{0, 0, 255}, {0, 255, 255}, {0, 255, 0}, {255, 255, 0},
                               {255, 0, 0}};
static const stop gray[] = {{0, 0, 0}, {255, 255, 255}};
/* zero emphasis: negative half dark blue -> light blue, positive half light
 * orange -> dark red; each half is evaluated on its own side of zero. */
static const stop zneg[] = {{8, 29, 88}, {34, 94, 168}, {65, 182, 196}, {199, 233, 180}};
static const stop zpos[] = {{254, 227, 145}, {254, 153, 41}, {217, 72, 1}, {127, 39, 4}};
#define ZERO_BAND 0.012 /* half width of the dark band, in phi */

static void ramp(const stop *s, int n, double t, float rgb[3]) {
  if (!(t > 0)) t = 0;
  if (t > 1) t = 1;
  double x = t * (n - 1);
  int i = (int)x;
  if (i >= n - 1) i = n - 2;
  double f = x - i;
  rgb[0] = (float)((s[i].r + f * (s[i + 1].r - s[i].r)) / 255.0);
  rgb[1] = (float)((s[i].g + f * (s[i + 1].g - s[i].g)) / 255.0);
  rgb[2] = (float)((s[i].b + f * (s[i + 1].b - s[i].b)) / 255.0);
}

#define N_OF(a) ((int)(sizeof(a) / sizeof((a)[0])))

double ins_cmap_phi(double theta, double lo, double hi) {
  if (!(hi > lo)) return 0.5;
  double phi = (theta - lo) / (hi - lo);
  if (phi < 0) phi = 0;
  if (phi > 1) phi = 1;
  return phi;
}

void ins_cmap_eval(int cmap, double phi, double zero_phi, float rgb[3]) {
  switch (cmap) {
  case INS_CMAP_PLASMA: ramp(plasma, N_OF(plasma), phi, rgb); return;
  case INS_CMAP_COOL_WARM: ramp(cool_warm, N_OF(cool_warm), phi, rgb); return;
  case INS_CMAP_RAINBOW: ramp(rainbow, N_OF(rainbow), phi, rgb); return;
  case INS_CMAP_GRAY: ramp(gray, N_OF(gray), phi, rgb); return;
  case INS_CMAP_ZERO_EMPHASIS:
    if (fabs(phi - zero_phi) <= ZERO_BAND) {
      rgb[0] = rgb[1] = rgb[2] = 0.05f;
    } else if (phi < zero_phi) {
      ramp(zneg, N_OF(zneg), zero_phi > 0 ? phi / zero_phi : 1.0, rgb);
    } else {
      ramp(zpos, N_OF(zpos), zero_phi < 1 ? (phi - zero_phi) / (1 - zero_phi) : 0.0, rgb);
    }
    return;
  default: ramp(viridis, N_OF(viridis), phi, rgb); return;
  }
}

void ins_ctable_eval(const ins_ctable *t, double phi, float rgb[3]) {
  if (!(phi > 0)) phi = 0;
  if (phi > 1) phi = 1;
  double x = t->x[0] + phi * (t->x[t->n - 1] - t->x[0]);
  int i = 0;
  while (i + 2 < t->n && t->x[i + 1] <= x) i++;
  double w = t->x[i + 1] - t->x[i], f = w > 0 ? (x - t->x[i]) / w : 0;
  if (f < 0) f = 0;
  if (f > 1) f = 1;
  for (int c = 0; c < 3; c++)
    rgb[c] = (float)(t->rgb[i][c] + f * (t->rgb[i + 1][c] - t->rgb[i][c]));
}

static uint8_t to8(float v) {
  if (!(v > 0)) return 0;
  if (v >= 1) return 255;
  return (uint8_t)lrintf(v * 255.0f);
}

void ins_colorby_map(const ins_colorby *cb, double theta, uint8_t rgba[4]) {
  float rgb[3];
  if (!isfinite(theta)) { /* NaN, and +-Inf, which no range can hold */
    memcpy(rgb, cb->nan_rgb, sizeof rgb);
  } else if (cb->has_cutoff && theta < cb->cutoff) {
    memcpy(rgb, cb->neutral, sizeof rgb);
  } else {
    double zp = ins_cmap_phi(0.0, cb->lo, cb->hi);
    if (!(cb->hi > cb->lo)) zp = 0.5;
    if (cb->table)
      ins_ctable_eval(cb->table, ins_cmap_phi(theta, cb->lo, cb->hi), rgb);
    else
      ins_cmap_eval(cb->cmap, ins_cmap_phi(theta, cb->lo, cb->hi), zp, rgb);
  }
  rgba[0] = to8(rgb[0]);
  rgba[1] = to8(rgb[1]);
  rgba[2] = to8(rgb[2]);
  rgba[3] = 255;
}
