// The live status panel: nodes built once, then only their text changes (no per-frame elements).

import { $, el, setText, setClass, fixed, DASH } from "./dom.js";
import { snapshotFields as F } from "./fields.js";

const JOINTS = [1, 2, 3, 4];

export class StatusPanel {
  constructor() {
    this.joints = JOINTS.map((j) => {
      const row = {
        angle: el("td", { class: "num" }, DASH),
        counts: el("td", { class: "num" }, DASH),
        zeroed: el("td", { class: "flag" }, DASH),
      };
      $("#st-joints").append(el("tr", {}, el("th", { scope: "row" }, `J${j}`), row.angle, row.counts, row.zeroed));
      return row;
    });
    const tipRows = [["FK", "Forward kinematics of the encoder angles"], ["Tracker", "Laser tracker measurement of the tip SMR"],
      ["Target", "Cartesian target"]];
    this.tips = tipRows.map(([name, title]) => {
      const cells = [0, 1, 2].map(() => el("td", { class: "num" }, DASH));
      $("#st-tip").append(el("tr", {}, el("th", { scope: "row", title }, name), ...cells));
      return cells;
    });
    const kv = $("#st-kv");
    const item = (label, unit) => {
      const dd = el("dd", { class: "num" }, DASH);
      kv.append(el("div", { class: "kv-item" }, el("dt", {}, label, unit ? el("span", { class: "unit" }, ` (${unit})`) : null), dd));
      return dd;
    };
    this.error = item("Error to target", "in");
    this.condition = item("Condition number of J", "");
    this.tick = item("Tick", "");
    this.rate = item("Loop rate", "Hz");
    this.overruns = item("Overruns", "ticks");
    // Loop timing as a fixed table: three figures per row, so no cell grows into its label.
    this.timingCells = ["Period", "Lateness", "Compute"].map((name) => {
      const cells = [0, 1, 2].map(() => el("td", { class: "num" }, DASH));
      $("#st-timing").append(el("tr", {}, el("th", { scope: "row" }, name), ...cells));
      return cells;
    });
    this.code = $("#st-code");
    this.message = $("#st-message");
    this.streamRate = $("#st-rate");
  }

  render(s) {
    const q = F.joints(s), c = F.counts(s), z = F.zeroed(s);
    for (let i = 0; i < 4; i++) {
      const row = this.joints[i];
      setText(row.angle, q ? fixed(q[i], 4) : DASH);
      setText(row.counts, c ? String(c[i]) : DASH);
      const zeroed = z ? !!z[i] : false;
      setText(row.zeroed, z ? (zeroed ? "yes" : "no") : DASH);
      setClass(row.zeroed, "bad", !!z && !zeroed);
    }
    const vecs = [F.tipFk(s), F.tipTracker(s), F.target(s)];
    for (let r = 0; r < 3; r++) {
      const v = vecs[r], cells = this.tips[r];
      for (let k = 0; k < 3; k++) setText(cells[k], v ? fixed(v[k], 5) : DASH);
    }
    setText(this.error, fixed(F.error(s), 5));
    setText(this.condition, fixed(F.condition(s), 1));
    setText(this.tick, s.tick != null ? String(s.tick) : DASH);
    const t = F.timing(s);
    setText(this.rate, fixed(t.rateHz, 0));
    const rows = [[t.periodP50, t.periodP99, t.periodMax], [t.latenessP50, t.latenessP99, t.latenessMax],
      [t.computeP50, t.computeP99, t.computeMax]];
    for (let r = 0; r < 3; r++) for (let k = 0; k < 3; k++) setText(this.timingCells[r][k], fixed(rows[r][k], 2));
    setText(this.overruns, t.overruns != null ? String(t.overruns) : DASH);
    const st = s.status || {};
    setText(this.code, st.code || DASH);
    setText(this.message, st.message || DASH);
  }

  setStreamRate(hz) {
    setText(this.streamRate, hz.toFixed(0));
  }
}
