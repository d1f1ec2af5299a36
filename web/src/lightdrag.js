// Shift-drag on the canvas moves the selected light in its own plane (the
// plane through the light's centre with the light's normal), so a light
// outside the frame can be moved without orbiting away from the shot
// (docs/viewer.md § The page). The point of the plane under the cursor at
// pointerdown follows the mouse; where that plane is seen nearly edge-on (or
// the ray meets it behind the camera) the drag uses the camera-facing plane
// through the light's centre instead.

import * as THREE from 'three';

/** Smallest |cos| between the mouse ray and the light's normal for which a
 *  Shift-drag moves the light in the light's own plane. Below it the plane is
 *  seen nearly edge-on (under 3° from the ray) and a pixel of mouse motion
 *  would move the light without bound, so the drag uses the camera-facing
 *  plane through the light's centre. */
export const PARALLEL_DOT_MIN = 0.05;

/** Least depth (m) in front of the camera of the camera-facing drag plane when
 *  the light's centre is behind the camera (or level with it): the plane then
 *  lies at the centre's distance in front of the camera, not through the centre. */
export const BEHIND_MIN_DEPTH = 1e-3;

/**
 * The plane a Shift-drag moves the light in, chosen once at pointerdown: the
 * light's plane when the mouse ray meets it in front of the camera at
 * |cos| ≥ {@link PARALLEL_DOT_MIN}, else the camera-facing plane through the
 * light's centre (at the centre's distance in front of the camera when the
 * centre is behind it, so the drag still has a scale).
 * @param {THREE.Ray} ray mouse ray at pointerdown (unit direction)
 * @param {THREE.Vector3} centre the light's centre
 * @param {THREE.Vector3} normal the light's unit normal
 * @param {THREE.Vector3} eye camera position
 * @param {THREE.Vector3} forward unit viewing direction of the camera
 * @returns {{kind: 'light'|'camera', plane: THREE.Plane, start: THREE.Vector3}|null}
 *   the plane and the ray's point on it; null when the ray misses both (it cannot: the camera plane lies in front)
 */
export function dragPlane(ray, centre, normal, eye, forward) {
  const light = { kind: 'light', plane: new THREE.Plane().setFromNormalAndCoplanarPoint(normal, centre) };
  const start = planeHit(ray, light);
  if (start) return { ...light, start };
  const ahead = centre.clone().sub(eye).dot(forward); // the centre's depth in front of the camera
  const through = ahead > 0 ? centre : eye.clone().addScaledVector(forward, Math.max(-ahead, BEHIND_MIN_DEPTH));
  const cam = { kind: 'camera', plane: new THREE.Plane().setFromNormalAndCoplanarPoint(forward, through) };
  const hit = planeHit(ray, cam);
  return hit ? { ...cam, start: hit } : null;
}

/**
 * The mouse ray's point on a drag plane.
 * @param {THREE.Ray} ray unit direction
 * @param {{kind: 'light'|'camera', plane: THREE.Plane}} drag
 * @returns {THREE.Vector3|null} null when the ray meets the plane behind the
 *   camera or not at all, or meets the light's plane at |cos| < {@link PARALLEL_DOT_MIN}
 */
export function planeHit(ray, drag) {
  if (drag.kind === 'light' && Math.abs(ray.direction.dot(drag.plane.normal)) < PARALLEL_DOT_MIN) return null;
  return ray.intersectPlane(drag.plane, new THREE.Vector3());
}

/**
 * The light's new centre: its start centre moved by the hit's motion on the plane.
 * @param {THREE.Vector3} centre light centre at pointerdown
 * @param {THREE.Vector3} start the ray's point on the plane at pointerdown
 * @param {THREE.Vector3} hit the ray's point now
 * @returns {THREE.Vector3}
 */
export function movedCentre(centre, start, hit) {
  return centre.clone().add(hit.clone().sub(start));
}

/** Shift-drag of the selected light on the view's canvas. Listens in the
 *  capture phase, so a drag it takes never reaches OrbitControls (no orbit,
 *  no Shift-pan), the gizmo or the page's click-to-pick; a Shift-press on the
 *  gizmo's handles is left to the gizmo. Esc during the drag puts the light
 *  back where it was. */
