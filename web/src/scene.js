// The three.js side of the page: the shading mesh drawn with the server's
// per-vertex linear radiance (tone-mapped in the fragment shader exactly as
// the CLI's PNG writer, src/tonemap.js), the orbit camera, every light of the
// scene as an outlined polygon, and the gizmo (TransformControls) that moves
// the selected light.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { TransformControls } from 'three/addons/controls/TransformControls.js';
import { TONEMAP_GLSL } from './tonemap.js';

// ---- light polygons (pure) ----

/**
 * Orders a polygon of the light's local x–z plane so that it emits towards local +y.
 * @param {number[][]} points `[x, z]` pairs
 * @returns {number[][]} the points, reversed if needed
 */
export function orient(points) {
  let ny = 0; // y of the Newell normal of (x, 0, z) points
  for (let k = 0; k < points.length; k++) {
    const [x0, z0] = points[k];
    const [x1, z1] = points[(k + 1) % points.length];
    ny += z0 * x1 - x0 * z1;
  }
  return ny >= 0 ? points : points.slice().reverse();
}

/**
 * A regular polygon of `m` corners on a circle of radius `r` (local x–z plane).
 * @param {number} m corners
 * @param {number} r radius (m)
 * @returns {number[][]} `[x, z]` pairs, emitting towards +y
 */
export function regularPolygon(m, r) {
  return orient(Array.from({ length: m }, (_, k) => [r * Math.cos((2 * Math.PI * k) / m), r * Math.sin((2 * Math.PI * k) / m)]));
}

/**
 * Parses the custom polygon field: `x,z` pairs separated by spaces.
 * @param {string} text
 * @returns {number[][]} `[x, z]` pairs, emitting towards +y
 * @throws {Error} fewer than three pairs or a non-number
 */
export function parsePolygon(text) {
  const pts = text.trim().split(/\s+/).map((p) => p.split(',').map(Number));
  if (pts.length < 3 || pts.some((p) => p.length !== 2 || !p.every(Number.isFinite))) {
    throw new Error('custom polygon: give at least three `x,z` pairs separated by spaces');
  }
  return orient(pts);
}

/**
 * The local polygon of a shape choice of the panel.
 * @param {'scene'|'triangle'|'quad'|'hexagon'|'custom'} kind
 * @param {SceneLight} light whose scene shape and size to use
 * @param {string} [custom] the custom polygon's text
 * @returns {number[][]} `[x, z]` pairs
 * @throws {Error} a bad custom polygon
 */
export function shapePolygon(kind, light, custom = '') {
  const r = light.baseRadius;
  if (kind === 'scene') return light.sceneShape;
  if (kind === 'triangle') return regularPolygon(3, r);
  if (kind === 'quad') {
    const s = r / Math.SQRT2;
    return orient([[-s, -s], [s, -s], [s, s], [-s, s]]);
  }
  if (kind === 'hexagon') return regularPolygon(6, r);
  return parsePolygon(custom);
}

/**
 * The gizmo frame of a world polygon: centre, rotation whose +y is the
 * emitting normal (the polygon's winding), and the vertices in the local x–z plane.
 * @param {number[][]} vertices world polygon
 * @returns {{position: THREE.Vector3, quaternion: THREE.Quaternion, local: number[][]}}
 */
export function polygonFrame(vertices) {
  const v = vertices.map((p) => new THREE.Vector3(...p));
  const c = v.reduce((a, b) => a.clone().add(b), new THREE.Vector3()).divideScalar(v.length);
  const n = new THREE.Vector3();
  for (let k = 0; k < v.length; k++) n.add(v[k].clone().cross(v[(k + 1) % v.length]));
  n.normalize();
  const u = v[1].clone().sub(v[0]).normalize();
  const w = u.clone().cross(n); // x = u, y = n, z = u × n: right-handed
  const quaternion = new THREE.Quaternion().setFromRotationMatrix(new THREE.Matrix4().makeBasis(u, n, w));
  const local = v.map((p) => [p.clone().sub(c).dot(u), p.clone().sub(c).dot(w)]);
  return { position: c, quaternion, local };
}

// ---- one light ----

/** One polygon light of the page: its gizmo frame (`root`), local shape,
 *  radiance and flags, and the outline the view draws. */
