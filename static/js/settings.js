// Controller settings: GET /api/controller fills the form, PUT saves the fields that changed.
// The main settings have their own labels and choices; any other field the server sends is
// shown under "More settings" with a widget for its type, so nothing is dropped on save.

import { api } from "./api.js";
import { $, el, setText } from "./dom.js";
import { labelledInput, showErrors, clearErrors, readNumber } from "./field_errors.js";

const CHOICES = {
  inversion: [["pseudoinverse", "Least squares J\u1d40(JJ\u1d40)\u207b\u00b9 (2.10)"], ["damped", "Damped least squares"], ["transpose", "Jacobian transpose"]],
  jacobian_update: [["every_tick", "Every tick"], ["spatial", "After a spatial interval (3.4.3)"]],
  spatial_hold: [["velocity", "Whole velocity command (thesis bounce)"], ["inverse", "Inverse Jacobian only"]],
};

const MAIN = [
  ["gain", "Gain k (per tick)"],
  ["inversion", "Inversion"],
  ["damping_in", "Damping \u03bb (in)"],
  ["jacobian_update", "Jacobian update"],
  ["spatial_interval_in", "Spatial interval (in)"],
  ["spatial_hold", "Between updates hold"],
  ["loop_rate_hz", "Loop rate (Hz)"],
  ["joint_velocity_limits_deg_s", "Joint velocity limit (deg/s)"],
];

const UNIT_SUFFIXES = [["_deg_s2", "deg/s\u00b2"], ["_deg_s", "deg/s"], ["_in_s", "in/s"], ["_per_s", "1/s"], ["_hz", "Hz"], ["_in", "in"], ["_deg", "deg"], ["_s", "s"]];

/** "joint_decel_deg_s2" -> "Joint decel (deg/s²)": the unit taken from the name's suffix. */
export function labelFromName(name) {
  for (const [suffix, unit] of UNIT_SUFFIXES) {
    if (name.endsWith(suffix)) {
      const base = name.slice(0, -suffix.length).replaceAll("_", " ");
      return `${base[0].toUpperCase()}${base.slice(1)} (${unit})`;
    }
  }
  const base = name.replaceAll("_", " ");
  return base[0].toUpperCase() + base.slice(1);
}

export class SettingsPanel {
  constructor() {
    this.form = $("#settings-form");
    this.box = $("#settings-fields");
    this.msg = $("#settings-msg");
    this.readers = {};
    this.built = false;
    this.form.addEventListener("submit", (e) => { e.preventDefault(); this.save(); });
    $("#settings-reload").addEventListener("click", () => this.load());
  }

  async load() {
    try {
      const s = await api.get("/api/controller");
      this.fill(s);
      clearErrors(this.form);
      setText(this.msg, "");
    } catch (err) {
      setText(this.msg, `Could not load the settings: ${err.message}`);
    }
  }

  build(settings) {
    this.box.replaceChildren();
    this.readers = {};
    const main = el("div", { class: "settings-main" });
    for (const [name, label] of MAIN) if (name in settings) main.append(this.widget(name, label, settings[name]));
    this.box.append(main);
    const rest = Object.keys(settings).filter((k) => !MAIN.some(([n]) => n === k));
    if (rest.length) {
      const more = el("div", { class: "settings-more" });
      for (const name of rest) more.append(this.widget(name, labelFromName(name), settings[name]));
      this.box.append(el("details", { class: "more" }, el("summary", {}, "More settings"), more));
    }
    this.built = true;
  }

  widget(name, label, value) {
    if (Array.isArray(value)) {
      const group = el("fieldset", { class: "vec-group" }, el("legend", {}, label));
      const inputs = value.map((v, i) => {
        const f = labelledInput({ label: `J${i + 1}`, path: `${name}[${i}]`, value: v });
        group.append(f.wrap);
        return f.input;
      });
      const err = el("span", { class: "field-error", "data-for": name });
      group.append(err);
      this.readers[name] = { set: (vals) => vals.forEach((v, i) => { inputs[i].value = v; }),
        get: (errors) => inputs.map((inp) => readNumber(inp, errors)) };
      // A message for the whole vector goes beside the group.
      const anchor = el("input", { type: "hidden", "data-path": name, id: `g-${name}` });
      err.id = `g-${name}-err`;
      group.append(anchor);
      return group;
    }
    if (CHOICES[name] || typeof value === "string") {
      const f = labelledInput({ label, path: name, type: "select" });
      const options = CHOICES[name] ?? [[value, value]];
      for (const [v, text] of options) f.input.append(el("option", { value: v }, text));
      f.input.value = value;
      this.readers[name] = { set: (v) => { f.input.value = v; }, get: () => f.input.value };
      return f.wrap;
    }
    if (typeof value === "boolean") {
      const f = labelledInput({ label, path: name, type: "checkbox", value });
      this.readers[name] = { set: (v) => { f.input.checked = v; }, get: () => f.input.checked };
      return f.wrap;
    }
    const f = labelledInput({ label, path: name, value });
    this.readers[name] = { set: (v) => { f.input.value = v; }, get: (errors) => readNumber(f.input, errors) };
    return f.wrap;
  }

  fill(settings) {
    if (!this.built) this.build(settings);
    this.loaded = settings;
    for (const [name, v] of Object.entries(settings)) this.readers[name]?.set(v);
  }

  /** The settings in force (from the stream, about once a second): follow changes made elsewhere
   * (another tab, a script, a test run) unless the operator is editing the form. */
  follow(inForce) {
    if (!inForce || !this.loaded || this.saving) return;
    const changed = Object.keys(inForce).some((k) => JSON.stringify(inForce[k]) !== JSON.stringify(this.loaded[k]));
    if (!changed) return;
    if (this.dirty()) {
      setText(this.msg, "The settings in force changed elsewhere; Reload to see them.");
      return;
    }
    this.fill(inForce);
    setText(this.msg, "Updated: the settings in force were changed elsewhere.");
  }

  /** Whether any field differs from the settings last loaded (the operator's unsaved edits). */
  dirty() {
    const ignore = [];
    return Object.entries(this.readers).some(([name, r]) => JSON.stringify(r.get(ignore)) !== JSON.stringify(this.loaded?.[name]));
  }

  /** PUT only what the operator changed: the server keeps the rest as they are in force. */
  async save() {
    const errors = [];
    const changed = {};
    for (const [name, r] of Object.entries(this.readers)) {
      const v = r.get(errors);
      if (JSON.stringify(v) !== JSON.stringify(this.loaded?.[name])) changed[name] = v;
    }
    if (errors.length) { showErrors(this.form, errors); return; }
    clearErrors(this.form);
    if (!Object.keys(changed).length) { setText(this.msg, "Nothing changed."); return; }
    setText(this.msg, "Saving…");
    this.saving = true;
    try {
      const saved = await api.put("/api/controller", changed);
      if (saved && typeof saved === "object") this.fill(saved.settings ?? saved);
      setText(this.msg, "Saved; the loop uses these settings now.");
    } catch (err) {
      showErrors(this.form, err.fieldErrors, err.message);
      setText(this.msg, "Not saved: see the messages beside the fields.");
    } finally {
      this.saving = false;
    }
  }
}
