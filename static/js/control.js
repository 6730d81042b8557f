// Mastership (one controlling client at a time): who holds control, and take, release or take
// over. Polled every few seconds and after any command; motion commands take control
// implicitly when it is free, so this is only needed when another client holds it.

import { api } from "./api.js";
import { $, setText } from "./dom.js";

const POLL_MS = 2000;

export class ControlPanel {
  constructor() {
    this.holder = $("#ctl-holder");
    this.take = $("#btn-take");
    this.release = $("#btn-release");
    this.takeover = $("#btn-takeover");
    this.msg = $("#ctl-msg");
    this.take.addEventListener("click", () => this.act("/api/control"));
    this.release.addEventListener("click", () => this.act("/api/control/release"));
    this.takeover.addEventListener("click", () => this.act("/api/control/takeover"));
    this.timer = setInterval(() => this.refresh(), POLL_MS);
    window.addEventListener("wingbox:conflict", () => this.refresh());
  }

  async act(path) {
    try {
      this.show(await api.post(path));
      setText(this.msg, "");
    } catch (err) {
      setText(this.msg, err.message);
      this.refresh();
    }
  }

  async refresh() {
    try {
      this.show(await api.get("/api/control"));
    } catch {
      /* an older server without mastership, or the server is down: the indicator says so */
    }
  }

  show(c) {
    const mine = c.you_hold_control;
    const free = c.holder == null;
    setText(this.holder, free ? "free" : mine ? "this tab" : c.holder);
    this.holder.title = free ? "Nobody holds control; a motion command takes it"
      : `${mine ? "You" : c.holder} hold${mine ? "" : "s"} control` +
        (c.quiet_for_s != null ? `; last command ${c.quiet_for_s.toFixed(0)} s ago (released after ${c.timeout_s} s)` : "");
    this.holder.dataset.state = free ? "free" : mine ? "mine" : "other";
    this.take.hidden = !free;
    this.release.hidden = !mine;
    this.takeover.hidden = free || mine;
  }
}
