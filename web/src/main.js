// The page of `polylight view` (docs/viewer.md § The page): wires the view
// (scene.js), the light's Shift-drag (lightdrag.js) and off-screen marker
// (offscreen.js), the HUD (hud.js), the controls (panels.js) and the WebSocket
// (connection.js, messages from protocol.js). The page keeps every light of
// the scene; every light change sends all of them (the server's `lights`
// replaces all lights). After an unexpected close it reconnects with backoff
// and re-sends its camera, lights and settings.

import { View, shapePolygon } from './scene.js';
import { Hud, RoundTrips } from './hud.js';
import { Panels, colourToRadiance } from './panels.js';
import { Connection, socketUrl } from './connection.js';
import * as protocol from './protocol.js';
import { LightDrag } from './lightdrag.js';
import { OffscreenMarker } from './offscreen.js';

const params = new URLSearchParams(location.search);
// ?width=W&height=H fixes the canvas size in CSS pixels (the browser test);
// ?aa=0 turns multisampling off.
const fixedSize = params.has('width') ? [Number(params.get('width')), Number(params.get('height'))] : null;
const $ = (id) => document.getElementById(id);

const view = new View($('view'), { fixedSize, antialias: params.get('aa') !== '0' });
const hud = new Hud($);
const roundTrips = new RoundTrips();
const offscreen = new OffscreenMarker($('light-offscreen'), view);
view.onDraw = () => { hud.render(); offscreen.update(); };

const state = {
  hello: null,
  ready: false, // hello received on the open socket: updates may be sent
  frames: 0,
  pendingStats: null,
  reference: null,
  vertex: null,
  referenceRunning: false,
  reconnects: 0,
  get lastStats() { return hud.stats; },
  get errors() { return hud.errors; },
  get status() { return hud.status; },
};

// ---- sending ----

/** Sends an update (fields as protocol.encodeUpdate) once the scene is ready. */
function send(fields) {
  if (!state.ready || !connection.send(protocol.encodeUpdate(fields))) return false;
  roundTrips.sent(performance.now());
  return true;
}

/** Every light as the server wants it: the moved / edited one and the others as they are. */
function lightsMessage() {
  return view.lights.map((l) => protocol.lightMessage(l.worldVertices(), l.radiance, l.twoSided));
}

function sendLights() {
  send({ lights: lightsMessage() });
}

function cameraMessage() {
  const s = panels.viewScale();
  const c = view.canvas;
  return view.cameraDesc(Math.max(1, Math.round(c.clientWidth * s)), Math.max(1, Math.round(c.clientHeight * s)));
}

let cameraQueued = false;
function queueCamera() {
  if (cameraQueued) return;
  cameraQueued = true;
  requestAnimationFrame(() => {
    cameraQueued = false;
    send({ camera: cameraMessage() });
  });
}

/** The page's whole state in one update (after a reconnect). */
function sendState() {
  const { method, order } = panels.settings();
  send({ camera: cameraMessage(), lights: lightsMessage(), method, order, materials: panels.changedMaterials() });
}

// ---- lights ----

function selectLight(index) {
  const light = view.selectLight(index);
  panels.showLight(light);
  return index;
}

function editLight(f) {
  f(view.selectedLight());
  view.draw();
  sendLights();
}

// ---- controls ----

