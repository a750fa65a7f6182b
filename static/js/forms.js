// Forms <-> SI values, and the server's messages placed next to the fields they concern.
import { $ } from "./dom.js";
import { inUserUnits } from "./format.js";
import { fmt, fromSI, toSI } from "./units.js";

export function readForm(formId) {
  const out = {};
  for (const el of $(formId).querySelectorAll("input, select")) {
    const q = el.dataset.quantity;
    if (el.tagName === "SELECT" || !q) {
      out[el.name] = el.type === "number" ? (el.value === "" ? null : Number(el.value)) : el.value;
    } else if (q === "pressure-list") {
      out[el.name] = el.value.split(/[,; ]+/).filter(Boolean).map((v) => toSI(Number(v), "pressure"));
    } else {
      out[el.name] = el.value === "" ? null : toSI(Number(el.value), q, el.dataset.unit);
    }
  }
  return out;
}

export function writeForm(formId, values) {
  if (!values) return;
  for (const el of $(formId).querySelectorAll("input, select")) {
    if (!(el.name in values)) continue;
    const v = values[el.name];
    const q = el.dataset.quantity;
    if (el.tagName === "SELECT" || !q) el.value = v === null ? "" : v;
    else if (q === "pressure-list") el.value = v.map((p) => fmt(fromSI(p, "pressure"), 4)).join(", ");
    else el.value = v === null ? "" : fmt(fromSI(v, q, el.dataset.unit), 6);
  }
}

export function clearErrors(formId) {
  for (const e of $(formId).querySelectorAll(".error")) e.textContent = "";
  for (const e of $(formId).querySelectorAll("[aria-invalid]")) e.removeAttribute("aria-invalid");
}

/** Put each server message next to the field it concerns (by its location, or the `field` it names);
 * the whole message into `fallback` when none lands on a field. */
export function showErrors(formId, prefix, err, fallback) {
  const fields = [...$(formId).querySelectorAll("input, select")].map((el) => el.name);
  let placed = false;
  for (const d of err.detail || []) {
    // the library's messages start with the `argument` they concern; then the location path
    const names = [...[...String(d.msg).matchAll(/`([a-zA-Z_]+)`/g)].map((m) => m[1]),
                   ...(d.loc || []).map(String).reverse()];
    const field = names.find((n) => fields.includes(n));
    if (field) {
      const el = $(`${prefix}-${field}`);
      $(`err-${prefix}-${field}`).textContent = inUserUnits(d.msg.replace(/^Value error, /, ""));
      el.setAttribute("aria-invalid", "true");
      placed = true;
    }
  }
  if (!placed && fallback) fallback.textContent = inUserUnits(err.message);
}
