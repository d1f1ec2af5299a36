// Browser test of `polylight view` (plain node; run by scripts/test_view.sh):
// starts the release server on a tiny blocker scene on an ephemeral port,
// opens the page in headless Debian Chromium (playwright-core, SwiftShader
// WebGL), waits for the first frames, compares the canvas with the PNG of
// `polylight render` of the same view, moves the light through the gizmo
// API and checks that the shadow moves the other way (and matches the
// render of the moved light). Then a Shift-drag with real mouse events: the
// light's centre is above the opening view's frame, so the page shows the
// off-screen marker at the top edge; the drag moves the light in its own
// plane into the frame (every vertex by one vector perpendicular to the
// light's normal, no camera change, the marker hidden, the canvas as the
// render of the moved light), and Esc during a second drag restores the
// light. An orbit with real mouse events (a left-button drag) then sends
// camera updates only, keeps the light and its computed light steps, and
// settles on `polylight render` from the page's new camera. A second part serves
// scenes/blocker_two_lights.toml: the page must show both lights, pick light 1
// (the second), drag it with real mouse events on the gizmo's X arrow, send
// BOTH lights in every update (light 0 exactly as the server described it),
// settle on the image of `polylight render` with light 1 moved and light 0
// unchanged, and come back to that image after the server is restarted on
// the same port (reconnect with backoff, state re-sent). Screenshots go to
// $OUT (default out/test_view).
//
// Usage: node web/tests/browser.mjs   (from the repository root or web/)

import { chromium } from 'playwright-core';
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';
import * as THREE from 'three';
import { dragPlane, PARALLEL_DOT_MIN } from '../src/lightdrag.js';
import { edgeMarker, MARKER_MARGIN_PX } from '../src/offscreen.js';

/** Tone-mapped RMSE (display values in [0, 1], RGB) allowed between the
 *  canvas and `polylight render`'s PNG of the same view. The CLI averages 4
 *  box-filtered samples per pixel before the tone map; the page shades one
 *  sample at the pixel centre (no multisampling in the test), so pixels on
 *  silhouettes and shadow edges differ; interiors agree to the 8-bit
 *  rounding. */
export const CANVAS_RMSE_TOLERANCE = 0.03;
/** Pixels whose display value differs by more than this (any channel, 8-bit
 *  steps) count as changed when the light moves. */
export const CHANGED_PIXEL_STEPS = 8;
/** Light move along +x (m) of the drag test; the blocker's shadow must move along −x. */
export const LIGHT_SHIFT = 0.4;
/** Mouse pixels the two-light test drags the gizmo's X arrow of light 1 (to the left, −x). */
export const DRAG_PIXELS = 40;
/** The canvas's change under a light move must match the render's change within this
 *  fraction of the render's change (RMSE of the difference of the two changes). */
export const CHANGE_AGREEMENT = 0.5;
/** A frame is "settled" when no other frame has arrived for this long (ms). */
export const SETTLE_MS = 600;
/** Mouse path of the Shift-drag test, as fractions of the canvas `[x, y]`: from
 *  near the top down to below the middle. In the blocker's opening view the
 *  light's centre is above the top edge (off-screen); the drag pulls it
 *  towards the camera, in its horizontal plane, into the frame. */
export const SHIFT_DRAG_FROM = [0.8, 0.08];
export const SHIFT_DRAG_TO = [0.4, 0.85];
/** The Esc test's drag: from SHIFT_DRAG_TO this many canvas fractions `[x, y]` further. */
export const ESC_DRAG = [0.15, -0.2];
/** A Shift-drag translates the light in its plane: every vertex moved by the same
 *  vector, perpendicular to the light's normal, within this fraction of the move. */
export const IN_PLANE_TOLERANCE = 1e-9;
/** The point of the light's plane under the mouse follows it: the light's move equals
 *  the move of the plane's intersection with the mouse ray (from the drag's
 *  first to its last mouse position) within this fraction of the move. */
export const FOLLOW_TOLERANCE = 1e-6;
/** The page's off-screen marker: its tooltip, and its centre's distance (CSS px)
 *  from the nearest canvas edge (web/src/offscreen.js MARKER_MARGIN_PX), within 1 px. */
export const OFFSCREEN_TITLE = 'light off-screen: Shift-drag to move it';
export const MARKER_EDGE_PX = 14;

/** Mouse path of the orbit test (left button, no modifier, off the gizmo), as fractions
 *  of the canvas `[x, y]`: a short sideways and upward drag that turns the camera
 *  about its target while the light stays where it is. */
export const ORBIT_FROM = [0.2, 0.8];
export const ORBIT_TO = [0.28, 0.76];

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '../..');
const bin = path.join(root, 'target/release/polylight');
const out = path.resolve(process.env.OUT || path.join(root, 'out/test_view'));
const chromiumPath = process.env.CHROMIUM || '/usr/bin/chromium';
const [W, H] = [320, 240];
fs.mkdirSync(out, { recursive: true });

function sceneToml(light) {
  const v = light.map((p) => `[${p.map((x) => x.toPrecision(17)).join(', ')}]`).join(', ');
  return `[camera]
eye = [0.0, 2.2, 2.4]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 45.0
width = ${W}
height = ${H}

[materials.white]
type = "lambert"
albedo = [0.8, 0.8, 0.8]

[materials.grey]
type = "lambert"
albedo = [0.3, 0.3, 0.3]

[[meshes]]
file = "blocker_floor.obj"
material = "white"

[[meshes]]
file = "blocker_square.obj"
material = "grey"

[[lights]]
vertices = [${v}]
radiance = [4.0, 4.0, 4.0]
two_sided = false
`;
}

