// WS /api/stream with reconnection: exponential backoff with jitter, and a watchdog that treats a
// silent socket as a dropped one (a stalled server must turn the indicator red too).

import { streamUrl } from "./api.js";

const BACKOFF_MIN_MS = 250;
const BACKOFF_MAX_MS = 5000;
const WATCHDOG_MS = 250;

export class StateStream {
  /**
   * @param {number} hz       rate asked of the server
   * @param {(snapshot: object) => void} onSnapshot
   * @param {(up: boolean, detail: string) => void} onConnection
   * @param {(reply: object) => void} onReply  answers to our own messages ({"type": "ack" | "error"})
   */
  constructor(hz, onSnapshot, onConnection, onReply = () => {}) {
    this.hz = hz;
    this.onSnapshot = onSnapshot;
    this.onConnection = onConnection;
    this.onReply = onReply;
    this.staleMs = Math.max(1000, 10_000 / hz);
    this.ws = null;
    this.up = false;
    this.attempt = 0;
    this.lastMessageAt = 0;
    this.messages = 0;
    this.retryTimer = 0;
    this.watchdog = setInterval(() => this.checkStale(), WATCHDOG_MS);
  }

  start() {
    clearTimeout(this.retryTimer);
    let ws;
    try {
      ws = new WebSocket(streamUrl(this.hz));
    } catch (e) {
      this.scheduleRetry(`could not open the stream (${e.message})`);
      return;
    }
    this.ws = ws;
    ws.onopen = () => { this.lastMessageAt = performance.now(); };
    ws.onmessage = (ev) => {
      let snap;
      try { snap = JSON.parse(ev.data); } catch { return; }
      this.lastMessageAt = performance.now();
      if (snap.type) { this.onReply(snap); return; } // states carry no "type"
      this.messages++;
      if (!this.up) {
        this.up = true;
        this.attempt = 0;
        this.onConnection(true, "Live");
      }
      this.onSnapshot(snap);
    };
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      const why = ev.code === 1000 ? "stream closed" : `stream lost (code ${ev.code})`;
      this.scheduleRetry(why);
    };
    ws.onerror = () => { /* onclose follows and handles it */ };
  }

  /** Send a command over the socket (jogs ride here: the server stops them if the socket closes). */
  send(message) {
    const ws = this.ws;
    if (!this.up || !ws || ws.readyState !== WebSocket.OPEN) return false;
    ws.send(JSON.stringify(message));
    return true;
  }

  checkStale() {
    const now = performance.now();
    const starved = now - (this.lastCheckAt ?? now) > 4 * WATCHDOG_MS;
    this.lastCheckAt = now;
    // If this page itself was blocked, queued messages have not been read yet: judge next time.
    if (starved) return;
    if (this.up && now - this.lastMessageAt > this.staleMs) {
      const ws = this.ws;
      this.ws = null;
      if (ws) { ws.onclose = null; ws.onmessage = null; ws.close(); }
      this.scheduleRetry("no data from the server");
    }
  }

  scheduleRetry(why) {
    const wasUp = this.up;
    this.up = false;
    const base = Math.min(BACKOFF_MAX_MS, BACKOFF_MIN_MS * 2 ** this.attempt);
    const delay = base * (0.75 + 0.5 * Math.random());
    this.attempt++;
    this.onConnection(false, `Disconnected: ${why}; retrying in ${(delay / 1000).toFixed(1)} s`, wasUp);
    clearTimeout(this.retryTimer);
    this.retryTimer = setTimeout(() => this.start(), delay);
  }
}
