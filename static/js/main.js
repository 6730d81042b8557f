// Wingbox console: wires the panels to the stream and the REST API.

import { api, clientId } from "./api.js";
import { $, $$, setText, setClass } from "./dom.js";
import { StateStream } from "./stream.js";
import { StatusPanel } from "./status.js";
import { JogPad, isTyping } from "./jog.js";
import { setupMoveForms } from "./move.js";
import { EncodersPanel } from "./encoders.js";
import { SettingsPanel } from "./settings.js";
import { TestsPanel } from "./tests_panel.js";
import { ControlPanel } from "./control.js";
import { LATCHED_MODES, snapshotFields as F } from "./fields.js";

const STREAM_HZ = 30;

const HALT_HINTS = {
  halt_for_singularity: "Jog back toward the base (for example −X) to leave the stretched-out pose.",
  halt_for_joint_limit: "Jog the named joint back the other way.",
  target_unreachable: "Pick a point inside the reach and the joint limits.",
  encoders_not_zeroed: "Zero the encoders at the kinematic zero, or run the initialization.",
};

const ui = {
  latest: null,       // the newest snapshot, rendered on the next animation frame
  dirty: false,
  connected: false,
  mode: null,
  frames: 0,
  firstSnapshotAt: null,
  firstRenderAt: null,
};
window.wingbox = ui; // for the browser tests' timing figures and for a curious operator

const status = new StatusPanel();
const stream = new StateStream(STREAM_HZ, onSnapshot, onConnection, onReply);
ui.stream = stream;
const jog = new JogPad({ stream, onMessage: (m) => setText($("#jog-msg"), m) });
setupMoveForms(() => ui.latest ?? {});
new EncodersPanel();
const settings = new SettingsPanel();
const tests = new TestsPanel();
const control = new ControlPanel();
setText($("#client-id"), `client ${clientId.slice(0, 8)}`);

// -- connection and motion enabling ---------------------------------------------------------------
function updateMotionEnabled() {
  const latched = LATCHED_MODES.has(ui.mode);
  const can = ui.connected && !latched;
  jog.setEnabled(can);
  for (const b of $$("button.motion")) b.disabled = !can;
  const reset = $("#btn-reset");
  setClass(reset, "latent", !latched);
  reset.disabled = !latched;
}

function onConnection(up, detail) {
  ui.connected = up;
  const conn = $("#conn");
  setClass(conn, "up", up);
  setClass(conn, "down", !up);
  setText($("#conn-text"), up ? "Live" : detail);
  setClass($(".status-panel"), "stale", !up); // the figures shown are the last ones received
  if (!up) jog.stop("connection lost");
  updateMotionEnabled();
}

function onReply(reply) {
  if (reply.type === "error") jog.onError(reply);
}

// -- rendering, one frame at a time --------------------------------------------------------------
function onSnapshot(snap) {
  ui.latest = snap;
  ui.dirty = true;
  if (ui.firstSnapshotAt == null) ui.firstSnapshotAt = performance.now();
}

function render() {
  requestAnimationFrame(render);
  if (!ui.dirty) return;
  ui.dirty = false;
  if (ui.frames++ === 0) ui.firstRenderAt = performance.now(); // ms since navigation start
  const s = ui.latest;
  status.render(s);
  const mode = F.mode(s) ?? "unknown";
  setText($("#mode-badge"), mode);
  const badge = $("#mode-badge");
  if (badge._mode !== mode) {
    badge._mode = mode;
    badge.dataset.mode = mode;
  }
  if (mode !== ui.mode) {
    ui.mode = mode;
    updateMotionEnabled();
  }
  renderBanner(s, mode);
}
requestAnimationFrame(render);

function renderBanner(s, mode) {
  const banner = $("#fault-banner");
  const code = s.status?.code;
  const message = s.fault_message || s.status?.message || "";
  let title = "", recovery = "", kind = "";
  if (mode === "estopped") {
    title = "E-STOP latched.";
    recovery = "When the cell is safe, press Reset. Nothing resumes by itself: send a new command after the reset.";
    kind = "danger";
  } else if (mode === "fault") {
    title = "Fault: the arm was stopped.";
    recovery = "Fix the cause named above, then press Reset.";
    kind = "danger";
  } else if (HALT_HINTS[code]) {
    title = "Halted.";
    recovery = HALT_HINTS[code];
    kind = "warn";
  }
  const show = kind !== "";
  if (banner.hidden === show) banner.hidden = !show;
  if (!show) return;
  setText($("#fault-title"), title);
  setText($("#fault-message"), message);
  setText($("#fault-recovery"), recovery);
  setClass(banner, "danger", kind === "danger");
  setClass(banner, "warn", kind === "warn");
}

// Stream rate as received: states counted over the last few seconds, shown once a second.
const rateWindow = [];
setInterval(() => {
  const now = performance.now();
  rateWindow.push([now, stream.messages]);
  if (rateWindow.length > 4) rateWindow.shift();
  const [t0, n0] = rateWindow[0];
  if (now > t0) status.setStreamRate(((stream.messages - n0) * 1000) / (now - t0));
  if (ui.connected && ui.latest) settings.follow(ui.latest.controller);
}, 1000);

// -- stop controls (always enabled: a stop is worth trying even with the stream down) ---------------
async function estop() {
  jog.halt();
  try {
    await api.post("/api/estop");
  } catch (err) {
    const banner = $("#fault-banner");
    banner.hidden = false;
    setClass(banner, "danger", true);
    setText($("#fault-title"), "E-STOP request failed.");
    setText($("#fault-message"), err.message);
    setText($("#fault-recovery"), "Use the hardware emergency stop.");
  }
}
$("#btn-estop").addEventListener("click", estop);
$("#btn-stop").addEventListener("click", () => {
  jog.halt();
  api.post("/api/stop").catch((err) => setText($("#jog-msg"), `Stop failed: ${err.message}`));
});
$("#btn-reset").addEventListener("click", () => {
  api.post("/api/reset").catch((err) => setText($("#jog-msg"), `Reset failed: ${err.message}`));
});

// Escape always e-stops; Space does too unless the operator is typing in a field. Captured
// before anything else so a focused button cannot swallow the key.
window.addEventListener("keydown", (e) => {
  if (e.code === "Escape" || (e.code === "Space" && !isTyping(e.target))) {
    e.preventDefault();
    e.stopPropagation();
    if (!e.repeat) estop();
  }
}, { capture: true });

$("#btn-clear-path").addEventListener("click", async () => {
  try {
    await api.del("/api/path");
    setText($("#path-msg"), "Traced path cleared.");
  } catch (err) {
    setText($("#path-msg"), `Could not clear the path: ${err.message}`);
  }
});

// -- the 3D view: same host name as this page, the viewer's own port --------------------------------
async function setupViewer() {
  let port = null;
  try {
    const cfg = await api.get("/api/config");
    port = cfg.viewer_port ?? cfg.viewer?.port ?? null;
  } catch { /* older servers put it in the state */ }
  if (port == null) {
    try { port = (await api.get("/api/state")).viewer_port ?? null; } catch { /* shown below */ }
  }
  const msg = $("#viewer-msg");
  if (port == null) {
    setText(msg, "The 3D view is not running on this server.");
    $("#viewer-link").hidden = true;
    return;
  }
  const url = `${location.protocol}//${location.hostname}:${port}/`;
  $("#viewer").src = url;
  $("#viewer-link").href = url;
  msg.hidden = true;
}

updateMotionEnabled();
stream.start();
setupViewer();
settings.load();
tests.load();
control.refresh();
