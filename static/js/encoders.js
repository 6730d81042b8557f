// Encoders panel: zero one joint or all, and run the tracker-guided initialization (3.2.3).

import { api } from "./api.js";
import { $, $$, el, setText } from "./dom.js";
import { followRun, runFields, FINISHED } from "./runs.js";

const MAX_STEPS = 12;

export class EncodersPanel {
  constructor() {
    this.msg = $("#enc-msg");
    this.steps = $("#init-steps");
    this.stepNodes = new Map();
    this.follow = null;
    for (const b of $$("button[data-zero]")) {
      b.addEventListener("click", () => this.zero(b.dataset.zero));
    }
    $("#btn-init").addEventListener("click", () => this.initialize());
  }

  async zero(which) {
    const joints = which === "all" ? [1, 2, 3, 4] : [Number(which)];
    setText(this.msg, "");
    try {
      await api.post("/api/encoders/zero", { joints });
      setText(this.msg, which === "all" ? "All encoders zeroed at the present pose." : `J${which} zeroed at the present pose.`);
    } catch (err) {
      setText(this.msg, err.message);
    }
  }

  async initialize() {
    this.follow?.stop();
    this.steps.replaceChildren();
    this.stepNodes.clear();
    setText(this.msg, "Starting the initialization…");
    let run;
    try {
      run = await api.post("/api/encoders/initialize");
    } catch (err) {
      setText(this.msg, err.message);
      return;
    }
    const id = run && runFields.id(run);
    if (id == null) {
      setText(this.msg, "Initialization started; watch the status line.");
      return;
    }
    this.update(run);
    this.follow = followRun(id, (r) => this.update(r));
    try {
      const end = await this.follow.promise;
      if (end) this.finish(end);
    } catch (err) {
      setText(this.msg, err.message);
    }
  }

  // Each step is keyed by its text up to the first colon ("joint 2: 0.0132 in from the nest"),
  // so a step whose figures change is one line updated in place, not a growing list.
  update(run) {
    const step = runFields.step(run);
    const pct = Math.round(100 * runFields.progress(run));
    setText(this.msg, `${runFields.status(run)}: ${pct} %`);
    if (!step || step === "starting" || step === "done") return; // the status line says those
    const key = step.split(":")[0];
    let node = this.stepNodes.get(key);
    if (!node) {
      if (this.stepNodes.size >= MAX_STEPS) return;
      for (const n of this.stepNodes.values()) n.className = "done";
      node = el("li", { class: "current" });
      this.stepNodes.set(key, node);
      this.steps.append(node);
    }
    setText(node, step);
  }

  finish(run) {
    const status = runFields.status(run);
    if (status === "done") {
      // The last step (zeroing) is too short to be seen by polling every time: state the outcome.
      if (![...this.stepNodes.keys()].some((k) => k.startsWith("zeroing"))) {
        const node = el("li", {}, "zeroing every encoder at the initialization pose");
        this.stepNodes.set("zeroing", node);
        this.steps.append(node);
      }
      for (const n of this.stepNodes.values()) n.className = "done";
    }
    const err = runFields.error(run);
    setText(this.msg, status === "done" ? "Initialization done: every encoder is zeroed."
      : `Initialization ${status}${err ? `: ${err}` : ""}.`);
    if (FINISHED.has(status) && status !== "done") {
      const cur = [...this.stepNodes.values()].pop();
      if (cur) cur.className = "failed";
    }
  }
}
