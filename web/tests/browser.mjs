// Browser test of `polylight view` (plain node; run by scripts/test_view.sh):
// starts the release server on a tiny blocker scene on an ephemeral port,
// opens the page in headless Debian Chromium (playwright-core, SwiftShader
// WebGL), waits for the first frames, compares the canvas with the PNG of
// `polylight render` of the same view, moves the light through the gizmo
// API and checks that the shadow moves the other way (and matches the
// render of the moved light). Screenshots go to $OUT (default
// out/test_view).
//
// Usage: node web/tests/browser.mjs   (from the repository root or web/)

import { chromium } from 'playwright-core';
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';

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

function render(scene, png) {
  execFileSync(bin, ['render', scene, '--method', 'bspvt', '--order', '4', '-q', '-o', png.replace(/\.png$/, '.exr')], { stdio: ['ignore', 'ignore', 'inherit'] });
  return readPng(png);
}

async function main() {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'polylight-view-test-'));
  for (const f of ['blocker_floor.obj', 'blocker_square.obj']) fs.copyFileSync(path.join(root, 'scenes', f), path.join(dir, f));
  const light0 = [[-0.5, 1.5, -0.5], [0.5, 1.5, -0.5], [0.5, 1.5, 0.5], [-0.5, 1.5, 0.5]];
  const scene = path.join(dir, 'tiny.toml');
  fs.writeFileSync(scene, sceneToml(light0));

  const server = spawn(bin, ['view', scene, '--port', '0', '--no-open', '--orders', '4', '--resolution', '8', '--web-dir', path.join(root, 'web/dist'), '-q'], { stdio: ['ignore', 'pipe', 'inherit'] });
  let failed = false;
  const check = (ok, what) => { console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`); if (!ok) failed = true; };
  let context;
  try {
    const url = await new Promise((resolve, reject) => {
      let text = '';
      server.stdout.on('data', (d) => { text += d; const m = text.match(/http:\/\/\S+/); if (m) resolve(m[0]); });
      server.on('exit', (c) => reject(new Error(`server exited with ${c}`)));
      setTimeout(() => reject(new Error('no URL from the server in 60 s')), 60000);
    });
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
    const errors = await page.evaluate(() => window.polylight.state.errors);
    check(errors.length === 0, `no error messages (${errors.join('; ')})`);
  } finally {
    if (context) await context.close();
    server.kill('SIGINT');
  }
  console.log(failed ? 'browser test FAILED' : `browser test passed (screenshots in ${out})`);
  process.exit(failed ? 1 : 0);
}

main().catch((e) => { console.error(e); process.exit(1); });
