// The control panel (`#panel`): the light picker and the selected light's
// shape, colour, intensity and two-sidedness, gizmo mode, method, order,
// materials, exposure, shading resolution, screenshot, the ground-truth check
// and the clicked vertex's cube map. It only reads and shows values; what a
// change does is the handlers' business (main.js).

import { hexToLinear, linearToHex } from './tonemap.js';

/**
 * The colour picker's value and the intensity of a linear radiance: the
 * colour is the radiance over its largest channel, sRGB-encoded.
 * @param {number[]} radiance linear RGB
 * @returns {{hex: string, intensity: number}}
 */
export function radianceToColour(radiance) {
  const m = Math.max(...radiance);
  if (!(m > 0)) return { hex: '#ffffff', intensity: 0 };
  return { hex: linearToHex(radiance.map((r) => r / m)), intensity: m };
}

/**
 * The linear radiance of a colour picker value and an intensity.
 * @param {string} hex `#rrggbb` (sRGB)
 * @param {number} intensity
 * @returns {number[]} linear RGB
 */
export function colourToRadiance(hex, intensity) {
  return hexToLinear(hex).map((c) => c * intensity);
}

/**
 * Fills a `<select>` with values, selecting `value` (or the first).
 * @param {HTMLSelectElement} sel
 * @param {Array<string|number>} values
 * @param {string|number} value
 * @param {(v: string|number) => string} [label]
 */
export function fillSelect(sel, values, value, label = String) {
  sel.replaceChildren(...values.map((v) => new Option(label(v), String(v), false, String(v) === String(value))));
}

const MODE_KEYS = { w: 'translate', e: 'rotate', r: 'scale' };

/** The panel's controls and their events. */
export class Panels {
  /**
   * @param {(id: string) => HTMLElement} $ element by id
   * @param {object} on handlers: `lightPick(i)`, `shape(kind, custom)`, `colour(hex)`, `intensity(v)`,
   *   `twoSided(b)`, `mode(m)`, `method(m)`, `order(n)`, `material(slot, choice)`, `exposure(v)`,
   *   `viewScale()`, `screenshot()`, `referenceStart(spp)`, `referenceCancel()`
   */
  constructor($, on) {
    this.$ = $;
    this.on = on;
    this.materialSelects = new Map();
    this.bind();
  }

  bind() {
    const { $, on } = this;
    $('light-pick').addEventListener('change', () => on.lightPick(Number($('light-pick').value)));
    const shape = () => {
      $('custom-row').hidden = $('shape').value !== 'custom';
      on.shape($('shape').value, $('custom').value);
    };
    $('shape').addEventListener('change', shape);
    $('custom').addEventListener('change', shape);
    $('colour').addEventListener('input', () => on.colour($('colour').value));
    $('intensity').addEventListener('input', () => on.intensity(Math.max(0, Number($('intensity').value) || 0)));
    $('two-sided').addEventListener('input', () => on.twoSided($('two-sided').checked));
    for (const b of document.querySelectorAll('button.mode')) b.addEventListener('click', () => this.setMode(b.dataset.mode));
    window.addEventListener('keydown', (e) => {
      if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
      const mode = MODE_KEYS[e.key];
      if (mode) this.setMode(mode);
    });
    $('method').addEventListener('change', () => on.method($('method').value));
    $('order').addEventListener('change', () => on.order(Number($('order').value)));
    $('view-scale').addEventListener('change', () => on.viewScale());
    $('exposure').addEventListener('input', () => {
      const v = Number($('exposure').value);
      $('exposure-value').textContent = v.toFixed(1);
      on.exposure(v);
    });
    $('screenshot').addEventListener('click', () => on.screenshot());
    $('ref-start').addEventListener('click', () => on.referenceStart(Number($('ref-spp').value)));
    $('ref-cancel').addEventListener('click', () => on.referenceCancel());
  }

  /**
   * Sets the gizmo mode buttons and tells the handler.
   * @param {'translate'|'rotate'|'scale'} mode
   */
  setMode(mode) {
    for (const b of document.querySelectorAll('button.mode')) b.classList.toggle('active', b.dataset.mode === mode);
    this.on.mode(mode);
  }

  /**
   * Fills method, order and material choices from `hello`, keeping the
   * page's earlier choices where the server still offers them (a reconnect).
   * @param {object} h the `hello` message
   * @param {{method?: string, order?: number, materials?: Object<string, string>}} [keep]
   */
  showHello(h, keep = {}) {
    const $ = this.$;
    const pick = (values, v, dflt) => (v !== undefined && values.map(String).includes(String(v)) ? v : dflt);
    fillSelect($('method'), h.methods, pick(h.methods, keep.method, h.method));
    fillSelect($('order'), h.orders, pick(h.orders, keep.order, h.order));
    const box = $('materials');
    box.replaceChildren();
    this.materialSelects.clear();
    for (const m of h.materials) {
      const label = document.createElement('label');
      label.textContent = `material ${m.name} `;
      label.title = m.note;
      const sel = document.createElement('select');
      fillSelect(sel, h.material_choices, pick(h.material_choices, keep.materials?.[m.name], m.choice));
      sel.addEventListener('change', () => this.on.material(m.name, sel.value));
      label.append(sel);
      box.append(label);
      this.materialSelects.set(m.name, { sel, scene: m.choice });
    }
  }