/** Decodes an 8-bit RGB or RGBA, non-interlaced PNG into RGB bytes. */
function readPng(file) {
  const buf = fs.readFileSync(file);
  let off = 8;
  let width = 0, height = 0, channels = 0;
  const idat = [];
  while (off < buf.length) {
    const len = buf.readUInt32BE(off);
    const type = buf.toString('ascii', off + 4, off + 8);
    const data = buf.subarray(off + 8, off + 8 + len);
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      if (data[8] !== 8 || data[12] !== 0) throw new Error(`${file}: only 8-bit non-interlaced PNGs`);
      channels = { 2: 3, 6: 4 }[data[9]];
      if (!channels) throw new Error(`${file}: colour type ${data[9]}`);
    } else if (type === 'IDAT') idat.push(data);
    off += 12 + len;
  }
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const px = Buffer.alloc(height * stride);
  for (let y = 0; y < height; y++) {
    const f = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= channels ? px[y * stride + x - channels] : 0;
      const b = y > 0 ? px[(y - 1) * stride + x] : 0;
      const c = x >= channels && y > 0 ? px[(y - 1) * stride + x - channels] : 0;
      let v = line[x];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) {
        const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      px[y * stride + x] = v & 255;
    }
  }
  const rgb = new Uint8Array(width * height * 3);
  for (let k = 0; k < width * height; k++) for (let c = 0; c < 3; c++) rgb[3 * k + c] = px[channels * k + c];
  return { width, height, rgb };
}

/** RMSE between the change b − a of one image pair and the change d − c of another. */
function changeRmse(a, b, c, d) {
  let s = 0;
  for (let k = 0; k < a.length; k++) s += ((b[k] - a[k] - (d[k] - c[k])) / 255) ** 2;
  return Math.sqrt(s / a.length);
}

function rmse(a, b) {
  let s = 0;
  for (let k = 0; k < a.length; k++) s += ((a[k] - b[k]) / 255) ** 2;
  return Math.sqrt(s / a.length);
}

/** Mean x of the floor's shadow: pixels darker than half the image's median covered luminance. */
function shadowCentroid(rgb) {
  const lum = [];
  for (let k = 0; k < W * H; k++) lum.push(rgb[3 * k] + rgb[3 * k + 1] + rgb[3 * k + 2]);
  const covered = lum.filter((l) => l > 0).sort((x, y) => x - y);
  const median = covered[covered.length >> 1];
  let sx = 0, n = 0;
  for (let y = H / 2; y < H; y++) {
    for (let x = 0; x < W; x++) {
      const l = lum[y * W + x];
      if (l > 0 && l < 0.5 * median) { sx += x; n++; }
    }
  }
  return { x: sx / Math.max(n, 1), n };
}

/** The two-light scene's text with its camera at W × H and light `index`'s
 *  vertices replaced (none when `vertices` is null), for `polylight render`. */
function twoLightToml(text, index, vertices) {
  let out = text.replace(/^width = \d+$/m, `width = ${W}`).replace(/^height = \d+$/m, `height = ${H}`);
  if (vertices) {
    const parts = out.split('[[lights]]');
    if (parts.length < index + 2) throw new Error(`the scene has no light ${index}`);
    const v = vertices.map((p) => `[${p.map((x) => x.toPrecision(17)).join(', ')}]`).join(', ');
    const block = parts[index + 1].replace(/^vertices = .*$/m, `vertices = [${v}]`);
    if (block === parts[index + 1]) throw new Error(`light ${index} has no vertices line`);
    parts[index + 1] = block;
    out = parts.join('[[lights]]');
  }
  return out;
}

/** Starts `polylight view` on `scene` (127.0.0.1, `port`, 0 = ephemeral); resolves with the process and its URL. */
function startServer(scene, port = 0) {
  const server = spawn(bin, ['view', scene, '--host', '127.0.0.1', '--port', String(port), '--no-open', '--orders', '4', '--resolution', '8', '--web-dir', path.join(root, 'web/dist'), '-q'], { stdio: ['ignore', 'pipe', 'inherit'] });
  const url = new Promise((resolve, reject) => {
    let text = '';
    server.stdout.on('data', (d) => { text += d; const m = text.match(/http:\/\/\S+/); if (m) resolve(m[0]); });
    server.on('exit', (c) => reject(new Error(`server exited with ${c}`)));
    setTimeout(() => reject(new Error('no URL from the server in 60 s')), 60000);
  });
  return { server, url };
}

/** Stops a server and waits for it to exit. */
function stopServer(server) {
  if (server.exitCode !== null || server.signalCode !== null) return Promise.resolve();
  return new Promise((resolve) => {
    server.once('exit', () => resolve());
    server.kill('SIGINT');
    setTimeout(() => { server.kill('SIGKILL'); resolve(); }, 10000);
  });
}

/** Waits until a frame newer than `frames` has arrived and no other one for SETTLE_MS. */
async function settle(page, frames, timeout = 60000) {
  await page.waitForFunction((f) => window.polylight.state.frames > f, frames, { timeout });
  let last = -1;
  for (;;) {
    const now = await page.evaluate(() => window.polylight.state.frames);
    if (now === last) return now;
    last = now;
    await page.waitForTimeout(SETTLE_MS);
  }
}

function render(scene, png) {
  execFileSync(bin, ['render', scene, '--method', 'bspvt', '--order', '4', '-q', '-o', png.replace(/\.png$/, '.exr')], { stdio: ['ignore', 'ignore', 'inherit'] });
  return readPng(png);
}

const TWO_LIGHTS = path.join(root, 'scenes/blocker_two_lights.toml');

/** A JSON value with every object's keys sorted (the server's JSON objects come in another key order). */
function canonical(v) {
  if (Array.isArray(v)) return v.map(canonical);
  if (v && typeof v === 'object') return Object.fromEntries(Object.keys(v).sort().map((k) => [k, canonical(v[k])]));
  return v;
}

/** Whether two JSON values are equal (numbers exactly, key order ignored). */
function sameJson(a, b) {
  return JSON.stringify(canonical(a)) === JSON.stringify(canonical(b));
}

/** Starts a server on `port`, retrying while the port is still held by a server just stopped. */
async function restartServer(scene, port) {
  for (let k = 0; ; k++) {
    const s = startServer(scene, port);
    try {
      await s.url;
      return s.server;
    } catch (e) {
      if (k >= 10) throw e;
      await new Promise((r) => setTimeout(r, 500));
    }
  }
}

/** Makes a page record every text message it sends as `window.__sent` (before its scripts run). */
async function recordSent(page) {
  await page.addInitScript(() => {
    window.__sent = [];
    const send = WebSocket.prototype.send;
    WebSocket.prototype.send = function (data) {
      if (typeof data === 'string') window.__sent.push(JSON.parse(data));
      return send.call(this, data);
    };
  });
}