const panels = new Panels($, {
  lightPick: (i) => selectLight(i),
  shape(kind, custom) {
    const light = view.selectedLight();
    let points;
    try {
      points = shapePolygon(kind, light, custom);
    } catch (e) {
      hud.log(e.message);
      return;
    }
    editLight((l) => {
      l.shapeKind = kind;
      if (kind === 'custom') l.custom = custom;
      l.setShape(points);
    });
  },
  colour: (hex) => editLight((l) => l.setRadiance(colourToRadiance(hex, panels.colour().intensity))),
  intensity: (v) => editLight((l) => {
    const m = Math.max(...l.radiance);
    l.setRadiance(m > 0 ? l.radiance.map((r) => (r / m) * v) : colourToRadiance(panels.colour().hex, v));
  }),
  twoSided: (b) => editLight((l) => { l.twoSided = b; }),
  mode: (m) => view.gizmo.setMode(m),
  method: (m) => send({ method: m }),
  order: (n) => send({ order: n }),
  material: (slot, choice) => send({ materials: { [slot]: choice } }),
  exposure: (v) => { view.exposure.value = v; view.draw(); },
  viewScale: () => queueCamera(),
  screenshot() {
    const a = document.createElement('a');
    a.href = view.screenshot();
    a.download = `polylight-view-${state.frames}.png`;
    a.click();
  },
  referenceStart(spp) {
    if (!state.ready || !connection.send(protocol.encodeReference(spp, view.exposure.value))) return;
    state.referenceRunning = true;
    panels.referenceStarted();
  },
  referenceCancel: () => connection.send(protocol.encodeCancelReference()),
});

// ---- server messages ----

function sameScene(a, b) {
  const names = (h) => h.materials.map((m) => m.name).join('\n');
  return a.scene === b.scene && a.vertices === b.vertices && a.triangles === b.triangles && a.lights.length === b.lights.length && names(a) === names(b);
}

function onHello(h) {
  protocol.checkHello(h);
  const reconnect = state.hello !== null;
  const keep = reconnect && sameScene(state.hello, h);
  state.hello = h;
  if (keep) {
    panels.showHello(h, panels.settings());
  } else {
    view.setCamera(h.camera);
    view.setLights(h.lights);
    panels.showHello(h);
    panels.showLightPicker(view.lights.length, 0);
    panels.showLight(view.selectedLight());
    view.resize();
  }
  hud.hideProgress();
  hud.setStatus(null);
  state.ready = true;
  connection.healthy();
  if (keep) {
    sendState();
    hud.log('reconnected: sent the page\'s camera, lights and settings again', 'notice');
  } else {
    if (reconnect) hud.log('reconnected to another scene: took its camera and lights', 'notice');
    // The first frame is the scene as loaded; then this page's view.
    queueCamera();
  }
}

function onFrame(f) {
  view.setRadiance(f.radiance);
  const now = performance.now();
  const s = state.pendingStats || {};
  state.pendingStats = null;
  s.round_trip_ms = roundTrips.frame(s.merged_updates, now);
  s.transfer_ms = s.round_trip_ms === null || s.server_ms === undefined ? null : Math.max(0, s.round_trip_ms - s.server_ms);
  state.frames += 1;
  hud.frame(s, now);
  view.draw();
}

const textHandlers = {
  progress: (m) => hud.showProgress(m),
  hello: onHello,
  stats: (m) => { state.pendingStats = m; },
  error: (m) => { roundTrips.reset(); hud.log(`${m.what}: ${m.message}`); },
  reference_progress: (m) => panels.showReferenceProgress(m),
  reference: (m) => { state.reference = m; panels.showReference(m); },
  reference_done: (m) => { state.referenceRunning = false; panels.referenceDone(m); },
  vertex: (m) => { state.vertex = m; panels.showVertex(m); },
  failed: (m) => { hud.showFailed(m.message); connection.stop(); hud.setStatus('the server could not prepare the scene (see the error); reload the page to retry'); },
};

const binaryHandlers = {
  mesh: (mesh) => { view.setMesh(mesh); view.draw(); },
  frame: onFrame,
  image: (img) => panels.showImage(img),
};

/** Shows an error of a server message; a fatal one (another protocol version) stops the connection. */
function failed(e) {
  hud.log(e.message);
  if (e.fatal) {
    state.ready = false;
    connection.stop();
    hud.setStatus(`stopped: ${e.message}`);
  }
}

function onText(text) {
  if (connection.stopped) return;
  try {
    const m = protocol.parseServerMessage(text);
    const handle = textHandlers[m.type];
    if (handle) handle(m);
  } catch (e) {
    failed(e);
  }
}

