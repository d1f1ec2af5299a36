// The off-screen light marker: when the selected light's centre projects
// outside the canvas (or lies behind the camera), a small arrow at the
// canvas edge points towards it, titled "light off-screen: Shift-drag to
// move it" (docs/viewer.md § The page). Hidden while the centre is on screen.

/** CSS pixels between the canvas edge and the marker's centre (half the arrow plus a gap). */
export const MARKER_MARGIN_PX = 14;

/** The marker's tooltip. */
export const OFFSCREEN_TITLE = 'light off-screen: Shift-drag to move it';

/**
 * Where the marker goes for a point, or null when the point is on screen.
 * The on-screen direction towards a camera-space point (x right, y up, the
 * camera looking down −z) is (x, −y) in canvas pixels (y down) whether the
 * point is in front of the camera or behind it (for a point in front it is
 * the direction from the canvas centre to its projection).
 * @param {{x: number, y: number, z: number}} p the point in camera space
 * @param {{x: number, y: number}} px its projection in canvas pixels (used only when in front)
 * @param {number} w canvas width (CSS pixels)
 * @param {number} h canvas height
 * @param {number} [margin] {@link MARKER_MARGIN_PX}
 * @returns {{x: number, y: number, angle: number}|null} the marker's centre in canvas
 *   pixels on the rectangle inset by `margin`, and the arrow's direction (radians, 0 = right, clockwise)
 */
export function edgeMarker(p, px, w, h, margin = MARKER_MARGIN_PX) {
  const inFront = p.z < 0;
  if (inFront && px.x >= 0 && px.x <= w && px.y >= 0 && px.y <= h) return null;
  let [dx, dy] = [p.x, -p.y];
  if (dx === 0 && dy === 0) dy = 1; // straight behind the camera: any edge will do
  const [hx, hy] = [Math.max(w / 2 - margin, 0), Math.max(h / 2 - margin, 0)];
  const s = Math.min(dx !== 0 ? hx / Math.abs(dx) : Infinity, dy !== 0 ? hy / Math.abs(dy) : Infinity);
  return { x: w / 2 + s * dx, y: h / 2 + s * dy, angle: Math.atan2(dy, dx) };
}

/** The marker element (`#light-offscreen`) over the view's canvas. */
export class OffscreenMarker {
  /**
   * @param {HTMLElement} el the marker (absolutely positioned; its arrow points right before rotation)
   * @param {import('./scene.js').View} view
   */
  constructor(el, view) {
    this.el = el;
    this.view = view;
    el.title = OFFSCREEN_TITLE;
    /** The last placement (canvas pixels, see {@link edgeMarker}): null while the light is on screen. */
    this.placed = null;
  }

  /** Shows the marker at the canvas edge towards the selected light's centre, or hides it. */
  update() {
    const { view } = this;
    if (!view.lights.length) {
      this.place(null);
      return;
    }
    const centre = view.selectedLight().root.position;
    const camera = view.camera;
    camera.updateMatrixWorld();
    const p = centre.clone().applyMatrix4(camera.matrixWorldInverse);
    const ndc = centre.clone().project(camera);
    const [w, h] = [view.canvas.clientWidth, view.canvas.clientHeight];
    const px = { x: ((ndc.x + 1) / 2) * w, y: ((1 - ndc.y) / 2) * h };
    this.place(edgeMarker(p, px, w, h));
  }

  /**
   * Moves the element to a placement in canvas pixels, or hides it. The
   * element and the canvas share their containing block (both absolutely
   * positioned in the body), so the canvas's offset places it whether or not
   * the document is scrolled.
   * @param {{x: number, y: number, angle: number}|null} m
   */
  place(m) {
    this.placed = m;
    this.el.hidden = m === null;
    if (!m) return;
    this.el.style.left = `${this.view.canvas.offsetLeft + m.x}px`;
    this.el.style.top = `${this.view.canvas.offsetTop + m.y}px`;
    this.el.style.transform = `translate(-50%, -50%) rotate(${m.angle}rad)`;
  }
}