/** Opens the page at W × H without multisampling, recording every text message it sends as `window.__sent`. */
async function openRecordingPage(context, url, check) {
  const page = await context.newPage();
  page.on('console', (m) => { if (m.type() === 'error' && !/WebSocket/.test(m.text())) console.log(`page: ${m.text()}`); });
  page.on('pageerror', (e) => check(false, `page error: ${e}`));
  await recordSent(page);
  await page.goto(`${url}?width=${W}&height=${H}&aa=0`);
  return page;
}

/** Unit Newell normal of a polygon. */
function newellNormal(v) {
  const n = [0, 0, 0];
  for (let k = 0; k < v.length; k++) {
    const [a, b] = [v[k], v[(k + 1) % v.length]];
    n[0] += (a[1] - b[1]) * (a[2] + b[2]);
    n[1] += (a[2] - b[2]) * (a[0] + b[0]);
    n[2] += (a[0] - b[0]) * (a[1] + b[1]);
  }
  const l = Math.hypot(...n);
  return n.map((x) => x / l);
}

/** Whether `after` is `before` translated by one vector lying in the plane of normal `n`
 *  (within IN_PLANE_TOLERANCE of the move); returns the vector and the worst deviations. */
function inPlaneTranslation(before, after, n) {
  const d = after[0].map((x, c) => x - before[0][c]);
  const len = Math.hypot(...d);
  const spread = Math.max(...after.map((p, k) => Math.hypot(...p.map((x, c) => x - before[k][c] - d[c]))));
  const normal = Math.abs(d[0] * n[0] + d[1] * n[1] + d[2] * n[2]);
  const ok = after.length === before.length && len > 0 && spread <= IN_PLANE_TOLERANCE * len && normal <= IN_PLANE_TOLERANCE * len;
  return { ok, d, len, spread, normal };
}

/** The off-screen marker as the page shows it, the canvas and the selected light's client pixel. */
function markerState(page) {
  return page.evaluate(() => {
    const el = document.getElementById('light-offscreen');
    const r = el.getBoundingClientRect();
    const c = window.polylight.view.canvas.getBoundingClientRect();
    return {
      shown: !el.hidden && getComputedStyle(el).display !== 'none' && r.width > 0,
      title: el.title,
      x: r.left + r.width / 2,
      y: r.top + r.height / 2,
      canvas: { x: c.left, y: c.top, w: c.width, h: c.height },
      light: window.polylight.screenPoint(window.polylight.lightRoot.position.toArray()),
    };
  });
}

/** Whether a client pixel is inside the canvas rectangle. */
const insideCanvas = (p, c) => p.x >= c.x && p.x <= c.x + c.w && p.y >= c.y && p.y <= c.y + c.h;

/** The page's pure Shift-drag and marker geometry (node, no browser): which plane a
 *  drag takes, and where the marker goes for points on screen, off it and behind the camera. */
function pureGeometry(check) {
  console.log('-- Shift-drag planes and marker placement (web/src/lightdrag.js, offscreen.js)');
  const eye = new THREE.Vector3(0, 0, 0);
  const forward = new THREE.Vector3(0, 0, -1);
  const centre = new THREE.Vector3(0, 1, -2);
  const down = new THREE.Vector3(0, -1, 0); // the light's plane y = 1, above the eye
  const ray = (d) => new THREE.Ray(eye.clone(), new THREE.Vector3(...d).normalize());
  const up = dragPlane(ray([0, 0.5, -1]), centre, down, eye, forward);
  check(up.kind === 'light' && Math.abs(up.start.y - 1) < 1e-12 && Math.abs(up.start.z + 2) < 1e-12, `a ray up to the light's plane drags in it (start ${up.start.toArray().map((x) => x.toFixed(3))})`);
  const s = Math.sin(0.9 * Math.asin(PARALLEL_DOT_MIN));
  const grazing = dragPlane(ray([0, s, -Math.sqrt(1 - s * s)]), centre, down, eye, forward);
  check(grazing.kind === 'camera' && Math.abs(grazing.start.z + 2) < 1e-12, `a ray at |cos| < PARALLEL_DOT_MIN = ${PARALLEL_DOT_MIN} to the normal falls back to the camera-facing plane through the centre (z = ${grazing.start.z.toFixed(3)})`);
  const behind = dragPlane(ray([0, -0.3, -1]), centre, down, eye, forward);
  check(behind.kind === 'camera' && Math.abs(behind.start.z + 2) < 1e-12, 'a ray meeting the light\'s plane behind the camera falls back too');
  const back = dragPlane(ray([0, 0, -1]), new THREE.Vector3(0, 0, 3), new THREE.Vector3(1, 0, 0), eye, forward);
  check(back.kind === 'camera' && Math.abs(back.start.z + 3) < 1e-12, 'a light behind the camera: the camera-facing plane at its distance in front');
  const [w, h, m] = [320, 240, MARKER_MARGIN_PX];
  check(edgeMarker({ x: 0, y: 0, z: -1 }, { x: 160, y: 120 }, w, h) === null, 'the marker is hidden for a point on screen');
  const top = edgeMarker({ x: 0, y: 5, z: -1 }, { x: 160, y: -1000 }, w, h);
  check(top && top.x === 160 && top.y === m && Math.abs(top.angle + Math.PI / 2) < 1e-12, `a point above the frame: marker at the top edge (${top && top.x}, ${top && top.y}) pointing up`);
  const rear = edgeMarker({ x: -1, y: 0, z: 2 }, { x: 500, y: 120 }, w, h);
  check(rear && rear.x === m && rear.y === 120 && Math.abs(Math.abs(rear.angle) - Math.PI) < 1e-12, 'a point behind the camera to the left: marker at the left edge pointing left (its projection is ignored)');
}

/** Part one's Shift-drag: the off-screen marker, a real Shift-drag of the light in its plane
 *  (no orbit, the render of the moved light), and Esc during a drag. */
