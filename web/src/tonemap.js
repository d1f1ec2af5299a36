// The CLI's PNG tone map (polylight_core::tonemap, used by polylight_io's PNG
// writer), ported exactly: y = 2^exposure · x, clamp to [0, 1] (NaN → 0),
// sRGB OETF (IEC 61966-2-1). The fragment shader applies TONEMAP_GLSL to the
// interpolated linear vertex radiance, as `polylight render` interpolates
// linear radiance and then tone-maps.

/** Linear values at or below this use the linear segment of the sRGB OETF. */
export const SRGB_LINEAR_THRESHOLD = 0.0031308;

/** A linear value to a display value in [0, 1] (steps 1–3 of the CLI's tone map). */
export function toneMap(x, exposure = 0) {
  let y = x * Math.pow(2, exposure);
  if (Number.isNaN(y)) y = 0;
  y = Math.min(Math.max(y, 0), 1);
  return y <= SRGB_LINEAR_THRESHOLD ? 12.92 * y : 1.055 * Math.pow(y, 1 / 2.4) - 0.055;
}

/** The sRGB EOTF (display value → linear), for colour pickers. */
export function srgbToLinear(v) {
  return v <= 12.92 * SRGB_LINEAR_THRESHOLD ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4);
}

export const TONEMAP_GLSL = /* glsl */ `
uniform float exposure;
vec3 polylightToneMap(vec3 x) {
  vec3 y = clamp(x * exp2(exposure), 0.0, 1.0);
  vec3 lo = 12.92 * y;
  vec3 hi = 1.055 * pow(y, vec3(1.0 / 2.4)) - 0.055;
  return mix(hi, lo, vec3(lessThanEqual(y, vec3(${SRGB_LINEAR_THRESHOLD}))));
}
`;
