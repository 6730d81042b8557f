// A form built from a sequence's parameter JSON schema (pydantic's model_json_schema()).
// Numbers, integers, booleans, enums (also through $ref), fixed-length number tuples
// (prefixItems), free-length number lists and nullable values; nested models as fieldsets.

import { el } from "./dom.js";
import { labelledInput, readNumber } from "./field_errors.js";
import { labelFromName } from "./settings.js";

function resolve(schema, root) {
  let s = schema;
  for (let i = 0; s && s.$ref && i < 10; i++) {
    const name = s.$ref.split("/").pop();
    s = { ...root.$defs?.[name], ...Object.fromEntries(Object.entries(s).filter(([k]) => k !== "$ref")) };
  }
  if (s && Array.isArray(s.allOf) && s.allOf.length === 1) s = { ...resolve(s.allOf[0], root), ...s, allOf: undefined };
  return s || {};
}

/** The schema without its null alternative, and whether null is allowed. */
function nonNull(schema, root) {
  const s = resolve(schema, root);
  const alts = s.anyOf ?? s.oneOf;
  if (Array.isArray(alts)) {
    const rest = alts.filter((a) => a.type !== "null");
    if (rest.length === 1) return { schema: { ...resolve(rest[0], root), ...s, anyOf: undefined, oneOf: undefined }, nullable: rest.length < alts.length };
  }
  return { schema: s, nullable: false };
}

function limitsText(s) {
  const parts = [];
  if (s.minimum != null) parts.push(`≥ ${s.minimum}`);
  if (s.exclusiveMinimum != null) parts.push(`> ${s.exclusiveMinimum}`);
  if (s.maximum != null) parts.push(`≤ ${s.maximum}`);
  if (s.exclusiveMaximum != null) parts.push(`< ${s.exclusiveMaximum}`);
  return parts.join(", ");
}

function hintFor(s) {
  return [s.description, limitsText(s)].filter(Boolean).join(" · ") || undefined;
}

function numberAttrs(s) {
  return { min: s.minimum ?? null, max: s.maximum ?? null };
}

/**
 * Build the fields for an object schema into `box`; returns a reader
 * `(errors) => values` that collects the values (pushing {field, message} for bad ones).
 */
export function buildSchemaForm(box, rootSchema) {
  box.replaceChildren();
  const reader = buildObject(box, rootSchema, rootSchema, "");
  if (!box.childElementCount) box.append(el("p", { class: "note" }, "This sequence has no parameters."));
  return reader;
}

function buildObject(box, schema, root, prefix) {
  const s = resolve(schema, root);
  const readers = [];
  const required = new Set(s.required ?? []);
  for (const [name, propRaw] of Object.entries(s.properties ?? {})) {
    const path = prefix ? `${prefix}.${name}` : name;
    readers.push([name, buildField(box, name, propRaw, root, path, required.has(name))]);
  }
  return (errors) => {
    const out = {};
    for (const [name, read] of readers) {
      const v = read(errors);
      if (v !== undefined) out[name] = v;
    }
    return out;
  };
}