async function shiftDrag(page, check, dir, pixels, refBefore) {
  console.log('-- Shift-drag: the light in its plane, the off-screen marker');
  const hint = await page.textContent('#shift-hint');
  check(/Shift-drag: move the light in its plane/.test(hint), `the panel says "${hint}"`);

  // (a) The light's centre is above the frame: the marker sits on the edge, pointing at it.
  const m0 = await markerState(page);
  await page.screenshot({ path: path.join(out, 'offscreen_marker.png') });
  const c = m0.canvas;
  const edge = Math.min(m0.x - c.x, c.x + c.w - m0.x, m0.y - c.y, c.y + c.h - m0.y);
  const [mx, my, lx, ly] = [m0.x - (c.x + c.w / 2), m0.y - (c.y + c.h / 2), m0.light.x - (c.x + c.w / 2), m0.light.y - (c.y + c.h / 2)];
  const cos = (mx * lx + my * ly) / (Math.hypot(mx, my) * Math.hypot(lx, ly));
  check(!insideCanvas(m0.light, c), `the light's centre is off-screen at client (${m0.light.x.toFixed(0)}, ${m0.light.y.toFixed(0)}) of the ${c.w}×${c.h} canvas`);
  check(m0.shown && m0.title === OFFSCREEN_TITLE, `the off-screen marker is shown, titled "${m0.title}"`);
  check(m0.shown && insideCanvas(m0, c) && Math.abs(edge - MARKER_EDGE_PX) <= 1 && cos > 0.999, `it sits ${edge.toFixed(1)} px from the canvas edge at (${m0.x.toFixed(0)}, ${m0.y.toFixed(0)}), pointing at the light (cos ${cos.toFixed(5)})`);

  // (b) Shift-drag across the canvas with real mouse events.
  const canvasBefore = await pixels();
  const before = await page.evaluate(() => ({ frames: window.polylight.state.frames, sent: window.__sent.length, v: window.polylight.lightVertices(), cam: window.polylight.view.cameraDesc(1, 1) }));
  const at = (f) => ({ x: Math.round(c.x + f[0] * c.w), y: Math.round(c.y + f[1] * c.h) });
  const [from, to] = [at(SHIFT_DRAG_FROM), at(SHIFT_DRAG_TO)];
  await page.mouse.move(from.x, from.y);
  const under = await page.evaluate(([x, y]) => ({ id: document.elementFromPoint(x, y).id, axis: window.polylight.gizmo.axis }), [from.x, from.y]);
  check(under.id === 'view' && under.axis === null, `the drag starts at (${from.x.toFixed(0)}, ${from.y.toFixed(0)}) on the canvas, off the gizmo (element #${under.id}, gizmo axis ${under.axis})`);
  await page.keyboard.down('Shift');
  await page.mouse.down();
  await page.mouse.move((from.x + to.x) / 2, (from.y + to.y) / 2, { steps: 6 });
  const mid = await page.evaluate(() => window.polylight.lightDragging);
  await page.screenshot({ path: path.join(out, 'shift_drag_mid.png') });
  await page.mouse.move(to.x, to.y, { steps: 6 });
  await page.mouse.up();
  await page.keyboard.up('Shift');
  const ended = await page.evaluate(() => !window.polylight.lightDragging);
  check(mid && ended, 'the Shift-drag ran while the button was down and ended on release');
  await settle(page, before.frames);
  await page.screenshot({ path: path.join(out, 'shift_drag.png') });
  const after = await page.evaluate((k) => ({ sent: window.__sent.slice(k), v: window.polylight.lightVertices(), cam: window.polylight.view.cameraDesc(1, 1) }), before.sent);
  const updates = after.sent.filter((msg) => msg.type === 'update');
  const lightUpdates = updates.filter((msg) => msg.lights);
  const last = lightUpdates[lightUpdates.length - 1];
  check(lightUpdates.length > 1 && updates.every((msg) => msg.lights && msg.lights.length === 1 && !msg.camera), `${lightUpdates.length} light updates sent during the drag (all lights each), none with a camera`);
  check(sameJson(after.cam, before.cam), 'the camera did not change (no orbit, no Shift-pan)');
  check(!after.sent.some((msg) => msg.type === 'vertex'), 'releasing the drag picked no vertex');
  const n = newellNormal(before.v);
  const t = inPlaneTranslation(before.v, last ? last.lights[0].vertices : before.v, n);
  check(t.ok && t.len > 0.2, `the last update translates the light by (${t.d.map((x) => x.toFixed(3)).join(', ')}) m in its plane: vertices agree to ${t.spread.toExponential(1)} m, along the normal (${n.map((x) => x.toFixed(3)).join(', ')}) ${t.normal.toExponential(1)} m (≤ ${IN_PLANE_TOLERANCE} × ${t.len.toFixed(3)} m)`);
  // The plane's point under the cursor followed the mouse: the move is that of the ray's hit on the light's plane.
  const rays = await page.evaluate((pts) => pts.map(([x, y]) => {
    const v = window.polylight.view;
    v.raycaster.setFromCamera(v.ndc(x, y), v.camera);
    return { o: v.raycaster.ray.origin.toArray(), d: v.raycaster.ray.direction.toArray() };
  }), [[from.x, from.y], [to.x, to.y]]);
  const centre0 = before.v[0].map((_, k) => before.v.reduce((a, p) => a + p[k], 0) / before.v.length);
  const [h0, h1] = rays.map(({ o, d }) => {
    const tt = n.reduce((a, x, k) => a + x * (centre0[k] - o[k]), 0) / n.reduce((a, x, k) => a + x * d[k], 0);
    return o.map((x, k) => x + tt * d[k]);
  });
  const follow = Math.hypot(...t.d.map((x, k) => x - (h1[k] - h0[k])));
  check(follow <= FOLLOW_TOLERANCE * t.len, `the light's plane point under the cursor followed the mouse from (${from.x}, ${from.y}) to (${to.x}, ${to.y}): the move differs from the hit's by ${follow.toExponential(1)} m`);
  check(last && sameJson(last.lights[0].vertices, after.v) && sameJson(last.lights[0].radiance, [4, 4, 4]) && last.lights[0].two_sided === false, 'the last update has the light where the page shows it, radiance and two_sided kept');
  const m1 = await markerState(page);
  check(insideCanvas(m1.light, m1.canvas) && !m1.shown, `the light is now on screen at (${m1.light.x.toFixed(0)}, ${m1.light.y.toFixed(0)}) and the marker is hidden`);
  const canvasAfter = await pixels();
  const moved = path.join(dir, 'shift.toml');
  fs.writeFileSync(moved, sceneToml(after.v));
  fs.copyFileSync(path.join(dir, 'tiny.bspvt'), path.join(dir, 'shift.bspvt'));
  const ref = render(moved, path.join(dir, 'render_shift.png'));
  fs.copyFileSync(path.join(dir, 'render_shift.png'), path.join(out, 'render_shift.png'));
  const e = rmse(canvasAfter, ref.rgb);
  check(e <= CANVAS_RMSE_TOLERANCE, `Shift-dragged light: canvas vs polylight render RMSE ${e.toFixed(4)} ≤ ${CANVAS_RMSE_TOLERANCE}`);
  const renderChange = rmse(ref.rgb, refBefore.rgb);
  const dd = changeRmse(canvasBefore, canvasAfter, refBefore.rgb, ref.rgb);
  check(dd <= CHANGE_AGREEMENT * renderChange, `the canvas changed as the render did: RMSE of (canvas change − render change) ${dd.toFixed(4)} ≤ ${CHANGE_AGREEMENT} × the render's change ${renderChange.toFixed(4)}`);

  // Esc during a Shift-drag puts the light back where the drag started.
  const esc0 = await page.evaluate(() => ({ frames: window.polylight.state.frames, sent: window.__sent.length, v: window.polylight.lightVertices() }));
  const far = { x: to.x + ESC_DRAG[0] * c.w, y: to.y + ESC_DRAG[1] * c.h };
  await page.mouse.move(to.x, to.y);
  await page.keyboard.down('Shift');
  await page.mouse.down();
  await page.mouse.move((to.x + far.x) / 2, (to.y + far.y) / 2, { steps: 5 });
  const during = await page.evaluate(() => window.polylight.lightVertices());
  await page.keyboard.press('Escape');
  await page.mouse.move(far.x, far.y, { steps: 5 });
  await page.mouse.up();
  await page.keyboard.up('Shift');
  await settle(page, esc0.frames);
  const esc1 = await page.evaluate((k) => ({ sent: window.__sent.slice(k), v: window.polylight.lightVertices(), cam: window.polylight.view.cameraDesc(1, 1) }), esc0.sent);
  const escUpdates = esc1.sent.filter((msg) => msg.type === 'update' && msg.lights);
  check(!sameJson(during, esc0.v), 'the second drag moved the light before Esc');
  check(sameJson(esc1.v, esc0.v) && escUpdates.length > 0 && sameJson(escUpdates[escUpdates.length - 1].lights[0].vertices, esc0.v), `Esc restored the start position: the page and its last update (of ${escUpdates.length}) have the vertices from before the drag`);
  check(sameJson(esc1.cam, before.cam), 'the camera still did not change');
}

