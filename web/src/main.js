// The page of `polylight view` (docs/viewer.md): draws the scene's shading
// mesh with the server's per-vertex linear radiance, tone-mapped in the
// fragment shader exactly as the CLI's PNG writer (src/tonemap.js), and sends
// light / camera / method / order / material changes over one WebSocket.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { TransformControls } from 'three/addons/controls/TransformControls.js';
import { TONEMAP_GLSL, srgbToLinear } from './tonemap.js';

const params = new URLSearchParams(location.search);
// ?width=W&height=H fixes the canvas size in CSS pixels (the browser test);
// ?aa=0 turns multisampling off.
const fixedSize = params.has('width') ? [Number(params.get('width')), Number(params.get('height'))] : null;
const $ = (id) => document.getElementById(id);
const canvas = $('view');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: params.get('aa') !== '0', preserveDrawingBuffer: true });
renderer.setPixelRatio(fixedSize ? 1 : window.devicePixelRatio);
renderer.toneMapping = THREE.NoToneMapping;
const scene = new THREE.Scene();
scene.background = new THREE.Color(0, 0, 0); // uncovered pixels: black, as in the CLI's PNG
const camera = new THREE.PerspectiveCamera(45, 1, 0.01, 1000);
const orbit = new OrbitControls(camera, canvas);
orbit.enableDamping = false;

const exposure = { value: 0 };
const material = new THREE.ShaderMaterial({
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

const state = {
  hello: null,
  mesh: null,
  radiance: null,
  frames: 0,
  lastStats: null,
  pendingStats: null,
  sentAt: null, // time of the oldest update not yet answered by a frame
  frameTimes: [],
  errors: [],
  ready: false,
  localShape: [], // light polygon in the light's local x–z plane (emits towards local +y)
  baseRadius: 0.5,
};

// ---- light ----
const lightRoot = new THREE.Object3D();
scene.add(lightRoot);
const lightFill = new THREE.Mesh(new THREE.BufferGeometry(), new THREE.MeshBasicMaterial({ color: 0xffee88, side: THREE.DoubleSide, transparent: true, opacity: 0.6 }));
const lightLine = new THREE.LineLoop(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xffcc44 }));
const lightNormal = new THREE.ArrowHelper(new THREE.Vector3(0, 1, 0), new THREE.Vector3(), 0.2, 0xffcc44);
lightRoot.add(lightFill, lightLine, lightNormal);
const gizmo = new TransformControls(camera, canvas);
gizmo.attach(lightRoot);
scene.add(gizmo.getHelper());
gizmo.addEventListener('dragging-changed', (e) => { orbit.enabled = !e.value; });
gizmo.addEventListener('objectChange', () => sendLight());

/** Orders a local x–z polygon so that it emits towards local +y. */
function orient(points) {
  let ny = 0; // y of the Newell normal of (x, 0, z) points
  for (let k = 0; k < points.length; k++) {
    const [x0, z0] = points[k];
    const [x1, z1] = points[(k + 1) % points.length];
    ny += z0 * x1 - x0 * z1;
  }
  return ny >= 0 ? points : points.slice().reverse();
}

function regular(m, r) {
  return orient(Array.from({ length: m }, (_, k) => [r * Math.cos((2 * Math.PI * k) / m), r * Math.sin((2 * Math.PI * k) / m)]));
}

function setLocalShape(points) {
  state.localShape = points;
  const pos = points.flatMap(([x, z]) => [x, 0, z]);
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  const idx = [];
  for (let k = 1; k + 1 < points.length; k++) idx.push(0, k, k + 1);
  g.setIndex(idx);
  lightFill.geometry.dispose();
  lightFill.geometry = g;
  lightLine.geometry.dispose();
  lightLine.geometry = new THREE.BufferGeometry().setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
}

/** The light's world vertices (the polygon sent to the server). */
function lightVertices() {
  lightRoot.updateMatrixWorld(true);
  return state.localShape.map(([x, z]) => new THREE.Vector3(x, 0, z).applyMatrix4(lightRoot.matrixWorld).toArray());
}

