// The CLI's PNG tone map (polylight_core::tonemap, used by polylight_io's PNG
// writer), ported exactly: y = 2^exposure · x, clamp to [0, 1] (NaN → 0),
// sRGB OETF (IEC 61966-2-1). The fragment shader applies TONEMAP_GLSL to the
// interpolated linear vertex radiance, as `polylight render` interpolates
// linear radiance and then tone-maps.
//
// This is the page's only sRGB implementation: the colour pickers convert
// with linearToSrgb / srgbToLinear below (not THREE.Color, whose colour
// management would convert a second time).

/** Linear values at or below this use the linear segment of the sRGB OETF. */
export const SRGB_LINEAR_THRESHOLD = 0.0031308;

/**
 * The sRGB OETF: a linear value in [0, 1] to a display value in [0, 1].
 * @param {number} y linear
 * @returns {number} display value
 */
export function linearToSrgb(y) {
  return y <= SRGB_LINEAR_THRESHOLD ? 12.92 * y : 1.055 * Math.pow(y, 1 / 2.4) - 0.055;
}

/**
 * A linear value to a display value in [0, 1] (steps 1–3 of the CLI's tone map).
 * @param {number} x linear radiance
 * @param {number} [exposure] stops
 * @returns {number} display value
 */
export function toneMap(x, exposure = 0) {
  let y = x * Math.pow(2, exposure);
  if (Number.isNaN(y)) y = 0;
  return linearToSrgb(Math.min(Math.max(y, 0), 1));
}

/**
 * The sRGB EOTF (display value → linear), for colour pickers.
 * @param {number} v display value in [0, 1]
 * @returns {number} linear
 */
export function srgbToLinear(v) {
  return v <= 12.92 * SRGB_LINEAR_THRESHOLD ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4);
}

/**
 * A colour picker's `#rrggbb` to linear RGB in [0, 1].
 * @param {string} hex
 * @returns {number[]} linear RGB
 */
export function hexToLinear(hex) {
  const m = /^#?([0-9a-f]{6})$/i.exec(hex.trim());
  if (!m) return [1, 1, 1];
  const v = parseInt(m[1], 16);
  return [(v >> 16) & 255, (v >> 8) & 255, v & 255].map((b) => srgbToLinear(b / 255));
}

/**
 * Linear RGB in [0, 1] (clamped) to a colour picker's `#rrggbb`.
 * @param {number[]} rgb linear
 * @returns {string} `#rrggbb`
 */
export function linearToHex(rgb) {
  const byte = (y) => Math.round(255 * linearToSrgb(Math.min(Math.max(y, 0), 1)));
  return '#' + rgb.map((y) => byte(y).toString(16).padStart(2, '0')).join('');
}

/** GLSL of the same tone map: `polylightToneMap(x)` with a `uniform float exposure`. */
export const TONEMAP_GLSL = /* glsl */ `
uniform float exposure;
vec3 polylightToneMap(vec3 x) {
  vec3 y = clamp(x * exp2(exposure), 0.0, 1.0);
  vec3 lo = 12.92 * y;
  vec3 hi = 1.055 * pow(y, vec3(1.0 / 2.4)) - 0.055;
  return mix(hi, lo, vec3(lessThanEqual(y, vec3(${SRGB_LINEAR_THRESHOLD}))));
}
`;