/** A scene file like `sceneToml(light)` seen through the page's camera `cam` (`cameraDesc`). */
function withCamera(text, cam) {
  const num = (x) => x.toPrecision(17);
  const vec = (v) => `[${v.map(num).join(', ')}]`;
  const block = `[camera]
eye = ${vec(cam.eye)}
target = ${vec(cam.target)}
up = ${vec(cam.up)}
fov_y = ${num(cam.fov_y)}
width = ${W}
height = ${H}
`;
  return text.replace(/\[camera\][\s\S]*?\n\n/, `${block}\n`);
}

/** An orbit with real mouse events: a left-button drag on the canvas, off the gizmo. Only
 *  camera updates go out, the camera turns and the light stays; the settled frame's light
 *  steps are those of points new to the frustum only (every computed light step is kept),
 *  and the canvas matches `polylight render` from the page's new camera. */
async function orbitDrag(page, check, dir, pixels) {
  console.log('-- orbit: a mouse drag turns the camera, the light steps are kept');
  const c = await page.evaluate(() => { const r = window.polylight.view.canvas.getBoundingClientRect(); return { x: r.left, y: r.top, w: r.width, h: r.height }; });
  const at = (f) => ({ x: Math.round(c.x + f[0] * c.w), y: Math.round(c.y + f[1] * c.h) });
  const [from, to] = [at(ORBIT_FROM), at(ORBIT_TO)];
  const before = await page.evaluate(() => ({ frames: window.polylight.state.frames, sent: window.__sent.length, v: window.polylight.lightVertices(), cam: window.polylight.view.cameraDesc(1, 1) }));
  await page.mouse.move(from.x, from.y);
  const under = await page.evaluate(([x, y]) => ({ id: document.elementFromPoint(x, y).id, axis: window.polylight.gizmo.axis }), [from.x, from.y]);
  check(under.id === 'view' && under.axis === null, `the orbit starts at (${from.x}, ${from.y}) on the canvas, off the gizmo (element #${under.id}, gizmo axis ${under.axis})`);
  await page.mouse.down();
  await page.mouse.move(to.x, to.y, { steps: 8 });
  await page.mouse.up();
  await settle(page, before.frames);
  await page.screenshot({ path: path.join(out, 'orbit.png') });
  const after = await page.evaluate((k) => ({ sent: window.__sent.slice(k), v: window.polylight.lightVertices(), cam: window.polylight.view.cameraDesc(1, 1), stats: window.polylight.state.lastStats }), before.sent);
  const updates = after.sent.filter((msg) => msg.type === 'update');
  check(updates.length > 0 && updates.every((msg) => msg.camera && !msg.lights), `${updates.length} camera updates sent during the orbit, none with a light`);
  const moved = Math.hypot(...after.cam.eye.map((x, k) => x - before.cam.eye[k]));
  check(moved > 0.1 && sameJson(after.cam.target, before.cam.target), `the eye moved ${moved.toFixed(3)} m about the unchanged target`);
  check(sameJson(after.v, before.v), 'the light did not move');
  const s = after.stats;
  check(s && s.light_points < s.points_shaded, `the settled frame ran ${s && s.light_points} light steps for ${s && s.points_shaded} points shaded (the rest kept)`);
  const canvas = await pixels();
  const scene = path.join(dir, 'orbit.toml');
  fs.writeFileSync(scene, withCamera(sceneToml(after.v), after.cam));
  fs.copyFileSync(path.join(dir, 'tiny.bspvt'), path.join(dir, 'orbit.bspvt'));
  const ref = render(scene, path.join(dir, 'render_orbit.png'));
  fs.copyFileSync(path.join(dir, 'render_orbit.png'), path.join(out, 'render_orbit.png'));
  const e = rmse(canvas, ref.rgb);
  check(e <= CANVAS_RMSE_TOLERANCE, `orbited camera: canvas vs polylight render RMSE ${e.toFixed(4)} ≤ ${CANVAS_RMSE_TOLERANCE}`);
}