function lightRadiance() {
  const c = new THREE.Color($('colour').value);
  const k = Number($('intensity').value) || 0;
  return [srgbToLinear(c.r) * k, srgbToLinear(c.g) * k, srgbToLinear(c.b) * k];
}

/** Sets the gizmo frame and local shape from a world polygon (the scene's light). */
function adoptLight(l) {
  const v = l.vertices.map((p) => new THREE.Vector3(...p));
  const c = v.reduce((a, b) => a.clone().add(b), new THREE.Vector3()).divideScalar(v.length);
  const n = new THREE.Vector3();
  for (let k = 0; k < v.length; k++) n.add(v[k].clone().cross(v[(k + 1) % v.length]));
  n.normalize();
  const u = v[1].clone().sub(v[0]).normalize();
  const w = u.clone().cross(n); // x = u, y = n, z = u × n: right-handed
  lightRoot.position.copy(c);
  lightRoot.quaternion.setFromRotationMatrix(new THREE.Matrix4().makeBasis(u, n, w));
  lightRoot.scale.set(1, 1, 1);
  const local = v.map((p) => [p.clone().sub(c).dot(u), p.clone().sub(c).dot(w)]);
  state.sceneShape = local;
  state.baseRadius = Math.max(...local.map(([x, z]) => Math.hypot(x, z)));
  setLocalShape(local);
  const m = Math.max(...l.radiance, 1e-12);
  $('colour').value = '#' + new THREE.Color().setRGB(...l.radiance.map((r) => linearToSrgb(r / m))).getHexString();
  $('intensity').value = m;
  $('two-sided').checked = l.two_sided;
}

function linearToSrgb(y) {
  return y <= 0.0031308 ? 12.92 * y : 1.055 * Math.pow(y, 1 / 2.4) - 0.055;
}

function applyShape() {
  const s = $('shape').value;
  $('custom-row').hidden = s !== 'custom';
  const r = state.baseRadius;
  if (s === 'scene') setLocalShape(state.sceneShape);
  else if (s === 'triangle') setLocalShape(regular(3, r));
  else if (s === 'quad') setLocalShape(orient([[-r / Math.SQRT2, -r / Math.SQRT2], [r / Math.SQRT2, -r / Math.SQRT2], [r / Math.SQRT2, r / Math.SQRT2], [-r / Math.SQRT2, r / Math.SQRT2]]));
  else if (s === 'hexagon') setLocalShape(regular(6, r));
  else {
    const pts = $('custom').value.trim().split(/\s+/).map((p) => p.split(',').map(Number));
    if (pts.length < 3 || pts.some((p) => p.length !== 2 || !p.every(Number.isFinite))) {
      logError('custom polygon: give at least three `x,z` pairs separated by spaces');
      return;
    }
    setLocalShape(orient(pts));
  }
  sendLight();
}

// ---- messages ----
let ws;
function send(msg) {
  if (!ws || ws.readyState !== WebSocket.OPEN || !state.ready) return;
  if (state.sentAt === null) state.sentAt = performance.now();
  ws.send(JSON.stringify({ type: 'update', ...msg }));
}

function sendLight() {
  send({ lights: [{ vertices: lightVertices(), radiance: lightRadiance(), two_sided: $('two-sided').checked }] });
}

function viewSize() {
  const s = Number($('view-scale').value);
  return [Math.max(1, Math.round(canvas.clientWidth * s)), Math.max(1, Math.round(canvas.clientHeight * s))];
}

let cameraQueued = false;
function sendCamera() {
  if (cameraQueued) return;
  cameraQueued = true;
  requestAnimationFrame(() => {
    cameraQueued = false;
    const [width, height] = viewSize();
    send({ camera: { eye: camera.position.toArray(), target: orbit.target.toArray(), up: camera.up.toArray(), fov_y: camera.fov, width, height } });
  });
}

function logError(text) {
  state.errors.push(text);
  const log = $('log');
  log.textContent = (text + '\n' + log.textContent).slice(0, 4000);
}

