// The library's colour maps (insitu/colormap.c), the same control colours and the same
// piecewise-linear evaluation, so the page colours a field as the library's frames do.
const viridis = [[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142],
  [31, 158, 137], [53, 183, 121], [109, 205, 89], [253, 231, 37]];
const plasma = [[13, 8, 135], [70, 3, 159], [114, 1, 168], [156, 23, 158], [189, 55, 134],
  [216, 87, 107], [237, 121, 83], [251, 159, 58], [253, 202, 38], [240, 249, 33]];
const coolWarm = [[59, 76, 192], [98, 130, 234], [141, 176, 254], [184, 208, 249],
  [221, 221, 221], [245, 196, 173], [244, 154, 123], [222, 96, 77], [180, 4, 38]];
const rainbow = [[0, 0, 255], [0, 255, 255], [0, 255, 0], [255, 255, 0], [255, 0, 0]];
const gray = [[0, 0, 0], [255, 255, 255]];
const zneg = [[8, 29, 88], [34, 94, 168], [65, 182, 196], [199, 233, 180]];
const zpos = [[254, 227, 145], [254, 153, 41], [217, 72, 1], [127, 39, 4]];
const ZERO_BAND = 0.012;

export const colormapNames = ['viridis', 'plasma', 'cool_warm', 'zero_emphasis', 'rainbow',
  'grayscale'];
// Default colours of the library's frames: neutral (below the cutoff) and NaN.
export const NEUTRAL = [0.72, 0.72, 0.72];
export const NAN_COLOR = [1, 0, 1];
// Material colours of the library's scenes (insitu/scene.c), by material number mod 8.
export const PALETTE = [[0.80, 0.80, 0.82], [0.85, 0.45, 0.25], [0.30, 0.55, 0.85],
  [0.45, 0.75, 0.40], [0.90, 0.75, 0.30], [0.65, 0.45, 0.80], [0.40, 0.80, 0.80],
  [0.85, 0.40, 0.55]];
export function materialColor(id) { return PALETTE[((id % 8) + 8) % 8]; }

function ramp(s, t, out) {
  if (!(t > 0)) t = 0;
  if (t > 1) t = 1;
  const x = t * (s.length - 1);
  let i = Math.floor(x);
  if (i >= s.length - 1) i = s.length - 2;
  const f = x - i;
  out[0] = (s[i][0] + f * (s[i + 1][0] - s[i][0])) / 255;
  out[1] = (s[i][1] + f * (s[i + 1][1] - s[i][1])) / 255;
  out[2] = (s[i][2] + f * (s[i + 1][2] - s[i][2])) / 255;
}

export function phiOf(theta, lo, hi) {
  if (!(hi > lo)) return 0.5;
  let phi = (theta - lo) / (hi - lo);
  if (phi < 0) phi = 0;
  if (phi > 1) phi = 1;
  return phi;
}

// Colour of phi in [0,1]; zeroPhi: where theta = 0 falls (zero_emphasis).
export function evalMap(name, phi, zeroPhi, out) {
  switch (name) {
    case 'plasma': ramp(plasma, phi, out); return out;
    case 'cool_warm': ramp(coolWarm, phi, out); return out;
    case 'rainbow': ramp(rainbow, phi, out); return out;
    case 'grayscale': ramp(gray, phi, out); return out;
    case 'zero_emphasis':
      if (Math.abs(phi - zeroPhi) <= ZERO_BAND) { out[0] = out[1] = out[2] = 0.05; }
      else if (phi < zeroPhi) ramp(zneg, zeroPhi > 0 ? phi / zeroPhi : 1.0, out);
      else ramp(zpos, zeroPhi < 1 ? (phi - zeroPhi) / (1 - zeroPhi) : 0.0, out);
      return out;
    default: ramp(viridis, phi, out); return out;
  }
}

// An n-entry lookup table (RGB bytes) over [lo, hi] for a map, as ins_colorby_map does it
// (cutoff and NaN are handled by the caller).
export function makeLut(name, lo, hi, n = 1024) {
  const lut = new Uint8Array(n * 3);
  let zp = phiOf(0.0, lo, hi);
  if (!(hi > lo)) zp = 0.5;
  const c = [0, 0, 0];
  for (let i = 0; i < n; i++) {
    evalMap(name, i / (n - 1), zp, c);
    for (let k = 0; k < 3; k++) lut[3 * i + k] = Math.max(0, Math.min(255, Math.round(c[k] * 255)));
  }
  return lut;
}