/** Renders the two-light scene with light 1 at `vertices` (null: as in the file) at W × H. */
function renderTwoLights(dir, text, served, name, vertices) {
  const toml = path.join(dir, `${name}.toml`);
  fs.writeFileSync(toml, twoLightToml(text, 1, vertices));
  fs.copyFileSync(served.replace(/\.toml$/, '.bspvt'), toml.replace(/\.toml$/, '.bspvt'));
  const png = path.join(dir, `${name}.png`);
  const img = render(toml, png);
  fs.copyFileSync(png, path.join(out, `${name}.png`));
  return img;
}

/** Part two: both lights of scenes/blocker_two_lights.toml, a real gizmo drag of light 1, and a reconnect. */
async function twoLights(context, check, servers) {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'polylight-view-two-'));
  for (const f of ['blocker_floor.obj', 'blocker_square.obj']) fs.copyFileSync(path.join(root, 'scenes', f), path.join(dir, f));
  const text = fs.readFileSync(TWO_LIGHTS, 'utf8');
  // A copy of the scene file: the server writes its caches beside the scene, not into scenes/.
  const scene = path.join(dir, 'blocker_two_lights.toml');
  fs.writeFileSync(scene, text);
  const first = startServer(scene);
  servers.push(first.server);
  const url = await first.url;
  const port = Number(new URL(url).port);
  const page = await openRecordingPage(context, url, check);
  const pixels = async () => Uint8Array.from(await page.evaluate(() => window.polylight.pixels()));
  await page.waitForFunction(() => window.polylight && window.polylight.state.frames >= 2, null, { timeout: 120000 });
  await settle(page, 1);
  await page.screenshot({ path: path.join(out, 'two_lights.png') });

  // The page shows both lights and a picker for them.
  const hello = await page.evaluate(() => window.polylight.state.hello.lights);
  const shown = await page.evaluate(() => ({
    count: window.polylight.lightCount(),
    drawn: window.polylight.view.lights.filter((l) => l.root.visible && l.root.parent === window.polylight.view.scene).length,
    options: [...document.querySelectorAll('#light-pick option')].map((o) => o.textContent),
    visible: !document.getElementById('light-pick-row').hidden,
    enabled: !document.getElementById('light-pick').disabled,
  }));
  check(hello.length === 2 && shown.count === 2 && shown.drawn === 2, `the page keeps and draws both lights of hello (${shown.count} kept, ${shown.drawn} drawn)`);
  check(shown.visible && shown.enabled && sameJson(shown.options, ['Light 1', 'Light 2']), `the light picker is shown with ${JSON.stringify(shown.options)}`);
  const canvas0 = await pixels();
  const ref0 = renderTwoLights(dir, text, scene, 'render_two0', null);
  const e0 = rmse(canvas0, ref0.rgb);
  check(e0 <= CANVAS_RMSE_TOLERANCE, `two lights: canvas vs polylight render RMSE ${e0.toFixed(4)} ≤ ${CANVAS_RMSE_TOLERANCE}`);

  // Pick light 1 (the second) in the panel.
  await page.selectOption('#light-pick', '1');
  const picked = await page.evaluate(() => ({
    selected: window.polylight.selectedLight,
    attached: window.polylight.gizmo.object === window.polylight.view.lights[1].root,
    intensity: Number(document.getElementById('intensity').value),
    colour: document.getElementById('colour').value,
  }));
  check(picked.selected === 1 && picked.attached && picked.intensity === Math.max(...hello[1].radiance), `"Light 2" selects light 1 for the gizmo and the controls (intensity ${picked.intensity}, colour ${picked.colour})`);

  // Drag its gizmo's X arrow to the left with real mouse events.
  const before = await page.evaluate(() => ({ frames: window.polylight.state.frames, sent: window.__sent.length, v1: window.polylight.lightVertices(1), cam: window.polylight.view.cameraDesc(1, 1) }));
  const handle = await page.evaluate(() => window.polylight.gizmoHandle('X'));
  await page.mouse.move(handle.x, handle.y);
  const axis = await page.evaluate(() => window.polylight.gizmo.axis);
  check(axis === 'X', `the mouse at (${handle.x.toFixed(0)}, ${handle.y.toFixed(0)}) is on the gizmo's X arrow (hovered axis ${axis})`);
  if (axis === 'X') {
    await page.mouse.down();
    await page.mouse.move(handle.x - DRAG_PIXELS, handle.y, { steps: 10 });
    await page.mouse.up();
  } else {
    console.log('notice: no gizmo under the mouse; moving light 1 through the gizmo API instead');
    await page.evaluate((dx) => window.polylight.moveLight(dx, 0, 0), -LIGHT_SHIFT);
  }
  await settle(page, before.frames);
  await page.screenshot({ path: path.join(out, 'two_lights_dragged.png') });
  const after = await page.evaluate((k) => ({ sent: window.__sent.slice(k), v1: window.polylight.lightVertices(1), cam: window.polylight.view.cameraDesc(1, 1), errors: window.polylight.state.errors }), before.sent);
  const dx = after.v1[0][0] - before.v1[0][0];
  const yzKept = after.v1.every((p, k) => Math.abs(p[1] - before.v1[k][1]) < 1e-9 && Math.abs(p[2] - before.v1[k][2]) < 1e-9);
  check(dx < -0.05 && yzKept, `the drag moved light 1 by dx = ${dx.toFixed(3)} m (y and z kept)`);
  check(sameJson(after.cam, before.cam), 'the drag did not move the camera');

  // (a) Every update sent both lights: light 0 exactly as hello, light 1 moved with its own radiance.
  const updates = after.sent.filter((m) => m.type === 'update' && m.lights);
  check(updates.length > 0 && updates.every((m) => m.lights.length === 2), `${updates.length} light updates sent during the drag, each with ${[...new Set(updates.map((m) => m.lights.length))].join('/')} lights`);
  check(updates.every((m) => sameJson(m.lights[0], hello[0])), 'light 0 sent exactly as the server described it (vertices, radiance, two_sided)');
  check(updates.every((m) => sameJson(m.lights[1].radiance, hello[1].radiance) && m.lights[1].two_sided === hello[1].two_sided), `light 1 sent with its own radiance ${JSON.stringify(hello[1].radiance)} and two_sided = ${hello[1].two_sided}`);
  const last = updates[updates.length - 1];
  check(last && sameJson(last.lights[1].vertices, after.v1), 'the last update has light 1 where the page shows it');

  // (b) The settled canvas is `polylight render` of light 1 moved, light 0 unchanged.
  const canvas1 = await pixels();
  let changed = 0;
  for (let k = 0; k < W * H; k++) {
    if ([0, 1, 2].some((c) => Math.abs(canvas1[3 * k + c] - canvas0[3 * k + c]) > CHANGED_PIXEL_STEPS)) changed++;
  }
  check(changed > 0.01 * W * H, `dragging light 1 changed ${changed} pixels`);
  const ref1 = renderTwoLights(dir, text, scene, 'render_two1', after.v1);
  const e1 = rmse(canvas1, ref1.rgb);
  check(e1 <= CANVAS_RMSE_TOLERANCE, `light 1 moved: canvas vs polylight render RMSE ${e1.toFixed(4)} ≤ ${CANVAS_RMSE_TOLERANCE}`);
  // The move's own effect can be near CANVAS_RMSE_TOLERANCE, so also compare the changes: the
  // pixel-filter differences cancel, a move the server ignored would leave the whole render change.
  const renderChange = rmse(ref1.rgb, ref0.rgb);
  const dd = changeRmse(canvas0, canvas1, ref0.rgb, ref1.rgb);
  check(dd <= CHANGE_AGREEMENT * renderChange, `the canvas changed as the render did: RMSE of (canvas change − render change) ${dd.toFixed(4)} ≤ ${CHANGE_AGREEMENT} × the render's change ${renderChange.toFixed(4)}`);

  // Reconnect: stop the server, the HUD says so; restart it on the same port, the page re-sends its state.
  console.log('-- reconnect: the server stops and comes back on the same port');
  await stopServer(first.server);
  await page.waitForFunction(() => /reconnecting in/.test(document.getElementById('hud').textContent), null, { timeout: 15000 });
  const down = (await page.textContent('#hud')).split('\n')[0];
  check(/disconnected/.test(down), `the HUD says so: "${down}"`);
  await page.screenshot({ path: path.join(out, 'two_lights_disconnected.png') });
  await page.waitForTimeout(1500); // a few failed retries (backoff)
  const mark = await page.evaluate(() => ({ frames: window.polylight.state.frames, sent: window.__sent.length }));
  servers.push(await restartServer(scene, port));
  // The scene as loaded, then the page's state.
  await page.waitForFunction((f) => window.polylight.state.ready && window.polylight.state.frames >= f + 2, mark.frames, { timeout: 60000 });
  await settle(page, mark.frames + 1);
  await page.screenshot({ path: path.join(out, 'two_lights_reconnected.png') });
  const back = await page.evaluate((k) => ({ sent: window.__sent.slice(k), attempts: window.polylight.state.reconnects, hud: document.getElementById('hud').textContent, log: document.getElementById('log').textContent }), mark.sent);
  const resent = back.sent.find((m) => m.type === 'update' && m.lights && m.camera);
  check(!!resent && resent.lights.length === 2 && sameJson(resent.lights[0], hello[0]) && sameJson(resent.lights[1].vertices, after.v1) && resent.method === 'bspvt' && resent.order === 4, `after ${back.attempts} retries the page re-sent camera, both lights (light 1 moved), method and order in one update`);
  check(!/disconnected/.test(back.hud) && /light step/.test(back.hud), 'the HUD is back to the frame timings');
  const canvas2 = await pixels();
  const e2 = rmse(canvas2, ref1.rgb);
  check(e2 <= CANVAS_RMSE_TOLERANCE, `after the reconnect the view came back: canvas vs the moved render RMSE ${e2.toFixed(4)} ≤ ${CANVAS_RMSE_TOLERANCE}`);
  const errors = await page.evaluate(() => window.polylight.state.errors);
  check(errors.length === 0, `no error messages (${errors.join('; ')})`);
  await page.close();

  // The header version check: a page that receives a mesh of binary version 2 says so and stops.
  console.log('-- binary version check: the mesh header claims version 2');
  const bad = await context.newPage();
  bad.on('pageerror', (e) => check(false, `page error: ${e}`));
  await bad.addInitScript(() => {
    const desc = Object.getOwnPropertyDescriptor(WebSocket.prototype, 'onmessage');
    Object.defineProperty(WebSocket.prototype, 'onmessage', {
      get() { return desc.get.call(this); },
      set(handler) {
        desc.set.call(this, (e) => {
          if (e.data instanceof ArrayBuffer && String.fromCharCode(...new Uint8Array(e.data, 0, 4)) === 'PLVM') {
            const copy = e.data.slice(0);
            new DataView(copy).setUint32(4, 2, true);
            return handler.call(this, { data: copy });
          }
          return handler.call(this, e);
        });
      },
    });
  });
  await bad.goto(`${url}?width=${W}&height=${H}&aa=0`);
  await bad.waitForFunction(() => window.polylight && window.polylight.state.errors.length > 0, null, { timeout: 30000 });
  await bad.waitForTimeout(1500);
  const v = await bad.evaluate(() => ({ errors: window.polylight.state.errors, status: window.polylight.state.status, frames: window.polylight.state.frames, retries: window.polylight.state.reconnects, log: document.getElementById('log').textContent }));
  await bad.screenshot({ path: path.join(out, 'version_mismatch.png') });
  await bad.locator('#log').screenshot({ path: path.join(out, 'version_mismatch_log.png') });
  check(v.errors.length === 1 && /version 2/.test(v.errors[0]) && /version 1/.test(v.errors[0]) && v.log.includes(v.errors[0]), `the page shows "${v.errors[0]}"`);
  check(/^stopped/.test(v.status) && v.frames === 0 && v.retries === 0, `and stops: no frame drawn, no retries (HUD "${(v.status || '').slice(0, 40)}…")`);
  await bad.close();
}