function onHello(h) {
  state.hello = h;
  const c = h.camera;
  camera.up.set(...c.up).normalize();
  camera.position.set(...c.eye);
  camera.fov = c.fov_y;
  orbit.target.set(...c.target);
  orbit.update();
  for (const [id, values, value] of [['method', h.methods, h.method], ['order', h.orders, h.order]]) {
    const sel = $(id);
    sel.innerHTML = '';
    for (const v of values) sel.add(new Option(String(v), String(v), false, v === value));
  }
  const box = $('materials');
  box.innerHTML = '';
  for (const m of h.materials) {
    const label = document.createElement('label');
    label.textContent = `material ${m.name} `;
    label.title = m.note;
    const sel = document.createElement('select');
    for (const choice of h.material_choices) sel.add(new Option(choice, choice, false, choice === m.choice));
    sel.addEventListener('change', () => send({ materials: { [m.name]: sel.value } }));
    label.append(sel);
    box.append(label);
  }
  adoptLight(h.lights[0]);
  const cam = h.camera;
  const scale = Math.hypot(...cam.eye.map((e, k) => e - cam.target[k]));
  gizmo.size = 0.8;
  lightNormal.setLength(0.15 * scale, 0.05 * scale, 0.03 * scale);
  camera.near = scale / 1000;
  camera.far = scale * 100;
  resize();
}

function onMesh(buf) {
  const u32 = new Uint32Array(buf, 0, 4);
  const n = u32[2];
  const t = u32[3];
  let off = 16;
  const positions = new Float32Array(buf, off, 3 * n); off += 12 * n;
  const normals = new Float32Array(buf, off, 3 * n); off += 12 * n;
  const indices = new Uint32Array(buf, off, 3 * t); off += 12 * t;
  const materials = new Uint32Array(buf, off, n);
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  g.setAttribute('normal', new THREE.BufferAttribute(normals, 3));
  state.radiance = new THREE.BufferAttribute(new Float32Array(3 * n), 3);
  state.radiance.setUsage(THREE.DynamicDrawUsage);
  g.setAttribute('radiance', state.radiance);
  g.setAttribute('material', new THREE.BufferAttribute(materials, 1));
  g.setIndex(new THREE.BufferAttribute(indices, 1));
  if (state.mesh) scene.remove(state.mesh);
  state.mesh = new THREE.Mesh(g, material);
  scene.add(state.mesh);
}

function onFrame(buf) {
  const u32 = new Uint32Array(buf, 0, 4);
  const n = u32[2];
  if (!state.radiance || state.radiance.count !== n || u32[3] !== 1) {
    logError(`frame for ${n} vertices (format ${u32[3]}) does not fit the mesh`);
    return;
  }
  state.radiance.array.set(new Float32Array(buf, 16, 3 * n));
  state.radiance.needsUpdate = true;
  const now = performance.now();
  const s = state.pendingStats || {};
  s.round_trip_ms = state.sentAt === null ? null : now - state.sentAt;
  s.transfer_ms = s.round_trip_ms === null ? null : Math.max(0, s.round_trip_ms - s.server_ms);
  state.sentAt = null;
  state.lastStats = s;
  state.frames += 1;
  state.frameTimes.push(now);
  while (state.frameTimes.length && state.frameTimes[0] < now - 1000) state.frameTimes.shift();
  draw();
}

function updateHud() {
  const s = state.lastStats;
  const f = (v) => (v === null || v === undefined ? '—' : v.toFixed(1));
  $('hud').textContent = !s ? 'waiting for the first frame…' : [
    `${s.method} n=${s.order}  frame ${s.frame}`,
    `light step   ${f(s.light_ms)} ms`,
    `view step    ${f(s.view_ms)} ms  (primary rays ${f(s.primary_ms)} ms)`,
    `transfer     ${f(s.transfer_ms)} ms  (round trip ${f(s.round_trip_ms)} ms)`,
    `shaded       ${s.points_shaded} vertices (${s.light_points} light steps)`,
    `updates/s    ${state.frameTimes.length}`,
  ].join('\n');
}

function showProgress(p) {
  $('progress').hidden = false;
  $('progress-stage').textContent = p.stage;
  const frac = p.total > 0 ? p.done / p.total : 0;
  $('progress-fill').style.width = `${(100 * frac).toFixed(1)}%`;
  const eta = p.eta_s === null ? '' : `, about ${Math.ceil(p.eta_s)} s left`;
  $('progress-text').textContent = p.total > 0 ? `${p.done} / ${p.total} (${p.elapsed_s.toFixed(0)} s${eta})` : `${p.elapsed_s.toFixed(0)} s`;
}