export class LightDrag {
  /**
   * @param {import('./scene.js').View} view
   * @param {() => void} onMove called after every move of the light (and after an Esc), as the gizmo's `objectChange`
   */
  constructor(view, onMove) {
    this.view = view;
    this.onMove = onMove;
    /** The running drag: pointer, plane, start centre and start hit; null when none. */
    this.drag = null;
    const canvas = view.canvas;
    canvas.addEventListener('pointerdown', (e) => this.down(e), { capture: true });
    canvas.addEventListener('pointermove', (e) => this.move(e), { capture: true });
    canvas.addEventListener('pointerup', (e) => this.up(e), { capture: true });
    canvas.addEventListener('pointercancel', (e) => this.up(e), { capture: true });
    canvas.addEventListener('lostpointercapture', (e) => this.up(e));
    window.addEventListener('keydown', (e) => { if (e.key === 'Escape') this.cancel(); });
  }

  /** @returns {boolean} whether a Shift-drag is running */
  get active() {
    return this.drag !== null;
  }

  /**
   * The mouse ray through client pixel (x, y).
   * @param {number} x
   * @param {number} y
   * @returns {THREE.Ray}
   */
  ray(x, y) {
    const { raycaster, camera } = this.view;
    camera.updateMatrixWorld();
    raycaster.setFromCamera(this.view.ndc(x, y), camera);
    return raycaster.ray.clone();
  }

  /**
   * Whether client pixel (x, y) is on one of the gizmo's handles.
   * @param {number} x
   * @param {number} y
   * @returns {boolean}
   */
  onGizmo(x, y) {
    const gizmo = this.view.gizmo;
    gizmo.pointerHover(this.view.ndc(x, y));
    return gizmo.axis !== null;
  }

  /**
   * Starts a drag on a Shift + primary-button press off the gizmo's handles.
   * @param {PointerEvent} e
   */
  down(e) {
    const view = this.view;
    if (!e.shiftKey || e.button !== 0 || this.drag || !view.lights.length || view.gizmo.dragging) return;
    if (this.onGizmo(e.clientX, e.clientY)) return;
    const root = view.selectedLight().root;
    root.updateMatrixWorld(true);
    const centre = root.position.clone();
    const normal = new THREE.Vector3(0, 1, 0).applyQuaternion(root.quaternion).normalize();
    const forward = view.camera.getWorldDirection(new THREE.Vector3());
    const plane = dragPlane(this.ray(e.clientX, e.clientY), centre, normal, view.camera.position, forward);
    if (!plane) return;
    e.stopImmediatePropagation();
    e.preventDefault();
    view.canvas.setPointerCapture(e.pointerId);
    view.canvas.style.cursor = 'move';
    this.drag = { pointerId: e.pointerId, centre, cancelled: false, ...plane };
  }

  /**
   * Moves the light so that the plane's point under the cursor follows the mouse.
   * @param {PointerEvent} e
   */
  move(e) {
    const d = this.drag;
    if (!d || e.pointerId !== d.pointerId) return;
    e.stopImmediatePropagation();
    if (d.cancelled) return;
    const hit = planeHit(this.ray(e.clientX, e.clientY), d);
    if (!hit) return; // the ray left the plane (edge-on or behind): the light stays where the last move put it
    this.view.selectedLight().root.position.copy(movedCentre(d.centre, d.start, hit));
    this.view.draw();
    this.onMove();
  }

  /**
   * Ends the drag (the light stays where it is; after an Esc, where it was).
   * @param {PointerEvent} e pointerup, pointercancel or lostpointercapture
   */
  up(e) {
    const d = this.drag;
    if (!d || e.pointerId !== d.pointerId) return;
    e.stopImmediatePropagation();
    if (this.view.canvas.hasPointerCapture(d.pointerId)) this.view.canvas.releasePointerCapture(d.pointerId);
    this.view.canvas.style.cursor = '';
    this.drag = null;
  }

  /** Esc: puts the light back at its start centre and ignores the rest of the drag. */
  cancel() {
    const d = this.drag;
    if (!d || d.cancelled) return;
    d.cancelled = true;
    this.view.selectedLight().root.position.copy(d.centre);
    this.view.draw();
    this.onMove();
  }
}