function buildField(box, name, propRaw, root, path, required) {
  const { schema: s, nullable } = nonNull(propRaw, root);
  const label = labelFromName(name);
  const def = s.default ?? propRaw.default;
  const type = Array.isArray(s.type) ? s.type.find((t) => t !== "null") : s.type;

  if (s.enum || s.const !== undefined) {
    const options = s.enum ?? [s.const];
    const f = labelledInput({ label, path, type: "select", hint: s.description });
    for (const o of options) f.input.append(el("option", { value: JSON.stringify(o) }, String(o)));
    if (def !== undefined) f.input.value = JSON.stringify(def);
    box.append(f.wrap);
    return () => JSON.parse(f.input.value);
  }
  if (type === "boolean") {
    const f = labelledInput({ label, path, type: "checkbox", value: !!def, hint: s.description });
    box.append(f.wrap);
    return () => f.input.checked;
  }
  if (type === "number" || type === "integer") {
    const f = labelledInput({ label, path, value: def ?? "", step: type === "integer" ? "1" : "any",
      attrs: numberAttrs(s), hint: hintFor(s) });
    box.append(f.wrap);
    return (errors) => {
      if (nullable && f.input.value.trim() === "") return null;
      const v = readNumber(f.input, errors);
      if (v != null && type === "integer" && !Number.isInteger(v)) {
        errors.push({ field: path, message: "must be a whole number" });
      }
      return v;
    };
  }
  const itemSchema = resolve(s.items ?? {}, root);
  const numericItems = itemSchema.type === "number" || itemSchema.type === "integer";
  const fixedLength = Array.isArray(s.prefixItems) ? s.prefixItems.length
    : numericItems && s.minItems != null && s.minItems === s.maxItems && s.minItems <= 6 ? s.minItems : null;
  if (type === "array" && fixedLength != null) {
    const group = el("fieldset", { class: "vec-group" }, el("legend", {}, label));
    if (s.description) group.append(el("span", { class: "hint" }, s.description));
    const axis = fixedLength === 3 ? ["x", "y", "z"] : null;
    const items = s.prefixItems ?? Array.from({ length: fixedLength }, () => itemSchema);
    const inputs = items.map((item, i) => {
      const f = labelledInput({ label: axis ? axis[i] : `${i + 1}`, path: `${path}[${i}]`, value: def?.[i] ?? "",
        attrs: numberAttrs(resolve(item, root)) });
      group.append(f.wrap);
      return f.input;
    });
    box.append(group);
    return (errors) => inputs.map((inp) => readNumber(inp, errors));
  }
  if (type === "array" && (numericItems || itemSchema.type === "string")) {
    const f = labelledInput({ label: `${label}, comma separated`, path, type: "text",
      value: Array.isArray(def) ? def.join(", ") : "", hint: s.description });
    box.append(f.wrap);
    return (errors) => {
      const raw = f.input.value.trim();
      if (raw === "") return def === undefined && !required ? undefined : nullable ? null : [];
      const parts = raw.split(/[,\s]+/).filter(Boolean);
      if (numericItems) {
        const nums = parts.map(Number);
        if (nums.some((n) => !Number.isFinite(n))) errors.push({ field: path, message: "a list of numbers, comma separated" });
        return nums;
      }
      return parts;
    };
  }
  if (type === "array" || (type === "object" && !s.properties)) {
    // Lists of records (the baseline's tests) are edited as JSON; empty keeps the server's default.
    const id = `j${path.replace(/\W/g, "_")}`;
    const area = el("textarea", { id, class: "input json", rows: 4, "data-path": path, spellcheck: "false",
      "aria-describedby": `${id}-err ${id}-hint` });
    area.value = def !== undefined ? JSON.stringify(def) : "";
    const note = def === undefined ? "JSON; leave empty for the default" : "JSON";
    const hint = el("span", { class: "hint", id: `${id}-hint` }, [s.description, note].filter(Boolean).join(" · "));
    box.append(el("div", { class: "field field-wide" }, el("label", { for: id }, label), area, hint,
      el("span", { class: "field-error", id: `${id}-err`, "aria-live": "polite" })));
    return (errors) => {
      const raw = area.value.trim();
      if (raw === "") return undefined;
      try { return JSON.parse(raw); } catch (e) { errors.push({ field: path, message: `not valid JSON (${e.message})` }); return undefined; }
    };
  }
  if (type === "object" || s.properties) {
    const group = el("fieldset", { class: "vec-group" }, el("legend", {}, label));
    box.append(group);
    return buildObject(group, s, root, path);
  }
  const f = labelledInput({ label, path, type: "text", value: def ?? "", hint: s.description });
  box.append(f.wrap);
  return () => (nullable && f.input.value === "" ? null : f.input.value);
}
