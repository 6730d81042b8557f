// Hold-to-run jogging. While a button or key is held the jog is renewed every RENEW_MS over the
// stream's WebSocket ({"type": "jog", ...the POST /api/jog body}). The server stops the arm by
// itself 250 ms after the last renewal, and at once if the socket closes, so a crashed tab cannot
// leave it moving. Release, pointer leaving the button, pointer cancel, window blur, the tab going
// hidden and a lost stream all stop it at once ({"type": "stop"}, or POST /api/stop without the
// socket). One socket keeps jog and stop in order, which separate HTTP requests would not.

import { api } from "./api.js";
import { $, $$ } from "./dom.js";

const RENEW_MS = 100;

// Physical keys (KeyboardEvent.code), so the layout of the keyboard does not matter.
const KEYS = {
  ArrowLeft: { mode: "cartesian", axis: "x", direction: -1 },
  ArrowRight: { mode: "cartesian", axis: "x", direction: 1 },
  ArrowDown: { mode: "cartesian", axis: "y", direction: -1 },
  ArrowUp: { mode: "cartesian", axis: "y", direction: 1 },
  PageDown: { mode: "cartesian", axis: "z", direction: -1 },
  PageUp: { mode: "cartesian", axis: "z", direction: 1 },
  KeyA: { mode: "joint", joint: 1, direction: -1 },
  KeyQ: { mode: "joint", joint: 1, direction: 1 },
  KeyS: { mode: "joint", joint: 2, direction: -1 },
  KeyW: { mode: "joint", joint: 2, direction: 1 },
  KeyD: { mode: "joint", joint: 3, direction: -1 },
  KeyE: { mode: "joint", joint: 3, direction: 1 },
  KeyF: { mode: "joint", joint: 4, direction: -1 },
  KeyR: { mode: "joint", joint: 4, direction: 1 },
};

export function isTyping(target) {
  if (!target || !(target instanceof Element)) return false;
  if (target.isContentEditable) return true;
  const tag = target.tagName;
  if (tag === "TEXTAREA" || tag === "SELECT") return true;
  if (tag !== "INPUT") return false;
  const type = (target.getAttribute("type") || "text").toLowerCase();
  return !["button", "submit", "reset", "checkbox", "radio", "range", "color", "file", "image"].includes(type);
}

function sameJog(a, b) {
  return a.mode === b.mode && a.axis === b.axis && a.joint === b.joint && a.direction === b.direction;
}

export class JogPad {
  constructor({ stream, onMessage }) {
    this.stream = stream;
    this.onMessage = onMessage;
    this.enabled = false;
    this.active = null; // {command, source, button}
    this.timer = 0;
    this.speedIn = $("#jog-speed-in");
    this.speedDeg = $("#jog-speed-deg");
    this.buttons = $$("button.jog");
    for (const b of this.buttons) this.bindButton(b);
    window.addEventListener("keydown", (e) => this.onKeyDown(e));
    window.addEventListener("keyup", (e) => this.onKeyUp(e));
    // Focus moving into the embedded 3D view blurs this window too. A held button still gets its
    // pointerup here then, so only a key-held jog must stop (its keyup would go to the view).
    window.addEventListener("blur", () => {
      if (this.active?.source !== "pointer") { this.stop("window lost focus"); return; }
      setTimeout(() => {
        if (document.activeElement?.tagName !== "IFRAME") this.stop("window lost focus");
      }, 0);
    });
    document.addEventListener("visibilitychange", () => {
      if (document.visibilityState !== "visible") this.stop("tab hidden");
    });
    window.addEventListener("pointerup", () => { if (this.active?.source === "pointer") this.stop("released"); });
  }

  bindButton(b) {
    const command = () => (b.dataset.jog === "cartesian"
      ? { mode: "cartesian", axis: b.dataset.axis, direction: Number(b.dataset.dir) }
      : { mode: "joint", joint: Number(b.dataset.joint), direction: Number(b.dataset.dir) });
    b.addEventListener("pointerdown", (e) => {
      if (e.button !== 0 || b.disabled) return;
      e.preventDefault();
      this.start(command(), "pointer", b);
    });
    const release = () => { if (this.active?.source === "pointer" && this.active.button === b) this.stop("released"); };
    b.addEventListener("pointerup", release);
    b.addEventListener("pointerleave", release);
    b.addEventListener("pointercancel", release);
    b.addEventListener("lostpointercapture", release);
    b.addEventListener("contextmenu", (e) => e.preventDefault()); // long press on touch screens
  }

  setEnabled(on) {
    this.enabled = on;
    for (const b of this.buttons) b.disabled = !on;
    if (!on) this.stop("motion disabled");
  }

  body(command) {
    if (command.mode === "cartesian") return { ...command, speed_in_s: Number(this.speedIn.value) };
    return { ...command, speed_deg_s: Number(this.speedDeg.value) };
  }

  start(command, source, button = null, key = null) {
    if (!this.enabled) return;
    if (this.active && sameJog(this.active.command, command)) return;
    if (this.active) this.halt();
    this.active = { command, source, button, key, body: this.body(command) };
    button?.classList.add("held");
    this.onMessage("");
    this.send();
    this.timer = setInterval(() => this.send(), RENEW_MS);
  }

  send() {
    const active = this.active;
    if (!active) return;
    if (!this.stream.send({ type: "jog", ...active.body })) this.stop("stream down");
  }

  /** The server refused a jog (an error reply on the socket): end the hold and say why. */
  onError(reply) {
    if (!this.active) return;
    this.halt();
    this.onMessage(reply.detail ?? "The jog was refused.");
  }

  /** End the local hold without commanding anything (used before an e-stop or a new jog). */
  halt() {
    clearInterval(this.timer);
    this.timer = 0;
    this.active?.button?.classList.remove("held");
    this.active = null;
  }

  /** End the hold and command a controlled stop. */
  stop(_reason) {
    if (!this.active) return;
    this.halt();
    if (!this.stream.send({ type: "stop" })) {
      api.post("/api/stop").catch((err) => this.onMessage(`Stop failed: ${err.message}`));
    }
  }

  onKeyDown(e) {
    const command = KEYS[e.code];
    if (!command || e.ctrlKey || e.metaKey || e.altKey || isTyping(e.target)) return;
    e.preventDefault();
    if (e.repeat) return;
    this.start(command, "key", $(`button.jog[data-jog="${command.mode}"]${command.mode === "cartesian"
      ? `[data-axis="${command.axis}"]` : `[data-joint="${command.joint}"]`}[data-dir="${command.direction}"]`), e.code);
  }

  onKeyUp(e) {
    if (this.active?.source === "key" && this.active.key === e.code) this.stop("key released");
  }
}
