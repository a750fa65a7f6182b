// The requirements' check of stages 1, 2 and 3: stage 1's requirements against the current geometry.
import * as api from "./api.js";
import { $ } from "./dom.js";
import { inUserUnits } from "./format.js";
import { detailedBody, rapidBody } from "./inputs.js";
import { fmt } from "./units.js";

const CRITERION_LABELS = {
  tensile_force: "smallest tensile force over the stroke", compressive_force: "smallest push over the stroke",
  outer_diameter: "outer diameter", length: "length L_max", response_time: "longest t99 (tension, compression)",
  valid_over_stroke: "points of the stroke the model flags", stroke: "stroke",
};

/** A criterion's value in the units on screen. */
function criterionValue(v, unit) {
  if (v === null || v === undefined) return "not reached";
  if (unit === "m") return `${fmt(v * 1e3, 4)} mm`;
  if (unit === "s") return `${fmt(v * 1e3, 4)} ms`;
  if (unit === "N") return `${fmt(v, 4)} N`;
  return fmt(v, 4);
}

/** The check table of a stage (`prefix`: rapid, detailed, identified), with the failing criteria
 * named in its verdict; `reason` instead when there is nothing to check. */
export function renderCheck(prefix, check, reason) {
  const table = $(`${prefix}-check`);
  const verdict = $(`${prefix}-check-verdict`);
  table.innerHTML = "";
  $(`${prefix}-check-box`).dataset.pass = check ? String(check.pass) : "";
  if (!check) { verdict.textContent = reason || ""; return; }
  const head = table.createTHead().insertRow();
  for (const h of ["criterion", "required", "achieved", "margin", "decided at L", "result"]) {
    const th = document.createElement("th"); th.textContent = h; head.appendChild(th);
  }
  const body = table.createTBody();
  for (const c of check.criteria) {
    const tr = body.insertRow();
    tr.dataset.criterion = c.name;
    tr.className = c.passed ? "pass" : "fail";
    const required = c.name === "valid_over_stroke" ? "none" : `${c.name === "outer_diameter" || c.name === "length"
      || c.name === "response_time" ? "≤ " : "≥ "}${criterionValue(c.required, c.unit)}`;
    for (const v of [CRITERION_LABELS[c.name] || c.name, required, criterionValue(c.achieved, c.unit),
                     `${(c.margin * 100).toFixed(1)} %`, c.at_L === null ? "–" : `${fmt(c.at_L * 1e3, 4)} mm`,
                     c.passed ? "pass" : "FAIL"]) tr.insertCell().textContent = v;
  }
  const failed = check.criteria.filter((c) => !c.passed);
  verdict.textContent = check.pass ? "Passes every requirement over the working stroke."
    : `Fails: ${failed.map((c) => `${CRITERION_LABELS[c.name] || c.name} (${criterionValue(c.achieved, c.unit)}, `
      + `required ${criterionValue(c.required, c.unit)}${c.at_L === null ? "" : ` at L = ${fmt(c.at_L * 1e3, 4)} mm`})`)
      .join("; ")}.`;
  if (check.notes && check.notes.length) verdict.textContent += ` ${check.notes.map(inUserUnits).join(" ")}`;
}

/** Check the current geometry against the stage 1 requirements (stage 2: ideal, stage 3: identified). */
export async function updateCheck(prefix, extra) {
  let requirements;
  try { requirements = rapidBody(); } catch { requirements = null; }
  try {
    renderCheck(prefix, await api.post("api/v1/detailed/check", { geometry: detailedBody().geometry, requirements,
                                                                     ...extra }));
  } catch (err) {
    renderCheck(prefix, null, `Not checked: ${inUserUnits(err.message)} (the requirements are set at stage 1).`);
  }
}