export class SceneLight {
  /**
   * @param {{vertices: number[][], radiance: number[], two_sided: boolean}} desc a light of `hello.lights`
   * @param {number} index its place in the scene's lights
   */
  constructor(desc, index) {
    this.index = index;
    this.root = new THREE.Object3D();
    this.root.name = `light ${index + 1}`;
    this.fill = new THREE.Mesh(new THREE.BufferGeometry(), new THREE.MeshBasicMaterial({ side: THREE.DoubleSide, transparent: true, opacity: 0.6, depthWrite: false }));
    this.line = new THREE.LineLoop(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xffcc44 }));
    this.arrow = new THREE.ArrowHelper(new THREE.Vector3(0, 1, 0), new THREE.Vector3(), 0.2, 0xffcc44);
    this.root.add(this.fill, this.line, this.arrow);
    /** Shape choice of the panel and the custom polygon's text. */
    this.shapeKind = 'scene';
    this.custom = null;
    this.adopt(desc);
  }

  /**
   * Takes a world light (the server's description): frame, shape, radiance, flags.
   * @param {{vertices: number[][], radiance: number[], two_sided: boolean}} desc
   */
  adopt(desc) {
    const { position, quaternion, local } = polygonFrame(desc.vertices);
    this.root.position.copy(position);
    this.root.quaternion.copy(quaternion);
    this.root.scale.set(1, 1, 1);
    // The server's polygon, sent back as is while the light is where it was.
    this.source = { vertices: desc.vertices.map((p) => [...p]), position: position.clone(), quaternion: quaternion.clone() };
    this.sceneShape = local;
    this.baseRadius = Math.max(...local.map(([x, z]) => Math.hypot(x, z)));
    this.setShape(local);
    this.setRadiance(desc.radiance);
    this.twoSided = Boolean(desc.two_sided);
  }

  /**
   * Sets the polygon in the light's local x–z plane (emitting towards local +y).
   * @param {number[][]} points `[x, z]` pairs
   */
  setShape(points) {
    this.shape = points;
    const pos = points.flatMap(([x, z]) => [x, 0, z]);
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
    const idx = [];
    for (let k = 1; k + 1 < points.length; k++) idx.push(0, k, k + 1);
    g.setIndex(idx);
    this.fill.geometry.dispose();
    this.fill.geometry = g;
    this.line.geometry.dispose();
    this.line.geometry = new THREE.BufferGeometry().setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  }

  /**
   * Sets the linear RGB radiance (kept exactly as given: an unchanged light
   * is sent back as the server described it) and tints the outline with its colour.
   * @param {number[]} radiance linear RGB ≥ 0
   */
  setRadiance(radiance) {
    this.radiance = [...radiance];
    const m = Math.max(...radiance, 1e-12);
    this.fill.material.color.setRGB(...radiance.map((r) => r / m)); // linear working space
  }

  /**
   * Draws the light as selected (the gizmo's) or not.
   * @param {boolean} selected
   */
  setSelected(selected) {
    this.fill.material.opacity = selected ? 0.85 : 0.6;
    this.line.material.color.set(selected ? 0xffcc44 : 0x887744);
  }

  /** @returns {boolean} whether the light is as the server described it (frame and shape untouched) */
  unchanged() {
    const r = this.root;
    return this.shape === this.sceneShape && r.position.equals(this.source.position) && r.quaternion.equals(this.source.quaternion) && r.scale.equals(new THREE.Vector3(1, 1, 1));
  }

  /** @returns {number[][]} the world vertices (the polygon sent to the server): the
   *  server's own numbers while the light is {@link SceneLight#unchanged}, else its frame applied to its shape */
  worldVertices() {
    if (this.unchanged()) return this.source.vertices.map((p) => [...p]);
    this.root.updateMatrixWorld(true);
    return this.shape.map(([x, z]) => new THREE.Vector3(x, 0, z).applyMatrix4(this.root.matrixWorld).toArray());
  }
}

// ---- the view ----

function shadingMaterial(exposure) {
  return new THREE.ShaderMaterial({
    uniforms: { exposure },
    vertexShader: /* glsl */ `
      attribute vec3 radiance;
      varying vec3 vRadiance;
      void main() {
        vRadiance = radiance;  // linear, interpolated over the triangle
        gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
      }`,
    fragmentShader: /* glsl */ `
      ${TONEMAP_GLSL}
      varying vec3 vRadiance;
      void main() { gl_FragColor = vec4(polylightToneMap(vRadiance), 1.0); }`,
    side: THREE.DoubleSide,
  });
}

function meshGeometry(mesh, radiance) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(mesh.positions, 3));
  g.setAttribute('normal', new THREE.BufferAttribute(mesh.normals, 3));
  g.setAttribute('radiance', radiance);
  g.setAttribute('material', new THREE.BufferAttribute(mesh.materials, 1));
  g.setIndex(new THREE.BufferAttribute(mesh.indices, 1));
  return g;
}