function onBinary(buf) {
  if (connection.stopped) return;
  try {
    const { type, message } = protocol.decodeBinary(buf);
    binaryHandlers[type](message);
  } catch (e) {
    failed(e);
  }
}

function onClose({ code, stopped }) {
  const was = state.ready;
  state.ready = false;
  roundTrips.reset();
  state.pendingStats = null;
  if (state.referenceRunning) {
    state.referenceRunning = false;
    panels.referenceDone({ cancelled: true }, 'connection closed');
  }
  if (!stopped && was) hud.log(`connection to the server closed (code ${code})`, 'notice');
}

function onRetry({ delay, attempt }) {
  state.reconnects = attempt;
  hud.setStatus(`disconnected from the server: reconnecting in ${(delay / 1000).toFixed(1)} s (attempt ${attempt})`);
}

const connection = new Connection(socketUrl(location), {
  open: () => hud.setStatus(state.hello ? 'reconnected: waiting for the server…' : 'connected: waiting for the server…'),
  text: onText,
  binary: onBinary,
  close: onClose,
  retry: onRetry,
});

// ---- view events ----

view.gizmo.addEventListener('objectChange', () => sendLights());
// Shift-drag on the canvas: the selected light in its plane, sent as a gizmo drag sends it.
const lightDrag = new LightDrag(view, () => sendLights());
view.orbit.addEventListener('change', () => { queueCamera(); view.draw(); });
window.addEventListener('resize', () => { view.resize(); queueCamera(); });

// Click a mesh point → its vertex's cube map.
let downAt = null;
view.canvas.addEventListener('pointerdown', (e) => { downAt = [e.clientX, e.clientY]; });
view.canvas.addEventListener('pointerup', (e) => {
  if (!downAt || Math.hypot(e.clientX - downAt[0], e.clientY - downAt[1]) > 4 || view.gizmo.dragging) return;
  pickVertex(e.clientX, e.clientY);
});

/** Sends the vertex nearest to the mesh point under client pixel (x, y); returns its index or null. */
function pickVertex(x, y) {
  if (!state.ready) return null;
  const v = view.pickVertex(x, y);
  if (v !== null) connection.send(protocol.encodeVertex(v));
  return v;
}

// For tests and scripts (docs/viewer.md § The page).
window.polylight = {
  state,
  view,
  camera: view.camera,
  orbit: view.orbit,
  gizmo: view.gizmo,
  /** The gizmo's object: the selected light's frame. */
  get lightRoot() { return view.selectedLight().root; },
  /** Index of the light the gizmo and the light controls act on. */
  get selectedLight() { return view.selected; },
  /** Number of lights of the scene. */
  lightCount: () => view.lights.length,
  /** Selects light `i` (0-based) as the light picker does. */
  selectLight,
  /** Moves the selected light by (dx, dy, dz) as a gizmo drag would, and sends all lights. */
  moveLight(dx, dy, dz) {
    view.selectedLight().root.position.x += dx;
    view.selectedLight().root.position.y += dy;
    view.selectedLight().root.position.z += dz;
    view.gizmo.dispatchEvent({ type: 'objectChange' });
    view.draw();
  },
  /** World vertices of light `i` (default: the selected one). */
  lightVertices: (i = view.selected) => view.lights[i].worldVertices(),
  /** Every light as the next update would send it. */
  lights: lightsMessage,
  /** Client pixel on the gizmo's translate arrow of `axis` ('X', 'Y', 'Z'). */
  gizmoHandle: (axis) => view.gizmoHandle(axis),
  /** Client pixel of a world point. */
  screenPoint: (p) => view.screenPoint(p),
  /** Whether a Shift-drag of the light is running. */
  get lightDragging() { return lightDrag.active; },
  /** The off-screen marker's placement (canvas pixels, angle) or null while the selected light is on screen. */
  get offscreenMarker() { return offscreen.placed; },
  pickVertex,
  pixels: () => view.pixels(),
  draw: () => view.draw(),
};

view.resize();
connection.open();
