// Small DOM helpers shared by the panels.

export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => Array.from(root.querySelectorAll(sel));

/** Create an element: el("td", {class: "num", id: "x"}, "text" or child nodes...). */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v == null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "text") node.textContent = v;
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children) if (c != null) node.append(c);
  return node;
}

/** Set text only when it changed: the status panel calls this 30 times a second per cell. */
export function setText(node, text) {
  if (node._text !== text) {
    node._text = text;
    node.textContent = text;
  }
}

export function setClass(node, name, on) {
  const key = `_c_${name}`;
  if (node[key] !== on) {
    node[key] = on;
    node.classList.toggle(name, on);
  }
}

export const DASH = "—";

export function fixed(v, digits) {
  return typeof v === "number" && Number.isFinite(v) ? v.toFixed(digits) : DASH;
}

/** A number for a table: fixed digits for ordinary sizes, exponent form for the very small. */
export function sci(v, digits = 4) {
  if (typeof v !== "number" || !Number.isFinite(v)) return DASH;
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return v.toExponential(digits - 1);
  return v.toPrecision(digits).replace(/(\.\d*?)0+$/, "$1").replace(/\.$/, "");
}
