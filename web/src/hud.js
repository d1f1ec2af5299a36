// The HUD: frame timings, the preparation progress bar, the connection
// status and a bounded list of the latest errors and notices.

/** Messages (errors and notices) the page keeps and shows; older ones are dropped. */
export const MAX_LOG_ENTRIES = 5;

/** Frames counted for the rate: those of the last this many milliseconds. */
export const RATE_WINDOW_MS = 1000;

const fmt = (v) => (v === null || v === undefined ? '—' : v.toFixed(1));

/**
 * The HUD's lines for a frame's stats.
 * @param {object|null} s the `stats` message with the page's `round_trip_ms` and `transfer_ms`
 * @param {number} rate frames in the last second
 * @returns {string[]}
 */
export function statsLines(s, rate) {
  if (!s) return ['waiting for the first frame…'];
  return [
    `${s.method} n=${s.order}  frame ${s.frame}`,
    `light step   ${fmt(s.light_ms)} ms`,
    `view step    ${fmt(s.view_ms)} ms  (points to shade ${fmt(s.primary_ms)} ms)`,
    `transfer     ${fmt(s.transfer_ms)} ms  (round trip ${fmt(s.round_trip_ms)} ms)`,
    `shaded       ${s.points_shaded} vertices (${s.light_points} light steps)`,
    `updates/s    ${rate}`,
  ];
}

/** Send times of the updates no frame has answered yet, matched to frames by
 *  the server's `merged_updates` (a frame answers that many updates, in order). */
export class RoundTrips {
  constructor() {
    this.pending = [];
  }

  /**
   * Records an update sent at `now`.
   * @param {number} now `performance.now()`
   */
  sent(now) {
    this.pending.push(now);
    if (this.pending.length > 1000) this.pending.shift();
  }

  /**
   * Takes the updates a frame answers.
   * @param {number} merged the frame's `merged_updates`
   * @param {number} now arrival of the frame
   * @returns {number|null} ms since the newest of them was sent (null when the frame answers none known)
   */
  frame(merged, now) {
    const taken = this.pending.splice(0, Math.max(0, merged || 0));
    return taken.length ? now - taken[taken.length - 1] : null;
  }

  /** Forgets every pending update (one may have been refused, or the connection closed). */
  reset() {
    this.pending = [];
  }
}

/** The HUD of the page (elements `#hud`, `#progress…`, `#log`). */
export class Hud {
  /**
   * @param {(id: string) => HTMLElement} $ element by id
   */
  constructor($) {
    this.$ = $;
    this.stats = null;
    this.frameTimes = [];
    this.status = 'connecting…';
    /** @type {{kind: 'error'|'notice', text: string, at: Date}[]} the latest {@link MAX_LOG_ENTRIES} */
    this.entries = [];
    /** The latest errors' texts (at most {@link MAX_LOG_ENTRIES}) and how many there were in all. */
    this.errors = [];
    this.errorCount = 0;
  }

  /**
   * Adds an error or notice to the list (the oldest beyond {@link MAX_LOG_ENTRIES} is dropped).
   * @param {string} text
   * @param {'error'|'notice'} [kind]
   */
  log(text, kind = 'error') {
    this.entries.push({ kind, text, at: new Date() });
    if (this.entries.length > MAX_LOG_ENTRIES) this.entries.splice(0, this.entries.length - MAX_LOG_ENTRIES);
    if (kind === 'error') {
      this.errorCount += 1;
      this.errors.push(text);
      if (this.errors.length > MAX_LOG_ENTRIES) this.errors.splice(0, this.errors.length - MAX_LOG_ENTRIES);
    }
    this.renderLog();
  }

  /** Redraws the list (newest first). */
  renderLog() {
    const box = this.$('log');
    box.replaceChildren(...this.entries.slice().reverse().map((e) => {
      const div = document.createElement('div');
      div.className = e.kind;
      div.textContent = `${e.at.toLocaleTimeString()} ${e.text}`;
      return div;
    }));
  }

  /**
   * Sets the connection line (shown above the timings; null when connected).
   * @param {string|null} text
   */
  setStatus(text) {
    this.status = text;
    this.render();
  }

  /**
   * Records a frame's stats and its arrival for the rate.
   * @param {object} stats
   * @param {number} now `performance.now()`
   */
  frame(stats, now) {
    this.stats = stats;
    this.frameTimes.push(now);
    while (this.frameTimes.length && this.frameTimes[0] < now - RATE_WINDOW_MS) this.frameTimes.shift();
  }

  /** Redraws the HUD text. */
  render() {
    const lines = statsLines(this.stats, this.frameTimes.length);
    this.$('hud').textContent = (this.status ? [this.status, ...(this.stats ? lines : [])] : lines).join('\n');
  }

  /**
   * Shows a `progress` message of the server's preparation.
   * @param {{stage: string, done: number, total: number, elapsed_s: number, eta_s: number|null}} p
   */
  showProgress(p) {
    const $ = this.$;
    $('progress').hidden = false;
    $('progress-stage').textContent = p.stage;
    const frac = p.total > 0 ? p.done / p.total : 0;
    $('progress-fill').style.width = `${(100 * frac).toFixed(1)}%`;
    const eta = p.eta_s === null ? '' : `, about ${Math.ceil(p.eta_s)} s left`;
    $('progress-text').textContent = p.total > 0 ? `${p.done} / ${p.total} (${p.elapsed_s.toFixed(0)} s${eta})` : `${p.elapsed_s.toFixed(0)} s`;
  }

  /** Hides the progress bar (the scene is ready). */
  hideProgress() {
    this.$('progress').hidden = true;
  }

  /**
   * Shows that the preparation failed.
   * @param {string} message
   */
  showFailed(message) {
    this.$('progress').hidden = false;
    this.$('progress-stage').textContent = `failed: ${message}`;
    this.log(message);
  }
}
