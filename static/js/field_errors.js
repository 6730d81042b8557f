// Showing the server's validation messages beside the fields they name.
//
// Each input that can be named by the server carries data-path="target_in[0]" (the server's own
// InvalidInput spelling; pydantic's "target_in.0" is normalised to it) and has a sibling
// .field-error node linked by aria-describedby. A message for a field no input carries (the whole
// vector, or the body) goes to the form's .form-error.

import { el } from "./dom.js";

export function normalisePath(name) {
  return String(name || "").replace(/\.(\d+)(?=\.|\[|$)/g, "[$1]").replace(/^params\./, "").replace(/^body\./, "");
}

let uid = 0;

/** An input with a label and an error slot; returns {wrap, input, error}. */
export function labelledInput({ label, path, type = "number", value = "", step = "any", attrs = {}, hint }) {
  const id = `f${++uid}`;
  const input = el(type === "select" ? "select" : "input", {
    id, class: "input", "data-path": path,
    ...(type === "select" || type === "checkbox" ? {} : { type, step: type === "number" ? step : null, inputmode: type === "number" ? "decimal" : null }),
    ...(type === "checkbox" ? { type: "checkbox" } : {}),
    ...attrs,
  });
  if (type === "checkbox") input.checked = !!value;
  else if (type !== "select") input.value = value;
  const error = el("span", { class: "field-error", id: `${id}-err`, "aria-live": "polite" });
  const describedBy = [error.id];
  let hintNode = null;
  if (hint) {
    hintNode = el("span", { class: "hint", id: `${id}-hint` }, hint);
    describedBy.push(hintNode.id);
  }
  input.setAttribute("aria-describedby", describedBy.join(" "));
  const wrap = el("div", { class: `field ${type === "checkbox" ? "field-check" : ""}` },
    el("label", { for: id }, label), input, hintNode, error);
  return { wrap, input, error };
}

export function clearErrors(form) {
  for (const n of form.querySelectorAll(".field-error, .form-error")) n.textContent = "";
  for (const n of form.querySelectorAll("[aria-invalid]")) n.removeAttribute("aria-invalid");
}

/** "target_in[0]: must be finite" beside the target_in[0] field reads better without the name. */
function stripField(message, field) {
  const prefix = `${field}: `;
  return field && message.startsWith(prefix) ? message.slice(prefix.length) : message;
}

/** Put each {field, message} beside its input, or in the form-level slot. */
export function showErrors(form, errors, fallback) {
  clearErrors(form);
  const general = [];
  for (let { field, message } of errors) {
    message = stripField(message, field);
    const path = normalisePath(field);
    const input = path ? form.querySelector(`[data-path="${CSS.escape(path)}"]`) : null;
    if (input) {
      input.setAttribute("aria-invalid", "true");
      const fold = input.closest("details");
      if (fold) fold.open = true; // never leave a message hidden in a closed section
      const slot = document.getElementById(`${input.id}-err`);
      slot.textContent = slot.textContent ? `${slot.textContent}; ${message}` : message;
    } else {
      general.push(path ? `${path}: ${message}` : message);
    }
  }
  if (!errors.length && fallback) general.push(fallback);
  const slot = form.querySelector(".form-error");
  if (slot) slot.textContent = general.join("; ");
}

/** Read a number input: a finite number, or null (and an error shown) when it is not one. */
export function readNumber(input, errors) {
  const raw = input.value.trim();
  const v = raw === "" ? NaN : Number(raw);
  if (!Number.isFinite(v)) {
    errors.push({ field: input.dataset.path, message: raw === "" ? "enter a number" : `"${raw}" is not a number` });
    return null;
  }
  return v;
}