function connect() {
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  ws = new WebSocket(`${proto}://${location.host}/ws`);
  ws.binaryType = 'arraybuffer';
  ws.onmessage = (e) => {
    if (typeof e.data !== 'string') {
      const magic = new TextDecoder().decode(new Uint8Array(e.data, 0, 4));
      if (magic === 'PLVM') onMesh(e.data);
      else if (magic === 'PLVF') onFrame(e.data);
      else if (magic === 'PLVR') onReferenceImage(e.data);
      return;
    }
    const m = JSON.parse(e.data);
    if (m.type === 'progress') showProgress(m);
    else if (m.type === 'hello') {
      $('progress').hidden = true;
      onHello(m);
      state.ready = true;
      // The first frame is the scene as loaded; then this page's view.
      sendCamera();
    } else if (m.type === 'stats') state.pendingStats = m;
    else if (m.type === 'error') logError(`${m.what}: ${m.message}`);
    else if (m.type === 'reference_progress') showReferenceProgress(m);
    else if (m.type === 'reference') showReference(m);
    else if (m.type === 'reference_done') referenceDone(m);
    else if (m.type === 'vertex') {
      state.vertex = m;
      const f = (v) => v.map((x) => x.toFixed(3)).join(', ');
      $('vertex-info').textContent = `vertex ${m.index} at (${f(m.position)}), normal (${f(m.normal)}); R = ${m.resolution}`;
    }
    else if (m.type === 'failed') { $('progress-stage').textContent = `failed: ${m.message}`; logError(m.message); }
  };
  ws.onclose = () => { state.ready = false; $('hud').textContent = 'disconnected'; };
}

// ---- drawing ----
function resize() {
  const [w, h] = fixedSize || [window.innerWidth, window.innerHeight];
  renderer.setSize(w, h, !fixedSize);
  if (fixedSize) { canvas.style.width = `${w}px`; canvas.style.height = `${h}px`; }
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  sendCamera();
  draw();
}

function draw() {
  renderer.render(scene, camera);
  updateHud();
}

window.addEventListener('resize', resize);
orbit.addEventListener('change', () => { sendCamera(); draw(); });
gizmo.addEventListener('change', draw);
$('shape').addEventListener('change', applyShape);
$('custom').addEventListener('change', applyShape);
for (const id of ['colour', 'intensity', 'two-sided']) $(id).addEventListener('input', sendLight);
$('method').addEventListener('change', () => send({ method: $('method').value }));
$('order').addEventListener('change', () => send({ order: Number($('order').value) }));
$('view-scale').addEventListener('change', sendCamera);
$('exposure').addEventListener('input', () => {
  exposure.value = Number($('exposure').value);
  $('exposure-value').textContent = exposure.value.toFixed(1);
  draw();
});
for (const b of document.querySelectorAll('button.mode')) {
  b.addEventListener('click', () => setMode(b.dataset.mode));
}
function setMode(mode) {
  gizmo.setMode(mode);
  for (const b of document.querySelectorAll('button.mode')) b.classList.toggle('active', b.dataset.mode === mode);
}
window.addEventListener('keydown', (e) => {
  if (e.target instanceof HTMLInputElement) return;
  const mode = { w: 'translate', e: 'rotate', r: 'scale' }[e.key];
  if (mode) setMode(mode);
});
/** Draws the image alone (no gizmo, no light outline), calls `f`, restores. */
function clean(f) {
  const helper = gizmo.getHelper();
  const shown = [helper.visible, lightRoot.visible];
  helper.visible = false;
  lightRoot.visible = false;
  renderer.render(scene, camera);
  try {
    return f();
  } finally {
    [helper.visible, lightRoot.visible] = shown;
    draw();
  }
}

$('screenshot').addEventListener('click', () => {
  const a = document.createElement('a');
  a.href = clean(() => canvas.toDataURL('image/png'));
  a.download = `polylight-view-${state.frames}.png`;
  a.click();
});