  /**
   * The shading choices: method, order and every material slot's choice.
   * @returns {{method: string, order: number, materials: Object<string, string>}}
   */
  settings() {
    const materials = {};
    for (const [name, { sel }] of this.materialSelects) materials[name] = sel.value;
    return { method: this.$('method').value, order: Number(this.$('order').value), materials };
  }

  /**
   * The material slots whose choice is not the scene's, as an update's `materials`.
   * @returns {Object<string, string>|undefined} undefined when every slot is at the scene's choice
   */
  changedMaterials() {
    const out = {};
    for (const [name, { sel, scene }] of this.materialSelects) if (sel.value !== scene) out[name] = sel.value;
    return Object.keys(out).length ? out : undefined;
  }

  /** @returns {number} the shading resolution (fraction of the canvas) */
  viewScale() {
    return Number(this.$('view-scale').value);
  }

  /**
   * Shows the light picker: "Light 1 … Light n", hidden when there is one light.
   * @param {number} count lights
   * @param {number} selected index
   */
  showLightPicker(count, selected) {
    const sel = this.$('light-pick');
    fillSelect(sel, Array.from({ length: count }, (_, k) => k), selected, (k) => `Light ${k + 1}`);
    sel.disabled = count < 2;
    this.$('light-pick-row').hidden = count < 2;
  }

  /**
   * Shows a light's shape, colour, intensity and two-sidedness in the controls.
   * @param {import('./scene.js').SceneLight} light
   */
  showLight(light) {
    const $ = this.$;
    $('light-pick').value = String(light.index);
    $('shape').value = light.shapeKind;
    if (light.custom !== null) $('custom').value = light.custom;
    $('custom-row').hidden = light.shapeKind !== 'custom';
    const { hex, intensity } = radianceToColour(light.radiance);
    $('colour').value = hex;
    $('intensity').value = String(Number(intensity.toPrecision(6)));
    $('two-sided').checked = light.twoSided;
  }

  /** @returns {{hex: string, intensity: number}} the colour controls */
  colour() {
    return { hex: this.$('colour').value, intensity: Math.max(0, Number(this.$('intensity').value) || 0) };
  }

  /**
   * Shows a `reference_progress` message.
   * @param {{done: number, total: number, elapsed_s: number, eta_s: number|null}} p
   */
  showReferenceProgress(p) {
    const $ = this.$;
    $('ref-fill').style.width = `${((100 * p.done) / Math.max(p.total, 1)).toFixed(1)}%`;
    const eta = p.eta_s === null ? '' : `, ${Math.ceil(p.eta_s)} s left`;
    $('ref-status').textContent = `rendering the reference: ${p.elapsed_s.toFixed(0)} s${eta}`;
  }

  /** Marks a reference as requested (start disabled, cancel enabled). */
  referenceStarted() {
    const $ = this.$;
    $('ref-start').disabled = true;
    $('ref-cancel').disabled = false;
    $('ref-fill').style.width = '0';
    $('ref-status').textContent = 'waiting for the current frame…';
  }

  /**
   * Shows a `reference` message (one pass's metrics).
   * @param {object} m
   */
  showReference(m) {
    const $ = this.$;
    $('ref-images').hidden = false;
    $('ref-status').textContent = `${m.pass_spp}/${m.spp} spp (${m.width}×${m.height}): RMSE ${m.rmse.toExponential(3)}, tone-mapped ${m.rmse_tone_mapped.toExponential(3)}, heatmap white = ${m.heatmap_scale.toExponential(2)}` + (m.final ? '' : ' …');
  }

  /**
   * Ends the reference controls' run.
   * @param {{cancelled: boolean}} m the `reference_done` message, or `{cancelled: true}` when the connection closed
   * @param {string} [why] appended to the status
   */
  referenceDone(m, why = 'cancelled') {
    const $ = this.$;
    $('ref-start').disabled = false;
    $('ref-cancel').disabled = true;
    if (m.cancelled) $('ref-status').textContent += ` (${why})`;
    else $('ref-fill').style.width = '100%';
  }

  /**
   * Shows a decoded `PLVR` image.
   * @param {{kind: 'reference'|'heatmap'|'vertex', png: Uint8Array}} img
   */
  showImage(img) {
    const el = this.$({ reference: 'ref-image', heatmap: 'ref-heatmap', vertex: 'vertex-image' }[img.kind]);
    if (img.kind === 'vertex') this.$('vertex-figure').hidden = false;
    if (el.src) URL.revokeObjectURL(el.src);
    el.src = URL.createObjectURL(new Blob([img.png], { type: 'image/png' }));
  }

  /**
   * Shows a `vertex` message (the clicked shading point).
   * @param {{index: number, position: number[], normal: number[], resolution: number}} m
   */
  showVertex(m) {
    const f = (v) => v.map((x) => x.toFixed(3)).join(', ');
    this.$('vertex-info').textContent = `vertex ${m.index} at (${f(m.position)}), normal (${f(m.normal)}); R = ${m.resolution}`;
  }
}