async function main() {
  let failed = false;
  const check = (ok, what) => { console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`); if (!ok) failed = true; };
  pureGeometry(check);
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'polylight-view-test-'));
  for (const f of ['blocker_floor.obj', 'blocker_square.obj']) fs.copyFileSync(path.join(root, 'scenes', f), path.join(dir, f));
  const light0 = [[-0.5, 1.5, -0.5], [0.5, 1.5, -0.5], [0.5, 1.5, 0.5], [-0.5, 1.5, 0.5]];
  const scene = path.join(dir, 'tiny.toml');
  fs.writeFileSync(scene, sceneToml(light0));

  const { server, url: served } = startServer(scene);
  const servers = [server];
  let context;
  try {
    const url = await served;
    const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'polylight-chromium-'));
    context = await chromium.launchPersistentContext(profile, {
      executablePath: chromiumPath,
      headless: true,
      viewport: { width: W + 300, height: H + 40 },
      args: ['--headless', '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run'],
    });
    const page = context.pages()[0] || (await context.newPage());
    page.on('console', (m) => { if (m.type() === 'error') console.log(`page: ${m.text()}`); });
    page.on('pageerror', (e) => { console.log(`page error: ${e}`); failed = true; });
    await recordSent(page);
    await page.goto(`${url}?width=${W}&height=${H}&aa=0`);
    // Frame 1: the scene as loaded; frame 2: the page's own camera (the same view).
    await page.waitForFunction(() => window.polylight && window.polylight.state.frames >= 2, null, { timeout: 120000 });
    await page.waitForTimeout(300);
    await page.screenshot({ path: path.join(out, 'page.png') });
    const pixels = async () => Uint8Array.from(await page.evaluate(() => window.polylight.pixels()));
    const canvas0 = await pixels();
    const ref0 = render(scene, path.join(dir, 'render0.png'));
    fs.copyFileSync(path.join(dir, 'render0.png'), path.join(out, 'render0.png'));
    const e0 = rmse(canvas0, ref0.rgb);
    check(ref0.width === W && ref0.height === H, `polylight render is ${ref0.width}×${ref0.height}`);
    check(e0 <= CANVAS_RMSE_TOLERANCE, `canvas vs polylight render: tone-mapped RMSE ${e0.toFixed(4)} ≤ CANVAS_RMSE_TOLERANCE = ${CANVAS_RMSE_TOLERANCE}`);
    const hud = await page.textContent('#hud');
    check(/light step\s+[\d.]+ ms/.test(hud) && /shaded\s+\d+ vertices/.test(hud), 'the HUD shows light step and shaded vertices');

    // Move the light (the gizmo's object, as a drag does) and wait for its frame.
    const frames = await page.evaluate(() => window.polylight.state.frames);
    const moved = await page.evaluate((dx) => { window.polylight.moveLight(dx, 0, 0); return window.polylight.lightVertices(); }, LIGHT_SHIFT);
    await page.waitForFunction((f) => window.polylight.state.frames > f, frames, { timeout: 60000 });
    await page.waitForTimeout(300);
    await page.screenshot({ path: path.join(out, 'page_moved.png') });
    const canvas1 = await pixels();
    let changed = 0;
    for (let k = 0; k < W * H; k++) {
      if ([0, 1, 2].some((c) => Math.abs(canvas1[3 * k + c] - canvas0[3 * k + c]) > CHANGED_PIXEL_STEPS)) changed++;
    }
    const [s0, s1] = [shadowCentroid(canvas0), shadowCentroid(canvas1)];
    check(changed > 0.02 * W * H, `moving the light changed ${changed} pixels`);
    check(s0.n > 50 && s1.n > 50 && s1.x < s0.x - 5, `the shadow moved from x = ${s0.x.toFixed(1)} to ${s1.x.toFixed(1)} (light moved +x)`);
    const scene1 = path.join(dir, 'moved.toml');
    fs.writeFileSync(scene1, sceneToml(moved));
    // The visibility cache is keyed by geometry and settings, not by the light.
    fs.copyFileSync(scene.replace(/\.toml$/, '.bspvt'), scene1.replace(/\.toml$/, '.bspvt'));
    const ref1 = render(scene1, path.join(dir, 'render1.png'));
    fs.copyFileSync(path.join(dir, 'render1.png'), path.join(out, 'render1.png'));
    const e1 = rmse(canvas1, ref1.rgb);
    check(e1 <= CANVAS_RMSE_TOLERANCE, `moved light: canvas vs polylight render RMSE ${e1.toFixed(4)} ≤ ${CANVAS_RMSE_TOLERANCE}`);

    // Check against ground truth: the reference of the current view (½ of the canvas), its heatmap and RMSE.
    await page.selectOption('#ref-spp', '16');
    await page.click('#ref-start');
    await page.waitForFunction(() => { const r = window.polylight.state.reference; return r && r.final && document.getElementById('ref-heatmap').naturalWidth > 0; }, null, { timeout: 120000 });
    await page.waitForTimeout(300);
    const ref = await page.evaluate(() => ({ r: window.polylight.state.reference, w: document.getElementById('ref-image').naturalWidth }));
    await page.locator('#ref-images').screenshot({ path: path.join(out, 'panel_reference.png') });
    check(ref.w === W / 2 && ref.r.width === W / 2, `reference image ${ref.w} px wide (the ½-resolution view)`);
    check(ref.r.rmse_tone_mapped > 0 && ref.r.rmse_tone_mapped < 0.1, `SH vs reference (16 spp): tone-mapped RMSE ${ref.r.rmse_tone_mapped.toFixed(4)}`);

    // Click a floor point: its vertex's cube map arrives.
    const box = await page.locator('#view').boundingBox();
    await page.mouse.click(box.x + W / 2, box.y + 0.8 * H);
    await page.waitForFunction(() => window.polylight.state.vertex && document.getElementById('vertex-image').naturalWidth > 0, null, { timeout: 30000 });
    await page.locator('#vertex-figure').screenshot({ path: path.join(out, 'vertex_cubemap.png') });
    const vtx = await page.evaluate(() => ({ v: window.polylight.state.vertex, w: document.getElementById('vertex-image').naturalWidth }));
    check(vtx.w === 4 * vtx.v.face_pixels && Math.abs(vtx.v.position[1]) < 1e-6, `clicking the floor shows vertex ${vtx.v.index}'s cube map (${vtx.w} px wide)`);

    await shiftDrag(page, check, dir, pixels, ref1);
    await orbitDrag(page, check, dir, pixels);
    const errors = await page.evaluate(() => window.polylight.state.errors);
    check(errors.length === 0, `no error messages (${errors.join('; ')})`);
    await page.close();
    await stopServer(server);

    console.log('-- two lights: scenes/blocker_two_lights.toml');
    await twoLights(context, check, servers);
  } finally {
    if (context) await context.close();
    for (const s of servers) await stopServer(s);
  }
  console.log(failed ? 'browser test FAILED' : `browser test passed (screenshots in ${out})`);
  process.exit(failed ? 1 : 0);
}

main().catch((e) => { console.error(e); process.exit(1); });