/** The image's 8-bit RGB pixels, rows from the top (as a PNG). */
function pixels() {
  return clean(() => {
    const gl = renderer.getContext();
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

// ---- ground truth ----
function showReferenceProgress(p) {
  $('ref-fill').style.width = `${((100 * p.done) / Math.max(p.total, 1)).toFixed(1)}%`;
  const eta = p.eta_s === null ? '' : `, ${Math.ceil(p.eta_s)} s left`;
  $('ref-status').textContent = `rendering the reference: ${p.elapsed_s.toFixed(0)} s${eta}`;
}

function showReference(m) {
  state.reference = m;
  $('ref-images').hidden = false;
  $('ref-status').textContent = `${m.pass_spp}/${m.spp} spp (${m.width}×${m.height}): RMSE ${m.rmse.toExponential(3)}, tone-mapped ${m.rmse_tone_mapped.toExponential(3)}, heatmap white = ${m.heatmap_scale.toExponential(2)}` + (m.final ? '' : ' …');
}

function onReferenceImage(buf) {
  const [kind, , len] = new Uint32Array(buf, 4, 3);
  const url = URL.createObjectURL(new Blob([new Uint8Array(buf, 16, len)], { type: 'image/png' }));
  const img = $({ 1: 'ref-image', 2: 'ref-heatmap', 3: 'vertex-image' }[kind]);
  if (kind === 3) $('vertex-figure').hidden = false;
  if (img.src) URL.revokeObjectURL(img.src);
  img.src = url;
}

function referenceDone(m) {
  $('ref-start').disabled = false;
  $('ref-cancel').disabled = true;
  if (m.cancelled) $('ref-status').textContent += ' (cancelled)';
  else $('ref-fill').style.width = '100%';
}

$('ref-start').addEventListener('click', () => {
  if (!ws || !state.ready) return;
  ws.send(JSON.stringify({ type: 'reference', spp: Number($('ref-spp').value), exposure: exposure.value }));
  $('ref-start').disabled = true;
  $('ref-cancel').disabled = false;
  $('ref-fill').style.width = '0';
  $('ref-status').textContent = 'waiting for the current frame…';
});
$('ref-cancel').addEventListener('click', () => ws && ws.send(JSON.stringify({ type: 'cancel_reference' })));

// ---- click a vertex ----
const raycaster = new THREE.Raycaster();
let downAt = null;
canvas.addEventListener('pointerdown', (e) => { downAt = [e.clientX, e.clientY]; });
canvas.addEventListener('pointerup', (e) => {
  if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 4 || gizmo.dragging) return;
  pickVertex(e.clientX, e.clientY);
});

/** Sends the vertex nearest to the mesh point under client pixel (x, y). */
function pickVertex(x, y) {
  if (!state.mesh || !ws || !state.ready) return null;
  const r = canvas.getBoundingClientRect();
  raycaster.setFromCamera(new THREE.Vector2(((x - r.left) / r.width) * 2 - 1, -((y - r.top) / r.height) * 2 + 1), camera);
  const hit = raycaster.intersectObject(state.mesh, false)[0];
  if (!hit) return null;
  const pos = state.mesh.geometry.getAttribute('position');
  const p = new THREE.Vector3();
  let best = null;
  for (const v of [hit.face.a, hit.face.b, hit.face.c]) {
    const d = p.fromBufferAttribute(pos, v).distanceTo(hit.point);
    if (!best || d < best.d) best = { v, d };
  }
  ws.send(JSON.stringify({ type: 'vertex', index: best.v }));
  return best.v;
}

// For tests and scripts: the gizmo's object and helpers (docs/viewer.md).
window.polylight = {
  state,
  camera,
  orbit,
  lightRoot,
  gizmo,
  /** Moves the light by (dx, dy, dz) as a gizmo drag would, and sends it. */
  moveLight(dx, dy, dz) {
    lightRoot.position.add(new THREE.Vector3(dx, dy, dz));
    gizmo.dispatchEvent({ type: 'objectChange' });
    draw();
  },
  lightVertices,
  pickVertex,
  pixels,
  draw,
};

resize();
connect();
