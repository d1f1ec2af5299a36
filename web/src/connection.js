// The page's one WebSocket to `polylight view` (`GET /ws`), reopened with
// exponential backoff when it closes unexpectedly.

/** First retry delay after an unexpected close (ms). */
export const RECONNECT_MIN_MS = 500;

/** Longest retry delay (ms): the delay doubles up to this, then stays. */
export const RECONNECT_MAX_MS = 8000;

/**
 * The delay before retry number `attempt` (0-based): 0.5 s, 1 s, 2 s, 4 s, 8 s, 8 s, …
 * @param {number} attempt retries already made since the last good connection
 * @returns {number} milliseconds
 */
export function backoffDelay(attempt) {
  return Math.min(RECONNECT_MIN_MS * 2 ** attempt, RECONNECT_MAX_MS);
}

/**
 * The WebSocket URL of the page's server (same host, `ws:` or `wss:`).
 * @param {Location} loc
 * @returns {string}
 */
export function socketUrl(loc) {
  return `${loc.protocol === 'https:' ? 'wss' : 'ws'}://${loc.host}/ws`;
}

/** A WebSocket that reconnects. Handlers: `open()`, `text(string)`,
 *  `binary(ArrayBuffer)`, `close({code, reason})` and `retry({delay, attempt})`
 *  (a retry is scheduled in `delay` ms). */
export class Connection {
  /**
   * @param {string} url
   * @param {{open?: Function, text?: Function, binary?: Function, close?: Function, retry?: Function}} on
   */
  constructor(url, on) {
    this.url = url;
    this.on = on;
    this.ws = null;
    this.attempt = 0;
    this.timer = null;
    this.stopped = false;
    /** Sockets opened so far (1 after the first connection). */
    this.opened = 0;
  }

  /** Opens the socket (again). */
  open() {
    if (this.stopped) return;
    clearTimeout(this.timer);
    this.timer = null;
    const ws = new WebSocket(this.url);
    ws.binaryType = 'arraybuffer';
    ws.onopen = () => {
      this.opened += 1;
      this.on.open?.();
    };
    ws.onmessage = (e) => (typeof e.data === 'string' ? this.on.text?.(e.data) : this.on.binary?.(e.data));
    ws.onclose = (e) => this.closed(ws, e);
    this.ws = ws;
  }

  closed(ws, e) {
    if (ws !== this.ws) return;
    this.ws = null;
    this.on.close?.({ code: e.code, reason: e.reason, stopped: this.stopped });
    if (this.stopped) return;
    const delay = backoffDelay(this.attempt);
    this.attempt += 1;
    this.on.retry?.({ delay, attempt: this.attempt });
    this.timer = setTimeout(() => this.open(), delay);
  }

  /** Resets the backoff: call when the server has answered properly (`hello`). */
  healthy() {
    this.attempt = 0;
  }

  /** @returns {boolean} whether the socket is open */
  isOpen() {
    return this.ws !== null && this.ws.readyState === WebSocket.OPEN;
  }

  /**
   * Sends a text message if the socket is open.
   * @param {string} text
   * @returns {boolean} whether it was sent
   */
  send(text) {
    if (!this.isOpen()) return false;
    this.ws.send(text);
    return true;
  }

  /** Closes the socket for good (no retries), e.g. on a protocol version mismatch. */
  stop() {
    this.stopped = true;
    clearTimeout(this.timer);
    if (this.ws) this.ws.close(1000);
  }
}
