// The move-to (x, y, z in) and joint-move (deg) forms.

import { api } from "./api.js";
import { $ } from "./dom.js";
import { labelledInput, showErrors, clearErrors, readNumber } from "./field_errors.js";
import { snapshotFields as F } from "./fields.js";

function vectorForm(form, field, labels, endpoint, present, defaults) {
  const box = form.querySelector(".vec-fields");
  const inputs = labels.map((label, i) => {
    const f = labelledInput({ label, path: `${field}[${i}]`, value: defaults[i] });
    box.append(f.wrap);
    return f.input;
  });
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const errors = [];
    const values = inputs.map((inp) => readNumber(inp, errors));
    if (errors.length) { showErrors(form, errors); return; }
    clearErrors(form);
    try {
      await api.post(endpoint, { [field]: values });
    } catch (err) {
      showErrors(form, err.fieldErrors, err.message);
    }
  });
  form.querySelector("button.fill").addEventListener("click", () => {
    const v = present();
    if (!v) return;
    inputs.forEach((inp, i) => { inp.value = v[i].toFixed(4); });
    clearErrors(form);
  });
  return inputs;
}

export function setupMoveForms(latest) {
  vectorForm($("#move-form"), "target_in", ["x (in)", "y (in)", "z (in)"], "/api/move",
    () => F.tipFk(latest()), ["14", "6", "2.46"]);
  vectorForm($("#joints-form"), "joints_deg", ["J1 (deg)", "J2 (deg)", "J3 (deg)", "J4 (deg)"], "/api/joints",
    () => F.joints(latest()), ["0", "0", "0", "0"]);
}