/** The three.js scene, camera, controls and lights of the page. */
export class View {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{fixedSize?: number[]|null, antialias?: boolean}} [options] `fixedSize`: CSS pixels `[w, h]` (the browser test)
   */
  constructor(canvas, { fixedSize = null, antialias = true } = {}) {
    this.canvas = canvas;
    this.fixedSize = fixedSize;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(fixedSize ? 1 : window.devicePixelRatio);
    this.renderer.toneMapping = THREE.NoToneMapping;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0, 0, 0); // uncovered pixels: black, as in the CLI's PNG
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 1000);
    this.orbit = new OrbitControls(this.camera, canvas);
    this.orbit.enableDamping = false;
    this.exposure = { value: 0 };
    this.material = shadingMaterial(this.exposure);
    this.mesh = null;
    this.radiance = null;
    /** @type {SceneLight[]} */
    this.lights = [];
    this.selected = 0;
    this.arrowScale = 1;
    this.gizmo = new TransformControls(this.camera, canvas);
    this.gizmo.size = 0.8;
    this.scene.add(this.gizmo.getHelper());
    this.gizmo.addEventListener('dragging-changed', (e) => { this.orbit.enabled = !e.value; });
    this.gizmo.addEventListener('change', () => this.draw());
    this.raycaster = new THREE.Raycaster();
    /** Called after every draw (the HUD). */
    this.onDraw = () => {};
  }

  /**
   * Places the camera as a scene camera (`hello.camera` / the scene file's
   * `[camera]`) and scales near/far and the light arrows to its distance.
   * @param {{eye: number[], target: number[], up: number[], fov_y: number}} c
   */
  setCamera(c) {
    this.camera.up.set(...c.up).normalize();
    this.camera.position.set(...c.eye);
    this.camera.fov = c.fov_y;
    this.orbit.target.set(...c.target);
    this.orbit.update();
    const scale = Math.hypot(...c.eye.map((e, k) => e - c.target[k]));
    this.arrowScale = scale;
    for (const l of this.lights) this.sizeArrow(l);
    this.camera.near = scale / 1000;
    this.camera.far = scale * 100;
    this.camera.updateProjectionMatrix();
  }

  /**
   * The camera as the server wants it (`CameraMsg`).
   * @param {number} width server view pixels
   * @param {number} height
   * @returns {{eye: number[], target: number[], up: number[], fov_y: number, width: number, height: number}}
   */
  cameraDesc(width, height) {
    const c = this.camera;
    return { eye: c.position.toArray(), target: this.orbit.target.toArray(), up: c.up.toArray(), fov_y: c.fov, width, height };
  }

  /** Sizes a light's emission arrow to the camera distance. */
  sizeArrow(light) {
    const s = this.arrowScale;
    light.arrow.setLength(0.15 * s, 0.05 * s, 0.03 * s);
  }

  /**
   * Replaces the lights with the scene's (`hello.lights`) and selects the first.
   * @param {object[]} descs the server's lights
   */
  setLights(descs) {
    for (const l of this.lights) this.scene.remove(l.root);
    this.lights = descs.map((d, k) => new SceneLight(d, k));
    for (const l of this.lights) {
      this.sizeArrow(l);
      this.scene.add(l.root);
    }
    this.selectLight(0);
  }

  /**
   * Chooses the light the gizmo moves.
   * @param {number} index into {@link View#lights}
   * @returns {SceneLight} the selected light
   * @throws {RangeError} no such light
   */
  selectLight(index) {
    if (!Number.isInteger(index) || index < 0 || index >= this.lights.length) {
      throw new RangeError(`no light ${index} (the scene has ${this.lights.length})`);
    }
    this.selected = index;
    this.lights.forEach((l, k) => l.setSelected(k === index));
    this.gizmo.attach(this.lights[index].root);
    this.draw();
    return this.lights[index];
  }

  /** @returns {SceneLight} the light the gizmo moves */
  selectedLight() {
    return this.lights[this.selected];
  }

  /**
   * Sets the shading mesh (a decoded `PLVM`); the radiance of a mesh of the
   * same vertex count is kept until the next frame (a reconnect).
   * @param {{n: number, positions: Float32Array, normals: Float32Array, indices: Uint32Array, materials: Uint32Array}} mesh
   */
  setMesh(mesh) {
    const old = this.radiance && this.radiance.count === mesh.n ? this.radiance.array : null;
    this.radiance = new THREE.BufferAttribute(old ? old.slice() : new Float32Array(3 * mesh.n), 3);
    this.radiance.setUsage(THREE.DynamicDrawUsage);
    if (this.mesh) {
      this.scene.remove(this.mesh);
      this.mesh.geometry.dispose();
    }
    this.mesh = new THREE.Mesh(meshGeometry(mesh, this.radiance), this.material);
    this.scene.add(this.mesh);
  }

  /**
   * Sets the per-vertex linear radiance (a decoded `PLVF`).
   * @param {Float32Array} radiance `3n` values
   * @throws {Error} no mesh, or a vertex count other than the mesh's
   */
  setRadiance(radiance) {
    if (!this.radiance || this.radiance.array.length !== radiance.length) {
      throw new Error(`frame for ${radiance.length / 3} vertices does not fit the mesh (${this.radiance ? this.radiance.count : 'none'})`);
    }
    this.radiance.array.set(radiance);
    this.radiance.needsUpdate = true;
  }

  /** Sizes the canvas (fixed, or the window) and the camera's aspect. */
  resize() {
    const [w, h] = this.fixedSize || [window.innerWidth, window.innerHeight];
    this.renderer.setSize(w, h, !this.fixedSize);
    if (this.fixedSize) {
      this.canvas.style.width = `${w}px`;
      this.canvas.style.height = `${h}px`;
    }
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.draw();
  }

  /** Renders the scene (with gizmo and light outlines). */
  draw() {
    this.renderer.render(this.scene, this.camera);
    this.onDraw();
  }

  /**
   * Draws the image alone (no gizmo, no light outlines), calls `f`, restores.
   * @template T
   * @param {() => T} f
   * @returns {T}
   */
  clean(f) {
    const hidden = [this.gizmo.getHelper(), ...this.lights.map((l) => l.root)];
    const shown = hidden.map((o) => o.visible);
    for (const o of hidden) o.visible = false;
    this.renderer.render(this.scene, this.camera);
    try {
      return f();
    } finally {
      hidden.forEach((o, k) => { o.visible = shown[k]; });
      this.draw();
    }
  }

  /** @returns {number[]} the image's 8-bit RGB pixels, rows from the top (as a PNG) */
  pixels() {
    return this.clean(() => {
      const gl = this.renderer.getContext();
      const [w, h] = [gl.drawingBufferWidth, gl.drawingBufferHeight];
      const rgba = new Uint8Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, rgba);
      const rgb = new Array(w * h * 3);
      for (let y = 0; y < h; y++) {
        for (let x = 0; x < w; x++) {
          const src = 4 * ((h - 1 - y) * w + x);
          for (let c = 0; c < 3; c++) rgb[3 * (y * w + x) + c] = rgba[src + c];
        }
      }
      return rgb;
    });
  }

  /** @returns {string} a PNG data URL of the image without gizmo */
  screenshot() {
    return this.clean(() => this.canvas.toDataURL('image/png'));
  }

  /** @returns {THREE.Vector2} normalised device coordinates of client pixel (x, y) */
  ndc(x, y) {
    const r = this.canvas.getBoundingClientRect();
    return new THREE.Vector2(((x - r.left) / r.width) * 2 - 1, -((y - r.top) / r.height) * 2 + 1);
  }

  /**
   * The mesh vertex nearest to the mesh point under client pixel (x, y):
   * the nearest corner of the hit triangle.
   * @param {number} x client pixels
   * @param {number} y
   * @returns {number|null} vertex index, or null when nothing is hit
   */
  pickVertex(x, y) {
    if (!this.mesh) return null;
    this.raycaster.setFromCamera(this.ndc(x, y), this.camera);
    const hit = this.raycaster.intersectObject(this.mesh, false)[0];
    if (!hit) return null;
    const pos = this.mesh.geometry.getAttribute('position');
    const p = new THREE.Vector3();
    let best = null;
    for (const v of [hit.face.a, hit.face.b, hit.face.c]) {
      const d = p.fromBufferAttribute(pos, v).distanceTo(hit.point);
      if (!best || d < best.d) best = { v, d };
    }
    return best.v;
  }

  /**
   * Client pixel of a world point.
   * @param {number[]} world `[x, y, z]`
   * @returns {{x: number, y: number}}
   */
  screenPoint(world) {
    const p = new THREE.Vector3(...world).project(this.camera);
    const r = this.canvas.getBoundingClientRect();
    return { x: r.left + ((p.x + 1) / 2) * r.width, y: r.top + ((1 - p.y) / 2) * r.height };
  }

  /**
   * Client pixel on the gizmo's translate handle of `axis` (the arrow's
   * middle): TransformControls scales its handles by
   * `distance · min(1.9 tan(fov/2) / zoom, 7) · size / 4` and its translate
   * picker of X / Y / Z spans 0 … 0.6 of that along the world axis.
   * @param {'X'|'Y'|'Z'} [axis]
   * @returns {{x: number, y: number}}
   */
  gizmoHandle(axis = 'X') {
    const root = this.selectedLight().root;
    root.updateMatrixWorld(true);
    const centre = new THREE.Vector3().setFromMatrixPosition(root.matrixWorld);
    const c = this.camera;
    const factor = centre.distanceTo(c.position) * Math.min((1.9 * Math.tan((Math.PI * c.fov) / 360)) / c.zoom, 7);
    const along = 0.4 * (factor * this.gizmo.size) / 4;
    const dir = { X: [1, 0, 0], Y: [0, 1, 0], Z: [0, 0, 1] }[axis];
    return this.screenPoint(centre.toArray().map((v, k) => v + along * dir[k]));
  }
}
